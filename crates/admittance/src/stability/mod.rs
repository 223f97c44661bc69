//! Closed-loop stability of one admittance axis against an environment stiffness.
//!
//! The loop of the paper's Fig. 4: the admittance `1/(Ms + B)` turns the force error into a
//! velocity command, the robot's velocity loop follows with a lag `1/(T_R s + 1)` after a delay
//! `T_d`, the environment turns the motion into force, and the sensor filter `1/(T_F s + 1)`
//! closes the loop. Two environment models, named as such:
//!
//! - [`Model::Paper`]: eq. (23), paper, characteristic polynomial
//!   `(Ms + B)(T_R s + 1)(T_d s + 1)(T_F s + 1) + K`. It feeds the robot's *velocity* straight
//!   into `K`, so `K` there is really a damper (N·s/m); its step error is `B/(B + K)`, eq. (26).
//! - [`Model::Spring`] (default): the environment is a spring, velocity integrates to position,
//!   `s(Ms + B)(T_R s + 1)(T_d s + 1)(T_F s + 1) + K_env` (`K_env` in N/m); step error 0. See
//!   docs/method.md ("Closed loop").
//!
//! The spring model may carry the environment's own damping `C_env` (N·s/m), a Kelvin–Voigt
//! contact `K_env + C_env s`: a compliant wrist or fixture is a spring with a damper beside it,
//! and that damper's phase lead is what lets a contact stay stable above the `K_env` a pure
//! spring allows (docs/stiffness.md). `C_env = 0` unless [`LoopParams::with_env_damping`] sets it.
//!
//! Both polynomials model the delay as a first-order lag, as the paper does; the Routh array and
//! `k_env_max` refer to them. The margins keep the delay exact, `e^{−T_d s}`, on the open loop
//! `L(s) = (K + C_env s) e^{−T_d s} / ([s](Ms + B)(T_R s + 1)(T_F s + 1))` (`[s]` and `C_env`
//! for the spring model only).
//! `|L(jω)|` and, with `C_env = 0`, the phase of `L` both fall monotonically with ω (every factor
//! is a minimum-phase lag), so each crossover is unique and the closed loop is stable iff the gain margin is
//! positive (Nyquist).

mod polynomial;
mod routh;

use std::fmt;
use std::str::FromStr;

use nalgebra::Complex;
use serde::{Deserialize, Serialize};

pub use polynomial::Polynomial;
pub use routh::RouthArray;

/// Which closed-loop model to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The paper's eq. (23): `(Ms+B)(T_R s+1)(T_d s+1)(T_F s+1) + K` (K acts as a damper).
    Paper,
    /// A spring environment: `s(Ms+B)(T_R s+1)(T_d s+1)(T_F s+1) + K_env`. The default.
    #[default]
    Spring,
}

impl FromStr for Model {
    type Err = StabilityError;
    fn from_str(s: &str) -> Result<Self, StabilityError> {
        match s {
            "paper" => Ok(Model::Paper),
            "spring" => Ok(Model::Spring),
            other => Err(StabilityError::UnknownModel {
                name: other.to_owned(),
            }),
        }
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Model::Paper => "paper",
            Model::Spring => "spring",
        })
    }
}

/// Invalid input to the analysis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StabilityError {
    /// A loop parameter is NaN, infinite, or out of its range.
    #[error("{name} = {value} is invalid: it must be {expected}")]
    InvalidParameter {
        /// The parameter (`m`, `b`, `k_env`, `t_r`, `t_d`, `t_f`).
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// A model name other than `paper` or `spring`.
    #[error("unknown model `{name}` (expected `spring` or `paper`)")]
    UnknownModel {
        /// The name given.
        name: String,
    },
}

/// The parameters of one axis of the loop. A value that exists is valid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopParams {
    /// `M`, admittance mass, kg (kg·m² on a rotational axis); > 0.
    pub m: f64,
    /// `B`, admittance damping, N·s/m; > 0.
    pub b: f64,
    /// `K_env`, environment stiffness, N/m (N·s/m in the paper model); > 0.
    pub k_env: f64,
    /// `T_R`, robot velocity-loop time constant, s; ≥ 0.
    pub t_r: f64,
    /// `T_d`, robot delay, s; ≥ 0.
    pub t_d: f64,
    /// `T_F`, force-filter time constant, s; ≥ 0.
    pub t_f: f64,
    /// `C_env`, the environment's damping beside its spring, N·s/m (N·m·s/rad on a rotational
    /// axis); ≥ 0, 0 unless set with [`LoopParams::with_env_damping`]. Spring model only.
    pub c_env: f64,
}

impl LoopParams {
    /// Checks each parameter (finite; `m, b, k_env > 0`; time constants ≥ 0).
    pub fn new(
        m: f64,
        b: f64,
        k_env: f64,
        t_r: f64,
        t_d: f64,
        t_f: f64,
    ) -> Result<Self, StabilityError> {
        let check = |name, value: f64, positive: bool| {
            let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
            if ok {
                Ok(())
            } else {
                Err(StabilityError::InvalidParameter {
                    name,
                    value,
                    expected: if positive {
                        "finite and > 0"
                    } else {
                        "finite and >= 0"
                    },
                })
            }
        };
        check("m", m, true)?;
        check("b", b, true)?;
        check("k_env", k_env, true)?;
        check("t_r", t_r, false)?;
        check("t_d", t_d, false)?;
        check("t_f", t_f, false)?;
        Ok(Self {
            m,
            b,
            k_env,
            t_r,
            t_d,
            t_f,
            c_env: 0.0,
        })
    }

    /// The same loop against a spring with a damper `c_env` beside it (N·s/m, finite, ≥ 0).
    pub fn with_env_damping(self, c_env: f64) -> Result<Self, StabilityError> {
        if !(c_env.is_finite() && c_env >= 0.0) {
            return Err(StabilityError::InvalidParameter {
                name: "c_env",
                value: c_env,
                expected: "finite and >= 0",
            });
        }
        Ok(Self { c_env, ..self })
    }

    /// The same parameters with another damping (> 0, finite; callers check).
    fn with_b(&self, b: f64) -> Self {
        Self { b, ..*self }
    }

    /// The same parameters with another environment stiffness.
    fn with_k_env(&self, k_env: f64) -> Self {
        Self { k_env, ..*self }
    }
}

/// The characteristic polynomial of `model` (delay as the lag `T_d s + 1`), descending powers.
/// Lags with a zero time constant are left out, so the degree is 1–5.
pub fn characteristic_polynomial(model: Model, p: &LoopParams) -> Polynomial {
    let mut poly = Polynomial::new(&[p.m, p.b]);
    for t in [p.t_r, p.t_d, p.t_f] {
        if t > 0.0 {
            poly = poly.mul(&Polynomial::new(&[t, 1.0]));
        }
    }
    if model == Model::Spring {
        poly = poly.mul(&Polynomial::new(&[1.0, 0.0]));
        // (K + C s): the damper's term joins the s¹ coefficient.
        let mut coeffs = poly.coeffs().to_vec();
        let s1 = coeffs.len() - 2;
        coeffs[s1] += p.c_env;
        poly = Polynomial::new(&coeffs);
    }
    poly.add_constant(p.k_env)
}

/// The open loop with the exact delay at `s = jω`: `(|L|, arg L)`, the phase in rad unwrapped
/// (continuous from its ω → 0 value, so it can pass −π, −3π, …).
pub fn open_loop(model: Model, p: &LoopParams, omega_rad_s: f64) -> (f64, f64) {
    let w = omega_rad_s;
    let mut denominator = (p.b * p.b + p.m * p.m * w * w).sqrt()
        * (1.0 + p.t_r * p.t_r * w * w).sqrt()
        * (1.0 + p.t_f * p.t_f * w * w).sqrt();
    let mut phase = -(p.m * w / p.b).atan() - (p.t_r * w).atan() - (p.t_f * w).atan() - p.t_d * w;
    let mut numerator = p.k_env;
    if model == Model::Spring {
        denominator *= w;
        phase -= std::f64::consts::FRAC_PI_2;
        numerator = p.k_env.hypot(p.c_env * w);
        phase += (p.c_env * w / p.k_env).atan();
    }
    (numerator / denominator, phase)
}

/// Gain and phase margins of the open loop with the exact delay. `None` means infinite: no
/// phase crossover (the phase never reaches −180°) or no gain crossover (`|L| < 1` everywhere).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    /// `−20 log₁₀ |L(jω₁₈₀)|`, dB.
    pub gain_margin_db: Option<f64>,
    /// `ω₁₈₀`, where `arg L = −180°`, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// `180° + arg L(jω_c)`, degrees.
    pub phase_margin_deg: Option<f64>,
    /// `ω_c`, where `|L| = 1`, rad/s.
    pub crossover_rad_s: Option<f64>,
}

impl Margins {
    /// True when the closed loop with the exact delay is stable: `|L(jω₁₈₀)| < 1`.
    pub fn is_stable(&self) -> bool {
        self.gain_margin_db.is_none_or(|g| g > 0.0)
    }
}

/// Finds the `ω` where a decreasing function of `ω` crosses `target`, if it does within
/// `[1e-12, 1e12]` rad/s; bisection on `ln ω` to full precision.
fn crossing(f: impl Fn(f64) -> f64, target: f64) -> Option<f64> {
    let (mut lo, mut hi) = (1e-12f64, 1e12f64);
    if f(lo) <= target || f(hi) >= target {
        return None;
    }
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if f(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi / lo - 1.0 < 4.0 * f64::EPSILON {
            break;
        }
    }
    Some((lo * hi).sqrt())
}

/// Gain and phase margins of `model` with the exact delay `e^{−T_d s}`.
pub fn margins(model: Model, p: &LoopParams) -> Margins {
    let magnitude = |w: f64| open_loop(model, p, w).0;
    let phase = |w: f64| open_loop(model, p, w).1;
    let crossover = crossing(magnitude, 1.0);
    let phase_crossover = crossing(phase, -std::f64::consts::PI);
    Margins {
        gain_margin_db: phase_crossover.map(|w| -20.0 * magnitude(w).log10()),
        phase_crossover_rad_s: phase_crossover,
        phase_margin_deg: crossover.map(|w| 180.0 + phase(w).to_degrees()),
        crossover_rad_s: crossover,
    }
}

/// The largest `K_env` for which the characteristic polynomial (delay as a lag) is stable,
/// by bisection on the Routh verdict to a relative width of 1e-6 (the issue asks 0.1 %).
/// `None` when every `K_env > 0` is stable (degree ≤ 2: no lag besides the admittance).
///
/// The stable set is the interval `(0, k_env_max)`: at small `K_env` the roots are those of the
/// stable lags (and, for the spring model, one near `−K_env/B`); each factor is a real stable
/// pole, so the root locus crosses the imaginary axis once, on the branches that leave toward the
/// asymptotes at ±60° or steeper.
pub fn k_env_max(model: Model, p: &LoopParams) -> Option<f64> {
    if characteristic_polynomial(model, p).degree() <= 2 {
        return None;
    }
    let stable =
        |k: f64| RouthArray::new(&characteristic_polynomial(model, &p.with_k_env(k))).is_stable();
    largest_stable(stable, p.b * 1e-9, f64::MAX)
}

/// The largest value for which `stable` holds, for a `stable` that holds up to some limit and
/// not beyond: `Some(0.0)` when it fails at `start` (a value far below any loop's limit),
/// `None` when it still holds past `cap`, otherwise doubling from `start` and then bisecting
/// to a relative width of 1e-6.
fn largest_stable(stable: impl Fn(f64) -> bool, start: f64, cap: f64) -> Option<f64> {
    let mut lo = start;
    if !stable(lo) {
        return Some(0.0);
    }
    let mut hi = lo * 2.0;
    while stable(hi) {
        lo = hi;
        hi *= 2.0;
        if !hi.is_finite() || hi > cap {
            return None;
        }
    }
    while (hi - lo) > 1e-6 * hi {
        let mid = 0.5 * (lo + hi);
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo)
}

/// The largest `K_env` (at this `C_env`) for which the loop with the exact delay is stable, by
/// bisection on [`Margins::is_stable`] to a relative width of 1e-6; `None` when every `K_env`
/// up to 1e15 is stable. With `C_env = 0` this is `K_env · 10^{GM/20}`.
pub fn k_env_max_exact_delay(model: Model, p: &LoopParams) -> Option<f64> {
    let stable = |k: f64| margins(model, &p.with_k_env(k)).is_stable();
    largest_stable(stable, p.b * 1e-9, 1e15)
}

/// The smallest damping `B ≥ p.b` whose phase margin (delay exact) is at least
/// `min_phase_margin_deg`, by bisection on `ln B` to 1e-6 relative; `None` when even
/// `B = 1e9` does not reach it. `p.b` itself when it already does. The phase margin rises
/// toward 90° as `B` grows (the crossover `≈ K_env/B` falls below every lag's corner), which
/// is what makes "more damping" the remedy for a stiff contact.
pub fn damping_for_phase_margin(
    model: Model,
    p: &LoopParams,
    min_phase_margin_deg: f64,
) -> Option<f64> {
    let ok = |b: f64| {
        margins(model, &p.with_b(b))
            .phase_margin_deg
            .is_none_or(|pm| pm >= min_phase_margin_deg)
    };
    if ok(p.b) {
        return Some(p.b);
    }
    if !ok(B_SCAN_MAX) {
        return None;
    }
    let (mut bad, mut good) = (p.b, B_SCAN_MAX);
    while (good / bad).ln() > 1e-6 {
        let mid = (good * bad).sqrt();
        if ok(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    Some(good)
}

/// The step steady-state error per unit `F_d`: paper eq. (26) `B/(B + K)`; 0 for a spring (the
/// integrating loop removes it).
pub fn steady_state_error(model: Model, p: &LoopParams) -> f64 {
    match model {
        Model::Paper => p.b / (p.b + p.k_env),
        Model::Spring => 0.0,
    }
}

/// A range of `B` (N·s/m). `None` on a side means unbounded there (down to 0 or up to ∞ as far
/// as a scan over [1e-6, 1e9] N·s/m sees; for B → ∞ the crossover falls to 0 and the phase margin
/// tends to 90°, so an open upper end is real).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BRange {
    /// Smallest `B` in the range, N·s/m.
    pub b_min: Option<f64>,
    /// Largest `B` in the range, N·s/m.
    pub b_max: Option<f64>,
}

const B_SCAN_MIN: f64 = 1e-6;
const B_SCAN_MAX: f64 = 1e9;
const B_SCAN_PER_DECADE: usize = 40;

/// The ranges of `B` (other parameters fixed) whose phase margin, delay exact, is at least
/// `min_phase_margin_deg`. A loop with no gain crossover has an infinite margin and counts.
/// Scanned at 40 points per decade over [1e-6, 1e9] N·s/m, edges refined by bisection to 1e-9
/// relative. Normally one interval `[b_min, ∞)`.
pub fn b_range_for_phase_margin(
    model: Model,
    p: &LoopParams,
    min_phase_margin_deg: f64,
) -> Vec<BRange> {
    let ok = |b: f64| {
        margins(model, &p.with_b(b))
            .phase_margin_deg
            .is_none_or(|pm| pm >= min_phase_margin_deg)
    };
    let decades = (B_SCAN_MAX / B_SCAN_MIN).log10();
    let n = (decades * B_SCAN_PER_DECADE as f64).round() as usize;
    let grid: Vec<f64> = (0..=n)
        .map(|i| B_SCAN_MIN * 10f64.powf(i as f64 / B_SCAN_PER_DECADE as f64))
        .collect();
    let flags: Vec<bool> = grid.iter().map(|&b| ok(b)).collect();
    let refine = |mut good: f64, mut bad: f64| {
        for _ in 0..100 {
            let mid = (good * bad).sqrt();
            if ok(mid) {
                good = mid;
            } else {
                bad = mid;
            }
            if (good / bad).ln().abs() < 1e-9 {
                break;
            }
        }
        good
    };
    let mut ranges = Vec::new();
    let mut i = 0;
    while i <= n {
        if !flags[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && flags[i + 1] {
            i += 1;
        }
        let b_min = (start > 0).then(|| refine(grid[start], grid[start - 1]));
        let b_max = (i < n).then(|| refine(grid[i], grid[i + 1]));
        ranges.push(BRange { b_min, b_max });
        i += 1;
    }
    ranges
}

/// Everything `peghole stability` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StabilityReport {
    /// The model analysed.
    pub model: Model,
    /// The parameters.
    pub params: LoopParams,
    /// Characteristic polynomial, descending powers (delay as a lag).
    pub polynomial: Vec<f64>,
    /// Routh array rows, `sⁿ` first.
    pub routh: Vec<Vec<f64>>,
    /// Rows where the ε method replaced a zero pivot.
    pub routh_epsilon_rows: Vec<usize>,
    /// Rows replaced by the derivative of the auxiliary polynomial.
    pub routh_auxiliary_rows: Vec<usize>,
    /// Routh verdict: all roots in the open left half-plane.
    pub stable: bool,
    /// Right-half-plane roots (Routh sign changes).
    pub rhp_roots: usize,
    /// Roots of the polynomial (companion-matrix eigenvalues) as `[re, im]`, a cross-check.
    pub roots: Vec<[f64; 2]>,
    /// Largest stable `K_env` for the polynomial; `None` = unbounded.
    pub k_env_max: Option<f64>,
    /// Step steady-state error per unit `F_d`.
    pub steady_state_error: f64,
    /// Gain margin with the exact delay, dB; `None` = infinite.
    pub gain_margin_db: Option<f64>,
    /// Phase-crossover frequency, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// Phase margin with the exact delay, degrees; `None` = infinite (no gain crossover).
    pub phase_margin_deg: Option<f64>,
    /// Gain-crossover frequency, rad/s.
    pub crossover_rad_s: Option<f64>,
    /// Closed-loop stability with the exact delay (gain margin > 0 dB).
    pub stable_exact_delay: bool,
    /// Largest stable `K_env` with the exact delay, `K_env · 10^{GM/20}`; `None` = unbounded.
    pub k_env_max_exact_delay: Option<f64>,
    /// Ranges of `B` (at this `M`, `K_env`) with a phase margin of at least 45°.
    pub b_range_pm45: Vec<BRange>,
}

/// Runs the whole analysis.
pub fn analyze(model: Model, p: &LoopParams) -> StabilityReport {
    let poly = characteristic_polynomial(model, p);
    let routh = RouthArray::new(&poly);
    let margins = margins(model, p);
    StabilityReport {
        model,
        params: *p,
        polynomial: poly.coeffs().to_vec(),
        stable: routh.is_stable(),
        rhp_roots: routh.sign_changes,
        roots: poly
            .roots()
            .iter()
            .map(|r: &Complex<f64>| [r.re, r.im])
            .collect(),
        routh: routh.rows,
        routh_epsilon_rows: routh.epsilon_rows,
        routh_auxiliary_rows: routh.auxiliary_rows,
        k_env_max: k_env_max(model, p),
        steady_state_error: steady_state_error(model, p),
        gain_margin_db: margins.gain_margin_db,
        phase_crossover_rad_s: margins.phase_crossover_rad_s,
        phase_margin_deg: margins.phase_margin_deg,
        crossover_rad_s: margins.crossover_rad_s,
        stable_exact_delay: margins.is_stable(),
        k_env_max_exact_delay: if p.c_env == 0.0 || model == Model::Paper {
            margins
                .gain_margin_db
                .map(|g| p.k_env * 10f64.powf(g / 20.0))
        } else {
            k_env_max_exact_delay(model, p)
        },
        b_range_pm45: b_range_for_phase_margin(model, p, 45.0),
    }
}
