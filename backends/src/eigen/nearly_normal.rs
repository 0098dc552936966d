//! The general eigendecomposition `A = V Λ V⁻¹` of a nearly normal complex matrix by Newton
//! refinement from its Hermitian part's eigenvectors: the complex-parameter mode's drifted
//! generators, at a fraction of a general (Hessenberg and complex Schur) solver's cost.
//!
//! # The algorithm
//! With `G = −iA = H + iK` (`H`, `K` Hermitian; `K` is the drift, small against `H` in training),
//! the Hermitian `H = U M Uᴴ` (faer's self-adjoint solver, `U` unitary) makes
//! `B₀ = Uᴴ G U` diagonal up to the drift. Each Newton step writes `B = D + E` (`D` the diagonal,
//! `E` the rest) and removes `E` to first order with `X = I + P`, `P_ij = E_ij / (D_j − D_i)`
//! (`PD − DP = E`), so that `B(I + P) = (I + P)D + EP` exactly and
//!
//! `B' = (I + P)⁻¹ B (I + P) = D + (I + P)⁻¹ (E P)`:
//!
//! one product `EP` (of size `‖E‖²/gap`) and a solve with `I + P` (an LU, or the Neumann series
//! `Σ_{m<k} (−P)^m EP` where `k ≤ 3` terms leave a remainder below the rounding of `D`, or
//! nothing once `‖E‖_F‖P‖_F` is). The
//! off-diagonal part falls quadratically (4–5 steps for the training's generators, from
//! `‖E‖/gap ≈ 0.2–1.7`); the eigenvectors are `V = U ∏(I + P_k)`, normalised, and `V⁻¹` comes
//! from an LU of `V`.
//!
//! # When it declines
//! It returns `None` (the caller then uses faer's general solver, [`crate::eigen::eig_general`])
//! when the input is not finite, when two diagonal entries coincide, when a step's `‖P‖_F`
//! exceeds [`MAX_STEP`] or the off-diagonal part does not at least halve (the drift is not small
//! against the eigenvalue gaps), after [`MAX_ITERATIONS`], or when the result fails its own
//! check: the residual `‖G V − V Λ‖_F ≤ n·u·‖G‖_F·‖V‖_F` (measured `‖AV − VΛ‖_F/‖A‖_F` =
//! 2.4–2.5e-15 on SU(128) generators drifted as training drifts them, faer's general solver
//! 4.9–5.1e-15: `examples/general_eigensolvers.rs`). So what it returns is an
//! eigendecomposition to working precision whatever the path to it; `backends/tests/eigen.rs`
//! checks both solvers' residuals on one catalogue and which one each case takes.
use faer::linalg::matmul::matmul;
use faer::linalg::solvers::{DenseSolveCore, PartialPivLu, Solve};
use faer::{Accum, Mat, Par, c64};

/// Newton steps before the refinement gives up.
pub const MAX_ITERATIONS: usize = 8;

/// The most terms of the Neumann series for `(I + P)⁻¹ (E P)` before an LU is cheaper.
const NEUMANN_TERMS: usize = 3;

/// The largest `‖P‖_F` a step may take: beyond it the drift is not small against the eigenvalue
/// gaps of the Hermitian part and the iteration would not converge quadratically (the training's
/// generators take 0.3–2 on the first step, and 1e-2 or less after it).
pub const MAX_STEP: f64 = 4.0;

/// `‖M‖_F` as a plain sum of squares: faer's `norm_l2` (scaled against overflow, pairwise) took a
/// quarter of the refinement's time; an overflow here (entries beyond ~1e154) makes the residual
/// check fail and the caller use faer's solver.
fn frobenius(m: &Mat<c64>) -> f64 {
    (0..m.ncols()).map(|j| m.col(j).iter().map(|z| z.re * z.re + z.im * z.im).sum::<f64>()).sum::<f64>().sqrt()
}

/// `(λ, V, V⁻¹)` of `A` (row-major `re`, `im`, `n × n`) as [`crate::eigen::eig_general`] returns
/// them: `[λ_re, λ_im, V_re, V_im, V⁻¹_re, V⁻¹_im]` (matrices row-major, eigenvectors as unit
/// columns) and `κ_F(V) = ‖V‖_F‖V⁻¹‖_F/n`; `None` where the refinement declines (module docs).
#[allow(clippy::type_complexity)]
pub fn eig_nearly_normal(n: usize, re: &[f64], im: &[f64]) -> Option<([Vec<f64>; 6], f64)> {
    if n == 0 || re.len() != n * n || im.len() != n * n || !re.iter().chain(im).all(|x| x.is_finite()) {
        return None;
    }
    let u = f64::EPSILON / 2.0;
    let one = c64::new(1.0, 0.0);
    let g = Mat::<c64>::from_fn(n, n, |i, j| c64::new(im[i * n + j], -re[i * n + j]));
    let h = Mat::<c64>::from_fn(n, n, |i, j| (g[(i, j)] + g[(j, i)].conj()) * 0.5);
    let (q, _) = crate::eigen::faer_evd::evd(h.as_ref());
    let mut t = Mat::<c64>::zeros(n, n);
    let mut b = Mat::<c64>::zeros(n, n);
    matmul(t.as_mut(), Accum::Replace, g.as_ref(), q.as_ref(), one, Par::Seq);
    matmul(b.as_mut(), Accum::Replace, q.adjoint(), t.as_ref(), one, Par::Seq);
    // X = ∏(I + P_k); `None` while it is the identity.
    let mut x: Option<Mat<c64>> = None;
    let mut p = Mat::<c64>::zeros(n, n);
    let mut z = Mat::<c64>::zeros(n, n);
    let mut d = vec![c64::new(0.0, 0.0); n];
    let mut previous = f64::INFINITY;
    let mut converged = false;
    for _ in 0..MAX_ITERATIONS {
        for (k, dk) in d.iter_mut().enumerate() {
            *dk = b[(k, k)];
            b[(k, k)] = c64::new(0.0, 0.0);
        }
        let dnorm = d.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
        let (mut off, mut pn) = (0.0f64, 0.0f64);
        for j in 0..n {
            let (ej, pj) = (b.col(j), p.as_mut().col_mut(j));
            // P_ij = E_ij / (D_j − D_i) = E_ij · conj(δ)/|δ|², written out (the library's
            // division also scales against overflow); the diagonal stays 0.
            for (i, (w, e)) in pj.iter_mut().zip(ej.iter()).enumerate() {
                let (x, y) = (d[j].re - d[i].re, d[j].im - d[i].im);
                let r = if i == j { 0.0 } else { 1.0 / (x * x + y * y) };
                *w = c64::new((e.re * x + e.im * y) * r, (e.im * x - e.re * y) * r);
                off += e.norm_sqr();
                pn += w.norm_sqr();
            }
        }
        let (off, pn) = (off.sqrt(), pn.sqrt());
        if off <= u * dnorm {
            converged = true;
            break;
        }
        if !pn.is_finite() || pn > MAX_STEP || off > 0.5 * previous {
            return None;
        }
        previous = off;
        // X ← X (I + P).
        match x.as_mut() {
            None => {
                let mut m = p.clone();
                for k in 0..n {
                    m[(k, k)] = one;
                }
                x = Some(m);
            }
            Some(m) => {
                matmul(t.as_mut(), Accum::Replace, m.as_ref(), p.as_ref(), one, Par::Seq);
                *m += &t;
            }
        }
        if off * pn <= u * dnorm {
            // `EP` is below the rounding of `D`: B' = D.
            b.fill(c64::new(0.0, 0.0));
            converged = true;
            break;
        }
        // B' = D + (I + P)⁻¹ (E P), `b` holding `E` (its diagonal cleared above).
        matmul(z.as_mut(), Accum::Replace, b.as_ref(), p.as_ref(), one, Par::Seq);
        let zn = frobenius(&z);
        // The Neumann series Σ_{m<k} (−P)^m Z by Horner (k − 1 products), its remainder at most
        // ‖P‖^k‖Z‖/(1 − ‖P‖), where that is below the rounding of D within k ≤ 3 (an LU and its
        // solve cost about three products); else the LU.
        let terms = (1..=NEUMANN_TERMS).find(|&k| pn < 0.5 && pn.powi(k as i32) * zn / (1.0 - pn) <= u * dnorm);
        if let Some(k) = terms {
            // k = 1: Z itself.
            if k > 1 {
                let y0 = z.clone();
                for _ in 1..k {
                    matmul(t.as_mut(), Accum::Replace, p.as_ref(), z.as_ref(), one, Par::Seq);
                    z.copy_from(&y0);
                    z -= &t;
                }
            }
        } else {
            for k in 0..n {
                p[(k, k)] = one;
            }
            PartialPivLu::new(p.as_ref()).solve_in_place(z.as_mut());
            for k in 0..n {
                p[(k, k)] = c64::new(0.0, 0.0);
            }
        }
        std::mem::swap(&mut b, &mut z);
        for (k, dk) in d.iter().enumerate() {
            b[(k, k)] += *dk;
        }
    }
    if !converged {
        return None;
    }
    let lam: Vec<c64> = (0..n).map(|k| d[k] + b[(k, k)]).collect();
    let mut v = match &x {
        None => q,
        Some(m) => {
            let mut v = Mat::<c64>::zeros(n, n);
            matmul(v.as_mut(), Accum::Replace, q.as_ref(), m.as_ref(), one, Par::Seq);
            v
        }
    };
    for j in 0..n {
        let s = 1.0 / (0..n).map(|i| v[(i, j)].norm_sqr()).sum::<f64>().sqrt();
        for i in 0..n {
            v[(i, j)] *= s;
        }
    }
    // The check: ‖G V − V Λ‖_F ≤ n·u·‖G‖_F·‖V‖_F.
    matmul(t.as_mut(), Accum::Replace, g.as_ref(), v.as_ref(), one, Par::Seq);
    let mut res = 0.0f64;
    for j in 0..n {
        for i in 0..n {
            res += (t[(i, j)] - v[(i, j)] * lam[j]).norm_sqr();
        }
    }
    let (gn, vn) = (frobenius(&g), frobenius(&v));
    if !(res.sqrt() <= n as f64 * u * gn * vn) {
        return None;
    }
    let w = v.partial_piv_lu().inverse();
    // λ(A) = i·λ(G).
    let lam: Vec<c64> = lam.iter().map(|l| c64::new(-l.im, l.re)).collect();
    crate::eigen::faer_evd::general_output(&lam, v.as_ref(), w.as_ref())
}
