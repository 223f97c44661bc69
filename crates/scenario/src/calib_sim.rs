//! Calibration of the simulated sensor: drive the simulated arm through `peghole_ft_calib::plan_poses`,
//! hold each pose, average the raw readings, and fit — what a calibration on the real arm does,
//! so the compensation used by `insert --sim` comes from identified, not
//! true, parameters.
//!
//! Each pose is a kinematic teleport (`Sim::set_flange_pose`) with the tool well clear of the
//! hole block; the arm is then held still (`speedl` zero) for a settling time before the
//! readings are averaged.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use peghole_ft_calib::{
    Calibration, CalibrationParts, CalibrationReport, FitOptions, ModelKind, Sample, Wrench,
};
use peghole_sim::{SensorTruth, Sim};

use peghole_spatial::Twist;

/// How the simulated calibration samples.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibSimOptions {
    /// Number of orientations (`peghole_ft_calib::plan_poses`). 24: the paper's method needs 3, the full
    /// model 4+; two dozen average the noise down and let the robust fit reject outliers.
    pub poses: usize,
    /// Steps held still after each move before reading, to let the wrist spring settle.
    pub settle_steps: usize,
    /// Readings averaged per pose. 50 at 1 kHz: the Mini45-like 0.03 N noise averages to
    /// ≈ 4 mN, far below the quantisation-free resolution the fit needs.
    pub average_steps: usize,
    /// Height of the flange above the hole entry while calibrating, m. 0.35 m keeps a 0.2 m
    /// tool tilted by up to 60° clear of the block.
    pub flange_height_above_hole_m: f64,
}

impl Default for CalibSimOptions {
    fn default() -> Self {
        Self {
            poses: 24,
            settle_steps: 50,
            average_steps: 50,
            flange_height_above_hole_m: 0.35,
        }
    }
}

/// What a simulated calibration produced.
#[derive(Debug, Clone)]
pub struct SimCalibration {
    /// The static samples, in plan order.
    pub samples: Vec<Sample>,
    /// The flange pose of each sample.
    pub poses: Vec<Isometry3<f64>>,
    /// The simulator's true sensor parameters, for comparison.
    pub truth: SensorTruth,
    /// The fit.
    pub report: CalibrationReport,
}

/// Why a simulated calibration failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibSimError {
    /// The pose plan could not be made, or the fit failed.
    #[error("calibration")]
    Calib(#[from] peghole_ft_calib::CalibError),
    /// The simulator refused a pose.
    #[error("simulated calibration pose {index}")]
    Pose {
        /// Index in the plan.
        index: usize,
        /// The simulator's error.
        source: peghole_sim::SimError,
    },
    /// `average_steps` is 0.
    #[error("calibration needs at least one reading per pose (average_steps = 0)")]
    NoReadings,
}

/// Moves `sim` through the pose plan and returns one averaged static sample per pose, with the
/// flange pose it was taken at. `on_sample` sees each sample as it is taken (to log it).
pub fn collect_samples(
    sim: &mut Sim,
    options: &CalibSimOptions,
    mut on_sample: impl FnMut(&Isometry3<f64>, &Wrench),
) -> Result<(Vec<Sample>, Vec<Isometry3<f64>>), CalibSimError> {
    if options.average_steps == 0 {
        return Err(CalibSimError::NoReadings);
    }
    let plan = peghole_ft_calib::plan_poses(options.poses)?;
    let above_hole = sim.base_from_hole().translation.vector
        + Vector3::new(0.0, 0.0, options.flange_height_above_hole_m);
    let mut samples = Vec::with_capacity(plan.flange_rotation_vectors_in_base.len());
    let mut poses = Vec::with_capacity(samples.capacity());
    for (index, rotation_vector) in plan.flange_rotation_vectors_in_base.iter().enumerate() {
        let base_from_flange = Isometry3::from_parts(
            Translation3::from(above_hole),
            UnitQuaternion::from_scaled_axis(*rotation_vector),
        );
        sim.set_flange_pose(&base_from_flange)
            .map_err(|source| CalibSimError::Pose { index, source })?;
        for _ in 0..options.settle_steps {
            sim.step(&Twist::zero());
        }
        let mut sum = Wrench::zero();
        let mut rotation = base_from_flange.rotation;
        for _ in 0..options.average_steps {
            let obs = sim.step(&Twist::zero());
            sum = sum + obs.wrench_raw_in_sensor;
            rotation = obs.base_from_flange.rotation;
        }
        let n = options.average_steps as f64;
        let mean = Wrench::new(sum.force / n, sum.torque / n);
        on_sample(&base_from_flange, &mean);
        samples.push(Sample {
            base_from_flange_rotation: rotation,
            wrench_raw_in_sensor: mean,
        });
        poses.push(base_from_flange);
    }
    Ok((samples, poses))
}

/// Collects the samples and fits them: a complete simulated calibration.
pub fn calibrate(
    sim: &mut Sim,
    options: &CalibSimOptions,
    fit_options: &FitOptions,
    on_sample: impl FnMut(&Isometry3<f64>, &Wrench),
) -> Result<SimCalibration, CalibSimError> {
    let (samples, poses) = collect_samples(sim, options, on_sample)?;
    let report = peghole_ft_calib::fit(&samples, fit_options)?;
    Ok(SimCalibration {
        samples,
        poses,
        truth: sim.truth(),
        report,
    })
}

/// The simulator's truth expressed as a [`Calibration`] (full model: any mounting, any tilt).
pub fn truth_calibration(truth: &SensorTruth) -> Result<Calibration, peghole_ft_calib::CalibError> {
    let g = truth.gravity_in_base.norm();
    Calibration::new(CalibrationParts {
        model: ModelKind::Full,
        bias_in_sensor: truth.bias,
        gravity_n: truth.mass_kg * g,
        centroid_in_sensor_m: truth.centroid_in_sensor,
        sensor_from_wrist: truth.sensor_from_flange.rotation,
        gravity_dir_in_base: Unit::new_normalize(truth.gravity_in_base),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use peghole_sim::SimConfig;

    #[test]
    fn identifies_the_simulated_sensor() {
        let config = SimConfig::default();
        let mut sim = Sim::new(&config, 7).expect("default cell");
        let options = CalibSimOptions::default();
        let mut seen = 0;
        let cal = calibrate(&mut sim, &options, &FitOptions::default(), |_, _| seen += 1)
            .expect("calibrates");
        assert_eq!(seen, options.poses);
        assert_eq!(cal.samples.len(), options.poses);
        let c = &cal.report.calibration;
        // Noise per averaged sample: σ/√50 ≈ 4 mN; the fit over 24 samples is better still.
        // 0.05 N on the bias and 1 g on the mass are an order of magnitude above that.
        let bias_err = (c.bias_in_sensor().force - cal.truth.bias.force).norm();
        assert!(bias_err < 0.05, "bias force error {bias_err} N");
        assert!(
            (c.mass_kg() - cal.truth.mass_kg).abs() < 1e-3,
            "{}",
            c.mass_kg()
        );
        let angle_err = (c.mounting_angle_rad() - cal.truth.theta_rad).abs();
        assert!(angle_err < 0.2_f64.to_radians(), "θ error {angle_err} rad");
        let centroid_err = (c.centroid_in_sensor_m() - cal.truth.centroid_in_sensor).norm();
        assert!(centroid_err < 1e-3, "centroid error {centroid_err} m");
    }
}
