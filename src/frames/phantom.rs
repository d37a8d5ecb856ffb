//! The built-in ultrasound phantom: B-mode-like speckle tissue with bright
//! fascia and faint fascicles, deforming smoothly with a pose `p` in [-1, 1]
//! (the 1-DOF motion: the muscle thickens and bulges, mostly vertically) and a
//! second, roughly orthogonal pose `q` (a lateral shear, for 2-DOF).
//!
//! Pure Rust and deterministic from a seed, the same on every machine, so a
//! test's numbers do not depend on the OpenCV build: the inner loops run
//! eight pixels at a time with AVX2 where the CPU has it, one at a time
//! elsewhere, with the same floating-point operations in the same order
//! either way (no fused multiply-adds), so the same pixels bit for bit
//! (tested below); what a frame costs either way is in the README
//! ("Speed", `benches/phantom.rs`). The deformation is a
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
        #[cfg(target_arch = "x86_64")]
        let simd = simd::available();
        #[cfg(not(target_arch = "x86_64"))]
        let simd = false;
        self.render_with(pose, noise_seed, t_s, speed, simd, out)
    }

    /// As `render_at` with the scalar loops only, whatever the CPU (what
    /// CPUs without AVX2 run; the same pixels): for `benches/phantom.rs`'s
    /// comparison of the two paths.
    #[doc(hidden)]
    pub fn render_at_scalar(
        &self,
        pose: Pose,
        noise_seed: u64,
        t_s: f64,
        speed: f64,
        out: &mut Vec<u8>,
    ) {
        self.render_with(pose, noise_seed, t_s, speed, false, out)
    }

    /// As `render_at`; `simd`: AVX2 may be used (the CPU has it).
    fn render_with(
        &self,
        pose: Pose,
        noise_seed: u64,
        t_s: f64,
        speed: f64,
        simd: bool,
        out: &mut Vec<u8>,
    ) {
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
        out.clear();
        out.resize(w * h, 0);
        // Two bands on two threads, each mapping the grid rows it needs
        // (the row between them twice: the same numbers either way). Noise
        // is seeded per row, so the image does not depend on how the rows
        // are shared out.
        let seed = self.params.seed.wrapping_mul(0x100_0000_01B3) ^ noise_seed;
        let split = h.div_ceil(2);
        let (top, bottom) = out.split_at_mut(split * w);
        std::thread::scope(|s| {
            s.spawn(|| self.render_band(pose, 0, top, seed, mix, simd));
            self.render_band(pose, split, bottom, seed, mix, simd);
        });
    }

    /// Image rows from `y0` on, as many as `out` holds: the inverse
    /// deformation on the grid rows they lie between, then the pixels.
    fn render_band(
        &self,
        pose: Pose,
        y0: usize,
        out: &mut [u8],
        seed: u64,
        mix: FrameMix,
        simd: bool,
    ) {
        let w = self.params.width;
        let rows = out.len() / w;
        if rows == 0 {
            return;
        }
        let gw = w.div_ceil(GRID) + 1;
        let (g0, g1) = (y0 / GRID, (y0 + rows - 1) / GRID + 1);
        let mut grid = Vec::with_capacity(gw * (g1 - g0 + 1));
        for gy in g0..=g1 {
            self.inverse_grid_row(pose, gy, gw, simd, &mut grid);
        }
        self.render_rows(&grid, gw, g0, y0, out, seed, mix, simd);
    }

    /// The tissue point (texture coordinates, margin included) at each
    /// node of grid row `gy`: [`Phantom::inverse`] with 5 iterations, four
    /// nodes at a time with AVX2 (`simd`: the CPU has it; the same
    /// operations in the same order, so the same numbers).
    fn inverse_grid_row(
        &self,
        pose: Pose,
        gy: usize,
        gw: usize,
        simd: bool,
        grid: &mut Vec<(f32, f32)>,
    ) {
        let m = MARGIN as f64;
        let y = (gy * GRID) as f64;
        let mut gx = 0;
        #[cfg(target_arch = "x86_64")]
        if simd {
            while gx + 4 <= gw {
                let xs = [0, 1, 2, 3].map(|k| ((gx + k) * GRID) as f64);
                // SAFETY: the caller checked that the CPU has AVX2.
                let got = unsafe { simd::inverse4(self, xs, y, pose, m) };
                grid.extend_from_slice(&got);
                gx += 4;
            }
        }
        for gx in gx..gw {
            let (x, y) = self.inverse(((gx * GRID) as f64, y), pose, 5);
            grid.push(((x + m) as f32, (y + m) as f32));
        }
    }

    /// Renders rows `y0..` into `out` from `grid`, whose first row is grid
    /// row `g0`: eight pixels at a time with AVX2 (`simd`: the CPU has
    /// it), else one at a time.
    #[allow(clippy::too_many_arguments)]
    fn render_rows(
        &self,
        grid: &[(f32, f32)],
        gw: usize,
        g0: usize,
        y0: usize,
        out: &mut [u8],
        seed: u64,
        mix: FrameMix,
        simd: bool,
    ) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: the caller checked that the CPU has AVX2.
            unsafe { simd::rows(self, grid, gw, g0, y0, out, seed, mix) };
            return;
        }
        let _ = simd;
        self.rows::<false>(grid, gw, g0, y0, out, seed, mix);
    }

    /// The row loop; `SIMD`: full grid cells by `simd::cell8` (only when
    /// inlined into a function with AVX2 enabled, `simd::rows`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rows<const SIMD: bool>(
        &self,
        grid: &[(f32, f32)],
        gw: usize,
        g0: usize,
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
        // The row's noise: an index into the table of normal values per
        // pixel, 12 random bits each, five pixels per 64-bit draw (the
        // last 4 bits unused).
        let per_draw = (64 / NOISE_BITS) as usize;
        let mut noise_idx = vec![0u32; w.div_ceil(per_draw) * per_draw];
        for (dy, line) in out.chunks_mut(w).enumerate() {
            let y = y0 + dy;
            if noise > 0.0 {
                let mut rng = Rng::new(seed ^ (y as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
                for five in noise_idx.chunks_exact_mut(per_draw) {
                    let bits = rng.next_u64();
                    for (k, n) in five.iter_mut().enumerate() {
                        *n = ((bits >> (k as u32 * NOISE_BITS)) as u32) & (NOISE_TABLE as u32 - 1);
                    }
                }
            }
            let (gy, fy) = (y / GRID - g0, (y % GRID) as f32 * inv);
            // The map interpolated to this row at every grid column...
            for (gx, r) in row.iter_mut().enumerate() {
                let (a, c) = (grid[gy * gw + gx], grid[(gy + 1) * gw + gx]);
                *r = (a.0 + (c.0 - a.0) * fy, a.1 + (c.1 - a.1) * fy);
            }
            for (gx, cell) in line.chunks_mut(GRID).enumerate() {
                // ...then along the row, one grid cell at a time.
                let (a, b) = (row[gx], row[gx + 1]);
                let d = ((b.0 - a.0) * inv, (b.1 - a.1) * inv);
                let x0 = gx * GRID;
                let ni = &noise_idx[x0..x0 + cell.len()];
                #[cfg(target_arch = "x86_64")]
                if SIMD && cell.len() == GRID {
                    // SAFETY: only instantiated with SIMD inside
                    // `simd::rows` (AVX2 enabled); the cell and its noise
                    // indices are 8 wide.
                    unsafe { simd::cell8(self, a, d, ni, y * w + x0, mix, conditions, cell) };
                    continue;
                }
                for (k, px) in cell.iter_mut().enumerate() {
                    let kf = k as f32;
                    let (sx, sy) = (a.0 + d.0 * kf, a.1 + d.1 * kf);
                    let mut v = Self::sample_in(&self.tissue, self.tw, self.th, sx, sy);
                    if conditions {
                        v = self.condition(v, sx, sy, y * w + x0 + k, mix);
                    }
                    if noise > 0.0 {
                        v += noise * self.normals[ni[k] as usize];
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

/// The renderer's inner loops with AVX2, where the CPU has it (checked at
/// run time; other CPUs take the scalar loops): the scalar loops'
/// floating-point operations, lane by lane in the same order, no fused
/// multiply-adds, so the same pixels bit for bit (`tests` below compare
/// the two paths).
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{FrameMix, Phantom, Pose, Table, GRID};
    use std::arch::x86_64::*;

    pub fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    /// `Table::at` at four places.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn table4(t: &Table, x: __m256d) -> __m256d {
        let hi = _mm256_set1_pd((t.values.len() - 2) as f64);
        let at = _mm256_sub_pd(x, _mm256_set1_pd(t.origin));
        let at = _mm256_min_pd(_mm256_max_pd(at, _mm256_setzero_pd()), hi);
        let i = _mm256_cvttpd_epi32(at);
        let fr = _mm256_sub_pd(at, _mm256_cvtepi32_pd(i));
        // SAFETY: 0 <= i <= len - 2, so i and i + 1 are in the table.
        let v0 = _mm256_i32gather_pd::<8>(t.values.as_ptr(), i);
        let v1 = _mm256_i32gather_pd::<8>(t.values.as_ptr().add(1), i);
        _mm256_add_pd(
            _mm256_mul_pd(v0, _mm256_sub_pd(_mm256_set1_pd(1.0), fr)),
            _mm256_mul_pd(v1, fr),
        )
    }

    /// `Phantom::displacement` at four tissue points.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn displacement4(
        ph: &Phantom,
        x: __m256d,
        y: __m256d,
        pose: Pose,
    ) -> (__m256d, __m256d) {
        let (w, h) = (ph.params.width as f64, ph.params.height as f64);
        let a = ph.params.amp_px;
        let f = &ph.field;
        let s = _mm256_set1_pd;
        let (add, sub, mul) = (
            |a, b| _mm256_add_pd(a, b),
            |a, b| _mm256_sub_pd(a, b),
            |a, b| _mm256_mul_pd(a, b),
        );
        let u = _mm256_div_pd(x, s(w));
        let v = _mm256_div_pd(y, s(h));
        let depth = add(s(0.35), mul(s(0.65), v));
        let lateral = add(s(0.8), mul(s(0.2), table4(&f.cos_u, x)));
        let py = mul(mul(s(a), depth), lateral);
        let um = sub(u, s(0.5));
        let px = mul(mul(mul(s(0.25 * a), table4(&f.sin_half_v, y)), s(2.0)), um);
        let qx = mul(
            mul(s(a), add(s(0.4), mul(s(0.6), v))),
            add(s(0.85), mul(s(0.15), table4(&f.sin_v, y))),
        );
        let qy = mul(s(0.1 * a * 2.0), um);
        let p = if ph.params.coupling != 0.0 {
            pose.p - ph.params.coupling * pose.q
        } else {
            pose.p
        };
        let (p, q) = (s(p), s(pose.q));
        (add(mul(p, px), mul(q, qx)), add(mul(p, py), mul(q, qy)))
    }

    /// `Phantom::inverse` (5 iterations) at grid nodes `xs` of row `y`,
    /// plus the margin, as `f32`.
    #[target_feature(enable = "avx2")]
    pub unsafe fn inverse4(
        ph: &Phantom,
        xs: [f64; 4],
        y: f64,
        pose: Pose,
        m: f64,
    ) -> [(f32, f32); 4] {
        let x = _mm256_loadu_pd(xs.as_ptr());
        let y = _mm256_set1_pd(y);
        let (mut x0, mut y0) = (x, y);
        for _ in 0..5 {
            let (dx, dy) = displacement4(ph, x0, y0, pose);
            x0 = _mm256_sub_pd(x, dx);
            y0 = _mm256_sub_pd(y, dy);
        }
        let mut ox = [0f32; 4];
        let mut oy = [0f32; 4];
        _mm_storeu_ps(
            ox.as_mut_ptr(),
            _mm256_cvtpd_ps(_mm256_add_pd(x0, _mm256_set1_pd(m))),
        );
        _mm_storeu_ps(
            oy.as_mut_ptr(),
            _mm256_cvtpd_ps(_mm256_add_pd(y0, _mm256_set1_pd(m))),
        );
        [0, 1, 2, 3].map(|k| (ox[k], oy[k]))
    }

    /// `Phantom::sample_in` at eight texture positions.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn sample8(t: &[f32], tw: usize, idx: __m256i, fx: __m256, fy: __m256) -> __m256 {
        // SAFETY (the caller's): every index <= (th - 2) tw + tw - 2, so
        // idx + tw + 1 is in the texture.
        let p = t.as_ptr();
        let t0 = _mm256_i32gather_ps::<4>(p, idx);
        let t1 = _mm256_i32gather_ps::<4>(p.add(1), idx);
        let t2 = _mm256_i32gather_ps::<4>(p.add(tw), idx);
        let t3 = _mm256_i32gather_ps::<4>(p.add(tw + 1), idx);
        let one = _mm256_set1_ps(1.0);
        let (ofx, ofy) = (_mm256_sub_ps(one, fx), _mm256_sub_ps(one, fy));
        _mm256_add_ps(
            _mm256_mul_ps(
                _mm256_add_ps(_mm256_mul_ps(t0, ofx), _mm256_mul_ps(t1, fx)),
                ofy,
            ),
            _mm256_mul_ps(
                _mm256_add_ps(_mm256_mul_ps(t2, ofx), _mm256_mul_ps(t3, fx)),
                fy,
            ),
        )
    }

    /// `v * (1 - w) + b * w`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn blend(v: __m256, b: __m256, w: f32) -> __m256 {
        _mm256_add_ps(
            _mm256_mul_ps(v, _mm256_set1_ps(1.0 - w)),
            _mm256_mul_ps(b, _mm256_set1_ps(w)),
        )
    }

    /// `Phantom::rows` with AVX2 enabled, so that its full cells are
    /// `cell8`'s, inlined.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn rows(
        ph: &Phantom,
        grid: &[(f32, f32)],
        gw: usize,
        g0: usize,
        y0: usize,
        out: &mut [u8],
        seed: u64,
        mix: FrameMix,
    ) {
        ph.rows::<true>(grid, gw, g0, y0, out, seed, mix)
    }

    /// One full grid cell (8 pixels) of `render_rows`: from `a`, stepping
    /// by `d` per pixel; `noise` the cell's indices into the table of normal
    /// values, `pixel` the index of its first pixel in the image.
    #[target_feature(enable = "avx2")]
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn cell8(
        ph: &Phantom,
        a: (f32, f32),
        d: (f32, f32),
        noise: &[u32],
        pixel: usize,
        mix: FrameMix,
        conditions: bool,
        out: &mut [u8],
    ) {
        debug_assert!(out.len() == GRID && noise.len() == GRID);
        let (tw, th) = (ph.tw, ph.th);
        let kf = _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
        let sx = _mm256_add_ps(_mm256_set1_ps(a.0), _mm256_mul_ps(_mm256_set1_ps(d.0), kf));
        let sy = _mm256_add_ps(_mm256_set1_ps(a.1), _mm256_mul_ps(_mm256_set1_ps(d.1), kf));
        let zero = _mm256_setzero_ps();
        let x = _mm256_min_ps(_mm256_max_ps(sx, zero), _mm256_set1_ps((tw - 2) as f32));
        let y = _mm256_min_ps(_mm256_max_ps(sy, zero), _mm256_set1_ps((th - 2) as f32));
        let (xi, yi) = (_mm256_cvttps_epi32(x), _mm256_cvttps_epi32(y));
        let fx = _mm256_sub_ps(x, _mm256_cvtepi32_ps(xi));
        let fy = _mm256_sub_ps(y, _mm256_cvtepi32_ps(yi));
        let idx = _mm256_add_epi32(_mm256_mullo_epi32(yi, _mm256_set1_epi32(tw as i32)), xi);
        let mut v = sample8(&ph.tissue, tw, idx, fx, fy);
        if conditions {
            if mix.decorr_w > 0.0 && !ph.tissue_decorr.is_empty() {
                v = blend(v, sample8(&ph.tissue_decorr, tw, idx, fx, fy), mix.decorr_w);
            }
            if mix.oop_w > 0.0 && !ph.tissue_oop.is_empty() {
                v = blend(v, sample8(&ph.tissue_oop, tw, idx, fx, fy), mix.oop_w);
            }
            if mix.motion_w > 0.0 {
                if let Some(t) = ph.tissue_motion.get(mix.motion_k) {
                    v = blend(v, sample8(t, tw, idx, fx, fy), mix.motion_w);
                }
            }
            let flat = ph.params.conditions.flat as f32;
            if flat > 0.0 {
                let mean = _mm256_set1_ps(ph.tissue_mean);
                let keep = _mm256_set1_ps(1.0 - flat.min(1.0));
                v = _mm256_add_ps(mean, _mm256_mul_ps(_mm256_sub_ps(v, mean), keep));
            }
            v = _mm256_mul_ps(v, _mm256_set1_ps(mix.gain));
            if let Some(c) = ph.clutter.get(pixel..pixel + GRID) {
                v = _mm256_add_ps(v, _mm256_loadu_ps(c.as_ptr()));
            }
        }
        let sd = ph.params.noise as f32;
        if sd > 0.0 {
            // SAFETY: the indices are below NOISE_TABLE, the table's length.
            let ni = _mm256_loadu_si256(noise.as_ptr() as *const __m256i);
            let n = _mm256_i32gather_ps::<4>(ph.normals.as_ptr(), ni);
            v = _mm256_add_ps(v, _mm256_mul_ps(_mm256_set1_ps(sd), n));
        }
        // `(v + 0.5) as u8`: NaN and below 0 to 0, above 255 to 255, else
        // truncated.
        let r = _mm256_max_ps(_mm256_add_ps(v, _mm256_set1_ps(0.5)), zero);
        let r = _mm256_cvttps_epi32(_mm256_min_ps(r, _mm256_set1_ps(255.0)));
        let w16 = _mm_packus_epi32(_mm256_castsi256_si128(r), _mm256_extracti128_si256::<1>(r));
        _mm_storel_epi64(out.as_mut_ptr() as *mut __m128i, _mm_packus_epi16(w16, w16));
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

    /// Renders with the scalar loops and, where the CPU has AVX2, with the
    /// vector ones: the same bytes, for the plain phantom, every scanner-like
    /// condition, coupling, and a size whose rows end in a partial grid cell.
    #[test]
    fn vector_and_scalar_loops_render_the_same_pixels() {
        #[cfg(target_arch = "x86_64")]
        if !simd::available() {
            eprintln!("SKIPPED vector_and_scalar_loops_render_the_same_pixels: no AVX2 here");
            return;
        }
        let cases = [
            (128, 128, Conditions::default(), 0.0, 4.0),
            (100, 70, Conditions::default(), 0.0, 6.0),
            (96, 64, Conditions::default(), 0.5, 0.0),
            (
                100,
                90,
                Conditions {
                    decorr: 0.3,
                    oop: 0.3,
                    gain: 0.15,
                    clutter: 6.0,
                    motion: 0.5,
                    flat: 0.4,
                },
                0.25,
                18.0,
            ),
        ];
        for (width, height, conditions, coupling, noise) in cases {
            let ph = Phantom::new(PhantomParams {
                width,
                height,
                seed: 3,
                amp_px: 9.0,
                noise,
                conditions,
                coupling,
            });
            let (mut scalar, mut vector) = (vec![], vec![]);
            for i in 0..12u64 {
                let t = i as f64 * 1.7;
                // Poses past the calibrated range too, so that the map
                // reaches the texture's clamped edges.
                let pose = Pose {
                    p: 1.4 * (t * 0.9).sin(),
                    q: 1.2 * (t * 0.4).cos(),
                };
                let speed = i as f64 * 0.3;
                ph.render_with(pose, i, t, speed, false, &mut scalar);
                ph.render_with(pose, i, t, speed, true, &mut vector);
                assert_eq!(scalar.len(), width * height);
                let differ = scalar.iter().zip(&vector).filter(|(a, b)| a != b).count();
                assert_eq!(
                    differ, 0,
                    "{width}x{height} {conditions:?} coupling {coupling}: frame {i} differs in {differ} pixels"
                );
            }
        }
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
