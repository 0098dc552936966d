//! The study's statistics against textbook examples (expected values from the sources named,
//! cross-checked with scipy 1.17 / R where the source prints fewer digits), and invariants where
//! no table exists. Each check is collected, then asserted together.
use qcreep_reports::stats::dist::{inc_beta, ln_gamma, t_cdf, t_quantile};
use qcreep_reports::stats::multiple::{benjamini_hochberg, holm};
use qcreep_reports::stats::ratio::fieller;
use qcreep_reports::stats::robust::{median, quantile, quartiles};
use qcreep_reports::stats::verdict::{Verdict, decide};
use qcreep_reports::stats::{equal_spread, paired, summary, welch};

fn close(fails: &mut Vec<String>, what: &str, got: f64, want: f64, tol: f64) {
    if !((got - want).abs() <= tol) {
        fails.push(format!("{what}: got {got}, want {want} (±{tol})"));
    }
}

#[test]
fn student_t_matches_its_tables() {
    let mut f = Vec::new();
    // Γ(5) = 24, Γ(½) = √π.
    close(&mut f, "ln Γ(5)", ln_gamma(5.0), 24f64.ln(), 1e-13);
    close(&mut f, "ln Γ(1/2)", ln_gamma(0.5), std::f64::consts::PI.sqrt().ln(), 1e-13);
    // I_x(1, 1) = x; I_x(a, b) = 1 − I_{1−x}(b, a).
    close(&mut f, "I_0.3(1,1)", inc_beta(1.0, 1.0, 0.3), 0.3, 1e-14);
    close(&mut f, "symmetry", inc_beta(2.5, 0.5, 0.7), 1.0 - inc_beta(0.5, 2.5, 0.3), 1e-14);
    // Two-sided 95% quantiles (scipy.stats.t.ppf(0.975, df)).
    for (df, q) in [(1.0, 12.706204736174694), (2.0, 4.302652729749462), (4.0, 2.7764451051977934), (9.0, 2.262157162798205), (30.0, 2.0422724563012378), (100.0, 1.9839715185235518)] {
        close(&mut f, &format!("t.ppf(0.975, {df})"), t_quantile(0.975, df), q, 1e-9);
    }
    close(&mut f, "t.cdf(2, 10)", t_cdf(2.0, 10.0), 0.9633059826146299, 1e-12);
    close(&mut f, "t.cdf(-1.3, 3.5)", t_cdf(-1.3, 3.5), 0.1362977079021851, 1e-12);
    close(&mut f, "t.cdf(0, 7)", t_cdf(0.0, 7.0), 0.5, 1e-15);
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// Student's sleep data (Cushny and Peebles 1905): extra hours of sleep under two drugs, the same
/// ten patients. R: `t.test(extra ~ group, data = sleep, paired = TRUE)` gives t = −4.0621,
/// df = 9, p = 0.002833, 95% interval [−2.4599, −0.7001] (group 1 − group 2).
#[test]
fn the_paired_test_reproduces_the_sleep_data() {
    let g1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0];
    let g2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4];
    let d: Vec<f64> = g2.iter().zip(&g1).map(|(b, a)| b - a).collect();
    let t = paired(&d).unwrap();
    let mut f = Vec::new();
    close(&mut f, "mean", t.estimate, 1.58, 1e-12);
    close(&mut f, "t", t.estimate / t.se, 4.062127683382037, 1e-9);
    close(&mut f, "df", t.df, 9.0, 0.0);
    close(&mut f, "p", t.p_value(), 0.002832890197384273, 1e-9);
    let (lo, hi) = t.interval(0.95);
    close(&mut f, "ci low", lo, 0.7001142367230175, 1e-9);
    close(&mut f, "ci high", hi, 2.459885763276983, 1e-9);
    // TOST against ±2.5 h: the upper one-sided test decides, p = P(T₉ ≤ (1.58 − 2.5)/se).
    close(&mut f, "tost(2.5)", t.p_equivalence(2.5), 0.021116860246500745, 1e-9);
    // The 95% interval lies inside ±2.5 exactly when the TOST p is below 0.025: here it is
    // (hi = 2.46 < 2.5); with a margin of 2.45 it is not.
    assert!(hi < 2.5 && t.p_equivalence(2.5) < 0.025 && t.p_equivalence(2.45) > 0.025, "TOST ⇔ 95% interval inside the margin");
    assert!(paired(&[1.0]).is_none(), "one pair gives no test");
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// Welch's test, the first example of Wikipedia's "Welch's t-test" article (two samples of 15):
/// t = −2.46, ν = 24.99, p = 0.021 (scipy: `ttest_ind(a1, a2, equal_var=False)`).
#[test]
fn welchs_test_reproduces_the_textbook_example() {
    let a1 = [27.5, 21.0, 19.0, 23.6, 17.0, 17.9, 16.9, 20.1, 21.9, 22.6, 23.1, 19.6, 19.0, 21.7, 21.4];
    let a2 = [27.1, 22.0, 20.8, 23.4, 23.4, 23.5, 25.8, 22.0, 24.8, 20.2, 21.9, 22.1, 22.9, 20.5, 24.4];
    let t = welch(summary(&a1), summary(&a2)).unwrap();
    let mut f = Vec::new();
    close(&mut f, "t", t.estimate / t.se, -2.455356398286006, 1e-9);
    close(&mut f, "df", t.df, 24.988529290231416, 1e-9);
    close(&mut f, "p", t.p_value(), 0.021378001462866992, 1e-9);
    let (lo, hi) = t.interval(0.95);
    close(&mut f, "ci low", lo, -3.984096267140929, 1e-8);
    close(&mut f, "ci high", hi, -0.3492370661924069, 1e-8);
    // Against a published mean of m runs with the spread taken as ours: se = s √(1/n + 1/m).
    let (m, s, n) = summary(&a1);
    let e = equal_spread((m, s, n), 21.0, 5).unwrap();
    close(&mut f, "equal-spread se", e.se, s * (1.0 / 15.0 + 1.0 / 5.0f64).sqrt(), 1e-14);
    close(&mut f, "equal-spread df", e.df, 14.0, 0.0);
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// Benjamini and Hochberg (1995), §4.1: 15 p-values from a study of myocardial infarction; at
/// 0.05 Bonferroni-type procedures (Holm) reject 3, theirs rejects 4. Adjusted values computed
/// by the definitions (and `p.adjust(p, "holm" | "BH")` in R).
#[test]
fn holm_and_bh_reproduce_the_benjamini_hochberg_example() {
    let p = [0.0001, 0.0004, 0.0019, 0.0095, 0.0201, 0.0278, 0.0298, 0.0344, 0.0459, 0.3240, 0.4262, 0.5719, 0.6528, 0.7590, 1.000];
    let h = holm(&p);
    let b = benjamini_hochberg(&p);
    let mut f = Vec::new();
    for (i, want) in [0.0015, 0.0056, 0.0247, 0.114, 0.2211, 0.278, 0.278, 0.278, 0.3213, 1.0].iter().enumerate() {
        close(&mut f, &format!("holm[{i}]"), h[i], *want, 1e-12);
    }
    for (i, want) in [0.0015, 0.003, 0.0095, 0.035625, 0.0603, 0.0638571428571, 0.0638571428571, 0.0645, 0.0765, 0.486].iter().enumerate() {
        close(&mut f, &format!("bh[{i}]"), b[i], *want, 1e-10);
    }
    assert_eq!(h.iter().filter(|&&x| x <= 0.05).count(), 3, "Holm rejects 3");
    assert_eq!(b.iter().filter(|&&x| x <= 0.05).count(), 4, "BH rejects 4");
    // Input order is kept: the same values shuffled adjust to the same values shuffled.
    let mut q = p.to_vec();
    q.reverse();
    let hr = holm(&q);
    assert!(hr.iter().rev().zip(&h).all(|(a, b)| a == b), "order");
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// R's default quantile (type 7): `quantile(1:10)` is 1, 3.25, 5.5, 7.75, 10.
#[test]
fn quantiles_are_rs_type_7() {
    let x: Vec<f64> = (1..=10).rev().map(f64::from).collect();
    assert_eq!(quartiles(&x), (3.25, 5.5, 7.75));
    assert_eq!(quantile(&x, 0.0), 1.0);
    assert_eq!(quantile(&x, 1.0), 10.0);
    // A heavy tail leaves the median where the bulk is (the mean goes with the outlier).
    assert_eq!(median(&[2.47, 1.19, 797_351.0]), 2.47);
}

/// Fieller's interval: both endpoints solve the quadratic (residual relative to a², named), and
/// with no error in the denominator it is the plain t interval of a scaled by 1/b.
#[test]
fn fiellers_interval_solves_its_quadratic() {
    let mut f = Vec::new();
    let (a, b, va, vb, c, t) = (0.9, 1.6, 0.04, 0.09, 0.01, 2.306);
    let (lo, hi) = fieller(a, b, va, vb, c, t).unwrap();
    for r in [lo, hi] {
        let residual = ((a - r * b).powi(2) - t * t * (va - 2.0 * r * c + r * r * vb)) / (a * a);
        close(&mut f, &format!("quadratic at r = {r}"), residual, 0.0, 1e-12);
    }
    assert!(lo < a / b && a / b < hi, "contains the point estimate");
    let (lo, hi) = fieller(a, b, va, 0.0, 0.0, t).unwrap();
    close(&mut f, "vb = 0: low", lo, a / b - t * va.sqrt() / b, 1e-12);
    close(&mut f, "vb = 0: high", hi, a / b + t * va.sqrt() / b, 1e-12);
    // A denominator indistinguishable from zero (b² ≤ t² v_b): no bounded interval.
    assert!(fieller(a, 0.3, va, 0.09, c, t).is_none());
    assert!(f.is_empty(), "{}", f.join("\n"));
}

/// The verdicts of a family: equivalence first (adjusted TOST at 0.025), then difference
/// (adjusted two-sided at 0.05), else inconclusive; a member without a test is `None`.
#[test]
fn verdicts_follow_the_adjusted_family() {
    let d = |mean: f64, sd: f64| paired(&[mean - sd, mean, mean + sd, mean - 0.5 * sd, mean + 0.5 * sd]);
    let family = vec![(d(0.001, 0.002), 0.01), (d(0.05, 0.01), 0.01), (d(0.002, 0.02), 0.01), (None, 0.01)];
    let out = decide(&family);
    let v: Vec<Option<Verdict>> = out.iter().map(|o| o.map(|d| d.verdict)).collect();
    assert_eq!(v, vec![Some(Verdict::Equivalent), Some(Verdict::Differs), Some(Verdict::Inconclusive), None]);
    let first = out[0].unwrap();
    assert!(first.p_equiv_adj >= first.p_equiv && first.p_adj >= first.p, "adjusted p is never below raw p");
    assert_eq!(Verdict::Equivalent.reproduction(), "reproduced");
    assert_eq!(Verdict::Equivalent.effect(), "no effect");
}
