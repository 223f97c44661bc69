//! The identified sensor/tool model and the gravity compensation it gives.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::CalibError;
use peghole_spatial::Wrench;

/// Standard gravity, m/s² (CGPM 1901), used only to quote the tool weight as a mass.
pub const STANDARD_GRAVITY_M_PER_S2: f64 = 9.80665;

/// Largest deviation from orthonormality accepted for a rotation read from outside.
const ROTATION_TOLERANCE: f64 = 1e-6;

/// Which model a calibration was fitted with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The paper's model: level base, sensor turned by θ about the flange z axis only.
    Paper,
    /// Full mounting rotation `R_SW` and gravity direction in {B} estimated.
    Full,
}

impl ModelKind {
    /// `"paper"` or `"full"`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Paper => "paper",
            ModelKind::Full => "full",
        }
    }
}

/// The parts of a [`Calibration`], unchecked; [`Calibration::new`] validates them.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationParts {
    /// The model these parameters belong to.
    pub model: ModelKind,
    /// Sensor bias `(F0, M0)`, in {S}: N and N·m.
    pub bias_in_sensor: Wrench,
    /// Tool weight `G`, N (> 0).
    pub gravity_n: f64,
    /// Tool centre of mass `p = (x, y, z)` in {S}, m.
    pub centroid_in_sensor_m: Vector3<f64>,
    /// Mounting rotation `R_SW` (paper eq. 9 for the paper model: `Rz(θ)ᵀ`).
    pub sensor_from_wrist: UnitQuaternion<f64>,
    /// Direction of gravity in {B}; `(0, 0, −1)` on a level base.
    pub gravity_dir_in_base: Unit<Vector3<f64>>,
}

/// A calibrated wrist sensor: bias, tool gravity and centre of mass, mounting rotation and the
/// direction of gravity in the base. A value that exists is valid (finite, `G > 0`).
///
/// Compensation (paper eqs. 20–21): with `g_S = G · R_SW · R_BWᵀ · d_B`,
/// `F_ext = F − F0 − g_S`, `M_ext = M − M0 − p × g_S`, all in {S}, torque about the {S} origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "CalibrationJson", try_from = "CalibrationJson")]
pub struct Calibration {
    parts: CalibrationParts,
    /// `R_SW` as a matrix, cached for [`Calibration::compensate`].
    sensor_from_wrist_matrix: Matrix3<f64>,
    /// `G · d_B`, N, cached for [`Calibration::compensate`].
    gravity_in_base_n: Vector3<f64>,
}

impl Calibration {
    /// Validates the parts: every number finite, `G > 0`.
    pub fn new(parts: CalibrationParts) -> Result<Self, CalibError> {
        let finite = |field: &'static str, v: &[f64]| -> Result<(), CalibError> {
            match v.iter().find(|x| !x.is_finite()) {
                Some(&value) => Err(CalibError::InvalidCalibration {
                    field,
                    value,
                    reason: "must be finite",
                }),
                None => Ok(()),
            }
        };
        finite("bias_force", parts.bias_in_sensor.force.as_slice())?;
        finite("bias_torque", parts.bias_in_sensor.torque.as_slice())?;
        finite("centroid_m", parts.centroid_in_sensor_m.as_slice())?;
        finite(
            "rotation_sensor_from_wrist",
            parts.sensor_from_wrist.coords.as_slice(),
        )?;
        finite("gravity_dir_in_base", parts.gravity_dir_in_base.as_slice())?;
        if !(parts.gravity_n.is_finite() && parts.gravity_n > 0.0) {
            return Err(CalibError::InvalidCalibration {
                field: "gravity_n",
                value: parts.gravity_n,
                reason: "must be finite and positive",
            });
        }
        let sensor_from_wrist_matrix = parts.sensor_from_wrist.to_rotation_matrix().into_inner();
        let gravity_in_base_n = parts.gravity_dir_in_base.into_inner() * parts.gravity_n;
        Ok(Self {
            parts,
            sensor_from_wrist_matrix,
            gravity_in_base_n,
        })
    }

    /// The paper's model: level base, sensor turned by `mounting_angle_rad` (θ) about the flange
    /// z axis, `R_SW = Rz(θ)ᵀ` (paper eq. 9).
    pub fn paper(
        bias_in_sensor: Wrench,
        gravity_n: f64,
        centroid_in_sensor_m: Vector3<f64>,
        mounting_angle_rad: f64,
    ) -> Result<Self, CalibError> {
        if !mounting_angle_rad.is_finite() {
            return Err(CalibError::InvalidCalibration {
                field: "mounting_angle_rad",
                value: mounting_angle_rad,
                reason: "must be finite",
            });
        }
        Self::new(CalibrationParts {
            model: ModelKind::Paper,
            bias_in_sensor,
            gravity_n,
            centroid_in_sensor_m,
            sensor_from_wrist: UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                -mounting_angle_rad,
            ),
            gravity_dir_in_base: -Vector3::z_axis(),
        })
    }

    /// The validated parts.
    pub fn parts(&self) -> &CalibrationParts {
        &self.parts
    }

    /// Which model this is.
    pub fn model(&self) -> ModelKind {
        self.parts.model
    }

    /// Sensor bias `(F0, M0)` in {S}, N and N·m.
    pub fn bias_in_sensor(&self) -> &Wrench {
        &self.parts.bias_in_sensor
    }

    /// Tool weight `G`, N.
    pub fn gravity_n(&self) -> f64 {
        self.parts.gravity_n
    }

    /// Tool mass `G / g0`, kg, with standard gravity `g0`.
    pub fn mass_kg(&self) -> f64 {
        self.parts.gravity_n / STANDARD_GRAVITY_M_PER_S2
    }

    /// Tool centre of mass in {S}, m.
    pub fn centroid_in_sensor_m(&self) -> &Vector3<f64> {
        &self.parts.centroid_in_sensor_m
    }

    /// Mounting rotation `R_SW`.
    pub fn sensor_from_wrist(&self) -> &UnitQuaternion<f64> {
        &self.parts.sensor_from_wrist
    }

    /// Unit direction of gravity in {B}.
    pub fn gravity_dir_in_base(&self) -> &Unit<Vector3<f64>> {
        &self.parts.gravity_dir_in_base
    }

    /// The paper's θ: the rotation of {S} about the flange z axis, `R_SW ≈ Rz(θ)ᵀ`, rad in
    /// (−π, π]. For a full rotation this is its yaw part `atan2(R_SW[0,1], R_SW[0,0])`.
    pub fn mounting_angle_rad(&self) -> f64 {
        let r = &self.sensor_from_wrist_matrix;
        r[(0, 1)].atan2(r[(0, 0)])
    }

    /// Gravity on the tool in {S}, N, at flange orientation `base_from_flange_rotation`:
    /// `g_S = R_SW · R_BWᵀ · G d_B` (paper eq. 11).
    #[inline]
    pub fn gravity_in_sensor_n(
        &self,
        base_from_flange_rotation: &UnitQuaternion<f64>,
    ) -> Vector3<f64> {
        self.sensor_from_wrist_matrix
            * base_from_flange_rotation.inverse_transform_vector(&self.gravity_in_base_n)
    }

    /// The raw wrench a free (untouched) tool reads at this orientation: bias plus gravity.
    pub fn predicted_raw_in_sensor(
        &self,
        base_from_flange_rotation: &UnitQuaternion<f64>,
    ) -> Wrench {
        let gravity = self.gravity_in_sensor_n(base_from_flange_rotation);
        let bias = &self.parts.bias_in_sensor;
        Wrench::new(
            bias.force + gravity,
            bias.torque + self.parts.centroid_in_sensor_m.cross(&gravity),
        )
    }

    /// The external wrench on the tool, in {S} about the {S} origin (paper eqs. 20–21):
    /// `F − F0 − g_S`, `M − M0 − p × g_S`.
    #[inline]
    pub fn compensate(
        &self,
        wrench_raw_in_sensor: &Wrench,
        base_from_flange_rotation: &UnitQuaternion<f64>,
    ) -> Wrench {
        let gravity = self.gravity_in_sensor_n(base_from_flange_rotation);
        let bias = &self.parts.bias_in_sensor;
        Wrench::new(
            wrench_raw_in_sensor.force - bias.force - gravity,
            wrench_raw_in_sensor.torque
                - bias.torque
                - self.parts.centroid_in_sensor_m.cross(&gravity),
        )
    }

    /// [`Calibration::compensate`] with the flange orientation given as `R_WB = R_BWᵀ` (the
    /// fit's prepared samples hold the matrix, so its passes skip the quaternion rotation).
    /// Returns the force and torque residuals.
    pub(crate) fn compensate_in_wrist(
        &self,
        force: &Vector3<f64>,
        torque: &Vector3<f64>,
        wrist_from_base: &Matrix3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let gravity = self.sensor_from_wrist_matrix * (wrist_from_base * self.gravity_in_base_n);
        let bias = &self.parts.bias_in_sensor;
        (
            force - bias.force - gravity,
            torque - bias.torque - self.parts.centroid_in_sensor_m.cross(&gravity),
        )
    }

    /// Re-tare: a calibration with the same gravity model (`G`, `p`, `R_SW`, `d_B`) and biases
    /// re-estimated from one static reading of the free tool, so that the compensated output at
    /// that orientation is exactly zero.
    ///
    /// Semantics: the new output at *every* orientation is the old output minus the old output
    /// at the tare orientation — a constant shift, so nothing jumps when the robot moves
    /// afterwards. Sensor drift is such a constant offset in {S}, which is why re-taring removes
    /// it everywhere. A plain sensor "bias" command instead zeroes the raw reading, gravity
    /// included, and the tool weight reappears as soon as the orientation changes. Re-tare only
    /// while nothing touches the tool: a contact wrench at the tare pose would be baked into the
    /// bias.
    pub fn retare(
        &self,
        wrench_raw_in_sensor: &Wrench,
        base_from_flange_rotation: &UnitQuaternion<f64>,
    ) -> Result<Calibration, CalibError> {
        check_wrench_finite(0, wrench_raw_in_sensor)?;
        check_rotation_finite(0, base_from_flange_rotation)?;
        let gravity = self.gravity_in_sensor_n(base_from_flange_rotation);
        let mut parts = self.parts.clone();
        parts.bias_in_sensor = Wrench::new(
            wrench_raw_in_sensor.force - gravity,
            wrench_raw_in_sensor.torque - self.parts.centroid_in_sensor_m.cross(&gravity),
        );
        Calibration::new(parts)
    }
}

/// `NonFinite` for the first non-finite component of a wrench of sample `index`.
pub(crate) fn check_wrench_finite(index: usize, wrench: &Wrench) -> Result<(), CalibError> {
    const FIELDS: [&str; 6] = ["fx", "fy", "fz", "tx", "ty", "tz"];
    for (field, value) in FIELDS.iter().zip(wrench.to_array()) {
        if !value.is_finite() {
            return Err(CalibError::NonFinite {
                index,
                field,
                value,
            });
        }
    }
    Ok(())
}

/// `NonFinite` when a rotation of sample `index` holds a non-finite component.
pub(crate) fn check_rotation_finite(
    index: usize,
    rotation: &UnitQuaternion<f64>,
) -> Result<(), CalibError> {
    match rotation.coords.iter().find(|c| !c.is_finite()) {
        Some(&value) => Err(CalibError::NonFinite {
            index,
            field: "rotation",
            value,
        }),
        None => Ok(()),
    }
}

/// The JSON form of a [`Calibration`] (and the leading keys of a report).
///
/// `mass_kg` and `mounting_angle_rad` are derived; they are written for readers and ignored
/// when reading (the rotation and `gravity_n` are authoritative).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CalibrationJson {
    model: ModelKind,
    bias_force: [f64; 3],
    bias_torque: [f64; 3],
    gravity_n: f64,
    #[serde(default)]
    mass_kg: f64,
    centroid_m: [f64; 3],
    #[serde(default)]
    mounting_angle_rad: f64,
    rotation_sensor_from_wrist: [[f64; 3]; 3],
    gravity_dir_in_base: [f64; 3],
}

impl From<Calibration> for CalibrationJson {
    fn from(c: Calibration) -> Self {
        let r = &c.sensor_from_wrist_matrix;
        let p = &c.parts;
        CalibrationJson {
            model: p.model,
            bias_force: p.bias_in_sensor.force.into(),
            bias_torque: p.bias_in_sensor.torque.into(),
            gravity_n: p.gravity_n,
            mass_kg: c.mass_kg(),
            centroid_m: p.centroid_in_sensor_m.into(),
            mounting_angle_rad: c.mounting_angle_rad(),
            rotation_sensor_from_wrist: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            gravity_dir_in_base: p.gravity_dir_in_base.into_inner().into(),
        }
    }
}

impl TryFrom<CalibrationJson> for Calibration {
    type Error = CalibError;

    fn try_from(j: CalibrationJson) -> Result<Self, CalibError> {
        let rows = j.rotation_sensor_from_wrist;
        if let Some(&value) = rows.iter().flatten().find(|v| !v.is_finite()) {
            return Err(CalibError::InvalidCalibration {
                field: "rotation_sensor_from_wrist",
                value,
                reason: "must be finite",
            });
        }
        let m = Matrix3::from_fn(|i, k| rows[i][k]);
        let deviation = (m * m.transpose() - Matrix3::identity()).abs().max();
        if deviation > ROTATION_TOLERANCE || m.determinant() <= 0.0 {
            return Err(CalibError::InvalidCalibration {
                field: "rotation_sensor_from_wrist",
                value: deviation,
                reason: "must be a rotation matrix (orthonormal rows, determinant +1)",
            });
        }
        let dir = Vector3::from(j.gravity_dir_in_base);
        let norm = dir.norm();
        if norm.is_nan() || (norm - 1.0).abs() > ROTATION_TOLERANCE {
            return Err(CalibError::InvalidCalibration {
                field: "gravity_dir_in_base",
                value: norm,
                reason: "must be a unit vector",
            });
        }
        Calibration::new(CalibrationParts {
            model: j.model,
            bias_in_sensor: Wrench::new(j.bias_force.into(), j.bias_torque.into()),
            gravity_n: j.gravity_n,
            centroid_in_sensor_m: j.centroid_m.into(),
            sensor_from_wrist: UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(m),
            ),
            gravity_dir_in_base: Unit::new_normalize(dir),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Calibration {
        Calibration::paper(
            Wrench::from_array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3]),
            10.0,
            Vector3::new(0.0, 0.0, 0.05),
            0.5,
        )
        .expect("valid")
    }

    #[test]
    fn rejects_non_positive_weight() {
        let err = Calibration::paper(Wrench::zero(), 0.0, Vector3::zeros(), 0.0).unwrap_err();
        assert!(matches!(
            err,
            CalibError::InvalidCalibration {
                field: "gravity_n",
                ..
            }
        ));
    }

    #[test]
    fn paper_rotation_is_rz_transpose() {
        // eq. (9), paper: R_SW = [[c, s, 0], [−s, c, 0], [0, 0, 1]].
        let c = example();
        let r = c.sensor_from_wrist().to_rotation_matrix();
        assert!((r[(0, 1)] - 0.5_f64.sin()).abs() < 1e-15);
        assert!((r[(1, 0)] + 0.5_f64.sin()).abs() < 1e-15);
        assert!((c.mounting_angle_rad() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn json_round_trip_is_exact() {
        let c = example();
        let text = serde_json::to_string(&c).expect("serialises");
        let back: Calibration = serde_json::from_str(&text).expect("parses");
        assert_eq!(back.gravity_n(), c.gravity_n());
        assert_eq!(back.bias_in_sensor(), c.bias_in_sensor());
        let w = Wrench::from_array([3.0, 1.0, -4.0, 0.2, 0.1, 0.0]);
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, 2.0, -0.4));
        let d = (back.compensate(&w, &q).to_vector6() - c.compensate(&w, &q).to_vector6()).norm();
        assert!(
            d < 1e-12,
            "round-tripped calibration compensates differently by {d}"
        );
    }

    #[test]
    fn json_rejects_a_non_rotation() {
        let mut v = serde_json::to_value(example()).expect("serialises");
        v["rotation_sensor_from_wrist"][0][0] = serde_json::json!(2.0);
        let err = serde_json::from_value::<Calibration>(v)
            .unwrap_err()
            .to_string();
        assert!(err.contains("rotation_sensor_from_wrist"), "{err}");
    }

    #[test]
    fn retare_zeroes_the_tare_pose_and_shifts_others_by_a_constant() {
        let c = example();
        let drift = Wrench::from_array([0.3, -0.1, 0.2, 0.01, 0.02, -0.03]);
        let q_tare = UnitQuaternion::from_scaled_axis(Vector3::new(3.0, 0.2, 0.0));
        let raw_tare = c.predicted_raw_in_sensor(&q_tare) + drift;
        let retared = c.retare(&raw_tare, &q_tare).expect("finite reading");
        assert!(retared.compensate(&raw_tare, &q_tare).to_vector6().norm() < 1e-12);
        // Elsewhere, with the same drift, the re-tared output is the true (zero) external wrench.
        let q_other = UnitQuaternion::from_scaled_axis(Vector3::new(2.0, -1.0, 0.5));
        let raw_other = c.predicted_raw_in_sensor(&q_other) + drift;
        assert!(retared.compensate(&raw_other, &q_other).to_vector6().norm() < 1e-12);
        let raw_nan = Wrench::from_array([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(c.retare(&raw_nan, &q_tare).is_err());
    }
}
