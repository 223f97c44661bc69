//! Gains that keep the contact loop's phase margin: per axis of the admittance law, the
//! smallest damping `B ≥` the configured one whose phase margin (the admittance crate's
//! spring model, delay exact) against `stiffness × safety factor` reaches
//! `task.min_phase_margin_deg`, within the task's damping limits. Pure: numbers in, gains out.
//!
//! The loop per axis (docs/stiffness.md): `1/(M s + B)`, the robot's lag `T_R` after its delay,
//! the force filter `T_F`, and a delay of `task.robot_delay_s` plus the age of the sensor reading
//! plus half a control period (the zero-order hold of the command). The environment is a pure
//! spring here (`C_env = 0`): the task cannot see the contact's damping, and leaving it out
//! errs on the stable side.

use peghole_admittance::Gains;
use peghole_admittance::stability::{self, LoopParams, Model};
use serde::Serialize;

/// What the loop analysis takes besides the gains and the stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopTiming {
    /// `T_R`, the robot's velocity-loop lag, s (`task.robot_lag_s`).
    pub robot_lag_s: f64,
    /// The delay the loop sees, s: `task.robot_delay_s` + reading age + period / 2.
    pub delay_s: f64,
    /// `T_F`, the controller's force filter, s.
    pub force_filter_s: f64,
}

/// The axis names in the law's order.
pub const AXES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// Damping the margin asks for on one axis, beyond what the limits allow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Unreachable {
    pub(crate) axis: &'static str,
    /// The stiffness the axis was checked against (× the safety factor), N/m or N·m/rad.
    pub(crate) stiffness: f64,
    /// The damping that would meet the margin; `None`: no damping up to 1e9 does.
    pub(crate) damping_needed: Option<f64>,
    /// The configured limit.
    pub(crate) damping_max: f64,
}

/// Gains per axis for a linear and a rotational stiffness (already × the safety factor): the
/// configured gains with each damping raised as far as the margin needs, and each axis's phase
/// margin with them (degrees; `None` = no gain crossover, infinite).
pub(crate) fn gains_for_margin(
    base: &Gains,
    stiffness_linear: f64,
    stiffness_rotational: f64,
    timing: &LoopTiming,
    min_phase_margin_deg: f64,
    max_damping: [f64; 2],
) -> Result<(Gains, [Option<f64>; 6]), Unreachable> {
    let (m, b) = (base.mass(), base.damping());
    let mut damping = b;
    let mut margins = [None; 6];
    for i in 0..6 {
        let (k, b_max) = if i < 3 {
            (stiffness_linear, max_damping[0])
        } else {
            (stiffness_rotational, max_damping[1])
        };
        let unreachable = |damping_needed| Unreachable {
            axis: AXES[i],
            stiffness: k,
            damping_needed,
            damping_max: b_max,
        };
        let params = LoopParams::new(
            m[i],
            b[i],
            k,
            timing.robot_lag_s,
            timing.delay_s,
            timing.force_filter_s,
        )
        .map_err(|_| unreachable(None))?;
        // A margin of 0 keeps the configured gains whatever the contact (the paper's fixed
        // gains); the margins they have are still reported.
        let needed = if min_phase_margin_deg == 0.0 {
            b[i]
        } else {
            stability::damping_for_phase_margin(Model::Spring, &params, min_phase_margin_deg)
                .ok_or_else(|| unreachable(None))?
        };
        if needed > b_max && needed > b[i] {
            return Err(unreachable(Some(needed)));
        }
        damping[i] = needed;
        let with = LoopParams {
            b: needed,
            ..params
        };
        margins[i] = stability::margins(Model::Spring, &with).phase_margin_deg;
    }
    let gains = Gains::new(m, damping, base.stiffness()).map_err(|_| Unreachable {
        axis: "all",
        stiffness: stiffness_linear,
        damping_needed: None,
        damping_max: max_damping[0],
    })?;
    Ok((gains, margins))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing() -> LoopTiming {
        LoopTiming {
            robot_lag_s: 0.008,
            delay_s: 0.005,
            force_filter_s: 0.01,
        }
    }

    #[test]
    fn a_soft_contact_keeps_the_paper_gains_and_a_stiff_one_gets_just_enough_damping() {
        let paper = Gains::paper();
        let (soft, pm) =
            gains_for_margin(&paper, 2e3, 5.0, &timing(), 45.0, [2e4, 200.0]).expect("soft");
        assert_eq!(soft.damping(), paper.damping());
        assert!(pm.iter().all(|p| p.is_none_or(|p| p >= 45.0)), "{pm:?}");

        let (stiff, pm) =
            gains_for_margin(&paper, 2e5, 800.0, &timing(), 45.0, [2e4, 200.0]).expect("stiff");
        for (i, margin) in pm.iter().enumerate() {
            assert!(
                stiff.damping()[i] > paper.damping()[i],
                "{:?}",
                stiff.damping()
            );
            // Just enough: the margin is met to the bisection's width, not exceeded by much.
            let p = margin.expect("a crossover");
            assert!((p - 45.0).abs() < 0.01, "{i}: {p}");
        }
    }

    #[test]
    fn damping_beyond_the_limit_is_refused_with_what_it_would_take() {
        let err = gains_for_margin(&Gains::paper(), 2e5, 20.0, &timing(), 45.0, [1000.0, 200.0])
            .expect_err("the limit is too low for 2e5 N/m");
        assert_eq!(err.axis, "x");
        assert_eq!(err.stiffness, 2e5);
        assert!(err.damping_needed.is_some_and(|b| b > 1000.0), "{err:?}");
        assert_eq!(err.damping_max, 1000.0);
    }
}
