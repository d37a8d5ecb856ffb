//! The `synthetic` source: the phantom (`phantom`) driven by a pose script, a
//! function of simulated time, at a fixed frame rate.
//!
//! The default script is what `smg track synthetic` tracks: a calibration
//! sequence (neutral, up, down, and for 2-DOF right, each held for 2 s with
//! human-like transitions of a few hundred ms) followed by moves and holds
//! and sine sweeps drawn from the seed. `default_calibration_frames` says
//! which frames show which pose. Time is simulated: frame `i` is at `i / fps`
//! seconds, however fast it is rendered.

use std::sync::Arc;

use super::phantom::{Conditions, Phantom, PhantomParams, Pose};
use crate::rng::Rng;

/// `synthetic:k=v,...` parameters, with defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticParams {
    pub seed: u64,
    pub fps: f64,
    /// Frames before the source ends.
    pub frames: u64,
    pub width: usize,
    pub height: usize,
    /// Tissue displacement at a full pose, px.
    pub amp: f64,
    /// Per-frame noise, grey levels (standard deviation).
    pub noise: f64,
    /// 1 or 2: the default script moves `q` too when 2.
    pub dof: u8,
    /// Scanner-like conditions (`decorr`, `oop`, `gain`, `clutter`, `motion`), all off
    /// by default; see `phantom::Conditions`.
    pub conditions: Conditions,
    /// 2-DOF coupling of the right pose to the up pose's field, 0 to 1
    /// (`phantom::PhantomParams::coupling`); 0 by default.
    pub coupling: f64,
}

impl Default for SyntheticParams {
    fn default() -> Self {
        Self {
            seed: 1,
            fps: 30.0,
            frames: 1800,
            width: 512,
            height: 512,
            amp: 24.0,
            noise: 6.0,
            dof: 1,
            conditions: Conditions::default(),
            coupling: 0.0,
        }
    }
}

impl SyntheticParams {
    /// Parses `k=v,k=v` (empty for the defaults).
    pub fn parse(query: &str) -> Result<Self, String> {
        let mut p = Self::default();
        for kv in query.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| format!("expected key=value, got {kv:?}"))?;
            let bad = |what: &str| format!("{k}={v:?}: expected {what}");
            match k {
                "seed" => p.seed = v.parse().map_err(|_| bad("a whole number"))?,
                "fps" => {
                    p.fps = v
                        .parse()
                        .ok()
                        .filter(|f: &f64| *f > 0.0 && f.is_finite())
                        .ok_or_else(|| bad("a positive number"))?
                }
                "frames" => p.frames = v.parse().map_err(|_| bad("a whole number"))?,
                "size" => {
                    let (w, h) = v
                        .split_once('x')
                        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                        .filter(|(w, h): &(usize, usize)| {
                            (32..=4096).contains(w) && (32..=4096).contains(h)
                        })
                        .ok_or_else(|| bad("WxH, each from 32 to 4096"))?;
                    (p.width, p.height) = (w, h);
                }
                "amp" => {
                    p.amp = v
                        .parse()
                        .ok()
                        .filter(|a: &f64| (0.0..=200.0).contains(a))
                        .ok_or_else(|| bad("px from 0 to 200"))?
                }
                "noise" => {
                    p.noise = v
                        .parse()
                        .ok()
                        .filter(|a: &f64| (0.0..=100.0).contains(a))
                        .ok_or_else(|| bad("grey levels from 0 to 100"))?
                }
                "dof" => {
                    p.dof = v
                        .parse()
                        .ok()
                        .filter(|d| *d == 1 || *d == 2)
                        .ok_or_else(|| bad("1 or 2"))?
                }
                "decorr" | "oop" | "gain" | "motion" | "flat" => {
                    let x = v
                        .parse()
                        .ok()
                        .filter(|a: &f64| (0.0..=1.0).contains(a))
                        .ok_or_else(|| bad("a fraction from 0 to 1"))?;
                    match k {
                        "decorr" => p.conditions.decorr = x,
                        "oop" => p.conditions.oop = x,
                        "motion" => p.conditions.motion = x,
                        "flat" => p.conditions.flat = x,
                        _ => p.conditions.gain = x,
                    }
                }
                "clutter" => {
                    p.conditions.clutter = v
                        .parse()
                        .ok()
                        .filter(|a: &f64| (0.0..=100.0).contains(a))
                        .ok_or_else(|| bad("grey levels from 0 to 100"))?
                }
                "coupling" => {
                    p.coupling = v
                        .parse()
                        .ok()
                        .filter(|a: &f64| (0.0..=1.0).contains(a))
                        .ok_or_else(|| bad("a fraction from 0 to 1"))?
                }
                _ => {
                    return Err(format!(
                        "unknown parameter {k:?}; known: seed, fps, frames, size, amp, noise, \
                         dof, decorr, oop, gain, clutter, motion, flat, coupling"
                    ))
                }
            }
        }
        Ok(p)
    }

    /// The canonical `k=v,...` form, every parameter spelled out, as logged
    /// (the scanner-like conditions only when one is on, so that the plain
    /// phantom's query reads as it always has).
    pub fn to_query(&self) -> String {
        let c = &self.conditions;
        let extra = if c.any() {
            let flat = if c.flat > 0.0 {
                format!(",flat={}", c.flat)
            } else {
                String::new()
            };
            format!(
                ",decorr={},oop={},gain={},clutter={},motion={}{flat}",
                c.decorr, c.oop, c.gain, c.clutter, c.motion
            )
        } else {
            String::new()
        };
        let base = format!(
            "seed={},fps={},frames={},size={}x{},amp={},noise={},dof={}",
            self.seed,
            self.fps,
            self.frames,
            self.width,
            self.height,
            self.amp,
            self.noise,
            self.dof
        );
        // Coupling only when on, for the same reason.
        let coupling = if self.coupling != 0.0 {
            format!(",coupling={}", self.coupling)
        } else {
            String::new()
        };
        base + &extra + &coupling
    }

    pub fn phantom_params(&self) -> PhantomParams {
        PhantomParams {
            width: self.width,
            height: self.height,
            seed: self.seed,
            amp_px: self.amp,
            noise: self.noise,
            conditions: self.conditions,
            coupling: self.coupling,
        }
    }
}

/// A pose as a function of simulated time, s.
pub type PoseFn = Arc<dyn Fn(f64) -> Pose + Send + Sync>;

/// Smooth step from 0 to 1 over [0, 1] (minimum-jerk profile: a person's
/// point-to-point movement).
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// Piecewise holds with smooth transitions: at `t_k` the pose starts moving
/// to `pose_k`, arriving `move_s` later.
#[derive(Debug, Clone)]
pub struct HoldScript {
    pub start: Pose,
    /// (time it starts moving, duration of the move, target)
    pub moves: Vec<(f64, f64, Pose)>,
}

impl HoldScript {
    pub fn at(&self, t: f64) -> Pose {
        let mut from = self.start;
        for &(t0, dur, to) in &self.moves {
            if t < t0 {
                return from;
            }
            if t < t0 + dur {
                let s = min_jerk((t - t0) / dur);
                return Pose {
                    p: from.p + (to.p - from.p) * s,
                    q: from.q + (to.q - from.q) * s,
                };
            }
            from = to;
        }
        from
    }
}

/// When the default script holds each calibration pose: (neutral, up, down,
/// right), s. Each hold lasts 2 s and starts with a 0.3 s move.
pub const CALIBRATION_HOLDS_S: [f64; 4] = [0.0, 2.0, 4.0, 8.0];
/// Seconds after which the default script's free motion begins.
pub const FREE_MOTION_START_S: f64 = 10.0;

/// The frames (at `fps`) in the middle of each calibration hold of the
/// default script: (neutral, up, down, right).
pub fn default_calibration_frames(fps: f64) -> [u64; 4] {
    CALIBRATION_HOLDS_S.map(|t| ((t + 1.0) * fps).round() as u64)
}

/// The default script: calibration holds, then moves and holds and sine
/// sweeps, all within the calibrated range, drawn from `seed`.
///
/// 1-DOF: neutral p=0, up p=-1, down p=+1; free motion in [-1, 1].
/// 2-DOF: neutral (0,0), up p=-1, right q=+1; free motion in p in [-1, 0]
/// and q in [0, 1] (the workspace between neutral, up and right).
pub fn default_script(seed: u64, dof: u8, duration_s: f64) -> PoseFn {
    let neutral = Pose::default();
    let up = Pose { p: -1.0, q: 0.0 };
    let down = Pose { p: 1.0, q: 0.0 };
    let right = Pose { p: 0.0, q: 1.0 };
    let mv = 0.3;
    let [_, t_up, t_down, t_right] = CALIBRATION_HOLDS_S;
    let mut moves = vec![
        (t_up, mv, up),
        (t_down, mv, down),
        (t_down + 2.0, mv, neutral),
    ];
    if dof == 2 {
        moves.push((t_right, mv, right));
        moves.push((t_right + 2.0 - mv, mv, neutral));
    }
    let calib = HoldScript {
        start: neutral,
        moves,
    };
    let mut rng = Rng::new(seed ^ 0x005E_ED0F_5C21);
    // Free motion: alternating blocks of move-and-hold and sine sweeps.
    let mut holds = vec![];
    let mut sines = vec![];
    let mut t = FREE_MOTION_START_S;
    let (prange, qrange) = if dof == 2 {
        ((-1.0, 0.0), (0.0, 1.0))
    } else {
        ((-1.0, 1.0), (0.0, 0.0))
    };
    let mut last = neutral;
    let draw = |rng: &mut Rng, (lo, hi): (f64, f64)| lo + (hi - lo) * rng.uniform();
    while t < duration_s + 10.0 {
        // 8 s of moves and holds: moves of 0.2–0.9 s, holds of 0.3–1.2 s.
        let block_end = t + 8.0;
        while t < block_end {
            let to = Pose {
                p: draw(&mut rng, prange),
                q: draw(&mut rng, qrange),
            };
            // Longer moves take longer, as a person's do (a few hundred ms).
            let dist = (to.p - last.p).abs().max((to.q - last.q).abs());
            let dur = 0.2 + 0.25 * dist + 0.2 * rng.uniform();
            holds.push((t, dur, to));
            last = to;
            t += dur + 0.3 + 0.9 * rng.uniform();
        }
        // 6 s of sines about the middle of the range, 0.15–0.6 Hz.
        let mid = Pose {
            p: (prange.0 + prange.1) / 2.0,
            q: (qrange.0 + qrange.1) / 2.0,
        };
        holds.push((t, 0.4, mid));
        last = mid;
        t += 0.4;
        let f = 0.15 + 0.45 * rng.uniform();
        let fq = 0.1 + 0.3 * rng.uniform();
        sines.push((t, t + 6.0, f, fq));
        holds.push((t + 6.0, 0.01, mid));
        t += 6.0;
    }
    let free = HoldScript {
        start: neutral,
        moves: holds,
    };
    Arc::new(move |t: f64| {
        if t < FREE_MOTION_START_S {
            return calib.at(t);
        }
        let base = free.at(t);
        for &(t0, t1, f, fq) in &sines {
            if t >= t0 && t < t1 {
                let ph = std::f64::consts::TAU * (t - t0);
                // Fade in and out over 0.5 s: no jump at either end.
                let env = min_jerk((t - t0) / 0.5) * min_jerk((t1 - t) / 0.5);
                let half_p = (prange.1 - prange.0) / 2.0;
                let half_q = (qrange.1 - qrange.0) / 2.0;
                return Pose {
                    p: base.p + env * 0.9 * half_p * (ph * f).sin(),
                    q: base.q + env * 0.9 * half_q * (ph * fq).sin(),
                };
            }
        }
        base
    })
}

/// The phantom at a frame rate, following a pose script.
pub struct SyntheticSource {
    params: SyntheticParams,
    phantom: Arc<Phantom>,
    script: PoseFn,
    index: u64,
    buf: Vec<u8>,
}

impl SyntheticSource {
    /// The default pose script for the parameters.
    pub fn new(params: SyntheticParams) -> Self {
        let duration = params.frames as f64 / params.fps;
        let script = default_script(params.seed, params.dof, duration);
        Self::with_script(params, script)
    }

    pub fn with_script(params: SyntheticParams, script: PoseFn) -> Self {
        let phantom = Arc::new(Phantom::new(params.phantom_params()));
        Self {
            params,
            phantom,
            script,
            index: 0,
            buf: Vec::new(),
        }
    }

    pub fn phantom(&self) -> &Arc<Phantom> {
        &self.phantom
    }

    pub fn params(&self) -> &SyntheticParams {
        &self.params
    }

    /// The pose at frame `index`.
    pub fn pose_at_frame(&self, index: u64) -> Pose {
        (self.script)(index as f64 / self.params.fps)
    }

    /// Renders the next frame into a buffer: (index, t_s, pixels), or `None`
    /// at the end.
    pub fn next_pixels(&mut self) -> Option<(u64, f64, &[u8])> {
        if self.index >= self.params.frames {
            return None;
        }
        let i = self.index;
        let t = i as f64 / self.params.fps;
        let pose = (self.script)(t);
        let dt = 1.0 / self.params.fps;
        let before = (self.script)(t - dt);
        let speed = (pose.p - before.p).abs().max((pose.q - before.q).abs()) / dt;
        self.phantom.render_at(pose, i, t, speed, &mut self.buf);
        self.index += 1;
        Some((i, t, &self.buf))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_query_round_trip() {
        let p = SyntheticParams::parse("seed=4,fps=60,frames=10,size=64x48,amp=3.5,noise=0,dof=2")
            .unwrap();
        assert_eq!(
            (p.seed, p.fps, p.frames, p.width, p.height),
            (4, 60.0, 10, 64, 48)
        );
        assert_eq!(SyntheticParams::parse(&p.to_query()).unwrap(), p);
        let c = SyntheticParams::parse("decorr=0.5,oop=0.25,gain=0.1,clutter=8").unwrap();
        assert_eq!(
            (c.conditions.decorr, c.conditions.oop, c.conditions.gain),
            (0.5, 0.25, 0.1)
        );
        assert_eq!(SyntheticParams::parse(&c.to_query()).unwrap(), c);
        assert!(!SyntheticParams::default().to_query().contains("decorr"));
        let k = SyntheticParams::parse("dof=2,coupling=0.5").unwrap();
        assert_eq!(k.coupling, 0.5);
        assert!(k.to_query().ends_with(",coupling=0.5"), "{}", k.to_query());
        assert_eq!(SyntheticParams::parse(&k.to_query()).unwrap(), k);
        assert!(!SyntheticParams::default().to_query().contains("coupling"));
        assert!(SyntheticParams::parse("coupling=1.5")
            .unwrap_err()
            .contains("coupling=\"1.5\": expected a fraction"));
        assert!(SyntheticParams::parse("decorr=2")
            .unwrap_err()
            .contains("decorr"));
        assert!(SyntheticParams::parse("size=10x10")
            .unwrap_err()
            .contains("size"));
        assert!(SyntheticParams::parse("dof=3")
            .unwrap_err()
            .contains("1 or 2"));
        assert!(SyntheticParams::parse("fps=0")
            .unwrap_err()
            .contains("positive"));
    }

    #[test]
    fn default_script_holds_the_calibration_poses() {
        let s = default_script(1, 2, 60.0);
        let [n, u, d, r] = default_calibration_frames(30.0);
        assert_eq!((n, u, d, r), (30, 90, 150, 270));
        let at = |f: u64| s(f as f64 / 30.0);
        assert_eq!(at(n), Pose { p: 0.0, q: 0.0 });
        assert_eq!(at(u), Pose { p: -1.0, q: 0.0 });
        assert_eq!(at(d), Pose { p: 1.0, q: 0.0 });
        assert_eq!(at(r), Pose { p: 0.0, q: 1.0 });
    }

    #[test]
    fn free_motion_stays_in_range_and_is_smooth() {
        for dof in [1u8, 2] {
            let s = default_script(7, dof, 120.0);
            let mut prev = s(FREE_MOTION_START_S);
            let mut t = FREE_MOTION_START_S;
            while t < 120.0 {
                t += 1.0 / 30.0;
                let pose = s(t);
                let (plo, qhi) = if dof == 2 { (-1.0, 1.0) } else { (-1.0, 0.0) };
                assert!(
                    pose.p >= plo - 1e-9 && pose.p <= 1.0 + 1e-9,
                    "{t}: {pose:?}"
                );
                assert!(pose.q >= -1e-9 && pose.q <= qhi + 1e-9, "{t}: {pose:?}");
                // At most ~ a full range in 0.2 s: no jumps between frames.
                assert!((pose.p - prev.p).abs() < 0.35, "{t}: {prev:?} -> {pose:?}");
                prev = pose;
            }
        }
    }

    #[test]
    fn seeds_differ() {
        let (a, b) = (default_script(1, 1, 60.0), default_script(2, 1, 60.0));
        assert!((20..40).any(|t| (a(t as f64).p - b(t as f64).p).abs() > 0.1));
    }
}
