//! `smg suitability` (issue 20) on the phantom and on the real recordings
//! in `../shared/data/ultrasound/`: poor texture reads as poor (too few
//! features), a rich texture with a clear motion as good, a motion too
//! small as poor for the motion, and the real gastrocnemius clips, whose
//! tissue does move, as suitable. The last line is always
//! `verdict=... reason="..."`. Where the recordings are absent the real
//! part says SKIPPED (and fails under SMG_REQUIRE_ALL=1).

mod support;

use std::process::Command;

/// Runs `smg suitability ARGS`; (figures line, verdict line).
fn suitability(args: &[&str]) -> (String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .arg("suitability")
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{args:?}: {}{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().collect();
    let last = lines.last().expect("output").to_string();
    let figures = lines
        .iter()
        .find(|l| l.starts_with("frames="))
        .expect("a figures line")
        .to_string();
    eprintln!("{args:?}:\n  {figures}\n  {last}");
    (figures, last)
}

fn figure(line: &str, key: &str) -> f64 {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key} in {line}"))
        .parse()
        .unwrap()
}

#[test]
fn phantom_poor_texture_is_poor_rich_texture_with_motion_is_good() {
    // 300 frames are the default script's calibration holds: neutral, up,
    // down, the motion made a few times. At the paper's 512x512 (at
    // 256x256 the phantom gives 14 points, marginal).
    let (f, v) = suitability(&["synthetic:frames=300"]);
    assert_eq!(v, "verdict=good reason=\"\"", "{f}");
    assert!(figure(&f, "trackable") >= 10.0, "{f}");
    assert!(figure(&f, "snr") > 30.0, "{f}");

    let (f, v) = suitability(&["synthetic:frames=300,flat=0.97"]);
    assert_eq!(
        v, "verdict=poor reason=\"too few features: move the probe\"",
        "{f}"
    );

    // Under about a pixel the mapping cannot be calibrated (the study in
    // tracking::suitability_study: no trial could be run on any placement
    // whose amplitude read under 1.2 px on a rich texture).
    let (f, v) = suitability(&["synthetic:frames=300,amp=0.5"]);
    assert_eq!(
        v,
        "verdict=poor reason=\"motion too small: ask for a larger motion or move along the muscle\"",
        "{f}"
    );
    assert!(figure(&f, "amplitude_px") < 1.2, "{f}");

    let (f, v) = suitability(&["synthetic:frames=300,dof=2"]);
    assert!(figure(&f, "separability") > 0.35, "{f}");
    assert_eq!(v, "verdict=good reason=\"\"", "{f}");
}

#[test]
fn real_recordings_whose_tissue_moves_read_as_suitable() {
    let Some(dir) =
        support::ultrasound_dir_or_skip("real_recordings_whose_tissue_moves_read_as_suitable")
    else {
        return;
    };
    for clip in [
        "drazan2019_mg_isometric_max_01_push_01.mp4",
        "drazan2019_mg_passive_ROM_01_push_01.mp4",
    ] {
        let src = format!("video:{}", dir.join(clip).display());
        let (f, v) = suitability(&[&src, "--roi", "210,43,727,578", "--size", "256x256"]);
        assert!(
            v.starts_with("verdict=good") || v.starts_with("verdict=marginal"),
            "{clip}: {f}\n{v}"
        );
        assert!(figure(&f, "amplitude_px") > 5.0, "{clip}: {f}");
        assert!(figure(&f, "trackable") >= 8.0, "{clip}: {f}");
    }
}

#[test]
fn a_bad_source_is_one_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args(["suitability", "video:/nonexistent/clip.mp4"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/clip.mp4"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
