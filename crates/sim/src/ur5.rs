//! UR5 kinematics from the URDF the project ships (`assets/ur5.urdf`, written from Universal
//! Robots' published DH parameters): forward kinematics of the flange, the geometric Jacobian,
//! joint limits and a damped-least-squares inverse, all in f64.
//!
//! URDF conventions (ROS REP 103 / urdf spec): a joint's child frame is
//! `parent * origin * Rot(axis, q)`, with `origin = Trans(xyz) * R(rpy)` and the fixed-axis
//! roll-pitch-yaw `R(rpy) = Rz(yaw) · Ry(pitch) · Rx(roll)`.

use nalgebra::{Isometry3, Matrix6, Translation3, Unit, UnitQuaternion, Vector3, Vector6};

/// The shipped URDF, embedded so the simulator needs no files at run time.
const UR5_URDF: &str = include_str!("../assets/ur5.urdf");

/// Convergence of the inverse: well below the simulator's contact scale (µm) and the 1e-9 of the
/// round-trip tests.
const IK_POSITION_TOLERANCE_M: f64 = 1e-11;
const IK_ORIENTATION_TOLERANCE_RAD: f64 = 1e-11;
const IK_MAX_ITERATIONS: usize = 200;
/// Damping λ of the least squares, `Δq = Jᵀ(JJᵀ + λ²I)⁻¹e`: keeps steps bounded near
/// singularities; at a solution e = 0, so it biases nothing. 1e-3 is far below the UR5's
/// non-singular singular values (≈ 0.05–1 in m/rad), so convergence stays near-quadratic.
const IK_DAMPING: f64 = 1e-3;
/// Largest joint change per iteration, rad: keeps the linearisation honest far from the target.
const IK_MAX_STEP_RAD: f64 = 0.5;

/// Why an inverse-kinematics request failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    /// The iteration did not reach the pose (unreachable, or a bad seed near a singularity).
    #[error(
        "inverse kinematics did not converge in {iterations} iterations: position error \
         {position_error_m:.3e} m, orientation error {orientation_error_rad:.3e} rad"
    )]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Remaining position error, m.
        position_error_m: f64,
        /// Remaining orientation error, rad.
        orientation_error_rad: f64,
    },
    /// A joint value lies outside its limits.
    #[error("joint {joint} = {value_rad} rad is outside its limits [{lower_rad}, {upper_rad}] rad")]
    JointLimit {
        /// Joint index, 0 (shoulder pan) to 5 (wrist 3).
        joint: usize,
        /// The value, rad.
        value_rad: f64,
        /// Lower limit, rad.
        lower_rad: f64,
        /// Upper limit, rad.
        upper_rad: f64,
    },
    /// The target pose or the seed contains NaN or an infinity.
    #[error("non-finite target pose or joint seed")]
    NonFinite,
}

/// One revolute joint of the chain.
#[derive(Debug, Clone)]
struct Joint {
    /// Constant transform from the previous joint's (rotated) frame to this joint's frame,
    /// fixed joints before it folded in.
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    lower_rad: f64,
    upper_rad: f64,
    velocity_rad_s: f64,
}

/// UR5 kinematics: base (the controller's base frame, that of `actual_TCP_pose`) to flange
/// (`tool0`, zero TCP offset). Build with [`Ur5::new`].
#[derive(Debug, Clone)]
pub struct Ur5 {
    joints: [Joint; 6],
    /// Last revolute frame to flange (the fixed joint).
    wrist_3_from_flange: Isometry3<f64>,
}

impl Default for Ur5 {
    fn default() -> Self {
        Self::new()
    }
}

/// `Trans(xyz) · Rz(yaw) · Ry(pitch) · Rx(roll)` (URDF fixed-axis rpy).
fn urdf_pose(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    let [roll, pitch, yaw] = rpy;
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
    Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rotation)
}

impl Ur5 {
    /// The UR5 from the shipped URDF.
    pub fn new() -> Self {
        Self::from_urdf(UR5_URDF)
            .expect("the shipped assets/ur5.urdf is a valid 6-joint chain (tested)")
    }

    /// Parses a serial chain from `base` to `flange` with six revolute joints.
    fn from_urdf(text: &str) -> Result<Self, String> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| format!("URDF: {e}"))?;
        let mut link = "base".to_owned();
        let mut pending = Isometry3::identity();
        let mut joints = Vec::new();
        while link != "flange" {
            let joint = robot
                .joints
                .iter()
                .find(|j| j.parent.link == link)
                .ok_or_else(|| format!("no joint has parent link `{link}`"))?;
            let origin = pending * urdf_pose(*joint.origin.xyz, *joint.origin.rpy);
            match joint.joint_type {
                urdf_rs::JointType::Revolute => {
                    let axis = Unit::try_new(Vector3::from(*joint.axis.xyz), 1e-12)
                        .ok_or_else(|| format!("joint `{}` has a zero axis", joint.name))?;
                    joints.push(Joint {
                        origin,
                        axis,
                        lower_rad: joint.limit.lower,
                        upper_rad: joint.limit.upper,
                        velocity_rad_s: joint.limit.velocity,
                    });
                    pending = Isometry3::identity();
                }
                urdf_rs::JointType::Fixed => pending = origin,
                ref other => {
                    return Err(format!(
                        "joint `{}` has unsupported type {other:?}",
                        joint.name
                    ));
                }
            }
            link = joint.child.link.clone();
        }
        let joints: [Joint; 6] = joints
            .try_into()
            .map_err(|j: Vec<Joint>| format!("expected 6 revolute joints, found {}", j.len()))?;
        Ok(Self {
            joints,
            wrist_3_from_flange: pending,
        })
    }

    /// Flange pose in the base frame at joint angles `q` (rad).
    pub fn base_from_flange(&self, q: &[f64; 6]) -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        for (joint, &qi) in self.joints.iter().zip(q) {
            pose = pose * joint.origin * UnitQuaternion::from_axis_angle(&joint.axis, qi);
        }
        pose * self.wrist_3_from_flange
    }

    /// Geometric Jacobian at `q`: rows `[v; ω]` of the flange origin in the base frame, per
    /// joint rate (m/s and rad/s per rad/s).
    pub fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let mut frames = [Isometry3::identity(); 6];
        let mut pose = Isometry3::identity();
        for (i, (joint, &qi)) in self.joints.iter().zip(q).enumerate() {
            pose *= joint.origin;
            frames[i] = pose;
            pose *= UnitQuaternion::from_axis_angle(&joint.axis, qi);
        }
        let flange = (pose * self.wrist_3_from_flange).translation.vector;
        let mut jac = Matrix6::zeros();
        for (i, frame) in frames.iter().enumerate() {
            let z = frame.rotation * self.joints[i].axis.into_inner();
            let v = z.cross(&(flange - frame.translation.vector));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        jac
    }

    /// `(lower, upper)` position limits per joint, rad.
    pub fn joint_limits(&self) -> [(f64, f64); 6] {
        std::array::from_fn(|i| (self.joints[i].lower_rad, self.joints[i].upper_rad))
    }

    /// Velocity limit per joint, rad/s.
    pub fn velocity_limits(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.joints[i].velocity_rad_s)
    }

    /// Checks `q` against the position limits; the first violation is the error.
    pub fn check_joint_limits(&self, q: &[f64; 6]) -> Result<(), IkError> {
        for (joint, (j, &value_rad)) in self.joints.iter().zip(q).enumerate() {
            if !(j.lower_rad..=j.upper_rad).contains(&value_rad) {
                return Err(IkError::JointLimit {
                    joint,
                    value_rad,
                    lower_rad: j.lower_rad,
                    upper_rad: j.upper_rad,
                });
            }
        }
        Ok(())
    }

    /// Joint angles that put the flange at `target` (base frame), found by damped least
    /// squares from `seed` (rad); the solution is the branch the seed's basin leads to. Each
    /// angle is moved by whole turns to the value nearest the seed, then checked against the
    /// limits.
    pub fn inverse(&self, target: &Isometry3<f64>, seed: &[f64; 6]) -> Result<[f64; 6], IkError> {
        let finite = target
            .translation
            .vector
            .iter()
            .chain(target.rotation.coords.iter())
            .chain(seed)
            .all(|c| c.is_finite());
        if !finite {
            return Err(IkError::NonFinite);
        }
        let mut q = *seed;
        let mut errors = (f64::INFINITY, f64::INFINITY);
        for _ in 0..IK_MAX_ITERATIONS {
            let current = self.base_from_flange(&q);
            let e_p = target.translation.vector - current.translation.vector;
            let e_r = (target.rotation * current.rotation.inverse()).scaled_axis();
            errors = (e_p.norm(), e_r.norm());
            if errors.0 < IK_POSITION_TOLERANCE_M && errors.1 < IK_ORIENTATION_TOLERANCE_RAD {
                return self.wrap_near(&q, seed);
            }
            let error = Vector6::new(e_p.x, e_p.y, e_p.z, e_r.x, e_r.y, e_r.z);
            let jac = self.jacobian(&q);
            let jjt = jac * jac.transpose() + Matrix6::identity() * (IK_DAMPING * IK_DAMPING);
            let Some(solved) = jjt.cholesky().map(|c| c.solve(&error)) else {
                break;
            };
            let mut dq = jac.transpose() * solved;
            let largest = dq.amax();
            if largest > IK_MAX_STEP_RAD {
                dq *= IK_MAX_STEP_RAD / largest;
            }
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d;
            }
        }
        Err(IkError::NotConverged {
            iterations: IK_MAX_ITERATIONS,
            position_error_m: errors.0,
            orientation_error_rad: errors.1,
        })
    }

    /// True when [`Ur5::inverse`] finds a within-limits solution from one of the eight classic
    /// UR5 configurations (shoulder left/right × elbow up/down × wrist flipped or not).
    pub fn is_reachable(&self, pose: &Isometry3<f64>) -> bool {
        use std::f64::consts::{FRAC_PI_2, PI};
        let mut seeds = Vec::with_capacity(8);
        for pan in [0.0, PI] {
            for (lift, elbow) in [(-FRAC_PI_2 + 0.3, 1.2), (-FRAC_PI_2 - 0.3, -1.2)] {
                for wrist_2 in [-FRAC_PI_2, FRAC_PI_2] {
                    seeds.push([pan, lift, elbow, -FRAC_PI_2, wrist_2, 0.0]);
                }
            }
        }
        seeds.iter().any(|seed| self.inverse(pose, seed).is_ok())
    }

    /// Each angle moved by whole turns to lie nearest the seed, then checked against the limits.
    fn wrap_near(&self, q: &[f64; 6], seed: &[f64; 6]) -> Result<[f64; 6], IkError> {
        let tau = std::f64::consts::TAU;
        let mut out = *q;
        for (i, value) in out.iter_mut().enumerate() {
            *value -= tau * ((*value - seed[i]) / tau).round();
            let (lower, upper) = (self.joints[i].lower_rad, self.joints[i].upper_rad);
            if *value > upper && *value - tau >= lower {
                *value -= tau;
            } else if *value < lower && *value + tau <= upper {
                *value += tau;
            }
        }
        self.check_joint_limits(&out)?;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// UR's published standard DH parameters for the UR5.
    const D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
    const A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
    const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

    /// Closed-form standard DH: `Rz(θ) Tz(d) Tx(a) Rx(α)` per joint, as 4×4 matrices.
    fn dh_forward(q: &[f64; 6]) -> nalgebra::Matrix4<f64> {
        let mut t = nalgebra::Matrix4::identity();
        for i in 0..6 {
            let (st, ct) = q[i].sin_cos();
            let (sa, ca) = ALPHA[i].sin_cos();
            #[rustfmt::skip]
            let ti = nalgebra::Matrix4::new(
                ct, -st * ca,  st * sa, A[i] * ct,
                st,  ct * ca, -ct * sa, A[i] * st,
                0.0,      sa,       ca,      D[i],
                0.0,     0.0,      0.0,       1.0,
            );
            t *= ti;
        }
        t
    }

    /// SplitMix64: a tiny deterministic generator, so the "random" joint sets are reproducible.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            lo + (hi - lo) * (z >> 11) as f64 / (1u64 << 53) as f64
        }
        fn joints(&mut self, range: f64) -> [f64; 6] {
            std::array::from_fn(|_| self.uniform(-range, range))
        }
    }

    fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        let dp = (a.translation.vector - b.translation.vector).norm();
        let dr = (a.rotation * b.rotation.inverse()).angle();
        (dp, dr)
    }

    #[test]
    fn urdf_parses_into_six_joints_with_the_published_limits() {
        let ur5 = Ur5::new();
        for (lo, hi) in ur5.joint_limits() {
            assert_eq!((lo, hi), (-2.0 * PI, 2.0 * PI));
        }
        assert_eq!(ur5.velocity_limits(), [PI; 6]);
    }

    #[test]
    fn forward_kinematics_matches_the_dh_closed_form() {
        let ur5 = Ur5::new();
        let mut rng = Rng(7);
        for _ in 0..500 {
            let q = rng.joints(2.0 * PI);
            let urdf = ur5.base_from_flange(&q).to_homogeneous();
            let dh = dh_forward(&q);
            // Both are products of 6–12 rotations of O(1) matrices: rounding ~1e-15.
            assert!((urdf - dh).abs().max() < 1e-9, "q = {q:?}\n{urdf}\n{dh}");
        }
    }

    #[test]
    fn zero_configuration_is_the_published_stretched_pose() {
        // At q = 0 the arm is stretched along base −x: flange at (a2 + a3, −(d4 + d6), d1 − d5).
        let p = Ur5::new().base_from_flange(&[0.0; 6]).translation.vector;
        let expected = Vector3::new(-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465);
        assert!((p - expected).norm() < 1e-12, "{p}");
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let ur5 = Ur5::new();
        let q = [0.3, -1.2, 1.4, -1.7, -1.5, 0.4];
        let jac = ur5.jacobian(&q);
        let h = 1e-6;
        let base = ur5.base_from_flange(&q);
        for i in 0..6 {
            let mut qp = q;
            qp[i] += h;
            let moved = ur5.base_from_flange(&qp);
            let v = (moved.translation.vector - base.translation.vector) / h;
            let w = (moved.rotation * base.rotation.inverse()).scaled_axis() / h;
            // Forward difference: O(h) truncation with O(1) curvature.
            assert!(
                (jac.fixed_view::<3, 1>(0, i) - v).norm() < 1e-5,
                "joint {i}"
            );
            assert!(
                (jac.fixed_view::<3, 1>(3, i) - w).norm() < 1e-5,
                "joint {i}"
            );
        }
    }

    #[test]
    fn inverse_round_trips_from_a_nearby_seed_and_from_home() {
        let ur5 = Ur5::new();
        let mut rng = Rng(11);
        let mut from_home = 0;
        let mut same_branch_checked = 0;
        for _ in 0..200 {
            // A pose-rich set around the usual working configuration (elbow up, wrist down).
            let q_true = [
                rng.uniform(-PI, PI),
                rng.uniform(-2.5, -0.6),
                rng.uniform(0.4, 2.4),
                rng.uniform(-2.8, -0.4),
                rng.uniform(-2.8, -0.4),
                rng.uniform(-PI, PI),
            ];
            let target = ur5.base_from_flange(&q_true);
            let seed: [f64; 6] = std::array::from_fn(|i| q_true[i] + rng.uniform(-0.2, 0.2));
            let q = ur5
                .inverse(&target, &seed)
                .expect("converges from a nearby seed");
            let (dp, dr) = pose_error(&ur5.base_from_flange(&q), &target);
            assert!(dp < 1e-9 && dr < 1e-9, "{dp} {dr}");
            ur5.check_joint_limits(&q).unwrap();
            assert!(ur5.is_reachable(&target));
            let home = [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];
            if ur5.inverse(&target, &home).is_ok() {
                from_home += 1;
            }
            // Nearby seed, well-conditioned pose: the same branch comes back. Near a singularity
            // (smallest singular value of J below 0.05 m or rad) another solution can lie within
            // the seed's reach, so the branch is not asserted there.
            if ur5.jacobian(&q_true).singular_values().min() < 0.05 {
                continue;
            }
            for i in 0..6 {
                assert!(
                    (q[i] - q_true[i]).abs() < 1e-6,
                    "joint {i}: {} vs {}",
                    q[i],
                    q_true[i]
                );
            }
            same_branch_checked += 1;
        }
        // From one fixed seed most (not necessarily all) of the workspace converges.
        assert!(from_home > 100, "{from_home}/200 from home");
        assert!(
            same_branch_checked > 100,
            "only {same_branch_checked} well-conditioned poses"
        );
    }

    #[test]
    fn unreachable_poses_and_bad_input_are_errors() {
        let ur5 = Ur5::new();
        // Reach is a2 + a3 + wrist offsets < 1 m: 2 m away is out.
        let far = Isometry3::translation(2.0, 0.0, 0.3);
        assert!(!ur5.is_reachable(&far));
        assert!(matches!(
            ur5.inverse(&far, &[0.0, -1.5, 1.5, -1.5, -1.5, 0.0]),
            Err(IkError::NotConverged { .. })
        ));
        let mut nan = Isometry3::identity();
        nan.translation.vector.y = f64::NAN;
        assert_eq!(ur5.inverse(&nan, &[0.0; 6]), Err(IkError::NonFinite));
        assert_eq!(
            ur5.inverse(&Isometry3::identity(), &[f64::NAN; 6]),
            Err(IkError::NonFinite)
        );
    }

    #[test]
    fn joint_limit_violations_name_the_joint() {
        let ur5 = Ur5::new();
        assert!(
            ur5.check_joint_limits(&[0.0, -1.0, 1.0, -1.0, 6.2, 0.0])
                .is_ok()
        );
        let err = ur5
            .check_joint_limits(&[0.0, 0.0, 0.0, 7.0, 0.0, 0.0])
            .unwrap_err();
        assert_eq!(
            err,
            IkError::JointLimit {
                joint: 3,
                value_rad: 7.0,
                lower_rad: -2.0 * PI,
                upper_rad: 2.0 * PI
            }
        );
        assert!(err.to_string().contains("joint 3"));
    }
}
