//! One test per bad input to `fit`.

mod common;

use common::Rng;
use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{CalibError, FitOptions, Model, Sample, Wrench, fit};

fn clean(n: usize) -> Vec<Sample> {
    let mut rng = Rng(7);
    (0..n)
        .map(|_| {
            let q = rng.rotation();
            let g = q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -10.0));
            Sample {
                base_from_flange_rotation: q,
                wrench_raw_in_sensor: Wrench::new(g + rng.normal3(0.01), rng.normal3(0.001)),
            }
        })
        .collect()
}

#[test]
fn too_few_samples() {
    for (model, needed) in [(Model::Paper, 3), (Model::Full, 4), (Model::Auto, 3)] {
        let options = FitOptions {
            model,
            ..FitOptions::default()
        };
        let err = fit(&clean(needed - 1), &options).unwrap_err();
        assert!(
            matches!(err, CalibError::TooFewSamples { got, needed: n, .. } if got == needed - 1 && n == needed),
            "{model:?}: {err}"
        );
    }
    assert!(matches!(
        fit(&[], &FitOptions::default()),
        Err(CalibError::TooFewSamples { got: 0, .. })
    ));
}

#[test]
fn non_finite_reading_is_named() {
    let mut data = clean(10);
    data[4].wrench_raw_in_sensor.torque.y = f64::NAN;
    let err = fit(&data, &FitOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            CalibError::NonFinite {
                index: 4,
                field: "ty",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("sample 4: ty"), "{err}");
}

#[test]
fn non_finite_rotation_is_named() {
    let mut data = clean(10);
    data[2].base_from_flange_rotation =
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::INFINITY, 0.0, 0.0, 0.0));
    let err = fit(&data, &FitOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            CalibError::NonFinite {
                index: 2,
                field: "rotation",
                ..
            }
        ),
        "{err}"
    );
}

/// All orientations within ±1° of tool-down: gravity barely moves in the sensor, so weight and
/// bias cannot be separated.
#[test]
fn orientations_within_a_few_degrees_are_degenerate() {
    let mut rng = Rng(3);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let data: Vec<Sample> = (0..20)
        .map(|_| {
            let q = UnitQuaternion::from_scaled_axis(rng.normal3(0.01)) * down;
            let g = q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -10.0));
            Sample {
                base_from_flange_rotation: q,
                wrench_raw_in_sensor: Wrench::new(g + rng.normal3(0.01), rng.normal3(0.001)),
            }
        })
        .collect();
    for model in [Model::Paper, Model::Full, Model::Auto] {
        let options = FitOptions {
            model,
            ..FitOptions::default()
        };
        let err = fit(&data, &options).unwrap_err();
        match err {
            CalibError::DegeneratePoses {
                gravity_spread_deg, ..
            } => {
                assert!(gravity_spread_deg < 5.0, "{gravity_spread_deg}")
            }
            other => panic!("{model:?}: expected DegeneratePoses, got {other}"),
        }
    }
}

/// Rotations about a single base axis: the full model's mounting roll and base tilt trade
/// off exactly (see the crate doc), so the full fit is refused while the paper's still works.
#[test]
fn single_axis_rotations_are_degenerate_for_the_full_model_only() {
    let mut rng = Rng(5);
    let data: Vec<Sample> = (0..24)
        .map(|i| {
            let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3 * i as f64);
            let g = q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -10.0));
            Sample {
                base_from_flange_rotation: q,
                wrench_raw_in_sensor: Wrench::new(g + rng.normal3(0.01), rng.normal3(0.001)),
            }
        })
        .collect();
    let full = FitOptions {
        model: Model::Full,
        ..FitOptions::default()
    };
    let err = fit(&data, &full).unwrap_err();
    assert!(
        matches!(err, CalibError::DegeneratePoses { model: "full", .. }),
        "{err}"
    );
    let auto = fit(&data, &FitOptions::default()).expect("auto falls back to the paper model");
    assert_eq!(auto.calibration.model(), peghole_ft_calib::ModelKind::Paper);
    assert!(
        auto.model_reason.contains("full model"),
        "{}",
        auto.model_reason
    );
}
