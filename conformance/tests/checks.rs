//! The conformance gate as ordinary tests: each check of the catalogue is one test, run on every
//! compiled device (flex, ndarray, wgpu; `--features wgpu-fusion`: flex, ndarray, wgpu-fusion) in
//! f32 and f64 against the float64 reference, every failure of its rows collected before it fails. One more test requires every compiled device
//! to be present — CI must have the devices it claims to gate — and one that the catalogue
//! covers every family.
//!
//! `cargo test -p qcreep-conformance --test checks -- forward.level2` runs the checks whose name
//! contains `forward.level2` (`--exact` for that one alone), `-- --list` lists them; libtest's
//! usual flags apply (`--test-threads`, `--skip`, `--nocapture`).
mod common;

use common::{FAMILIES, devices_present, one_check};
use libtest_mimic::{Arguments, Failed, Trial};
use qcreep_backends::DeviceName;
use qcreep_conformance::checks::catalogue;

fn every_family_has_checks() -> Result<(), Failed> {
    let families: std::collections::BTreeSet<&str> = catalogue().iter().map(|c| c.family).collect();
    let absent: Vec<&str> = FAMILIES.into_iter().filter(|f| !families.contains(f)).collect();
    if absent.is_empty() { Ok(()) } else { Err(format!("families without a check: {absent:?}").into()) }
}

fn main() {
    let args = Arguments::from_args();
    let mut trials = vec![Trial::test("devices.present", || devices_present(DeviceName::compiled_all())), Trial::test("catalogue.families", every_family_has_checks)];
    let names: Vec<&'static str> = catalogue().iter().map(|c| c.name).collect();
    let distinct: std::collections::BTreeSet<&str> = names.iter().copied().collect();
    assert_eq!(distinct.len(), names.len(), "check names are unique");
    trials.extend(names.into_iter().map(|name| Trial::test(name, move || one_check(name, DeviceName::compiled_all())).with_kind(name.split('.').next().unwrap_or(""))));
    libtest_mimic::run(&args, trials).exit();
}
