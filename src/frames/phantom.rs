//! The built-in ultrasound phantom: B-mode-like speckle tissue with bright
//! fascia and faint fascicles, deforming smoothly with a pose `p` in [-1, 1]
//! (the 1-DOF motion: the muscle thickens and bulges, mostly vertically) and a
//! second, roughly orthogonal pose `q` (a lateral shear, for 2-DOF).
//!
//! Pure Rust and deterministic from a seed, the same on every machine, so a
//! test's numbers do not depend on the OpenCV build. The deformation is a
//! known displacement field, linear in the pose, so the true position of any
//! tissue point at any pose is known exactly (`forward` / `inverse`): tests
//! compare a tracker with the cursor an ideal tracker would give. Rendering a
//! frame at a pose, adding per-frame noise like a scanner's, is all this
//! module does; which pose when is the pose script's business (`synthetic`).

/// A pose of the simulated participant: `p` drives the 1-DOF deformation
/// (up at -1, down at +1), `q` the orthogonal one (right at +1).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub p: f64,
    pub q: f64,
}

/// The phantom's noise comes from the crate's one generator.
pub use crate::rng::Rng;

/// The phantom's fixed properties.
#[derive(Debug, Clone, PartialEq)]
pub struct PhantomParams {
    pub width: usize,
    pub height: usize,
    pub seed: u64,
    /// Largest tissue displacement at |p| = 1 (or |q| = 1), px.
    pub amp_px: f64,
    /// Standard deviation of the per-frame additive noise, grey levels.
    pub noise: f64,
    /// Scanner-like degradations (all off by default: the rendering is then
    /// exactly the plain phantom's).
    pub conditions: Conditions,
    /// 2-DOF signal coupling: the right pose (`q`) also moves the tissue by
    /// this fraction of the up pose's field (`p = -1`), as when a wrist
    /// motion drags the finger flexors along. The participant's intent stays
    /// `(p, q)`; 0 (the default) is the uncoupled phantom, bit for bit.
    pub coupling: f64,
}

/// Scanner-like conditions that make frame-to-frame tracking drift, each 0
/// (off) by default. With all of them off the phantom renders bit for bit
/// as it did before they existed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Conditions {
    /// Slow speckle decorrelation over time: the tissue's speckle is blended
    /// with a second, independent speckle pattern of the same tissue (it
    /// moves with the tissue) by a weight that rises from 0 to this value and
    /// back every `DECORR_PERIOD_S` seconds.
    pub decorr: f64,
    /// Out-of-plane-like decorrelation: blended with a third speckle pattern
    /// by `oop * max(|p|, |q|)`, so the appearance at rest comes back.
    pub oop: f64,
    /// Gain drift: intensities times `1 + gain * sin(2π t / GAIN_PERIOD_S)`.
    pub gain: f64,
    /// Static clutter (reverberation) fixed to the image, not the tissue:
    /// a blurred noise field of this standard deviation, grey levels.
    pub clutter: f64,
    /// Decorrelation during motion (elevational motion of the scatterers
    /// while the muscle moves): each frame is blended with one of
    /// `MOTION_PATTERNS` other speckle patterns, drawn per frame, by
    /// `motion * min(1, speed / MOTION_FULL_SPEED)`. At rest the tissue
    /// looks as it did; while moving, consecutive frames decorrelate.
    pub motion: f64,
    /// Poor texture: the tissue's contrast is flattened towards its mean
    /// grey by this fraction (1: a uniform grey, only the per-frame noise
    /// left), as a placement with little echogenic structure in view.
    pub flat: f64,
}

/// Speckle patterns drawn from for `Conditions::motion`.
pub const MOTION_PATTERNS: usize = 6;
/// Pose speed (pose units per second) at which `motion` is fully applied.
pub const MOTION_FULL_SPEED: f64 = 2.0;

/// Period of the slow speckle decorrelation, s.
pub const DECORR_PERIOD_S: f64 = 50.0;
/// Period of the gain drift, s.
pub const GAIN_PERIOD_S: f64 = 37.0;

impl Conditions {
    pub fn any(&self) -> bool {
        *self != Conditions::default()
    }
}

/// What varies with time and pose when rendering one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FrameMix {
    decorr_w: f32,
    oop_w: f32,
    gain: f32,
    motion_w: f32,
    motion_k: usize,
}

/// Margin of tissue generated outside the image, px, so that displaced
/// tissue never runs out of texture.
const MARGIN: usize = 96;
/// The deformation's inverse is computed on a grid this coarse and
/// interpolated: the field is smooth, so the error is far below 0.01 px.
const GRID: usize = 8;
/// Per-frame noise is drawn from a fixed table of standard normal values
/// indexed by random bits: as good as fresh draws for an image, and cheap.
const NOISE_TABLE: usize = 1 << NOISE_BITS;
const NOISE_BITS: u32 = 12;

/// The phantom: its tissue texture (in tissue coordinates) and deformation.
pub struct Phantom {
    params: PhantomParams,
    /// Tissue texture, (width + 2 MARGIN) x (height + 2 MARGIN), 0..255.
    tissue: Vec<f32>,
    tw: usize,
    th: usize,
    normals: Vec<f32>,
    field: Field,
    /// Second and third speckle patterns of the same tissue (`decorr`,
    /// `oop`), and the static clutter in image coordinates; empty when off.
    tissue_decorr: Vec<f32>,
    tissue_oop: Vec<f32>,
    clutter: Vec<f32>,
    tissue_motion: Vec<Vec<f32>>,
    /// Mean grey of `tissue` (what `Conditions::flat` flattens towards).
    tissue_mean: f32,
}

/// The deformation's trigonometric profiles, tabulated once per pixel over
/// the tissue (with margin) and linearly interpolated: libm's sin and cos
/// per grid node per frame cost more than drawing the image.
struct Field {
    cos_u: Table,
    sin_half_v: Table,
    sin_v: Table,
}

struct Table {
    origin: f64,
    values: Vec<f64>,
}

impl Table {
    fn new(from: f64, to: f64, f: impl Fn(f64) -> f64) -> Self {
        let n = (to - from).ceil() as usize + 2;
        Self {
            origin: from,
            values: (0..n).map(|i| f(from + i as f64)).collect(),
        }
    }
    fn at(&self, x: f64) -> f64 {
        let t = (x - self.origin).clamp(0.0, (self.values.len() - 2) as f64);
        let i = t as usize;
        let fr = t - i as f64;
        self.values[i] * (1.0 - fr) + self.values[i + 1] * fr
    }
}

impl Phantom {
    pub fn new(params: PhantomParams) -> Self {
        let (tw, th) = (params.width + 2 * MARGIN, params.height + 2 * MARGIN);
        let tissue = make_tissue(tw, th, params.width, params.height, params.seed, None);
        let c = params.conditions;
        let alt = |on: bool, k: u64| {
            if on {
                make_tissue(tw, th, params.width, params.height, params.seed, Some(k))
            } else {
                Vec::new()
            }
        };
        let tissue_decorr = alt(c.decorr > 0.0, params.seed ^ 0xDEC0_0000_0000_0001);
        let tissue_oop = alt(c.oop > 0.0, params.seed ^ 0x00B0_0000_0000_0002);
        let tissue_motion = if c.motion > 0.0 {
            (0..MOTION_PATTERNS as u64)
                .map(|k| alt(true, params.seed ^ 0x0070_0000_0000_0003 ^ (k << 32)))
                .collect()
        } else {
            Vec::new()
        };
        let clutter = if c.clutter > 0.0 {
            make_clutter(params.width, params.height, params.seed, c.clutter)
        } else {
            Vec::new()
        };
        let mut rng = Rng::new(params.seed ^ 0xA5A5_0000_0000_0001);
        let normals = (0..NOISE_TABLE).map(|_| rng.normal() as f32).collect();
        let (w, h, m) = (params.width as f64, params.height as f64, MARGIN as f64);
        use std::f64::consts::{PI, TAU};
        let field = Field {
            cos_u: Table::new(-2.0 * m, w + 2.0 * m, |x| (TAU * (x / w - 0.5)).cos()),
            sin_half_v: Table::new(-2.0 * m, h + 2.0 * m, |y| (PI * y / h).sin()),
            sin_v: Table::new(-2.0 * m, h + 2.0 * m, |y| (TAU * y / h).sin()),
        };
        let tissue_mean = tissue.iter().sum::<f32>() / tissue.len() as f32;
        Self {
            field,
            params,
            tissue_mean,
            tissue,
            tw,
            th,
            normals,
            tissue_decorr,
            tissue_oop,
            clutter,
            tissue_motion,
        }
    }

    pub fn params(&self) -> &PhantomParams {
        &self.params
    }

    /// Displacement of tissue point `x0` at `pose`, px (image coordinates).
    /// This one function defines the deformation: rendering and the ground
    /// truth both use it.
    pub fn displacement(&self, x0: (f64, f64), pose: Pose) -> (f64, f64) {
        let (w, h) = (self.params.width as f64, self.params.height as f64);
        let a = self.params.amp_px;
        let (u, v) = (x0.0 / w, x0.1 / h); // 0..1 across the image
        let f = &self.field;
        // p: the muscle thickens downwards with depth and bulges sideways.
        let depth = 0.35 + 0.65 * v;
        let lateral = 0.8 + 0.2 * f.cos_u.at(x0.0);
        let py = a * depth * lateral;
        let px = 0.25 * a * f.sin_half_v.at(x0.1) * 2.0 * (u - 0.5);
        // q: a lateral shear, stronger with depth.
        let qx = a * (0.4 + 0.6 * v) * (0.85 + 0.15 * f.sin_v.at(x0.1));
        let qy = 0.1 * a * 2.0 * (u - 0.5);
        // Coupling: q also applies `coupling` times the up pose's field
        // (p = -1), i.e. the p field is driven by p - coupling * q.
        let p = if self.params.coupling != 0.0 {
            pose.p - self.params.coupling * pose.q
        } else {
            pose.p
        };
        (p * px + pose.q * qx, p * py + pose.q * qy)
    }

    /// Where tissue point `x0` (its image position at the rest pose) is at
    /// `pose`.
    pub fn forward(&self, x0: (f64, f64), pose: Pose) -> (f64, f64) {
        let d = self.displacement(x0, pose);
        (x0.0 + d.0, x0.1 + d.1)
    }

    /// Which tissue point is at image position `x` at `pose` (fixed point of
    /// x0 = x - D(x0); the field's gradient is small, so it converges fast).
    pub fn inverse(&self, x: (f64, f64), pose: Pose, iterations: usize) -> (f64, f64) {
        let mut x0 = x;
        for _ in 0..iterations {
            let d = self.displacement(x0, pose);
            x0 = (x.0 - d.0, x.1 - d.1);
        }
        x0
    }

    /// Renders the image at `pose`, with per-frame noise drawn from
    /// `noise_seed` (pass the frame index mixed with the seed).
    pub fn render(&self, pose: Pose, noise_seed: u64, out: &mut Vec<u8>) {
        self.render_at(pose, noise_seed, 0.0, 0.0, out)
    }

    /// As `render`, at simulated time `t_s` with the pose changing at
    /// `speed` pose units per second (what the `Conditions` depend on;
    /// ignored when they are all off).
    pub fn render_at(&self, pose: Pose, noise_seed: u64, t_s: f64, speed: f64, out: &mut Vec<u8>) {
        let c = self.params.conditions;
        let mix = FrameMix {
            decorr_w: (c.decorr
                * 0.5
                * (1.0 - (std::f64::consts::TAU * t_s / DECORR_PERIOD_S).cos()))
                as f32,
            oop_w: (c.oop * pose.p.abs().max(pose.q.abs())).min(1.0) as f32,
            gain: (1.0 + c.gain * (std::f64::consts::TAU * t_s / GAIN_PERIOD_S).sin()) as f32,
            motion_w: (c.motion * (speed.abs() / MOTION_FULL_SPEED).min(1.0)) as f32,
            motion_k: (Rng::new(noise_seed ^ 0x3A3A).next_u64() % MOTION_PATTERNS as u64) as usize,
        };
        let (w, h) = (self.params.width, self.params.height);
        let (gw, gh) = (w.div_ceil(GRID) + 1, h.div_ceil(GRID) + 1);
        let mut grid = Vec::with_capacity(gw * gh);
        for gy in 0..gh {
            for gx in 0..gw {
                let (x, y) = self.inverse(((gx * GRID) as f64, (gy * GRID) as f64), pose, 5);
                grid.push(((x + MARGIN as f64) as f32, (y + MARGIN as f64) as f32));
            }
        }
        out.clear();
        out.resize(w * h, 0);
        // Two halves on two threads; noise is seeded per row, so the image
        // does not depend on how the rows are shared out.
        let seed = self.params.seed.wrapping_mul(0x100_0000_01B3) ^ noise_seed;
        let half = h.div_ceil(2) * w;
        let (top, bottom) = out.split_at_mut(half);
        std::thread::scope(|s| {
            s.spawn(|| self.render_rows(&grid, gw, 0, top, seed, mix));
            self.render_rows(&grid, gw, h.div_ceil(2), bottom, seed, mix);
        });
    }

    fn render_rows(
        &self,
        grid: &[(f32, f32)],
        gw: usize,
        y0: usize,
        out: &mut [u8],
        seed: u64,
        mix: FrameMix,
    ) {
        let w = self.params.width;
        let conditions = self.params.conditions.any();
        let noise = self.params.noise as f32;
        let inv = 1.0 / GRID as f32;
        let mut row = vec![(0f32, 0f32); gw];
        for (dy, line) in out.chunks_mut(w).enumerate() {
            let y = y0 + dy;
            let mut rng = Rng::new(seed ^ (y as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
            let (mut bits, mut nbits) = (0u64, 0u32);
            let (gy, fy) = (y / GRID, (y % GRID) as f32 * inv);
            // The map interpolated to this row at every grid column...
            for (gx, r) in row.iter_mut().enumerate() {
                let (a, c) = (grid[gy * gw + gx], grid[(gy + 1) * gw + gx]);
                *r = (a.0 + (c.0 - a.0) * fy, a.1 + (c.1 - a.1) * fy);
            }
            for (gx, cell) in line.chunks_mut(GRID).enumerate() {
                // ...then along the row, one grid cell at a time.
                let (a, b) = (row[gx], row[gx + 1]);
                let (dx, dy) = ((b.0 - a.0) * inv, (b.1 - a.1) * inv);
                for (k, px) in cell.iter_mut().enumerate() {
                    let kf = k as f32;
                    let (sx, sy) = (a.0 + dx * kf, a.1 + dy * kf);
                    let mut v = Self::sample_in(&self.tissue, self.tw, self.th, sx, sy);
                    if conditions {
                        v = self.condition(v, sx, sy, y * w + gx * GRID + k, mix);
                    }
                    if noise > 0.0 {
                        if nbits < NOISE_BITS {
                            bits = rng.next_u64();
                            nbits = 64;
                        }
                        v += noise * self.normals[(bits as usize) & (NOISE_TABLE - 1)];
                        bits >>= NOISE_BITS;
                        nbits -= NOISE_BITS;
                    }
                    // `as u8` saturates: round-and-clamp without a libm call.
                    *px = (v + 0.5) as u8;
                }
            }
        }
    }

    /// The scanner-like conditions applied to one pixel (before noise).
    fn condition(&self, mut v: f32, sx: f32, sy: f32, pixel: usize, mix: FrameMix) -> f32 {
        if mix.decorr_w > 0.0 && !self.tissue_decorr.is_empty() {
            let b = Self::sample_in(&self.tissue_decorr, self.tw, self.th, sx, sy);
            v = v * (1.0 - mix.decorr_w) + b * mix.decorr_w;
        }
        if mix.oop_w > 0.0 && !self.tissue_oop.is_empty() {
            let b = Self::sample_in(&self.tissue_oop, self.tw, self.th, sx, sy);
            v = v * (1.0 - mix.oop_w) + b * mix.oop_w;
        }
        if mix.motion_w > 0.0 {
            if let Some(t) = self.tissue_motion.get(mix.motion_k) {
                let b = Self::sample_in(t, self.tw, self.th, sx, sy);
                v = v * (1.0 - mix.motion_w) + b * mix.motion_w;
            }
        }
        let flat = self.params.conditions.flat as f32;
        if flat > 0.0 {
            v = self.tissue_mean + (v - self.tissue_mean) * (1.0 - flat.min(1.0));
        }
        v *= mix.gain;
        if let Some(c) = self.clutter.get(pixel) {
            v += c;
        }
        v
    }

    fn sample_in(t: &[f32], tw: usize, th: usize, x: f32, y: f32) -> f32 {
        let x = x.clamp(0.0, (tw - 2) as f32);
        let y = y.clamp(0.0, (th - 2) as f32);
        let (x0, y0) = (x as usize, y as usize);
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let i = y0 * tw + x0;
        (t[i] * (1.0 - fx) + t[i + 1] * fx) * (1.0 - fy)
            + (t[i + tw] * (1.0 - fx) + t[i + tw + 1] * fx) * fy
    }
}

/// Tissue texture: echogenicity (muscle, bright fascia, faint oblique
/// fascicles) times complex Gaussian scatterers, blurred by an anisotropic
/// point-spread function (wider laterally than axially, as a linear probe's),
/// envelope-detected and log-compressed to 8 bits like a B-mode image.
///
/// `speckle_seed` draws the scatterers from another seed (the same tissue
/// structure, another speckle pattern); `None` is the phantom's own.
fn make_tissue(
    tw: usize,
    th: usize,
    w: usize,
    h: usize,
    seed: u64,
    speckle_seed: Option<u64>,
) -> Vec<f32> {
    let mut rng = Rng::new(seed);
    let (wf, hf) = (w as f64, h as f64);
    // Fascia: three gently curved bright bands across the image.
    let fascia: Vec<(f64, f64, f64, f64, f64)> = [0.14, 0.52, 0.86]
        .iter()
        .map(|&y| {
            (
                y * hf + (rng.uniform() - 0.5) * 0.04 * hf,
                (0.01 + 0.02 * rng.uniform()) * hf,
                (0.8 + rng.uniform()) * wf,
                rng.uniform() * std::f64::consts::TAU,
                2.0 + 2.5 * rng.uniform(),
            )
        })
        .collect();
    let pennation = (12.0 + 16.0 * rng.uniform()).to_radians();
    if let Some(s) = speckle_seed {
        rng = Rng::new(s);
    }
    let mut re = vec![0f32; tw * th];
    let mut im = vec![0f32; tw * th];
    for j in 0..th {
        let y = j as f64 - MARGIN as f64;
        for i in 0..tw {
            let x = i as f64 - MARGIN as f64;
            let mut e = 0.35;
            for &(y0, amp, lambda, phase, thick) in &fascia {
                let yc = y0 + amp * (std::f64::consts::TAU * x / lambda + phase).sin();
                let d = (y - yc) / thick;
                e += 6.0 * (-0.5 * d * d).exp();
            }
            // Fascicles: faint oblique striations every ~22 px.
            let s = x * pennation.sin() + y * pennation.cos();
            e *= 0.75 + 0.25 * (std::f64::consts::TAU * s / 22.0).cos().powi(2);
            let amp = e.sqrt();
            re[j * tw + i] = (amp * rng.normal()) as f32;
            im[j * tw + i] = (amp * rng.normal()) as f32;
        }
    }
    for buf in [&mut re, &mut im] {
        blur_separable(buf, tw, th, 2.2, 1.1);
    }
    let env: Vec<f32> = re
        .iter()
        .zip(&im)
        .map(|(a, b)| 20.0 * (a * a + b * b).sqrt().max(1e-6).log10())
        .collect();
    // Log compression: map [p99.5 - 40 dB, p99.5] to [0, 255].
    let mut sorted = env.clone();
    let k = (sorted.len() as f64 * 0.995) as usize;
    let (_, top, _) = sorted.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    let top = *top;
    env.iter()
        .map(|v| ((v - (top - 40.0)) / 40.0 * 255.0).clamp(0.0, 255.0))
        .collect()
}

/// Static clutter: white noise blurred like the speckle, scaled to `sd`
/// grey levels, in image coordinates.
fn make_clutter(w: usize, h: usize, seed: u64, sd: f64) -> Vec<f32> {
    let mut rng = Rng::new(seed ^ 0xC1_u64.rotate_left(40));
    let mut buf: Vec<f32> = (0..w * h).map(|_| rng.normal() as f32).collect();
    blur_separable(&mut buf, w, h, 3.0, 1.5);
    let var = buf.iter().map(|v| (v * v) as f64).sum::<f64>() / buf.len() as f64;
    let k = (sd / var.sqrt().max(1e-12)) as f32;
    buf.iter_mut().for_each(|v| *v *= k);
    buf
}

fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter().map(|v| (v / s) as f32).collect()
}

fn blur_separable(buf: &mut [f32], w: usize, h: usize, sigma_x: f64, sigma_y: f64) {
    let kx = gaussian_kernel(sigma_x);
    let ky = gaussian_kernel(sigma_y);
    let (rx, ry) = (kx.len() / 2, ky.len() / 2);
    let mut tmp = vec![0f32; w * h];
    for j in 0..h {
        for i in 0..w {
            let mut s = 0.0;
            for (t, kv) in kx.iter().enumerate() {
                let ii = (i + t).saturating_sub(rx).min(w - 1);
                s += kv * buf[j * w + ii];
            }
            tmp[j * w + i] = s;
        }
    }
    for j in 0..h {
        for i in 0..w {
            let mut s = 0.0;
            for (t, kv) in ky.iter().enumerate() {
                let jj = (j + t).saturating_sub(ry).min(h - 1);
                s += kv * tmp[jj * w + i];
            }
            buf[j * w + i] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(noise: f64) -> Phantom {
        Phantom::new(PhantomParams {
            width: 128,
            height: 128,
            seed: 5,
            amp_px: 10.0,
            noise,
            conditions: Conditions::default(),
            coupling: 0.0,
        })
    }

    #[test]
    fn same_seed_same_frames_and_noise_varies_by_frame() {
        let (a, b) = (small(4.0), small(4.0));
        let (mut fa, mut fb, mut fc) = (vec![], vec![], vec![]);
        a.render(Pose::default(), 1, &mut fa);
        b.render(Pose::default(), 1, &mut fb);
        a.render(Pose::default(), 2, &mut fc);
        assert_eq!(fa, fb);
        assert_ne!(fa, fc);
    }

    #[test]
    fn inverse_undoes_forward() {
        let ph = small(0.0);
        let pose = Pose { p: -0.8, q: 0.6 };
        for &(x, y) in &[(10.0, 10.0), (64.0, 64.0), (120.0, 30.0)] {
            let f = ph.forward((x, y), pose);
            let back = ph.inverse(f, pose, 30);
            assert!((back.0 - x).abs() < 1e-6 && (back.1 - y).abs() < 1e-6);
        }
    }

    #[test]
    fn rendered_tissue_moves_with_the_pose() {
        // A patch at a known tissue point, rendered at pose p = 1, is found
        // where `forward` says (block matching, noise free).
        let ph = small(0.0);
        let (mut rest, mut moved) = (vec![], vec![]);
        ph.render(Pose::default(), 0, &mut rest);
        let pose = Pose { p: 1.0, q: 0.0 };
        ph.render(pose, 0, &mut moved);
        let (cx, cy) = (64usize, 50usize);
        let (fx, fy) = ph.forward((cx as f64, cy as f64), pose);
        let sad = |dx: i64, dy: i64| -> u64 {
            let mut s = 0u64;
            for j in -6i64..=6 {
                for i in -6i64..=6 {
                    let a = rest[((cy as i64 + j) * 128 + cx as i64 + i) as usize] as i64;
                    let b =
                        moved[((cy as i64 + j + dy) * 128 + cx as i64 + i + dx) as usize] as i64;
                    s += (a - b).unsigned_abs();
                }
            }
            s
        };
        let mut best = (0, 0, u64::MAX);
        for dy in -14..=14 {
            for dx in -14..=14 {
                let s = sad(dx, dy);
                if s < best.2 {
                    best = (dx, dy, s);
                }
            }
        }
        assert!(
            (best.0 as f64 - (fx - cx as f64)).abs() <= 1.0,
            "{best:?} vs {fx},{fy}"
        );
        assert!(
            (best.1 as f64 - (fy - cy as f64)).abs() <= 1.0,
            "{best:?} vs {fx},{fy}"
        );
        assert!(fy - cy as f64 > 3.0, "p moves tissue down: {fy}");
    }

    #[test]
    fn coupling_adds_a_fraction_of_the_up_field_to_the_right_pose() {
        let plain = small(0.0);
        let coupled = Phantom::new(PhantomParams {
            coupling: 0.5,
            ..plain.params().clone()
        });
        let up = Pose { p: -1.0, q: 0.0 };
        for &(x, y) in &[(20.0, 30.0), (64.0, 64.0), (100.0, 110.0)] {
            // Poses without q are the same; q adds half the up field.
            assert_eq!(
                coupled.displacement((x, y), up),
                plain.displacement((x, y), up)
            );
            let pose = Pose { p: -0.3, q: 0.8 };
            let (c, r, u) = (
                coupled.displacement((x, y), pose),
                plain.displacement((x, y), pose),
                plain.displacement((x, y), up),
            );
            assert!(
                (c.0 - (r.0 + 0.5 * 0.8 * u.0)).abs() < 1e-9,
                "{c:?} {r:?} {u:?}"
            );
            assert!(
                (c.1 - (r.1 + 0.5 * 0.8 * u.1)).abs() < 1e-9,
                "{c:?} {r:?} {u:?}"
            );
            // The up field is large: the right pose now moves tissue up a lot.
            assert!(c.1 < r.1 - 0.1 * plain.params().amp_px, "{c:?} vs {r:?}");
        }
    }

    #[test]
    fn p_is_mostly_vertical_and_q_mostly_horizontal() {
        let ph = small(0.0);
        for &(x, y) in &[(20.0, 30.0), (64.0, 64.0), (100.0, 110.0)] {
            let dp = ph.displacement((x, y), Pose { p: 1.0, q: 0.0 });
            let dq = ph.displacement((x, y), Pose { p: 0.0, q: 1.0 });
            let cos = (dp.0 * dq.0 + dp.1 * dq.1) / ((dp.0.hypot(dp.1)) * (dq.0.hypot(dq.1)));
            assert!(
                cos.abs() < 0.5,
                "not orthogonal enough at {x},{y}: cos {cos}"
            );
        }
    }
}
