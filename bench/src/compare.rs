//! `qcreep bench compare BASE.json NEW.json [--threshold PCT]`: is NEW slower than BASE?
//!
//! Wall time on a shared machine moves by tens of percent within an hour (the issue measured
//! PyTorch's step at 0.081 s and 0.179 s). Two defences, both needed before a regression is
//! called:
//! 1. **Normalisation.** Each report carries `calibration_s`, a fixed GEMM kernel timed in the
//!    same process as its steps; the gate compares `median_s / calibration_s`, so a machine that
//!    is slower for everyone today cancels out.
//! 2. **Separation.** The normalised NEW must exceed BASE by more than `threshold` percent at the
//!    median *and* NEW's normalised 10th percentile must lie above BASE's normalised 90th: a
//!    shift of the whole distribution, not one noisy tail.
//!
//! Reports of different level, batch, device or dtype are not comparable (an error, exit 2).
use crate::BenchError;
use crate::step::BenchReport;
use serde::Serialize;

/// The default threshold in percent.
pub const DEFAULT_THRESHOLD_PCT: f64 = 25.0;

/// The verdict of one comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// `normalised(NEW) / normalised(BASE) − 1`, in percent (positive: NEW is slower).
    pub change_pct: f64,
    /// The raw ratio of medians, `NEW / BASE − 1`, in percent (for the reader).
    pub raw_change_pct: f64,
    /// Normalised p10 of NEW above normalised p90 of BASE.
    pub separated: bool,
    /// The threshold applied.
    pub threshold_pct: f64,
    /// `change_pct > threshold_pct && separated`.
    pub regression: bool,
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "normalised step {:+.1}% (raw {:+.1}%), distributions {}; threshold {:.0}%: {}",
            self.change_pct,
            self.raw_change_pct,
            if self.separated { "separated" } else { "overlap" },
            self.threshold_pct,
            if self.regression { "REGRESSION" } else { "ok" }
        )
    }
}

/// Compare two reports of the same configuration.
pub fn compare(base: &BenchReport, new: &BenchReport, threshold_pct: f64) -> Result<Comparison, BenchError> {
    for (what, a, b) in [
        ("level", base.level.to_string(), new.level.to_string()),
        ("batch", base.batch.to_string(), new.batch.to_string()),
        ("device", base.device.clone(), new.device.clone()),
    ] {
        if a != b {
            return Err(BenchError::Config { what: format!("{what}: BASE has {a}, NEW has {b}; only the same configuration can be compared") });
        }
    }
    if !(threshold_pct.is_finite() && threshold_pct >= 0.0) {
        return Err(BenchError::Config { what: format!("--threshold: expected a non-negative percentage, found {threshold_pct}") });
    }
    for (name, r) in [("BASE", base), ("NEW", new)] {
        if !(r.calibration_s > 0.0 && r.median_s > 0.0 && r.p10_s > 0.0 && r.p90_s > 0.0) {
            return Err(BenchError::Config { what: format!("{name}: median, p10, p90 and calibration_s must be positive") });
        }
    }
    let nb = |r: &BenchReport, x: f64| x / r.calibration_s;
    let change = nb(new, new.median_s) / nb(base, base.median_s) - 1.0;
    let separated = nb(new, new.p10_s) > nb(base, base.p90_s);
    Ok(Comparison {
        change_pct: 100.0 * change,
        raw_change_pct: 100.0 * (new.median_s / base.median_s - 1.0),
        separated,
        threshold_pct,
        regression: 100.0 * change > threshold_pct && separated,
    })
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
