//! SVG plots of the study (the `plotters` crate): one figure per dataset, level and metric, small
//! multiples ([`panels`]): a panel with both anchors and the authors' runs, then a panel per factor
//! with each anchor and the variant that flips it, all on the same axes; mean ± std bands (and
//! bars, the only marks for a one-epoch study) over seeds, like the paper's figures. Anchors are
//! drawn thick, the torch-side variants in warm colours, the jax-side ones in cool colours, the
//! authors' own per-epoch logs dashed with crosses (dark red: PyTorch, dark blue: JAX); axes are
//! labelled and every series is in the legend (a column of its own, so it hides no curve). The
//! x-axis is epochs, optimizer steps or images seen ([`XAxis`]). A loss axis is log10 when one
//! curve dwarfs the others ([`LOG_LOSS_RATIO`]).
use crate::study::{AuthorLog, Group};
use plotters::prelude::*;

/// The colour of a variant (fixed, so plots of different studies read the same way).
pub fn colour(variant: &str) -> RGBColor {
    match variant {
        "torch" => RGBColor(200, 20, 20),
        "torch+param_dtype" => RGBColor(240, 130, 0),
        "torch+protocol" => RGBColor(150, 80, 20),
        "torch+init" => RGBColor(220, 0, 160),
        "torch+train_acc" => RGBColor(200, 170, 0),
        "torch+convention" => RGBColor(250, 120, 140),
        "jax" => RGBColor(20, 50, 210),
        "jax+param_dtype" => RGBColor(0, 170, 220),
        "jax+protocol" => RGBColor(0, 130, 110),
        "jax+init" => RGBColor(40, 170, 40),
        "jax+train_acc" => RGBColor(130, 60, 200),
        "jax+convention" => RGBColor(90, 110, 140),
        _ => RGBColor(100, 100, 100),
    }
}

/// Axis label of a metric.
pub fn label(metric: &str) -> &'static str {
    match metric {
        "train_loss" => "train loss (cross-entropy)",
        "test_loss" => "test loss (cross-entropy)",
        "train_acc" => "train accuracy (%)",
        "test_acc" => "test accuracy (%)",
        "psi_norm" => "log10 max |‖ψ‖² − 1| (test batch)",
        "unitarity" => "log10 max ‖U†U − I‖_F",
        "hermiticity" => "log10 max ‖G − G†‖_F",
        _ => "?",
    }
}

/// Drift measures are drawn as log10, floored here (an exactly Hermitian generator gives 0).
pub const LOG_FLOOR: f64 = 1e-12;

/// A loss axis turns logarithmic when the largest value drawn exceeds the smallest by this
/// factor (one diverging variant would otherwise flatten every other curve).
pub const LOG_LOSS_RATIO: f64 = 20.0;

fn transform(metric: &str, log: bool, v: f64) -> f64 {
    match metric {
        "train_acc" | "test_acc" => 100.0 * v,
        "psi_norm" | "unitarity" | "hermiticity" => v.max(LOG_FLOOR).log10(),
        _ if log => v.max(LOG_FLOOR).log10(),
        _ => v,
    }
}

/// A point of a band: epoch, mean, mean − std, mean + std (all transformed for drawing).
#[derive(Debug, Clone, Copy)]
struct BandPoint {
    x: f64,
    mean: f64,
    lo: f64,
    hi: f64,
}

fn logged(metric: &str, log: bool) -> bool {
    matches!(metric, "psi_norm" | "unitarity" | "hermiticity") || (log && metric.ends_with("loss"))
}

/// The x-axis of the small-multiple plots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XAxis {
    /// Epochs (the default).
    Epochs,
    /// Optimizer steps: the protocols differ in batch size (200 against 1000), so one epoch of
    /// the torch protocol is five times the steps of the jax protocol's.
    Steps,
    /// Training images seen.
    Images,
}

impl XAxis {
    /// The name `qcreep study collect --x-axis` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Epochs => "epochs",
            Self::Steps => "steps",
            Self::Images => "images",
        }
    }
    /// The axis label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Epochs => "epoch",
            Self::Steps => "optimizer steps",
            Self::Images => "training images seen",
        }
    }
    /// The file-name suffix (empty for epochs).
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Epochs => "",
            Self::Steps => "-steps",
            Self::Images => "-images",
        }
    }
}

/// How many x units one epoch is, per series: `(images, batch)` of an epoch.
pub type EpochSize<'a> = &'a dyn Fn(&str) -> Option<(usize, usize)>;

fn x_of(axis: XAxis, epoch: f64, size: Option<(usize, usize)>) -> f64 {
    match (axis, size) {
        (XAxis::Epochs, _) | (_, None) => epoch,
        (XAxis::Steps, Some((n, b))) => epoch * n.div_ceil(b.max(1)) as f64,
        (XAxis::Images, Some((n, _))) => epoch * n as f64,
    }
}

/// Small multiples of one metric of one dataset and level: a panel with both anchors and the
/// authors' curves, then one panel per factor with each anchor and its variant that flips the
/// factor (thick: anchor, thin: variant; bands and bars ± 1 std over seeds), every panel on the
/// same axes. `size(variant)` gives an epoch's images and batch for the steps and images axes
/// (`"authors-pytorch"` / `"authors-jax"` for the authors' runs). `paired`: the anchors over
/// the variants' seeds only, drawn in the factor panels instead of the anchors over all their
/// seeds, so that an anchor and its variant are compared over the same seeds (empty: the
/// anchors of `groups`). Returns `None` when no group has the metric.
pub fn panels(title: &str, metric: &str, groups: &[&Group], paired: &[&Group], logs: &[&AuthorLog], axis: XAxis, size: EpochSize) -> Result<Option<String>, String> {
    let raw = groups.iter().filter_map(|g| g.metrics.get(metric)).flat_map(|s| s.mean.iter().zip(&s.std).flat_map(|(m, sd)| [m + sd, (m - sd).max(m * 0.5)]).collect::<Vec<_>>());
    let (rmin, rmax) = raw.fold((f64::INFINITY, 0.0f64), |(a, b), v| if v.is_finite() && v > 0.0 { (a.min(v), b.max(v)) } else { (a, b) });
    let log = metric.ends_with("loss") && rmax > LOG_LOSS_RATIO * rmin;
    let tr = |v: f64| transform(metric, log, v);
    let epochs = groups.iter().filter_map(|g| g.metrics.get(metric)).map(|s| s.mean.len()).max().unwrap_or(0);
    if epochs == 0 {
        return Ok(None);
    }
    // With one epoch on the epoch axis every mark would sit at x = 1: the torch side is drawn a
    // little left of it, the jax side a little right, variants beside their anchors.
    let jitter = |anchor: &str, variant: bool| -> f64 {
        if epochs > 1 || axis != XAxis::Epochs {
            return 0.0;
        }
        let side = if anchor == "torch" { -0.15 } else { 0.15 };
        side + if variant { side * 0.6 } else { 0.0 }
    };
    let band = |g: &Group| -> Option<Vec<BandPoint>> {
        let s = g.metrics.get(metric)?;
        Some(
            (0..s.mean.len())
                .map(|e| {
                    let (m, sd) = (s.mean[e], s.std[e]);
                    let lower = if logged(metric, log) && m - sd <= 0.0 { m } else { m - sd };
                    let (a, b, mean) = (tr(lower), tr(m + sd), tr(m));
                    BandPoint { x: x_of(axis, e as f64 + 1.0, size(&g.variant)) + jitter(&g.anchor, g.factor.is_some()), mean, lo: a.min(b).min(mean), hi: a.max(b).max(mean) }
                })
                .collect(),
        )
    };
    let authors: Vec<(String, String, RGBColor, Vec<(f64, f64)>)> = logs
        .iter()
        .filter_map(|l| {
            let v = l.mean(metric)?;
            let key = format!("authors-{}", l.framework);
            let anchor = if l.framework == "pytorch" { "torch" } else { "jax" };
            let pts: Vec<(f64, f64)> = v.iter().take(epochs).enumerate().map(|(e, &y)| (x_of(axis, e as f64 + 1.0, size(&key)) + jitter(anchor, false), tr(y))).collect();
            let c = if l.framework == "pytorch" { RGBColor(90, 0, 0) } else { RGBColor(0, 0, 90) };
            (!pts.is_empty()).then(|| (anchor.to_string(), format!("authors' {} ({} runs, full data)", l.framework, l.runs), c, pts))
        })
        .collect();
    // The panels: anchors first, then every factor some variant flips.
    let factors: Vec<String> = crate::first_seen(groups.iter().copied().filter(|g| g.factor.is_some()), |g| g.factor.clone().unwrap_or_default());
    let mut panels: Vec<(String, Vec<&Group>)> = vec![("the anchors and the authors' runs".into(), groups.iter().copied().filter(|g| g.factor.is_none()).collect())];
    for f in &factors {
        let anchors: Vec<&Group> = if paired.is_empty() { groups.iter().copied().filter(|g| g.factor.is_none()).collect() } else { paired.to_vec() };
        let mut gs = anchors;
        gs.extend(groups.iter().copied().filter(|g| g.factor.as_deref() == Some(f.as_str())));
        panels.push((format!("`{f}` flipped"), gs));
    }
    // Shared axes.
    let all: Vec<BandPoint> = groups.iter().filter_map(|g| band(g)).flatten().collect();
    let ys = all.iter().flat_map(|p| [p.lo, p.hi]).chain(authors.iter().flat_map(|a| a.3.iter().map(|p| p.1)));
    let (mut lo, mut hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| if y.is_finite() { (a.min(y), b.max(y)) } else { (a, b) });
    if !lo.is_finite() {
        return Ok(None);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3 * hi.abs().max(1.0));
    lo -= pad;
    hi += pad;
    let xs = all.iter().map(|p| p.x).chain(authors.iter().flat_map(|a| a.3.iter().map(|p| p.0)));
    let xmax = xs.fold(1.0f64, f64::max);
    let (x0, x1) = match axis {
        XAxis::Epochs if epochs == 1 => (0.5, 1.5),
        XAxis::Epochs => (1.0, xmax),
        _ => (0.0, xmax * 1.05),
    };
    let cols = panels.len().min(3);
    let rows = panels.len().div_ceil(cols);
    let (pw, ph) = (440u32, 330u32);
    let mut out = String::new();
    {
        let e = |x: &dyn std::fmt::Display| x.to_string();
        let root = SVGBackend::with_string(&mut out, (pw * cols as u32 + 250, ph * rows as u32 + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (head, body) = root.split_vertically(40);
        head.draw(&Text::new(title.to_string(), (14, 10), ("sans-serif", 20))).map_err(|x| e(&x))?;
        let (grid, legend) = body.split_horizontally(pw * cols as u32);
        let cells = grid.split_evenly((rows, cols));
        let y_desc = match metric {
            "psi_norm" | "unitarity" | "hermiticity" => label(metric).to_string(),
            _ if log => format!("log10 {}", label(metric)),
            _ => label(metric).to_string(),
        };
        for (area, (name, gs)) in cells.iter().zip(&panels) {
            let mut chart = ChartBuilder::on(area).caption(name, ("sans-serif", 15)).margin(8).x_label_area_size(34).y_label_area_size(56).build_cartesian_2d(x0..x1, lo..hi).map_err(|x| e(&x))?;
            let mut mesh = chart.configure_mesh();
            mesh.x_desc(axis.label()).y_desc(y_desc.as_str()).light_line_style(WHITE).x_labels(if axis == XAxis::Epochs { epochs.clamp(1, 10) } else { 5 });
            if axis == XAxis::Epochs {
                mesh.x_label_formatter(&|x| format!("{x:.0}"));
            } else {
                mesh.x_label_formatter(&|x| if *x >= 1e4 { format!("{:.0}k", x / 1e3) } else { format!("{x:.0}") });
            }
            mesh.draw().map_err(|x| e(&x))?;
            for g in gs {
                let Some(pts) = band(g) else { continue };
                let c = colour(&g.variant);
                let w = if g.factor.is_none() { 3 } else { 2 };
                if pts.len() > 1 {
                    let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (p.x, p.lo)).collect();
                    poly.extend(pts.iter().rev().map(|p| (p.x, p.hi)));
                    chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.12).filled()))).map_err(|x| e(&x))?;
                    chart.draw_series(LineSeries::new(pts.iter().map(|p| (p.x, p.mean)), c.stroke_width(w))).map_err(|x| e(&x))?;
                }
                // Bars and markers: the only marks when a study has one epoch.
                chart.draw_series(pts.iter().map(|p| PathElement::new(vec![(p.x, p.lo), (p.x, p.hi)], c.stroke_width(w)))).map_err(|x| e(&x))?;
                chart.draw_series(pts.iter().map(|p| Circle::new((p.x, p.mean), if g.factor.is_none() { 5 } else { 4 }, c.filled()))).map_err(|x| e(&x))?;
            }
            for (anchor, _, c, pts) in &authors {
                if !gs.iter().any(|g| &g.anchor == anchor) {
                    continue;
                }
                if pts.len() > 1 {
                    chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, c.stroke_width(2))).map_err(|x| e(&x))?;
                }
                chart.draw_series(pts.iter().map(|&p| Cross::new(p, 6, c.stroke_width(2)))).map_err(|x| e(&x))?;
            }
        }
        let mut y = 20;
        let paired_note = (!paired.is_empty()).then_some("factor panels: anchors over the variants' seeds");
        for h in ["thick: anchor, thin: variant", "bands and bars: ± 1 std over seeds", "dashed, ×: the authors' own runs"].into_iter().chain(paired_note) {
            legend.draw(&Text::new(h, (10, y), ("sans-serif", 12))).map_err(|x| e(&x))?;
            y += 16;
        }
        y += 12;
        let mut names: Vec<&Group> = Vec::new();
        for g in groups {
            if !names.iter().any(|n| n.variant == g.variant) {
                names.push(g);
            }
        }
        for g in names {
            let w = if g.factor.is_none() { 3 } else { 2 };
            legend.draw(&PathElement::new(vec![(10, y), (40, y)], colour(&g.variant).stroke_width(w))).map_err(|x| e(&x))?;
            legend.draw(&Text::new(g.variant.clone(), (48, y - 7), ("sans-serif", 13))).map_err(|x| e(&x))?;
            y += 20;
        }
        for (_, name, c, _) in &authors {
            legend.draw(&Cross::new((25, y), 6, c.stroke_width(2))).map_err(|x| e(&x))?;
            legend.draw(&Text::new(name.clone(), (48, y - 7), ("sans-serif", 12))).map_err(|x| e(&x))?;
            y += 20;
        }
        root.present().map_err(|x| e(&x))?;
    }
    Ok(Some(out))
}
