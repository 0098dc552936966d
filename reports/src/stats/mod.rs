//! The study's statistics, grouped by what they compute:
//!
//! - [`dist`]: Student's t (CDF, quantile) via the regularised incomplete beta function;
//! - [`ttest`]: paired, Welch and equal-spread t tests of a difference, their intervals, their
//!   p-values and the equivalence (TOST) p-value against a margin;
//! - [`multiple`]: Holm and Benjamini–Hochberg adjusted p-values;
//! - [`robust`]: quantiles, median, quartiles;
//! - [`ratio`]: Fieller's interval of a ratio;
//! - [`verdict`]: the verdict vocabulary (reproduced / differs / inconclusive), its margins and
//!   the adjusted family.
//!
//! Every method is tested against a textbook example in `reports/tests/stats.rs`.
pub mod dist;
pub mod multiple;
pub mod ratio;
pub mod robust;
pub mod ttest;
pub mod verdict;

pub use ttest::{Method, Summary, TTest, equal_spread, mean_std, paired, summary, welch};

/// The two-sided 97.5% quantile of Student's t with `df` degrees of freedom (NaN for 0).
pub fn t975(df: usize) -> f64 {
    if df == 0 { f64::NAN } else { dist::t_quantile(0.975, df as f64) }
}

/// Mean of `d` with its 95% t interval (`None` below two values).
pub fn t_interval(d: &[f64]) -> (f64, Option<(f64, f64)>) {
    let (m, _) = mean_std(d);
    (m, paired(d).map(|t| t.interval(0.95)))
}
