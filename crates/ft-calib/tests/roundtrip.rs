//! Round trips: known calibration → noisy synthetic samples → fit → the truth within a few of
//! the fit's own standard errors.
//!
//! Tolerance: 5 standard errors per parameter. The estimates are (asymptotically) Gaussian
//! about the truth with the reported spread, so a 5σ miss has probability 6e-7 per parameter;
//! a failure means a wrong estimate or a wrong (too small) standard error.

mod common;

use common::{Rng, full_truth, samples, within};
use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, FitOptions, Model, ModelKind, Wrench, fit, plan_poses};
use proptest::prelude::*;

const K: f64 = 5.0;

fn check_all(report: &peghole_ft_calib::CalibrationReport, truth: &Calibration) {
    let c = &report.calibration;
    let e = &report.std_err;
    within(
        "bias_force",
        c.bias_in_sensor().force.as_slice(),
        truth.bias_in_sensor().force.as_slice(),
        &e.bias_force,
        K,
    );
    within(
        "bias_torque",
        c.bias_in_sensor().torque.as_slice(),
        truth.bias_in_sensor().torque.as_slice(),
        &e.bias_torque,
        K,
    );
    within(
        "gravity_n",
        &[c.gravity_n()],
        &[truth.gravity_n()],
        &[e.gravity_n],
        K,
    );
    within(
        "centroid_m",
        c.centroid_in_sensor_m().as_slice(),
        truth.centroid_in_sensor_m().as_slice(),
        &e.centroid_m,
        K,
    );
    // Rotations: the angle between estimate and truth against the norm of the 3 std errors
    // (a χ₃ variable; P(χ₃ > 5) ≈ 1.6e-5).
    let rot_se = Vector3::from(e.rotation_sensor_from_wrist).norm();
    let rot_err = c.sensor_from_wrist().angle_to(truth.sensor_from_wrist());
    assert!(
        rot_err <= K * rot_se + 1e-12,
        "R_SW off by {rot_err:.3e} rad > {K} × {rot_se:.3e}"
    );
    if let Some(dir_se) = e.gravity_dir_in_base {
        let dir_se = Vector3::from(dir_se).norm();
        let dir_err = c.gravity_dir_in_base().angle(truth.gravity_dir_in_base());
        assert!(
            dir_err <= K * dir_se + 1e-12,
            "gravity direction off by {dir_err:.3e} rad > {K} × {dir_se:.3e}"
        );
    }
}

/// RSS/σ² ~ χ² with `dof` degrees of freedom: the RMS must match the noise to within
/// 5 standard deviations of that distribution, `5 √(2/dof)` relative on the square.
fn check_rms(rms: f64, sigma: f64, n: usize, params: usize) {
    let dof = (3 * n - params) as f64;
    let expected2 = sigma * sigma * dof / n as f64;
    let rel = (rms * rms / expected2 - 1.0).abs();
    assert!(
        rel <= K * (2.0 / dof).sqrt(),
        "residual RMS {rms:.4e} vs noise-predicted {:.4e}",
        expected2.sqrt()
    );
}

fn random_rotations(rng: &mut Rng, n: usize) -> Vec<UnitQuaternion<f64>> {
    (0..n).map(|_| rng.rotation()).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    #[test]
    fn paper_model_round_trip(
        seed in any::<u64>(),
        n in 12usize..60,
        gravity_n in 2.0f64..60.0,
        theta in -3.1f64..3.1,
        sigma_f in 0.005f64..0.2,
        sigma_t in 0.0005f64..0.02,
    ) {
        let mut rng = Rng(seed);
        let truth = Calibration::paper(
            Wrench::new(rng.normal3(3.0), rng.normal3(0.3)),
            gravity_n,
            rng.normal3(0.05),
            theta,
        ).expect("valid");
        let rotations = random_rotations(&mut rng, n);
        let data = samples(&mut rng, &truth, &rotations, sigma_f, sigma_t);
        let options = FitOptions { model: Model::Paper, robust: false, ..FitOptions::default() };
        let report = fit(&data, &options).expect("fits");
        prop_assert_eq!(report.calibration.model(), ModelKind::Paper);
        check_all(&report, &truth);
        let dtheta = (report.calibration.mounting_angle_rad() - theta + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        prop_assert!(dtheta.abs() <= K * report.std_err.mounting_angle_rad,
            "θ off by {dtheta:.3e} > {K} × {:.3e}", report.std_err.mounting_angle_rad);
        check_rms(report.residual_rms_force_n, sigma_f, n, 5);
    }

    #[test]
    fn full_model_round_trip_with_tilt_and_roll_pitch(
        seed in any::<u64>(),
        n in 12usize..60,
        gravity_n in 2.0f64..60.0,
        theta in -3.1f64..3.1,
        roll_pitch_deg in 0.0f64..15.0,
        tilt_deg in 0.0f64..8.0,
        sigma_f in 0.005f64..0.2,
        sigma_t in 0.0005f64..0.02,
    ) {
        let mut rng = Rng(seed);
        let truth = full_truth(&mut rng, gravity_n, theta, roll_pitch_deg.to_radians(), tilt_deg.to_radians());
        let rotations = random_rotations(&mut rng, n);
        let data = samples(&mut rng, &truth, &rotations, sigma_f, sigma_t);
        let options = FitOptions { model: Model::Full, robust: false, ..FitOptions::default() };
        let report = fit(&data, &options).expect("fits");
        prop_assert_eq!(report.calibration.model(), ModelKind::Full);
        check_all(&report, &truth);
        check_rms(report.residual_rms_force_n, sigma_f, n, 9);
        // G's standard error against theory: var(G) = σ²/Σ|s_i − s̄|² (the other force
        // parameters act perpendicular to s_i, only the bias correlates). The reported value
        // uses σ estimated from 3n − 9 residuals, relative spread 1/√(2(3n − 9)).
        let dirs: Vec<Vector3<f64>> = rotations.iter()
            .map(|q| truth.gravity_in_sensor_n(q) / truth.gravity_n()).collect();
        let mean: Vector3<f64> = dirs.iter().sum::<Vector3<f64>>() / n as f64;
        let spread2: f64 = dirs.iter().map(|d| (d - mean).norm_squared()).sum();
        let expected = sigma_f / spread2.sqrt();
        let ratio = report.std_err.gravity_n / expected;
        let tol = K / (2.0 * (3 * n - 9) as f64).sqrt();
        prop_assert!((ratio - 1.0).abs() <= tol,
            "std err of G {:.3e} vs theory {expected:.3e} (ratio {ratio:.3})", report.std_err.gravity_n);
    }

    #[test]
    fn robust_fit_excludes_contacts(
        seed in any::<u64>(),
        n in 20usize..80,
        outlier_percent in 1usize..=20,
        gravity_n in 5.0f64..60.0,
        roll_pitch_deg in 0.0f64..10.0,
        tilt_deg in 0.0f64..5.0,
        sigma_f in 0.005f64..0.1,
        sigma_t in 0.0005f64..0.01,
    ) {
        let mut rng = Rng(seed);
        let theta = rng.uniform() * 6.0 - 3.0;
        let truth = full_truth(&mut rng, gravity_n, theta, roll_pitch_deg.to_radians(), tilt_deg.to_radians());
        let rotations = random_rotations(&mut rng, n);
        let mut data = samples(&mut rng, &truth, &rotations, sigma_f, sigma_t);
        // Contacts: 3–30 N at a point up to 15 cm from the sensor, on ≤ 20 % of the samples.
        let n_out = (n * outlier_percent / 100).max(1);
        let mut corrupted: Vec<usize> = Vec::new();
        while corrupted.len() < n_out {
            let i = (rng.next_u64() % n as u64) as usize;
            if !corrupted.contains(&i) {
                corrupted.push(i);
            }
        }
        corrupted.sort_unstable();
        for &i in &corrupted {
            let force = rng.unit() * (3.0 + 27.0 * rng.uniform());
            let at = rng.normal3(0.08);
            let w = &mut data[i].wrench_raw_in_sensor;
            w.force += force;
            w.torque += at.cross(&force);
        }
        let options = FitOptions { model: Model::Full, ..FitOptions::default() };
        let report = fit(&data, &options).expect("fits");
        for i in &corrupted {
            prop_assert!(report.outliers.contains(i), "contact sample {i} not flagged: {:?}", report.outliers);
        }
        // The family-wise false-alarm rate is 1 %, so more than two clean samples flagged is
        // a defect, not chance.
        let false_alarms = report.outliers.iter().filter(|i| !corrupted.contains(i)).count();
        prop_assert!(false_alarms <= 2, "{false_alarms} clean samples flagged: {:?}", report.outliers);
        prop_assert_eq!(report.samples_used, n - report.outliers.len());
        check_all(&report, &truth);
    }
}

/// Auto keeps the paper's model on paper data and picks the full one when the base is tilted
/// or the sensor rolled by 2°: then G sin 2° ≈ 0.035 G per sample stands far above σ_F.
#[test]
fn auto_chooses_by_the_residuals() {
    let plan = plan_poses(24).expect("plan");
    let rotations: Vec<_> = plan
        .flange_rotation_vectors_in_base
        .iter()
        .map(|rv| UnitQuaternion::from_scaled_axis(*rv))
        .collect();
    let options = FitOptions::default();
    assert_eq!(options.model, Model::Auto);
    let mut paper_kept = 0;
    for seed in 0..10 {
        let mut rng = Rng(seed);
        let truth = Calibration::paper(
            Wrench::new(rng.normal3(2.0), rng.normal3(0.2)),
            15.0,
            rng.normal3(0.05),
            0.7,
        )
        .expect("valid");
        let report = fit(
            &samples(&mut rng, &truth, &rotations, 0.05, 0.003),
            &options,
        )
        .expect("fits");
        assert!(
            report
                .model_reason
                .starts_with(report.calibration.model().name()),
            "{}",
            report.model_reason
        );
        if report.calibration.model() == ModelKind::Paper {
            paper_kept += 1;
        }
        for (roll, tilt) in [(2.0_f64, 0.0_f64), (0.0, 2.0)] {
            let truth = full_truth(&mut rng, 15.0, 0.7, roll.to_radians(), tilt.to_radians());
            let report = fit(
                &samples(&mut rng, &truth, &rotations, 0.05, 0.003),
                &options,
            )
            .expect("fits");
            assert_eq!(
                report.calibration.model(),
                ModelKind::Full,
                "{}",
                report.model_reason
            );
            assert!(
                report.model_reason.starts_with("full"),
                "{}",
                report.model_reason
            );
        }
    }
    // Under the paper's model the F-test rejects with probability α = 0.001 per data set.
    assert!(
        paper_kept >= 9,
        "paper model kept on only {paper_kept} of 10 paper data sets"
    );
}

/// A plan's poses are well-conditioned for the full model (κ below the rule-of-thumb 100).
#[test]
fn planned_poses_are_well_conditioned() {
    for n in [6, 12, 24, 50] {
        let plan = plan_poses(n).expect("plan");
        assert_eq!(plan.flange_rotation_vectors_in_base.len(), n);
        assert!(
            plan.condition_number < peghole_ft_calib::POOR_CONDITION_NUMBER,
            "n = {n}: κ = {}",
            plan.condition_number
        );
    }
    assert!(plan_poses(3).is_err());
}
