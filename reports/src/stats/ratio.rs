//! The interval of a ratio of two estimates (a factor's effect as a share of the gap between the
//! anchors): Fieller's theorem, which, unlike the ratio of the point estimates with a delta-method
//! error, says when no bounded interval exists.
//!
//! For estimates `a`, `b` with variances `v_a`, `v_b`, covariance `c` and a t quantile `t`, the
//! set of ratios `r` with `(a − r b)² ≤ t² (v_a − 2 r c + r² v_b)` is
//! `(b² − t² v_b) r² − 2 (a b − t² c) r + (a² − t² v_a) ≤ 0`: a bounded interval exactly when
//! `b² > t² v_b`, i.e. when `b` itself is distinguishable from 0 at that level. Check in
//! `tests/stats.rs`: both endpoints satisfy the equality (the residual, relative to `a²`), and
//! with `v_b = c = 0` it is `a/b ± t √v_a / |b|`.

/// The Fieller interval of `a / b` at quantile `t`; `None` when it is not bounded.
pub fn fieller(a: f64, b: f64, va: f64, vb: f64, c: f64, t: f64) -> Option<(f64, f64)> {
    let t2 = t * t;
    let qa = b * b - t2 * vb;
    if !(qa > 0.0) {
        return None;
    }
    let qb = a * b - t2 * c;
    let qc = a * a - t2 * va;
    let disc = qb * qb - qa * qc;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((qb - s) / qa, (qb + s) / qa))
}
