//! The 6-D velocity value commanded to the robot and reported by it.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// A linear velocity (m/s) of a reference point and an angular velocity (rad/s), in a stated
/// frame (carried by the variable name: `twist_cmd_in_base` is what UR `speedl` takes).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity of the reference point, m/s.
    pub linear: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular: Vector3<f64>,
}

impl Twist {
    /// A twist from its linear (m/s) and angular (rad/s) parts.
    pub fn new(linear: Vector3<f64>, angular: Vector3<f64>) -> Self {
        Self { linear, angular }
    }

    /// The zero twist: the arm holds still.
    pub fn zero() -> Self {
        Self::default()
    }

    /// From `[vx, vy, vz, wx, wy, wz]` (UR `speedl` order).
    pub fn from_array(v: [f64; 6]) -> Self {
        Self {
            linear: Vector3::new(v[0], v[1], v[2]),
            angular: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// As `[vx, vy, vz, wx, wy, wz]` (UR `speedl` order).
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.linear.x,
            self.linear.y,
            self.linear.z,
            self.angular.x,
            self.angular.y,
            self.angular.z,
        ]
    }

    /// As a 6-vector `[v; ω]`.
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::from_column_slice(&self.to_array())
    }

    /// True when all six components are finite.
    pub fn is_finite(&self) -> bool {
        self.linear
            .iter()
            .chain(self.angular.iter())
            .all(|c| c.is_finite())
    }
}
