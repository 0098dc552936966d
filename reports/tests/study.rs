//! The study's statistics, effects, conclusion, report and plots, on synthetic cells whose
//! answers are known: a factor that shifts every seed by a constant, one that adds only noise,
//! one that does not act at all.
use qcreep_reports::plot::XAxis::Epochs;
use qcreep_reports::study::{CellRecord, DriftRecord, EpochRecord, build, conclusion, dataset_levels, markdown, mean_std, provenance, t975, t_interval};

fn cell(index: usize, level: u8, variant: &str, seed: u64, test_loss: [f64; 2], unitarity: Option<f64>) -> CellRecord {
    let (anchor, factor) = match variant.split_once('+') {
        Some((a, f)) => (a.to_string(), Some(f.to_string())),
        None => (variant.to_string(), None),
    };
    let epochs = test_loss
        .iter()
        .enumerate()
        .map(|(e, &l)| EpochRecord { epoch: e + 1, train_loss: l * 0.9, test_loss: l, train_acc: 1.0 - l / 4.0, test_acc: 1.0 - l / 3.0, drift: DriftRecord { psi_norm: unitarity, unitarity, hermiticity: unitarity.map(|u| 2.0 * u) }, readout: None, revision: None })
        .collect();
    CellRecord {
        schema: qcreep_reports::study::CELL_SCHEMA.into(),
        study: "synthetic".into(),
        revision: "r".into(),
        index,
        id: format!("fashion-mnist/level{level}/{variant}/seed{seed}"),
        dataset: "fashion-mnist".into(),
        level,
        variant: variant.into(),
        anchor,
        factor,
        seed,
        config: serde_json::json!({}),
        data: serde_json::json!([]),
        initial_drift: DriftRecord::default(),
        epochs,
        seconds: Some(1.0 + index as f64),
        cpu_seconds: None,
    }
}

/// Level 2, seeds 1–4: `param_dtype` adds +1.0 to every seed's loss, `init` adds zero-mean
/// noise, `train_acc` is bit-identical to the anchor.
fn synthetic() -> Vec<CellRecord> {
    let base = [0.9, 0.7, 0.8, 0.75];
    let noise = [0.05, -0.04, 0.03, -0.05];
    let mut v = Vec::new();
    for (s, (&b, &n)) in base.iter().zip(&noise).enumerate() {
        let seed = s as u64 + 1;
        v.push(cell(v.len(), 2, "torch", seed, [b + 0.2, b], Some(1e-3)));
        v.push(cell(v.len(), 2, "torch+param_dtype", seed, [b + 1.2, b + 1.0], Some(1e-6)));
        v.push(cell(v.len(), 2, "torch+init", seed, [b + 0.2 + n, b + n], Some(1e-3)));
        v.push(cell(v.len(), 2, "torch+train_acc", seed, [b + 0.2, b], Some(1e-3)));
    }
    v
}

#[test]
fn t_quantiles_and_intervals() {
    // Table values (two-sided 95%) and the large-df formula near the normal quantile.
    let mut failures = Vec::new();
    for (df, want) in [(1, 12.706), (2, 4.303), (4, 2.776), (30, 2.042), (1000, 1.962)] {
        if (t975(df) - want).abs() > 2e-3 {
            failures.push(format!("t975({df}) = {}, expected {want}", t975(df)));
        }
    }
    assert!(t975(0).is_nan());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
    assert!((m - 2.5).abs() < 1e-15 && (s - (5.0f64 / 3.0).sqrt()).abs() < 1e-15, "mean {m}, sample std {s}");
    let (m, ci) = t_interval(&[1.0, 2.0, 3.0, 4.0]);
    let h = t975(3) * (5.0f64 / 3.0).sqrt() / 2.0;
    let (lo, hi) = ci.unwrap();
    assert!((lo - (m - h)).abs() < 1e-12 && (hi - (m + h)).abs() < 1e-12, "interval [{lo}, {hi}], expected {m} ± {h}");
    assert!(t_interval(&[3.0]).1.is_none(), "one value has no interval");
}

#[test]
fn effects_pair_by_seed_and_the_conclusion_names_the_factor() {
    let r = build("synthetic", serde_json::json!({}), &synthetic().iter().map(|c| c.id.clone()).collect::<Vec<_>>(), synthetic());
    assert!(r.cells.iter().all(|c| c.seconds.is_none()), "wall times are left out of study.json");
    let find = |f: &str, m: &str, at: &str| r.effects.iter().find(|e| e.factor == f && e.metric == m && e.at == at).unwrap_or_else(|| panic!("no effect {f} {m} {at}"));
    let mut failures = Vec::new();
    // A constant shift: raw mean difference exactly the shift; on the log scale the test sees a
    // ratio that differs from 1 (Holm-adjusted over the family).
    let d = find("param_dtype", "test_loss", "final");
    if (d.mean_diff - 1.0).abs() > 1e-12 || !d.separates() || d.n != 4 || !d.log_scale || d.verdict != "moves it" {
        failures.push(format!("param_dtype: {d:?}"));
    }
    let d = find("param_dtype", "test_loss", "first");
    if (d.mean_diff - 1.0).abs() > 1e-12 {
        failures.push(format!("param_dtype first epoch: {d:?}"));
    }
    // Zero-mean noise: an interval around 0.
    let i = find("init", "test_loss", "final");
    if i.separates() || i.no_effect() || i.identical || (i.mean_diff - (-0.0025)).abs() > 1e-12 || i.verdict != "inconclusive" {
        failures.push(format!("init: {i:?}"));
    }
    let t = find("train_acc", "test_loss", "final");
    if !t.identical || t.mean_diff != 0.0 || t.decision.is_some() || !t.no_effect() {
        failures.push(format!("train_acc: {t:?}"));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let c = &r.conclusion;
    // Two epochs: the first-epoch and the final gap separately, loss and accuracy each.
    assert_eq!(c.len(), 4, "{c:?}");
    assert!(c[2].starts_with("fashion-mnist, level 2, after the last epoch (2), test loss: Moves it: `param_dtype` (from the torch anchor ×"), "{}", c[2]);
    assert!(c[2].contains("No effect within a ratio of 1.1: `train_acc` (does not act here)") && c[2].contains("Inconclusive: `init` (from the torch anchor ×0.99"), "{}", c[2]);
    assert!(c[2].contains("The paper's conjecture (the gap is initialisation) is not supported here: `param_dtype` moves it, while `init`'s effect is inconclusive"), "{}", c[2]);
    // Accuracy: the constant loss shift is a constant accuracy shift of −1/3, no spread at all.
    assert!(c[3].contains("Moves it: `param_dtype` (from the torch anchor -33.33 pt [-33.33, -33.33], p_Holm < 1e-6, moves it)"), "{}", c[3]);
    assert!(c[0].starts_with("fashion-mnist, level 2, after epoch 1, test loss"), "{}", c[0]);
    // Drift aggregates: the variant with real parameters stays unitary.
    let g = r.groups.iter().find(|g| g.variant == "torch+param_dtype").unwrap();
    assert_eq!(g.metrics["unitarity"].mean, [1e-6, 1e-6]);
    assert_eq!(g.seeds, [1, 2, 3, 4]);
}

#[test]
fn the_gap_its_share_and_the_smoke_test_line() {
    // Both anchors, 3 seeds, one epoch: jax − torch = +1.0 in test loss; flipping `protocol` on
    // the torch anchor moves it by +0.8 (80% of the gap), on the jax anchor by −0.9 (90%);
    // `init` adds zero-mean noise.
    let mut v = Vec::new();
    let noise = [0.01, -0.02, 0.01];
    for seed in 1..=3u64 {
        let n = noise[seed as usize - 1];
        for (variant, l) in [("torch", 1.0), ("torch+protocol", 1.8), ("torch+init", 1.0 + 3.0 * n), ("jax", 2.0), ("jax+protocol", 1.1), ("jax+init", 2.0 - 2.0 * n)] {
            let mut c = cell(v.len(), 2, variant, seed, [l + n, 0.0], None);
            c.epochs.truncate(1);
            v.push(c);
        }
    }
    let full = serde_json::json!({"limit_train": null, "limit_test": null, "epochs": 1});
    let (effects, gaps) = qcreep_reports::study::analyse(&v);
    let c = conclusion(&effects, &gaps, &v, &full);
    // On the log scale: the gap is ln 2 (a ratio of 2), the torch anchor's protocol effect
    // ln 1.8 (85% of it), the jax anchor's ln(1.1/2) (86%); each share with a Fieller interval.
    assert!(c[0].starts_with("fashion-mnist, level 2, after the first (and only) epoch, test loss: the anchors differ: jax vs torch ×2.0"), "{}", c[0]);
    assert!(c[0].contains("Moves it: `protocol` (from the torch anchor ×1.80") && c[0].contains("; 85% of the gap [") && c[0].contains("; 86% of the gap ["), "{}", c[0]);
    let share = effects.iter().find(|e| e.anchor == "torch" && e.factor == "protocol" && e.metric == "test_loss").unwrap().gap_share.unwrap();
    assert!(share.1 < share.0 && share.0 < share.2 && share.2 - share.1 < 0.2, "a tight Fieller interval around the share: {share:?}");
    // `init` adds noise of a few percent at 3 seeds: neither shown nor excluded.
    assert!(c[0].contains("Inconclusive: `init`") || c[0].contains("No effect within a ratio of 1.1: `init`"), "{}", c[0]);
    // A subsampled design says first that it is a smoke test, with the jax protocol's steps.
    let quick = serde_json::json!({"limit_train": 2000, "limit_test": 1000, "epochs": 3});
    let c = conclusion(&effects, &gaps, &v, &quick);
    assert!(c[0].starts_with("Smoke test, not a finding: 2000 training images × 3 epochs give the jax protocol (batch 1000) 6 optimizer steps"), "{}", c[0]);
    assert!(qcreep_reports::study::smoke_test(&full).is_none());
}

#[test]
fn nothing_separates_is_said() {
    // Two seeds whose differences have opposite signs.
    let cells = vec![cell(0, 0, "jax", 1, [1.0, 0.5], None), cell(1, 0, "jax+init", 1, [1.1, 0.6], None), cell(2, 0, "jax", 2, [1.0, 0.5], None), cell(3, 0, "jax+init", 2, [0.9, 0.4], None)];
    let r = build("s", serde_json::json!({}), &cells.iter().map(|c| c.id.clone()).collect::<Vec<_>>(), cells);
    let c = conclusion(&r.effects, &r.gaps, &r.cells, &r.design);
    assert!(c[0].contains("No factor moves it (Holm-adjusted).") && c[0].contains("Inconclusive: `init`"), "{}", c[0]);
    assert!(r.groups[0].metrics.get("unitarity").is_none(), "level 0 has no drift series");
}

#[test]
fn missing_cells_are_listed_and_the_report_has_the_paper_beside_ours() {
    let mut cells = synthetic();
    let planned: Vec<String> = cells.iter().map(|c| c.id.clone()).collect();
    cells.pop();
    let r = build("synthetic", serde_json::json!({"datasets": ["fashion-mnist"], "levels": [2], "seeds": [1, 2, 3, 4], "epochs": 2, "limit_train": 100, "limit_test": null, "subset_seed": 5, "device": "flex", "dtype": "f32"}), &planned, cells);
    assert_eq!(r.missing, [planned.last().unwrap().clone()]);
    let paper = qcreep_reports::paper::PaperTables::bundled().unwrap();
    let md = markdown(&r, &paper, &[], &["plots/x.svg".into()], "qcreep study --preset x", &qcreep_reports::reproduce::markdown(&r.reproduction, &r));
    let mut failures = Vec::new();
    for want in [
        "**Incomplete: 1 cells missing**",
        "### PyTorch (`tab:res-avg`) vs the torch anchor",
        "### JAX (`tab:res-avg-jax`) vs the jax anchor",
        "tab:res-avg-torch-first-iter",
        "| FashionMNIST | Test Loss | — (",
        "![plots/x.svg](plots/x.svg)",
        "## Unitarity and normalisation drift",
    ] {
        if !md.contains(want) {
            failures.push(want);
        }
    }
    let row = |label: &str| paper.tables.iter().find(|t| t.label == label).unwrap().rows.iter().find(|r| r.dataset == "FashionMNIST" && r.metric == "Test Loss").unwrap().text.clone();
    let paper_v = |label: &str| row(label)[2].clone();
    // Like with like: 2 epochs are not the paper's 50, so its final table has nothing of ours
    // beside it; its first-epoch table has our epoch 1 (the synthetic base losses + 0.2).
    let fin = row("tab:res-avg");
    if !md.contains(&format!("| FashionMNIST | Test Loss | — ({}) | — ({}) | — ({}) |", fin[0], fin[1], fin[2])) {
        failures.push("the paper's final table beside a 2-epoch study: ours must be —");
    }
    let first = format!("**{:.3}** ({})", (0.9 + 0.7 + 0.8 + 0.75) / 4.0 + 0.2, paper_v("tab:res-avg-torch-first-iter"));
    if !md.contains(&first) {
        failures.push("our level-2 torch epoch-1 test loss beside the paper's first-epoch table");
    }
    if !md.contains("Horizon: no cell at the paper's horizon") {
        failures.push("the horizon sentence");
    }
    assert!(failures.is_empty(), "missing from report.md: {failures:?}\n{md}");
}

#[test]
fn the_report_says_which_binary_trained_which_epochs() {
    let design = serde_json::json!({"datasets": ["fashion-mnist"], "levels": [2], "seeds": [1, 2, 3, 4], "epochs": 2, "limit_train": 100, "limit_test": null, "subset_seed": 5, "device": "flex", "dtype": "f32"});
    let planned: Vec<String> = synthetic().iter().map(|c| c.id.clone()).collect();
    let paper = qcreep_reports::paper::PaperTables::bundled().unwrap();
    // Records made before epochs carried a revision: no line, and the header says which binary
    // finished the cells, not that it trained them.
    let r = build("synthetic", design.clone(), &planned, synthetic());
    assert_eq!(provenance(&r), None);
    let md = markdown(&r, &paper, &[], &[], "qcreep study collect D", "");
    assert!(md.contains("from cells finished at revision `r`") && !md.contains("Epochs by the binary"), "{}", &md[..600.min(md.len())]);
    // Cell 0 resumed across two binaries, cell 1 by one, cell 2 with its first epoch unrecorded.
    let mut cells = synthetic();
    cells[0].epochs[0].revision = Some("aaa".into());
    cells[0].epochs[1].revision = Some("bbb".into());
    for e in &mut cells[1].epochs {
        e.revision = Some("aaa".into());
    }
    cells[2].epochs[1].revision = Some("bbb".into());
    let r = build("synthetic", design, &planned, cells);
    let want = "`aaa` cell 0 epoch 1, cell 1 epochs 1–2; `bbb` cell 0 epoch 2, cell 2 epoch 2; `not recorded` cell 2 epoch 1; 13 cells with no epoch's revision recorded";
    assert_eq!(provenance(&r).as_deref(), Some(want));
    let md = markdown(&r, &paper, &[], &[], "qcreep study collect D", "");
    assert!(md.contains(&format!("Epochs by the binary that trained them: {want}.")), "{}", &md[..900.min(md.len())]);
    // The revision survives study.json's round trip (restore and collect read it back).
    let back: qcreep_reports::study::StudyReport = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
    assert_eq!(provenance(&back).as_deref(), Some(want));
}

#[test]
fn a_study_with_one_run_an_anchor_reads_back() {
    // One seed of each anchor: the gap between them has no standard error, df or interval
    // (NaN, which serde_json writes as null); study.json must still read back.
    let design = serde_json::json!({"datasets": ["fashion-mnist"], "levels": [2], "seeds": [1], "epochs": 2, "limit_train": 100, "limit_test": null, "subset_seed": 5, "device": "flex", "dtype": "f32"});
    let cells = vec![cell(0, 2, "torch", 1, [1.1, 0.9], Some(1e-3)), cell(1, 2, "jax", 1, [2.1, 1.8], Some(1e-6))];
    let planned: Vec<String> = cells.iter().map(|c| c.id.clone()).collect();
    let r = build("one-seed", design, &planned, cells);
    assert!(!r.gaps.is_empty() && r.gaps.iter().all(|g| g.se.is_nan() && g.ci.0.is_nan()), "gaps: {:?}", r.gaps);
    let text = serde_json::to_string(&r).unwrap();
    assert!(text.contains("\"se\":null"), "NaN is written as null");
    let back: qcreep_reports::study::StudyReport = serde_json::from_str(&text).unwrap_or_else(|e| panic!("study.json with one run an anchor does not read back: {e}"));
    let g = &back.gaps[0];
    assert!(g.se.is_nan() && g.df.is_nan() && g.ci.0.is_nan() && g.ci.1.is_nan() && g.estimate == r.gaps[0].estimate, "read back: {g:?}");
    // Two seeds of one anchor, one of the other: the gap still has no interval, and the report
    // says so instead of printing `[NaN, NaN]` (final-level2 did, once cell 1 finished).
    let design = serde_json::json!({"datasets": ["fashion-mnist"], "levels": [2], "seeds": [1, 2], "epochs": 2, "limit_train": 100, "limit_test": null, "subset_seed": 5, "device": "flex", "dtype": "f32"});
    let cells = vec![cell(0, 2, "torch", 1, [1.1, 0.9], Some(1e-3)), cell(1, 2, "torch", 2, [1.2, 0.8], Some(1e-3)), cell(2, 2, "jax", 1, [2.1, 1.8], Some(1e-6))];
    let planned: Vec<String> = cells.iter().map(|c| c.id.clone()).collect();
    let r = build("two-and-one", design, &planned, cells);
    let paper = qcreep_reports::paper::PaperTables::bundled().unwrap();
    let md = markdown(&r, &paper, &[], &[], "qcreep study collect D", "");
    assert!(!md.contains("NaN") && md.contains("(one seed on a side: no interval)"), "{}", &md[..1500.min(md.len())]);
}

/// Render an SVG and count pixels close to a colour.
fn pixels_near(svg: &str, rgb: (u8, u8, u8)) -> usize {
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default()).expect("the SVG parses");
    let size = tree.size().to_int_size();
    let mut pix = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pix.as_mut());
    pix.pixels().iter().filter(|p| (p.red() as i32 - rgb.0 as i32).abs() < 30 && (p.green() as i32 - rgb.1 as i32).abs() < 30 && (p.blue() as i32 - rgb.2 as i32).abs() < 30 && p.alpha() > 200).count()
}

#[test]
fn every_plot_renders_with_its_curves() {
    use qcreep_reports::plot::{curves, panels};
    let cells = synthetic();
    let refs: Vec<&CellRecord> = cells.iter().collect();
    let mut log = qcreep_reports::study::AuthorLog { framework: "pytorch".into(), dataset: "fashion-mnist".into(), level: 2, runs: 1, files: Vec::new(), duplicates: Vec::new(), per_run: Default::default() };
    log.per_run.insert("test_loss".into(), vec![vec![1.4, 1.2, 1.0]]);
    let mut failures = Vec::new();
    for m in qcreep_reports::study::METRICS {
        let logs = if m == "test_loss" { vec![&log] } else { vec![] };
        let cs = curves(&refs, m);
        let floor = m.ends_with("loss").then_some((qcreep_reports::plot::FLOOR_ZERO_BIAS, "floor"));
        let svg = panels(&format!("synthetic {m}"), m, &cs, &[], &logs, Epochs, &|_| None, floor).unwrap().unwrap_or_else(|| panic!("no plot for {m}"));
        for needle in ["epoch", qcreep_reports::plot::label(m), "torch+param_dtype (4 seeds)", "the anchors and the authors", "`param_dtype` flipped", "`init` flipped", "`train_acc` flipped", "thin: one line per run; bold: the median"] {
            if !svg.contains(needle) {
                failures.push(format!("{m}: no {needle:?} in the SVG"));
            }
        }
        for c in &cs {
            let col = qcreep_reports::plot::colour(&c.variant);
            let n = pixels_near(&svg, (col.0, col.1, col.2));
            if n < 40 {
                failures.push(format!("{m}: {} drawn with {n} pixels of its colour", c.variant));
            }
        }
        if m == "test_loss" {
            if pixels_near(&svg, (0, 0, 0)) < 40 {
                failures.push("test_loss: the authors' curve is not drawn".into());
            }
            if !svg.contains("authors&apos; PyTorch: 1 run") || !svg.contains("(log scale)") || !svg.contains("\nfloor\n") {
                failures.push("test_loss: the authors' legend, the log axis or the floor is missing".into());
            }
        }
    }
    // Okabe–Ito: the anchor and its variants on one side share a hue family, the sides differ.
    assert_eq!(qcreep_reports::plot::colour("torch+init"), qcreep_reports::plot::colour("torch+protocol"));
    assert_ne!(qcreep_reports::plot::colour("torch"), qcreep_reports::plot::colour("torch+init"));
    // No plot for a metric nobody has.
    let l0 = [cell(0, 0, "jax", 1, [1.0, 0.5], None)];
    let r0: Vec<&CellRecord> = l0.iter().collect();
    assert!(panels("t", "unitarity", &curves(&r0, "unitarity"), &[], &[], Epochs, &|_| None, None).unwrap().is_none());
    // Optimizer steps on the x-axis: the axis says steps.
    let svg = panels("s", "test_loss", &curves(&refs, "test_loss"), &[], &[], qcreep_reports::plot::XAxis::Steps, &|_| Some((1000, 200)), None).unwrap().unwrap();
    assert!(svg.contains("optimizer steps") && !svg.contains(">epoch<"), "the steps axis is labelled");
    // One epoch: a dot plot, each column named.
    let one: Vec<CellRecord> = cells.iter().cloned().map(|mut c| {
        c.epochs.truncate(1);
        c
    }).collect();
    let refs1: Vec<&CellRecord> = one.iter().collect();
    let svg = panels("d", "test_acc", &curves(&refs1, "test_acc"), &[], &[], Epochs, &|_| None, None).unwrap().unwrap();
    assert!(svg.contains("dots: one per run; bar: the median") && svg.contains("\ntorch+init\n"), "a one-epoch figure is a dot plot");
    // A diverging seed is cut off, and the panel says so.
    let mut wild = cells.clone();
    wild[1].epochs[1].test_loss = 8e5;
    let refsw: Vec<&CellRecord> = wild.iter().collect();
    let svg = panels("w", "test_loss", &curves(&refsw, "test_loss"), &[], &[], Epochs, &|_| None, None).unwrap().unwrap();
    assert!(svg.contains("(1 run above the axis)"), "the clipped run is counted");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn dataset_level_pairs_come_once_each_in_first_seen_order() {
    let items = [("mnist", 2u8), ("fashion-mnist", 0), ("mnist", 2), ("mnist", 0), ("fashion-mnist", 0)];
    let keys = dataset_levels(&items, |&(d, l)| (d, l));
    assert_eq!(keys, vec![("mnist".to_string(), 2), ("fashion-mnist".to_string(), 0), ("mnist".to_string(), 0)]);
    assert!(dataset_levels(&[] as &[(&str, u8)], |&(d, l)| (d, l)).is_empty());
}

/// The readout sentence reads each anchor and `param_dtype` variant against the floor of a
/// normalised state: under it only with ‖ψ‖² > 1, else the share of the loss that is floor.
#[test]
fn the_readout_sentence_reads_the_loss_against_the_floor() {
    use qcreep_reports::study::{ReadoutRecord, floor_sentence};
    let readout = |loss: f64, unit: f64, own: f64, norm: f64| ReadoutRecord {
        images: 100,
        loss,
        logit_range: 1.0,
        logit_std: 0.1,
        psi_norm_sq_min: norm,
        psi_norm_sq_mean: norm,
        psi_norm_sq_max: norm,
        bias: vec![0.0; 10],
        ce_floor_unit: unit,
        ce_floor: own,
        scale: None,
    };
    let mut cells = Vec::new();
    for seed in 1..=3 {
        // torch anchor: loss 0.46 under the unit floor 1.67 with ‖ψ‖² = 64; jax anchor: 1.9 over 1.52.
        let mut t = cell(cells.len(), 2, "torch", seed, [0.5, 0.46], None);
        t.epochs[1].readout = Some(readout(0.46, 1.67, 0.0, 64.0));
        cells.push(t);
        let mut j = cell(cells.len(), 2, "jax", seed, [2.1, 1.9], None);
        j.epochs[1].readout = Some(readout(1.9, 1.52, 1.52, 1.0));
        cells.push(j);
    }
    let s = floor_sentence(&cells, "fashion-mnist", 2).expect("a sentence from the readouts");
    let mut failures = Vec::new();
    for want in [
        "the torch anchor (? parameters, n 3) ends epoch 2 at test loss 0.460 ± 0.000 against a floor of 1.670",
        "below the floor of a normalised state, which only a state with ‖ψ‖² > 1 gets under",
        "the jax anchor (? parameters, n 3) ends epoch 2 at test loss 1.900",
        "80% of it is the floor of a normalised state",
    ] {
        if !s.contains(want) {
            failures.push(format!("sentence lacks {want:?}"));
        }
    }
    if s.contains("param_dtype variant") {
        failures.push("a variant that was not run is named".into());
    }
    assert!(failures.is_empty(), "{}\n{s}", failures.join("\n"));
    assert!(floor_sentence(&cells, "mnist", 2).is_none(), "no readout on mnist: no sentence");
}

/// A share of the gap is a percentage while it is one; an effect many times the gap is said to be
/// a multiple, with its direction.
#[test]
fn an_effect_many_times_the_gap_is_no_share_of_it() {
    use qcreep_reports::study::{num, share_of_gap};
    let mut failures = Vec::new();
    for (r, want) in [
        (0.96, " (96% of the gap)"),
        (-0.5, " (-50% of the gap)"),
        (3.0, " (300% of the gap)"),
        (-177516.0, " (1.775e5 × the gap, away from the other anchor: not a share of it)"),
        (4.2, " (4.200 × the gap, past the other anchor: not a share of it)"),
    ] {
        if share_of_gap(r) != want {
            failures.push(format!("share_of_gap({r}) = {:?}, expected {want:?}", share_of_gap(r)));
        }
    }
    for (x, want) in [(1.5, "1.500"), (9999.0, "9999.000"), (112207620.9, "1.122e8")] {
        if num(x) != want {
            failures.push(format!("num({x}) = {:?}, expected {want:?}", num(x)));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// RFC 4180 fields of a CSV text, quotes undone (the test's own reader, so that what
/// `qcreep_reports::csv` writes is read back by something else than its writer).
fn read_csv(text: &str) -> Vec<Vec<String>> {
    let (mut rows, mut row, mut field) = (Vec::new(), Vec::new(), String::new());
    let (mut quoted, mut chars) = (false, text.chars().peekable());
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut field)),
            (false, '\n') => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => field.push(c),
        }
    }
    rows
}

#[test]
fn epochs_csv_has_a_row_per_epoch_and_reads_back_to_the_bit() {
    use qcreep_reports::csv::{STUDY_EPOCH_COLUMNS, study_epochs};
    use qcreep_reports::study::{AuthorLog, InProgress, ReadoutRecord};
    let mut cells = synthetic();
    cells[0].epochs[1].readout = Some(ReadoutRecord { images: 10, loss: 0.7, logit_range: 0.45, logit_std: 0.1, psi_norm_sq_min: 1.0, psi_norm_sq_mean: 1.0, psi_norm_sq_max: 1.0, bias: vec![0.0; 10], ce_floor_unit: 1.4617, ce_floor: 1.4617, scale: Some(4.1) });
    cells[0].epochs[1].revision = Some("abc, \"quoted\"".into());
    let planned: Vec<String> = cells.iter().map(|c| c.id.clone()).chain(["fashion-mnist/level2/jax/seed1".to_string()]).collect();
    let mut report = build("synthetic", serde_json::json!({}), &planned, cells.clone());
    let r = cells[0].epochs[0].clone();
    report.in_progress.push(InProgress { index: 16, id: "fashion-mnist/level2/jax/seed1".into(), dataset: "fashion-mnist".into(), level: 2, variant: "jax".into(), anchor: "jax".into(), factor: None, seed: 1, epochs_planned: 100, initial_drift: DriftRecord::default(), epochs: vec![r] });
    let mut log = AuthorLog { framework: "jax".into(), dataset: "fashion-mnist".into(), level: 2, runs: 2, files: vec!["rep_0.json".into(), "rep_1.json".into()], duplicates: Vec::new(), per_run: Default::default() };
    // Three epochs logged, two reached by the study's cells: the third is left out.
    log.per_run.insert("test_loss".into(), vec![vec![1.8, 1.77, 1.76], vec![1.81, 1.78, 1.75]]);
    log.per_run.insert("test_acc".into(), vec![vec![0.7, 0.75, 0.8], vec![0.71, 0.76, 0.79]]);
    let mut elsewhere = log.clone();
    elsewhere.dataset = "mnist".into();
    let rows = read_csv(&study_epochs(&report, &[log, elsewhere]).render());
    let mut failures = Vec::new();
    if rows[0] != STUDY_EPOCH_COLUMNS {
        failures.push(format!("header {:?}", rows[0]));
    }
    // 16 cells of 2 epochs, one epoch in progress, 2 authors' runs cut at 2 epochs; none for MNIST.
    if rows.len() != 1 + 16 * 2 + 1 + 2 * 2 {
        failures.push(format!("{} rows", rows.len()));
    }
    let col = |name: &str| STUDY_EPOCH_COLUMNS.iter().position(|c| *c == name).unwrap();
    for (k, row) in rows.iter().enumerate().skip(1) {
        if row.len() != STUDY_EPOCH_COLUMNS.len() {
            failures.push(format!("row {k}: {} fields", row.len()));
        }
    }
    for (row, (c, e)) in rows[1..].iter().zip(cells.iter().flat_map(|c| c.epochs.iter().map(move |e| (c, e)))) {
        let back = |name: &str| row[col(name)].parse::<f64>().ok();
        let want = [("test_loss", Some(e.test_loss)), ("train_acc", Some(e.train_acc)), ("unitarity", e.drift.unitarity), ("hermiticity", e.drift.hermiticity)];
        for (name, v) in want {
            if back(name).map(f64::to_bits) != v.map(f64::to_bits) {
                failures.push(format!("{} epoch {}: {name} {:?} read back, {v:?} in the record", c.id, e.epoch, row[col(name)]));
            }
        }
        if row[col("id")] != c.id || row[col("status")] != "finished" || row[col("seed")] != c.seed.to_string() || row[col("factor")] != c.factor.clone().unwrap_or_default() {
            failures.push(format!("{} epoch {}: {row:?}", c.id, e.epoch));
        }
    }
    let with_readout = &rows[2];
    if with_readout[col("readout_scale")] != "4.1" || with_readout[col("ce_floor_unit")] != "1.4617" || with_readout[col("revision")] != "abc, \"quoted\"" {
        failures.push(format!("the readout and revision of cell 0's epoch 2: {with_readout:?}"));
    }
    if !rows[1][col("readout_scale")].is_empty() || !rows[1][col("revision")].is_empty() {
        failures.push(format!("cell 0's epoch 1 has no readout or revision: {:?}", rows[1]));
    }
    let running = &rows[33];
    if running[col("status")] != "in-progress" || running[col("id")] != "fashion-mnist/level2/jax/seed1" {
        failures.push(format!("the cell in progress: {running:?}"));
    }
    let authors: Vec<&Vec<String>> = rows[34..].iter().collect();
    let want = [("rep_0.json", "1", "1.8", "0.7"), ("rep_0.json", "2", "1.77", "0.75"), ("rep_1.json", "1", "1.81", "0.71"), ("rep_1.json", "2", "1.78", "0.76")];
    for (file, epoch, loss, acc) in want {
        let found = authors.iter().any(|r| r[col("id")] == file && r[col("epoch")] == epoch && r[col("test_loss")] == loss && r[col("test_acc")] == acc && r[col("source")] == "authors-jax" && r[col("train_loss")].is_empty() && r[col("seed")].is_empty());
        if !found {
            failures.push(format!("no authors' row {file} epoch {epoch} ({loss}, {acc}): {authors:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
