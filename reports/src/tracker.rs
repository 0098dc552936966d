//! Benchmark results in the JSON that benchmark trackers read, so that a CI job can publish the
//! counted suite and the step bench without a converter of its own.
//!
//! - [`TrackerFormat::Github`]: github-action-benchmark's `customSmallerIsBetter` tool — a JSON
//!   array of `{"name": str, "unit": str, "value": number, "range"?: str, "extra"?: str}`.
//! - [`TrackerFormat::Bencher`]: Bencher Metric Format (BMF) — an object
//!   `{benchmark name: {measure slug: {"value": number, "lower_value"?: number,
//!   "upper_value"?: number}}}`.
//!
//! Smaller is better in both (instructions, seconds). `docs/ci.md` has jobs that publish them;
//! `cli/tests/formats.rs` validates what `qcreep bench count --tracker` and `bench step
//! --tracker` write against these two formats.
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which tracker's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerFormat {
    /// github-action-benchmark, tool `customSmallerIsBetter`.
    Github,
    /// Bencher Metric Format.
    Bencher,
}

/// One measured value of one benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    /// Benchmark name, e.g. `expm.su4` or `step.level2.flex.f32.b200`.
    pub name: String,
    /// Bencher's measure slug (`instructions`, `latency`).
    pub measure: String,
    /// The unit github-action-benchmark shows (`instructions`, `s`).
    pub unit: String,
    /// The value (instructions; seconds for latency in the github format, nanoseconds in
    /// Bencher's `latency`, its convention).
    pub value: f64,
    /// A spread around it (p10, p90), where one was measured.
    pub bounds: Option<(f64, f64)>,
    /// A line of context (revision, presentation).
    pub extra: String,
}

/// One entry of a github-action-benchmark `customSmallerIsBetter` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GithubEntry {
    /// Benchmark name.
    pub name: String,
    /// Unit shown on the chart.
    pub unit: String,
    /// Value (smaller is better).
    pub value: f64,
    /// Spread, as text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<String>,
    /// Tooltip text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extra: Option<String>,
}

/// One measure of a Bencher BMF benchmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BencherMeasure {
    /// The value.
    pub value: f64,
    /// Lower bound of the spread.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_value: Option<f64>,
    /// Upper bound of the spread.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_value: Option<f64>,
}

/// A Bencher BMF file: benchmark name → measure slug → measure.
pub type BencherFile = BTreeMap<String, BTreeMap<String, BencherMeasure>>;

/// The bytes of a tracker file holding `metrics`.
pub fn render(format: TrackerFormat, metrics: &[Metric]) -> String {
    let text = match format {
        TrackerFormat::Github => {
            let entries: Vec<GithubEntry> = metrics
                .iter()
                .map(|m| GithubEntry {
                    name: m.name.clone(),
                    unit: m.unit.clone(),
                    value: m.value,
                    range: m.bounds.map(|(lo, hi)| format!("p10 {lo:.6} – p90 {hi:.6}")),
                    extra: Some(m.extra.clone()).filter(|e| !e.is_empty()),
                })
                .collect();
            serde_json::to_string_pretty(&entries)
        }
        TrackerFormat::Bencher => {
            let mut file = BencherFile::new();
            for m in metrics {
                // Bencher's built-in `latency` measure is in nanoseconds.
                let k = if m.measure == "latency" { 1e9 } else { 1.0 };
                let measure = BencherMeasure { value: m.value * k, lower_value: m.bounds.map(|b| b.0 * k), upper_value: m.bounds.map(|b| b.1 * k) };
                file.entry(m.name.clone()).or_default().insert(m.measure.clone(), measure);
            }
            serde_json::to_string_pretty(&file)
        }
    };
    format!("{}\n", text.expect("tracker entries are plain numbers and strings"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics() -> Vec<Metric> {
        vec![
            Metric { name: "expm.su4".into(), measure: "instructions".into(), unit: "instructions".into(), value: 14168935.0, bounds: None, extra: "rev abc".into() },
            Metric { name: "step.level2".into(), measure: "latency".into(), unit: "s".into(), value: 0.18, bounds: Some((0.17, 0.2)), extra: String::new() },
        ]
    }

    #[test]
    fn github_entries_carry_name_unit_value_and_the_spread() {
        let v: Vec<GithubEntry> = serde_json::from_str(&render(TrackerFormat::Github, &metrics())).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!((v[0].name.as_str(), v[0].unit.as_str(), v[0].value), ("expm.su4", "instructions", 14168935.0));
        assert_eq!(v[0].range, None);
        assert_eq!(v[1].extra, None, "an empty extra is left out");
        assert!(v[1].range.as_deref().is_some_and(|r| r.contains("0.170000") && r.contains("0.200000")));
    }

    #[test]
    fn bencher_latency_is_in_nanoseconds_with_bounds() {
        let f: BencherFile = serde_json::from_str(&render(TrackerFormat::Bencher, &metrics())).unwrap();
        let l = &f["step.level2"]["latency"];
        assert!((l.value - 1.8e8).abs() < 1e-3 && (l.lower_value.unwrap() - 1.7e8).abs() < 1e-3 && (l.upper_value.unwrap() - 2e8).abs() < 1e-3, "{l:?}");
        assert_eq!(f["expm.su4"]["instructions"].value, 14168935.0);
        assert_eq!(f["expm.su4"]["instructions"].lower_value, None);
    }
}
