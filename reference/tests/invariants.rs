//! Invariants and residuals of the reference: Pauli order and the fast transform, the
//! eigendecompositions, the Padé exponential, and gradients against central differences.
use ndarray::{Array2, Array4};
use qcreep_reference::model::{HybridNet, Params, random_params};
use qcreep_reference::{C64, Convention, linalg, pauli};

struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.next().max(1e-300), self.next());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

fn fro(a: &Array2<C64>) -> f64 {
    a.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt()
}

#[test]
fn pauli_order_matches_spec() {
    assert_eq!(pauli::name(2, 0), "IX");
    assert_eq!(pauli::name(2, 2), "IZ");
    assert_eq!(pauli::name(2, 3), "XI");
    assert_eq!(pauli::name(2, 14), "ZZ");
    assert_eq!(pauli::name(7, 0), "IIIIIIX");
    assert_eq!(pauli::name(1, 1), "Y");
    // Y = [[0, −i], [i, 0]].
    let y = pauli::dense_string(1, 1);
    assert_eq!(y[[0, 1]], C64::new(0.0, -1.0));
    assert_eq!(y[[1, 0]], C64::new(0.0, 1.0));
}

#[test]
fn fast_generator_equals_dense_for_complex_theta() {
    let mut r = SplitMix(1);
    let mut failures = Vec::new();
    for n in 1..=4 {
        let theta: Vec<C64> = (0..(1 << (2 * n)) - 1).map(|_| C64::new(r.normal(), r.normal())).collect();
        let d = pauli::generator_dense(n, &theta);
        let f = pauli::generator_fast(n, &theta);
        let err = fro(&(&d - &f)) / fro(&d);
        if err > 1e-14 {
            failures.push(format!("n={n}: ‖dense − fast‖_F/‖dense‖_F = {err:.2e} > 1e-14"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn generator_adjoint_is_the_transpose_of_the_transform() {
    // ⟨G(θ), X⟩ = Σ_j conj(θ_j)·c_j(X) for the adjoint c = generator_adjoint(X).
    let mut r = SplitMix(2);
    for n in 1..=3 {
        let dim = 1 << n;
        let theta: Vec<C64> = (0..dim * dim - 1).map(|_| C64::new(r.normal(), r.normal())).collect();
        let x = Array2::from_shape_fn((dim, dim), |_| C64::new(r.normal(), r.normal()));
        let g = pauli::generator_fast(n, &theta);
        let lhs: C64 = g.iter().zip(x.iter()).map(|(a, b)| a.conj() * b).sum();
        let c = pauli::generator_adjoint(n, &x);
        let rhs: C64 = theta.iter().zip(c.iter()).map(|(t, c)| t.conj() * c).sum();
        assert!((lhs - rhs).norm() <= 1e-12 * lhs.norm().max(1.0), "n={n}: |lhs − rhs| = {:.2e}", (lhs - rhs).norm());
    }
}

#[test]
fn eigh_residuals_and_exponential_agree_with_pade() {
    let mut r = SplitMix(3);
    for n in [1usize, 2, 3, 5, 7] {
        let dim = 1 << n;
        let theta: Vec<C64> = (0..dim * dim - 1).map(|_| C64::new(r.normal(), 0.0)).collect();
        let h = pauli::generator_fast(n, &theta);
        // Hermitian: ‖H − H†‖_F = 0 for real θ.
        assert!(fro(&(&h - &linalg::adjoint(&h))) <= 1e-12 * fro(&h), "n={n}: generator not Hermitian");
        let e = linalg::ExpIHermitian::new(&h).expect("residuals within threshold");
        let ih = h.mapv(|z| z * C64::new(0.0, 1.0));
        let p = linalg::expm(&ih).expect("Padé");
        let err = fro(&(&e.u - &p)) / fro(&p);
        // ‖iH‖₁ ≈ 1450 for n = 7: Padé squares ~9 times; 1e-11 covers its rounding growth.
        assert!(err <= 1e-11, "n={n}: ‖U_eig − U_padé‖_F/‖U‖_F = {err:.2e}");
        let unit = fro(&(linalg::adjoint(&e.u).dot(&e.u) - Array2::<C64>::eye(dim))) / (dim as f64).sqrt();
        assert!(unit <= 1e-12, "n={n}: ‖U†U − I‖_F/√N = {unit:.2e}");
    }
}

#[test]
fn pade_invariants_nilpotent_diagonal_inverse() {
    // Nilpotent: exp(N) = I + N + N²/2 exactly for a strictly upper triangular 3×3.
    let nmat = ndarray::arr2(&[[0.0, 2.0, 3.0], [0.0, 0.0, 5.0], [0.0, 0.0, 0.0]]).mapv(|x| C64::new(x, 0.0));
    let exact = Array2::<C64>::eye(3) + &nmat + nmat.dot(&nmat).mapv(|z| z * 0.5);
    let e = linalg::expm(&nmat).expect("expm");
    assert!(fro(&(&e - &exact)) <= 1e-13 * fro(&exact), "nilpotent: ‖exp(N) − (I+N+N²/2)‖_F");
    // Diagonal, badly scaled.
    let d = [C64::new(-30.0, 1.0), C64::new(1e-8, 0.0), C64::new(5.0, -40.0)];
    let dm = Array2::from_diag(&ndarray::arr1(&d));
    let e = linalg::expm(&dm).expect("expm");
    for (k, z) in d.iter().enumerate() {
        let rel = (e[[k, k]] - z.exp()).norm() / z.exp().norm();
        assert!(rel <= 1e-12, "diagonal entry {k}: relative error {rel:.2e}");
    }
    // e^A e^{−A} = I for a general complex matrix.
    let mut r = SplitMix(4);
    let a = Array2::from_shape_fn((6, 6), |_| C64::new(r.normal(), r.normal()));
    let prod = linalg::expm(&a).unwrap().dot(&linalg::expm(&a.mapv(|z| -z)).unwrap());
    let err = fro(&(prod - Array2::<C64>::eye(6))) / 6f64.sqrt();
    assert!(err <= 1e-11, "‖e^A e^−A − I‖_F/√n = {err:.2e}");
}

#[test]
fn frechet_block_matches_daleckii_krein() {
    // Two different adjoints of exp(iH) for Hermitian H must agree.
    let mut r = SplitMix(5);
    let n = 3;
    let dim = 8;
    let theta: Vec<C64> = (0..63).map(|_| C64::new(r.normal(), 0.0)).collect();
    let h = pauli::generator_fast(n, &theta);
    let ubar = Array2::from_shape_fn((dim, dim), |_| C64::new(r.normal(), r.normal()));
    let dk = linalg::ExpIHermitian::new(&h).unwrap().backward(&ubar);
    let a = h.mapv(|z| z * C64::new(0.0, 1.0));
    let fr = linalg::expm_adjoint(&a, &ubar).unwrap().mapv(|z| z * C64::new(0.0, -1.0));
    let err = fro(&(&dk - &fr)) / fro(&dk);
    assert!(err <= 1e-11, "‖H̄_DK − H̄_Fréchet‖_F/‖H̄‖_F = {err:.2e}");
}

#[test]
fn frechet_derivative_is_linear_in_huge_directions() {
    // L(A, cE) = c·L(A, E): the direction's size must not change the algorithm (it set the
    // number of squarings before, and a cotangent of 1e180 lost A entirely). A non-normal A with
    // growth, like a drifted complex-parameter SU(8).
    let mut r = SplitMix(11);
    let dim = 8;
    let a = Array2::from_shape_fn((dim, dim), |_| C64::new(r.normal(), r.normal()));
    let e = Array2::from_shape_fn((dim, dim), |_| C64::new(r.normal(), r.normal()));
    let base = linalg::expm_frechet(&a, &e).unwrap();
    for c in [1e-150, 1e-8, 1e8, 1e180] {
        let got = linalg::expm_frechet(&a, &e.mapv(|z| z * c)).unwrap().mapv(|z| z / c);
        let err = fro(&(&got - &base)) / fro(&base);
        assert!(err <= 1e-12, "c = {c:e}: ‖L(A, cE)/c − L(A, E)‖_F / ‖L(A, E)‖_F = {err:.2e}");
    }
}

fn perturb(p: &Params, d: &Params, h: f64) -> Params {
    p.iter()
        .map(|(k, v)| {
            let dv = &d[k];
            let re = &v.re + &(&dv.re * h);
            let im = v.im.as_ref().map(|im| im + &(dv.im.as_ref().unwrap() * h));
            (k.clone(), qcreep_reference::model::Param { re, im })
        })
        .collect()
}

fn dot(g: &Params, d: &Params) -> f64 {
    g.iter()
        .map(|(k, gv)| {
            let dv = &d[k];
            let mut s = (&gv.re * &dv.re).sum();
            if let (Some(a), Some(b)) = (&gv.im, &dv.im) {
                // The imaginary part of a bias is ignored by the model and has zero gradient.
                if !k.ends_with("bias") {
                    s += (a * b).sum();
                }
            }
            s
        })
        .sum()
}

/// Directional derivative of the loss by central differences against the analytic gradient,
/// over every level, both conventions, both parameter modes, one and three channels.
#[test]
fn gradients_match_central_differences_everywhere() {
    let mut failures = Vec::new();
    let mut cases = 0;
    for level in 0u8..=2 {
        for complex in [false, true] {
            if level == 0 && complex {
                continue;
            }
            for conv in [Convention::Code, Convention::Paper] {
                if level < 2 && conv == Convention::Paper {
                    continue;
                }
                for c in [1usize, 3] {
                    let mut r = SplitMix(100 + level as u64 * 10 + c as u64 + complex as u64 * 7);
                    let params = random_params(level, c, complex, &mut || r.next());
                    let mut d = random_params(level, c, complex, &mut || r.next());
                    // Directions at each parameter's own scale (its RMS), so that a step h is
                    // a relative perturbation h of every parameter.
                    for (k, v) in d.iter_mut() {
                        let rms = |a: &ndarray::ArrayD<f64>| (a.mapv(|x| x * x).mean().unwrap_or(1.0)).sqrt();
                        let s = rms(&params[k].re);
                        v.re.mapv_inplace(|_| s * r.normal());
                        if let Some(im) = v.im.as_mut() {
                            let si = rms(params[k].im.as_ref().unwrap());
                            im.mapv_inplace(|_| si * r.normal());
                        }
                    }
                    let x = Array4::from_shape_fn((2, c, 32, 32), |_| 2.0 * r.next() - 1.0);
                    let labels = [3usize, 7];
                    let net = |p: Params| HybridNet { level, convention: conv, params: p };
                    let (_, _, g) = net(params.clone()).loss_and_grads(&x, &labels).unwrap();
                    let analytic = dot(&g, &d);
                    let loss = |h: f64| {
                        let f = net(perturb(&params, &d, h)).forward(&x).unwrap();
                        qcreep_reference::layers::cross_entropy(&f.logits, &labels).0
                    };
                    let central = |h: f64| (loss(h) - loss(-h)) / (2.0 * h);
                    // Richardson extrapolation of central differences on relative steps:
                    // truncation O(h^4) ~ 1e-16, rounding O(u/h) ~ 1e-12 at h = 1e-4.
                    let h = 1e-4;
                    let fd = (4.0 * central(h / 2.0) - central(h)) / 3.0;
                    let rel = (fd - analytic).abs() / analytic.abs().max(1e-3);
                    cases += 1;
                    if rel > 1e-7 {
                        failures.push(format!(
                            "level {level} complex={complex} {conv:?} C={c}: fd {fd:.9e} vs analytic {analytic:.9e} (rel {rel:.2e})"
                        ));
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{} of {cases} cases failed: {failures:#?}", failures.len());
}

#[test]
fn input_gradient_of_dru_matches_central_differences() {
    // The data exponential's adjoint (eigendecomposition, Daleckii–Krein) w.r.t. the input.
    use qcreep_reference::layers::{SuN, dru_backward, dru_forward};
    let mut r = SplitMix(9);
    let unitaries: Vec<SuN> = (0..3)
        .map(|_| SuN::new(3, &(0..63).map(|_| r.normal()).collect::<Vec<_>>(), None).unwrap())
        .collect();
    let bias = ndarray::Array1::zeros(4);
    let feats = 40;
    let v = Array2::from_shape_fn((1, feats), |_| r.normal());
    let dv = Array2::from_shape_fn((1, feats), |_| r.normal());
    let ybar = Array2::from_shape_fn((1, 4), |_| r.normal());
    for conv in [Convention::Code, Convention::Paper] {
        let (_, smp) = dru_forward(&v, &unitaries, &bias, 3, conv).unwrap();
        let (vbar, _) = dru_backward(&smp, &unitaries, &ybar, feats, conv).unwrap();
        let f = |x: &Array2<f64>| (dru_forward(x, &unitaries, &bias, 3, conv).unwrap().0 * &ybar).sum();
        let h = 1e-5;
        let fd = (f(&(&v + &(&dv * h))) - f(&(&v - &(&dv * h)))) / (2.0 * h);
        let an = (&vbar * &dv).sum();
        assert!((fd - an).abs() <= 1e-7 * an.abs().max(1e-3), "{conv:?}: fd {fd} vs analytic {an}");
    }
}

