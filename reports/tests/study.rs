//! The study's statistics, effects, conclusion, report and plots, on synthetic cells whose
//! answers are known: a factor that shifts every seed by a constant, one that adds only noise,
//! one that does not act at all.
use qcreep_reports::plot::XAxis::Epochs;
use qcreep_reports::study::{CellRecord, DriftRecord, EpochRecord, build, conclusion, dataset_levels, markdown, mean_std, t975, t_interval};

fn cell(index: usize, level: u8, variant: &str, seed: u64, test_loss: [f64; 2], unitarity: Option<f64>) -> CellRecord {
    let (anchor, factor) = match variant.split_once('+') {
        Some((a, f)) => (a.to_string(), Some(f.to_string())),
        None => (variant.to_string(), None),
    };
    let epochs = test_loss
        .iter()
        .enumerate()
        .map(|(e, &l)| EpochRecord { epoch: e + 1, train_loss: l * 0.9, test_loss: l, train_acc: 1.0 - l / 4.0, test_acc: 1.0 - l / 3.0, drift: DriftRecord { psi_norm: unitarity, unitarity, hermiticity: unitarity.map(|u| 2.0 * u) }, readout: None })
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
    let h = 3.182 * (5.0f64 / 3.0).sqrt() / 2.0;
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
    // A constant shift: mean difference exactly the shift, zero-width interval that excludes 0.
    let d = find("param_dtype", "test_loss", "final");
    if (d.mean_diff - 1.0).abs() > 1e-12 || !d.separates() || d.n != 4 {
        failures.push(format!("param_dtype: {d:?}"));
    }
    let d = find("param_dtype", "test_loss", "first");
    if (d.mean_diff - 1.0).abs() > 1e-12 {
        failures.push(format!("param_dtype first epoch: {d:?}"));
    }
    // Zero-mean noise: an interval around 0.
    let i = find("init", "test_loss", "final");
    if i.separates() || i.identical || (i.mean_diff - (-0.0025)).abs() > 1e-12 {
        failures.push(format!("init: {i:?}"));
    }
    let t = find("train_acc", "test_loss", "final");
    if !t.identical || t.mean_diff != 0.0 {
        failures.push(format!("train_acc: {t:?}"));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let c = &r.conclusion;
    // Two epochs: the first-epoch and the final gap separately, loss and accuracy each.
    assert_eq!(c.len(), 4, "{c:?}");
    assert!(c[2].starts_with("fashion-mnist, level 2, final test loss") && c[2].contains("`param_dtype` moves it most: flipping it moves the torch anchor by +1.000 [+1.000, +1.000]"), "{}", c[2]);
    assert!(c[2].contains("`init` moves the torch anchor by -0.00") && c[2].contains("does not hold here"), "{}", c[2]);
    assert!(c[0].starts_with("fashion-mnist, level 2, first-epoch test loss"), "{}", c[0]);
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
    let c = conclusion(&qcreep_reports::study::effects(&v), &v, &full);
    assert!(c[0].starts_with("fashion-mnist, level 2, after the first (and only) epoch test loss: the anchors differ by jax − torch = +1.000 ["), "{}", c[0]);
    assert!(c[0].contains("`protocol` moves it most: flipping it moves the torch anchor by +0.800") && c[0].contains("(80% of the gap)") && c[0].contains("(90% of the gap)"), "{}", c[0]);
    assert!(c[0].contains("The paper's conjecture (the gap is initialisation) does not hold here"), "{}", c[0]);
    // A subsampled design says first that it is a smoke test, with the jax protocol's steps.
    let quick = serde_json::json!({"limit_train": 2000, "limit_test": 1000, "epochs": 3});
    let c = conclusion(&qcreep_reports::study::effects(&v), &v, &quick);
    assert!(c[0].starts_with("Smoke test, not a finding: 2000 training images × 3 epochs give the jax protocol (batch 1000) 6 optimizer steps"), "{}", c[0]);
    assert!(qcreep_reports::study::smoke_test(&full).is_none());
}

#[test]
fn nothing_separates_is_said() {
    // Two seeds whose differences have opposite signs.
    let cells = vec![cell(0, 0, "jax", 1, [1.0, 0.5], None), cell(1, 0, "jax+init", 1, [1.1, 0.6], None), cell(2, 0, "jax", 2, [1.0, 0.5], None), cell(3, 0, "jax+init", 2, [0.9, 0.4], None)];
    let r = build("s", serde_json::json!({}), &cells.iter().map(|c| c.id.clone()).collect::<Vec<_>>(), cells);
    let c = conclusion(&r.effects, &r.cells, &r.design);
    assert!(c[0].contains("nothing separates at this scale"), "{}", c[0]);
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
    let paper_v = paper.tables.iter().find(|t| t.label == "tab:res-avg").unwrap().rows.iter().find(|r| r.dataset == "FashionMNIST" && r.metric == "Test Loss").unwrap().text[2].clone();
    // Our level-2 torch final test loss is the mean of the synthetic base losses.
    let ours = format!("**{:.3}** ({paper_v})", (0.9 + 0.7 + 0.8 + 0.75) / 4.0);
    if !md.contains(&ours) {
        failures.push("our level-2 torch test loss beside the paper's");
    }
    assert!(failures.is_empty(), "missing from report.md: {failures:?}\n{md}");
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
    let cells = synthetic();
    let r = build("synthetic", serde_json::json!({}), &cells.iter().map(|c| c.id.clone()).collect::<Vec<_>>(), cells);
    let groups: Vec<_> = r.groups.iter().collect();
    let mut log = qcreep_reports::study::AuthorLog { framework: "pytorch".into(), dataset: "fashion-mnist".into(), level: 2, runs: 5, per_run: Default::default() };
    log.per_run.insert("test_loss".into(), vec![vec![1.4, 1.2, 1.0]]);
    let mut failures = Vec::new();
    for m in qcreep_reports::study::METRICS {
        let logs = if m == "test_loss" { vec![&log] } else { vec![] };
        let svg = qcreep_reports::plot::panels(&format!("synthetic {m}"), m, &groups, &[], &logs, Epochs, &|_| None).unwrap().unwrap_or_else(|| panic!("no plot for {m}"));
        for needle in ["epoch", qcreep_reports::plot::label(m), "torch+param_dtype", "the anchors and the authors", "`param_dtype` flipped", "`init` flipped", "`train_acc` flipped"] {
            if !svg.contains(needle) {
                failures.push(format!("{m}: no {needle:?} in the SVG"));
            }
        }
        for g in &groups {
            let c = qcreep_reports::plot::colour(&g.variant);
            // train_acc is bit-identical to the anchor and drawn under torch+init: only the
            // legend swatch is guaranteed to show.
            let n = pixels_near(&svg, (c.0, c.1, c.2));
            if n < 40 {
                failures.push(format!("{m}: {} drawn with {n} pixels of its colour", g.variant));
            }
        }
        if m == "test_loss" && pixels_near(&svg, (90, 0, 0)) < 40 {
            failures.push("test_loss: the authors' curve is not drawn".into());
        }
    }
    // No plot for a metric nobody has.
    let l0: Vec<_> = vec![cell(0, 0, "jax", 1, [1.0, 0.5], None)];
    let r0 = build("s", serde_json::json!({}), &["x".into()], l0);
    assert!(qcreep_reports::plot::panels("t", "unitarity", &r0.groups.iter().collect::<Vec<_>>(), &[], &[], Epochs, &|_| None).unwrap().is_none());
    // Optimizer steps on the x-axis: the torch anchor's epoch (1000 images, batch 200) is 5
    // steps, so its last mark sits at step 10, and the axis says steps.
    let svg = qcreep_reports::plot::panels("s", "test_loss", &groups, &[], &[], qcreep_reports::plot::XAxis::Steps, &|_| Some((1000, 200))).unwrap().unwrap();
    assert!(svg.contains("optimizer steps") && !svg.contains(">epoch<"), "the steps axis is labelled");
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
