//! The check catalogue: each check written once, run by the gate on every device and dtype.
//!
//! Errors are measured on the host in float64. Every check names its norms in its detail line:
//! `max` is the largest elementwise absolute difference, `F` the Frobenius norm, `2` the
//! Euclidean norm of the flattened array.
use crate::bridge::{self, Rng, cmat, err_c, err_r, host, host_cmat, tensor};
use crate::tolerance::{Tolerance, unit};
use crate::ConformanceError;
use burn::module::Param;
use burn::tensor::{Device, Tensor};
use ndarray::{Array2, Array4};
use qcreep_backends::complex::CTensor;
use qcreep_backends::expm::{self, TaylorExp, TaylorRealEmbedding};
use qcreep_backends::primitives::{DataEmbedding, ExpPrecision, MatrixExp};
use qcreep_backends::eigen::{EighEmbedding, EighExp};
use qcreep_backends::layers::{ConvPath, DataReUploadingLinear, Embedding, Expm, FlippedQuanv3x3, Primitives, QuanvPath, conv3x3};
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_backends::pauli::{ButterflyWht, DenseHadamard, PauliTransform};
use qcreep_backends::{DeviceName, Precision};
use qcreep_params::FLAT_FEATURES;
use qcreep_reference::{self as reference, C64, linalg, pauli};

/// Where and how a check runs.
#[derive(Debug, Clone)]
pub struct Ctx {
    /// Device name.
    pub device_name: DeviceName,
    /// The Burn device.
    pub device: Device,
    /// Precision.
    pub precision: Precision,
    /// Random cases per check (model-level checks run at most 2).
    pub cases: usize,
    /// Seed.
    pub seed: u64,
}

/// What a check measured.
#[derive(Debug, Clone)]
pub struct Measured {
    /// Cases run.
    pub cases: usize,
    /// Largest absolute error.
    pub abs: f64,
    /// Largest relative error.
    pub rel: f64,
    /// The tolerance, possibly scaled with what the cases were.
    pub tol: Tolerance,
    /// What was measured, and the worst case.
    pub detail: String,
}

/// A check of the catalogue.
pub struct Check {
    /// Name, `family.what`.
    pub name: &'static str,
    /// Family.
    pub family: &'static str,
    /// Runs it.
    pub run: fn(&Ctx) -> Result<Measured, ConformanceError>,
}

struct Acc {
    cases: usize,
    abs: f64,
    rel: f64,
    worst: String,
    what: &'static str,
}

impl Acc {
    fn new(what: &'static str) -> Self {
        Self { cases: 0, abs: 0.0, rel: 0.0, worst: String::new(), what }
    }
    fn push(&mut self, abs: f64, rel: f64, label: impl Into<String>) {
        self.cases += 1;
        let label = label.into();
        if rel.is_nan() || abs.is_nan() || rel > self.rel || (self.worst.is_empty()) {
            self.worst = label;
        }
        self.abs = if abs.is_nan() { f64::NAN } else { self.abs.max(abs) };
        self.rel = if rel.is_nan() { f64::NAN } else { self.rel.max(rel) };
    }
    fn done(self, tol: Tolerance) -> Result<Measured, ConformanceError> {
        Ok(Measured { cases: self.cases, abs: self.abs, rel: self.rel, tol, detail: format!("{}; worst: {}", self.what, self.worst) })
    }
}

fn rng(ctx: &Ctx, salt: &str) -> Rng {
    let h = salt.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    Rng(ctx.seed ^ h)
}

/// Tolerance of a scaling-and-squaring result (the Taylor path): rounding of the output to the
/// dtype (`8·u_out`) plus `2^s·√N·2·u_work` for `s` squarings of an `N×N` matrix in the working
/// precision: each squaring doubles the relative error it receives and adds its own N-term sums,
/// whose roundings add like a random walk (√N). Within ~50× of the measured errors; the
/// worst-case bound is [`series_bound`].
fn series_tol(p: Precision, norm: f64, n: usize) -> Tolerance {
    let u_out = unit(p);
    let u_work = unit(Precision::F64);
    let s = expm::plan(norm, u_work).squarings;
    let rel = 8.0 * u_out + 2f64.powi(s as i32) * (n as f64).sqrt() * 2.0 * u_work;
    Tolerance::new(rel, 0.0, format!("8·u_out + 2^s·√N·2·u_f64: output rounding plus {s} squarings of {n}×{n} (exponential evaluated in f64)"))
}

/// The worst-case form of [`series_tol`], `8·u_out + 2^s·N·8·u_work`, for comparisons of
/// arbitrary (trained) parameters in `qcreep diff`.
fn series_bound(p: Precision, norm: f64, n: usize) -> Tolerance {
    let u_out = unit(p);
    let u_work = unit(Precision::F64);
    let s = expm::plan(norm, u_work).squarings;
    let rel = 8.0 * u_out + 2f64.powi(s as i32) * n as f64 * 8.0 * u_work;
    Tolerance::new(rel, 0.0, format!("8·u_out + 2^s·N·8·u_f64: output rounding plus {s} squarings of {n}×{n} (exponential evaluated in f64)"))
}

/// Tolerance of an exponential by a float64 host eigendecomposition (the eigh path), rounded to
/// the dtype: `8·u_out + 8·(N + ‖A‖₁)·u_f64`, the eigensolver's backward error (`~N·u`) and the
/// phases `e^{iλ}`, whose arguments carry an absolute error `|λ|·u ≤ ‖A‖₁·u`.
fn eigh_tol(p: Precision, norm: f64, n: usize) -> Tolerance {
    let rel = 8.0 * unit(p) + 8.0 * (n as f64 + norm) * unit(Precision::F64);
    Tolerance::new(rel, 0.0, format!("8·u_out + 8·(N + ‖A‖₁)·u_f64: output rounding, eigensolver backward error and phase arguments (N = {n}, ‖A‖₁ ≤ {norm})"))
}

fn max_tol(a: Tolerance, b: Tolerance) -> Tolerance {
    if a.rel >= b.rel { a } else { b }
}

fn ctheta(r: &mut Rng, n: usize, complex: bool, p: Precision) -> Vec<C64> {
    let count = (1usize << (2 * n)) - 1;
    (0..count).map(|_| C64::new(p.round(r.normal()), if complex { p.round(r.normal()) } else { 0.0 })).collect()
}

fn theta_tensor(theta: &[C64], device: &Device, p: Precision) -> CTensor<2> {
    let n = theta.len();
    CTensor::new(
        tensor(theta.iter().map(|z| z.re).collect(), [1, n], device, p),
        tensor(theta.iter().map(|z| z.im).collect(), [1, n], device, p),
    )
}

fn generator_check(ctx: &Ctx, t: &dyn PauliTransform, salt: &str) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, salt);
    let mut acc = Acc::new("device generator vs reference fast transform (itself checked against Kronecker products); max and F/F");
    for case in 0..ctx.cases {
        for n in [1usize, 2, 3, 4, 7] {
            let theta = ctheta(&mut r, n, true, ctx.precision);
            let g = t.generator(theta_tensor(&theta, &ctx.device, ctx.precision), n);
            let want = pauli::generator_fast(n, &theta);
            let (a, rl) = err_c(&host_cmat(&g, 0), &want);
            acc.push(a, rl, format!("case {case}, n = {n}"));
        }
    }
    let u = unit(ctx.precision);
    acc.done(Tolerance::new(8.0 * 8.0 * u, 0.0, "8·(n+1)·u relative (F), n = 7: n butterfly stages, each one rounding"))
}

fn pauli_butterfly(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    generator_check(ctx, &ButterflyWht, "pauli.butterfly")
}

fn pauli_dense(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    generator_check(ctx, &DenseHadamard, "pauli.dense")
}

fn herm_generator_real(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "herm.gen");
    let mut acc = Acc::new("‖G − G†‖ for real θ on the device; max and F relative to ‖G‖_F");
    for case in 0..ctx.cases {
        for n in [2usize, 7] {
            let theta = ctheta(&mut r, n, false, ctx.precision);
            let g = host_cmat(&ButterflyWht.generator(theta_tensor(&theta, &ctx.device, ctx.precision), n), 0);
            let (a, rl) = err_c(&g, &linalg::adjoint(&g));
            acc.push(a, rl, format!("case {case}, n = {n}"));
        }
    }
    let u = unit(ctx.precision);
    acc.done(Tolerance::new(8.0 * 8.0 * u, 0.0, "8·(n+1)·u relative (F): G[r,c] and G[c,r] come from different butterfly outputs"))
}

fn herm_generator_complex(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "herm.genc");
    let mut acc = Acc::new("distance from Hermitian ‖G − G†‖_F for complex θ, device vs reference");
    let mut dist = 0.0f64;
    for case in 0..ctx.cases {
        for n in [2usize, 7] {
            let theta = ctheta(&mut r, n, true, ctx.precision);
            let g = host_cmat(&ButterflyWht.generator(theta_tensor(&theta, &ctx.device, ctx.precision), n), 0);
            let want = pauli::generator_fast(n, &theta);
            let d = |m: &Array2<C64>| err_c(m, &linalg::adjoint(m)).1;
            let (dd, dr) = (d(&g), d(&want));
            dist = dist.max(dr);
            acc.push((dd - dr).abs(), (dd - dr).abs() / dr, format!("case {case}, n = {n}: ‖G−G†‖_F/‖G‖_F = {dr:.3}"));
        }
    }
    acc.what = "non-Hermitian part ‖G − G†‖_F/‖G‖_F of complex-θ generators (PyTorch complex mode), device vs reference";
    let mut m = acc.done(Tolerance::new(8.0 * 8.0 * unit(ctx.precision), 0.0, "8·(n+1)·u relative, as for the generator"))?;
    m.detail = format!("{}; largest distance from Hermitian {dist:.3}", m.detail);
    Ok(m)
}

fn herm_observable(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "herm.obs");
    let mut acc = Acc::new("O(x) per patch: max |O − Oᵀ| and max |O − O_ref|");
    for case in 0..ctx.cases {
        let x = Array4::from_shape_fn((1, 2, 6, 7), |_| ctx.precision.round(r.normal()));
        let xt = tensor(x.iter().copied().collect(), [1, 2, 6, 7], &ctx.device, ctx.precision);
        let o = FlippedQuanv3x3::observables(xt); // (1, 2, L, 4, 4)
        let sym = host(&(o.clone() - o.clone().swap_dims(3, 4)).abs().max());
        let got = host(&o);
        let mut want = Vec::new();
        for c in 0..2 {
            for i in 0..4 {
                for j in 0..5 {
                    let m = reference::layers::observable(reference::layers::patch(&x, 0, c, i, j));
                    want.extend(m.iter().flatten().copied());
                }
            }
        }
        let (a, rl) = err_r(&got, &want);
        acc.push(a.max(sym[0]), rl.max(sym[0]), format!("case {case}"));
    }
    acc.done(Tolerance::roundings(ctx.precision, 1.0, "(M + Mᵀ)/2 is one addition and one exact halving: exact symmetry, one rounding"))
}

fn herm_data_hamiltonian(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "herm.hm");
    let mut acc = Acc::new("H_M of a 12544-vector: max |H − Hᵀ| and max |H − H_ref|");
    for case in 0..ctx.cases {
        let v: Vec<f64> = (0..FLAT_FEATURES).map(|_| ctx.precision.round(r.normal())).collect();
        let h = DataReUploadingLinear::data_hamiltonian(tensor(v.clone(), [1, FLAT_FEATURES], &ctx.device, ctx.precision), 7);
        let sym = host(&(h.clone() - h.clone().swap_dims(1, 2)).abs().max());
        let want = reference::layers::data_hamiltonian(ndarray::ArrayView1::from(&v), 7);
        let (a, rl) = err_r(&host(&h), want.as_slice().expect("standard layout"));
        acc.push(a.max(sym[0]), rl.max(sym[0]), format!("case {case}"));
    }
    acc.done(Tolerance::roundings(ctx.precision, 1.0, "(M + Mᵀ)/2: exact symmetry, one rounding"))
}

fn su(ctx: &Ctx, theta: &[C64], n: usize) -> CTensor<3> {
    let g = ButterflyWht.generator(theta_tensor(theta, &ctx.device, ctx.precision), n);
    TaylorExp { precision: ExpPrecision::PromoteF64 }.expm(g.mul_i())
}

fn norm1_i(theta: &[C64], n: usize) -> f64 {
    linalg::norm1(&pauli::generator_fast(n, theta))
}

fn expm_unitarity(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "expm.unit");
    let mut acc = Acc::new("SU(2^n) for real θ ~ N(0,1): max |U†U − I| (host f64 product)");
    let mut tol = Tolerance::new(0.0, 0.0, "");
    for case in 0..ctx.cases {
        for n in [2usize, 3, 5, 7] {
            let theta = ctheta(&mut r, n, false, ctx.precision);
            let u = host_cmat(&su(ctx, &theta, n), 0);
            let d = 1 << n;
            let e = linalg::adjoint(&u).dot(&u) - Array2::<C64>::eye(d);
            let m = e.iter().map(|z| z.norm()).fold(0.0, f64::max);
            acc.push(m, m, format!("case {case}, n = {n}"));
            let t = series_tol(ctx.precision, norm1_i(&theta, n), d);
            tol = max_tol(tol, Tolerance::new(t.rel, t.rel, t.reason));
        }
    }
    acc.done(tol)
}

fn expm_vs_reference(ctx: &Ctx, salt: &str, what: &'static str, mk: &dyn Fn(&mut Rng, usize) -> (Array2<C64>, Array2<C64>)) -> Result<Measured, ConformanceError> {
    expm_vs_reference_with(ctx, &TaylorExp { precision: ExpPrecision::PromoteF64 }, salt, what, mk)
}

fn expm_vs_reference_with(ctx: &Ctx, e: &dyn MatrixExp, salt: &str, what: &'static str, mk: &dyn Fn(&mut Rng, usize) -> (Array2<C64>, Array2<C64>)) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, salt);
    let mut acc = Acc::new(what);
    let mut tol = Tolerance::new(0.0, 0.0, "");
    for case in 0..ctx.cases {
        let (a, want) = mk(&mut r, case);
        let got = host_cmat(&e.expm(cmat(&a, &ctx.device, ctx.precision)), 0);
        let (ab, rl) = err_c(&got, &want);
        acc.push(ab, rl, format!("case {case}, ‖A‖₁ = {:.1}", linalg::norm1(&a)));
        tol = max_tol(tol, series_tol(ctx.precision, linalg::norm1(&a), a.nrows()));
    }
    acc.done(tol)
}

fn expm_random(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let p = ctx.precision;
    expm_vs_reference(ctx, "expm.random", "general complex 8×8, ‖A‖₁ from 0.5 to 20, vs Padé 13; max and F/F", &|r, case| {
        let scale = [0.06, 0.4, 2.5][case % 3];
        let a = Array2::from_shape_fn((8, 8), |_| C64::new(bridge::round(scale * r.normal(), p), bridge::round(scale * r.normal(), p)));
        let want = linalg::expm(&a).expect("Padé on a small matrix");
        (a, want)
    })
}

fn expm_init_norm(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    init_norm_with(ctx, &TaylorExp { precision: ExpPrecision::PromoteF64 }, "i·Σθ_jG_j, n = 7, θ ~ N(0,1) (‖·‖₁ ≈ 1450), Taylor series vs the reference's Hermitian eigendecomposition; max and F/F")
}

fn expm_eigh_init_norm(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut m = init_norm_with(ctx, &EighExp::default(), "i·Σθ_jG_j, n = 7, θ ~ N(0,1) (‖·‖₁ ≈ 1450), faer Hermitian eigendecomposition (eigh path) vs the reference's LAPACK one; max and F/F")?;
    // No squarings: the eigensolver's backward error (≤ 8·N·u_f64·‖A‖₁) replaces the series term.
    let u = unit(ctx.precision);
    let input = u * (128.0 * 16383.0f64).sqrt() / 128f64.sqrt();
    let t = eigh_tol(ctx.precision, 1450.0, 128);
    m.tol = Tolerance::new(t.rel + input, 0.0, format!("{} + u·‖A‖_F/‖U‖_F (input rounding)", t.reason));
    Ok(m)
}

fn init_norm_with(ctx: &Ctx, e: &dyn MatrixExp, what: &'static str) -> Result<Measured, ConformanceError> {
    let p = ctx.precision;
    let mut ctx1 = ctx.clone();
    ctx1.cases = ctx.cases.min(2);
    let mut m = expm_vs_reference_with(&ctx1, e, "expm.init", what, &|r, _| {
        let theta = ctheta(r, 7, false, p);
        let h = pauli::generator_fast(7, &theta);
        let want = linalg::ExpIHermitian::new(&h).expect("eigh residuals").u;
        (h.mapv(|z| z * C64::new(0.0, 1.0)), want)
    })?;
    // The generator (entries up to ~50) is rounded to the dtype on its way to the device:
    // ‖δA‖_F ≤ u·‖A‖_F with ‖A‖_F = √(N·Σθ²) ≈ √(128·16383), and for skew-Hermitian A the
    // exponential's first-order sensitivity is ≤ 1 in the Frobenius norm, ‖U‖_F = √N.
    let input = unit(p) * (128.0 * 16383.0f64).sqrt() / 128f64.sqrt();
    m.tol = Tolerance::new(m.tol.rel + input, 0.0, format!("{} + u·‖A‖_F/‖U‖_F for the input's rounding to the dtype (≈ 128·u)", m.tol.reason));
    Ok(m)
}

fn expm_nilpotent(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let p = ctx.precision;
    expm_vs_reference(ctx, "expm.nil", "strictly upper triangular 16×16 (nilpotent): vs the finite series Σ_{k<16} N^k/k!; max and F/F", &|r, _| {
        let a = Array2::from_shape_fn((16, 16), |(i, j)| if j > i { C64::new(bridge::round(0.5 * r.normal(), p), bridge::round(0.5 * r.normal(), p)) } else { C64::new(0.0, 0.0) });
        let mut want = Array2::<C64>::eye(16);
        let mut term = Array2::<C64>::eye(16);
        for k in 1..16 {
            term = term.dot(&a).mapv(|z| z / k as f64);
            want = want + &term;
        }
        (a, want)
    })
}

fn expm_diagonal(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "expm.diag");
    let p = ctx.precision;
    let mut acc = Acc::new("badly scaled diagonal (|Im| from 1e-8 to 60, Re from −20 to 0): max elementwise relative error of exp(z_k), off-diagonal max");
    let mut tol = Tolerance::new(0.0, 0.0, "");
    for case in 0..ctx.cases {
        let z: Vec<C64> = (0..12)
            .map(|k| C64::new(bridge::round(-20.0 * r.uniform(), p), bridge::round(10f64.powf(-8.0 + 9.78 * k as f64 / 11.0) * if k % 2 == 0 { 1.0 } else { -1.0 }, p)))
            .collect();
        let a = Array2::from_diag(&ndarray::Array1::from(z.clone()));
        let got = host_cmat(&TaylorExp { precision: ExpPrecision::PromoteF64 }.expm(cmat(&a, &ctx.device, p)), 0);
        let mut worst = 0.0f64;
        let mut off = 0.0f64;
        for i in 0..12 {
            for j in 0..12 {
                if i == j {
                    worst = worst.max((got[[i, i]] - z[i].exp()).norm() / z[i].exp().norm());
                } else {
                    off = off.max(got[[i, j]].norm());
                }
            }
        }
        acc.push(off, worst, format!("case {case}"));
        let t = series_tol(p, linalg::norm1(&a), 12);
        // Entries as small as e^{−20} = 2e-9 are stored in the output dtype: one rounding each.
        tol = max_tol(tol, Tolerance::new(t.rel * 4.0, 0.0, format!("elementwise: 4×({})", t.reason)));
    }
    acc.done(tol)
}

fn expm_inverse(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "expm.inv");
    let p = ctx.precision;
    let mut acc = Acc::new("e^A·e^{−A} = I for general complex 6×6 (‖A‖₁ ≈ 5): max |e^A e^{−A} − I| (host f64 product)");
    let mut tol = Tolerance::new(0.0, 0.0, "");
    for case in 0..ctx.cases {
        let a = Array2::from_shape_fn((6, 6), |_| C64::new(bridge::round(0.6 * r.normal(), p), bridge::round(0.6 * r.normal(), p)));
        let e = TaylorExp { precision: ExpPrecision::PromoteF64 };
        let ep = host_cmat(&e.expm(cmat(&a, &ctx.device, p)), 0);
        let em = host_cmat(&e.expm(cmat(&a.mapv(|z| -z), &ctx.device, p)), 0);
        let d = ep.dot(&em) - Array2::<C64>::eye(6);
        let m = d.iter().map(|z| z.norm()).fold(0.0, f64::max);
        acc.push(m, m, format!("case {case}"));
        let cond = linalg::norm1(&ep) * linalg::norm1(&em);
        let t = series_tol(p, linalg::norm1(&a), 6);
        let v = cond * t.rel;
        tol = max_tol(tol, Tolerance::new(v, v, format!("‖e^A‖₁‖e^−A‖₁ = {cond:.1} × ({})", t.reason)));
    }
    acc.done(tol)
}

fn goal_case(r: &mut Rng, p: Precision) -> Array2<f64> {
    let v: Vec<f64> = (0..FLAT_FEATURES).map(|_| r.normal()).collect();
    let h = reference::layers::data_hamiltonian(ndarray::ArrayView1::from(&v), 7);
    let nrm = h.columns().into_iter().map(|c| c.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    // Scale so that ‖H/10‖₁ = 10, as for H_M in the paper's model.
    h.mapv(|x| bridge::round(x * 100.0 / nrm, p))
}

fn accuracy_goal(ctx: &Ctx, emb: &dyn DataEmbedding, salt: &str) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, salt);
    let mut worst = (0.0f64, 0.0f64);
    let mut cases = 0;
    for _ in 0..ctx.cases.min(3) {
        let h = goal_case(&mut r, ctx.precision);
        let ht = tensor(h.iter().copied().collect(), [1, 128, 128], &ctx.device, ctx.precision);
        let got = host_cmat(&emb.exp_i(ht, 0.1), 0);
        let want = linalg::ExpISymmetric::new(&h, 0.1).expect("eigh residuals").w;
        let (_, rel) = err_c(&got, &want);
        let unit_err = (linalg::adjoint(&got).dot(&got) - Array2::<C64>::eye(128)).iter().map(|z| z.norm()).fold(0.0, f64::max);
        worst = (worst.0.max(rel), worst.1.max(unit_err));
        cases += 1;
    }
    let m = worst.0.max(worst.1);
    Ok(Measured {
        cases,
        abs: m,
        rel: m,
        tol: Tolerance::new(0.0, 0.0, ""),
        detail: format!(
            "exp(i·H/10), H 128×128 real symmetric like H_M (‖H/10‖₁ = 10), vs f64 eigendecomposition: relative error ‖W − W_ref‖_F/‖W_ref‖_F = {:.2e}, unitarity max |W†W − I| = {:.2e}; reported value is the larger",
            worst.0, worst.1
        ),
    })
}

fn expm_goal(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut m = accuracy_goal(ctx, &TaylorRealEmbedding { precision: ExpPrecision::PromoteF64 }, "goal")?;
    m.tol = match ctx.precision {
        Precision::F32 => Tolerance::new(1e-6, 1e-6, "the foundation issue's goal: ≤ 1e-6 on both measures (PyTorch complex64 matrix_exp: 5.8e-6 / 8.6e-6; JAX: 1.1e-6 / 1.6e-6)"),
        Precision::F64 => series_tol(Precision::F64, 10.0, 128),
    };
    Ok(m)
}

fn expm_goal_eigh(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut m = accuracy_goal(ctx, &EighEmbedding, "goal")?;
    m.tol = match ctx.precision {
        Precision::F32 => Tolerance::new(1e-6, 1e-6, "the foundation issue's goal: ≤ 1e-6 on both measures, met by the default eigh path too"),
        Precision::F64 => {
            let t = eigh_tol(Precision::F64, 10.0, 128);
            Tolerance::new(t.rel, t.rel, t.reason)
        }
    };
    Ok(m)
}

fn expm_goal_native(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut m = accuracy_goal(ctx, &TaylorRealEmbedding { precision: ExpPrecision::Native }, "goal")?;
    let u = unit(ctx.precision);
    let s = expm::plan(10.0, u).squarings;
    let v = 2f64.powi(s as i32) * (128f64).sqrt() * 8.0 * u;
    m.tol = Tolerance::new(v, v, format!("error model of the series in the dtype itself: 2^s·√N·8·u, s = {s}, N = 128 (informs the default PromoteF64)"));
    Ok(m)
}

fn quanv_layer(ctx: &Ctx, r: &mut Rng, co: usize, ci: usize, complex: bool, path: QuanvPath) -> (FlippedQuanv3x3, reference::layers::Quantum<ndarray::Array3<f64>>, ndarray::Array1<f64>) {
    let p = ctx.precision;
    let th = ndarray::Array3::from_shape_fn((co, ci, 15), |_| p.round(r.normal()));
    let im = complex.then(|| ndarray::Array3::from_shape_fn((co, ci, 15), |_| bridge::round(0.1 * r.normal(), p)));
    let bias = ndarray::Array1::from_shape_fn(co, |_| p.round(r.normal()));
    let d = &ctx.device;
    let layer = FlippedQuanv3x3 {
        theta_re: Param::from_tensor(tensor(th.iter().copied().collect(), [co, ci, 15], d, p)),
        theta_im: im.as_ref().map(|a| Param::from_tensor(tensor(a.iter().copied().collect(), [co, ci, 15], d, p))),
        bias_re: Param::from_tensor(tensor(bias.to_vec(), [co, 1], d, p)),
        bias_im: None,
        prims: Primitives { quanv: path, ..Primitives::default() },
    };
    (layer, reference::layers::Quantum { re: th, im }, bias)
}

fn kernel_reference(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "kernel.ref");
    let mut acc = Acc::new("derived conv kernel K (C_out=4, C_in=3) vs Re(conj φ_j φ_k)/C_in from reference states; max and 2/2");
    for case in 0..ctx.cases {
        let complex = case % 2 == 1;
        let (layer, th, _) = quanv_layer(ctx, &mut r, 4, 3, complex, QuanvPath::Fast);
        let got = host(&layer.kernel());
        let states = reference::layers::quanv_states(&th)?;
        let mut want = Vec::new();
        for o in 0..4 {
            for c in 0..3 {
                let phi = states[o][c].1;
                for j in 0..3 {
                    for k in 0..3 {
                        want.push((phi[j].conj() * phi[k]).re / 3.0);
                    }
                }
            }
        }
        let (a, rl) = err_r(&got, &want);
        acc.push(a, rl, format!("case {case}, complex θ = {complex}"));
    }
    let t = eigh_tol(ctx.precision, 60.0, 4);
    acc.done(Tolerance::new(4.0 * t.rel, 0.0, format!("4×({}): K is quadratic in φ", t.reason)))
}

fn kernel_invariants(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "kernel.inv");
    let mut acc = Acc::new("K symmetric (max |K − Kᵀ|), diagonal ≥ 0, trace ≤ 1/C_in for unit φ (real θ); worst violation");
    for case in 0..ctx.cases {
        let (layer, _, _) = quanv_layer(ctx, &mut r, 4, 3, false, QuanvPath::Fast);
        let k = host(&layer.kernel());
        let mut worst = 0.0f64;
        for g in 0..12 {
            let m = |j: usize, l: usize| k[g * 9 + j * 3 + l];
            let mut tr = 0.0;
            for j in 0..3 {
                tr += m(j, j);
                worst = worst.max(-m(j, j));
                for l in 0..3 {
                    worst = worst.max((m(j, l) - m(l, j)).abs());
                }
            }
            worst = worst.max(tr - 1.0 / 3.0);
        }
        acc.push(worst.max(0.0), worst.max(0.0) * 3.0, format!("case {case}"));
    }
    let t = eigh_tol(ctx.precision, 60.0, 4);
    acc.done(Tolerance::new(4.0 * t.rel, 4.0 * t.rel, format!("4×({}): |φ|² = 1 up to the unitarity error", t.reason)))
}

fn quanv_input(ctx: &Ctx, r: &mut Rng, b: usize, c: usize, h: usize) -> (Array4<f64>, Tensor<4>) {
    let x = Array4::from_shape_fn((b, c, h, h), |_| bridge::round(2.0 * r.uniform() - 1.0, ctx.precision));
    let t = tensor(x.iter().copied().collect(), [b, c, h, h], &ctx.device, ctx.precision);
    (x, t)
}

fn conv_tol(p: Precision, fan: usize) -> Tolerance {
    let u = unit(p);
    let t = eigh_tol(p, 60.0, 4);
    let rel = 8.0 * (fan as f64).sqrt() * u + t.rel;
    Tolerance::new(rel, 0.0, format!("8·√fan·u (fan = {fan}) for the sums plus ({}) for φ", t.reason))
}

fn quanv_fast_vs_literal(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "quanv.fl");
    let mut acc = Acc::new("FlippedQuanv3x3 conv path vs per-patch ⟨φ|O|φ⟩ path on the device; max and 2/2");
    for case in 0..ctx.cases {
        let (layer, _, _) = quanv_layer(ctx, &mut r, 4, 3, case % 2 == 1, QuanvPath::Fast);
        let (_, x) = quanv_input(ctx, &mut r, 2, 3, 12);
        let (a, rl) = err_r(&host(&layer.forward_fast(x.clone())), &host(&layer.forward_literal(x)));
        acc.push(a, rl, format!("case {case}"));
    }
    // Both paths use the same states φ: only the summation orders differ.
    let v = 2.0 * 8.0 * 27f64.sqrt() * unit(ctx.precision);
    acc.done(Tolerance::new(v, 0.0, "2 × 8·√fan·u (fan = 27): two summation orders of the same sums over the same φ"))
}

fn conv_gemm_vs_burn(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "conv.gemm");
    let mut acc = Acc::new("3×3 convolution, im2col + batched GEMM path vs the device's conv2d (C_in = 3, C_out = 4, 12×12); max and 2/2");
    for case in 0..ctx.cases {
        let (_, x) = quanv_input(ctx, &mut r, 2, 3, 12);
        let w = tensor((0..4 * 27).map(|_| ctx.precision.round(r.normal())).collect(), [4, 3, 3, 3], &ctx.device, ctx.precision);
        let b = tensor((0..4).map(|_| ctx.precision.round(r.normal())).collect(), [4], &ctx.device, ctx.precision);
        let gemm = host(&conv3x3(ConvPath::Gemm, x.clone(), w.clone(), b.clone()));
        let burn = host(&conv3x3(ConvPath::Burn, x, w, b));
        let (a, rl) = err_r(&gemm, &burn);
        acc.push(a, rl, format!("case {case}"));
    }
    let u = unit(ctx.precision);
    let v = 2.0 * 8.0 * (27f64).sqrt() * u;
    acc.done(Tolerance::new(v, 0.0, "2 × 8·√fan·u (fan = 27): two summation orders of the same 27-term sums"))
}

fn quanv_reference(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "quanv.ref");
    let mut acc = Acc::new("FlippedQuanv3x3 (default conv path) vs the reference's literal per-patch evaluation; max and 2/2");
    for case in 0..ctx.cases {
        let (layer, th, bias) = quanv_layer(ctx, &mut r, 4, 3, case % 2 == 1, QuanvPath::Fast);
        let (xh, x) = quanv_input(ctx, &mut r, 2, 3, 12);
        let states = reference::layers::quanv_states(&th)?;
        let want = reference::layers::quanv_forward(&xh, &states, &bias);
        let (a, rl) = err_r(&host(&layer.forward(x)), want.as_slice().expect("standard layout"));
        acc.push(a, rl, format!("case {case}"));
    }
    acc.done(conv_tol(ctx.precision, 27))
}

fn readout_sum(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, "readout");
    let p = ctx.precision;
    let d = &ctx.device;
    let mut acc = Acc::new("Σ_k |ψ_k|² over all 128 states after L = 10 unitary layers (real ω): max |Σ − 1|");
    for case in 0..ctx.cases.min(2) {
        let om: Vec<f64> = (0..10 * 16383).map(|_| p.round(r.normal())).collect();
        let layer = DataReUploadingLinear {
            omega_re: Param::from_tensor(tensor(om, [10, 16383], d, p)),
            omega_im: None,
            bias_re: Param::from_tensor(tensor(vec![0.0; 10], [10], d, p)),
            bias_im: None,
            scale: None,
            qubits: 7,
            convention: if case % 2 == 0 { qcreep_backends::layers::Convention::Code } else { qcreep_backends::layers::Convention::Paper },
            prims: Primitives::default(),
        };
        let v: Vec<f64> = (0..2 * FLAT_FEATURES).map(|_| p.round(r.normal())).collect();
        let psi = layer.state(tensor(v, [2, FLAT_FEATURES], d, p));
        let s = host(&psi.norm_sqr().sum_dim(1));
        let m = s.iter().map(|x| (x - 1.0).abs()).fold(0.0, f64::max);
        acc.push(m, m, format!("case {case}"));
    }
    let u = unit(p);
    let v = 2.0 * 10.0 * (128f64).sqrt() * u + 2.0 * 10.0 * 128.0 * unit(Precision::F64);
    acc.done(Tolerance::new(v, v, "2·L·√N·u for 2L products in the dtype plus 2L·N·u_f64 for the float64 eigendecompositions (default eigh primitives), L = 10, N = 128"))
}

/// Run the whole model on both sides.
struct ModelCase {
    level: u8,
    complex: bool,
    paper: bool,
    /// The primitives: `Eigh` (the defaults: the re-upload loop and its adjoint on the host),
    /// `EighTensor` (the loop in device tensors, the Daleckii–Krein adjoint deferred) or `Taylor`
    /// (the Taylor primitives everywhere, the device-resident path).
    embedding: Embedding,
    /// The SU(N) exponential (with `Eigh` and `EighTensor`): the default `Eigh`, or `EighFaer`
    /// (faer's general eigensolver for drifted generators instead of the Newton refinement).
    expm: Expm,
    /// The layers one after the other (Burn's conv2d per image) instead of the default
    /// collapsed affine map of levels 0 and 1 and the composed 5×5 feature stack of level 2
    /// (`ConvPath::Collapsed`).
    layered: bool,
    /// Gradients from one backward through `HybridNet::forward` (the embedding differentiated
    /// through its zero-valued Daleckii–Krein term) instead of the training path
    /// `HybridNet::loss_and_grads` (at level 2, the deferred adjoint and two backward passes; at
    /// levels 0 and 1, the affine map's closed-form gradient on the host, `hostaffine`).
    single_pass: bool,
    /// The forward-only pass of a test pass (`HybridNet::frozen` and `states_frozen`: the
    /// unitaries made once, the Chebyshev loop of `hostcheb`) instead of `HybridNet::forward`.
    frozen: bool,
    /// Standard deviation of the imaginary parts of the DRU parameters `ω` (complex mode), instead
    /// of `random_params`' near-unitary 0.003: 0.3 is what long PyTorch-mode training drifts
    /// towards, generators far from anti-Hermitian and SU(128) "unitaries" that grow
    /// states by ~e^{19} a layer (logits ~1e189).
    drift: Option<f64>,
    /// Samples a case: 2, or 8 (a full group of the batched eigensolver in the level-2 host
    /// loop; smaller groups are decomposed one at a time).
    batch: usize,
}

fn model_check(ctx: &Ctx, mc: ModelCase, grads: bool) -> Result<Measured, ConformanceError> {
    let mut r = rng(ctx, &format!("model{}{}{}{}", mc.level, mc.complex, mc.paper, grads));
    let mut prims = match mc.embedding {
        Embedding::Taylor => Primitives::taylor(),
        e => Primitives::new(e, mc.expm, qcreep_backends::layers::DEFAULT_CONV),
    };
    if mc.layered {
        prims.conv = qcreep_backends::layers::ConvPath::Burn;
    }
    let p = ctx.precision;
    let what = if grads {
        "gradients of the mean cross-entropy, Burn autodiff vs the reference's hand-written adjoints; per parameter max and 2/2, worst parameter"
    } else {
        "logits, vs the reference; max and 2/2"
    };
    let mut acc = Acc::new(what);
    for case in 0..ctx.cases.min(2) {
        let c = if case % 2 == 0 { 1 } else { 3 };
        let mut params = reference::model::random_params(mc.level, c, mc.complex, &mut || r.uniform());
        if let Some(sigma) = mc.drift {
            // float32 cannot hold logits of 1e186: a sixth of the drift (0.05) keeps them ~1e31.
            let sigma = if p == Precision::F32 { sigma / 6.0 } else { sigma };
            if let Some(im) = params.get_mut("layers.3.params").and_then(|q| q.im.as_mut()) {
                im.mapv_inplace(|_| {
                    let (u1, u2) = (r.uniform().max(1e-300), r.uniform());
                    sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
                });
            }
        }
        bridge::round_params(&mut params, p);
        let b = mc.batch;
        let x = Array4::from_shape_fn((b, c, 32, 32), |_| bridge::round(2.0 * r.uniform() - 1.0, p));
        let labels: Vec<usize> = (0..b).map(|_| (r.uniform() * 10.0) as usize).collect();
        let conv = if mc.paper { reference::Convention::Paper } else { reference::Convention::Code };
        let net = reference::model::HybridNet { level: mc.level, convention: conv, params: params.clone() };
        let opts = ModelOptions {
            convention: if mc.paper { qcreep_backends::layers::Convention::Paper } else { qcreep_backends::layers::Convention::Code },
            prims: prims.clone(),
        };
        let sd = bridge::to_state(&params);
        let device = if grads { ctx.device.clone().autodiff() } else { ctx.device.clone() };
        let model = HybridNet::from_state(mc.level, &sd, &device, p, &opts)?;
        let xt = tensor(x.iter().copied().collect(), [b, c, 32, 32], &device, p);
        if grads {
            let want = crate::refcache::grads(&net, &x, &labels)?;
            let got = if mc.single_pass {
                let (_, _, g) = backward_cross_entropy(model.forward(xt), &labels, &device, p);
                model.grads_state(&g)
            } else {
                model.loss_and_grads(xt, &labels, p).2
            };
            for (k, w) in want.iter() {
                let gk = &got[k];
                let (a, rl) = err_r(&gk.re, &w.re.iter().copied().collect::<Vec<_>>());
                acc.push(a, rl, format!("case {case} (C = {c}), {k}"));
                if let (Some(gi), Some(wi)) = (&gk.im, &w.im) {
                    if !k.ends_with("bias") {
                        let (a, rl) = err_r(gi, &wi.iter().copied().collect::<Vec<_>>());
                        acc.push(a, rl, format!("case {case} (C = {c}), Im {k}"));
                    }
                }
            }
        } else {
            let want = crate::refcache::logits(&net, &x)?;
            let got = match (&model.head, mc.frozen) {
                (qcreep_backends::model::Head::Dru(d), true) => {
                    let f = model.frozen().expect("a level-2 model");
                    host(&d.readout(model.states_frozen(&f, xt).expect("a level-2 model")))
                }
                _ => host(&model.forward(xt)),
            };
            let (a, rl) = err_r(&got, want.as_slice().expect("standard layout"));
            acc.push(a, rl, format!("case {case} (C = {c})"));
        }
    }
    acc.done(model_case_tolerance(&mc, p, grads))
}

/// `forward.level2.frozen`: the test pass's forward (`HybridNet::frozen`, the Chebyshev loop on
/// the tridiagonal forms, `qcreep_backends::hostcheb`) against the reference, at the forward's
/// tolerance; a group of 8 samples, so the batched reduction runs with full lanes.
fn fwd_l2_frozen(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    let mc = ModelCase { level: 2, complex: false, paper: false, embedding: Embedding::Eigh, expm: qcreep_backends::layers::DEFAULT_EXPM, layered: false, single_pass: false, frozen: true, drift: None, batch: 8 };
    model_check(ctx, mc, false)
}

/// The tolerance of the conformance gate's whole-model cases (random parameters as
/// `random_params` draws them, inputs uniform in [−1, 1]), within ~100× of the measured error
///. With `u` the dtype's unit roundoff, `S = √27 + √288 + √12544` (the lengths of the
/// three layers' sums, √ for rounding errors that add like a random walk), `L = 10` re-uploads and
/// `N = 128`:
/// - levels 0, 1, forward: `2·S·u` (the SU(4) states are eigendecompositions, exact to a few u);
/// - level 2, forward: `2·S·u/L + 2·L·N·u₆₄`: the features enter through `exp(iH/L)`, which
///   scales their error by `1/L`, and each re-upload carries the backward error of two float64
///   eigendecompositions (`~N·u₆₄`, for float32 models too: the factors are computed in float64
///   and rounded once);
/// - gradients: 3× the forward at levels 0, 1 (the backward runs the chain twice more),
///   `2·L·√N`× at level 2 (the adjoint crosses the `2L` products of the re-uploads, N-term sums
///   each, and the divided differences of the Daleckii–Krein adjoints);
/// - non-normal generators (`drift`): `2·L·√N`× the level-2 forward, forward and backward: the
///   states grow by ~e^{19} a re-upload through non-orthogonal products, and each rounding is
///   carried relative to a growing norm.
///
/// Measured (flex, seed 1701, 2026-12-14; `qcreep conform --device all` checks the other
/// devices): margins 10–90× in float64, 7–110× in float32. `grad.level2.complex.eigh_faer`
/// (2026-12-17): 6.7× in float64 (9.8e-12), where the Newton refinement's `grad.level2.complex`
/// on the same case has 48× (1.4e-12): faer's general solver's eigenvectors carry twice its
/// residual (`backends/examples/general_eigensolvers.rs`).
fn model_case_tolerance(mc: &ModelCase, p: Precision, grads: bool) -> Tolerance {
    let u = unit(p);
    let u64_ = unit(Precision::F64);
    let s = 27f64.sqrt() + 288f64.sqrt() + (FLAT_FEATURES as f64).sqrt();
    let (l, n) = (10.0, 128f64);
    if mc.level < 2 {
        let fwd = 2.0 * s * u;
        return if grads {
            Tolerance::new(3.0 * fwd, 0.0, "3·2·(√27 + √288 + √12544)·u: the forward's sums, and the backward runs the chain twice more")
        } else {
            Tolerance::new(fwd, 0.0, "2·(√27 + √288 + √12544)·u: the three layers' sums")
        };
    }
    let fwd = 2.0 * s * u / l + 2.0 * l * n * u64_;
    let k = 2.0 * l * n.sqrt();
    match (mc.drift.is_some(), grads) {
        (true, _) => Tolerance::new(k * fwd, 0.0, "2L√N × the level-2 forward tolerance: non-unitary re-uploads grow the states, each rounding carried through 2L non-orthogonal N-term products"),
        (false, true) => Tolerance::new(k * fwd, 0.0, "2L√N × the forward tolerance: the adjoint crosses the 2L products of the re-uploads and the Daleckii–Krein divided differences"),
        (false, false) => Tolerance::new(fwd, 0.0, "2·(√27 + √288 + √12544)·u/L + 2·L·N·u₆₄: the features' sums scaled by exp(iH/L), two float64 eigendecompositions per re-upload"),
    }
}

/// The tolerance of a whole-model comparison (logits, or gradients) at a level and precision, for
/// any parameters (`qcreep diff` of trained checkpoints, whose norms are larger than the gate's
/// random cases: see [`model_case_tolerance`] for the gate's tight one).
pub fn model_tolerance(level: u8, p: Precision, grads: bool) -> Tolerance {
    let u = unit(p);
    let t = series_bound(p, 1450.0, 128);
    let chain = 8.0 * ((27f64).sqrt() + (288f64).sqrt() + (FLAT_FEATURES as f64).sqrt()) * u;
    let base = chain + if level == 2 { 20.0 * t.rel } else if level == 1 { 4.0 * series_bound(p, 60.0, 4).rel } else { 0.0 };
    if grads {
        Tolerance::new(8.0 * base, 0.0, "8× the forward tolerance: the backward pass runs the chain twice more and sums over the batch")
    } else {
        Tolerance::new(base, 0.0, "8·(√27 + √288 + √12544)·u for the three layers' sums, plus the exponentials' tolerance")
    }
}

pub use qcreep_backends::loss::{backward_cross_entropy, cross_entropy_host};

macro_rules! model_checks {
    ($($fname:ident, $level:expr, $complex:expr, $paper:expr, $embedding:expr, $layered:expr, $single:expr, $drift:expr, $grads:expr, $batch:expr;)*) => {
        $(fn $fname(ctx: &Ctx) -> Result<Measured, ConformanceError> {
            model_check(ctx, ModelCase { level: $level, complex: $complex, paper: $paper, embedding: $embedding, expm: qcreep_backends::layers::DEFAULT_EXPM, layered: $layered, single_pass: $single, frozen: false, drift: $drift, batch: $batch }, $grads)
        })*
    };
}

// name, level, complex, paper convention, embedding, layered, single pass, drift, gradients, batch
model_checks! {
    fwd_l0, 0, false, false, Embedding::Eigh, false, false, None, false, 2;
    fwd_l0s, 0, false, false, Embedding::Eigh, true, false, None, false, 2;
    fwd_l1, 1, false, false, Embedding::Eigh, false, false, None, false, 2;
    fwd_l1s, 1, false, false, Embedding::Eigh, true, false, None, false, 2;
    fwd_l1c, 1, true, false, Embedding::Eigh, false, false, None, false, 2;
    fwd_l2, 2, false, false, Embedding::Eigh, false, false, None, false, 2;
    fwd_l2s, 2, false, false, Embedding::Eigh, true, false, None, false, 2;
    fwd_l2c, 2, true, false, Embedding::Eigh, false, false, None, false, 2;
    fwd_l2p, 2, false, true, Embedding::Eigh, false, false, None, false, 2;
    fwd_l2t, 2, false, false, Embedding::Taylor, false, false, None, false, 2;
    fwd_l2_tensor, 2, false, false, Embedding::EighTensor, false, false, None, false, 2;
    grad_l0, 0, false, false, Embedding::Eigh, false, false, None, true, 2;
    grad_l0s, 0, false, false, Embedding::Eigh, true, false, None, true, 2;
    grad_l1, 1, false, false, Embedding::Eigh, false, false, None, true, 2;
    grad_l1s, 1, false, false, Embedding::Eigh, true, false, None, true, 2;
    grad_l1c, 1, true, false, Embedding::Eigh, false, false, None, true, 2;
    grad_l0_single, 0, false, false, Embedding::Eigh, false, true, None, true, 2;
    grad_l1_single, 1, false, false, Embedding::Eigh, false, true, None, true, 2;
    grad_l2, 2, false, false, Embedding::Eigh, false, false, None, true, 2;
    grad_l2s, 2, false, false, Embedding::Eigh, true, false, None, true, 2;
    grad_l2_single, 2, false, false, Embedding::Eigh, false, true, None, true, 2;
    grad_l2c, 2, true, false, Embedding::Eigh, false, false, None, true, 2;
    grad_l2p, 2, false, true, Embedding::Eigh, false, false, None, true, 2;
    grad_l2t, 2, false, false, Embedding::Taylor, false, false, None, true, 2;
    grad_l2_tensor, 2, false, false, Embedding::EighTensor, false, false, None, true, 2;
    grad_l2c_tensor, 2, true, false, Embedding::EighTensor, false, false, None, true, 2;
    nonnormal_fwd, 2, true, false, Embedding::Eigh, false, false, Some(0.3), false, 2;
    nonnormal_grad, 2, true, false, Embedding::Eigh, false, false, Some(0.3), true, 2;
    nonnormal_grad_taylor, 2, true, false, Embedding::Taylor, false, false, Some(0.3), true, 2;
    grad_l2_batch8, 2, false, false, Embedding::Eigh, false, false, None, true, 8;
    nonnormal_grad_batch8, 2, true, false, Embedding::Eigh, false, false, Some(0.3), true, 8;
}

/// `grad.level2.complex` with faer's general eigensolver for the drifted generators (`--expm
/// eigh-faer`) instead of the Newton refinement: the same parameters and images (the same seed),
/// so the two rows compare both solvers against the reference on one case.
fn grad_l2c_faer(ctx: &Ctx) -> Result<Measured, ConformanceError> {
    model_check(ctx, ModelCase { level: 2, complex: true, paper: false, embedding: Embedding::Eigh, expm: Expm::EighFaer, layered: false, single_pass: false, frozen: false, drift: None, batch: 2 }, true)
}

/// Every check, in report order.
pub fn catalogue() -> Vec<Check> {
    let c = |name, family, run| Check { name, family, run };
    vec![
        c("pauli.generator.butterfly", "pauli", pauli_butterfly as fn(&Ctx) -> _),
        c("pauli.generator.dense_hadamard", "pauli", pauli_dense),
        c("hermiticity.generator.real", "hermiticity", herm_generator_real),
        c("hermiticity.generator.complex", "hermiticity", herm_generator_complex),
        c("hermiticity.observable", "hermiticity", herm_observable),
        c("hermiticity.data_hamiltonian", "hermiticity", herm_data_hamiltonian),
        c("expm.unitarity", "expm", expm_unitarity),
        c("expm.reference.random", "expm", expm_random),
        c("expm.reference.init_norm", "expm", expm_init_norm),
        c("expm.nilpotent", "expm", expm_nilpotent),
        c("expm.diagonal_badly_scaled", "expm", expm_diagonal),
        c("expm.inverse", "expm", expm_inverse),
        c("expm.eigh.init_norm", "expm", expm_eigh_init_norm),
        c("expm.accuracy_goal", "expm", expm_goal),
        c("expm.accuracy_goal.eigh", "expm", expm_goal_eigh),
        c("expm.accuracy_goal.native", "expm", expm_goal_native),
        c("kernel.reference", "kernel", kernel_reference),
        c("kernel.invariants", "kernel", kernel_invariants),
        c("quanv.fast_vs_literal", "kernel", quanv_fast_vs_literal),
        c("quanv.reference", "kernel", quanv_reference),
        c("conv.gemm_vs_burn", "kernel", conv_gemm_vs_burn),
        c("readout.sum", "readout", readout_sum),
        c("forward.level0", "forward", fwd_l0),
        c("forward.level0.layered", "forward", fwd_l0s),
        c("forward.level1", "forward", fwd_l1),
        c("forward.level1.layered", "forward", fwd_l1s),
        c("forward.level1.complex", "forward", fwd_l1c),
        c("forward.level2", "forward", fwd_l2),
        c("forward.level2.layered", "forward", fwd_l2s),
        c("forward.level2.complex", "forward", fwd_l2c),
        c("forward.level2.paper", "forward", fwd_l2p),
        c("forward.level2.taylor", "forward", fwd_l2t),
        c("forward.level2.eigh_tensor", "forward", fwd_l2_tensor),
        c("forward.level2.frozen", "forward", fwd_l2_frozen),
        c("grad.level0", "grad", grad_l0),
        c("grad.level0.layered", "grad", grad_l0s),
        c("grad.level1", "grad", grad_l1),
        c("grad.level1.layered", "grad", grad_l1s),
        c("grad.level1.complex", "grad", grad_l1c),
        c("grad.level0.single_pass", "grad", grad_l0_single),
        c("grad.level1.single_pass", "grad", grad_l1_single),
        c("grad.level2", "grad", grad_l2),
        c("grad.level2.layered", "grad", grad_l2s),
        c("grad.level2.single_pass", "grad", grad_l2_single),
        c("grad.level2.batch8", "grad", grad_l2_batch8),
        c("grad.level2.complex", "grad", grad_l2c),
        c("grad.level2.complex.eigh_faer", "grad", grad_l2c_faer),
        c("grad.level2.paper", "grad", grad_l2p),
        c("grad.level2.taylor", "grad", grad_l2t),
        c("grad.level2.eigh_tensor", "grad", grad_l2_tensor),
        c("grad.level2.complex.eigh_tensor", "grad", grad_l2c_tensor),
        c("nonnormal.forward.level2", "nonnormal", nonnormal_fwd),
        c("nonnormal.grad.level2", "nonnormal", nonnormal_grad),
        c("nonnormal.grad.level2.taylor", "nonnormal", nonnormal_grad_taylor),
        c("nonnormal.grad.level2.batch8", "nonnormal", nonnormal_grad_batch8),
    ]
}
