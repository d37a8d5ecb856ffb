//! Every fixture in `tests/protocols/invalid/` (the shipped
//! `protocols/quick.toml` with one patch, `NAME.patch`) is rejected with the
//! error its sibling `NAME.expected` names (a substring including `:LINE:`),
//! and never with a panic; `check` reports them one line each and returns
//! false.

use std::path::{Path, PathBuf};

use smg::protocol::{check, ErrorKind, Protocol, ProtocolError};

mod support;

/// The fixtures, written out (kept while the returned guard lives).
fn invalid_scripts() -> (support::TempDir, Vec<PathBuf>) {
    support::invalid_protocols()
}

/// Loads a script, turning a panic into a test failure that names the file.
fn load(path: &Path) -> Result<Protocol, ProtocolError> {
    match std::panic::catch_unwind(|| Protocol::from_file(path)) {
        Ok(r) => r,
        Err(_) => panic!("{} made the parser panic", path.display()),
    }
}

#[test]
fn every_invalid_script_gives_its_expected_error_with_a_line_number() {
    let (_dir, scripts) = invalid_scripts();
    assert!(
        scripts.len() >= 10,
        "only {} invalid scripts",
        scripts.len()
    );
    let mut failures = Vec::new();
    for path in &scripts {
        let expected_path = path.with_extension("expected");
        let expected = match std::fs::read_to_string(&expected_path) {
            Ok(s) => s.trim_end_matches('\n').to_string(),
            Err(_) => {
                failures.push(format!("{}: no .expected file", path.display()));
                continue;
            }
        };
        assert!(
            expected.contains(':')
                && expected
                    .split(':')
                    .nth(1)
                    .is_some_and(|l| l.parse::<usize>().is_ok()),
            "{}: the expected text must start with :LINE:",
            expected_path.display()
        );
        match load(path) {
            Ok(_) => failures.push(format!("{}: accepted, expected {expected}", path.display())),
            Err(e) => {
                let msg = e.to_string();
                if !msg.contains(&expected) {
                    failures.push(format!(
                        "{}:\n   got: {msg}\n  want: {expected}",
                        path.display()
                    ));
                }
                // One line, starting with the file name and a position.
                assert!(!msg.contains('\n'), "{msg}");
                let prefix = format!("{}:", path.display());
                assert!(msg.starts_with(&prefix), "{msg}");
                assert!(
                    e.position().is_some_and(|p| p.line >= 1 && p.column >= 1),
                    "{msg}"
                );
            }
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn check_reports_each_invalid_script_on_one_line_and_fails() {
    let (_dir, scripts) = invalid_scripts();
    let mut out = Vec::new();
    assert!(!check(&scripts, &mut out));
    let out = String::from_utf8(out).unwrap();
    assert_eq!(out.lines().count(), scripts.len(), "{out}");
    assert!(!out.contains(": ok"), "{out}");
}

#[test]
fn check_fails_when_any_one_of_several_is_invalid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (dir, _) = invalid_scripts();
    let paths = vec![
        root.join("protocols/quick.toml"),
        dir.path().join("zero_trial_length.toml"),
        root.join("protocols/paper.toml"),
    ];
    let mut out = Vec::new();
    assert!(!check(&paths, &mut out));
    let out = String::from_utf8(out).unwrap();
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].ends_with("quick.toml: ok"));
    assert!(lines[1].contains("zero_trial_length.toml:") && lines[1].contains("trial_length_s"));
    assert!(lines[2].ends_with("paper.toml: ok"));
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let (dir, _) = invalid_scripts();
    let path = dir.path().join("does_not_exist.toml");
    let e = Protocol::from_file(&path).unwrap_err();
    assert!(matches!(e, ProtocolError::Io { .. }));
    assert!(e.to_string().starts_with(&path.display().to_string()));
    let mut out = Vec::new();
    assert!(!check(&[path], &mut out));
}

#[test]
fn errors_say_which_stage_rejected_the_script() {
    let (dir, _) = invalid_scripts();
    let kind = |name: &str| load(&dir.path().join(name)).unwrap_err().kind();
    assert_eq!(kind("syntax_error.toml"), Some(ErrorKind::Syntax));
    assert_eq!(kind("unknown_key.toml"), Some(ErrorKind::Schema));
    assert_eq!(kind("wrong_type.toml"), Some(ErrorKind::Schema));
    assert_eq!(
        kind("duplicate_placement_id.toml"),
        Some(ErrorKind::Semantic)
    );
    assert_eq!(kind("overlapping_segments.toml"), Some(ErrorKind::Semantic));
}

#[test]
fn a_patch_applies_to_the_shipped_script_and_a_stale_one_is_named() {
    let quick = "a = 1\nb = 2\nc = 3\nd = 4\n";
    let patch = "breaks b\n--- q\n+++ q\n@@ -1,3 +1,3 @@\n a = 1\n-b = 2\n+b = \"two\"\n c = 3\n";
    assert_eq!(
        support::patch::apply(quick, patch).unwrap(),
        "a = 1\nb = \"two\"\nc = 3\nd = 4\n"
    );
    // Lines moved by an edit above the hunk still match.
    let moved = format!("# new\n{quick}");
    assert!(support::patch::apply(&moved, patch)
        .unwrap()
        .contains("b = \"two\""));
    // A script whose hunk lines changed is named, not silently patched.
    let err = support::patch::apply("a = 1\nb = 5\nc = 3\n", patch).unwrap_err();
    assert!(err.contains("hunk 1"), "{err}");
}

/// Issue #21 item 8: a file over the size limit is refused before it is
/// read, a device that never ends (`/dev/zero`) included.
#[test]
fn an_oversized_script_is_refused_before_it_is_read() {
    let big = Path::new(env!("CARGO_TARGET_TMPDIR")).join("oversized_protocol.toml");
    let mut text = String::from("# padding\n");
    while text.len() as u64 <= smg::protocol::MAX_PROTOCOL_BYTES {
        text.push_str("# ........................................................\n");
    }
    std::fs::write(&big, &text).unwrap();
    for path in [big.as_path(), Path::new("/dev/zero")] {
        let e = load(path).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ProtocolError::Io { .. }), "{msg}");
        assert!(
            msg.contains("1048576 bytes") && msg.contains(&path.display().to_string()),
            "{msg}"
        );
    }
}
