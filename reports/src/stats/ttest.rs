//! Student-t inference on means: the paired (one-sample) test, Welch's test of two means, and the
//! test of a mean against a published mean whose runs' spread is unknown; each gives a
//! [`TTest`], from which the 95% interval, the two-sided p-value of "no difference" and the
//! equivalence (TOST) p-value against a margin follow.
//!
//! Textbook checks in `tests/stats.rs`: Student's sleep data (Cushny and Peebles; R's
//! `t.test(extra ~ group, sleep, paired = TRUE)`: t = 4.0621, df 9, p = 0.002833, interval
//! [0.700, 2.460]) and the first example of Welch's test on Wikipedia (t = −2.46, ν = 24.99,
//! p = 0.021).
use super::dist::{t_quantile, t_sf};

/// How a [`TTest`] was formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Mean of paired differences, `n − 1` degrees of freedom.
    Paired,
    /// Welch: unequal variances, Welch–Satterthwaite degrees of freedom (not rounded).
    Welch,
    /// Against a mean of `m` runs whose spread is unknown and taken to be ours:
    /// `se = s · √(1/n + 1/m)`, `n − 1` degrees of freedom.
    EqualSpread,
}

impl Method {
    /// Name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Paired => "paired t",
            Method::Welch => "Welch",
            Method::EqualSpread => "t, their spread taken as ours",
        }
    }
}

/// An estimate of a difference with its standard error and degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TTest {
    /// The estimated difference.
    pub estimate: f64,
    /// Its standard error (0 when every value agrees).
    pub se: f64,
    /// Degrees of freedom.
    pub df: f64,
    /// How it was formed.
    pub method: Method,
}

/// `(mean, sample std, n)`.
pub type Summary = (f64, f64, usize);

impl TTest {
    /// The two-sided `level` interval (`level` = 0.95 for a 95% interval).
    pub fn interval(&self, level: f64) -> (f64, f64) {
        let h = if self.se == 0.0 { 0.0 } else { t_quantile(0.5 + 0.5 * level, self.df) * self.se };
        (self.estimate - h, self.estimate + h)
    }

    /// The two-sided p-value of `H₀: difference = 0` (1 when the estimate is 0 with no spread, 0
    /// when it is not).
    pub fn p_value(&self) -> f64 {
        if self.se == 0.0 {
            return if self.estimate == 0.0 { 1.0 } else { 0.0 };
        }
        (2.0 * t_sf((self.estimate / self.se).abs(), self.df)).min(1.0)
    }

    /// The equivalence p-value against `±margin` (Schuirmann's two one-sided tests: the larger
    /// of the p-values of `H₀: d ≤ −margin` and `H₀: d ≥ +margin`). Below α it shows
    /// `|d| < margin`; below 0.025 exactly when the 95% interval lies inside `(−margin, margin)`.
    pub fn p_equivalence(&self, margin: f64) -> f64 {
        if self.se == 0.0 {
            return if self.estimate.abs() < margin { 0.0 } else { 1.0 };
        }
        let lower = t_sf((self.estimate + margin) / self.se, self.df);
        let upper = t_sf((margin - self.estimate) / self.se, self.df);
        lower.max(upper)
    }
}

/// Mean and sample standard deviation (`n − 1`; 0 for one value).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    if x.len() < 2 {
        return (m, 0.0);
    }
    (m, (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
}

/// `(mean, std, n)` of `x`.
pub fn summary(x: &[f64]) -> Summary {
    let (m, s) = mean_std(x);
    (m, s, x.len())
}

/// The mean of paired differences `d` (`None` below two).
pub fn paired(d: &[f64]) -> Option<TTest> {
    if d.len() < 2 {
        return None;
    }
    let (m, s) = mean_std(d);
    Some(TTest { estimate: m, se: s / (d.len() as f64).sqrt(), df: (d.len() - 1) as f64, method: Method::Paired })
}

/// Welch's test of `mean(a) − mean(b)` from summaries (`None` below two runs on a side).
pub fn welch((m1, s1, n1): Summary, (m2, s2, n2): Summary) -> Option<TTest> {
    if n1 < 2 || n2 < 2 {
        return None;
    }
    let (v1, v2) = (s1 * s1 / n1 as f64, s2 * s2 / n2 as f64);
    let se = (v1 + v2).sqrt();
    let df = if se == 0.0 { (n1 + n2 - 2) as f64 } else { (v1 + v2).powi(2) / (v1 * v1 / (n1 - 1) as f64 + v2 * v2 / (n2 - 1) as f64) };
    Some(TTest { estimate: m1 - m2, se, df, method: Method::Welch })
}

/// `mean(a) − c`, where `c` is the mean of `m` runs whose spread is unknown and taken to be
/// `a`'s ([`Method::EqualSpread`]; `None` below two runs of `a`).
pub fn equal_spread((mean, s, n): Summary, c: f64, m: usize) -> Option<TTest> {
    if n < 2 || m == 0 {
        return None;
    }
    Some(TTest { estimate: mean - c, se: s * (1.0 / n as f64 + 1.0 / m as f64).sqrt(), df: (n - 1) as f64, method: Method::EqualSpread })
}
