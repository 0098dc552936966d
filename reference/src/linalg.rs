//! Dense float64 linear algebra for the reference: self-checking eigendecompositions, the
//! Padé-13 matrix exponential, and the adjoints (reverse-mode derivatives) of the
//! exponentials the model uses.
//!
//! Adjoint convention throughout: for a real loss `L` and a complex matrix `X`, the adjoint
//! `X̄` is defined by `dL = Re⟨X̄, dX⟩_F = Re Σ conj(X̄_ab) dX_ab`.
use crate::{C64, ReferenceError, Result};
use ndarray::{Array1, Array2, ArrayViewMut2, Axis, ShapeBuilder, Slice};
use ndarray_linalg::{Eigh, UPLO};

/// Largest accepted relative eigen-residual `‖AV − VΛ‖_F / max(‖A‖_F, 1)` and orthogonality
/// residual `‖V†V − I‖_F / √n`. LAPACK's backward error is `O(n·u)` with `u = 1.1e-16`; this
/// threshold leaves three orders of magnitude for `n ≤ 256` and still catches wrong answers
/// (the known C-layout trap gives residuals of order 1).
pub const EIG_RESIDUAL_THRESHOLD: f64 = 1e-10;

fn fro_c(a: &Array2<C64>) -> f64 {
    a.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt()
}

fn fro_r(a: &Array2<f64>) -> f64 {
    a.iter().map(|z| z * z).sum::<f64>().sqrt()
}

/// Conjugate transpose.
pub fn adjoint(a: &Array2<C64>) -> Array2<C64> {
    a.t().mapv(|z| z.conj())
}

/// `A = V diag(λ) V†` for Hermitian `A`, checked by its residuals.
///
/// The matrix is copied to Fortran layout first: ndarray-linalg's complex `eigh` on a C-layout
/// array returns the eigenvectors of `Aᵀ = conj(A)` (residual ≈ 1.9 measured on a 4×4 matrix).
pub fn eigh_hermitian(a: &Array2<C64>) -> Result<(Array1<f64>, Array2<C64>)> {
    let n = a.nrows();
    let mut f = Array2::<C64>::zeros((n, n).f());
    f.assign(a);
    let (w, v) = f.eigh(UPLO::Lower).map_err(|e| ReferenceError::Lapack {
        what: "zheev (eigh_hermitian)",
        message: e.to_string(),
    })?;
    let lam = Array2::from_diag(&w.mapv(|x| C64::new(x, 0.0)));
    let res = fro_c(&(a.dot(&v) - v.dot(&lam))) / fro_c(a).max(1.0);
    check("eigh_hermitian: ‖AV − VΛ‖_F / ‖A‖_F", res, n)?;
    let orth = fro_c(&(adjoint(&v).dot(&v) - Array2::<C64>::eye(n))) / (n as f64).sqrt();
    check("eigh_hermitian: ‖V†V − I‖_F / √n", orth, n)?;
    Ok((w, v))
}

/// `A = Q diag(λ) Qᵀ` for real symmetric `A`, checked by its residuals.
pub fn eigh_symmetric(a: &Array2<f64>) -> Result<(Array1<f64>, Array2<f64>)> {
    let n = a.nrows();
    let mut f = Array2::<f64>::zeros((n, n).f());
    f.assign(a);
    let (w, q) = f.eigh(UPLO::Lower).map_err(|e| ReferenceError::Lapack {
        what: "dsyev (eigh_symmetric)",
        message: e.to_string(),
    })?;
    let res = fro_r(&(a.dot(&q) - &q * &w)) / fro_r(a).max(1.0);
    check("eigh_symmetric: ‖AQ − QΛ‖_F / ‖A‖_F", res, n)?;
    let orth = fro_r(&(q.t().dot(&q) - Array2::<f64>::eye(n))) / (n as f64).sqrt();
    check("eigh_symmetric: ‖QᵀQ − I‖_F / √n", orth, n)?;
    Ok((w, q))
}

fn check(what: &'static str, residual: f64, n: usize) -> Result<()> {
    if residual.is_finite() && residual <= EIG_RESIDUAL_THRESHOLD {
        Ok(())
    } else {
        Err(ReferenceError::Residual { what, residual, threshold: EIG_RESIDUAL_THRESHOLD, n })
    }
}

/// The 1-norm (largest column sum of absolute values).
pub fn norm1(a: &Array2<C64>) -> f64 {
    a.columns().into_iter().map(|c| c.iter().map(|z| z.norm()).sum::<f64>()).fold(0.0, f64::max)
}

const PADE13: [f64; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];
const THETA13: f64 = 5.371920351148152;

/// `exp(A)` for a general complex matrix by the [13/13] Padé approximant with scaling and
/// squaring (Higham 2005, degree 13 always: the reference favours accuracy over speed).
pub fn expm(a: &Array2<C64>) -> Result<Array2<C64>> {
    let n = a.nrows();
    let nrm = norm1(a);
    if !nrm.is_finite() {
        return Err(ReferenceError::NonFinite { what: "expm input".into() });
    }
    let s = if nrm > THETA13 { (nrm / THETA13).log2().ceil() as i32 } else { 0 };
    let a = a.mapv(|z| z / 2f64.powi(s));
    let b = |k: usize| C64::new(PADE13[k], 0.0);
    let id = Array2::<C64>::eye(n);
    let a2 = a.dot(&a);
    let a4 = a2.dot(&a2);
    let a6 = a4.dot(&a2);
    let u_inner = a6.dot(&(&a6 * b(13) + &a4 * b(11) + &a2 * b(9)))
        + &a6 * b(7)
        + &a4 * b(5)
        + &a2 * b(3)
        + &id * b(1);
    let u = a.dot(&u_inner);
    let v = a6.dot(&(&a6 * b(12) + &a4 * b(10) + &a2 * b(8)))
        + &a6 * b(6)
        + &a4 * b(4)
        + &a2 * b(2)
        + &id * b(0);
    let mut r = solve(&(&v - &u), &(&u + &v))?;
    for _ in 0..s {
        r = r.dot(&r);
    }
    Ok(r)
}

/// The `n×n` block of `m` at `(r0, c0)` (slice calls rather than ndarray's `s!`, which carries
/// `allow(unsafe_code)`).
fn block(m: &mut Array2<C64>, r0: usize, c0: usize, n: usize) -> ArrayViewMut2<'_, C64> {
    m.view_mut().slice_axis_move(Axis(0), Slice::from(r0..r0 + n)).slice_axis_move(Axis(1), Slice::from(c0..c0 + n))
}

/// The Fréchet derivative `L_exp(A, E)` as the top-right block of `exp([[A, E], [0, A]])`.
///
/// `L` is linear in `E`, so `E` enters scaled to unit 1-norm and the result is scaled back:
/// otherwise a large direction (a cotangent `Ū` of 1e186 in a model whose states grow to that
/// size) sets the block matrix's norm, hence the number of squarings (~600), and `A`'s
/// contribution drowns in `1 + 2^{−s}A` (found by conformance `nonnormal.grad.level2`).
pub fn expm_frechet(a: &Array2<C64>, e: &Array2<C64>) -> Result<Array2<C64>> {
    let n = a.nrows();
    let t = norm1(e);
    if t == 0.0 {
        return Ok(Array2::zeros((n, n)));
    }
    if !t.is_finite() {
        return Err(ReferenceError::NonFinite { what: "expm_frechet direction".into() });
    }
    let mut big = Array2::<C64>::zeros((2 * n, 2 * n));
    block(&mut big, 0, 0, n).assign(a);
    block(&mut big, n, n, n).assign(a);
    block(&mut big, 0, n, n).assign(&e.mapv(|z| z / t));
    let mut x = expm(&big)?;
    Ok(block(&mut x, 0, n, n).mapv(|z| z * t))
}

/// Adjoint of `U = exp(A)`: `Ā = L_exp(A†, Ū)`.
pub fn expm_adjoint(a: &Array2<C64>, ubar: &Array2<C64>) -> Result<Array2<C64>> {
    expm_frechet(&adjoint(a), ubar)
}

/// `(e^{iλ_k·s} − e^{iλ_l·s}) / (λ_k − λ_l)`, stably: `i s e^{i s m} sinc(s δ)`,
/// `m = (λ_k + λ_l)/2`, `δ = (λ_k − λ_l)/2`.
fn divided_difference(lk: f64, ll: f64, s: f64) -> C64 {
    let m = 0.5 * (lk + ll);
    let d = 0.5 * (lk - ll) * s;
    let sinc = if d.abs() < 1e-8 { 1.0 - d * d / 6.0 } else { d.sin() / d };
    C64::new(0.0, s) * C64::from_polar(1.0, s * m) * sinc
}

/// `exp(i H)` for Hermitian `H` by eigendecomposition, with what its adjoint needs.
pub struct ExpIHermitian {
    /// The unitary `exp(iH)`.
    pub u: Array2<C64>,
    lam: Array1<f64>,
    v: Array2<C64>,
}

impl ExpIHermitian {
    /// Decompose and exponentiate.
    pub fn new(h: &Array2<C64>) -> Result<Self> {
        let (lam, v) = eigh_hermitian(h)?;
        let d = Array2::from_diag(&lam.mapv(|l| C64::from_polar(1.0, l)));
        let u = v.dot(&d).dot(&adjoint(&v));
        Ok(Self { u, lam, v })
    }

    /// Adjoint w.r.t. `H` (Daleckii–Krein): `H̄ = V (conj(Φ) ∘ (V† Ū V)) V†`.
    pub fn backward(&self, ubar: &Array2<C64>) -> Array2<C64> {
        let n = self.lam.len();
        let mut inner = adjoint(&self.v).dot(ubar).dot(&self.v);
        for k in 0..n {
            for l in 0..n {
                inner[[k, l]] *= divided_difference(self.lam[k], self.lam[l], 1.0).conj();
            }
        }
        self.v.dot(&inner).dot(&adjoint(&self.v))
    }
}

/// `W = exp(i s H)` for real symmetric `H` by eigendecomposition, with its adjoint.
pub struct ExpISymmetric {
    /// The unitary `exp(i s H)`.
    pub w: Array2<C64>,
    lam: Array1<f64>,
    q: Array2<f64>,
    s: f64,
}

impl ExpISymmetric {
    /// Decompose and exponentiate.
    pub fn new(h: &Array2<f64>, s: f64) -> Result<Self> {
        let (lam, q) = eigh_symmetric(h)?;
        let qc = q.mapv(|x| C64::new(x, 0.0));
        let scaled = &qc * &lam.mapv(|l| C64::from_polar(1.0, s * l));
        let w = scaled.dot(&qc.t());
        Ok(Self { w, lam, q, s })
    }

    /// Adjoint w.r.t. the real symmetric `H`, given `W̄`: `Re(Q (conj(Φ) ∘ (Qᵀ W̄ Q)) Qᵀ)`,
    /// symmetrised (only symmetric perturbations of `H` exist).
    pub fn backward(&self, wbar: &Array2<C64>) -> Array2<f64> {
        let n = self.lam.len();
        let qc = self.q.mapv(|x| C64::new(x, 0.0));
        let mut inner = qc.t().dot(wbar).dot(&qc);
        for k in 0..n {
            for l in 0..n {
                inner[[k, l]] *= divided_difference(self.lam[k], self.lam[l], self.s).conj();
            }
        }
        let hbar = qc.dot(&inner).dot(&qc.t()).mapv(|z| z.re);
        (&hbar + &hbar.t()) * 0.5
    }
}

/// Solve `A X = B` by Gaussian elimination with partial pivoting.
///
/// Written here rather than taken from LAPACK: OpenBLAS 0.3.21's threaded `zgetrf` (Debian
/// bookworm) crashes with SIGSEGV on 128×128 complex matrices from a 2 MiB test thread.
pub fn solve(a: &Array2<C64>, b: &Array2<C64>) -> Result<Array2<C64>> {
    let n = a.nrows();
    let mut a = a.clone();
    let mut x = b.clone();
    let scale = norm1(&a);
    for k in 0..n {
        let (p, pmax) = (k..n)
            .map(|r| (r, a[[r, k]].norm()))
            .fold((k, -1.0), |best, cur| if cur.1 > best.1 { cur } else { best });
        if !(pmax > 1e-300 * scale.max(1e-300)) {
            return Err(ReferenceError::Lapack { what: "solve", message: format!("singular pivot at column {k}") });
        }
        if p != k {
            for c in 0..n {
                a.swap([k, c], [p, c]);
            }
            for c in 0..x.ncols() {
                x.swap([k, c], [p, c]);
            }
        }
        let piv = a[[k, k]];
        for r in k + 1..n {
            let f = a[[r, k]] / piv;
            if f == C64::new(0.0, 0.0) {
                continue;
            }
            for c in k..n {
                let v = a[[k, c]];
                a[[r, c]] -= f * v;
            }
            for c in 0..x.ncols() {
                let v = x[[k, c]];
                x[[r, c]] -= f * v;
            }
        }
    }
    for k in (0..n).rev() {
        for c in 0..x.ncols() {
            let mut acc = x[[k, c]];
            for j in k + 1..n {
                acc -= a[[k, j]] * x[[j, c]];
            }
            x[[k, c]] = acc / a[[k, k]];
        }
    }
    Ok(x)
}
