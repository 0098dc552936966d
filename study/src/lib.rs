//! # qcreep-study — the PyTorch-vs-JAX discrepancy study
//!
//! - [`design`]: the anchors (the settings of the authors' two code bases), the one-factor
//!   variants (docs/spec.md §6) and the cells of a design;
//! - this module: `qcreep study` — presets and study files, running cells resumably, collecting
//!   them into `study.json`, `report.md` and SVG plots ([`qcreep_reports::study`]), cost
//!   estimates and Slurm job arrays;
//! - [`claim`]: claims on cells, so that no cell is run by two processes at once;
//! - [`control`]: `qcreep study control`, the readout-scale control runs beside the cells they
//!   pair with.
//!
//! # A study folder
//! ```text
//! DIR/design.json          qcreep.study-design/1: the spec (design, device, dtype) and the plan
//! DIR/cells/NNNN.json      one finished cell (qcreep.study-cell/1), written atomically
//! DIR/work/NNNN/           an unfinished cell: checkpoint.npz and progress.json after each epoch
//! DIR/study.json           qcreep.study/2 (qcreep_reports::study)
//! DIR/report.md, DIR/plots/*.svg
//! DIR/epochs.csv           every epoch of every cell and of the authors' runs, one row each
//!                          (qcreep_reports::csv: its columns)
//! DIR/slurm/               --emit slurm: one job array per level, submit.sh, collect.sbatch
//! ```
//! A cell is a pure function of its identity (seeded initialisation, shuffles and subsets, on
//! the same device and dtype), so a cell resumed from its last epoch checkpoint, a cell rerun
//! from scratch and a cell run on another node of the same build and hardware give the same
//! record up to its wall time, and `study.json` leaves wall times out. On a machine whose CPU
//! caches differ, cells with complex parameters agree only to f32 rounding, which grows over many
//! epochs (1e-8–5e-7 relative after one level-1 epoch, up to 0.8% in test loss after 50:
//! `reports/study/final/README.md`); real-parameter and level-0 cells were bit-identical there.
//!
//! # `qcreep.study-design/1`
//! `{ "schema", "spec": { "name", "design": Design, "device", "dtype" }, "cells": [Cell] }`.
//! Every command on a folder checks that its spec equals the folder's.
//!
//! # Study files (`--preset FILE.toml`)
//! ```toml
//! name = "mine"                 # required
//! datasets = ["fashion-mnist"]  # mnist, fashion-mnist, cifar10
//! levels = [0, 2]
//! seeds = [1, 2, 3]             # part of every cell's identity; distinct
//! epochs = 3                    # or "protocol" (torch 50, jax 100)
//! limit_train = 2000            # optional: a seeded class-balanced sample
//! limit_test = 1000             # optional
//! subset_seed = 1701            # optional, default 1701
//! variants = ["torch", "jax+init"]   # optional: default every anchor and variant (not jax+batch)
//! authors_batch = true          # optional: the jax protocol at the authors' code's batch
//!                               # (CIFAR-10: 500) instead of the paper's 1000; default false
//! device = "flex"               # optional, default flex
//! dtype = "f32"                 # optional, default f32
//! ```
//! An unknown key, a wrong type or a bad value is an error that names it.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod checkpoints;
pub mod control;
pub mod claim;
pub mod design;

use qcreep_params::DEFAULT_SEED;
use crate::design::{Block, Cell, Design, config, plan, variants};
use qcreep_data::datasets::Dataset;
use qcreep_train::{SplitRecord, Trainer};
use qcreep_reports::study::{CELL_SCHEMA, CellRecord, DriftRecord, EpochRecord, StudyReport};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Schema of `design.json`.
pub const DESIGN_SCHEMA: &str = "qcreep.study-design/1";

/// Images of the test sample on which `psi_norm` is measured (the first ones of the sample).
pub const DRIFT_BATCH: usize = 100;

/// Everything that determines a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudySpec {
    /// Name (reports, file headers).
    pub name: String,
    /// What is trained.
    pub design: Design,
    /// Device of every cell.
    pub device: String,
    /// Model dtype of every cell.
    pub dtype: String,
}

/// The presets: `quick`, `first-epoch`, `horizon`, `final`, `final-level2` and `paper`.
pub const PRESETS: [&str; 6] = ["quick", "first-epoch", "horizon", "final", "final-level2", "paper"];

/// Every one-factor variant (no anchor), in [`variants`] order.
fn one_factor_variants() -> Vec<String> {
    variants().into_iter().filter(|v| v.factor.is_some()).map(|v| v.name).collect()
}

impl StudySpec {
    /// A preset by name.
    ///
    /// - `quick`: real Fashion-MNIST, levels 0 and 2, every anchor and variant, 3 seeds,
    ///   3 epochs on a 2,000-image class-balanced training sample, scored on 1,000 test images:
    ///   72 cells, sized to finish on a 2-core machine within 30 minutes (README.md has the
    ///   measured time: 23 minutes). A smoke test: at this budget the jax protocol makes 6
    ///   optimizer steps in all.
    /// - `first-epoch`: the paper's first-epoch tables on full data: one epoch of every cell on
    ///   the whole training set, scored on the whole test set, levels 0–2; both anchors with 5
    ///   seeds (the paper's count) on MNIST, Fashion-MNIST and CIFAR-10, then every one-factor
    ///   variant with seeds 1–3 on Fashion-MNIST: 180 cells, 60 of them level 2.
    /// - `horizon`: level 2 on full Fashion-MNIST for 3 epochs, seeds 1–3: both anchors and their
    ///   `param_dtype` variants first, then the `protocol` and `init` variants: 24 cells.
    /// - `final`: the paper's own horizons (each protocol's epochs: torch 50, jax 100) at levels 0
    ///   and 1 on full data, the jax protocol at the authors' code's batch (CIFAR-10: 500): both
    ///   anchors × 5 seeds on Fashion-MNIST, then every one-factor variant but `convention` (which
    ///   acts only at level 2) × 5 seeds there, then both anchors × 5 seeds on MNIST, then on
    ///   CIFAR-10 both anchors and `jax+batch` (the paper's 1000) × 5 seeds: 150 cells.
    /// - `final-level2`: level 2 on full Fashion-MNIST at the same horizons, 5 seeds, in the order
    ///   the conclusion needs them: the torch anchor and `torch+param_dtype`, then the jax anchor,
    ///   then `jax+param_dtype`: 20 cells, hours each on one core (`--plan`).
    /// - `paper`: the full design: MNIST, Fashion-MNIST, CIFAR-10 × levels 0–2 × every variant ×
    ///   5 seeds, all images, each protocol's own epochs (50 / 100): 540 cells, for a cluster.
    pub fn preset(name: &str) -> Option<Self> {
        let design = match name {
            "quick" => Design {
                datasets: vec!["fashion-mnist".into()],
                levels: vec![0, 2],
                seeds: vec![1, 2, 3],
                epochs: Some(3),
                limit_train: Some(2000),
                limit_test: Some(1000),
                subset_seed: DEFAULT_SEED,
                variants: None,
                blocks: Vec::new(),
                authors_batch: false,
            },
            "first-epoch" => Design {
                datasets: vec!["mnist".into(), "fashion-mnist".into(), "cifar10".into()],
                levels: vec![0, 1, 2],
                seeds: vec![1, 2, 3, 4, 5],
                epochs: Some(1),
                limit_train: None,
                limit_test: None,
                subset_seed: DEFAULT_SEED,
                variants: Some(vec!["torch".into(), "jax".into()]),
                blocks: vec![Block { datasets: vec!["fashion-mnist".into()], levels: vec![0, 1, 2], variants: one_factor_variants(), seeds: vec![1, 2, 3] }],
                authors_batch: false,
            },
            "horizon" => Design {
                datasets: vec!["fashion-mnist".into()],
                levels: vec![2],
                seeds: vec![1, 2, 3],
                epochs: Some(3),
                limit_train: None,
                limit_test: None,
                subset_seed: DEFAULT_SEED,
                variants: Some(["torch", "jax", "torch+param_dtype", "jax+param_dtype"].map(String::from).to_vec()),
                blocks: vec![Block {
                    datasets: vec!["fashion-mnist".into()],
                    levels: vec![2],
                    variants: ["torch+protocol", "jax+protocol", "torch+init", "jax+init"].map(String::from).to_vec(),
                    seeds: vec![1, 2, 3],
                }],
                authors_batch: false,
            },
            "paper" => Design {
                datasets: vec!["mnist".into(), "fashion-mnist".into(), "cifar10".into()],
                levels: vec![0, 1, 2],
                seeds: vec![1, 2, 3, 4, 5],
                epochs: None,
                limit_train: None,
                limit_test: None,
                subset_seed: DEFAULT_SEED,
                variants: None,
                blocks: Vec::new(),
                authors_batch: false,
            },
            "final" => {
                let seeds = vec![1, 2, 3, 4, 5];
                let anchors = || vec!["torch".to_string(), "jax".to_string()];
                // `convention` only changes the level-2 head: at levels 0 and 1 its variants are
                // the anchors again, bit for bit, so they are not trained.
                let variants: Vec<String> = one_factor_variants().into_iter().filter(|v| !v.ends_with("+convention")).collect();
                let block = |ds: &str, variants: Vec<String>| Block { datasets: vec![ds.into()], levels: vec![0, 1], variants, seeds: seeds.clone() };
                Design {
                    datasets: vec!["fashion-mnist".into()],
                    levels: vec![0, 1],
                    seeds: seeds.clone(),
                    epochs: None,
                    limit_train: None,
                    limit_test: None,
                    subset_seed: DEFAULT_SEED,
                    variants: Some(anchors()),
                    blocks: vec![block("fashion-mnist", variants), block("mnist", anchors()), block("cifar10", vec!["torch".into(), "jax".into(), "jax+batch".into()])],
                    authors_batch: true,
                }
            }
            "final-level2" => {
                let block = |variants: &[&str]| Block { datasets: vec!["fashion-mnist".into()], levels: vec![2], variants: variants.iter().map(|v| v.to_string()).collect(), seeds: vec![1, 2, 3, 4, 5] };
                Design {
                    datasets: vec!["fashion-mnist".into()],
                    levels: vec![2],
                    seeds: vec![1, 2, 3, 4, 5],
                    epochs: None,
                    limit_train: None,
                    limit_test: None,
                    subset_seed: DEFAULT_SEED,
                    variants: Some(vec!["torch".into(), "torch+param_dtype".into()]),
                    blocks: vec![block(&["jax"]), block(&["jax+param_dtype"])],
                    authors_batch: true,
                }
            }
            _ => return None,
        };
        Some(Self { name: name.into(), design, device: "flex".into(), dtype: "f32".into() })
    }

    /// Parse a study file (module docs); `path` names it in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, StudyError> {
        let bad = |what: String| StudyError::Format { path: path.into(), what };
        let f: StudyFile = toml::from_str(text).map_err(|e| bad(e.message().to_string() + &span(text, e.span())))?;
        let epochs = match f.epochs {
            Epochs::Fixed(n) => Some(n),
            Epochs::Named(s) if s == "protocol" => None,
            Epochs::Named(s) => return Err(bad(format!("epochs: expected a positive integer or \"protocol\", found {s:?}"))),
        };
        let spec = Self {
            name: f.name,
            design: Design {
                datasets: f.datasets,
                levels: f.levels,
                seeds: f.seeds,
                epochs,
                limit_train: f.limit_train,
                limit_test: f.limit_test,
                subset_seed: f.subset_seed.unwrap_or(DEFAULT_SEED),
                variants: f.variants,
                blocks: f.blocks,
                authors_batch: f.authors_batch.unwrap_or(false),
            },
            device: f.device.unwrap_or_else(|| "flex".into()),
            dtype: f.dtype.unwrap_or_else(|| "f32".into()),
        };
        spec.validate().map_err(|e| match e {
            StudyError::Config { what } => bad(what),
            e => e,
        })?;
        Ok(spec)
    }

    /// Check every value (the error names the key).
    pub fn validate(&self) -> Result<(), StudyError> {
        let bad = |what: String| Err(StudyError::Config { what });
        let d = &self.design;
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
            return bad(format!("name: expected letters, digits, '-', '_' or '.', found {:?}", self.name));
        }
        for (i, b) in crate::design::blocks(d).iter().enumerate() {
            let at = if i == 0 { String::new() } else { format!("blocks[{}].", i - 1) };
            validate_block(b, &at)?;
        }
        if d.epochs == Some(0) {
            return bad("epochs: expected at least 1, found 0".into());
        }
        if d.limit_train == Some(0) || d.limit_test == Some(0) {
            return bad("limit_train / limit_test: expected at least 1, found 0".into());
        }
        if d.variants.as_ref().is_some_and(|v| v.is_empty()) {
            return bad("variants: expected at least one".into());
        }
        qcreep_backends::DeviceName::parse(&self.device).map_err(|e| StudyError::Config { what: format!("device: {e}") })?;
        qcreep_backends::Precision::parse(&self.dtype).map_err(|e| StudyError::Config { what: format!("dtype: {e}") })?;
        for c in plan(d) {
            let mut cfg = config(d, &c);
            cfg.device = self.device.clone();
            cfg.dtype = self.dtype.clone();
            cfg.validate().map_err(|e| StudyError::Config { what: format!("{}: {e}", c.id) })?;
        }
        Ok(())
    }

    /// The spec a `study.json` was made from: its `name` and `design` (the design with the
    /// device and dtype beside it, as [`collect`] writes it). Not validated.
    pub fn from_report(name: &str, design_v: &serde_json::Value) -> Result<StudySpec, String> {
        let design: Design = serde_json::from_value(design_v.clone()).map_err(|e| format!("design: {e}"))?;
        let text_of = |k: &str| design_v.get(k).and_then(|x| x.as_str()).map(String::from).ok_or_else(|| format!("design.{k}: expected a string"));
        Ok(StudySpec { name: name.to_string(), design, device: text_of("device")?, dtype: text_of("dtype")? })
    }

    /// A planned cell's record as `study.json` lists an unfinished one: its identity, its planned
    /// epochs, and the drift and epochs it has reached (none for a cell not started).
    pub fn in_progress(&self, c: &Cell, initial_drift: DriftRecord, epochs: Vec<EpochRecord>) -> qcreep_reports::study::InProgress {
        qcreep_reports::study::InProgress {
            index: c.index,
            id: c.id.clone(),
            dataset: c.dataset.clone(),
            level: c.level,
            variant: c.variant.name.clone(),
            anchor: c.variant.anchor.clone(),
            factor: c.variant.factor.clone(),
            seed: c.seed,
            epochs_planned: self.config(c).epochs,
            initial_drift,
            epochs,
        }
    }

    /// The cells.
    pub fn plan(&self) -> Vec<Cell> {
        plan(&self.design)
    }

    /// The training configuration of a cell on this spec's device and dtype.
    pub fn config(&self, c: &Cell) -> qcreep_train::TrainConfig {
        let mut cfg = config(&self.design, c);
        cfg.device = self.device.clone();
        cfg.dtype = self.dtype.clone();
        cfg
    }
}

/// Check one block's values; `at` prefixes the key in errors (`blocks[0].`).
fn validate_block(b: &crate::design::Block, at: &str) -> Result<(), StudyError> {
    let bad = |what: String| Err(StudyError::Config { what: format!("{at}{what}") });
    if b.datasets.is_empty() {
        return bad("datasets: expected at least one".into());
    }
    for ds in &b.datasets {
        if !qcreep_data::datasets::DATASETS.contains(&ds.as_str()) {
            return bad(format!("datasets: expected each of {}, found {ds:?}", qcreep_data::datasets::DATASETS.join(", ")));
        }
    }
    if b.levels.is_empty() || b.levels.iter().any(|&l| l > 2) {
        return bad(format!("levels: expected one or more of 0, 1, 2, found {:?}", b.levels));
    }
    if b.seeds.is_empty() {
        return bad("seeds: expected at least one".into());
    }
    let mut s = b.seeds.clone();
    s.sort();
    s.dedup();
    let mut l = b.levels.clone();
    l.sort();
    l.dedup();
    if s.len() != b.seeds.len() || has_duplicates(&b.datasets) || l.len() != b.levels.len() {
        return bad("datasets, levels and seeds: each value at most once".into());
    }
    let known: Vec<String> = crate::design::all_variants().into_iter().map(|v| v.name).collect();
    if b.variants.is_empty() {
        return bad("variants: expected at least one".into());
    }
    if let Some(v) = b.variants.iter().find(|v| !known.contains(v)) {
        return bad(format!("variants: expected names from {}, found {v:?}", known.join(", ")));
    }
    if has_duplicates(&b.variants) {
        return bad("variants: each name at most once".into());
    }
    Ok(())
}

fn has_duplicates(v: &[String]) -> bool {
    let mut s = v.to_vec();
    s.sort();
    s.dedup();
    s.len() != v.len()
}

fn span(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    match span {
        Some(r) => {
            let at = r.start.min(text.len());
            let line = text.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
            let content: String = text.lines().nth(line - 1).unwrap_or_default().trim().chars().take(80).collect();
            format!(" (line {line}: {content})")
        }
        None => String::new(),
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Epochs {
    Fixed(usize),
    Named(String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: String,
    datasets: Vec<String>,
    levels: Vec<u8>,
    seeds: Vec<u64>,
    epochs: Epochs,
    limit_train: Option<usize>,
    limit_test: Option<usize>,
    subset_seed: Option<u64>,
    variants: Option<Vec<String>>,
    #[serde(default)]
    blocks: Vec<crate::design::Block>,
    authors_batch: Option<bool>,
    device: Option<String>,
    dtype: Option<String>,
}

/// `design.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignFile {
    /// [`DESIGN_SCHEMA`].
    pub schema: String,
    /// The spec.
    pub spec: StudySpec,
    /// The plan.
    pub cells: Vec<Cell>,
}

/// The files of a study folder.
#[derive(Debug, Clone)]
pub struct StudyDir {
    /// The folder.
    pub root: PathBuf,
}

impl StudyDir {
    /// A folder.
    pub fn new(root: &Path) -> Self {
        Self { root: root.to_path_buf() }
    }
    /// `design.json`.
    pub fn design(&self) -> PathBuf {
        self.root.join("design.json")
    }
    /// A finished cell.
    pub fn cell(&self, index: usize) -> PathBuf {
        self.root.join("cells").join(format!("{index:04}.json"))
    }
    /// An unfinished cell's folder.
    pub fn work(&self, index: usize) -> PathBuf {
        self.root.join("work").join(format!("{index:04}"))
    }

    /// Read `design.json`, if any.
    pub fn read_design(&self) -> Result<Option<DesignFile>, StudyError> {
        let p = self.design();
        if !p.exists() {
            return Ok(None);
        }
        Ok(Some(qcreep_reports::read_versioned(&p, DESIGN_SCHEMA, |d: &DesignFile| &d.schema)?))
    }

    /// Create the folder for `spec` (or check that it holds the same study) and write
    /// `design.json`. Returns whether it already held results.
    pub fn prepare(&self, spec: &StudySpec) -> Result<bool, StudyError> {
        let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
        for d in [self.root.clone(), self.root.join("cells"), self.root.join("work")] {
            std::fs::create_dir_all(&d).map_err(|e| io(&d, e))?;
        }
        if let Some(d) = self.read_design()? {
            if &d.spec != spec {
                return Err(StudyError::Config { what: format!("{}: holds a different study ({}); choose another --out", self.design().display(), spec_difference(&d.spec, spec)) });
            }
        } else {
            let d = DesignFile { schema: DESIGN_SCHEMA.into(), spec: spec.clone(), cells: spec.plan() };
            qcreep_reports::write_json(&self.design(), &d)?;
        }
        let non_empty = |d: PathBuf| std::fs::read_dir(d).map(|mut r| r.next().is_some()).unwrap_or(false);
        Ok(non_empty(self.root.join("cells")) || non_empty(self.root.join("work")))
    }

    /// The finished cells' records, by index.
    pub fn finished(&self) -> Result<BTreeMap<usize, CellRecord>, StudyError> {
        let dir = self.root.join("cells");
        let mut out = BTreeMap::new();
        let Ok(rd) = std::fs::read_dir(&dir) else { return Ok(out) };
        let mut paths: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "json") && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'))).collect();
        paths.sort();
        for p in paths {
            let c = qcreep_reports::read_versioned(&p, CELL_SCHEMA, |c: &CellRecord| &c.schema)?;
            out.insert(c.index, c);
        }
        Ok(out)
    }

    /// How far each unfinished cell of the plan has come: the epochs its last checkpoint holds and
    /// the CPU seconds they took (across resumes), by index; what `--plan` reports and
    /// [`estimate`] credits. The same cells as the report's "in progress" (the progress file
    /// must name the planned cell).
    pub fn progress(&self, plan: &[Cell]) -> BTreeMap<usize, CellProgressSoFar> {
        self.in_progress(plan).into_iter().map(|(i, p)| (i, CellProgressSoFar { epochs: p.epochs.len(), cpu_seconds: (p.cpu_seconds > 0.0).then_some(p.cpu_seconds) })).collect()
    }

    /// The planned cells without a finished record that have checkpointed at least one epoch:
    /// their `progress.json` (which must name the planned cell) by index. A progress file that
    /// does not parse or names another cell is skipped, as `--resume` would not trust it either.
    fn in_progress(&self, plan: &[Cell]) -> BTreeMap<usize, Partial> {
        let mut out = BTreeMap::new();
        for c in plan {
            if self.cell(c.index).exists() {
                continue;
            }
            let Ok(text) = std::fs::read_to_string(self.work(c.index).join("progress.json")) else { continue };
            if let Some(p) = serde_json::from_str::<Partial>(&text).ok().filter(|p| p.id == c.id && !p.epochs.is_empty()) {
                out.insert(c.index, p);
            }
        }
        out
    }
}

/// Copy a cell's work folder (`checkpoint.npz`, `progress.json`) from `from` to `to`, each file
/// written atomically, so that a half-copied checkpoint is never resumed from.
fn copy_work(from: &Path, to: &Path) -> Result<(), StudyError> {
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    std::fs::create_dir_all(to).map_err(|e| io(to, e))?;
    for name in ["checkpoint.npz", "progress.json"] {
        let src = from.join(name);
        let bytes = std::fs::read(&src).map_err(|e| io(&src, e))?;
        qcreep_reports::write_atomic(&to.join(name), &bytes)?;
    }
    Ok(())
}

fn spec_difference(a: &StudySpec, b: &StudySpec) -> String {
    let (a, b) = (serde_json::to_value(a).unwrap_or_default(), serde_json::to_value(b).unwrap_or_default());
    let mut diffs = Vec::new();
    for k in ["name", "device", "dtype"] {
        if a[k] != b[k] {
            diffs.push(format!("{k}: {} there, {} here", a[k], b[k]));
        }
    }
    if let (Some(x), Some(y)) = (a["design"].as_object(), b["design"].as_object()) {
        for (k, v) in x {
            if y.get(k) != Some(v) {
                diffs.push(format!("{k}: {v} there, {} here", y.get(k).cloned().unwrap_or_default()));
            }
        }
    }
    diffs.join("; ")
}

/// The datasets a study reads, loaded once per process.
#[derive(Default)]
pub struct Data {
    root: Option<PathBuf>,
    sets: BTreeMap<(String, String), Dataset>,
}

impl Data {
    /// Datasets under `root` (else the default search path).
    pub fn new(root: Option<&Path>) -> Self {
        Self { root: root.map(Path::to_path_buf), sets: BTreeMap::new() }
    }

    fn get(&mut self, name: &str) -> Result<(&Dataset, &Dataset), StudyError> {
        for split in ["train", "test"] {
            let k = (name.to_string(), split.to_string());
            if !self.sets.contains_key(&k) {
                let ds = qcreep_data::datasets::load(name, split, self.root.as_deref())?;
                self.sets.insert(k, ds);
            }
        }
        Ok((&self.sets[&(name.to_string(), "train".to_string())], &self.sets[&(name.to_string(), "test".to_string())]))
    }
}

/// What the progress callback sees while a cell trains.
#[derive(Debug, Clone)]
pub struct CellProgress {
    /// Epoch being trained (1-based).
    pub epoch: usize,
    /// Epochs of the cell.
    pub epochs: usize,
    /// Step within the epoch (1-based; 0 between epochs).
    pub step: usize,
    /// Steps of the epoch.
    pub steps: usize,
    /// Epochs restored from the cell's checkpoint when it started (0: trained from its initial
    /// parameters).
    pub resumed_from: usize,
    /// Set once, after the epoch's test pass, when its checkpoint and `progress.json` are
    /// written (`step == steps` then): what the epoch measured and how long it took, so that a
    /// log can say an epoch is done only when a kill would no longer lose it.
    pub done: Option<EpochDone>,
}

/// An epoch of a cell, trained, tested and checkpointed ([`CellProgress::done`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochDone {
    /// Mean training loss and accuracy (fraction) of the epoch.
    pub train_loss: f64,
    /// See `train_loss`.
    pub train_acc: f64,
    /// Test loss and accuracy (fraction) after the epoch.
    pub test_loss: f64,
    /// See `test_loss`.
    pub test_acc: f64,
    /// Wall seconds of this epoch: training, test pass, drift and checkpoint.
    pub seconds: f64,
    /// Mean wall seconds an epoch over the epochs this process has run (what an estimate of the
    /// rest should use: a resumed cell's earlier epochs may have run beside other work).
    pub mean_seconds: f64,
    /// Epochs still to run after this one.
    pub epochs_left: usize,
}

impl EpochDone {
    /// Wall seconds the cell's remaining epochs should take at this process's rate so far.
    pub fn eta_seconds(&self) -> f64 {
        self.mean_seconds * self.epochs_left as f64
    }
}

/// How far an unfinished cell has come ([`StudyDir::progress`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellProgressSoFar {
    /// Epochs its last checkpoint holds.
    pub epochs: usize,
    /// CPU seconds they took, all sessions together (`None`: not recorded, older progress files).
    pub cpu_seconds: Option<f64>,
}

/// `progress.json` of an unfinished cell: its records so far (the checkpoint holds the rest).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Partial {
    id: String,
    initial_drift: DriftRecord,
    epochs: Vec<EpochRecord>,
    seconds: f64,
    #[serde(default)]
    cpu_seconds: f64,
}

/// User + system CPU time of this process, all threads (fields 14 and 15 of /proc/self/stat, in
/// USER_HZ = 100 ticks a second on Linux); `None` without /proc.
pub fn process_cpu_seconds() -> Option<f64> {
    let (u, k) = (crate::claim::proc_stat_field("self", 14)?, crate::claim::proc_stat_field("self", 15)?);
    Some((u + k) as f64 / 100.0)
}

fn drift_record(d: qcreep_train::drift::Drift) -> DriftRecord {
    DriftRecord { psi_norm: d.psi_norm, unitarity: d.unitarity, hermiticity: d.hermiticity }
}

/// Train one cell into `dir` (resuming from its last epoch checkpoint if there is one) and write
/// its record atomically. Returns the record.
pub fn run_cell(spec: &StudySpec, cell: &Cell, dir: &StudyDir, data: &mut Data, progress: &mut dyn FnMut(&CellProgress)) -> Result<CellRecord, StudyError> {
    let cfg = spec.config(cell);
    let (train, test) = data.get(&cell.dataset)?;
    let device = qcreep_backends::DeviceName::parse(&spec.device)?.probe()?;
    let fresh = || Trainer::new(cfg.clone(), train.c, device.clone());
    let test_idx = cfg.test_subset(test);
    let drift_idx: Vec<usize> = test_idx.iter().copied().take(DRIFT_BATCH).collect();
    let work = dir.work(cell.index);
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    std::fs::create_dir_all(&work).map_err(|e| io(&work, e))?;
    let (ckpt, part_path) = (work.join("checkpoint.npz"), work.join("progress.json"));
    let start = std::time::Instant::now();
    // Resume from the last epoch checkpoint when its progress file agrees with it. One that
    // disagrees (killed between the two writes, or from another cell) is not trusted: the cell
    // restarts from its initial parameters.
    let resumed = match (ckpt.exists(), std::fs::read_to_string(&part_path)) {
        (true, Ok(text)) => serde_json::from_str::<Partial>(&text).ok().filter(|p| p.id == cell.id).and_then(|p| {
            let mut t = fresh().ok()?;
            (t.load(&ckpt).is_ok() && t.epoch == p.epochs.len()).then_some((t, p))
        }),
        _ => None,
    };
    let (mut t, mut part) = match resumed {
        Some(r) => r,
        None => {
            let t = fresh()?;
            let initial_drift = drift_record(t.drift(test, &drift_idx)?);
            (t, Partial { id: cell.id.clone(), initial_drift, epochs: Vec::new(), seconds: 0.0, cpu_seconds: 0.0 })
        }
    };
    let resumed_from = part.epochs.len();
    let (base, cpu_base, cpu_start) = (part.seconds, part.cpu_seconds, process_cpu_seconds());
    let (mut steps, run_start) = (0, std::time::Instant::now());
    while t.epoch < cfg.epochs {
        let (epochs, epoch_start) = (cfg.epochs, std::time::Instant::now());
        t.run_epoch(train, test, &mut |p| {
            steps = p.steps;
            progress(&CellProgress { epoch: p.epoch, epochs, step: p.step, steps: p.steps, resumed_from, done: None })
        })?;
        let e = t.epoch - 1;
        let m = &t.metrics;
        part.epochs.push(EpochRecord {
            epoch: t.epoch,
            train_loss: m.train_losses[e],
            test_loss: m.test_losses[e],
            train_acc: m.train_accs[e],
            test_acc: m.test_accs[e],
            drift: drift_record(t.drift(test, &drift_idx)?),
            readout: t.readout.take(),
            revision: Some(qcreep_reports::revision()),
        });
        part.seconds = base + start.elapsed().as_secs_f64();
        part.cpu_seconds = cpu_base + process_cpu_seconds().zip(cpu_start).map_or(0.0, |(now, then)| now - then);
        t.save(&ckpt)?;
        qcreep_reports::write_json(&part_path, &part)?;
        let (last, ran) = (part.epochs.last().expect("pushed above"), part.epochs.len() - resumed_from);
        let done = EpochDone {
            train_loss: last.train_loss,
            train_acc: last.train_acc,
            test_loss: last.test_loss,
            test_acc: last.test_acc,
            seconds: epoch_start.elapsed().as_secs_f64(),
            mean_seconds: run_start.elapsed().as_secs_f64() / ran as f64,
            epochs_left: cfg.epochs - t.epoch,
        };
        progress(&CellProgress { epoch: t.epoch, epochs: cfg.epochs, step: steps, steps, resumed_from, done: Some(done) });
    }
    let data_rec = vec![SplitRecord::new("train", train, &cfg.train_subset(train), cfg.subset_seed()), SplitRecord::new("test", test, &test_idx, cfg.subset_seed())];
    let rec = CellRecord {
        schema: CELL_SCHEMA.into(),
        study: spec.name.clone(),
        revision: qcreep_reports::revision(),
        index: cell.index,
        id: cell.id.clone(),
        dataset: cell.dataset.clone(),
        level: cell.level,
        variant: cell.variant.name.clone(),
        anchor: cell.variant.anchor.clone(),
        factor: cell.variant.factor.clone(),
        seed: cell.seed,
        config: serde_json::to_value(&cfg).unwrap_or_default(),
        data: serde_json::to_value(&data_rec).unwrap_or_default(),
        initial_drift: part.initial_drift,
        epochs: part.epochs,
        seconds: Some(part.seconds),
        cpu_seconds: cpu_start.map(|_| part.cpu_seconds),
    };
    qcreep_reports::write_json(&dir.cell(cell.index), &rec)?;
    let _ = std::fs::remove_dir_all(&work);
    Ok(rec)
}

/// Rebuild a study folder from a collected `study.json` (a committed report): `design.json`
/// from its name, design, device and dtype, and one `cells/NNNN.json` per cell record (wall times
/// are not in `study.json`, so the restored records have none). Each record must be the plan's
/// cell at its index. Then `collect` re-derives the reports (after a change of the statistics)
/// and `--resume` trains the cells still missing, on a machine that never held the folder.
/// Unfinished cells whose `work/NNNN/` folder lies beside `study_json` (`collect
/// --with-checkpoints`) are restored with it, so `--resume` continues them from the epoch they
/// reached. Refuses a folder that already holds a study.
pub fn restore(study_json: &Path, out: &Path) -> Result<Restored, StudyError> {
    let bad = |what: String| StudyError::Format { path: study_json.display().to_string(), what };
    let text = std::fs::read_to_string(study_json).map_err(|e| StudyError::Io { path: study_json.display().to_string(), source: e })?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let schema = v["schema"].as_str().unwrap_or_default();
    if !schema.starts_with("qcreep.study/") {
        return Err(bad(format!("expected a qcreep.study/N file, found schema {schema:?}")));
    }
    let design_v = v.get("design").cloned().ok_or_else(|| bad("no design".into()))?;
    let spec = StudySpec::from_report(v["name"].as_str().ok_or_else(|| bad("name: expected a string".into()))?, &design_v).map_err(bad)?;
    spec.validate()?;
    let cells: Vec<CellRecord> = serde_json::from_value(v.get("cells").cloned().unwrap_or_default()).map_err(|e| bad(format!("cells: {e}")))?;
    let plan = spec.plan();
    for c in &cells {
        let planned = plan.get(c.index).map(|p| p.id.as_str());
        if planned != Some(c.id.as_str()) || c.schema != CELL_SCHEMA {
            return Err(bad(format!("cell {} is {:?} ({}), the plan says {:?}", c.index, c.id, c.schema, planned.unwrap_or_default())));
        }
    }
    let dir = StudyDir::new(out);
    if dir.read_design()?.is_some() {
        return Err(StudyError::Config { what: format!("{}: already holds a study; restore into an empty folder", out.display()) });
    }
    dir.prepare(&spec)?;
    for c in &cells {
        qcreep_reports::write_json(&dir.cell(c.index), c)?;
    }
    // Unfinished cells whose last checkpoint was committed beside the report (`collect
    // --with-checkpoints`): their work folders, so that `--resume` continues from that epoch.
    let beside = StudyDir::new(study_json.parent().unwrap_or(Path::new(".")));
    let finished: std::collections::BTreeSet<usize> = cells.iter().map(|c| c.index).collect();
    let mut resumable = Vec::new();
    for (i, p) in beside.in_progress(&plan) {
        if finished.contains(&i) || !beside.work(i).join("checkpoint.npz").exists() {
            continue;
        }
        copy_work(&beside.work(i), &dir.work(i))?;
        resumable.push((i, p.epochs.len()));
    }
    Ok(Restored { cells: cells.len(), resumable })
}

/// What [`restore`] put back.
#[derive(Debug, Clone, PartialEq)]
pub struct Restored {
    /// Finished cells.
    pub cells: usize,
    /// Unfinished cells restored with their last checkpoint: (index, epochs reached).
    pub resumable: Vec<(usize, usize)>,
}

/// What [`collect`] wrote.
#[derive(Debug, Clone)]
pub struct Collected {
    /// The report.
    pub report: StudyReport,
    /// The SVG files, relative to the output folder.
    pub plots: Vec<String>,
    /// Author log files that did not parse.
    pub skipped_logs: Vec<String>,
}

/// Merge the finished cells of `dirs` (which must hold the same study) and write
/// `out/study.json`, `out/report.md`, `out/epochs.csv` and `out/plots/*.svg`. `fixtures`: where the authors'
/// per-epoch logs are (`authors-torch/`, `authors-jax/`), if anywhere; `axis`: the plots' x-axis
/// (epochs, optimizer steps or images seen).
pub fn collect(dirs: &[PathBuf], out: &Path, fixtures: Option<&Path>, command: &str, axis: qcreep_reports::plot::XAxis) -> Result<Collected, StudyError> {
    collect_with(dirs, out, fixtures, command, axis, false)
}

/// [`collect`], and with `keep_work` each unfinished cell's last checkpoint and progress file
/// copied to `out/work/NNNN/` (the cell's folder in the study that has gone furthest), so that a
/// committed report can be resumed on another machine: `restore` puts them back.
pub fn collect_with(dirs: &[PathBuf], out: &Path, fixtures: Option<&Path>, command: &str, axis: qcreep_reports::plot::XAxis, keep_work: bool) -> Result<Collected, StudyError> {
    let mut spec: Option<(PathBuf, DesignFile)> = None;
    let mut cells: BTreeMap<usize, (PathBuf, CellRecord)> = BTreeMap::new();
    // Unfinished cells: the folder and progress that reached the most epochs.
    let mut running: BTreeMap<usize, (PathBuf, Partial)> = BTreeMap::new();
    for d in dirs {
        let sd = StudyDir::new(d);
        let Some(df) = sd.read_design()? else {
            return Err(StudyError::Config { what: format!("{}: no design.json (not a study folder)", d.display()) });
        };
        if let Some((p, first)) = &spec {
            if first.spec != df.spec {
                return Err(StudyError::Config { what: format!("{} and {} hold different studies ({})", p.display(), d.display(), spec_difference(&first.spec, &df.spec)) });
            }
        } else {
            spec = Some((d.clone(), df));
        }
        for (i, c) in sd.finished()? {
            let plan_id = spec.as_ref().and_then(|s| s.1.cells.get(i).map(|c| c.id.clone()));
            if plan_id.as_deref() != Some(c.id.as_str()) {
                return Err(StudyError::Format { path: sd.cell(i).display().to_string(), what: format!("cell {i} is {:?}, the plan says {:?}", c.id, plan_id.unwrap_or_default()) });
            }
            if let Some((p, prev)) = cells.get(&i) {
                let strip = |c: &CellRecord| CellRecord { seconds: None, cpu_seconds: None, ..c.clone() };
                if strip(prev) != strip(&c) {
                    return Err(StudyError::Format { path: sd.cell(i).display().to_string(), what: format!("cell {} differs from {}", c.id, p.display()) });
                }
                continue;
            }
            cells.insert(i, (sd.cell(i), c));
        }
        if let Some((_, df)) = &spec {
            for (i, p) in sd.in_progress(&df.cells) {
                if running.get(&i).is_none_or(|(_, q)| q.epochs.len() < p.epochs.len()) {
                    running.insert(i, (sd.work(i), p));
                }
            }
        }
    }
    running.retain(|i, _| !cells.contains_key(i));
    let (_, df) = spec.ok_or_else(|| StudyError::Config { what: "no study folder given".into() })?;
    let planned: Vec<String> = df.cells.iter().map(|c| c.id.clone()).collect();
    let mut design = serde_json::to_value(&df.spec.design).unwrap_or_default();
    design["device"] = df.spec.device.clone().into();
    design["dtype"] = df.spec.dtype.clone().into();
    let mut report = qcreep_reports::study::build(&df.spec.name, design, &planned, cells.into_values().map(|c| c.1).collect());
    let (logs, skipped_logs) = fixtures.map(qcreep_reports::study::author_logs).unwrap_or_default();
    let paper = qcreep_reports::paper::PaperTables::bundled().map_err(|e| StudyError::Config { what: format!("the bundled paper tables: {e}") })?;
    report.in_progress = running
        .iter()
        .filter_map(|(&i, (_, p))| {
            let c = df.cells.get(i)?;
            Some(df.spec.in_progress(c, p.initial_drift, p.epochs.clone()))
        })
        .collect();
    if keep_work {
        // A checkpoint copied by an earlier collect whose cell has finished since is stale.
        for c in &report.cells {
            let stale = StudyDir::new(out).work(c.index);
            if stale.exists() {
                std::fs::remove_dir_all(&stale).map_err(|e| StudyError::Io { path: stale.display().to_string(), source: e })?;
            }
        }
        for (&i, (from, _)) in &running {
            let to = StudyDir::new(out).work(i);
            if std::fs::canonicalize(from).ok() != std::fs::canonicalize(&to).ok() {
                copy_work(from, &to)?;
            }
        }
    }
    report.reproduction = qcreep_reports::reproduce::compare(&report, &logs, &paper);
    if let Some(line) = qcreep_reports::reproduce::summary(&report.reproduction) {
        // After the smoke-test line (if any), before the per-gap lines.
        let at = usize::from(qcreep_reports::study::smoke_test(&report.design).is_some());
        report.conclusion.insert(at, line);
    }
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    let plot_dir = out.join("plots");
    std::fs::create_dir_all(&plot_dir).map_err(|e| io(&plot_dir, e))?;
    let mut plots = Vec::new();
    let running_records: Vec<CellRecord> = report.in_progress.iter().map(|c| c.as_record()).collect();
    let mut keys = qcreep_reports::study::dataset_levels(&report.groups, |g| (&g.dataset, g.level));
    for k in qcreep_reports::study::dataset_levels(&running_records, |c| (&c.dataset, c.level)) {
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (ds, level) in &keys {
        let ls: Vec<_> = logs.iter().filter(|l| &l.dataset == ds && l.level == *level).collect();
        // The anchors over the variants' seeds (when the variants have fewer seeds than the
        // anchors, as in `first-epoch`), for the factor panels.
        let variant_seeds: std::collections::BTreeSet<u64> = report.cells.iter().filter(|c| &c.dataset == ds && c.level == *level && c.factor.is_some()).map(|c| c.seed).collect();
        let anchor_seeds: std::collections::BTreeSet<u64> = report.cells.iter().filter(|c| &c.dataset == ds && c.level == *level && c.factor.is_none()).map(|c| c.seed).collect();
        let here: Vec<&CellRecord> = report.cells.iter().chain(&running_records).filter(|c| &c.dataset == ds && c.level == *level).collect();
        let paired_cells: Vec<&CellRecord> = if !variant_seeds.is_empty() && variant_seeds != anchor_seeds { here.iter().copied().filter(|c| c.factor.is_none() && variant_seeds.contains(&c.seed)).collect() } else { Vec::new() };
        // One epoch's images and batch per variant (and for the authors' runs: the full
        // training set with their protocol's batch), for the steps and images axes.
        let size = |v: &str| -> Option<(usize, usize)> {
            let full = qcreep_data::datasets::full_size(ds)?.0;
            match v {
                "authors-pytorch" => return Some((full, qcreep_train::Protocol::Torch.defaults().0)),
                "authors-jax" => return Some((full, qcreep_train::Protocol::Jax.defaults().0)),
                _ => {}
            }
            let c = report.cells.iter().find(|c| &c.dataset == ds && c.level == *level && c.variant == v)?;
            let images = c.data.get(0).and_then(|d| d["images_used"].as_u64())? as usize;
            let batch = c.config["batch"].as_u64()? as usize;
            Some((images, batch))
        };
        for m in qcreep_reports::study::METRICS {
            let title = format!("{ds}, level {level}: {} (every seed, median bold)", qcreep_reports::plot::label(m));
            let logs_here: Vec<_> = if m.contains("loss") || m.contains("acc") { ls.clone() } else { Vec::new() };
            let floor = (*level == 2 && m.ends_with("loss")).then_some((qcreep_reports::plot::FLOOR_ZERO_BIAS, "floor of a normalised state, zero biases: log(1 + 9/e) = 1.461"));
            let curves = qcreep_reports::plot::curves(&here, m);
            let paired = qcreep_reports::plot::curves(&paired_cells, m);
            if let Some(svg) = qcreep_reports::plot::panels(&title, m, &curves, &paired, &logs_here, axis, &size, floor).map_err(|what| StudyError::Config { what: format!("plot {ds} level {level} {m}: {what}") })? {
                let name = format!("plots/{ds}-level{level}-{m}{}.svg", axis.suffix());
                qcreep_reports::write_atomic(&out.join(&name), svg.as_bytes())?;
                plots.push(name);
            }
        }
    }
    qcreep_reports::write_json(&out.join("study.json"), &report)?;
    qcreep_reports::write_atomic(&out.join("epochs.csv"), qcreep_reports::csv::study_epochs(&report, &logs).render().as_bytes())?;
    let md = qcreep_reports::study::markdown(&report, &paper, &logs, &plots, command, &qcreep_reports::reproduce::markdown(&report.reproduction, &report));
    qcreep_reports::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(Collected { report, plots, skipped_logs })
}

/// Slurm resources of one cell of `level`: `(cpus, memory MiB, time limit minutes)`. The time
/// is 3× an estimate from measured step times (training per image and epoch on 2 cores,
/// testing included: docs/performance.md, "Design numbers") plus 15 minutes.
pub fn slurm_resources(spec: &StudySpec, level: u8) -> (usize, usize, usize) {
    let d = &spec.design;
    let per_image = if level == 2 { 4e-3 } else { 1.2e-4 };
    let images = |ds: &str| -> f64 {
        let (train, test) = qcreep_data::datasets::full_size(ds).unwrap_or((60_000, 10_000));
        d.limit_train.unwrap_or(train) as f64 + 0.3 * d.limit_test.unwrap_or(test) as f64
    };
    let worst = d.datasets.iter().map(|ds| images(ds)).fold(0.0, f64::max);
    let epochs = d.epochs.unwrap_or(100) as f64;
    let minutes = (3.0 * per_image * worst * epochs / 60.0).ceil() as usize + 15;
    (2, if level == 2 { 4096 } else { 2048 }, minutes)
}

/// Write `DIR/slurm/`: `level<L>.sbatch` (a job array of that level's cells, one task per
/// cell, resources per level, an output file per task), `collect.sbatch` and `submit.sh`, which
/// submits every cell without a finished record (so rerunning it resubmits failed ones) and a
/// collect job that runs after them. Returns the files written.
pub fn emit_slurm(spec: &StudySpec, dir: &StudyDir, exe: &Path) -> Result<Vec<PathBuf>, StudyError> {
    let sdir = dir.root.join("slurm");
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    std::fs::create_dir_all(sdir.join("logs")).map_err(|e| io(&sdir, e))?;
    let root = std::fs::canonicalize(&dir.root).map_err(|e| io(&dir.root, e))?;
    let exe = std::fs::canonicalize(exe).map_err(|e| io(exe, e))?;
    let q = |p: &Path| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    let cells = spec.plan();
    let mut written = Vec::new();
    let w = |p: &Path, s: &str| qcreep_reports::write_atomic(p, s.as_bytes()).map_err(StudyError::from);
    let mut levels_sh = String::new();
    for &level in &spec.design.levels {
        let (cpus, mem, minutes) = slurm_resources(spec, level);
        let ix: Vec<usize> = cells.iter().filter(|c| c.level == level).map(|c| c.index).collect();
        let p = sdir.join(format!("level{level}.sbatch"));
        let body = format!(
            "#!/bin/bash\n# qcreep study `{name}`: the level-{level} cells, one array task per cell (the task id is the\n# cell's index in design.json). submit.sh passes --array with the cells still to run.\n#SBATCH --job-name=qcreep-{name}-L{level}\n#SBATCH --cpus-per-task={cpus}\n#SBATCH --mem={mem}M\n#SBATCH --time={minutes}\n#SBATCH --output={out}/cell-%a.out\n#SBATCH --error={out}/cell-%a.out\nset -euo pipefail\nexport RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{cpus}}}\"\nexec {exe} study --out {root} --cell \"$SLURM_ARRAY_TASK_ID\"\n",
            name = spec.name,
            out = sdir.join("logs").display(),
            exe = q(&exe),
            root = q(&root),
        );
        w(&p, &body)?;
        written.push(p);
        levels_sh.push_str(&format!("submit_level {level} \"{}\"\n", ix.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(" ")));
    }
    let collect = sdir.join("collect.sbatch");
    w(&collect, &format!(
        "#!/bin/bash\n#SBATCH --job-name=qcreep-{name}-collect\n#SBATCH --cpus-per-task=1\n#SBATCH --mem=1024M\n#SBATCH --time=30\n#SBATCH --output={out}/collect.out\nset -euo pipefail\nexec {exe} study collect {root} --out {root}\n",
        name = spec.name,
        out = sdir.join("logs").display(),
        exe = q(&exe),
        root = q(&root)
    ))?;
    written.push(collect);
    let submit = sdir.join("submit.sh");
    w(&submit, &format!(
        r#"#!/usr/bin/env bash
# Submit every cell of study `{name}` that has no finished record in {root}/cells, one job
# array per level, then a collect job that runs after all of them (afterany: it also reports
# which cells failed). Run it again to resubmit the cells that failed or were cancelled.
# Prints the job ids, one per line (the collect job last).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root={root}
deps=()
submit_level() {{
  local level=$1 todo=()
  for i in $2; do
    [ -f "$root/cells/$(printf %04d "$i").json" ] || todo+=("$i")
  done
  [ ${{#todo[@]}} -gt 0 ] || return 0
  local spec="" start="" prev=""
  for i in "${{todo[@]}}"; do
    if [ -n "$prev" ] && [ "$i" -eq $((prev + 1)) ]; then prev=$i; continue; fi
    [ -n "$start" ] && spec+="${{spec:+,}}$([ "$start" = "$prev" ] && echo "$start" || echo "$start-$prev")"
    start=$i; prev=$i
  done
  spec+="${{spec:+,}}$([ "$start" = "$prev" ] && echo "$start" || echo "$start-$prev")"
  local id
  id=$(sbatch --parsable --array="$spec" "$here/level$level.sbatch")
  echo "$id"
  deps+=("$id")
}}
{levels_sh}if [ ${{#deps[@]}} -gt 0 ]; then
  sbatch --parsable --dependency="afterany:$(IFS=:; echo "${{deps[*]}}")" "$here/collect.sbatch"
else
  sbatch --parsable "$here/collect.sbatch"
fi
"#,
        name = spec.name,
        root = q(&root),
    ))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for p in written.iter().chain(std::iter::once(&submit)) {
            let _ = std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o755));
        }
    }
    written.push(submit);
    Ok(written)
}

/// CPU seconds per training image and epoch (testing included) of a full-data cell, by level,
/// parameter dtype and batch, measured on 2026-12-22 on the 2-core reference machine (one thread
/// a cell, two cells at a time) by the binary of revision b4e1874950c9:
///
/// - levels 0 and 1: the medians of the `final` preset's cells' `cpu_seconds` per training image
///   and epoch (Fashion-MNIST and MNIST; CIFAR-10's three-channel images cost 1.1–1.5× these);
/// - level 2: one epoch on 6,000 Fashion-MNIST training images scored on 2,000 test images
///   (`qcreep train --level 2 --protocol P --param-dtype D --epochs 1 --limit-train 6000
///   --limit-test 2000`, CPU time by `/usr/bin/time`), scaled to a full epoch's 60,000 + 10,000 with
///   the test pass at a third of a training image; complex parameters cost more once they drift
///   (the general eigensolver, then Taylor), so theirs is a first-epoch floor.
///
/// The fallback of [`estimate`] where a study folder has no finished cell of that kind, and the
/// weights of `qcreep study`'s progress bar.
pub fn default_rate(level: u8, param_dtype: &str, batch: usize) -> f64 {
    match (level, param_dtype == "complex", batch >= 1000) {
        (0, true, false) => 1.4e-5,
        (0, true, true) => 5.8e-6,
        (0, false, false) => 1.7e-5,
        (0, false, true) => 6.3e-6,
        (1, true, false) => 8.2e-5,
        (1, true, true) => 2.6e-5,
        (1, false, false) => 2.9e-5,
        (1, false, true) => 9.9e-6,
        (_, true, false) => 1.9e-3,
        (_, true, true) => 2.4e-3,
        (_, false, false) => 1.4e-3,
        (_, false, true) => 2.2e-3,
    }
}

/// Training images × epochs of a cell (the unit of [`default_rate`]).
pub fn image_epochs(cfg: &qcreep_train::TrainConfig) -> f64 {
    let full = qcreep_data::datasets::full_size(&cfg.dataset).map_or(60_000, |s| s.0);
    (cfg.limit_train.unwrap_or(full) * cfg.epochs) as f64
}

/// The CPU seconds [`default_rate`] expects a cell to take.
pub fn default_cost(cfg: &qcreep_train::TrainConfig) -> f64 {
    default_rate(cfg.level, &param_dtype_name(cfg), cfg.batch) * image_epochs(cfg)
}

fn param_dtype_name(cfg: &qcreep_train::TrainConfig) -> String {
    format!("{:?}", cfg.param_dtype).to_lowercase()
}

/// The estimated CPU time of one level of a study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelEstimate {
    /// Level.
    pub level: u8,
    /// Cells planned.
    pub cells: usize,
    /// Cells finished.
    pub done: usize,
    /// Estimated CPU hours of all its cells.
    pub cpu_hours: f64,
    /// Estimated CPU hours of the unfinished ones.
    pub cpu_hours_left: f64,
    /// How many finished cells the rates come from (0: [`default_rate`] only).
    pub measured_cells: usize,
    /// Unfinished cells with checkpointed epochs: their epochs done are credited (only the epochs
    /// left count in `cpu_hours_left`) and, where they recorded CPU time, their rate is measured
    /// too.
    #[serde(default)]
    pub in_progress: usize,
}

/// The estimated CPU time per level: each cell's training images × epochs times a rate, the
/// rate measured from the folder's cells of the same level, parameter dtype and batch — the
/// finished ones (CPU seconds where recorded, else wall seconds) and the epochs checkpointed by
/// unfinished ones (`progress`, CPU seconds only) — and [`default_rate`] where none has run. An
/// unfinished cell's epochs done are taken off what is left.
pub fn estimate(spec: &StudySpec, done: &BTreeMap<usize, CellRecord>, progress: &BTreeMap<usize, CellProgressSoFar>) -> Vec<LevelEstimate> {
    let units = image_epochs;
    let kind = |cfg: &qcreep_train::TrainConfig| (cfg.level, param_dtype_name(cfg), cfg.batch);
    // Per kind: seconds, image-epochs, finished cells measured.
    let mut measured: BTreeMap<(u8, String, usize), (f64, f64, usize)> = BTreeMap::new();
    let cells = spec.plan();
    for c in &cells {
        let cfg = spec.config(c);
        if let Some(r) = done.get(&c.index) {
            let Some(sec) = r.cpu_seconds.or(r.seconds) else { continue };
            let e = measured.entry(kind(&cfg)).or_default();
            e.0 += sec;
            e.1 += units(&cfg);
            e.2 += 1;
        } else if let Some(CellProgressSoFar { epochs, cpu_seconds: Some(sec) }) = progress.get(&c.index).copied() {
            let e = measured.entry(kind(&cfg)).or_default();
            e.0 += sec;
            e.1 += units(&cfg) * share_done(epochs, &cfg);
        }
    }
    let mut out: Vec<LevelEstimate> = Vec::new();
    for &level in &crate::design::blocks(&spec.design).iter().flat_map(|b| b.levels.clone()).fold(Vec::new(), |mut v, l| {
        if !v.contains(&l) {
            v.push(l);
        }
        v
    }) {
        let mut est = LevelEstimate { level, cells: 0, done: 0, cpu_hours: 0.0, cpu_hours_left: 0.0, measured_cells: 0, in_progress: 0 };
        for c in cells.iter().filter(|c| c.level == level) {
            let cfg = spec.config(c);
            let k = kind(&cfg);
            let rate = measured.get(&k).filter(|m| m.1 > 0.0).map_or_else(|| default_rate(k.0, &k.1, k.2), |m| m.0 / m.1);
            let h = rate * units(&cfg) / 3600.0;
            est.cells += 1;
            est.cpu_hours += h;
            if done.contains_key(&c.index) {
                est.done += 1;
            } else if let Some(p) = progress.get(&c.index) {
                est.in_progress += 1;
                est.cpu_hours_left += h * (1.0 - share_done(p.epochs, &cfg));
            } else {
                est.cpu_hours_left += h;
            }
        }
        est.measured_cells = measured.iter().filter(|(k, _)| k.0 == level).map(|(_, v)| v.2).sum();
        out.push(est);
    }
    out
}

/// The share of a cell's epochs that `epochs` checkpointed ones make (at most 1).
fn share_done(epochs: usize, cfg: &qcreep_train::TrainConfig) -> f64 {
    epochs.min(cfg.epochs) as f64 / cfg.epochs.max(1) as f64
}

/// Threads for each of `workers` processes running cells side by side on this machine: the
/// available cores shared out (at least one each).
pub fn threads_per_worker(workers: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / workers.max(1)).max(1)
}

/// Size this process's global thread pool (before anything has used it); a pool already built
/// keeps its size, which is what the `Err` says.
pub fn set_threads(n: usize) -> Result<(), String> {
    rayon::ThreadPoolBuilder::new().num_threads(n).build_global().map_err(|e| e.to_string())
}

/// Everything that can go wrong in a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A bad option, study file or folder.
    #[error("{what}")]
    Config {
        /// What is wrong.
        what: String,
    },
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A malformed study file.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// From the model.
    #[error(transparent)]
    Backend(#[from] qcreep_backends::BackendError),
    /// From training (configuration, a run, its checkpoint).
    #[error(transparent)]
    Train(#[from] qcreep_train::TrainError),
    /// From reading a dataset or a file.
    #[error(transparent)]
    Data(#[from] qcreep_data::DataError),
    /// Writing a report or reading a versioned file.
    #[error(transparent)]
    Report(#[from] qcreep_reports::ReportError),
}
