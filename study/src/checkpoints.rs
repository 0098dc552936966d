//! The authors' published JAX checkpoints scored on the full test sets, beside their own logs:
//! `qcreep study checkpoints` (docs/study.md).
//!
//! Every `.eqx` of a folder named as the authors name them
//! (`<date>_<time>_<MNIST|FashionMNIST|CIFAR10>_replacement_lvl_<L>_rep_<r>.eqx`) is imported
//! ([`qcreep_data::interop::read_eqx`]), deduplicated by the SHA-256 of its bytes (a copy is
//! listed with `duplicate_of` and scored once), and scored on its dataset's whole test split;
//! at level 2 with the readout (`‖ψ‖²`, the cross-entropy floor, the logits' spread). The log
//! beside it (`.json`, the authors' `train_loss`, `train_acc`, `test_loss`, `test_acc`) gives
//! the last epoch's values to compare with.
//!
//! # `qcreep.checkpoints/1` (written atomically by `--json FILE`)
//! ```text
//! { "schema": "qcreep.checkpoints/1", "revision": str, "device": str, "dtype": "f32" | "f64",
//!   "folder": str, "limit": usize | null,
//!   "rows": [ { "file": str, "sha256": str, "duplicate_of": str | null,
//!               "dataset": "mnist" | "fashion-mnist" | "cifar10", "level": 0 | 1 | 2, "rep": usize,
//!               "images": usize, "loss": f64, "accuracy": f64 (a fraction),
//!               "readout": ReadoutRecord | null,          // level 2 (qcreep.study-cell/1's)
//!               "log": { "epochs": usize, "train_loss": f64, "train_acc": f64,
//!                        "test_loss": f64, "test_acc": f64 } | null,       // the log's last epoch
//!               "temperature": { "train_images": usize, "scale": f64, "bias": [f64],
//!                                "train_loss_before": f64, "train_loss_after": f64,
//!                                "test_loss_after": f64, "test_acc_after": f64,
//!                                "floor_after": f64 } } ] }   // --temperature, level 2 only
//! ```
//!
//! # `--temperature`: the readout-scale control
//! At level 2 the readout masses of the training split (or a class-balanced sample of it) are
//! refitted with a free output scale and biases (`qcreep_train::temperature`: `z = s·p + b`,
//! convex, Newton), then the test split is scored with the fitted `(s, b)`; `floor_after` is the
//! mean over the test labels of the floor of a normalised state under the new readout,
//! `log(1 + Σ_{j≠y} e^{b_j − b_y − s})`.
use crate::StudyError;
use qcreep_reports::study::ReadoutRecord;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Schema tag of [`CheckpointsReport`].
pub const CHECKPOINTS_SCHEMA: &str = "qcreep.checkpoints/1";

/// One checkpoint file as named by the authors.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Named {
    /// The file.
    pub path: PathBuf,
    /// qcreep's dataset name.
    pub dataset: &'static str,
    /// Replacement level.
    pub level: u8,
    /// Repetition.
    pub rep: usize,
}

/// The dataset, level and repetition in an authors' file name, `None` for another name.
pub fn parse_name(name: &str) -> Option<(&'static str, u8, usize)> {
    let stem = name.strip_suffix(".eqx")?;
    let (head, rep) = stem.rsplit_once("_rep_")?;
    let (head, level) = head.rsplit_once("_replacement_lvl_")?;
    let dataset = match head.rsplit_once('_')?.1 {
        "MNIST" => "mnist",
        "FashionMNIST" => "fashion-mnist",
        "CIFAR10" => "cifar10",
        _ => return None,
    };
    Some((dataset, level.parse().ok().filter(|l| *l <= 2)?, rep.parse().ok()?))
}

/// The authors' checkpoints in `dir`, sorted by dataset, level, repetition and name; an error
/// names a `.eqx` whose name does not parse.
pub fn find(dir: &Path) -> Result<Vec<Named>, StudyError> {
    let io = |e| StudyError::Io { path: dir.display().to_string(), source: e };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()).filter(|n| n.ends_with(".eqx")) else { continue };
        let (dataset, level, rep) = parse_name(name).ok_or_else(|| StudyError::Format {
            path: path.display().to_string(),
            what: "expected the authors' name <date>_<time>_<MNIST|FashionMNIST|CIFAR10>_replacement_lvl_<0-2>_rep_<r>.eqx".into(),
        })?;
        out.push(Named { path, dataset, level, rep });
    }
    if out.is_empty() {
        return Err(StudyError::Config { what: format!("{}: no .eqx checkpoint", dir.display()) });
    }
    out.sort_by(|a, b| (a.dataset, a.level, a.rep, &a.path).cmp(&(b.dataset, b.level, b.rep, &b.path)));
    Ok(out)
}

/// The last epoch of an authors' log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogFinal {
    /// Epochs logged.
    pub epochs: usize,
    /// Mean training loss of the last epoch.
    pub train_loss: f64,
    /// Training accuracy of the last epoch (a fraction).
    pub train_acc: f64,
    /// Test loss after the last epoch.
    pub test_loss: f64,
    /// Test accuracy after the last epoch (a fraction).
    pub test_acc: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AuthorsLog {
    train_loss: Vec<f64>,
    train_acc: Vec<f64>,
    test_loss: Vec<f64>,
    test_acc: Vec<f64>,
}

/// The last epoch of the log `path` (the JAX side's keys); an error for a malformed log, a
/// missing one is `None`.
pub fn read_log(path: &Path) -> Result<Option<LogFinal>, StudyError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(StudyError::Io { path: path.display().to_string(), source: e }),
    };
    let bad = |what: String| StudyError::Format { path: path.display().to_string(), what };
    let log: AuthorsLog = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let n = log.test_acc.len();
    if n == 0 || [log.train_loss.len(), log.train_acc.len(), log.test_loss.len()].iter().any(|&m| m != n) {
        return Err(bad(format!("expected four per-epoch lists of one length, found {} / {} / {} / {n}", log.train_loss.len(), log.train_acc.len(), log.test_loss.len())));
    }
    // The JAX logs hold accuracies as fractions already.
    Ok(Some(LogFinal { epochs: n, train_loss: log.train_loss[n - 1], train_acc: log.train_acc[n - 1], test_loss: log.test_loss[n - 1], test_acc: log.test_acc[n - 1] }))
}

/// The readout-scale control of one level-2 checkpoint (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemperatureRow {
    /// Training images the scale and biases were fitted on.
    pub train_images: usize,
    /// The fitted output scale `s`.
    pub scale: f64,
    /// The fitted biases.
    pub bias: Vec<f64>,
    /// Mean training cross-entropy with the checkpoint's own readout (`s = 1`).
    pub train_loss_before: f64,
    /// ... and with the fitted one.
    pub train_loss_after: f64,
    /// Mean test cross-entropy with the fitted readout.
    pub test_loss_after: f64,
    /// Test accuracy with the fitted readout (a fraction).
    pub test_acc_after: f64,
    /// Mean over the test labels of the fitted readout's floor for a normalised state.
    pub floor_after: f64,
}

/// One scored checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointRow {
    /// The file name.
    pub file: String,
    /// SHA-256 of its bytes.
    pub sha256: String,
    /// The first file (by the sort of [`find`]) with the same bytes, where this one is a copy.
    pub duplicate_of: Option<String>,
    /// Dataset.
    pub dataset: String,
    /// Level.
    pub level: u8,
    /// Repetition.
    pub rep: usize,
    /// Test images scored.
    pub images: usize,
    /// Mean cross-entropy.
    pub loss: f64,
    /// Accuracy (a fraction).
    pub accuracy: f64,
    /// Level 2: the readout.
    pub readout: Option<ReadoutRecord>,
    /// `--temperature` at level 2: the readout-scale control.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature: Option<TemperatureRow>,
    /// The log's last epoch.
    pub log: Option<LogFinal>,
}

/// `qcreep study checkpoints --json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointsReport {
    /// [`CHECKPOINTS_SCHEMA`].
    pub schema: String,
    /// Git revision of the binary.
    pub revision: String,
    /// Device.
    pub device: String,
    /// Dtype.
    pub dtype: String,
    /// The folder read.
    pub folder: String,
    /// A class-balanced sample of this many test images instead of the whole split.
    pub limit: Option<usize>,
    /// One row a checkpoint, in [`find`]'s order.
    pub rows: Vec<CheckpointRow>,
}

/// Score the checkpoints of `dir` (see the module docs) on `device` in `precision`, the test
/// images from `data` (the dataset search path when `None`); `progress(done, total, file)` after
/// each file. `temperature`: run the readout-scale control at level 2, fitted on a class-balanced
/// sample of that many training images (`Some(None)`: all of them).
#[allow(clippy::too_many_arguments)]
pub fn score(dir: &Path, data: Option<&Path>, device: &qcreep_backends::DeviceName, precision: qcreep_backends::Precision, limit: Option<usize>, temperature: Option<Option<usize>>, progress: &mut dyn FnMut(usize, usize, &str)) -> Result<CheckpointsReport, StudyError> {
    let mut train_sets: std::collections::BTreeMap<&str, qcreep_data::datasets::Dataset> = Default::default();
    let files = find(dir)?;
    let dev = device.probe()?;
    let mut rows: Vec<CheckpointRow> = Vec::with_capacity(files.len());
    let mut sets: std::collections::BTreeMap<&str, qcreep_data::datasets::Dataset> = Default::default();
    for (i, f) in files.iter().enumerate() {
        let name = f.path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let sha256 = qcreep_data::fetch::sha256_file(&f.path)?;
        let log = read_log(&f.path.with_extension("json"))?;
        if let Some(first) = rows.iter().find(|r| r.sha256 == sha256) {
            let mut copy = first.clone();
            (copy.file, copy.duplicate_of, copy.rep, copy.log) = (name.clone(), Some(first.file.clone()), f.rep, log);
            rows.push(copy);
            progress(i + 1, files.len(), &name);
            continue;
        }
        let (level, sd) = qcreep_data::interop::read_eqx(&f.path)?;
        if level != f.level {
            return Err(StudyError::Format { path: f.path.display().to_string(), what: format!("named level {}, holds a level-{level} network", f.level) });
        }
        if !sets.contains_key(f.dataset) {
            sets.insert(f.dataset, qcreep_data::datasets::load(f.dataset, "test", data)?);
        }
        let ds = &sets[f.dataset];
        let c = qcreep_params::state::validate(level, &sd).map_err(|e| StudyError::Format { path: f.path.display().to_string(), what: e.to_string() })?;
        if c != ds.c {
            return Err(StudyError::Format { path: f.path.display().to_string(), what: format!("takes {c} channels, {} has {}", f.dataset, ds.c) });
        }
        let idx = qcreep_data::datasets::balanced_subset(&ds.labels, limit, qcreep_params::DEFAULT_SEED);
        let model = qcreep_backends::model::HybridNet::from_state(level, &sd, &dev, precision, &Default::default())?;
        let ev = qcreep_train::evaluate(&model, ds, &idx, 500, &dev, precision, &mut |_, _, _| {})?;
        let temp = match (temperature, &ev.readout) {
            (Some(train_limit), Some(r)) => {
                if !train_sets.contains_key(f.dataset) {
                    train_sets.insert(f.dataset, qcreep_data::datasets::load(f.dataset, "train", data)?);
                }
                let tr = &train_sets[f.dataset];
                let tidx = qcreep_data::datasets::balanced_subset(&tr.labels, train_limit, qcreep_params::DEFAULT_SEED);
                let masses = |set: &qcreep_data::datasets::Dataset, ix: &[usize]| qcreep_train::evaluate::readout_masses(&model, set, ix, 500, &dev, precision).ok_or_else(|| StudyError::Config { what: "a level-2 model without a readout".into() });
                let (pt, pe) = (masses(tr, &tidx)?, masses(ds, &idx)?);
                let (yt, ye): (Vec<usize>, Vec<usize>) = (tidx.iter().map(|&i| tr.labels[i] as usize).collect(), idx.iter().map(|&i| ds.labels[i] as usize).collect());
                let before = qcreep_train::temperature::score(&pt, &yt, 1.0, &r.bias).0;
                let fit = qcreep_train::temperature::fit(&pt, &yt, &r.bias);
                let (test_loss_after, test_acc_after) = qcreep_train::temperature::score(&pe, &ye, fit.scale, &fit.bias);
                let floor_after = ye.iter().map(|&y| qcreep_train::readout::ce_floor(&fit.bias, y, fit.scale)).sum::<f64>() / ye.len().max(1) as f64;
                Some(TemperatureRow { train_images: tidx.len(), scale: fit.scale, bias: fit.bias, train_loss_before: before, train_loss_after: fit.loss, test_loss_after, test_acc_after, floor_after })
            }
            _ => None,
        };
        rows.push(CheckpointRow { file: name.clone(), sha256, duplicate_of: None, dataset: f.dataset.into(), level, rep: f.rep, images: ev.n, loss: ev.loss, accuracy: ev.accuracy, readout: ev.readout, log, temperature: temp });
        progress(i + 1, files.len(), &name);
    }
    Ok(CheckpointsReport { schema: CHECKPOINTS_SCHEMA.into(), revision: qcreep_reports::revision(), device: device.as_str().into(), dtype: precision.name().into(), folder: dir.display().to_string(), limit, rows })
}

/// The report as markdown: one row a checkpoint (copies marked), then per dataset and level the
/// distinct runs' median and range of accuracy and loss.
pub fn markdown(r: &CheckpointsReport, command: &str) -> String {
    let mut s = String::new();
    let images = r.rows.first().map_or(0, |x| x.images);
    s += "# The authors' JAX checkpoints, scored\n\n";
    s += &format!(
        "`{command}` (revision `{}`, {} {}): every checkpoint of `{}` scored on {}, beside the last epoch of the log published with it. Copies (the same SHA-256) are listed and counted once. Loss is the mean cross-entropy; at level 2, `‖ψ‖²` is the states' mean squared norm, the floor is the least cross-entropy a state of that norm can reach with the head's biases (`qcreep_train::readout`), and the range is the mean over images of the logits' max − min. Accuracies in percent.\n\n",
        r.revision,
        r.device,
        r.dtype,
        r.folder,
        if r.limit.is_some() { format!("a class-balanced sample of {images} test images of its dataset") } else { format!("its dataset's whole test split ({images} images)") },
    );
    let distinct: Vec<&CheckpointRow> = r.rows.iter().filter(|x| x.duplicate_of.is_none()).collect();
    s += "## Summary (distinct runs)\n\n| dataset | level | runs | accuracy median [min, max] | loss median [min, max] | log's last test accuracy median | level 2: loss − floor median |\n|---|---|---:|---|---|---|---|\n";
    let mut keys: Vec<(&str, u8)> = distinct.iter().map(|x| (x.dataset.as_str(), x.level)).collect();
    keys.dedup();
    for (d, l) in keys {
        let g: Vec<&&CheckpointRow> = distinct.iter().filter(|x| x.dataset == d && x.level == l).collect();
        let med = |mut v: Vec<f64>| -> (f64, f64, f64) {
            v.sort_by(f64::total_cmp);
            let n = v.len();
            let m = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
            (m, v[0], v[n - 1])
        };
        let (am, alo, ahi) = med(g.iter().map(|x| 100.0 * x.accuracy).collect());
        let (lm, llo, lhi) = med(g.iter().map(|x| x.loss).collect());
        let logs: Vec<f64> = g.iter().filter_map(|x| x.log.as_ref().map(|l| 100.0 * l.test_acc)).collect();
        let log = if logs.is_empty() { "—".into() } else { format!("{:.2}%", med(logs).0) };
        let gaps: Vec<f64> = g.iter().filter_map(|x| x.readout.as_ref().map(|r| x.loss - r.ce_floor)).collect();
        let gap = if gaps.is_empty() { "—".into() } else { format!("{:.3}", med(gaps).0) };
        s += &format!("| {d} | {l} | {} | {am:.2}% [{alo:.2}, {ahi:.2}] | {lm:.4} [{llo:.4}, {lhi:.4}] | {log} | {gap} |\n", g.len());
    }
    s += "\n## Every checkpoint\n\n| file | dataset | level | rep | accuracy | loss | log: test acc | log: test loss | log: train acc | log: train loss | ‖ψ‖² mean | floor | loss − floor | logit range | copy of |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n";
    for x in &r.rows {
        let lg = |f: fn(&LogFinal) -> f64, pct: bool| x.log.as_ref().map_or("—".into(), |l| if pct { format!("{:.2}%", 100.0 * f(l)) } else { format!("{:.4}", f(l)) });
        let (psi, floor, gap, range) = match &x.readout {
            Some(r) => (format!("{:.4}", r.psi_norm_sq_mean), format!("{:.4}", r.ce_floor), format!("{:.4}", x.loss - r.ce_floor), format!("{:.3}", r.logit_range)),
            None => ("—".into(), "—".into(), "—".into(), "—".into()),
        };
        s += &format!(
            "| `{}` | {} | {} | {} | {:.2}% | {:.4} | {} | {} | {} | {} | {psi} | {floor} | {gap} | {range} | {} |\n",
            x.file,
            x.dataset,
            x.level,
            x.rep,
            100.0 * x.accuracy,
            x.loss,
            lg(|l| l.test_acc, true),
            lg(|l| l.test_loss, false),
            lg(|l| l.train_acc, true),
            lg(|l| l.train_loss, false),
            x.duplicate_of.as_deref().map_or("".into(), |d| format!("`{d}`")),
        );
    }
    let with: Vec<&&CheckpointRow> = distinct.iter().filter(|x| x.temperature.is_some()).collect();
    if !with.is_empty() {
        s += "\n## The readout-scale control (level 2, distinct runs)\n\nEach checkpoint's readout masses refitted with a free output scale `s` and biases, `z = s·p + b`, on the training images (`qcreep_train::temperature`: convex, Newton), then scored on the test split. The state stays normalised; the floor of a normalised state becomes `log(1 + Σ_{j≠y} e^{b_j − b_y − s})`. The features are the checkpoint's: this is the loss the readout's scale alone reaches, not a network trained with it.\n\n| file | dataset | train images | test loss (own readout) | floor (own) | scale s | train loss before → after | test loss after | floor after | test accuracy own → after |\n|---|---|---:|---:|---:|---:|---|---:|---:|---|\n";
        for x in with {
            let t = x.temperature.as_ref().expect("filtered");
            let floor = x.readout.as_ref().map_or("—".into(), |r| format!("{:.4}", r.ce_floor));
            s += &format!("| `{}` | {} | {} | {:.4} | {floor} | {:.2} | {:.4} → {:.4} | {:.4} | {:.4} | {:.2}% → {:.2}% |\n", x.file, x.dataset, t.train_images, x.loss, t.scale, t.train_loss_before, t.train_loss_after, t.test_loss_after, t.floor_after, 100.0 * x.accuracy, 100.0 * t.test_acc_after);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_authors_names_parse_and_others_do_not() {
        assert_eq!(parse_name("20240429_115120_FashionMNIST_replacement_lvl_2_rep_3.eqx"), Some(("fashion-mnist", 2, 3)));
        assert_eq!(parse_name("20240430_020111_CIFAR10_replacement_lvl_0_rep_0.eqx"), Some(("cifar10", 0, 0)));
        assert_eq!(parse_name("20240430_065806_MNIST_replacement_lvl_1_rep_4.eqx"), Some(("mnist", 1, 4)));
        for bad in ["x.eqx", "20240430_065806_MNIST_replacement_lvl_3_rep_4.eqx", "20240430_065806_SVHN_replacement_lvl_1_rep_4.eqx", "20240430_065806_MNIST_replacement_lvl_1_rep_4.json"] {
            assert_eq!(parse_name(bad), None, "{bad}");
        }
    }
}
