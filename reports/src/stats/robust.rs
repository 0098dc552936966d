//! Robust summaries for heavy-tailed metrics (a diverging seed's loss is 10⁵ times the others'):
//! quantiles (R's default, type 7: linear between order statistics), the median and the
//! interquartile range. Textbook check in `tests/stats.rs`: `quantile(1:10)` in R gives 3.25,
//! 5.5, 7.75.

/// The `q`-quantile of `x` (type 7; NaN for an empty slice).
pub fn quantile(x: &[f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    let h = (s.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    s[lo] + (h - lo as f64) * (s[hi] - s[lo])
}

/// `(first quartile, median, third quartile)`.
pub fn quartiles(x: &[f64]) -> (f64, f64, f64) {
    (quantile(x, 0.25), quantile(x, 0.5), quantile(x, 0.75))
}

/// The median.
pub fn median(x: &[f64]) -> f64 {
    quantile(x, 0.5)
}
