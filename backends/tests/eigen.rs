//! The eigendecomposition primitives' own invariants: residuals of the host solvers
//! (`‖AV − VΛ‖_F/‖A‖_F`, `‖VᵀV − I‖_F/√n`) and the divided differences against their definition.
use qcreep_backends::eigen::{eigh_hermitian, eigh_real, phases_and_divided_differences};
use qcreep_backends::rng::SplitMix64;

#[test]
fn real_and_hermitian_eigensolvers_have_small_residuals() {
    let n = 40;
    let mut r = SplitMix64(5);
    let m: Vec<f64> = (0..n * n).map(|_| r.normal()).collect();
    let a: Vec<f64> = (0..n * n).map(|i| 0.5 * (m[i] + m[(i % n) * n + i / n])).collect();
    let (lam, v) = eigh_real(n, &a);
    assert!(lam.windows(2).all(|w| w[0] <= w[1]), "ascending");
    let (mut res, mut orth, mut norm) = (0.0, 0.0, 0.0);
    for i in 0..n {
        for j in 0..n {
            let av: f64 = (0..n).map(|k| a[i * n + k] * v[k * n + j]).sum();
            res += (av - v[i * n + j] * lam[j]).powi(2);
            norm += a[i * n + j].powi(2);
            let vtv: f64 = (0..n).map(|k| v[k * n + i] * v[k * n + j]).sum();
            orth += (vtv - if i == j { 1.0 } else { 0.0 }).powi(2);
        }
    }
    assert!((res / norm).sqrt() < 1e-13, "‖AV − VΛ‖_F/‖A‖_F = {:e}", (res / norm).sqrt());
    assert!((orth / n as f64).sqrt() < 1e-13, "‖VᵀV − I‖_F/√n = {:e}", (orth / n as f64).sqrt());
    // Hermitian: A = S + iK with S symmetric, K antisymmetric.
    let im: Vec<f64> = (0..n * n).map(|i| 0.5 * (m[i] - m[(i % n) * n + i / n])).collect();
    let (lam, vr, vi) = eigh_hermitian(n, &a, &im);
    let mut res = 0.0;
    for i in 0..n {
        for j in 0..n {
            let (mut x, mut y) = (0.0, 0.0);
            for k in 0..n {
                let (p, q) = (a[i * n + k], im[i * n + k]);
                let (s, t) = (vr[k * n + j], vi[k * n + j]);
                x += p * s - q * t;
                y += p * t + q * s;
            }
            res += (x - vr[i * n + j] * lam[j]).powi(2) + (y - vi[i * n + j] * lam[j]).powi(2);
        }
    }
    let na: f64 = a.iter().chain(&im).map(|x| x * x).sum();
    assert!((res / na).sqrt() < 1e-13, "Hermitian ‖AV − VΛ‖_F/‖A‖_F = {:e}", (res / na).sqrt());
}

#[test]
fn divided_differences_match_their_definition_and_the_derivative_limit() {
    let s = 0.37;
    // Well separated, close (|Δa| < 1/8, the series branch), and equal eigenvalues.
    let lam = [-3.0, -0.2, 0.1, 0.1 + 1e-9, 0.5, 0.9, 4.0];
    let (er, ei, fr, fi) = phases_and_divided_differences(&lam, s);
    let n = lam.len();
    let mut worst = 0.0f64;
    for j in 0..n {
        assert!((er[j] - (s * lam[j]).cos()).abs() < 1e-15 && (ei[j] - (s * lam[j]).sin()).abs() < 1e-15);
        for k in 0..n {
            let d = lam[j] - lam[k];
            // Definition for separated pairs, i s e^{isλ} in the limit.
            let (wr, wi) = if d.abs() > 1e-3 {
                (((s * lam[j]).cos() - (s * lam[k]).cos()) / d, ((s * lam[j]).sin() - (s * lam[k]).sin()) / d)
            } else {
                (-s * (s * lam[j]).sin(), s * (s * lam[j]).cos())
            };
            let tol = if d.abs() > 1e-3 { 1e-13 / d.abs().min(1.0) } else { 1e-9 };
            worst = worst.max(((fr[j * n + k] - wr).abs() + (fi[j * n + k] - wi).abs()) / tol);
        }
    }
    assert!(worst <= 1.0, "worst error / tolerance = {worst}");
}
