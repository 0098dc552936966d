//! Tolerances: relative with an absolute floor (Burn's `Tolerance` semantics), each with the
//! reason for its value, chosen per check and dtype and scaled with the problem size.
use qcreep_backends::Precision;
use qcreep_reports::ToleranceJson;

/// A tolerance and its reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Tolerance {
    /// Relative bound.
    pub rel: f64,
    /// Absolute bound.
    pub abs: f64,
    /// Why this value.
    pub reason: String,
}

/// Unit roundoff of a precision: `2^-24` for f32, `2^-53` for f64.
pub fn unit(p: Precision) -> f64 {
    match p {
        Precision::F32 => 2f64.powi(-24),
        Precision::F64 => 2f64.powi(-53),
    }
}

impl Tolerance {
    /// From parts.
    pub fn new(rel: f64, abs: f64, reason: impl Into<String>) -> Self {
        Self { rel, abs, reason: reason.into() }
    }

    /// `k·u` relative and absolute: for results that are a few roundings away from exact.
    pub fn roundings(p: Precision, k: f64, why: &str) -> Self {
        let u = unit(p);
        Self::new(k * u, k * u, format!("{k}·u (u = {u:.1e}): {why}"))
    }

    /// Whether `(abs, rel)` errors pass: `abs ≤ self.abs` or `rel ≤ self.rel`; NaN fails.
    pub fn passes(&self, abs: f64, rel: f64) -> bool {
        !(abs.is_nan() || rel.is_nan()) && (abs <= self.abs || rel <= self.rel)
    }

    /// How far inside: `max(tol_abs/abs, tol_rel/rel)`; `None` when both errors are 0.
    pub fn margin(&self, abs: f64, rel: f64) -> Option<f64> {
        if abs == 0.0 && rel == 0.0 {
            return None;
        }
        let a = if abs > 0.0 { self.abs / abs } else { f64::INFINITY };
        let r = if rel > 0.0 { self.rel / rel } else { f64::INFINITY };
        Some(a.max(r))
    }

    /// For the report.
    pub fn json(&self) -> ToleranceJson {
        ToleranceJson { rel: self.rel, abs: self.abs, reason: self.reason.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_is_relative_or_absolute_and_rejects_nan() {
        let t = Tolerance::new(1e-6, 1e-9, "test");
        assert!(t.passes(1e-10, 1.0));
        assert!(t.passes(1.0, 1e-7));
        assert!(!t.passes(1e-8, 1e-5));
        assert!(!t.passes(f64::NAN, 0.0));
        assert_eq!(t.margin(0.0, 0.0), None);
        assert!((t.margin(1e-9, 1e-6).unwrap() - 1.0).abs() < 1e-12);
    }
}
