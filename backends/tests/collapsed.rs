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

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    d / b.iter().map(|y| y * y).sum::<f64>().sqrt().max(f64::MIN_POSITIVE)
}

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
