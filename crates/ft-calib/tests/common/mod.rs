//! Synthetic calibration data for the tests: a known calibration, orientations, Gaussian noise.

#![allow(dead_code)] // each test binary uses part of this module

use nalgebra::{Unit, UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, CalibrationParts, ModelKind, Sample, Wrench};

pub mod datasets;

/// SplitMix64 with Box–Muller normals: reproducible noise from a proptest-drawn seed.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    pub fn normal3(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }

    /// Uniformly random rotation (normalised Gaussian quaternion).
    pub fn rotation(&mut self) -> UnitQuaternion<f64> {
        let q =
            nalgebra::Quaternion::new(self.normal(), self.normal(), self.normal(), self.normal());
        UnitQuaternion::from_quaternion(q)
    }

    pub fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = self.normal3(1.0);
            if v.norm() > 1e-6 {
                return v.normalize();
            }
        }
    }
}

/// A full-model truth: mounting angle θ plus roll/pitch, base tilted by `tilt_rad`.
pub fn full_truth(
    rng: &mut Rng,
    gravity_n: f64,
    theta: f64,
    roll_pitch_rad: f64,
    tilt_rad: f64,
) -> Calibration {
    let roll_pitch_axis = {
        let a = rng.uniform() * std::f64::consts::TAU;
        Vector3::new(a.cos(), a.sin(), 0.0)
    };
    let tilt_axis = {
        let a = rng.uniform() * std::f64::consts::TAU;
        Vector3::new(a.cos(), a.sin(), 0.0)
    };
    let sensor_from_wrist = UnitQuaternion::from_scaled_axis(roll_pitch_axis * roll_pitch_rad)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -theta);
    let dir = UnitQuaternion::from_scaled_axis(tilt_axis * tilt_rad) * -Vector3::z();
    Calibration::new(CalibrationParts {
        model: ModelKind::Full,
        bias_in_sensor: Wrench::new(rng.normal3(3.0), rng.normal3(0.3)),
        gravity_n,
        centroid_in_sensor_m: rng.normal3(0.05),
        sensor_from_wrist,
        gravity_dir_in_base: Unit::new_normalize(dir),
    })
    .expect("valid truth")
}

/// Noisy samples of `truth` at `rotations`.
pub fn samples(
    rng: &mut Rng,
    truth: &Calibration,
    rotations: &[UnitQuaternion<f64>],
    sigma_force_n: f64,
    sigma_torque_nm: f64,
) -> Vec<Sample> {
    rotations
        .iter()
        .map(|q| {
            let clean = truth.predicted_raw_in_sensor(q);
            Sample {
                base_from_flange_rotation: *q,
                wrench_raw_in_sensor: Wrench::new(
                    clean.force + rng.normal3(sigma_force_n),
                    clean.torque + rng.normal3(sigma_torque_nm),
                ),
            }
        })
        .collect()
}

/// Asserts `|estimate − truth| ≤ k · std_err` for each component, with a message.
pub fn within(name: &str, estimate: &[f64], truth: &[f64], std_err: &[f64], k: f64) {
    for i in 0..estimate.len() {
        let err = (estimate[i] - truth[i]).abs();
        assert!(
            err <= k * std_err[i] + 1e-12,
            "{name}[{i}]: estimate {} vs truth {} differs by {err:.3e} > {k} × std err {:.3e}",
            estimate[i],
            truth[i],
            std_err[i]
        );
    }
}

/// Angle of the rotation between two unit quaternions, rad.
pub fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}
