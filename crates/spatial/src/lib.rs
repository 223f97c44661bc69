//! The spatial vocabulary of peghole: the values a control cycle passes between crates.
//!
//! A [`Wrench`] is a force (N) and a torque (N·m) about a reference point; a [`Twist`] is a
//! linear velocity (m/s) of a reference point and an angular velocity (rad/s). Neither stores
//! its frame or point: the variable name carries them (`wrench_raw_in_sensor`,
//! `twist_cmd_in_base`), and a transform is named `a_from_b` so that composition reads right
//! to left. Poses are `nalgebra::Isometry3<f64>`; [`ur_pose_to_isometry`] and
//! [`isometry_to_ur_pose`] convert UR pose vectors `[x, y, z, rx, ry, rz]` (m, rotation vector
//! in rad), [`pose_array`] gives the run log's `[x, y, z, qx, qy, qz, qw]`, and [`pose_error`]
//! with [`approach`] close a pose error at bounded speed and acceleration.
//!
//! The crate depends on nalgebra and serde only, so the calibration (`ft-calib`), the
//! controller (`admittance`) and the simulator (`sim`) share these types without depending on
//! each other.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use peghole_spatial::{Wrench, isometry_to_ur_pose, ur_pose_to_isometry};
//!
//! // 10 N pressing along the sensor's z, seen at a tip 0.1 m further along z:
//! // the force is unchanged and there is no lever arm.
//! let wrench_in_sensor = Wrench::from_array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0]);
//! let at_tip = wrench_in_sensor.about_point(&Vector3::new(0.0, 0.0, 0.1));
//! assert_eq!(at_tip.torque, Vector3::zeros());
//!
//! // A flange pointing down (rotated π about x), as a UR pendant shows it.
//! let base_from_flange = Isometry3::from_parts(
//!     Translation3::new(0.4, 0.0, 0.3),
//!     UnitQuaternion::from_scaled_axis(Vector3::x() * std::f64::consts::PI),
//! );
//! let ur = isometry_to_ur_pose(&base_from_flange);
//! assert!((ur[3] - std::f64::consts::PI).abs() < 1e-12);
//! let back = ur_pose_to_isometry(&ur);
//! assert!((back.translation.vector - base_from_flange.translation.vector).norm() < 1e-12);
//! ```

mod pose;
mod twist;
mod wrench;

pub use pose::{approach, isometry_to_ur_pose, pose_array, pose_error, ur_pose_to_isometry};
pub use twist::Twist;
pub use wrench::Wrench;
