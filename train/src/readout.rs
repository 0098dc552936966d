//! The level-2 readout over a set of images, and the cross-entropy floor that the state's norm
//! puts under the loss (the `horizon` preset).
//!
//! # The floor
//! The head's logits are `z_k = p_k + b_k` (docs/spec.md §4), with `p_k = |ψ_k|²` (`code` convention) or
//! `p_k = Σ_m |ψ_{8k+m}|²` (`paper`), k = 0..9. Either way `p_k ≥ 0` and `Σ_k p_k ≤ ‖ψ‖² =: r`
//! (ten of the basis states or blocks, out of 128). For an image of label `y` the loss is
//! `ℓ(p) = −z_y + log Σ_j e^{z_j}`. Its partial derivatives are `∂ℓ/∂p_j = σ_j > 0` for `j ≠ y`
//! and `∂ℓ/∂p_y = σ_y − 1 < 0` (σ the softmax), so over the set `{p ≥ 0, Σ p ≤ r}` the minimum
//! puts all the mass on the label, `p = r·e_y`:
//!
//! `ℓ ≥ f(b, y, r) = log(1 + Σ_{j≠y} e^{b_j − b_y − r})`.
//!
//! With real parameters the unitaries are unitary and `r = 1` for every image, so the mean of
//! `f(b, y_i, 1)` over the test labels is a floor under the test loss that no training can pass
//! without moving the biases: with `b = 0` it is `log(1 + 9/e) ≈ 1.4612` (docs/spec.md §6's "≈1.46").
//! With complex parameters `r` is unbounded and the same bound with each image's own `r_i` still
//! holds, but it falls as `‖ψ‖²` grows: the loss can go as low as the norm lets it.
//!
//! # No bias lowers it on a balanced test set
//! `f(b, y, 1)` is a log-sum-exp of affine functions of `b`, so convex in `b`, and its mean over a
//! class-balanced label set is symmetric under permuting the classes. A convex symmetric function
//! is least where all its arguments agree (average any minimiser over the permutations), and for
//! `b = c·1` the mean is `log(1 + 9/e) ≈ 1.4612`: no training of real parameters, biases
//! included, takes the test loss of a balanced set (Fashion-MNIST's, MNIST's, CIFAR-10's: 1,000
//! images a class) under 1.4612 (`floor_over_biases` below).
//! `readout_floor` in this module's tests checks the bound against random points of the set and
//! its attainment at `p = r·e_y`; `cli/tests/study.rs` (`level2_readout_and_its_floor_on_trained_models`)
//! checks it against trained models. The sums are taken during the test evaluation
//! ([`crate::evaluate::evaluate`], through [`ReadoutAcc`]), from the states and logits it scores.

/// `log(1 + Σ_{j≠y} e^{b_j − b_y − r})`: the least loss an image of label `y` can have when its
/// readout has total mass at most `r` (module docs). Computed without overflow.
pub fn ce_floor(bias: &[f64], y: usize, r: f64) -> f64 {
    let a: Vec<f64> = bias.iter().enumerate().filter(|&(j, _)| j != y).map(|(_, &b)| b - bias[y] - r).collect();
    let m = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return 0.0;
    }
    // log(1 + Σ e^{a_j}) = M + log(e^{−M} + Σ e^{a_j − M}), M = max(0, max a).
    let big = m.max(0.0);
    big + ((-big).exp() + a.iter().map(|&x| (x - big).exp()).sum::<f64>()).ln()
}

/// The readout of a level-2 model over a set of images (module docs): the study's record of it,
/// `qcreep_reports::study::ReadoutRecord` (images, loss, logit range and std, ‖ψ‖² min, mean
/// and max, the bias, and both floors).
pub use qcreep_reports::study::ReadoutRecord as Readout;

/// The readout sums over the images of an evaluation, batch by batch; [`evaluate`] feeds it at
/// level 2 from the same states and logits it scores, so the readout costs no second pass.
///
/// [`evaluate`]: crate::evaluate::evaluate
#[derive(Debug, Clone)]
pub struct ReadoutAcc {
    bias: Vec<f64>,
    scale: Option<f64>,
    n: usize,
    loss: f64,
    range: f64,
    floor_unit: f64,
    floor: f64,
    norm_min: f64,
    norm_max: f64,
    norm_sum: f64,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl ReadoutAcc {
    /// An empty sum for a head with this bias (its real part) and output scale (`None`: the
    /// plain readout, `s = 1`). With a scale the masses are `s·p`, of total at most `|s|·‖ψ‖²`,
    /// so both floors take `r = |s|·‖ψ‖²` (for `s < 0` the bound still holds: then
    /// `z_y ≤ b_y` and `z_j ≥ b_j − |s|r`; it is no longer attained).
    pub fn new(bias: Vec<f64>, scale: Option<f64>) -> Self {
        let k = bias.len();
        Self { bias, scale, n: 0, loss: 0.0, range: 0.0, floor_unit: 0.0, floor: 0.0, norm_min: f64::INFINITY, norm_max: f64::NEG_INFINITY, norm_sum: 0.0, sum: vec![0.0; k], sum_sq: vec![0.0; k] }
    }

    /// One batch: its logits (row-major, one row of K a image), each image's `‖ψ‖²` and label.
    pub fn add(&mut self, z: &[f64], norms: &[f64], labels: &[usize]) {
        let k = self.bias.len();
        for (i, (&y, &r)) in labels.iter().zip(norms).enumerate() {
            let zi = &z[i * k..(i + 1) * k];
            let m = zi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = m + zi.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
            self.loss += lse - zi[y];
            self.range += m - zi.iter().copied().fold(f64::INFINITY, f64::min);
            for (j, &v) in zi.iter().enumerate() {
                self.sum[j] += v;
                self.sum_sq[j] += v * v;
            }
            self.norm_min = self.norm_min.min(r);
            self.norm_max = self.norm_max.max(r);
            self.norm_sum += r;
            let s = self.scale.map_or(1.0, f64::abs);
            self.floor_unit += ce_floor(&self.bias, y, s);
            self.floor += ce_floor(&self.bias, y, s * r);
            self.n += 1;
        }
    }

    /// The means.
    pub fn finish(self) -> Readout {
        let (k, nf) = (self.bias.len(), self.n.max(1) as f64);
        let logit_std = (0..k).map(|j| ((self.sum_sq[j] - self.sum[j] * self.sum[j] / nf) / (nf - 1.0).max(1.0)).max(0.0).sqrt()).sum::<f64>() / k as f64;
        Readout {
            images: self.n,
            loss: self.loss / nf,
            logit_range: self.range / nf,
            logit_std,
            psi_norm_sq_min: self.norm_min,
            psi_norm_sq_mean: self.norm_sum / nf,
            psi_norm_sq_max: self.norm_max,
            bias: self.bias,
            ce_floor_unit: self.floor_unit / nf,
            ce_floor: self.floor / nf,
            scale: self.scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qcreep_params::rng::SplitMix64;

    fn ce(z: &[f64], y: usize) -> f64 {
        let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        m + z.iter().map(|v| (v - m).exp()).sum::<f64>().ln() - z[y]
    }

    #[test]
    fn readout_floor() {
        // Zero bias, unit norm: log(1 + 9/e).
        let zero = [0.0; 10];
        assert!((ce_floor(&zero, 3, 1.0) - (1.0 + 9.0 / std::f64::consts::E).ln()).abs() < 1e-15);
        assert!((ce_floor(&zero, 3, 1.0) - 1.4612).abs() < 1e-4);
        let mut rng = SplitMix64(17);
        let mut failures = Vec::new();
        for case in 0..200 {
            let bias: Vec<f64> = (0..10).map(|_| 3.0 * (rng.uniform() - 0.5)).collect();
            let y = rng.below(10) as usize;
            let r = if case % 2 == 0 { 1.0 } else { 4.0 * rng.uniform() };
            let f = ce_floor(&bias, y, r);
            // Attained at p = r e_y.
            let mut z = bias.clone();
            z[y] += r;
            if (ce(&z, y) - f).abs() > 1e-12 * f.max(1.0) {
                failures.push(format!("case {case}: at p = r e_y the loss is {} but the floor says {f}", ce(&z, y)));
            }
            // Never beaten on the set {p ≥ 0, Σ p ≤ r}: random points, vertices and the interior.
            for _ in 0..200 {
                let w: Vec<f64> = (0..10).map(|_| -rng.uniform().max(1e-300).ln()).collect();
                let mass = r * rng.uniform();
                let sum: f64 = w.iter().sum();
                let z: Vec<f64> = bias.iter().zip(&w).map(|(b, wi)| b + mass * wi / sum).collect();
                if ce(&z, y) < f - 1e-12 {
                    failures.push(format!("case {case}: a point of the set has loss {} below the floor {f}", ce(&z, y)));
                }
            }
            for j in 0..10 {
                let mut z = bias.clone();
                z[j] += r;
                if ce(&z, y) < f - 1e-12 {
                    failures.push(format!("case {case}: vertex {j} has loss {} below the floor {f}", ce(&z, y)));
                }
            }
        }
        // No overflow for large gaps.
        let mut big = [0.0; 10];
        big[0] = 800.0;
        assert!((ce_floor(&big, 1, 1.0) - (800.0 - 1.0)).abs() < 1e-9);
        assert!(ce_floor(&big, 0, 1.0) < 1e-300);
        assert!(failures.is_empty(), "{} failures, first: {}", failures.len(), failures[0]);
    }

    #[test]
    fn the_floor_of_a_scaled_readout() {
        // z = s·p + b with p ≥ 0, Σp ≤ r: the loss never goes under ce_floor(b, y, |s|·r), for
        // either sign of s, and for s > 0 it reaches it at p = r·e_y; ReadoutAcc records it.
        let mut rng = SplitMix64(31);
        let mut failures = Vec::new();
        for case in 0..300 {
            let bias: Vec<f64> = (0..10).map(|_| 2.0 * (rng.uniform() - 0.5)).collect();
            let y = rng.below(10) as usize;
            let r = 0.5 + 2.0 * rng.uniform();
            let s = if case % 3 == 0 { -4.0 * rng.uniform() } else { 8.0 * rng.uniform() };
            let f = ce_floor(&bias, y, s.abs() * r);
            if s > 0.0 {
                let mut z = bias.clone();
                z[y] += s * r;
                if (ce(&z, y) - f).abs() > 1e-12 * f.max(1.0) {
                    failures.push(format!("case {case}: at p = r e_y the loss is {} but the floor says {f}", ce(&z, y)));
                }
            }
            for _ in 0..100 {
                let w: Vec<f64> = (0..10).map(|_| -rng.uniform().max(1e-300).ln()).collect();
                let mass = r * rng.uniform();
                let sum: f64 = w.iter().sum();
                let z: Vec<f64> = bias.iter().zip(&w).map(|(b, wi)| b + s * mass * wi / sum).collect();
                if ce(&z, y) < f - 1e-12 {
                    failures.push(format!("case {case}: s = {s}: a point of the set has loss {} below the floor {f}", ce(&z, y)));
                }
            }
            let mut acc = ReadoutAcc::new(bias.clone(), Some(s));
            let mut z = bias.clone();
            z[(y + 1) % 10] += s * r;
            acc.add(&z, &[r], &[y]);
            let rec = acc.finish();
            let unit = ce_floor(&bias, y, s.abs());
            if (rec.ce_floor - f).abs() > 1e-15 * f.max(1.0) || (rec.ce_floor_unit - unit).abs() > 1e-15 * unit.max(1.0) || rec.scale != Some(s) {
                failures.push(format!("case {case}: ReadoutAcc recorded floors {} / {} and scale {:?}, expected {f} / {unit} and {s}", rec.ce_floor, rec.ce_floor_unit, rec.scale));
            }
        }
        assert!(failures.is_empty(), "{} failures, first: {}", failures.len(), failures[0]);
    }

    #[test]
    fn floor_over_biases() {
        // The mean floor over a balanced label set (one image a class) is at least log(1 + 9/e)
        // for any biases, with equality for equal biases (module docs): random and structured
        // biases, collected before asserting.
        let least = (1.0 + 9.0 / std::f64::consts::E).ln();
        let mean = |b: &[f64]| (0..10).map(|y| ce_floor(b, y, 1.0)).sum::<f64>() / 10.0;
        let mut rng = SplitMix64(23);
        let mut failures = Vec::new();
        for case in 0..2000 {
            let scale = [0.01, 0.3, 3.0, 30.0][case % 4];
            let mut b: Vec<f64> = (0..10).map(|_| scale * (rng.uniform() - 0.5)).collect();
            if case % 7 == 0 {
                b = vec![1.234; 10];
            }
            let m = mean(&b);
            let equal = b.iter().all(|&x| x == b[0]);
            if m < least - 1e-12 || (equal && (m - least).abs() > 1e-12) {
                failures.push(format!("case {case}: mean floor {m} against log(1 + 9/e) = {least} for biases {b:?}"));
            }
        }
        assert!(failures.is_empty(), "{} failures, first: {}", failures.len(), failures[0]);
    }
}
