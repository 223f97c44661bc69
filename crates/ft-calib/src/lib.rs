//! Wrist force/torque sensor calibration and gravity compensation.
//!
//! A static tool on a wrist sensor reads its own weight and the sensor's bias:
//! `F = F0 + g_S`, `M = M0 + p × g_S`, with `g_S = G · R_SW · R_BWᵀ · d_B` the tool's weight
//! seen in the sensor frame {S} (paper eqs. 10–12). `R_BW` is the flange orientation the robot
//! reports; the unknowns are the biases `F0, M0`, the weight `G`, the centre of mass `p` in {S},
//! the mounting rotation `R_SW` and the gravity direction `d_B` in the base {B}.
//!
//! Two models:
//! - **paper** (Zou et al., eqs. 1–21 with the docs/method.md corrections): level base, `d_B = −z`,
//!   and `R_SW = Rz(θ)ᵀ` — the sensor only turned about the flange axis. Two linear least-squares
//!   problems: `(p, k)` from the torques (eqs. 5–8), `(G cosθ, G sinθ, G, F0)` from the forces
//!   (eqs. 14–18), θ by `atan2`, G re-solved with θ fixed, `M0 = k + p × F0` (eq. 19).
//! - **full**: `R_SW` any rotation and `d_B` any direction (a base that is not level). Per
//!   sample only the product `R_SW · R_BWᵀ · d_B` is observed. What is and is not identifiable:
//!   a rotation of the base frame about gravity changes nothing, so `d_B` carries 2 parameters,
//!   not 3 (the base-yaw gauge is fixed by the robot's own base frame). `R_SW` (3) and `d_B` (2)
//!   are then jointly identifiable *if and only if* the flange orientations are not all related
//!   by rotations about one base axis `a`: for such a set, turning `R_SW` by ε about the axis
//!   and `d_B` by −ε about `a` leaves every predicted reading unchanged (to first order), so
//!   the regressor is singular. Tilting the tool in two directions and turning it about its own
//!   axis — what [`plan_poses`] does — removes that; the condition number reports how well.
//!   Fitted by Levenberg–Marquardt on SO(3) × S² from the paper's solution and from a linear
//!   start; the torque step (eqs. 5–8) is shared, `M0 = k + p × F0` with this model's `F0`.
//!
//! [`Model::Auto`] fits both on the same samples and keeps the full model only when an F-test
//! on the force residuals rejects the paper's at `α = 0.001`, saying why. With
//! [`FitOptions::robust`] (the default), samples taken while something touched the tool are
//! detected (least-median-of-squares start, then per-axis studentised residuals with their
//! leverage, scored by deletion on pose-plan sizes), reported by index and excluded; on clean
//! data the test is built to flag any sample of the set with probability at most
//! [`FitOptions::outlier_family_alpha`] (1 %); the regression test
//! `regress_small_pose_set_false_outliers` holds it to at most 4 % of 300 clean fits at 8,
//! 12 and 24 poses (measured: 0.05 %, 0.3 %, 0.9 % of 2000). The [`CalibrationReport`] gives residual RMS, standard errors, the condition
//! number (warning above 100, [`CalibError::DegeneratePoses`] above 1000 or when the gravity
//! directions span less than 5°).
//!
//! A reader that streams its samples pushes them into a [`SampleSet`] (120 bytes a sample, the
//! one copy the fit needs) and calls [`fit_set`]; [`fit`] takes a slice.
//!
//! Compensation of a raw reading is [`Calibration::compensate`]; [`Calibration::retare`]
//! re-estimates only the biases from one static reading. The crate does no I/O and reads no
//! clock.
//!
//! ```
//! use peghole_ft_calib::{Calibration, FitOptions, Model, Sample, Wrench, fit, plan_poses};
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! // A 12 N tool, 5 cm below the sensor, sensor turned 30° on the flange, some bias.
//! let truth = Calibration::paper(
//!     Wrench::from_array([0.5, -0.3, 1.0, 0.02, -0.01, 0.005]),
//!     12.0,
//!     Vector3::new(0.0, 0.0, 0.05),
//!     30f64.to_radians(),
//! )?;
//! let samples: Vec<Sample> = plan_poses(12)?
//!     .flange_rotation_vectors_in_base
//!     .iter()
//!     .map(|rv| {
//!         let base_from_flange_rotation = UnitQuaternion::from_scaled_axis(*rv);
//!         Sample {
//!             base_from_flange_rotation,
//!             wrench_raw_in_sensor: truth.predicted_raw_in_sensor(&base_from_flange_rotation),
//!         }
//!     })
//!     .collect();
//! let options = FitOptions { model: Model::Paper, ..FitOptions::default() };
//! let report = fit(&samples, &options)?;
//! assert!((report.calibration.gravity_n() - 12.0).abs() < 1e-9);
//! assert!((report.calibration.mounting_angle_rad() - 30f64.to_radians()).abs() < 1e-9);
//!
//! // Compensated, a free tool reads zero at any orientation.
//! let q = UnitQuaternion::from_scaled_axis(Vector3::new(2.5, 0.3, -0.2));
//! let raw = truth.predicted_raw_in_sensor(&q);
//! assert!(report.calibration.compensate(&raw, &q).to_vector6().norm() < 1e-9);
//! # Ok::<(), peghole_ft_calib::CalibError>(())
//! ```

mod calibration;
mod error;
mod fit;
mod full;
mod lstsq;
mod outlier;
mod paper;
mod plan;
mod samples_csv;
mod stats;

pub use calibration::{Calibration, CalibrationParts, ModelKind, STANDARD_GRAVITY_M_PER_S2};
pub use error::CalibError;
pub use fit::{
    CalibrationReport, CrossValidation, FitOptions, Model, POOR_CONDITION_NUMBER,
    PaperGravityEstimates, Sample, SampleSet, StdErrors, cross_validate, fit, fit_set,
};
pub use peghole_spatial::Wrench;
pub use plan::{PLAN_MAX_TILT_RAD, PLAN_MAX_YAW_RAD, PLAN_MIN_POSES, PosePlan, plan_poses};
pub use samples_csv::{
    SAMPLES_CSV_COLUMNS, SAMPLES_CSV_MAX_LINE_BYTES, SamplesCsvError, read_samples_csv,
};
