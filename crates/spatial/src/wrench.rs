//! The 6-D force/torque value that every peghole crate passes around.

use nalgebra::{Isometry3, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// A force (N) and a torque (N·m) about a stated reference point, in a stated frame.
///
/// The frame and point are not stored: they are carried by the variable name
/// (`wrench_in_sensor`, `wrench_at_tip_in_tool`), as the style guide asks.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3<f64>,
    /// Torque about the reference point, N·m.
    pub torque: Vector3<f64>,
}

impl Wrench {
    /// A wrench from its force (N) and torque (N·m).
    pub fn new(force: Vector3<f64>, torque: Vector3<f64>) -> Self {
        Self { force, torque }
    }

    /// The zero wrench.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From `[fx, fy, fz, tx, ty, tz]`.
    pub fn from_array(v: [f64; 6]) -> Self {
        Self {
            force: Vector3::new(v[0], v[1], v[2]),
            torque: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// As `[fx, fy, fz, tx, ty, tz]`.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.force.x,
            self.force.y,
            self.force.z,
            self.torque.x,
            self.torque.y,
            self.torque.z,
        ]
    }

    /// As a 6-vector `[f; τ]`.
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::from_column_slice(&self.to_array())
    }

    /// From a 6-vector `[f; τ]`.
    pub fn from_vector6(v: &Vector6<f64>) -> Self {
        Self::from_array([v[0], v[1], v[2], v[3], v[4], v[5]])
    }

    /// True when all six components are finite.
    pub fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.torque.iter())
            .all(|c| c.is_finite())
    }

    /// The same physical wrench seen from frame {A}, given `a_from_b` and this wrench
    /// expressed in {B} about {B}'s origin. The result is about {A}'s origin:
    /// `f_a = R f_b`, `τ_a = R τ_b + t × f_a`.
    pub fn transformed(&self, a_from_b: &Isometry3<f64>) -> Self {
        let force = a_from_b.rotation * self.force;
        let torque = a_from_b.rotation * self.torque + a_from_b.translation.vector.cross(&force);
        Self { force, torque }
    }

    /// The same wrench about another reference point `p` (same frame): `τ_p = τ − p × f`.
    pub fn about_point(&self, p: &Vector3<f64>) -> Self {
        Self {
            force: self.force,
            torque: self.torque - p.cross(&self.force),
        }
    }
}

impl std::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, rhs: Wrench) -> Wrench {
        Wrench::new(self.force + rhs.force, self.torque + rhs.torque)
    }
}

impl std::ops::Sub for Wrench {
    type Output = Wrench;
    fn sub(self, rhs: Wrench) -> Wrench {
        Wrench::new(self.force - rhs.force, self.torque - rhs.torque)
    }
}

impl std::ops::Neg for Wrench {
    type Output = Wrench;
    fn neg(self) -> Wrench {
        Wrench::new(-self.force, -self.torque)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn transform_then_inverse_is_identity() {
        let w = Wrench::from_array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3]);
        let a_from_b = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, -0.2),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        );
        let back = w.transformed(&a_from_b).transformed(&a_from_b.inverse());
        assert!((back.to_vector6() - w.to_vector6()).norm() < 1e-12);
    }

    #[test]
    fn about_point_matches_lever_arm() {
        // 1 N along x applied at the origin, seen about p = (0, 0, 1): τ = −p × f = (0, −1, 0).
        let w = Wrench::from_array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let at_p = w.about_point(&Vector3::new(0.0, 0.0, 1.0));
        assert_eq!(at_p.torque, Vector3::new(0.0, -1.0, 0.0));
    }
}
