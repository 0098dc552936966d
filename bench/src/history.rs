//! The counted gate and the history's records (issue 18): `qcreep bench gate` compares a run of
//! the counted suite ([`crate::counted`]) with the last committed record of each workload in the
//! history (`reports/perf/history.jsonl`, `qcreep_reports::perf`); `qcreep bench record` appends
//! this revision's counts with their wall times, and refuses a flagged slowdown unless a reason is
//! given (an intended slowdown is accepted by recording it, with the reason, in the same change).
use crate::BenchError;
use crate::counted::{CountsReport, Kind};
use qcreep_reports::perf::{PERF_SCHEMA, PerfRecord, change_pct, last, today};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

/// The gate's threshold in percent. Three identical runs of the whole suite here
/// (`qcreep bench count --repeat 3`, bench/README.md) repeated every count to within 0.002%,
/// except `step.level2` at 0.113% ([`MEASURED_SPREAD_PCT`]; on the AVX2 path valgrind runs since
/// 2026-12-17, every count within 0.001% except `expm.su4` 0.080%, `train.level2` 0.043% and
/// `step.level2` 0.095%); 0.5% stays 4× above the worst spread and flags the ~2% extra pass of
/// `cli/tests/counted.rs` (measured +1.92%) nearly four times over.
pub const COUNT_THRESHOLD_PCT: f64 = 0.5;

/// The largest run-to-run spread of any workload's count over identical runs here, in percent of
/// the count (max − min over min): `step.level2`, whose autodiff graph is the largest. The
/// gate's test measures the spread of one workload again.
pub const MEASURED_SPREAD_PCT: f64 = 0.113;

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
    /// Beyond the threshold, slower.
    pub regression: bool,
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
}

/// Compare counts with the last record of each workload in `history`.
pub fn gate(counts: &CountsReport, history: &[PerfRecord], threshold_pct: f64) -> Gate {
    let rows = counts
        .workloads
        .iter()
        .map(|w| {
            let b = last(history, &w.name);
            let change = b.map(|b| change_pct(b.instructions, w.instructions));
            GateRow { name: w.name.clone(), base: b.map(|b| b.instructions), base_revision: b.map(|b| b.revision.clone()), new: w.instructions, change_pct: change, regression: change.is_some_and(|c| c > threshold_pct) }
        })
        .collect();
    Gate { threshold_pct, rows }
}

/// Compare two counted runs workload by workload (`qcreep bench compare` on two `qcreep.counts/1`
/// files): NEW against BASE as if BASE were the last record.
pub fn compare_counts(base: &CountsReport, new: &CountsReport, threshold_pct: f64) -> Gate {
    let history: Vec<PerfRecord> = base.workloads.iter().map(|w| record(w.name.clone(), base.revision.clone(), w.instructions, None, None, &base.valgrind, None)).collect();
    gate(new, &history, threshold_pct)
}

fn record(benchmark: String, revision: String, instructions: u64, wall_s: Option<f64>, calibration_s: Option<f64>, valgrind: &str, reason: Option<String>) -> PerfRecord {
    let machine = wall_s.map(|_| crate::step::machine());
    PerfRecord { schema: PERF_SCHEMA.into(), benchmark, revision, recorded: today(), instructions, wall_s, calibration_s, valgrind: valgrind.into(), reason, machine }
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
            record(w.name.clone(), revision.unwrap_or(&counts.revision).to_string(), w.instructions, wall, walls.map(|(_, c)| c), &counts.valgrind, reason.map(str::to_string))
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
        CountsReport { schema: COUNTS_SCHEMA.into(), revision: "r1".into(), valgrind: "valgrind-3.19.0".into(), extra_pass: false, workloads }
    }

    #[test]
    fn the_threshold_sits_between_the_measured_spread_and_a_two_percent_change() {
        assert!(COUNT_THRESHOLD_PCT >= 4.0 * MEASURED_SPREAD_PCT && COUNT_THRESHOLD_PCT <= 2.0 / 4.0);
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
