//! Levels 0 and 1 as the one affine map they are, evaluated and differentiated on the host: the
//! training step's forward logits and the closed-form gradient of the mean cross-entropy with
//! respect to the head and to the composed feature kernel.
//!
//! # Why
//! There is no activation anywhere (docs/spec.md §1), so the logits are `z = X·U₀ᵀ + o`, with `U₀` the
//! head's 10 rows pushed back through the composed 5×5 feature convolution
//! ([`crate::model::HybridNet::composed_affine`]) and `o` the offsets the biases make. On the
//! device, `HybridNet::forward_collapsed` pushes the rows back through both 3×3 layers one after
//! the other and autodiff differentiates that: ~0.24 GFLOP a step (a `(10, 16, 28, 28)` row
//! image through 16→32 channels), framework overhead on top (timed: docs/performance.md, "Design numbers").
//! Through the composed kernel the same map needs a fiftieth of the multiply–adds, and
//! none of it needs a graph: this module computes it in float64 with faer's GEMMs.
//!
//! # What it computes
//! With `A` the head weight as `K` row images `(C₁, H′, W′)`, `a` its bias, `Kc (C₁, C, k, k)` and
//! `β (C₁)` the composed kernel and bias (`H′ = H − k + 1`), `X (B, C·H·W)` the images:
//! - `U₀[κ, c, y+p, x+q] = Σ_o A[κ, o, y, x]·Kc[o, c, p, q]` (the adjoint convolution),
//!   `o[κ] = a[κ] + Σ_{o,y,x} A[κ, o, y, x]·β[o]`, `z = X·U₀ᵀ + o`;
//! - for the seed `G = ∂L/∂z (B, K)`: `Ū₀ = Gᵀ·X`, `ā = Σ_b G[b, ·]`,
//!   `Ā[κ, o, y, x] = Σ_{c,p,q} Ū₀[κ, c, y+p, x+q]·Kc[o, c, p, q] + ā[κ]·β[o]`,
//!   `K̄c[o, c, p, q] = Σ_{κ,y,x} A[κ, o, y, x]·Ū₀[κ, c, y+p, x+q]`,
//!   `β̄[o] = Σ_κ ā[κ]·Σ_{y,x} A[κ, o, y, x]`.
//!
//! `HybridNet::loss_and_grads` takes `Ā, ā` as the head's gradients and seeds autodiff with
//! `⟨Kc, K̄c⟩ + ⟨β, β̄⟩`, which carries `K̄c, β̄` to both feature layers' parameters (level 0's
//! kernels, level 1's θ). Checked against the device's autodiff of `forward_collapsed` and against
//! the float64 reference (`backends/tests/collapsed.rs::the_host_affine_step_equals_autodiff_of_the_collapsed_map`; conformance `grad.level{0,1}` against
//! `grad.level{0,1}.single_pass` and `.layered`).
//!
//! Multiply–adds a step, `K = 10` outputs, `k = 5`: forward `K·C₁·C·k²·H′W′` (the push-back, 3.1 M
//! at `C = 1`) + `B·K·C·H·W` (the logits, 2.0 M at `B = 200`); backward `B·K·C·H·W` (`Ū₀`) +
//! `2·K·C₁·C·k²·H′W′` (`Ā` and `K̄c`); 13.5 M in all at `C = 1`, `B = 200` (27 MFLOP), against
//! ~120 M multiply–adds for the device's layered push-back and its backward.
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// The affine map's shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AffineShape {
    /// Outputs (logits), `K`.
    pub k: usize,
    /// Channels of the composed kernel's output, `C₁`.
    pub c1: usize,
    /// Input channels, `C`.
    pub c: usize,
    /// Image height and width.
    pub h: usize,
    /// Image width.
    pub w: usize,
    /// The composed kernel's size (5).
    pub ks: usize,
}

impl AffineShape {
    fn ho(&self) -> usize {
        self.h - self.ks + 1
    }
    fn wo(&self) -> usize {
        self.w - self.ks + 1
    }
    /// `H′·W′`, a row image's pixels per channel.
    fn hw_out(&self) -> usize {
        self.ho() * self.wo()
    }
    /// `C·H·W`, an image's values.
    pub fn input(&self) -> usize {
        self.c * self.h * self.w
    }
    /// `C·k²`, a composed kernel row.
    fn taps(&self) -> usize {
        self.c * self.ks * self.ks
    }
}

/// The head and the composed feature map on the host, float64, with `U₀` and the offsets made.
#[derive(Debug, Clone)]
pub struct HostAffine {
    /// Shapes.
    pub shape: AffineShape,
    /// Head weight `(K, C₁·H′·W′)`, row-major.
    a: Vec<f64>,
    /// Composed kernel `(C₁, C·k²)`, row-major.
    kc: Vec<f64>,
    /// Composed bias `(C₁)`.
    beta: Vec<f64>,
    /// `Σ_{y,x} A[κ, o, y, x]`, `(K, C₁)`.
    a_sums: Vec<f64>,
    /// `U₀ (K, C·H·W)`, row-major.
    pub u0: Vec<f64>,
    /// The offsets `o (K)`.
    pub offset: Vec<f64>,
}

/// The gradients of [`HostAffine::backward`].
#[derive(Debug, Clone)]
pub struct AffineGrads {
    /// `Ā`, the head weight's `(K, C₁·H′·W′)`.
    pub head_weight: Vec<f64>,
    /// `ā`, the head bias's `(K)`.
    pub head_bias: Vec<f64>,
    /// `K̄c`, the composed kernel's `(C₁, C, k, k)`.
    pub kernel: Vec<f64>,
    /// `β̄`, the composed bias's `(C₁)`.
    pub bias: Vec<f64>,
}

impl HostAffine {
    /// The map of head `(a_w, a_b)` and composed `(kc, beta)`: `U₀` and the offsets.
    ///
    /// # Panics
    /// When a slice's length does not match `shape`.
    pub fn new(shape: AffineShape, a_w: Vec<f64>, a_b: &[f64], kc: Vec<f64>, beta: Vec<f64>) -> Self {
        let s = shape;
        let (hw, taps) = (s.hw_out(), s.taps());
        assert_eq!(a_w.len(), s.k * s.c1 * hw, "head weight (K, C1*H'*W')");
        assert_eq!(a_b.len(), s.k);
        assert_eq!(kc.len(), s.c1 * taps, "composed kernel (C1, C*k*k)");
        assert_eq!(beta.len(), s.c1);
        let a_sums: Vec<f64> = a_w.chunks(hw).map(|r| r.iter().sum()).collect();
        let offset: Vec<f64> = (0..s.k).map(|k| a_b[k] + (0..s.c1).map(|o| a_sums[k * s.c1 + o] * beta[o]).sum::<f64>()).collect();
        let mut u0 = vec![0.0; s.k * s.input()];
        let mut t = vec![0.0; hw * taps];
        let kc_m = MatRef::from_row_major_slice(&kc, s.c1, taps);
        for k in 0..s.k {
            // T = A_κᵀ·Kc (H′W′ × C·k²), then scattered: U₀[κ, c, y+p, x+q] += T[(y, x), (c, p, q)].
            let a_k = MatRef::from_row_major_slice(&a_w[k * s.c1 * hw..(k + 1) * s.c1 * hw], s.c1, hw);
            matmul(MatMut::from_row_major_slice_mut(&mut t, hw, taps), Accum::Replace, a_k.transpose(), kc_m, 1.0, Par::Seq);
            col2im(&s, &t, &mut u0[k * s.input()..(k + 1) * s.input()]);
        }
        Self { shape, a: a_w, kc, beta, a_sums, u0, offset }
    }

    /// The logits `z = X·U₀ᵀ + o` of `images (B, C·H·W)`, row-major `(B, K)`.
    pub fn logits(&self, images: &[f64]) -> Vec<f64> {
        let s = self.shape;
        let b = images.len() / s.input();
        let mut z: Vec<f64> = (0..b).flat_map(|_| self.offset.iter().copied()).collect();
        matmul(
            MatMut::from_row_major_slice_mut(&mut z, b, s.k),
            Accum::Add,
            MatRef::from_row_major_slice(images, b, s.input()),
            MatRef::from_row_major_slice(&self.u0, s.k, s.input()).transpose(),
            1.0,
            Par::Seq,
        );
        z
    }

    /// The gradients for the seed `g = ∂L/∂z (B, K)` of the logits of `images`.
    pub fn backward(&self, images: &[f64], g: &[f64]) -> AffineGrads {
        let s = self.shape;
        let b = images.len() / s.input();
        let (hw, taps) = (s.hw_out(), s.taps());
        assert_eq!(g.len(), b * s.k, "seed (B, K)");
        let head_bias: Vec<f64> = (0..s.k).map(|k| (0..b).map(|i| g[i * s.k + k]).sum()).collect();
        // Ū₀ = Gᵀ·X (K × C·H·W).
        let mut u0bar = vec![0.0; s.k * s.input()];
        matmul(
            MatMut::from_row_major_slice_mut(&mut u0bar, s.k, s.input()),
            Accum::Replace,
            MatRef::from_row_major_slice(g, b, s.k).transpose(),
            MatRef::from_row_major_slice(images, b, s.input()),
            1.0,
            Par::Seq,
        );
        let mut head_weight = vec![0.0; s.k * s.c1 * hw];
        let mut kernel = vec![0.0; s.c1 * taps];
        let mut cols = vec![0.0; hw * taps];
        let kc_m = MatRef::from_row_major_slice(&self.kc, s.c1, taps);
        for k in 0..s.k {
            im2col(&s, &u0bar[k * s.input()..(k + 1) * s.input()], &mut cols);
            let cols_m = MatRef::from_row_major_slice(&cols, hw, taps);
            let out = &mut head_weight[k * s.c1 * hw..(k + 1) * s.c1 * hw];
            // Ā_κ = Kc·Colsᵀ + ā[κ]·β (C₁ × H′W′).
            for o in 0..s.c1 {
                out[o * hw..(o + 1) * hw].fill(head_bias[k] * self.beta[o]);
            }
            matmul(MatMut::from_row_major_slice_mut(out, s.c1, hw), Accum::Add, kc_m, cols_m.transpose(), 1.0, Par::Seq);
            // K̄c += A_κ·Cols (C₁ × C·k²).
            let a_k = MatRef::from_row_major_slice(&self.a[k * s.c1 * hw..(k + 1) * s.c1 * hw], s.c1, hw);
            matmul(MatMut::from_row_major_slice_mut(&mut kernel, s.c1, taps), if k == 0 { Accum::Replace } else { Accum::Add }, a_k, cols_m, 1.0, Par::Seq);
        }
        let bias: Vec<f64> = (0..s.c1).map(|o| (0..s.k).map(|k| head_bias[k] * self.a_sums[k * s.c1 + o]).sum()).collect();
        AffineGrads { head_weight, head_bias, kernel, bias }
    }
}

/// `img[c, y+p, x+q] += t[(y, x), (c, p, q)]` for one row image (`t` is `H′W′ × C·k²`).
fn col2im(s: &AffineShape, t: &[f64], img: &mut [f64]) {
    let (ho, wo, ks, taps) = (s.ho(), s.wo(), s.ks, s.taps());
    for y in 0..ho {
        for x in 0..wo {
            let row = &t[(y * wo + x) * taps..(y * wo + x + 1) * taps];
            for c in 0..s.c {
                for p in 0..ks {
                    let at = c * s.h * s.w + (y + p) * s.w + x;
                    let src = &row[(c * ks + p) * ks..(c * ks + p + 1) * ks];
                    for (d, v) in img[at..at + ks].iter_mut().zip(src) {
                        *d += v;
                    }
                }
            }
        }
    }
}

/// `cols[(y, x), (c, p, q)] = img[c, y+p, x+q]` for one row image.
fn im2col(s: &AffineShape, img: &[f64], cols: &mut [f64]) {
    let (ho, wo, ks, taps) = (s.ho(), s.wo(), s.ks, s.taps());
    for y in 0..ho {
        for x in 0..wo {
            let row = &mut cols[(y * wo + x) * taps..(y * wo + x + 1) * taps];
            for c in 0..s.c {
                for p in 0..ks {
                    let at = c * s.h * s.w + (y + p) * s.w + x;
                    row[(c * ks + p) * ks..(c * ks + p + 1) * ks].copy_from_slice(&img[at..at + ks]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut r = qcreep_params::rng::SplitMix64(seed);
        (0..n).map(|_| 2.0 * r.uniform() - 1.0).collect()
    }

    /// The map and its gradients against direct sums of the formulas in the module docs on a
    /// small shape (C = 2, 7×6 images, k = 3), and the gradients against central differences of
    /// `⟨G, z⟩` (linear in every argument, so the difference is exact up to rounding).
    #[test]
    fn the_affine_map_and_its_gradients_match_the_direct_sums() {
        let s = AffineShape { k: 3, c1: 2, c: 2, h: 7, w: 6, ks: 3 };
        let (ho, wo) = (s.h - s.ks + 1, s.w - s.ks + 1);
        let (a, ab, kc, beta) = (values(s.k * s.c1 * ho * wo, 1), values(s.k, 2), values(s.c1 * s.c * 9, 3), values(s.c1, 4));
        let b = 4;
        let x = values(b * s.input(), 5);
        let g = values(b * s.k, 6);
        let m = HostAffine::new(s, a.clone(), &ab, kc.clone(), beta.clone());
        // Direct: the features, then the head.
        let feat = |x: &[f64], kc: &[f64], beta: &[f64], n: usize| -> Vec<f64> {
            let mut f = vec![0.0; s.c1 * ho * wo];
            for o in 0..s.c1 {
                for y in 0..ho {
                    for xx in 0..wo {
                        let mut v = beta[o];
                        for c in 0..s.c {
                            for p in 0..s.ks {
                                for q in 0..s.ks {
                                    v += kc[((o * s.c + c) * s.ks + p) * s.ks + q] * x[n * s.input() + c * s.h * s.w + (y + p) * s.w + xx + q];
                                }
                            }
                        }
                        f[(o * ho + y) * wo + xx] = v;
                    }
                }
            }
            f
        };
        let logits = |a: &[f64], ab: &[f64], kc: &[f64], beta: &[f64]| -> Vec<f64> {
            (0..b).flat_map(|n| {
                let f = feat(&x, kc, beta, n);
                (0..s.k).map(move |k| ab[k] + f.iter().zip(&a[k * f.len()..(k + 1) * f.len()]).map(|(u, v)| u * v).sum::<f64>()).collect::<Vec<_>>()
            })
            .collect()
        };
        let want = logits(&a, &ab, &kc, &beta);
        let got = m.logits(&x);
        let err = want.iter().zip(&got).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-13, "logits: max |direct − host| {err:e}");
        let gr = m.backward(&x, &g);
        let obj = |a: &[f64], ab: &[f64], kc: &[f64], beta: &[f64]| logits(a, ab, kc, beta).iter().zip(&g).map(|(z, g)| z * g).sum::<f64>();
        let h = 1e-3;
        let mut worst = 0.0f64;
        let mut check = |name: &str, base: &[f64], grad: &[f64], f: &dyn Fn(&[f64]) -> f64| {
            for i in 0..base.len() {
                let (mut p, mut q) = (base.to_vec(), base.to_vec());
                p[i] += h;
                q[i] -= h;
                let fd = (f(&p) - f(&q)) / (2.0 * h);
                let e = (fd - grad[i]).abs();
                assert!(e < 1e-9, "{name}[{i}]: difference {fd} against {}", grad[i]);
                worst = worst.max(e);
            }
        };
        check("head weight", &a, &gr.head_weight, &|v| obj(v, &ab, &kc, &beta));
        check("head bias", &ab, &gr.head_bias, &|v| obj(&a, v, &kc, &beta));
        check("kernel", &kc, &gr.kernel, &|v| obj(&a, &ab, v, &beta));
        check("bias", &beta, &gr.bias, &|v| obj(&a, &ab, &kc, v));
        assert!(worst < 1e-9);
    }
}
