//! Poses: UR pose vectors, the log's `[x, y, z, qx, qy, qz, qw]` arrays, pose errors, and the
//! braking approach speed that closes them (shared by the calibration driver, the robot plant
//! and the emulator's `moveL`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A UR pose vector `[x, y, z, rx, ry, rz]` (m, rotation vector) as an isometry.
pub fn ur_pose_to_isometry(p: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[3], p[4], p[5])),
    )
}

/// An isometry as a UR pose vector `[x, y, z, rx, ry, rz]`.
pub fn isometry_to_ur_pose(pose: &Isometry3<f64>) -> [f64; 6] {
    let t = pose.translation.vector;
    let r = pose.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// `[x, y, z, qx, qy, qz, qw]` (m, unit quaternion), as the run log records poses.
pub fn pose_array(pose: &Isometry3<f64>) -> [f64; 7] {
    let t = pose.translation.vector;
    let q = pose.rotation.coords; // nalgebra stores (i, j, k, w)
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// Position error (m) and orientation error (rotation vector, rad), both in {B}: the twist
/// direction that closes them.
pub fn pose_error(now: &Isometry3<f64>, target: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let dp = target.translation.vector - now.translation.vector;
    let dr = (target.rotation * now.rotation.inverse()).scaled_axis();
    (dp, dr)
}

/// The velocity that closes `error`: `gain·e` near the target, `√(a·e)` further out (braking
/// at a/2 reaches zero at the target), never above `max_speed`; along the error.
pub fn approach(error: Vector3<f64>, gain: f64, accel: f64, max_speed: f64) -> Vector3<f64> {
    let e = error.norm();
    if e == 0.0 {
        return Vector3::zeros();
    }
    let speed = (gain * e).min((accel * e).sqrt()).min(max_speed);
    error * (speed / e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ur_pose_round_trips_and_the_approach_brakes_toward_the_target() {
        let p = [0.4, -0.1, 0.3, 0.1, 3.0, -0.2];
        let back = isometry_to_ur_pose(&ur_pose_to_isometry(&p));
        for (a, b) in p.iter().zip(back) {
            assert!((a - b).abs() < 1e-12, "{p:?} vs {back:?}");
        }
        let e = Vector3::new(0.0, 0.0, 0.01);
        // Far: capped; nearer: √(a·e); at the end: gain·e; none: zero.
        assert!((approach(e, 50.0, 1.0, 0.05).z - 0.05).abs() < 1e-12);
        assert!((approach(e, 50.0, 0.1, 0.05).z - 0.1f64.sqrt() * 0.1).abs() < 1e-12);
        assert!((approach(e * 1e-4, 50.0, 1.0, 0.05).z - 50.0e-6).abs() < 1e-12);
        assert_eq!(
            approach(Vector3::zeros(), 50.0, 1.0, 0.05),
            Vector3::zeros()
        );
    }

    #[test]
    fn pose_array_is_translation_then_quaternion_xyzw() {
        let pose = ur_pose_to_isometry(&[0.1, 0.2, 0.3, 0.0, 0.0, std::f64::consts::PI / 2.0]);
        let a = pose_array(&pose);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let expected = [0.1, 0.2, 0.3, 0.0, 0.0, h, h];
        for (got, want) in a.iter().zip(expected) {
            assert!((got - want).abs() < 1e-12, "{a:?}");
        }
    }
}
