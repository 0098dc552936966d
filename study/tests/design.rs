//! The discrepancy study's design: anchors as docs/spec.md §6 describes them, variants that differ from
//! their anchor in exactly the named factor, and a plan whose cells are unique, ordered and
//! deterministic, each with a valid training configuration.
use qcreep_train::{AccTiming, Init, ParamDtype, Protocol};
use qcreep_study::design::{Design, FACTORS, Setting, config, plan, variants};

/// The factors on which two settings differ.
fn differences(a: &Setting, b: &Setting) -> Vec<&'static str> {
    let mut d = Vec::new();
    if a.param_dtype != b.param_dtype {
        d.push("param_dtype");
    }
    if a.protocol != b.protocol {
        d.push("protocol");
    }
    if a.init != b.init {
        d.push("init");
    }
    if a.train_acc != b.train_acc {
        d.push("train_acc");
    }
    if a.convention != b.convention {
        d.push("convention");
    }
    if a.paper_batch != b.paper_batch {
        d.push("batch");
    }
    d
}

#[test]
fn anchors_and_one_factor_variants() {
    let torch = Setting::anchor("torch").unwrap();
    let jax = Setting::anchor("jax").unwrap();
    assert_eq!((torch.param_dtype, torch.protocol, torch.init, torch.train_acc, torch.convention.name()), (ParamDtype::Complex, Protocol::Torch, Init::Torch, AccTiming::Before, "code"));
    assert_eq!((jax.param_dtype, jax.protocol, jax.init, jax.train_acc, jax.convention.name()), (ParamDtype::Real, Protocol::Jax, Init::Jax, AccTiming::After, "code"));
    // The anchors differ in the four torch/jax factors, not in the convention.
    assert_eq!(differences(&torch, &jax), ["param_dtype", "protocol", "init", "train_acc"]);
    assert!(Setting::anchor("numpy").is_none() && torch.flipped("lr").is_none());
    let vs = variants();
    assert_eq!(vs.len(), 2 + 2 * FACTORS.len());
    let mut failures = Vec::new();
    let mut names: Vec<&str> = vs.iter().map(|v| v.name.as_str()).collect();
    names.sort();
    names.dedup();
    if names.len() != vs.len() {
        failures.push("variant names repeat".to_string());
    }
    for v in &vs {
        let base = Setting::anchor(&v.anchor).unwrap();
        let want: Vec<&str> = v.factor.as_deref().into_iter().collect();
        let got = differences(&base, &v.setting);
        if got != want {
            failures.push(format!("{}: differs from {} in {got:?}, expected {want:?}", v.name, v.anchor));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn plan_cells_are_unique_ordered_deterministic_and_configured() {
    let d = Design { datasets: vec!["fashion-mnist".into()], levels: vec![0, 2], seeds: vec![1, 2, 3], epochs: Some(2), limit_train: Some(3000), limit_test: Some(1000), subset_seed: 1701, variants: None, blocks: Vec::new(), authors_batch: false };
    let cells = plan(&d);
    assert_eq!(cells.len(), 2 * 12 * 3);
    assert_eq!(cells, plan(&d), "the plan is deterministic");
    let mut ids: Vec<&str> = cells.iter().map(|c| c.id.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), cells.len(), "cell identities are unique");
    let mut failures = Vec::new();
    for (i, c) in cells.iter().enumerate() {
        if c.index != i {
            failures.push(format!("{}: index {} at position {i}", c.id, c.index));
        }
        if c.id != format!("{}/level{}/{}/seed{}", c.dataset, c.level, c.variant.name, c.seed) {
            failures.push(format!("{}: identity does not name its fields", c.id));
        }
        let cfg = config(&d, c);
        if let Err(e) = cfg.validate() {
            failures.push(format!("{}: invalid configuration: {e}", c.id));
        }
        let s = &c.variant.setting;
        let (batch, lr) = match s.protocol {
            Protocol::Torch => (200, 5e-4),
            Protocol::Jax => (1000, 5e-3),
        };
        let got = (cfg.batch, cfg.lr, cfg.epochs, cfg.seed, cfg.param_dtype, cfg.init, cfg.train_acc, cfg.convention.name(), cfg.limit_train, cfg.subset_seed);
        let want = (batch, lr, 2, c.seed, s.param_dtype, s.init, s.train_acc, s.convention.name(), Some(3000), Some(1701));
        if got != want {
            failures.push(format!("{}: configuration {got:?}, expected {want:?}", c.id));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn protocol_epochs_and_variant_filter() {
    let mut d = Design { datasets: vec!["mnist".into()], levels: vec![1], seeds: vec![4], epochs: None, limit_train: None, limit_test: None, subset_seed: 3, variants: None, blocks: Vec::new(), authors_batch: false };
    let cells = plan(&d);
    let mut failures = Vec::new();
    for c in &cells {
        let want = match c.variant.setting.protocol {
            Protocol::Torch => 50,
            Protocol::Jax => 100,
        };
        if config(&d, c).epochs != want {
            failures.push(format!("{}: {} epochs, the protocol has {want}", c.id, config(&d, c).epochs));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    d.variants = Some(vec!["torch+init".into(), "jax".into()]);
    let names: Vec<String> = plan(&d).into_iter().map(|c| c.variant.name).collect();
    assert_eq!(names, ["jax", "torch+init"], "the filter keeps the plan's order, not the list's");
}

/// The `final` preset: the jax protocol at batch 500 on CIFAR-10 only (the authors' notebook), the
/// paper's 1000 in `jax+batch` and elsewhere; no `convention` variant at levels 0 and 1 (it acts
/// only on the level-2 head); every protocol's own epochs; the cell count its docs state.
#[test]
fn the_final_preset_trains_cifar10_jax_at_the_authors_batch() {
    let spec = qcreep_study::StudySpec::preset("final").unwrap();
    spec.validate().unwrap();
    let cells = spec.plan();
    assert_eq!(cells.len(), 150);
    let batch = |id: &str| spec.config(cells.iter().find(|c| c.id == id).unwrap_or_else(|| panic!("{id} planned"))).batch;
    assert_eq!(batch("cifar10/level1/jax/seed1"), 500);
    assert_eq!(batch("cifar10/level0/jax+batch/seed5"), 1000);
    assert_eq!(batch("fashion-mnist/level1/jax/seed3"), 1000);
    assert_eq!(batch("fashion-mnist/level1/torch+protocol/seed3"), 1000);
    assert_eq!(batch("mnist/level0/torch/seed2"), 200);
    assert!(cells.iter().all(|c| !c.id.contains("convention") && c.level < 2));
    for c in &cells {
        let cfg = spec.config(c);
        assert_eq!(cfg.epochs, if cfg.protocol == Protocol::Torch { 50 } else { 100 }, "{}", c.id);
    }
    let jb = cells.iter().find(|c| c.variant.name == "jax+batch").unwrap();
    assert_eq!(differences(&Setting::anchor("jax").unwrap(), &jb.variant.setting), vec!["batch"]);
    // Without `authors_batch` (every other preset) the jax batch is the paper's everywhere.
    let fe = qcreep_study::StudySpec::preset("first-epoch").unwrap();
    assert!(fe.plan().iter().filter(|c| c.variant.setting.protocol == Protocol::Jax).all(|c| fe.config(c).batch == 1000));
    // `jax+batch` is not in the default set, so `quick` and `paper` do not change.
    assert!(!variants().iter().any(|v| v.name == "jax+batch"));
    assert_eq!(qcreep_study::StudySpec::preset("final-level2").unwrap().plan().len(), 20);
}
