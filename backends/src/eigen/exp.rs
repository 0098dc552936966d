//! Exponentials by eigendecomposition, with an analytic (Daleckii–Krein) backward that Burn's
//! autodiff composes with the rest of the model.
//!
//! - [`EighEmbedding`] ([`DataEmbedding`]): `W = exp(i s H)` for real symmetric `H = VΛVᵀ`;
//!   applied to a state as `W ψ = V (e^{isΛ} ∘ (Vᵀ ψ))`, never formed in the model.
//! - [`EighExp`] ([`MatrixExp`]): `exp(A)` for anti-Hermitian `A = iG` (SU(N) with real
//!   parameters) from `G = VΛVᴴ`; a non-normal input (the complex-parameter mode once the
//!   imaginary parts have drifted) from a general eigendecomposition `A = VΛV⁻¹` ([`GeneralEig`]:
//!   Newton refinement from the Hermitian part's eigenvectors, [`crate::eigen::nearly_normal`], or
//!   faer's general solver), and a nearly defective one (ill-conditioned `V`) from the Taylor
//!   fallback.
//!
//! # Where it runs
//! The eigendecomposition runs on the host, in float64, with [`eigh_real`] (chosen by
//! measurement: see `bench/README.md`; the level-2 training step's host loop uses the batched
//! solver of [`crate::eigen::batched`] instead), a sample a task over the machine's cores;
//! the factors are written in the model's dtype on the host and go to the device without a
//! conversion pass, and everything else (applying `W`, the
//! backward) is ordinary Burn tensor arithmetic on the device. So float32 models get factors
//! accurate to float64 and rounded once, and the result is unitary to the dtype's rounding by
//! construction (no squarings to amplify it).
//!
//! # The backward (Daleckii–Krein)
//! For `f(H) = V f(Λ) V⁻¹` the Fréchet derivative is `Df(H)[E] = V (F ∘ (V⁻¹ E V)) V⁻¹` with the
//! divided differences `F_jk = f[λ_j, λ_k]`, for every direction `E`. Here
//! `f(x) = e^{isx}`, evaluated without cancellation as
//! `F_jk = i s e^{is(λ_j+λ_k)/2} · sinc(s(λ_j − λ_k)/2)` (the derivative limit `i s e^{isλ}` at
//! equal eigenvalues comes out of the same formula). The op is written as
//! `f(H) ≈ V (f(Λ) + F ∘ (V⁻¹ Δ V)) V⁻¹` with `Δ = H − stop_gradient(H)`: its value is exactly
//! `V f(Λ) V⁻¹` (`Δ` is zero), and since the expression is linear in `Δ`, autodiff's
//! vector–Jacobian product through it is exactly the adjoint of `Df(H)`:
//! `H̄ = V⁻ᴴ (F̄ ∘ (Vᴴ W̄ V⁻ᴴ)) Vᴴ`, accumulated over every use of `W` before it is formed once.
//! `V`, `Λ` and `F` are constants of the graph.
//!
//! # The deferred adjoint (training)
//! The zero-valued term costs two `N³` products per sample in the forward (of a zero matrix), a
//! values-only pre-pass of the re-uploads and an upload of the complex `F`; only its backward is
//! needed. [`EighEmbedding::factors_deferred`] and [`crate::factored::EigenEmbedded::run_deferred`] leave it out:
//! each `z_i = e^{isΛ} ∘ a_i` gets a zero-valued leaf added, the loss's backward leaves `z̄_i` in
//! the leaves' gradients, and [`crate::factored::Deferred::adjoint`] forms `H̄` from them and the kept `a_i`
//! (formula there). `HybridNet::loss_and_grads` then seeds the feature layers' backward with it:
//! two backward passes, the same gradients (`backends/tests/deferred.rs`; conformance
//! `grad.level2` and `grad.level2.single_pass`). The unitaries' adjoint is deferred the same way
//! ([`crate::factored::ExpDeferred`]), for drifted complex generators too (with their `V⁻¹`).
use crate::complex::CTensor;
use crate::expm::{TaylorExp, unit_roundoff};
use crate::factored::EigenEmbedded;
use super::faer_evd::{eig_general, eigh_hermitian};
use super::ql::eigh_real;
use crate::primitives::{DataEmbedding, Embedded, ExpPrecision, MatrixExp};
use burn::tensor::{Tensor, TensorData};

/// `e^λ` and the divided differences `F_jk = (e^{λ_j} − e^{λ_k})/(λ_j − λ_k)` of `exp` for a
/// complex spectrum, as `(e_re, e_im, F_re, F_im)`: `F_jk = e^m · sinh(d)/d` with
/// `m = (λ_j + λ_k)/2`, `d = (λ_j − λ_k)/2`, evaluated with no transcendental function in the
/// `n²` loop: `e^m = h_j h_k` with `h = e^{λ/2}`, the series
/// `1 + d²/6 + d⁴/120 + d⁶/5040 + d⁸/362880` for `|d| < 1/8` (truncation < 1e-16 there;
/// `e^{λ_j}` at `d = 0`), and the difference quotient itself for `|d| ≥ 1/8`, whose cancellation
/// costs at most `~(|e^{λ_j}| + |e^{λ_k}|)·u/|λ_j − λ_k|`, a few `u` of `|e^m|` (as the real
/// mode's sine-difference formula, [`phases_and_divided_differences`]). Complex `exp` and `sinh`
/// an element were slower (docs/performance.md, "Design numbers").
pub fn exp_divided_differences(lr: &[f64], li: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    use faer::c64;
    let n = lr.len();
    let lam: Vec<c64> = lr.iter().zip(li).map(|(&r, &i)| c64::new(r, i)).collect();
    let e: Vec<c64> = lam.iter().map(|l| l.exp()).collect();
    let h: Vec<c64> = lam.iter().map(|l| (l * 0.5).exp()).collect();
    let (mut fr, mut fi) = (vec![0.0; n * n], vec![0.0; n * n]);
    const R6: f64 = 1.0 / 6.0;
    const R20: f64 = 1.0 / 20.0;
    const R42: f64 = 1.0 / 42.0;
    const R72: f64 = 1.0 / 72.0;
    for j in 0..n {
        let (fr, fi) = (&mut fr[j * n..(j + 1) * n], &mut fi[j * n..(j + 1) * n]);
        for k in 0..n {
            // d = (λ_j − λ_k)/2; both branches computed and one selected (the loop vectorises).
            let (x, y) = (lam[j].re - lam[k].re, lam[j].im - lam[k].im);
            let (dx, dy) = (0.5 * x, 0.5 * y);
            let (d2r, d2i) = (dx * dx - dy * dy, 2.0 * dx * dy);
            // s = 1 + d²/6 (1 + d²/20 (1 + d²/42 (1 + d²/72))), Horner in complex arithmetic.
            let (mut sr, mut si) = (1.0 + d2r * R72, d2i * R72);
            for c in [R42, R20, R6] {
                let (pr, pi) = (d2r * sr - d2i * si, d2r * si + d2i * sr);
                sr = 1.0 + pr * c;
                si = pi * c;
            }
            let (mr, mi) = (h[j].re * h[k].re - h[j].im * h[k].im, h[j].re * h[k].im + h[j].im * h[k].re);
            let series = (mr * sr - mi * si, mr * si + mi * sr);
            let far = dx * dx + dy * dy >= 1.0 / 64.0;
            let r = if far { 1.0 / (x * x + y * y) } else { 0.0 };
            let (nr, ni) = (e[j].re - e[k].re, e[j].im - e[k].im);
            let quotient = ((nr * x + ni * y) * r, (ni * x - nr * y) * r);
            (fr[k], fi[k]) = if far { quotient } else { series };
        }
    }
    (e.iter().map(|z| z.re).collect(), e.iter().map(|z| z.im).collect(), fr, fi)
}

/// Run `f` on every item, spread over the machine's cores (rayon's pool, Burn's own workers;
/// order kept).
pub fn par_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    use rayon::prelude::*;
    let f = &f;
    items.par_iter().map(f).collect()
}

/// `sinc x` for `x = a_j − a_k` from `sin`, `cos` of `a_j` and `a_k`: `sin(a_j − a_k)/x` by the
/// difference formula, which loses nothing while `|x| ≥ 1/8` (absolute error ~u on a value
/// ≥ 0.12), and the series `1 − x²/6 + x⁴/120 − x⁶/5040 + x⁸/362880` below (truncation < 1e-16
/// there). Both are evaluated and one selected, so loops over it vectorise.
#[inline(always)]
pub fn sinc_of_difference(x: f64, sj: f64, cj: f64, sk: f64, ck: f64) -> f64 {
    let x2 = x * x;
    // Products by the reciprocals (a division by a constant stays a division: five of them an
    // element made this the dk adjoint's costliest loop).
    const R6: f64 = 1.0 / 6.0;
    const R20: f64 = 1.0 / 20.0;
    const R42: f64 = 1.0 / 42.0;
    const R72: f64 = 1.0 / 72.0;
    let series = 1.0 - x2 * R6 * (1.0 - x2 * R20 * (1.0 - x2 * R42 * (1.0 - x2 * R72)));
    let exact = (sj * ck - cj * sk) / if x.abs() >= 0.125 { x } else { 1.0 };
    if x.abs() >= 0.125 { exact } else { series }
}

/// `e^{isλ}` and the divided differences `F_jk = f[λ_j, λ_k]` of `f(x) = e^{isx}` for one
/// spectrum, as `(e_re, e_im, F_re, F_im)` (F row-major `n × n`).
///
/// `F_jk = i s · h_j h_k · sinc(a_j − a_k)` with `a = sλ/2`, `h = e^{ia}`: no transcendental
/// function in the `n²` loop. `sin(a_j − a_k) = sin a_j cos a_k − cos a_j sin a_k` loses nothing
/// while `|a_j − a_k| ≥ 1/8` (absolute error ~u on a value ≥ 0.12); closer pairs use the series
/// `sinc x = 1 − x²/6 + x⁴/120 − x⁶/5040 + x⁸/362880` (truncation < 1e-16 there).
pub fn phases_and_divided_differences(lam: &[f64], s: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = lam.len();
    let a: Vec<f64> = lam.iter().map(|l| 0.5 * s * l).collect();
    let (sa, ca): (Vec<f64>, Vec<f64>) = a.iter().map(|x| x.sin_cos()).unzip();
    let er: Vec<f64> = lam.iter().map(|l| (s * l).cos()).collect();
    let ei: Vec<f64> = lam.iter().map(|l| (s * l).sin()).collect();
    let (mut fr, mut fi) = (vec![0.0; n * n], vec![0.0; n * n]);
    for j in 0..n {
        for k in 0..n {
            let sinc = sinc_of_difference(a[j] - a[k], sa[j], ca[j], sa[k], ca[k]);
            // h_j h_k = e^{i(a_j + a_k)}
            let (hr, hi) = (ca[j] * ca[k] - sa[j] * sa[k], sa[j] * ca[k] + ca[j] * sa[k]);
            let g = s * sinc;
            // i·g·(hr + i hi) = g·(−hi + i hr)
            fr[j * n + k] = -g * hi;
            fi[j * n + k] = g * hr;
        }
    }
    (er, ei, fr, fi)
}

/// The per-sample host arrays laid end to end, field by field (batch-major device layout).
fn concat<const K: usize>(parts: Vec<[Vec<f64>; K]>) -> [Vec<f64>; K] {
    let mut out: [Vec<f64>; K] = std::array::from_fn(|k| Vec::with_capacity(parts.iter().map(|p| p[k].len()).sum()));
    for p in parts {
        for (o, v) in out.iter_mut().zip(p) {
            o.extend(v);
        }
    }
    out
}

fn upload<const D: usize>(v: Vec<f64>, shape: [usize; D], like: &Tensor<3>) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (&like.device(), like.dtype()))
}

/// What [`EighEmbedding`]'s host pass computes per sample besides `V` and `e^{isΛ}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extra {
    /// Nothing (inference).
    None,
    /// The divided differences `F = (F_re, F_im)` (`N × N`), for the zero-valued Daleckii–Krein
    /// term that autodiff differentiates ([`EigenEmbedded::k`]).
    DividedDifferences,
    /// The real symmetric `S_jk = sinc(a_j − a_k)` (`N × N`) and the half phases `e^{ia}` (`N`),
    /// `a = sλ/2`, for the deferred adjoint ([`crate::factored::Deferred`]): `F = i s D_h S D_h`.
    Sinc,
}

/// The host arrays of a batch in the model's element type (written in place, one thread per
/// block of samples), ready to upload without a conversion pass.
struct HostFactors<E> {
    v: Vec<E>,
    er: Vec<E>,
    ei: Vec<E>,
    /// `F_re` or `S` (`B·N·N`), empty for [`Extra::None`].
    m1: Vec<E>,
    /// `F_im` (`B·N·N`), empty unless [`Extra::DividedDifferences`].
    m2: Vec<E>,
    /// `Re e^{ia}`, `Im e^{ia}` (`B·N`), empty unless [`Extra::Sinc`].
    hr: Vec<E>,
    hi: Vec<E>,
}

/// Split `buf` into consecutive slices of `per · count` elements for each count.
fn split_blocks<'a, E>(mut buf: &'a mut [E], per: usize, counts: &[usize]) -> Vec<&'a mut [E]> {
    let mut out = Vec::with_capacity(counts.len());
    for &c in counts {
        let (head, tail) = buf.split_at_mut((per * c).min(buf.len()));
        out.push(head);
        buf = tail;
    }
    out
}

impl<E: burn::tensor::Element + Copy + Send + Sync + Default> HostFactors<E> {
    /// Eigendecompose every `n × n` matrix of `host` (row-major, lower triangle read) in float64
    /// and write the factors of `exp(i s H)` rounded once to `E`.
    fn compute(host: &[f64], n: usize, s: f64, extra: Extra, cast: impl Fn(f64) -> E + Sync) -> Self {
        let b = host.len() / (n * n);
        let nn = n * n;
        let size = |on: bool, per: usize| if on { b * per } else { 0 };
        let mut f = HostFactors {
            v: vec![E::default(); b * nn],
            er: vec![E::default(); b * n],
            ei: vec![E::default(); b * n],
            m1: vec![E::default(); size(extra != Extra::None, nn)],
            m2: vec![E::default(); size(extra == Extra::DividedDifferences, nn)],
            hr: vec![E::default(); size(extra == Extra::Sinc, n)],
            hi: vec![E::default(); size(extra == Extra::Sinc, n)],
        };
        // One task a sample on rayon's pool (Burn's own workers).
        let counts = vec![1usize; b];
        let m1_per = if f.m1.is_empty() { 0 } else { nn };
        let m2_per = if f.m2.is_empty() { 0 } else { nn };
        let h_per = if f.hr.is_empty() { 0 } else { n };
        let blocks: Vec<_> = split_blocks(&mut f.v, nn, &counts)
            .into_iter()
            .zip(split_blocks(&mut f.er, n, &counts))
            .zip(split_blocks(&mut f.ei, n, &counts))
            .zip(split_blocks(&mut f.m1, m1_per, &counts))
            .zip(split_blocks(&mut f.m2, m2_per, &counts))
            .zip(split_blocks(&mut f.hr, h_per, &counts))
            .zip(split_blocks(&mut f.hi, h_per, &counts))
            .enumerate()
            .collect();
        use rayon::prelude::*;
        blocks.into_par_iter().for_each(|(g, ((((((v, er), ei), m1), m2), hr), hi))| {
            let (lam, vecs) = eigh_real(n, &host[g * nn..(g + 1) * nn]);
            for (o, x) in v.iter_mut().zip(&vecs) {
                *o = cast(*x);
            }
            for (k, l) in lam.iter().enumerate() {
                let (si, co) = (s * l).sin_cos();
                er[k] = cast(co);
                ei[k] = cast(si);
            }
            match extra {
                Extra::None => {}
                Extra::DividedDifferences => {
                    let (_, _, fr, fi) = phases_and_divided_differences(&lam, s);
                    for (o, x) in m1.iter_mut().zip(&fr) {
                        *o = cast(*x);
                    }
                    for (o, x) in m2.iter_mut().zip(&fi) {
                        *o = cast(*x);
                    }
                }
                Extra::Sinc => {
                    let (sa, ca) = sinc_matrix_into(&lam, s, m1, &cast);
                    for k in 0..n {
                        hr[k] = cast(ca[k]);
                        hi[k] = cast(sa[k]);
                    }
                }
            }
        });
        f
    }
}

/// `S_jk = sinc(a_j − a_k)`, `a = sλ/2`, written row-major into `out` (`n × n`), with the same
/// cancellation-free evaluation as [`phases_and_divided_differences`]; returns `(sin a, cos a)`.
fn sinc_matrix_into<E>(lam: &[f64], s: f64, out: &mut [E], cast: impl Fn(f64) -> E) -> (Vec<f64>, Vec<f64>) {
    let n = lam.len();
    let a: Vec<f64> = lam.iter().map(|l| 0.5 * s * l).collect();
    let (sa, ca): (Vec<f64>, Vec<f64>) = a.iter().map(|x| x.sin_cos()).unzip();
    for j in 0..n {
        for k in 0..n {
            out[j * n + k] = cast(sinc_of_difference(a[j] - a[k], sa[j], ca[j], sa[k], ca[k]));
        }
    }
    (sa, ca)
}

/// A host array as a tensor of the dtype `like` has, without a conversion pass where `E` is it.
fn upload_e<E: burn::tensor::Element, const D: usize>(v: Vec<E>, shape: [usize; D], like: &Tensor<3>) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (&like.device(), like.dtype()))
}

/// `exp(i s H)` for real symmetric `H` by a host eigendecomposition (see the module docs).
#[derive(Debug, Clone, Copy, Default)]
pub struct EighEmbedding;

impl EighEmbedding {
    /// The host pass: eigendecompose `h` in float64 and upload the factors in `h`'s dtype.
    fn host_pass(h: &Tensor<3>, s: f64, extra: Extra) -> (Tensor<3>, CTensor<3>, Option<Tensor<3>>, Option<Tensor<3>>, Option<CTensor<3>>) {
        let [b, n, _] = h.dims();
        let data = h.to_data();
        // A slice of the stored dtype where it is f32 or f64 (a per-element iterator with dtype
        // dispatch was slow for the 3.3 M entries of a batch of 200, docs/performance.md).
        let host: Vec<f64> = match (data.as_slice::<f32>(), data.as_slice::<f64>()) {
            (Ok(x), _) => x.iter().map(|&v| v as f64).collect(),
            (_, Ok(x)) => x.to_vec(),
            _ => data.iter::<f64>().collect(),
        };
        macro_rules! go {
            ($e:ty) => {{
                let f = HostFactors::<$e>::compute(&host, n, s, extra, |x| x as $e);
                let m1 = (!f.m1.is_empty()).then(|| upload_e(f.m1, [b, n, n], h));
                let m2 = (!f.m2.is_empty()).then(|| upload_e(f.m2, [b, n, n], h));
                let half = (!f.hr.is_empty()).then(|| CTensor::new(upload_e(f.hr, [b, n, 1], h), upload_e(f.hi, [b, n, 1], h)));
                let r = (upload_e(f.v, [b, n, n], h), CTensor::new(upload_e(f.er, [b, n, 1], h), upload_e(f.ei, [b, n, 1], h)), m1, m2, half);
                        r
            }};
        }
        match h.dtype() {
            burn::tensor::DType::F32 => go!(f32),
            _ => go!(f64),
        }
    }

    /// The factors of `exp(i s H)`, differentiable in `H` (through the zero-valued
    /// Daleckii–Krein term `K` when `H` is tracked).
    ///
    /// # Shapes
    /// `h (B, N, N)` real symmetric.
    pub fn factors(&self, h: Tensor<3>, s: f64) -> EigenEmbedded {
        let tracked = h.is_tracked();
        let (v, phase, fr, fi, _) = Self::host_pass(&h, s, if tracked { Extra::DividedDifferences } else { Extra::None });
        // Vᵀ as a view on the device instead of a host transpose and a second upload.
        let vt = v.clone().swap_dims(1, 2);
        // Δ = H − stop_gradient(H): zero, but tracked.
        let k = match (fr, fi) {
            (Some(fr), Some(fi)) => {
                let delta = h.clone() - h.detach();
                let m = vt.clone().matmul(delta).matmul(v.clone());
                Some(CTensor::new(fr * m.clone(), fi * m))
            }
            _ => None,
        };
        EigenEmbedded { v, vt, phase, k, sinc: None }
    }

    /// The factors of `exp(i s H)` for a deferred adjoint: no graph from `H` (which may be
    /// detached); [`EigenEmbedded::run_deferred`] records what [`crate::factored::Deferred::adjoint`] needs to
    /// give `∂L/∂H` once the loss's backward has run.
    ///
    /// # Shapes
    /// `h (B, N, N)` real symmetric.
    pub fn factors_deferred(&self, h: Tensor<3>, s: f64) -> EigenEmbedded {
        let (v, phase, sinc, _, half) = Self::host_pass(&h, s, Extra::Sinc);
        let vt = v.clone().swap_dims(1, 2);
        let sinc = sinc.zip(half).map(|(m, h)| (m, h, s));
        EigenEmbedded { v, vt, phase, k: None, sinc }
    }
}

impl DataEmbedding for EighEmbedding {
    fn exp_i(&self, h: Tensor<3>, s: f64) -> CTensor<3> {
        self.factors(h, s).dense()
    }
    fn embed(&self, h: Tensor<3>, s: f64) -> Embedded {
        Embedded::Eigen(self.factors(h, s))
    }
    fn embed_deferred(&self, h: Tensor<3>, s: f64) -> Option<EigenEmbedded> {
        Some(self.factors_deferred(h, s))
    }
    fn name(&self) -> String {
        "eigh-tensor".into()
    }
}

/// `exp(A)` for anti-Hermitian `A = iG` by a host eigendecomposition of the Hermitian `G`, with
/// the Daleckii–Krein backward (module docs); inputs that are not anti-Hermitian to 64 units in
/// the last place of their dtype, relative to their largest entry (complex parameters that have
/// drifted), go to `fallback`. The eigensolver reads the lower triangle of `G`.
#[derive(Debug, Clone, Copy)]
pub struct EighExp {
    /// For nearly defective inputs (ill-conditioned eigenvectors).
    pub fallback: TaylorExp,
    /// How a generator that is not anti-Hermitian is diagonalised.
    pub general: GeneralEig,
}

impl Default for EighExp {
    fn default() -> Self {
        Self { fallback: TaylorExp { precision: ExpPrecision::PromoteF64 }, general: GeneralEig::default() }
    }
}

/// The smallest matrix [`GeneralEig::NewtonThenFaer`] refines by Newton: below it faer's general
/// solver is as fast, and the refinement declines some SU(4) generators (whose Hermitian parts
/// have repeated eigenvalues) and would then run both. Measured by
/// `cargo run -p qcreep-backends --example general_eigensolvers` (Pauli-basis generators,
/// imaginary parameters 1e-3 of the real ones, one thread, best of three; faer against Newton,
/// (docs/performance.md, "Design numbers")): Newton wins from SU(16) on.
pub const NEWTON_MIN_SIZE: usize = 16;

/// The general eigensolvers of [`EighExp`] for generators that are not anti-Hermitian (the
/// complex-parameter mode), both returning what [`eig_general`] returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GeneralEig {
    /// Newton refinement from the Hermitian part's eigenvectors
    /// ([`super::nearly_normal::eig_nearly_normal`]) for `n ≥` [`NEWTON_MIN_SIZE`], and faer's
    /// general solver where it declines (drift not small against the eigenvalue gaps) and for
    /// smaller matrices.
    #[default]
    NewtonThenFaer,
    /// faer's general solver ([`eig_general`]: Hessenberg reduction, complex Schur form,
    /// back-substitution) for every matrix.
    Faer,
}

impl GeneralEig {
    /// `(λ, V, V⁻¹)` and `κ_F(V)` of a general `n × n` matrix (row-major re, im), as
    /// [`eig_general`] lays them out; `None` where no solver succeeds.
    #[allow(clippy::type_complexity)]
    pub fn solve(self, n: usize, re: &[f64], im: &[f64]) -> Option<([Vec<f64>; 6], f64)> {
        match self {
            Self::NewtonThenFaer if n >= NEWTON_MIN_SIZE => super::nearly_normal::eig_nearly_normal(n, re, im).or_else(|| eig_general(n, re, im)),
            Self::NewtonThenFaer | Self::Faer => eig_general(n, re, im),
        }
    }
}

/// `max |A + Aᴴ| / max |A|` over a batch of host matrices (row-major re, im).
fn anti_hermitian_defect(n: usize, re: &[f64], im: &[f64]) -> f64 {
    let (mut d, mut a) = (0.0f64, 0.0f64);
    for g in 0..re.len() / (n * n) {
        let o = g * n * n;
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (o + i * n + j, o + j * n + i);
                d = d.max((re[x] + re[y]).abs()).max((im[x] - im[y]).abs());
                a = a.max(re[x].abs()).max(im[x].abs());
            }
        }
    }
    if a == 0.0 { 0.0 } else { d / a }
}

/// For `b` anti-Hermitian `A` (host, row-major `re`, `im`): `G = −iA = V Λ Vᴴ` (`re(G) = im(A)`,
/// `im(G) = −re(A)`) and `[V_re, V_im, e^{iλ}_re, e^{iλ}_im, F_re, F_im]` laid end to end, `F` the
/// divided differences of `e^{ix}` ([`phases_and_divided_differences`]).
fn hermitian_factors(b: usize, n: usize, re: &[f64], im: Vec<f64>) -> [Vec<f64>; 6] {
    let gre = im;
    let gim: Vec<f64> = re.iter().map(|x| -x).collect();
    let idx: Vec<usize> = (0..b).collect();
    let parts = par_map(&idx, |&g| {
        let o = g * n * n;
        let (lam, vr, vi) = eigh_hermitian(n, &gre[o..o + n * n], &gim[o..o + n * n]);
        let (er, ei, fr, fi) = phases_and_divided_differences(&lam, 1.0);
        [vr, vi, er, ei, fr, fi]
    });
    concat(parts)
}

/// What [`EighExp`] computes on the host for a batch of generators `A`, before anything goes to
/// the device.
enum ExpFactors {
    /// Anti-Hermitian `A = iG`: `[V_re, V_im, e^{iλ}_re, e^{iλ}_im, F_re, F_im]` of `G`
    /// ([`hermitian_factors`]).
    Hermitian([Vec<f64>; 6]),
    /// Not anti-Hermitian, diagonalisable with well-conditioned eigenvectors:
    /// `[V_re, V_im, V⁻¹_re, V⁻¹_im, e^λ_re, e^λ_im, F_re, F_im]` of `A`
    /// ([`EighExp::general_factors`]).
    General([Vec<f64>; 8]),
    /// Not anti-Hermitian and some matrix nearly defective (or no solver converged): the
    /// Taylor fallback.
    Fallback,
}

impl MatrixExp for EighExp {
    fn hermitian_on_host(&self) -> bool {
        true
    }
    fn expm(&self, a: CTensor<3>) -> CTensor<3> {
        let [b, n, _] = a.re.dims();
        let like = &a.re.clone();
        let up = |r: Vec<f64>, i: Vec<f64>| CTensor::new(upload(r, [b, n, n], like), upload(i, [b, n, n], like));
        match self.host_factors(&a) {
            ExpFactors::Hermitian([vr, vi, er, ei, fr, fi]) => {
                let v = up(vr, vi);
                let vh = v.clone().adjoint();
                let g = CTensor::new(a.im.clone(), a.re.clone().neg());
                diagonalised(v, vh, [er, ei, fr, fi], g, like)
            }
            ExpFactors::General([vr, vi, wr, wi, er, ei, fr, fi]) => diagonalised(up(vr, vi), up(wr, wi), [er, ei, fr, fi], a, like),
            ExpFactors::Fallback => self.fallback.expm(a),
        }
    }
    fn expm_deferred(&self, a: CTensor<3>) -> (CTensor<3>, Option<crate::factored::ExpDeferred>) {
        let [b, n, _] = a.re.dims();
        let like = &a.re;
        let up = |r: Vec<f64>, i: Vec<f64>| CTensor::new(upload(r, [b, n, n], like), upload(i, [b, n, n], like));
        let row = |r: Vec<f64>, i: Vec<f64>| CTensor::new(upload::<3>(r, [b, 1, n], like).expand([b, n, n]), upload::<3>(i, [b, 1, n], like).expand([b, n, n]));
        match self.host_factors(&a) {
            ExpFactors::Hermitian([vr, vi, er, ei, fr, fi]) => {
                let v = up(vr, vi);
                // U = (V ∘ e^{iλ} by columns) Vᴴ: one complex product.
                let u = v.clone().mul(row(er, ei)).matmul(v.clone().adjoint());
                (u, Some(crate::factored::ExpDeferred { v, f: up(fr, fi), vinv: None }))
            }
            ExpFactors::General([vr, vi, wr, wi, er, ei, fr, fi]) => {
                let (v, w) = (up(vr, vi), up(wr, wi));
                // U = (V ∘ e^λ by columns) V⁻¹; the cotangent is taken with respect to
                // G = −iA, whose divided differences are i·F (those of e^{ix} at λ(G) = −iλ).
                let u = v.clone().mul(row(er, ei)).matmul(w.clone());
                let f = up(fr, fi).mul_i();
                (u, Some(crate::factored::ExpDeferred { v, f, vinv: Some(w) }))
            }
            // Tracked: the caller differentiates through the Taylor series.
            ExpFactors::Fallback => (self.fallback.expm(a), None),
        }
    }
    fn name(&self) -> String {
        "eigh-hermitian".into()
    }
}

/// `V (f(Λ) + F ∘ (V⁻¹ Δ V)) V⁻¹` for a batch, with `Δ = X − stop_gradient(X)` (zero, but
/// tracked; left out when `X` is not tracked), `f(Λ)` and `F` given on the host as
/// `[f_re (B·N), f_im, F_re (B·N·N), F_im]`: the value `f(X)` and, through autodiff, the
/// Daleckii–Krein adjoint (module docs).
///
/// # Shapes
/// `v`, `vinv`, `x` `(B, N, N)` complex → `(B, N, N)`.
fn diagonalised(v: CTensor<3>, vinv: CTensor<3>, [er, ei, fr, fi]: [Vec<f64>; 4], x: CTensor<3>, like: &Tensor<3>) -> CTensor<3> {
    let [b, n, _] = v.re.dims();
    let eye = Tensor::<2>::eye(n, &like.device()).cast(like.dtype()).unsqueeze::<3>();
    let diag = CTensor::new(upload::<3>(er, [b, n, 1], like).expand([b, n, n]) * eye.clone(), upload::<3>(ei, [b, n, 1], like).expand([b, n, n]) * eye);
    let mid = if x.re.is_tracked() || x.im.is_tracked() {
        let delta = CTensor::new(x.re.clone() - x.re.detach(), x.im.clone() - x.im.detach());
        let m = vinv.clone().matmul(delta).matmul(v.clone());
        let f = CTensor::new(upload(fr, [b, n, n], like), upload(fi, [b, n, n], like));
        diag.add(f.mul(m))
    } else {
        diag
    };
    v.matmul(mid).matmul(vinv)
}

/// Largest eigenvector condition number `κ_F(V)` the general path accepts; beyond it (a nearly
/// defective generator) the Taylor fallback is used. The Daleckii–Krein result carries a relative
/// error of about `κ(V)·u`, so 1e4 keeps float64 at ~1e-12.
pub const MAX_EIGENVECTOR_CONDITION: f64 = 1e4;

impl EighExp {
    /// Reads the batch back once and decomposes it (the shared preamble of [`MatrixExp::expm`]
    /// and [`MatrixExp::expm_deferred`]).
    fn host_factors(&self, a: &CTensor<3>) -> ExpFactors {
        let [b, n, _] = a.re.dims();
        let re: Vec<f64> = a.re.to_data().iter::<f64>().collect();
        let im: Vec<f64> = a.im.to_data().iter::<f64>().collect();
        // Rounding leaves a defect of a few units in the last place (the butterfly computes
        // H[r, c] and H[c, r] by different sums); anything larger is a non-normal generator.
        if anti_hermitian_defect(n, &re, &im) > 64.0 * unit_roundoff(a.re.dtype()) {
            return match self.general_factors(b, n, &re, &im) {
                Some(f) => ExpFactors::General(f),
                None => ExpFactors::Fallback,
            };
        }
        ExpFactors::Hermitian(hermitian_factors(b, n, &re, im))
    }

    /// The host factors of `exp(A)` for general (non-normal) complex `A = V Λ V⁻¹`, the
    /// complex-parameter mode once the imaginary parts have drifted: `U = V e^Λ V⁻¹`, and the
    /// same Daleckii–Krein surrogate `V (e^Λ + F ∘ (V⁻¹ Δ V)) V⁻¹`, `Δ = A − stop_gradient(A)`,
    /// whose vector–Jacobian product is the adjoint Fréchet derivative
    /// `V⁻ᴴ (F̄ ∘ (Vᴴ Ū V⁻ᴴ)) Vᴴ` (module docs), or that adjoint deferred
    /// ([`crate::factored::ExpDeferred`] with `vinv`). Both this path and the Taylor fallback
    /// agree with the reference on generators with large growth (conformance family
    /// `nonnormal`); this one is the faster for 10 drifted SU(128), forward and backward
    /// (`cargo bench -p qcreep-bench -- expm`, docs/performance.md, "Design numbers"). The eigendecompositions come from [`Self::general`]; `None` (the
    /// Taylor fallback) when a matrix's eigenvectors are worse conditioned than
    /// [`MAX_EIGENVECTOR_CONDITION`] or no solver succeeds.
    fn general_factors(&self, b: usize, n: usize, re: &[f64], im: &[f64]) -> Option<[Vec<f64>; 8]> {
        let idx: Vec<usize> = (0..b).collect();
        let parts = par_map(&idx, |&g| {
            let o = g * n * n;
            let ([lr, li, vr, vi, wr, wi], kappa) = self.general.solve(n, &re[o..o + n * n], &im[o..o + n * n])?;
            if kappa > MAX_EIGENVECTOR_CONDITION {
                return None;
            }
            let (er, ei, fr, fi) = exp_divided_differences(&lr, &li);
            Some([vr, vi, wr, wi, er, ei, fr, fi])
        });
        Some(concat(parts.into_iter().collect::<Option<Vec<_>>>()?))
    }
}
