//! The data sets on which the fit is compared with its recorded reference
//! (`tests/data/reference_c89aed5.json`, see `tests/equivalence.rs`): the real Axia80 samples
//! and synthetic sets that exercise every model, the robust pass and a tilted base.

use super::{Rng, full_truth, samples};
use nalgebra::{UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, FitOptions, Model, Sample, Wrench};

/// Reads one of the Axia80 fixtures (trusted test data: a plain split is enough).
pub fn axia80(name: &str) -> Vec<Sample> {
    let path = format!(
        "{}/../../tests/data/ftcal-axia80/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect("column");
    let idx = [
        "tcp_rx", "tcp_ry", "tcp_rz", "fx", "fy", "fz", "tx", "ty", "tz",
    ]
    .map(col);
    lines
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<f64> = l
                .split(',')
                .map(|v| v.trim().parse().expect("number"))
                .collect();
            let v = idx.map(|i| f[i]);
            Sample {
                base_from_flange_rotation: UnitQuaternion::from_scaled_axis(Vector3::new(
                    v[0], v[1], v[2],
                )),
                wrench_raw_in_sensor: Wrench::from_array([v[3], v[4], v[5], v[6], v[7], v[8]]),
            }
        })
        .collect()
}

/// `(name, samples)` for every compared data set.
pub fn all() -> Vec<(&'static str, Vec<Sample>)> {
    let mut out = vec![
        ("axia80-100", axia80("samples-100.csv")),
        ("axia80-7", axia80("samples-7.csv")),
    ];
    // Level base, θ only: the paper's own model, 0.05 N / 0.003 N·m noise.
    let mut rng = Rng(11);
    let paper = Calibration::paper(
        Wrench::from_array([1.5, -0.7, 3.0, 0.05, -0.02, 0.01]),
        12.0,
        Vector3::new(0.003, -0.002, 0.05),
        0.6,
    )
    .expect("valid truth");
    let rotations: Vec<UnitQuaternion<f64>> = (0..300).map(|_| rng.rotation()).collect();
    out.push((
        "synthetic-paper-300",
        samples(&mut rng, &paper, &rotations, 0.05, 0.003),
    ));
    // Tilted base (1°), rolled sensor (2°), 10 % contacts (a 10 N push), 3000 samples.
    let mut rng = Rng(12);
    let full = full_truth(&mut rng, 15.0, 0.4, 2f64.to_radians(), 1f64.to_radians());
    let rotations: Vec<UnitQuaternion<f64>> = (0..3000).map(|_| rng.rotation()).collect();
    let mut s = samples(&mut rng, &full, &rotations, 0.05, 0.003);
    for w in s.iter_mut().skip(3).step_by(10) {
        w.wrench_raw_in_sensor.force += rng.unit() * 10.0;
    }
    out.push(("synthetic-full-contacts-3000", s));
    // Tool down, tilted at most 12° and turned ±90° about its axis: a narrow spread of
    // gravity directions, so a poorly conditioned fit (κ in the tens to hundreds).
    let mut rng = Rng(14);
    let full = full_truth(&mut rng, 20.0, 0.3, 1f64.to_radians(), 0.5f64.to_radians());
    let rotations: Vec<UnitQuaternion<f64>> = (0..400)
        .map(|_| {
            let tilt_axis = rng.uniform() * std::f64::consts::TAU;
            let tilt = 12f64.to_radians() * rng.uniform().sqrt();
            let yaw = (rng.uniform() - 0.5) * std::f64::consts::PI;
            UnitQuaternion::from_scaled_axis(
                Vector3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0) * tilt,
            ) * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        })
        .collect();
    out.push((
        "synthetic-narrow-400",
        samples(&mut rng, &full, &rotations, 0.05, 0.003),
    ));
    // Exact data (no noise): residuals at rounding level, the variance floors in play.
    let mut rng = Rng(13);
    let full = full_truth(&mut rng, 9.0, -1.2, 1f64.to_radians(), 0.5f64.to_radians());
    let rotations: Vec<UnitQuaternion<f64>> = (0..50).map(|_| rng.rotation()).collect();
    out.push((
        "synthetic-full-exact-50",
        samples(&mut rng, &full, &rotations, 0.0, 0.0),
    ));
    out
}

/// `(name, options)` for every compared option set: each model, robust or not.
pub fn option_sets() -> Vec<(&'static str, FitOptions)> {
    let mut out = Vec::new();
    for (model_name, model) in [
        ("paper", Model::Paper),
        ("full", Model::Full),
        ("auto", Model::Auto),
    ] {
        for (robust_name, robust) in [("robust", true), ("plain", false)] {
            let name: &'static str = Box::leak(format!("{model_name}-{robust_name}").into());
            out.push((
                name,
                FitOptions {
                    model,
                    robust,
                    ..FitOptions::default()
                },
            ));
        }
    }
    out
}
