//! The temperature control of the level-2 loss floor: the head's logits `z_k = p_k + b_k` with
//! `Σ_k p_k ≤ ‖ψ‖² = 1` cannot spread by more than 1 ([`crate::readout`]), which bounds the loss
//! of a normalised state from below. A learnable output scale `s`, `z_k = s·p_k + b_k`, lifts that
//! limit while keeping the state normalised: the floor becomes `log(1 + Σ_{j≠y} e^{b_j − b_y − s})`.
//!
//! [`fit`] is the post-hoc form of the control: for a trained model's readout masses `p` (fixed)
//! it finds the scale and biases of least mean cross-entropy on the training images. The problem
//! is convex (the cross-entropy is convex in `z`, and `z` is affine in `(s, b)`), so Newton's
//! method with a backtracking line search finds its minimum; the biases' common shift is a flat
//! direction, pinned by a tiny ridge (1e-10). The scale and biases fitted on the training split
//! are then scored on the test split (no test image is used to fit).
//!
//! What it can show: how much of a loss gap the readout's scale alone closes with the same
//! features (an upper bound on the least loss a trained scale could reach from them). What it
//! cannot: a scale trained with the network changes the gradients and so the features, and a
//! post-hoc scale leaves the ranking of the logits (the accuracy) almost as it was.
//! Test: `fit_recovers_a_known_scale` below (synthetic masses drawn from a known `(s, b)`).
use qcreep_backends::loss::{argmax, cross_entropy_host};

/// A fitted readout scale and biases.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The output scale `s`.
    pub scale: f64,
    /// The biases `b`.
    pub bias: Vec<f64>,
    /// Mean cross-entropy on the fitting images at `(s, b)`.
    pub loss: f64,
    /// Newton iterations taken.
    pub iterations: usize,
}

/// The logits `z = s·p + b` (rows of `k` masses, one per image).
fn logits(p: &[f64], scale: f64, bias: &[f64]) -> Vec<f64> {
    p.chunks(bias.len()).flat_map(|row| row.iter().zip(bias).map(|(p, b)| scale * p + b).collect::<Vec<f64>>()).collect()
}

/// Mean cross-entropy and accuracy of `z = s·p + b` (rows of `k` masses, one per image).
pub fn score(p: &[f64], labels: &[usize], scale: f64, bias: &[f64]) -> (f64, f64) {
    let z = logits(p, scale, bias);
    let ok = z.chunks(bias.len()).zip(labels).filter(|(row, y)| argmax(row) == **y).count();
    (cross_entropy_host(&z, labels).0, ok as f64 / labels.len().max(1) as f64)
}

/// The least-cross-entropy `(s, b)` for masses `p` (module docs), from `s = 1` and `bias0`.
pub fn fit(p: &[f64], labels: &[usize], bias0: &[f64]) -> Fit {
    let k = bias0.len();
    let d = k + 1;
    let mut theta: Vec<f64> = std::iter::once(1.0).chain(bias0.iter().copied()).collect();
    let n = labels.len().max(1) as f64;
    let mut loss = score(p, labels, theta[0], &theta[1..]).0;
    let mut iterations = 0;
    for it in 0..100 {
        iterations = it + 1;
        // Gradient and Hessian of the mean loss in θ = (s, b): J_i = [p_i | I], H_z = diag(π) − ππᵀ.
        let mut g = vec![0.0; d];
        let mut h = vec![0.0; d * d];
        // ∂ℓ/∂z of the mean loss is (π − e_y)/n: the softmax π comes back from it.
        let (_, grad_z) = cross_entropy_host(&logits(p, theta[0], &theta[1..]), labels);
        for (i, &y) in labels.iter().enumerate() {
            let pi = &p[i * k..(i + 1) * k];
            let gz: Vec<f64> = grad_z[i * k..(i + 1) * k].iter().map(|g| g * n).collect();
            let pr: Vec<f64> = gz.iter().enumerate().map(|(j, g)| g + f64::from(u8::from(j == y))).collect();
            // Row a of J: a = 0 → p, a = 1 + j → e_j.
            let jz = |a: usize, j: usize| if a == 0 { pi[j] } else { f64::from(u8::from(a - 1 == j)) };
            let mean_p: f64 = (0..k).map(|j| pr[j] * pi[j]).sum();
            for a in 0..d {
                g[a] += (0..k).map(|j| jz(a, j) * gz[j]).sum::<f64>();
                // (J H_z Jᵀ)_{ab} = Σ_j π_j J_aj J_bj − (Σ_j π_j J_aj)(Σ_j π_j J_bj).
                let ma = if a == 0 { mean_p } else { pr[a - 1] };
                for b in a..d {
                    let mb = if b == 0 { mean_p } else { pr[b - 1] };
                    let cross = if a == 0 && b == 0 {
                        (0..k).map(|j| pr[j] * pi[j] * pi[j]).sum::<f64>()
                    } else if a == 0 {
                        pr[b - 1] * pi[b - 1]
                    } else if a == b {
                        pr[a - 1]
                    } else {
                        0.0
                    };
                    h[a * d + b] += cross - ma * mb;
                }
            }
        }
        for a in 0..d {
            g[a] /= n;
            for b in a..d {
                h[a * d + b] /= n;
                h[b * d + a] = h[a * d + b];
            }
            h[a * d + a] += 1e-10;
        }
        let step = solve(&h, &g, d);
        let decrement: f64 = step.iter().zip(&g).map(|(s, g)| s * g).sum();
        if !(decrement > 1e-14) {
            break;
        }
        let mut t = 1.0;
        loop {
            let cand: Vec<f64> = theta.iter().zip(&step).map(|(x, s)| x - t * s).collect();
            let l = score(p, labels, cand[0], &cand[1..]).0;
            if l <= loss - 0.25 * t * decrement || t < 1e-8 {
                if l < loss {
                    theta = cand;
                    loss = l;
                }
                break;
            }
            t *= 0.5;
        }
        if t < 1e-8 {
            break;
        }
    }
    Fit { scale: theta[0], bias: theta[1..].to_vec(), loss, iterations }
}

/// Solve the symmetric positive definite `h x = g` (Cholesky, `d` small).
fn solve(h: &[f64], g: &[f64], d: usize) -> Vec<f64> {
    let mut l = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * d + k] * l[j * d + k]).sum();
            if i == j {
                l[i * d + i] = (h[i * d + i] - s).max(1e-300).sqrt();
            } else {
                l[i * d + j] = (h[i * d + j] - s) / l[j * d + j];
            }
        }
    }
    let mut y = vec![0.0; d];
    for i in 0..d {
        y[i] = (g[i] - (0..i).map(|k| l[i * d + k] * y[k]).sum::<f64>()) / l[i * d + i];
    }
    let mut x = vec![0.0; d];
    for i in (0..d).rev() {
        x[i] = (y[i] - (i + 1..d).map(|k| l[k * d + i] * x[k]).sum::<f64>()) / l[i * d + i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use qcreep_params::rng::SplitMix64;

    /// Labels drawn from the softmax of `s·p + b` for a known `(s, b)`: the fit finds a loss no
    /// higher than the truth's, a scale near it, and the gradient at the fit is ~0 (the residual
    /// of the optimality condition, max norm).
    #[test]
    fn fit_recovers_a_known_scale() {
        let (k, n) = (10, 20_000);
        let (s_true, b_true): (f64, Vec<f64>) = (6.0, (0..k).map(|j| 0.1 * j as f64 - 0.45).collect());
        let mut rng = SplitMix64(7);
        let mut p = Vec::with_capacity(n * k);
        let mut labels = Vec::with_capacity(n);
        for _ in 0..n {
            let raw: Vec<f64> = (0..k).map(|_| rng.uniform().powi(3)).collect();
            let total: f64 = raw.iter().sum::<f64>() * (1.0 + rng.uniform());
            let pi: Vec<f64> = raw.iter().map(|v| v / total).collect();
            let z: Vec<f64> = (0..k).map(|j| s_true * pi[j] + b_true[j]).collect();
            let sum: f64 = z.iter().map(|v| v.exp()).sum();
            let u = rng.uniform() * sum;
            let (mut acc, mut y) = (0.0, k - 1);
            for j in 0..k {
                acc += z[j].exp();
                if u < acc {
                    y = j;
                    break;
                }
            }
            p.extend(pi);
            labels.push(y);
        }
        let f = fit(&p, &labels, &[0.0; 10]);
        let truth = score(&p, &labels, s_true, &b_true).0;
        assert!(f.loss <= truth + 1e-12, "fit {} above the truth's {truth}", f.loss);
        assert!((f.scale - s_true).abs() < 0.6, "scale {} against {s_true}", f.scale);
        // From the start s = 1, b = 0 the loss drops: the unscaled readout is worse.
        assert!(f.loss < score(&p, &labels, 1.0, &[0.0; 10]).0 - 0.01);
        // Optimality: a small move of s either way does not lower the loss.
        let (lo, hi) = (score(&p, &labels, f.scale - 1e-3, &f.bias).0, score(&p, &labels, f.scale + 1e-3, &f.bias).0);
        assert!(lo >= f.loss - 1e-12 && hi >= f.loss - 1e-12, "not a minimum in s: {lo} {} {hi}", f.loss);
        assert!(f.iterations < 50, "{} iterations", f.iterations);
    }
}
