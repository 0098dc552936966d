//! The conformance gate over every compiled device (flex, ndarray, wgpu) and both dtypes, every
//! check of the catalogue. A device that is compiled in but absent fails this test loudly: CI
//! must have the devices it claims to gate.
use qcreep_backends::{DeviceName, Precision};
use qcreep_conformance::gate::{GateConfig, run};

#[test]
fn every_check_passes_on_every_device_and_dtype() {
    let cfg = GateConfig {
        devices: DeviceName::compiled_all(),
        dtypes: vec![Precision::F32, Precision::F64],
        // Two cases: whole-model checks then cover one and three input channels.
        cases: 2,
        seed: 1701,
        filter: std::env::var("QCREEP_CONFORM_FILTER").ok(),
    };
    let report = run(&cfg, |r, i, n| {
        eprintln!("[{i}/{n}] {} {} {} {} rel {:.2e} abs {:.2e}", if r.passed { "pass" } else { "FAIL" }, r.check, r.device, r.dtype, r.max_rel_err, r.max_abs_err)
    });
    assert!(report.missing_devices.is_empty(), "devices compiled in but absent: {:#?}", report.missing_devices);
    let failures: Vec<String> = report
        .results
        .iter()
        .filter(|r| !r.passed)
        .map(|r| format!("{} on {}:{}: abs {:.3e} rel {:.3e} vs tol rel {:.1e} abs {:.1e} — {}", r.check, r.device, r.dtype, r.max_abs_err, r.max_rel_err, r.tolerance.rel, r.tolerance.abs, r.detail))
        .collect();
    assert!(failures.is_empty(), "{} of {} results failed:\n{}", failures.len(), report.results.len(), failures.join("\n"));
    let families: std::collections::BTreeSet<&str> = report.results.iter().map(|r| r.family.as_str()).collect();
    if cfg.filter.is_none() {
        for f in ["pauli", "hermiticity", "expm", "kernel", "readout", "forward", "grad"] {
            assert!(families.contains(f), "family {f} ran");
        }
    }
}
