//! The workspace's layout holds: no two files of a crate import each other, directly
//! or around a loop, and the crate boundaries are the ones the README's layout table names —
//! `reference`, `params` and `data` never depend on Burn, `reference` never on any other qcreep
//! crate, and the model (`backends`) on no file-format, dataset, training or reference code.
//!
//! The module graph is read from the sources: a file's edges are the sibling modules it names as
//! `crate::m` (also inside `use crate::{…}` groups; a root item re-exported by `pub use m::…` is
//! `m`, any other root item is the crate root itself); the root's edges are the modules it names
//! outside its `mod` declarations and `pub use` re-exports. Comments (and so doc links) are not
//! imports. Every loop of every crate is collected before the test fails.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The workspace members, from the root manifest.
fn members() -> Vec<String> {
    let toml = std::fs::read_to_string(workspace().join("Cargo.toml")).expect("root Cargo.toml");
    let list = toml.split("members").nth(1).and_then(|s| s.split('[').nth(1)).and_then(|s| s.split(']').next()).expect("a members list");
    list.split(',').map(|m| m.trim().trim_matches('"').to_string()).filter(|m| !m.is_empty()).collect()
}

/// The source without comment lines and without trailing `//` comments (a `//` inside a string
/// cuts the line short, which can only drop an edge, never add one).
fn code(text: &str) -> String {
    text.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .map(|l| match l.find(" //") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn ident_at(s: &str) -> Option<&str> {
    let s = s.trim_start();
    let end = s.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(s.len());
    (end > 0).then(|| &s[..end])
}

/// The first path segments after every `prefix` (`crate::`), groups `{a::X, b}` expanded.
fn names_after(src: &str, prefix: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = src;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        let after = &rest[i + prefix.len()..];
        rest = after;
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = after.strip_prefix('{') {
            let (mut depth, mut item, mut items) = (1usize, String::new(), Vec::new());
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    break;
                }
                if c == ',' && depth == 1 {
                    items.push(std::mem::take(&mut item));
                } else {
                    item.push(c);
                }
            }
            items.push(item);
            out.extend(items.iter().filter_map(|i| ident_at(i)).map(str::to_string));
        } else if let Some(n) = ident_at(after) {
            out.insert(n.to_string());
        }
    }
    out
}

/// Whether `src` names `m::` as a path start (not as the tail of another path).
fn names_module(src: &str, m: &str) -> bool {
    let pat = format!("{m}::");
    src.match_indices(&pat).any(|(i, _)| !src[..i].chars().last().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':'))
}

/// The module graph of one crate's `src/` (file name → the files it imports).
fn module_graph(src_dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let root = if src_dir.join("lib.rs").exists() { "lib.rs" } else { "main.rs" };
    folder_graph(src_dir, root, &["crate::".to_string()])
}

/// The code of every `.rs` file under `dir`, comments left out.
fn folder_code(dir: &Path) -> String {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir).expect("module folder").filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    entries
        .iter()
        .map(|p| if p.is_dir() { folder_code(p) } else if p.extension().is_some_and(|e| e == "rs") { code(&std::fs::read_to_string(p).expect("source file")) } else { String::new() })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The module graph of one folder: its root file (`lib.rs`, `main.rs` or `mod.rs`), the sibling
/// files beside it, and each sub-folder with a `mod.rs` as one node (all its files' code).
/// `prefixes` are how a file names the folder's modules: `crate::` at the top of a crate,
/// `crate::m::` and `super::` inside the folder of module `m`.
fn folder_graph(dir: &Path, root: &str, prefixes: &[String]) -> BTreeMap<String, BTreeSet<String>> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .expect("src folder")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "rs") || e.path().join("mod.rs").exists())
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    files.sort();
    let module_of = |f: &str| f.trim_end_matches(".rs").to_string();
    let modules: BTreeSet<String> = files.iter().filter(|f| *f != root).map(|f| module_of(f)).collect();
    let root_src = code(&std::fs::read_to_string(dir.join(root)).expect("crate root"));
    // Root re-exports: `pub use m::X;` / `pub use m::{X, Y};` make `crate::X` mean module m.
    let mut reexports: BTreeMap<String, String> = BTreeMap::new();
    let mut facade = String::new();
    for stmt in root_src.split(';') {
        let s = stmt.trim();
        if let Some(path) = s.strip_prefix("pub use ") {
            if let Some((m, items)) = path.split_once("::") {
                if modules.contains(m) {
                    for n in items.split(|c: char| !(c.is_alphanumeric() || c == '_')).filter(|n| !n.is_empty() && *n != "self") {
                        reexports.insert(n.to_string(), m.to_string());
                    }
                }
            }
            continue;
        }
        if s.starts_with("mod ") || s.starts_with("pub mod ") || s.lines().last().is_some_and(|l| l.trim_start().starts_with("mod ") || l.trim_start().starts_with("pub mod ")) {
            continue;
        }
        facade.push_str(stmt);
        facade.push(';');
    }
    let mut graph = BTreeMap::new();
    for f in &files {
        let name = if f == root { root.to_string() } else { module_of(f) };
        let mut edges = BTreeSet::new();
        if f == root {
            edges.extend(modules.iter().filter(|m| names_module(&facade, m)).cloned());
        } else {
            let path = dir.join(f);
            let src = if path.is_dir() { folder_code(&path) } else { code(&std::fs::read_to_string(&path).expect("source file")) };
            for n in prefixes.iter().flat_map(|p| names_after(&src, p)) {
                edges.insert(if modules.contains(&n) {
                    n
                } else {
                    reexports.get(&n).cloned().unwrap_or_else(|| root.to_string())
                });
            }
        }
        edges.remove(&name);
        graph.insert(name, edges);
    }
    graph
}

/// The graphs of the module folders under `dir` (`m/mod.rs`), depth first, named by path.
fn nested_graphs(dir: &Path, path: &str, out: &mut Vec<(String, BTreeMap<String, BTreeSet<String>>)>) {
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir).expect("src folder").filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join("mod.rs").exists()).collect();
    subs.sort();
    for sub in subs {
        let m = sub.file_name().and_then(|n| n.to_str()).expect("folder name").to_string();
        let full = if path.is_empty() { m.clone() } else { format!("{path}::{m}") };
        out.push((full.clone(), folder_graph(&sub, "mod.rs", &[format!("crate::{full}::"), "super::".to_string()])));
        nested_graphs(&sub, &full, out);
    }
}

/// Every loop of a directed graph (each reported once from its first node in DFS order).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    fn visit(u: &str, g: &BTreeMap<String, BTreeSet<String>>, state: &mut BTreeMap<String, u8>, stack: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
        state.insert(u.to_string(), 1);
        stack.push(u.to_string());
        for v in g.get(u).into_iter().flatten() {
            match state.get(v).copied().unwrap_or(0) {
                0 => visit(v, g, state, stack, out),
                1 => {
                    let at = stack.iter().position(|s| s == v).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(v.clone());
                    out.push(c);
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(u.to_string(), 2);
    }
    let (mut state, mut out) = (BTreeMap::new(), Vec::new());
    for u in graph.keys() {
        if state.get(u).copied().unwrap_or(0) == 0 {
            visit(u, graph, &mut state, &mut Vec::new(), &mut out);
        }
    }
    out
}

#[test]
fn no_two_files_import_each_other_in_any_crate() {
    let mut loops = Vec::new();
    let members = members();
    assert!(members.len() >= 9, "members: {members:?}");
    for m in &members {
        let src = workspace().join(m).join("src");
        let mut graphs = vec![(String::new(), module_graph(&src))];
        nested_graphs(&src, "", &mut graphs);
        for (folder, g) in &graphs {
            for c in cycles(g) {
                loops.push(format!("{m}/src{}{folder}: {}", if folder.is_empty() { "" } else { "/" }, c.join(" → ")));
            }
        }
    }
    assert!(loops.is_empty(), "{} import loops:\n{}", loops.len(), loops.join("\n"));
}

/// The checker finds what it is for: a two-file loop, a loop through a root re-export, a loop of
/// three, a root that calls into a module that names a root item; and no loop from doc links or
/// from a root that only declares and re-exports.
#[test]
fn the_loop_finder_finds_loops_and_only_loops() {
    let dir = std::env::temp_dir().join(format!("qcreep-layout-{}", std::process::id()));
    let write = |files: &[(&str, &str)]| {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (f, text) in files {
            std::fs::write(dir.join(f), text).unwrap();
        }
        let mut found: Vec<String> = cycles(&module_graph(&dir)).into_iter().map(|c| c.join(">")).collect();
        found.sort();
        found
    };
    let lib = "pub mod a;\npub mod b;\npub mod c;\npub mod error;\npub use error::E;\npub use c::{C, D};\n";
    assert_eq!(write(&[("lib.rs", lib), ("a.rs", "use crate::b::X;"), ("b.rs", "use crate::{E, a::Y};"), ("c.rs", ""), ("error.rs", "")]), vec!["a>b>a"]);
    assert_eq!(write(&[("lib.rs", lib), ("a.rs", "use crate::D;"), ("b.rs", ""), ("c.rs", "fn f() { crate::a::g() }"), ("error.rs", "")]), vec!["a>c>a"]);
    assert_eq!(write(&[("lib.rs", lib), ("a.rs", "use crate::b::X;"), ("b.rs", "use crate::c::Y;"), ("c.rs", "use crate::a::Z;"), ("error.rs", "")]), vec!["a>b>c>a"]);
    let root_items = "pub mod a;\npub struct Root;\npub fn f() { a::g() }\n";
    assert_eq!(write(&[("lib.rs", root_items), ("a.rs", "use crate::Root;")]), vec!["a>lib.rs>a"]);
    let docs = "//! See [`crate::b`].\n/// [`crate::b::X`]\nuse crate::E; // crate::b\n";
    assert!(write(&[("lib.rs", lib), ("a.rs", docs), ("b.rs", "use crate::a::Y;"), ("c.rs", ""), ("error.rs", "use crate::E;")]).is_empty());
    // A module folder: its files' loops are found inside it (through `super::` and through the
    // folder's re-exports), and the folder is one node of the crate's graph.
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("m")).unwrap();
    std::fs::write(dir.join("lib.rs"), "pub mod m;\npub mod z;\n").unwrap();
    std::fs::write(dir.join("z.rs"), "use crate::m::Q;").unwrap();
    std::fs::write(dir.join("m/mod.rs"), "pub mod p;\npub mod q;\npub use q::Q;\n").unwrap();
    std::fs::write(dir.join("m/p.rs"), "use super::Q;").unwrap();
    std::fs::write(dir.join("m/q.rs"), "use crate::m::p::X; use crate::z::Z;").unwrap();
    let mut nested = Vec::new();
    nested_graphs(&dir, "", &mut nested);
    assert_eq!(nested.len(), 1);
    let found: Vec<String> = cycles(&nested[0].1).into_iter().map(|c| c.join(">")).collect();
    assert_eq!(found, vec!["p>q>p"], "{:?}", nested[0].1);
    let top: Vec<String> = cycles(&module_graph(&dir)).into_iter().map(|c| c.join(">")).collect();
    assert_eq!(top, vec!["m>z>m"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `[dependencies]` and `[dev-dependencies]` names of a member's manifest.
fn deps(member: &str) -> (BTreeSet<String>, BTreeSet<String>) {
    let toml = std::fs::read_to_string(workspace().join(member).join("Cargo.toml")).expect("member Cargo.toml");
    let (mut normal, mut dev, mut section) = (BTreeSet::new(), BTreeSet::new(), String::new());
    for line in toml.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line.to_string();
        } else if let Some((name, _)) = line.split_once('=').filter(|_| !line.starts_with('#')) {
            match section.as_str() {
                "[dependencies]" => normal.insert(name.trim().to_string()),
                "[dev-dependencies]" => dev.insert(name.trim().to_string()),
                _ => false,
            };
        }
    }
    (normal, dev)
}

#[test]
fn crate_boundaries_are_the_layout_table() {
    let mut wrong = Vec::new();
    let mut forbid = |member: &str, names: &[&str], dev_too: bool| {
        let (normal, dev) = deps(member);
        for n in names {
            if normal.contains(*n) || (dev_too && dev.contains(*n)) {
                wrong.push(format!("{member} depends on {n}"));
            }
        }
    };
    let qcreep = ["qcreep-backends", "qcreep-data", "qcreep-train", "qcreep-conformance", "qcreep-bench", "qcreep-study", "qcreep-reports", "qcreep-params", "qcreep"];
    // The ground truth stands alone: no Burn, no qcreep crate.
    forbid("reference", &[&["burn"][..], &qcreep[..]].concat(), true);
    // Host-side parameters and the file formats: no Burn, not the model, not training.
    forbid("params", &[&["burn"][..], &qcreep[..]].concat(), true);
    forbid("data", &["burn", "qcreep-backends", "qcreep-train", "qcreep-reference", "qcreep-conformance", "qcreep-bench"], true);
    // The model on Burn: no file format, dataset, training or reference code, not even in tests.
    forbid("backends", &["qcreep-data", "qcreep-train", "qcreep-reference", "qcreep-conformance", "qcreep-bench", "qcreep-reports", "zip", "flate2", "ureq", "tar", "sha2"], true);
    // Training builds on the model and the data, never on the reference (conformance does).
    forbid("train", &["qcreep-reference", "qcreep-conformance", "qcreep-bench", "qcreep-study"], false);
    // The study trains and reports; it is neither a benchmark nor the conformance gate.
    forbid("study", &["qcreep-reference", "qcreep-conformance", "qcreep-bench"], true);
    forbid("bench", &["qcreep-study"], true);
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // And the split is real: the model crate has none of the moved modules.
    let src = workspace().join("backends/src");
    let moved: Vec<&str> = ["npz.rs", "data.rs", "datasets.rs", "fetch.rs", "interop.rs", "state.rs", "rng.rs", "train.rs", "drift.rs"].into_iter().filter(|f| src.join(f).exists()).collect();
    assert!(moved.is_empty(), "backends/src still holds {moved:?}");
    let moved: Vec<&str> = ["study.rs", "design.rs", "claim.rs"].into_iter().filter(|f| workspace().join("bench/src").join(f).exists()).collect();
    assert!(moved.is_empty(), "bench/src still holds the study's {moved:?}");
}
