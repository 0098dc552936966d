//! The level-2 head's forward pass without eigenvectors: `exp(isH)` applied to the states by a
//! Chebyshev expansion on the tridiagonal form of each data Hamiltonian. For passes that need the
//! final states only (a test pass, `qcreep evaluate`); a training step's adjoint needs `H`'s
//! eigendecomposition ([`crate::hostdru`]).
//!
//! # Why
//! The re-upload loop `ψ ← U_i e^{isH} ψ` (docs/spec.md §4) applies one matrix function of `H`
//! to `L = 10` vectors. [`crate::hostdru`] diagonalises `H` for it (the batched solver: Householder
//! reduction, QL eigenvalues, inverse iteration with re-orthogonalisation, `V = Q·Z`); in a
//! forward-only pass that eigensolver was ~80% of the time (perf of `qcreep evaluate` on
//! Fashion-MNIST, 2026-12-22), the inverse iteration and its Gram–Schmidt alone 45%. Here
//! `H = Q T Qᵀ` is reduced by the same batched Householder code ([`crate::eigen::batched::tridiagonal_group_rows`]:
//! `4n³/3` flops, `Q` kept as its reflectors), and `e^{isT}` meets a vector through `K`
//! tridiagonal products.
//!
//! # What it computes
//! With Gershgorin's bounds `[lo, hi]` of `T`'s spectrum, `c = (lo + hi)/2`, `r = (hi − lo)/2`,
//! `X = (T − c)/r` (spectrum in `[−1, 1]`) and `ω = s·r`:
//! `e^{isT} = e^{isc} e^{iωX} = e^{isc} Σ_k ε_k i^k J_k(ω) T_k(X)` (Jacobi–Anger; `ε_0 = 1`,
//! `ε_k = 2`), `T_k(X) y` by the three-term recurrence `y_{k+1} = 2X y_k − y_{k−1}` (stable:
//! `‖T_k(X)‖₂ ≤ 1`). The series stops at the first `K > ω` with `(ω/2)^{K+1}/(K+1)! < 10⁻¹⁸`,
//! which bounds every dropped `|J_k(ω)|` and their sum (`|J_k(ω)| ≤ (ω/2)^k/k!`): the
//! truncation error is below `10⁻¹⁷‖y‖` against rounding of `~K·u‖y‖`. `J_0…J_K` by the power
//! series for `ω ≤ 1` and Miller's backward recurrence normalised by `J_0 + 2Σ J_{2k} = 1`
//! otherwise. Each layer then costs `Qᵀψ` and `Q·y` through the reflectors (`8n²` flops for a
//! complex vector) and `K` tridiagonal products (`~12n` each; `K` was 35–42 on Fashion-MNIST
//! with the authors' level-2 weights), against the eigendecomposition loop's `V` products of the
//! same `8n²`.
//!
//! Float64 throughout, whatever the model's dtype; the states are rounded to it by the caller.
//! Checked against the eigendecomposition loop (`backends/tests/deferred.rs`) and against the
//! float64 reference by the conformance row `forward.level2.frozen`.
use crate::eigen::batched::{TridiagOut, tridiagonal_group_rows};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// The truncation bound on `(ω/2)^{K+1}/(K+1)!`.
const TAIL: f64 = 1e-18;

/// `J_0(ω) … J_K(ω)` for `ω ≥ 0`, `K` the truncation of the module docs.
pub fn bessel_series(omega: f64) -> Vec<f64> {
    assert!(omega >= 0.0 && omega.is_finite(), "ω = {omega}");
    let half = 0.5 * omega;
    let (mut k, mut t) = (0usize, 1.0f64);
    loop {
        let next = t * half / (k + 1) as f64;
        if (k as f64) > omega && next < TAIL {
            break;
        }
        t = next;
        k += 1;
    }
    let kmax = k;
    if omega <= 1.0 {
        // J_k = Σ_m (−1)^m (ω/2)^{2m+k} / (m!(m+k)!): decreasing terms, no cancellation here.
        return (0..=kmax)
            .map(|k| {
                let mut term = (0..k).fold(1.0, |a, j| a * half / (j + 1) as f64);
                let mut sum = term;
                for m in 1..40 {
                    term *= -half * half / (m as f64 * (m + k) as f64);
                    sum += term;
                    if term.abs() < 1e-20 * sum.abs() {
                        break;
                    }
                }
                sum
            })
            .collect();
    }
    // Miller: downward from well past K, where J_m/J_K is negligible.
    let start = kmax + 20 + (kmax as f64).sqrt() as usize * 2;
    let start = start + start % 2;
    let mut j = vec![0.0f64; start + 2];
    j[start] = 1e-300;
    for m in (1..=start).rev() {
        j[m - 1] = 2.0 * m as f64 / omega * j[m] - j[m + 1];
        if j[m - 1].abs() > 1e250 {
            j.iter_mut().for_each(|x| *x *= 1e-250);
        }
    }
    let norm = j[0] + 2.0 * (1..=start / 2).map(|m| j[2 * m]).sum::<f64>();
    j.truncate(kmax + 1);
    j.iter_mut().for_each(|x| *x /= norm);
    j
}

/// `e^{isT}` of one symmetric tridiagonal `T`, ready to meet vectors: the shifted and scaled
/// `X = ±(T − c)/r` (its off-diagonal zero-padded at both ends, so the product has no branch),
/// the coefficients `J_k(ω)` and the phase `e^{isc}`.
pub struct TridiagExp {
    n: usize,
    dd: Vec<f64>,
    /// `X[i, i−1]` (0 for `i = 0`).
    lower: Vec<f64>,
    /// `X[i, i+1]` (0 for `i = n−1`).
    upper: Vec<f64>,
    jk: Vec<f64>,
    phase: (f64, f64),
}

impl TridiagExp {
    /// For `d` (diagonal) and `e` (`e[i] = T[i+1, i]`, `e[n−1]` ignored) and the scale `s`.
    pub fn new(d: &[f64], e: &[f64], s: f64) -> Self {
        let n = d.len();
        let off = |i: usize| if i + 1 < n { e[i].abs() } else { 0.0 };
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..n {
            let rad = off(i) + if i > 0 { e[i - 1].abs() } else { 0.0 };
            lo = lo.min(d[i] - rad);
            hi = hi.max(d[i] + rad);
        }
        let (c, r) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        let phase = ((s * c).cos(), (s * c).sin());
        if !(r > 1e-300) {
            // T = cI (or a non-finite input, which the NaN phase carries into the states).
            return Self { n, dd: vec![0.0; n], lower: vec![0.0; n], upper: vec![0.0; n], jk: vec![1.0], phase };
        }
        // s < 0: e^{iωX} with ω = |s|r and X negated.
        let inv = if s < 0.0 { -1.0 } else { 1.0 } / r;
        let dd = d.iter().map(|x| (x - c) * inv).collect();
        let lower = (0..n).map(|i| if i > 0 { e[i - 1] * inv } else { 0.0 }).collect();
        let upper = (0..n).map(|i| if i + 1 < n { e[i] * inv } else { 0.0 }).collect();
        Self { n, dd, lower, upper, jk: bessel_series((s * r).abs()), phase }
    }

    /// `(x_re, x_im) ← e^{isT}(x_re, x_im)`.
    pub fn apply(&self, xr: &mut [f64], xi: &mut [f64]) {
        pulp::Arch::new().dispatch(Series { t: self, xr, xi });
    }
}

/// [`TridiagExp::apply`] inside pulp's entry point, so that its loops vectorise at the CPU's width.
struct Series<'a> {
    t: &'a TridiagExp,
    xr: &'a mut [f64],
    xi: &'a mut [f64],
}

impl pulp::WithSimd for Series<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Series { t, xr, xi } = self;
        let n = t.n;
        // y_k as (re, im) buffers of n + 2 with zeros at both ends.
        let padded = |x: &[f64]| {
            let mut v = vec![0.0; n + 2];
            v[1..=n].copy_from_slice(x);
            v
        };
        let (mut pr, mut pi) = (padded(xr), padded(xi));
        let (mut cr, mut ci) = (vec![0.0; n + 2], vec![0.0; n + 2]);
        let (mut nr, mut ni) = (vec![0.0; n + 2], vec![0.0; n + 2]);
        let (mut ar, mut ai): (Vec<f64>, Vec<f64>) = (xr.iter().map(|v| t.jk[0] * v).collect(), xi.iter().map(|v| t.jk[0] * v).collect());
        #[inline(always)]
        fn step(t: &TridiagExp, v: &[f64], prev: &[f64], two: f64, first: bool, out: &mut [f64]) {
            let n = t.n;
            let it = out[1..=n].iter_mut().zip(&t.dd).zip(&t.lower).zip(&t.upper).zip(v[0..n].iter().zip(&v[1..=n]).zip(&v[2..n + 2])).zip(&prev[1..=n]);
            for (((((o, dd), lo), up), ((vl, vc), vu)), p) in it {
                let y = dd * vc + lo * vl + up * vu;
                *o = if first { y } else { two * y - p };
            }
        }
        #[inline(always)]
        fn accumulate(k: usize, w: f64, cr: &[f64], ci: &[f64], ar: &mut [f64], ai: &mut [f64]) {
            let it = ar.iter_mut().zip(ai.iter_mut()).zip(cr.iter().zip(ci));
            match k % 4 {
                0 => it.for_each(|((a, b), (u, v))| {
                    *a += w * u;
                    *b += w * v;
                }),
                1 => it.for_each(|((a, b), (u, v))| {
                    *a -= w * v;
                    *b += w * u;
                }),
                2 => it.for_each(|((a, b), (u, v))| {
                    *a -= w * u;
                    *b -= w * v;
                }),
                _ => it.for_each(|((a, b), (u, v))| {
                    *a += w * v;
                    *b -= w * u;
                }),
            }
        }
        for k in 1..t.jk.len() {
            if k == 1 {
                step(t, &pr, &pr, 1.0, true, &mut cr);
                step(t, &pi, &pi, 1.0, true, &mut ci);
            } else {
                step(t, &cr, &pr, 2.0, false, &mut nr);
                step(t, &ci, &pi, 2.0, false, &mut ni);
                std::mem::swap(&mut pr, &mut cr);
                std::mem::swap(&mut pi, &mut ci);
                std::mem::swap(&mut cr, &mut nr);
                std::mem::swap(&mut ci, &mut ni);
            }
            // acc += 2 J_k i^k y_k.
            accumulate(k, 2.0 * t.jk[k], &cr[1..=n], &ci[1..=n], &mut ar, &mut ai);
        }
        let (pc, ps) = t.phase;
        for ((x, y), (u, v)) in xr.iter_mut().zip(xi.iter_mut()).zip(ar.iter().zip(&ai)) {
            *x = pc * u - ps * v;
            *y = ps * u + pc * v;
        }
    }
}

/// `out = Qᵀx` (re and im), or with `back` `out = Q x`, for `Q = H₀H₁⋯H_{n−3}` given by its
/// reflectors (`H_k = I − τ_k v_k v_kᵀ`, [`TridiagOut`]'s layout): `Qᵀ` applies `H₀` first, `Q`
/// applies `H_{n−3}` first; `4(n − k − 1)` flops a reflector a real vector (`2n²` in all, as a
/// product with `Q` formed, without forming it), inside pulp's entry point.
struct Rotate<'a> {
    n: usize,
    ys: &'a [f64],
    tau: &'a [f64],
    x: [&'a [f64]; 2],
    out: [&'a mut [f64]; 2],
    back: bool,
}

impl pulp::WithSimd for Rotate<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Rotate { n, ys, tau, x: [xr, xi], out: [or, oi], back } = self;
        or.copy_from_slice(xr);
        oi.copy_from_slice(xi);
        let m = tau.len();
        #[inline(always)]
        fn reflect(v: &[f64], t: f64, r: &mut [f64], i: &mut [f64]) {
            // v[0] = 1 implicitly (the stored entry is not read).
            let (mut a, mut b) = (r[0], i[0]);
            for ((vv, rr), ii) in v[1..].iter().zip(&r[1..]).zip(&i[1..]) {
                a += vv * rr;
                b += vv * ii;
            }
            let (a, b) = (t * a, t * b);
            r[0] -= a;
            i[0] -= b;
            for ((vv, rr), ii) in v[1..].iter().zip(r[1..].iter_mut()).zip(i[1..].iter_mut()) {
                *rr -= a * vv;
                *ii -= b * vv;
            }
        }
        for j in 0..m {
            let k = if back { m - 1 - j } else { j };
            reflect(&ys[k * n + k + 1..(k + 1) * n], tau[k], &mut or[k + 1..], &mut oi[k + 1..]);
        }
    }
}

/// Samples a task: one group of the batched reduction.
const GROUP: usize = <f64 as crate::eigen::batched::Real>::GROUP;

/// The final states `ψ_L (B·N, re and im)` of `b` samples whose features `feat(sample, out)`
/// writes (`out`: `f ≤ N²` values, zero-padded to the `N × N` data Hamiltonian
/// `H = (M + Mᵀ)/2`), for the unitaries `u (L·N·N, re and im, row-major)` and the embedding
/// scale `s`: `ψ ← U_i e^{isH} ψ` from `|+⟩`, a rayon task a group of samples.
#[allow(clippy::too_many_arguments)]
pub fn forward_states(b: usize, f: usize, qubits: usize, layers: usize, s: f64, feat: &(dyn Fn(usize, &mut [f64]) + Sync), u: [&[f64]; 2]) -> [Vec<f64>; 2] {
    let n = 1usize << qubits;
    let nn = n * n;
    assert!(f <= nn && u[0].len() == layers * nn && u[1].len() == layers * nn, "features ≤ N², unitaries L·N·N");
    let (mut out_r, mut out_i) = (vec![0.0; b * n], vec![0.0; b * n]);
    out_r.par_chunks_mut(GROUP * n).zip(out_i.par_chunks_mut(GROUP * n)).enumerate().for_each(|(g, (or, oi))| {
        let count = or.len() / n;
        let first = g * GROUP;
        let mut feats = vec![0.0; count * f];
        for (j, o) in feats.chunks_exact_mut(f).enumerate() {
            feat(first + j, o);
        }
        let m2 = n.saturating_sub(2);
        let (mut d, mut e, mut ys, mut tau) = (vec![0.0; count * n], vec![0.0; count * n], vec![0.0; count * nn], vec![0.0; count * m2]);
        {
            let mut outs: Vec<TridiagOut<'_>> =
                d.chunks_mut(n).zip(e.chunks_mut(n)).zip(ys.chunks_mut(nn).zip(tau.chunks_mut(m2.max(1)))).map(|((d, e), (ys, tau))| TridiagOut { d, e, ys, tau: &mut tau[..m2] }).collect();
            tridiagonal_group_rows::<f64>(n, |lane, buf| crate::hostdru::hamiltonian_lower(n, &feats[lane * f..(lane + 1) * f], buf), &mut outs);
        }
        // States as N × count column-major (sample j's state in column j), re and im.
        let plus = 1.0 / (n as f64).sqrt();
        let (mut pr, mut pi) = (vec![plus; count * n], vec![0.0; count * n]);
        let (mut wr, mut wi) = (vec![0.0; count * n], vec![0.0; count * n]);
        let exps: Vec<TridiagExp> = (0..count).map(|j| TridiagExp::new(&d[j * n..(j + 1) * n], &e[j * n..(j + 1) * n], s)).collect();
        let (mut yr, mut yi) = (vec![0.0; n], vec![0.0; n]);
        for l in 0..layers {
            for (j, ex) in exps.iter().enumerate() {
                let (yj, tj) = (&ys[j * nn..(j + 1) * nn], &tau[j * m2..(j + 1) * m2]);
                let span = j * n..(j + 1) * n;
                pulp::Arch::new().dispatch(Rotate { n, ys: yj, tau: tj, x: [&pr[span.clone()], &pi[span.clone()]], out: [&mut yr, &mut yi], back: false });
                ex.apply(&mut yr, &mut yi);
                pulp::Arch::new().dispatch(Rotate { n, ys: yj, tau: tj, x: [&yr, &yi], out: [&mut wr[span.clone()], &mut wi[span]], back: true });
            }
            // ψ = U_l w for the whole group: Re = Ur·wr − Ui·wi, Im = Ur·wi + Ui·wr.
            let ur = MatRef::from_row_major_slice(&u[0][l * nn..(l + 1) * nn], n, n);
            let ui = MatRef::from_row_major_slice(&u[1][l * nn..(l + 1) * nn], n, n);
            let (wrm, wim) = (MatRef::from_column_major_slice(&wr, n, count), MatRef::from_column_major_slice(&wi, n, count));
            matmul(MatMut::from_column_major_slice_mut(&mut pr, n, count), Accum::Replace, ur, wrm, 1.0, Par::Seq);
            matmul(MatMut::from_column_major_slice_mut(&mut pr, n, count), Accum::Add, ui, wim, -1.0, Par::Seq);
            matmul(MatMut::from_column_major_slice_mut(&mut pi, n, count), Accum::Replace, ur, wim, 1.0, Par::Seq);
            matmul(MatMut::from_column_major_slice_mut(&mut pi, n, count), Accum::Add, ui, wrm, 1.0, Par::Seq);
        }
        or.copy_from_slice(&pr);
        oi.copy_from_slice(&pi);
    });
    [out_r, out_i]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `J_k(ω)` against tabulated values (Abramowitz & Stegun, Table 9.1 and 9.4) and the
    /// identity `J_0 + 2ΣJ_{2k} = 1` across the two branches; `e^{isT}` against the dense
    /// eigendecomposition of the same tridiagonal matrix (faer), relative 2-norm error, for
    /// spectra wide (ω ≈ 60) and narrow (ω ≈ 0.3), and unitarity (`‖e^{isT}x‖ = ‖x‖`).
    #[test]
    fn the_bessel_values_and_the_exponential_match_textbook_and_dense_results() {
        let mut failures = Vec::new();
        // A&S: J_0(1) = 0.7651976866, J_1(1) = 0.4400505857, J_0(10) = −0.2459357645,
        // J_1(10) = 0.0434727462, J_5(10) = −0.2340615282.
        let j1 = bessel_series(1.0);
        let j10 = bessel_series(10.0);
        for (got, want, what) in [(j1[0], 0.7651976866, "J_0(1)"), (j1[1], 0.4400505857, "J_1(1)"), (j10[0], -0.2459357645, "J_0(10)"), (j10[1], 0.0434727462, "J_1(10)"), (j10[5], -0.2340615282, "J_5(10)")] {
            if (got - want).abs() > 1e-9 {
                failures.push(format!("{what} = {got}, tabulated {want}"));
            }
        }
        for w in [0.0, 1e-6, 0.5, 1.0, 1.5, 30.0, 200.0] {
            let j = bessel_series(w);
            let sum = j[0] + 2.0 * j.iter().skip(2).step_by(2).sum::<f64>();
            if (sum - 1.0).abs() > 1e-14 {
                failures.push(format!("ω = {w}: J_0 + 2ΣJ_2k − 1 = {:.2e}", sum - 1.0));
            }
        }
        let n = 24;
        let mut r = qcreep_params::rng::SplitMix64(3);
        for (width, s) in [(30.0, 2.0), (0.3, 1.0), (5.0, -0.7)] {
            let d: Vec<f64> = (0..n).map(|_| width * (2.0 * r.uniform() - 1.0)).collect();
            let e: Vec<f64> = (0..n).map(|i| if i + 1 < n { width * (2.0 * r.uniform() - 1.0) } else { 0.0 }).collect();
            let (xr, xi): (Vec<f64>, Vec<f64>) = (0..n).map(|_| (r.uniform() - 0.5, r.uniform() - 0.5)).unzip();
            let dense: Vec<f64> = (0..n * n).map(|k| {
                let (i, j) = (k / n, k % n);
                if i == j { d[i] } else if i == j + 1 { e[j] } else if j == i + 1 { e[i] } else { 0.0 }
            }).collect();
            let (lam, v) = crate::eigen::eigh_real(n, &dense);
            // want = V e^{isΛ} Vᵀ x
            let (mut ar, mut ai) = (vec![0.0; n], vec![0.0; n]);
            for k in 0..n {
                let (pr, pi): (f64, f64) = (0..n).fold((0.0, 0.0), |(a, b), i| (a + v[i * n + k] * xr[i], b + v[i * n + k] * xi[i]));
                let (c, sn) = ((s * lam[k]).cos(), (s * lam[k]).sin());
                ar[k] = c * pr - sn * pi;
                ai[k] = sn * pr + c * pi;
            }
            let want: Vec<(f64, f64)> = (0..n).map(|i| (0..n).fold((0.0, 0.0), |(a, b), k| (a + v[i * n + k] * ar[k], b + v[i * n + k] * ai[k]))).collect();
            let (mut gr, mut gi) = (xr.clone(), xi.clone());
            TridiagExp::new(&d, &e, s).apply(&mut gr, &mut gi);
            let err: f64 = (0..n).map(|i| (gr[i] - want[i].0).powi(2) + (gi[i] - want[i].1).powi(2)).sum::<f64>().sqrt();
            let norm: f64 = (0..n).map(|i| xr[i] * xr[i] + xi[i] * xi[i]).sum::<f64>().sqrt();
            let gnorm: f64 = (0..n).map(|i| gr[i] * gr[i] + gi[i] * gi[i]).sum::<f64>().sqrt();
            if err > 1e-12 * norm || (gnorm - norm).abs() > 1e-12 * norm {
                failures.push(format!("width {width}, s {s}: ‖Δ‖₂/‖x‖₂ = {:.2e}, ‖e^{{isT}}x‖/‖x‖ − 1 = {:.2e}", err / norm, gnorm / norm - 1.0));
            }
        }
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }
}
