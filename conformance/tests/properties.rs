//! Property tests: the cheap checks of the catalogue over random seeds (proptest), on every
//! compiled device and both dtypes. The same check functions as the gate, so each check is
//! written once.
use proptest::prelude::*;
use qcreep_backends::{DeviceName, Precision};
use qcreep_conformance::checks::{Ctx, catalogue};

fn devices() -> Vec<(DeviceName, burn::tensor::Device)> {
    DeviceName::compiled_all()
        .into_iter()
        .map(|d| (d, d.probe().unwrap_or_else(|e| panic!("device {} is compiled in but absent: {e}", d.as_str()))))
        .collect()
}

fn check_all(seed: u64, families: &[&str]) -> Result<(), TestCaseError> {
    let mut failures = Vec::new();
    for (name, device) in devices() {
        for p in [Precision::F32, Precision::F64] {
            let ctx = Ctx { device_name: name, device: device.clone(), precision: p, cases: 1, seed };
            for c in catalogue().into_iter().filter(|c| families.contains(&c.family) && !c.name.contains("init_norm") && !c.name.contains("accuracy_goal")) {
                match (c.run)(&ctx) {
                    Ok(m) if m.tol.passes(m.abs, m.rel) => {}
                    Ok(m) => failures.push(format!("{} {}:{} seed {seed}: abs {:.2e} rel {:.2e} > tol ({:.1e}, {:.1e}): {}", c.name, name.as_str(), p.name(), m.abs, m.rel, m.tol.rel, m.tol.abs, m.detail)),
                    Err(e) => failures.push(format!("{} {}:{} seed {seed}: error {e}", c.name, name.as_str(), p.name())),
                }
            }
        }
    }
    prop_assert!(failures.is_empty(), "{}", failures.join("\n"));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn pauli_and_hermiticity_hold_for_random_parameters(seed in any::<u64>()) {
        check_all(seed, &["pauli", "hermiticity"])?;
    }

    #[test]
    fn matrix_exponential_matches_reference_and_invariants(seed in any::<u64>()) {
        check_all(seed, &["expm"])?;
    }

    #[test]
    fn kernel_weight_correspondence_holds(seed in any::<u64>()) {
        check_all(seed, &["kernel"])?;
    }
}

#[test]
fn relative_errors_of_huge_values_are_finite() {
    use qcreep_conformance::bridge::err_r;
    // ~1e189, as the logits of a drifted PyTorch-mode level-2 model: the plain 2-norm's squares
    // overflow to inf and inf/inf is NaN.
    let b = vec![3e189, -1e189, 2e188];
    let a: Vec<f64> = b.iter().map(|x| x * (1.0 + 1e-9)).collect();
    let (abs, rel) = err_r(&a, &b);
    assert!(abs.is_finite() && rel.is_finite(), "abs {abs}, rel {rel}");
    assert!((rel - 1e-9).abs() < 1e-12, "2-norm relative error is 1e-9, found {rel}");
    let (_, rel) = err_r(&[1e-200, 0.0], &[2e-200, 0.0]);
    assert!((rel - 0.5).abs() < 1e-12, "tiny values do not underflow: {rel}");
}
