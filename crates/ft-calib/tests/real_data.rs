//! Real samples: an ATI Axia80 with a gripper (tests/data/ftcal-axia80/README.md).
//!
//! Known about this data: the paper's model leaves about 0.63 N RMS force residual; the sensor
//! is noisy and drifts, so held-out residuals are the honest figure.

use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, FitOptions, Model, Sample, Wrench, cross_validate, fit};

/// Reads the fixture CSV (trusted test data: a plain split is enough here; the CLI's reader
/// is the one that validates user input).
fn load(name: &str) -> Vec<Sample> {
    let path = format!(
        "{}/../../tests/data/ftcal-axia80/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect("column");
    let idx: Vec<usize> = [
        "tcp_rx", "tcp_ry", "tcp_rz", "fx", "fy", "fz", "tx", "ty", "tz",
    ]
    .map(col)
    .to_vec();
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .map(|v| v.trim().parse().expect("number"))
                .collect();
            let v: Vec<f64> = idx.iter().map(|&i| f[i]).collect();
            Sample {
                base_from_flange_rotation: UnitQuaternion::from_scaled_axis(Vector3::new(
                    v[0], v[1], v[2],
                )),
                wrench_raw_in_sensor: Wrench::from_array([v[3], v[4], v[5], v[6], v[7], v[8]]),
            }
        })
        .collect()
}

fn options(model: Model, robust: bool) -> FitOptions {
    FitOptions {
        model,
        robust,
        ..FitOptions::default()
    }
}

#[test]
fn paper_fit_matches_the_known_residual() {
    let data = load("samples-100.csv");
    assert_eq!(data.len(), 100);
    let paper = fit(&data, &options(Model::Paper, false)).expect("fits");
    // The paper's calibration exactly as printed: θ from atan2, G = u[2] and F0 from eq. (17).
    let g = paper.paper_gravity.expect("paper estimates");
    let as_printed = Calibration::paper(
        Wrench::new(
            g.bias_force_eq17_n.into(),
            paper.calibration.bias_in_sensor().torque,
        ),
        g.from_z_column_n,
        *paper.calibration.centroid_in_sensor_m(),
        paper.calibration.mounting_angle_rad(),
    )
    .expect("valid");
    let rms = |c: &Calibration| {
        let s: f64 = data
            .iter()
            .map(|s| {
                c.compensate(&s.wrench_raw_in_sensor, &s.base_from_flange_rotation)
                    .force
                    .norm_squared()
            })
            .sum();
        (s / data.len() as f64).sqrt()
    };
    let printed = rms(&as_printed);
    eprintln!(
        "paper as printed {printed:.4} N; with the constrained G {:.4} N (G from z {:.4}, from x/y {:.4}, kept {:.4})",
        paper.residual_rms_force_n, g.from_z_column_n, g.from_xy_columns_n, g.constrained_n
    );
    // The known figure, quoted to two digits: 0.63 ± 0.005.
    assert!(
        (printed - 0.63).abs() <= 0.005,
        "paper model as printed: RMS {printed:.4} N, known ≈ 0.63 N"
    );
    // One least-squares G for all axes can only lower the in-sample residual.
    assert!(
        paper.residual_rms_force_n <= printed,
        "{} > {printed}",
        paper.residual_rms_force_n
    );
    // The two G estimates disagree on this sensor (a gain error the models cannot express);
    // the report must say so.
    assert!(
        paper
            .warnings
            .iter()
            .any(|w| w.contains("two G estimates disagree")),
        "{:?}",
        paper.warnings
    );
}

#[test]
fn full_and_robust_fits_are_no_worse_held_out() {
    let data = load("samples-100.csv");
    let folds = 10;
    let robust = fit(&data, &options(Model::Auto, true)).expect("fits");
    eprintln!(
        "robust auto fit: {} model, outliers {:?}, in-sample force RMS {:.4} N ({})",
        robust.calibration.model().name(),
        robust.outliers,
        robust.residual_rms_force_n,
        robust.model_reason
    );
    // The least-median start latches onto the 62 tool-up samples (rows 38–99) and would
    // reject the 38 tool-down ones (rows 0–37), whose Fz sits ~1 N off that fit: a systematic
    // misfit (z gain or hysteresis), not contacts. More than 25 % flagged, so nothing is
    // excluded and the report says why.
    assert!(robust.outliers.is_empty(), "{:?}", robust.outliers);
    assert!(
        robust.warnings.iter().any(|w| w.contains("systematic")),
        "{:?}",
        robust.warnings
    );
    let cv = |model, robust_fit, not_scored: &[usize]| {
        cross_validate(&data, &options(model, robust_fit), folds, not_scored).expect("cv")
    };
    let paper = cv(Model::Paper, false, &[]);
    let full = cv(Model::Full, false, &[]);
    eprintln!(
        "held-out RMS, all 100: paper {:.4} N / {:.5} N·m, full {:.4} N / {:.5} N·m",
        paper.rms_force_n, paper.rms_torque_nm, full.rms_force_n, full.rms_torque_nm
    );
    // "No worse": the full model's 4 extra force parameters may cost a held-out penalty of
    // order 4/(3·90) ≈ 1.5 % of the residual variance when they are not needed; allow that.
    let penalty = 1.0 + 4.0 / 270.0;
    assert!(
        full.rms_force_n <= paper.rms_force_n * penalty,
        "{full:?} vs {paper:?}"
    );
    let auto = cv(Model::Auto, true, &robust.outliers);
    eprintln!(
        "held-out RMS, auto robust: {:.4} N / {:.5} N·m",
        auto.rms_force_n, auto.rms_torque_nm
    );
    assert!(
        auto.rms_force_n <= paper.rms_force_n * penalty,
        "{auto:?} vs {paper:?}"
    );
}

#[test]
fn seven_pose_set_fits_with_the_paper_model() {
    let data = load("samples-7.csv");
    let r = fit(&data, &options(Model::Paper, false)).expect("fits");
    assert!(r.calibration.gravity_n() > 0.0 && r.condition_number.is_finite());
}
