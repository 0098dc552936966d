//! The binary as users and CI scripts call it: eval on a device against eval on the reference,
//! diff, and every kind of bad input ending in exit status 2 with one line and no output file.
use qcreep_data::npz::{NpyArray, NpyData, read_npz, write_npz};
use qcreep_conformance::bridge::{self, Rng};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::{bin, real, write_inputs, write_params};

fn tmpdir(name: &str) -> PathBuf {
    common::tmpdir(&format!("cli-{name}"))
}

#[test]
fn eval_on_a_device_agrees_with_the_reference_and_diff_reports_layers() {
    let d = tmpdir("eval");
    for (level, c, complex, conv) in [(0u8, 3usize, false, "code"), (1, 1, true, "code"), (2, 3, true, "paper"), (2, 1, false, "code")] {
        let p = d.join(format!("p{level}.npz"));
        let x = d.join("x.npz");
        write_params(&p, level, c, complex, 11 + level as u64);
        write_inputs(&x, 2, c, Some(vec![1, 8]));
        let mut outs = Vec::new();
        for dev in ["flex", "reference"] {
            let y = d.join(format!("y{level}-{dev}.npz"));
            let st = bin()
                .args(["eval", "--level", &level.to_string(), "--device", dev, "--dtype", "f64", "--grad", "--convention", conv])
                .arg("--params").arg(&p).arg("--input").arg(&x).arg("--out").arg(&y)
                .output().unwrap();
            assert!(st.status.success(), "eval {dev}: {}", String::from_utf8_lossy(&st.stderr));
            outs.push(read_npz(&y).unwrap());
        }
        let (a, b) = (&outs[0], &outs[1]);
        assert_eq!(a["logits"].shape, vec![2, 10]);
        for k in a.keys() {
            let (e_abs, e_rel) = bridge::err_r(&real(&a[k]), &real(&b[k]));
            // f64 on both sides; the level-2 SU(128) series (11 squarings) bounds agreement at ~1e-12.
            assert!(e_rel <= 1e-10 || e_abs <= 1e-12, "level {level} {conv} {k}: flex:f64 vs reference: abs {e_abs:.2e}, rel (2-norm) {e_rel:.2e}");
        }
        assert!(a.contains_key("grad.layers.0.weight") && a.contains_key("loss"));
        if complex {
            assert!(matches!(a["grad.layers.0.weight"].data, NpyData::Complex(..)), "complex parameter, complex gradient");
        }
        // diff against the saved reference outputs and against the reference itself
        let y_ref = d.join(format!("y{level}-reference.npz"));
        for bside in [y_ref.display().to_string(), "reference".to_string()] {
            let out = bin()
                .args(["diff", "--level", &level.to_string(), "--a", "flex:f64", "--b", &bside, "--grad", "--convention", conv])
                .arg("--params").arg(&p).arg("--input").arg(&x).arg("--json").arg(d.join("diff.json"))
                .output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "diff vs {bside}: {text}{}", String::from_utf8_lossy(&out.stderr));
            for layer in ["layers.3", "grad.layers.0.weight"] {
                assert!(text.contains(layer), "diff lists {layer}: {text}");
            }
            let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("diff.json")).unwrap()).unwrap();
            assert_eq!(json["schema"], "qcreep.diff/1");
            assert!(json["first_divergence"].is_null());
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

fn expect_exit2(args: &[&str], p: &Path, x: &Path, out: &Path, needle: &str) {
    let o = bin().args(args).arg("--params").arg(p).arg("--input").arg(x).arg("--out").arg(out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit 2 expected for {needle:?}; stderr: {err}");
    assert!(err.contains(needle), "stderr names {needle:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!out.exists(), "no output file is written on bad input");
}

#[test]
fn bad_inputs_exit_2_with_one_line_and_no_output() {
    let d = tmpdir("bad");
    let good_p = d.join("p.npz");
    let good_x = d.join("x.npz");
    let out = d.join("y.npz");
    write_params(&good_p, 0, 1, false, 3);
    write_inputs(&good_x, 1, 1, Some(vec![4]));
    let eval = ["eval", "--level", "0", "--device", "flex"];
    let mut cases = 0;
    let edit = |name: &str, f: &dyn Fn(&mut BTreeMap<String, NpyArray>)| -> PathBuf {
        let mut a = read_npz(&good_p).unwrap();
        f(&mut a);
        let p = d.join(name);
        write_npz(&p, &a).unwrap();
        p
    };
    let missing = edit("missing.npz", &|a| {
        a.remove("layers.1.bias");
    });
    expect_exit2(&eval, &missing, &good_x, &out, "missing key layers.1.bias");
    cases += 1;
    let unknown = edit("unknown.npz", &|a| {
        a.insert("layers.9.weight".into(), NpyArray { shape: vec![1], data: NpyData::Real(vec![0.0]) });
    });
    expect_exit2(&eval, &unknown, &good_x, &out, "unknown key layers.9.weight");
    cases += 1;
    let shape = edit("shape.npz", &|a| {
        a.insert("layers.0.bias".into(), NpyArray { shape: vec![31], data: NpyData::Real(vec![0.0; 31]) });
    });
    expect_exit2(&eval, &shape, &good_x, &out, "layers.0.bias: expected shape [32]");
    cases += 1;
    let nan = edit("nan.npz", &|a| {
        if let NpyData::Real(v) = &mut a.get_mut("layers.3.weight").unwrap().data {
            v[5] = f64::NAN;
        }
    });
    expect_exit2(&eval, &nan, &good_x, &out, "layers.3.weight: non-finite");
    cases += 1;
    let complex = edit("complex.npz", &|a| {
        a.insert("layers.0.bias".into(), NpyArray { shape: vec![32], data: NpyData::Complex(vec![0.0; 32], vec![0.0; 32]) });
    });
    expect_exit2(&eval, &complex, &good_x, &out, "complex values are only allowed");
    cases += 1;
    // A truncated file and something that is not a zip at all.
    let bytes = std::fs::read(&good_p).unwrap();
    let trunc = d.join("trunc.npz");
    std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
    expect_exit2(&eval, &trunc, &good_x, &out, "trunc.npz");
    cases += 1;
    let junk = d.join("junk.npz");
    std::fs::write(&junk, b"not a zip file").unwrap();
    expect_exit2(&eval, &junk, &good_x, &out, "not a valid .npz");
    cases += 1;
    expect_exit2(&eval, &d.join("absent.npz"), &good_x, &out, "absent.npz");
    cases += 1;
    // Inputs: labels out of range, wrong image shape, wrong channel count for the parameters.
    let xl = d.join("xl.npz");
    write_inputs(&xl, 1, 1, Some(vec![10]));
    expect_exit2(&eval, &good_p, &xl, &out, "labels: expected values in 0..=9, found 10");
    cases += 1;
    let xc = d.join("xc.npz");
    write_inputs(&xc, 1, 3, None);
    expect_exit2(&eval, &good_p, &xc, &out, "images: expected shape (1, 1, 32, 32)");
    cases += 1;
    let xs = d.join("xs.npz");
    let mut a = BTreeMap::new();
    a.insert("images".to_string(), NpyArray { shape: vec![1, 1, 28, 28], data: NpyData::Real(vec![0.0; 784]) });
    write_npz(&xs, &a).unwrap();
    expect_exit2(&eval, &good_p, &xs, &out, "images: expected shape (B, C, 32, 32)");
    cases += 1;
    // Gradients without labels, and an unknown device.
    let xn = d.join("xn.npz");
    write_inputs(&xn, 1, 1, None);
    expect_exit2(&["eval", "--level", "0", "--device", "flex", "--grad"], &good_p, &xn, &out, "gradients need labels");
    cases += 1;
    expect_exit2(&["eval", "--level", "0", "--device", "tpu"], &good_p, &good_x, &out, "unknown device \"tpu\"");
    cases += 1;
    // The wrong level for the parameters.
    expect_exit2(&["eval", "--level", "2", "--device", "flex"], &good_p, &good_x, &out, "unknown key layers.3.weight (level 2 has only");
    cases += 1;
    assert_eq!(cases, 14);
    std::fs::remove_dir_all(&d).unwrap();
}

/// The drifted PyTorch-mode level-2 model (complex DRU parameters with imaginary parts
/// 0.3·N(0,1), logits ~1e189): float32 cannot hold its output. `eval` says so and exits 1,
/// writing nothing; float64 holds it.
#[test]
fn eval_that_overflows_float32_exits_1_naming_the_layer() {
    let d = tmpdir("overflow");
    let mut r = Rng(21);
    let mut p = qcreep_reference::model::random_params(2, 1, true, &mut || r.uniform());
    let om = p.get_mut("layers.3.params").unwrap();
    om.im = Some(om.re.mapv(|_| 0.3 * r.normal()));
    let arrays: BTreeMap<String, NpyArray> = bridge::to_state(&p).into_iter().map(|(k, a)| (k, NpyArray::from(a))).collect();
    let pp = d.join("p.npz");
    write_npz(&pp, &arrays).unwrap();
    let x = d.join("x.npz");
    write_inputs(&x, 2, 1, Some(vec![3, 4]));
    let y = d.join("y.npz");
    let o = bin().args(["eval", "--level", "2", "--params"]).arg(&pp).arg("--input").arg(&x).arg("--out").arg(&y).args(["--dtype", "f64"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let logits = real(&read_npz(&y).unwrap()["logits"]);
    let big = logits.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(big > 1e39 && big.is_finite(), "the case overflows float32 but not float64: max |logit| = {big:e}");
    let y32 = d.join("y32.npz");
    let o = bin().args(["eval", "--level", "2", "--params"]).arg(&pp).arg("--input").arg(&x).arg("--out").arg(&y32).args(["--dtype", "f32"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("overflowed float32") && err.contains("first layer with a non-finite output"), "{err}");
    assert!(!y32.exists(), "no output file");
}

/// A headless machine (no `XDG_RUNTIME_DIR`, as on CI or over ssh): probing the devices, wgpu's
/// Vulkan stack included, prints no `error:` line. Before `cli/src/headless.rs` libwayland printed
/// `error: XDG_RUNTIME_DIR is invalid or not set in the environment.` four times here. A folder the
/// user names is kept.
#[test]
fn probing_the_devices_on_a_headless_machine_prints_no_error() {
    for runtime in [None, Some("/nonexistent-qcreep-runtime")] {
        let mut c = bin();
        c.arg("devices").env_remove("XDG_RUNTIME_DIR").env_remove("WAYLAND_DISPLAY");
        if let Some(r) = runtime {
            c.env("XDG_RUNTIME_DIR", r);
        }
        let o = c.output().unwrap();
        let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "{err}");
        assert!(out.contains("wgpu"), "the listing names wgpu: {out}");
        assert!(!err.contains("error") && !out.contains("error"), "XDG_RUNTIME_DIR {runtime:?}: {err}{out}");
    }
}
