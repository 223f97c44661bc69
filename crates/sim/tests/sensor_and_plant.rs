//! The sensor reads what ARCHITECTURE.md says it reads, and the plant honours the API
//! (teleports for calibration, commands, nominal frames).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_sim::{Sim, SimConfig, SimError};
use peghole_spatial::Twist;
use peghole_spatial::Wrench;

/// Mean of `n` static readings at the current pose.
fn mean_reading(sim: &mut Sim, n: usize) -> Wrench {
    let mut sum = Wrench::zero();
    for _ in 0..n {
        sum = sum + sim.step(&Twist::zero()).wrench_raw_in_sensor;
    }
    Wrench::new(sum.force / n as f64, sum.torque / n as f64)
}

#[test]
fn static_reading_is_weight_plus_bias_in_the_sensor_frame() {
    let config = SimConfig::default();
    let mut sim = Sim::new(&config, 3).unwrap();
    let truth = sim.truth();
    let above_hole = sim.base_from_flange() * Isometry3::translation(0.0, 0.0, -0.05);
    let n = 400;
    // Noise of the mean: σ/√n per axis; allow 5 of those.
    let force_tol = 5.0 * config.sensor.noise_force_std_n / (n as f64).sqrt();
    let torque_tol = 5.0 * config.sensor.noise_torque_std_n_m / (n as f64).sqrt();
    for (rx, ry) in [(0.0, 0.0), (1.2, 0.0), (0.0, -2.0), (2.6, 0.7)] {
        let pose = Isometry3::from_parts(
            Translation3::from(above_hole.translation.vector + Vector3::new(0.0, 0.0, 0.1)),
            UnitQuaternion::from_euler_angles(rx, ry, 0.4),
        );
        sim.set_flange_pose(&pose).unwrap();
        let reading = mean_reading(&mut sim, n);
        // eqs. 10–12, paper: g_S = R_SW · R_BWᵀ · g_B, torque = p × g_S.
        let sensor_from_base = (pose * sim.flange_from_sensor()).inverse();
        let g_s = sensor_from_base.rotation * (truth.gravity_in_base * truth.mass_kg);
        let expected_f = g_s + truth.bias.force;
        let expected_t = truth.centroid_in_sensor.cross(&g_s) + truth.bias.torque;
        assert!(
            (reading.force - expected_f).amax() < force_tol,
            "pose ({rx}, {ry}): force {:?} vs {:?}",
            reading.force,
            expected_f
        );
        assert!(
            (reading.torque - expected_t).amax() < torque_tol,
            "pose ({rx}, {ry}): torque {:?} vs {:?}",
            reading.torque,
            expected_t
        );
    }
}

#[test]
fn truth_matches_the_configured_mounting() {
    let config = SimConfig::default();
    let sim = Sim::new(&config, 0).unwrap();
    let truth = sim.truth();
    assert!((truth.theta_rad - config.sensor.theta_rad).abs() < 1e-12);
    // R_SW = Rz(θ)ᵀ (paper eq. 9).
    let r_sw =
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), config.sensor.theta_rad).inverse();
    assert!(truth.sensor_from_flange.rotation.angle_to(&r_sw) < 1e-12);
    assert_eq!(truth.mass_kg, config.tool.mass_kg);
}

#[test]
fn teleport_into_the_block_is_refused() {
    let mut sim = Sim::new(&SimConfig::default(), 0).unwrap();
    // Tip 2 mm below the top face, 5 mm off axis: inside the chamfer ring and top face.
    let hole = sim.base_from_hole();
    let tip = hole * Isometry3::translation(0.005, 0.0, 0.002);
    let flange = tip * sim.flange_from_tip().inverse();
    assert!(matches!(
        sim.set_flange_pose(&flange),
        Err(SimError::PoseInCollision { .. })
    ));
    let bad = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        sim.set_flange_pose(&bad),
        Err(SimError::NonFinitePose { .. })
    ));
}

#[test]
fn flange_follows_speedl_with_delay_and_lag() {
    let config = SimConfig::default();
    let mut sim = Sim::new(&config, 0).unwrap();
    let start = sim.base_from_flange().translation.vector;
    let cmd = Twist::new(Vector3::new(0.01, 0.0, 0.0), Vector3::zeros());
    let delay_steps = (config.robot.delay_s / sim.dt_s()).round() as usize;
    for _ in 0..delay_steps {
        assert_eq!(sim.step(&cmd).twist_flange_in_base.linear.x, 0.0);
    }
    let mut last = sim.step(&cmd);
    for _ in 0..200 {
        last = sim.step(&cmd);
    }
    // After 25 lag time constants the velocity is the command.
    assert!((last.twist_flange_in_base.linear.x - 0.01).abs() < 1e-9);
    assert!(last.base_from_flange.translation.vector.x > start.x + 0.0015);
}

#[test]
fn non_finite_command_stops_the_robot() {
    let mut sim = Sim::new(&SimConfig::default(), 0).unwrap();
    let o = sim.step(&Twist::new(
        Vector3::new(f64::NAN, 0.0, 0.0),
        Vector3::zeros(),
    ));
    assert!(
        o.base_from_flange
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())
    );
    assert_eq!(sim.diagnostics().rejected_commands, 1);
}

#[test]
fn nominal_frames_place_the_tip_above_the_hole() {
    let config = SimConfig::default();
    let sim = Sim::new(&config, 0).unwrap();
    let d = sim.diagnostics();
    // The tool starts at rest on the wrist spring: its weight sags it m·|g|/k along gravity,
    // here the hole axis, without turning it (0.98·9.81/5e3 = 1.9 mm).
    let sag_m = config.tool.mass_kg * 9.81 / config.wrist.linear_stiffness_n_per_m[2];
    assert!(sag_m > 1e-3, "the built-in tool sags {sag_m} m");
    let tip = sim.base_from_flange() * sim.flange_from_tip();
    let sag = tip.translation.vector - d.base_from_tip.translation.vector;
    assert!(
        (sag - Vector3::new(0.0, 0.0, sag_m)).norm() < 1e-12,
        "sag {sag:?}"
    );
    assert!((d.tilt_rad - config.initial.tilt_rad).abs() < 1e-12);
    // The hole was taught with the tip sagged the same way, so the true entry lies the sag
    // below the taught one and the real tip starts `tip_height_m` above it, as on a real cell.
    let taught_to_true =
        sim.base_from_hole().translation.vector - sim.base_from_taught_hole().translation.vector;
    assert!(
        (taught_to_true - Vector3::new(0.0, 0.0, -sag_m)).norm() < 1e-12,
        "{taught_to_true:?}"
    );
    assert!((d.inserted_depth_m + config.initial.tip_height_m).abs() < 1e-12);
}
