//! The readout-scale control beside the study cells it pairs with (`qcreep study control`).
//!
//! A control run is a `qcreep train --readout-scale` run (a learnable output scale `s` on the
//! level-2 readout, `z = s·p + b`, from `s = 1`) whose configuration is, but for the scale, that
//! of a finished cell of a study: its **pair** (same initial parameters to the bit, same shuffles;
//! `backends/tests/readout_scale.rs`). The pair's anchor with the same seed (finished or in
//! progress) and the authors' runs of that dataset and level are put beside it, epoch by epoch.
//! With real parameters the pair's state is normalised and its loss sits over the floor of
//! `qcreep_train::readout`; the scale lifts that floor's logit-range limit while the state stays
//! normalised. If the control reaches the anchor's (complex-parameter) accuracy and loss, the
//! floor is what separates them; if not, something else is.
//!
//! One run per pair: the report is descriptive (differences at each epoch, no interval, no share
//! of a gap), and says so.
//!
//! # `qcreep.control/1` (`OUT/control.json`)
//! ```text
//! { "schema": "qcreep.control/1", "revision",   // qcreep that wrote it
//!   "study": path, "command",
//!   "runs": [ { "run": folder, "revision",       // qcreep that trained the run
//!               "dataset", "level", "seed", "epochs_planned", "epochs_reached",
//!               "scale_lr": f64,                 // optional: the scale's own learning rate
//!                                                // (`--readout-scale-lr`), absent for the protocol's
//!               "pair": cell id, "anchor": cell id | null,
//!               "epochs": [ { "epoch",           // 1-based
//!                   "control": Point, "scale": f64 | null, "floor": f64 | null,
//!                   "pair": Point | null, "anchor": Point | null,
//!                   "authors_pytorch": Point | null, "authors_jax": Point | null } ] } ] }
//! Point = { "train_loss", "test_loss", "train_acc", "test_acc" }   // accuracies as fractions;
//!                                                                  // the authors' are means over
//!                                                                  // their distinct runs
//! ```
//! `floor` is the control's test-pass floor for normalised states at its scale (the mean of
//! `log(1 + Σ_{j≠y} e^{b_j − b_y − |s|})`).
use crate::StudyError;
use qcreep_reports::plot::{Curve, XAxis};
use qcreep_reports::study::{AuthorLog, CellRecord, EpochRecord, StudyReport};
use qcreep_train::MetricsFile;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The schema of `control.json`.
pub const CONTROL_SCHEMA: &str = "qcreep.control/1";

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

/// Read `study_json` and the runs, pair them, and write `OUT/control.json`, `OUT/report.md`
/// and `OUT/plots/*.svg`. `fixtures`: the authors' logs (`authors-torch/`, `authors-jax/`).
/// Returns the report and the plots written (relative to `out`).
pub fn control(study_json: &Path, runs: &[PathBuf], fixtures: Option<&Path>, out: &Path, command: &str) -> Result<(ControlReport, Vec<String>), StudyError> {
    let io = |p: &Path, e| StudyError::Io { path: p.display().to_string(), source: e };
    let text = std::fs::read_to_string(study_json).map_err(|e| io(study_json, e))?;
    let study: StudyReport = serde_json::from_str(&text).map_err(|e| format_err(study_json, format!("not a qcreep.study/2 file: {e}")))?;
    let running: Vec<CellRecord> = study.in_progress.iter().map(|c| c.as_record()).collect();
    let (logs, _) = fixtures.map(qcreep_reports::study::author_logs).unwrap_or_default();
    let mut report = ControlReport { schema: CONTROL_SCHEMA.into(), revision: qcreep_reports::revision(), study: study_json.display().to_string(), command: command.into(), runs: Vec::new() };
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
        let pair = study.cells.iter().find(|c| identity(c.config.clone()) == want).ok_or_else(|| {
            format_err(&path, format!("no finished cell of {} has this run's configuration without the scale (dataset {}, level {}, seed {}, param_dtype {:?}, protocol {:?})", study_json.display(), m.config.dataset, m.config.level, m.config.seed, m.config.param_dtype, m.config.protocol))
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
    qcreep_reports::write_json(&out.join("control.json"), &report)?;
    qcreep_reports::write_atomic(&out.join("report.md"), markdown(&report, &pairs, &plots).as_bytes())?;
    Ok((report, plots))
}

/// The control's name in plots: `readout_scale`, or with its own learning rate
/// `readout_scale(lr X)`.
fn scale_name(lr: Option<f64>) -> String {
    lr.map_or("readout_scale".into(), |lr| format!("readout_scale(lr {lr})"))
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
        "Made by `{}` (qcreep at revision `{}`) from `{}`. Each control run is `qcreep train --readout-scale`: the configuration of its **pair**, a finished cell of that study, with a learnable output scale `s` on the level-2 readout (`z = s·p + b`, from `s = 1`; same initial parameters and shuffles, so at `s = 1` the same model to the bit), trained at the protocol's learning rate unless its section names its own (`--readout-scale-lr`). One run per pair: **descriptive**, no interval, no verdict. Accuracies in percent; the authors' columns are the means of their distinct runs at that epoch.\n\n",
        r.command, r.revision, r.study
    );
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
