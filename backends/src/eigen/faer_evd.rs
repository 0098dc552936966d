//! faer's eigensolvers as the host code calls them, shared by [`crate::eigen`] and
//! [`crate::nearly_normal`]: the self-adjoint eigendecomposition with the divide-and-conquer
//! cut-over tuned for 128×128, and the row-major layout of a general eigendecomposition's
//! `(λ, V, V⁻¹)`.

/// The divide-and-conquer cut-over of faer's tridiagonal eigensolver: below this size it uses the
/// implicit QR algorithm. 32 instead of faer's 128 is ~20% faster for the 128×128 matrices here
/// (measured in `bench/README.md`).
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
/// [`crate::nearly_normal::eig_nearly_normal`].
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
