//! The level-2 feature stack as the one square convolution it composes to
//! ([`crate::model::HybridNet::features_composed`]), evaluated per sample on the host inside the
//! re-upload loop's tasks ([`crate::hostdru`]), with its kernel gradient.
//!
//! # Why
//! On the device the composed 5×5 convolution of a batch of 200 images is 125 MFLOP, but as
//! im2col + GEMM it writes and reads the `(C·25, B·784)` column matrix, the `(C_1, B·784)` output
//! and its transposed copy through memory (docs/performance.md, "Design numbers"). The host pass needs the features only a group of samples at a
//! time, to build the data Hamiltonians, and returns only their cotangent: computed where they
//! are used, one sample's image (4 KB) and feature map (100 KB in float64) stay in cache, and
//! neither the features nor their cotangent ever exist as batch tensors.
//!
//! # What it computes
//! `y[o, r, q] = β[o] + Σ_{c,a,b} K[o, c, a, b] · x[c, r + a, q + b]` (cross-correlation, stride
//! 1, no padding), and for a cotangent `ȳ`, `K̄[o, c, a, b] = Σ_{r,q} ȳ[o, r, q] · x[c, r + a, q + b]`,
//! `β̄[o] = Σ_{r,q} ȳ[o, r, q]`, in float64. Multiply–adds a sample, each way:
//! `C_out·C·k²·(H−k+1)(W−k+1)` (313,600 at level 2 on one channel). The batch's `K̄, β̄` are the
//! per-sample sums added in sample order, so the result does not depend on the thread count.
//! `HybridNet::loss_and_grads` seeds autodiff with `⟨K, K̄⟩ + ⟨β, β̄⟩`, which carries them to both
//! layers' parameters. Checked against Burn's `conv2d` and its autodiff by
//! `backends/tests/deferred.rs` (every gradient of the training step against one backward) and
//! the unit tests below.

/// Output columns are padded to a multiple of this (the widest vector: eight float64 lanes).
const CHUNK: usize = 8;
/// Output channels a register block.
const OBLOCK: usize = 8;
/// Kernel taps a register block of the kernel gradient (`OBLOCK × TAPS` sums in registers).
const TAPS: usize = 3;

/// A batch of images and the square kernel they meet, on the host, float64.
#[derive(Debug, Clone)]
pub struct ImageConv {
    /// Samples.
    pub b: usize,
    /// Input channels.
    pub c: usize,
    /// Image height.
    pub h: usize,
    /// Image width.
    pub w: usize,
    /// Output channels.
    pub co: usize,
    /// Kernel size.
    pub k: usize,
    /// `B·C·H·W`, row-major.
    images: Vec<f64>,
    /// `C_out·C·k·k`, row-major.
    kernel: Vec<f64>,
    /// `C_out`.
    bias: Vec<f64>,
}

/// The row width of the padded buffers: the output width rounded up to [`CHUNK`].
fn padded(wo: usize) -> usize {
    wo.div_ceil(CHUNK) * CHUNK
}

impl ImageConv {
    /// `images (B·C·H·W)`, `kernel (C_out·C·k·k)`, `bias (C_out)`, row-major.
    ///
    /// # Panics
    /// If a length does not match the dimensions or the kernel is larger than the image (the
    /// model's shapes are fixed by its layers; this is not input validation).
    pub fn new(dims: [usize; 6], images: Vec<f64>, kernel: Vec<f64>, bias: Vec<f64>) -> Self {
        let [b, c, h, w, co, k] = dims;
        assert!(k >= 1 && k <= h && k <= w, "a {k}×{k} kernel on {h}×{w} images");
        assert_eq!(images.len(), b * c * h * w, "images");
        assert_eq!(kernel.len(), co * c * k * k, "kernel");
        assert_eq!(bias.len(), co, "bias");
        Self { b, c, h, w, co, k, images, kernel, bias }
    }

    /// Output height and width.
    pub fn out_hw(&self) -> (usize, usize) {
        (self.h - self.k + 1, self.w - self.k + 1)
    }

    /// Features a sample: `C_out·(H−k+1)·(W−k+1)`.
    pub fn features(&self) -> usize {
        let (ho, wo) = self.out_hw();
        self.co * ho * wo
    }

    /// Length of the kernel cotangent followed by the bias cotangent ([`Self::grad_of`]).
    pub fn grad_len(&self) -> usize {
        self.kernel.len() + self.co
    }

    /// Sample `s`'s image rows, each padded with zeros to `W + CHUNK` so that every register
    /// block of the output reads inside the buffer.
    fn padded_image(&self, s: usize) -> (Vec<f64>, usize) {
        let (c, h, w) = (self.c, self.h, self.w);
        let pw = w + CHUNK;
        let mut x = vec![0.0; c * h * pw];
        for (row, src) in x.chunks_exact_mut(pw).zip(self.images[s * c * h * w..(s + 1) * c * h * w].chunks_exact(w)) {
            row[..w].copy_from_slice(src);
        }
        (x, pw)
    }

    /// Sample `s`'s features `(C_out, H−k+1, W−k+1)`, row-major, into `out`.
    ///
    /// # Shapes
    /// `out`: [`Self::features`].
    pub fn forward_of(&self, s: usize, out: &mut [f64]) {
        assert_eq!(out.len(), self.features(), "features");
        pulp::Arch::new().dispatch(Forward { conv: self, s, out });
    }

    /// Adds sample `s`'s `K̄` (`C_out·C·k·k`) then `β̄` (`C_out`) for the features' cotangent
    /// `ybar` (widened by `wide`) to `acc`.
    ///
    /// # Shapes
    /// `ybar`: [`Self::features`]; `acc`: [`Self::grad_len`].
    pub fn grad_of<E: Copy>(&self, s: usize, ybar: &[E], wide: impl Fn(E) -> f64, acc: &mut [f64]) {
        assert_eq!(ybar.len(), self.features(), "cotangent");
        assert_eq!(acc.len(), self.grad_len(), "gradient");
        let (ho, wo) = self.out_hw();
        let wp = padded(wo);
        // ȳ with its rows padded by zeros: the padded columns add nothing.
        let mut yb = vec![0.0f64; self.co.div_ceil(OBLOCK) * OBLOCK * ho * wp];
        for (row, src) in yb.chunks_exact_mut(wp).zip(ybar.chunks_exact(wo)) {
            for (o, x) in row.iter_mut().zip(src) {
                *o = wide(*x);
            }
        }
        pulp::Arch::new().dispatch(Grad { conv: self, s, yb: &yb, acc });
    }
}

struct Forward<'a> {
    conv: &'a ImageConv,
    s: usize,
    out: &'a mut [f64],
}

/// A vector of `S::f64s` from the first lanes of `x` (an unaligned load).
#[inline(always)]
fn load<S: pulp::Simd>(x: &[f64]) -> S::f64s {
    let lanes = core::mem::size_of::<S::f64s>() / 8;
    pulp::bytemuck::pod_read_unaligned(pulp::bytemuck::cast_slice(&x[..lanes]))
}

impl pulp::WithSimd for Forward<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Forward { conv, s, out } = self;
        let (c, h, co, k) = (conv.c, conv.h, conv.co, conv.k);
        let (ho, wo) = conv.out_hw();
        let wp = padded(wo);
        let lanes = core::mem::size_of::<S::f64s>() / 8;
        let (x, pw) = conv.padded_image(s);
        let kk = c * k * k;
        let mut row = vec![0.0f64; OBLOCK * wp];
        for ob in (0..co).step_by(OBLOCK) {
            let oc = (co - ob).min(OBLOCK);
            // The block's kernel taps, channel-minor: kt[t][o], zero for missing channels.
            let mut kt = vec![[0.0f64; OBLOCK]; kk];
            for (t, tap) in kt.iter_mut().enumerate() {
                for (o, v) in tap.iter_mut().enumerate().take(oc) {
                    *v = conv.kernel[(ob + o) * kk + t];
                }
            }
            let mut bias = [0.0f64; OBLOCK];
            bias[..oc].copy_from_slice(&conv.bias[ob..ob + oc]);
            for r in 0..ho {
                for q0 in (0..wp).step_by(lanes) {
                    let mut acc: [S::f64s; OBLOCK] = core::array::from_fn(|o| simd.splat_f64s(bias[o]));
                    let mut t = 0;
                    for ci in 0..c {
                        for a in 0..k {
                            let base = (ci * h + r + a) * pw + q0;
                            for bb in 0..k {
                                let xv = load::<S>(&x[base + bb..]);
                                let kv = &kt[t];
                                for o in 0..OBLOCK {
                                    acc[o] = simd.mul_add_e_f64s(simd.splat_f64s(kv[o]), xv, acc[o]);
                                }
                                t += 1;
                            }
                        }
                    }
                    for (o, v) in acc.iter().enumerate() {
                        row[o * wp + q0..o * wp + q0 + lanes].copy_from_slice(pulp::bytemuck::cast_slice(core::slice::from_ref(v)));
                    }
                }
                for o in 0..oc {
                    let d = ((ob + o) * ho + r) * wo;
                    out[d..d + wo].copy_from_slice(&row[o * wp..o * wp + wo]);
                }
            }
        }
    }
}

struct Grad<'a> {
    conv: &'a ImageConv,
    s: usize,
    yb: &'a [f64],
    acc: &'a mut [f64],
}

impl pulp::WithSimd for Grad<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let Grad { conv, s, yb, acc } = self;
        let (c, co, k) = (conv.c, conv.co, conv.k);
        let (ho, wo) = conv.out_hw();
        let wp = padded(wo);
        let lanes = core::mem::size_of::<S::f64s>() / 8;
        let (x, pw) = conv.padded_image(s);
        let kk = c * k * k;
        // Each tap's offset into the padded image.
        let offs: Vec<usize> = (0..c).flat_map(|ci| (0..k).flat_map(move |a| (0..k).map(move |bb| (ci * conv.h + a) * pw + bb))).collect();
        for ob in (0..co).step_by(OBLOCK) {
            let oc = (co - ob).min(OBLOCK);
            let yo = ob * ho * wp;
            // K̄ = Ȳ·Xᵀ (X the shifted views) as a register-blocked product: OBLOCK channels ×
            // TAPS taps of sums in registers, the vector lanes over the output columns.
            for t0 in (0..kk).step_by(TAPS) {
                let tn = (kk - t0).min(TAPS);
                let mut sum: [[S::f64s; TAPS]; OBLOCK] = [[simd.splat_f64s(0.0); TAPS]; OBLOCK];
                let mut off = [0usize; TAPS];
                for (j, o) in off.iter_mut().enumerate() {
                    // Missing taps of the last block repeat the first (their sums are dropped).
                    *o = offs[t0 + if j < tn { j } else { 0 }];
                }
                for r in 0..ho {
                    for q0 in (0..wp).step_by(lanes) {
                        let xv: [S::f64s; TAPS] = core::array::from_fn(|j| load::<S>(&x[off[j] + r * pw + q0..]));
                        for (o, so) in sum.iter_mut().enumerate() {
                            let yv = load::<S>(&yb[yo + (o * ho + r) * wp + q0..]);
                            for j in 0..TAPS {
                                so[j] = simd.mul_add_e_f64s(yv, xv[j], so[j]);
                            }
                        }
                    }
                }
                for (o, so) in sum.iter().enumerate().take(oc) {
                    for j in 0..tn {
                        acc[(ob + o) * kk + t0 + j] += simd.reduce_sum_f64s(so[j]);
                    }
                }
            }
            // β̄: the plain sums of ȳ's rows (padding is zero).
            for o in 0..oc {
                let base = yo + o * ho * wp;
                acc[co * kk + ob + o] += yb[base..base + ho * wp].iter().sum::<f64>();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: u64, n: usize) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    /// The definition, term by term.
    fn direct(cv: &ImageConv, s: usize) -> Vec<f64> {
        let (ho, wo) = cv.out_hw();
        let (c, h, w, k) = (cv.c, cv.h, cv.w, cv.k);
        let mut y = vec![0.0; cv.features()];
        for o in 0..cv.co {
            for r in 0..ho {
                for q in 0..wo {
                    let mut t = cv.bias[o];
                    for ci in 0..c {
                        for a in 0..k {
                            for b in 0..k {
                                t += cv.kernel[((o * c + ci) * k + a) * k + b] * cv.images[((s * c + ci) * h + r + a) * w + q + b];
                            }
                        }
                    }
                    y[(o * ho + r) * wo + q] = t;
                }
            }
        }
        y
    }

    /// Shapes with partial register blocks of channels (co = 11) and columns (wo = 28, 13).
    fn cases() -> Vec<ImageConv> {
        [[2usize, 1, 32, 32, 16, 5], [2, 3, 17, 15, 11, 3], [1, 2, 6, 9, 3, 6]]
            .into_iter()
            .enumerate()
            .map(|(i, d)| {
                let [b, c, h, w, co, k] = d;
                ImageConv::new(d, lcg(i as u64 + 1, b * c * h * w), lcg(i as u64 + 7, co * c * k * k), lcg(i as u64 + 9, co))
            })
            .collect()
    }

    #[test]
    fn forward_is_the_cross_correlation() {
        let mut failures = Vec::new();
        for cv in cases() {
            for s in 0..cv.b {
                let mut y = vec![f64::NAN; cv.features()];
                cv.forward_of(s, &mut y);
                let want = direct(&cv, s);
                // Max-norm error against the same sums in another order: rounding only.
                let e = y.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                if !(e <= 1e-13) {
                    failures.push(format!("{:?} sample {s}: ‖Δ‖_max = {e:.2e}", [cv.c, cv.h, cv.w, cv.co, cv.k]));
                }
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    /// `⟨ȳ, y(K, β)⟩` is linear in `(K, β)` (its affine part aside), so its gradient is exact:
    /// `⟨ȳ, y(K + δ) − y(K)⟩ = ⟨K̄, δ⟩` for any `δ`, checked for the unit vector of every entry.
    #[test]
    fn gradient_is_the_adjoint_of_the_forward() {
        let mut failures = Vec::new();
        for cv in cases() {
            for s in 0..cv.b {
                let ybar = lcg(99 + s as u64, cv.features());
                let mut g = vec![0.0; cv.grad_len()];
                cv.grad_of(s, &ybar, |x| x, &mut g);
                let mut base = vec![0.0; cv.features()];
                cv.forward_of(s, &mut base);
                for j in 0..cv.grad_len() {
                    let mut p = cv.clone();
                    if j < p.kernel.len() {
                        p.kernel[j] += 1.0;
                    } else {
                        p.bias[j - p.kernel.len()] += 1.0;
                    }
                    let mut y = vec![0.0; cv.features()];
                    p.forward_of(s, &mut y);
                    let d: f64 = y.iter().zip(&base).zip(&ybar).map(|((a, b), yb)| (a - b) * yb).sum();
                    let scale: f64 = ybar.iter().map(|v| v.abs()).sum();
                    if (d - g[j]).abs() > 1e-12 * scale {
                        failures.push(format!("{:?} sample {s} entry {j}: {d} vs {}", [cv.c, cv.h, cv.w, cv.co, cv.k], g[j]));
                    }
                }
            }
        }
        assert!(failures.is_empty(), "{} of them:\n{}", failures.len(), failures[..failures.len().min(10)].join("\n"));
    }
}
