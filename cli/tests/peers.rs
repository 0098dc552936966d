//! The PyTorch and JAX peers (`peers/`) agree with qcreep's float64 reference on a small case:
//! seeded real parameters, two images with labels; logits, loss and every parameter's gradient,
//! all in float64. Each peer × algorithm × level is its own test.
//!
//! Interpreters: `$QCREEP_TORCH_PYTHON` and `$QCREEP_JAX_PYTHON` (default `python3`; `.ci/run`
//! sets Debian's `python3-torch` and a venv with the pinned JAX of `peers/requirements-ci.txt`).
//! Where a peer's framework is missing the test says so on stderr and checks nothing, unless
//! `QCREEP_REQUIRE_PEERS` is set (CI sets it), which makes it fail.
//!
//! The authors' algorithm at level 2 is left out: its dense SU(128) basis is 4.3 GB in complex128.
use qcreep_data::npz::read_npz;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, real, tmpdir, write_inputs, write_params};

/// Both sides compute in float64 by different algorithms (the reference: dense Pauli sums and a
/// scaling-and-squaring exponential; the peers: sparse maps, `matrix_exp`/`expm`, and `eigh` for
/// the data exponential). On these sizes they agree to ~1e-12 of each array's largest entry; 1e-8
/// leaves four orders for the conditioning of a 128×128 eigendecomposition.
const TOL_REL_TO_MAX: f64 = 1e-8;

fn peers_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../peers")
}

fn python(var: &str, module: &str) -> Option<String> {
    let py = std::env::var(var).unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py).args(["-c", &format!("import {module}, numpy")]).output().is_ok_and(|o| o.status.success());
    if ok {
        return Some(py);
    }
    let msg = format!("{py} cannot import {module} (set {var} to an interpreter that can; peers/README.md)");
    assert!(std::env::var_os("QCREEP_REQUIRE_PEERS").is_none(), "QCREEP_REQUIRE_PEERS is set and {msg}");
    eprintln!("NOT CHECKED: {msg}");
    None
}

fn agree(var: &str, module: &str, script: &str, algorithm: Option<&str>, level: u8) {
    let Some(py) = python(var, module) else { return };
    let d = tmpdir(&format!("peers-{script}-{}-{level}", algorithm.unwrap_or("fast")));
    let (p, x, r, y) = (d.join("P.npz"), d.join("X.npz"), d.join("ref.npz"), d.join("peer.npz"));
    write_params(&p, level, 1, false, 11 + level as u64);
    write_inputs(&x, 2, 1, Some(vec![3, 8]));
    let o = bin().args(["eval", "--level", &level.to_string(), "--device", "reference", "--grad"]).arg("--params").arg(&p).arg("--input").arg(&x).arg("--out").arg(&r).output().unwrap();
    assert!(o.status.success(), "qcreep eval --device reference: {}", String::from_utf8_lossy(&o.stderr));
    let mut c = Command::new(&py);
    c.arg(peers_dir().join(script)).args(["eval", "--level", &level.to_string(), "--grad", "--dtype", "f64"]);
    c.arg("--params").arg(&p).arg("--input").arg(&x).arg("--out").arg(&y);
    if let Some(a) = algorithm {
        c.args(["--algorithm", a]);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{script} eval: {}", String::from_utf8_lossy(&o.stderr));
    let (want, got) = (read_npz(&r).unwrap(), read_npz(&y).unwrap());
    let mut failures = Vec::new();
    assert!(want.keys().any(|k| k.starts_with("grad.")), "the reference wrote no gradients");
    // The reference also writes per-layer activations (`act.<n>`); the peers write the outputs.
    for (k, a) in want.iter().filter(|(k, _)| !k.starts_with("act.")) {
        let Some(b) = got.get(k) else {
            failures.push(format!("{k}: missing from the peer's output"));
            continue;
        };
        let (a, b) = (real(a), real(b));
        if a.len() != b.len() {
            failures.push(format!("{k}: {} values, the peer wrote {}", a.len(), b.len()));
            continue;
        }
        let scale = a.iter().fold(0f64, |m, v| m.max(v.abs())).max(f64::MIN_POSITIVE);
        let err = a.iter().zip(&b).fold(0f64, |m, (u, v)| m.max((u - v).abs())) / scale;
        let verdict = if err <= TOL_REL_TO_MAX { "ok" } else { "FAIL" };
        let margin = if err > 0.0 { format!("margin {:.1e}×", TOL_REL_TO_MAX / err) } else { "exact".into() };
        eprintln!("{script} {} level {level} {k}: max |Δ|/max|ref| {err:.2e} (tolerance {TOL_REL_TO_MAX:.0e}, {margin}) {verdict}", algorithm.unwrap_or("fast"));
        if !(err <= TOL_REL_TO_MAX) {
            failures.push(format!("{k}: {err:.3e} of its largest entry {scale:.3e}"));
        }
    }
    assert!(failures.is_empty(), "{script} level {level} differs from the reference:\n{}", failures.join("\n"));
}

#[test]
fn torch_fast_level0() {
    agree("QCREEP_TORCH_PYTHON", "torch", "torch_peer.py", Some("fast"), 0);
}
#[test]
fn torch_fast_level1() {
    agree("QCREEP_TORCH_PYTHON", "torch", "torch_peer.py", Some("fast"), 1);
}
#[test]
fn torch_fast_level2() {
    agree("QCREEP_TORCH_PYTHON", "torch", "torch_peer.py", Some("fast"), 2);
}
#[test]
fn torch_authors_level0() {
    agree("QCREEP_TORCH_PYTHON", "torch", "torch_peer.py", Some("authors"), 0);
}
#[test]
fn torch_authors_level1() {
    agree("QCREEP_TORCH_PYTHON", "torch", "torch_peer.py", Some("authors"), 1);
}
#[test]
fn jax_level0() {
    agree("QCREEP_JAX_PYTHON", "jax", "jax_peer.py", None, 0);
}
#[test]
fn jax_level1() {
    agree("QCREEP_JAX_PYTHON", "jax", "jax_peer.py", None, 1);
}
#[test]
fn jax_level2() {
    agree("QCREEP_JAX_PYTHON", "jax", "jax_peer.py", None, 2);
}
