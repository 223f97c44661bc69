//! Issue 15: `calibrate --robot` with 8 poses excluded a clean pose in about one run of five.
//! The cause was the outlier test, not the robot: scored against a χ²₆ cut as if the noise
//! scale were known and the fit had no leverage, 8 clean poses lost one in 30 % of fits (12
//! poses 16 %, 24 poses 5 %) against the 1 % `FitOptions::outlier_family_alpha` promises. The
//! test now follows the estimator (per-axis studentised residuals, leverage, deletion; see
//! `outlier.rs`). These Monte Carlo runs hold it to its level on clean data and check that it
//! still finds a contact.

use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, FitOptions, Model, Sample, Wrench, fit, plan_poses};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The emulated sensor's noise after averaging 100 readings (0.03 N, 5e-4 N·m per reading).
const SIGMA_F_N: f64 = 0.003;
const SIGMA_T_NM: f64 = 5e-5;

fn truth() -> Calibration {
    Calibration::paper(
        Wrench::from_array([0.5, -0.3, 1.0, 0.02, -0.01, 0.005]),
        12.0,
        Vector3::new(0.001, -0.002, 0.05),
        30f64.to_radians(),
    )
    .expect("valid truth")
}

/// Fits `trials` noisy clean sets of `poses` plan poses (pose 0 pushed by `contact_n` along x
/// with a 0.1 m lever); returns (fits that flagged any pose, fits that flagged pose 0).
fn run(poses: usize, model: Model, trials: usize, contact_n: f64, seed: u64) -> (usize, usize) {
    let truth = truth();
    let plan = plan_poses(poses).expect("plan");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nf = Normal::new(0.0, SIGMA_F_N).expect("sigma");
    let nt = Normal::new(0.0, SIGMA_T_NM).expect("sigma");
    let (mut any, mut first) = (0, 0);
    for _ in 0..trials {
        let samples: Vec<Sample> = plan
            .flange_rotation_vectors_in_base
            .iter()
            .enumerate()
            .map(|(k, rv)| {
                let q = UnitQuaternion::from_scaled_axis(*rv);
                let mut w = truth.predicted_raw_in_sensor(&q).to_array();
                for a in 0..3 {
                    w[a] += nf.sample(&mut rng);
                    w[a + 3] += nt.sample(&mut rng);
                }
                if k == 0 {
                    w[0] += contact_n;
                    w[4] += contact_n * 0.1;
                }
                Sample {
                    base_from_flange_rotation: q,
                    wrench_raw_in_sensor: Wrench::from_array(w),
                }
            })
            .collect();
        let options = FitOptions {
            model,
            ..FitOptions::default()
        };
        let report = fit(&samples, &options).expect("a well-conditioned plan fits");
        any += usize::from(!report.outliers.is_empty());
        first += usize::from(report.outliers.contains(&0));
    }
    (any, first)
}

/// At the 1 % family level, 300 clean fits flag ≤ 3 on average; more than 12 has probability
/// below 1e-4 if the level holds (the old test flagged about 90 of 300 at 8 poses).
const CLEAN_TRIALS: usize = 300;
const CLEAN_MAX_FLAGGED: usize = 12;

#[test]
fn eight_clean_poses_keep_every_pose_at_the_promised_level() {
    for model in [Model::Auto, Model::Paper] {
        let (any, _) = run(8, model, CLEAN_TRIALS, 0.0, 8);
        assert!(
            any <= CLEAN_MAX_FLAGGED,
            "{model:?}: {any} of {CLEAN_TRIALS} clean 8-pose fits flagged a pose"
        );
    }
}

#[test]
fn twelve_and_twenty_four_clean_poses_keep_every_pose_at_the_promised_level() {
    for poses in [12, 24] {
        let (any, _) = run(poses, Model::Auto, CLEAN_TRIALS, 0.0, poses as u64);
        assert!(
            any <= CLEAN_MAX_FLAGGED,
            "{any} of {CLEAN_TRIALS} clean {poses}-pose fits flagged a pose"
        );
    }
}

#[test]
fn a_contact_of_twenty_noise_sigmas_is_still_found_on_eight_poses() {
    // 0.06 N on one pose (20 σ of the averaged force noise): found in ≥ 95 % of fits (measured
    // 99 %); on 24 poses already 0.03 N (10 σ) is found every time.
    let trials = 100;
    let (_, found) = run(8, Model::Auto, trials, 0.06, 80);
    assert!(found >= 95, "found the contact in {found} of {trials}");
    let (_, found) = run(24, Model::Auto, trials, 0.03, 240);
    assert!(found >= 95, "found the contact in {found} of {trials}");
}
