//! The gate on `wgpu-fusion` (wgpu with Burn's kernel fusion and autotune, the build of the cargo
//! feature `wgpu-fusion`): each check of the catalogue one test, run on that device alone in f32
//! and f64 against the float64 reference (flex and ndarray are the same code in either build and
//! are gated by `checks.rs` in the plain one).
//!
//! On lavapipe the fused device spends minutes compiling shaders and autotuning before the Mesa
//! shader cache is warm (docs/testing.md: CI's list 754 s cold, 187 s warm), so CI runs the checks
//! of [`IN_CI`] — every family, the forward pass and the gradient at every level — and every other
//! check is an *ignored* test, listed as such in the output, never silently absent:
//!
//! ```sh
//! cargo test -p qcreep-conformance --features wgpu-fusion --test fused                      # CI's part
//! cargo test -p qcreep-conformance --features wgpu-fusion --test fused -- --include-ignored  # all of it
//! ```
//!
//! Each check prints its wall time (`time NAME S s`); docs/testing.md has the times that sized
//! the list and the command that measured them.
mod common;

use common::{FAMILIES, devices_present, one_check};
use libtest_mimic::{Arguments, Failed, Trial};
use qcreep_backends::DeviceName;
use qcreep_conformance::checks::catalogue;
use std::collections::BTreeSet;

/// The checks CI runs on `wgpu-fusion`: at least one of every family, and the forward pass and the
/// gradient at each level, chosen by the measured times of docs/testing.md so that the cold
/// `.ci/run` stays under 70 minutes.
const IN_CI: &[&str] = &[
    "pauli.generator.butterfly",
    "hermiticity.generator.real",
    "hermiticity.data_hamiltonian",
    "expm.reference.random",
    "kernel.invariants",
    "readout.sum",
    "forward.level0",
    "forward.level1",
    "forward.level2",
    // Levels 0 and 1 compute their gradient on the host in closed form (the collapsed affine
    // map); Burn's autodiff through the device at those levels is `grad.level*.single_pass` and
    // `grad.level*.layered`, ignored here: ~300 s cold each (docs/testing.md).
    "grad.level0",
    "grad.level1",
    "grad.level2",
    "nonnormal.forward.level2",
];

/// `IN_CI` names checks of the catalogue only, and covers every family the catalogue has (and at
/// least those every gate must cover).
fn ci_list_is_sound() -> Result<(), Failed> {
    let catalogue = catalogue();
    let names: BTreeSet<&str> = catalogue.iter().map(|c| c.name).collect();
    let mut problems: Vec<String> = IN_CI.iter().filter(|n| !names.contains(*n)).map(|n| format!("`{n}` is in IN_CI but not in the catalogue")).collect();
    let covered: BTreeSet<&str> = catalogue.iter().filter(|c| IN_CI.contains(&c.name)).map(|c| c.family).collect();
    let families: BTreeSet<&str> = catalogue.iter().map(|c| c.family).chain(FAMILIES).collect();
    problems.extend(families.iter().filter(|f| !covered.contains(*f)).map(|f| format!("no check of family `{f}` in IN_CI")));
    if problems.is_empty() { Ok(()) } else { Err(problems.join("\n").into()) }
}

fn main() {
    let mut args = Arguments::from_args();
    // One check at a time unless asked otherwise: with two test threads the fused device ran no
    // faster (1.07 cores busy either way: lavapipe, compilation and autotuning serialise) and each
    // check's printed time was the other's wait (the first check, 4 s alone, took 145 s).
    args.test_threads.get_or_insert(1);
    let fused = || vec![DeviceName::WgpuFusion];
    let mut trials = vec![Trial::test("devices.present", move || devices_present(fused())), Trial::test("ci_list.sound", ci_list_is_sound)];
    trials.extend(catalogue().iter().map(|c| {
        let name = c.name;
        Trial::test(name, move || one_check(name, fused())).with_kind(c.family).with_ignored_flag(!IN_CI.contains(&name))
    }));
    libtest_mimic::run(&args, trials).exit();
}
