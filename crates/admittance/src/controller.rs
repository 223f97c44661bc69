//! The 6-DoF velocity admittance controller: one `step` per control cycle, no clock, no I/O.
//!
//! Per cycle (period `h`):
//! 1. Guard: a non-finite pose or wrench, or an unfiltered wrench above the abort limits,
//!    latches a [`Fault`]; a faulted controller commands zero until [`AdmittanceController::reset`].
//! 2. Filter the external wrench in the sensor frame (first order, `T_F`, exact).
//! 3. Move it to the control point and express it in the control frame; apply the deadband.
//! 4. Advance each axis of `M_d ė + B_d e + K x = F_d − W_c` (`W_c = −W_ext`, eq. (22), paper;
//!    sign fixed, see docs/method.md and docs/ARCHITECTURE.md) by the exact ZOH step, `V = V_d + e`.
//! 5. Map the control-point twist to the flange origin in {B} (what UR `speedl` takes), clamp
//!    speed and acceleration, and feed any clamping back into the state (anti-windup), so the
//!    internal velocity never runs away from what the robot was told.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use peghole_spatial::Wrench;

use crate::config::{
    AdmittanceConfig, ConfigError, ControlFrame, Gains, Limits, Setpoint, check_value,
    is_finite_isometry,
};
use crate::discrete::{AxisZoh, low_pass_alpha};
use peghole_spatial::Twist;

/// What the controller reads each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// Measured flange pose in the base frame (UR `actual_TCP_pose` with a zero TCP offset).
    pub base_from_flange: Isometry3<f64>,
    /// Compensated external wrench on the tool (what the environment applies to it), in the
    /// sensor frame, torque about the sensor origin (ft-calib's output).
    pub wrench_ext_in_sensor: Wrench,
}

/// Why the controller stopped. Latched until [`AdmittanceController::reset`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Fault {
    /// The unfiltered external force exceeded the abort limit.
    #[error("force {force_n:.1} N exceeds the abort limit {limit_n:.1} N")]
    ForceLimit {
        /// Measured force magnitude, N.
        force_n: f64,
        /// The configured limit, N.
        limit_n: f64,
    },
    /// The unfiltered external torque about the sensor origin exceeded the abort limit.
    #[error("torque {torque_nm:.2} N·m exceeds the abort limit {limit_nm:.2} N·m")]
    TorqueLimit {
        /// Measured torque magnitude, N·m.
        torque_nm: f64,
        /// The configured limit, N·m.
        limit_nm: f64,
    },
    /// The wrench or the pose contained NaN or an infinity.
    #[error("non-finite {what} input")]
    NonFiniteInput {
        /// `"wrench"` or `"pose"`.
        what: &'static str,
    },
}

/// What the controller commands each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Flange-origin velocity and angular velocity in {B}, for UR `speedl`; zero when faulted.
    pub twist_cmd_in_base: Twist,
    /// The filtered external wrench at the control point, in the control frame, before the
    /// deadband (what the law saw, for logging); zero when faulted.
    pub wrench_ext_at_control: Wrench,
    /// True when a speed or acceleration limit clipped this cycle's command.
    pub limited: bool,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
}

/// The velocity admittance controller. Build it with [`AdmittanceController::new`].
#[derive(Debug, Clone)]
pub struct AdmittanceController {
    period_s: f64,
    config: AdmittanceConfig,
    axes: [AxisZoh; 6],
    filter_alpha: f64,
    /// `control_from_sensor`, constant: both frames ride on the flange.
    control_from_sensor: Isometry3<f64>,
    /// Per axis `[x, e]`: displacement from and velocity relative to the feed-forward `V_d`.
    state: [[f64; 2]; 6],
    /// Filtered wrench in the sensor frame; `None` until the first sample after a reset.
    filtered_in_sensor: Option<Wrench>,
    last_cmd_in_base: Twist,
    fault: Option<Fault>,
}

impl AdmittanceController {
    /// A controller stepping every `period_s` seconds (e.g. 0.008 on a UR CB3 at 125 Hz,
    /// 0.002 on an e-Series at 500 Hz). Checks the config and the period (finite, > 0).
    pub fn new(config: AdmittanceConfig, period_s: f64) -> Result<Self, ConfigError> {
        config.validate()?;
        check_value("period_s", None, period_s, true)?;
        let (m, b, k) = (
            config.gains.mass(),
            config.gains.damping(),
            config.gains.stiffness(),
        );
        let axes = std::array::from_fn(|i| AxisZoh::new(m[i], b[i], k[i], period_s));
        let control_from_sensor = config.flange_from_control.inverse() * config.flange_from_sensor;
        Ok(Self {
            period_s,
            filter_alpha: low_pass_alpha(config.force_filter_time_constant_s, period_s),
            axes,
            control_from_sensor,
            config,
            state: [[0.0; 2]; 6],
            filtered_in_sensor: None,
            last_cmd_in_base: Twist::zero(),
            fault: None,
        })
    }

    /// The control period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The configuration this controller was built with (its set-point is the current one).
    pub fn config(&self) -> &AdmittanceConfig {
        &self.config
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// Switches `F_d` and `V_d` (e.g. per task phase) without a jump in the commanded velocity:
    /// the velocity relative to the new `V_d` is re-based so that `V` is continuous.
    pub fn set_setpoint(&mut self, setpoint: Setpoint) {
        let old = self.config.setpoint.twist_desired().to_array();
        let new = setpoint.twist_desired().to_array();
        for i in 0..6 {
            self.state[i][1] += old[i] - new[i];
        }
        self.config.setpoint = setpoint;
    }

    /// Replaces `M_d`, `B_d`, `K` (e.g. more damping once the contact stiffness is known),
    /// keeping the state: the velocity and displacement carry over, so the command does not
    /// jump; only how the state evolves from the next step on changes.
    pub fn set_gains(&mut self, gains: Gains) {
        let (m, b, k) = (gains.mass(), gains.damping(), gains.stiffness());
        self.axes = std::array::from_fn(|i| AxisZoh::new(m[i], b[i], k[i], self.period_s));
        self.config.gains = gains;
    }

    /// Clears the fault, the velocity state, the filter and the last command: the next step
    /// starts from rest, with the filter seeded by its first sample.
    pub fn reset(&mut self) {
        self.state = [[0.0; 2]; 6];
        self.filtered_in_sensor = None;
        self.last_cmd_in_base = Twist::zero();
        self.fault = None;
    }

    /// One control cycle.
    pub fn step(&mut self, input: &ControlInput) -> ControlOutput {
        if let Some(fault) = self.fault.or_else(|| self.check(input)) {
            return self.latch(fault);
        }

        // 2. First-order low-pass, y_k = α y_{k−1} + (1 − α) u_k; seeded with the first sample
        //    so a controller started in contact sees no artificial force ramp.
        let raw = input.wrench_ext_in_sensor;
        let alpha = self.filter_alpha;
        let filtered = match self.filtered_in_sensor {
            Some(prev) => Wrench::new(
                prev.force * alpha + raw.force * (1.0 - alpha),
                prev.torque * alpha + raw.torque * (1.0 - alpha),
            ),
            None => raw,
        };
        self.filtered_in_sensor = Some(filtered);

        // 3. To the control point and frame.
        let base_from_control_rot =
            input.base_from_flange.rotation * self.config.flange_from_control.rotation;
        let at_control = filtered.transformed(&self.control_from_sensor);
        let wrench_ext_at_control = match self.config.control_frame {
            ControlFrame::Tool => at_control,
            ControlFrame::Base => rotate_wrench(&base_from_control_rot, &at_control),
        };
        let w = wrench_ext_at_control.to_array();
        let f_d = self.config.setpoint.wrench_desired().to_array();
        let v_d = self.config.setpoint.twist_desired().to_array();

        // 4. M ė + B e + K x = F_d − W_c = F_d + W_ext, per axis, exact ZOH.
        let mut v = [0.0; 6];
        for i in 0..6 {
            let u = f_d[i] + deadband(w[i], self.config.deadband[i]);
            self.axes[i].step(&mut self.state[i], u);
            v[i] = v_d[i] + self.state[i][1];
        }

        // 5. Control-point twist → flange-origin twist in {B}: v_W = v_C − ω × r, with
        //    r = p_C − p_W = R_BW · t_WC.
        let axes_to_base = match self.config.control_frame {
            ControlFrame::Tool => base_from_control_rot,
            ControlFrame::Base => UnitQuaternion::identity(),
        };
        let lin_c = axes_to_base * Vector3::new(v[0], v[1], v[2]);
        let ang = axes_to_base * Vector3::new(v[3], v[4], v[5]);
        let r =
            input.base_from_flange.rotation * self.config.flange_from_control.translation.vector;
        let wanted = Twist::new(lin_c - ang.cross(&r), ang);

        let (cmd, limited) = limit(
            &self.config.limits,
            &self.last_cmd_in_base,
            &wanted,
            self.period_s,
        );
        if limited {
            // Anti-windup: the state becomes what was commanded, mapped back to the control point.
            let lin_c = cmd.linear + cmd.angular.cross(&r);
            let lin = axes_to_base.inverse() * lin_c;
            let ang = axes_to_base.inverse() * cmd.angular;
            for i in 0..3 {
                self.state[i][1] = lin[i] - v_d[i];
                self.state[i + 3][1] = ang[i] - v_d[i + 3];
            }
        }
        self.last_cmd_in_base = cmd;
        ControlOutput {
            twist_cmd_in_base: cmd,
            wrench_ext_at_control,
            limited,
            fault: None,
        }
    }

    fn check(&self, input: &ControlInput) -> Option<Fault> {
        let w = &input.wrench_ext_in_sensor;
        if !w.is_finite() {
            return Some(Fault::NonFiniteInput { what: "wrench" });
        }
        if !is_finite_isometry(&input.base_from_flange) {
            return Some(Fault::NonFiniteInput { what: "pose" });
        }
        let limits = &self.config.limits;
        let force_n = w.force.norm();
        if force_n > limits.abort_force_n() {
            return Some(Fault::ForceLimit {
                force_n,
                limit_n: limits.abort_force_n(),
            });
        }
        let torque_nm = w.torque.norm();
        if torque_nm > limits.abort_torque_nm() {
            return Some(Fault::TorqueLimit {
                torque_nm,
                limit_nm: limits.abort_torque_nm(),
            });
        }
        None
    }

    fn latch(&mut self, fault: Fault) -> ControlOutput {
        // Zero at once, not ramped: an abort must stop, and UR `speedl` decelerates with its own
        // acceleration argument anyway.
        self.fault = Some(fault);
        self.state = [[0.0; 2]; 6];
        self.last_cmd_in_base = Twist::zero();
        ControlOutput {
            twist_cmd_in_base: Twist::zero(),
            wrench_ext_at_control: Wrench::zero(),
            limited: false,
            fault: Some(fault),
        }
    }
}

/// The same wrench (same reference point) with its axes rotated: `f' = R f`, `τ' = R τ`.
fn rotate_wrench(rot: &UnitQuaternion<f64>, w: &Wrench) -> Wrench {
    Wrench::new(rot * w.force, rot * w.torque)
}

/// Continuous deadband: zero inside `±band`, shifted by the band outside, so the output has no
/// jump at the edge.
#[inline]
fn deadband(value: f64, band: f64) -> f64 {
    if value > band {
        value - band
    } else if value < -band {
        value + band
    } else {
        0.0
    }
}

/// Clamps the command's speed and its change from the last command (acceleration); linear and
/// angular parts separately, each by scaling the vector so its direction is kept.
fn limit(limits: &Limits, last: &Twist, wanted: &Twist, period_s: f64) -> (Twist, bool) {
    let (linear, lin_limited) = limit_vector(
        &last.linear,
        &wanted.linear,
        limits.max_linear_speed_m_per_s(),
        limits.max_linear_accel_m_per_s2() * period_s,
    );
    let (angular, ang_limited) = limit_vector(
        &last.angular,
        &wanted.angular,
        limits.max_angular_speed_rad_per_s(),
        limits.max_angular_accel_rad_per_s2() * period_s,
    );
    (Twist::new(linear, angular), lin_limited || ang_limited)
}

fn limit_vector(
    last: &Vector3<f64>,
    wanted: &Vector3<f64>,
    max_norm: f64,
    max_step: f64,
) -> (Vector3<f64>, bool) {
    let mut out = *wanted;
    let mut limited = false;
    let speed = out.norm();
    if speed > max_norm {
        out *= max_norm / speed;
        limited = true;
    }
    let delta = out - last;
    let step = delta.norm();
    if step > max_step {
        // The last command obeyed the speed limit and the step is shrunk, so the result does too
        // (the ball is convex).
        out = last + delta * (max_step / step);
        limited = true;
    }
    (out, limited)
}
