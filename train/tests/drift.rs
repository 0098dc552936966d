//! The study's drift measures (`qcreep_train::drift`) on models whose answers are known:
//! real parameters are Hermitian, unitary and norm-preserving to rounding; complex parameters
//! give `‖G − G†‖_F = 2·√N·‖Im θ‖₂` exactly (Pauli orthogonality) and visibly non-unitary
//! exponentials and states; level 0 has none of the three.
use qcreep_backends::PrecisionExt;
use burn::tensor::{Tensor, TensorData};
use qcreep_backends::Precision;
use qcreep_backends::device::DeviceName;
use qcreep_train::drift::{drift, hermiticity_closed_form};
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_params::rng::SplitMix64;
use qcreep_train::{Init, ParamDtype, init_params};

#[test]
fn drift_is_zero_for_real_parameters_and_matches_the_closed_form_for_complex_ones() {
    let device = DeviceName::parse("flex").unwrap().device().unwrap();
    let p = Precision::F64;
    let b = 3;
    let mut r = SplitMix64(5);
    let x: Vec<f64> = (0..b * 1024).map(|_| r.uniform()).collect();
    let images = || Tensor::<4>::from_data(TensorData::new(x.clone(), [b, 1, 32, 32]), (&device, p.dtype()));
    let mut failures = Vec::new();

    let sd = init_params(0, 1, ParamDtype::Real, Init::Torch, 1, p);
    let d = drift(&HybridNet::from_state(0, &sd, &device, p, &ModelOptions::default()).unwrap(), images());
    if d.psi_norm.is_some() || d.unitarity.is_some() || d.hermiticity.is_some() {
        failures.push(format!("level 0 has no quantum layer, found {d:?}"));
    }

    let real = init_params(2, 1, ParamDtype::Real, Init::Torch, 2, p);
    let d = drift(&HybridNet::from_state(2, &real, &device, p, &ModelOptions::default()).unwrap(), images());
    // Unitarity of exp(iG) for Hermitian G through the eigh primitive: ~N·u in Frobenius norm.
    if d.hermiticity != Some(0.0) || d.unitarity.is_none_or(|u| u > 1e-12) || d.psi_norm.is_none_or(|v| v > 1e-12) {
        failures.push(format!("real level-2 parameters: {d:?}, expected 0, ≤ 1e-12, ≤ 1e-12"));
    }

    let mut cplx = init_params(2, 1, ParamDtype::Complex, Init::Torch, 3, p);
    let mut r = SplitMix64(9);
    for (k, a) in cplx.iter_mut() {
        if let Some(im) = a.im.as_mut() {
            let scale = if k == "layers.3.params" { 1e-3 } else { 0.05 };
            im.iter_mut().for_each(|v| *v = scale * (2.0 * r.uniform() - 1.0));
        }
    }
    let d = drift(&HybridNet::from_state(2, &cplx, &device, p, &ModelOptions::default()).unwrap(), images());
    let want = ["layers.0.weight", "layers.1.weight", "layers.3.params"]
        .iter()
        .map(|k| hermiticity_closed_form(cplx[*k].im.as_ref().unwrap(), if *k == "layers.3.params" { 7 } else { 2 }))
        .fold(0.0, f64::max);
    match d.hermiticity {
        Some(h) if ((h - want) / want).abs() < 1e-12 => {}
        h => failures.push(format!("‖G − G†‖_F = {h:?}, the closed form 2·√N·‖Im θ‖₂ gives {want} (relative 1e-12)")),
    }
    if d.unitarity.is_none_or(|u| u < 1e-3) || d.psi_norm.is_none_or(|v| v < 1e-6) {
        failures.push(format!("complex parameters must drift visibly: {d:?}"));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
