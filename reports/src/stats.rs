//! Small-sample statistics of the study: Student's t quantile, mean and sample standard
//! deviation, the t interval of a mean, Welch's interval of a difference of means, and the
//! interval against a value whose spread is unknown.

/// The two-sided 97.5% quantile of Student's t with `df` degrees of freedom: exact to 3
/// decimals from a table up to 30, then `1.96 + 2.5/df` (within 0.002 of the true value).
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        _ => 1.96 + 2.5 / df as f64,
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

/// Mean of `d` with its 95% t interval (`None` below two values).
pub fn t_interval(d: &[f64]) -> (f64, Option<(f64, f64)>) {
    let (m, s) = mean_std(d);
    if d.len() < 2 {
        return (m, None);
    }
    let h = t975(d.len() - 1) * s / (d.len() as f64).sqrt();
    (m, Some((m - h, m + h)))
}

/// Welch's 95% interval of `mean(a) − mean(b)` from summaries, with its degrees of freedom
/// (Welch–Satterthwaite, rounded down). `None` below two runs on a side.
pub fn welch((m1, s1, n1): (f64, f64, usize), (m2, s2, n2): (f64, f64, usize)) -> Option<((f64, f64), usize)> {
    if n1 < 2 || n2 < 2 {
        return None;
    }
    let (v1, v2) = (s1 * s1 / n1 as f64, s2 * s2 / n2 as f64);
    let se = (v1 + v2).sqrt();
    let d = m1 - m2;
    if se == 0.0 {
        return Some(((d, d), n1 + n2 - 2));
    }
    let df = (v1 + v2).powi(2) / (v1 * v1 / (n1 - 1) as f64 + v2 * v2 / (n2 - 1) as f64);
    let df = (df.floor() as usize).max(1);
    let h = t975(df) * se;
    Some(((d - h, d + h), df))
}

/// 95% interval of `mean(a) − c` where `c` is the mean of `m` runs whose spread is unknown and
/// taken to be `a`'s: `± t(n − 1) · s · √(1/n + 1/m)` (`None` below two runs of `a`).
pub fn equal_spread((mean, s, n): (f64, f64, usize), c: f64, m: usize) -> Option<((f64, f64), usize)> {
    if n < 2 || m == 0 {
        return None;
    }
    let h = t975(n - 1) * s * (1.0 / n as f64 + 1.0 / m as f64).sqrt();
    Some(((mean - c - h, mean - c + h), n - 1))
}

