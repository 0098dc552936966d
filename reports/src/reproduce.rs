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
//! Where their side has no spread (a table of means, or a single logged run) the test takes
//! their run-to-run spread to be ours: `se = s · √(1/n + 1/m)` with `m` their runs
//! ([`equal_spread`]). A test of our mean around their value alone would ignore that their value
//! is itself a mean of `m` noisy runs (or one run) and err narrow.
//!
//! Only a study on the full training and test sets is compared (the authors' numbers are on
//! the full sets; a subsample answers another question), and only after the first and the last
//! epoch of the anchor's cells, where both sides have that epoch.
//! The authors' logs are counted once per distinct content ([`crate::study::author_logs`]
//! drops byte-identical copies: their Fashion-MNIST level-2 JAX repetitions 3 and 4).
//!
//! A difference within [`ROUNDING`] of zero (float32 values on both sides) is taken as zero.
//!
//! **Verdicts** ([`crate::stats::verdict`]): the test-metric rows of the report (every dataset,
//! level, anchor and epoch compared) are one family, the train-metric rows another; Holm adjusts
//! each family's two-sided p-values and, separately, its equivalence p-values against the metric's margin
//! (accuracy ±1 point, loss ±10% of the authors' mean). A row is **reproduced** when the
//! adjusted equivalence p is ≤ 0.025 (alone: the 95% interval inside the margin), **differs**
//! when the adjusted two-sided p is ≤ 0.05, and **inconclusive** otherwise; **no test** when a
//! side has fewer than 2 runs and no spread. A (dataset, level, anchor, epoch) is reproduced
//! when both test metrics are, differs when either differs, and is inconclusive otherwise.
use crate::paper::PaperTables;
use crate::stats::verdict::{Verdict, decide, fmt_p, reproduction_margin};
use crate::stats::{TTest, equal_spread, mean_std, welch};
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

/// Whether the study ran on the full training and test sets.
pub fn full_data(r: &StudyReport) -> bool {
    r.design.get("limit_train").is_none_or(|v| v.is_null()) && r.design.get("limit_test").is_none_or(|v| v.is_null())
}

/// Every comparison of the anchors with the authors (module docs), decided as one family;
/// empty for a subsampled study.
pub fn compare(r: &StudyReport, logs: &[AuthorLog], paper: &PaperTables) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut family: Vec<(Option<TTest>, f64)> = Vec::new();
    if !full_data(r) {
        return out;
    }
    for g in r.groups.iter().filter(|g| g.factor.is_none()) {
        let fw = if g.anchor == "torch" { "pytorch" } else { "jax" };
        let last_epoch = if g.anchor == "torch" { 50 } else { 100 };
        let log = logs.iter().find(|l| l.framework == fw && l.dataset == g.dataset && l.level == g.level);
        let epochs = g.metrics.get("test_acc").map_or(0, |s| s.mean.len());
        // The first and the last epoch: what the paper's two kinds of table report (a comparison at
        // every epoch of a 100-epoch run would be 100 correlated tests of one question).
        let mut at: Vec<usize> = vec![1, epochs];
        at.dedup();
        for epoch in at.into_iter().filter(|&e| e >= 1) {
            for m in METRICS {
                let v = values_at(&r.cells, &g.dataset, g.level, &g.variant, m, &epoch.to_string());
                if v.is_empty() {
                    continue;
                }
                let (om, os) = mean_std(&v);
                let ours = (om, os, v.len());
                let our_side = Side { source: "qcreep".into(), n: v.len(), mean: om, std: Some(os) };
                let from_log = log.and_then(|l| l.per_run.get(m)).map(|runs| runs.iter().filter_map(|r| r.get(epoch - 1).copied()).collect::<Vec<f64>>()).filter(|x| !x.is_empty());
                let (theirs, test) = if let Some(x) = from_log {
                    let (tm, ts) = mean_std(&x);
                    let theirs = Side { source: format!("authors' {fw} logs"), n: x.len(), mean: tm, std: (x.len() > 1).then_some(ts) };
                    // One run of ours against several of theirs: their spread taken as ours, the
                    // same t as below with the sides swapped (a prediction interval for one run).
                    let one_of_ours = || (v.len() == 1).then(|| equal_spread((tm, ts, x.len()), om, 1)).flatten().map(|t| TTest { estimate: -t.estimate, ..t });
                    (theirs, welch(ours, (tm, ts, x.len())).or_else(|| equal_spread(ours, tm, x.len())).or_else(one_of_ours))
                } else if let Some((label, tv, std)) = paper_value(paper, &g.dataset, g.level, &g.anchor, m, epoch, last_epoch) {
                    match std {
                        Some((sd, std_label)) => (Side { source: format!("{label} and {std_label}"), n: 5, mean: tv, std: Some(sd) }, welch(ours, (tv, sd, 5))),
                        None => (Side { source: label, n: 5, mean: tv, std: None }, equal_spread(ours, tv, 5)),
                    }
                } else {
                    continue;
                };
                let test = test.map(|mut t| {
                    if t.estimate.abs() <= ROUNDING * om.abs().max(theirs.mean.abs()) {
                        t.estimate = 0.0;
                    }
                    t
                });
                let method = match test {
                    Some(t) if t.method == crate::stats::Method::Welch => format!("Welch (df {:.1})", t.df),
                    Some(t) if v.len() == 1 => format!("t (df {:.0}), one run of ours, their spread taken as its", t.df),
                    Some(t) => format!("t (df {:.0}), their spread taken as ours: {}", t.df, if theirs.std.is_none() && theirs.source.starts_with("tab:") { "the table prints a mean of 5 runs" } else { "a single run of theirs" }),
                    None => "one run on each side".into(),
                };
                let margin = reproduction_margin(m).absolute(theirs.mean);
                family.push((test, margin));
                out.push(Comparison {
                    dataset: g.dataset.clone(),
                    level: g.level,
                    anchor: g.anchor.clone(),
                    epoch,
                    metric: m.into(),
                    diff: om - theirs.mean,
                    ours: our_side,
                    theirs,
                    ci: test.map(|t| t.interval(0.95)),
                    method,
                    margin: Some(margin),
                    decision: None,
                    verdict: String::new(),
                });
            }
        }
    }
    // Two families, as for the effects: the test metrics (what a row's verdict rests on) and the
    // train metrics (reported beside them).
    for test in [true, false] {
        let idx: Vec<usize> = (0..out.len()).filter(|&i| out[i].metric.starts_with("test_") == test).collect();
        let decided = decide(&idx.iter().map(|&i| family[i]).collect::<Vec<_>>());
        for (&i, d) in idx.iter().zip(decided) {
            out[i].verdict = d.map_or(Verdict::Untested, |d| d.verdict).reproduction().into();
            out[i].decision = d;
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
    if test.is_empty() || test.iter().any(|c| c.verdict == "no test") {
        "no test"
    } else if test.iter().all(|c| c.verdict == "reproduced") {
        "reproduced"
    } else if test.iter().any(|c| c.verdict == "differs") {
        "differs"
    } else {
        "inconclusive"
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

/// One paragraph on the whole comparison: of the (dataset, level, anchor, epoch) rows, how many
/// reproduce the authors' runs, which differ and how many are inconclusive, then the same count
/// for the train metrics (`None` when nothing was compared).
pub fn summary(cs: &[Comparison]) -> Option<String> {
    let verdicts: Vec<(RowKey, &str)> = rows(cs).into_iter().map(|(k, here)| (k, summary_verdict(&here))).collect();
    if verdicts.is_empty() {
        return None;
    }
    let count = |v: &str| verdicts.iter().filter(|x| x.1 == v).count();
    let differ: Vec<String> = verdicts
        .iter()
        .filter(|v| v.1 == "differs")
        .map(|((ds, l, a, e), _)| {
            let what: Vec<String> = cs
                .iter()
                .filter(|c| &c.dataset == ds && c.level == *l && &c.anchor == a && c.epoch == *e && c.metric.starts_with("test_") && c.verdict == "differs")
                .map(|c| {
                    let pct = c.metric.ends_with("acc");
                    let k = if pct { 100.0 } else { 1.0 };
                    let unit = if pct { " pt" } else { "" };
                    format!("{} {:+.3}{unit}{}", c.metric.replace('_', " "), k * c.diff, c.ci.map(|(lo, hi)| format!(" [{:+.3}, {:+.3}]", k * lo, k * hi)).unwrap_or_default())
                })
                .collect();
            format!("{ds} level {l} {a} anchor, epoch {e} ({})", what.join(", "))
        })
        .collect();
    let tests = cs.iter().filter(|c| c.decision.is_some() && c.metric.starts_with("test_")).count();
    let mut s = format!(
        "Of {} dataset × level × anchor × epoch rows, the anchors **reproduce** the authors' runs (test accuracy within ±1 point and test loss within ±10% of theirs, by equivalence tests Holm-adjusted over the report's {tests} test-metric tests) in {}, **differ** in {}, and are **inconclusive** in {}",
        verdicts.len(),
        count("reproduced"),
        count("differs"),
        count("inconclusive")
    );
    if count("no test") > 0 {
        s.push_str(&format!(" ({} without a test)", count("no test")));
    }
    s.push('.');
    if !differ.is_empty() {
        s.push_str(&format!(" Differing: {}.", differ.join("; ")));
    }
    let train: Vec<&Comparison> = cs.iter().filter(|c| c.metric.starts_with("train_")).collect();
    if !train.is_empty() {
        let n = |v: &str| train.iter().filter(|c| c.verdict == v).count();
        s.push_str(&format!(" Train metrics (loss and accuracy, {} rows): {} reproduced, {} differ, {} inconclusive.", train.len(), n("reproduced"), n("differs"), n("inconclusive")));
    }
    Some(s)
}

/// The markdown section: the summary, a table of the test metrics per row, and every test.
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
    s.push_str("Each anchor's seeds against the authors' runs of the same framework at the same epoch: their per-epoch logs where they exist (every distinct log; byte-identical copies counted once), by Welch's test of the difference of means (Welch–Satterthwaite df), else the paper's tables (a mean of 5 runs: their spread taken to be ours, `se = s·√(1/n + 1/m)`). **reproduced**: the difference lies within the margin (accuracy ±1 point: under half the smallest final PyTorch–JAX accuracy gap the paper reports; loss ±10% of theirs: their loss gaps are factors), by two one-sided tests, Holm-adjusted over every test-metric row below (the train metrics are a family of their own), each side at 0.025 (one test alone: its 95% interval inside the margin). **differs**: the Holm-adjusted two-sided p ≤ 0.05. **inconclusive**: neither; an interval that contains 0 is not a reproduction. Intervals are unadjusted 95%. Accuracies in %, differences in points.\n\n");
    if let Some(line) = summary(cs) {
        s.push_str(&format!("{line}\n\n"));
    }
    s.push_str("| dataset | level | anchor | epoch | test acc: ours | theirs | ours − theirs [95%] | test loss: ours | theirs | ours − theirs [95%] | against | verdict |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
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
    s.push_str("\nEvery test: the test metrics (one family) and the train metrics (another; the mean over the epoch's batches, before or after each update as the anchor's framework logs them); p is the two-sided p of no difference, p≈ the equivalence (TOST) p against the margin, each raw and Holm-adjusted:\n\n| dataset | level | anchor | epoch | metric | ours | theirs | ours − theirs [95%] | margin | p (raw / Holm) | p≈ (raw / Holm) | method | verdict |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cs {
        let pct = c.metric.ends_with("acc");
        let k = if pct { 100.0 } else { 1.0 };
        let (p, pe) = c.decision.map_or(("—".to_string(), "—".to_string()), |d| (format!("{} / {}", fmt_p(d.p), fmt_p(d.p_adj)), format!("{} / {}", fmt_p(d.p_equiv), fmt_p(d.p_equiv_adj))));
        let margin = c.margin.map_or("—".into(), |m| if pct { format!("±{:.2} pt", k * m) } else { format!("±{m:.4}") });
        s.push_str(&format!("| {} | {} | {} | {} | {} | {} | {} | {} | {margin} | {p} | {pe} | {} | {} |\n", c.dataset, c.level, c.anchor, c.epoch, c.metric, fmt_side(&c.ours, pct), fmt_side(&c.theirs, pct), fmt_diff(c, pct), c.method, c.verdict));
    }
    s.push('\n');
    s
}

fn fmt_side(x: &Side, pct: bool) -> String {
    let k = if pct { 100.0 } else { 1.0 };
    let d = if pct { 2 } else { 4 };
    match x.std {
        Some(sd) => format!("{:.d$} ± {:.d$} (n {})", k * x.mean, k * sd, x.n),
        None => format!("{:.d$} (n {}, no spread)", k * x.mean, x.n),
    }
}

fn fmt_diff(c: &Comparison, pct: bool) -> String {
    let k = if pct { 100.0 } else { 1.0 };
    let d = if pct { 2 } else { 4 };
    let body = match c.ci {
        Some((lo, hi)) => format!("{:+.d$} [{:+.d$}, {:+.d$}]", k * c.diff, k * lo, k * hi),
        None => format!("{:+.d$} (no interval)", k * c.diff),
    };
    if c.verdict == "differs" { format!("**{body}**") } else { body }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::verdict::Decision;

    fn cmp(level: u8, metric: &str, ci: (f64, f64), verdict: Verdict) -> Comparison {
        let side = Side { source: "x".into(), n: 5, mean: 0.5, std: Some(0.1) };
        let decision = Decision { p: 0.5, p_adj: 0.5, p_equiv: 0.5, p_equiv_adj: 0.5, margin: 0.01, verdict };
        Comparison { dataset: "cifar10".into(), level, anchor: "jax".into(), epoch: 1, metric: metric.into(), ours: side.clone(), theirs: side, diff: (ci.0 + ci.1) / 2.0, ci: Some(ci), method: "Welch".into(), margin: Some(0.01), decision: Some(decision), verdict: verdict.reproduction().into() }
    }

    #[test]
    fn summary_names_the_rows_that_differ() {
        use Verdict::*;
        let cs = vec![cmp(0, "test_acc", (-0.001, 0.001), Equivalent), cmp(0, "test_loss", (-0.1, 0.1), Equivalent), cmp(1, "test_acc", (-0.12, -0.02), Differs), cmp(1, "test_loss", (-0.1, 0.1), Inconclusive), cmp(1, "train_acc", (0.1, 0.2), Differs)];
        let s = summary(&cs).unwrap();
        assert!(s.contains("Of 2 dataset × level × anchor × epoch rows") && s.contains("in 1, **differ** in 1, and are **inconclusive** in 0"), "{s}");
        assert!(s.contains("cifar10 level 1 jax anchor, epoch 1 (test acc -7.000 pt [-12.000, -2.000])"), "{s}");
        assert!(s.contains("Train metrics (loss and accuracy, 1 rows): 0 reproduced, 1 differ"), "{s}");
        // A train metric alone does not decide a row; one inconclusive test metric makes it so.
        assert_eq!(summary_verdict(&cs.iter().filter(|c| c.level == 0).chain(std::iter::once(&cs[4])).collect::<Vec<_>>()), "reproduced");
        assert_eq!(summary_verdict(&[&cs[0], &cs[3]]), "inconclusive");
        assert!(summary(&[]).is_none());
    }

    /// One seed of ours against m = 3 of theirs: the two-sample t with their spread taken as ours,
    /// `(x − ȳ) / (s_y √(1 + 1/m))` on m − 1 df: the prediction interval of one new run.
    #[test]
    fn one_run_of_ours_is_judged_by_their_spread() {
        use crate::study::{DriftRecord, EpochRecord, InProgress};
        let epoch = |acc: f64| EpochRecord { epoch: 1, train_loss: 1.0, test_loss: 1.0, train_acc: acc, test_acc: acc, drift: DriftRecord::default(), readout: None, revision: None };
        let ours = InProgress { index: 0, id: "mnist/level0/torch/seed1".into(), dataset: "mnist".into(), level: 0, variant: "torch".into(), anchor: "torch".into(), factor: None, seed: 1, epochs_planned: 1, initial_drift: DriftRecord::default(), epochs: vec![epoch(0.90)] };
        let r = crate::study::build("one", serde_json::json!({}), &[ours.id.clone()], vec![ours.as_record()]);
        let theirs = [0.91, 0.92, 0.93];
        let per_run = ["test_acc", "train_acc"].iter().map(|m| (m.to_string(), theirs.iter().map(|&a| vec![a]).collect())).collect();
        let logs = vec![AuthorLog { framework: "pytorch".into(), dataset: "mnist".into(), level: 0, runs: 3, files: Vec::new(), duplicates: Vec::new(), per_run }];
        let cs = compare(&r, &logs, &PaperTables::bundled().unwrap());
        let c = cs.iter().find(|c| c.metric == "test_acc").expect("a test-accuracy row");
        assert!(c.method.contains("one run of ours"), "{}", c.method);
        // ȳ = 0.92, s_y = 0.01, se = 0.01·√(4/3), t(0.975, 2) = 4.302653.
        let half = 4.302652729911275 * 0.01 * (4.0f64 / 3.0).sqrt();
        let (lo, hi) = c.ci.expect("an interval");
        assert!((c.diff + 0.02).abs() < 1e-12 && (lo - (-0.02 - half)).abs() < 1e-9 && (hi - (-0.02 + half)).abs() < 1e-9, "{c:?}");
    }
}
