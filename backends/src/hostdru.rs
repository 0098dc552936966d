//! The re-upload loop of DataReUploadingLinear on the host, per sample, with its hand-written
//! adjoint: the default `eigh` embedding on CPU devices (`--embedding eigh`; the device-tensor
//! loop is `eigh-tensor`).
//!
//! # Why
//! The loop `ψ ← U_i V (e^{isΛ} ∘ (Vᵀ ψ))` reads each sample's `V` 20 times forward and 20 times
//! backward. As batched device products every read streams `V` from memory (13 MB a batch of
//! 200 in f32, docs/performance.md, "Design numbers"). Per sample on the host, `V` (64 KB in f32) and
//! the `L` unitaries (1.3 MB) stay in cache for all 40 products, and the eigendecomposition that
//! makes `V` is already there.
//!
//! # What runs where
//! Burn computes the unitaries `U_i` (tracked, from `ω`) and the readout, and the features when
//! they are given as a tensor ([`HostRun::forward`]); in a training step with the feature stack
//! composed (`--conv collapsed`, the default) the host computes them itself from the images and
//! the composed kernel ([`HostRun::forward_conv`], [`crate::hostconv`]), a group of samples at a
//! time, and the backward returns the kernel's and bias's cotangents instead of `v̄`. The host
//! pass ([`HostReupload::forward`]), a rayon task a group of 16 samples: the data Hamiltonians,
//! their float64 eigendecompositions in the SIMD lanes at once ([`crate::eigen::batched`]), `V`
//! rounded once to the model's dtype; then the loop, a task a group of 4 samples, keeping
//! `a_i = Vᵀψ_{i−1}` and `w_i = V z_i`. The final states go to the device and
//! meet zero-valued leaves, so the loss's backward leaves `ψ̄_L` in their gradients.
//! [`HostReupload::backward`] then runs the adjoint per sample (`x̄` is the real pair
//! `(∂L/∂Re x, ∂L/∂Im x)` as a complex number):
//! - `w̄_i = U_iᴴ ψ̄_i`, `z̄_i = Vᵀ w̄_i`, `ψ̄_{i−1} = V (conj(e^{isΛ}) ∘ z̄_i)`;
//! - `Ū_i = Σ_b ψ̄_{b,i} w_{b,i}ᴴ` (four real products over the batch a layer);
//! - `∂L/∂H = V (s·S ∘ Im(Σ_i p_i q_iᵀ)) Vᵀ` with `p_i = conj(h) ∘ z̄_i`, `q_i = conj(h ∘ a_i)`,
//!   `h = e^{isλ/2}`, `S_jk = sinc(s(λ_j − λ_k)/2)` (the Daleckii–Krein adjoint of
//!   [`crate::factored::Deferred`]), then `∂L/∂v` by the adjoint of the zero-padded symmetrisation.
//!
//! `HybridNet::loss_and_grads` seeds a second backward with `Σ ⟨U_i, Ū_i⟩ + ⟨v, v̄⟩` (or
//! `⟨K, K̄⟩ + ⟨β, β̄⟩` for the composed kernel in place of the features' term), which carries
//! the gradients to `ω` and to the feature layers. Same values and gradients as the tensor loop
//! up to rounding: `backends/tests/deferred.rs` against one autodiff backward, and the
//! conformance rows `forward/grad.level2*` against the float64 reference.
use crate::complex::CTensor;
use crate::hostconv::ImageConv;
use crate::primitives::DataEmbedding;
use burn::tensor::{DType, Tensor, TensorData};
use rayon::prelude::*;

/// The model's element type on the host: f32 or f64.
pub trait Elem:
    faer::traits::ComplexField
    + burn::tensor::Element
    + Copy
    + Default
    + Send
    + Sync
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::AddAssign
{
    /// Rounded from f64.
    fn of(x: f64) -> Self;
    /// Widened to f64.
    fn wide(self) -> f64;
}

impl Elem for f32 {
    fn of(x: f64) -> Self {
        x as f32
    }
    fn wide(self) -> f64 {
        self as f64
    }
}

impl Elem for f64 {
    fn of(x: f64) -> Self {
        x
    }
    fn wide(self) -> f64 {
        self
    }
}

/// `out += c · row`.
#[inline(always)]
fn axpy<E: Elem>(out: &mut [E], c: E, row: &[E]) {
    for (o, x) in out.iter_mut().zip(row) {
        *o += c * *x;
    }
}

/// `out += Σ_r c_r · rows_r`: four rows per pass over `out` (one load and one store of `out` per
/// four multiply–adds instead of per one).
#[inline(always)]
fn acc_rows<E: Elem>(out: &mut [E], rows: [&[E]; 4], c: [E; 4]) {
    let [r0, r1, r2, r3] = rows;
    for ((((o, a), b), d), e) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
        *o += c[0] * *a + c[1] * *b + c[2] * *d + c[3] * *e;
    }
}

/// `out = Σ_k x_k · M[k, :]` (`= Mᵀx`) for a real row-major `n × n` `m` and a complex `x`
/// (re, im): the rows scaled and added four at a time ([`acc_rows`]), contiguous throughout.
#[inline(always)]
fn rows_weighted<E: Elem>(m: &[E], x: [&[E]; 2], out: [&mut [E]; 2]) {
    let n = out[0].len();
    let [or, oi] = out;
    or.fill(E::of(0.0));
    oi.fill(E::of(0.0));
    let mut k = 0;
    while k + 4 <= n {
        let rows = [&m[k * n..(k + 1) * n], &m[(k + 1) * n..(k + 2) * n], &m[(k + 2) * n..(k + 3) * n], &m[(k + 3) * n..(k + 4) * n]];
        acc_rows(or, rows, [x[0][k], x[0][k + 1], x[0][k + 2], x[0][k + 3]]);
        acc_rows(oi, rows, [x[1][k], x[1][k + 1], x[1][k + 2], x[1][k + 3]]);
        k += 4;
    }
    for k in k..n {
        let row = &m[k * n..(k + 1) * n];
        axpy(or, x[0][k], row);
        axpy(oi, x[1][k], row);
    }
}

/// `out_g += Σ_k x_{g,k} · M[k, :]` for a complex row-major `n × n` `m` (re, im) and complex
/// `x_g`, or with the rows conjugated (`conj`: `Mᴴ x_g`), for `count` samples at once, `x_g` at
/// `x[xoff(g)..]`, `out_g` at `out[g·n..]`, two rows of `M` at a time. Each pair of `M`'s rows is
/// loaded from L2 once for the group and reused from L1 for every sample (one sample at a time,
/// all of `M`, 128 KB a part in float32, streamed from L2 once a sample).
/// (xr + i xi)(rr ± i ri): re = xr rr ∓ xi ri, im = xi rr ± xr ri.
#[inline(always)]
fn group_complex_acc<E: Elem>(n: usize, m: [&[E]; 2], x: [&[E]; 2], xoff: impl Fn(usize) -> usize, out: [&mut [E]; 2], count: usize, conj: bool) {
    let [or, oi] = out;
    let row = |p: usize, k: usize| &m[p][k * n..(k + 1) * n];
    let sg = if conj { E::of(-1.0) } else { E::of(1.0) };
    let mut k = 0;
    while k + 2 <= n {
        let rows = [row(0, k), row(1, k), row(0, k + 1), row(1, k + 1)];
        for g in 0..count {
            let o = xoff(g) + k;
            let (a, b, c, d) = (x[0][o], x[1][o], x[0][o + 1], x[1][o + 1]);
            acc_rows(&mut or[g * n..(g + 1) * n], rows, [a, -(sg * b), c, -(sg * d)]);
            acc_rows(&mut oi[g * n..(g + 1) * n], rows, [b, sg * a, d, sg * c]);
        }
        k += 2;
    }
    for k in k..n {
        for g in 0..count {
            let o = xoff(g) + k;
            let (xr, xi) = (x[0][o], x[1][o]);
            let (r, i) = (&mut or[g * n..(g + 1) * n], &mut oi[g * n..(g + 1) * n]);
            axpy(r, xr, row(0, k));
            axpy(r, -(sg * xi), row(1, k));
            axpy(i, xi, row(0, k));
            axpy(i, sg * xr, row(1, k));
        }
    }
}

/// What the forward pass keeps for the backward, per sample `b` (row-major, `N = 2^n`).
#[derive(Debug)]
pub struct HostReupload<E> {
    n: usize,
    layers: usize,
    b: usize,
    s: f64,
    features: usize,
    /// Eigenvalues, `B·N` (float64).
    lam: Vec<f64>,
    /// `V`, `B·N·N`, and `Vᵀ`.
    v: Vec<E>,
    vt: Vec<E>,
    /// `a_i` and `w_i`, `B·L·N` each part.
    a: [Vec<E>; 2],
    w: [Vec<E>; 2],
    /// `U_i`, `L·N·N` each part.
    u: [Vec<E>; 2],
    /// The images and kernel the features were computed from, where they were
    /// ([`Source::Conv`]): the backward then returns `K̄, β̄` instead of `v̄`.
    conv: Option<ImageConv>,
}

/// Where a batch's features come from.
pub enum Source<'a, F> {
    /// Given, `B·F` row-major.
    Features(&'a [F]),
    /// Computed a group of samples at a time from the images ([`crate::hostconv`]).
    Conv(ImageConv),
}

/// What the host backward hands back for the features.
#[derive(Debug)]
pub enum Cotangent<E> {
    /// `v̄ (B·F)`, for [`Source::Features`].
    Features(Vec<E>),
    /// `K̄ (C_out·C·k·k)` then `β̄ (C_out)`, float64, for [`Source::Conv`], with `[C_out, C, k]`.
    Conv(Vec<f64>, [usize; 3]),
}

/// The smallest group the batched solver takes; smaller ones (a batch's last few samples, the
/// small batches of tests and of the counted suite) go one at a time. A half-group costs a
/// fixed lockstep part (tridiagonalisation, QL recurrence: the same for 1 or 8 lanes) plus a
/// part a lane; against one matrix at a time the lanes pay from 5 (docs/performance.md, "Design numbers").
const BATCHED_FROM: usize = 5;

/// A group of samples' eigendecompositions ([`crate::eigen::batched`], up to
/// [`crate::eigen::batched::Real::GROUP`] float64 matrices, two lane vectors): the data
/// Hamiltonians `(M + Mᵀ)/2` of their zero-padded features (`v`, `count·features`), `λ`, and `V`,
/// `Vᵀ` rounded once to the model's dtype.
fn decompose_group<E: Elem, F: Copy + Into<f64>>(n: usize, features: usize, v: &[F], lam: &mut [f64], vv: &mut [E], vt: &mut [E]) {
    let nn = n * n;
    let count = lam.len() / n;
    let m = |g: usize, i: usize, j: usize| {
        let k = i * n + j;
        if k < features { v[g * features + k].into() } else { 0.0 }
    };
    let mut cols = vec![0.0f64; count * nn];
    if count < BATCHED_FROM {
        // Too few for the lanes to pay: the one-at-a-time solver.
        for (g, (lg, cg)) in lam.chunks_mut(n).zip(cols.chunks_mut(nn)).enumerate() {
            let h: Vec<f64> = (0..nn).map(|k| 0.5 * (m(g, k / n, k % n) + m(g, k % n, k / n))).collect();
            let (l, c) = crate::eigen::eigh_real_ql_cols(n, &h);
            lg.copy_from_slice(&l);
            cg.copy_from_slice(&c);
        }
    } else {
        let mut out: Vec<crate::eigen::batched::GroupOut<'_>> =
            lam.chunks_mut(n).zip(cols.chunks_mut(nn)).map(|(lam, v_cols)| crate::eigen::batched::GroupOut { lam, v_cols }).collect();
        crate::eigen::batched::eigh_group_rows::<f64>(n, |g, buf| hamiltonian_lower(n, &v[g * features..(g + 1) * features], buf), &mut out);
    }
    // The solver's column-major V is Vᵀ row-major.
    for (o, x) in vt.iter_mut().zip(&cols) {
        *o = E::of(*x);
    }
    for g in 0..count {
        crate::eigen::transpose_square(&vt[g * nn..(g + 1) * nn], &mut vv[g * nn..(g + 1) * nn], n);
    }
}

/// The lower triangle (`j ≤ i`) of one sample's data Hamiltonian `H = (M + Mᵀ)/2`, `M` its
/// features `v` zero-padded to `n × n` row-major, into `buf` (`n·n`, row-major; the upper
/// triangle is not written): the rows the batched solvers read
/// ([`crate::eigen::batched::eigh_group_rows`], [`crate::eigen::batched::tridiagonal_group_rows`]).
pub(crate) fn hamiltonian_lower<F: Copy + Into<f64>>(n: usize, v: &[F], buf: &mut [f64]) {
    let m = |i: usize, j: usize| {
        let k = i * n + j;
        if k < v.len() { v[k].into() } else { 0.0 }
    };
    for i in 0..n {
        for (j, x) in buf[i * n..=i * n + i].iter_mut().enumerate() {
            *x = 0.5 * (m(i, j) + m(j, i));
        }
    }
}

/// A group of samples' loop (slices of `count` samples each, sample-major): the kept vectors and
/// the final states into the given slices.
struct SampleForward<'a, E> {
    n: usize,
    layers: usize,
    s: f64,
    lam: &'a [f64],
    v: &'a [E],
    vt: &'a [E],
    ut: &'a [Vec<E>; 2],
    a: [&'a mut [E]; 2],
    w: [&'a mut [E]; 2],
    psi: [&'a mut [E]; 2],
}

impl<E: Elem> pulp::WithSimd for SampleForward<'_, E> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let SampleForward { n, layers, s, lam, v, vt, ut, a, w, psi } = self;
        let nn = n * n;
        let count = lam.len() / n;
        let ln = layers * n;
        let (pr, pi): (Vec<E>, Vec<E>) = lam.iter().map(|x| ((s * x).cos(), (s * x).sin())).map(|(c, si)| (E::of(c), E::of(si))).unzip();
        let [ar, ai] = a;
        let [wr, wi] = w;
        let [psr, psi_] = psi;
        let mut yr = vec![E::of(1.0 / (n as f64).sqrt()); count * n];
        let mut yi = vec![E::of(0.0); count * n];
        let (mut zr, mut zi) = (vec![E::of(0.0); n], vec![E::of(0.0); n]);
        let (ur, ui) = (&ut[0], &ut[1]);
        for i in 0..layers {
            for g in 0..count {
                let (vg, vtg) = (&v[g * nn..(g + 1) * nn], &vt[g * nn..(g + 1) * nn]);
                let (pg, qg) = (&pr[g * n..(g + 1) * n], &pi[g * n..(g + 1) * n]);
                let o = g * ln + i * n;
                let (xr, xi) = (&mut ar[o..o + n], &mut ai[o..o + n]);
                // a = Vᵀ y
                rows_weighted(vg, [&yr[g * n..(g + 1) * n], &yi[g * n..(g + 1) * n]], [&mut *xr, &mut *xi]);
                // z = e^{isΛ} ∘ a
                for k in 0..n {
                    zr[k] = pg[k] * xr[k] - qg[k] * xi[k];
                    zi[k] = pg[k] * xi[k] + qg[k] * xr[k];
                }
                // w = V z (the rows of Vᵀ)
                rows_weighted(vtg, [&zr, &zi], [&mut wr[o..o + n], &mut wi[o..o + n]]);
            }
            // y = U_i w for each sample of the group, one after the other: U_i stays in cache
            // for the group instead of streaming from memory once a sample.
            let o = i * nn;
            let (uir, uii) = (&ur[o..o + nn], &ui[o..o + nn]);
            yr.fill(E::of(0.0));
            yi.fill(E::of(0.0));
            group_complex_acc(n, [uir, uii], [&*wr, &*wi], |g| g * ln + i * n, [&mut yr, &mut yi], count, false);
        }
        psr.copy_from_slice(&yr);
        psi_.copy_from_slice(&yi);
    }
}

/// A group of samples' backward pass (slices as [`SampleForward`]): the loop's adjoint from
/// `ψ̄_L`, or `∂L/∂v` from it.
struct SampleBackward<'a, E> {
    n: usize,
    layers: usize,
    s: f64,
    features: usize,
    lam: &'a [f64],
    v: &'a [E],
    vt: &'a [E],
    a: [&'a [E]; 2],
    u: &'a [Vec<E>; 2],
    gbar: [&'a [E]; 2],
    /// `ψ̄_i` (written by the loop pass), `L·N` each part.
    pbar: [&'a mut [E]; 2],
    /// `z̄_i` (written by the loop pass, read by the adjoint pass), `L·N` each part.
    zbar: [&'a mut [E]; 2],
    vbar: &'a mut [E],
    /// The loop's adjoint (`ψ̄_i`, `z̄_i`), or the Daleckii–Krein adjoint (`v̄` from `z̄_i`).
    adjoint: bool,
}

impl<E: Elem> pulp::WithSimd for SampleBackward<'_, E> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let SampleBackward { n, layers, s, features, lam, v, vt, a, u, gbar, pbar, zbar, vbar, adjoint } = self;
        let zero = E::of(0.0);
        let nn = n * n;
        let ln = layers * n;
        let count = lam.len() / n;
        let [zbr, zbi] = zbar;
        if adjoint {
            for g in 0..count {
                let (l, vg) = (&lam[g * n..(g + 1) * n], &v[g * nn..(g + 1) * nn]);
                let ag = [&a[0][g * ln..(g + 1) * ln], &a[1][g * ln..(g + 1) * ln]];
                dk_adjoint(n, layers, s, features, l, vg, ag, &zbr[g * ln..(g + 1) * ln], &zbi[g * ln..(g + 1) * ln], &mut vbar[g * features..(g + 1) * features]);
            }
            return;
        }
        let (pr, pi): (Vec<E>, Vec<E>) = lam.iter().map(|x| (E::of((s * x).cos()), E::of((s * x).sin()))).unzip();
        let (mut yr, mut yi) = (gbar[0].to_vec(), gbar[1].to_vec());
        let (mut wr, mut wi) = (vec![zero; count * n], vec![zero; count * n]);
        let (mut br, mut bi) = (vec![zero; n], vec![zero; n]);
        let [pbr, pbi] = pbar;
        let (ur, ui) = (&u[0], &u[1]);
        for i in (0..layers).rev() {
            for g in 0..count {
                let o = g * ln + i * n;
                pbr[o..o + n].copy_from_slice(&yr[g * n..(g + 1) * n]);
                pbi[o..o + n].copy_from_slice(&yi[g * n..(g + 1) * n]);
            }
            // w̄ = U_iᴴ ψ̄ for each sample of the group (the rows of U_i, conjugated; U_i stays in
            // cache for the group).
            let o = i * nn;
            let (uir, uii) = (&ur[o..o + nn], &ui[o..o + nn]);
            wr.fill(zero);
            wi.fill(zero);
            group_complex_acc(n, [uir, uii], [&yr, &yi], |g| g * n, [&mut wr, &mut wi], count, true);
            for g in 0..count {
                let (vg, vtg) = (&v[g * nn..(g + 1) * nn], &vt[g * nn..(g + 1) * nn]);
                let (pg, qg) = (&pr[g * n..(g + 1) * n], &pi[g * n..(g + 1) * n]);
                // z̄ = Vᵀ w̄
                let o = g * ln + i * n;
                let (zr, zi) = (&mut zbr[o..o + n], &mut zbi[o..o + n]);
                rows_weighted(vg, [&wr[g * n..(g + 1) * n], &wi[g * n..(g + 1) * n]], [&mut *zr, &mut *zi]);
                // ψ̄ = V (conj(e^{isΛ}) ∘ z̄) (the rows of Vᵀ)
                for j in 0..n {
                    br[j] = pg[j] * zr[j] + qg[j] * zi[j];
                    bi[j] = pg[j] * zi[j] - qg[j] * zr[j];
                }
                rows_weighted(vtg, [&br, &bi], [&mut yr[g * n..(g + 1) * n], &mut yi[g * n..(g + 1) * n]]);
            }
        }
    }
}

/// One sample's Daleckii–Krein adjoint: `v̄` from the loop's `z̄_i` and the kept `a_i`
/// (module docs).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn dk_adjoint<E: Elem>(n: usize, layers: usize, s: f64, features: usize, lam: &[f64], v: &[E], a: [&[E]; 2], zbr: &[E], zbi: &[E], vbar: &mut [E]) {
    let zero = E::of(0.0);
    // X = Σ_i Im(p_i q_iᵀ), p = conj(h) ∘ z̄, q = conj(h ∘ a), h = e^{isλ/2}.
    let (hr, hi): (Vec<E>, Vec<E>) = lam.iter().map(|x| (E::of((0.5 * s * x).cos()), E::of((0.5 * s * x).sin()))).unzip();
    // [P_im, P_re] and [Q_re, Q_im], N × 2L row-major, then X = [P_im, P_re]·[Q_re, Q_im]ᵀ.
    let l2 = 2 * layers;
    let (mut pm, mut qm) = (vec![zero; n * l2], vec![zero; n * l2]);
    for i in 0..layers {
        let (ar, ai) = (&a[0][i * n..(i + 1) * n], &a[1][i * n..(i + 1) * n]);
        let (zr, zi) = (&zbr[i * n..(i + 1) * n], &zbi[i * n..(i + 1) * n]);
        for k in 0..n {
            pm[k * l2 + i] = hr[k] * zi[k] - hi[k] * zr[k];
            pm[k * l2 + layers + i] = hr[k] * zr[k] + hi[k] * zi[k];
            qm[k * l2 + i] = hr[k] * ar[k] - hi[k] * ai[k];
            qm[k * l2 + layers + i] = -(hr[k] * ai[k] + hi[k] * ar[k]);
        }
    }
    // Row-major destinations throughout: no element-wise copies out of faer matrices.
    let mut x = vec![zero; n * n];
    faer::linalg::matmul::matmul(
        faer::MatMut::from_row_major_slice_mut(&mut x, n, n),
        faer::Accum::Replace,
        faer::MatRef::from_row_major_slice(&pm, n, l2),
        faer::MatRef::from_row_major_slice(&qm, n, l2).transpose(),
        E::of(1.0),
        faer::Par::Seq,
    );
    // m̄ = s·S ∘ X, S_jk = sinc(α_j − α_k), α = sλ/2 (as in eigen::phases_and_divided_differences),
    // branch-free (`eigen::sinc_of_difference`), so the row loop vectorises.
    let al: Vec<f64> = lam.iter().map(|l| 0.5 * s * l).collect();
    let (sa, ca): (Vec<f64>, Vec<f64>) = al.iter().map(|t| t.sin_cos()).unzip();
    // Only the symmetric part of H̄ is needed (v̄ is (H̄ + H̄ᵀ)/2 on the features), and
    // sym(V m̄ Vᵀ) = V sym(m̄) Vᵀ; with S symmetric (exactly so in floating point: swapping j and
    // k negates the numerator and the denominator exactly), sym(m̄) = s·S ∘ (X + Xᵀ)/2. Row j's
    // entries k ≤ j once, written to both halves.
    let mut srow = vec![0.0f64; n];
    let half = E::of(0.5);
    for j in 0..n {
        let (aj, sj, cj) = (al[j], sa[j], ca[j]);
        for (k, o) in srow[..=j].iter_mut().enumerate() {
            *o = s * crate::eigen::sinc_of_difference(aj - al[k], sj, cj, sa[k], ca[k]);
        }
        for (k, sk) in srow[..j].iter().enumerate() {
            let m = E::of(*sk) * (half * (x[j * n + k] + x[k * n + j]));
            x[j * n + k] = m;
            x[k * n + j] = m;
        }
        x[j * n + j] = E::of(srow[j]) * x[j * n + j];
    }
    // sym(H̄) = V sym(m̄) Vᵀ on the rows that hold features only (98 of 128 at level 2): the
    // first `rows` rows of V against all of it.
    let rows = features.div_ceil(n).min(n);
    let vm = faer::MatRef::from_row_major_slice(v, n, n);
    let vr = faer::MatRef::from_row_major_slice(&v[..rows * n], rows, n);
    let mut t = vec![zero; rows * n];
    faer::linalg::matmul::matmul(faer::MatMut::from_row_major_slice_mut(&mut t, rows, n), faer::Accum::Replace, vr, faer::MatRef::from_row_major_slice(&x, n, n), E::of(1.0), faer::Par::Seq);
    let hb = &mut x[..rows * n];
    faer::linalg::matmul::matmul(faer::MatMut::from_row_major_slice_mut(hb, rows, n), faer::Accum::Replace, faer::MatRef::from_row_major_slice(&t, rows, n), vm.transpose(), E::of(1.0), faer::Par::Seq);
    // v̄ = the first F entries of sym(H̄), row-major.
    vbar.copy_from_slice(&hb[..features]);
}

/// Samples a task of the re-upload loop and its adjoint: each `U_i` (128 KB a part in float32)
/// is read once for the group instead of once a sample (the loop streamed all `L` unitaries,
/// 1.3 MB, from memory for every sample), its rows reused from L1 across the group
/// ([`group_complex_acc`]). Four rather than eight since then: the group's `V` and `Vᵀ` (128 KB
/// a sample in float32) take half as much of L2 (bench/README.md).
const LOOP_GROUP: usize = 4;

/// Split `buf` into `count` consecutive slices of `per` elements.
fn chunks<E>(buf: &mut [E], per: usize) -> Vec<&mut [E]> {
    buf.chunks_mut(per.max(1)).collect()
}

impl<E: Elem> HostReupload<E> {
    /// The forward pass of a batch: `v (B·F)` features (row-major), `layers` re-uploads whose
    /// unitaries (`L·N·N`, re, im, row-major) `unitaries` computes (on the calling side of a
    /// `rayon::join`, while the pool eigendecomposes the samples: the unitaries do not depend on
    /// the data, and their device operations leave cores idle), `s` the embedding scale. Returns
    /// the final states `(re, im)`, `B·N`, the state for the backward, and what `unitaries`
    /// returned besides the values.
    pub fn forward<R: Send, F: Copy + Into<f64> + Sync>(src: Source<'_, F>, b: usize, features: usize, qubits: usize, layers: usize, unitaries: impl FnOnce() -> ([Vec<E>; 2], R) + Send, s: f64) -> ([Vec<E>; 2], Self, R) {
        let n = 1usize << qubits;
        let nn = n * n;
        let (mut lam, mut vv, mut vt) = (vec![0.0; b * n], vec![E::of(0.0); b * nn], vec![E::of(0.0); b * nn]);
        let (_, (u, extra)) = rayon::join(
            || {
                let w = <f64 as crate::eigen::batched::Real>::GROUP;
                let tasks: Vec<_> = chunks(&mut lam, w * n).into_iter().zip(chunks(&mut vv, w * nn)).zip(chunks(&mut vt, w * nn)).enumerate().collect();
                tasks.into_par_iter().for_each(|(g, ((lam, vv), vt))| match &src {
                    Source::Features(v) => decompose_group(n, features, &v[g * w * features..((g + 1) * w * features).min(v.len())], lam, vv, vt),
                    Source::Conv(cv) => {
                        // The group's features, computed here and used once.
                        let mut f = vec![0.0f64; lam.len() / n * features];
                        for (j, o) in f.chunks_exact_mut(features).enumerate() {
                            cv.forward_of(g * w + j, o);
                        }
                        decompose_group(n, features, &f, lam, vv, vt)
                    }
                });
            },
            unitaries,
        );
        let conv = match src {
            Source::Conv(cv) => Some(cv),
            Source::Features(_) => None,
        };
        // U_iᵀ for the forward products (rows of Uᵀ are columns of U).
        let transpose = |m: &Vec<E>| {
            let mut t = vec![E::of(0.0); m.len()];
            for i in 0..layers {
                crate::eigen::transpose_square(&m[i * nn..(i + 1) * nn], &mut t[i * nn..(i + 1) * nn], n);
            }
            t
        };
        let ut = [transpose(&u[0]), transpose(&u[1])];
        let mut st = HostReupload {
            n,
            layers,
            b,
            s,
            features,
            lam,
            v: vv,
            vt,
            a: [vec![E::of(0.0); b * layers * n], vec![E::of(0.0); b * layers * n]],
            w: [vec![E::of(0.0); b * layers * n], vec![E::of(0.0); b * layers * n]],
            u,
            conv,
        };
        let mut psi = [vec![E::of(0.0); b * n], vec![E::of(0.0); b * n]];
        {
            let [ar, ai] = &mut st.a;
            let [wr, wi] = &mut st.w;
            let [pr, pi] = &mut psi;
            let tasks: Vec<_> = chunks(ar, LOOP_GROUP * layers * n)
                .into_iter()
                .zip(chunks(ai, LOOP_GROUP * layers * n))
                .zip(chunks(wr, LOOP_GROUP * layers * n).into_iter().zip(chunks(wi, LOOP_GROUP * layers * n)))
                .zip(chunks(pr, LOOP_GROUP * n).into_iter().zip(chunks(pi, LOOP_GROUP * n)))
                .enumerate()
                .collect();
            let (ut, lam, vv, vt) = (&ut, &st.lam, &st.v, &st.vt);
            tasks.into_par_iter().for_each(|(t, (((ar, ai), (wr, wi)), (pr, pi)))| {
                let c = pr.len() / n;
                let g = t * LOOP_GROUP;
                pulp::Arch::new().dispatch(SampleForward {
                    n,
                    layers,
                    s,
                    lam: &lam[g * n..(g + c) * n],
                    v: &vv[g * nn..(g + c) * nn],
                    vt: &vt[g * nn..(g + c) * nn],
                    ut,
                    a: [ar, ai],
                    w: [wr, wi],
                    psi: [pr, pi],
                });
            });
        }
        (psi, st, extra)
    }

    /// The backward pass from `ψ̄_L` (`B·N`, re and im): `Ū (L·N·N re, im)` first (the loop's
    /// adjoint and four products over the batch a layer), handed to `with_ubar`, which runs on
    /// the calling side of a `rayon::join` while the pool forms every sample's `∂L/∂H` (the
    /// caller's backward through the unitaries needs only `Ū`); then `v̄ (B·F)`, or, for features
    /// computed from images, `K̄, β̄` (each sample's `v̄` is used as it is made).
    pub fn backward<R: Send>(&self, gbar: [&[E]; 2], with_ubar: impl FnOnce([Vec<E>; 2]) -> R + Send) -> (Cotangent<E>, R) {
        let (n, layers, b, features) = (self.n, self.layers, self.b, self.features);
        let nn = n * n;
        let ln = layers * n;
        let mut pbar = [vec![E::of(0.0); b * ln], vec![E::of(0.0); b * ln]];
        let mut zbar = [vec![E::of(0.0); b * ln], vec![E::of(0.0); b * ln]];
        let mut vbar = vec![E::of(0.0); b * features];
        let pass = |adjoint: bool, pbar: &mut [Vec<E>; 2], zbar: &mut [Vec<E>; 2], vbar: &mut [E]| {
            let [pr, pi] = pbar;
            let [zr, zi] = zbar;
            // The loop's adjoint a group of samples a task (each U_i read once a group); the
            // Daleckii–Krein adjoint a sample a task (its GEMMs are per sample).
            let group = if adjoint { 1 } else { LOOP_GROUP };
            let tasks: Vec<_> = chunks(pr, group * ln)
                .into_iter()
                .zip(chunks(pi, group * ln))
                .zip(chunks(zr, group * ln).into_iter().zip(chunks(zi, group * ln)))
                .zip(chunks(vbar, group * features))
                .enumerate()
                .collect();
            tasks
                .into_par_iter()
                .map(|(t, (((pr, pi), (zr, zi)), vb))| {
                let c = pr.len() / ln;
                let g = t * group;
                pulp::Arch::new().dispatch(SampleBackward {
                    n,
                    layers,
                    s: self.s,
                    features,
                    lam: &self.lam[g * n..(g + c) * n],
                    v: &self.v[g * nn..(g + c) * nn],
                    vt: &self.vt[g * nn..(g + c) * nn],
                    a: [&self.a[0][g * ln..(g + c) * ln], &self.a[1][g * ln..(g + c) * ln]],
                    u: &self.u,
                    gbar: [&gbar[0][g * n..(g + c) * n], &gbar[1][g * n..(g + c) * n]],
                    pbar: [pr, pi],
                    zbar: [zr, zi],
                    vbar: &mut *vb,
                    adjoint,
                });
                // Sample g's K̄, β̄ while its v̄ is in cache.
                match (&self.conv, adjoint) {
                    (Some(cv), true) => {
                        let mut acc = vec![0.0f64; cv.grad_len()];
                        cv.grad_of(g, vb, E::wide, &mut acc);
                        Some(acc)
                    }
                    _ => None,
                }
            })
                .collect::<Vec<_>>()
        };
        let _ = pass(false, &mut pbar, &mut zbar, &mut vbar);
        // Ū_i = Σ_b ψ̄_{b,i} w_{b,i}ᴴ: re = P_r W_rᵀ + P_i W_iᵀ, im = P_i W_rᵀ − P_r W_iᵀ, with
        // P, W the (B × N) matrices of layer i (row stride L·N in the per-sample layout).
        let ub: Vec<[Vec<E>; 2]> = (0..layers)
            .into_par_iter()
            .map(|i| {
                fn view<E>(x: &[E], off: usize, b: usize, n: usize, stride: usize) -> faer::MatRef<'_, E> {
                    faer::MatRef::from_row_major_slice_with_stride(&x[off..], b, n, stride)
                }
                let o = i * n;
                let (p_r, p_i, w_r, w_i) = (view(&pbar[0], o, b, n, ln), view(&pbar[1], o, b, n, ln), view(&self.w[0], o, b, n, ln), view(&self.w[1], o, b, n, ln));
                let (mut re, mut im) = (vec![E::of(0.0); nn], vec![E::of(0.0); nn]);
                use faer::linalg::matmul::matmul;
                let mut rm = faer::MatMut::from_row_major_slice_mut(&mut re, n, n);
                matmul(rm.as_mut(), faer::Accum::Replace, p_r.transpose(), w_r, E::of(1.0), faer::Par::Seq);
                matmul(rm, faer::Accum::Add, p_i.transpose(), w_i, E::of(1.0), faer::Par::Seq);
                let mut im_ = faer::MatMut::from_row_major_slice_mut(&mut im, n, n);
                matmul(im_.as_mut(), faer::Accum::Replace, p_i.transpose(), w_r, E::of(1.0), faer::Par::Seq);
                matmul(im_, faer::Accum::Add, p_r.transpose(), w_i, E::of(-1.0), faer::Par::Seq);
                [re, im]
            })
            .collect();
        let mut out = [Vec::with_capacity(layers * nn), Vec::with_capacity(layers * nn)];
        for [re, im] in ub {
            out[0].extend(re);
            out[1].extend(im);
        }
        let (partial, r) = rayon::join(|| pass(true, &mut pbar, &mut zbar, &mut vbar), || with_ubar(out));
        let cot = match &self.conv {
            // The samples' sums added in sample order: the same result on any thread count.
            Some(cv) => Cotangent::Conv(
                partial.into_iter().flatten().fold(vec![0.0; cv.grad_len()], |mut acc, p| {
                    for (a, x) in acc.iter_mut().zip(&p) {
                        *a += x;
                    }
                    acc
                }),
                [cv.co, cv.c, cv.k],
            ),
            None => Cotangent::Features(vbar),
        };
        (cot, r)
    }
}

/// A batch's host loop in the model's dtype.
#[derive(Debug)]
pub enum HostRun {
    /// float32 models.
    F32(HostReupload<f32>),
    /// float64 models.
    F64(HostReupload<f64>),
}

fn host_vec<E: Elem, const D: usize>(t: &Tensor<D>) -> Vec<E> {
    let data = t.to_data();
    match (data.as_slice::<f32>(), data.as_slice::<f64>()) {
        (Ok(x), _) => x.iter().map(|&y| E::of(y as f64)).collect(),
        (_, Ok(x)) => x.iter().map(|&y| E::of(y)).collect(),
        _ => data.iter::<f64>().map(E::of).collect(),
    }
}

/// A batch's features as stored.
#[derive(Clone, Copy)]
enum Feats<'a> {
    F32(&'a [f32]),
    F64(&'a [f64]),
}

fn upload<E: Elem, const D: usize>(v: Vec<E>, shape: [usize; D], like: &Tensor<2>) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), (&like.device(), like.dtype()))
}

/// What [`HostRun::backward`] hands back for the features, on the device, untracked.
#[derive(Debug)]
pub enum HostGrad {
    /// `v̄ (B, F)`, after [`HostRun::forward`].
    Features(Tensor<2>),
    /// `K̄ (C_out, C, k, k)` and `β̄ (C_out)`, after [`HostRun::forward_conv`].
    Conv {
        /// `K̄`.
        kernel: Tensor<4>,
        /// `β̄`.
        bias: Tensor<1>,
    },
}

impl HostGrad {
    /// `v̄`, for features given as a tensor.
    pub fn into_features(self) -> Option<Tensor<2>> {
        match self {
            HostGrad::Features(t) => Some(t),
            HostGrad::Conv { .. } => None,
        }
    }
}

impl HostRun {
    /// The forward pass of `features (B, F)` with the unitaries `(L, N, N)` that `unitaries`
    /// makes (concurrently with the samples' eigendecompositions, see
    /// [`HostReupload::forward`]): the final states `(B, N)` on the features' device (not
    /// tracked), what the backward needs, and the unitaries as made (tracked where they are) with
    /// what else `unitaries` returned.
    pub fn forward<X: Send>(features: &Tensor<2>, unitaries: impl FnOnce() -> (CTensor<3>, X) + Send, qubits: usize, layers: usize, s: f64) -> (CTensor<2>, Self, (CTensor<3>, X)) {
        let [b, f] = features.dims();
        // The features read in their stored dtype (a float64 copy of the batch's 2.5 M entries
        // costs page faults, docs/performance.md).
        let data = features.to_data();
        let widened: Vec<f64>;
        let v: Feats<'_> = match (data.as_slice::<f32>(), data.as_slice::<f64>()) {
            (Ok(x), _) => Feats::F32(x),
            (_, Ok(x)) => Feats::F64(x),
            _ => {
                widened = data.iter::<f64>().collect();
                Feats::F64(&widened)
            }
        };
        match v {
            Feats::F32(x) => Self::run(Source::Features(x), b, f, features, unitaries, qubits, layers, s),
            Feats::F64(x) => Self::run(Source::Features(x), b, f, features, unitaries, qubits, layers, s),
        }
    }

    /// [`Self::forward`] with the features `(B, C_out·Ho·Wo)` of `images (B, C, H, W)` under the
    /// square kernel `(C_out, C, k, k)` and `bias (C_out)` (the level-2 feature stack composed,
    /// [`crate::model::HybridNet::features_composed`]), computed on the host a group of samples
    /// at a time ([`crate::hostconv`]) in float64; the model's dtype is the kernel's.
    pub fn forward_conv<X: Send>(images: &Tensor<4>, kernel: &Tensor<4>, bias: &Tensor<1>, unitaries: impl FnOnce() -> (CTensor<3>, X) + Send, qubits: usize, layers: usize, s: f64) -> (CTensor<2>, Self, (CTensor<3>, X)) {
        let [b, c, h, w] = images.dims();
        let [co, _, k, _] = kernel.dims();
        let cv = ImageConv::new([b, c, h, w, co, k], host_vec::<f64, 4>(images), host_vec::<f64, 4>(kernel), host_vec::<f64, 1>(bias));
        let f = cv.features();
        Self::run::<f64, X>(Source::Conv(cv), b, f, &kernel.clone().reshape([co, c * k * k]), unitaries, qubits, layers, s)
    }

    #[allow(clippy::too_many_arguments)]
    fn run<F: Copy + Into<f64> + Sync, X: Send>(src: Source<'_, F>, b: usize, f: usize, like: &Tensor<2>, unitaries: impl FnOnce() -> (CTensor<3>, X) + Send, qubits: usize, layers: usize, s: f64) -> (CTensor<2>, Self, (CTensor<3>, X)) {
        let n = 1usize << qubits;
        macro_rules! go {
            ($e:ty, $variant:ident) => {{
                let make = || {
                    let (us, x) = unitaries();
                    ([host_vec::<$e, 3>(&us.re), host_vec::<$e, 3>(&us.im)], (us, x))
                };
                let ([pr, pi], st, us) = HostReupload::<$e>::forward(src, b, f, qubits, layers, make, s);
                let psi = CTensor::new(upload(pr, [b, n], like), upload(pi, [b, n], like));
                (psi, HostRun::$variant(st), us)
            }};
        }
        match like.dtype() {
            DType::F32 => go!(f32, F32),
            _ => go!(f64, F64),
        }
    }

    /// From `ψ̄_L (B, N)` (re, im): `Ū (L, N, N)` handed to `with_ubar` (run concurrently with
    /// the rest, see [`HostReupload::backward`]), and the features' cotangent, on `like`'s
    /// device in its dtype, without autodiff.
    pub fn backward<R: Send>(&self, gbar: &CTensor<2>, like: &Tensor<2>, with_ubar: impl FnOnce(CTensor<3>) -> R + Send) -> (HostGrad, R) {
        macro_rules! go {
            ($st:expr, $e:ty) => {{
                let st = $st;
                let (gr, gi) = (host_vec::<$e, 2>(&gbar.re), host_vec::<$e, 2>(&gbar.im));
                let (l, n) = (st.layers, st.n);
                let (cot, r) = st.backward([&gr, &gi], |[ur, ui]| {
                    with_ubar(CTensor::new(upload(ur, [l, n, n], like).inner(), upload(ui, [l, n, n], like).inner()))
                });
                let g = match cot {
                    Cotangent::Conv(g, [co, c, k]) => {
                        let kl = g.len() - co;
                        let kernel = upload(g[..kl].iter().map(|&x| <$e>::of(x)).collect(), [co, c, k, k], like).inner();
                        let bias = upload(g[kl..].iter().map(|&x| <$e>::of(x)).collect(), [co], like).inner();
                        HostGrad::Conv { kernel, bias }
                    }
                    Cotangent::Features(vb) => HostGrad::Features(upload(vb, [st.b, st.features], like).inner()),
                };
                (g, r)
            }};
        }
        match self {
            HostRun::F32(st) => go!(st, f32),
            HostRun::F64(st) => go!(st, f64),
        }
    }
}

/// `exp(i s H)` by a host eigendecomposition, and the whole re-upload loop on the host where the
/// model is trained or evaluated (this module): the default data embedding (`eigh`). As a
/// [`crate::primitives::DataEmbedding`] (formed `W`, factors) it is [`crate::eigen::EighEmbedding`].
#[derive(Debug, Clone, Copy, Default)]
pub struct EighHostLoop;

impl DataEmbedding for EighHostLoop {
    fn exp_i(&self, h: Tensor<3>, s: f64) -> CTensor<3> {
        crate::eigen::EighEmbedding.exp_i(h, s)
    }
    fn embed(&self, h: Tensor<3>, s: f64) -> crate::primitives::Embedded {
        crate::eigen::EighEmbedding.embed(h, s)
    }
    fn embed_deferred(&self, h: Tensor<3>, s: f64) -> Option<crate::factored::EigenEmbedded> {
        crate::eigen::EighEmbedding.embed_deferred(h, s)
    }
    fn host_loop(&self) -> bool {
        true
    }
    fn name(&self) -> String {
        "eigh".into()
    }
}

