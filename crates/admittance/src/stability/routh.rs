//! The Routh–Hurwitz array, with both special cases handled.

use serde::Serialize;

use super::Polynomial;

/// Relative size below which a computed entry counts as zero: each entry is a difference of
/// two products, so its rounding error is a few ulps of the larger product.
const ZERO_TOLERANCE: f64 = 64.0 * f64::EPSILON;

/// Relative size of the ε that replaces a zero pivot (the ε method): small enough not to
/// change the signs of the other entries, large enough to survive the divisions after it.
const EPSILON_RELATIVE: f64 = 1e-9;

/// The Routh array of a polynomial and what it says about the roots.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RouthArray {
    /// Rows `sⁿ` down to `s⁰`, each padded with zeros to the same width.
    pub rows: Vec<Vec<f64>>,
    /// Sign changes down the first column = the number of roots with positive real part.
    pub sign_changes: usize,
    /// Rows whose zero first entry was replaced by a small positive ε. A zero pivot means a
    /// root on the imaginary axis or a pair symmetric about it: never asymptotically stable.
    pub epsilon_rows: Vec<usize>,
    /// Rows that came out all zero and were replaced by the derivative of the auxiliary
    /// polynomial of the row above (roots symmetric about the origin, e.g. on the jω axis).
    pub auxiliary_rows: Vec<usize>,
}

impl RouthArray {
    /// The Routh array of `p` (its sign is normalised so the leading coefficient is positive).
    pub fn new(p: &Polynomial) -> Self {
        let sign = if p.coeffs()[0] < 0.0 { -1.0 } else { 1.0 };
        let a: Vec<f64> = p.coeffs().iter().map(|c| c * sign).collect();
        let n = p.degree();
        let width = n / 2 + 1;
        let mut rows = vec![vec![0.0; width]; n + 1];
        // Magnitude of the terms each entry was computed from, for the zero test.
        let mut scale = vec![vec![0.0; width]; n + 1];
        for (k, &c) in a.iter().enumerate() {
            rows[k % 2][k / 2] = c;
            scale[k % 2][k / 2] = c.abs();
        }
        let mut epsilon_rows = Vec::new();
        let mut auxiliary_rows = Vec::new();

        for i in 1..=n {
            if i >= 2 {
                let pivot = rows[i - 1][0];
                let ratio = rows[i - 2][0] / pivot;
                for j in 0..width - 1 {
                    let upper = rows[i - 2][j + 1];
                    let lower = ratio * rows[i - 1][j + 1];
                    let value = upper - lower;
                    let magnitude = upper.abs() + lower.abs();
                    rows[i][j] = if value.abs() <= ZERO_TOLERANCE * magnitude {
                        0.0
                    } else {
                        value
                    };
                    scale[i][j] = magnitude;
                }
            }
            if rows[i].iter().all(|&v| v == 0.0) {
                // Auxiliary polynomial A(s) = Σ_j r_{i−1,j} s^{p−2j}, p = n − (i − 1); the row
                // becomes the coefficients of A'(s).
                let order = n - (i - 1);
                for j in 0..width {
                    let power = order as f64 - 2.0 * j as f64;
                    rows[i][j] = if power > 0.0 {
                        rows[i - 1][j] * power
                    } else {
                        0.0
                    };
                    scale[i][j] = rows[i][j].abs();
                }
                auxiliary_rows.push(i);
            }
            if rows[i][0] == 0.0 {
                let row_scale = rows[i - 1].iter().fold(0.0f64, |m, v| m.max(v.abs()));
                rows[i][0] = EPSILON_RELATIVE * row_scale.max(f64::MIN_POSITIVE);
                epsilon_rows.push(i);
            }
        }

        let first: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        let sign_changes = first
            .windows(2)
            .filter(|w| (w[0] > 0.0) != (w[1] > 0.0))
            .count();
        Self {
            rows,
            sign_changes,
            epsilon_rows,
            auxiliary_rows,
        }
    }

    /// True when every root has a negative real part: no sign change and no special case.
    pub fn is_stable(&self) -> bool {
        self.sign_changes == 0
            && self.epsilon_rows.is_empty()
            && self.auxiliary_rows.is_empty()
            && self.rows.iter().all(|r| r[0] > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rhp_from_roots(p: &Polynomial) -> usize {
        p.roots().iter().filter(|r| r.re > 1e-9).count()
    }

    #[test]
    fn textbook_unstable_cubic() {
        // s³ + s² + 2s + 8: roots −2 and 0.5 ± 1.94j → two sign changes.
        let p = Polynomial::new(&[1.0, 1.0, 2.0, 8.0]);
        let r = RouthArray::new(&p);
        assert_eq!(r.rows[2][0], -6.0);
        assert_eq!(r.sign_changes, 2);
        assert_eq!(rhp_from_roots(&p), 2);
        assert!(!r.is_stable());
    }

    #[test]
    fn zero_pivot_uses_epsilon() {
        // s⁴ + s³ + 2s² + 2s + 3: third row starts with 0 (2 − 2); two RHP roots.
        let p = Polynomial::new(&[1.0, 1.0, 2.0, 2.0, 3.0]);
        let r = RouthArray::new(&p);
        assert_eq!(r.epsilon_rows, vec![2]);
        assert_eq!(r.sign_changes, 2);
        assert_eq!(rhp_from_roots(&p), 2);
    }

    #[test]
    fn zero_row_uses_auxiliary_polynomial() {
        // (s + 1)(s² + 4) = s³ + s² + 4s + 4: jω roots ±2j, none in the RHP, not stable.
        let p = Polynomial::new(&[1.0, 1.0, 4.0, 4.0]);
        let r = RouthArray::new(&p);
        assert_eq!(r.auxiliary_rows, vec![2]);
        assert_eq!(r.rows[2][0], 2.0);
        assert_eq!(r.sign_changes, 0);
        assert!(!r.is_stable());
        // (s − 1)(s + 2)(s² + 1) = s⁴ + s³ − s² + s − 2: one RHP root, plus ±j.
        let p = Polynomial::new(&[1.0, 1.0, -1.0, 1.0, -2.0]);
        let r = RouthArray::new(&p);
        assert_eq!(r.sign_changes, 1);
        assert_eq!(rhp_from_roots(&p), 1);
    }

    #[test]
    fn root_at_origin_is_marginal() {
        // s(s + 1)(s + 2) has a zero constant term.
        let p = Polynomial::new(&[1.0, 3.0, 2.0, 0.0]);
        let r = RouthArray::new(&p);
        assert_eq!(r.sign_changes, 0);
        assert!(!r.is_stable());
    }

    #[test]
    fn stable_quartic_and_negative_leading_coefficient() {
        // (s + 1)(s + 2)(s + 3)(s + 4), then times −1: the same roots.
        let p = Polynomial::new(&[1.0, 10.0, 35.0, 50.0, 24.0]);
        assert!(RouthArray::new(&p).is_stable());
        let neg = Polynomial::new(&[-1.0, -10.0, -35.0, -50.0, -24.0]);
        assert!(RouthArray::new(&neg).is_stable());
    }
}
