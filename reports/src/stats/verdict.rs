//! The verdict vocabulary, its equivalence margins, and the multiplicity-adjusted family a
//! report's verdicts come from.
//!
//! Every comparison of a report (an anchor against the authors' runs, a variant against its
//! anchor) is one [`TTest`] of a difference. Over the report's family of comparisons:
//!
//! - `p` is the two-sided p-value of "no difference", `p_adj` its **Holm** adjustment over the
//!   family ([`super::multiple::holm`]);
//! - `p_equiv` is the TOST p-value against the metric's [`Margin`], `p_equiv_adj` its Holm
//!   adjustment over the family.
//!
//! and the verdict is
//!
//! - **equivalent** (*reproduced*, or *no effect*) when `p_equiv_adj ≤` [`EQUIVALENCE_ALPHA`]:
//!   for a single test, exactly the 95% interval of the difference inside `±margin`;
//! - else **differs** when `p_adj ≤` [`ALPHA`]: for a single test, the 95% interval excludes 0;
//! - else **inconclusive**: the data neither place the difference within the margin nor
//!   separate it from zero. An interval that contains zero is *not* evidence of no effect.
//!
//! The intervals printed beside are the unadjusted 95% intervals.
use super::TTest;
use super::multiple::holm;

/// Family-wise level of the difference tests.
pub const ALPHA: f64 = 0.05;

/// Level of each one-sided test of the TOST: 0.025, so that a single equivalence holds exactly
/// when the 95% interval lies inside the margin (the rule the referee asked for; the usual TOST
/// at 0.05 is the 90% interval, and more lenient).
pub const EQUIVALENCE_ALPHA: f64 = 0.025;

/// What a verdict says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Within the margin (TOST, adjusted).
    Equivalent,
    /// Different from zero (two-sided, adjusted).
    Differs,
    /// Neither.
    Inconclusive,
    /// No test: a side has fewer than two runs and no spread.
    Untested,
}

impl Verdict {
    /// In a reproduction table: `reproduced`, `differs`, `inconclusive`, `no test`.
    pub fn reproduction(self) -> &'static str {
        match self {
            Verdict::Equivalent => "reproduced",
            Verdict::Differs => "differs",
            Verdict::Inconclusive => "inconclusive",
            Verdict::Untested => "no test",
        }
    }

    /// For a factor's effect: `no effect`, `moves it`, `inconclusive`, `no test`.
    pub fn effect(self) -> &'static str {
        match self {
            Verdict::Equivalent => "no effect",
            Verdict::Differs => "moves it",
            Verdict::Inconclusive => "inconclusive",
            Verdict::Untested => "no test",
        }
    }
}

/// How a margin is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// `±value` in the metric's own units (accuracy as a fraction).
    Absolute,
    /// `±value × |reference mean|` (the authors' mean, for a loss).
    Relative,
    /// `±value` on the difference of mean log values (a loss ratio).
    Log,
}

/// An equivalence margin: a value with its reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margin {
    /// The margin.
    pub value: f64,
    /// How it applies.
    pub scale: Scale,
    /// Why this value.
    pub reason: &'static str,
}

/// One accuracy point: under half the smallest final PyTorch–JAX accuracy gap the paper reports
/// and the study sets out to explain (MNIST level 2: 96.9% against 94.5%).
pub const ACCURACY: Margin = Margin { value: 0.01, scale: Scale::Absolute, reason: "1 accuracy point: under half the smallest final PyTorch–JAX test-accuracy gap the paper reports (MNIST level 2, 96.9% against 94.5%)" };

/// 10% of the authors' loss: the paper's loss gaps are factors (0.405 against 1.76 on
/// Fashion-MNIST level 2), and seed-to-seed spreads of the authors' final losses are 2–5%.
pub const LOSS_RELATIVE: Margin = Margin { value: 0.10, scale: Scale::Relative, reason: "10% of the authors' mean loss: their loss gaps are factors (0.405 against 1.76), their final run-to-run spreads 2–5%" };

/// A loss ratio within 10% either way (`|Δ mean ln loss| < ln 1.1`): the same margin on the log
/// scale, where a diverging seed does not dominate the mean.
pub const LOSS_LOG: Margin = Margin { value: 0.0953101798043249, scale: Scale::Log, reason: "a loss ratio within 1.1 either way (|Δ mean ln loss| < ln 1.1), on the log scale where one diverging seed does not swamp the mean" };

/// The margin of a reproduction row's metric (accuracy: [`ACCURACY`]; loss: [`LOSS_RELATIVE`]).
pub fn reproduction_margin(metric: &str) -> Margin {
    if metric.ends_with("_acc") { ACCURACY } else { LOSS_RELATIVE }
}

/// The margin of an effect's metric (accuracy: [`ACCURACY`]; loss: [`LOSS_LOG`], effects on
/// losses being tested as log ratios).
pub fn effect_margin(metric: &str) -> Margin {
    if metric.ends_with("_acc") { ACCURACY } else { LOSS_LOG }
}

impl Margin {
    /// The margin in the test's units, for a comparison against `reference`.
    pub fn absolute(&self, reference: f64) -> f64 {
        match self.scale {
            Scale::Absolute | Scale::Log => self.value,
            Scale::Relative => self.value * reference.abs(),
        }
    }
}

/// One member of a family, decided.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Decision {
    /// Two-sided p of no difference.
    pub p: f64,
    /// Its Holm adjustment over the family.
    pub p_adj: f64,
    /// TOST p against the margin.
    pub p_equiv: f64,
    /// Its Holm adjustment over the family.
    pub p_equiv_adj: f64,
    /// The margin in the test's units.
    pub margin: f64,
    /// The verdict (module docs).
    pub verdict: Verdict,
}

/// Decide a family: each member a test (or none) with its margin in the test's units. Members
/// without a test are `None` ([`Verdict::Untested`]) and take no part in the adjustment.
pub fn decide(family: &[(Option<TTest>, f64)]) -> Vec<Option<Decision>> {
    let tested: Vec<(usize, TTest, f64)> = family.iter().enumerate().filter_map(|(i, (t, m))| t.map(|t| (i, t, *m))).collect();
    let p: Vec<f64> = tested.iter().map(|(_, t, _)| t.p_value()).collect();
    let pe: Vec<f64> = tested.iter().map(|(_, t, m)| t.p_equivalence(*m)).collect();
    let (pa, pea) = (holm(&p), holm(&pe));
    let mut out = vec![None; family.len()];
    for (k, &(i, _, m)) in tested.iter().enumerate() {
        let verdict = if pea[k] <= EQUIVALENCE_ALPHA {
            Verdict::Equivalent
        } else if pa[k] <= ALPHA {
            Verdict::Differs
        } else {
            Verdict::Inconclusive
        };
        out[i] = Some(Decision { p: p[k], p_adj: pa[k], p_equiv: pe[k], p_equiv_adj: pea[k], margin: m, verdict });
    }
    out
}

/// A p-value for a table: 3 significant digits, `< 1e-6` below that.
pub fn fmt_p(p: f64) -> String {
    if p.is_nan() {
        "—".into()
    } else if p < 1e-6 {
        "< 1e-6".into()
    } else if p < 0.001 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}
