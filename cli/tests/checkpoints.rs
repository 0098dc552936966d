//! The authors' published JAX/Equinox checkpoints (`../shared/fixtures/authors-jax/`, read in
//! place) imported and scored on the real Fashion-MNIST test set (Debian `dataset-fashion-mnist`):
//! each must reproduce the last `test_acc` of its log to within 0.2 percentage points. The
//! CIFAR-10 checkpoints (no CIFAR-10 data here) must import and run. Missing fixtures or a
//! missing dataset fail this test: nothing is skipped.
use std::path::PathBuf;
use std::process::Command;

fn fixtures() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/authors-jax");
    assert!(d.is_dir(), "fixtures not found at {} (CI copies shared/ beside the clone)", d.display());
    d
}

fn last_test_acc(json: &std::path::Path) -> f64 {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    v["test_acc"].as_array().and_then(|a| a.last()).and_then(|x| x.as_f64()).expect("test_acc list")
}

#[test]
fn published_fashion_mnist_checkpoints_reproduce_their_logged_test_accuracy() {
    let dir = fixtures();
    let tmp = std::env::temp_dir().join(format!("qcreep-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "eqx")).collect();
    files.sort();
    let mut failures = Vec::new();
    let mut scored = 0;
    for eqx in files.iter().filter(|p| p.to_string_lossy().contains("FashionMNIST")) {
        let stem = eqx.file_stem().unwrap().to_string_lossy().to_string();
        let p = tmp.join(format!("{stem}.npz"));
        let o = Command::new(env!("CARGO_BIN_EXE_qcreep")).args(["import", "--eqx"]).arg(eqx).arg("--out").arg(&p).output().unwrap();
        assert!(o.status.success(), "import {stem}: {}", String::from_utf8_lossy(&o.stderr));
        let j = tmp.join(format!("{stem}.json"));
        let o = Command::new(env!("CARGO_BIN_EXE_qcreep"))
            .args(["evaluate", "--dataset", "fashion-mnist", "--split", "test", "--device", "flex"])
            .arg("--params").arg(&p).arg("--json").arg(&j)
            .output().unwrap();
        assert!(o.status.success(), "evaluate {stem}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
        assert_eq!(v["images"], 10000, "the full test set");
        let got = v["accuracy"].as_f64().unwrap();
        let want = last_test_acc(&eqx.with_extension("json"));
        eprintln!("{stem}: {:.2}% vs logged {:.2}%", 100.0 * got, 100.0 * want);
        if (got - want).abs() > 0.002 {
            failures.push(format!("{stem}: {:.2}% vs logged {:.2}%", 100.0 * got, 100.0 * want));
        }
        scored += 1;
    }
    assert_eq!(scored, 15, "all 15 Fashion-MNIST checkpoints scored");
    assert!(failures.is_empty(), "{failures:#?}");
    // CIFAR-10: import and run a forward pass on a synthetic batch (no CIFAR-10 data here).
    for eqx in files.iter().filter(|p| p.to_string_lossy().contains("CIFAR10")) {
        let stem = eqx.file_stem().unwrap().to_string_lossy().to_string();
        let p = tmp.join(format!("{stem}.npz"));
        let o = Command::new(env!("CARGO_BIN_EXE_qcreep")).args(["import", "--eqx"]).arg(eqx).arg("--out").arg(&p).output().unwrap();
        assert!(o.status.success(), "import {stem}: {}", String::from_utf8_lossy(&o.stderr));
        let x = tmp.join("cifar-x.npz");
        let mut a = std::collections::BTreeMap::new();
        a.insert("images".to_string(), qcreep_data::npz::NpyArray { shape: vec![2, 3, 32, 32], data: qcreep_data::npz::NpyData::Real((0..6144).map(|i| ((i % 17) as f64 / 8.0) - 1.0).collect()) });
        qcreep_data::npz::write_npz(&x, &a).unwrap();
        let level = if stem.contains("lvl_2") { "2" } else { "1" };
        let y = tmp.join("cifar-y.npz");
        let o = Command::new(env!("CARGO_BIN_EXE_qcreep"))
            .args(["eval", "--level", level, "--device", "flex"])
            .arg("--params").arg(&p).arg("--input").arg(&x).arg("--out").arg(&y)
            .output().unwrap();
        assert!(o.status.success(), "eval {stem}: {}", String::from_utf8_lossy(&o.stderr));
        let out = qcreep_data::npz::read_npz(&y).unwrap();
        assert_eq!(out["logits"].shape, vec![2, 10]);
    }
    std::fs::remove_dir_all(&tmp).unwrap();
}
