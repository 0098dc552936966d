//! The discrepancy study's results: per-cell records, their aggregation over seeds, the effect
//! of every factor with a 95% interval, the computed conclusion, and `report.md`.
//!
//! ## `qcreep.study-cell/1` (`DIR/cells/NNNN.json`, one per finished cell, written atomically)
//! ```text
//! { "schema": "qcreep.study-cell/1", "study": name, "revision",
//!   "index", "id": "<dataset>/level<L>/<variant>/seed<S>", "dataset", "level",
//!   "variant", "anchor", "factor": name | null, "seed",
//!   "config": { TrainConfig },          // what was trained (qcreep.train/1's config)
//!   "data": [ SplitRecord ],            // files, images used, subset seed (train, test)
//!   "initial_drift": { "psi_norm", "unitarity", "hermiticity" },   // before the first step
//!   "epochs": [ { "epoch", "train_loss", "test_loss", "train_acc", "test_acc",
//!                 "psi_norm", "unitarity", "hermiticity",        // after each epoch
//!                 "revision",                    // the binary that trained it (optional:
//!                                                // absent in epochs trained before 2026-12-25)
//!                 "readout": { "images", "loss", "logit_range", "logit_std",
//!                              "psi_norm_sq_min", "psi_norm_sq_mean", "psi_norm_sq_max",
//!                              "bias": [f64], "ce_floor_unit", "ce_floor" } } ],
//!                 // readout: level 2 only, over the whole test sample (qcreep_train::readout)
//!   "seconds": f64,                     // wall time (not deterministic)
//!   "cpu_seconds": f64 }                // CPU time, all threads (not deterministic)
//! ```
//! Accuracies are fractions. Drift measures are `null` where the level has no such layer (see
//! `qcreep_train::drift`).
//!
//! ## `qcreep.study/2` (`DIR/study.json`, written by a run and by `qcreep study collect`)
//! ```text
//! { "schema": "qcreep.study/2", "name", "revision", "design": { … },
//!   "cells_planned", "cells_done", "missing": [id],
//!   "cells": [ cell record without "seconds" ],                  // by index
//!   "groups": [ { "dataset", "level", "variant", "anchor", "factor", "seeds": [u64],
//!                 "metrics": { name: { "mean": [f64], "std": [f64] } } } ],
//!                 // per epoch over seeds; std is the sample standard deviation (n − 1)
//!   "effects": [ { "dataset", "level", "anchor", "factor", "variant", "metric", "at",
//!                  "n", "log_scale", "anchor_mean", "variant_mean", "anchor_median",
//!                  "variant_median", "mean_diff", "estimate", "ci_low", "ci_high",
//!                  "identical", "decision": Decision | null, "verdict",
//!                  "gap_share": [share, low, high] | null } ],
//!                  // estimate and ci on the test's scale: accuracy differences, ln-loss ratios
//!   "gaps": [ { "dataset", "level", "metric", "at", "log_scale", "n": [torch, jax],
//!               "estimate", "se", "df", "ci": [lo, hi], "decision": Decision | null } ],
//!   "interval": "…",                    // how the intervals and verdicts are computed
//!   "conclusion": [ sentence ],
//!   "reproduction": [ { "dataset", "level", "anchor", "epoch", "metric",
//!                       "ours": { "source", "n", "mean", "std" }, "theirs": { … },
//!                       "diff", "ci": [lo, hi] | null, "method", "margin": f64 | null,
//!                       "decision": Decision | null, "verdict" } ],
//!                       // the anchors against the authors' runs (crate::reproduce)
//!   "in_progress": [ { "index", "id", "dataset", "level", "variant", "anchor", "factor",
//!                      "seed", "epochs_planned", "initial_drift", "epochs": [ … ] } ] }
//!                       // optional: planned cells not finished, their checkpointed epochs
//!                       // (DIR/work/NNNN/progress.json); they enter no statistic
//! Decision = { "p", "p_adj", "p_equiv", "p_equiv_adj", "margin",
//!              "verdict": "equivalent" | "differs" | "inconclusive" }   // crate::stats::verdict
//! ```
//! `qcreep.study/1` (before 2026-12-22) had no verdict fields, `gaps` or medians; its cells are
//! the same records, so `qcreep study restore` re-derives a `/2` report from a `/1` file.
//! Everything in `study.json` is a function of the cell records minus their wall times (and, for
//! `reproduction`, of the authors' logs and the paper's tables), so a study run on a cluster and
//! the same study run locally give byte-identical files.
use crate::paper::PaperTables;
pub use crate::stats::{mean_std, t975, t_interval};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Schema of a finished cell.
pub const CELL_SCHEMA: &str = "qcreep.study-cell/1";
/// Schema of `study.json`.
pub const STUDY_SCHEMA: &str = "qcreep.study/2";

/// The metrics kept per epoch, in report order.
pub const METRICS: [&str; 7] = ["train_loss", "test_loss", "train_acc", "test_acc", "psi_norm", "unitarity", "hermiticity"];

/// The drift measures of a model.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriftRecord {
    /// `max_b |‖ψ‖² − 1|` over a test batch.
    pub psi_norm: Option<f64>,
    /// `max ‖U†U − I‖_F` over the SU layers.
    pub unitarity: Option<f64>,
    /// `max ‖G − G†‖_F` over the generators.
    pub hermiticity: Option<f64>,
}

/// The metrics after one epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based.
    pub epoch: usize,
    /// Mean over the epoch's batches of the batch loss.
    pub train_loss: f64,
    /// Test-sample mean loss after the epoch.
    pub test_loss: f64,
    /// Mean train accuracy of the epoch (fraction).
    pub train_acc: f64,
    /// Test accuracy after the epoch (fraction).
    pub test_acc: f64,
    /// Drift after the epoch.
    #[serde(flatten)]
    pub drift: DriftRecord,
    /// The level-2 readout over the test sample after the epoch (`qcreep_train::readout`);
    /// absent below level 2 and in cells run before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub readout: Option<ReadoutRecord>,
    /// Git revision of the binary that trained this epoch. A cell resumed across sessions can be
    /// trained by several binaries, and the cell's own `revision` names only the one that
    /// finished it. Absent in epochs trained before it was recorded (2026-12-25).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<String>,
}

/// The level-2 readout over the test sample (`qcreep_train::readout::Readout`, whose docs derive
/// the floor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReadoutRecord {
    /// Images.
    pub images: usize,
    /// Mean cross-entropy over them.
    pub loss: f64,
    /// Mean over images of `max_k z_k − min_k z_k`.
    pub logit_range: f64,
    /// Mean over classes of the standard deviation of `z_k` over the images.
    pub logit_std: f64,
    /// Smallest `‖ψ‖²`.
    pub psi_norm_sq_min: f64,
    /// Mean `‖ψ‖²`.
    pub psi_norm_sq_mean: f64,
    /// Largest `‖ψ‖²`.
    pub psi_norm_sq_max: f64,
    /// The head's bias (real part).
    pub bias: Vec<f64>,
    /// The floor for normalised states: mean of `log(1 + Σ_{j≠y} e^{b_j − b_y − 1})` (with a
    /// [`Self::scale`] `s`, `− |s|` in place of `− 1`).
    pub ce_floor_unit: f64,
    /// The floor with each image's own `‖ψ‖²`.
    pub ce_floor: f64,
    /// The head's learnable output scale `s` (`z = s·p + b`, the readout-scale control); absent
    /// for the authors' readout (`s = 1`). With it both floors take `r = |s|·‖ψ‖²`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

impl EpochRecord {
    /// A metric by name ([`METRICS`]).
    pub fn get(&self, m: &str) -> Option<f64> {
        match m {
            "train_loss" => Some(self.train_loss),
            "test_loss" => Some(self.test_loss),
            "train_acc" => Some(self.train_acc),
            "test_acc" => Some(self.test_acc),
            "psi_norm" => self.drift.psi_norm,
            "unitarity" => self.drift.unitarity,
            "hermiticity" => self.drift.hermiticity,
            _ => None,
        }
    }
}

/// One finished cell (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    /// [`CELL_SCHEMA`].
    pub schema: String,
    /// The study's name.
    pub study: String,
    /// Git revision that ran it.
    pub revision: String,
    /// Position in the plan.
    pub index: usize,
    /// Stable identity.
    pub id: String,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Variant name (`torch`, `jax+init`, …).
    pub variant: String,
    /// Its anchor.
    pub anchor: String,
    /// The flipped factor (`None` for an anchor).
    pub factor: Option<String>,
    /// Seed.
    pub seed: u64,
    /// The training configuration.
    pub config: serde_json::Value,
    /// The data used.
    pub data: serde_json::Value,
    /// Drift of the initial parameters.
    pub initial_drift: DriftRecord,
    /// Metrics after each epoch.
    pub epochs: Vec<EpochRecord>,
    /// Wall time (not deterministic; left out of `study.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// CPU time of the process while it trained the cell, all threads (not deterministic; left
    /// out of `study.json`; absent in cells run before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_seconds: Option<f64>,
}

/// A planned cell that has not finished: the epochs it has checkpointed so far (module docs).
/// It enters no statistic: a cell's numbers are compared only at the horizon it was planned for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InProgress {
    /// Position in the plan.
    pub index: usize,
    /// Stable identity.
    pub id: String,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Variant name.
    pub variant: String,
    /// Its anchor.
    pub anchor: String,
    /// The flipped factor (`None` for an anchor).
    pub factor: Option<String>,
    /// Seed.
    pub seed: u64,
    /// The epochs the cell is planned to run.
    pub epochs_planned: usize,
    /// Drift of the initial parameters.
    pub initial_drift: DriftRecord,
    /// Metrics after each epoch reached.
    pub epochs: Vec<EpochRecord>,
}

impl InProgress {
    /// As a cell record (no configuration, data or revision), for the plots, which draw what a
    /// cell has reached.
    pub fn as_record(&self) -> CellRecord {
        CellRecord {
            schema: CELL_SCHEMA.into(),
            study: String::new(),
            revision: String::new(),
            index: self.index,
            id: self.id.clone(),
            dataset: self.dataset.clone(),
            level: self.level,
            variant: self.variant.clone(),
            anchor: self.anchor.clone(),
            factor: self.factor.clone(),
            seed: self.seed,
            config: serde_json::Value::Null,
            data: serde_json::Value::Null,
            initial_drift: self.initial_drift,
            epochs: self.epochs.clone(),
            seconds: None,
            cpu_seconds: None,
        }
    }
}

/// Mean and sample standard deviation per epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Mean over seeds.
    pub mean: Vec<f64>,
    /// Sample standard deviation over seeds (`n − 1`; 0 for one seed).
    pub std: Vec<f64>,
}

/// The cells of one (dataset, level, variant) over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Variant.
    pub variant: String,
    /// Anchor.
    pub anchor: String,
    /// Flipped factor.
    pub factor: Option<String>,
    /// Seeds present.
    pub seeds: Vec<u64>,
    /// Per-epoch series of every metric the level has.
    pub metrics: BTreeMap<String, Series>,
}

/// The effect of flipping one factor of one anchor on one metric at one epoch.
///
/// Accuracies are compared as paired differences (variant − anchor, by seed); losses as paired
/// differences of `ln loss` (a ratio: a diverging seed's loss is 10⁵ times the others', and on the
/// log scale it does not swamp the mean). `estimate`, `ci_low`, `ci_high` are on that scale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Effect {
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Anchor.
    pub anchor: String,
    /// Factor.
    pub factor: String,
    /// Variant name.
    pub variant: String,
    /// `test_loss`, `test_acc`, ….
    pub metric: String,
    /// `first` (after epoch 1) or `final` (after the last epoch).
    pub at: String,
    /// Seeds paired.
    pub n: usize,
    /// The test is on `ln` values (losses).
    pub log_scale: bool,
    /// Mean of the anchor's cells.
    pub anchor_mean: f64,
    /// Mean of the variant's cells.
    pub variant_mean: f64,
    /// Median of the anchor's cells.
    pub anchor_median: f64,
    /// Median of the variant's cells.
    pub variant_median: f64,
    /// Mean of the raw paired differences `variant − anchor`.
    pub mean_diff: f64,
    /// The tested quantity: mean paired difference (accuracy) or mean paired log ratio (loss).
    pub estimate: f64,
    /// 95% interval of `estimate` (`None` below two seeds).
    pub ci_low: Option<f64>,
    /// 95% interval of `estimate` (`None` below two seeds).
    pub ci_high: Option<f64>,
    /// Every paired run gave exactly the anchor's numbers: the factor does not act here (and is
    /// left out of the family).
    pub identical: bool,
    /// p-values and verdict (`None`: identical runs, or fewer than two seeds).
    #[serde(default)]
    pub decision: Option<crate::stats::verdict::Decision>,
    /// `no effect`, `moves it`, `inconclusive`, `no test` or `identical`.
    #[serde(default)]
    pub verdict: String,
    /// The effect as a share of the gap between the anchors, towards the other anchor
    /// (`estimate / ±gap`) with its 95% Fieller interval; `None` where the gap does not differ
    /// from zero or the interval is unbounded.
    #[serde(default)]
    pub gap_share: Option<(f64, f64, f64)>,
}

impl Effect {
    /// The verdict is "moves it".
    pub fn separates(&self) -> bool {
        self.decision.is_some_and(|d| d.verdict == crate::stats::verdict::Verdict::Differs)
    }

    /// The verdict is "no effect".
    pub fn no_effect(&self) -> bool {
        self.identical || self.decision.is_some_and(|d| d.verdict == crate::stats::verdict::Verdict::Equivalent)
    }
}

/// The gap between the anchors (jax − torch) on one metric at one epoch: Welch's test on
/// accuracies, on `ln loss` for losses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Metric.
    pub metric: String,
    /// `first` or `final`.
    pub at: String,
    /// On `ln` values.
    pub log_scale: bool,
    /// Runs of the torch and the jax anchor.
    pub n: (usize, usize),
    /// `mean(jax) − mean(torch)` on the test's scale.
    #[serde(deserialize_with = "null_as_nan::one")]
    pub estimate: f64,
    /// Its standard error (NaN, written `null`, with one run a side).
    #[serde(deserialize_with = "null_as_nan::one")]
    pub se: f64,
    /// Welch–Satterthwaite degrees of freedom (NaN, written `null`, with one run a side).
    #[serde(deserialize_with = "null_as_nan::one")]
    pub df: f64,
    /// 95% interval (NaN, written `null`, with one run a side).
    #[serde(deserialize_with = "null_as_nan::pair")]
    pub ci: (f64, f64),
    /// p-values and verdict.
    pub decision: Option<crate::stats::verdict::Decision>,
}

/// `serde_json` writes a non-finite float as `null`; these read such a `null` back as NaN, so
/// that a `study.json` whose gap has one run a side (no standard error, df or interval) reads
/// back (`study restore`, `study control`). Before, it did not: found on 2026-12-25 when
/// `final-level2` first held both anchors with one seed each.
mod null_as_nan {
    use serde::{Deserialize, Deserializer};

    /// A float or `null` (NaN).
    pub fn one<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// Two floats, each possibly `null`.
    pub fn pair<'de, D: Deserializer<'de>>(d: D) -> Result<(f64, f64), D::Error> {
        let (a, b) = <(Option<f64>, Option<f64>)>::deserialize(d)?;
        Ok((a.unwrap_or(f64::NAN), b.unwrap_or(f64::NAN)))
    }
}

/// How the intervals are computed (stored in `study.json`).
pub const INTERVAL: &str = "95% Student-t intervals, unadjusted: of the mean paired difference (variant − anchor, paired by seed, n − 1 df) for accuracies and of the mean paired difference of ln loss for losses; the gap between the anchors by Welch's test on the same scales. Verdicts from Holm-adjusted p-values over the report's family (every effect and gap of the test metrics; the train metrics' are a family of their own): no effect = equivalence within ±1 accuracy point or a loss ratio within 1.1 (TOST, each side at 0.025), moves it = two-sided p ≤ 0.05, else inconclusive. Shares of the gap: Fieller's 95% interval of effect / gap";

/// One side of a comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Side {
    /// Where the numbers come from: `qcreep`, `authors' pytorch logs`, `tab:res-avg-...`.
    pub source: String,
    /// Runs.
    pub n: usize,
    /// Mean over runs.
    pub mean: f64,
    /// Sample standard deviation over runs (`None`: not known, e.g. a table that prints means).
    pub std: Option<f64>,
}

/// One comparison of an anchor with the authors' runs (`crate::reproduce` computes them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// `torch` or `jax`.
    pub anchor: String,
    /// 1-based epoch.
    pub epoch: usize,
    /// `test_acc`, `test_loss`, `train_acc`, `train_loss`.
    pub metric: String,
    /// The anchor's seeds.
    pub ours: Side,
    /// The authors'.
    pub theirs: Side,
    /// `ours.mean − theirs.mean`.
    pub diff: f64,
    /// 95% interval of the difference.
    pub ci: Option<(f64, f64)>,
    /// `Welch (df 7.3)`, `t (df 4), their spread taken as ours: …`.
    pub method: String,
    /// The equivalence margin in the metric's units (`crate::stats::verdict::reproduction_margin`).
    #[serde(default)]
    pub margin: Option<f64>,
    /// Raw and Holm-adjusted p-values and the verdict (`None`: no test).
    #[serde(default)]
    pub decision: Option<crate::stats::verdict::Decision>,
    /// `reproduced`, `differs`, `inconclusive` or `no test` (`crate::stats::verdict`).
    pub verdict: String,
}

/// `study.json` (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyReport {
    /// [`STUDY_SCHEMA`].
    pub schema: String,
    /// The study's name.
    pub name: String,
    /// Revision of the cells (`mixed: a, b` when they differ).
    pub revision: String,
    /// The design.
    pub design: serde_json::Value,
    /// Cells in the plan.
    pub cells_planned: usize,
    /// Cells with results.
    pub cells_done: usize,
    /// Identities of planned cells without a result.
    pub missing: Vec<String>,
    /// The cells (wall times removed), by index.
    pub cells: Vec<CellRecord>,
    /// Aggregates over seeds.
    pub groups: Vec<Group>,
    /// Effects of every factor.
    pub effects: Vec<Effect>,
    /// The gaps between the anchors.
    #[serde(default)]
    pub gaps: Vec<Gap>,
    /// [`INTERVAL`].
    pub interval: String,
    /// The conclusion, one sentence per dataset and level.
    pub conclusion: Vec<String>,
    /// The anchors against the authors' runs (computed by `crate::reproduce`); empty for a subsampled
    /// study or when the collect had no fixtures.
    #[serde(default)]
    pub reproduction: Vec<Comparison>,
    /// Planned cells that have checkpointed some epochs but not finished, by index (absent in
    /// files written before 2026-12-22's third session: none were recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub in_progress: Vec<InProgress>,
}

fn group_key(c: &CellRecord) -> (String, u8, String) {
    (c.dataset.clone(), c.level, c.variant.clone())
}

/// Aggregate cells over seeds: one [`Group`] per (dataset, level, variant), in first-cell order.
pub fn groups(cells: &[CellRecord]) -> Vec<Group> {
    let mut order: Vec<(String, u8, String)> = Vec::new();
    let mut by: BTreeMap<(String, u8, String), Vec<&CellRecord>> = BTreeMap::new();
    for c in cells {
        let k = group_key(c);
        if !by.contains_key(&k) {
            order.push(k.clone());
        }
        by.entry(k).or_default().push(c);
    }
    order
        .into_iter()
        .map(|k| {
            let cs = &by[&k];
            let epochs = cs.iter().map(|c| c.epochs.len()).min().unwrap_or(0);
            let mut metrics = BTreeMap::new();
            for m in METRICS {
                let cols: Vec<Vec<f64>> = (0..epochs).map(|e| cs.iter().filter_map(|c| c.epochs[e].get(m)).collect()).collect();
                if cols.iter().all(|v| v.len() == cs.len()) && epochs > 0 {
                    let (mean, std) = cols.iter().map(|v| mean_std(v)).unzip();
                    metrics.insert(m.to_string(), Series { mean, std });
                }
            }
            Group { dataset: k.0.clone(), level: k.1, variant: k.2.clone(), anchor: cs[0].anchor.clone(), factor: cs[0].factor.clone(), seeds: cs.iter().map(|c| c.seed).collect(), metrics }
        })
        .collect()
}

/// The metrics whose effects are computed, and the epochs.
pub const EFFECT_METRICS: [&str; 4] = ["test_loss", "test_acc", "train_loss", "train_acc"];

/// The value an effect or a gap tests: the accuracy itself, `ln` of a loss.
fn scaled(metric: &str, v: f64) -> f64 {
    if metric.ends_with("_loss") { v.ln() } else { v }
}

/// The effect of every factor from every anchor (paired by seed), at the first and last epoch,
/// each with its test; the verdicts and shares of the gap are filled in by [`analyse`].
pub fn effects(cells: &[CellRecord]) -> Vec<Effect> {
    analyse(cells).0
}

/// Effects ([`Effect`]) and gaps ([`Gap`]) of a study, decided in two families (Holm over
/// every effect and gap of the test metrics, which the conclusion draws on, and separately over
/// the train metrics'; identical runs are left out), with each effect's share of its gap where
/// both differ from zero (Fieller).
pub fn analyse(cells: &[CellRecord]) -> (Vec<Effect>, Vec<Gap>) {
    use crate::stats::verdict::{decide, effect_margin};
    let mut out = Vec::new();
    let mut tests: Vec<Option<crate::stats::TTest>> = Vec::new();
    let mut covs: Vec<Vec<(u64, f64, f64)>> = Vec::new();
    let anchors: Vec<&CellRecord> = cells.iter().filter(|c| c.factor.is_none()).collect();
    let mut seen: Vec<(String, u8, String)> = Vec::new();
    for v in cells.iter().filter(|c| c.factor.is_some()) {
        let k = group_key(v);
        if seen.contains(&k) {
            continue;
        }
        seen.push(k.clone());
        let pairs: Vec<(&CellRecord, &CellRecord)> = cells
            .iter()
            .filter(|c| group_key(c) == k)
            .filter_map(|c| anchors.iter().find(|a| a.dataset == c.dataset && a.level == c.level && a.variant == c.anchor && a.seed == c.seed).map(|a| (*a, c)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let identical = pairs.iter().all(|(a, c)| a.epochs == c.epochs);
        for m in EFFECT_METRICS {
            for at in ["first", "final"] {
                let pick = |c: &CellRecord| epoch_at(c, at).and_then(|e| e.get(m));
                let vals: Vec<(u64, f64, f64)> = pairs.iter().filter_map(|(a, c)| Some((a.seed, pick(a)?, pick(c)?))).collect();
                if vals.is_empty() {
                    continue;
                }
                let d: Vec<f64> = vals.iter().map(|(_, a, c)| scaled(m, *c) - scaled(m, *a)).collect();
                let raw: Vec<f64> = vals.iter().map(|(_, a, c)| c - a).collect();
                let test = if identical { None } else { crate::stats::paired(&d) };
                let ci = test.map(|t| t.interval(0.95));
                let (av, vv): (Vec<f64>, Vec<f64>) = vals.iter().map(|p| (p.1, p.2)).unzip();
                out.push(Effect {
                    dataset: v.dataset.clone(),
                    level: v.level,
                    anchor: v.anchor.clone(),
                    factor: v.factor.clone().unwrap_or_default(),
                    variant: v.variant.clone(),
                    metric: m.into(),
                    at: at.into(),
                    n: d.len(),
                    log_scale: m.ends_with("_loss"),
                    anchor_mean: mean_std(&av).0,
                    variant_mean: mean_std(&vv).0,
                    anchor_median: crate::stats::robust::median(&av),
                    variant_median: crate::stats::robust::median(&vv),
                    mean_diff: mean_std(&raw).0,
                    estimate: if identical { 0.0 } else { mean_std(&d).0 },
                    ci_low: ci.map(|c| c.0),
                    ci_high: ci.map(|c| c.1),
                    identical,
                    decision: None,
                    verdict: if identical { "identical".into() } else { "no test".into() },
                    gap_share: None,
                });
                tests.push(test);
                covs.push(vals.iter().map(|(s, a, c)| (*s, scaled(m, *a), scaled(m, *c))).collect());
            }
        }
    }
    let mut gaps = Vec::new();
    let mut gap_tests = Vec::new();
    for (ds, level) in dataset_levels(cells, |c| (&c.dataset, c.level)) {
        for m in EFFECT_METRICS {
            for at in ["first", "final"] {
                let t: Vec<f64> = values_at(cells, &ds, level, "torch", m, at).into_iter().map(|v| scaled(m, v)).collect();
                let j: Vec<f64> = values_at(cells, &ds, level, "jax", m, at).into_iter().map(|v| scaled(m, v)).collect();
                if t.is_empty() || j.is_empty() {
                    continue;
                }
                let w = crate::stats::welch(crate::stats::summary(&j), crate::stats::summary(&t));
                gap_tests.push(w);
                let (mj, mt) = (mean_std(&j).0, mean_std(&t).0);
                gaps.push(Gap { dataset: ds.clone(), level, metric: m.into(), at: at.into(), log_scale: m.ends_with("_loss"), n: (t.len(), j.len()), estimate: mj - mt, se: w.map_or(f64::NAN, |w| w.se), df: w.map_or(f64::NAN, |w| w.df), ci: w.map_or((f64::NAN, f64::NAN), |w| w.interval(0.95)), decision: None });
            }
        }
    }
    // Two families: the test metrics' effects and gaps (the conclusion's), and the train
    // metrics' (reported, not concluded from). Each is adjusted on its own.
    for primary in [true, false] {
        let is = |m: &str| m.starts_with("test_") == primary;
        let ei: Vec<usize> = (0..out.len()).filter(|&i| is(&out[i].metric)).collect();
        let gi: Vec<usize> = (0..gaps.len()).filter(|&i| is(&gaps[i].metric)).collect();
        let family: Vec<(Option<crate::stats::TTest>, f64)> = ei.iter().map(|&i| (tests[i], effect_margin(&out[i].metric).value)).chain(gi.iter().map(|&i| (gap_tests[i], effect_margin(&gaps[i].metric).value))).collect();
        let decided = decide(&family);
        for (&i, d) in ei.iter().zip(&decided) {
            out[i].decision = *d;
            if let Some(d) = d {
                out[i].verdict = d.verdict.effect().into();
            }
        }
        for (&i, d) in gi.iter().zip(&decided[ei.len()..]) {
            gaps[i].decision = *d;
        }
    }
    // Shares of the gap (Fieller), where both the gap and the effect differ from zero.
    let differs = |d: Option<crate::stats::verdict::Decision>| d.is_some_and(|d| d.verdict == crate::stats::verdict::Verdict::Differs);
    for (k, e) in out.iter_mut().enumerate() {
        let (Some(t), Some(g)) = (tests[k], gaps.iter().find(|g| g.dataset == e.dataset && g.level == e.level && g.metric == e.metric && g.at == e.at)) else { continue };
        if !differs(g.decision) || !differs(e.decision) {
            continue;
        }
        // From the torch anchor a factor that explains the gap moves it by +gap, from the jax
        // anchor by −gap; the covariance comes from the anchor's seeds shared by both.
        let sign = if e.anchor == "torch" { 1.0 } else { -1.0 };
        let b = sign * g.estimate;
        let pairs = &covs[k];
        let anchor_n = if e.anchor == "torch" { g.n.0 } else { g.n.1 } as f64;
        let n = pairs.len() as f64;
        let (md, ma) = (pairs.iter().map(|p| p.2 - p.1).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
        let c_da = pairs.iter().map(|p| (p.2 - p.1 - md) * (p.1 - ma)).sum::<f64>() / (n - 1.0);
        let cov = -n * c_da / (n * anchor_n);
        let q = crate::stats::dist::t_quantile(0.975, t.df.min(g.df));
        if let Some((lo, hi)) = crate::stats::ratio::fieller(t.estimate, b, t.se * t.se, g.se * g.se, cov, q) {
            e.gap_share = Some((t.estimate / b, lo, hi));
        }
    }
    (out, gaps)
}

/// An estimate on its test's scale for a sentence: a ratio `×r` for a loss (log scale), points
/// for an accuracy.
fn fmt_est(x: f64, log: bool, pct: bool) -> String {
    if log {
        format!("×{}", ratio(x.exp()))
    } else if pct {
        format!("{:+.2} pt", 100.0 * x)
    } else {
        format!("{x:+.3}")
    }
}

fn ratio(r: f64) -> String {
    if r >= 1e4 || r < 1e-3 { format!("{r:.2e}") } else { format!("{r:.3}") }
}

/// `estimate [lo, hi]` on the test's scale. An interval that is not finite (a side with one
/// seed: no standard error) is written as none.
fn fmt_ci(x: f64, ci: Option<(f64, f64)>, log: bool, pct: bool) -> String {
    match ci.filter(|(lo, hi)| lo.is_finite() && hi.is_finite()) {
        Some((lo, hi)) if log => format!("×{} [{}, {}]", ratio(x.exp()), ratio(lo.exp()), ratio(hi.exp())),
        Some((lo, hi)) if pct => format!("{:+.2} pt [{:+.2}, {:+.2}]", 100.0 * x, 100.0 * lo, 100.0 * hi),
        Some((lo, hi)) => format!("{x:+.3} [{lo:+.3}, {hi:+.3}]"),
        None => format!("{} (one seed on a side: no interval)", fmt_est(x, log, pct)),
    }
}

fn interval(e: &Effect, pct: bool) -> String {
    if e.identical {
        return "0 (identical runs)".into();
    }
    let body = fmt_ci(e.estimate, e.ci_low.zip(e.ci_high), e.log_scale, pct);
    match e.decision {
        Some(d) => format!("{body}, p_Holm {}", crate::stats::verdict::fmt_p(d.p_adj)),
        None => body,
    }
}

/// The effect's share of the gap with its Fieller interval; a multiple where the effect is many
/// times the gap ([`share_of_gap`]); nothing where no bounded interval exists.
fn share_text(e: &Effect) -> String {
    match e.gap_share {
        Some((r, lo, hi)) if r.abs() <= 3.0 => format!("; {:.0}% of the gap [{:.0}%, {:.0}%]", 100.0 * r, 100.0 * lo, 100.0 * hi),
        Some((r, _, _)) => share_of_gap(r),
        None => String::new(),
    }
}

/// The distinct `(dataset, level)` pairs of `items`, in the order they are first seen (the order
/// every table, conclusion and plot of the study follows).
pub fn dataset_levels<'a, T: 'a>(items: impl IntoIterator<Item = &'a T>, key: impl Fn(&T) -> (&str, u8)) -> Vec<(String, u8)> {
    crate::first_seen(items, |item| {
        let (ds, level) = key(item);
        (ds.to_string(), level)
    })
}

/// Whether a design is a smoke test, and why: a subsampled study gives the jax protocol (batch
/// 1000) far fewer optimizer steps than the authors' first epoch (60), so its effects describe the
/// budget, not PyTorch against JAX. `None` for a study on the full datasets.
pub fn smoke_test(design: &serde_json::Value) -> Option<String> {
    let limit = design.get("limit_train").and_then(|v| v.as_u64());
    let limit_test = design.get("limit_test").and_then(|v| v.as_u64());
    if limit.is_none() && limit_test.is_none() {
        return None;
    }
    let epochs = design.get("epochs").and_then(|v| v.as_u64());
    let budget = match (limit, epochs) {
        (Some(n), Some(e)) => format!("{n} training images × {e} epochs give the jax protocol (batch 1000) {} optimizer steps in the whole run, against 60 in the authors' first epoch alone and 6,000 in their 100 epochs", n.div_ceil(1000) * e),
        (Some(n), None) => format!("{n} training images give the jax protocol (batch 1000) {} optimizer steps an epoch, against the authors' 60", n.div_ceil(1000)),
        (None, _) => format!("the test sample is {} images, not the authors' full test set", limit_test.unwrap_or(0)),
    };
    Some(format!("Smoke test, not a finding: {budget}. At this budget the jax anchor barely trains, so which factor moves a metric most says more about the budget than about PyTorch and JAX. The `first-epoch` and `horizon` presets answer the paper's question on full data."))
}

/// Which epoch of a cell: `"first"`, `"final"` (the last), or the n-th (1-based) as a string
/// of digits.
fn epoch_at<'a>(c: &'a CellRecord, at: &str) -> Option<&'a EpochRecord> {
    match at {
        "first" => c.epochs.first(),
        "final" => c.epochs.last(),
        n => c.epochs.get(n.parse::<usize>().ok()?.checked_sub(1)?),
    }
}

/// Per-seed values of `metric` at epoch `at` ([`epoch_at`]: `first`, `final` or `1`, `2`, …) of
/// one (dataset, level, variant)'s cells.
pub fn values_at(cells: &[CellRecord], ds: &str, level: u8, variant: &str, metric: &str, at: &str) -> Vec<f64> {
    cells.iter().filter(|c| c.dataset == ds && c.level == level && c.variant == variant).filter_map(|c| epoch_at(c, at).and_then(|e| e.get(metric))).collect()
}

/// The conclusion. A smoke-test line first for a subsampled study ([`smoke_test`]); then, for
/// each dataset and level and for the first-epoch and the final epoch separately (one line when
/// the study has one epoch), on test loss and test accuracy: the gap between the anchors (jax −
/// torch, Welch) with its verdict; the factors that move it (largest first, each with its share of
/// the gap and Fieller interval where the gap differs), those with no effect within the margin,
/// those inconclusive; and what that says of the paper's conjecture (the gap is initialisation).
/// Every verdict is from the Holm-adjusted family ([`analyse`]).
pub fn conclusion(effects: &[Effect], gaps: &[Gap], cells: &[CellRecord], design: &serde_json::Value) -> Vec<String> {
    let mut out: Vec<String> = smoke_test(design).into_iter().collect();
    let epochs = cells.iter().map(|c| c.epochs.len()).max().unwrap_or(0);
    let ats: Vec<(&str, String)> = if epochs <= 1 { vec![("first", "after the first (and only) epoch".to_string())] } else { vec![("first", "after epoch 1".to_string()), ("final", format!("after the last epoch ({})", last_epochs(cells)))] };
    for (ds, level) in dataset_levels(cells, |c| (&c.dataset, c.level)) {
        for (at, when) in &ats {
            for (metric, what, pct) in [("test_loss", "test loss", false), ("test_acc", "test accuracy", true)] {
                let log = metric.ends_with("_loss");
                let here: Vec<&Effect> = effects.iter().filter(|e| e.dataset == ds && e.level == level && e.metric == metric && &e.at == at).collect();
                let mut factors: Vec<String> = here.iter().map(|e| e.factor.clone()).collect();
                factors.sort();
                factors.dedup();
                let of = |f: &str| -> Vec<&Effect> { here.iter().copied().filter(|e| e.factor == f).collect() };
                let describe = |f: &str| -> String { of(f).iter().map(|e| format!("from the {} anchor {}{}{}", e.anchor, interval(e, pct), if e.identical { String::new() } else { format!(", {}", e.verdict) }, share_text(e))).collect::<Vec<_>>().join("; ") };
                let mut s = format!("{ds}, level {level}, {when}, {what}: ");
                if let Some(g) = gaps.iter().find(|g| g.dataset == ds && g.level == level && g.metric == metric && &g.at == at) {
                    let v = g.decision.map(|d| d.verdict);
                    let word = match v {
                        Some(crate::stats::verdict::Verdict::Differs) => "the anchors differ",
                        Some(crate::stats::verdict::Verdict::Equivalent) => "the anchors agree within the margin",
                        Some(_) => "the anchors are not separated",
                        None => "one run of an anchor: no test of",
                    };
                    let ci = g.decision.map(|_| g.ci);
                    let p = g.decision.map(|d| format!(", Welch, p_Holm {}", crate::stats::verdict::fmt_p(d.p_adj))).unwrap_or_default();
                    s.push_str(&format!("{word}: jax vs torch {}{p} (n {} and {}). ", fmt_ci(g.estimate, ci, log, pct), g.n.1, g.n.0));
                }
                if here.is_empty() {
                    s.push_str("No one-factor variant was run here, so nothing says which factor the gap comes from.");
                    out.push(s);
                    continue;
                }
                let acting: Vec<String> = factors.iter().filter(|f| !of(f).iter().all(|e| e.identical)).cloned().collect();
                if here.iter().all(|e| e.identical || e.decision.is_none()) {
                    let top: Vec<String> = acting.iter().take(3).map(|f| format!("`{f}` ({})", describe(f))).collect();
                    s.push_str(&format!("One seed per variant so far, so no test; point estimates: {}.", top.join("; ")));
                    out.push(s);
                    continue;
                }
                let size = |f: &str| of(f).iter().filter(|e| e.separates()).map(|e| e.estimate.abs()).fold(0.0, f64::max);
                let mut moves: Vec<String> = acting.iter().filter(|f| of(f).iter().any(|e| e.separates())).cloned().collect();
                moves.sort_by(|a, b| size(b).total_cmp(&size(a)));
                let none: Vec<String> = factors.iter().filter(|f| of(f).iter().all(|e| e.no_effect())).cloned().collect();
                let unsure: Vec<String> = acting.iter().filter(|f| !moves.contains(f) && !none.contains(f)).cloned().collect();
                if moves.is_empty() {
                    s.push_str("No factor moves it (Holm-adjusted). ");
                } else {
                    let parts: Vec<String> = moves.iter().map(|f| format!("`{f}` ({})", describe(f))).collect();
                    s.push_str(&format!("Moves it: {}. ", parts.join("; ")));
                }
                if !none.is_empty() {
                    let margin = if pct { "±1 point" } else { "a ratio of 1.1" };
                    let parts: Vec<String> = none.iter().map(|f| if of(f).iter().all(|e| e.identical) { format!("`{f}` (does not act here)") } else { format!("`{f}`") }).collect();
                    s.push_str(&format!("No effect within {margin}: {}. ", parts.join(", ")));
                }
                if !unsure.is_empty() {
                    let parts: Vec<String> = unsure.iter().map(|f| format!("`{f}` ({})", describe(f))).collect();
                    s.push_str(&format!("Inconclusive: {}. ", parts.join("; ")));
                }
                let no_gap = gaps.iter().find(|g| g.dataset == ds && g.level == level && g.metric == metric && &g.at == at).is_some_and(|g| g.decision.is_some_and(|d| d.verdict == crate::stats::verdict::Verdict::Equivalent));
                if factors.iter().any(|f| f == "init") {
                    let init = of("init");
                    let verdict = if no_gap {
                        "has nothing to explain here: the anchors agree within the margin".to_string()
                    } else if init.iter().all(|e| e.identical) {
                        "cannot be tested here: `init` does not act at this level".to_string()
                    } else if moves.first().map(String::as_str) == Some("init") {
                        "holds here: `init` moves it most".to_string()
                    } else if moves.iter().any(|f| f == "init") {
                        format!("holds only in part: `init` moves it, but `{}` moves it more", moves[0])
                    } else if init.iter().all(|e| e.no_effect()) {
                        format!("does not hold here: `init` has no effect within the margin from {}", if init.len() > 1 { "either anchor" } else { "the anchor tested" })
                    } else if let Some(top) = moves.first() {
                        format!("is not supported here: `{top}` moves it, while `init`'s effect is inconclusive (neither shown nor excluded)")
                    } else {
                        "is not settled here: `init`'s effect is inconclusive (neither shown nor excluded)".to_string()
                    };
                    s.push_str(&format!("The paper's conjecture (the gap is initialisation) {verdict}."));
                }
                out.push(s.trim_end().to_string());
            }
        }
        if let Some(f) = floor_sentence(cells, &ds, level) {
            out.push(f);
        }
    }
    out
}

/// The cells' last epochs for a sentence: `3`, or `50 or 100, by protocol` when the cells' horizons
/// differ (the `final` preset: each protocol's own).
pub fn last_epochs(cells: &[CellRecord]) -> String {
    let mut by: Vec<(usize, String)> = cells.iter().map(|c| (c.epochs.len(), c.config.get("protocol").and_then(|p| p.as_str()).unwrap_or("?").to_string())).collect();
    by.sort();
    by.dedup();
    let lens: Vec<usize> = {
        let mut v: Vec<usize> = by.iter().map(|b| b.0).collect();
        v.dedup();
        v
    };
    match lens.as_slice() {
        [one] => one.to_string(),
        _ => {
            let parts: Vec<String> = by.iter().map(|(e, p)| format!("{e} for the {p} protocol")).collect();
            parts.join(", ")
        }
    }
}

/// How far a factor moves an anchor, as a fraction `r` of the gap towards the other anchor: a
/// percentage while it is a share of the gap (|r| ≤ 3), else a multiple, with the direction,
/// since an effect many times the gap (a diverging variant) is no share of it.
pub fn share_of_gap(r: f64) -> String {
    if r.abs() <= 3.0 {
        format!(" ({:.0}% of the gap)", 100.0 * r)
    } else {
        let way = if r > 0.0 { "past the other anchor" } else { "away from the other anchor" };
        format!(" ({} × the gap, {way}: not a share of it)", num(r.abs()))
    }
}

/// `x` with `d` decimals, in scientific notation from 10⁴ on (a diverged loss or norm).
fn decimals_or_sci(x: f64, d: usize) -> String {
    if x.abs() >= 1e4 { format!("{x:.d$e}") } else { format!("{x:.d$}") }
}

/// A number for a sentence: [`decimals_or_sci`] with three decimals (tables use four).
pub fn num(x: f64) -> String {
    decimals_or_sci(x, 3)
}

/// At level 2, after the last epoch: each anchor's test loss, and its `param_dtype` variant's,
/// beside the floor its readout puts under it (`qcreep_train::readout`) and its ‖ψ‖², with what
/// that says: a loss under the floor of a normalised state is reachable only because the state's
/// norm grew past 1; a loss above it is that far from the floor (`None` without readout records).
pub fn floor_sentence(cells: &[CellRecord], ds: &str, level: u8) -> Option<String> {
    let mut parts = Vec::new();
    for v in ["torch", "torch+param_dtype", "jax", "jax+param_dtype"] {
        let rs: Vec<(&CellRecord, &ReadoutRecord)> = cells.iter().filter(|c| c.dataset == ds && c.level == level && c.variant == v).filter_map(|c| Some((c, c.epochs.last()?.readout.as_ref()?))).collect();
        if rs.is_empty() {
            continue;
        }
        let ms = |f: &dyn Fn(&ReadoutRecord) -> f64| mean_std(&rs.iter().map(|(_, r)| f(r)).collect::<Vec<_>>());
        let m = |f: &dyn Fn(&ReadoutRecord) -> f64| ms(f).0;
        let epoch = rs[0].0.epochs.len();
        let dtype = rs[0].0.config["param_dtype"].as_str().unwrap_or("?").to_string();
        let who = if v.contains('+') { format!("the {v} variant") } else { format!("the {v} anchor") };
        let (loss, loss_sd) = ms(&|r| r.loss);
        let unit = m(&|r| r.ce_floor_unit);
        let reading = if loss < unit {
            "below the floor of a normalised state, which only a state with ‖ψ‖² > 1 gets under".to_string()
        } else if unit >= 0.05 * loss {
            format!("{:.0}% of it is the floor of a normalised state", 100.0 * unit / loss)
        } else {
            format!("{} × the floor of a normalised state, far above any floor", num(loss / unit))
        };
        parts.push(format!(
            "{who} ({dtype} parameters, n {}) ends epoch {epoch} at test loss {} ± {} against a floor of {unit:.3} for a normalised state and {} for its own ‖ψ‖² (mean {}): {reading}",
            rs.len(),
            num(loss),
            num(loss_sd),
            num(m(&|r| r.ce_floor)),
            num(m(&|r| r.psi_norm_sq_mean))
        ));
    }
    (!parts.is_empty()).then(|| format!("{ds}, level {level}, the readout: {} (means ± std over seeds; the floor is derived in qcreep_train::readout).", parts.join("; ")))
}

/// The report's opening: per dataset, level and epoch compared, what the family's verdicts
/// establish (gaps and effects that differ, effects within the margin) and what they do not
/// (inconclusive factors), on the test metrics.
pub fn established(r: &StudyReport) -> Vec<String> {
    use crate::stats::verdict::Verdict;
    let mut out = Vec::new();
    let epochs = r.cells.iter().map(|c| c.epochs.len()).max().unwrap_or(0);
    let ats: Vec<(&str, String)> = if epochs <= 1 { vec![("first", "after epoch 1 (the only one)".to_string())] } else { vec![("first", "after epoch 1".to_string()), ("final", format!("after the last epoch ({})", last_epochs(&r.cells)))] };
    for (ds, level) in dataset_levels(&r.cells, |c| (&c.dataset, c.level)) {
        for (at, when) in &ats {
            let mut yes = Vec::new();
            let mut no = Vec::new();
            for (metric, what, pct) in [("test_loss", "test loss", false), ("test_acc", "test accuracy", true)] {
                if let Some(g) = r.gaps.iter().find(|g| g.dataset == ds && g.level == level && g.metric == metric && &g.at == at) {
                    let ci = fmt_ci(g.estimate, Some(g.ci), g.log_scale, pct);
                    match g.decision.map(|d| d.verdict) {
                        Some(Verdict::Differs) => yes.push(format!("the anchors differ in {what} (jax vs torch {ci})")),
                        Some(Verdict::Equivalent) => yes.push(format!("the anchors agree in {what} within the margin ({ci})")),
                        _ => no.push(format!("a gap in {what} ({ci}, inconclusive)")),
                    }
                }
                let here: Vec<&Effect> = r.effects.iter().filter(|e| e.dataset == ds && e.level == level && e.metric == metric && &e.at == at && !e.identical).collect();
                for e in &here {
                    match e.decision.map(|d| d.verdict) {
                        Some(Verdict::Differs) => yes.push(format!("`{}` moves {what} from the {} anchor ({}{})", e.factor, e.anchor, fmt_ci(e.estimate, e.ci_low.zip(e.ci_high), e.log_scale, pct), share_text(e))),
                        Some(Verdict::Equivalent) => yes.push(format!("`{}` has no effect on {what} from the {} anchor (within the margin)", e.factor, e.anchor)),
                        _ => {}
                    }
                }
                let mut unsure: Vec<String> = here.iter().filter(|e| !e.separates() && !e.no_effect()).map(|e| format!("`{}` ({})", e.factor, e.anchor)).collect();
                unsure.dedup();
                if !unsure.is_empty() {
                    no.push(format!("the effect on {what} of {}", unsure.join(", ")));
                }
            }
            if yes.is_empty() && no.is_empty() {
                continue;
            }
            let yes = if yes.is_empty() { "nothing".to_string() } else { yes.join("; ") };
            let no = if no.is_empty() { String::new() } else { format!(" **Not established** (inconclusive): {}.", no.join("; ")) };
            out.push(format!("**{ds}, level {level}, {when}.** Established: {yes}.{no}"));
        }
    }
    out
}

/// The sentence on the PyTorch model's unitarity, from the torch anchor's drift after its last
/// epoch at each level with SU layers (`None` when no such cell).
pub fn unitarity_sentence(r: &StudyReport) -> Option<String> {
    let mut parts = Vec::new();
    for g in r.groups.iter().filter(|g| g.variant == "torch" && g.level > 0) {
        let (Some(u), Some(h)) = (g.metrics.get("unitarity"), g.metrics.get("hermiticity")) else { continue };
        let (Some(um), Some(hm)) = (u.mean.last(), h.mean.last()) else { continue };
        let real = r.groups.iter().find(|x| x.dataset == g.dataset && x.level == g.level && x.variant == "torch+param_dtype").and_then(|x| x.metrics.get("unitarity")?.mean.last().copied());
        parts.push(format!(
            "{} level {} after epoch {}: max ‖U†U − I‖_F = {} and ‖G − G†‖_F = {} (mean of {} seeds){}",
            g.dataset,
            g.level,
            u.mean.len(),
            num(*um),
            num(*hm),
            g.seeds.len(),
            real.map(|x| format!("; the same model with real parameters: {x:.1e}")).unwrap_or_default()
        ));
    }
    (!parts.is_empty()).then(|| format!("**The PyTorch model is not unitary.** The authors' PyTorch code trains complex parameters and takes the generators' Hermitian part nowhere, so its \"unitaries\" drift off the unitary group and the states off the unit sphere: {}. Its results (the torch anchor's and the paper's PyTorch tables) are those of a non-physical model; the jax anchor and every real-parameter variant stay unitary to float32 rounding.", parts.join("; ")))
}

/// Build `study.json` from the finished cells (any order; wall times dropped).
pub fn build(name: &str, design: serde_json::Value, planned: &[String], cells: Vec<CellRecord>) -> StudyReport {
    let mut cells: Vec<CellRecord> = cells.into_iter().map(|mut c| {
        c.seconds = None;
        c.cpu_seconds = None;
        c
    }).collect();
    cells.sort_by_key(|c| c.index);
    let missing: Vec<String> = planned.iter().filter(|id| !cells.iter().any(|c| &&c.id == id)).cloned().collect();
    let revs: Vec<&str> = cells.iter().map(|c| c.revision.as_str()).collect();
    let revision = match revs.first() {
        None => "none".into(),
        Some(r) if revs.iter().all(|x| x == r) => r.to_string(),
        Some(_) => {
            let mut d: Vec<&str> = revs.clone();
            d.sort();
            d.dedup();
            format!("mixed: {}", d.join(", "))
        }
    };
    let (effects, gaps) = analyse(&cells);
    let conclusion = conclusion(&effects, &gaps, &cells, &design);
    StudyReport {
        schema: STUDY_SCHEMA.into(),
        name: name.into(),
        revision,
        design,
        cells_planned: planned.len(),
        cells_done: cells.len(),
        missing,
        groups: groups(&cells),
        conclusion,
        effects,
        gaps,
        interval: INTERVAL.into(),
        cells,
        reproduction: Vec::new(),
        in_progress: Vec::new(),
    }
}

/// Per-epoch curves of the authors' own runs (`fixtures/authors-{torch,jax}`), mean
/// over their repetitions.
#[derive(Debug, Clone, PartialEq)]
pub struct AuthorLog {
    /// `pytorch` or `jax`.
    pub framework: String,
    /// qcreep's dataset name.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Distinct repetitions averaged.
    pub runs: usize,
    /// The distinct repetitions' file names, in `per_run`'s order (empty where the log was not
    /// read from files).
    pub files: Vec<String>,
    /// Files skipped as byte-identical copies of another (`copy → original`).
    pub duplicates: Vec<String>,
    /// Metric (qcreep's name) → one series per run, each cut to the shortest run's length.
    pub per_run: BTreeMap<String, Vec<Vec<f64>>>,
}

impl AuthorLog {
    /// The mean over the runs of `metric` per epoch (`None` where no run logged it).
    pub fn mean(&self, metric: &str) -> Option<Vec<f64>> {
        let runs = self.per_run.get(metric).filter(|r| !r.is_empty())?;
        Some((0..runs[0].len()).map(|e| runs.iter().map(|r| r[e]).sum::<f64>() / runs.len() as f64).collect())
    }
}

/// Read the authors' logs under `dir` (`authors-torch/*.json`, `authors-jax/*.json`); files
/// that do not parse are skipped with their reason in the second return value. A file whose
/// bytes equal an earlier one's (in name order) is a copy, not a repetition: it is counted once
/// and listed in [`AuthorLog::duplicates`] (the authors' Fashion-MNIST level-2 JAX repetitions
/// 3 and 4 are copies of 0 and 1).
pub fn author_logs(dir: &std::path::Path) -> (Vec<AuthorLog>, Vec<String>) {
    let mut runs: BTreeMap<(String, String, u8), Vec<BTreeMap<String, Vec<f64>>>> = BTreeMap::new();
    let mut copies: BTreeMap<(String, String, u8), Vec<String>> = BTreeMap::new();
    let mut names: BTreeMap<(String, String, u8), Vec<String>> = BTreeMap::new();
    let mut seen: Vec<(String, String)> = Vec::new();
    let mut skipped = Vec::new();
    for (sub, fw) in [("authors-torch", "pytorch"), ("authors-jax", "jax")] {
        let Ok(rd) = std::fs::read_dir(dir.join(sub)) else { continue };
        let mut paths: Vec<_> = rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "json")).collect();
        paths.sort();
        for p in paths {
            let name = p.file_name().and_then(|s| s.to_str()).unwrap_or_default().to_string();
            let ds = if name.contains("FashionMNIST") {
                "fashion-mnist"
            } else if name.contains("CIFAR10") {
                "cifar10"
            } else if name.contains("MNIST") {
                "mnist"
            } else {
                continue;
            };
            let Some(level) = name.split("lvl").nth(1).and_then(|s| s.trim_start_matches('_').chars().next()).and_then(|c| c.to_digit(10)) else { continue };
            let text = std::fs::read_to_string(&p).map_err(|e| e.to_string());
            if let Ok(t) = &text {
                if let Some((first, _)) = seen.iter().find(|(_, body)| body == t) {
                    copies.entry((fw.to_string(), ds.to_string(), level as u8)).or_default().push(format!("{name} → {first}"));
                    continue;
                }
                seen.push((name.clone(), t.clone()));
            }
            let parsed: Result<BTreeMap<String, Vec<f64>>, String> = text.and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()));
            let raw = match parsed {
                Ok(r) => r,
                Err(e) => {
                    skipped.push(format!("{}: {e}", p.display()));
                    continue;
                }
            };
            let mut m = BTreeMap::new();
            for (k, v) in raw {
                let key = match k.as_str() {
                    "train_losses" | "train_loss" => "train_loss",
                    "test_losses" | "test_loss" => "test_loss",
                    "train_accs" | "train_acc" => "train_acc",
                    "test_accs" | "test_acc" => "test_acc",
                    _ => continue,
                };
                m.insert(key.to_string(), v);
            }
            runs.entry((fw.to_string(), ds.to_string(), level as u8)).or_default().push(m);
            names.entry((fw.to_string(), ds.to_string(), level as u8)).or_default().push(name);
        }
    }
    let logs = runs
        .into_iter()
        .map(|((fw, ds, level), rs)| {
            let mut per_run = BTreeMap::new();
            for m in ["train_loss", "test_loss", "train_acc", "test_acc"] {
                let len = rs.iter().map(|r| r.get(m).map_or(0, Vec::len)).min().unwrap_or(0);
                if len > 0 {
                    per_run.insert(m.to_string(), rs.iter().map(|r| r[m][..len].to_vec()).collect());
                }
            }
            let duplicates = copies.get(&(fw.clone(), ds.clone(), level)).cloned().unwrap_or_default();
            let files = names.remove(&(fw.clone(), ds.clone(), level)).unwrap_or_default();
            AuthorLog { framework: fw, dataset: ds, level, runs: rs.len(), files, duplicates, per_run }
        })
        .collect();
    (logs, skipped)
}

/// The paper's dataset label for qcreep's dataset name.
pub fn paper_dataset(ds: &str) -> &'static str {
    match ds {
        "mnist" => "MNIST",
        "fashion-mnist" => "FashionMNIST",
        "cifar10" => "CIFAR-10",
        _ => "?",
    }
}

fn fmt_metric(v: f64, pct: bool) -> String {
    if pct { format!("{:.1}", 100.0 * v) } else { format!("{v:.3}") }
}

/// Which horizon the study's cells reached, against the paper's (torch 50 epochs, jax 100):
/// "final" is used only for the paper's horizon.
pub fn horizon_sentence(r: &StudyReport) -> String {
    let mut by: BTreeMap<usize, usize> = BTreeMap::new();
    let mut at_paper = 0;
    for c in &r.cells {
        *by.entry(c.epochs.len()).or_default() += 1;
        let paper = if c.config.get("protocol").and_then(|p| p.as_str()) == Some("jax") { 100 } else { 50 };
        if c.epochs.len() == paper {
            at_paper += 1;
        }
    }
    let epochs: Vec<String> = by.iter().map(|(e, n)| format!("{n} cells {e} epoch{}", if *e == 1 { "" } else { "s" })).collect();
    let horizon = if at_paper == r.cells.len() && !r.cells.is_empty() {
        "every cell at the paper's own horizon (torch protocol 50 epochs, jax 100): these are final numbers, comparable with the paper's final tables".to_string()
    } else if at_paper == 0 {
        "no cell at the paper's horizon (torch protocol 50 epochs, jax 100): nothing here is a final result, and the paper's final tables are shown beside ours only where the horizons match".to_string()
    } else {
        format!("{at_paper} of {} cells at the paper's horizon (torch protocol 50 epochs, jax 100)", r.cells.len())
    };
    let running = if r.in_progress.is_empty() {
        String::new()
    } else {
        let reached: Vec<String> = r.in_progress.iter().map(|c| format!("{} of {}", c.epochs.len(), c.epochs_planned)).collect();
        format!(" Still running, and in no statistic: {} more planned cell{} (epochs reached: {}); see \"Cells in progress\".", r.in_progress.len(), if r.in_progress.len() == 1 { "" } else { "s" }, reached.join(", "))
    };
    let epochs = if epochs.is_empty() { "no finished cell".to_string() } else { epochs.join(", ") };
    format!("Horizon: {} ({}).{running}", horizon, epochs)
}

/// The section on cells still running: per cell, the last epoch it checkpointed beside the
/// authors' runs of both frameworks at the same epoch (its anchor's first) (their mean and range over distinct
/// runs). One run per cell, so no interval and no verdict. Empty when nothing is in progress.
pub fn in_progress_markdown(r: &StudyReport, logs: &[AuthorLog]) -> String {
    if r.in_progress.is_empty() {
        return String::new();
    }
    let mut s = format!(
        "## Cells in progress (in no statistic)\n\n{} planned cell{} checkpointed some epochs but had not finished when this report was made. Each is one seed, so nothing here is a test: the row gives where the run stands at the last epoch it reached, beside the authors' runs of both frameworks at that same epoch, its anchor's first (mean, and min–max over their distinct runs). `qcreep study --out DIR --resume` continues them from that epoch (`qcreep study restore` rebuilds DIR from this report where its `work/` checkpoints are committed beside it).\n\n| cell | epochs reached | test acc % | test loss | train acc % | train loss | ‖U†U − I‖_F | authors' test acc % at that epoch | authors' test loss at that epoch |\n|---|---|---|---|---|---|---|---|---|\n",
        r.in_progress.len(),
        if r.in_progress.len() == 1 { "" } else { "s" }
    );
    for c in &r.in_progress {
        let Some(last) = c.epochs.last() else { continue };
        // The anchor's framework first, then the other: a variant flips one factor towards it.
        let fws = if c.anchor == "torch" { ["pytorch", "jax"] } else { ["jax", "pytorch"] };
        let theirs = |m: &str, pct: bool| -> String {
            let parts: Vec<String> = fws
                .iter()
                .filter_map(|fw| {
                    let l = logs.iter().find(|l| &l.framework == fw && l.dataset == c.dataset && l.level == c.level)?;
                    let vals: Vec<f64> = l.per_run.get(m).map(|runs| runs.iter().filter_map(|r| r.get(last.epoch - 1).copied()).collect()).unwrap_or_default();
                    if vals.is_empty() {
                        return None;
                    }
                    let k = if pct { 100.0 } else { 1.0 };
                    let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                    Some(if pct { format!("{fw} {:.2} ({:.2}–{:.2}, n = {})", k * mean, k * lo, k * hi, vals.len()) } else { format!("{fw} {mean:.4} ({lo:.4}–{hi:.4}, n = {})", vals.len()) })
                })
                .collect();
            if parts.is_empty() { "no authors' log at that epoch".into() } else { parts.join("; ") }
        };
        let u = last.drift.unitarity.map(num).unwrap_or_else(|| "—".into());
        s.push_str(&format!(
            "| `{}` | {} of {} | {:.2} | {:.4} | {:.2} | {:.4} | {u} | {} | {} |\n",
            c.id,
            c.epochs.len(),
            c.epochs_planned,
            100.0 * last.test_acc,
            last.test_loss,
            100.0 * last.train_acc,
            last.train_loss,
            theirs("test_acc", true),
            theirs("test_loss", false)
        ));
    }
    s.push('\n');
    // A variant beside its anchor's run of the same seed, at the last epoch both reached, where
    // either is still running: one pair, so a difference without an interval.
    let running: Vec<CellRecord> = r.in_progress.iter().map(InProgress::as_record).collect();
    let all: Vec<(&CellRecord, bool)> = r.cells.iter().map(|c| (c, false)).chain(running.iter().map(|c| (c, true))).collect();
    let mut pairs = Vec::new();
    for &(v, v_running) in all.iter().filter(|(c, _)| c.factor.is_some()) {
        let Some(&(a, a_running)) = all.iter().find(|(a, _)| a.factor.is_none() && a.variant == v.anchor && a.dataset == v.dataset && a.level == v.level && a.seed == v.seed) else { continue };
        let k = a.epochs.len().min(v.epochs.len());
        if !(v_running || a_running) || k == 0 {
            continue;
        }
        let (ea, ev) = (&a.epochs[k - 1], &v.epochs[k - 1]);
        pairs.push(format!(
            "- `{}` − `{}`, {} level {}, seed {}, at epoch {k}: test accuracy {:+.2} points ({:.2}% against {:.2}%), test loss ×{:.3} ({:.4} against {:.4}), train loss ×{:.3}. One pair: no interval, no verdict.\n",
            v.variant, a.variant, v.dataset, v.level, v.seed, 100.0 * (ev.test_acc - ea.test_acc), 100.0 * ev.test_acc, 100.0 * ea.test_acc, ev.test_loss / ea.test_loss, ev.test_loss, ea.test_loss, ev.train_loss / ea.train_loss
        ));
    }
    if !pairs.is_empty() {
        s.push_str("Each variant beside its anchor's run of the same seed, at the last epoch both reached:\n\n");
        for p in pairs {
            s.push_str(&p);
        }
        s.push('\n');
    }
    s
}

/// Which binary trained which epochs, from the epochs' own revisions ([`EpochRecord::revision`]):
/// per revision (in order of first appearance) the cells and epoch ranges it trained, finished
/// cells and cells in progress alike; cells none of whose epochs carries a revision are counted at
/// the end. `None` when no epoch carries one (every cell trained before it was recorded).
pub fn provenance(r: &StudyReport) -> Option<String> {
    let mut by: Vec<(String, Vec<String>)> = Vec::new();
    let mut unrecorded = 0usize;
    let cells = r.cells.iter().map(|c| (c.index, &c.epochs)).chain(r.in_progress.iter().map(|p| (p.index, &p.epochs)));
    for (index, epochs) in cells {
        if epochs.iter().all(|e| e.revision.is_none()) {
            unrecorded += 1;
            continue;
        }
        // Runs of consecutive epochs trained by one binary.
        let mut runs: Vec<(String, usize, usize)> = Vec::new();
        for e in epochs {
            let rev = e.revision.clone().unwrap_or_else(|| "not recorded".into());
            match runs.last_mut() {
                Some((r0, _, hi)) if *r0 == rev && *hi + 1 == e.epoch => *hi = e.epoch,
                _ => runs.push((rev, e.epoch, e.epoch)),
            }
        }
        for (rev, lo, hi) in runs {
            let range = if lo == hi { format!("epoch {lo}") } else { format!("epochs {lo}–{hi}") };
            let part = format!("cell {index} {range}");
            match by.iter_mut().find(|(r0, _)| *r0 == rev) {
                Some((_, parts)) => parts.push(part),
                None => by.push((rev, vec![part])),
            }
        }
    }
    if by.is_empty() {
        return None;
    }
    let mut s = by.iter().map(|(rev, parts)| format!("`{rev}` {}", parts.join(", "))).collect::<Vec<_>>().join("; ");
    if unrecorded > 0 {
        s.push_str(&format!("; {unrecorded} cell{} with no epoch's revision recorded", if unrecorded == 1 { "" } else { "s" }));
    }
    Some(s)
}

/// `report.md`: conclusion, `reproduction` (the section `crate::reproduce::markdown` writes), effects, the paper's tables beside ours, drift, per-epoch anchors
/// beside the authors' logs, plots.
pub fn markdown(r: &StudyReport, paper: &PaperTables, logs: &[AuthorLog], plots: &[String], command: &str, reproduction: &str) -> String {
    let mut s = String::new();
    let d = &r.design;
    s.push_str(&format!("# Discrepancy study `{}`\n\n", r.name));
    s.push_str(&format!(
        "Made by `{command}` (qcreep at revision `{}`) from cells finished at revision `{}`: {} of {} cells done. Design: datasets {}, levels {}, seeds {}, epochs {}, training sample {}, test sample {} (class-balanced, subset seed {}), device {} {}.\n\n",
        crate::revision(),
        r.revision,
        r.cells_done,
        r.cells_planned,
        d["datasets"],
        d["levels"],
        d["seeds"],
        d.get("epochs").map(|e| if e.is_null() { "the protocol's".to_string() } else { e.to_string() }).unwrap_or_default(),
        d.get("limit_train").map(|v| if v.is_null() { "all".into() } else { v.to_string() }).unwrap_or_default(),
        d.get("limit_test").map(|v| if v.is_null() { "all".into() } else { v.to_string() }).unwrap_or_default(),
        d["subset_seed"],
        d["device"].as_str().unwrap_or("?"),
        d["dtype"].as_str().unwrap_or("?"),
    ));
    if let Some(p) = provenance(r) {
        s.push_str(&format!("Epochs by the binary that trained them: {p}.\n\n"));
    }
    if let Some(w) = smoke_test(&r.design) {
        s.push_str(&format!("> **{w}**\n\n"));
    }
    if !r.missing.is_empty() {
        s.push_str(&format!("**Incomplete: {} cells missing** (first: `{}`); numbers below use the finished cells only.\n\n", r.missing.len(), r.missing[0]));
    }
    s.push_str("Anchors: **torch** = complex parameters, torch protocol (batch 200, lr 5e-4), torch init, train accuracy before the update, code convention; **jax** = real parameters, jax protocol (batch 1000, lr 5e-3; 500 on CIFAR-10 where the design takes the authors' code's batch), jax init, train accuracy after the update, code convention. A variant flips one factor of one anchor (docs/spec.md §6).\n\n");
    s.push_str(&format!("## What is established, and at which horizon\n\n{}\n\n", horizon_sentence(r)));
    if let Some(u) = unitarity_sentence(r) {
        s.push_str(&format!("{u}\n\n"));
    }
    for line in established(r) {
        s.push_str(&format!("- {line}\n"));
    }
    s.push_str("\nVerdicts from Holm-adjusted p-values over the report's family of test-metric effects and gaps; margins: ±1 accuracy point, a loss ratio within 1.1 (stats::verdict). \"Inconclusive\" is neither an effect nor its absence.\n\n");
    s.push_str(&in_progress_markdown(r, logs));
    s.push_str("## Conclusion\n\n");
    for c in &r.conclusion {
        s.push_str(&format!("- {c}\n"));
    }
    s.push_str(&format!("\nIntervals: {}. \"identical runs\" means the factor does not act at that level (e.g. parameter dtype at level 0, which has no quantum parameter).\n\n", r.interval));
    s.push_str(reproduction);
    s.push_str("## Effects (variant − anchor)\n\n");
    let keys = dataset_levels(&r.effects, |e| (&e.dataset, e.level));
    for (ds, level) in &keys {
        s.push_str(&format!("### {ds}, level {level}\n\n| anchor | factor | test loss, epoch 1 | test loss, last epoch | test acc, epoch 1 | test acc, last epoch |\n|---|---|---|---|---|---|\n"));
        let mut rows: Vec<(String, String)> = r.effects.iter().filter(|e| &e.dataset == ds && e.level == *level).map(|e| (e.anchor.clone(), e.factor.clone())).collect();
        rows.dedup();
        for (a, f) in rows {
            let cell = |m: &str, at: &str, pct: bool| {
                r.effects.iter().find(|e| &e.dataset == ds && e.level == *level && e.anchor == a && e.factor == f && e.metric == m && e.at == at).map(|e| {
                    let t = interval(e, pct);
                    let t = if e.identical { t } else { format!("{t}: {}", e.verdict) };
                    if e.separates() { format!("**{t}**") } else { t }
                }).unwrap_or_else(|| "—".into())
            };
            s.push_str(&format!("| {a} | {f} | {} | {} | {} | {} |\n", cell("test_loss", "first", false), cell("test_loss", "final", false), cell("test_acc", "first", true), cell("test_acc", "final", true)));
        }
        s.push_str("\nEach cell: the effect on the test's scale (accuracy: mean paired difference in points; loss: the ratio ×exp(mean paired Δ ln loss)), its unadjusted 95% interval, the Holm-adjusted p of no effect, and the verdict; bold: moves it.\n\n");
    }
    s.push_str("## The paper's tables beside ours\n\nEach cell: **ours** (paper), like with like: the paper's final tables (5 repetitions, 50 PyTorch or 100 JAX epochs) beside our anchor's cells only where they ran to that horizon, its first-epoch tables beside our epoch 1; — where we have nothing at that horizon. Ours: mean over seeds. Accuracies in %.\n\n");
    let group = |ds: &str, level: u8, variant: &str| r.groups.iter().find(|g| g.dataset == ds && g.level == level && g.variant == variant);
    let datasets: Vec<String> = {
        let mut v: Vec<String> = r.groups.iter().map(|g| g.dataset.clone()).collect();
        v.dedup();
        v
    };
    for (anchor, fw, suffix) in [("torch", "PyTorch", ""), ("jax", "JAX", "-jax")] {
        let tables = [
            ("average", format!("tab:res-avg{suffix}"), "final epoch, mean over seeds"),
            ("standard_deviation", format!("tab:res-std{suffix}"), "final epoch, sample standard deviation over seeds, ×10⁻³ as the paper prints it (accuracies as fractions)"),
            ("test_minus_train", format!("tab:res-train-test-diff{suffix}"), "final epoch, test − train of the means (the paper's header: test_metric − train_metric; accuracies as fractions)"),
            ("first_iteration_average", format!("tab:res-avg-{}-first-iter", if anchor == "torch" { "torch" } else { "jax" }), "after the first epoch, mean over seeds"),
        ];
        for (stat, label, what) in tables {
            let Some(t) = paper.tables.iter().find(|t| t.label == label) else { continue };
            s.push_str(&format!("### {fw} (`{label}`) vs the {anchor} anchor: {what}\n\n| dataset | metric | level 0 | level 1 | level 2 |\n|---|---|---|---|---|\n"));
            for row in &t.rows {
                let ds = match row.dataset.as_str() {
                    "MNIST" => "mnist",
                    "FashionMNIST" => "fashion-mnist",
                    _ => "cifar10",
                };
                let mut cells = Vec::new();
                for level in 0..3u8 {
                    let paper_v = row.levels.iter().position(|&l| l == level).map(|i| row.text[i].clone()).unwrap_or_else(|| "—".into());
                    let horizon = if anchor == "torch" { 50 } else { 100 };
                    let ours = group(ds, level, anchor).filter(|g| stat == "first_iteration_average" || g.metrics.get("test_loss").is_some_and(|m| m.mean.len() == horizon)).and_then(|g| {
                        let pct = row.percent;
                        let last = |m: &str| g.metrics.get(m).and_then(|s| s.mean.last().copied());
                        let v = match (stat, row.metric.as_str()) {
                            ("average", m) | ("first_iteration_average", m) => {
                                let key = metric_key(m)?;
                                let ser = g.metrics.get(key)?;
                                if stat == "average" { ser.mean.last().copied() } else { ser.mean.first().copied() }
                            }
                            ("standard_deviation", m) => g.metrics.get(metric_key(m)?)?.std.last().copied(),
                            ("test_minus_train", "Loss") => Some(last("test_loss")? - last("train_loss")?),
                            ("test_minus_train", "Accuracy") => Some(last("test_acc")? - last("train_acc")?),
                            _ => None,
                        }?;
                        // In the paper's printed unit: its cells times `scale` are the values.
                        Some(fmt_metric(v / t.scale, pct))
                    });
                    cells.push(match ours {
                        Some(o) => format!("**{o}** ({paper_v})"),
                        None => format!("— ({paper_v})"),
                    });
                }
                if datasets.iter().any(|d| d == ds) || stat == "average" {
                    s.push_str(&format!("| {} | {} | {} |\n", row.dataset, row.metric, cells.join(" | ")));
                }
            }
            s.push('\n');
        }
    }
    s.push_str("## Unitarity and normalisation drift\n\nMax over the SU layers of ‖U†U − I‖_F, max of ‖G − G†‖_F over the generators, max over a test batch of |‖ψ‖² − 1| (level 2): after the last epoch, mean ± std over seeds (— where the level has no such layer).\n\n| dataset | level | variant | ‖U†U − I‖_F | ‖G − G†‖_F | \\|‖ψ‖² − 1\\| |\n|---|---|---|---|---|---|\n");
    for g in &r.groups {
        let f = |m: &str| g.metrics.get(m).and_then(|s| Some(format!("{:.3e} ± {:.1e}", s.mean.last()?, s.std.last()?))).unwrap_or_else(|| "—".into());
        s.push_str(&format!("| {} | {} | {} | {} | {} | {} |\n", g.dataset, g.level, g.variant, f("unitarity"), f("hermiticity"), f("psi_norm")));
    }
    s.push('\n');
    s.push_str(&readout_markdown(r));
    s.push_str("\n## Per epoch: anchors beside the authors' own runs\n\nMean ± std over seeds (ours) and the mean of the authors' published per-epoch logs (`fixtures/authors-*`, full datasets) at the same epoch.\n\n");
    for g in r.groups.iter().filter(|g| g.factor.is_none()) {
        let fw = if g.anchor == "torch" { "pytorch" } else { "jax" };
        let log = logs.iter().find(|l| l.framework == fw && l.dataset == g.dataset && l.level == g.level);
        s.push_str(&format!(
            "### {} level {}, {} anchor{}\n\n| epoch | test loss | test acc % | train loss | train acc % |\n|---|---|---|---|---|\n",
            g.dataset,
            g.level,
            g.anchor,
            log.map(|l| format!(" (authors' {fw}: {} distinct runs{})", l.runs, if l.duplicates.is_empty() { String::new() } else { format!("; byte-identical copies counted once: {}", l.duplicates.iter().map(|d| format!("`{d}`")).collect::<Vec<_>>().join(", ")) })).unwrap_or_else(|| format!(" (no authors' {fw} log for this dataset and level)"))
        ));
        let n = g.metrics.get("test_loss").map_or(0, |s| s.mean.len());
        // Long runs: the first epochs, then every tenth.
        let shown: Vec<usize> = (0..n).filter(|&e| n <= 12 || e < 3 || (e + 1) % 10 == 0 || e + 1 == n).collect();
        for e in shown {
            let c = |m: &str, pct: bool| {
                let sr = &g.metrics[m];
                let k = if pct { 100.0 } else { 1.0 };
                let ours = if pct { format!("{:.2} ± {:.2}", k * sr.mean[e], k * sr.std[e]) } else { format!("{:.4} ± {:.4}", sr.mean[e], sr.std[e]) };
                match log.and_then(|l| l.mean(m)).and_then(|v| v.get(e).copied()) {
                    Some(a) if pct => format!("{ours} ({:.2})", k * a),
                    Some(a) => format!("{ours} ({a:.4})"),
                    None => ours,
                }
            };
            s.push_str(&format!("| {} | {} | {} | {} | {} |\n", e + 1, c("test_loss", false), c("test_acc", true), c("train_loss", false), c("train_acc", true)));
        }
        s.push('\n');
    }
    if !plots.is_empty() {
        s.push_str("## Plots\n\nEvery seed a thin line, the median over seeds bold (one-epoch studies: every run a dot); each anchor solid and its variant dashed in the anchor's colour pair (Okabe–Ito); the authors' runs dashed with crosses (black PyTorch, bluish green JAX) where they exist; losses on a log axis, the level-2 floor drawn. Cells still in progress are drawn to the epoch they reached.\n\n");
        for p in plots {
            s.push_str(&format!("![{p}]({p})\n"));
        }
    }
    s
}

/// The level-2 readout section: per variant and epoch, the test loss beside the floor the
/// state's norm puts under it, ‖ψ‖² and the spread of the logits (means over seeds). Empty when
/// no cell recorded a readout.
pub fn readout_markdown(r: &StudyReport) -> String {
    let with: Vec<&CellRecord> = r.cells.iter().filter(|c| c.epochs.iter().any(|e| e.readout.is_some())).collect();
    if with.is_empty() {
        return String::new();
    }
    let mut s = String::from("## Level 2: the test loss, its floor and the readout\n\nThe head's logits are `z_k = p_k + b_k` with `p_k ≥ 0` and `Σ_k p_k ≤ ‖ψ‖²`, so an image of label `y` has loss at least `log(1 + Σ_{j≠y} e^{b_j − b_y − ‖ψ‖²})` (derived in `qcreep_train::readout`). **floor (‖ψ‖² = 1)**: that bound's mean over the test set with the trained biases, the floor of real parameters, which no training passes without moving the biases; **floor (own ‖ψ‖²)**: with each image's measured norm, a bound for any parameters. Logit range: mean over images of max − min logit; logit std: mean over classes of the std of a logit over the images. Means over the n seeds; the test loss and the floors ± their std over seeds.\n\n| dataset | variant | parameters | epoch | n | test loss | floor (‖ψ‖² = 1) | floor (own ‖ψ‖²) | ‖ψ‖² mean [min, max] | logit range | logit std |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (ds, v) in crate::first_seen(with.iter().copied(), |c| (c.dataset.clone(), c.variant.clone())) {
        let cs: Vec<&&CellRecord> = with.iter().filter(|c| c.dataset == ds && c.variant == v).collect();
        let epochs = cs.iter().map(|c| c.epochs.len()).min().unwrap_or(0);
        let dtype = cs[0].config["param_dtype"].as_str().unwrap_or("?").to_string();
        for e in 0..epochs {
            let rs: Vec<&ReadoutRecord> = cs.iter().filter_map(|c| c.epochs[e].readout.as_ref()).collect();
            if rs.len() != cs.len() {
                continue;
            }
            let ms = |f: &dyn Fn(&ReadoutRecord) -> f64| mean_std(&rs.iter().map(|r| f(r)).collect::<Vec<_>>());
            let m = |f: &dyn Fn(&ReadoutRecord) -> f64| ms(f).0;
            let pm = |f: &dyn Fn(&ReadoutRecord) -> f64| {
                let (mean, std) = ms(f);
                format!("{} ± {}", decimals_or_sci(mean, 4), decimals_or_sci(std, 4))
            };
            let lo = rs.iter().map(|r| r.psi_norm_sq_min).fold(f64::INFINITY, f64::min);
            let hi = rs.iter().map(|r| r.psi_norm_sq_max).fold(f64::NEG_INFINITY, f64::max);
            s.push_str(&format!(
                "| {ds} | {v} | {dtype} | {} | {} | {} | {} | {} | {} [{}, {}] | {} | {} |\n",
                e + 1,
                rs.len(),
                pm(&|r| r.loss),
                pm(&|r| r.ce_floor_unit),
                pm(&|r| r.ce_floor),
                decimals_or_sci(m(&|r| r.psi_norm_sq_mean), 4),
                decimals_or_sci(lo, 4),
                decimals_or_sci(hi, 4),
                num(m(&|r| r.logit_range)),
                num(m(&|r| r.logit_std))
            ));
        }
    }
    s.push('\n');
    s
}

/// qcreep's metric name for a row label of the paper's tables (`Test Loss` → `test_loss`).
pub(crate) fn metric_key(paper_metric: &str) -> Option<&'static str> {
    match paper_metric {
        "Train Loss" => Some("train_loss"),
        "Test Loss" => Some("test_loss"),
        "Train Accuracy" => Some("train_acc"),
        "Test Accuracy" => Some("test_acc"),
        _ => None,
    }
}
