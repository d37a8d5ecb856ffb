//! `smg track` on a real B-mode recording from `../shared/data/ultrasound/`
//! (medial gastrocnemius, isometric maximal contraction; see that folder's
//! README for provenance). The recordings are not in the repository: where
//! the folder is absent, as in a user's own clone, the test says SKIPPED on
//! stderr and passes. Set SMG_ULTRASOUND_DATA to point elsewhere.

mod support;

use std::process::Command;

#[test]
fn isometric_contraction_rises_and_falls_back() {
    let Some(dir) = support::ultrasound_dir_or_skip("isometric_contraction_rises_and_falls_back")
    else {
        return;
    };
    let clip = dir.join("drazan2019_mg_isometric_max_01_push_01.mp4");
    let out_csv = std::env::temp_dir().join(format!("smg-real-{}.csv", std::process::id()));
    let _ = std::fs::remove_file(&out_csv);
    // Neutral at rest (frame 0), up on the contraction plateau (frame 60),
    // down = neutral: the cursor is 1 (bottom) at rest and rises to 0 (top)
    // as the muscle contracts.
    let out = Command::new(env!("CARGO_BIN_EXE_smg"))
        .args([
            "track",
            &format!("video:{}", clip.display()),
            "--roi",
            "210,43,727,578",
            "--tracker",
            "paper",
        ])
        .args([
            "--neutral",
            "0",
            "--up",
            "60",
            "--down",
            "0",
            "--out",
            out_csv.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("frames=197 "));
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let rows: Vec<(u64, f64, usize)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
            )
        })
        .collect();
    assert_eq!(rows.len(), 197, "every frame tracked");
    // Points were found and kept through the whole clip.
    let min_ok = rows.iter().map(|r| r.2).min().unwrap();
    assert!(min_ok >= 8, "only {min_ok} points left at some frame");
    let mean = |a: u64, b: u64| {
        let s: Vec<f64> = rows
            .iter()
            .filter(|r| r.0 >= a && r.0 < b)
            .map(|r| r.1)
            .collect();
        s.iter().sum::<f64>() / s.len() as f64
    };
    let rest = mean(0, 3);
    let plateau = mean(40, 130);
    let after = mean(165, 197);
    eprintln!("real isometric clip, paper tracker: rest {rest:.3}, plateau {plateau:.3}, after relaxation {after:.3}");
    assert!(rest > 0.95, "rest {rest}");
    assert!(
        plateau < 0.15,
        "the signal did not rise during the contraction: {plateau}"
    );
    assert!(
        after > 0.6,
        "the signal did not fall back after relaxation: {after}"
    );
    // It rises monotonically-ish from rest into the plateau.
    assert!(mean(5, 15) < rest && mean(15, 30) < mean(5, 15));
    std::fs::remove_file(&out_csv).unwrap();
}

#[test]
fn points_are_found_inside_the_muscle_of_the_scanner_image() {
    let Some(dir) =
        support::ultrasound_dir_or_skip("points_are_found_inside_the_muscle_of_the_scanner_image")
    else {
        return;
    };
    use smg::frames::{open_working, FrameSource, Roi, SourceEvent, SourceUri};
    let clip = dir.join("drazan2019_mg_isometric_max_01_push_01.mp4");
    let uri = SourceUri::parse(&format!("video:{}", clip.display())).unwrap();
    let roi = Roi::parse("210,43,727,578").unwrap();
    let mut src = open_working(&uri, Some(roi), 512, 512).unwrap();
    let SourceEvent::Frame(f) = src.next_event() else {
        panic!("no first frame")
    };
    let sel =
        smg::tracking::select::select_points(&f.image, 512, 512, &Default::default()).unwrap();
    assert!(sel.points.len() >= 8, "{} points", sel.points.len());
    // All inside the central 60 % of the B-mode region (border removal).
    for p in &sel.points {
        assert!(
            p.x >= 102.4 && p.x <= 409.6 && p.y >= 102.4 && p.y <= 409.6,
            "{p:?}"
        );
    }
}
