//! Multiplicity: adjusted p-values for a family of tests.
//!
//! - [`holm`]: Holm's step-down (1979), which controls the family-wise error rate under any
//!   dependence; the reports use it.
//! - [`benjamini_hochberg`]: the step-up procedure of Benjamini and Hochberg (1995), which
//!   controls the false discovery rate for independent or positively dependent tests.
//!
//! Both return adjusted p-values in the input order (reject where adjusted ≤ α). Textbook check
//! in `tests/stats.rs`: the 15 p-values of Benjamini and Hochberg's own example, where at 0.05
//! Holm rejects 3 and BH rejects 4.

/// The order that sorts `p` ascending (NaN last).
fn ascending(p: &[f64]) -> Vec<usize> {
    let mut o: Vec<usize> = (0..p.len()).collect();
    o.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    o
}

/// Holm-adjusted p-values: `max_{j ≤ i} (m − j + 1) p_(j)`, capped at 1.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut out = vec![f64::NAN; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in ascending(p).iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// Benjamini–Hochberg-adjusted p-values: `min_{j ≥ i} m p_(j) / j`, capped at 1.
pub fn benjamini_hochberg(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut out = vec![f64::NAN; m];
    let mut running: f64 = 1.0;
    let o = ascending(p);
    for (rank, &i) in o.iter().enumerate().rev() {
        running = running.min(m as f64 * p[i] / (rank + 1) as f64);
        out[i] = running.min(1.0);
    }
    out
}
