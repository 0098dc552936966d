//! Evaluating the model on one "side" (a device and dtype, the float64 reference, or outputs
//! saved by PyTorch/JAX in the `eval` layout) and comparing two sides layer by layer.
use crate::bridge::{self, err_r, host};
use crate::checks::{backward_cross_entropy, cross_entropy_host, model_tolerance};
use crate::tolerance::Tolerance;
use crate::ConformanceError;
use ndarray::Array4;
use qcreep_backends::layers::Convention;
use qcreep_backends::model::{HybridNet, ModelOptions};
use qcreep_data::npz::{NpyData, read_npz};
use qcreep_params::state::StateDict;
use qcreep_backends::{BackendError, DeviceName, Precision};
use qcreep_reports::ToleranceJson;
use serde::Serialize;
use std::path::PathBuf;

/// One side of a comparison.
#[derive(Debug, Clone)]
pub enum Side {
    /// A Burn device in a precision.
    Device(DeviceName, Precision),
    /// The float64 reference simulator.
    Reference,
    /// Outputs written in the `eval` layout (`logits`, optional `act.<name>`, `grad.<key>`).
    Saved(PathBuf),
}

impl Side {
    /// Parse `DEV[:DTYPE]`, `reference`, or a path ending in `.npz`.
    pub fn parse(s: &str) -> Result<Self, BackendError> {
        if s == "reference" {
            return Ok(Side::Reference);
        }
        if s.ends_with(".npz") {
            return Ok(Side::Saved(PathBuf::from(s)));
        }
        let (d, t) = s.split_once(':').unwrap_or((s, "f32"));
        Ok(Side::Device(DeviceName::parse(d)?, Precision::parse(t)?))
    }

    /// The least precise dtype this side computes in.
    pub fn precision(&self) -> Precision {
        match self {
            Side::Device(_, p) => *p,
            Side::Reference => Precision::F64,
            // Outputs of PyTorch/JAX runs are usually float32.
            Side::Saved(_) => Precision::F32,
        }
    }

    /// For reports.
    pub fn label(&self) -> String {
        match self {
            Side::Device(d, p) => format!("{}:{}", d.as_str(), p.name()),
            Side::Reference => "reference:f64".into(),
            Side::Saved(p) => p.display().to_string(),
        }
    }
}

/// Images `(B, C, 32, 32)` and optional labels.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// Images, C order.
    pub images: Array4<f64>,
    /// Labels in `0..10`.
    pub labels: Option<Vec<usize>>,
}

/// What one side computed.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// Activations by layer name, flattened, in model order; the last is `layers.3` (logits).
    pub acts: Vec<(String, Vec<f64>)>,
    /// Logits `(B, 10)` flattened.
    pub logits: Vec<f64>,
    /// Mean cross-entropy when labels were given.
    pub loss: Option<f64>,
    /// Gradients by state-dict name.
    pub grads: Option<StateDict>,
}

/// Evaluate the model with parameters `sd` on one side.
pub fn evaluate(side: &Side, level: u8, sd: &StateDict, inputs: &Inputs, convention: Convention, grads: bool) -> Result<Outputs, ConformanceError> {
    let c = qcreep_params::state::validate(level, sd)?;
    let (b, ci, h, w) = inputs.images.dim();
    if ci != c || h != 32 || w != 32 {
        return Err(ConformanceError::Input(format!("images: expected shape ({b}, {c}, 32, 32) to match the parameters, found ({b}, {ci}, {h}, {w})")));
    }
    if grads && inputs.labels.is_none() {
        return Err(ConformanceError::Input("gradients need labels in the input file".into()));
    }
    match side {
        Side::Reference => {
            let net = qcreep_reference::model::HybridNet {
                level,
                convention: match convention {
                    Convention::Code => qcreep_reference::Convention::Code,
                    Convention::Paper => qcreep_reference::Convention::Paper,
                },
                params: bridge::from_state(sd),
            };
            let fwd = net.forward(&inputs.images)?;
            let acts: Vec<(String, Vec<f64>)> = fwd.acts.iter().map(|(k, a)| (k.clone(), a.iter().copied().collect())).collect();
            let logits = fwd.logits.iter().copied().collect();
            let (loss, g) = match &inputs.labels {
                Some(l) => {
                    let (loss, gl) = qcreep_reference::layers::cross_entropy(&fwd.logits, l);
                    let g = if grads { Some(bridge::to_state(&net.backward(&fwd, &gl)?)) } else { None };
                    (Some(loss), g)
                }
                None => (None, None),
            };
            Ok(Outputs { acts, logits, loss, grads: g })
        }
        Side::Device(d, p) => {
            let device = d.probe()?;
            let device = if grads { device.autodiff() } else { device };
            let opts = ModelOptions { convention, ..ModelOptions::default() };
            let model = HybridNet::from_state(level, sd, &device, *p, &opts)?;
            let x = bridge::tensor(inputs.images.iter().copied().collect(), [b, c, 32, 32], &device, *p);
            let (logits, acts) = model.forward_traced(x);
            let acts_h: Vec<(String, Vec<f64>)> = acts.iter().map(|(k, t)| (k.clone(), host(t))).collect();
            let logits_h = host(&logits);
            let (loss, g) = match &inputs.labels {
                Some(l) if grads => {
                    let (loss, _, g) = backward_cross_entropy(logits, l, &device, *p);
                    (Some(loss), Some(model.grads_state(&g)))
                }
                Some(l) => (Some(cross_entropy_host(&logits_h, l).0), None),
                None => (None, None),
            };
            Ok(Outputs { acts: acts_h, logits: logits_h, loss, grads: g })
        }
        Side::Saved(path) => {
            let arrays = read_npz(path)?;
            let real = |k: &str, a: &qcreep_data::npz::NpyArray| -> Result<Vec<f64>, ConformanceError> {
                match &a.data {
                    NpyData::Real(v) => Ok(v.clone()),
                    NpyData::Int(v) => Ok(v.iter().map(|&x| x as f64).collect()),
                    NpyData::Complex(..) => Err(ConformanceError::Input(format!("{}: {k} must be real", path.display()))),
                }
            };
            let lg = arrays.get("logits").ok_or_else(|| ConformanceError::Input(format!("{}: missing key logits", path.display())))?;
            if lg.shape != [b, 10] {
                return Err(ConformanceError::Input(format!("{}: logits: expected shape ({b}, 10), found {:?}", path.display(), lg.shape)));
            }
            let mut acts = Vec::new();
            for name in ["layers.0", "layers.1", "flatten"] {
                if let Some(a) = arrays.get(&format!("act.{name}")) {
                    acts.push((name.to_string(), real(name, a)?));
                }
            }
            let logits = real("logits", lg)?;
            acts.push(("layers.3".to_string(), logits.clone()));
            let loss = arrays.get("loss").map(|a| real("loss", a)).transpose()?.and_then(|v| v.first().copied());
            let mut g = StateDict::new();
            for (k, a) in &arrays {
                if let Some(key) = k.strip_prefix("grad.") {
                    let (re, im) = match &a.data {
                        NpyData::Real(v) => (v.clone(), None),
                        NpyData::Complex(re, im) => (re.clone(), Some(im.clone())),
                        NpyData::Int(_) => return Err(ConformanceError::Input(format!("{}: {k} must be floating point", path.display()))),
                    };
                    g.insert(key.to_string(), qcreep_params::state::HostArray { shape: a.shape.clone(), re, im });
                }
            }
            Ok(Outputs { acts, logits, loss, grads: (!g.is_empty()).then_some(g) })
        }
    }
}

/// One row of a diff.
#[derive(Debug, Clone, Serialize)]
pub struct DiffRow {
    /// Layer or parameter name.
    pub name: String,
    /// `activation` or `gradient`.
    pub kind: String,
    /// `max |a − b|`.
    pub max_abs: f64,
    /// `‖a − b‖₂/‖b‖₂`.
    pub max_rel: f64,
    /// The conformance tolerance for this row.
    pub tolerance: ToleranceJson,
    /// Whether within tolerance.
    pub within: bool,
}

/// A diff report, schema `qcreep.diff/1`.
#[derive(Debug, Clone, Serialize)]
pub struct DiffReport {
    /// `qcreep.diff/1`.
    pub schema: String,
    /// Git revision.
    pub revision: String,
    /// Side a.
    pub a: String,
    /// Side b.
    pub b: String,
    /// Level.
    pub level: u8,
    /// Rows in model order, then gradients.
    pub rows: Vec<DiffRow>,
    /// The first row outside tolerance.
    pub first_divergence: Option<String>,
}

/// Compare two sides' outputs layer by layer (and gradient by gradient).
pub fn compare(a: &Outputs, b: &Outputs, level: u8, pa: Precision, pb: Precision, labels: (String, String)) -> DiffReport {
    let p = if pa == Precision::F32 || pb == Precision::F32 { Precision::F32 } else { Precision::F64 };
    let mut rows = Vec::new();
    let mut push = |name: &str, kind: &str, x: &[f64], y: &[f64], tol: &Tolerance| {
        if x.len() != y.len() {
            rows.push(DiffRow { name: name.into(), kind: kind.into(), max_abs: f64::NAN, max_rel: f64::NAN, tolerance: tol.json(), within: false });
            return;
        }
        let (ab, rl) = err_r(x, y);
        rows.push(DiffRow { name: name.into(), kind: kind.into(), max_abs: ab, max_rel: rl, tolerance: tol.json(), within: tol.passes(ab, rl) });
    };
    let tf = model_tolerance(level, p, false);
    for (name, x) in &a.acts {
        if let Some((_, y)) = b.acts.iter().find(|(n, _)| n == name) {
            push(name, "activation", x, y, &tf);
        }
    }
    if let (Some(ga), Some(gb)) = (&a.grads, &b.grads) {
        let tg = model_tolerance(level, p, true);
        for (k, x) in ga {
            if let Some(y) = gb.get(k) {
                push(&format!("grad.{k}"), "gradient", &x.re, &y.re, &tg);
                if let (Some(xi), Some(yi)) = (&x.im, &y.im) {
                    if !k.ends_with("bias") {
                        push(&format!("grad.{k} (imag)"), "gradient", xi, yi, &tg);
                    }
                }
            }
        }
    }
    let first = rows.iter().find(|r| !r.within).map(|r| r.name.clone());
    DiffReport { schema: qcreep_reports::DIFF_SCHEMA.into(), revision: qcreep_reports::revision(), a: labels.0, b: labels.1, level, rows, first_divergence: first }
}
