//! The README's two commands share one build (issue 10): the feature set of every package in the
//! plain binary build (`cargo build -p qcreep`, normal + build edges) equals its feature set in
//! the test build of the whole workspace (`cargo test --workspace`, dev edges too). Where they
//! differ, the second command recompiles that package and everything above it (Burn, wgpu).
use std::collections::BTreeSet;
use std::process::Command;

/// Every `package version|features` that `cargo tree` lists with the given edges and selection (a
/// package built for the host and for the target can appear with two feature sets).
fn features(args: &[&str]) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    let o = Command::new(cargo)
        .args(["tree", "--offline", "--locked", "--manifest-path", manifest, "--prefix", "none", "-f", "{p}|{f}"])
        .args(args)
        .output()
        .expect("cargo tree runs");
    assert!(o.status.success(), "cargo tree {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|line| {
            let (p, f) = line.trim_end_matches(" (*)").split_once('|')?;
            // Workspace members carry their path; keep name and version.
            Some(format!("{}|{f}", p.split(" (").next().unwrap_or(p)))
        })
        .collect()
}

#[test]
fn binary_build_and_workspace_tests_resolve_the_same_features() {
    let bin = features(&["-p", "qcreep", "-e", "normal,build"]);
    let tests = features(&["--workspace", "-e", "normal,build,dev"]);
    assert!(bin.iter().any(|k| k.starts_with("burn-flex ")), "burn-flex is in the binary's tree: {:?}", bin.iter().take(5).collect::<Vec<_>>());
    // Each (package, features) of the binary build must be an artifact the test build makes too.
    let differ: Vec<String> = bin
        .difference(&tests)
        .map(|pf| {
            let p = pf.split('|').next().unwrap_or(pf);
            let theirs: Vec<&String> = tests.iter().filter(|t| t.split('|').next() == Some(p)).collect();
            format!("{pf} (test build: {theirs:?})")
        })
        .collect();
    assert!(differ.is_empty(), "{} packages of `cargo build -p qcreep` have other features under `cargo test --workspace` and are built twice:\n{}", differ.len(), differ.join("\n"));
}

/// Burn's CPU speed features are a measured decision (issue 10, bench/README.md), made explicit
/// in the workspace Cargo.toml: flex is built with `rayon` and `simd`, gemm with its AVX-512
/// kernels (`x86-v4`). `default-features = false` alone would leave all three off.
#[test]
fn flex_is_built_with_the_chosen_speed_features() {
    let bin = features(&["-p", "qcreep", "-e", "normal"]);
    let flex = bin.iter().find(|k| k.starts_with("burn-flex ")).expect("burn-flex in the tree");
    let f: Vec<&str> = flex.split('|').nth(1).unwrap_or("").split(',').collect();
    for want in ["rayon", "simd", "x86-v4", "std"] {
        assert!(f.contains(&want), "burn-flex features {f:?} lack {want}");
    }
}
