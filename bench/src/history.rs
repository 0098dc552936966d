//! The counted gate and the history's records: `qcreep bench gate` compares a run of
//! the counted suite ([`crate::counted`]) with the last committed record of each workload in the
//! history (`reports/perf/history.jsonl`, `qcreep_reports::perf`); `qcreep bench record` appends
//! this revision's counts with their wall times, and refuses a flagged slowdown unless a reason is
//! given (an intended slowdown is accepted by recording it, with the reason, in the same change).
use crate::BenchError;
use crate::counted::{CountsReport, Kind};
use qcreep_reports::perf::{PERF_SCHEMA, PerfRecord, change_pct, last_under, today};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// The gate's threshold in percent, for every workload whose identical runs repeat within a
/// quarter of it ([`threshold_for`]). Identical runs of the whole suite under the fixed
/// presentation (`qcreep bench count --repeat 3`, 2026-12-21, bench/README.md) repeated every count
/// within 0.003% except `step.level2` (0.099% over nine runs) and `train.level2` (0.22% over
/// four: [`spread_pct_of`], which gets 0.88%); 0.5% flags the ~2% extra pass of
/// `cli/tests/counted.rs` (measured +1.92%) nearly four times over.
pub const COUNT_THRESHOLD_PCT: f64 = 0.5;

/// The largest run-to-run spread of any workload's count over identical runs, in percent of the
/// count (max − min over min), of the in-process workloads: `step.level2`, whose autodiff graph
/// is the largest.
pub const MEASURED_SPREAD_PCT: f64 = 0.099;

/// The measured spread of identical runs of a workload under the fixed presentation, percent
/// (`qcreep bench count --repeat 3`, and `--only step.level2 --repeat 6`, 2026-12-21); 0 for the
/// workloads that repeated within 0.003%. Pinned to one CPU instead of two, `step.level2` spread
/// 0.31% (`present::FIXED_CPUS`).
pub fn spread_pct_of(name: &str) -> f64 {
    match name {
        "step.level2" => MEASURED_SPREAD_PCT,
        // 0.055% over three runs of the suite, then +0.216% in the next (`qcreep bench gate` right
        // after `record`, 1bb2cd6): the whole process, under valgrind for ~60 s, has threads
        // besides the counted one, whose share grows with the wall time.
        "train.level2" => 0.22,
        _ => 0.0,
    }
}

/// The threshold applied to a workload: the gate's, or four times the workload's measured spread
/// where that is larger (`train.level2`: 0.88%), so that identical runs never alarm.
pub fn threshold_for(name: &str, threshold_pct: f64) -> f64 {
    threshold_pct.max(4.0 * spread_pct_of(name))
}

/// One workload's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct GateRow {
    /// Workload.
    pub name: String,
    /// The last recorded count (`None`: a new workload, not gated).
    pub base: Option<u64>,
    /// The revision of that record.
    pub base_revision: Option<String>,
    /// This run's count.
    pub new: u64,
    /// `new / base − 1` in percent.
    pub change_pct: Option<f64>,
    /// The threshold applied to this workload ([`threshold_for`]), percent.
    pub threshold_pct: f64,
    /// Beyond the threshold, slower.
    pub regression: bool,
    /// No record under this run's presentation, but records under another: the counts are not
    /// comparable (another cache hierarchy, CPU or CPU count), and the gate refuses.
    pub incomparable: bool,
}

/// The gate over a whole counted run.
#[derive(Debug, Clone, Serialize)]
pub struct Gate {
    /// Threshold applied, percent.
    pub threshold_pct: f64,
    /// One row a workload.
    pub rows: Vec<GateRow>,
}

impl Gate {
    /// Whether any workload regressed.
    pub fn regression(&self) -> bool {
        self.rows.iter().any(|r| r.regression)
    }

    /// Whether any workload has records only under another presentation (the gate cannot say).
    pub fn incomparable(&self) -> bool {
        self.rows.iter().any(|r| r.incomparable)
    }
}

/// The exit code of a gate: 0 pass, 1 a regression, 2 counts that cannot be compared with the
/// records (another presentation): a gate that cannot compare must not pass.
pub fn exit_code(g: &Gate) -> u8 {
    if g.regression() {
        1
    } else if g.incomparable() {
        2
    } else {
        0
    }
}

/// Compare counts with the last record of each workload in `history` counted under the same
/// presentation (equal [`CountsReport::signature`]; records and reports before the signature
/// existed have none, and compare only with each other).
pub fn gate(counts: &CountsReport, history: &[PerfRecord], threshold_pct: f64) -> Gate {
    let sig = counts.signature();
    let rows = counts
        .workloads
        .iter()
        .map(|w| {
            let b = last_under(history, &w.name, sig.as_deref());
            let elsewhere = b.is_none() && history.iter().any(|r| r.benchmark == w.name);
            let change = b.map(|b| change_pct(b.instructions, w.instructions));
            let threshold = threshold_for(&w.name, threshold_pct);
            GateRow {
                threshold_pct: threshold,
                name: w.name.clone(),
                base: b.map(|b| b.instructions),
                base_revision: b.map(|b| b.revision.clone()),
                new: w.instructions,
                change_pct: change,
                regression: change.is_some_and(|c| c > threshold),
                incomparable: elsewhere,
            }
        })
        .collect();
    Gate { threshold_pct, rows }
}

/// Compare two counted runs workload by workload (`qcreep bench compare` on two `qcreep.counts/1`
/// files): NEW against BASE as if BASE were the last record; incomparable where their
/// presentations differ.
pub fn compare_counts(base: &CountsReport, new: &CountsReport, threshold_pct: f64) -> Gate {
    let sig = base.signature();
    let history: Vec<PerfRecord> = base.workloads.iter().map(|w| record(w.name.clone(), base.revision.clone(), w.instructions, None, None, &base.valgrind, None, sig.clone())).collect();
    gate(new, &history, threshold_pct)
}

#[allow(clippy::too_many_arguments)]
fn record(benchmark: String, revision: String, instructions: u64, wall_s: Option<f64>, calibration_s: Option<f64>, valgrind: &str, reason: Option<String>, presented: Option<String>) -> PerfRecord {
    let machine = wall_s.map(|_| crate::step::machine());
    PerfRecord { schema: PERF_SCHEMA.into(), benchmark, revision, recorded: today(), instructions, wall_s, calibration_s, valgrind: valgrind.into(), reason, machine, presented }
}

/// Best native wall time of each workload of `counts` (in-process ones in this process, on the
/// one-thread pool; whole-process ones as `exe` runs, best of `reps`).
pub fn wall_times(counts: &CountsReport, exe: &Path, scratch: &Path, reps: usize) -> Result<BTreeMap<String, f64>, BenchError> {
    let mut out = BTreeMap::new();
    for c in &counts.workloads {
        let w = crate::counted::workload(&c.name)?;
        let t = match w.kind {
            Kind::InProcess(_) => crate::counted::time_one(w.name, reps)?,
            Kind::Train(level) => {
                let mut best = f64::INFINITY;
                for _ in 0..reps.max(1) {
                    let args = crate::counted::train_run(level, scratch, w.name)?;
                    let (k, v) = crate::counted::ONE_THREAD;
                    let s = Instant::now();
                    let o = std::process::Command::new(exe).args(args).env(k, v).output().map_err(|e| BenchError::Config { what: format!("{}: {e}", exe.display()) })?;
                    if !o.status.success() {
                        return Err(BenchError::Config { what: format!("{} exited with {}: {}", w.name, o.status, String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("")) });
                    }
                    best = best.min(s.elapsed().as_secs_f64());
                }
                best
            }
        };
        out.insert(c.name.clone(), t);
    }
    Ok(out)
}

/// The records of a counted run: one per workload, with its wall time and the calibration kernel
/// where measured. `revision` overrides the run's own (a record of an older binary).
pub fn records(counts: &CountsReport, walls: Option<(&BTreeMap<String, f64>, f64)>, revision: Option<&str>, reason: Option<&str>) -> Vec<PerfRecord> {
    counts
        .workloads
        .iter()
        .map(|w| {
            let wall = walls.and_then(|(m, _)| m.get(&w.name).copied());
            record(w.name.clone(), revision.unwrap_or(&counts.revision).to_string(), w.instructions, wall, walls.map(|(_, c)| c), &counts.valgrind, reason.map(str::to_string), counts.signature())
        })
        .collect()
}

/// The relative spread of repeated counts, percent: `(max − min) / min`.
pub fn spread_pct(counts: &[u64]) -> f64 {
    let (lo, hi) = counts.iter().fold((u64::MAX, 0u64), |(a, b), &c| (a.min(c), b.max(c)));
    if counts.is_empty() { 0.0 } else { 100.0 * (hi - lo) as f64 / lo.max(1) as f64 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::counted::{COUNTS_SCHEMA, Counted};

    fn counts(v: &[(&str, u64)]) -> CountsReport {
        let workloads = v.iter().map(|&(n, i)| Counted { name: n.into(), what: String::new(), instructions: i, valgrind_seconds: 1.0 }).collect();
        CountsReport { schema: COUNTS_SCHEMA.into(), revision: "r1".into(), valgrind: "valgrind-3.19.0".into(), extra_pass: false, workloads, presented: None }
    }

    fn presented(l2: usize) -> crate::present::Presented {
        let mut caches = crate::present::FIXED_CACHES.to_vec();
        caches[1].bytes = l2;
        crate::present::Presented { mode: crate::present::Presentation::Fixed, cpu: "GenuineIntel X".into(), features: vec!["avx2".into()], cpus: 1, gemm_019: caches.clone(), gemm_018: caches }
    }

    #[test]
    fn counts_compare_only_under_the_same_presentation() {
        let under = |l2: Option<usize>, v: &[(&str, u64)]| CountsReport { presented: l2.map(presented), ..counts(v) };
        let fixed = under(Some(512 << 10), &[("a", 1_000_000)]);
        let other = under(Some(1 << 20), &[("a", 1_000_000)]);
        // The same counts under another hierarchy: refused, never passed, whatever the numbers.
        let g = compare_counts(&fixed, &other, COUNT_THRESHOLD_PCT);
        assert!(g.incomparable() && !g.regression() && g.rows[0].base.is_none(), "{g:?}");
        assert_eq!(exit_code(&g), 2);
        // Against a history with both: the record of its own presentation, not the later one.
        let mut h = records(&under(Some(512 << 10), &[("a", 1_000_000)]), None, Some("fixed"), None);
        h.extend(records(&under(Some(1 << 20), &[("a", 3_000_000)]), None, Some("other"), None));
        h.extend(records(&under(None, &[("a", 5_000_000)]), None, Some("unprobed"), None));
        let g = gate(&under(Some(512 << 10), &[("a", 1_020_000)]), &h, COUNT_THRESHOLD_PCT);
        assert_eq!(g.rows[0].base_revision.as_deref(), Some("fixed"));
        assert!(g.regression() && !g.incomparable() && exit_code(&g) == 1, "+2% against its own presentation: {g:?}");
        let g = gate(&under(None, &[("a", 5_000_000)]), &h, COUNT_THRESHOLD_PCT);
        assert_eq!(g.rows[0].base_revision.as_deref(), Some("unprobed"), "unprobed compares with unprobed only");
        assert_eq!(exit_code(&g), 0);
        // A workload with no record at all is new, not incomparable.
        let g = gate(&under(Some(7), &[("b", 1)]), &h, COUNT_THRESHOLD_PCT);
        assert!(!g.incomparable() && g.rows[0].base.is_none());
        let g = gate(&under(Some(7), &[("a", 1)]), &h, COUNT_THRESHOLD_PCT);
        assert!(g.incomparable(), "records of a only under other presentations");
    }

    #[test]
    fn the_threshold_sits_between_the_measured_spread_and_a_two_percent_change() {
        for w in crate::counted::WORKLOADS {
            let t = threshold_for(w.name, COUNT_THRESHOLD_PCT);
            assert!(t >= 4.0 * spread_pct_of(w.name), "{}", w.name);
        }
        assert!(threshold_for("eigh.ql", COUNT_THRESHOLD_PCT) <= 2.0 / 4.0, "the +2% extra pass is flagged four times over");
        assert_eq!(threshold_for("step.level2", COUNT_THRESHOLD_PCT), COUNT_THRESHOLD_PCT.max(4.0 * MEASURED_SPREAD_PCT));
        assert_eq!(threshold_for("some.workload", 0.01), 0.01, "a workload without a measured spread keeps the given threshold");
    }

    #[test]
    fn the_gate_flags_a_slowdown_beyond_the_threshold_against_the_last_record_only() {
        let mut h = records(&counts(&[("a", 1_000_000), ("b", 500)]), None, Some("old"), None);
        h.extend(records(&counts(&[("a", 2_000_000)]), None, Some("newer"), Some("intended")));
        let g = gate(&counts(&[("a", 2_000_000 + 9_000), ("b", 500), ("c", 7)]), &h, COUNT_THRESHOLD_PCT);
        assert!(!g.regression(), "+0.45% against the last record of a, b unchanged, c new: {g:?}");
        assert_eq!(g.rows[0].base_revision.as_deref(), Some("newer"));
        assert!(g.rows[2].base.is_none() && !g.rows[2].regression);
        let g = gate(&counts(&[("a", 2_000_000 + 11_000)]), &h, COUNT_THRESHOLD_PCT);
        assert!(g.regression(), "+0.55% is flagged");
        let g = compare_counts(&counts(&[("a", 100_000)]), &counts(&[("a", 98_000)]), COUNT_THRESHOLD_PCT);
        assert!(!g.regression(), "faster is not a regression");
        assert_eq!(spread_pct(&[100, 101, 100]), 1.0);
    }
}
