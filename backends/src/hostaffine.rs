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
//! # From the host parameters
//! [`HostModel`] takes the whole level-0/1 step to the host: the feature layers' kernels (Conv2d's
//! weights, or FlippedQuanv3x3's derived kernels by [`crate::hostquanv`]), their composition
//! ([`compose`], adjoint [`compose_adjoint`]), the map and its gradients, and every parameter's
//! gradient by state-dict name. The trainer calls it with its host parameters, so nothing goes
//! to a device; `HybridNet::loss_and_grads` calls it too (after reading the parameters back) for
//! real parameters, and otherwise (complex θ, `--expm taylor`) keeps the path below.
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
use qcreep_params::state::{HostArray, StateDict};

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

/// The two feature layers' 3×3 kernels as the one 5×5 kernel they compose to, on the host: the
/// float64 twin of [`crate::model::HybridNet::composed_affine`].
/// `K[o, c, a+i, b+j] = Σ_m K₁[o, m, i, j]·K₀[m, c, a, b]`, `β[o] = b₁[o] + Σ_{m,i,j} K₁[o, m, i, j]·b₀[m]`;
/// `K₀ (C₀, C, 3, 3)`, `K₁ (C₁, C₀, 3, 3)` → `K (C₁, C, 5, 5)`, `β (C₁)`. `C₁·C₀·C·81`
/// multiply–adds (41k at `C = 1`).
pub fn compose(k0: &[f64], b0: &[f64], k1: &[f64], b1: &[f64], dims: [usize; 3]) -> (Vec<f64>, Vec<f64>) {
    let [c, c0, c1] = dims;
    let mut k = vec![0.0; c1 * c * 25];
    for o in 0..c1 {
        for m in 0..c0 {
            let w1 = &k1[(o * c0 + m) * 9..(o * c0 + m + 1) * 9];
            for ch in 0..c {
                let w0 = &k0[(m * c + ch) * 9..(m * c + ch + 1) * 9];
                let out = &mut k[(o * c + ch) * 25..(o * c + ch + 1) * 25];
                for i in 0..3 {
                    for j in 0..3 {
                        let s = w1[i * 3 + j];
                        for a in 0..3 {
                            for b in 0..3 {
                                out[(a + i) * 5 + b + j] += s * w0[a * 3 + b];
                            }
                        }
                    }
                }
            }
        }
    }
    let beta = (0..c1).map(|o| b1[o] + (0..c0).map(|m| k1[(o * c0 + m) * 9..(o * c0 + m + 1) * 9].iter().sum::<f64>() * b0[m]).sum::<f64>()).collect();
    (k, beta)
}

/// The gradients of the layers' kernels and biases for the cotangents `(K̄, β̄)` of
/// [`compose`]: `K̄₀[m, c, a, b] = Σ_{o,i,j} K̄[o, c, a+i, b+j]·K₁[o, m, i, j]`,
/// `K̄₁[o, m, i, j] = Σ_{c,a,b} K̄[o, c, a+i, b+j]·K₀[m, c, a, b] + β̄[o]·b₀[m]`, `b̄₁ = β̄`,
/// `b̄₀[m] = Σ_o β̄[o]·Σ_{i,j} K₁[o, m, i, j]`. Returns `(K̄₀, b̄₀, K̄₁, b̄₁)`.
pub fn compose_adjoint(k0: &[f64], b0: &[f64], k1: &[f64], kbar: &[f64], bbar: &[f64], dims: [usize; 3]) -> [Vec<f64>; 4] {
    let [c, c0, c1] = dims;
    let (mut g0, mut g1) = (vec![0.0; c0 * c * 9], vec![0.0; c1 * c0 * 9]);
    for o in 0..c1 {
        for m in 0..c0 {
            let w1 = &k1[(o * c0 + m) * 9..(o * c0 + m + 1) * 9];
            let mut acc1 = [0.0; 9];
            for ch in 0..c {
                let w0 = &k0[(m * c + ch) * 9..(m * c + ch + 1) * 9];
                let kb = &kbar[(o * c + ch) * 25..(o * c + ch + 1) * 25];
                let acc0 = &mut g0[(m * c + ch) * 9..(m * c + ch + 1) * 9];
                for i in 0..3 {
                    for j in 0..3 {
                        let s = w1[i * 3 + j];
                        let mut t = 0.0;
                        for a in 0..3 {
                            for b in 0..3 {
                                let v = kb[(a + i) * 5 + b + j];
                                t += v * w0[a * 3 + b];
                                acc0[a * 3 + b] += v * s;
                            }
                        }
                        acc1[i * 3 + j] += t;
                    }
                }
            }
            let out = &mut g1[(o * c0 + m) * 9..(o * c0 + m + 1) * 9];
            for (d, v) in out.iter_mut().zip(acc1) {
                *d = v + bbar[o] * b0[m];
            }
        }
    }
    let gb0 = (0..c0).map(|m| (0..c1).map(|o| bbar[o] * k1[(o * c0 + m) * 9..(o * c0 + m + 1) * 9].iter().sum::<f64>()).sum()).collect();
    [g0, gb0, g1, bbar.to_vec()]
}

/// A feature layer's parameters on the host, as the step needs them.
enum HostLayer {
    /// Conv2d (levels 0): the kernel is the parameter.
    Conv { kernel: Vec<f64>, shape: Vec<usize> },
    /// FlippedQuanv3x3 (level 1), real θ: the derived kernel and its factors.
    Quanv(crate::hostquanv::DerivedKernels),
}

impl HostLayer {
    /// The layer under `layers.{l}` of `params`; `None` for complex parameters (the device path
    /// handles those) or a missing key.
    fn of(params: &StateDict, l: usize, level: u8) -> Option<(Self, Vec<f64>)> {
        let (w, b) = (params.get(&format!("layers.{l}.weight"))?, params.get(&format!("layers.{l}.bias"))?);
        if w.im.is_some() || b.im.is_some() {
            return None;
        }
        let layer = if level == 0 {
            HostLayer::Conv { kernel: w.re.clone(), shape: w.shape.clone() }
        } else {
            let [co, ci, _] = w.shape[..] else { return None };
            HostLayer::Quanv(crate::hostquanv::DerivedKernels::new(&w.re, co, ci))
        };
        Some((layer, b.re.clone()))
    }
    fn kernel(&self) -> &[f64] {
        match self {
            HostLayer::Conv { kernel, .. } => kernel,
            HostLayer::Quanv(d) => &d.kernel,
        }
    }
    /// `(C_out, C_in)`.
    fn channels(&self) -> (usize, usize) {
        match self {
            HostLayer::Conv { shape, .. } => (shape[0], shape[1]),
            HostLayer::Quanv(d) => (d.co, d.ci),
        }
    }
    /// The parameter's gradient for the kernel's cotangent.
    fn weight_grad(&self, kbar: Vec<f64>) -> HostArray {
        match self {
            HostLayer::Conv { shape, .. } => HostArray { shape: shape.clone(), re: kbar, im: None },
            HostLayer::Quanv(d) => HostArray { shape: vec![d.co, d.ci, crate::hostquanv::GENERATORS], re: d.adjoint(&kbar), im: None },
        }
    }
    /// The bias parameter's shape (`(C_out,)` for conv2d, `(C_out, 1)` for quanv).
    fn bias_shape(&self) -> Vec<usize> {
        match self {
            HostLayer::Conv { shape, .. } => vec![shape[0]],
            HostLayer::Quanv(d) => vec![d.co, 1],
        }
    }
}

/// A level-0/1 model from its host parameters, entirely on the host: both feature layers
/// ([`crate::hostquanv`] at level 1), their composition ([`compose`]) and the affine map.
pub struct HostModel {
    layers: [HostLayer; 2],
    biases: [Vec<f64>; 2],
    /// The affine map.
    pub map: HostAffine,
    /// The model's dtype, to which the logits are rounded.
    precision: crate::Precision,
}

impl HostModel {
    /// The model of `params` (a validated state dict of `level` ≤ 1, already rounded to
    /// `precision`) for images `(C, H, W)`; `None` where the host path does not apply: level 2,
    /// complex parameters. The arithmetic is float64; the logits are rounded to `precision`, so
    /// that what overflows the model's dtype on a device (a float32 logit past 3.4e38) is
    /// infinite here too.
    pub fn new(level: u8, params: &StateDict, image: [usize; 3], precision: crate::Precision) -> Option<Self> {
        if level > 1 {
            return None;
        }
        let [c, h, w] = image;
        let (l0, b0) = HostLayer::of(params, 0, level)?;
        let (l1, b1) = HostLayer::of(params, 1, level)?;
        let ((c0, _), (c1, _)) = (l0.channels(), l1.channels());
        let (kc, beta) = compose(l0.kernel(), &b0, l1.kernel(), &b1, [c, c0, c1]);
        let (hw, hb) = (params.get("layers.3.weight")?, params.get("layers.3.bias")?);
        let shape = AffineShape { k: hw.shape[0], c1, c, h, w, ks: 5 };
        if hw.re.len() != shape.k * c1 * (h - 4) * (w - 4) {
            return None;
        }
        let map = HostAffine::new(shape, hw.re.clone(), &hb.re, kc, beta);
        Some(Self { layers: [l0, l1], biases: [b0, b1], map, precision })
    }

    /// The logits `(B, K)` of `images (B, C·H·W)`, rounded to the model's dtype.
    pub fn logits(&self, images: &[f64]) -> Vec<f64> {
        let mut z = self.map.logits(images);
        z.iter_mut().for_each(|v| *v = self.precision.round(*v));
        z
    }

    /// The loss, the logits and every parameter's gradient by state-dict name for `images (B, C·H·W)`.
    pub fn loss_and_grads(&self, images: &[f64], labels: &[usize]) -> (f64, Vec<f64>, StateDict) {
        let z = self.logits(images);
        let (loss, seed) = crate::loss::cross_entropy_host(&z, labels);
        let g = self.map.backward(images, &seed);
        let s = self.map.shape;
        let c0 = self.layers[0].channels().0;
        let [k0b, b0b, k1b, b1b] = compose_adjoint(self.layers[0].kernel(), &self.biases[0], self.layers[1].kernel(), &g.kernel, &g.bias, [s.c, c0, s.c1]);
        let mut sd = StateDict::new();
        for (l, (kb, bb)) in [(k0b, b0b), (k1b, b1b)].into_iter().enumerate() {
            let layer = &self.layers[l];
            sd.insert(format!("layers.{l}.weight"), layer.weight_grad(kb));
            sd.insert(format!("layers.{l}.bias"), HostArray { shape: layer.bias_shape(), re: bb, im: None });
        }
        sd.insert("layers.3.weight".into(), HostArray { shape: vec![s.k, g.head_weight.len() / s.k], re: g.head_weight, im: None });
        sd.insert("layers.3.bias".into(), HostArray { shape: vec![s.k], re: g.head_bias, im: None });
        (loss, z, sd)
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
