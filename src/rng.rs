//! The one random generator of smg: SplitMix64 (Steele, Lea and Flood,
//! 2014), tiny, well mixed and fixed forever, so that a seed logged in a
//! session's manifest reproduces the same phantom noise, trajectory and
//! simulated people in any later version. It is ours, not a library's, so
//! that no dependency update can change a stream. Enough for noise and
//! simulation; not for anything that must be unpredictable.
//!
//! A layer-0 module (`docs/architecture.md`): it uses nothing of the crate.

/// The golden-ratio increment of SplitMix64.
pub const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// The stream of the phantom and of the simulated people: the state
    /// starts at `seed ^ GOLDEN`.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ GOLDEN)
    }

    /// The stream whose state starts at `state` itself (the trajectories').
    pub fn from_state(state: u64) -> Self {
        Self(state)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64's published first outputs for state 0 (the reference
    /// implementation's test vector), so the stream is the algorithm's.
    #[test]
    fn the_stream_is_splitmix64() {
        let mut r = Rng::from_state(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
        let mut a = Rng::new(5);
        let mut b = Rng::from_state(5 ^ GOLDEN);
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn uniform_is_in_range() {
        let mut r = Rng::new(1);
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            let v = r.between(-2.0, 3.0);
            assert!((-2.0..3.0).contains(&v));
        }
    }
}
