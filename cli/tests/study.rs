//! `qcreep study` as users and clusters call it, on real Fashion-MNIST with a tiny design:
//! a full run writes study.json, report.md and the plots; `kill -9` in the middle of a cell
//! followed by `--resume` gives a byte-identical study.json; cells run one by one into two
//! folders and merged by `collect` give it too; bad input exits 2; and a one-node Slurm cluster
//! runs the study as job arrays and its collected study.json equals a local run's.
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

mod common;
use common::bin;

const FMNIST: &str = "/usr/share/datasets/fashion-mnist";

/// 16 cells: levels 0 and 2 × 4 variants × 2 seeds, 2 epochs on 200 images.
const TINY: &str = r#"
name = "tiny"
datasets = ["fashion-mnist"]
levels = [0, 2]
seeds = [1, 2]
epochs = 2
limit_train = 200
limit_test = 100
variants = ["torch", "torch+param_dtype", "jax", "jax+init"]
"#;

fn tmpdir(name: &str) -> PathBuf {
    common::tmpdir(&format!("study-{name}"))
}

fn need_fashion_mnist() {
    assert!(Path::new(FMNIST).join("train-images-idx3-ubyte.gz").exists(), "real Fashion-MNIST missing under {FMNIST}: apt-get install dataset-fashion-mnist (.ci/run does)");
}

fn ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what}: exit {:?}\n{}\n{}", o.status.code(), String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
}

fn study(args: &[&str]) -> Output {
    bin().arg("study").args(args).env("QCREEP_FIXTURES", "/nonexistent").output().unwrap()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn study_runs_resumes_after_kill_9_and_merges_cells() {
    need_fashion_mnist();
    let root = tmpdir("local");
    let toml = root.join("tiny.toml");
    std::fs::write(&toml, TINY).unwrap();
    let t = toml.to_str().unwrap();

    // The plan: 16 cells with their configurations.
    let o = study(&["--preset", t, "--plan"]);
    ok(&o, "--plan");
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cells = plan["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 16);
    assert_eq!(cells[8]["id"], "fashion-mnist/level2/torch/seed1");
    assert_eq!(cells[8]["config"]["param_dtype"], "complex");

    // A: uninterrupted.
    let a = root.join("a");
    let o = study(&["--preset", t, "--out", a.to_str().unwrap()]);
    ok(&o, "full run");
    let study_a = read(&a.join("study.json"));
    let s: serde_json::Value = serde_json::from_str(&study_a).unwrap();
    assert_eq!((s["schema"].as_str(), s["cells_done"].as_u64(), s["missing"].as_array().map(Vec::len)), (Some("qcreep.study/2"), Some(16), Some(0)));
    let report = read(&a.join("report.md"));
    let mut failures = Vec::new();
    // epochs.csv: a row per epoch of each cell (2 epochs) under the header, each cell's last test
    // loss as study.json has it.
    let csv = read(&a.join("epochs.csv"));
    let lines: Vec<&str> = csv.lines().collect();
    let qcreep_rows: Vec<&&str> = lines.iter().filter(|l| l.starts_with("qcreep,finished,")).collect();
    if !lines[0].starts_with("source,status,id,dataset,level,variant,anchor,factor,seed,epoch,train_loss") || qcreep_rows.len() != 16 * 2 {
        failures.push(format!("epochs.csv: header {:?}, {} cell rows (expected 32)", lines[0], qcreep_rows.len()));
    }
    for c in s["cells"].as_array().unwrap() {
        let last = c["epochs"].as_array().unwrap().last().unwrap();
        let want = format!("qcreep,finished,{},", c["id"].as_str().unwrap());
        let row = qcreep_rows.iter().find(|l| l.starts_with(&want) && l.split(',').nth(9) == Some(&last["epoch"].to_string()));
        let back = row.and_then(|l| l.split(',').nth(12)).and_then(|x| x.parse::<f64>().ok());
        if back != last["test_loss"].as_f64() {
            failures.push(format!("epochs.csv: {} last test loss {back:?}, study.json {}", c["id"], last["test_loss"]));
        }
    }
    for want in ["## Conclusion", "## Effects (variant − anchor)", "tab:res-avg-jax-first-iter", "## Unitarity and normalisation drift", "plots/fashion-mnist-level2-unitarity.svg"] {
        if !report.contains(want) {
            failures.push(format!("report.md lacks {want:?}"));
        }
    }
    for c in s["conclusion"].as_array().unwrap() {
        let c = c.as_str().unwrap();
        if !String::from_utf8_lossy(&o.stdout).contains(c) {
            failures.push(format!("the conclusion is not printed: {c}"));
        }
    }
    for m in ["train_loss", "test_loss", "train_acc", "test_acc", "psi_norm", "unitarity", "hermiticity"] {
        let p = a.join(format!("plots/fashion-mnist-level2-{m}.svg"));
        if !p.exists() || !read(&p).contains("<polyline") {
            failures.push(format!("{}: missing or without a curve", p.display()));
        }
    }
    // Level 2 with complex parameters drifts away from unitarity; real parameters do not.
    let drift = |v: &str| s["groups"].as_array().unwrap().iter().find(|g| g["level"] == 2 && g["variant"] == v).unwrap()["metrics"]["hermiticity"]["mean"][1].as_f64().unwrap();
    if !(drift("torch") > 1e-3 && drift("torch+param_dtype") == 0.0) {
        failures.push(format!("‖G − G†‖_F: torch {} (complex), torch+param_dtype {} (real)", drift("torch"), drift("torch+param_dtype")));
    }
    // Every epoch names the binary that trained it (here the one that finished the cell), and
    // the report's header says so.
    for c in s["cells"].as_array().unwrap() {
        if c["epochs"].as_array().unwrap().iter().any(|e| e["revision"] != c["revision"] || !e["revision"].is_string()) {
            failures.push(format!("cell {}: an epoch without the cell's revision {}", c["index"], c["revision"]));
        }
    }
    let rev = s["cells"][0]["revision"].as_str().unwrap_or_default().to_string();
    if !report.contains(&format!("Epochs by the binary that trained them: `{rev}` cell 0 epochs 1–2, cell 1 epochs 1–2")) {
        failures.push("report.md: no line saying which binary trained which epochs".into());
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // A committed study.json restores into a folder whose collect gives the same study.json,
    // and whose --resume has nothing left to train; a folder that holds a study is refused, and
    // so is a truncated file.
    let restored = root.join("restored");
    let o = study(&["restore", a.join("study.json").to_str().unwrap(), "--out", restored.to_str().unwrap()]);
    ok(&o, "restore");
    let o = study(&["collect", restored.to_str().unwrap()]);
    ok(&o, "collect of the restored folder");
    assert_eq!(read(&restored.join("study.json")), study_a, "restored, then collected: the same study.json");
    let o = study(&["--out", restored.to_str().unwrap(), "--resume"]);
    ok(&o, "--resume of a complete restored folder");
    assert_eq!(read(&restored.join("study.json")), study_a, "nothing retrained");
    let o = study(&["restore", a.join("study.json").to_str().unwrap(), "--out", restored.to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("already holds a study"), "{}", String::from_utf8_lossy(&o.stderr));
    let cut = root.join("cut.json");
    std::fs::write(&cut, &study_a[..study_a.len() / 2]).unwrap();
    let o = study(&["restore", cut.to_str().unwrap(), "--out", root.join("never").to_str().unwrap()]);
    assert!(!o.status.success() && !root.join("never").join("design.json").exists(), "a truncated study.json: {}", String::from_utf8_lossy(&o.stderr));

    // Rerunning into a folder with results needs --resume; a different study is refused.
    let o = study(&["--preset", t, "--out", a.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    let other = root.join("other.toml");
    std::fs::write(&other, TINY.replace("epochs = 2", "epochs = 3")).unwrap();
    let o = study(&["--preset", other.to_str().unwrap(), "--out", a.to_str().unwrap(), "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("different study") && String::from_utf8_lossy(&o.stderr).contains("epochs"), "{}", String::from_utf8_lossy(&o.stderr));

    // B: kill -9 once a level-2 cell has checkpointed its first epoch, then --resume.
    let b = root.join("b");
    let mut child = bin().args(["study", "--preset", t, "--out", b.to_str().unwrap()]).env("QCREEP_FIXTURES", "/nonexistent").stderr(std::process::Stdio::null()).spawn().unwrap();
    let start = Instant::now();
    // progress.json is written after the checkpoint: once it exists, epoch 1 of cell 9 is saved.
    let ckpt = b.join("work/0009/progress.json");
    while !ckpt.exists() {
        assert!(start.elapsed() < Duration::from_secs(600), "no checkpoint of cell 9 after 10 minutes");
        assert!(child.try_wait().unwrap().is_none(), "the study finished before it could be killed");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!b.join("study.json").exists() && b.join("cells/0008.json").exists() && !b.join("cells/0015.json").exists(), "killed in the middle of the study");
    // The unfinished cell is reported as in progress (and in no statistic), its checkpoint
    // copied beside the report; a folder restored from that report resumes it on another
    // machine and ends with the uninterrupted study.json.
    let bk = root.join("b-report");
    let o = study(&["collect", b.to_str().unwrap(), "--out", bk.to_str().unwrap(), "--with-checkpoints"]);
    assert_eq!(o.status.code(), Some(1), "collect with cells missing exits 1: {}", String::from_utf8_lossy(&o.stderr));
    let partial: serde_json::Value = serde_json::from_str(&read(&bk.join("study.json"))).unwrap();
    let running = partial["in_progress"].as_array().cloned().unwrap_or_default();
    assert_eq!(running.len(), 1, "one cell in progress: {running:?}");
    assert_eq!((running[0]["index"].as_u64(), running[0]["epochs"].as_array().map(Vec::len), running[0]["epochs_planned"].as_u64()), (Some(9), Some(1), Some(2)));
    assert_eq!(partial["cells_done"].as_u64(), Some(9), "the unfinished cell is not among the cells");
    let md = read(&bk.join("report.md"));
    assert!(md.contains("## Cells in progress (in no statistic)") && md.contains("| `fashion-mnist/level2/torch/seed2` | 1 of 2 |"), "report.md on the running cell:\n{md}");
    assert!(bk.join("work/0009/checkpoint.npz").exists() && bk.join("work/0009/progress.json").exists(), "--with-checkpoints copies the work folder");
    let moved = root.join("b-moved");
    let o = study(&["restore", bk.join("study.json").to_str().unwrap(), "--out", moved.to_str().unwrap()]);
    ok(&o, "restore of a report with a cell in progress");
    assert!(String::from_utf8_lossy(&o.stdout).contains("cell 9 at epoch 1"), "{}", String::from_utf8_lossy(&o.stdout));
    let o = study(&["--out", moved.to_str().unwrap(), "--resume"]);
    ok(&o, "--resume of the restored folder");
    assert!(String::from_utf8_lossy(&o.stderr).contains("from epoch 1") || String::from_utf8_lossy(&o.stdout).contains("from epoch 1"), "the restored cell resumes from its checkpoint:\n{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read(&moved.join("study.json")), study_a, "restored from a report with a checkpoint and resumed: the uninterrupted study.json");
    let o = study(&["--preset", t, "--out", b.to_str().unwrap(), "--resume"]);
    ok(&o, "--resume after kill -9");
    assert_eq!(read(&b.join("study.json")), study_a, "study.json after kill -9 + --resume equals the uninterrupted one");

    // C: every cell on its own, into two folders (as cluster tasks would), merged by collect.
    let (c1, c2, c3) = (root.join("c1"), root.join("c2"), root.join("c3"));
    for i in 0..16 {
        let dir = if i % 2 == 0 { &c1 } else { &c2 };
        let o = study(&["--preset", t, "--out", dir.to_str().unwrap(), "--cell", &i.to_string()]);
        ok(&o, &format!("--cell {i}"));
        if i == 0 {
            // Each epoch is logged once, after its checkpoint, with the numbers its record keeps.
            let (err, rec) = (String::from_utf8_lossy(&o.stderr).to_string(), read(&c1.join("cells/0000.json")));
            let rec: serde_json::Value = serde_json::from_str(&rec).unwrap();
            for (k, e) in rec["epochs"].as_array().unwrap().iter().enumerate() {
                let (loss, acc) = (e["test_loss"].as_f64().unwrap(), 100.0 * e["test_acc"].as_f64().unwrap());
                let head = format!("fashion-mnist/level0/torch/seed1: epoch {}/2 done (checkpointed): ", k + 1);
                let lines: Vec<&str> = err.lines().filter(|l| l.starts_with(&head)).collect();
                assert_eq!(lines.len(), 1, "one line for epoch {}:\n{err}", k + 1);
                let (tail, rest) = (if k == 0 { "; 1 to go, ETA 0:00:" } else { "; the last" }, format!("| test loss {loss:.4} acc {acc:.2}% |"));
                assert!(lines[0].contains(&rest) && lines[0].contains(tail), "epoch {} logged with its record's test loss and accuracy ({rest}) and what is left ({tail}):\n{}", k + 1, lines[0]);
            }
        }
    }
    let o = study(&["collect", c1.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "collect of half the cells exits 1");
    assert!(String::from_utf8_lossy(&o.stderr).contains("8 planned cells have no result"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = study(&["collect", c1.to_str().unwrap(), c2.to_str().unwrap(), "--out", c3.to_str().unwrap()]);
    ok(&o, "collect");
    assert_eq!(read(&c3.join("study.json")), study_a, "cells run one at a time and merged give the same study.json");

    // Bad input: one line, exit 2.
    let bad = root.join("bad.toml");
    std::fs::write(&bad, format!("{TINY}momentum = 0.9\n")).unwrap();
    for (args, needle) in [
        (vec!["--preset", "nope"], "--preset"),
        (vec!["--preset", bad.to_str().unwrap()], "momentum"),
        (vec!["--preset", t, "--out", a.to_str().unwrap(), "--cell", "16"], "--cell"),
        (vec!["--out", root.join("empty").to_str().unwrap(), "--cell", "0"], "--preset"),
    ] {
        let o = study(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && err.trim().lines().count() == 1, "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// 4 cells at level 0, so the cluster's part stays short.
const CLUSTER: &str = r#"
name = "cluster"
datasets = ["fashion-mnist"]
levels = [0]
seeds = [1, 2]
epochs = 2
limit_train = 400
limit_test = 200
variants = ["torch", "jax+init"]
"#;

fn cluster_up() -> bool {
    std::process::Command::new("sinfo").arg("-h").output().map(|o| o.status.success() && !o.stdout.is_empty()).unwrap_or(false)
}

/// Whether the one-node cluster is up. .ci/run starts it and sets QCREEP_REQUIRE_SLURM=1:
/// there, no cluster is a failure. Elsewhere the test says loudly that it did not run.
fn cluster_or_skip(test: &str) -> bool {
    if cluster_up() {
        return true;
    }
    assert!(std::env::var_os("QCREEP_REQUIRE_SLURM").is_none(), "QCREEP_REQUIRE_SLURM is set but `sinfo` finds no Slurm cluster");
    eprintln!("SKIPPED {test}: no Slurm cluster here (sinfo fails); .ci/run starts one (.ci/slurm-up)");
    false
}

#[test]
fn slurm_job_arrays_give_the_local_study() {
    if !cluster_or_skip("slurm_job_arrays_give_the_local_study") {
        return;
    }
    need_fashion_mnist();
    let root = tmpdir("slurm");
    let toml = root.join("cluster.toml");
    std::fs::write(&toml, CLUSTER).unwrap();
    let t = toml.to_str().unwrap();
    let (local, remote) = (root.join("local"), root.join("remote"));
    ok(&study(&["--preset", t, "--out", local.to_str().unwrap()]), "local run");
    let o = study(&["--preset", t, "--out", remote.to_str().unwrap(), "--emit", "slurm"]);
    ok(&o, "--emit slurm");
    let o = std::process::Command::new("bash").arg(remote.join("slurm/submit.sh")).env("QCREEP_FIXTURES", "/nonexistent").output().unwrap();
    ok(&o, "submit.sh");
    let ids: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect();
    assert_eq!(ids.len(), 2, "one array (level 0) and the collect job: {ids:?}");
    wait_for(&ids);
    let logs = || std::fs::read_dir(remote.join("slurm/logs")).unwrap().filter_map(|e| e.ok()).map(|e| format!("{}:\n{}", e.path().display(), read(&e.path()))).collect::<Vec<_>>().join("\n");
    assert!(remote.join("study.json").exists(), "the collect job wrote no study.json; task logs:\n{}", logs());
    let want = read(&local.join("study.json"));
    assert_eq!(read(&remote.join("study.json")), want, "the cluster's study.json equals the local one; logs:\n{}", logs());
    for i in 0..4 {
        assert!(remote.join(format!("slurm/logs/cell-{i}.out")).exists(), "an output file per task");
    }
    // A failed cell (its record gone) is resubmitted alone by rerunning submit.sh.
    let before = std::time::SystemTime::now();
    std::thread::sleep(Duration::from_millis(50));
    std::fs::remove_file(remote.join("cells/0002.json")).unwrap();
    std::fs::remove_file(remote.join("study.json")).unwrap();
    let o = std::process::Command::new("bash").arg(remote.join("slurm/submit.sh")).env("QCREEP_FIXTURES", "/nonexistent").output().unwrap();
    ok(&o, "submit.sh again");
    let ids: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect();
    assert_eq!(ids.len(), 2, "the missing cell's array and the collect job: {ids:?}");
    wait_for(&ids);
    let modified = |i: usize| std::fs::metadata(remote.join(format!("cells/{i:04}.json"))).unwrap().modified().unwrap();
    assert!(modified(2) > before && (0..4).filter(|&i| i != 2).all(|i| modified(i) < before), "only cell 2 ran again");
    assert_eq!(read(&remote.join("study.json")), want, "after resubmission; logs:\n{}", logs());
    let _ = std::fs::remove_dir_all(&root);
}

/// Wait until none of the jobs is queued or running.
fn wait_for(ids: &[String]) {
    let start = Instant::now();
    loop {
        let q = std::process::Command::new("squeue").args(["-h", "-j", &ids.join(",")]).output().unwrap();
        if String::from_utf8_lossy(&q.stdout).trim().is_empty() {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(600), "the jobs did not finish in 10 minutes:\n{}", String::from_utf8_lossy(&q.stdout));
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// Level 2, both anchors (complex and real parameters), 2 epochs on 400 images.
const READOUT: &str = r#"
name = "readout"
datasets = ["fashion-mnist"]
levels = [2]
seeds = [1]
epochs = 2
limit_train = 400
limit_test = 200
variants = ["torch", "jax"]
"#;

#[test]
fn level2_readout_and_its_floor_on_trained_models() {
    // The floor of `qcreep_train::readout` against real trained models: the measured test loss
    // is never below the bound with each image's own ‖ψ‖², and with real parameters (‖ψ‖ = 1)
    // never below the unit-norm floor; the readout's own loss is the test loss.
    need_fashion_mnist();
    let root = tmpdir("readout");
    let toml = root.join("readout.toml");
    std::fs::write(&toml, READOUT).unwrap();
    let out = root.join("run");
    ok(&study(&["--preset", toml.to_str().unwrap(), "--out", out.to_str().unwrap()]), "readout study");
    let report: serde_json::Value = serde_json::from_str(&read(&out.join("study.json"))).unwrap();
    let mut failures = Vec::new();
    for c in report["cells"].as_array().unwrap() {
        let id = c["id"].as_str().unwrap();
        let real = c["config"]["param_dtype"] == "real";
        for e in c["epochs"].as_array().unwrap() {
            let r = &e["readout"];
            let f = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{id}: readout.{k} missing in {e}"));
            let loss = e["test_loss"].as_f64().unwrap();
            if (f("loss") - loss).abs() > 1e-4 * loss.abs().max(1.0) {
                failures.push(format!("{id}: readout loss {} vs test loss {loss} (relative 1e-4)", f("loss")));
            }
            if loss < f("ce_floor") - 1e-6 {
                failures.push(format!("{id}: test loss {loss} below the norm-aware floor {}", f("ce_floor")));
            }
            if real {
                if (f("psi_norm_sq_min") - 1.0).abs() > 1e-4 || (f("psi_norm_sq_max") - 1.0).abs() > 1e-4 {
                    failures.push(format!("{id}: real parameters but ‖ψ‖² in [{}, {}] (|·−1| ≤ 1e-4 in f32)", f("psi_norm_sq_min"), f("psi_norm_sq_max")));
                }
                if loss < f("ce_floor_unit") - 1e-4 {
                    failures.push(format!("{id}: real parameters but test loss {loss} below the unit-norm floor {}", f("ce_floor_unit")));
                }
            }
            if !(f("logit_range") > 0.0 && f("logit_std") >= 0.0) || r["bias"].as_array().map_or(0, Vec::len) != 10 {
                failures.push(format!("{id}: implausible readout {r}"));
            }
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
    let _ = std::fs::remove_dir_all(&root);
}

/// One level-2 cell long enough (3,000 images at one thread: seconds) for a second process to
/// find it claimed.
const CLAIM: &str = r#"
name = "claim"
datasets = ["fashion-mnist"]
levels = [2]
seeds = [1]
epochs = 1
limit_train = 3000
limit_test = 100
variants = ["jax"]
"#;

#[test]
fn a_claimed_cell_is_refused_and_a_dead_claim_taken_over() {
    need_fashion_mnist();
    let root = tmpdir("claim");
    let toml = root.join("claim.toml");
    std::fs::write(&toml, CLAIM).unwrap();
    let out = root.join("run");
    let (t, o) = (toml.to_str().unwrap(), out.to_str().unwrap());
    // A claim left by a process that is gone (a pid no process has, this host): taken over.
    let claims = out.join("claims");
    std::fs::create_dir_all(&claims).unwrap();
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap().trim().to_string();
    std::fs::write(claims.join("0000.json"), format!(r#"{{"schema":"qcreep.study-claim/1","cell":"x","host":"{host}","pid":4194303,"pid_start":1,"job":null,"claimed_at":0}}"#)).unwrap();
    let mut first = bin().args(["study", "--preset", t, "--out", o, "--cell", "0"]).env("QCREEP_FIXTURES", "/nonexistent").env("RAYON_NUM_THREADS", "1").stderr(std::process::Stdio::piped()).spawn().unwrap();
    // Wait until the first process holds the cell (its claim replaced the dead one).
    let start = Instant::now();
    while !read_opt(&claims.join("0000.json")).contains(&format!("\"pid\": {}", first.id())) {
        assert!(start.elapsed() < Duration::from_secs(60), "the first process did not claim the cell");
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = study(&["--preset", t, "--out", o, "--cell", "0"]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(3), "a held cell is refused with status 3:\n{err}");
    assert!(err.contains(&format!("claimed by process {} on host {host}", first.id())), "the refusal names the holder:\n{err}");
    let status = first.wait().unwrap();
    let mut first_err = String::new();
    std::io::Read::read_to_string(first.stderr.as_mut().unwrap(), &mut first_err).unwrap();
    assert!(status.success(), "the holder finished:\n{first_err}");
    assert!(first_err.contains("took over a stale claim of process 4194303"), "the holder says it took the dead claim over:\n{first_err}");
    assert!(out.join("cells/0000.json").exists() && !claims.join("0000.json").exists(), "the cell is finished and its claim released");
    let _ = std::fs::remove_dir_all(&root);
}

fn read_opt(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

#[test]
fn slurm_two_tasks_for_one_cell_one_runs_one_refuses() {
    // submit.sh resubmits unfinished cells, so a cell still running on a slow node can get a
    // second task: the claim lets one run and the other refuse, naming the holder.
    if !cluster_or_skip("slurm_two_tasks_for_one_cell_one_runs_one_refuses") {
        return;
    }
    need_fashion_mnist();
    let root = tmpdir("slurm-claim");
    let toml = root.join("claim.toml");
    std::fs::write(&toml, CLAIM).unwrap();
    let dir = root.join("run");
    ok(&study(&["--preset", toml.to_str().unwrap(), "--out", dir.to_str().unwrap(), "--emit", "slurm"]), "--emit slurm");
    // Two array tasks for cell 0, one CPU each so that both run at once on the one node, each
    // with an output file of its own.
    let logs = dir.join("slurm/logs");
    let submit = |tag: &str| {
        let o = std::process::Command::new("sbatch")
            .args(["--parsable", "--array=0", "--cpus-per-task=1"])
            .arg(format!("--output={}/dup-{tag}-%A_%a.out", logs.display()))
            .arg(format!("--error={}/dup-{tag}-%A_%a.out", logs.display()))
            .arg(dir.join("slurm/level2.sbatch"))
            .output()
            .unwrap();
        ok(&o, "sbatch");
        String::from_utf8_lossy(&o.stdout).trim().to_string()
    };
    let (a, b) = (submit("a"), submit("b"));
    wait_for(&[a.clone(), b.clone()]);
    let text = |tag: &str, id: &str| read(&logs.join(format!("dup-{tag}-{id}_0.out")));
    let (ta, tb) = (text("a", &a), text("b", &b));
    let ran = |t: &str| t.contains("epoch 1/1 done");
    let refused = |t: &str, other: &str| t.contains("not started: it is claimed by process") && t.contains(&format!("(Slurm job {other}_0)"));
    assert!((ran(&ta) && refused(&tb, &a)) || (ran(&tb) && refused(&ta, &b)), "one task trains the cell, the other refuses naming the first's job:\n--- task {a}:\n{ta}\n--- task {b}:\n{tb}");
    assert!(dir.join("cells/0000.json").exists() && !dir.join("claims/0000.json").exists(), "the cell is finished once and its claim released");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn two_workers_on_one_folder_give_the_study_of_one() {
    need_fashion_mnist();
    let root = tmpdir("workers");
    let toml = root.join("w.toml");
    std::fs::write(&toml, TINY.replace("levels = [0, 2]", "levels = [0]")).unwrap();
    let t = toml.to_str().unwrap();
    let (one, two) = (root.join("one"), root.join("two"));
    ok(&study(&["--preset", t, "--out", one.to_str().unwrap()]), "one worker");
    let o = study(&["--preset", t, "--out", two.to_str().unwrap(), "--workers", "2"]);
    ok(&o, "two workers");
    assert_eq!(read(&two.join("study.json")), read(&one.join("study.json")), "the same study.json");
    let log = read(&two.join("workers/1.log"));
    assert!(log.contains("fashion-mnist/level0/"), "the second worker ran cells: {log}");
    assert_eq!(std::fs::read_dir(two.join("claims")).unwrap().count(), 0, "every claim released");
    let o = study(&["--preset", t, "--out", root.join("zero").to_str().unwrap(), "--workers", "0"]);
    assert_eq!(o.status.code(), Some(2), "--workers 0 is bad input");
    let _ = std::fs::remove_dir_all(&root);
}

/// The readout-scale control's pair: the torch-protocol cell with real parameters, 2 epochs on
/// 40 images (one step an epoch), and its anchor.
const CONTROL: &str = r#"
name = "control"
datasets = ["fashion-mnist"]
levels = [2]
seeds = [1]
epochs = 2
limit_train = 40
limit_test = 20
variants = ["torch", "torch+param_dtype"]
"#;

/// `qcreep study control` as a user runs it: a `--readout-scale` run of a cell's configuration
/// finds that cell and its anchor; its first step is the cell's first step to the bit (at `s = 1`
/// the same model; one step an epoch, so epoch 1's train loss and accuracy are that step's); the
/// report, JSON and plots are written; a pair still training or not started is found by the
/// design and the seed compared with its anchor only; a run without the scale, a run no cell of
/// the design pairs with, a design that does not read, a truncated study.json and a metrics.json
/// short of its epochs are refused with exit 2 and nothing written.
#[test]
fn the_readout_scale_control_pairs_with_its_cell_to_the_bit() {
    need_fashion_mnist();
    let root = tmpdir("control");
    let toml = root.join("control.toml");
    std::fs::write(&toml, CONTROL).unwrap();
    let sdir = root.join("study");
    ok(&study(&["--preset", toml.to_str().unwrap(), "--out", sdir.to_str().unwrap()]), "control study");
    let train = |out: &Path, extra: &[&str]| {
        let mut a = vec!["train", "--dataset", "fashion-mnist", "--level", "2", "--protocol", "torch", "--param-dtype", "real", "--seed", "1", "--subset-seed", "1701", "--limit-train", "40", "--limit-test", "20", "--epochs", "2"];
        a.extend_from_slice(extra);
        bin().args(&a).arg("--out").arg(out).output().unwrap()
    };
    let run = root.join("scaled");
    ok(&train(&run, &["--readout-scale"]), "the control run");
    let out = root.join("report");
    let sj = sdir.join("study.json");
    let control = |s: &Path, r: &Path, o: &Path| study(&["control", "--study", s.to_str().unwrap(), "--run", r.to_str().unwrap(), "--out", o.to_str().unwrap()]);
    ok(&control(&sj, &run, &out), "study control");
    let c: serde_json::Value = serde_json::from_str(&read(&out.join("control.json"))).unwrap();
    let cell: serde_json::Value = serde_json::from_str(&read(&sj)).unwrap();
    let pair = cell["cells"].as_array().unwrap().iter().find(|c| c["variant"] == "torch+param_dtype").unwrap();
    let mut failures = Vec::new();
    let r = &c["runs"][0];
    if c["schema"] != "qcreep.control/3" || r["pair"] != pair["id"] || r["anchor"] != "fashion-mnist/level2/torch/seed1" || r["epochs"].as_array().map(Vec::len) != Some(2) {
        failures.push(format!("control.json: schema {}, pair {}, anchor {}, {} epochs", c["schema"], r["pair"], r["anchor"], r["epochs"].as_array().map_or(0, Vec::len)));
    }
    for k in ["train_loss", "train_acc"] {
        let (mine, theirs) = (&r["epochs"][0]["control"][k], &pair["epochs"][0][k]);
        if mine != theirs || !mine.is_number() {
            failures.push(format!("epoch 1 {k}: control {mine} against the pair's {theirs} (one step at s = 1: the same bits)"));
        }
    }
    if r["epochs"][1]["scale"].as_f64().is_none_or(|s| s == 1.0) || r["epochs"][1]["pair"]["test_acc"] != pair["epochs"][1]["test_acc"] {
        failures.push(format!("epoch 2: {}", r["epochs"][1]));
    }
    // epochs.csv: the control and its pair and anchor on each of the 2 epochs, the pair's as
    // study.json has them.
    let csv = read(&out.join("epochs.csv"));
    let sides: Vec<(String, String, String)> = csv.lines().skip(1).map(|l| {
        let f: Vec<&str> = l.split(',').collect();
        (f[6].to_string(), f[7].to_string(), f[12].to_string())
    }).collect();
    for epoch in 1..=2 {
        for side in ["control", "pair", "anchor"] {
            if !sides.iter().any(|(e, s, _)| e == &epoch.to_string() && s == side) {
                failures.push(format!("epochs.csv: no {side} row at epoch {epoch}:\n{csv}"));
            }
        }
        let pair_acc = sides.iter().find(|(e, s, _)| e == &epoch.to_string() && s == "pair").and_then(|r| r.2.parse::<f64>().ok());
        if pair_acc != pair["epochs"][epoch - 1]["test_acc"].as_f64() {
            failures.push(format!("epochs.csv: the pair's test accuracy at epoch {epoch} {pair_acc:?}, study.json {}", pair["epochs"][epoch - 1]["test_acc"]));
        }
    }
    let md = read(&out.join("report.md"));
    if !md.contains("descriptive") || !md.contains("| 2 |") {
        failures.push(format!("report.md:\n{md}"));
    }
    let plots = std::fs::read_dir(out.join("plots")).map(|d| d.count()).unwrap_or(0);
    if plots != 4 {
        failures.push(format!("{plots} plots, expected 4 (test and train accuracy and loss)"));
    }
    // A stale plot of an earlier report in the folder (another numbering of the runs) is
    // removed; the report's own are kept.
    let stale = out.join("plots/run7-fashion-mnist-level2-seed1-test_acc.svg");
    std::fs::write(&stale, "<svg/>").unwrap();
    ok(&control(&sj, &run, &out), "study control again");
    let plots_again = std::fs::read_dir(out.join("plots")).map(|d| d.count()).unwrap_or(0);
    if stale.exists() || plots_again != 4 {
        failures.push(format!("rerun into the same folder: stale plot kept {}, {plots_again} plots", stale.exists()));
    }
    // The pair still training (moved to the study's cells in progress at epoch 1 of 2, as a
    // collect of a running study writes it): paired by the design's configuration of that cell,
    // its epoch 1 beside the control's; the seed is compared with its anchor only.
    let running = root.join("running.json");
    let mut v = cell.clone();
    let mut p = pair.clone();
    p["epochs"].as_array_mut().unwrap().truncate(1);
    let keep = ["index", "id", "dataset", "level", "variant", "anchor", "factor", "seed", "initial_drift", "epochs"];
    p.as_object_mut().unwrap().retain(|k, _| keep.contains(&k.as_str()));
    p["epochs_planned"] = serde_json::json!(2);
    v["cells"].as_array_mut().unwrap().retain(|c| c["variant"] != "torch+param_dtype");
    v["in_progress"] = serde_json::json!([p]);
    std::fs::write(&running, serde_json::to_string(&v).unwrap()).unwrap();
    let out_running = root.join("report-running");
    ok(&control(&running, &run, &out_running), "study control with the pair in progress");
    let c: serde_json::Value = serde_json::from_str(&read(&out_running.join("control.json"))).unwrap();
    let (r, g) = (&c["runs"][0], &c["together"][0]);
    if r["pair"] != pair["id"] || r["epochs"][0]["pair"]["test_acc"] != pair["epochs"][0]["test_acc"] || !r["epochs"][1]["pair"].is_null() {
        failures.push(format!("paired with the cell in progress: pair {}, epochs {}", r["pair"], r["epochs"]));
    }
    let sides: Vec<(String, Vec<u64>)> = g["comparisons"].as_array().unwrap().iter().map(|c| (c["against"].as_str().unwrap().to_string(), c["seeds"].as_array().unwrap().iter().filter_map(|s| s.as_u64()).collect())).collect();
    if g["left_out"][0]["compared_with"] != "anchor" || sides.iter().any(|(a, s)| s.len() != usize::from(a == "anchor")) {
        failures.push(format!("seed 1 with its pair at epoch 1 of 2: left out {}, comparisons' seeds {sides:?}", g["left_out"]));
    }
    // The pair not started (no record at all): paired by the design, no epoch of it beside the
    // control's, compared with the anchor only.
    let not_started = root.join("not-started.json");
    let mut w = cell.clone();
    w["cells"].as_array_mut().unwrap().retain(|c| c["variant"] != "torch+param_dtype");
    std::fs::write(&not_started, serde_json::to_string(&w).unwrap()).unwrap();
    let out_planned = root.join("report-planned");
    ok(&control(&not_started, &run, &out_planned), "study control with the pair not started");
    let c: serde_json::Value = serde_json::from_str(&read(&out_planned.join("control.json"))).unwrap();
    let (r, g) = (&c["runs"][0], &c["together"][0]);
    if r["pair"] != pair["id"] || r["epochs"].as_array().unwrap().iter().any(|e| !e["pair"].is_null()) || g["left_out"][0]["compared_with"] != "anchor" {
        failures.push(format!("paired with the planned cell: pair {}, left out {}", r["pair"], g["left_out"]));
    }
    // The same with a design that does not read: the cells in progress cannot be searched, and
    // the refusal says why.
    let undesigned = root.join("undesigned.json");
    v["design"] = serde_json::json!({ "levels": "two" });
    std::fs::write(&undesigned, serde_json::to_string(&v).unwrap()).unwrap();
    // Refusals: exit 2, one named reason, nothing written.
    let plain = root.join("plain");
    ok(&train(&plain, &[]), "a run without the scale");
    let bad_study = root.join("bad.json");
    std::fs::write(&bad_study, &read(&sj)[..200]).unwrap();
    // A run of a seed the design does not have: no cell, planned or run, is its pair.
    let stranger = root.join("stranger");
    std::fs::create_dir_all(&stranger).unwrap();
    let mut mv: serde_json::Value = serde_json::from_str(&read(&run.join("metrics.json"))).unwrap();
    mv["config"]["seed"] = serde_json::json!(9);
    std::fs::write(stranger.join("metrics.json"), serde_json::to_string(&mv).unwrap()).unwrap();
    // A metrics.json that claims more epochs than it holds.
    let short = root.join("short");
    std::fs::create_dir_all(&short).unwrap();
    let mut mv: serde_json::Value = serde_json::from_str(&read(&run.join("metrics.json"))).unwrap();
    mv["epochs_completed"] = serde_json::json!(5);
    std::fs::write(short.join("metrics.json"), serde_json::to_string(&mv).unwrap()).unwrap();
    for (s, r, needle) in [(&sj, &plain, "not a readout-scale run"), (&bad_study, &run, "not a qcreep.study/2 file"), (&sj, &stranger, "no cell of"), (&undesigned, &run, "its cells in progress and not yet started were not searched"), (&sj, &short, "epochs_completed is 5 but the metrics hold [2, 2, 2, 2] values")] {
        let o_dir = root.join("refused");
        let o = control(s, r, &o_dir);
        let err = String::from_utf8_lossy(&o.stderr);
        if o.status.code() != Some(2) || !err.contains(needle) || o_dir.exists() {
            failures.push(format!("{needle}: exit {:?}, wrote {}: {err}", o.status.code(), o_dir.exists()));
        }
    }
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
    let _ = std::fs::remove_dir_all(&root);
}
