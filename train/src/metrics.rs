//! What a run records: the per-epoch metrics under the authors' names, `metrics.json`
//! (`qcreep.train/1`, schema below) and `metrics.csv` (the same epochs as a table), the data a
//! split used, and the files of a run folder.
use crate::config::TrainConfig;
use qcreep_data::datasets::{Dataset, SourceFile};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Per-epoch metrics under the authors' PyTorch names, plus the loss of every step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Mean over the epoch's batches of the batch-mean cross-entropy.
    pub train_losses: Vec<f64>,
    /// Test-set mean cross-entropy after the epoch.
    pub test_losses: Vec<f64>,
    /// Mean over the epoch's batches of the batch accuracy (timing per [`AccTiming`]).
    pub train_accs: Vec<f64>,
    /// Test-set accuracy after the epoch.
    pub test_accs: Vec<f64>,
    /// The loss of every step, in order.
    pub step_losses: Vec<f64>,
}

impl Metrics {
    pub(crate) fn fields(&self) -> [(&'static str, &Vec<f64>); 5] {
        [
            ("train_losses", &self.train_losses),
            ("test_losses", &self.test_losses),
            ("train_accs", &self.train_accs),
            ("test_accs", &self.test_accs),
            ("step_losses", &self.step_losses),
        ]
    }
}

/// `metrics.json` (schema `qcreep.train/1`), rewritten atomically after every epoch:
/// ```text
/// { "schema": "qcreep.train/1", "revision", "device", "dtype",
///   "config": { TrainConfig },            // everything that determines the run
///   "epochs_completed": usize,
///   "train_losses": [f64], "test_losses": [f64], "train_accs": [f64], "test_accs": [f64],
///                                         // one an epoch, the authors' PyTorch names and meaning
///   "step_losses": [f64],                 // one a step
///   "epoch_seconds": [f64],               // wall time of each epoch (not part of the identity
///                                         // of a run: everything else is bit-identical on resume)
///   "train_samples_per_s": [f64],
///   "data": [ { "split": "train"|"test", "files": [{ "path", "bytes", "sha256_prefix" }],
///               "images_available", "images_used", "subset_seed": u64|null } ],
///   "test_readouts": [ ReadoutRecord ] }  // level 2: one an epoch, the test pass's readout
///                                         // (loss, floors, ‖ψ‖², logit range, bias, scale);
///                                         // absent below level 2 and in files written before it
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsFile {
    /// `qcreep.train/1`.
    pub schema: String,
    /// Git revision.
    pub revision: String,
    /// Device.
    pub device: String,
    /// Dtype.
    pub dtype: String,
    /// The configuration.
    pub config: TrainConfig,
    /// Epochs completed.
    pub epochs_completed: usize,
    /// The metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Wall time of each epoch.
    pub epoch_seconds: Vec<f64>,
    /// Training throughput of each epoch.
    pub train_samples_per_s: Vec<f64>,
    /// The data the run used: files, counts, subset seeds (train, then test).
    #[serde(default)]
    pub data: Vec<SplitRecord>,
    /// At level 2, the readout of each epoch's test pass ([`crate::readout`]); empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub test_readouts: Vec<crate::readout::Readout>,
}

/// Which data a split of a run (or an evaluation) really used: the files, how many images they
/// hold, how many were used and, for a sample, its seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitRecord {
    /// `train` or `test`.
    pub split: String,
    /// The files read.
    pub files: Vec<SourceFile>,
    /// Images in the files.
    pub images_available: usize,
    /// Images used.
    pub images_used: usize,
    /// Seed of the class-balanced sample ([`qcreep_data::datasets::balanced_subset`]); `None` when every image was used.
    pub subset_seed: Option<u64>,
}

impl SplitRecord {
    /// The record of `idx` drawn from `ds` with `seed`.
    pub fn new(split: &str, ds: &Dataset, idx: &[usize], seed: u64) -> Self {
        Self {
            split: split.into(),
            files: ds.sources.clone(),
            images_available: ds.n,
            images_used: idx.len(),
            subset_seed: (idx.len() < ds.n).then_some(seed),
        }
    }
}

impl std::fmt::Display for SplitRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.subset_seed {
            Some(s) => write!(f, "{} split: {} of {} images (class-balanced sample, seed {s}) from", self.split, self.images_used, self.images_available)?,
            None => write!(f, "{} split: all {} images from", self.split, self.images_available)?,
        }
        for file in &self.files {
            write!(f, "\n  {file}")?;
        }
        Ok(())
    }
}

/// The schema of `metrics.json`.
pub const TRAIN_SCHEMA: &str = "qcreep.train/1";

/// The columns of `metrics.csv` ([`MetricsFile::epochs_csv`]).
pub const EPOCH_COLUMNS: [&str; 11] = ["epoch", "train_loss", "train_acc", "test_loss", "test_acc", "seconds", "train_samples_per_s", "logit_range", "ce_floor_unit", "ce_floor", "readout_scale"];

impl MetricsFile {
    /// `metrics.csv`: the per-epoch part of `metrics.json` as a tidy table
    /// ([`qcreep_reports::csv`]: quoting, numbers that read back to the bit), one row an epoch:
    /// `epoch` (1-based), the authors' four metrics under qcreep's names (accuracies as
    /// fractions), the epoch's wall `seconds` and `train_samples_per_s`, and at level 2 the test
    /// pass's readout (`logit_range`, `ce_floor_unit`, `ce_floor`, and `readout_scale` with
    /// `--readout-scale`); a value the file does not hold is an empty field. The step losses
    /// stay in `metrics.json`.
    pub fn epochs_csv(&self) -> qcreep_reports::csv::Table<11> {
        use qcreep_reports::csv::maybe;
        let mut t = qcreep_reports::csv::Table::new(EPOCH_COLUMNS);
        let m = &self.metrics;
        for e in 0..self.epochs_completed.min(m.test_losses.len()) {
            let at = |v: &Vec<f64>| maybe(v.get(e).copied());
            let r = self.test_readouts.get(e);
            t.push([
                (e + 1).to_string(),
                at(&m.train_losses),
                at(&m.train_accs),
                at(&m.test_losses),
                at(&m.test_accs),
                at(&self.epoch_seconds),
                at(&self.train_samples_per_s),
                maybe(r.map(|r| r.logit_range)),
                maybe(r.map(|r| r.ce_floor_unit)),
                maybe(r.map(|r| r.ce_floor)),
                maybe(r.and_then(|r| r.scale)),
            ]);
        }
        t
    }
}

/// The files of a run folder.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// `DIR/checkpoint.npz`.
    pub checkpoint: PathBuf,
    /// `DIR/metrics.json`.
    pub metrics: PathBuf,
    /// `DIR/metrics.csv`: the per-epoch metrics as a table ([`MetricsFile::epochs_csv`]),
    /// rewritten with `metrics.json`.
    pub metrics_csv: PathBuf,
}

impl RunFiles {
    /// The files in `dir`.
    pub fn new(dir: &Path) -> Self {
        Self { checkpoint: dir.join("checkpoint.npz"), metrics: dir.join("metrics.json"), metrics_csv: dir.join("metrics.csv") }
    }
}
