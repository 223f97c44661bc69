//! Pose plans: flange orientations that make the fit well-conditioned.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::error::CalibError;
use crate::full;

/// Tilt of the tool axis away from straight down at the rim of the plan's cap, rad (60°):
/// reachable by a UR arm holding a tool over a table, and wide enough that the weight and the
/// bias separate well (1 − cos 60° = 0.5 of G between centre and rim).
pub const PLAN_MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Turn of the tool about its own axis across the plan, ±90°: identifies the mounting angle
/// and, with the tilts, the full mounting rotation (rotations about two base axes are needed).
pub const PLAN_MAX_YAW_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// Fewest orientations a plan may have (the full model's minimum).
pub const PLAN_MIN_POSES: usize = full::MIN_SAMPLES;

/// `(√5 − 1)/2`: the low-discrepancy step of the yaw sequence.
const GOLDEN_RATIO_CONJUGATE: f64 = 0.618_033_988_749_894_9;

/// A pose plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PosePlan {
    /// Flange orientations `R_BW` as UR rotation vectors (axis · angle, rad).
    pub flange_rotation_vectors_in_base: Vec<Vector3<f64>>,
    /// Condition number the full model's regressor would have at these orientations
    /// (column-equilibrated; independent of the tool's weight and centroid).
    pub condition_number: f64,
}

/// `n` flange orientations spread over a cap of tool-down orientations (Fibonacci spiral over
/// tilt ≤ 60°, equal-area) with the tool's own rotation swept over ±90°, first pose straight
/// down. The tool points along flange +z; "down" is `R_BW = Rx(π)` on a level base.
pub fn plan_poses(n: usize) -> Result<PosePlan, CalibError> {
    if n < PLAN_MIN_POSES {
        return Err(CalibError::TooFewPoses {
            requested: n,
            minimum: PLAN_MIN_POSES,
        });
    }
    let golden_angle = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
    let tool_down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let cos_max = PLAN_MAX_TILT_RAD.cos();
    let mut rotations = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 / (n - 1) as f64;
        // Equal-area spacing on the cap: cos(tilt) uniform in [cos_max, 1].
        let tilt = (1.0 - t * (1.0 - cos_max)).clamp(-1.0, 1.0).acos();
        let azimuth = i as f64 * golden_angle;
        let tilt_axis = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
        // Yaw from the golden-ratio sequence: evenly spread for any n, and neighbours on the
        // spiral differ in yaw as well as in tilt direction.
        let yaw_fraction = (i as f64 * GOLDEN_RATIO_CONJUGATE).fract();
        let yaw = PLAN_MAX_YAW_RAD * (2.0 * yaw_fraction - 1.0);
        let tilt_rot = Rotation3::new(tilt_axis * tilt);
        let yaw_rot = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        rotations.push(tilt_rot * tool_down * yaw_rot);
    }
    let wrist_from_base: Vec<_> = rotations.iter().map(|r| r.matrix().transpose()).collect();
    let condition_number = full::nominal_condition_number(&wrist_from_base);
    Ok(PosePlan {
        flange_rotation_vectors_in_base: rotations
            .iter()
            .map(|r| UnitQuaternion::from_rotation_matrix(r).scaled_axis())
            .collect(),
        condition_number,
    })
}
