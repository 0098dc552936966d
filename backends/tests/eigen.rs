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

#[test]
fn general_eigensolver_has_small_residuals_and_exp_divided_differences_match_their_definition() {
    use qcreep_backends::eigen::{eig_general, exp_divided_differences};
    let n = 24;
    let mut r = SplitMix64(9);
    let re: Vec<f64> = (0..n * n).map(|_| r.normal()).collect();
    let im: Vec<f64> = (0..n * n).map(|_| 0.3 * r.normal()).collect();
    let ([lr, li, vr, vi, wr, wi], kappa) = eig_general(n, &re, &im).expect("a random complex matrix is diagonalisable");
    assert!(kappa >= 1.0 - 1e-12, "κ_F(V) = ‖V‖_F‖V⁻¹‖_F/n ≥ 1, got {kappa}");
    let (mut res, mut inv, mut norm) = (0.0, 0.0, 0.0);
    for i in 0..n {
        for j in 0..n {
            // (A V)_ij − V_ij λ_j and (V V⁻¹)_ij − δ_ij, complex.
            let (mut x, mut y, mut p, mut q) = (0.0, 0.0, 0.0, 0.0);
            for k in 0..n {
                let (a, b) = (re[i * n + k], im[i * n + k]);
                let (s, t) = (vr[k * n + j], vi[k * n + j]);
                x += a * s - b * t;
                y += a * t + b * s;
                let (c, d) = (wr[k * n + j], wi[k * n + j]);
                let (g, h) = (vr[i * n + k], vi[i * n + k]);
                p += g * c - h * d;
                q += g * d + h * c;
            }
            let (s, t) = (vr[i * n + j], vi[i * n + j]);
            x -= s * lr[j] - t * li[j];
            y -= s * li[j] + t * lr[j];
            res += x * x + y * y;
            norm += re[i * n + j].powi(2) + im[i * n + j].powi(2);
            inv += (p - if i == j { 1.0 } else { 0.0 }).powi(2) + q * q;
        }
    }
    assert!((res / norm).sqrt() < 1e-12 * kappa, "‖AV − VΛ‖_F/‖A‖_F = {:e} (κ = {kappa:.2})", (res / norm).sqrt());
    assert!((inv / n as f64).sqrt() < 1e-12 * kappa, "‖VV⁻¹ − I‖_F/√n = {:e}", (inv / n as f64).sqrt());
    // Divided differences of exp: (e^{λj} − e^{λk})/(λj − λk) for separated pairs, e^{λj} on the
    // diagonal, and continuity across the series/closed-form switch at |d| = 1/8.
    let lr2 = [0.3, 0.3 + 0.2499, 0.3 + 0.2501, -1.0, 2.0];
    let li2 = [0.1, 0.1, 0.1, 0.5, -0.7];
    let (er, ei, fr, fi) = exp_divided_differences(&lr2, &li2);
    let c = |a: f64, b: f64| faer::c64::new(a, b);
    let m = lr2.len();
    for j in 0..m {
        assert!((c(er[j], ei[j]) - c(lr2[j], li2[j]).exp()).norm() < 1e-15 * c(lr2[j], li2[j]).exp().norm());
        for k in 0..m {
            let f = c(fr[j * m + k], fi[j * m + k]);
            let (lj, lk) = (c(lr2[j], li2[j]), c(lr2[k], li2[k]));
            let want = if j == k { lj.exp() } else { (lj.exp() - lk.exp()) / (lj - lk) };
            let tol = if (lj - lk).norm() < 1e-3 { 1e-12 } else { 1e-13 };
            assert!((f - want).norm() <= tol * want.norm(), "F[{j},{k}] = {f} vs {want}");
        }
    }
}
