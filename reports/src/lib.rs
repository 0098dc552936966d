//! # qcreep-reports — report schemas, rendering and atomic writes
//!
//! Every JSON file qcreep writes carries `"schema": "qcreep.<kind>/<version>"`, the git
//! revision, the device(s) and dtype(s), and is written atomically (temporary file + rename).
//!
//! ## `qcreep.conformance/1`
//! ```text
//! { "schema": "qcreep.conformance/1",
//!   "revision": "<git describe or 'unknown'>",
//!   "devices": ["flex", ...], "dtypes": ["f32", ...],
//!   "seed": u64, "cases": usize,
//!   "missing_devices": [{"device", "reason"}],
//!   "results": [ { "check", "family", "device", "dtype", "cases",
//!                  "max_abs_err", "max_rel_err",
//!                  "tolerance": {"rel", "abs", "reason"},
//!                  "margin",            // tolerance / error (≥ 1 passes; null when error is 0)
//!                  "passed", "detail" } ] }
//! ```
//! A result passes when `max_abs_err ≤ abs` **or** `max_rel_err ≤ rel` (Burn's `Tolerance`
//! semantics: relative with an absolute floor), and no error is NaN.
//!
//! ## `qcreep.diff/1`
//! `{ "schema": "qcreep.diff/1", "revision", "a", "b", "level", "rows": [{"name", "kind",
//! "max_abs", "max_rel", "tolerance": {...}, "within"}], "first_divergence": name | null }`
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod csv;
pub mod junit;
pub mod paper;
pub mod perf;
pub mod plot;
pub mod reproduce;
pub mod stats;
pub mod study;
pub mod tracker;

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors writing reports.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// I/O on a path.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// Serialisation.
    #[error("{path}: cannot serialise report: {source}")]
    Json {
        /// The file.
        path: String,
        /// The error.
        source: serde_json::Error,
    },
    /// A malformed file (a history line that is not a record, a wrong schema).
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
}

/// A tolerance: relative with an absolute floor, and why.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ToleranceJson {
    /// Relative bound.
    pub rel: f64,
    /// Absolute bound.
    pub abs: f64,
    /// Why this value.
    pub reason: String,
}

/// One row: a check on a device in a dtype.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckResult {
    /// Check name, e.g. `expm.reference.init_norm`.
    pub check: String,
    /// Family, e.g. `expm`.
    pub family: String,
    /// Device name.
    pub device: String,
    /// Dtype name.
    pub dtype: String,
    /// Number of cases run.
    pub cases: usize,
    /// Largest absolute error over the cases.
    pub max_abs_err: f64,
    /// Largest relative error over the cases.
    pub max_rel_err: f64,
    /// The tolerance.
    pub tolerance: ToleranceJson,
    /// How far inside the tolerance: `max(abs/err_abs, rel/err_rel)`; `null` when the error is 0.
    pub margin: Option<f64>,
    /// Whether it passed.
    pub passed: bool,
    /// A line on what was measured (norms named), or why it failed.
    pub detail: String,
}

/// A device that was asked for but is absent.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MissingDevice {
    /// Device name.
    pub device: String,
    /// Why it is absent.
    pub reason: String,
}

/// The conformance report, schema `qcreep.conformance/1`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ConformanceReport {
    /// `qcreep.conformance/1`.
    pub schema: String,
    /// Git revision.
    pub revision: String,
    /// Devices run.
    pub devices: Vec<String>,
    /// Dtypes run.
    pub dtypes: Vec<String>,
    /// Seed.
    pub seed: u64,
    /// Cases per check.
    pub cases: usize,
    /// Devices asked for but absent (these make the gate fail).
    pub missing_devices: Vec<MissingDevice>,
    /// Every result.
    pub results: Vec<CheckResult>,
}

/// Schema tag of [`ConformanceReport`].
pub const CONFORMANCE_SCHEMA: &str = "qcreep.conformance/1";
/// Schema tag of a diff report.
pub const DIFF_SCHEMA: &str = "qcreep.diff/1";

impl ConformanceReport {
    /// Whether every result passed and no device was missing.
    pub fn passed(&self) -> bool {
        self.missing_devices.is_empty() && self.results.iter().all(|r| r.passed)
    }

    /// A markdown table, failures first, with a summary line.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let failed = self.results.iter().filter(|r| !r.passed).count();
        s.push_str(&format!(
            "# qcreep conformance\n\nrevision `{}` · devices {} · dtypes {} · seed {} · {} cases per check\n\n**{}**: {} results, {} failed{}\n\n",
            self.revision,
            self.devices.join(", "),
            self.dtypes.join(", "),
            self.seed,
            self.cases,
            if self.passed() { "PASS" } else { "FAIL" },
            self.results.len(),
            failed,
            if self.missing_devices.is_empty() { String::new() } else { format!(", {} devices missing", self.missing_devices.len()) }
        ));
        for m in &self.missing_devices {
            s.push_str(&format!("- **missing device `{}`**: {}\n", m.device, m.reason));
        }
        s.push_str("| check | device | dtype | cases | max abs err | max rel err | tol rel | tol abs | margin | result |\n");
        s.push_str("|---|---|---|---:|---:|---:|---:|---:|---:|---|\n");
        let mut rows: Vec<&CheckResult> = self.results.iter().collect();
        rows.sort_by_key(|r| r.passed);
        for r in rows {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {:.2e} | {:.2e} | {:.1e} | {:.1e} | {} | {} |\n",
                r.check,
                r.device,
                r.dtype,
                r.cases,
                r.max_abs_err,
                r.max_rel_err,
                r.tolerance.rel,
                r.tolerance.abs,
                r.margin.map(|m| format!("{m:.1}×")).unwrap_or_else(|| "∞".into()),
                if r.passed { "pass" } else { "**FAIL**" }
            ));
        }
        s.push_str("\n## Tolerances\n\n");
        let mut seen = std::collections::BTreeSet::new();
        for r in &self.results {
            if seen.insert((r.check.clone(), r.dtype.clone())) {
                s.push_str(&format!("- `{}` ({}): {}\n", r.check, r.dtype, r.tolerance.reason));
            }
        }
        s
    }
}

static BUILD_REVISION: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Set the revision every report names: the binary's build revision (the `qcreep` binary calls
/// this first thing). Later calls are ignored.
pub fn set_revision(rev: &str) {
    let _ = BUILD_REVISION.set(rev.to_string());
}

/// The revision set by [`set_revision`], else the git revision of the current working tree, or
/// `unknown`.
pub fn revision() -> String {
    if let Some(r) = BUILD_REVISION.get() {
        return r.clone();
    }
    // Read-only (no `describe --dirty`, which writes the refreshed index: cli/build.rs watches it).
    let git = |args: &[&str]| -> Option<String> {
        let o = std::process::Command::new("git").env("GIT_OPTIONAL_LOCKS", "0").args(args).output().ok().filter(|o| o.status.success())?;
        String::from_utf8(o.stdout).ok().map(|s| s.trim().to_string())
    };
    match git(&["describe", "--always", "--abbrev=12"]).filter(|s| !s.is_empty()) {
        Some(rev) if git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty()) => format!("{rev}-dirty"),
        Some(rev) => rev,
        None => "unknown".into(),
    }
}

/// The distinct keys of `items`, in the order they are first seen (tables, plots and reports
/// list datasets, levels and benchmarks that way).
pub fn first_seen<'a, T: 'a, K: PartialEq>(items: impl IntoIterator<Item = &'a T>, key: impl Fn(&T) -> K) -> Vec<K> {
    let mut keys: Vec<K> = Vec::new();
    for item in items {
        let k = key(item);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys
}

/// Write bytes atomically: a temporary file beside `path`, synced, then renamed over it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    use std::io::Write;
    let p = path.display().to_string();
    let io = |e| ReportError::Io { path: p.clone(), source: e };
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|s| s.to_str()).unwrap_or("report");
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(io)
}

/// Read a versioned JSON file whose `schema` must be `schema` (study files, `qcreep.counts/1`).
pub fn read_versioned<T: serde::de::DeserializeOwned>(p: &Path, schema: &str, schema_of: impl Fn(&T) -> &String) -> Result<T, ReportError> {
    let path = p.display().to_string();
    let text = std::fs::read_to_string(p).map_err(|e| ReportError::Io { path: path.clone(), source: e })?;
    let v: T = serde_json::from_str(&text).map_err(|e| ReportError::Format { path: path.clone(), what: format!("not a {schema} file: {e}") })?;
    if schema_of(&v) != schema {
        return Err(ReportError::Format { path, what: format!("schema: expected {schema}, found {}", schema_of(&v)) });
    }
    Ok(v)
}

/// Serialise to pretty JSON and write atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), ReportError> {
    let s = serde_json::to_string_pretty(value)
        .map_err(|e| ReportError::Json { path: path.display().to_string(), source: e })?;
    write_atomic(path, format!("{s}\n").as_bytes())
}

/// Check that a file can be created in `path`'s folder before any work starts.
pub fn check_writable(path: &Path) -> Result<(), ReportError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let probe = dir.join(format!(".qcreep-write-probe-{}", std::process::id()));
    std::fs::File::create(&probe).map_err(|e| ReportError::Io { path: path.display().to_string(), source: e })?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_leaves_no_temporary_and_replaces() {
        let dir = std::env::temp_dir().join(format!("qcreep-reports-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.json");
        write_json(&p, &serde_json::json!({"schema": "x/1"})).unwrap();
        write_json(&p, &serde_json::json!({"schema": "x/2"})).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.contains("x/2"));
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        assert_eq!(left.len(), 1, "only the report remains: {left:?}");
        assert!(write_json(&dir.join("no/such/dir/r.json"), &1).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
