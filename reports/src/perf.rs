//! The performance history: one record per benchmark and revision, appended by
//! `qcreep bench record` to a JSON-lines file (`reports/perf/history.jsonl`), rendered by
//! `qcreep bench report` as markdown (value per revision, change against the previous record,
//! flags) and one SVG trend plot per benchmark (plotters), regressions marked.
//!
//! # `qcreep.perf/1` (one JSON object a line, in the order recorded)
//! ```text
//! { "schema": "qcreep.perf/1",
//!   "benchmark": String,            // a counted workload (`qcreep_bench::counted::WORKLOADS`)
//!   "revision": String,             // `git describe` of the code measured
//!   "recorded": String,             // UTC date the record was made, YYYY-MM-DD
//!   "instructions": u64,            // callgrind Ir of the workload (deterministic)
//!   "wall_s": f64 | null,           // best native wall time of the workload (noisy)
//!   "calibration_s": f64 | null,    // the calibration GEMM timed beside it (`bench step`'s)
//!   "valgrind": String,             // valgrind version that counted
//!   "reason": String | null,        // why a change was accepted (an intended slowdown)
//!   "machine": String,              // CPU, cores and vector extension that ran the wall
//!                                   // time (`bench step`'s); absent where `wall_s` is null
//!                                   // and in records made before 2026-12-17 (an AVX-512 Xeon)
//!   "presented": String }           // the signature of what the counted children saw (CPUID,
//!                                   // CPUs, the cache hierarchy gemm read: qcreep_bench::
//!                                   // present); absent in records made before 2026-12-21
//! ```
//! Counts depend on the machine through what the counted process can learn of it: valgrind's
//! CPUID (AVX2 at most), and the cache hierarchy and CPU count, which gemm and faer read from
//! sysfs to size their blocking. Since 2026-12-21 the suite presents one fixed CPU and
//! hierarchy to every child, and each record carries that presentation's signature: the gate
//! compares a count only with records of the same signature, and the report starts a new
//! baseline where the signature changes. Wall times depend on the machine itself, so the report
//! marks each record whose machine differs from the one before it.
//! The file is rewritten atomically with the new lines appended, so an interrupted `record`
//! leaves the old history whole.
use crate::ReportError;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The schema name of a history line.
pub const PERF_SCHEMA: &str = "qcreep.perf/1";

/// One benchmark at one revision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerfRecord {
    /// `qcreep.perf/1`.
    pub schema: String,
    /// The benchmark (a counted workload's name).
    pub benchmark: String,
    /// The revision measured.
    pub revision: String,
    /// UTC date of the record, `YYYY-MM-DD`.
    pub recorded: String,
    /// Instructions (callgrind `Ir`).
    pub instructions: u64,
    /// Best native wall time, seconds.
    pub wall_s: Option<f64>,
    /// The calibration kernel's time beside it, seconds.
    pub calibration_s: Option<f64>,
    /// The valgrind that counted.
    pub valgrind: String,
    /// Why a flagged change was accepted.
    pub reason: Option<String>,
    /// The machine of the wall time (`None` in records made before the field existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<String>,
    /// The signature of the presentation the count was made under (`None` before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub presented: Option<String>,
}

/// Read a history file: every line a `qcreep.perf/1` record (blank lines skipped). A missing
/// file is an empty history.
pub fn read_history(path: &Path) -> Result<Vec<PerfRecord>, ReportError> {
    parse_history(&history_text(path)?, path)
}

/// The history file's text; a missing file is an empty one.
fn history_text(path: &Path) -> Result<String, ReportError> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(String::new()),
        Err(e) => Err(ReportError::Io { path: path.display().to_string(), source: e }),
    }
}

fn parse_history(text: &str, path: &Path) -> Result<Vec<PerfRecord>, ReportError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let r: PerfRecord = serde_json::from_str(line).map_err(|e| ReportError::Format { path: path.display().to_string(), what: format!("line {}: not a {PERF_SCHEMA} record: {e}", i + 1) })?;
        if r.schema != PERF_SCHEMA {
            return Err(ReportError::Format { path: path.display().to_string(), what: format!("line {}: schema: expected {PERF_SCHEMA}, found {}", i + 1, r.schema) });
        }
        out.push(r);
    }
    Ok(out)
}

/// Append records to a history file (atomically: the old lines, then the new ones).
pub fn append_history(path: &Path, records: &[PerfRecord]) -> Result<(), ReportError> {
    let mut text = history_text(path)?;
    // Never append to a file that is not a history (it would stay unreadable).
    parse_history(&text, path)?;
    if !text.is_empty() && !text.ends_with('\n') {
        text.push('\n');
    }
    for r in records {
        text.push_str(&serde_json::to_string(r).map_err(|e| ReportError::Format { path: path.display().to_string(), what: e.to_string() })?);
        text.push('\n');
    }
    crate::write_atomic(path, text.as_bytes())
}

/// The last record of `benchmark` counted under the presentation of this signature (`None`:
/// records without one, made before it existed).
pub fn last_under<'a>(history: &'a [PerfRecord], benchmark: &str, presented: Option<&str>) -> Option<&'a PerfRecord> {
    history.iter().rev().find(|r| r.benchmark == benchmark && r.presented.as_deref() == presented)
}

/// The benchmarks of a history, in the order they first appear.
pub fn benchmarks(history: &[PerfRecord]) -> Vec<String> {
    crate::first_seen(history, |r| r.benchmark.clone())
}

/// `new / old − 1` in percent.
pub fn change_pct(old: u64, new: u64) -> f64 {
    100.0 * (new as f64 / old.max(1) as f64 - 1.0)
}

/// Today's UTC date, `YYYY-MM-DD` (civil from days, Howard Hinnant's algorithm).
pub fn today() -> String {
    let days = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() / 86_400).unwrap_or(0) as i64;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// The history as markdown: per benchmark, every record with its instructions, the change
/// against the previous record (flagged beyond `threshold_pct`: ▲ slower, ▼ faster), the wall
/// time and its ratio to the calibration kernel, and the reason where one was given.
pub fn markdown(history: &[PerfRecord], threshold_pct: f64, plots: Option<&str>) -> String {
    let mut s = String::from("# Performance history\n\n");
    s.push_str(&format!(
        "Instructions counted under callgrind (deterministic: the gate flags a change beyond {threshold_pct}%, \
         set from the spread of identical runs); wall time is the best native run and is noisy on this machine \
         (normalised: wall / calibration GEMM, the same kernel `bench step` uses). ▲ slower, ▼ faster beyond the threshold.\n\n"
    ));
    for b in benchmarks(history) {
        let rs: Vec<&PerfRecord> = history.iter().filter(|r| r.benchmark == b).collect();
        s.push_str(&format!("## {b}\n\n"));
        if let Some(dir) = plots {
            s.push_str(&format!("![{b}]({dir}/{}.svg)\n\n", file_stem(&b)));
        }
        s.push_str("| revision | recorded | instructions | change | wall s | wall / calibration | flag | reason |\n|---|---|---:|---:|---:|---:|---|---|\n");
        let mut prev: Option<u64> = None;
        let mut prev_machine: Option<&str> = None;
        let mut prev_presented: Option<Option<&str>> = None;
        for r in rs {
            // Counts of another presentation are another baseline, not a change of the code.
            let mut instructions = group_digits(r.instructions);
            if prev_presented != Some(r.presented.as_deref()) {
                if prev_presented.is_some() {
                    prev = None;
                }
                if prev_presented.is_some() || r.presented.is_some() {
                    instructions.push_str(&format!(" (new baseline, presented: {})", r.presented.as_deref().unwrap_or("the host, unprobed")));
                }
                prev_presented = Some(r.presented.as_deref());
            }
            let (change, flag) = match prev {
                Some(p) => {
                    let c = change_pct(p, r.instructions);
                    (format!("{c:+.2}%"), if c > threshold_pct { "▲ regression" } else if c < -threshold_pct { "▼ faster" } else { "" })
                }
                None => ("—".into(), ""),
            };
            let mut wall = r.wall_s.map(|w| format!("{w:.4}")).unwrap_or_else(|| "—".into());
            // Wall times of different machines are not a change of the code: say where the
            // machine changed (or first became known).
            if let Some(m) = r.machine.as_deref() {
                if prev_machine != Some(m) {
                    wall.push_str(&format!(" (machine: {m})"));
                }
                prev_machine = Some(m);
            }
            let norm = match (r.wall_s, r.calibration_s) {
                (Some(w), Some(c)) if c > 0.0 => format!("{:.2}", w / c),
                _ => "—".into(),
            };
            s.push_str(&format!("| {} | {} | {instructions} | {change} | {wall} | {norm} | {flag} | {} |\n", r.revision, r.recorded, r.reason.as_deref().unwrap_or("")));
            prev = Some(r.instructions);
        }
        s.push('\n');
    }
    s
}

/// A benchmark name as a file name.
pub fn file_stem(benchmark: &str) -> String {
    benchmark.chars().map(|c| if c.is_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' }).collect()
}

fn group_digits(v: u64) -> String {
    let s = v.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The trend plot of one benchmark: instructions (millions) per revision in the order recorded,
/// a point each, a regression beyond `threshold_pct` against the previous record drawn as a red
/// triangle and labelled with its change; the wall time on a second panel.
pub fn svg(benchmark: &str, history: &[PerfRecord], threshold_pct: f64) -> Result<String, String> {
    let rs: Vec<&PerfRecord> = history.iter().filter(|r| r.benchmark == benchmark).collect();
    if rs.is_empty() {
        return Err(format!("no record of {benchmark}"));
    }
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (top, bottom) = root.split_vertically(330);
        let n = rs.len();
        let mi: Vec<f64> = rs.iter().map(|r| r.instructions as f64 / 1e6).collect();
        let (lo, hi) = mi.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let pad = ((hi - lo) * 0.15).max(hi * 0.01).max(1e-3);
        let labels: Vec<String> = rs.iter().map(|r| short(&r.revision)).collect();
        let xfmt = |x: &f64| -> String {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() { labels[i as usize].clone() } else { String::new() }
        };
        let mut chart = ChartBuilder::on(&top)
            .caption(format!("{benchmark}: instructions per revision (callgrind)"), ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo - pad)..(hi + pad))
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_labels(n.min(12))
            .x_label_formatter(&xfmt)
            .x_desc("revision (order recorded)")
            .y_desc("instructions (millions)")
            .draw()
            .map_err(|e| e.to_string())?;
        // One line per presentation: where it changes the counts start a new baseline (a grey
        // rule, no line across it, no regression flagged across it).
        let mut start = 0;
        for i in 1..=n {
            if i == n || rs[i].presented != rs[i - 1].presented {
                chart.draw_series(LineSeries::new((start..i).map(|k| (k as f64, mi[k])), BLUE.stroke_width(2))).map_err(|e| e.to_string())?;
                if i < n {
                    let x = i as f64 - 0.5;
                    chart.draw_series(LineSeries::new([(x, lo - pad), (x, hi + pad)], RGBColor(150, 150, 150).stroke_width(1))).map_err(|e| e.to_string())?;
                    chart.draw_series(std::iter::once(Text::new("new baseline (presentation)", (x, hi + pad * 0.6), ("sans-serif", 12).into_font().color(&RGBColor(110, 110, 110))))).map_err(|e| e.to_string())?;
                }
                start = i;
            }
        }
        chart.draw_series(mi.iter().enumerate().map(|(i, &v)| Circle::new((i as f64, v), 4, BLUE.filled()))).map_err(|e| e.to_string())?;
        for i in 1..n {
            if rs[i].presented != rs[i - 1].presented {
                continue;
            }
            let c = change_pct(rs[i - 1].instructions, rs[i].instructions);
            if c > threshold_pct {
                chart.draw_series(std::iter::once(TriangleMarker::new((i as f64, mi[i]), 9, RED.filled()))).map_err(|e| e.to_string())?;
                chart.draw_series(std::iter::once(Text::new(format!("{c:+.1}%"), (i as f64, mi[i]), ("sans-serif", 14).into_font().color(&RED)))).map_err(|e| e.to_string())?;
            }
        }
        let walls: Vec<(f64, f64)> = rs.iter().enumerate().filter_map(|(i, r)| Some((i as f64, r.wall_s? * 1e3))).collect();
        if !walls.is_empty() {
            let whi = walls.iter().map(|w| w.1).fold(0.0f64, f64::max) * 1.15;
            let mut wc = ChartBuilder::on(&bottom)
                .caption("best native wall time (noisy; not gated here)", ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0.0..whi.max(1e-3))
                .map_err(|e| e.to_string())?;
            wc.configure_mesh().x_labels(n.min(12)).x_label_formatter(&xfmt).x_desc("revision").y_desc("ms").draw().map_err(|e| e.to_string())?;
            wc.draw_series(walls.iter().map(|&(x, y)| Circle::new((x, y), 4, RGBColor(90, 90, 90).filled()))).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

fn short(rev: &str) -> String {
    let r = rev.trim_end_matches("-dirty");
    let tail = r.rsplit('-').next().unwrap_or(r).trim_start_matches('g');
    let mut s: String = tail.chars().take(7).collect();
    if rev.ends_with("-dirty") {
        s.push('+');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(b: &str, rev: &str, ir: u64) -> PerfRecord {
        PerfRecord { schema: PERF_SCHEMA.into(), benchmark: b.into(), revision: rev.into(), recorded: "2026-12-16".into(), instructions: ir, wall_s: Some(0.01), calibration_s: Some(0.02), valgrind: "valgrind-3.19.0".into(), reason: None, machine: None, presented: None }
    }

    #[test]
    fn markdown_flags_changes_beyond_the_threshold_against_the_previous_record() {
        let h = vec![rec("a", "r1", 1_000_000), rec("b", "r1", 50), rec("a", "r2", 1_030_000), rec("a", "r3", 1_031_000), rec("a", "r4", 900_000)];
        let md = markdown(&h, 1.0, None);
        assert!(md.contains("| r2 | 2026-12-16 | 1,030,000 | +3.00% |"), "{md}");
        assert_eq!(md.matches("| ▲ regression |").count(), 1, "{md}");
        assert_eq!(md.matches("| ▼ faster |").count(), 1, "{md}");
        assert!(md.find("## a").unwrap() < md.find("## b").unwrap());
        assert_eq!(last_under(&h, "a", None).unwrap().revision, "r4");
        // A record without a machine (before the field) reads as one.
        let line = r#"{"schema":"qcreep.perf/1","benchmark":"a","revision":"r0","recorded":"2026-12-16","instructions":5,"wall_s":null,"calibration_s":null,"valgrind":"v","reason":null}"#;
        assert_eq!(parse_history(line, Path::new("h.jsonl")).unwrap()[0].machine, None);
        // The machine is named where it changes, not on every record.
        let on = |r: PerfRecord, m: &str| PerfRecord { machine: Some(m.into()), ..r };
        let hm = vec![rec("a", "r1", 10), on(rec("a", "r2", 10), "X, 2 cores, AVX-512"), on(rec("a", "r3", 10), "X, 2 cores, AVX-512"), on(rec("a", "r4", 10), "Y, 2 cores, AVX2")];
        let md = markdown(&hm, 1.0, None);
        assert_eq!(md.matches("(machine: X, 2 cores, AVX-512)").count(), 1, "{md}");
        assert!(md.contains("| r4 | 2026-12-16 | 10 | +0.00% | 0.0100 (machine: Y, 2 cores, AVX2) |"), "{md}");
        // A new presentation starts a new baseline: no change, no flag across it.
        let under = |r: PerfRecord, p: &str| PerfRecord { presented: Some(p.into()), ..r };
        let hp = vec![rec("a", "r1", 10), under(rec("a", "r2", 30), "P"), under(rec("a", "r3", 31), "P")];
        let md = markdown(&hp, 1.0, None);
        assert!(md.contains("| r2 | 2026-12-16 | 30 (new baseline, presented: P) | — |"), "{md}");
        assert!(md.contains("| r3 | 2026-12-16 | 31 | +3.33% |") && md.matches("▲ regression").count() == 1, "{md}");
        assert!(!svg("a", &hp, 1.0).unwrap().contains("+200.0%"), "no flag across the baseline change");
        assert_eq!(last_under(&hp, "a", None).unwrap().revision, "r1");
        assert_eq!(last_under(&hp, "a", Some("P")).unwrap().revision, "r3");
        let svg = svg("a", &h, 1.0).unwrap();
        assert!(svg.contains("+3.0%") && svg.starts_with("<svg"), "the regression is labelled on the plot");
    }

    #[test]
    fn today_is_a_civil_date() {
        let t = today();
        assert_eq!(t.len(), 10);
        let y: i32 = t[..4].parse().unwrap();
        assert!(y >= 2024, "{t}");
        assert!(t[5..7].parse::<u8>().unwrap() <= 12 && t[8..].parse::<u8>().unwrap() <= 31);
    }
}
