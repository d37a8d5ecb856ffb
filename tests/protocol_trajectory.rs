//! Target trajectories of the shipped protocols: values stay on screen,
//! segments tile the trial, the same seed gives the same trajectory and a
//! different seed a different rapid-transition sequence, and the target
//! moves continuously (no jumps) in 1-D and 2-D.

use std::path::Path;

use proptest::prelude::*;
use smg::protocol::{Protocol, SegmentKind, Trajectory1d};

fn load(name: &str) -> Protocol {
    Protocol::from_file(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("protocols")
            .join(name),
    )
    .unwrap()
}

fn paper() -> Protocol {
    load("paper.toml")
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

/// Samples `f` over `[a, b)` every `dt`.
fn samples(t: &Trajectory1d, a: f64, b: f64, dt: f64) -> Vec<f64> {
    let n = ((b - a) / dt).round() as usize;
    (0..n).map(|i| t.target_1d(a + i as f64 * dt)).collect()
}

/// The levels the target holds during `[a, b)`, in order, found where two
/// consecutive samples are equal.
fn plateaus(t: &Trajectory1d, a: f64, b: f64) -> Vec<f64> {
    let s = samples(t, a, b, 0.01);
    let mut out: Vec<f64> = Vec::new();
    for w in s.windows(2) {
        if w[0] == w[1] && out.last().is_none_or(|l| !close(*l, w[0])) {
            out.push(w[0]);
        }
    }
    out
}

#[test]
fn paper_stair_moves_then_holds_each_level() {
    let t = paper().trajectory_1d(0);
    // Six 5 s steps, 1.5 s ease each: step 0 holds the first level.
    assert!(close(t.target_1d(0.0), 0.5));
    assert!(close(t.target_1d(4.9), 0.5));
    // Mid-ease from 0.5 to 0.2 is exactly half way (cosine ease).
    assert!(close(t.target_1d(5.75), 0.35));
    assert!(close(t.target_1d(6.5), 0.2));
    assert!(close(t.target_1d(9.9), 0.2));
    assert!(close(t.target_1d(12.0), 0.8));
    assert_eq!(
        plateaus(&t, 0.0, 30.0),
        vec![0.5, 0.2, 0.8, 0.35, 0.65, 0.5]
    );
}

#[test]
fn paper_sines_have_their_periods_and_amplitudes() {
    let t = paper().trajectory_1d(0);
    // Slow sine, period 10 s: a quarter period in, at center + amplitude.
    assert!(close(t.target_1d(32.5), 0.85));
    assert!(close(t.target_1d(37.5), 0.15));
    assert!(close(t.target_1d(40.0), 0.5));
    // Fast sine, period 3 s.
    assert!(close(t.target_1d(60.75), 0.85));
    assert!(close(t.target_1d(62.25), 0.15));
}

#[test]
fn rapid_segment_holds_random_levels_at_least_min_jump_apart() {
    let p = paper();
    let seg = p.one_dof().segments.last().unwrap().clone();
    let SegmentKind::Rapid {
        min,
        max,
        min_jump,
        dwell_max_s,
        move_s,
        ..
    } = seg.kind
    else {
        panic!("last paper segment is rapid");
    };
    for seed in 0..20 {
        let t = p.trajectory_1d(seed);
        let levels = plateaus(&t, seg.start_s, seg.end_s);
        // 30 s of dwells of at most 2 s plus 0.3 s moves.
        let at_least = (seg.duration_s() / (dwell_max_s + move_s)).floor() as usize;
        assert!(
            levels.len() >= at_least,
            "seed {seed}: {} levels",
            levels.len()
        );
        for w in levels.windows(2) {
            assert!((w[1] - w[0]).abs() >= min_jump - 1e-9, "seed {seed}: {w:?}");
        }
        // The first plateau is where the fast sine left the target.
        assert!(close(levels[0], 0.5), "seed {seed}: {}", levels[0]);
        for l in &levels[1..] {
            assert!((min..=max).contains(l), "seed {seed}: {l}");
        }
    }
}

#[test]
fn the_seed_affects_only_the_rapid_segment() {
    let p = paper();
    let (a, b) = (p.trajectory_1d(1), p.trajectory_1d(2));
    let rapid_start = p.one_dof().segments[3].start_s;
    assert_eq!(
        samples(&a, 0.0, rapid_start, 0.05),
        samples(&b, 0.0, rapid_start, 0.05)
    );
    assert_ne!(
        samples(&a, rapid_start, 120.0, 0.05),
        samples(&b, rapid_start, 120.0, 0.05)
    );
    assert_eq!(a.seed(), 1);
}

#[test]
fn outside_the_trial_the_target_holds_and_no_segment_applies() {
    let t = paper().trajectory_1d(3);
    assert_eq!(t.target_1d(-5.0), t.target_1d(0.0));
    assert_eq!(t.target_1d(500.0), t.target_1d(120.0));
    assert!(t.segment_at(-0.001).is_none());
    assert!(t.segment_at(120.001).is_none());
    assert_eq!(t.segment_at(120.0).unwrap().id, "rapid");
    assert_eq!(
        t.segment_at(30.0).unwrap().id,
        "slow_sine",
        "segments are [start, end)"
    );
    assert_eq!(t.target_1d(f64::NAN), t.target_1d(0.0));
}

#[test]
fn segments_tile_every_shipped_trial() {
    for name in ["paper.toml", "quick.toml"] {
        let p = load(name);
        let segs = &p.one_dof().segments;
        assert_eq!(segs[0].start_s, 0.0, "{name}");
        assert_eq!(
            segs.last().unwrap().end_s,
            p.one_dof().trial_length_s,
            "{name}"
        );
        for w in segs.windows(2) {
            assert_eq!(w[0].end_s, w[1].start_s, "{name}");
        }
    }
}

#[test]
fn letter_u_goes_down_across_and_up_at_its_speed() {
    let p = paper();
    let u = p
        .two_dof()
        .unwrap()
        .tasks
        .iter()
        .find(|t| t.id == "letter_u")
        .unwrap()
        .clone();
    // margin 0.2: U from (0.2, 0.2) down to (0.2, 0.8), across, up to (0.8, 0.2).
    let at = |t: f64| u.target_2d(t);
    let near = |a: (f64, f64), b: (f64, f64)| close(a.0, b.0) && close(a.1, b.1);
    assert!(near(at(0.0), (0.2, 0.2)));
    assert!(
        near(at(2.9), (0.2, 0.2)),
        "holds the start for hold_start_s"
    );
    let leg = 0.6 / u.speed;
    assert!(near(at(3.0 + leg), (0.2, 0.8)));
    assert!(near(at(3.0 + leg * 1.5), (0.5, 0.8)));
    assert!(near(at(3.0 + leg * 2.0), (0.8, 0.8)));
    assert!(near(at(3.0 + leg * 3.0), (0.8, 0.2)));
    assert!(near(at(1e6), (0.8, 0.2)));
    assert!(close(u.duration_s(), 3.0 + 3.0 * leg + 1.0));
}

#[test]
fn workspace_traversal_goes_out_to_the_edges_and_back_to_neutral() {
    let p = paper();
    let w = p
        .two_dof()
        .unwrap()
        .tasks
        .iter()
        .find(|t| t.id == "workspace")
        .unwrap()
        .clone();
    let dt = 0.01;
    let n = (w.duration_s() / dt) as usize + 2;
    let pts: Vec<(f64, f64)> = (0..n).map(|i| w.target_2d(i as f64 * dt)).collect();
    // Neutral is the bottom-left corner (x = 0 at neutral, y = 1 at neutral).
    assert_eq!(pts[0], (0.0, 1.0));
    assert_eq!(*pts.last().unwrap(), (0.0, 1.0), "ends back at neutral");
    let reached = |x: f64, y: f64| {
        pts.iter()
            .any(|p| (p.0 - x).abs() < 0.01 && (p.1 - y).abs() < 0.01)
    };
    assert!(reached(1.0, 1.0), "rightmost");
    assert!(reached(0.0, 0.0), "topmost");
    assert!(reached(1.0, 0.0), "the far corner at 45 degrees");
    // Back at neutral once per direction (five directions in paper.toml).
    let at_neutral = |p: &(f64, f64)| p.0.hypot(p.1 - 1.0) < 0.005;
    let returns = pts
        .windows(2)
        .filter(|w| !at_neutral(&w[0]) && at_neutral(&w[1]))
        .count();
    assert_eq!(returns, 5);
}

/// The fastest the target can move (screens per second) by design: the
/// cosine ease of a move of `move_s` peaks at π/2 times the mean speed.
fn max_speed(p: &Protocol) -> f64 {
    use std::f64::consts::PI;
    p.one_dof()
        .segments
        .iter()
        .map(|s| match s.kind {
            SegmentKind::Stair { move_s, .. } => PI / 2.0 / move_s,
            SegmentKind::Sine {
                amplitude,
                period_s,
                ..
            } => 2.0 * PI * amplitude / period_s,
            SegmentKind::Rapid {
                min, max, move_s, ..
            } => PI / 2.0 * (max - min) / move_s,
        })
        .fold(0.0, f64::max)
}

fn any_protocol() -> impl Strategy<Value = Protocol> {
    prop_oneof![Just(load("paper.toml")), Just(load("quick.toml"))]
}

proptest! {
    #[test]
    fn target_1d_stays_on_screen(p in any_protocol(), seed in any::<u64>(), u in -0.1f64..1.1) {
        let t = p.trajectory_1d(seed);
        let v = t.target_1d(u * t.length_s());
        prop_assert!((0.0..=1.0).contains(&v), "{v}");
    }

    #[test]
    fn every_time_in_the_trial_has_exactly_its_segment(p in any_protocol(), u in 0.0f64..=1.0) {
        let t = p.trajectory_1d(0);
        let time = u * t.length_s();
        let seg = t.segment_at(time).unwrap();
        prop_assert!(seg.start_s <= time && time <= seg.end_s);
        let containing = t.segments().iter().filter(|s| s.start_s <= time && time < s.end_s).count();
        prop_assert!(containing == 1 || time == t.length_s());
    }

    #[test]
    fn same_seed_same_trajectory(p in any_protocol(), seed in any::<u64>()) {
        let (a, b) = (p.trajectory_1d(seed), p.trajectory_1d(seed));
        prop_assert_eq!(&a, &b);
        let len = a.length_s();
        prop_assert_eq!(samples(&a, 0.0, len, 0.037), samples(&b, 0.0, len, 0.037));
    }

    #[test]
    fn different_seed_different_rapid_sequence(p in any_protocol(), s1 in any::<u64>(), s2 in any::<u64>()) {
        prop_assume!(s1 != s2);
        let seg = p.one_dof().segments.iter().find(|s| s.kind.name() == "rapid").unwrap().clone();
        let a = samples(&p.trajectory_1d(s1), seg.start_s, seg.end_s, 0.05);
        let b = samples(&p.trajectory_1d(s2), seg.start_s, seg.end_s, 0.05);
        prop_assert_ne!(a, b);
    }

    /// No jumps anywhere, segment boundaries included: over a millisecond the
    /// target moves no further than its fastest designed speed allows.
    #[test]
    fn target_1d_is_continuous(p in any_protocol(), seed in any::<u64>(), u in 0.0f64..1.0) {
        let t = p.trajectory_1d(seed);
        let time = u * t.length_s();
        let dt = 1e-3;
        let d = (t.target_1d(time + dt) - t.target_1d(time)).abs();
        prop_assert!(d <= max_speed(&p) * dt + 1e-12, "jump of {d} at {time} s");
    }

    #[test]
    fn boundaries_between_segments_do_not_jump(p in any_protocol(), seed in any::<u64>()) {
        let t = p.trajectory_1d(seed);
        for s in &t.segments()[1..] {
            let before = t.target_1d(s.start_s - 1e-7);
            let after = t.target_1d(s.start_s);
            prop_assert!((before - after).abs() < 1e-5, "{} at {} s: {before} -> {after}", s.id, s.start_s);
        }
    }

    #[test]
    fn target_2d_is_on_screen_and_moves_at_most_at_its_speed(p in any_protocol(), u in 0.0f64..1.0, task in 0usize..2) {
        let two = p.two_dof().unwrap();
        let task = &two.tasks[task % two.tasks.len()];
        let time = u * (task.duration_s() + 2.0) - 1.0;
        let dt = 0.01;
        let (x0, y0) = task.target_2d(time);
        let (x1, y1) = task.target_2d(time + dt);
        prop_assert!((0.0..=1.0).contains(&x0) && (0.0..=1.0).contains(&y0));
        let step = (x1 - x0).hypot(y1 - y0);
        prop_assert!(step <= task.speed * dt + 1e-12, "{step}");
    }
}
