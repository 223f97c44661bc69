//! Exact zero-order-hold discretisation of the per-axis admittance and of the force filter.
//!
//! Per axis, with `e = V − V_d` and `x = ∫ e dt` (the displacement of the control point from the
//! feed-forward reference), the law `M ė + B e + K x = u` (eq. (22), paper, sign fixed, see
//! docs/method.md; `u = F_d − W_c`) is the linear system
//!
//! ```text
//! d/dt [x, e]ᵀ = A [x, e]ᵀ + b u,   A = [[0, 1], [−K/M, −B/M]],   b = [0, 1/M]ᵀ.
//! ```
//!
//! With `u` held over a period `h`, `[x, e]_{k+1} = Φ [x, e]_k + Γ u_k`, `Φ = e^{Ah}`,
//! `Γ = ∫₀ʰ e^{Aτ} dτ b`. This is exact at the sampling instants, so for M, B > 0 and K ≥ 0 the
//! eigenvalues of Φ are `e^{λh}` with `Re λ < 0` (or the integrator's 1 when K = 0, which does
//! not feed back) and the recursion is stable for every period — unlike forward Euler, which
//! diverges once `h > 2M/B`.

use nalgebra::Matrix3;

/// `Φ` and `Γ` of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AxisZoh {
    /// `Φ` row-major: `[[φ00, φ01], [φ10, φ11]]`.
    pub phi: [[f64; 2]; 2],
    /// `Γ`.
    pub gamma: [f64; 2],
}

impl AxisZoh {
    /// The exact discretisation of `M ė + B e + K x = u` for period `h` (s).
    /// Callers guarantee `m, b, h > 0`, `k ≥ 0`, all finite.
    pub fn new(m: f64, b: f64, k: f64, h: f64) -> Self {
        if k == 0.0 {
            // Closed form (no spring): e decays with a = e^{−Bh/M}; x integrates e.
            // `exp_m1` keeps 1 − a accurate when Bh/M is tiny.
            let one_minus_a = -(-b * h / m).exp_m1();
            let a = 1.0 - one_minus_a;
            let tau = m / b;
            Self {
                phi: [[1.0, tau * one_minus_a], [0.0, a]],
                gamma: [(h - tau * one_minus_a) / b, one_minus_a / b],
            }
        } else {
            // Van Loan: exp([[A, b], [0, 0]] h) = [[Φ, Γ], [0, 1]].
            let aug = Matrix3::new(0.0, h, 0.0, -k / m * h, -b / m * h, h / m, 0.0, 0.0, 0.0);
            let e = aug.exp();
            Self {
                phi: [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]],
                gamma: [e[(0, 2)], e[(1, 2)]],
            }
        }
    }

    /// Advances `[x, e]` by one period with input `u` held.
    #[inline]
    pub fn step(&self, state: &mut [f64; 2], u: f64) {
        let [x, e] = *state;
        state[0] = self.phi[0][0] * x + self.phi[0][1] * e + self.gamma[0] * u;
        state[1] = self.phi[1][0] * x + self.phi[1][1] * e + self.gamma[1] * u;
    }

    /// Spectral radius of `Φ`.
    #[cfg(test)]
    pub fn spectral_radius(&self) -> f64 {
        let [[a, b], [c, d]] = self.phi;
        let tr = a + d;
        let det = a * d - b * c;
        let disc = tr * tr / 4.0 - det;
        if disc >= 0.0 {
            let r = disc.sqrt();
            (tr / 2.0 + r).abs().max((tr / 2.0 - r).abs())
        } else {
            det.sqrt()
        }
    }
}

/// Coefficient `α` of the exactly discretised first-order low-pass `T_F ẏ + y = u`:
/// `y_k = α y_{k−1} + (1 − α) u_k`, `α = e^{−h/T_F}`; `T_F = 0` gives `α = 0` (no filter).
pub(crate) fn low_pass_alpha(time_constant_s: f64, period_s: f64) -> f64 {
    if time_constant_s > 0.0 {
        (-period_s / time_constant_s).exp()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The continuous solution of `M ė + B e = u` from rest with a spring K = 0:
    /// `e(t) = u/B (1 − e^{−Bt/M})`, `x(t) = u/B (t − M/B (1 − e^{−Bt/M}))`.
    #[test]
    fn no_spring_step_matches_closed_form_at_every_sample() {
        let (m, b, h, u) = (1.0, 160.0, 0.008, 10.0);
        let zoh = AxisZoh::new(m, b, 0.0, h);
        let mut s = [0.0, 0.0];
        for k in 1..=200 {
            zoh.step(&mut s, u);
            let t = k as f64 * h;
            let decay = 1.0 - (-b * t / m).exp();
            let e = u / b * decay;
            let x = u / b * (t - m / b * decay);
            // Exact discretisation: only rounding differs, ~1e-16 relative per step.
            assert!(
                (s[1] - e).abs() <= 1e-13 * (u / b),
                "k={k}: {} vs {e}",
                s[1]
            );
            assert!((s[0] - x).abs() <= 1e-13 * (u / b) * t.max(1.0), "k={k}");
        }
    }

    /// Underdamped spring-mass-damper, continuous solution from rest under a step u:
    /// `x(t) = u/K (1 − e^{−ζωt}(cos ω_d t + ζω/ω_d sin ω_d t))`.
    #[test]
    fn spring_step_matches_closed_form() {
        let (m, b, k, h, u) = (1.0, 20.0, 1.0e4, 0.002, 5.0);
        let zoh = AxisZoh::new(m, b, k, h);
        let wn = (k / m).sqrt();
        let zeta = b / (2.0 * (k * m).sqrt());
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let mut s = [0.0, 0.0];
        for i in 1..=500 {
            zoh.step(&mut s, u);
            let t = i as f64 * h;
            let env = (-zeta * wn * t).exp();
            let x = u / k * (1.0 - env * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin()));
            let v = u / k * env * (wn * wn / wd) * (wd * t).sin();
            // Padé-based matrix exponential: ~1e-15 relative error, accumulated over 500 steps.
            assert!(
                (s[0] - x).abs() <= 1e-11 * (u / k),
                "i={i}: {} vs {x}",
                s[0]
            );
            assert!(
                (s[1] - v).abs() <= 1e-11 * (u / k) * wn,
                "i={i}: {} vs {v}",
                s[1]
            );
        }
    }

    #[test]
    fn van_loan_agrees_with_closed_form_as_the_spring_vanishes() {
        // K → 0: the matrix exponential must approach the K = 0 closed form. The spring enters
        // first through Φ₁₀ ≈ −(K/M) h, so the entries differ by O(K h / M), plus rounding.
        let (m, b, h, k) = (0.1, 6.0, 0.001, 1e-9);
        let exact = AxisZoh::new(m, b, 0.0, h);
        let tiny = AxisZoh::new(m, b, k, h);
        let tol = 2.0 * k * h / m + 1e-15;
        for r in 0..2 {
            for c in 0..2 {
                let d = (exact.phi[r][c] - tiny.phi[r][c]).abs();
                assert!(d < tol, "phi[{r}][{c}] differs by {d}");
            }
            assert!((exact.gamma[r] - tiny.gamma[r]).abs() < tol);
        }
        assert!(tiny.phi[1][0] < 0.0, "the spring must show up in Φ₁₀");
    }

    #[test]
    fn low_pass_alpha_limits() {
        assert_eq!(low_pass_alpha(0.0, 0.001), 0.0);
        assert!((low_pass_alpha(0.01, 0.01) - (-1.0f64).exp()).abs() < 1e-15);
    }

    proptest! {
        /// With no spring the velocity error contracts for any M, B, h > 0:
        /// `|e_{k+1}| ≤ max(|e_k|, |u|/B)`, and the decay factor is strictly below 1.
        #[test]
        fn discretisation_without_spring_is_stable(
            m in 1e-3f64..1e3, b in 1e-3f64..1e4, h in 1e-5f64..1.0,
            u in -1e3f64..1e3, e0 in -10.0f64..10.0,
        ) {
            let zoh = AxisZoh::new(m, b, 0.0, h);
            prop_assert!(zoh.phi[1][1] >= 0.0 && zoh.phi[1][1] < 1.0);
            prop_assert_eq!(zoh.phi[1][0], 0.0);
            let mut s = [0.0, e0];
            let bound = e0.abs().max(u.abs() / b) * (1.0 + 1e-12);
            for _ in 0..50 {
                zoh.step(&mut s, u);
                prop_assert!(s[1].abs() <= bound, "{} > {}", s[1], bound);
            }
        }

        /// With a spring, both eigenvalues of Φ lie strictly inside the unit circle for any
        /// positive gains and period, and the state stays bounded under a bounded input.
        #[test]
        fn discretisation_with_spring_is_stable(
            m in 1e-3f64..1e3, b in 1e-3f64..1e4, k in 1e-3f64..1e5, h in 1e-5f64..1.0,
        ) {
            let zoh = AxisZoh::new(m, b, k, h);
            let rho = zoh.spectral_radius();
            prop_assert!(rho < 1.0, "spectral radius {rho}");
            prop_assert!(zoh.phi.iter().flatten().chain(&zoh.gamma).all(|c| c.is_finite()));
        }
    }
}
