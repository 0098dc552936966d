//! The training path of level 2 (`HybridNet::loss_and_grads`, two backward passes) with each
//! eigh embedding — `eigh` (the re-upload loop and its adjoint on the host, `hostdru`) and
//! `eigh-tensor` (the loop in device tensors, the Daleckii–Krein adjoint deferred) — against one
//! backward through `HybridNet::forward` (the zero-valued term differentiated by autodiff), on
//! the same parameters and images: loss, logits and every parameter's gradient, float64, relative
//! 2-norm error. All are also compared to the float64 reference by the conformance rows
//! `grad.level2*`. The host loop's factors come from the batched eigensolver (a full group) and
//! the one-at-a-time one (the rest), `forward`'s from the one-at-a-time one: two solvers agree.
use qcreep_backends::PrecisionExt;
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::Precision;
use qcreep_backends::device::DeviceName;
use qcreep_backends::layers::{ConvPath, Embedding, Expm, Primitives};
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_params::rng::SplitMix64;
use qcreep_backends::loss::backward_cross_entropy;
use qcreep_params::init::{Init, ParamDtype, init_params};

mod common;
use common::rel;

#[test]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(e <= bound)`: a NaN fails
fn deferred_adjoint_equals_one_backward_through_the_embedding() {
    let device = DeviceName::parse("flex").unwrap().device().unwrap().autodiff();
    let p = Precision::F64;
    let mut failures = Vec::new();
    // (channels, parameter dtype, convolution path, drift): the drift is the standard deviation
    // of the imaginary parts given to the DRU parameters `ω` (0: the Hermitian generators of the
    // initialisation). 3e-3 is the size training reaches within a few steps (the general
    // eigendecomposition by Newton refinement); 0.1, generators far from normal (faer's general
    // solver: the refinement declines for all ten; gradients ~1e24): both through the general
    // path's deferred adjoint with `V⁻¹`.
    let cases = [
        (1usize, ParamDtype::Real, ConvPath::Collapsed, 0.0),
        (3, ParamDtype::Complex, ConvPath::Collapsed, 0.0),
        (1, ParamDtype::Real, ConvPath::Burn, 0.0),
        (1, ParamDtype::Complex, ConvPath::Collapsed, 3e-3),
        (1, ParamDtype::Complex, ConvPath::Collapsed, 0.1),
    ];
    for (embedding, (c, dtype, conv, drift)) in [Embedding::Eigh, Embedding::EighTensor].into_iter().flat_map(|e| cases.map(|k| (e, k))) {
        let mut sd = init_params(2, c, dtype, Init::Torch, 5 + c as u64, p);
        if drift > 0.0 {
            let mut r = SplitMix64(29);
            let im = sd.get_mut("layers.3.params").and_then(|a| a.im.as_mut()).expect("complex DRU parameters");
            im.iter_mut().for_each(|v| *v = drift * r.normal());
        }
        let mut r = SplitMix64(13);
        // 19 samples: a full group of 16 (the batched eigensolver, its two halves' recurrences
        // interleaved; the grouped loop) and a partial one of 3 (decomposed one at a time).
        let b = 19;
        let x: Vec<f64> = (0..b * c * 1024).map(|_| 2.0 * r.uniform() - 1.0).collect();
        let labels: Vec<usize> = (0..b).map(|i| (i * 7 + 1) % 10).collect();
        let mut prims = Primitives::new(embedding, Expm::Eigh, ConvPath::Collapsed);
        prims.conv = conv;
        let opts = ModelOptions { prims, ..Default::default() };
        let model = HybridNet::from_state(2, &sd, &device, p, &opts).unwrap();
        let xt = || Tensor::<4>::from_data(TensorData::new(x.clone(), [b, c, 32, 32]), (&device, p.dtype()));
        let (la, ha, ga) = model.loss_and_grads(xt(), &labels, p);
        let (lb, hb, g) = backward_cross_entropy(model.forward(xt()), &labels, &device, p);
        let gb = model.grads_state(&g);
        let what = format!("{embedding}, C = {c}, {dtype:?}, {conv:?}, drift {drift}");
        // Written as `!(error ≤ bound)` so that a NaN fails.
        if !((la - lb).abs() <= 1e-13 * lb.abs() && rel(&ha, &hb) <= 1e-13) {
            failures.push(format!("{what}: loss {la} vs {lb}, logits ‖Δ‖₂/‖z‖₂ = {:.2e}", rel(&ha, &hb)));
        }
        for (k, want) in &gb {
            let e = rel(&ga[k].re, &want.re);
            // Every gradient is non-zero here, so a missing contribution (a pass left out) shows.
            if !(e <= 1e-11) || want.re.iter().all(|v| *v == 0.0) {
                failures.push(format!("{what}: grad {k} ‖Δ‖₂/‖g‖₂ = {e:.2e}"));
            }
            if let (Some(gi), Some(wi)) = (&ga[k].im, &want.im) {
                let e = rel(gi, wi);
                if !(e <= 1e-11) && !k.ends_with("bias") {
                    failures.push(format!("{what}: grad Im {k} ‖Δ‖₂/‖g‖₂ = {e:.2e}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "deferred ≠ single backward:\n{}", failures.join("\n"));
}

/// The test pass's forward (`HybridNet::frozen`: the Chebyshev expansion on each data
/// Hamiltonian's tridiagonal form, `hostcheb`) against the training step's forward loop
/// (`ForwardPath::Eigh`: the batched eigendecomposition, `hostdru`) on the same parameters and
/// images: the final states, float64, relative 2-norm error, one and three input channels, 20
/// samples (a full group of the batched reduction and a partial one). Both apply the same
/// `U_i e^{isH}` ten times; they differ by rounding (and the series' truncation, below 1e-17).
#[test]
fn the_chebyshev_forward_equals_the_eigendecomposition_loop() {
    use qcreep_backends::device::host;
    use qcreep_backends::model::ForwardPath;
    let device = DeviceName::parse("flex").unwrap().device().unwrap();
    let p = Precision::F64;
    let mut failures = Vec::new();
    for c in [1usize, 3] {
        let sd = init_params(2, c, ParamDtype::Real, Init::Torch, 60 + c as u64, p);
        let model = HybridNet::from_state(2, &sd, &device, p, &ModelOptions::default()).unwrap();
        let b = 20;
        let mut r = SplitMix64(8);
        let x: Vec<f64> = (0..b * c * 1024).map(|_| r.uniform()).collect();
        let xt = || Tensor::<4>::from_data(TensorData::new(x.clone(), [b, c, 32, 32]), (&device, p.dtype()));
        let states = |path| {
            let f = model.frozen_with(path).unwrap();
            let psi = model.states_frozen(&f, xt()).unwrap();
            [host(&psi.re), host(&psi.im)].concat()
        };
        let (cheb, eigh) = (states(ForwardPath::Chebyshev), states(ForwardPath::Eigh));
        let e = rel(&cheb, &eigh);
        eprintln!("C = {c}: ‖ψ_cheb − ψ_eigh‖₂/‖ψ‖₂ = {e:.2e}");
        if !(e <= 1e-12) {
            failures.push(format!("C = {c}: ‖Δψ‖₂/‖ψ‖₂ = {e:.2e}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
