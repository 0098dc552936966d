//! The transcription of the paper's result tables (`reports/paper/tables.json`) against the
//! paper's LaTeX source (the folder `$QCREEP_PAPER_SOURCE` names; `.ci/run` gives it): every `tab:res-…` table, every row, every cell as printed,
//! with its line. The file was written by a one-off script; `parse_latex` reads the tables
//! again, independently.
use qcreep_reports::paper::{PaperTables, parse_headers, parse_latex};

/// The paper's LaTeX is not part of this repository: `$QCREEP_PAPER_SOURCE` names the folder that
/// holds it (the file `tables.json` names in `source`). Unset, the two tests that read it say so on
/// stderr and check nothing; set (as `.ci/run` does), a missing or unreadable file fails them.
fn seed() -> Option<String> {
    let Some(dir) = std::env::var_os("QCREEP_PAPER_SOURCE") else {
        eprintln!("NOT CHECKED: QCREEP_PAPER_SOURCE is not set, so the transcription is not compared with the paper's LaTeX (set it to the folder that holds the source)");
        return None;
    };
    let tables = PaperTables::bundled().expect("the bundled transcription parses");
    let path = std::path::Path::new(&dir).join(&tables.source);
    Some(std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e} (QCREEP_PAPER_SOURCE names a folder without the paper's LaTeX)", path.display())))
}

#[test]
fn transcription_matches_the_latex_cell_by_cell() {
    let Some(latex) = seed() else { return };
    let tables = PaperTables::bundled().unwrap();
    assert_eq!(tables.schema, "qcreep.paper/1");
    let parsed = parse_latex(&latex).unwrap();
    let mut failures = Vec::new();
    assert_eq!(parsed.len(), tables.tables.len(), "number of tab:res-… tables");
    for (label, line, rows) in &parsed {
        let Some(t) = tables.table(label) else {
            failures.push(format!("{label} (line {line}) is not transcribed"));
            continue;
        };
        if t.line != *line {
            failures.push(format!("{label}: label on line {line}, file says {}", t.line));
        }
        if t.rows.len() != rows.len() {
            failures.push(format!("{label}: {} rows in the LaTeX, {} transcribed", rows.len(), t.rows.len()));
        }
        for ((ds, metric, l, texts, pct), r) in rows.iter().zip(&t.rows) {
            let here = format!("{label} line {l} ({ds}, {metric})");
            if (&r.dataset, &r.metric, r.line, r.percent) != (ds, metric, *l, *pct) {
                failures.push(format!("{here}: transcribed as ({}, {}, line {}, percent {})", r.dataset, r.metric, r.line, r.percent));
            }
            if &r.text != texts {
                failures.push(format!("{here}: cells {:?}, transcribed {:?}", texts, r.text));
            }
            for (v, s) in r.values.iter().zip(texts) {
                if *v != s.parse::<f64>().unwrap() {
                    failures.push(format!("{here}: value {v} is not the printed {s}"));
                }
            }
            if r.levels != [0, 1, 2] {
                failures.push(format!("{here}: levels {:?}", r.levels));
            }
        }
    }
    assert!(failures.is_empty(), "{} mismatches:\n{}", failures.len(), failures.join("\n"));
}

/// What holds of the transcription without the LaTeX beside it.
#[test]
fn the_transcription_holds_the_cells_the_study_quotes_and_percentages_in_range() {
    let tables = PaperTables::bundled().unwrap();
    assert_eq!(tables.schema, "qcreep.paper/1");
    // The cells the discrepancy study quotes: level-2 MNIST test loss.
    assert_eq!(tables.value("tab:res-avg", "MNIST", "Test Loss", 2).map(|v| v.1), Some("0.125"));
    assert_eq!(tables.value("tab:res-avg-jax", "MNIST", "Test Loss", 2).map(|v| v.1), Some("1.69"));
    // Every average accuracy is a percentage in [0, 100].
    for t in tables.tables.iter().filter(|t| t.statistic.ends_with("average")) {
        for r in t.rows.iter().filter(|r| r.metric.contains("Accuracy")) {
            assert!(r.percent && r.values.iter().all(|v| (0.0..=100.0).contains(v)), "{} {} {}: {:?}", t.label, r.dataset, r.metric, r.values);
        }
    }
}

#[test]
fn scales_and_difference_direction_match_the_headers() {
    let Some(latex) = seed() else { return };
    let tables = PaperTables::bundled().unwrap();
    let mut failures = Vec::new();
    for (label, scale, diff) in parse_headers(&latex) {
        let Some(t) = tables.table(&label) else { continue };
        if t.scale != scale {
            failures.push(format!("{label}: header scale {scale}, file {}", t.scale));
        }
        let want = match diff.as_deref() {
            Some("test_metric-train_metric") => "test_minus_train",
            Some(f) => {
                failures.push(format!("{label}: unknown difference {f}"));
                continue;
            }
            None => t.statistic.as_str(),
        };
        if t.statistic != want || (diff.is_none() && t.statistic.contains("minus")) {
            failures.push(format!("{label}: header {diff:?}, statistic {}", t.statistic));
        }
    }
    // The standard-deviation tables are printed ×10⁻³; the difference tables are test − train:
    // FashionMNIST level 0, 0.476 − 0.350 = 0.126 ≈ 0.125 as printed.
    assert_eq!(tables.table("tab:res-std").map(|t| t.scale), Some(1e-3));
    let avg = |m: &str| tables.value("tab:res-avg", "FashionMNIST", m, 0).unwrap().0;
    let d = tables.value("tab:res-train-test-diff", "FashionMNIST", "Loss", 0).unwrap().0;
    assert!((avg("Test Loss") - avg("Train Loss") - d).abs() < 2e-3, "test − train {} vs printed {d}", avg("Test Loss") - avg("Train Loss"));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_mistyped_cell_is_reported_with_its_line() {
    let tex = "\\caption{\\label{tab:res-x} x}\n\\begin{tabular}{lcccc}\n\\multirow{2}{*}{MNIST}&\\textrm{Loss} & 0.1 & 0,2 & 0.3\\\\\n\\end{tabular}\n";
    let e = parse_latex(tex).unwrap_err();
    assert_eq!(e.to_string(), "line 3: cell \"0,2\" is not a number");
}
