//! SVG plots of the study (the `plotters` crate): one figure per dataset, level and metric, small
//! multiples ([`panels`]): a panel with both anchors and the authors' runs, then a panel per factor
//! with each anchor and the variant that flips it, all on the same axes.
//!
//! - **Every seed is drawn**: each run a thin line, the median over seeds bold (a ± std band
//!   would hide bimodal seeds: a jax variant with seeds at 3% and 65%). With one epoch the
//!   figure is a dot plot: a column of dots per series (one per seed, one per authors' run) with
//!   the median as a bar.
//! - **Colours** are the Okabe–Ito palette, safe for the common colour-vision deficiencies: the
//!   torch side vermillion (anchor, solid) and orange (its variant, dashed), the jax side blue
//!   (anchor, solid) and sky blue (its variant, dashed); the authors' runs in black (PyTorch) or
//!   bluish green (JAX), dashed with crosses. A factor panel shows one variant per anchor, so the
//!   pairs cannot be confused.
//! - **Loss and drift axes are logarithmic**, labelled with values (0.5, 1, 2, 1e3, …, not
//!   exponents); an axis is cut at [`CLIP`] × the largest median so that one diverging seed does
//!   not flatten the rest, and the panel says how many runs lie above it. At level 2 the loss
//!   panels draw the floor of a normalised state (`log(1 + 9/e)`, zero biases).
//! - **No empty slots**: a last row with fewer panels widens them; the legend is a column of
//!   its own and counts distinct runs ("5 seeds", "authors' JAX: 3 runs").
//!
//! The x-axis is epochs, optimizer steps or images seen ([`XAxis`]).
use crate::study::{AuthorLog, CellRecord};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Vermillion: the torch anchor.
pub const TORCH: RGBColor = RGBColor(213, 94, 0);
/// Orange: a torch-side variant.
pub const TORCH_VARIANT: RGBColor = RGBColor(230, 159, 0);
/// Blue: the jax anchor.
pub const JAX: RGBColor = RGBColor(0, 114, 178);
/// Sky blue: a jax-side variant.
pub const JAX_VARIANT: RGBColor = RGBColor(86, 180, 233);
/// Black: the authors' PyTorch runs.
pub const AUTHORS_TORCH: RGBColor = RGBColor(0, 0, 0);
/// Bluish green: the authors' JAX runs.
pub const AUTHORS_JAX: RGBColor = RGBColor(0, 158, 115);

/// The colour of a variant: its side, anchor or variant (module docs).
pub fn colour(variant: &str) -> RGBColor {
    match variant.split_once('+') {
        None if variant == "torch" => TORCH,
        None if variant == "jax" => JAX,
        Some(("torch", _)) => TORCH_VARIANT,
        Some(("jax", _)) => JAX_VARIANT,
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
        "psi_norm" => "max |‖ψ‖² − 1| (test batch)",
        "unitarity" => "max ‖U†U − I‖_F",
        "hermiticity" => "max ‖G − G†‖_F",
        _ => "?",
    }
}

/// Values drawn on a log axis are floored here (an exactly Hermitian generator gives 0).
pub const LOG_FLOOR: f64 = 1e-12;

/// A log axis is cut at this multiple of the largest median drawn (module docs).
pub const CLIP: f64 = 30.0;

/// The loss floor of a normalised state with zero biases, `log(1 + 9/e)` (qcreep_train::readout).
pub const FLOOR_ZERO_BIAS: f64 = 1.461_198_206;

/// Whether a metric is drawn on a log axis.
pub fn logged(metric: &str) -> bool {
    metric.ends_with("loss") || matches!(metric, "psi_norm" | "unitarity" | "hermiticity")
}

fn transform(metric: &str, v: f64) -> f64 {
    if metric.ends_with("acc") {
        100.0 * v
    } else if logged(metric) {
        v.max(LOG_FLOOR).log10()
    } else {
        v
    }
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

/// One variant's runs of one metric: a per-epoch series per seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Variant.
    pub variant: String,
    /// Its anchor.
    pub anchor: String,
    /// The flipped factor (`None`: an anchor).
    pub factor: Option<String>,
    /// One series per seed (per-epoch values, untransformed).
    pub runs: Vec<Vec<f64>>,
}

/// The curves of `metric` for `cells` (one dataset and level), one per variant in first-seen
/// order; a cell that lacks the metric at some epoch is left out.
pub fn curves(cells: &[&CellRecord], metric: &str) -> Vec<Curve> {
    let names = crate::first_seen(cells.iter().copied(), |c| c.variant.clone());
    names
        .into_iter()
        .filter_map(|v| {
            let cs: Vec<&&CellRecord> = cells.iter().filter(|c| c.variant == v).collect();
            let runs: Vec<Vec<f64>> = cs.iter().filter_map(|c| c.epochs.iter().map(|e| e.get(metric)).collect::<Option<Vec<f64>>>()).filter(|r| !r.is_empty()).collect();
            (!runs.is_empty()).then(|| Curve { variant: v.clone(), anchor: cs[0].anchor.clone(), factor: cs[0].factor.clone(), runs })
        })
        .collect()
}

/// The per-epoch median over the runs that reached that epoch, to the longest run. Cutting every
/// run to the shortest hid a finished seed's last 38 epochs behind an unfinished one's 12
/// (`final-level2`, `torch+param_dtype`, 2026-12-25); the thin lines show where the runs end.
fn median_series(runs: &[Vec<f64>]) -> Vec<f64> {
    let len = runs.iter().map(Vec::len).max().unwrap_or(0);
    (0..len).map(|e| crate::stats::robust::median(&runs.iter().filter_map(|r| r.get(e).copied()).collect::<Vec<_>>())).collect()
}

/// A series as drawn: colour, width, dashed, the runs and their median (transformed), x per epoch.
struct Drawn {
    name: String,
    authors: bool,
    anchor: String,
    colour: RGBColor,
    width: u32,
    dashed: bool,
    runs: Vec<Vec<(f64, f64)>>,
    median: Vec<(f64, f64)>,
    /// Position in a dot plot.
    slot: f64,
}

/// Nice tick values on a log10 axis between `lo` and `hi` (log10 units): 1, 2, 5 × 10^k, or
/// only powers of ten on a wide axis.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let mults: &[f64] = if hi - lo > 3.0 { &[1.0] } else if hi - lo > 1.2 { &[1.0, 3.0] } else { &[1.0, 2.0, 5.0] };
    let mut out = Vec::new();
    for k in (lo.floor() as i32 - 1)..=(hi.ceil() as i32) {
        for m in mults {
            let v = m * 10f64.powi(k);
            if (lo..=hi).contains(&v.log10()) {
                out.push(v);
            }
        }
    }
    if out.len() < 2 {
        // A narrow axis: a few values between its ends.
        out = (0..=4).map(|i| 10f64.powf(lo + (hi - lo) * i as f64 / 4.0)).collect();
    }
    out
}

fn tick_text(v: f64) -> String {
    if v >= 1e4 || v < 1e-2 {
        format!("{v:.0e}")
    } else if v >= 10.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Small multiples of one metric of one dataset and level (module docs): a panel with both
/// anchors and the authors' runs, then one panel per factor with each anchor and its variant
/// flipping it, every panel on the same axes. `paired`: the anchors over the variants' seeds
/// only, drawn in the factor panels instead of the anchors over all their seeds (empty: the
/// anchors of `curves`). `size(variant)` gives an epoch's images and batch for the steps and
/// images axes (`"authors-pytorch"` / `"authors-jax"` for the authors' runs). `floor`: a
/// horizontal reference line with its label. Returns `None` when no curve has the metric.
#[allow(clippy::too_many_arguments)]
pub fn panels(title: &str, metric: &str, curves: &[Curve], paired: &[Curve], logs: &[&AuthorLog], axis: XAxis, size: EpochSize, floor: Option<(f64, &str)>) -> Result<Option<String>, String> {
    let epochs = curves.iter().flat_map(|c| c.runs.iter().map(Vec::len)).max().unwrap_or(0);
    if epochs == 0 {
        return Ok(None);
    }
    let log = logged(metric);
    let tr = |v: f64| transform(metric, v);
    let dots = epochs == 1 && axis == XAxis::Epochs;
    let style = |variant: &str, factor: bool| (colour(variant), if factor { 2 } else { 3 }, factor);
    let to_drawn = |c: &Curve, slot: f64, xsize: Option<(usize, usize)>| -> Drawn {
        let (colour, width, dashed) = style(&c.variant, c.factor.is_some());
        let pts = |r: &[f64]| r.iter().enumerate().map(|(e, &y)| (x_of(axis, e as f64 + 1.0, xsize), tr(y))).collect::<Vec<_>>();
        Drawn { name: c.variant.clone(), authors: false, anchor: c.anchor.clone(), colour, width, dashed, runs: c.runs.iter().map(|r| pts(r)).collect(), median: pts(&median_series(&c.runs)), slot }
    };
    // The authors' runs, each run its own series.
    let authors: Vec<(Drawn, String)> = logs
        .iter()
        .filter_map(|l| {
            let runs = l.per_run.get(metric)?;
            let key = format!("authors-{}", l.framework);
            let anchor = if l.framework == "pytorch" { "torch" } else { "jax" };
            let cut: Vec<Vec<f64>> = runs.iter().map(|r| r.iter().take(epochs).copied().collect::<Vec<f64>>()).filter(|r| !r.is_empty()).collect();
            if cut.is_empty() {
                return None;
            }
            let colour = if anchor == "torch" { AUTHORS_TORCH } else { AUTHORS_JAX };
            let c = Curve { variant: key.clone(), anchor: anchor.into(), factor: None, runs: cut };
            let mut d = to_drawn(&c, 0.0, size(&key));
            d.colour = colour;
            d.width = 2;
            d.dashed = true;
            d.authors = true;
            d.name = format!("authors' {}", if anchor == "torch" { "PyTorch" } else { "JAX" });
            let dup = if l.duplicates.is_empty() { String::new() } else { format!(", {} copies dropped", l.duplicates.len()) };
            Some((d, format!("authors' {}: {} run{}{dup}", if anchor == "torch" { "PyTorch" } else { "JAX" }, l.runs, if l.runs == 1 { "" } else { "s" })))
        })
        .collect();
    // The panels: anchors first, then every factor some variant flips.
    let anchors: Vec<&Curve> = curves.iter().filter(|c| c.factor.is_none()).collect();
    let factors: Vec<String> = crate::first_seen(curves.iter().filter(|c| c.factor.is_some()), |c| c.factor.clone().unwrap_or_default());
    let mut panels: Vec<(String, Vec<Drawn>, bool)> = Vec::new();
    {
        let mut ds: Vec<Drawn> = Vec::new();
        for (i, c) in anchors.iter().enumerate() {
            ds.push(to_drawn(c, 2.0 * i as f64 + 1.0, size(&c.variant)));
        }
        panels.push(("the anchors and the authors' runs".into(), ds, true));
    }
    for f in &factors {
        let base: Vec<&Curve> = if paired.is_empty() { anchors.clone() } else { paired.iter().collect() };
        let mut ds = Vec::new();
        let mut k = 0.0;
        for a in &base {
            ds.push(to_drawn(a, k + 1.0, size(&a.variant)));
            k += 1.0;
            for v in curves.iter().filter(|c| c.factor.as_deref() == Some(f.as_str()) && c.anchor == a.anchor) {
                ds.push(to_drawn(v, k + 1.0, size(&v.variant)));
                k += 1.0;
            }
        }
        panels.push((format!("`{f}` flipped"), ds, false));
    }
    // In a dot plot the anchors' panel puts the authors' runs beside each anchor.
    let mut authors = authors;
    if dots {
        for (d, _) in authors.iter_mut() {
            d.slot = if d.anchor == "torch" { 2.0 } else { 4.0 };
        }
    }
    // Shared axes: everything drawn, cut at CLIP × the largest median on a log axis.
    let all_y = || panels.iter().flat_map(|p| p.1.iter()).chain(authors.iter().map(|a| &a.0)).flat_map(|d| d.runs.iter().flatten().map(|p| p.1)).filter(|y| y.is_finite());
    let (mut lo, mut hi) = all_y().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    if !lo.is_finite() {
        return Ok(None);
    }
    let mut cut = None;
    if log {
        let med_hi = panels.iter().flat_map(|p| p.1.iter()).chain(authors.iter().map(|a| &a.0)).flat_map(|d| d.median.iter().map(|p| p.1)).filter(|y| y.is_finite()).fold(f64::NEG_INFINITY, f64::max);
        if hi > med_hi + CLIP.log10() {
            hi = med_hi + CLIP.log10();
            cut = Some(hi);
        }
        if let Some((f, _)) = floor {
            lo = lo.min(tr(f));
            hi = hi.max(tr(f));
        }
    }
    let pad = ((hi - lo) * 0.08).max(if log { 0.02 } else { 1e-3 * hi.abs().max(1.0) });
    lo -= pad;
    hi += pad;
    let above = |ds: &[Drawn]| cut.map_or(0, |c| ds.iter().flat_map(|d| d.runs.iter()).filter(|r| r.iter().any(|p| p.1 > c)).count());
    let clamp = |y: f64| y.min(hi);
    let xmax = panels.iter().flat_map(|p| p.1.iter()).chain(authors.iter().map(|a| &a.0)).flat_map(|d| d.runs.iter().flatten().map(|p| p.0)).fold(1.0f64, f64::max);
    let slots = panels.iter().map(|p| p.1.len()).max().unwrap_or(1).max(if dots { 4 } else { 1 }) as f64;
    let (x0, x1) = match axis {
        _ if dots => (0.3, slots + 0.7),
        XAxis::Epochs => (1.0, xmax),
        _ => (0.0, xmax * 1.05),
    };
    // Layout: up to 3 columns; a shorter last row gets wider panels (no empty slot).
    let cols = panels.len().min(3);
    let rows = panels.len().div_ceil(cols);
    let (pw, ph) = (440u32, 330u32);
    // The legend column: 270 px, wider where a label would not fit (~7 px a character at 13 px).
    let longest = curves.iter().map(|c| c.variant.chars().count() + " (99 seeds)".len()).chain(authors.iter().map(|(_, n)| n.chars().count())).max().unwrap_or(0);
    let lw = (60 + 7 * longest as u32).max(270);
    let mut out = String::new();
    {
        let e = |x: &dyn std::fmt::Display| x.to_string();
        let root = SVGBackend::with_string(&mut out, (pw * cols as u32 + lw, ph * rows as u32 + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let (head, body) = root.split_vertically(40);
        head.draw(&Text::new(title.to_string(), (14, 10), ("sans-serif", 20))).map_err(|x| e(&x))?;
        let (grid, legend) = body.split_horizontally(pw * cols as u32);
        let row_areas = grid.split_evenly((rows, 1));
        let mut areas: Vec<Area> = Vec::new();
        for (r, ra) in row_areas.iter().enumerate() {
            let n = (panels.len() - r * cols).min(cols);
            areas.extend(ra.split_evenly((1, n)));
        }
        let y_desc = if log { format!("{} (log scale)", label(metric)) } else { label(metric).to_string() };
        for (area, (name, ds, first)) in areas.iter().zip(&panels) {
            let n_above = above(ds) + if *first { authors.iter().map(|a| above(std::slice::from_ref(&a.0))).sum() } else { 0 };
            let caption = if n_above > 0 { format!("{name} ({n_above} run{} above the axis)", if n_above == 1 { "" } else { "s" }) } else { name.clone() };
            let mut chart = ChartBuilder::on(area).caption(caption, ("sans-serif", 15)).margin(8).x_label_area_size(if dots { 44 } else { 34 }).y_label_area_size(60).build_cartesian_2d(x0..x1, lo..hi).map_err(|x| e(&x))?;
            let mut mesh = chart.configure_mesh();
            mesh.y_desc(y_desc.as_str()).light_line_style(WHITE);
            if dots {
                mesh.disable_x_mesh().x_labels(0);
            } else {
                mesh.x_desc(axis.label()).x_labels(if axis == XAxis::Epochs { epochs.clamp(2, 10) } else { 5 });
                if axis == XAxis::Epochs {
                    mesh.x_label_formatter(&|x| format!("{x:.0}"));
                } else {
                    mesh.x_label_formatter(&|x| if *x >= 1e4 { format!("{:.0}k", x / 1e3) } else { format!("{x:.0}") });
                }
            }
            if log {
                mesh.y_labels(0);
            }
            mesh.draw().map_err(|x| e(&x))?;
            if log {
                for v in log_ticks(lo, hi) {
                    let y = v.log10();
                    chart.draw_series(std::iter::once(PathElement::new(vec![(x0, y), (x1, y)], RGBColor(225, 225, 225).stroke_width(1)))).map_err(|x| e(&x))?;
                    let (px, py) = chart.backend_coord(&(x0, y));
                    let (ax, ay) = area.get_base_pixel();
                    area.draw(&Text::new(tick_text(v), (px - ax - 8 - 7 * tick_text(v).len() as i32, py - ay - 6), ("sans-serif", 12))).map_err(|x| e(&x))?;
                }
            }
            if let Some((f, what)) = floor {
                let y = tr(f);
                chart.draw_series(DashedLineSeries::new(vec![(x0, y), (x1, y)], 3, 4, BLACK.stroke_width(1))).map_err(|x| e(&x))?;
                let (px, py) = chart.backend_coord(&(x0, y));
                let (ax, ay) = area.get_base_pixel();
                area.draw(&Text::new(what.to_string(), (px - ax + 6, py - ay - 16), ("sans-serif", 11))).map_err(|x| e(&x))?;
            }
            let here: Vec<&Drawn> = ds.iter().chain(authors.iter().filter(|_| *first).map(|a| &a.0)).collect();
            for d in here {
                if dots {
                    // One dot per run, spread a little sideways, and the median as a bar.
                    let n = d.runs.len().max(1) as f64;
                    for (i, r) in d.runs.iter().enumerate() {
                        let Some(p) = r.first() else { continue };
                        let x = d.slot + 0.28 * ((i as f64 + 0.5) / n - 0.5);
                        if d.authors {
                            chart.draw_series(std::iter::once(Cross::new((x, clamp(p.1)), 5, d.colour.stroke_width(2)))).map_err(|x| e(&x))?;
                        } else {
                            chart.draw_series(std::iter::once(Circle::new((x, clamp(p.1)), 4, d.colour.filled()))).map_err(|x| e(&x))?;
                        }
                    }
                    if let Some(m) = d.median.first() {
                        chart.draw_series(std::iter::once(PathElement::new(vec![(d.slot - 0.25, clamp(m.1)), (d.slot + 0.25, clamp(m.1))], d.colour.stroke_width(3)))).map_err(|x| e(&x))?;
                    }
                    continue;
                }
                for r in &d.runs {
                    let pts: Vec<(f64, f64)> = r.iter().map(|p| (p.0, clamp(p.1))).collect();
                    chart.draw_series(std::iter::once(PathElement::new(pts, d.colour.mix(0.35).stroke_width(1)))).map_err(|x| e(&x))?;
                }
                let med: Vec<(f64, f64)> = d.median.iter().map(|p| (p.0, clamp(p.1))).collect();
                if d.dashed {
                    chart.draw_series(DashedLineSeries::new(med.clone(), 8, 5, d.colour.stroke_width(d.width))).map_err(|x| e(&x))?;
                } else {
                    chart.draw_series(LineSeries::new(med.clone(), d.colour.stroke_width(d.width))).map_err(|x| e(&x))?;
                }
                if med.len() <= 12 {
                    chart.draw_series(med.iter().map(|&p| Circle::new(p, 3, d.colour.filled()))).map_err(|x| e(&x))?;
                }
            }
            if dots {
                // Name every column under the axis.
                let (ax, ay) = area.get_base_pixel();
                for d in ds.iter().chain(authors.iter().filter(|_| *first).map(|a| &a.0)) {
                    let (px, py) = chart.backend_coord(&(d.slot, lo));
                    area.draw(&Text::new(d.name.clone(), (px - ax - 3 * d.name.len() as i32, py - ay + 8), ("sans-serif", 11))).map_err(|x| e(&x))?;
                }
            }
        }
        legend_column(&legend, curves, &authors, dots, !paired.is_empty()).map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
    }
    Ok(Some(out))
}

fn legend_column(legend: &Area, curves: &[Curve], authors: &[(Drawn, String)], dots: bool, paired: bool) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let mut y = 20;
    let mut notes = vec![if dots { "dots: one per run; bar: the median" } else { "thin: one line per run; bold: the median" }, "solid: anchor; dashed: its variant"];
    if paired {
        notes.push("factor panels: anchors over the variants' seeds");
    }
    for h in notes {
        legend.draw(&Text::new(h, (10, y), ("sans-serif", 12))).map_err(|x| e(&x))?;
        y += 16;
    }
    y += 12;
    let mut seen: Vec<&str> = Vec::new();
    for c in curves {
        if seen.contains(&c.variant.as_str()) {
            continue;
        }
        seen.push(&c.variant);
        let col = colour(&c.variant);
        if c.factor.is_some() {
            legend.draw(&PathElement::new(vec![(10, y), (20, y)], col.stroke_width(2))).map_err(|x| e(&x))?;
            legend.draw(&PathElement::new(vec![(28, y), (38, y)], col.stroke_width(2))).map_err(|x| e(&x))?;
        } else {
            legend.draw(&PathElement::new(vec![(10, y), (40, y)], col.stroke_width(3))).map_err(|x| e(&x))?;
        }
        let n = c.runs.len();
        legend.draw(&Text::new(format!("{} ({n} seed{})", c.variant, if n == 1 { "" } else { "s" }), (48, y - 7), ("sans-serif", 13))).map_err(|x| e(&x))?;
        y += 20;
    }
    for (d, name) in authors {
        legend.draw(&Cross::new((25, y), 6, d.colour.stroke_width(2))).map_err(|x| e(&x))?;
        legend.draw(&Text::new(name.clone(), (48, y - 7), ("sans-serif", 12))).map_err(|x| e(&x))?;
        y += 20;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// A finished run of 4 epochs and an unfinished one of 2: the median of both for two epochs,
    /// then the finished run's values, not a curve cut at epoch 2.
    #[test]
    fn the_median_runs_to_the_longest_run() {
        let m = super::median_series(&[vec![1.0, 2.0, 3.0, 4.0], vec![3.0, 4.0]]);
        assert_eq!(m, [2.0, 3.0, 3.0, 4.0]);
        assert!(super::median_series(&[]).is_empty());
    }
}
