//! The tool's weight in the dynamics: in a horizontal bore the contact carries the weight
//! across the axis, and the gravity-compensated sensor reading shows it (issue 22, item 4).
//!
//! The flange first carries the tool in along the bore axis raised by the weight's sag
//! (m·|g|/k), so the peg enters centred and floating; at depth it is lowered onto the taught
//! axis, as a position-held arm would hold it. The bore then supports the peg: the wrist spring
//! keeps only what the radial clearance lets it sag, k·(c_r + penetration + the flange's miss
//! of the axis + the tilted rim's (d/2)·sin θ), and the contact takes the rest of m·|g|. Compensated with the true
//! calibration (bias, mass, centroid), the reading at rest is that contact load: m·|g| upward
//! within that k·(…) plus five standard deviations of the averaged sensor noise.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// Readings averaged at rest.
const SAMPLES: usize = 400;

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
    let truth = sim.truth();
    let dt = sim.dt_s();
    let mass = config.tool.mass_kg;
    let weight = truth.gravity_in_base * mass;
    let k = config.wrist.linear_stiffness_n_per_m[2];
    let sag_m = weight.norm() / k;

    // Raise the flange by the sag so the peg enters centred.
    let start = sim.base_from_flange();
    let raised = Isometry3::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(0.0, 0.0, sag_m)),
        start.rotation,
    );
    sim.set_flange_pose(&raised)
        .expect("the raised start is clear");
    let speed = 0.005;
    let steps = |s: f64| (s / dt).round() as usize;
    let run = |sim: &mut Sim, twist: Twist, s: f64| {
        for _ in 0..steps(s) {
            sim.step(&twist);
        }
    };
    // 2 mm to the entry and 15 mm in.
    run(
        &mut sim,
        Twist::new(Vector3::new(speed, 0.0, 0.0), Vector3::zeros()),
        0.017 / speed,
    );
    let d = sim.diagnostics();
    assert!(d.inserted_depth_m > 0.012, "depth {} m", d.inserted_depth_m);
    // Lower onto the taught axis, then hold still and let the wrist settle (ζ ≈ 0.5, ~11 Hz).
    run(
        &mut sim,
        Twist::new(Vector3::new(0.0, 0.0, -0.002), Vector3::zeros()),
        sag_m / 0.002,
    );
    run(&mut sim, Twist::zero(), 1.0);

    let mut compensated_in_base = Vector3::zeros();
    let mut deepest: f64 = 0.0;
    for _ in 0..SAMPLES {
        let obs = sim.step(&Twist::zero());
        let base_from_sensor = obs.base_from_flange * sim.flange_from_sensor();
        let weight_in_sensor = base_from_sensor.rotation.inverse() * weight;
        let f = obs.wrench_raw_in_sensor.force - truth.bias.force - weight_in_sensor;
        compensated_in_base += base_from_sensor.rotation * f;
        deepest = deepest.max(sim.diagnostics().penetration_m);
    }
    compensated_in_base /= SAMPLES as f64;

    let d = sim.diagnostics();
    let axis = sim.base_from_hole().rotation * Vector3::z();
    let across = |v: Vector3<f64>| v - axis * v.dot(&axis);
    let radial_clearance = 0.5 * (config.geometry.hole_diameter_m - config.geometry.peg_diameter_m);
    // Where the flange ended across the axis, from the taught axis (the speedl lag and ramp
    // make the lowering land within a few µm of the sag, not on it).
    let flange_off = across(sim.base_from_flange().translation.vector - start.translation.vector);
    // A peg tilted θ in the bore rests on its end-face rim, which sits (d/2)·sin θ off the tip
    // centre (the compliance centre) across the axis.
    let rim_m = 0.5 * config.geometry.peg_diameter_m * d.tilt_rad.sin();
    let physics_tol = k * (radial_clearance + deepest + flange_off.norm() + rim_m);
    let noise_tol = 5.0 * config.sensor.noise_force_std_n / (SAMPLES as f64).sqrt();
    let expected = -weight;
    let contact = across(d.contact_wrench_on_tool_at_tip_in_base.force);
    let reading = across(compensated_in_base);
    println!(
        "m·|g| {:.3} N; contact across the axis {contact:?} N; compensated {reading:?} N; \
         tolerance {physics_tol:.3} N (k·(c_r + δ + flange {:.1} µm + rim {:.1} µm)) + \
         {noise_tol:.4} N (noise)",
        weight.norm(),
        flange_off.norm() * 1e6,
        rim_m * 1e6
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
