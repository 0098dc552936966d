//! The readout-scale control (`layers.3.scale`, `z = s·p + b`) on the level-2 training path
//! (`HybridNet::loss_and_grads`: the host re-upload loop, the readout's backward by autodiff),
//! float64, flex:
//! - with `s = 1` the model is the authors' one to the bit (loss, logits, every gradient), so a
//!   run with `--readout-scale` starts exactly where its pair without it starts;
//! - with `s ≠ 1` the logits less the biases are `s` times the plain model's;
//! - `∂L/∂s` equals its closed form `Σ_{i,k} ∂L/∂z_{ik} · p_{ik}` (the seed from the host's
//!   cross-entropy, the masses from the plain model) and a central finite difference of the loss;
//! - every other gradient equals one backward through `HybridNet::forward`.
//!
//! Each case's failures are collected, then asserted.
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::device::DeviceName;
use qcreep_backends::loss::{backward_cross_entropy, cross_entropy_host};
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_backends::{Precision, PrecisionExt};
use qcreep_params::init::{Init, ParamDtype, init_params};
use qcreep_params::rng::SplitMix64;
use qcreep_params::state::{HostArray, READOUT_SCALE, StateDict};

mod common;
use common::rel;

#[test]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(e <= bound)`: a NaN fails
fn the_readout_scale_is_exact_at_one_and_its_gradient_is_the_closed_form_and_the_difference() {
    let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
    let p = Precision::F64;
    let opts = ModelOptions::default();
    let (b, c) = (5usize, 1usize);
    let mut r = SplitMix64(41);
    let x: Vec<f64> = (0..b * c * 1024).map(|_| 2.0 * r.uniform() - 1.0).collect();
    let labels: Vec<usize> = (0..b).map(|i| (i * 3 + 2) % 10).collect();
    let xt = || Tensor::<4>::from_data(TensorData::new(x.clone(), [b, c, 32, 32]), (&device, p.dtype()));
    let mut failures = Vec::new();
    for dtype in [ParamDtype::Real, ParamDtype::Complex] {
        let plain = init_params(2, c, dtype, Init::Jax, 7, p);
        let with = |s: f64| -> StateDict {
            let mut sd = plain.clone();
            sd.insert(READOUT_SCALE.into(), HostArray::real(vec![1], vec![s]));
            sd
        };
        let model = |sd: &StateDict| HybridNet::from_state(2, sd, &device, p, &opts).unwrap();
        let bias = &plain["layers.3.bias"].re;
        let (l0, z0, g0) = model(&plain).loss_and_grads(xt(), &labels, p);
        // s = 1: the same bits.
        let (l1, z1, g1) = model(&with(1.0)).loss_and_grads(xt(), &labels, p);
        if l1.to_bits() != l0.to_bits() || z1 != z0 {
            failures.push(format!("{dtype:?}, s = 1: loss {l1} vs {l0}, logits equal: {}", z1 == z0));
        }
        for (k, g) in &g0 {
            if g1.get(k) != Some(g) {
                failures.push(format!("{dtype:?}, s = 1: gradient of {k} differs from the model without a scale"));
            }
        }
        // ∂L/∂s at s = 1 against its closed form from the plain model's masses p = z − b.
        let (_, seed) = cross_entropy_host(&z0, &labels);
        let masses: Vec<f64> = z0.chunks(10).flat_map(|row| row.iter().zip(bias).map(|(z, b)| z - b).collect::<Vec<f64>>()).collect();
        let closed: f64 = seed.iter().zip(&masses).map(|(g, m)| g * m).sum();
        let ds1 = g1[READOUT_SCALE].re[0];
        if !((ds1 - closed).abs() <= 1e-12 * closed.abs().max(1e-12)) || closed == 0.0 {
            failures.push(format!("{dtype:?}, s = 1: ∂L/∂s = {ds1} against the closed form {closed}"));
        }
        // s = 1.7: the masses scale, ∂L/∂s matches a central difference (h = 1e-5, O(h²) error).
        let s = 1.7;
        let (_, zs, gs) = model(&with(s)).loss_and_grads(xt(), &labels, p);
        let scaled: Vec<f64> = zs.chunks(10).flat_map(|row| row.iter().zip(bias).map(|(z, b)| z - b).collect::<Vec<f64>>()).collect();
        let want: Vec<f64> = masses.iter().map(|m| s * m).collect();
        if !(rel(&scaled, &want) <= 1e-13) {
            failures.push(format!("{dtype:?}, s = {s}: ‖(z − b) − s·p‖₂/‖s·p‖₂ = {:.2e}", rel(&scaled, &want)));
        }
        let h = 1e-5;
        let loss = |s: f64| {
            let z: Vec<f64> = masses.iter().enumerate().map(|(i, m)| s * m + bias[i % 10]).collect();
            cross_entropy_host(&z, &labels).0
        };
        let fd = (loss(s + h) - loss(s - h)) / (2.0 * h);
        let ds = gs[READOUT_SCALE].re[0];
        // The difference's rounding error is ~ε·|L|/h (5e-11 here: L ≈ 2.3, h = 1e-5); its
        // truncation error, O(h²) times the third derivative, far below. Four times the first,
        // plus 1e-8 relative.
        let tol = 4.0 * f64::EPSILON * loss(s).abs() / h + 1e-8 * fd.abs();
        if !((ds - fd).abs() <= tol) {
            failures.push(format!("{dtype:?}, s = {s}: ∂L/∂s = {ds} against the central difference {fd} (tolerance {tol:.1e})"));
        }
        // Every gradient of the two-pass path against one backward through `forward`.
        let m = model(&with(s));
        let (_, _, g) = backward_cross_entropy(m.forward(xt()), &labels, &device, p);
        let one = m.grads_state(&g);
        if one.len() != gs.len() {
            failures.push(format!("{dtype:?}: {} gradients against {} from one backward", gs.len(), one.len()));
        }
        for (k, w) in &one {
            let e = rel(&gs[k].re, &w.re);
            if !(e <= 1e-11) || w.re.iter().all(|v| *v == 0.0) {
                failures.push(format!("{dtype:?}, s = {s}: grad {k} ‖Δ‖₂/‖g‖₂ = {e:.2e} against one backward"));
            }
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn the_scale_key_is_checked_like_any_other() {
    use qcreep_params::state::validate;
    let mut failures = Vec::new();
    let sd2 = init_params(2, 1, ParamDtype::Real, Init::Torch, 1, Precision::F32);
    let with = |mut sd: StateDict, a: HostArray| {
        sd.insert(READOUT_SCALE.into(), a);
        sd
    };
    if validate(2, &with(sd2.clone(), HostArray::real(vec![1], vec![2.0]))).is_err() {
        failures.push("level 2 refuses a (1,) scale".to_string());
    }
    for (what, a) in [
        ("shape (2,)", HostArray::real(vec![2], vec![1.0, 1.0])),
        ("NaN", HostArray::real(vec![1], vec![f64::NAN])),
        ("complex", HostArray { shape: vec![1], re: vec![1.0], im: Some(vec![0.0]) }),
    ] {
        if validate(2, &with(sd2.clone(), a)).is_ok() {
            failures.push(format!("level 2 takes a scale of {what}"));
        }
    }
    for level in [0u8, 1] {
        let sd = init_params(level, 1, ParamDtype::Real, Init::Torch, 1, Precision::F32);
        match validate(level, &with(sd, HostArray::real(vec![1], vec![1.0]))) {
            Err(e) if e.to_string().contains(READOUT_SCALE) => {}
            other => failures.push(format!("level {level} with a scale: {other:?}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
