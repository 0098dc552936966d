//! faer's eigensolvers as the host code calls them: the self-adjoint eigendecomposition with the
//! divide-and-conquer cut-over tuned for 128×128 (real: [`eigh_real_faer`], the per-matrix
//! solver's twin; complex Hermitian: [`eigh_hermitian`]), and the general complex one
//! ([`eig_general`]) with the row-major layout of its `(λ, V, V⁻¹)`, which
//! [`super::nearly_normal`] shares.

/// The divide-and-conquer cut-over of faer's tridiagonal eigensolver: below this size it uses the
/// implicit QR algorithm. 32 instead of faer's 128 is faster for the 128×128 matrices here
/// (`cargo run -p qcreep-backends --example eigensolvers`; docs/performance.md, "Design numbers").
const RECURSION_THRESHOLD: usize = 32;

/// `(V, λ)` of a self-adjoint matrix (the lower triangle read) by faer's solver with
/// [`RECURSION_THRESHOLD`]: eigenvalues ascending, eigenvectors as the columns of `V`.
pub(crate) fn evd<T: faer::traits::ComplexField>(a: faer::MatRef<'_, T>) -> (faer::Mat<T>, Vec<T>) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd::{self, ComputeEigenvectors, SelfAdjointEvdParams};
    let n = a.nrows();
    let mut params: SelfAdjointEvdParams = faer::Auto::<T>::auto();
    params.recursion_threshold = RECURSION_THRESHOLD;
    let par = faer::Par::Seq;
    let mut mem = MemBuffer::new(evd::self_adjoint_evd_scratch::<T>(n, ComputeEigenvectors::Yes, par, params.into()));
    let mut u = faer::Mat::<T>::zeros(n, n);
    let mut s = faer::diag::Diag::<T>::zeros(n);
    evd::self_adjoint_evd(a, s.as_mut(), Some(u.as_mut()), par, MemStack::new(&mut mem), params.into())
        .expect("the self-adjoint eigensolver converges on finite input");
    let lam = (0..n).map(|i| s[i].clone()).collect();
    (u, lam)
}

/// `(λ, V, V⁻¹)` as [`crate::eigen::eig_general`] returns them (row-major `(re, im)` pairs) and
/// `κ_F(V) = ‖V‖_F ‖V⁻¹‖_F / n`; `None` when `κ` is not finite. Shared by it and
/// [`crate::eigen::nearly_normal::eig_nearly_normal`].
#[allow(clippy::type_complexity)]
pub(crate) fn general_output(lam: &[faer::c64], v: faer::MatRef<'_, faer::c64>, w: faer::MatRef<'_, faer::c64>) -> Option<([Vec<f64>; 6], f64)> {
    let n = lam.len();
    let mut out: [Vec<f64>; 6] = std::array::from_fn(|k| vec![0.0; if k < 2 { n } else { n * n }]);
    let (mut nu, mut ni) = (0.0f64, 0.0f64);
    for i in 0..n {
        out[0][i] = lam[i].re;
        out[1][i] = lam[i].im;
        for j in 0..n {
            let (z, w) = (v[(i, j)], w[(i, j)]);
            out[2][i * n + j] = z.re;
            out[3][i * n + j] = z.im;
            out[4][i * n + j] = w.re;
            out[5][i * n + j] = w.im;
            nu += z.re * z.re + z.im * z.im;
            ni += w.re * w.re + w.im * w.im;
        }
    }
    let kappa = (nu * ni).sqrt() / n as f64;
    kappa.is_finite().then_some((out, kappa))
}

/// `(λ, V)` of a real symmetric matrix by faer's self-adjoint solver (tridiagonalisation, divide
/// and conquer, back-transformation), as [`eigh_real`](super::ql::eigh_real) lays them out.
pub fn eigh_real_faer(n: usize, a: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let m = faer::Mat::<f64>::from_fn(n, n, |i, j| a[i * n + j]);
    let (u, lam) = evd(m.as_ref());
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            v[i * n + j] = u[(i, j)];
        }
    }
    (lam, v)
}

/// `(λ, V)` of a complex Hermitian `n × n` matrix given as row-major real and imaginary parts:
/// `V` as `(re, im)`, row-major, eigenvectors as columns.
pub fn eigh_hermitian(n: usize, re: &[f64], im: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let m = faer::Mat::<faer::c64>::from_fn(n, n, |i, j| faer::c64::new(re[i * n + j], im[i * n + j]));
    let (u, lam) = evd(m.as_ref());
    let lam = lam.iter().map(|z| z.re).collect();
    let (mut vr, mut vi) = (vec![0.0; n * n], vec![0.0; n * n]);
    for i in 0..n {
        for j in 0..n {
            let z = u[(i, j)];
            vr[i * n + j] = z.re;
            vi[i * n + j] = z.im;
        }
    }
    (lam, vr, vi)
}

/// `(λ, V, V⁻¹)` of a general complex `n × n` matrix (row-major re, im), all as row-major
/// `(re, im)` pairs, and `κ_F(V) = ‖V‖_F ‖V⁻¹‖_F / n` (1 for a unitary `V`); `None` when the
/// eigensolver fails or `V` is singular to working precision.
#[allow(clippy::type_complexity)]
pub fn eig_general(n: usize, re: &[f64], im: &[f64]) -> Option<([Vec<f64>; 6], f64)> {
    let m = faer::Mat::<faer::c64>::from_fn(n, n, |i, j| faer::c64::new(re[i * n + j], im[i * n + j]));
    let e = faer::linalg::solvers::Eigen::new(m.as_ref()).ok()?;
    let u = e.U();
    let s = e.S();
    use faer::linalg::solvers::DenseSolveCore;
    let inv = u.partial_piv_lu().inverse();
    let lam: Vec<faer::c64> = (0..n).map(|i| s[i]).collect();
    general_output(&lam, u, inv.as_ref())
}
