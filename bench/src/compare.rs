//! `qcreep bench compare BASE.json NEW.json [--threshold PCT]`: is NEW slower than BASE?
//!
//! Wall time on a shared machine moves by tens of percent within an hour (the issue measured
//! PyTorch's step at 0.081 s and 0.179 s). Interference only ever adds time, so the gate looks at
//! the fastest step of each run (`min_s`), and calls a regression only when three things agree:
//! 1. **Raw slowdown.** NEW's fastest step is more than `threshold` percent above BASE's.
//! 2. **Normalised slowdown.** Each report carries `calibration_s`, the best of 15 timings of a
//!    fixed GEMM kernel in the same process; `min_s / calibration_s` must also be more than
//!    `threshold` percent above BASE's, so a machine that ran slower for everything during NEW's
//!    run (clock, a neighbour for the whole run) does not count.
//! 3. **Separation.** NEW's 10th percentile lies above BASE's 90th: the whole distribution moved.
//!
//! Medians were not enough: of ten identical runs here, one ran 26–52% slower at the median
//! while its calibration did not move; whole runs also shift (see [`DEFAULT_THRESHOLD_PCT`]).
//! `cli/tests/bench.rs` compares all 90 ordered pairs of ten identical runs and must raise no
//! alarm at the default threshold.
//!
//! Reports of different level, batch, device or dtype are not comparable (an error, exit 2).
//! Reports of different machines are compared, with a warning in the verdict: the calibration
//! kernel is a GEMM, and a step whose time is not GEMM's (level 2's eigensolver, which follows
//! the vector width and the caches) does not scale with it across CPUs, so the normalised
//! change there is a change of machine as much as of code.
use crate::BenchError;
use crate::step::BenchReport;
use serde::Serialize;

/// The default threshold in percent: a 2× slowdown. Ten identical runs of a small step on the
/// 2-core CI machine moved by up to 62% in their fastest step (raw) and 83% normalised, from run
/// to run, with no change inside a run to warn of it; a smaller default raised false alarms there
/// (`cli/tests/bench.rs`). Large steps are steadier: pass a smaller `--threshold` where ten runs of
/// your configuration show a smaller spread. Instruction counts would be the deterministic
/// measure, but this VM exposes no hardware counters (`perf stat -e instructions:u`: not
/// supported) and callgrind took 6 min for one level-1 batch-2 bench process.
pub const DEFAULT_THRESHOLD_PCT: f64 = 100.0;

/// The verdict of one comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// `(min/calibration)(NEW) / (min/calibration)(BASE) − 1`, in percent (positive: slower).
    pub change_pct: f64,
    /// The raw ratio of fastest steps, `NEW / BASE − 1`, in percent.
    pub raw_change_pct: f64,
    /// NEW's p10 above BASE's p90.
    pub separated: bool,
    /// The threshold applied.
    pub threshold_pct: f64,
    /// Raw and normalised change beyond the threshold, and separated.
    pub regression: bool,
    /// `[BASE, NEW]` machines ([`crate::step::machine`]) where they differ: then neither change
    /// measures the code alone.
    pub machines: Option<[String; 2]>,
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "fastest step {:+.1}% raw, {:+.1}% normalised, distributions {}; threshold {:.0}%: {}",
            self.raw_change_pct,
            self.change_pct,
            if self.separated { "separated" } else { "overlap" },
            self.threshold_pct,
            if self.regression { "REGRESSION" } else { "ok" }
        )?;
        if let Some([b, n]) = &self.machines {
            write!(f, "\nwarning: BASE ran on {b}, NEW on {n}: across machines the change is the machine's as much as the code's; compare runs of one machine")?;
        }
        Ok(())
    }
}

/// Compare two reports of the same configuration.
pub fn compare(base: &BenchReport, new: &BenchReport, threshold_pct: f64) -> Result<Comparison, BenchError> {
    for (what, a, b) in [
        ("level", base.level.to_string(), new.level.to_string()),
        ("batch", base.batch.to_string(), new.batch.to_string()),
        ("device", base.device.clone(), new.device.clone()),
        ("param_dtype", base.param_dtype.clone(), new.param_dtype.clone()),
    ] {
        if a != b {
            return Err(BenchError::Config { what: format!("{what}: BASE has {a}, NEW has {b}; only the same configuration can be compared") });
        }
    }
    if !(threshold_pct.is_finite() && threshold_pct >= 0.0) {
        return Err(BenchError::Config { what: format!("--threshold: expected a non-negative percentage, found {threshold_pct}") });
    }
    for (name, r) in [("BASE", base), ("NEW", new)] {
        if !(r.calibration_s > 0.0 && r.min_s > 0.0 && r.p10_s > 0.0 && r.p90_s > 0.0) {
            return Err(BenchError::Config { what: format!("{name}: min_s, p10, p90 and calibration_s must be positive") });
        }
    }
    let change = 100.0 * ((new.min_s / new.calibration_s) / (base.min_s / base.calibration_s) - 1.0);
    let raw = 100.0 * (new.min_s / base.min_s - 1.0);
    let separated = new.p10_s > base.p90_s;
    let machines = (base.machine != new.machine).then(|| [base.machine.clone(), new.machine.clone()]);
    Ok(Comparison { change_pct: change, raw_change_pct: raw, separated, threshold_pct, regression: raw > threshold_pct && change > threshold_pct && separated, machines })
}

/// Read a `qcreep.bench/1` file.
pub fn read_report(path: &std::path::Path) -> Result<BenchReport, BenchError> {
    let text = std::fs::read_to_string(path).map_err(|e| BenchError::Io { path: path.display().to_string(), source: e })?;
    let r: BenchReport = serde_json::from_str(&text).map_err(|e| BenchError::Format { path: path.display().to_string(), what: format!("not a qcreep.bench/1 report: {e}") })?;
    if r.schema != crate::step::BENCH_SCHEMA {
        return Err(BenchError::Format { path: path.display().to_string(), what: format!("schema: expected {}, found {}", crate::step::BENCH_SCHEMA, r.schema) });
    }
    Ok(r)
}
