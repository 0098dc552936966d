//! `ConvPath::Collapsed` (levels 0 and 1 as one affine map; level 2's feature layers as one
//! composed 5×5 convolution) against the layers run one after the other, on the same parameters
//! and images: logits and every parameter's gradient, float64, relative 2-norm error. Both are also compared to the float64 reference by the conformance rows
//! `forward.level{0,1,2}[.layered]` and `grad.level{0,1,2}[.layered]`.
use qcreep_backends::PrecisionExt;
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::device::DeviceName;
use qcreep_backends::layers::{ConvPath, Primitives};
use qcreep_backends::device::host;
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_params::rng::SplitMix64;
use qcreep_backends::loss::backward_cross_entropy;
use qcreep_params::init::{Init, ParamDtype, init_params};
use qcreep_backends::Precision;

mod common;
use common::rel;

#[test]
fn collapsed_stack_equals_the_layers_in_value_and_gradient() {
    let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
    let p = Precision::F64;
    let mut failures = Vec::new();
    for (level, c, dtype) in [(0u8, 1usize, ParamDtype::Real), (0, 3, ParamDtype::Real), (1, 1, ParamDtype::Real), (1, 3, ParamDtype::Complex), (2, 1, ParamDtype::Real), (2, 3, ParamDtype::Complex)] {
        let sd = init_params(level, c, dtype, Init::Torch, 7 + level as u64, p);
        let mut r = SplitMix64(11);
        let b = 5;
        let x: Vec<f64> = (0..b * c * 1024).map(|_| 2.0 * r.uniform() - 1.0).collect();
        let labels: Vec<usize> = (0..b).map(|i| (i * 3) % 10).collect();
        let run = |conv: ConvPath| {
            let mut prims = Primitives::default();
            prims.conv = conv;
            let opts = ModelOptions { prims, ..Default::default() };
            let model = HybridNet::from_state(level, &sd, &device, p, &opts).unwrap();
            let xt = Tensor::<4>::from_data(TensorData::new(x.clone(), [b, c, 32, 32]), (&device, p.dtype()));
            let logits = model.forward(xt);
            let h = host(&logits);
            let (_, _, g) = backward_cross_entropy(logits, &labels, &device, p);
            (h, model.grads_state(&g))
        };
        let (la, ga) = run(ConvPath::Collapsed);
        let (lb, gb) = run(ConvPath::Burn);
        let e = rel(&la, &lb);
        if e > 1e-13 {
            failures.push(format!("level {level}, C = {c}: logits ‖Δ‖₂/‖z‖₂ = {e:.2e}"));
        }
        for (k, want) in &gb {
            let e = rel(&ga[k].re, &want.re);
            if e > 1e-12 {
                failures.push(format!("level {level}, C = {c}: grad {k} ‖Δ‖₂/‖g‖₂ = {e:.2e}"));
            }
        }
    }
    assert!(failures.is_empty(), "collapsed ≠ layered:\n{}", failures.join("\n"));
}

/// The training step's levels 0 and 1 (`loss_and_grads`: the affine map and its loss gradient in
/// closed form on the host, `qcreep_backends::hostaffine`) against one backward of the device's
/// `forward_collapsed` through Burn's autodiff: loss, logits and every parameter's gradient
/// (imaginary parts too at level 1 in complex mode), float64, relative 2-norm error, one and
/// three input channels. Real parameters take the whole step on the host
/// (`hostaffine::HostModel`, level 1's derived kernels by `hostquanv`); complex ones keep the
/// derived kernels on the device. Both sum the same products in other orders, so they agree to
/// rounding.
#[test]
fn the_host_affine_step_equals_autodiff_of_the_collapsed_map() {
    let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
    let p = Precision::F64;
    let mut failures = Vec::new();
    let mut cases = 0;
    for (level, c, dtype) in [(0u8, 1usize, ParamDtype::Real), (0, 3, ParamDtype::Real), (1, 1, ParamDtype::Real), (1, 3, ParamDtype::Real), (1, 3, ParamDtype::Complex)] {
        let sd = init_params(level, c, dtype, Init::Torch, 21 + level as u64, p);
        let mut r = SplitMix64(5);
        let b = 6;
        let x: Vec<f64> = (0..b * c * 1024).map(|_| 2.0 * r.uniform() - 1.0).collect();
        let labels: Vec<usize> = (0..b).map(|i| (i * 7) % 10).collect();
        let model = HybridNet::from_state(level, &sd, &device, p, &ModelOptions::default()).unwrap();
        let xt = || Tensor::<4>::from_data(TensorData::new(x.clone(), [b, c, 32, 32]), (&device, p.dtype()));
        let (loss_h, logits_h, gh) = model.loss_and_grads(xt(), &labels, p);
        let (loss_d, logits_d, g) = backward_cross_entropy(model.forward(xt()), &labels, &device, p);
        let gd = model.grads_state(&g);
        let tag = format!("level {level}, C = {c}, {dtype:?}");
        if (loss_h - loss_d).abs() > 1e-13 * loss_d.abs() {
            failures.push(format!("{tag}: loss {loss_h} against {loss_d}"));
        }
        let e = rel(&logits_h, &logits_d);
        if e > 1e-13 {
            failures.push(format!("{tag}: logits ‖Δ‖₂/‖z‖₂ = {e:.2e}"));
        }
        assert_eq!(gh.keys().collect::<Vec<_>>(), gd.keys().collect::<Vec<_>>(), "{tag}: the same parameters");
        for (k, want) in &gd {
            let got = &gh[k];
            assert_eq!(got.shape, want.shape, "{tag}: {k}");
            let mut parts = vec![("re", &got.re, &want.re)];
            if let (Some(a), Some(w)) = (&got.im, &want.im) {
                parts.push(("im", a, w));
            }
            for (part, a, w) in parts {
                cases += 1;
                // The bias of a quanv layer has an imaginary part the model ignores: both zero.
                let e = if w.iter().all(|v| *v == 0.0) { a.iter().fold(0.0f64, |m, v| m.max(v.abs())) } else { rel(a, w) };
                if e > 1e-12 {
                    failures.push(format!("{tag}: grad {k} ({part}) ‖Δ‖₂/‖g‖₂ = {e:.2e}"));
                }
            }
        }
    }
    assert!(cases >= 30, "{cases} gradients compared");
    assert!(failures.is_empty(), "host affine step ≠ autodiff of the collapsed map:\n{}", failures.join("\n"));
}

/// FlippedQuanv3x3's derived kernel on the host (`hostquanv::DerivedKernels`, faer's Hermitian
/// eigendecomposition and a closed-form Daleckii–Krein adjoint) against the device's
/// `FlippedQuanv3x3::kernel` (the `--expm eigh` primitive, Burn's autodiff) in float64: the
/// kernels, and `θ̄` for a random cotangent `K̄`, relative 2-norm error, both layers of a level-1
/// model at one and three input channels. The two compute the same exponential by the same kind
/// of factorisation, so they agree to rounding (2026-12-22: at most 2.5e-16 for the kernels and
/// 3.7e-16 for θ̄).
#[test]
fn the_host_derived_kernel_and_its_adjoint_match_autodiff() {
    use qcreep_backends::hostquanv::DerivedKernels;
    use qcreep_backends::model::Feature;
    let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
    let p = Precision::F64;
    let mut failures = Vec::new();
    let mut compared = 0;
    for c in [1usize, 3] {
        let sd = init_params(1, c, ParamDtype::Real, Init::Torch, 40 + c as u64, p);
        let model = HybridNet::from_state(1, &sd, &device, p, &ModelOptions::default()).unwrap();
        for (l, f) in [&model.layer0, &model.layer1].into_iter().enumerate() {
            let Feature::Quanv(q) = f else { panic!("level 1 has quanv layers") };
            let [co, ci, _] = q.theta_re.dims();
            let k = q.kernel();
            let mut r = SplitMix64(9 + l as u64);
            let kbar: Vec<f64> = (0..co * ci * 9).map(|_| 2.0 * r.uniform() - 1.0).collect();
            let kb = Tensor::<4>::from_data(TensorData::new(kbar.clone(), [co, ci, 3, 3]), (&device, p.dtype()));
            let g = (k.clone() * kb).sum().backward();
            let want_grad = host(&q.theta_re.grad(&g).unwrap());
            let dk = DerivedKernels::new(&host(&q.theta_re.val()), co, ci);
            let (ek, eg) = (rel(&dk.kernel, &host(&k)), rel(&dk.adjoint(&kbar), &want_grad));
            compared += 1;
            if ek > 1e-13 || eg > 1e-12 {
                failures.push(format!("C = {c}, layers.{l}: kernel ‖Δ‖₂/‖K‖₂ = {ek:.2e}, θ̄ ‖Δ‖₂/‖θ̄‖₂ = {eg:.2e}"));
            }
        }
    }
    assert_eq!(compared, 4);
    assert!(failures.is_empty(), "host derived kernel ≠ device:\n{}", failures.join("\n"));
}
