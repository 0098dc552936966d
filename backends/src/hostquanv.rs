//! FlippedQuanv3x3's derived kernel on the host, float64, and its adjoint in closed form: the
//! host twin of [`crate::layers::FlippedQuanv3x3::kernel`] differentiated by autodiff.
//!
//! # Why
//! At levels 0 and 1 the training step is the affine map of [`crate::hostaffine`]; at level 1 what
//! was left on the device was the map `θ → φ → K` of both quanv layers (544 SU(4) exponentials
//! at `C = 1`: `32·1 + 16·32` groups) and its backward through Burn's autodiff, a few thousand
//! small tensor operations a step for a few hundred thousand multiply–adds.
//!
//! # What it computes
//! For each group `g = (o, c)` with real `θ_g ∈ ℝ¹⁵` (docs/spec.md §2, §3):
//! - `H = Σ_j θ_j P_j` ([`crate::pauli::generator_host`]), `H = V Λ V†` (faer's Hermitian
//!   eigensolver, [`crate::eigen::faer_evd::eigh_hermitian`]),
//!   `φ = e^{iH}|00⟩ = Σ_k V[·, k] e^{iλ_k} conj(V[0, k])`;
//! - `K[j, k] = Re(conj φ_j φ_k)/C_in = (a_j a_k + b_j b_k)/C_in` for `j, k < 3`, `φ = a + ib`.
//!
//! The adjoint of a cotangent `K̄ (3×3)` (real pairs throughout: `z̄ = ∂L/∂Re z + i ∂L/∂Im z`, so
//! `dL = Re⟨z̄, dz⟩`):
//! - `φ̄_j = Σ_{k<3} (K̄_jk + K̄_kj) φ_k / C_in` for `j < 3`, `φ̄_3 = 0`; `Ū = φ̄ e₀ᵀ`;
//! - Daleckii–Krein: `dU = V (F ∘ V† dH V) V†` with the divided differences `F_jk = f[λ_j, λ_k]`
//!   of `f(x) = e^{ix}` ([`crate::eigen::phases_and_divided_differences`]), so
//!   `H̄ = V (conj F ∘ V† Ū V) V†`, and `V† Ū V = w·v₀` with `w = V† φ̄` and `v₀ = V[0, ·]`;
//! - `θ̄_j = Re⟨P_j, H̄⟩` ([`crate::pauli::generator_adjoint`]).
//!
//! Complex θ (the authors' PyTorch mode: generators off Hermitian after the first step) are not
//! handled here; the device path keeps them. Checked against autodiff of the device kernel
//! (`backends/tests/collapsed.rs::the_host_derived_kernel_and_its_adjoint_match_autodiff`).
//!
//! Work per group: the 4×4 Hermitian eigendecomposition, ~100 complex multiply–adds for `φ`,
//! ~200 for the adjoint, two length-4 transforms per X-mask for `H` and `θ̄`.
use crate::eigen::faer_evd::eigh_hermitian;
use crate::eigen::phases_and_divided_differences;
use crate::pauli::{generator_adjoint, generator_host};

/// Qubits of a quanv state.
const QUBITS: usize = 2;
/// `2^n`.
const D: usize = 4;
/// Parameters a group, `4^n − 1`.
pub const GENERATORS: usize = 15;

/// The derived kernels of one FlippedQuanv3x3 layer with the factors its adjoint needs.
#[derive(Debug, Clone)]
pub struct DerivedKernels {
    /// Output channels.
    pub co: usize,
    /// Input channels.
    pub ci: usize,
    /// `K (C_out, C_in, 3, 3)`, row-major.
    pub kernel: Vec<f64>,
    /// Per group: `λ (4)`.
    lam: Vec<f64>,
    /// Per group: `V (4×4)`, row-major, real and imaginary parts.
    vr: Vec<f64>,
    vi: Vec<f64>,
    /// Per group: `φ (4)`, real and imaginary parts.
    pr: Vec<f64>,
    pi: Vec<f64>,
}

impl DerivedKernels {
    /// The kernels of `theta (C_out, C_in, 15)`, real, row-major.
    ///
    /// # Panics
    /// If `theta` is not `co·ci·15` values.
    pub fn new(theta: &[f64], co: usize, ci: usize) -> Self {
        let g = co * ci;
        assert_eq!(theta.len(), g * GENERATORS, "θ (C_out, C_in, 15)");
        let (hr, hi) = generator_host(theta, None, QUBITS);
        let dd = D * D;
        let (mut lam, mut vr, mut vi) = (vec![0.0; g * D], vec![0.0; g * dd], vec![0.0; g * dd]);
        let (mut pr, mut pi) = (vec![0.0; g * D], vec![0.0; g * D]);
        let mut kernel = vec![0.0; g * 9];
        let inv = 1.0 / ci as f64;
        for q in 0..g {
            let (l, r, i) = eigh_hermitian(D, &hr[q * dd..(q + 1) * dd], &hi[q * dd..(q + 1) * dd]);
            // φ_r = Σ_k V_rk e^{iλ_k} conj(V_0k).
            for k in 0..D {
                let (c, s) = (l[k].cos(), l[k].sin());
                // e^{iλ} conj(V_0k)
                let (er, ei) = (c * r[k] + s * i[k], s * r[k] - c * i[k]);
                for row in 0..D {
                    let (a, b) = (r[row * D + k], i[row * D + k]);
                    pr[q * D + row] += a * er - b * ei;
                    pi[q * D + row] += a * ei + b * er;
                }
            }
            let (a, b) = (&pr[q * D..q * D + 3], &pi[q * D..q * D + 3]);
            for j in 0..3 {
                for k in 0..3 {
                    kernel[q * 9 + j * 3 + k] = (a[j] * a[k] + b[j] * b[k]) * inv;
                }
            }
            lam[q * D..(q + 1) * D].copy_from_slice(&l);
            vr[q * dd..(q + 1) * dd].copy_from_slice(&r);
            vi[q * dd..(q + 1) * dd].copy_from_slice(&i);
        }
        Self { co, ci, kernel, lam, vr, vi, pr, pi }
    }

    /// `θ̄ (C_out, C_in, 15)` for the cotangent `kbar (C_out, C_in, 3, 3)` of [`Self::kernel`].
    ///
    /// # Panics
    /// If `kbar` is not `co·ci·9` values.
    pub fn adjoint(&self, kbar: &[f64]) -> Vec<f64> {
        let g = self.co * self.ci;
        assert_eq!(kbar.len(), g * 9, "K̄ (C_out, C_in, 3, 3)");
        let dd = D * D;
        let inv = 1.0 / self.ci as f64;
        let (mut hbr, mut hbi) = (vec![0.0; g * dd], vec![0.0; g * dd]);
        for q in 0..g {
            let kb = &kbar[q * 9..(q + 1) * 9];
            let (pr, pi) = (&self.pr[q * D..(q + 1) * D], &self.pi[q * D..(q + 1) * D]);
            let (mut fr, mut fi) = ([0.0; D], [0.0; D]);
            for j in 0..3 {
                for k in 0..3 {
                    let s = (kb[j * 3 + k] + kb[k * 3 + j]) * inv;
                    fr[j] += s * pr[k];
                    fi[j] += s * pi[k];
                }
            }
            let (vr, vi) = (&self.vr[q * dd..(q + 1) * dd], &self.vi[q * dd..(q + 1) * dd]);
            // w = V† φ̄.
            let (mut wr, mut wi) = ([0.0; D], [0.0; D]);
            for j in 0..D {
                for r in 0..D {
                    let (a, b) = (vr[r * D + j], -vi[r * D + j]);
                    wr[j] += a * fr[r] - b * fi[r];
                    wi[j] += a * fi[r] + b * fr[r];
                }
            }
            let (_, _, dr, di) = phases_and_divided_differences(&self.lam[q * D..(q + 1) * D], 1.0);
            // N = conj(F) ∘ (w v₀), v₀ = V[0, ·].
            let (mut nr, mut ni) = ([0.0; 16], [0.0; 16]);
            for j in 0..D {
                for k in 0..D {
                    let (mr, mi) = (wr[j] * vr[k] - wi[j] * vi[k], wr[j] * vi[k] + wi[j] * vr[k]);
                    let (cr, ci) = (dr[j * D + k], -di[j * D + k]);
                    nr[j * D + k] = cr * mr - ci * mi;
                    ni[j * D + k] = cr * mi + ci * mr;
                }
            }
            // H̄ = V N V†: T = V N, then T V†.
            let (mut tr, mut ti) = ([0.0; 16], [0.0; 16]);
            for r in 0..D {
                for k in 0..D {
                    for j in 0..D {
                        let (a, b) = (vr[r * D + j], vi[r * D + j]);
                        tr[r * D + k] += a * nr[j * D + k] - b * ni[j * D + k];
                        ti[r * D + k] += a * ni[j * D + k] + b * nr[j * D + k];
                    }
                }
            }
            let (hr, hi) = (&mut hbr[q * dd..(q + 1) * dd], &mut hbi[q * dd..(q + 1) * dd]);
            for r in 0..D {
                for c in 0..D {
                    for k in 0..D {
                        // conj(V_ck)
                        let (a, b) = (vr[c * D + k], -vi[c * D + k]);
                        hr[r * D + c] += tr[r * D + k] * a - ti[r * D + k] * b;
                        hi[r * D + c] += tr[r * D + k] * b + ti[r * D + k] * a;
                    }
                }
            }
        }
        generator_adjoint(&hbr, &hbi, QUBITS).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut r = qcreep_params::rng::SplitMix64(seed);
        (0..n).map(|_| 2.0 * r.uniform() - 1.0).collect()
    }

    /// Invariants of the states and the kernel: `‖φ‖₂ = 1` (e^{iH} is unitary), `K` symmetric
    /// positive semidefinite with `tr K = (1 − |φ_3|²)/C_in`; the adjoint against central
    /// differences of `⟨K̄, K(θ)⟩` (step 1e-6, tolerance 1e-7 absolute: the difference's
    /// truncation error is ~h²·‖∂³K‖).
    #[test]
    fn the_states_are_unit_and_the_adjoint_matches_central_differences() {
        let (co, ci) = (3, 2);
        let theta = values(co * ci * GENERATORS, 1);
        let kbar = values(co * ci * 9, 2);
        let dk = DerivedKernels::new(&theta, co, ci);
        let mut failures = Vec::new();
        for q in 0..co * ci {
            let norm: f64 = (0..D).map(|r| dk.pr[q * D + r].powi(2) + dk.pi[q * D + r].powi(2)).sum();
            if (norm - 1.0).abs() > 1e-14 {
                failures.push(format!("group {q}: ‖φ‖² − 1 = {:.2e}", norm - 1.0));
            }
            let k = &dk.kernel[q * 9..(q + 1) * 9];
            let asym = (0..3).flat_map(|j| (0..3).map(move |l| (j, l))).map(|(j, l)| (k[j * 3 + l] - k[l * 3 + j]).abs()).fold(0.0, f64::max);
            let trace = k[0] + k[4] + k[8];
            let tail = dk.pr[q * D + 3].powi(2) + dk.pi[q * D + 3].powi(2);
            if asym > 0.0 || (trace - (1.0 - tail) / ci as f64).abs() > 1e-14 {
                failures.push(format!("group {q}: asymmetry {asym:.2e}, trace {trace} against {}", (1.0 - tail) / ci as f64));
            }
        }
        let grad = dk.adjoint(&kbar);
        let obj = |t: &[f64]| DerivedKernels::new(t, co, ci).kernel.iter().zip(&kbar).map(|(a, b)| a * b).sum::<f64>();
        let h = 1e-6;
        for j in 0..theta.len() {
            let (mut p, mut m) = (theta.clone(), theta.clone());
            p[j] += h;
            m[j] -= h;
            let fd = (obj(&p) - obj(&m)) / (2.0 * h);
            if (fd - grad[j]).abs() > 1e-7 {
                failures.push(format!("θ̄[{j}]: difference {fd:.9} against {:.9}", grad[j]));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }
}
