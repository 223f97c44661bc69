//! The tool's weight in the dynamics: in a horizontal bore the contact carries the weight
//! across the axis, and the gravity-compensated sensor reading shows it (issue 22, item 4).
//!
//! The hole is taught as on a real cell, with the tip sagged under the tool's weight
//! (`SimConfig::teach_sag_in_base`): the true axis lies m·|g|/k below the taught one. The flange
//! first carries the tool in along the taught axis, so the sagged peg enters centred and floats:
//! the wrist carries the weight, the bore nothing, and the compensated reading is zero within
//! the averaged sensor noise. At depth the flange is lowered by the sag onto the true axis, as an
//! arm holding the peg on the hole's axis (a hole taught with a rigid jig) would hold it. The
//! bore then supports the peg: the wrist spring keeps only what the radial clearance lets it
//! sag, k·(c_r + penetration + the flange's miss of the axis + the tilted rim's (d/2)·sin θ), and
//! the contact takes the rest of m·|g|. Compensated with the true calibration (bias, mass,
//! centroid), the reading at rest is that contact load: m·|g| upward within that k·(…) plus
//! five standard deviations of the averaged sensor noise.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// Readings averaged at rest.
const SAMPLES: usize = 400;

/// The compensated force (reading − bias − weight) averaged over [`SAMPLES`] steps at rest, in
/// base, and the deepest penetration over them.
fn compensated_at_rest(sim: &mut Sim, weight: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let truth = sim.truth();
    let mut sum = Vector3::zeros();
    let mut deepest: f64 = 0.0;
    for _ in 0..SAMPLES {
        let obs = sim.step(&Twist::zero());
        let base_from_sensor = obs.base_from_flange * sim.flange_from_sensor();
        let weight_in_sensor = base_from_sensor.rotation.inverse() * weight;
        let f = obs.wrench_raw_in_sensor.force - truth.bias.force - weight_in_sensor;
        sum += base_from_sensor.rotation * f;
        deepest = deepest.max(sim.diagnostics().penetration_m);
    }
    (sum / SAMPLES as f64, deepest)
}

#[test]
fn horizontal_bore_carries_the_weight_and_the_compensated_wrench_shows_it() {
    let mut config = SimConfig {
        // The bore axis (hole z) along base +x: horizontal, gravity across it.
        hole_in_base: Isometry3::from_parts(
            Translation3::new(0.45, 0.0, 0.05),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0)),
        ),
        ..SimConfig::default()
    };
    config.initial.lateral_error_in_base_m = [0.0, 0.0];
    config.initial.tilt_rad = 0.0;
    config.initial.teach_error_in_hole_m = [0.0; 3];
    config.initial.teach_error_rotation_vector_rad = [0.0; 3];
    config.initial.tip_height_m = 0.002;
    let mut sim = Sim::new(&config, 7).expect("the horizontal cell builds");
    let dt = sim.dt_s();
    let weight = sim.truth().gravity_in_base * config.tool.mass_kg;
    let k = config.wrist.linear_stiffness_n_per_m[2];
    let sag = config.teach_sag_in_base();
    // Isotropic wrist: the sag is along gravity, m·|g|/k (1.9 mm).
    assert!((sag - weight / k).norm() < 1e-12, "sag {sag:?}");
    let taught_to_true =
        sim.base_from_hole().translation.vector - sim.base_from_taught_hole().translation.vector;
    assert!((taught_to_true - sag).norm() < 1e-12);

    let start = sim.base_from_flange();
    let speed = 0.005;
    let steps = |s: f64| (s / dt).round() as usize;
    let run = |sim: &mut Sim, twist: Twist, s: f64| {
        for _ in 0..steps(s) {
            sim.step(&twist);
        }
    };
    let axis = sim.base_from_hole().rotation * Vector3::z();
    let across = |v: Vector3<f64>| v - axis * v.dot(&axis);
    let noise_tol = 5.0 * config.sensor.noise_force_std_n / (SAMPLES as f64).sqrt();

    // 2 mm to the entry and 15 mm in along the taught axis, then settle (ζ ≈ 0.5, ~11 Hz).
    run(
        &mut sim,
        Twist::new(axis * speed, Vector3::zeros()),
        0.017 / speed,
    );
    run(&mut sim, Twist::zero(), 1.0);
    let d = sim.diagnostics();
    assert!(d.inserted_depth_m > 0.012, "depth {} m", d.inserted_depth_m);
    let (floating, _) = compensated_at_rest(&mut sim, &weight);
    let d = sim.diagnostics();
    println!(
        "floating: {} contacts, contact {:?} N, compensated {floating:?} N (noise tolerance \
         {noise_tol:.4} N)",
        d.contact_count,
        across(d.contact_wrench_on_tool_at_tip_in_base.force)
    );
    assert_eq!(
        d.contact_count, 0,
        "the peg taught with its sag floats in the bore"
    );
    assert!(
        across(floating).norm() < noise_tol,
        "floating, the compensated reading is {floating:?} N"
    );

    // Lower by the sag onto the true axis and let the wrist settle.
    run(
        &mut sim,
        Twist::new(sag.normalize() * 0.002, Vector3::zeros()),
        sag.norm() / 0.002,
    );
    run(&mut sim, Twist::zero(), 1.0);
    let (resting, deepest) = compensated_at_rest(&mut sim, &weight);

    let d = sim.diagnostics();
    let radial_clearance = 0.5 * (config.geometry.hole_diameter_m - config.geometry.peg_diameter_m);
    // Where the flange ended across the axis, from the true axis (the speedl lag and ramp make
    // the lowering land within a few µm of the sag, not on it).
    let flange_off =
        across(sim.base_from_flange().translation.vector - (start.translation.vector + sag));
    // A peg tilted θ in the bore rests on its end-face rim, which sits (d/2)·sin θ off the tip
    // centre (the compliance centre) across the axis.
    let rim_m = 0.5 * config.geometry.peg_diameter_m * d.tilt_rad.sin();
    let physics_tol = k * (radial_clearance + deepest + flange_off.norm() + rim_m);
    let expected = -weight;
    let contact = across(d.contact_wrench_on_tool_at_tip_in_base.force);
    let reading = across(resting);
    println!(
        "m·|g| {:.3} N; contact across the axis {contact:?} N; compensated {reading:?} N; \
         tolerance {physics_tol:.3} N (k·(c_r + δ + flange {:.1} µm + rim {:.1} µm)) + \
         {noise_tol:.4} N (noise)",
        weight.norm(),
        flange_off.norm() * 1e6,
        rim_m * 1e6
    );
    // The tolerance is a small part of the load: the test tells a carried weight from none.
    assert!(
        physics_tol < 0.1 * weight.norm(),
        "tolerance {physics_tol} N"
    );
    assert!(
        (contact - expected).norm() < physics_tol,
        "the contact carries {contact:?} N, not the weight {expected:?} N"
    );
    assert!(
        (reading - expected).norm() < physics_tol + noise_tol,
        "the compensated reading {reading:?} N does not show the weight {expected:?} N"
    );
}
