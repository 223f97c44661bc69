//! The few distribution functions the fit needs, in closed form.
//!
//! Both tests used here have an even number of degrees of freedom in the numerator, for which
//! the survival functions are finite sums (Abramowitz & Stegun 26.4.21 for χ², 26.6.4 for F),
//! so no incomplete-gamma or incomplete-beta machinery is needed.

/// Median of χ² with 3 degrees of freedom: turns a median squared 3-D residual into σ²
/// (Rousseeuw & Leroy, *Robust Regression and Outlier Detection*, 1987, §5.1).
pub(crate) const CHI2_3_MEDIAN: f64 = 2.365_973_884_375_34;

/// 0.99 quantile of χ² with 3 degrees of freedom: the generous first cut after the robust start.
pub(crate) const CHI2_3_Q99: f64 = 11.344_866_730_144_37;

/// `P(X > x)` for `X ~ χ²` with 6 degrees of freedom: `e^{−x/2} (1 + x/2 + x²/8)`.
pub(crate) fn chi2_6_survival(x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let h = x / 2.0;
    (-h).exp() * (1.0 + h + h * h / 2.0)
}

/// The `x` with `P(χ²₆ > x) = alpha`, by bisection (the survival function is monotone).
pub(crate) fn chi2_6_upper_quantile(alpha: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 2000.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_6_survival(mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// `P(F > f)` for `F ~ F(4, ν)`: with `x = 4f / (4f + ν)`, `1 − I_x(2, ν/2) = (1 − x)^{ν/2} (1 + x ν/2)`.
pub(crate) fn f_4_survival(f: f64, nu: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    let x = 4.0 * f / (4.0 * f + nu);
    let b = nu / 2.0;
    (1.0 - x).powf(b) * (1.0 + b * x)
}

/// Median of `values` (reorders them). `values` must not be empty.
pub(crate) fn median_in_place(values: &mut [f64]) -> f64 {
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_6_matches_tables() {
        // Tabulated upper quantiles of χ²₆: 12.592 (0.05), 16.812 (0.01), 22.458 (0.001).
        assert!((chi2_6_upper_quantile(0.05) - 12.5916).abs() < 1e-3);
        assert!((chi2_6_upper_quantile(0.01) - 16.8119).abs() < 1e-3);
        assert!((chi2_6_upper_quantile(0.001) - 22.4577).abs() < 1e-3);
    }

    #[test]
    fn f_4_matches_tables() {
        // F(4, 20) upper 0.05 point is 2.866; F(4, ∞) tends to χ²₄/4: 0.01 point 13.277/4.
        assert!((f_4_survival(2.866, 20.0) - 0.05).abs() < 1e-3);
        assert!((f_4_survival(13.2767 / 4.0, 1e7) - 0.01).abs() < 1e-4);
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), 3.0);
    }
}
