//! A small deterministic random source (SplitMix64).
//!
//! The twin must be bit-identical for a given seed on every machine and every
//! version of its dependencies, so it carries its own generator rather than
//! depend on a crate whose stream may change between releases.

/// SplitMix64 (Steele, Lea & Flood 2014): fast, 64-bit state, passes BigCrush.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A generator from a seed.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// An independent stream derived from this seed and a label, so adding a
    /// consumer does not shift the numbers every other consumer sees.
    pub fn derive(seed: u64, label: u64) -> Self {
        let mut r = Rng::new(seed ^ label.wrapping_mul(0xA076_1D64_78BD_642F));
        r.next_u64();
        r
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.uniform() < p
    }

    /// Approximately standard normal: the sum of four uniforms, centred and
    /// scaled to unit variance (Irwin–Hall), from the four 16-bit lanes of one draw. Its tails stop at ±3.46σ, which
    /// suits the twin's noise and slip, at a tenth of Box–Muller's cost.
    pub fn normal(&mut self) -> f64 {
        let x = self.next_u64();
        let lanes = [x >> 48, (x >> 32) & 0xFFFF, (x >> 16) & 0xFFFF, x & 0xFFFF];
        let sum = lanes.iter().map(|&l| l as f64 + 0.5).sum::<f64>() * (1.0 / 65_536.0);
        (sum - 2.0) * 3f64.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_roughly_uniform() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        let xs: Vec<f64> = (0..10_000).map(|_| a.uniform()).collect();
        assert!(xs.iter().zip((0..).map(|_| b.uniform())).all(|(x, y)| *x == y));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.01);
        let mut n = Rng::new(7);
        let zs: Vec<f64> = (0..20_000).map(|_| n.normal()).collect();
        let m = zs.iter().sum::<f64>() / zs.len() as f64;
        let var = zs.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / zs.len() as f64;
        assert!(m.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {m} var {var}");
    }
}
