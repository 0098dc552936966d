//! Tidy CSV tables beside the JSON reports, for the tools results are usually loaded with
//! (pandas' `read_csv`, R's `read.csv`, a spreadsheet): one header line, one row an observation,
//! one column a variable, RFC 4180 quoting (a field holding a comma, a quote or a line break is
//! quoted, its quotes doubled), `\n` line ends.
//!
//! Numbers are written as Rust's `{:?}` writes an `f64`: the shortest decimal that reads back as
//! the same float (`0.8085`, `2.896201078838295e-9`), so a value parsed from the CSV equals the
//! JSON report's to the bit; `NaN`, `inf` and `-inf` as such (pandas and R read all three). A
//! missing value is an empty field (pandas: `NaN`, R: `NA`).
//!
//! # `epochs.csv` of a study (`qcreep study collect`: [`study_epochs`])
//! One row per epoch of every cell, finished or in progress, and of every distinct run the
//! authors logged for a dataset and level the study has, up to the last epoch its cells reached
//! there:
//!
//! | column | meaning |
//! | --- | --- |
//! | `source` | `qcreep`, `authors-pytorch` or `authors-jax` |
//! | `status` | `finished` or `in-progress` (a cell), `log` (an authors' run) |
//! | `id` | the cell's id (`fashion-mnist/level2/torch/seed1`); the authors' log file's name |
//! | `dataset`, `level` | `mnist`, `fashion-mnist`, `cifar10`; 0, 1, 2 |
//! | `variant`, `anchor`, `factor` | the cell's variant (`torch+param_dtype`), its anchor, the flipped factor (empty for an anchor); the authors': `authors-pytorch` or `authors-jax`, the rest empty |
//! | `seed` | the cell's seed; empty for the authors' runs (their repetition is in the file name) |
//! | `epoch` | 1-based |
//! | `train_loss`, `train_acc`, `test_loss`, `test_acc` | as in `study.json`: accuracies as fractions |
//! | `psi_norm`, `unitarity`, `hermiticity` | the drift after the epoch (`study.json`'s cells); empty where the level has no such layer, and for the authors |
//! | `logit_range`, `ce_floor_unit`, `ce_floor`, `readout_scale` | the level-2 readout after the epoch ([`crate::study::ReadoutRecord`]); empty below level 2, in epochs run before it was recorded, and for the authors; `readout_scale` only for a run with a learnable scale |
//! | `revision` | the binary that trained the epoch, where recorded |
//!
//! The authors' series are those the report compares with: each run of a dataset and level cut
//! to the shortest run's length, byte-identical copies counted once
//! ([`crate::study::author_logs`]), and here up to the last epoch a cell of the study reached at
//! that dataset and level (their whole logs are in `fixtures/`).
use crate::study::{AuthorLog, CellRecord, EpochRecord, StudyReport};

/// A table of `N` columns, built row by row and rendered as CSV ([`Table::render`]). The arity is
/// in the type, so a row cannot have a column more or less than the header.
#[derive(Debug, Clone, PartialEq)]
pub struct Table<const N: usize> {
    header: [&'static str; N],
    rows: Vec<[String; N]>,
}

impl<const N: usize> Table<N> {
    /// An empty table with these column names.
    pub fn new(header: [&'static str; N]) -> Self {
        Self { header, rows: Vec::new() }
    }

    /// Append a row (fields as [`text`], [`number`] or [`missing`] make them).
    pub fn push(&mut self, row: [String; N]) {
        self.rows.push(row);
    }

    /// Rows so far.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The CSV text: the header, then the rows, each line ended by `\n`.
    pub fn render(&self) -> String {
        let header = self.header.map(text);
        let mut out = String::new();
        for fields in std::iter::once(&header).chain(&self.rows) {
            out.push_str(&fields.join(","));
            out.push('\n');
        }
        out
    }
}

/// A text field, quoted where it must be (a comma, a quote, a line break, or leading or trailing
/// space, which some readers strip).
pub fn text(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) || s.starts_with(' ') || s.ends_with(' ') { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// A number field (module docs: the shortest decimal that reads back to the same `f64`).
pub fn number(x: f64) -> String {
    format!("{x:?}")
}

/// A number or, for `None`, an empty field.
pub fn maybe(x: Option<f64>) -> String {
    x.map(number).unwrap_or_default()
}

/// An empty field.
pub fn missing() -> String {
    String::new()
}

/// The columns of a study's `epochs.csv` (module docs).
pub const STUDY_EPOCH_COLUMNS: [&str; 22] = [
    "source",
    "status",
    "id",
    "dataset",
    "level",
    "variant",
    "anchor",
    "factor",
    "seed",
    "epoch",
    "train_loss",
    "train_acc",
    "test_loss",
    "test_acc",
    "psi_norm",
    "unitarity",
    "hermiticity",
    "logit_range",
    "ce_floor_unit",
    "ce_floor",
    "readout_scale",
    "revision",
];

fn cell_rows(t: &mut Table<22>, c: &CellRecord, status: &str) {
    for e in &c.epochs {
        let EpochRecord { epoch, train_loss, test_loss, train_acc, test_acc, drift, readout, revision } = e;
        let r = readout.as_ref();
        t.push([
            text("qcreep"),
            text(status),
            text(&c.id),
            text(&c.dataset),
            c.level.to_string(),
            text(&c.variant),
            text(&c.anchor),
            c.factor.as_deref().map(text).unwrap_or_default(),
            c.seed.to_string(),
            epoch.to_string(),
            number(*train_loss),
            number(*train_acc),
            number(*test_loss),
            number(*test_acc),
            maybe(drift.psi_norm),
            maybe(drift.unitarity),
            maybe(drift.hermiticity),
            maybe(r.map(|r| r.logit_range)),
            maybe(r.map(|r| r.ce_floor_unit)),
            maybe(r.map(|r| r.ce_floor)),
            maybe(r.and_then(|r| r.scale)),
            revision.as_deref().map(text).unwrap_or_default(),
        ]);
    }
}

/// A study's `epochs.csv` (module docs): its finished cells in index order, then its cells in
/// progress, then the authors' runs of each dataset and level the study has (finished or in
/// progress), in `logs`' order, up to the last epoch a cell of that dataset and level reached.
pub fn study_epochs(report: &StudyReport, logs: &[AuthorLog]) -> Table<22> {
    let mut t = Table::new(STUDY_EPOCH_COLUMNS);
    for c in &report.cells {
        cell_rows(&mut t, c, "finished");
    }
    for c in &report.in_progress {
        cell_rows(&mut t, &c.as_record(), "in-progress");
    }
    // The last epoch a cell of a dataset and level reached (0: the study has none).
    let reached = |ds: &str, level: u8| {
        let finished = report.cells.iter().map(|c| (&c.dataset, c.level, c.epochs.len()));
        finished.chain(report.in_progress.iter().map(|c| (&c.dataset, c.level, c.epochs.len()))).filter(|(d, l, _)| *d == ds && *l == level).map(|(_, _, n)| n).max().unwrap_or(0)
    };
    for log in logs {
        let horizon = reached(&log.dataset, log.level);
        let source = format!("authors-{}", log.framework);
        let series = |m: &str, run: usize| log.per_run.get(m).and_then(|r| r.get(run));
        for run in 0..log.runs {
            let name = log.files.get(run).cloned().unwrap_or_else(|| format!("run {}", run + 1));
            let len = ["train_loss", "train_acc", "test_loss", "test_acc"].iter().filter_map(|m| series(m, run).map(Vec::len)).max().unwrap_or(0).min(horizon);
            for e in 0..len {
                let at = |m: &str| maybe(series(m, run).and_then(|s| s.get(e)).copied());
                // The columns in STUDY_EPOCH_COLUMNS' order, as `cell_rows` writes them; the
                // authors' logs have no anchor, factor, seed, drift, readout or revision.
                t.push([
                    text(&source),
                    text("log"),
                    text(&name),
                    text(&log.dataset),
                    log.level.to_string(),
                    text(&source),
                    missing(),
                    missing(),
                    missing(),
                    (e + 1).to_string(),
                    at("train_loss"),
                    at("train_acc"),
                    at("test_loss"),
                    at("test_acc"),
                    missing(),
                    missing(),
                    missing(),
                    missing(),
                    missing(),
                    missing(),
                    missing(),
                    missing(),
                ]);
            }
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_follows_rfc_4180() {
        let cases = [("plain", "plain"), ("a,b", "\"a,b\""), ("say \"hi\"", "\"say \"\"hi\"\"\""), ("two\nlines", "\"two\nlines\""), (" padded", "\" padded\""), ("", "")];
        let failures: Vec<String> = cases.iter().filter(|(s, want)| text(s) != *want).map(|(s, want)| format!("{s:?}: {} (expected {want})", text(s))).collect();
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn numbers_read_back_to_the_bit() {
        let mut failures = Vec::new();
        for x in [0.8085, 0.1 + 0.2, 2.896201078838295e-9, 1e300, -0.0, 1.0, 78.0566635131836, f64::MIN_POSITIVE, 5e-324] {
            let s = number(x);
            match s.parse::<f64>() {
                Ok(y) if y.to_bits() == x.to_bits() => {}
                other => failures.push(format!("{x:e} → {s:?} → {other:?}")),
            }
        }
        for (x, want) in [(f64::NAN, "NaN"), (f64::INFINITY, "inf"), (f64::NEG_INFINITY, "-inf")] {
            if number(x) != want {
                failures.push(format!("{x} → {:?}, expected {want}", number(x)));
            }
        }
        assert_eq!(maybe(None), "");
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn a_table_renders_its_header_and_rows() {
        let mut t = Table::new(["name", "value"]);
        assert!(t.is_empty());
        t.push([text("a, b"), number(0.5)]);
        t.push([text("c"), missing()]);
        assert_eq!(t.len(), 2);
        assert_eq!(t.render(), "name,value\n\"a, b\",0.5\nc,\n");
    }
}
