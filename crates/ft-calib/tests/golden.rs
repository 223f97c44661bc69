//! A hand-computable case: six poses putting gravity along ±x, ±y, ±z of the sensor.
//!
//! Truth: G = 10 N, p = (0, 0, 0.1) m, θ = 0, F0 = (1, 2, 3) N, M0 = (0.1, 0.2, 0.3) N·m.
//! With R_SW = I, `g_S = R_BWᵀ (0, 0, −10)`; the rotation vectors below give
//! g_S = +10 x, +10 y, −10 x, −10 y, +10 z, −10 z. Readings by hand, `F = F0 + g_S`,
//! `M = M0 + p × g_S` with `p × (10, 0, 0) = (0, 1, 0)` and `p × (0, 10, 0) = (−1, 0, 0)`.
//! The same rows are `tests/data/calib-golden-6.csv` for the CLI test.

use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{FitOptions, Model, ModelKind, Sample, Wrench, fit};
use std::f64::consts::{FRAC_PI_2, PI};

fn golden() -> Vec<Sample> {
    let rows: [([f64; 3], [f64; 6]); 6] = [
        ([0.0, FRAC_PI_2, 0.0], [11.0, 2.0, 3.0, 0.1, 1.2, 0.3]),
        ([-FRAC_PI_2, 0.0, 0.0], [1.0, 12.0, 3.0, -0.9, 0.2, 0.3]),
        ([0.0, -FRAC_PI_2, 0.0], [-9.0, 2.0, 3.0, 0.1, -0.8, 0.3]),
        ([FRAC_PI_2, 0.0, 0.0], [1.0, -8.0, 3.0, 1.1, 0.2, 0.3]),
        ([PI, 0.0, 0.0], [1.0, 2.0, 13.0, 0.1, 0.2, 0.3]),
        ([0.0, 0.0, 0.0], [1.0, 2.0, -7.0, 0.1, 0.2, 0.3]),
    ];
    rows.iter()
        .map(|(rv, w)| Sample {
            base_from_flange_rotation: UnitQuaternion::from_scaled_axis(Vector3::from(*rv)),
            wrench_raw_in_sensor: Wrench::from_array(*w),
        })
        .collect()
}

#[test]
fn golden_six_poses_recover_the_hand_computed_parameters() {
    for model in [Model::Paper, Model::Full, Model::Auto] {
        let options = FitOptions {
            model,
            ..FitOptions::default()
        };
        let report = fit(&golden(), &options).expect("fits");
        let c = &report.calibration;
        let tol = 1e-9;
        assert!(
            (c.gravity_n() - 10.0).abs() < tol,
            "{model:?}: G = {}",
            c.gravity_n()
        );
        assert!((c.mass_kg() - 10.0 / 9.80665).abs() < tol);
        assert!((c.centroid_in_sensor_m() - Vector3::new(0.0, 0.0, 0.1)).norm() < tol);
        assert!((c.bias_in_sensor().force - Vector3::new(1.0, 2.0, 3.0)).norm() < tol);
        assert!((c.bias_in_sensor().torque - Vector3::new(0.1, 0.2, 0.3)).norm() < tol);
        assert!(c.mounting_angle_rad().abs() < tol);
        assert!(c.sensor_from_wrist().angle() < tol);
        assert!(c.gravity_dir_in_base().dot(&-Vector3::z()) > 1.0 - tol);
        assert!(report.residual_rms_force_n < tol && report.residual_rms_torque_nm < tol);
        assert!(
            report.outliers.is_empty(),
            "{model:?}: {:?}",
            report.outliers
        );
        assert_eq!(report.samples_used, 6);
        // Exact data: the full model has nothing to add.
        if model == Model::Auto {
            assert_eq!(c.model(), ModelKind::Paper, "{}", report.model_reason);
        }
        // Six axis-aligned poses: eq. (15)'s columns are orthogonal up to the bias coupling.
        assert!(
            report.condition_number < 10.0,
            "κ = {}",
            report.condition_number
        );
    }
}

#[test]
fn golden_paper_gravity_estimates_agree() {
    let options = FitOptions {
        model: Model::Paper,
        ..FitOptions::default()
    };
    let report = fit(&golden(), &options).expect("fits");
    let g = report.paper_gravity.expect("paper model reports both G");
    assert!((g.from_z_column_n - 10.0).abs() < 1e-9);
    assert!((g.from_xy_columns_n - 10.0).abs() < 1e-9);
}
