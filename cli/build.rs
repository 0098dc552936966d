//! Records the git revision of the sources the binary is built from (`git describe --always
//! --dirty`), so reports name the code that ran rather than the state of whatever working tree
//! the binary happens to run in (a study's cells on a cluster, a tree edited during a long run).
use std::process::Command;

fn main() {
    // GIT_OPTIONAL_LOCKS=0: `describe --dirty` refreshes the index and would write it back; a
    // written `.git/index` is newer than this script's run, so the next build (the README's main
    // job after its tests) would rerun the script and relink the binary (`.ci/check-fresh`).
    let rev = Command::new("git")
        .env("GIT_OPTIONAL_LOCKS", "0")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=QCREEP_BUILD_REVISION={rev}");
    // Rerun when the commit, the index or any source of the workspace changes.
    for p in ["../.git/HEAD", "../.git/index", "../Cargo.toml", "../params/src", "../backends/src", "../data/src", "../train/src", "../reference/src", "../conformance/src", "../reports/src", "../reports/paper", "../bench/src", "src"] {
        println!("cargo:rerun-if-changed={p}");
    }
}
