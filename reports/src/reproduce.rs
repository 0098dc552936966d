//! Do qcreep's anchors reproduce the authors' own runs?
//!
//! An effect measured from the anchors says something about the authors' code only if the
//! anchors behave like it. For every (dataset, level, anchor, epoch, metric) where the other side
//! exists, this compares the anchor's seeds with
//!
//! 1. the authors' per-epoch logs (`fixtures/authors-torch/`, `authors-jax/`; the torch anchor
//!    with the PyTorch logs, the jax anchor with the JAX logs): **Welch's** interval of the
//!    difference of means (unequal variances, Welch–Satterthwaite degrees of freedom, rounded
//!    down so the interval errs wide);
//! 2. the paper's tables where no log exists: after the first epoch
//!    `tab:res-avg-{torch,jax}-first-iter`, which print a mean of 5 repetitions and no spread; at
//!    the protocol's last epoch `tab:res-avg*` with `tab:res-std*` (mean and std of 5 runs):
//!    Welch again.
//!
//! Where their side has no spread (a table of means, or a single logged run) the interval takes
//! their run-to-run spread to be ours: `ours − theirs ± t(n − 1) · s · √(1/n + 1/m)` with `m`
//! their runs ([`equal_spread`]). An interval of our mean around their value alone would ignore
//! that their value is itself a mean of `m` noisy runs (or one run) and err narrow.
//!
//! Only a study on the full training and test sets is compared (the authors' numbers are on
//! the full sets; a subsample answers another question), and only at epochs both sides have.
//!
//! Every interval is widened by [`ROUNDING`] (float32 values on both sides).
//!
//! Verdict per row: **reproduced** when the 95% interval of `ours − theirs` contains 0, **not
//! reproduced** when it excludes 0, **no interval** when a side has fewer than 2 runs and no
//! spread. The summary verdict of a (dataset, level, anchor, epoch) is on the two test metrics
//! (accuracy and loss): reproduced when both are.
use crate::paper::PaperTables;
use crate::stats::{equal_spread, mean_std, welch};
pub use crate::study::{Comparison, Side};
use crate::study::{AuthorLog, StudyReport, values_at};

/// Every interval is widened by this relative amount on each side: the authors' logs (and our
/// cells' float32 metrics) hold float32 values, so an accuracy of exactly 10% on both sides
/// (chance) differs by ~1e-9 after conversion and must still read as the same number.
pub const ROUNDING: f64 = 1e-6;

/// `ci` widened by [`ROUNDING`] of the larger of the two means on each side.
pub fn widen((lo, hi): (f64, f64), a: f64, b: f64) -> (f64, f64) {
    let slack = ROUNDING * a.abs().max(b.abs());
    (lo - slack, hi + slack)
}

/// The metrics compared, in report order.
pub const METRICS: [&str; 4] = ["test_acc", "test_loss", "train_acc", "train_loss"];

fn verdict(ci: Option<(f64, f64)>) -> String {
    match ci {
        Some((lo, hi)) if lo <= 0.0 && hi >= 0.0 => "reproduced".into(),
        Some(_) => "not reproduced".into(),
        None => "no interval".into(),
    }
}

/// Whether the study ran on the full training and test sets.
pub fn full_data(r: &StudyReport) -> bool {
    r.design.get("limit_train").is_none_or(|v| v.is_null()) && r.design.get("limit_test").is_none_or(|v| v.is_null())
}

/// Every comparison of the anchors with the authors (module docs); empty for a subsampled study.
pub fn compare(r: &StudyReport, logs: &[AuthorLog], paper: &PaperTables) -> Vec<Comparison> {
    let mut out = Vec::new();
    if !full_data(r) {
        return out;
    }
    for g in r.groups.iter().filter(|g| g.factor.is_none()) {
        let fw = if g.anchor == "torch" { "pytorch" } else { "jax" };
        let last_epoch = if g.anchor == "torch" { 50 } else { 100 };
        let log = logs.iter().find(|l| l.framework == fw && l.dataset == g.dataset && l.level == g.level);
        let epochs = g.metrics.get("test_acc").map_or(0, |s| s.mean.len());
        for epoch in 1..=epochs {
            for m in METRICS {
                let v = values_at(&r.cells, &g.dataset, g.level, &g.variant, m, &epoch.to_string());
                if v.is_empty() {
                    continue;
                }
                let (om, os) = mean_std(&v);
                let our_side = Side { source: "qcreep".into(), n: v.len(), mean: om, std: Some(os) };
                let from_log = log.and_then(|l| l.per_run.get(m)).map(|runs| runs.iter().filter_map(|r| r.get(epoch - 1).copied()).collect::<Vec<f64>>()).filter(|x| !x.is_empty());
                let (theirs, ci, method) = if let Some(x) = from_log {
                    let (tm, ts) = mean_std(&x);
                    let theirs = Side { source: format!("authors' {fw} logs"), n: x.len(), mean: tm, std: (x.len() > 1).then_some(ts) };
                    match welch((om, os, v.len()), (tm, ts, x.len())) {
                        Some((ci, df)) => (theirs, Some(ci), format!("Welch (df {df})")),
                        None => match equal_spread((om, os, v.len()), tm, x.len()) {
                            Some((ci, df)) => (theirs, Some(ci), format!("t (df {df}), their spread taken as ours: a single run of theirs")),
                            None => (theirs, None, "one run on each side".into()),
                        },
                    }
                } else if let Some((label, tv, std)) = paper_value(paper, &g.dataset, g.level, &g.anchor, m, epoch, last_epoch) {
                    match std {
                        Some((sd, std_label)) => {
                            let theirs = Side { source: format!("{label} and {std_label}"), n: 5, mean: tv, std: Some(sd) };
                            let w = welch((om, os, v.len()), (tv, sd, 5));
                            (theirs, w.map(|x| x.0), w.map_or("—".into(), |x| format!("Welch (df {})", x.1)))
                        }
                        None => {
                            let theirs = Side { source: label, n: 5, mean: tv, std: None };
                            let o = equal_spread((om, os, v.len()), tv, 5);
                            (theirs, o.map(|x| x.0), o.map_or("—".into(), |x| format!("t (df {}), their spread taken as ours: the table prints a mean of 5 runs", x.1)))
                        }
                    }
                } else {
                    continue;
                };
                let ci = ci.map(|ci| widen(ci, om, theirs.mean));
                out.push(Comparison { dataset: g.dataset.clone(), level: g.level, anchor: g.anchor.clone(), epoch, metric: m.into(), diff: om - theirs.mean, ours: our_side, theirs, verdict: verdict(ci), ci, method });
            }
        }
    }
    out
}

/// The paper's table for this anchor and epoch: its label, its value, and the std table's value
/// and label when it has one.
fn paper_value(paper: &PaperTables, ds: &str, level: u8, anchor: &str, metric: &str, epoch: usize, last_epoch: usize) -> Option<(String, f64, Option<(f64, String)>)> {
    let suffix = if anchor == "torch" { "" } else { "-jax" };
    if epoch == 1 {
        let label = format!("tab:res-avg-{anchor}-first-iter");
        let v = t_value(paper, &label, ds, level, metric)?;
        return Some((label, v, None));
    }
    if epoch == last_epoch {
        let (label, std_label) = (format!("tab:res-avg{suffix}"), format!("tab:res-std{suffix}"));
        let v = t_value(paper, &label, ds, level, metric)?;
        let sd = t_value(paper, &std_label, ds, level, metric)?;
        return Some((label, v, Some((sd, std_label))));
    }
    None
}

/// A value of a paper table in qcreep's units (fractions for accuracies).
fn t_value(paper: &PaperTables, label: &str, ds: &str, level: u8, metric: &str) -> Option<f64> {
    let t = paper.tables.iter().find(|t| t.label == label)?;
    let row = t.rows.iter().find(|r| r.dataset == crate::study::paper_dataset(ds) && crate::study::metric_key(&r.metric) == Some(metric))?;
    let i = row.levels.iter().position(|&l| l == level)?;
    Some(row.values[i] * t.scale / if row.percent { 100.0 } else { 1.0 })
}

/// The summary verdict of one (dataset, level, anchor, epoch) on its test metrics (module docs).
pub fn summary_verdict(cs: &[&Comparison]) -> &'static str {
    let test: Vec<&&Comparison> = cs.iter().filter(|c| c.metric.starts_with("test_")).collect();
    if test.is_empty() || test.iter().any(|c| c.verdict == "no interval") {
        "no interval"
    } else if test.iter().all(|c| c.verdict == "reproduced") {
        "reproduced"
    } else {
        "not reproduced"
    }
}

/// A (dataset, level, anchor, epoch) row of the comparison.
type RowKey = (String, u8, String, usize);

/// The comparisons by row, rows in the order first seen.
fn rows(cs: &[Comparison]) -> Vec<(RowKey, Vec<&Comparison>)> {
    crate::first_seen(cs, |c| (c.dataset.clone(), c.level, c.anchor.clone(), c.epoch))
        .into_iter()
        .map(|k| {
            let here = cs.iter().filter(|c| c.dataset == k.0 && c.level == k.1 && c.anchor == k.2 && c.epoch == k.3).collect();
            (k, here)
        })
        .collect()
}

/// One sentence on the whole comparison: in how many (dataset, level, anchor, epoch) rows the
/// anchors reproduce the authors, and which rows do not (`None` when nothing was compared).
pub fn summary(cs: &[Comparison]) -> Option<String> {
    let verdicts: Vec<(RowKey, &str)> = rows(cs).into_iter().map(|(k, here)| (k, summary_verdict(&here))).collect();
    if verdicts.is_empty() {
        return None;
    }
    let ok = verdicts.iter().filter(|v| v.1 == "reproduced").count();
    let not: Vec<String> = verdicts
        .iter()
        .filter(|v| v.1 == "not reproduced")
        .map(|((ds, l, a, e), _)| {
            let acc = cs.iter().find(|c| &c.dataset == ds && c.level == *l && &c.anchor == a && c.epoch == *e && c.metric == "test_acc");
            let d = acc.map(|c| format!(": test accuracy {:+.2} pt{}", 100.0 * c.diff, c.ci.map(|(lo, hi)| format!(" [{:+.2}, {:+.2}]", 100.0 * lo, 100.0 * hi)).unwrap_or_default())).unwrap_or_default();
            format!("{ds} level {l} {a} anchor, epoch {e}{d}")
        })
        .collect();
    let mut s = format!("The anchors reproduce the authors' runs (test accuracy and test loss, 95% intervals of ours − theirs containing 0) in {ok} of {} dataset × level × anchor × epoch rows", verdicts.len());
    if !not.is_empty() {
        s.push_str(&format!("; not in {}: {}", not.len(), not.join("; ")));
    }
    let none = verdicts.iter().filter(|v| v.1 == "no interval").count();
    if none > 0 {
        s.push_str(&format!("; {none} without an interval"));
    }
    s.push('.');
    Some(s)
}

/// The markdown section: a summary table per epoch and the full comparison.
pub fn markdown(cs: &[Comparison], r: &StudyReport) -> String {
    let mut s = String::from("## Do the anchors reproduce the authors' runs?\n\n");
    if !full_data(r) {
        s.push_str("Not compared: this study trains and tests on class-balanced samples, and the authors' numbers are on the full datasets, so a difference would measure the sample size. The `first-epoch` and `horizon` presets run on full data.\n\n");
        return s;
    }
    if cs.is_empty() {
        s.push_str("No anchor cell has an authors' log or a paper table at the same dataset, level and epoch.\n\n");
        return s;
    }
    s.push_str("Each anchor's seeds against the authors' runs of the same framework at the same epoch: the authors' per-epoch logs where they exist (Welch's 95% interval of the difference of means, Welch–Satterthwaite df rounded down), else the paper's first-epoch table (a mean of 5 runs without spread). Where their side has no spread (the table, or a single logged run) their run-to-run spread is taken to be ours: ours − theirs ± t·s·√(1/n + 1/m). **reproduced**: the 95% interval of ours − theirs contains 0 for both test accuracy and test loss. Accuracies in %, differences in points.\n\n");
    if let Some(line) = summary(cs) {
        s.push_str(&format!("{line}\n\n"));
    }
    s.push_str("| dataset | level | anchor | epoch | test acc: ours | theirs | ours − theirs [95%] | test loss: ours | theirs | ours − theirs [95%] | against | verdict |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let fmt_side = |x: &Side, pct: bool| {
        let k = if pct { 100.0 } else { 1.0 };
        let d = if pct { 2 } else { 4 };
        match x.std {
            Some(sd) => format!("{:.d$} ± {:.d$} (n {})", k * x.mean, k * sd, x.n),
            None => format!("{:.d$} (n {}, no spread)", k * x.mean, x.n),
        }
    };
    let fmt_diff = |c: &Comparison, pct: bool| {
        let k = if pct { 100.0 } else { 1.0 };
        let d = if pct { 2 } else { 4 };
        let body = match c.ci {
            Some((lo, hi)) => format!("{:+.d$} [{:+.d$}, {:+.d$}]", k * c.diff, k * lo, k * hi),
            None => format!("{:+.d$} (no interval)", k * c.diff),
        };
        if c.verdict == "not reproduced" { format!("**{body}**") } else { body }
    };
    for ((ds, level, anchor, epoch), here) in rows(cs) {
        let get = |m: &str| here.iter().find(|c| c.metric == m);
        let (Some(a), Some(l)) = (get("test_acc"), get("test_loss")) else { continue };
        s.push_str(&format!(
            "| {ds} | {level} | {anchor} | {epoch} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            fmt_side(&a.ours, true),
            fmt_side(&a.theirs, true),
            fmt_diff(a, true),
            fmt_side(&l.ours, false),
            fmt_side(&l.theirs, false),
            fmt_diff(l, false),
            a.theirs.source,
            summary_verdict(&here)
        ));
    }
    s.push_str("\nTrain metrics (the mean over the epoch's batches, before or after each update as the anchor's framework logs them):\n\n| dataset | level | anchor | epoch | metric | ours | theirs | ours − theirs [95%] | method | verdict |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cs.iter().filter(|c| c.metric.starts_with("train_")) {
        let pct = c.metric.ends_with("acc");
        s.push_str(&format!("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", c.dataset, c.level, c.anchor, c.epoch, c.metric, fmt_side(&c.ours, pct), fmt_side(&c.theirs, pct), fmt_diff(c, pct), c.method, c.verdict));
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welch_matches_a_hand_computation() {
        // a: mean 1, s 1, n 5; b: mean 0, s 2, n 5. v1 = 0.2, v2 = 0.8, se = 1;
        // df = 1 / (0.04/4 + 0.64/4) = 5.88 -> 5; t(5) = 2.571.
        let ((lo, hi), df) = welch((1.0, 1.0, 5), (0.0, 2.0, 5)).unwrap();
        assert_eq!(df, 5);
        assert!((lo - (1.0 - 2.571)).abs() < 1e-12 && (hi - (1.0 + 2.571)).abs() < 1e-12, "[{lo}, {hi}]");
        assert!(welch((1.0, 1.0, 1), (0.0, 1.0, 5)).is_none());
        // Equal variances and sizes: df = 2n − 2 exactly.
        assert_eq!(welch((0.0, 1.0, 5), (0.0, 1.0, 5)).unwrap().1, 8);
    }

    fn cmp(level: u8, metric: &str, ci: (f64, f64)) -> Comparison {
        let side = Side { source: "x".into(), n: 5, mean: 0.5, std: Some(0.1) };
        Comparison { dataset: "cifar10".into(), level, anchor: "jax".into(), epoch: 1, metric: metric.into(), ours: side.clone(), theirs: side, diff: (ci.0 + ci.1) / 2.0, ci: Some(ci), method: "Welch".into(), verdict: verdict(Some(ci)) }
    }

    #[test]
    fn summary_names_the_rows_that_do_not_reproduce() {
        let cs = vec![cmp(0, "test_acc", (-0.1, 0.1)), cmp(0, "test_loss", (-0.1, 0.1)), cmp(1, "test_acc", (-0.12, -0.02)), cmp(1, "test_loss", (-0.1, 0.1)), cmp(1, "train_acc", (0.1, 0.2))];
        let s = summary(&cs).unwrap();
        assert!(s.contains("in 1 of 2 dataset × level × anchor × epoch rows; not in 1: cifar10 level 1 jax anchor, epoch 1: test accuracy -7.00 pt [-12.00, -2.00]"), "{s}");
        // A train metric alone does not decide a row.
        assert_eq!(summary_verdict(&cs.iter().filter(|c| c.level == 0).chain(std::iter::once(&cs[4])).collect::<Vec<_>>()), "reproduced");
        assert!(summary(&[]).is_none());
    }

    #[test]
    fn chance_on_both_sides_is_the_same_number() {
        // 10% from our cells against 10% stored as float32 by the authors, both without spread.
        let theirs = 0.1f32 as f64;
        let ((lo, hi), _) = equal_spread((0.1, 0.0, 2), theirs, 1).unwrap();
        assert_eq!(verdict(Some((lo, hi))), "not reproduced", "the bare interval is a point off zero");
        assert_eq!(verdict(Some(widen((lo, hi), 0.1, theirs))), "reproduced");
        // A real difference is not hidden by the slack.
        assert_eq!(verdict(Some(widen((0.001, 0.002), 0.1, 0.1))), "not reproduced");
    }

    #[test]
    fn verdicts() {
        assert_eq!(verdict(Some((-1.0, 1.0))), "reproduced");
        assert_eq!(verdict(Some((0.1, 1.0))), "not reproduced");
        assert_eq!(verdict(Some((-1.0, -0.1))), "not reproduced");
        assert_eq!(verdict(None), "no interval");
        // s = 1, n = 5, m = 5: half-width t(4)·√0.4 = 2.776·0.6325.
        let ((lo, hi), df) = equal_spread((2.0, 1.0, 5), 2.0, 5).unwrap();
        assert_eq!(df, 4);
        assert!((hi - 2.776 * 0.4f64.sqrt()).abs() < 1e-12 && (hi + lo).abs() < 1e-12, "[{lo}, {hi}]");
        // A single run of theirs: √(1/5 + 1).
        let ((_, hi), _) = equal_spread((0.0, 1.0, 5), 0.0, 1).unwrap();
        assert!((hi - 2.776 * 1.2f64.sqrt()).abs() < 1e-12);
    }
}
