/// Summary statistics of a set of numbers: mean, sample standard deviation (`n − 1`),
/// median (mean of the middle two for even counts), minimum and maximum.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (0 for a single value).
    pub std: f64,
    /// Median.
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Stats {
    /// Statistics of `values`, or `None` when there are none (NaNs are skipped).
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Self {
            count: n,
            mean,
            std,
            median,
            min: v[0],
            max: v[n - 1],
        })
    }
}

/// Paired comparison over tasks: the differences `d_k = a_k − b_k`, their mean `d̄`, and the t
/// statistic `t = d̄ / (s_d/√K)` with the 5 % two-sided critical value [`critical_t`] for
/// `K − 1` degrees of freedom, as `(d̄, t, critical)`. `None` when fewer than two tasks are
/// paired or the lengths differ.
pub fn paired_t(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    let k = a.len();
    if k < 2 || b.len() != k {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = d.iter().sum::<f64>() / k as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (k - 1) as f64;
    let t = mean / (var / k as f64).sqrt();
    Some((mean, t, critical_t((k - 1) as f64)))
}

/// Student's two-sided 5 % critical value `t_{0.975, ν}` for `ν > 0` degrees of freedom, not
/// necessarily whole (Welch's ν is not); infinite, so nothing is significant, for `ν ≤ 0`.
pub fn critical_t(dof: f64) -> f64 {
    use statrs::distribution::ContinuousCDF as _;
    statrs::distribution::StudentsT::new(0.0, 1.0, dof)
        .map(|t| t.inverse_cdf(0.975))
        .unwrap_or(f64::INFINITY)
}

/// Welch's unpaired comparison of two samples (say one method's per-seed values against
/// another's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welch {
    /// `t = (ā − b̄) / √(s_a²/n_a + s_b²/n_b)`.
    pub t: f64,
    /// Welch–Satterthwaite `ν = (v_a + v_b)² / (v_a²/(n_a − 1) + v_b²/(n_b − 1))`, `v = s²/n`.
    pub dof: f64,
    /// Two-sided 5 % critical value at `ν` degrees of freedom ([`critical_t`]).
    pub critical: f64,
}

/// Welch's t of `a` against `b` (positive: `b` lower); `None` with fewer than two values on a
/// side or when neither side varies (the standard error is then 0).
pub fn welch_t(a: &[f64], b: &[f64]) -> Option<Welch> {
    use statrs::statistics::Statistics as _;
    // Sample variance with the n − 1 divisor (statrs), over n: the squared standard error.
    fn mean_and_var_of_mean(x: &[f64]) -> Option<(f64, f64)> {
        (x.len() >= 2).then(|| (x.mean(), x.variance() / x.len() as f64))
    }
    let (ma, va) = mean_and_var_of_mean(a)?;
    let (mb, vb) = mean_and_var_of_mean(b)?;
    let se2 = va + vb;
    if se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let dof = se2.powi(2) / (va.powi(2) / (a.len() - 1) as f64 + vb.powi(2) / (b.len() - 1) as f64);
    Some(Welch {
        t: (ma - mb) / se2.sqrt(),
        dof,
        critical: critical_t(dof),
    })
}

/// Pearson correlation `Σ(x − x̄)(y − ȳ) / √(Σ(x − x̄)² Σ(y − ȳ)²)`; `None` for fewer than two
/// values, lengths that differ, a constant side or a non-finite value.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len();
    if n < 2 || y.len() != n || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let (mx, my) = (
        x.iter().sum::<f64>() / n as f64,
        y.iter().sum::<f64>() / n as f64,
    );
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_values() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!(
            (s.count, s.mean, s.median, s.min, s.max),
            (4, 2.5, 2.5, 1.0, 4.0)
        );
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(Stats::of(&[7.0]).unwrap().std, 0.0);
        assert!(Stats::of(&[]).is_none());
        assert_eq!(Stats::of(&[f64::NAN, 1.0]).unwrap().count, 1);
    }

    #[test]
    fn paired_t_by_hand() {
        // d = (1, 2, 3): mean 2, s_d = 1, t = 2/(1/√3) = 2√3; 2 degrees of freedom → 4.303.
        let (mean, t, critical) = paired_t(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!((mean - 2.0).abs() < 1e-12);
        assert!((t - 2.0 * 3f64.sqrt()).abs() < 1e-12, "{t}");
        approx::assert_abs_diff_eq!(critical, 4.3027, epsilon = 1e-4);
        assert!(paired_t(&[1.0], &[2.0]).is_none());
        assert!(paired_t(&[1.0, 2.0], &[2.0]).is_none());
        // 40 tasks: t_{0.975, 39} = 2.0227, above the normal 1.96 it tends to.
        let a: Vec<f64> = (0..40).map(f64::from).collect();
        let b: Vec<f64> = a.iter().map(|x| x - 1.0 + 0.01 * (x % 3.0)).collect();
        approx::assert_abs_diff_eq!(paired_t(&a, &b).unwrap().2, 2.0227, epsilon = 1e-4);
        approx::assert_abs_diff_eq!(critical_t(1e6), 1.96, epsilon = 1e-3);
        // Whole ν of the old table, and no critical value without degrees of freedom.
        approx::assert_abs_diff_eq!(critical_t(1.0), 12.706, epsilon = 5e-4);
        approx::assert_abs_diff_eq!(critical_t(19.0), 2.093, epsilon = 5e-4);
        assert_eq!(critical_t(0.0), f64::INFINITY);
    }

    #[test]
    fn pearson_of_hand_cases() {
        approx::assert_abs_diff_eq!(pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap(), 1.0);
        approx::assert_abs_diff_eq!(pearson(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]).unwrap(), -1.0);
        assert_eq!(pearson(&[1.0], &[1.0]), None);
        assert_eq!(pearson(&[1.0, f64::NAN], &[1.0, 2.0]), None);
    }

    #[test]
    fn welch_t_matches_a_hand_computed_case() {
        // a = (4, 6): mean 5, s² 2; b = (1, 2, 3): mean 2, s² 1. se² = 2/2 + 1/3 = 4/3,
        // t = 3/√(4/3) = 2.598; ν = (4/3)² / (1²/1 + (1/3)²/2) = 32/19 = 1.684.
        let w = welch_t(&[4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
        approx::assert_relative_eq!(w.t, 3.0 / (4.0f64 / 3.0).sqrt(), max_relative = 1e-12);
        approx::assert_relative_eq!(w.dof, 32.0 / 19.0, max_relative = 1e-12);
        // Between the whole-ν values 12.706 (ν 1) and 4.303 (ν 2).
        assert!(4.303 < w.critical && w.critical < 12.706, "{}", w.critical);
        // Swapping the sides flips the sign only.
        let back = welch_t(&[1.0, 2.0, 3.0], &[4.0, 6.0]).unwrap();
        assert_eq!((back.t, back.dof), (-w.t, w.dof));
        // Equal sizes and variances: ν = 2(n − 1), the pooled test's.
        let w = welch_t(&[1.0, 2.0, 3.0], &[2.0, 3.0, 4.0]).unwrap();
        approx::assert_relative_eq!(w.dof, 4.0, max_relative = 1e-12);
        approx::assert_abs_diff_eq!(w.critical, 2.776, epsilon = 5e-4);
        // One seed a side, or no spread anywhere, leaves nothing to test.
        assert!(welch_t(&[1.0], &[1.0, 2.0]).is_none());
        assert!(welch_t(&[1.0, 1.0], &[2.0, 2.0]).is_none());
    }
}
