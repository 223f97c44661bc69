//! The UR velocity loop behind `speedl`: pure delay T_d, first-order lag T_R, acceleration limit
//! (paper Fig. 4 draws the first two; UR's `speedl(xd, a, t)` takes the third).

use std::collections::VecDeque;

use nalgebra::{Vector3, Vector6};
use peghole_spatial::Twist;

use crate::config::RobotConfig;

/// The flange velocity the robot actually produces from a stream of `speedl` commands.
#[derive(Debug, Clone)]
pub(crate) struct Speedl {
    /// Commands still in flight, oldest first; its length is the delay in steps.
    in_flight: VecDeque<Vector6<f64>>,
    /// Weight of the new input per step, 1 − e^(−dt/T_R): the exact discretisation of
    /// T_R·v̇ + v = u for an input held over the step.
    lag_gain: f64,
    max_linear_step_m_per_s: f64,
    max_angular_step_rad_per_s: f64,
    /// The velocity the flange moves with over the current step: linear (m/s) of the flange
    /// origin, angular (rad/s), in base.
    actual: Vector6<f64>,
    delay_steps: usize,
}

impl Speedl {
    pub(crate) fn new(robot: &RobotConfig, dt_s: f64) -> Self {
        let delay_steps = (robot.delay_s / dt_s).round() as usize;
        let lag_gain = if robot.lag_s > 0.0 {
            1.0 - (-dt_s / robot.lag_s).exp()
        } else {
            1.0
        };
        Self {
            in_flight: VecDeque::from(vec![Vector6::zeros(); delay_steps]),
            lag_gain,
            max_linear_step_m_per_s: robot.max_linear_acceleration_m_per_s2 * dt_s,
            max_angular_step_rad_per_s: robot.max_angular_acceleration_rad_per_s2 * dt_s,
            actual: Vector6::zeros(),
            delay_steps,
        }
    }

    /// Stop at once and forget the commands in flight (used by teleports).
    pub(crate) fn reset(&mut self) {
        self.in_flight.clear();
        self.in_flight
            .extend(std::iter::repeat_n(Vector6::zeros(), self.delay_steps));
        self.actual = Vector6::zeros();
    }

    /// Feed this step's command; return the twist the flange moves with over the step.
    pub(crate) fn step(&mut self, twist_cmd_in_base: &Twist) -> Twist {
        self.in_flight.push_back(twist_cmd_in_base.to_vector6());
        let due = self
            .in_flight
            .pop_front()
            .expect("invariant: the delay line holds at least the command just pushed");
        let wanted = self.actual + (due - self.actual) * self.lag_gain;
        let change = wanted - self.actual;
        let linear = limit(
            change.fixed_rows::<3>(0).into_owned(),
            self.max_linear_step_m_per_s,
        );
        let angular = limit(
            change.fixed_rows::<3>(3).into_owned(),
            self.max_angular_step_rad_per_s,
        );
        let mut actual_linear = self.actual.fixed_rows_mut::<3>(0);
        actual_linear += linear;
        let mut actual_angular = self.actual.fixed_rows_mut::<3>(3);
        actual_angular += angular;
        self.twist()
    }

    pub(crate) fn twist(&self) -> Twist {
        Twist::new(
            self.actual.fixed_rows::<3>(0).into_owned(),
            self.actual.fixed_rows::<3>(3).into_owned(),
        )
    }
}

/// Scale `v` down to norm `max` if longer.
fn limit(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(lag_s: f64, delay_s: f64, accel: f64) -> RobotConfig {
        RobotConfig {
            lag_s,
            delay_s,
            max_linear_acceleration_m_per_s2: accel,
            max_angular_acceleration_rad_per_s2: accel,
            ..RobotConfig::default()
        }
    }

    #[test]
    fn delay_holds_back_the_command_by_whole_steps() {
        let mut s = Speedl::new(&robot(0.0, 0.004, 1e9), 0.001);
        let cmd = Twist::new(Vector3::new(0.01, 0.0, 0.0), Vector3::zeros());
        for _ in 0..4 {
            assert_eq!(s.step(&cmd).linear.x, 0.0);
        }
        assert_eq!(s.step(&cmd).linear.x, 0.01);
    }

    #[test]
    fn lag_reaches_63_percent_after_one_time_constant() {
        let mut s = Speedl::new(&robot(0.01, 0.0, 1e9), 0.001);
        let cmd = Twist::new(Vector3::new(0.01, 0.0, 0.0), Vector3::zeros());
        let mut v = 0.0;
        for _ in 0..10 {
            v = s.step(&cmd).linear.x;
        }
        let expected = 0.01 * (1.0 - (-1.0_f64).exp());
        assert!((v - expected).abs() < 1e-12, "{v} vs {expected}");
    }

    #[test]
    fn acceleration_limit_ramps_the_velocity() {
        let mut s = Speedl::new(&robot(0.0, 0.0, 2.0), 0.001);
        let cmd = Twist::new(Vector3::new(0.1, 0.0, 0.0), Vector3::zeros());
        let v = s.step(&cmd).linear.x;
        assert!((v - 0.002).abs() < 1e-15);
    }
}
