//! Controller configuration: gains, limits, set-point and the frames of the compliance point.
//!
//! Every type here that can be invalid is checked on construction (and on deserialisation, via
//! `try_from`), so a `Gains` or `Limits` value that exists is valid and the controller trusts it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_spatial::Wrench;
use serde::{Deserialize, Serialize};

use peghole_spatial::Twist;

/// Axis names in control-frame order, used in error messages.
pub(crate) const AXIS_NAMES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// A configuration value outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A value is NaN or infinite, negative where it must be non-negative, or not positive
    /// where it must be positive.
    #[error("{field}{} = {value} is invalid: it must be {expected}", axis_suffix(*axis))]
    OutOfRange {
        /// The configuration key, e.g. `gains.damping`.
        field: &'static str,
        /// The control-frame axis (0..6: x, y, z, rx, ry, rz) for per-axis values.
        axis: Option<usize>,
        /// The offending value.
        value: f64,
        /// What the value must be, e.g. "finite and > 0".
        expected: &'static str,
    },
    /// A transform has a non-finite translation or rotation.
    #[error("{field} is not a finite transform")]
    NonFiniteTransform {
        /// The configuration key, e.g. `flange_from_control`.
        field: &'static str,
    },
    /// A valid value outside the range a scenario may set ([`AdmittanceConfig::check_ranges`]).
    #[error(
        "{field}{} = {value} {unit} is outside its range {min} ..= {max} {unit}",
        axis_suffix(*axis)
    )]
    OutsideRange {
        /// The configuration key, e.g. `gains.damping`.
        field: &'static str,
        /// The control-frame axis for per-axis values.
        axis: Option<usize>,
        /// The offending value.
        value: f64,
        /// Smallest value allowed.
        min: f64,
        /// Largest value allowed.
        max: f64,
        /// The unit of the value and the bounds.
        unit: &'static str,
    },
}

/// A key's range on the linear axes and on the rotational ones (or for a scalar, `linear`).
struct Range {
    field: &'static str,
    linear: (f64, f64, &'static str),
    rotational: (f64, f64, &'static str),
}

/// The ranges [`AdmittanceConfig::check_ranges`] enforces; its doc has them as a table.
const RANGES: [Range; 7] = [
    Range {
        field: "gains.mass",
        linear: (0.01, 1000.0, "kg"),
        rotational: (1e-4, 100.0, "kg·m²"),
    },
    Range {
        field: "gains.damping",
        linear: (1.0, 1e5, "N·s/m"),
        rotational: (0.01, 1e4, "N·m·s/rad"),
    },
    Range {
        field: "gains.stiffness",
        linear: (0.0, 1e5, "N/m"),
        rotational: (0.0, 1e4, "N·m/rad"),
    },
    Range {
        field: "setpoint.wrench_desired",
        linear: (-500.0, 500.0, "N"),
        rotational: (-50.0, 50.0, "N·m"),
    },
    Range {
        field: "setpoint.twist_desired",
        linear: (-1.0, 1.0, "m/s"),
        rotational: (-3.15, 3.15, "rad/s"),
    },
    Range {
        field: "deadband",
        linear: (0.0, 100.0, "N"),
        rotational: (0.0, 10.0, "N·m"),
    },
    Range {
        field: "force_filter_time_constant_s",
        linear: (0.0, 1.0, "s"),
        rotational: (0.0, 1.0, "s"),
    },
];

fn check_range(
    field: &'static str,
    axis: Option<usize>,
    value: f64,
    (min, max, unit): (f64, f64, &'static str),
) -> Result<(), ConfigError> {
    if (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::OutsideRange {
            field,
            axis,
            value,
            min,
            max,
            unit,
        })
    }
}

fn axis_suffix(axis: Option<usize>) -> String {
    match axis {
        Some(i) => format!("[{i}] ({})", AXIS_NAMES[i]),
        None => String::new(),
    }
}

/// Checks `value` is finite and `> 0` (`positive`) or `≥ 0` (not `positive`).
pub(crate) fn check_value(
    field: &'static str,
    axis: Option<usize>,
    value: f64,
    positive: bool,
) -> Result<(), ConfigError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            axis,
            value,
            expected: if positive {
                "finite and > 0"
            } else {
                "finite and >= 0"
            },
        })
    }
}

fn check_axes(field: &'static str, values: &[f64; 6], positive: bool) -> Result<(), ConfigError> {
    values
        .iter()
        .enumerate()
        .try_for_each(|(i, &v)| check_value(field, Some(i), v, positive))
}

fn check_finite_axes(field: &'static str, values: &[f64; 6]) -> Result<(), ConfigError> {
    for (i, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(ConfigError::OutOfRange {
                field,
                axis: Some(i),
                value,
                expected: "finite",
            });
        }
    }
    Ok(())
}

/// True when every component of the transform is finite.
pub(crate) fn is_finite_isometry(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector.iter().all(|c| c.is_finite())
        && iso.rotation.coords.iter().all(|c| c.is_finite())
}

/// Per-axis admittance parameters of eq. (22), paper, plus an optional spring, in control-frame
/// order `[x, y, z, rx, ry, rz]`.
///
/// - `mass` `M_d`: kg on the linear axes, kg·m² on the rotational ones; finite, > 0.
/// - `damping` `B_d`: N·s/m and N·m·s/rad; finite, > 0.
/// - `stiffness` `K`: N/m and N·m/rad; finite, ≥ 0 (0 — the paper's choice — by default, since
///   peg-in-hole needs no restoring force; a spring serves compliance tasks).
///
/// The default is the paper's: `M = [1,1,1,0.1,0.1,0.1]`, `B = [160,160,160,6,6,6]`, `K = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GainsSpec", into = "GainsSpec")]
pub struct Gains {
    mass: [f64; 6],
    damping: [f64; 6],
    stiffness: [f64; 6],
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GainsSpec {
    mass: [f64; 6],
    damping: [f64; 6],
    #[serde(default)]
    stiffness: [f64; 6],
}

impl TryFrom<GainsSpec> for Gains {
    type Error = ConfigError;
    fn try_from(s: GainsSpec) -> Result<Self, ConfigError> {
        Gains::new(s.mass, s.damping, s.stiffness)
    }
}

impl From<Gains> for GainsSpec {
    fn from(g: Gains) -> Self {
        GainsSpec {
            mass: g.mass,
            damping: g.damping,
            stiffness: g.stiffness,
        }
    }
}

impl Gains {
    /// Gains from `M_d`, `B_d` and `K` per axis (units in the type doc); checks every value.
    pub fn new(
        mass: [f64; 6],
        damping: [f64; 6],
        stiffness: [f64; 6],
    ) -> Result<Self, ConfigError> {
        check_axes("gains.mass", &mass, true)?;
        check_axes("gains.damping", &damping, true)?;
        check_axes("gains.stiffness", &stiffness, false)?;
        Ok(Self {
            mass,
            damping,
            stiffness,
        })
    }

    /// The paper's gains (section III-B): `M = [1,1,1,0.1,0.1,0.1]`, `B = [160,160,160,6,6,6]`,
    /// no spring.
    pub fn paper() -> Self {
        Self {
            mass: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1],
            damping: [160.0, 160.0, 160.0, 6.0, 6.0, 6.0],
            stiffness: [0.0; 6],
        }
    }

    /// `M_d` per axis, kg (linear) and kg·m² (rotational).
    pub fn mass(&self) -> [f64; 6] {
        self.mass
    }

    /// `B_d` per axis, N·s/m (linear) and N·m·s/rad (rotational).
    pub fn damping(&self) -> [f64; 6] {
        self.damping
    }

    /// `K` per axis, N/m (linear) and N·m/rad (rotational).
    pub fn stiffness(&self) -> [f64; 6] {
        self.stiffness
    }
}

impl Default for Gains {
    fn default() -> Self {
        Self::paper()
    }
}

/// Safety limits on the commanded twist (of the flange origin, in {B}) and the abort wrench.
///
/// Defaults and why:
/// - linear speed 0.25 m/s: UR's reduced-mode TCP speed; free-space admittance motion is
///   `F_d/B_d` = 62.5 mm/s with the paper's gains, well below it.
/// - angular speed 1 rad/s.
/// - linear acceleration 10 m/s², angular 20 rad/s²: above what the admittance itself asks for
///   in normal contact (`F/M_d`), so they clip only shocks; a UR5's `speedl` accepts these.
/// - abort force 150 N and torque 8 N·m (unfiltered, about the sensor origin): about twice the
///   paper's 76 N contact peak (its Fig. 7), below an ATI Mini45's SI-290-10 range (290 N
///   lateral, 10 N·m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LimitsSpec", into = "LimitsSpec")]
pub struct Limits {
    max_linear_speed_m_per_s: f64,
    max_angular_speed_rad_per_s: f64,
    max_linear_accel_m_per_s2: f64,
    max_angular_accel_rad_per_s2: f64,
    abort_force_n: f64,
    abort_torque_nm: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsSpec {
    max_linear_speed_m_per_s: f64,
    max_angular_speed_rad_per_s: f64,
    max_linear_accel_m_per_s2: f64,
    max_angular_accel_rad_per_s2: f64,
    abort_force_n: f64,
    abort_torque_nm: f64,
}

impl TryFrom<LimitsSpec> for Limits {
    type Error = ConfigError;
    fn try_from(s: LimitsSpec) -> Result<Self, ConfigError> {
        Limits::new(
            s.max_linear_speed_m_per_s,
            s.max_angular_speed_rad_per_s,
            s.max_linear_accel_m_per_s2,
            s.max_angular_accel_rad_per_s2,
            s.abort_force_n,
            s.abort_torque_nm,
        )
    }
}

impl From<Limits> for LimitsSpec {
    fn from(l: Limits) -> Self {
        LimitsSpec {
            max_linear_speed_m_per_s: l.max_linear_speed_m_per_s,
            max_angular_speed_rad_per_s: l.max_angular_speed_rad_per_s,
            max_linear_accel_m_per_s2: l.max_linear_accel_m_per_s2,
            max_angular_accel_rad_per_s2: l.max_angular_accel_rad_per_s2,
            abort_force_n: l.abort_force_n,
            abort_torque_nm: l.abort_torque_nm,
        }
    }
}

impl Limits {
    /// Limits from speeds (m/s, rad/s), accelerations (m/s², rad/s²) and the abort force (N)
    /// and torque (N·m); each must be finite and > 0. Use `f64::MAX` to disable one in a test.
    pub fn new(
        max_linear_speed_m_per_s: f64,
        max_angular_speed_rad_per_s: f64,
        max_linear_accel_m_per_s2: f64,
        max_angular_accel_rad_per_s2: f64,
        abort_force_n: f64,
        abort_torque_nm: f64,
    ) -> Result<Self, ConfigError> {
        check_value(
            "limits.max_linear_speed_m_per_s",
            None,
            max_linear_speed_m_per_s,
            true,
        )?;
        check_value(
            "limits.max_angular_speed_rad_per_s",
            None,
            max_angular_speed_rad_per_s,
            true,
        )?;
        check_value(
            "limits.max_linear_accel_m_per_s2",
            None,
            max_linear_accel_m_per_s2,
            true,
        )?;
        check_value(
            "limits.max_angular_accel_rad_per_s2",
            None,
            max_angular_accel_rad_per_s2,
            true,
        )?;
        check_value("limits.abort_force_n", None, abort_force_n, true)?;
        check_value("limits.abort_torque_nm", None, abort_torque_nm, true)?;
        Ok(Self {
            max_linear_speed_m_per_s,
            max_angular_speed_rad_per_s,
            max_linear_accel_m_per_s2,
            max_angular_accel_rad_per_s2,
            abort_force_n,
            abort_torque_nm,
        })
    }

    /// Largest commanded flange speed, m/s.
    pub fn max_linear_speed_m_per_s(&self) -> f64 {
        self.max_linear_speed_m_per_s
    }
    /// Largest commanded angular speed, rad/s.
    pub fn max_angular_speed_rad_per_s(&self) -> f64 {
        self.max_angular_speed_rad_per_s
    }
    /// Largest change of the commanded flange velocity per second, m/s².
    pub fn max_linear_accel_m_per_s2(&self) -> f64 {
        self.max_linear_accel_m_per_s2
    }
    /// Largest change of the commanded angular velocity per second, rad/s².
    pub fn max_angular_accel_rad_per_s2(&self) -> f64 {
        self.max_angular_accel_rad_per_s2
    }
    /// Force magnitude (N) above which the controller latches a fault.
    pub fn abort_force_n(&self) -> f64 {
        self.abort_force_n
    }
    /// Torque magnitude (N·m, about the sensor origin) above which the controller latches a fault.
    pub fn abort_torque_nm(&self) -> f64 {
        self.abort_torque_nm
    }
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_linear_speed_m_per_s: 0.25,
            max_angular_speed_rad_per_s: 1.0,
            max_linear_accel_m_per_s2: 10.0,
            max_angular_accel_rad_per_s2: 20.0,
            abort_force_n: 150.0,
            abort_torque_nm: 8.0,
        }
    }
}

/// The desired wrench `F_d` and feed-forward twist `V_d` of eq. (22), both in the control frame,
/// about / of the control point. The task switches it per phase.
///
/// `F_d` is the wrench the tool should apply to the environment (the contact wrench `W_c`):
/// with `V_d = 0` the tool moves until `W_c = F_d`. The default is the paper's
/// `F_d = [0, 0, 10 N, 0, 0, 0]` (push 10 N along +z_T, into the hole), `V_d = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SetpointSpec", into = "SetpointSpec")]
pub struct Setpoint {
    wrench_desired: Wrench,
    twist_desired: Twist,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetpointSpec {
    /// `[fx, fy, fz, tx, ty, tz]`, N and N·m.
    wrench_desired: [f64; 6],
    /// `[vx, vy, vz, wx, wy, wz]`, m/s and rad/s.
    #[serde(default)]
    twist_desired: [f64; 6],
}

impl TryFrom<SetpointSpec> for Setpoint {
    type Error = ConfigError;
    fn try_from(s: SetpointSpec) -> Result<Self, ConfigError> {
        Setpoint::new(
            Wrench::from_array(s.wrench_desired),
            Twist::from_array(s.twist_desired),
        )
    }
}

impl From<Setpoint> for SetpointSpec {
    fn from(s: Setpoint) -> Self {
        SetpointSpec {
            wrench_desired: s.wrench_desired.to_array(),
            twist_desired: s.twist_desired.to_array(),
        }
    }
}

impl Setpoint {
    /// A set-point from `F_d` (N, N·m) and `V_d` (m/s, rad/s); all components must be finite.
    pub fn new(wrench_desired: Wrench, twist_desired: Twist) -> Result<Self, ConfigError> {
        check_finite_axes("setpoint.wrench_desired", &wrench_desired.to_array())?;
        check_finite_axes("setpoint.twist_desired", &twist_desired.to_array())?;
        Ok(Self {
            wrench_desired,
            twist_desired,
        })
    }

    /// The paper's set-point: push 10 N along +z of the control frame, no feed-forward.
    pub fn paper() -> Self {
        Self {
            wrench_desired: Wrench::from_array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]),
            twist_desired: Twist::zero(),
        }
    }

    /// `F_d`: the contact wrench to hold, in the control frame about the control point.
    pub fn wrench_desired(&self) -> Wrench {
        self.wrench_desired
    }

    /// `V_d`: the feed-forward twist of the control point, in the control frame.
    pub fn twist_desired(&self) -> Twist {
        self.twist_desired
    }
}

impl Default for Setpoint {
    fn default() -> Self {
        Self::paper()
    }
}

/// The frame whose axes the admittance law acts along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlFrame {
    /// The control frame {C} rides on the tool (`base_from_flange * flange_from_control`):
    /// `F_d` along +z pushes along the peg axis whatever the arm's pose. The default.
    #[default]
    Tool,
    /// Axes of the base {B}, origin at the control point: `F_d` along +z pushes up in the world.
    Base,
}

/// Everything the controller needs besides the control period.
///
/// Frames: {W} flange, {S} sensor, {C} control point (the compliance centre). The default
/// control point is the peg tip, 0.20 m along the flange z axis (a Mini45, 15.7 mm, plus a
/// Robotiq 2F-85, about 163 mm to the finger tips, plus some peg stick-out): quasi-static
/// peg-in-hole theory (Whitney; see docs/contact.md §11) says a compliance
/// centre far above the tip jams the peg, so the sensor frame is the wrong default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdmittanceConfig {
    /// `M_d`, `B_d`, `K` per axis.
    pub gains: Gains,
    /// Speed, acceleration and abort limits.
    pub limits: Limits,
    /// The initial `F_d`, `V_d` (the task may switch them with `set_setpoint`).
    pub setpoint: Setpoint,
    /// Axes the law acts along.
    pub control_frame: ControlFrame,
    /// Pose of the sensor frame in the flange frame.
    #[serde(with = "pose_serde")]
    pub flange_from_sensor: Isometry3<f64>,
    /// Pose of the control point (compliance centre) in the flange frame.
    #[serde(with = "pose_serde")]
    pub flange_from_control: Isometry3<f64>,
    /// `T_F`, s: time constant of the first-order force low-pass (the paper's filter, Fig. 4);
    /// 0 disables it. 10 ms by default (corner 100 rad/s ≈ 16 Hz). Its lag enters the contact
    /// loop, so check a choice with `stability::analyze` (`peghole stability --t-f`).
    pub force_filter_time_constant_s: f64,
    /// Per-axis deadband on the filtered external wrench (N, N·m), ≥ 0; continuous (values inside
    /// are zeroed, values outside shrink by the band). 0 by default, as in the paper.
    pub deadband: [f64; 6],
}

impl Default for AdmittanceConfig {
    fn default() -> Self {
        Self {
            gains: Gains::paper(),
            limits: Limits::default(),
            setpoint: Setpoint::paper(),
            control_frame: ControlFrame::Tool,
            flange_from_sensor: Isometry3::identity(),
            flange_from_control: Isometry3::translation(0.0, 0.0, 0.20),
            force_filter_time_constant_s: 0.01,
            deadband: [0.0; 6],
        }
    }
}

impl AdmittanceConfig {
    /// Checks the fields that are not checked by their types: finite transforms, `T_F ≥ 0`,
    /// deadband `≥ 0`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !is_finite_isometry(&self.flange_from_sensor) {
            return Err(ConfigError::NonFiniteTransform {
                field: "flange_from_sensor",
            });
        }
        if !is_finite_isometry(&self.flange_from_control) {
            return Err(ConfigError::NonFiniteTransform {
                field: "flange_from_control",
            });
        }
        check_value(
            "force_filter_time_constant_s",
            None,
            self.force_filter_time_constant_s,
            false,
        )?;
        check_axes("deadband", &self.deadband, false)
    }

    /// Checks that every value lies in the range a scenario's `[controller]` table may set
    /// (after [`Self::validate`]); the error names the key, the axis and the range. The
    /// constructors accept any finite positive value (tests drive the law with "unlimited"
    /// 1e9 limits); these ranges keep a typo in a scenario file off a real arm. Defaults (the
    /// paper's) sit well inside them.
    ///
    /// | Key | Linear axes (x, y, z) | Rotational axes (rx, ry, rz) |
    /// |---|---|---|
    /// | `gains.mass` | 0.01 ..= 1000 kg | 1e-4 ..= 100 kg·m² |
    /// | `gains.damping` | 1 ..= 1e5 N·s/m | 0.01 ..= 1e4 N·m·s/rad |
    /// | `gains.stiffness` | 0 ..= 1e5 N/m | 0 ..= 1e4 N·m/rad |
    /// | `setpoint.wrench_desired` | −500 ..= 500 N | −50 ..= 50 N·m |
    /// | `setpoint.twist_desired` | −1 ..= 1 m/s | −3.15 ..= 3.15 rad/s (a UR joint's π rad/s) |
    /// | `deadband` | 0 ..= 100 N | 0 ..= 10 N·m |
    /// | `force_filter_time_constant_s` | 0 ..= 1 s | |
    /// | `limits.max_linear_speed_m_per_s` | 1e-4 ..= 1 m/s | |
    /// | `limits.max_angular_speed_rad_per_s` | 1e-3 ..= 3.15 rad/s | |
    /// | `limits.max_linear_accel_m_per_s2` | 0.01 ..= 100 m/s² | |
    /// | `limits.max_angular_accel_rad_per_s2` | 0.01 ..= 200 rad/s² | |
    /// | `limits.abort_force_n` | 1 ..= 2500 N (an ATI Omega160's range) | |
    /// | `limits.abort_torque_nm` | 0.1 ..= 400 N·m | |
    /// | `flange_from_sensor.translation_m` | ≤ 0.5 m from the flange | |
    /// | `flange_from_control.translation_m` | ≤ 2 m from the flange | |
    pub fn check_ranges(&self) -> Result<(), ConfigError> {
        let g = &self.gains;
        let per_axis: [(&Range, [f64; 6]); 6] = [
            (&RANGES[0], g.mass),
            (&RANGES[1], g.damping),
            (&RANGES[2], g.stiffness),
            (&RANGES[3], self.setpoint.wrench_desired.to_array()),
            (&RANGES[4], self.setpoint.twist_desired.to_array()),
            (&RANGES[5], self.deadband),
        ];
        for (range, values) in per_axis {
            for (i, &v) in values.iter().enumerate() {
                let r = if i < 3 {
                    range.linear
                } else {
                    range.rotational
                };
                check_range(range.field, Some(i), v, r)?;
            }
        }
        check_range(
            RANGES[6].field,
            None,
            self.force_filter_time_constant_s,
            RANGES[6].linear,
        )?;
        let l = &self.limits;
        for (field, value, range) in [
            (
                "limits.max_linear_speed_m_per_s",
                l.max_linear_speed_m_per_s,
                (1e-4, 1.0, "m/s"),
            ),
            (
                "limits.max_angular_speed_rad_per_s",
                l.max_angular_speed_rad_per_s,
                (1e-3, 3.15, "rad/s"),
            ),
            (
                "limits.max_linear_accel_m_per_s2",
                l.max_linear_accel_m_per_s2,
                (0.01, 100.0, "m/s²"),
            ),
            (
                "limits.max_angular_accel_rad_per_s2",
                l.max_angular_accel_rad_per_s2,
                (0.01, 200.0, "rad/s²"),
            ),
            ("limits.abort_force_n", l.abort_force_n, (1.0, 2500.0, "N")),
            (
                "limits.abort_torque_nm",
                l.abort_torque_nm,
                (0.1, 400.0, "N·m"),
            ),
            (
                "flange_from_sensor.translation_m",
                self.flange_from_sensor.translation.vector.norm(),
                (0.0, 0.5, "m"),
            ),
            (
                "flange_from_control.translation_m",
                self.flange_from_control.translation.vector.norm(),
                (0.0, 2.0, "m"),
            ),
        ] {
            check_range(field, None, value, range)?;
        }
        Ok(())
    }
}

/// (De)serialises an `Isometry3` as `{ translation_m = [x, y, z], rotation_vector_rad = [rx, ry, rz] }`
/// (a UR-style pose: rotation vector = axis·angle), which reads well in a scenario file.
pub(crate) mod pose_serde {
    use super::*;
    use serde::{Deserializer, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct PoseSpec {
        translation_m: [f64; 3],
        rotation_vector_rad: [f64; 3],
    }

    pub fn serialize<S: Serializer>(iso: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
        let t = iso.translation.vector;
        let r = iso.rotation.scaled_axis();
        PoseSpec {
            translation_m: [t.x, t.y, t.z],
            rotation_vector_rad: [r.x, r.y, r.z],
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f64>, D::Error> {
        let p = PoseSpec::deserialize(d)?;
        if p.translation_m
            .iter()
            .chain(&p.rotation_vector_rad)
            .any(|c| !c.is_finite())
        {
            return Err(serde::de::Error::custom("pose components must be finite"));
        }
        let [x, y, z] = p.translation_m;
        let [rx, ry, rz] = p.rotation_vector_rad;
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_scaled_axis(Vector3::new(rx, ry, rz)),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gains_reject_each_bad_value_and_name_it() {
        let m = [1.0; 6];
        let b = [10.0; 6];
        let k = [0.0; 6];
        assert!(Gains::new(m, b, k).is_ok());
        let mut bad = m;
        bad[3] = 0.0;
        let err = Gains::new(bad, b, k).unwrap_err();
        assert!(matches!(
            err,
            ConfigError::OutOfRange {
                field: "gains.mass",
                axis: Some(3),
                ..
            }
        ));
        assert!(err.to_string().contains("rx"), "{err}");
        let mut bad = b;
        bad[0] = f64::NAN;
        assert!(Gains::new(m, bad, k).is_err());
        let mut bad = k;
        bad[5] = -1.0;
        assert!(Gains::new(m, b, bad).is_err());
        let mut inf = b;
        inf[2] = f64::INFINITY;
        assert!(Gains::new(m, inf, k).is_err());
    }

    #[test]
    fn limits_and_setpoint_reject_bad_values() {
        assert!(Limits::new(0.1, 1.0, 1.0, 1.0, 100.0, 5.0).is_ok());
        assert!(Limits::new(0.0, 1.0, 1.0, 1.0, 100.0, 5.0).is_err());
        assert!(Limits::new(0.1, 1.0, 1.0, 1.0, f64::NAN, 5.0).is_err());
        assert!(
            Setpoint::new(
                Wrench::from_array([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
                Twist::zero()
            )
            .is_err()
        );
        assert!(
            Setpoint::new(
                Wrench::zero(),
                Twist::from_array([f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0])
            )
            .is_err()
        );
    }

    #[test]
    fn config_round_trips_through_json_and_rejects_unknown_keys() {
        let cfg = AdmittanceConfig {
            flange_from_sensor: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.01),
                UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.3)),
            ),
            ..AdmittanceConfig::default()
        };
        let text = serde_json::to_string(&cfg).unwrap();
        let back: AdmittanceConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back.gains, cfg.gains);
        assert_eq!(back.limits, cfg.limits);
        assert_eq!(back.setpoint, cfg.setpoint);
        assert!(
            (back.flange_from_sensor.to_homogeneous() - cfg.flange_from_sensor.to_homogeneous())
                .norm()
                < 1e-15
        );

        let unknown = r#"{"gains": {"mass": [1,1,1,1,1,1], "damping": [1,1,1,1,1,1], "spring": [0,0,0,0,0,0]}}"#;
        let err = serde_json::from_str::<AdmittanceConfig>(unknown).unwrap_err();
        assert!(err.to_string().contains("spring"), "{err}");

        let negative = r#"{"gains": {"mass": [1,1,1,1,1,1], "damping": [1,1,-1,1,1,1]}}"#;
        let err = serde_json::from_str::<AdmittanceConfig>(negative).unwrap_err();
        assert!(err.to_string().contains("gains.damping[2]"), "{err}");
    }

    #[test]
    fn ranges_accept_the_defaults_and_refuse_each_key_outside_with_its_name() {
        let ok = AdmittanceConfig::default();
        ok.check_ranges()
            .expect("the paper's controller is in range");
        let with = |f: &dyn Fn(&mut AdmittanceConfig)| {
            let mut c = AdmittanceConfig::default();
            f(&mut c);
            c.validate().expect("valid, only out of range");
            c.check_ranges().expect_err("out of range").to_string()
        };
        let gains = |m: [f64; 6], b: [f64; 6], k: [f64; 6]| Gains::new(m, b, k).unwrap();
        let p = Gains::paper();
        let mut m = p.mass();
        m[3] = 200.0;
        let e = with(&|c| c.gains = gains(m, p.damping(), p.stiffness()));
        assert!(e.contains("gains.mass[3] (rx) = 200 kg·m²"), "{e}");
        assert!(e.contains("0.0001 ..= 100 kg·m²"), "{e}");
        let mut b = p.damping();
        b[2] = 0.5;
        let e = with(&|c| c.gains = gains(p.mass(), b, p.stiffness()));
        assert!(e.contains("gains.damping[2] (z) = 0.5 N·s/m"), "{e}");
        let mut k = p.stiffness();
        k[0] = 2e5;
        let e = with(&|c| c.gains = gains(p.mass(), p.damping(), k));
        assert!(e.contains("gains.stiffness[0] (x)"), "{e}");
        let e = with(&|c| {
            c.setpoint = Setpoint::new(
                Wrench::from_array([0.0, 0.0, 900.0, 0.0, 0.0, 0.0]),
                Twist::zero(),
            )
            .unwrap()
        });
        assert!(e.contains("setpoint.wrench_desired[2] (z) = 900 N"), "{e}");
        let e = with(&|c| {
            c.setpoint = Setpoint::new(
                Wrench::zero(),
                Twist::from_array([0.0, 0.0, 0.0, 0.0, 0.0, -4.0]),
            )
            .unwrap()
        });
        assert!(e.contains("setpoint.twist_desired[5] (rz)"), "{e}");
        let e = with(&|c| c.deadband[4] = 11.0);
        assert!(e.contains("deadband[4] (ry) = 11 N·m"), "{e}");
        let e = with(&|c| c.force_filter_time_constant_s = 2.0);
        assert!(e.contains("force_filter_time_constant_s = 2 s"), "{e}");
        for (i, key) in [
            "limits.max_linear_speed_m_per_s",
            "limits.max_angular_speed_rad_per_s",
            "limits.max_linear_accel_m_per_s2",
            "limits.max_angular_accel_rad_per_s2",
            "limits.abort_force_n",
            "limits.abort_torque_nm",
        ]
        .iter()
        .enumerate()
        {
            let mut v = [0.25, 1.0, 10.0, 20.0, 150.0, 8.0];
            v[i] = 1e4;
            let e = with(&|c| c.limits = Limits::new(v[0], v[1], v[2], v[3], v[4], v[5]).unwrap());
            assert!(e.starts_with(&format!("{key} = 10000 ")), "{e}");
        }
        let e = with(&|c| c.flange_from_control = Isometry3::translation(0.0, 0.0, 3.0));
        assert!(e.contains("flange_from_control.translation_m = 3 m"), "{e}");
        let e = with(&|c| c.flange_from_sensor = Isometry3::translation(0.6, 0.0, 0.0));
        assert!(e.contains("flange_from_sensor.translation_m"), "{e}");
        // The bounds themselves are in range.
        let edge = AdmittanceConfig {
            limits: Limits::new(1.0, 3.15, 100.0, 200.0, 2500.0, 400.0).unwrap(),
            force_filter_time_constant_s: 1.0,
            ..AdmittanceConfig::default()
        };
        edge.check_ranges().expect("the bounds are inclusive");
    }

    #[test]
    fn validate_checks_filter_deadband_and_transforms() {
        let mut cfg = AdmittanceConfig::default();
        assert!(cfg.validate().is_ok());
        cfg.force_filter_time_constant_s = -0.1;
        assert!(cfg.validate().is_err());
        cfg.force_filter_time_constant_s = 0.0;
        cfg.deadband[4] = -1.0;
        assert!(cfg.validate().is_err());
        cfg.deadband[4] = 0.0;
        cfg.flange_from_control.translation.vector.x = f64::NAN;
        assert_eq!(
            cfg.validate(),
            Err(ConfigError::NonFiniteTransform {
                field: "flange_from_control"
            })
        );
    }
}
