//! Helpers shared by the backends' integration tests.

/// `‖a − b‖₂ / ‖b‖₂`: the relative 2-norm error of `a` against the reference `b`.
pub fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    d / b.iter().map(|y| y * y).sum::<f64>().sqrt().max(f64::MIN_POSITIVE)
}
