//! The readout-scale control beside the study cells it pairs with (`qcreep study control`).
//!
//! A control run is a `qcreep train --readout-scale` run (a learnable output scale `s` on the
//! level-2 readout, `z = s·p + b`, from `s = 1`) whose configuration is, but for the scale, that
//! of a cell of a study, finished, in progress or not yet started (an unfinished cell's
//! configuration is the design's for its index; one not started has no epochs to compare yet): its **pair** (same initial parameters to the bit, same shuffles;
//! `backends/tests/readout_scale.rs`). The pair's anchor with the same seed (finished or in
//! progress) and the authors' runs of that dataset and level are put beside it, epoch by epoch.
//! With real parameters the pair's state is normalised and its loss sits over the floor of
//! `qcreep_train::readout`; the scale lifts that floor's logit-range limit while the state stays
//! normalised. If the control reaches the anchor's (complex-parameter) accuracy and loss, the
//! floor is what separates them; if not, something else is.
//!
//! Each run alone is descriptive (differences at each epoch, no interval). Runs of one pair
//! variant, scale rate, dataset and level with different seeds are also taken **together**
//! ([`summarise`]): at the runs' planned horizon (the paper's; runs not there yet are left out
//! and named, and a seed whose anchor or pair is not there yet is compared with the other side
//! only, and named), the paired differences control − anchor and
//! control − pair over seeds, test accuracy (margin [`ACCURACY`]) and test loss as a log ratio
//! (margin [`LOSS_LOG`]), at the horizon epoch and as the mean of the last ten epochs, each a
//! paired t-test with its 95% interval, Holm-adjusted over the report's family and given a
//! verdict ([`qcreep_reports::stats::verdict`]). With one seed there is no test, and the report
//! says so.
//!
//! # `qcreep.control/3` (`OUT/control.json`)
//! ```text
//! { "schema": "qcreep.control/3", "revision",   // qcreep that wrote it
//!   "study": path, "command",
//!   "runs": [ { "run": folder, "revision",       // qcreep that trained the run
//!               "variant": pair's variant,
//!               "dataset", "level", "seed", "epochs_planned", "epochs_reached",
//!               "scale_lr": f64,                 // optional: the scale's own learning rate
//!                                                // (`--readout-scale-lr`), absent for the protocol's
//!               "pair": cell id, "anchor": cell id | null,
//!               "epochs": [ { "epoch",           // 1-based
//!                   "control": Point, "scale": f64 | null, "floor": f64 | null,
//!                   "pair": Point | null, "anchor": Point | null,
//!                   "authors_pytorch": Point | null, "authors_jax": Point | null } ] } ],
//!   "together": [ { "variant", "dataset", "level", "scale_lr": f64 | absent,
//!                   "horizon",                   // epoch compared (the runs' planned epochs)
//!                   "window",                    // epochs in the late-window mean (≤ 10)
//!                   "seeds": [u64],              // the seeds compared with either side
//!                   "left_out": [ { "seed", "why",  // of the group, or of one side:
//!                                   "compared_with": "anchor" | "pair" | absent } ],
//!                   "comparisons": [ { "against": "anchor" | "pair",
//!                       "metric": "test_acc" | "test_loss",
//!                       "at": "horizon" | "window",
//!                       "scale": "absolute" | "log", // accuracy as a fraction; loss as ln ratio
//!                       "seeds": [u64],          // the seeds whose `against` reached the horizon
//!                       "differences": [f64],    // control − other, per seed, in these `seeds`' order
//!                       "estimate", "interval": [lo, hi] | null,  // 95%, unadjusted
//!                       "decision": Decision | null } ] } ] }   // null below two seeds
//! Decision = { "p", "p_adj", "p_equiv", "p_equiv_adj", "margin", "verdict" }  // Holm over
//!            // every comparison of the report; verdict "equivalent" | "differs" | "inconclusive"
//! Point = { "train_loss", "test_loss", "train_acc", "test_acc" }   // accuracies as fractions;
//!                                                                  // the authors' are means over
//!                                                                  // their distinct runs
//! ```
//! `floor` is the control's test-pass floor for normalised states at its scale (the mean of
//! `log(1 + Σ_{j≠y} e^{b_j − b_y − |s|})`).
//!
//! # `OUT/epochs.csv` ([`epochs_csv`])
//! `control.json`'s runs as one tidy table ([`qcreep_reports::csv`]: quoting and numbers), one row
//! per run, epoch and side: `run` (the control's folder), `seed`, `dataset`, `level`, `variant`
//! (the pair's), `scale_lr` (empty: the protocol's), `epoch`, `side` (`control`, `pair`,
//! `anchor`, `authors-pytorch`, `authors-jax`: the authors' are means over their distinct runs),
//! `id` (the control's folder, the pair's or anchor's cell id, empty for the authors),
//! `train_loss`, `train_acc`, `test_loss`, `test_acc` (accuracies as fractions), and on the
//! control's rows `readout_scale` and `floor`. A side with no epoch there has no row.
use crate::StudyError;
use qcreep_reports::plot::{Curve, XAxis};
use qcreep_reports::stats::verdict::{ACCURACY, Decision, LOSS_LOG, Scale, Verdict, decide, effect_margin, fmt_p};
use qcreep_reports::stats::{TTest, paired};
use qcreep_reports::study::{AuthorLog, CellRecord, EpochRecord, StudyReport};
use qcreep_train::MetricsFile;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The schema of `control.json`.
pub const CONTROL_SCHEMA: &str = "qcreep.control/3";

/// The metrics of one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Train loss.
    pub train_loss: f64,
    /// Test loss.
    pub test_loss: f64,
    /// Train accuracy (fraction).
    pub train_acc: f64,
    /// Test accuracy (fraction).
    pub test_acc: f64,
}

impl Point {
    fn of(e: &EpochRecord) -> Self {
        Self { train_loss: e.train_loss, test_loss: e.test_loss, train_acc: e.train_acc, test_acc: e.test_acc }
    }
    fn get(&self, metric: &str) -> f64 {
        match metric {
            "train_loss" => self.train_loss,
            "test_loss" => self.test_loss,
            "train_acc" => self.train_acc,
            _ => self.test_acc,
        }
    }
}

/// One epoch of a control run and what it is compared with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlEpoch {
    /// Epoch (1-based).
    pub epoch: usize,
    /// The control run.
    pub control: Point,
    /// Its readout scale after the epoch.
    pub scale: Option<f64>,
    /// Its test floor for normalised states at that scale.
    pub floor: Option<f64>,
    /// The pair (same configuration without the scale).
    pub pair: Option<Point>,
    /// The pair's anchor, same seed.
    pub anchor: Option<Point>,
    /// The authors' PyTorch runs (mean of the distinct runs).
    pub authors_pytorch: Option<Point>,
    /// The authors' JAX runs (mean of the distinct runs).
    pub authors_jax: Option<Point>,
}

/// One control run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlRun {
    /// The run folder.
    pub run: String,
    /// Revision that trained it.
    pub revision: String,
    /// The pair's variant.
    pub variant: String,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Seed.
    pub seed: u64,
    /// Epochs the run is configured for.
    pub epochs_planned: usize,
    /// Epochs completed.
    pub epochs_reached: usize,
    /// The scale's own Adam learning rate (`qcreep train --readout-scale-lr`); `None`: the
    /// protocol's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_lr: Option<f64>,
    /// The pair's cell id.
    pub pair: String,
    /// The pair's anchor's cell id (same seed), where the study has it.
    pub anchor: Option<String>,
    /// Epoch by epoch.
    pub epochs: Vec<ControlEpoch>,
}

/// `control.json` (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlReport {
    /// [`CONTROL_SCHEMA`].
    pub schema: String,
    /// Revision of the qcreep that wrote it.
    pub revision: String,
    /// The study.json the pairs come from.
    pub study: String,
    /// The command that wrote it.
    pub command: String,
    /// The runs.
    pub runs: Vec<ControlRun>,
    /// Runs of one pair variant, scale rate, dataset and level taken together over seeds.
    pub together: Vec<Together>,
}

/// Runs of one pair variant, scale rate, dataset and level, compared over their seeds
/// ([`summarise`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Together {
    /// The pair's variant.
    pub variant: String,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// The scale's own learning rate, as [`ControlRun::scale_lr`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_lr: Option<f64>,
    /// The epoch compared: the runs' planned horizon.
    pub horizon: usize,
    /// Epochs in the late-window mean (the last ten, or all if fewer).
    pub window: usize,
    /// The seeds compared with the anchor, the pair or both ([`Comparison::seeds`] says which).
    pub seeds: Vec<u64>,
    /// Seeds left out, and why: of the group (their run short of the horizon, a second run of a
    /// seed, neither side there), or of one side's comparisons (the other side's still made).
    pub left_out: Vec<LeftOut>,
    /// Each comparison.
    pub comparisons: Vec<Comparison>,
}

/// A seed left out of a [`Together`], or of one side's comparisons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeftOut {
    /// Its seed.
    pub seed: u64,
    /// Why.
    pub why: String,
    /// The side it is still compared with (absent: left out of the group).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compared_with: Option<Against>,
}

/// What a control is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Against {
    /// The pair's anchor (complex parameters at the torch protocol).
    Anchor,
    /// The pair (the control without its scale).
    Pair,
}

/// Where along the run a comparison is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum At {
    /// At the horizon epoch.
    Horizon,
    /// The mean of the late window.
    Window,
}

/// How a difference is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DiffScale {
    /// Plain difference (accuracy, as a fraction).
    Absolute,
    /// Difference of natural logs (a loss ratio).
    Log,
}

/// One paired comparison over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// What the control is compared with.
    pub against: Against,
    /// `test_acc` or `test_loss`.
    pub metric: String,
    /// Where.
    pub at: At,
    /// How the difference is measured.
    pub scale: DiffScale,
    /// The seeds compared: those of [`Together::seeds`] whose anchor (or pair) reached the
    /// horizon.
    pub seeds: Vec<u64>,
    /// Control − other, per seed (in `seeds` order).
    pub differences: Vec<f64>,
    /// Their mean.
    pub estimate: f64,
    /// The unadjusted 95% interval of the mean (paired t), below two seeds `None`.
    pub interval: Option<(f64, f64)>,
    /// The decision over the report's family, below two seeds `None`.
    pub decision: Option<Decision>,
}

/// The metrics compared over seeds, each with the study's effect margin
/// ([`effect_margin`]: accuracy as a difference, the loss as a log ratio, where a diverging seed
/// would swamp a plain mean).
const COMPARED: [&str; 2] = ["test_acc", "test_loss"];

/// Take the runs together over seeds (module docs): one [`Together`] per pair variant, scale
/// rate, dataset and level, in the order first met, its comparisons decided as one family with
/// every other group's.
pub fn summarise(runs: &[ControlRun]) -> Vec<Together> {
    let mut groups: Vec<(Together, Vec<&ControlRun>)> = Vec::new();
    for r in runs {
        let key = |t: &Together| t.variant == r.variant && t.dataset == r.dataset && t.level == r.level && t.scale_lr == r.scale_lr;
        match groups.iter_mut().find(|(t, _)| key(t)) {
            Some((_, members)) => members.push(r),
            None => groups.push((Together { variant: r.variant.clone(), dataset: r.dataset.clone(), level: r.level, scale_lr: r.scale_lr, horizon: 0, window: 0, seeds: Vec::new(), left_out: Vec::new(), comparisons: Vec::new() }, vec![r])),
        }
    }
    let mut family: Vec<(Option<TTest>, f64)> = Vec::new();
    for (t, members) in &mut groups {
        // The horizon: the planned epochs (the paper's horizon for the study's runs); runs planned
        // differently are compared at the smallest.
        t.horizon = members.iter().map(|r| r.epochs_planned).min().unwrap_or(0);
        t.window = t.horizon.min(10);
        // Each seed with the sides (anchor, pair) that reached the horizon: a seed is compared
        // with each side that is there, so that a pair still training does not hold back the
        // comparison with the anchor.
        let mut used: Vec<(&ControlRun, [bool; 2])> = Vec::new();
        for r in members.iter() {
            // Every epoch up to the horizon (the late window lies within them).
            let reaches = |f: fn(&ControlEpoch) -> bool| r.epochs.len() >= t.horizon && r.epochs[..t.horizon].iter().all(f);
            let sides = [reaches(|e| e.anchor.is_some()), reaches(|e| e.pair.is_some())];
            let h = t.horizon;
            let repeated = used.iter().any(|(u, _)| u.seed == r.seed);
            let why = if repeated {
                Some(("another run of this seed is compared".to_string(), None))
            } else if r.epochs_reached < h {
                Some((format!("at epoch {} of {h}", r.epochs_reached), None))
            } else {
                match sides {
                    [false, false] => Some((format!("neither its anchor nor its pair has reached epoch {h}"), None)),
                    [false, true] => Some((format!("its anchor has not reached epoch {h}"), Some(Against::Pair))),
                    [true, false] => Some((format!("its pair has not reached epoch {h}"), Some(Against::Anchor))),
                    [true, true] => None,
                }
            };
            if let Some((why, compared_with)) = why {
                t.left_out.push(LeftOut { seed: r.seed, why, compared_with });
            }
            if !repeated && r.epochs_reached >= h && sides.iter().any(|&x| x) {
                used.push((r, sides));
            }
        }
        used.sort_by_key(|(r, _)| r.seed);
        t.seeds = used.iter().map(|(r, _)| r.seed).collect();
        for (side, against) in [Against::Anchor, Against::Pair].into_iter().enumerate() {
            let used: Vec<&ControlRun> = used.iter().filter(|(_, sides)| sides[side]).map(|(r, _)| *r).collect();
            for metric in COMPARED {
                let margin = effect_margin(metric);
                let scale = if margin.scale == Scale::Log { DiffScale::Log } else { DiffScale::Absolute };
                let value = |p: &Point| {
                    let v = p.get(metric);
                    if scale == DiffScale::Log { v.ln() } else { v }
                };
                for at in [At::Horizon, At::Window] {
                    let range = match at {
                        At::Horizon => t.horizon - 1..t.horizon,
                        At::Window => t.horizon - t.window..t.horizon,
                    };
                    let n = range.len() as f64;
                    let differences: Vec<f64> = used
                        .iter()
                        .map(|r| {
                            range
                                .clone()
                                .map(|e| {
                                    let ep = &r.epochs[e];
                                    let other = match against {
                                        Against::Anchor => ep.anchor,
                                        Against::Pair => ep.pair,
                                    }
                                    .expect("checked above");
                                    value(&ep.control) - value(&other)
                                })
                                .sum::<f64>()
                                / n
                        })
                        .collect();
                    let test = paired(&differences);
                    let estimate = if differences.is_empty() { f64::NAN } else { differences.iter().sum::<f64>() / differences.len() as f64 };
                    family.push((test, margin.value));
                    let seeds = used.iter().map(|r| r.seed).collect();
                    t.comparisons.push(Comparison { against, metric: metric.into(), at, scale, seeds, differences, estimate, interval: test.map(|t| t.interval(0.95)), decision: None });
                }
            }
        }
    }
    let decisions = decide(&family);
    let mut k = 0;
    for (t, _) in &mut groups {
        for c in &mut t.comparisons {
            c.decision = decisions[k];
            k += 1;
        }
    }
    groups.into_iter().map(|(t, _)| t).collect()
}

fn format_err(path: &Path, what: String) -> StudyError {
    StudyError::Format { path: path.display().to_string(), what }
}

/// A configuration as compared for pairing: without `epochs` (a run may be shorter or longer)
/// and without `readout_scale` and its learning rate (the one difference).
fn identity(mut v: serde_json::Value) -> serde_json::Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("epochs");
        o.remove("readout_scale");
        o.remove("readout_scale_lr");
    }
    v
}

/// Read `study_json` and the runs, pair them, and write `OUT/control.json`, `OUT/report.md`,
/// `OUT/epochs.csv` and `OUT/plots/*.svg`. `fixtures`: the authors' logs (`authors-torch/`, `authors-jax/`).
/// Returns the report and the plots written (relative to `out`).
pub fn control(study_json: &Path, runs: &[PathBuf], fixtures: Option<&Path>, out: &Path, command: &str) -> Result<(ControlReport, Vec<String>), StudyError> {
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    let text = std::fs::read_to_string(study_json).map_err(|e| io(study_json, e))?;
    let study: StudyReport = serde_json::from_str(&text).map_err(|e| format_err(study_json, format!("not a qcreep.study/2 file: {e}")))?;
    let running: Vec<CellRecord> = study.in_progress.iter().map(|c| c.as_record()).collect();
    // Every planned cell without a result, in progress or not started, with the configuration
    // the design gives it (unfinished cells carry none), so that a control can pair with a cell
    // still training or not yet started and be compared with its anchor meanwhile.
    let spec = crate::StudySpec::from_report(&study.name, &study.design);
    let unfinished: Vec<CellRecord> = match &spec {
        Ok(spec) => spec
            .plan()
            .iter()
            .filter(|c| !study.cells.iter().any(|r| r.index == c.index))
            .map(|c| {
                let reached = study.in_progress.iter().find(|p| p.index == c.index && p.id == c.id);
                let mut r = reached.map_or_else(|| spec.in_progress(c, Default::default(), Vec::new()), Clone::clone).as_record();
                r.config = serde_json::to_value(spec.config(c)).unwrap_or_default();
                r
            })
            .collect(),
        Err(_) => Vec::new(),
    };
    let (logs, _) = fixtures.map(qcreep_reports::study::author_logs).unwrap_or_default();
    let mut report = ControlReport { schema: CONTROL_SCHEMA.into(), revision: qcreep_reports::revision(), study: study_json.display().to_string(), command: command.into(), runs: Vec::new(), together: Vec::new() };
    let mut pairs: Vec<(&CellRecord, Option<&CellRecord>)> = Vec::new();
    for dir in runs {
        let path = dir.join("metrics.json");
        let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
        let m: MetricsFile = serde_json::from_str(&text).map_err(|e| format_err(&path, format!("not a qcreep.train/1 metrics file: {e}")))?;
        if m.schema != qcreep_train::TRAIN_SCHEMA {
            return Err(format_err(&path, format!("schema: expected {}, found {}", qcreep_train::TRAIN_SCHEMA, m.schema)));
        }
        if !m.config.readout_scale {
            return Err(format_err(&path, "not a readout-scale run (trained without --readout-scale)".into()));
        }
        if m.epochs_completed == 0 {
            return Err(format_err(&path, "no epoch completed yet".into()));
        }
        let mt = &m.metrics;
        let lens = [mt.train_losses.len(), mt.test_losses.len(), mt.train_accs.len(), mt.test_accs.len()];
        if lens.iter().any(|&l| l < m.epochs_completed) {
            return Err(format_err(&path, format!("epochs_completed is {} but the metrics hold {lens:?} values", m.epochs_completed)));
        }
        let want = identity(serde_json::to_value(&m.config).map_err(|e| format_err(&path, e.to_string()))?);
        let pair = study.cells.iter().chain(&unfinished).find(|c| identity(c.config.clone()) == want).ok_or_else(|| {
            let unread = match &spec {
                Ok(_) => String::new(),
                Err(e) => format!("; its cells in progress and not yet started were not searched: their configuration comes from the design, which did not read ({e})"),
            };
            format_err(&path, format!("no cell of {} (finished, in progress or planned) has this run's configuration without the scale (dataset {}, level {}, seed {}, param_dtype {:?}, protocol {:?}){unread}", study_json.display(), m.config.dataset, m.config.level, m.config.seed, m.config.param_dtype, m.config.protocol))
        })?;
        let anchor = study.cells.iter().chain(&running).find(|c| c.dataset == pair.dataset && c.level == pair.level && c.seed == pair.seed && c.factor.is_none() && c.variant == pair.anchor && c.id != pair.id);
        // The mean over the authors' distinct runs, per framework and metric, once per run.
        let means = |fw: &str| -> Option<[Vec<f64>; 4]> {
            let l = logs.iter().find(|l| l.framework == fw && l.dataset == pair.dataset && l.level == pair.level)?;
            Some([l.mean("train_loss")?, l.mean("test_loss")?, l.mean("train_acc")?, l.mean("test_acc")?])
        };
        let (torch_means, jax_means) = (means("pytorch"), means("jax"));
        let authors = |means: &Option<[Vec<f64>; 4]>, e: usize| -> Option<Point> {
            let [tl, vl, ta, va] = means.as_ref()?;
            Some(Point { train_loss: *tl.get(e)?, test_loss: *vl.get(e)?, train_acc: *ta.get(e)?, test_acc: *va.get(e)? })
        };
        let epochs = (0..m.epochs_completed)
            .map(|e| {
                let r = m.test_readouts.get(e);
                ControlEpoch {
                    epoch: e + 1,
                    control: Point { train_loss: mt.train_losses[e], test_loss: mt.test_losses[e], train_acc: mt.train_accs[e], test_acc: mt.test_accs[e] },
                    scale: r.and_then(|r| r.scale),
                    floor: r.map(|r| r.ce_floor_unit),
                    pair: pair.epochs.get(e).map(Point::of),
                    anchor: anchor.and_then(|a| a.epochs.get(e)).map(Point::of),
                    authors_pytorch: authors(&torch_means, e),
                    authors_jax: authors(&jax_means, e),
                }
            })
            .collect();
        report.runs.push(ControlRun {
            run: dir.display().to_string(),
            revision: m.revision.clone(),
            variant: pair.variant.clone(),
            dataset: pair.dataset.clone(),
            level: pair.level,
            seed: pair.seed,
            epochs_planned: m.config.epochs,
            epochs_reached: m.epochs_completed,
            scale_lr: m.config.readout_scale_lr,
            pair: pair.id.clone(),
            anchor: anchor.map(|a| a.id.clone()),
            epochs,
        });
        pairs.push((pair, anchor));
    }
    report.together = summarise(&report.runs);
    let plot_dir = out.join("plots");
    std::fs::create_dir_all(&plot_dir).map_err(|e| io(&plot_dir, e))?;
    let mut plots = Vec::new();
    for (i, (run, (pair, anchor))) in report.runs.iter().zip(&pairs).enumerate() {
        let ls: Vec<&AuthorLog> = logs.iter().filter(|l| l.dataset == pair.dataset && l.level == pair.level).collect();
        for metric in ["test_acc", "test_loss", "train_acc", "train_loss"] {
            // The pair drawn as an anchor of its own (solid) and the control as its variant
            // (dashed, same hue), so that the second panel shows the scale's effect against
            // both the pair and the pair's anchor.
            let mut curves = Vec::new();
            if let Some(a) = anchor {
                curves.push(Curve { variant: a.variant.clone(), anchor: a.anchor.clone(), factor: None, runs: vec![a.epochs.iter().map(|e| Point::of(e).get(metric)).collect()] });
            }
            curves.push(Curve { variant: pair.variant.clone(), anchor: pair.variant.clone(), factor: None, runs: vec![pair.epochs.iter().map(|e| Point::of(e).get(metric)).collect()] });
            curves.push(Curve { variant: format!("{}+{}", pair.variant, scale_name(run.scale_lr)), anchor: pair.variant.clone(), factor: Some("readout_scale".into()), runs: vec![run.epochs.iter().map(|e| e.control.get(metric)).collect()] });
            // Every series cut at the control's epochs: the plot compares like with like.
            for c in &mut curves {
                c.runs.iter_mut().for_each(|r| r.truncate(run.epochs_reached));
            }
            let title = format!("{}, level {}, seed {}: {} (readout-scale control, one run each)", pair.dataset, pair.level, pair.seed, qcreep_reports::plot::label(metric));
            let floor = (pair.level == 2 && metric.ends_with("loss")).then_some((qcreep_reports::plot::FLOOR_ZERO_BIAS, "floor of a normalised state at s = 1, zero biases: 1.461"));
            let size = |_: &str| -> Option<(usize, usize)> { None };
            let logs_here: Vec<&AuthorLog> = ls.clone();
            if let Some(svg) = qcreep_reports::plot::panels(&title, metric, &curves, &[], &logs_here, XAxis::Epochs, &size, floor).map_err(|what| StudyError::Config { what: format!("plot {metric}: {what}") })? {
                let name = format!("plots/run{i}-{}-level{}-seed{}-{metric}.svg", pair.dataset, pair.level, pair.seed);
                qcreep_reports::write_atomic(&out.join(&name), svg.as_bytes())?;
                plots.push(name);
            }
        }
    }
    // A plot of an earlier report in this folder that this one did not write (its runs were
    // numbered differently) would sit beside the new ones looking current: removed.
    if let Ok(entries) = std::fs::read_dir(&plot_dir) {
        for e in entries.flatten() {
            let name = format!("plots/{}", e.file_name().to_string_lossy());
            if name.starts_with("plots/run") && name.ends_with(".svg") && !plots.contains(&name) {
                std::fs::remove_file(e.path()).map_err(|err| io(&e.path(), err))?;
            }
        }
    }
    qcreep_reports::write_json(&out.join("control.json"), &report)?;
    qcreep_reports::write_atomic(&out.join("epochs.csv"), epochs_csv(&report.runs).render().as_bytes())?;
    qcreep_reports::write_atomic(&out.join("report.md"), markdown(&report, &pairs, &plots).as_bytes())?;
    Ok((report, plots))
}

/// The columns of `OUT/epochs.csv` (module docs).
pub const EPOCH_COLUMNS: [&str; 15] = ["run", "seed", "dataset", "level", "variant", "scale_lr", "epoch", "side", "id", "train_loss", "train_acc", "test_loss", "test_acc", "readout_scale", "floor"];

/// `OUT/epochs.csv` of these runs (module docs): per run, per epoch, the control, then its pair,
/// its anchor and the authors' means where they have that epoch.
pub fn epochs_csv(runs: &[ControlRun]) -> qcreep_reports::csv::Table<15> {
    use qcreep_reports::csv::{maybe, missing, number, text};
    let mut t = qcreep_reports::csv::Table::new(EPOCH_COLUMNS);
    for r in runs {
        for e in &r.epochs {
            let sides: [(&str, Option<&Point>, String); 5] = [
                ("control", Some(&e.control), r.run.clone()),
                ("pair", e.pair.as_ref(), r.pair.clone()),
                ("anchor", e.anchor.as_ref(), r.anchor.clone().unwrap_or_default()),
                ("authors-pytorch", e.authors_pytorch.as_ref(), String::new()),
                ("authors-jax", e.authors_jax.as_ref(), String::new()),
            ];
            for (side, p, id) in sides {
                let Some(p) = p else { continue };
                let own = side == "control";
                t.push([
                    text(&r.run),
                    r.seed.to_string(),
                    text(&r.dataset),
                    r.level.to_string(),
                    text(&r.variant),
                    maybe(r.scale_lr),
                    e.epoch.to_string(),
                    text(side),
                    text(&id),
                    number(p.train_loss),
                    number(p.train_acc),
                    number(p.test_loss),
                    number(p.test_acc),
                    if own { maybe(e.scale) } else { missing() },
                    if own { maybe(e.floor) } else { missing() },
                ]);
            }
        }
    }
    t
}

/// The control's name in plots: `readout_scale`, or with its own learning rate
/// `readout_scale(lr X)`.
fn scale_name(lr: Option<f64>) -> String {
    lr.map_or("readout_scale".into(), |lr| format!("readout_scale(lr {lr})"))
}

/// The "Seeds together" section: per group, each seed's differences, then the paired tests.
fn together_markdown(groups: &[Together]) -> String {
    let mut s = String::from("## Seeds together\n\n");
    if groups.is_empty() {
        return s + "No runs.\n\n";
    }
    s += &format!(
        "Per pair variant and scale rate: control − anchor and control − pair over seeds, at the runs' planned horizon and as the mean of its last epochs; accuracy in points (margin ±{:.0} point: {}), test loss as a log ratio (Δ ln loss, margin ±ln 1.1 = ±{:.4}: {}). Paired t (df = seeds − 1), 95% intervals unadjusted; p and the TOST p Holm-adjusted over {}; verdict *equivalent* (interval within the margin, adjusted), *differs* (interval excludes 0, adjusted) or *inconclusive*. Below two seeds: no test.\n\n",
        100.0 * ACCURACY.value,
        ACCURACY.reason,
        LOSS_LOG.value,
        LOSS_LOG.reason,
        match groups.iter().map(|g| g.comparisons.iter().filter(|c| c.decision.is_some()).count()).sum::<usize>() {
            0 => "the report's tested comparisons (none yet: no group has two seeds at its horizon)".to_string(),
            n => format!("all {n} tested comparisons of this report"),
        }
    );
    for g in groups {
        s += &format!(
            "### `{}` + readout scale{}, {} level {}: {} seed{} at epoch {}\n\n",
            g.variant,
            g.scale_lr.map_or(String::new(), |lr| format!(" at its own learning rate {lr}")),
            g.dataset,
            g.level,
            g.seeds.len(),
            if g.seeds.len() == 1 { "" } else { "s" },
            g.horizon
        );
        let mut line: Vec<String> = Vec::new();
        if !g.seeds.is_empty() {
            line.push(format!("Seeds compared: {}.", g.seeds.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(", ")));
        }
        line.extend(g.left_out.iter().map(|l| match l.compared_with {
            None => format!("Seed {} left out: {}.", l.seed, l.why),
            Some(Against::Anchor) => format!("Seed {} compared with its anchor only: {}.", l.seed, l.why),
            Some(Against::Pair) => format!("Seed {} compared with its pair only: {}.", l.seed, l.why),
        }));
        s += &line.join(" ");
        s += "\n\n";
        if g.seeds.is_empty() {
            continue;
        }
        s += "| against | metric | at | per seed (seed: difference) | mean | 95% interval | p | p (Holm) | p equiv (Holm) | verdict |\n|---|---|---|---|---:|---|---:|---:|---:|---|\n";
        for c in &g.comparisons {
            let (unit, k) = match c.scale {
                DiffScale::Absolute => ("points", 100.0),
                DiffScale::Log => ("Δ ln", 1.0),
            };
            let at = match c.at {
                At::Horizon => format!("epoch {}", g.horizon),
                At::Window => format!("epochs {}–{}", g.horizon + 1 - g.window, g.horizon),
            };
            let against = match c.against {
                Against::Anchor => "anchor",
                Against::Pair => "pair",
            };
            if c.seeds.is_empty() {
                s += &format!("| {against} | {} ({unit}) | {at} | no seed reached it | — | — | — | — | — | no test |\n", c.metric);
                continue;
            }
            let per: Vec<String> = c.seeds.iter().zip(&c.differences).map(|(seed, d)| format!("{seed}: {:+.3}", k * d)).collect();
            let (p, pa, pe, verdict) = match c.decision {
                Some(d) => (
                    fmt_p(d.p),
                    fmt_p(d.p_adj),
                    fmt_p(d.p_equiv_adj),
                    match d.verdict {
                        Verdict::Equivalent => "**equivalent**",
                        Verdict::Differs => "**differs**",
                        Verdict::Inconclusive => "inconclusive",
                        Verdict::Untested => "no test",
                    },
                ),
                None => ("—".into(), "—".into(), "—".into(), "no test (one seed)"),
            };
            s += &format!(
                "| {} | {} ({}) | {} | {} | {:+.3} | {} | {} | {} | {} | {} |\n",
                against,
                c.metric,
                unit,
                at,
                per.join(", "),
                k * c.estimate,
                c.interval.map_or("—".into(), |(lo, hi)| format!("[{:+.3}, {:+.3}]", k * lo, k * hi)),
                p,
                pa,
                pe,
                verdict
            );
        }
        s += "\n";
    }
    s
}

fn pct(x: f64) -> String {
    format!("{:.2}", 100.0 * x)
}

fn opt(p: Option<Point>, f: impl Fn(Point) -> String) -> String {
    p.map(f).unwrap_or_else(|| "–".into())
}

/// The report (module docs): per run, the last epoch against the pair, its anchor and the
/// authors' runs, then every epoch.
pub fn markdown(r: &ControlReport, cells: &[(&CellRecord, Option<&CellRecord>)], plots: &[String]) -> String {
    let mut s = String::from("# The readout-scale control, trained\n\n");
    s += &format!(
        "Made by `{}` (qcreep at revision `{}`) from `{}`. Each control run is `qcreep train --readout-scale`: the configuration of its **pair**, a finished cell of that study, with a learnable output scale `s` on the level-2 readout (`z = s·p + b`, from `s = 1`; same initial parameters and shuffles, so at `s = 1` the same model to the bit), trained at the protocol's learning rate unless its section names its own (`--readout-scale-lr`). Each run's own section is **descriptive** (one run, no interval); runs of one pair and scale rate with different seeds are compared together first, by paired t-tests over seeds. Accuracies in percent; the authors' columns are the means of their distinct runs at that epoch.\n\n",
        r.command, r.revision, r.study
    );
    s += &together_markdown(&r.together);
    for (run, (pair, anchor)) in r.runs.iter().zip(cells) {
        let last = run.epochs.last().expect("at least one epoch (checked when read)");
        s += &format!("## `{}` + readout scale{} (`{}`)\n\n", pair.variant, run.scale_lr.map_or(String::new(), |lr| format!(" at its own learning rate {lr}")), run.run);
        s += &format!(
            "Trained at revision `{}`; **epoch {} of {}** (horizon: that epoch; the pair ran {} epochs{}).\n\n",
            run.revision,
            run.epochs_reached,
            run.epochs_planned,
            pair.epochs.len(),
            anchor.map(|a| format!(", its anchor `{}` {}", a.variant, a.epochs.len())).unwrap_or_default()
        );
        let c = last.control;
        let mut line = format!("At epoch {}: the control {}% and test loss {:.4} (scale {}, floor of a normalised state at that scale {})", last.epoch, pct(c.test_acc), c.test_loss, last.scale.map_or("–".into(), |v| format!("{v:.3}")), last.floor.map_or("–".into(), |v| format!("{v:.4}")));
        if let Some(p) = last.pair {
            line += &format!("; its pair `{}` {}% and {:.4} (control − pair {:+.2} points)", pair.variant, pct(p.test_acc), p.test_loss, 100.0 * (c.test_acc - p.test_acc));
        }
        if let (Some(a), Some(an)) = (last.anchor, anchor) {
            line += &format!("; the anchor `{}` {}% and {:.4} (control − anchor {:+.2} points)", an.variant, pct(a.test_acc), a.test_loss, 100.0 * (c.test_acc - a.test_acc));
        }
        if let Some(a) = last.authors_pytorch {
            line += &format!("; the authors' PyTorch {}% and {:.4}", pct(a.test_acc), a.test_loss);
        }
        if let Some(a) = last.authors_jax {
            line += &format!("; the authors' JAX {}% and {:.4}", pct(a.test_acc), a.test_loss);
        }
        s += &line;
        s += ".\n\n";
        s += "| epoch | control test acc | test loss | train acc | train loss | scale s | floor at s | pair test acc | test loss | anchor test acc | test loss | authors' PyTorch test acc | test loss | authors' JAX test acc | test loss |\n";
        s += "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for e in &run.epochs {
            s += &format!(
                "| {} | {} | {:.4} | {} | {:.4} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                e.epoch,
                pct(e.control.test_acc),
                e.control.test_loss,
                pct(e.control.train_acc),
                e.control.train_loss,
                e.scale.map_or("–".into(), |v| format!("{v:.3}")),
                e.floor.map_or("–".into(), |v| format!("{v:.4}")),
                opt(e.pair, |p| pct(p.test_acc)),
                opt(e.pair, |p| format!("{:.4}", p.test_loss)),
                opt(e.anchor, |p| pct(p.test_acc)),
                opt(e.anchor, |p| format!("{:.4}", p.test_loss)),
                opt(e.authors_pytorch, |p| pct(p.test_acc)),
                opt(e.authors_pytorch, |p| format!("{:.4}", p.test_loss)),
                opt(e.authors_jax, |p| pct(p.test_acc)),
                opt(e.authors_jax, |p| format!("{:.4}", p.test_loss)),
            );
        }
        s += "\n";
    }
    if !plots.is_empty() {
        s += "## Plots\n\n";
        for p in plots {
            s += &format!("![{p}]({p})\n\n");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(acc: f64, loss: f64) -> Point {
        Point { train_loss: loss, test_loss: loss, train_acc: acc, test_acc: acc }
    }

    /// A run of `reached` of `planned` epochs whose control, anchor and pair sit at constant
    /// accuracies and losses (anchor `None` after `anchor_epochs`).
    fn run(seed: u64, scale_lr: Option<f64>, planned: usize, reached: usize, anchor_epochs: usize, c: (f64, f64), a: (f64, f64), p: (f64, f64)) -> ControlRun {
        ControlRun {
            run: format!("r{seed}"),
            revision: "x".into(),
            variant: "torch+param_dtype".into(),
            dataset: "fashion-mnist".into(),
            level: 2,
            seed,
            epochs_planned: planned,
            epochs_reached: reached,
            scale_lr,
            pair: format!("fashion-mnist/level2/torch+param_dtype/seed{seed}"),
            anchor: Some(format!("fashion-mnist/level2/torch/seed{seed}")),
            epochs: (0..reached)
                .map(|e| ControlEpoch { epoch: e + 1, control: point(c.0, c.1), scale: Some(1.0), floor: Some(1.0), pair: Some(point(p.0, p.1)), anchor: (e < anchor_epochs).then(|| point(a.0, a.1)), authors_pytorch: None, authors_jax: None })
                .collect(),
        }
    }

    fn find<'a>(t: &'a Together, against: Against, metric: &str, at: At) -> &'a Comparison {
        t.comparisons.iter().find(|c| c.against == against && c.metric == metric && c.at == at).expect("every comparison is made")
    }

    /// Two seeds: the paired mean, its t interval (df 1, t₀.₉₇₅ = 12.7062) and the log ratio of
    /// the losses, by hand; a run short of the horizon and a run at another scale rate are kept
    /// apart and named; a seed whose anchor (or pair) is short of the horizon is compared with
    /// the other side only, and named; one with neither side there is left out.
    #[test]
    fn seeds_are_paired_at_the_planned_horizon_and_the_short_runs_named() {
        let short_pair = |mut r: ControlRun, from: usize| {
            r.epochs.iter_mut().skip(from).for_each(|e| e.pair = None);
            r
        };
        let runs = vec![
            run(1, Some(0.01), 5, 5, 5, (0.86, 0.40), (0.85, 0.42), (0.79, 1.77)),
            run(2, Some(0.01), 5, 5, 5, (0.87, 0.38), (0.85, 0.40), (0.80, 1.76)),
            run(3, Some(0.01), 5, 3, 5, (0.10, 9.0), (0.85, 0.40), (0.80, 1.76)),
            run(4, Some(0.01), 5, 5, 4, (0.81, 0.50), (0.85, 0.40), (0.80, 1.75)),
            short_pair(run(5, Some(0.01), 5, 5, 5, (0.88, 0.36), (0.85, 0.39), (0.80, 1.76)), 2),
            short_pair(run(6, Some(0.01), 5, 5, 1, (0.10, 9.0), (0.85, 0.40), (0.80, 1.76)), 4),
            run(1, None, 5, 5, 5, (0.84, 0.52), (0.85, 0.42), (0.79, 1.77)),
        ];
        let t = summarise(&runs);
        let mut failures = Vec::new();
        if t.len() != 2 {
            failures.push(format!("{} groups, expected 2 (the two scale rates)", t.len()));
        }
        let g = &t[0];
        if g.seeds != [1, 2, 4, 5] || g.horizon != 5 || g.window != 5 {
            failures.push(format!("seeds {:?}, horizon {}, window {}", g.seeds, g.horizon, g.window));
        }
        let why: Vec<(u64, &str, Option<Against>)> = g.left_out.iter().map(|l| (l.seed, l.why.as_str(), l.compared_with)).collect();
        let want_why = [(3, "at epoch 3 of 5", None), (4, "its anchor has not reached epoch 5", Some(Against::Pair)), (5, "its pair has not reached epoch 5", Some(Against::Anchor)), (6, "neither its anchor nor its pair has reached epoch 5", None)];
        if why != want_why {
            failures.push(format!("left out {why:?}"));
        }
        for c in &g.comparisons {
            let want: &[u64] = if c.against == Against::Anchor { &[1, 2, 5] } else { &[1, 2, 4] };
            if c.seeds != want || c.differences.len() != want.len() {
                failures.push(format!("{:?} {} {:?}: seeds {:?}, {} differences", c.against, c.metric, c.at, c.seeds, c.differences.len()));
            }
        }
        let md = together_markdown(&t);
        for want in ["Seed 4 compared with its pair only: its anchor has not reached epoch 5.", "Seed 5 compared with its anchor only: its pair has not reached epoch 5.", "Seed 6 left out: neither"] {
            if !md.contains(want) {
                failures.push(format!("the markdown lacks {want:?}:\n{md}"));
            }
        }
        let runs: Vec<ControlRun> = runs.into_iter().filter(|r| r.seed <= 3).collect();
        let t = summarise(&runs);
        let g = &t[0];
        let acc = find(g, Against::Anchor, "test_acc", At::Horizon);
        // d = 0.01, 0.02: mean 0.015, sd 0.00707, se 0.005, half-width 12.7062 × 0.005.
        let (lo, hi) = acc.interval.unwrap_or((f64::NAN, f64::NAN));
        if (acc.estimate - 0.015).abs() > 1e-12 || (lo - (0.015 - 0.063531)).abs() > 1e-5 || (hi - (0.015 + 0.063531)).abs() > 1e-5 {
            failures.push(format!("control − anchor accuracy {} [{lo}, {hi}]", acc.estimate));
        }
        let loss = find(g, Against::Pair, "test_loss", At::Window);
        let want = ((0.40f64 / 1.77).ln() + (0.38f64 / 1.76).ln()) / 2.0;
        if (loss.estimate - want).abs() > 1e-12 || loss.scale != DiffScale::Log {
            failures.push(format!("control − pair log loss {} against {want}", loss.estimate));
        }
        // Holm over both groups' tested comparisons: the adjusted p is never below the raw one,
        // and the one-seed group takes no part.
        for c in &g.comparisons {
            match c.decision {
                Some(d) if d.p_adj >= d.p && d.p_equiv_adj >= d.p_equiv => {}
                d => failures.push(format!("{:?} {} {:?}: decision {d:?}", c.against, c.metric, c.at)),
            }
        }
        if t.get(1).is_none_or(|g| g.seeds != [1] || g.comparisons.iter().any(|c| c.decision.is_some() || c.interval.is_some())) {
            failures.push("the one-seed group (protocol rate) has a test".into());
        }
        assert!(failures.is_empty(), "{failures:#?}");
    }

    /// The verdicts: five seeds within a tenth of a point of their anchors are equivalent to
    /// them (±1 point) and differ from a pair seven points below; the markdown says both.
    #[test]
    fn five_close_seeds_are_equivalent_to_the_anchor_and_differ_from_the_pair() {
        let runs: Vec<ControlRun> = (1..=5).map(|s| run(s, Some(0.01), 3, 3, 3, (0.860 + 0.001 * s as f64, 0.40), (0.860, 0.40 + 0.001 * s as f64), (0.79, 1.77))).collect();
        let t = summarise(&runs);
        let verdict = |a, m| find(&t[0], a, m, At::Horizon).decision.map(|d| d.verdict);
        let got = [verdict(Against::Anchor, "test_acc"), verdict(Against::Anchor, "test_loss"), verdict(Against::Pair, "test_acc"), verdict(Against::Pair, "test_loss")];
        assert_eq!(got, [Some(Verdict::Equivalent), Some(Verdict::Equivalent), Some(Verdict::Differs), Some(Verdict::Differs)]);
        let md = together_markdown(&t);
        assert!(md.contains("5 seeds at epoch 3") && md.contains("**equivalent**") && md.contains("**differs**") && md.contains("| 1: +0.100, 2: +0.200, 3: +0.300, 4: +0.400, 5: +0.500 |"), "{md}");
    }
}
