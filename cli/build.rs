//! Records the git revision of the sources the binary is built from (`git describe --always`,
//! `-dirty` for a changed tree), so reports name the code that ran rather than the state of whatever working tree
//! the binary happens to run in (a study's cells on a cluster, a tree edited during a long run).
use std::process::Command;

/// `git describe --always --abbrev=12`, with `-dirty` when tracked files differ from HEAD. Not
/// `describe --dirty`: that refreshes the index and writes it back (whatever GIT_OPTIONAL_LOCKS
/// says), and a `.git/index` newer than this script's run makes the next build (the README's main
/// job after its tests) rerun the script and relink the binary (`.ci/check-fresh`). `status` with
/// GIT_OPTIONAL_LOCKS=0 only reads.
fn revision() -> Option<String> {
    let git = |args: &[&str]| -> Option<String> {
        let o = Command::new("git").env("GIT_OPTIONAL_LOCKS", "0").args(args).output().ok().filter(|o| o.status.success())?;
        String::from_utf8(o.stdout).ok().map(|s| s.trim().to_string())
    };
    let rev = git(&["describe", "--always", "--abbrev=12"]).filter(|s| !s.is_empty())?;
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    Some(if dirty { format!("{rev}-dirty") } else { rev })
}

fn main() {
    let rev = revision().unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=QCREEP_BUILD_REVISION={rev}");
    // Rerun when the commit, the index or any source of the workspace changes.
    for p in ["../.git/HEAD", "../.git/index", "../Cargo.toml", "../params/src", "../backends/src", "../data/src", "../train/src", "../reference/src", "../conformance/src", "../reports/src", "../reports/paper", "../bench/src", "src"] {
        println!("cargo:rerun-if-changed={p}");
    }
}
