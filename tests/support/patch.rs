//! The invalid protocol fixtures are the shipped `protocols/quick.toml`
//! plus one unified diff each (`tests/protocols/invalid/NAME.patch`, a line
//! of description, then hunks), so each says exactly what it breaks and
//! follows the shipped script as it changes. [`apply`] applies one: each
//! hunk's old side (context and removed lines) must be found in the text,
//! the nearest match to the line the hunk names wins; a hunk that no
//! longer matches is an error naming it.

/// `text` with `patch`'s hunks applied, or why a hunk did not apply.
pub fn apply(text: &str, patch: &str) -> Result<String, String> {
    let mut lines: Vec<String> = text.split('\n').map(str::to_string).collect();
    let mut hunks: Vec<(usize, Vec<String>, Vec<String>)> = vec![];
    for l in patch.lines() {
        if let Some(h) = l.strip_prefix("@@ -") {
            let start: usize = h
                .split([',', ' '])
                .next()
                .and_then(|n| n.parse().ok())
                .ok_or_else(|| format!("bad hunk header {l:?}"))?;
            hunks.push((start, vec![], vec![]));
            continue;
        }
        let Some((_, old, new)) = hunks.last_mut() else {
            continue; // description and file headers
        };
        if let Some(c) = l.strip_prefix(' ') {
            old.push(c.to_string());
            new.push(c.to_string());
        } else if l.is_empty() {
            old.push(String::new());
            new.push(String::new());
        } else if let Some(r) = l.strip_prefix('-') {
            old.push(r.to_string());
        } else if let Some(a) = l.strip_prefix('+') {
            new.push(a.to_string());
        } else if !l.starts_with('\\') {
            return Err(format!("bad patch line {l:?}"));
        }
    }
    if hunks.is_empty() {
        return Err("the patch has no hunk".into());
    }
    // Apply from the last hunk up, so earlier line numbers stay valid.
    hunks.sort_by_key(|h| h.0);
    for (n, (start, old, new)) in hunks.iter().enumerate().rev() {
        let want = start.saturating_sub(1);
        let at = (0..=lines.len().saturating_sub(old.len()))
            .filter(|&i| lines[i..i + old.len()] == old[..])
            .min_by_key(|&i| i.abs_diff(want))
            .ok_or_else(|| {
                format!(
                    "hunk {} (line {start}) no longer matches the shipped script",
                    n + 1
                )
            })?;
        lines.splice(at..at + old.len(), new.iter().cloned());
    }
    Ok(lines.join("\n"))
}
