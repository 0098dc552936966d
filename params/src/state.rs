//! Host-side parameters keyed by the authors' PyTorch `state_dict` names (docs/cli.md), with the
//! validation every importer goes through: missing and unknown keys, shapes, complex values
//! where only real ones are allowed, NaN and Inf.
use crate::ParamsError;
use std::collections::BTreeMap;

/// One named host array in C order: real part and, for a complex parameter, imaginary part.
#[derive(Debug, Clone, PartialEq)]
pub struct HostArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Real part, C order.
    pub re: Vec<f64>,
    /// Imaginary part, C order (complex arrays only).
    pub im: Option<Vec<f64>>,
}

impl HostArray {
    /// A real array.
    pub fn real(shape: Vec<usize>, re: Vec<f64>) -> Self {
        Self { shape, re, im: None }
    }
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.re.len()
    }
    /// Whether it has no elements.
    pub fn is_empty(&self) -> bool {
        self.re.is_empty()
    }
}

/// Parameters by state-dict name.
pub type StateDict = BTreeMap<String, HostArray>;

/// What a level expects under one key.
#[derive(Debug, Clone)]
pub struct KeySpec {
    /// The state-dict name.
    pub name: &'static str,
    /// The expected shape.
    pub shape: Vec<usize>,
    /// Whether the parameter may be complex (quantum weights and their biases).
    pub quantum: bool,
}

/// The keys of a level with `c` input channels, in state-dict order.
pub fn expected_keys(level: u8, c: usize) -> Vec<KeySpec> {
    let k = |name, shape: Vec<usize>, quantum| KeySpec { name, shape, quantum };
    let mut v = if level == 0 {
        vec![
            k("layers.0.weight", vec![32, c, 3, 3], false),
            k("layers.0.bias", vec![32], false),
            k("layers.1.weight", vec![16, 32, 3, 3], false),
            k("layers.1.bias", vec![16], false),
        ]
    } else {
        vec![
            k("layers.0.weight", vec![32, c, 15], true),
            k("layers.0.bias", vec![32, 1], true),
            k("layers.1.weight", vec![16, 32, 15], true),
            k("layers.1.bias", vec![16, 1], true),
        ]
    };
    if level == 2 {
        v.push(k("layers.3.params", vec![10, 16383], true));
        v.push(k("layers.3.bias", vec![10], true));
    } else {
        v.push(k("layers.3.weight", vec![10, crate::FLAT_FEATURES], false));
        v.push(k("layers.3.bias", vec![10], false));
    }
    v
}

/// The learnable output scale of the level-2 readout, `z = s·p + b` (the readout-scale control
/// of the study, `qcreep train --readout-scale`): an optional key of shape `(1,)`, real, at level 2
/// only. The authors' models have none; a state dict without it is the plain readout (`s = 1`).
pub const READOUT_SCALE: &str = "layers.3.scale";

/// The keys a level may have besides [`expected_keys`]: [`READOUT_SCALE`] at level 2.
pub fn optional_keys(level: u8) -> Vec<KeySpec> {
    if level == 2 { vec![KeySpec { name: READOUT_SCALE, shape: vec![1], quantum: false }] } else { Vec::new() }
}

/// The number of input channels a state dict implies (from `layers.0.weight`).
pub fn channels(sd: &StateDict) -> Result<usize, ParamsError> {
    let w = sd.get("layers.0.weight").ok_or_else(|| ParamsError::MissingKey { key: "layers.0.weight".into() })?;
    match w.shape.get(1) {
        Some(&c) if c == 1 || c == 3 => Ok(c),
        _ => Err(ParamsError::Shape {
            key: "layers.0.weight".into(),
            expected: "(32, C, 3, 3) or (32, C, 15) with C = 1 or 3".into(),
            found: w.shape.clone(),
        }),
    }
}

/// Check a state dict against a level: every key present, none unknown, shapes exact,
/// complex values only on quantum parameters, every value finite. The [`optional_keys`] are
/// checked the same way where present.
pub fn validate(level: u8, sd: &StateDict) -> Result<usize, ParamsError> {
    if level > 2 {
        return Err(ParamsError::Level { level });
    }
    let c = channels(sd)?;
    let specs = expected_keys(level, c);
    let optional = optional_keys(level);
    for key in sd.keys() {
        if !specs.iter().chain(&optional).any(|s| s.name == key) {
            return Err(ParamsError::UnknownKey {
                key: key.clone(),
                level,
                expected: specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", "),
            });
        }
    }
    let present = optional.iter().filter(|s| sd.contains_key(s.name));
    for s in specs.iter().chain(present) {
        let a = sd.get(s.name).ok_or_else(|| ParamsError::MissingKey { key: s.name.into() })?;
        if a.shape != s.shape {
            return Err(ParamsError::Shape { key: s.name.into(), expected: format!("{:?}", s.shape), found: a.shape.clone() });
        }
        if a.im.is_some() && !s.quantum {
            return Err(ParamsError::ComplexNotAllowed { key: s.name.into() });
        }
        let bad = a.re.iter().chain(a.im.iter().flatten()).position(|v| !v.is_finite());
        if let Some(i) = bad {
            return Err(ParamsError::NonFinite { key: s.name.into(), index: i % a.len().max(1) });
        }
    }
    Ok(c)
}

/// The level a state dict is for: `layers.3.params` means 2, a `(C_out, C_in, 15)` first weight 1,
/// otherwise 0.
pub fn infer_level(sd: &StateDict) -> u8 {
    if sd.contains_key("layers.3.params") {
        2
    } else if sd.get("layers.0.weight").is_some_and(|w| w.shape.len() == 3) {
        1
    } else {
        0
    }
}
