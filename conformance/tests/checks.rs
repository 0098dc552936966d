//! The conformance gate as ordinary tests: each check of the catalogue is one test, run on every
//! compiled device (flex, ndarray, wgpu; `--features wgpu-fusion`: flex, ndarray, wgpu-fusion) in
//! f32 and f64 against the float64 reference, every failure of its rows collected before it fails. One more test requires every compiled device
//! to be present — CI must have the devices it claims to gate — and one that the catalogue
//! covers every family.
//!
//! `cargo test -p qcreep-conformance --test checks -- forward.level2` runs the checks whose name
//! contains `forward.level2` (`--exact` for that one alone), `-- --list` lists them; libtest's
//! usual flags apply (`--test-threads`, `--skip`, `--nocapture`).
use libtest_mimic::{Arguments, Failed, Trial};
use qcreep_backends::{DeviceName, Precision};
use qcreep_conformance::checks::catalogue;
use qcreep_conformance::gate::{CheckFilter, GateConfig, run};

/// Two cases: whole-model checks then cover one and three input channels.
const CASES: usize = 2;
/// The cases' seed (the same as `qcreep conform`'s default).
const SEED: u64 = 1701;

fn one_check(name: &'static str) -> Result<(), Failed> {
    let cfg = GateConfig { devices: DeviceName::compiled_all(), dtypes: vec![Precision::F32, Precision::F64], cases: CASES, seed: SEED, filter: Some(CheckFilter::Exact(name.into())) };
    let report = run(&cfg, |r, _, _| {
        eprintln!("{} {} {} {} rel {:.2e} abs {:.2e} margin {}", if r.passed { "pass" } else { "FAIL" }, r.check, r.device, r.dtype, r.max_rel_err, r.max_abs_err, r.margin.map(|m| format!("{m:.1}×")).unwrap_or_else(|| "∞".into()))
    });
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

fn devices_present() -> Result<(), Failed> {
    let missing: Vec<String> = DeviceName::compiled_all().into_iter().filter_map(|d| d.probe().err().map(|e| format!("{}: {e}", d.as_str()))).collect();
    if missing.is_empty() { Ok(()) } else { Err(format!("devices compiled in but absent:\n{}", missing.join("\n")).into()) }
}

fn every_family_has_checks() -> Result<(), Failed> {
    let families: std::collections::BTreeSet<&str> = catalogue().iter().map(|c| c.family).collect();
    let absent: Vec<&str> = ["pauli", "hermiticity", "expm", "kernel", "readout", "forward", "grad"].into_iter().filter(|f| !families.contains(f)).collect();
    if absent.is_empty() { Ok(()) } else { Err(format!("families without a check: {absent:?}").into()) }
}

fn main() {
    let args = Arguments::from_args();
    let mut trials = vec![Trial::test("devices.present", devices_present), Trial::test("catalogue.families", every_family_has_checks)];
    let names: Vec<&'static str> = catalogue().iter().map(|c| c.name).collect();
    let distinct: std::collections::BTreeSet<&str> = names.iter().copied().collect();
    assert_eq!(distinct.len(), names.len(), "check names are unique");
    trials.extend(names.into_iter().map(|name| Trial::test(name, move || one_check(name)).with_kind(name.split('.').next().unwrap_or(""))));
    libtest_mimic::run(&args, trials).exit();
}
