//! Study files (TOML) are read like every other input: a wrong key, type or value is an error
//! that names it, never a panic; the presets are valid; the Slurm scripts are valid shell and
//! name every cell once.
use proptest::prelude::*;
use qcreep_study::{StudyDir, StudySpec, emit_slurm};

const GOOD: &str = r#"
name = "mine"
datasets = ["fashion-mnist"]
levels = [0, 2]
seeds = [1, 2, 3]
epochs = 3
limit_train = 500
limit_test = 100
variants = ["torch", "jax", "torch+init"]
"#;

#[test]
fn presets_are_valid_and_sized_as_documented() {
    let q = StudySpec::preset("quick").unwrap();
    q.validate().unwrap();
    assert_eq!(q.plan().len(), 2 * 12 * 3, "quick: levels 0 and 2, every variant, 3 seeds");
    assert!(q.design.seeds.len() >= 3 && q.design.levels.contains(&0) && q.design.levels.contains(&2));
    let p = StudySpec::preset("paper").unwrap();
    p.validate().unwrap();
    assert_eq!(p.plan().len(), 3 * 3 * 12 * 5);
    assert_eq!(p.design.epochs, None, "the paper preset trains each protocol's epochs");
    assert!(StudySpec::preset("slow").is_none());
    // first-epoch: both anchors × 5 seeds on all three datasets at levels 0–2, then the 10
    // one-factor variants × 3 seeds on Fashion-MNIST; one epoch, full data.
    let f = StudySpec::preset("first-epoch").unwrap();
    f.validate().unwrap();
    let cells = f.plan();
    assert_eq!(cells.len(), 3 * 3 * 2 * 5 + 3 * 10 * 3);
    assert_eq!((f.design.epochs, f.design.limit_train, f.design.limit_test), (Some(1), None, None));
    let count = |pred: &dyn Fn(&qcreep_study::design::Cell) -> bool| cells.iter().filter(|c| pred(c)).count();
    assert_eq!(count(&|c| c.variant.factor.is_none()), 90, "anchors: 3 datasets × 3 levels × 2 × 5 seeds");
    assert_eq!(count(&|c| c.variant.factor.is_some() && c.dataset == "fashion-mnist" && c.seed <= 3), 90, "variants on Fashion-MNIST only, seeds 1–3");
    assert!(cells.iter().enumerate().all(|(i, c)| c.index == i), "indices are positions");
    let mut ids: Vec<&str> = cells.iter().map(|c| c.id.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), cells.len(), "every cell once");
    // horizon: level 2, 3 epochs, anchors and param_dtype variants before protocol and init.
    let h = StudySpec::preset("horizon").unwrap();
    h.validate().unwrap();
    let names: Vec<String> = h.plan().iter().map(|c| c.variant.name.clone()).collect();
    assert_eq!(names.len(), 24);
    assert_eq!(&names[..12].iter().map(String::as_str).collect::<Vec<_>>(), &["torch", "torch", "torch", "jax", "jax", "jax", "torch+param_dtype", "torch+param_dtype", "torch+param_dtype", "jax+param_dtype", "jax+param_dtype", "jax+param_dtype"]);
    assert_eq!(h.design.epochs, Some(3));
}

#[test]
fn blocks_in_a_study_file() {
    let text = format!("{GOOD}\n[[blocks]]\ndatasets = [\"mnist\"]\nlevels = [1]\nvariants = [\"jax\", \"jax+init\"]\nseeds = [7]\n");
    let s = StudySpec::from_toml(&text, "blocks.toml").unwrap();
    let cells = s.plan();
    assert_eq!(cells.len(), 2 * 3 * 3 + 2, "the grid, then the block");
    assert_eq!(cells.last().unwrap().id, "mnist/level1/jax+init/seed7");
    // A block that repeats grid cells plans them once.
    let dup = format!("{GOOD}\n[[blocks]]\ndatasets = [\"fashion-mnist\"]\nlevels = [0]\nvariants = [\"torch\"]\nseeds = [1, 9]\n");
    assert_eq!(StudySpec::from_toml(&dup, "dup.toml").unwrap().plan().len(), 2 * 3 * 3 + 1);
    for (bad, key) in [("variants = [\"torch+lr\"]", "blocks[0].variants"), ("variants = []", "blocks[0].variants"), ("speed = 1\nvariants = [\"jax\"]", "speed")] {
        let text = format!("{GOOD}\n[[blocks]]\ndatasets = [\"mnist\"]\nlevels = [1]\nseeds = [7]\n{bad}\n");
        let e = StudySpec::from_toml(&text, "b.toml").unwrap_err().to_string();
        assert!(e.starts_with("b.toml") && e.contains(key), "{bad}: {e}");
    }
}

#[test]
fn a_good_file_parses() {
    let s = StudySpec::from_toml(GOOD, "good.toml").unwrap();
    assert_eq!((s.name.as_str(), s.design.epochs, s.design.subset_seed, s.device.as_str(), s.dtype.as_str()), ("mine", Some(3), 1701, "flex", "f32"));
    assert_eq!(s.plan().len(), 2 * 3 * 3);
    let p = StudySpec::from_toml(&GOOD.replace("epochs = 3", "epochs = \"protocol\""), "p.toml").unwrap();
    assert_eq!(p.design.epochs, None);
}

#[test]
fn bad_files_name_the_key() {
    let cases: [(&str, String, &str); 11] = [
        ("unknown key", format!("{GOOD}\nlearning_rate = 0.1\n"), "learning_rate"),
        ("wrong type", GOOD.replace("levels = [0, 2]", "levels = \"all\""), "levels"),
        ("level out of range", GOOD.replace("levels = [0, 2]", "levels = [3]"), "levels"),
        ("unknown dataset", GOOD.replace("fashion-mnist", "imagenet"), "datasets"),
        ("repeated seed", GOOD.replace("seeds = [1, 2, 3]", "seeds = [1, 1]"), "seeds"),
        ("zero epochs", GOOD.replace("epochs = 3", "epochs = 0"), "epochs"),
        ("bad epochs word", GOOD.replace("epochs = 3", "epochs = \"many\""), "epochs"),
        ("zero sample", GOOD.replace("limit_test = 100", "limit_test = 0"), "limit_test"),
        ("unknown variant", GOOD.replace("\"torch+init\"", "\"torch+lr\""), "variants"),
        ("missing name", GOOD.replace("name = \"mine\"", ""), "name"),
        ("bad device", format!("{GOOD}device = \"tpu\"\n"), "device"),
    ];
    let mut failures = Vec::new();
    for (what, text, key) in &cases {
        match StudySpec::from_toml(text, "bad.toml") {
            Ok(_) => failures.push(format!("{what}: accepted")),
            Err(e) => {
                let m = e.to_string();
                if !m.contains(key) || !m.starts_with("bad.toml") {
                    failures.push(format!("{what}: error {m:?} does not name {key:?} and the file"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Cases: `QCREEP_FUZZ_CASES` (default 10,000), as for every other reader (data/tests/fuzz.rs).
fn cases() -> u32 {
    std::env::var("QCREEP_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(10_000)
}

/// A mutation of the good file: truncate, overwrite a byte, insert bytes.
fn mutate(seed: &[u8], ms: &[(u8, usize, Vec<u8>)]) -> Vec<u8> {
    let mut v = seed.to_vec();
    for (kind, i, bytes) in ms {
        let n = v.len().max(1);
        match kind % 3 {
            0 => v.truncate(i % n),
            1 if !v.is_empty() => v[i % n] = bytes.first().copied().unwrap_or(0),
            _ => {
                let at = i % (v.len() + 1);
                v.splice(at..at, bytes.iter().copied());
            }
        }
    }
    v
}

fn check(bytes: &[u8]) -> Result<(), TestCaseError> {
    let text = String::from_utf8_lossy(bytes);
    match StudySpec::from_toml(&text, "f.toml") {
        Ok(s) => prop_assert!(s.validate().is_ok(), "accepted an invalid spec"),
        Err(e) => prop_assert!(e.to_string().starts_with("f.toml"), "error does not name the file: {e}"),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]
    /// Arbitrary bytes: an error naming the file, or a valid spec; never a panic.
    #[test]
    fn fuzzed_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        check(&bytes)?;
    }

    /// Mutations of a good file (values, keys and brackets broken one byte at a time).
    #[test]
    fn mutated_files_never_panic(ms in proptest::collection::vec((any::<u8>(), any::<usize>(), proptest::collection::vec(any::<u8>(), 1..8)), 1..4)) {
        check(&mutate(GOOD.as_bytes(), &ms))?;
    }
}

#[test]
fn slurm_scripts_are_valid_shell_and_cover_every_cell() {
    let spec = StudySpec::from_toml(GOOD, "good.toml").unwrap();
    let root = std::env::temp_dir().join(format!("qcreep-slurm-emit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dir = StudyDir::new(&root);
    dir.prepare(&spec).unwrap();
    let exe = std::env::current_exe().unwrap();
    let files = emit_slurm(&spec, &dir, &exe).unwrap();
    let names: Vec<String> = files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["level0.sbatch", "level2.sbatch", "collect.sbatch", "submit.sh"]);
    let mut failures = Vec::new();
    for f in &files {
        let out = std::process::Command::new("bash").arg("-n").arg(f).output().unwrap();
        if !out.status.success() {
            failures.push(format!("{}: bash -n: {}", f.display(), String::from_utf8_lossy(&out.stderr)));
        }
    }
    let l2 = std::fs::read_to_string(&files[1]).unwrap();
    for want in ["#SBATCH --mem=4096M", "#SBATCH --cpus-per-task=2", "--cell \"$SLURM_ARRAY_TASK_ID\"", "cell-%a.out"] {
        if !l2.contains(want) {
            failures.push(format!("level2.sbatch lacks {want:?}"));
        }
    }
    // submit.sh lists each level's cells once, by index.
    let submit = std::fs::read_to_string(&files[3]).unwrap();
    for level in [0u8, 2] {
        let want: Vec<String> = spec.plan().iter().filter(|c| c.level == level).map(|c| c.index.to_string()).collect();
        if !submit.contains(&format!("submit_level {level} \"{}\"", want.join(" "))) {
            failures.push(format!("submit.sh does not list level {level}'s cells {want:?}"));
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `--plan`'s cost to finish credits the epochs an unfinished cell has checkpointed, and measures
/// its kind's rate from them: a cell half done at 100 CPU s an epoch leaves half of its cost, and
/// the other cells of its kind are costed at that rate instead of the built-in one. Without a
/// recorded CPU time the epochs are still credited, at the built-in rate.
#[test]
fn the_estimate_credits_the_epochs_an_unfinished_cell_has_done() {
    use qcreep_study::{CellProgressSoFar, default_cost, estimate};
    use std::collections::BTreeMap;
    let spec = StudySpec::preset("final-level2").unwrap();
    let plan = spec.plan();
    let none = estimate(&spec, &BTreeMap::new(), &BTreeMap::new());
    assert_eq!((none.len(), none[0].in_progress, none[0].done), (1, 0, 0));
    let cfg0 = spec.config(&plan[0]);
    let kind = |c: &qcreep_study::design::Cell| {
        let k = spec.config(c);
        (k.level, format!("{:?}", k.param_dtype), k.batch)
    };
    let same = plan.iter().filter(|c| kind(c) == kind(&plan[0])).count();
    assert!(same >= 2 && same < plan.len(), "cell 0's kind has {same} of {} cells", plan.len());
    let half = cfg0.epochs / 2;
    assert!(half > 0 && cfg0.epochs % 2 == 0);
    let (cell_h, default_h) = (100.0 * cfg0.epochs as f64 / 3600.0, default_cost(&cfg0) / 3600.0);
    assert!((cell_h - default_h).abs() > 1e-3, "the test's rate must differ from the built-in one");

    let measured = BTreeMap::from([(0, CellProgressSoFar { epochs: half, cpu_seconds: Some(100.0 * half as f64) })]);
    let est = estimate(&spec, &BTreeMap::new(), &measured);
    let want = none[0].cpu_hours_left - same as f64 * default_h + (same as f64 - 0.5) * cell_h;
    assert!((est[0].cpu_hours_left - want).abs() < 1e-9, "left {} h, want {want} h", est[0].cpu_hours_left);
    assert!((est[0].cpu_hours - (none[0].cpu_hours - same as f64 * (default_h - cell_h))).abs() < 1e-9);
    assert_eq!((est[0].in_progress, est[0].measured_cells, est[0].done), (1, 0, 0));

    let unmeasured = BTreeMap::from([(0, CellProgressSoFar { epochs: half, cpu_seconds: None })]);
    let est = estimate(&spec, &BTreeMap::new(), &unmeasured);
    assert!((est[0].cpu_hours_left - (none[0].cpu_hours_left - 0.5 * default_h)).abs() < 1e-9, "left {} h", est[0].cpu_hours_left);
    assert!((est[0].cpu_hours - none[0].cpu_hours).abs() < 1e-9);
}
