//! The layering of `docs/architecture.md`, held by a test: every `crate::…`
//! path in `src/` (in `use` lines and in code, grouped imports included;
//! comments ignored) is read, and a module that uses one in a layer above
//! its own, or a sibling its layer keeps apart, fails the test with the file
//! and line.
//!
//! Layers, bottom up: `rng` (the one random generator, which every layer
//! may use and which uses nothing), `frames` and `protocol` (0; neither uses the other),
//! `tracking` (1), `session` without its runner (2), `session::runner`,
//! `display`, `streams`, `sim` and `dataset` (3; these may use the runner —
//! its sink trait, its loop — but the runner uses none of them, and they do
//! not use each other), `tui` (4), `cli` (5). `lib.rs` and `main.rs` sit on
//! top.

use std::fs;
use std::path::{Path, PathBuf};

/// The unit a module path belongs to, and its layer.
fn unit_of(path: &[&str]) -> Option<(&'static str, u8)> {
    let first = *path.first()?;
    Some(match first {
        "frames" => ("frames", 0),
        "protocol" => ("protocol", 0),
        "figures" => ("figures", 0),
        "rng" => ("rng", 0),
        "tracking" => ("tracking", 1),
        "session" if path.get(1) == Some(&"runner") => ("runner", 3),
        "session" => ("session", 2),
        "display" => ("display", 3),
        "sim" => ("sim", 3),
        "streams" => ("streams", 3),
        "dataset" => ("dataset", 3),
        "tui" => ("tui", 4),
        "cli" => ("cli", 5),
        _ => return None,
    })
}

/// May `from` use `to`? Lower layers always; the same unit always; a sibling
/// on the same layer only where the architecture says so.
fn allowed(from: (&str, u8), to: (&str, u8)) -> bool {
    if from.0 == to.0 || to.1 < from.1 {
        return true;
    }
    if to.1 > from.1 {
        return false;
    }
    // The runner's siblings may use the runner (its sink trait, its loop);
    // the runner uses none of them, and they do not use each other. The
    // random generator is a leaf under everything (it uses nothing).
    matches!(
        (from.0, to.0),
        ("sim" | "dataset" | "display" | "streams", "runner") | (_, "rng")
    )
}

/// The module path of a source file: `src/session/runner/live.rs` →
/// `["session", "runner", "live"]`.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    if parts.last().map(|s| s == "mod") == Some(true) {
        parts.pop();
    }
    parts
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a line without its `//` comment (a `//` inside a string is
/// rare in `crate::` lines; a doc line is all comment).
fn code_part(line: &str) -> &str {
    let t = line.trim_start();
    if t.starts_with("//") {
        return "";
    }
    match line.find("//") {
        Some(i) if !line[..i].contains('"') => &line[..i],
        _ => line,
    }
}

/// Every first segment after `crate::` in a piece of code, expanding
/// `crate::{a::x, b}` groups (which may span lines: `text` is the whole
/// statement).
fn crate_targets(text: &str) -> Vec<Vec<String>> {
    let mut out = vec![];
    let mut rest = text;
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + "crate::".len()..];
        if let Some(group) = after.strip_prefix('{') {
            // Split the group's top-level items.
            let mut depth = 0;
            let mut item = String::new();
            let mut end = group.len();
            for (k, c) in group.char_indices() {
                match c {
                    '{' => {
                        depth += 1;
                        item.push(c)
                    }
                    '}' if depth == 0 => {
                        end = k;
                        break;
                    }
                    '}' => {
                        depth -= 1;
                        item.push(c)
                    }
                    ',' if depth == 0 => {
                        out.push(path_segments(&item));
                        item.clear();
                    }
                    _ => item.push(c),
                }
            }
            out.push(path_segments(&item));
            rest = &group[end.min(group.len())..];
        } else {
            out.push(path_segments(after));
            rest = after;
        }
    }
    out.retain(|p| !p.is_empty());
    out
}

fn path_segments(s: &str) -> Vec<String> {
    let s = s.trim();
    let mut segs = vec![];
    let mut cur = String::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if c.is_alphanumeric() || c == '_' {
            cur.push(c);
        } else if c == ':' && chars.peek() == Some(&':') {
            chars.next();
            segs.push(std::mem::take(&mut cur));
        } else {
            break;
        }
    }
    if !cur.is_empty() {
        segs.push(cur);
    }
    segs
}

#[test]
fn no_module_uses_one_above_it() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = vec![];
    rust_files(&src, &mut files);
    files.sort();
    let mut violations = vec![];
    let mut seen = 0;
    for file in &files {
        let module = module_of(&src, file);
        let names: Vec<&str> = module.iter().map(String::as_str).collect();
        let Some(from) = unit_of(&names) else {
            continue;
        };
        let text = fs::read_to_string(file).unwrap();
        // Join continued `use` statements so a grouped import is one piece.
        let mut stmt = String::new();
        let mut stmt_line = 0;
        for (n, line) in text.lines().enumerate() {
            let code = code_part(line);
            if stmt.is_empty() {
                stmt_line = n + 1;
            }
            stmt.push_str(code);
            stmt.push(' ');
            let open = stmt.matches('{').count() > stmt.matches('}').count();
            if stmt.trim_start().starts_with("use ") && open && !code.contains(';') {
                continue;
            }
            for target in crate_targets(&stmt) {
                let t: Vec<&str> = target.iter().map(String::as_str).collect();
                let Some(to) = unit_of(&t) else { continue };
                seen += 1;
                if !allowed(from, to) {
                    violations.push(format!(
                        "{}:{}: `{}` (layer {}) uses crate::{} (`{}`, layer {})",
                        file.strip_prefix(&src).unwrap().display(),
                        stmt_line,
                        from.0,
                        from.1,
                        t.join("::"),
                        to.0,
                        to.1
                    ));
                }
            }
            stmt.clear();
        }
    }
    assert!(
        seen > 100,
        "the scan found only {seen} crate:: paths: it is not reading the sources"
    );
    assert!(
        violations.is_empty(),
        "uses against docs/architecture.md's layering:\n{}",
        violations.join("\n")
    );
}

#[test]
fn the_scanner_reads_grouped_imports_and_ignores_comments() {
    let t = crate_targets("use crate::{frames::Roi, session::{engine::View, store}};");
    let firsts: Vec<&str> = t.iter().map(|p| p[0].as_str()).collect();
    assert_eq!(firsts, ["frames", "session"]);
    assert_eq!(code_part("  // uses crate::tui here"), "");
    assert_eq!(
        code_part("let x = crate::cli::f(); // crate::tui"),
        "let x = crate::cli::f(); "
    );
    assert!(!allowed(("runner", 3), ("display", 3)));
    assert!(allowed(("display", 3), ("runner", 3)));
    assert!(!allowed(("display", 3), ("sim", 3)));
    assert!(allowed(("sim", 3), ("runner", 3)));
    assert!(!allowed(("session", 2), ("runner", 3)));
    assert!(!allowed(("frames", 0), ("protocol", 0)));
    assert!(allowed(("frames", 0), ("rng", 0)));
    assert!(!allowed(("rng", 0), ("frames", 0)));
    assert!(allowed(("tui", 4), ("session", 2)));
}
