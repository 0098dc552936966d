//! The paper's published result tables, as data: `reports/paper/tables.json`.
//!
//! ## `qcreep.paper/1`
//! ```text
//! { "schema": "qcreep.paper/1",
//!   "source": "<file>",   // the paper's LaTeX file the values were transcribed from
//!   "paper": "<citation>",
//!   "tables": [ { "label": "tab:res-avg",     // the LaTeX \label
//!                 "framework": "pytorch" | "jax",
//!                 "statistic": "average" | "standard_deviation" | "test_minus_train"
//!                            | "first_iteration_average",
//!                 "scale": f64,                // the printed cells times this are the values
//!                                              // (1e-3 for the "(×10⁻³)" std tables)
//!                 "line": usize,               // line of the \label in the source
//!                 "rows": [ { "dataset": "MNIST" | "FashionMNIST" | "CIFAR-10",
//!                             "metric": "Train Loss" | "Test Loss" | "Train Accuracy"
//!                                     | "Test Accuracy" | "Loss" | "Accuracy",
//!                             "line": usize,   // the row's line in the source (provenance)
//!                             "levels": [0, 1, 2],
//!                             "values": [f64; 3],
//!                             "percent": bool, // the cells carry a "%" sign in the paper
//!                             "text": [str; 3] // the cells as printed (trailing zeros kept)
//!                           } ] } ] }
//! ```
//! Values are exactly as printed (multiply by `scale` for the quantity): accuracies with
//! `percent` are percentages; the standard-deviation and difference tables print accuracies
//! without a `%`, as fractions (the difference table's accuracy rows equal the differences of the
//! average table's percentages divided by 100, e.g. FashionMNIST level 0: 83.6 − 87.6 → −0.0393).
//! The "train-test-diff" tables' column header is `test_metric-train_metric`: they hold
//! test − train, which is what `test_minus_train` says (their labels notwithstanding).
//! [`parse_latex`] reads the same tables out of the LaTeX independently of the script that wrote
//! the file, and `reports/tests/paper.rs` holds the two against each other.
use serde::{Deserialize, Serialize};

/// The committed transcription (`reports/paper/tables.json`), built into the binary.
pub const BUNDLED: &str = include_str!("../paper/tables.json");

/// All transcribed tables.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PaperTables {
    /// `qcreep.paper/1`.
    pub schema: String,
    /// The LaTeX file, relative to the shared folder.
    pub source: String,
    /// Citation.
    pub paper: String,
    /// The tables.
    pub tables: Vec<PaperTable>,
}

/// One result table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PaperTable {
    /// The LaTeX `\label`.
    pub label: String,
    /// `pytorch` or `jax`.
    pub framework: String,
    /// What the cells are (module docs).
    pub statistic: String,
    /// The printed cells times `scale` are the values (module docs).
    pub scale: f64,
    /// Line of the label in the source.
    pub line: usize,
    /// Rows in the paper's order.
    pub rows: Vec<PaperRow>,
}

/// One row: a dataset and metric over the replacement levels.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PaperRow {
    /// Dataset as the paper names it.
    pub dataset: String,
    /// Metric as the paper names it.
    pub metric: String,
    /// Line in the source.
    pub line: usize,
    /// Replacement levels of the columns.
    pub levels: Vec<u8>,
    /// The values.
    pub values: Vec<f64>,
    /// The cells carry a `%`.
    pub percent: bool,
    /// The cells as printed.
    pub text: Vec<String>,
}

impl PaperTables {
    /// The bundled transcription.
    pub fn bundled() -> Result<Self, serde_json::Error> {
        serde_json::from_str(BUNDLED)
    }

    /// The table with a label.
    pub fn table(&self, label: &str) -> Option<&PaperTable> {
        self.tables.iter().find(|t| t.label == label)
    }

    /// One published value: `(value, as printed)`.
    pub fn value(&self, label: &str, dataset: &str, metric: &str, level: u8) -> Option<(f64, &str)> {
        let row = self.table(label)?.rows.iter().find(|r| r.dataset == dataset && r.metric == metric)?;
        let i = row.levels.iter().position(|&l| l == level)?;
        Some((row.values[i], row.text[i].as_str()))
    }
}

/// What went wrong reading a table out of the LaTeX, with the line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LatexError {
    /// A row's cell is not a number.
    #[error("line {line}: cell {cell:?} is not a number")]
    Cell {
        /// 1-based line.
        line: usize,
        /// The cell.
        cell: String,
    },
    /// A row without a dataset before it.
    #[error("line {line}: a row before any \\multirow dataset name")]
    NoDataset {
        /// 1-based line.
        line: usize,
    },
    /// A table that never ends.
    #[error("line {line}: table {label} has no \\end{{tabular}}")]
    Unterminated {
        /// 1-based line of the label.
        line: usize,
        /// The label.
        label: String,
    },
}

/// The `tab:res-…` label on a line, if any.
fn result_label(line: &str) -> Option<String> {
    let start = line.find("\\label{tab:res-")?;
    let rest = &line[start + "\\label{".len()..];
    Some(rest[..rest.find('}').unwrap_or(rest.len())].to_string())
}

/// The header of every `tab:res-…` table: `(label, scale, difference)`: the `$\times 10^{k}$`
/// factor of its cells (1 when there is none) and the difference formula of its header
/// (`test_metric-train_metric`), if any.
pub fn parse_headers(tex: &str) -> Vec<(String, f64, Option<String>)> {
    let lines: Vec<&str> = tex.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let Some(label) = result_label(l) else { continue };
        let (mut scale, mut diff) = (1.0, None);
        for t in lines[i + 1..].iter().take_while(|t| !t.contains("\\midrule")) {
            if let Some(k) = t.find("\\times 10^{") {
                let e = &t[k + "\\times 10^{".len()..];
                if let Ok(p) = e[..e.find('}').unwrap_or(e.len())].parse::<i32>() {
                    scale = 10f64.powi(p);
                }
            }
            if let Some(k) = t.find("\\texttt{") {
                let e = &t[k + "\\texttt{".len()..];
                let f = e[..e.find('}').unwrap_or(e.len())].replace("\\_", "_");
                if f.contains('-') {
                    diff = Some(f);
                }
            }
        }
        out.push((label, scale, diff));
    }
    out
}

/// Every table labelled `tab:res-…` in the LaTeX source: `(label, line, rows)`, rows as
/// `(dataset, metric, line, cells as printed)` with `\textbf{}` and `\%` removed, and whether
/// the cells had a `%`.
#[allow(clippy::type_complexity)]
pub fn parse_latex(tex: &str) -> Result<Vec<(String, usize, Vec<(String, String, usize, Vec<String>, bool)>)>, LatexError> {
    let lines: Vec<&str> = tex.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let Some(label) = result_label(l) else { continue };
        let mut rows = Vec::new();
        let mut dataset: Option<String> = None;
        let mut j = i + 1;
        loop {
            let Some(t) = lines.get(j) else {
                return Err(LatexError::Unterminated { line: i + 1, label });
            };
            if t.contains("\\end{tabular}") {
                break;
            }
            if let Some(m) = t.find("\\textrm{") {
                let head = &t[..m];
                if let Some(k) = head.find("\\multirow{") {
                    // \multirow{n}{*}{Dataset}&
                    let after = &head[k..];
                    let name = after.rsplit_once('{').map(|(_, x)| x).unwrap_or("");
                    dataset = Some(name.trim_end_matches('&').trim_end_matches('}').to_string());
                }
                let body = &t[m + "\\textrm{".len()..];
                let close = body.find('}').unwrap_or(body.len());
                let metric = body[..close].to_string();
                let cells: Vec<&str> = body[close + 1..].trim().trim_end_matches("\\\\").split('&').skip(1).collect();
                let mut texts = Vec::new();
                let mut pct = false;
                for c in cells {
                    let c = c.trim().trim_end_matches("\\\\").trim();
                    let c = c.strip_prefix("\\textbf{").and_then(|x| x.strip_suffix('}')).unwrap_or(c).trim();
                    let (c, p) = match c.strip_suffix("\\%") {
                        Some(x) => (x.trim(), true),
                        None => (c, false),
                    };
                    pct |= p;
                    c.parse::<f64>().map_err(|_| LatexError::Cell { line: j + 1, cell: c.to_string() })?;
                    texts.push(c.to_string());
                }
                let ds = dataset.clone().ok_or(LatexError::NoDataset { line: j + 1 })?;
                rows.push((ds, metric, j + 1, texts, pct));
            }
            j += 1;
        }
        out.push((label, i + 1, rows));
    }
    Ok(out)
}
