//! The level-2 readout over a set of images, and the cross-entropy floor that the state's norm
//! puts under the loss (issue 17, the `horizon` preset).
//!
//! # The floor
//! The head's logits are `z_k = p_k + b_k` (SPEC §4), with `p_k = |ψ_k|²` (`code` convention) or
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
//! without moving the biases: with `b = 0` it is `log(1 + 9/e) ≈ 1.4612` (SPEC §6's "≈1.46").
//! With complex parameters `r` is unbounded and the same bound with each image's own `r_i` still
//! holds, but it falls as `‖ψ‖²` grows: the loss can go as low as the norm lets it.
//! `readout_floor` in this module's tests checks the bound against random points of the set and
//! its attainment at `p = r·e_y`; `cli/tests/horizon.rs` checks it against trained models.
use crate::TrainError;
use crate::evaluate::batch_tensor;
use qcreep_backends::device::host;
use qcreep_backends::model::{Head, HybridNet};
use burn::tensor::Device;
use qcreep_backends::Precision;
use qcreep_data::datasets::Dataset;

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

/// The readout of `model` over the images `idx` of `ds`, in batches of `batch`; `None` below
/// level 2 (no state).
pub fn readout(model: &HybridNet, ds: &Dataset, idx: &[usize], batch: usize, device: &Device, p: Precision) -> Result<Option<Readout>, TrainError> {
    let Head::Dru(d) = &model.head else { return Ok(None) };
    let bias: Vec<f64> = host(&d.bias_re.val());
    let k = bias.len();
    let n = idx.len();
    let (mut loss, mut range, mut f1, mut fr) = (0.0, 0.0, 0.0, 0.0);
    let (mut nmin, mut nmax, mut nsum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    let (mut s1, mut s2) = (vec![0.0; k], vec![0.0; k]);
    for chunk in idx.chunks(batch.max(1)) {
        let x = batch_tensor(ds, chunk, device, p);
        let psi = d.state(model.features(x).flatten(1, 3));
        let norms = host(&psi.clone().norm_sqr().sum_dim(1));
        let z = host(&d.readout(psi));
        for (i, &img) in chunk.iter().enumerate() {
            let y = ds.labels[img] as usize;
            let zi = &z[i * k..(i + 1) * k];
            let m = zi.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = m + zi.iter().map(|v| (v - m).exp()).sum::<f64>().ln();
            loss += lse - zi[y];
            range += m - zi.iter().copied().fold(f64::INFINITY, f64::min);
            for (j, &v) in zi.iter().enumerate() {
                s1[j] += v;
                s2[j] += v * v;
            }
            let r = norms[i];
            nmin = nmin.min(r);
            nmax = nmax.max(r);
            nsum += r;
            f1 += ce_floor(&bias, y, 1.0);
            fr += ce_floor(&bias, y, r);
        }
    }
    if !loss.is_finite() {
        return Err(TrainError::NonFiniteLoss { lo: 0, hi: n, loss });
    }
    let nf = n.max(1) as f64;
    let logit_std = (0..k).map(|j| ((s2[j] - s1[j] * s1[j] / nf) / (nf - 1.0).max(1.0)).max(0.0).sqrt()).sum::<f64>() / k as f64;
    Ok(Some(Readout {
        images: n,
        loss: loss / nf,
        logit_range: range / nf,
        logit_std,
        psi_norm_sq_min: nmin,
        psi_norm_sq_mean: nsum / nf,
        psi_norm_sq_max: nmax,
        bias,
        ce_floor_unit: f1 / nf,
        ce_floor: fr / nf,
    }))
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
}
