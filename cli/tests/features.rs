//! The README's two commands share one build: every package of the plain
//! binary build (`cargo build -p qcreep`, normal + build edges) has, in each build context (for
//! the target, or for the host: build scripts, proc-macros and what they use), exactly the feature
//! set it has in that context in the test build of the whole workspace (`cargo test --workspace`,
//! dev edges too). Where they differ, the second command recompiles that package and everything
//! above it (Burn, wgpu). A subset is not enough: `log` built with `std` for the tests (through a
//! dev-dependency) and without it for the binary is two artifacts. `.ci/run` also proves it end to
//! end: after the tests, the binary build must report every artifact fresh (`.ci/check-fresh`).
use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Where a package is compiled: for the target, or for the host (build scripts, proc-macros and
/// everything under them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Context {
    Target,
    Host,
}

/// The feature sets of every `(package version, context)` in `cargo tree`'s indented output (one
/// set per pair in a correctly unified build). The context comes from the path: a node is built
/// for the host if its parent is, if it sits under a `[build-dependencies]` header, or if it is a
/// proc-macro.
fn parse_tree(out: &str) -> BTreeMap<(String, Context), BTreeSet<String>> {
    let mut sets: BTreeMap<(String, Context), BTreeSet<String>> = BTreeMap::new();
    // `build[d]`: the children at depth d are build-dependencies; `ctx[d]`: the context of the
    // last node at depth d (the parent of what follows at depth d + 1).
    let (mut build, mut ctx): (Vec<bool>, Vec<Context>) = (vec![false; 256], vec![Context::Target; 256]);
    for line in out.lines() {
        let chars: Vec<char> = line.chars().collect();
        let i = chars.iter().position(|c| !matches!(c, '│' | ' ' | '├' | '└' | '─')).unwrap_or(chars.len());
        let rest: String = chars[i..].iter().collect();
        let d = i / 4;
        if rest.is_empty() || d + 1 >= build.len() {
            continue;
        }
        if rest.starts_with('[') {
            build[d + 1] = rest.starts_with("[build-dependencies]");
            continue;
        }
        let rest = rest.trim_end_matches(" (*)");
        let Some((p, f)) = rest.split_once('|') else { continue };
        let here = if d > 0 && (ctx[d - 1] == Context::Host || build[d] || p.contains("(proc-macro)")) { Context::Host } else { Context::Target };
        ctx[d] = here;
        build[d + 1] = false;
        // Workspace members and proc-macros carry a suffix; keep name and version.
        let name = p.split(" (").next().unwrap_or(p).to_string();
        sets.entry((name, here)).or_default().insert(f.to_string());
    }
    sets
}

fn tree(args: &[&str]) -> BTreeMap<(String, Context), BTreeSet<String>> {
    tree_with(args, true)
}

/// `offline: false` lets cargo download the sources of packages the test build never compiled
/// (`cargo tree` reads every package's manifest): the fused build's burn-fusion and
/// burn-cubecl-fusion are not in a fresh `CARGO_HOME` after `cargo test --workspace`.
fn tree_with(args: &[&str], offline: bool) -> BTreeMap<(String, Context), BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/../Cargo.toml");
    let o = Command::new(cargo)
        .arg("tree")
        .args(if offline { &["--offline"][..] } else { &[][..] })
        .args(["--locked", "--manifest-path", manifest, "-f", "{p}|{f}"])
        .args(args)
        .output()
        .expect("cargo tree runs");
    assert!(o.status.success(), "cargo tree {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    parse_tree(&String::from_utf8_lossy(&o.stdout))
}

/// Every `package version|features` that `cargo tree` lists with the given edges and selection,
/// whatever the context.
fn features(args: &[&str]) -> BTreeSet<String> {
    tree(args).into_iter().flat_map(|((p, _), fs)| fs.into_iter().map(move |f| format!("{p}|{f}"))).collect()
}

#[test]
fn binary_build_and_workspace_tests_resolve_the_same_features_per_context() {
    let bin = tree(&["-p", "qcreep", "-e", "normal,build"]);
    let tests = tree(&["--workspace", "-e", "normal,build,dev"]);
    assert!(bin.keys().any(|(p, c)| p.starts_with("burn-flex ") && *c == Context::Target), "burn-flex is in the binary's tree: {:?}", bin.keys().take(5).collect::<Vec<_>>());
    assert!(bin.keys().any(|(_, c)| *c == Context::Host), "the binary's tree has host packages (build scripts, proc-macros)");
    let mut differ = Vec::new();
    for ((p, c), fs) in &bin {
        if fs.len() > 1 {
            differ.push(format!("{p} ({c:?}): the binary build itself has several feature sets {fs:?}"));
        }
        match tests.get(&(p.clone(), *c)) {
            Some(t) if t == fs => {}
            t => differ.push(format!("{p} ({c:?}): binary build {fs:?}, test build {t:?}")),
        }
    }
    assert!(differ.is_empty(), "{} packages of `cargo build -p qcreep` have other features under `cargo test --workspace` and are built twice:\n{}", differ.len(), differ.join("\n"));
}

/// The packages whose features change with Burn's fusion and autotune (the second test command,
/// `cargo test -p qcreep-conformance --features wgpu-fusion --test fused`, the device
/// `wgpu-fusion`): the cubecl backend and its fusion crates, the dispatch device that wraps it, the
/// tensor API above it, and qcreep's own crates. Those and what depends on them (burn-nn, …) are
/// compiled again; every other package must have the test build's feature set, so its artifact is
/// shared.
const FUSED: [&str; 9] = ["burn ", "burn-core ", "burn-cubecl ", "burn-cubecl-fusion ", "burn-dispatch ", "burn-fusion ", "burn-tensor ", "burn-wgpu ", "qcreep-"];

/// The fused build shares the rest: a package below the fusion crates with another feature set
/// there (burn-fusion asks burn-std with its `default` features; `backends/Cargo.toml` asks them
/// too) would make flex, ndarray, autodiff and the whole cubecl stack a second cold build.
#[test]
fn the_fused_build_shares_every_package_below_the_fusion_crates() {
    let fused = tree_with(&["-p", "qcreep-conformance", "--features", "wgpu-fusion", "-e", "normal,build,dev"], false);
    let tests = tree(&["--workspace", "-e", "normal,build,dev"]);
    let cubecl = fused.iter().find(|((p, c), _)| p.starts_with("burn-cubecl ") && *c == Context::Target).map(|(_, fs)| fs.clone()).expect("burn-cubecl in the fused tree");
    assert!(cubecl.iter().any(|f| f.split(',').any(|x| x == "fusion") && f.split(',').any(|x| x == "autotune")), "the fused build's burn-cubecl lacks fusion or autotune: {cubecl:?}");
    let mut differ = Vec::new();
    for ((p, c), fs) in &fused {
        if FUSED.iter().any(|f| p.starts_with(f)) {
            continue;
        }
        match tests.get(&(p.clone(), *c)) {
            Some(t) if t == fs => {}
            t => differ.push(format!("{p} ({c:?}): fused build {fs:?}, test build {t:?}")),
        }
    }
    assert!(differ.is_empty(), "{} packages below the fusion crates have other features in the `wgpu-fusion` build and are compiled twice:\n{}", differ.len(), differ.join("\n"));
}

/// The parser on a hand-written tree: a build-dependency and a proc-macro put their subtrees in
/// the host context, and a package with other features in the other context is a separate entry
/// (what the old subset check missed).
#[test]
fn the_tree_parser_tells_host_from_target() {
    let out = "a v1.0.0 (/w/a)|\n\
               ├── log v0.4.0|\n\
               ├── m v1.0.0 (proc-macro)|default\n\
               │   └── q v1.0.0|std\n\
               └── b v1.0.0|\n\
               \x20   └── q v1.0.0|alloc (*)\n\
               \x20   [build-dependencies]\n\
               \x20   └── log v0.4.0|std\n";
    let t = parse_tree(out);
    let get = |p: &str, c| t.get(&(p.to_string(), c)).cloned().unwrap_or_default().into_iter().collect::<Vec<_>>();
    assert_eq!(get("log v0.4.0", Context::Target), vec![String::new()]);
    assert_eq!(get("log v0.4.0", Context::Host), vec!["std".to_string()]);
    assert_eq!(get("m v1.0.0", Context::Host), vec!["default".to_string()]);
    assert_eq!(get("q v1.0.0", Context::Host), vec!["std".to_string()]);
    assert_eq!(get("q v1.0.0", Context::Target), vec!["alloc".to_string()]);
    assert_eq!(get("a v1.0.0", Context::Target), vec![String::new()]);
}

/// Burn's CPU speed features are a measured decision (bench/README.md), made explicit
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

/// burn-ndarray is a conformance device, not a speed one: its macerator kernels (`simd`) made it
/// the largest crate of a cold build (495 s of one core on a 2-core EPYC), so the workspace asks
/// `simd` of burn-flex alone and Burn's own `simd` stays off. Burn's `simd` would switch it back on
/// for both.
#[test]
fn ndarray_is_built_without_its_simd_kernels() {
    let bin = features(&["-p", "qcreep", "-e", "normal"]);
    let nd = bin.iter().find(|k| k.starts_with("burn-ndarray ")).expect("burn-ndarray in the tree");
    let f: Vec<&str> = nd.split('|').nth(1).unwrap_or("").split(',').collect();
    assert!(!f.contains(&"simd"), "burn-ndarray features {f:?} include simd (Burn's `simd` feature is back in the workspace Cargo.toml?)");
    assert!(f.contains(&"multi-threads"), "burn-ndarray features {f:?} lack multi-threads");
}
