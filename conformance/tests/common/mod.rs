//! One check of the catalogue as one test: run on the given devices in f32 and f64, every failing
//! row collected (and a device compiled in but absent, and a missing row) before it fails. Shared
//! by `checks.rs` (every compiled device) and `fused.rs` (`wgpu-fusion` alone).
use libtest_mimic::Failed;
use qcreep_backends::{DeviceName, Precision};
use qcreep_conformance::gate::{CheckFilter, GateConfig, run};
use std::time::Instant;

/// Two cases: whole-model checks then cover one and three input channels.
pub const CASES: usize = 2;
/// The cases' seed (the same as `qcreep conform`'s default).
pub const SEED: u64 = 1701;

/// Runs the check named `name` on `devices` in both dtypes; prints one line per row and the
/// check's wall time (printed, never asserted: speed is for benchmarks).
pub fn one_check(name: &str, devices: Vec<DeviceName>) -> Result<(), Failed> {
    let cfg = GateConfig { devices, dtypes: vec![Precision::F32, Precision::F64], cases: CASES, seed: SEED, filter: Some(CheckFilter::Exact(name.into())) };
    let start = Instant::now();
    let report = run(&cfg, |r, _, _| {
        eprintln!("{} {} {} {} rel {:.2e} abs {:.2e} margin {}", if r.passed { "pass" } else { "FAIL" }, r.check, r.device, r.dtype, r.max_rel_err, r.max_abs_err, r.margin.map(|m| format!("{m:.1}×")).unwrap_or_else(|| "∞".into()))
    });
    eprintln!("time {name} {:.1} s", start.elapsed().as_secs_f64());
    let mut failures: Vec<String> = report.missing_devices.iter().map(|m| format!("device {} is compiled in but absent: {}", m.device, m.reason)).collect();
    failures.extend(report.results.iter().filter(|r| !r.passed).map(|r| {
        format!("{} on {}:{}: abs {:.3e} rel {:.3e} vs tol rel {:.1e} abs {:.1e} — {}", r.check, r.device, r.dtype, r.max_abs_err, r.max_rel_err, r.tolerance.rel, r.tolerance.abs, r.detail)
    }));
    let expected = (cfg.devices.len() - report.missing_devices.len()) * cfg.dtypes.len();
    if report.results.len() != expected {
        failures.push(format!("{} rows, expected one per present device × dtype ({expected})", report.results.len()));
    }
    if failures.is_empty() { Ok(()) } else { Err(format!("{} of {} rows failed:\n{}", failures.len(), report.results.len(), failures.join("\n")).into()) }
}

/// Fails naming every device of `devices` that cannot run here.
pub fn devices_present(devices: Vec<DeviceName>) -> Result<(), Failed> {
    let missing: Vec<String> = devices.into_iter().filter_map(|d| d.probe().err().map(|e| format!("{}: {e}", d.as_str()))).collect();
    if missing.is_empty() { Ok(()) } else { Err(format!("devices compiled in but absent:\n{}", missing.join("\n")).into()) }
}

/// The families every gate must cover.
pub const FAMILIES: [&str; 7] = ["pauli", "hermiticity", "expm", "kernel", "readout", "forward", "grad"];
