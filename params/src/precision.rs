//! The working precision of a model, on the host: its name and its rounding grid. (Its Burn dtype
//! is `qcreep_backends::device::PrecisionExt`.)
use crate::ParamsError;

/// Working precision of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Precision {
    /// float32.
    F32,
    /// float64.
    F64,
}

impl Precision {
    /// The CLI name.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
    /// Round a value to this precision's grid (identity for f64).
    pub fn round(self, x: f64) -> f64 {
        match self {
            Precision::F32 => x as f32 as f64,
            Precision::F64 => x,
        }
    }
    /// Parse a CLI name.
    pub fn parse(s: &str) -> Result<Self, ParamsError> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => Err(ParamsError::UnknownDtype { name: s.to_string() }),
        }
    }
}

