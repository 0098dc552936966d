//! Deterministic random streams, fully specified here so that runs are reproducible across
//! machines and versions (no dependence on a crate's unstable generator).
//!
//! - [`SplitMix64`]: the sequential generator (Steele, Lea, Flood 2014). Uniform `[0, 1)` from the
//!   top 53 bits, standard normal by Box–Muller (one value per two uniforms).
//! - [`Key`]: a splittable key in the manner of `jax.random`: `split(n)` derives `n` independent
//!   child keys by hashing `(key, i)`; a stream is drawn from a key by seeding [`SplitMix64`] with it.
//!   The *structure* follows the authors' JAX notebooks (docs/spec.md §6); the bits are qcreep's own
//!   (not threefry), so a JAX run's exact values are not reproduced.
/// SplitMix64.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }
    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller, cosine branch).
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
    /// Uniform integer in `0..n` (`n ≥ 1`), by rejection (no modulo bias).
    pub fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - (u64::MAX % n);
        loop {
            let v = self.next_u64();
            if v < zone {
                return v % n;
            }
        }
    }
    /// A Fisher–Yates permutation of `0..n`.
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = self.below(i as u64 + 1) as usize;
            p.swap(i, j);
        }
        p
    }
}

/// The SplitMix64 output function (a bijective 64-bit mixer).
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A splittable key (`jax.random.PRNGKey` analogue).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Key(pub u64);

impl Key {
    /// `split(key, n)`.
    pub fn split(self, n: usize) -> Vec<Key> {
        (0..n as u64).map(|i| Key(mix(mix(self.0 ^ 0x5851_F42D_4C95_7F2D).wrapping_add(i.wrapping_mul(0x9E37_79B9_7F4A_7C15))))).collect()
    }
    /// The stream drawn from this key.
    pub fn stream(self) -> SplitMix64 {
        SplitMix64(mix(self.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_permutation_and_depends_on_the_seed() {
        let p = SplitMix64(3).permutation(1000);
        let mut s = p.clone();
        s.sort_unstable();
        assert_eq!(s, (0..1000).collect::<Vec<_>>());
        assert_ne!(p, SplitMix64(4).permutation(1000));
        assert_eq!(p, SplitMix64(3).permutation(1000));
    }

    #[test]
    fn split_keys_are_distinct_and_normal_moments_are_right() {
        let ks = Key(crate::DEFAULT_SEED).split(15);
        for (i, a) in ks.iter().enumerate() {
            for b in &ks[i + 1..] {
                assert_ne!(a, b);
            }
        }
        let mut r = ks[0].stream();
        let n = 200_000;
        let v: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // Standard errors: 1/√n ≈ 2.2e-3 for the mean, √(2/n) ≈ 3.2e-3 for the variance; 5σ bounds.
        assert!(mean.abs() < 0.012, "|mean| = {mean}");
        assert!((var - 1.0).abs() < 0.016, "var = {var}");
    }
}
