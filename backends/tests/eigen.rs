//! The eigendecomposition primitives' own invariants: residuals of the host solvers
//! (`‖AV − VΛ‖_F/‖A‖_F`, `‖VᵀV − I‖_F/√n`; for the general ones `‖VV⁻¹ − I‖_F/√n` and the
//! eigenvalues of the Newton refinement against faer's) and the divided differences against
//! their definition.
use qcreep_backends::eigen::{eigh_hermitian, eigh_real, eigh_real_faer, eigh_real_ql, phases_and_divided_differences};
use qcreep_backends::eigen::batched::{eigh_group, eigh_real_batch_cols, eigh_real_batched, GroupOut, Real};
use qcreep_params::rng::SplitMix64;

/// `(‖AV − VΛ‖_F/‖A‖_F, ‖VᵀV − I‖_F/√n)` (the residual absolute where `A = 0`).
fn residuals(n: usize, a: &[f64], lam: &[f64], v: &[f64]) -> (f64, f64) {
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
    let norm = if norm > 0.0 { norm } else { 1.0 };
    ((res / norm).sqrt(), (orth / n as f64).sqrt())
}

/// `(‖AV − VΛ‖_F/‖A‖_F, ‖VV⁻¹ − I‖_F/√n, ‖A‖_F)` of a general eigendecomposition
/// `[λ_re, λ_im, V_re, V_im, V⁻¹_re, V⁻¹_im]` (row-major) of `A = re + i·im`.
fn general_residuals(n: usize, re: &[f64], im: &[f64], [lr, li, vr, vi, wr, wi]: &[Vec<f64>; 6]) -> (f64, f64, f64) {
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
    ((res / norm).sqrt(), (inv / n as f64).sqrt(), norm.sqrt())
}

/// Symmetric test matrices: random, the data Hamiltonians' zero-padded shape, and the hard cases
/// of a tridiagonal QL solver (repeated and clustered eigenvalues, a huge spread, rank one,
/// zero, the smallest sizes, Wilkinson's W⁺₂₁ with its nearly equal pairs).
fn catalogue() -> Vec<(String, usize, Vec<f64>)> {
    let mut r = SplitMix64(23);
    let sym = |n: usize, m: &[f64]| -> Vec<f64> { (0..n * n).map(|k| 0.5 * (m[k] + m[(k % n) * n + k / n])).collect() };
    let mut out = Vec::new();
    for n in [1usize, 2, 3, 17, 64, 128] {
        let m: Vec<f64> = (0..n * n).map(|_| r.normal()).collect();
        out.push((format!("random normal n={n}"), n, sym(n, &m)));
    }
    let n = 128;
    let m: Vec<f64> = (0..n * n).map(|k| if k / n < 98 { 3.0 * (2.0 * r.uniform() - 1.0) + 0.3 } else { 0.0 }).collect();
    out.push(("data Hamiltonian shape (98 of 128 rows, offset 0.3)".into(), n, sym(n, &m)));
    let diag = |n: usize, d: &dyn Fn(usize) -> f64| -> Vec<f64> { (0..n * n).map(|k| if k / n == k % n { d(k / n) } else { 0.0 }).collect() };
    out.push(("3·I, n=50".into(), 50, diag(50, &|_| 3.0)));
    out.push(("zero, n=20".into(), 20, vec![0.0; 400]));
    out.push(("diagonal, duplicates and 1e-8..1e8".into(), 30, diag(30, &|i| [1e-8, 1.0, 1.0, -1e8, 5.0, 1e8][i % 6])));
    out.push(("ones (rank one), n=33".into(), 33, vec![1.0; 33 * 33]));
    // A rotated cluster: Q diag(1, 1 + 1e-12, …, 2, …) Qᵀ with Q from a Householder reflector.
    let n = 40;
    let w: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let ww: f64 = w.iter().map(|x| x * x).sum();
    let q = |i: usize, j: usize| (if i == j { 1.0 } else { 0.0 }) - 2.0 * w[i] * w[j] / ww;
    let lam: Vec<f64> = (0..n).map(|i| if i < 20 { 1.0 + 1e-12 * i as f64 } else { 2.0 + i as f64 }).collect();
    let a: Vec<f64> = (0..n * n).map(|k| (0..n).map(|t| q(k / n, t) * lam[t] * q(k % n, t)).sum()).collect();
    out.push(("rotated cluster of 20 within 2e-11".into(), n, sym(n, &a)));
    // Clusters the batched solver's inverse iteration takes in float64 (gaps above √ε‖T‖) and
    // must orthogonalise within: ten eigenvalues 1e-6 apart and ten 1e-3 apart, rotated.
    let n = 60;
    let w: Vec<f64> = (0..n).map(|_| r.normal()).collect();
    let ww: f64 = w.iter().map(|x| x * x).sum();
    let q = |i: usize, j: usize| (if i == j { 1.0 } else { 0.0 }) - 2.0 * w[i] * w[j] / ww;
    let lam: Vec<f64> = (0..n).map(|i| if i < 10 { 1.0 + 1e-6 * i as f64 } else if i < 20 { -2.0 + 1e-3 * i as f64 } else { 3.0 + 0.1 * i as f64 }).collect();
    let a: Vec<f64> = (0..n * n).map(|k| (0..n).map(|t| q(k / n, t) * lam[t] * q(k % n, t)).sum()).collect();
    out.push(("rotated clusters of 10 at 1e-6 and 1e-3 spacing".into(), n, sym(n, &a)));
    // Wilkinson's W⁺₂₁: tridiagonal, diagonal |10 − i|, off-diagonal 1.
    let n: usize = 21;
    let wk: Vec<f64> = (0..n * n).map(|k| {
        let (i, j) = (k / n, k % n);
        if i == j { (10.0 - i as f64).abs() } else if i.abs_diff(j) == 1 { 1.0 } else { 0.0 }
    }).collect();
    out.push(("Wilkinson W+21".into(), n, wk));
    out
}

#[test]
fn the_real_eigensolvers_have_small_residuals_and_agree_on_every_case() {
    let u = f64::EPSILON / 2.0;
    let mut failures = Vec::new();
    for (name, n, a) in catalogue() {
        let tol = 8.0 * n.max(2) as f64 * u;
        let mut spectra = Vec::new();
        for (solver, f) in [("ql", eigh_real_ql as fn(usize, &[f64]) -> (Vec<f64>, Vec<f64>)), ("faer", eigh_real_faer), ("batched", eigh_real_batched)] {
            let (lam, v) = f(n, &a);
            let (res, orth) = residuals(n, &a, &lam, &v);
            if !(res <= tol && orth <= tol) {
                failures.push(format!("{name}, {solver}: ‖AV − VΛ‖_F/‖A‖_F = {res:.1e}, ‖VᵀV − I‖_F/√n = {orth:.1e} (tolerance 8·n·u = {tol:.1e})"));
            }
            if !lam.windows(2).all(|w| w[0] <= w[1]) {
                failures.push(format!("{name}, {solver}: eigenvalues not ascending"));
            }
            spectra.push(lam);
        }
        // Eigenvalues are perfectly conditioned: |λ_ql − λ_other| ≤ tol·‖A‖_F.
        let norm = a.iter().map(|x| x * x).sum::<f64>().sqrt();
        for (k, other) in [(1, "faer"), (2, "batched")] {
            let d = spectra[0].iter().zip(&spectra[k]).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            if d > tol * norm.max(1.0) {
                failures.push(format!("{name}: max |λ_ql − λ_{other}| = {d:.1e} > {:.1e}", tol * norm.max(1.0)));
            }
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

/// Groups of `T::GROUP` matrices of one size (two lane vectors, their QL recurrences
/// interleaved): every hard case of the catalogue beside random matrices and a non-finite one in
/// each half, a group whose second half has three, and a partial group of three.
/// Each lane must meet the residual bounds in `T`'s precision and equal, bit for bit, the same
/// matrix solved alone (the lanes are independent: a masked lane is never rotated); a lane with
/// non-finite input is all NaN. Every failure is collected before the assertion.
fn batched_groups<T: Real>(u: f64) -> Vec<String> {
    let mut failures = Vec::new();
    let mut r = SplitMix64(41);
    let (w, half) = (T::GROUP, T::LANES);
    for (name, n, a) in catalogue() {
        let nn = n * n;
        // Lanes 0 and `half`: the case; lanes 1 and `half + 1`: non-finite; the rest random.
        let mut bad = a.clone();
        bad[nn - 1] = f64::NAN;
        let mut mats: Vec<Vec<f64>> = Vec::new();
        while mats.len() < w {
            let m: Vec<f64> = (0..nn).map(|_| r.normal()).collect();
            mats.push(match mats.len() % half {
                0 => a.clone(),
                1 => bad.clone(),
                _ => (0..nn).map(|k| 0.5 * (m[k] + m[(k % n) * n + k / n])).collect(),
            });
        }
        for count in [w, half + 3, 3] {
            let flat: Vec<f64> = mats[..count].concat();
            let (lam, cols) = eigh_real_batch_cols::<T>(n, &flat);
            for (lane, m) in mats[..count].iter().enumerate() {
                let (l, c) = (&lam[lane * n..(lane + 1) * n], &cols[lane * nn..(lane + 1) * nn]);
                if lane % half == 1 {
                    if !l.iter().chain(c).all(|x| x.is_nan()) {
                        failures.push(format!("{name}, group of {count}: the non-finite lane is not all NaN"));
                    }
                    continue;
                }
                let (alone_l, alone_c) = eigh_real_batch_cols::<T>(n, m);
                if l.iter().zip(&alone_l).chain(c.iter().zip(&alone_c)).any(|(x, y)| x.to_bits() != y.to_bits()) {
                    failures.push(format!("{name}, group of {count}, lane {lane}: factors differ from the matrix solved alone"));
                }
                let mut v = vec![0.0; nn];
                qcreep_backends::eigen::transpose_square(c, &mut v, n);
                let tol = 8.0 * n.max(2) as f64 * u;
                let (res, orth) = residuals(n, m, l, &v);
                if !(res <= tol && orth <= tol) {
                    failures.push(format!("{name}, group of {count}, lane {lane}: ‖AV − VΛ‖_F/‖A‖_F = {res:.1e}, ‖VᵀV − I‖_F/√n = {orth:.1e} (tolerance 8·n·u = {tol:.1e})"));
                }
                if !l.windows(2).all(|p| p[0] <= p[1]) {
                    failures.push(format!("{name}, group of {count}, lane {lane}: eigenvalues not ascending"));
                }
            }
        }
    }
    failures
}

#[test]
fn batched_eigensolver_lanes_are_independent_and_accurate_in_float64_and_float32() {
    let mut failures: Vec<String> = batched_groups::<f64>(f64::EPSILON / 2.0).into_iter().map(|f| format!("f64: {f}")).collect();
    failures.extend(batched_groups::<f32>(f32::EPSILON as f64 / 2.0).into_iter().map(|f| format!("f32: {f}")));
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn ql_eigensolver_returns_nan_factors_for_non_finite_input_instead_of_panicking() {
    for bad in [f64::NAN, f64::INFINITY] {
        let mut a = vec![0.5; 16];
        a[5] = bad;
        let (lam, v) = eigh_real_ql(4, &a);
        assert!(lam.iter().chain(&v).all(|x| x.is_nan()), "{bad} in the input: every factor is NaN");
    }
}

#[test]
fn real_and_hermitian_eigensolvers_have_small_residuals() {
    let n = 40;
    let mut r = SplitMix64(5);
    let m: Vec<f64> = (0..n * n).map(|_| r.normal()).collect();
    let a: Vec<f64> = (0..n * n).map(|i| 0.5 * (m[i] + m[(i % n) * n + i / n])).collect();
    let (lam, v) = eigh_real(n, &a);
    assert!(lam.windows(2).all(|w| w[0] <= w[1]), "ascending");
    let (res, orth) = residuals(n, &a, &lam, &v);
    assert!(res < 1e-13, "‖AV − VΛ‖_F/‖A‖_F = {res:e}");
    assert!(orth < 1e-13, "‖VᵀV − I‖_F/√n = {orth:e}");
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
    let (out, kappa) = eig_general(n, &re, &im).expect("a random complex matrix is diagonalisable");
    assert!(kappa >= 1.0 - 1e-12, "κ_F(V) = ‖V‖_F‖V⁻¹‖_F/n ≥ 1, got {kappa}");
    let (res, inv, _) = general_residuals(n, &re, &im, &out);
    assert!(res < 1e-12 * kappa, "‖AV − VΛ‖_F/‖A‖_F = {res:e} (κ = {kappa:.2})");
    assert!(inv < 1e-12 * kappa, "‖VV⁻¹ − I‖_F/√n = {inv:e}");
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

/// Which path each catalogue case's eigenvectors take in the batched solver (inverse iteration,
/// or the QL rotations where eigenvalues are closer than `√ε‖T‖` or the input is not finite):
/// both paths must be exercised by the catalogue, so the accuracy checks above cover both.
#[test]
fn batched_eigensolver_takes_inverse_iteration_for_separated_spectra_and_the_rotations_for_near_degenerate_ones() {
    let paths = |n: usize, a: &[f64]| -> bool {
        let (mut lam, mut v) = (vec![0.0; n], vec![0.0; n * n]);
        let mut out = vec![GroupOut { lam: &mut lam, v_cols: &mut v }];
        eigh_group::<f64>(n, |_, i, j| a[i * n + j], &mut out)[0]
    };
    let mut failures = Vec::new();
    for (name, n, a) in catalogue() {
        let expect = name.starts_with("random normal") || name.starts_with("data Hamiltonian") || name.starts_with("rotated clusters of 10");
        let expect = expect && n > 1 || name == "random normal n=1";
        let got = paths(n, &a);
        if got != expect {
            failures.push(format!("{name}: inverse iteration {got}, expected {expect}"));
        }
    }
    let mut bad = vec![1.0; 9];
    bad[4] = f64::NAN;
    if paths(3, &bad) {
        failures.push("a non-finite matrix took inverse iteration".into());
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

/// The batched solver around its path boundary: rotated spectra in [−1, 1] with a cluster of five
/// eigenvalues spaced `g·√ε` apart, `g` from below the inverse-iteration floor (`√ε‖T‖_∞`) to far
/// above it, eight spacings twice (two rotations) in the lanes of one group of sixteen, so both
/// paths run side by side in both halves. Every lane must meet the residual bounds (`8·n·u`),
/// and both paths must have been taken.
#[test]
fn batched_eigensolver_is_accurate_on_both_sides_of_its_path_boundary() {
    let u = f64::EPSILON / 2.0;
    let root = f64::EPSILON.sqrt();
    let mut r = SplitMix64(97);
    let mut failures = Vec::new();
    let (mut inverse, mut rotations) = (0, 0);
    for n in [6usize, 33, 128] {
        let gs = [0.25, 1.0, 2.0, 4.0, 16.0, 1e3, 1e5, 1e7].repeat(2);
        let mats: Vec<Vec<f64>> = gs
            .iter()
            .map(|&g| {
                let lam: Vec<f64> = (0..n).map(|i| if i < 5 { 0.3 + g * root * i as f64 } else { 2.0 * r.uniform() - 1.0 }).collect();
                // Q = H₁H₂H₃ (three Householder reflectors), A = Q diag(λ) Qᵀ.
                let mut q: Vec<f64> = (0..n * n).map(|k| if k / n == k % n { 1.0 } else { 0.0 }).collect();
                for _ in 0..3 {
                    let w: Vec<f64> = (0..n).map(|_| r.normal()).collect();
                    let ww: f64 = w.iter().map(|x| x * x).sum();
                    for i in 0..n {
                        let dot: f64 = (0..n).map(|k| q[i * n + k] * w[k]).sum();
                        for k in 0..n {
                            q[i * n + k] -= 2.0 * dot * w[k] / ww;
                        }
                    }
                }
                (0..n * n).map(|k| (0..n).map(|t| q[(k / n) * n + t] * lam[t] * q[(k % n) * n + t]).sum::<f64>()).collect::<Vec<f64>>()
            })
            .map(|a| (0..n * n).map(|k| 0.5 * (a[k] + a[(k % n) * n + k / n])).collect())
            .collect();
        let (mut lam, mut cols) = (vec![0.0; 16 * n], vec![0.0; 16 * n * n]);
        let mut out: Vec<GroupOut<'_>> = lam.chunks_mut(n).zip(cols.chunks_mut(n * n)).map(|(lam, v_cols)| GroupOut { lam, v_cols }).collect();
        let paths = eigh_group::<f64>(n, |l, i, j| mats[l][i * n + j], &mut out);
        for (lane, (a, g)) in mats.iter().zip(&gs).enumerate() {
            if paths[lane] { inverse += 1 } else { rotations += 1 }
            let mut v = vec![0.0; n * n];
            qcreep_backends::eigen::transpose_square(&cols[lane * n * n..(lane + 1) * n * n], &mut v, n);
            let (res, orth) = residuals(n, a, &lam[lane * n..(lane + 1) * n], &v);
            let tol = 8.0 * n as f64 * u;
            if !(res <= tol && orth <= tol) {
                failures.push(format!("n={n}, spacing {g}·√ε ({}): ‖AV − VΛ‖_F/‖A‖_F = {res:.1e}, ‖VᵀV − I‖_F/√n = {orth:.1e} (tolerance 8·n·u = {tol:.1e})", if paths[lane] { "inverse iteration" } else { "rotations" }));
            }
        }
    }
    if inverse == 0 || rotations == 0 {
        failures.push(format!("paths taken: inverse iteration {inverse}, rotations {rotations}: both must be"));
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

/// Drifted generators `A = i(H + iδK)` (`H`, `K` random Hermitian with N(0, 1) entries), as the
/// complex-parameter mode's SU(N) generators drift, and inputs the Newton refinement must
/// decline: `(name, n, re, im, whether the refinement should accept it)`.
fn drifted_catalogue() -> Vec<(String, usize, Vec<f64>, Vec<f64>, bool)> {
    let mut r = SplitMix64(31);
    let herm = |n: usize, r: &mut SplitMix64| -> (Vec<f64>, Vec<f64>) {
        let m: Vec<f64> = (0..2 * n * n).map(|_| r.normal()).collect();
        let re = (0..n * n).map(|k| m[k] + m[(k % n) * n + k / n]).collect();
        let im = (0..n * n).map(|k| m[n * n + k] - m[n * n + (k % n) * n + k / n]).collect();
        (re, im)
    };
    // A = iG with G = H + iδK: re(A) = −im(H) − δ re(K), im(A) = re(H) − δ im(K).
    let a_of = |h: &(Vec<f64>, Vec<f64>), k: &(Vec<f64>, Vec<f64>), delta: f64| -> (Vec<f64>, Vec<f64>) {
        let re = h.1.iter().zip(&k.0).map(|(hi, kr)| -hi - delta * kr).collect();
        let im = h.0.iter().zip(&k.1).map(|(hr, ki)| hr - delta * ki).collect();
        (re, im)
    };
    let mut out = Vec::new();
    for n in [24usize, 64, 128] {
        let (h, k) = (herm(n, &mut r), herm(n, &mut r));
        for delta in [0.0, 1e-6, 1e-4, 1e-3] {
            let (re, im) = a_of(&h, &k, delta);
            out.push((format!("n={n}, drift {delta:e}"), n, re, im, true));
        }
        let (re, im) = a_of(&h, &k, 0.3);
        out.push((format!("n={n}, drift 0.3 (far from normal)"), n, re, im, false));
    }
    // A Hermitian part with every eigenvalue twice, coupled by the drift: P = E/(λ − λ) blows up.
    let n = 64;
    let k = herm(n, &mut r);
    let h: (Vec<f64>, Vec<f64>) = ((0..n * n).map(|i| if i % (n + 1) == 0 { ((i / (n + 1)) / 2) as f64 } else { 0.0 }).collect(), vec![0.0; n * n]);
    let (re, im) = a_of(&h, &k, 1e-3);
    out.push(("n=64, repeated eigenvalues of the Hermitian part".into(), n, re, im, false));
    let (mut re, im) = a_of(&herm(8, &mut r), &herm(8, &mut r), 1e-3);
    re[5] = f64::NAN;
    out.push(("n=8, a NaN".into(), 8, re, im, false));
    out
}

/// The Newton refinement of nearly normal generators (`nearly_normal::eig_nearly_normal`) over
/// the drifted catalogue: where it accepts, `‖AV − VΛ‖_F/‖A‖_F ≤ n^{3/2}u` (its own check's bound
/// with unit columns), `‖VV⁻¹ − I‖_F/√n ≤ 1e-12·κ`, and every eigenvalue within `1e-12‖A‖_F` of
/// one of faer's general solver (matched greedily); and it accepts exactly the cases it should.
#[test]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(e <= bound)`: a NaN fails
fn nearly_normal_refinement_matches_the_general_solver_and_declines_far_from_normal() {
    use faer::c64;
    use qcreep_backends::eigen::eig_general;
    use qcreep_backends::eigen::nearly_normal::eig_nearly_normal;
    let mut failures = Vec::new();
    for (name, n, re, im, accept) in drifted_catalogue() {
        let got = eig_nearly_normal(n, &re, &im);
        if got.is_some() != accept {
            failures.push(format!("{name}: accepted {} (expected {accept})", got.is_some()));
        }
        let Some((out, kappa)) = got else { continue };
        let (res, inv, norm) = general_residuals(n, &re, &im, &out);
        let [lr, li, ..] = &out;
        let u = f64::EPSILON / 2.0;
        if !(res <= (n as f64).powf(1.5) * u) {
            failures.push(format!("{name}: ‖AV − VΛ‖_F/‖A‖_F = {res:.2e} > n^1.5·u = {:.2e}", (n as f64).powf(1.5) * u));
        }
        if !(inv <= 1e-12 * kappa) {
            failures.push(format!("{name}: ‖VV⁻¹ − I‖_F/√n = {inv:.2e} (κ = {kappa:.3})"));
        }
        let ([fr, fi, ..], _) = eig_general(n, &re, &im).expect("faer's general solver converges here");
        let mut theirs: Vec<c64> = fr.iter().zip(&fi).map(|(&x, &y)| c64::new(x, y)).collect();
        let mut worst = 0.0f64;
        for (&x, &y) in lr.iter().zip(li.iter()) {
            let z = c64::new(x, y);
            let (k, d) = theirs.iter().enumerate().map(|(k, t)| (k, (t - z).norm())).fold((0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b });
            worst = worst.max(d);
            theirs.swap_remove(k);
        }
        if !(worst <= 1e-12 * norm) {
            failures.push(format!("{name}: eigenvalues {worst:.2e} from faer's (‖A‖_F = {norm:.1})"));
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}
