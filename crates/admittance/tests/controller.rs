//! Behaviour of the admittance controller through its public API: step responses against the
//! continuous solution, rate independence, the compliance point and frames, limits and faults.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_admittance::{
    AdmittanceConfig, AdmittanceController, ConfigError, ControlFrame, ControlInput, ControlOutput,
    Fault, Gains, Limits, Setpoint, Twist,
};
use peghole_spatial::Wrench;

/// Limits that never bind, so the linear law can be compared with its closed form.
fn no_limits() -> Limits {
    Limits::new(1e9, 1e9, 1e12, 1e12, 1e9, 1e9).unwrap()
}

/// Paper gains, no filter, no limits, control point at the flange origin (no lever arm).
fn plain_config() -> AdmittanceConfig {
    AdmittanceConfig {
        limits: no_limits(),
        force_filter_time_constant_s: 0.0,
        flange_from_control: Isometry3::identity(),
        ..AdmittanceConfig::default()
    }
}

fn input(wrench: [f64; 6]) -> ControlInput {
    ControlInput {
        base_from_flange: Isometry3::identity(),
        wrench_ext_in_sensor: Wrench::from_array(wrench),
    }
}

fn run(controller: &mut AdmittanceController, input: &ControlInput, steps: usize) -> ControlOutput {
    let mut out = controller.step(input);
    for _ in 1..steps {
        out = controller.step(input);
    }
    out
}

#[test]
fn free_space_step_matches_continuous_solution() {
    // From rest with W_ext = 0 and a torque about z of 0.3 N·m: per axis
    // V(t) = u/B (1 − e^{−Bt/M}); the output of step k is the state at t = (k + 1) h.
    let h = 0.002;
    let mut c = AdmittanceController::new(plain_config(), h).unwrap();
    let inp = input([0.0, 0.0, 0.0, 0.0, 0.0, 0.3]);
    for k in 0..300 {
        let out = c.step(&inp);
        let t = (k + 1) as f64 * h;
        let vz = 10.0 / 160.0 * (1.0 - (-160.0 * t).exp());
        let wz = 0.3 / 6.0 * (1.0 - (-60.0 * t).exp());
        let v = out.twist_cmd_in_base;
        // Exact discretisation: rounding only.
        assert!(
            (v.linear.z - vz).abs() < 1e-14,
            "k={k}: {} vs {vz}",
            v.linear.z
        );
        assert!((v.angular.z - wz).abs() < 1e-14, "k={k}");
        assert_eq!(v.linear.x, 0.0);
        assert!(!out.limited && out.fault.is_none());
    }
}

#[test]
fn contact_at_desired_force_holds_still_and_overload_backs_off() {
    let h = 0.002;
    let mut c = AdmittanceController::new(plain_config(), h).unwrap();
    // The environment pushes back with 10 N along −z: W_c = F_d, so V stays 0.
    let out = run(&mut c, &input([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]), 100);
    assert!(out.twist_cmd_in_base.linear.norm() < 1e-15);
    // 30 N back: retreat at (F_d − W_c)/B = −20/160 m/s.
    let out = run(&mut c, &input([0.0, 0.0, -30.0, 0.0, 0.0, 0.0]), 1000);
    assert!((out.twist_cmd_in_base.linear.z + 20.0 / 160.0).abs() < 1e-12);
}

/// Runs a controller at period `h` for `duration` s under a sinusoidal external force and
/// returns the commanded v_z every 8 ms (the common multiple of 1, 2 and 8 ms).
fn sine_trajectory(h: f64, duration: f64) -> Vec<f64> {
    let config = AdmittanceConfig {
        limits: no_limits(),
        force_filter_time_constant_s: 0.01,
        flange_from_control: Isometry3::identity(),
        ..AdmittanceConfig::default()
    };
    let mut c = AdmittanceController::new(config, h).unwrap();
    let every = (0.008 / h).round() as usize;
    let steps = (duration / h).round() as usize;
    let mut out = Vec::new();
    for k in 0..steps {
        let t = k as f64 * h;
        let fz = -10.0 + 20.0 * (5.0 * t).sin();
        let v = c
            .step(&input([0.0, 0.0, fz, 0.0, 0.0, 0.0]))
            .twist_cmd_in_base
            .linear
            .z;
        if (k + 1) % every == 0 {
            out.push(v);
        }
    }
    out
}

#[test]
fn trajectories_at_125_500_and_1000_hz_agree_within_the_sampling() {
    // Sampling error bound: each rate sees the input held for one period and the filter one
    // period early, so |u − u_sampled| ≤ h·max|u̇| twice over; the admittance's impulse response
    // is positive with integral 1/B, so |ΔV| ≤ 2 h max|u̇| / B per rate. max|u̇| = 20 N · 5 rad/s.
    let max_du = 20.0 * 5.0;
    let bound = |h: f64| 2.0 * h * max_du / 160.0;
    let v125 = sine_trajectory(0.008, 2.0);
    let v500 = sine_trajectory(0.002, 2.0);
    let v1k = sine_trajectory(0.001, 2.0);
    assert_eq!(v125.len(), v1k.len());
    let worst = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    assert!(
        worst(&v125, &v1k) <= bound(0.008) + bound(0.001),
        "{}",
        worst(&v125, &v1k)
    );
    assert!(
        worst(&v500, &v1k) <= bound(0.002) + bound(0.001),
        "{}",
        worst(&v500, &v1k)
    );
    // And the agreement is not trivial: the signal is large compared with the bound.
    assert!(v1k.iter().fold(0.0f64, |m, v| m.max(v.abs())) > 5.0 * (bound(0.008) + bound(0.001)));
}

#[test]
fn force_filter_step_matches_continuous_first_order_lag() {
    let h = 0.001;
    let t_f = 0.01;
    let config = AdmittanceConfig {
        force_filter_time_constant_s: t_f,
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, h).unwrap();
    // Seeded with the first sample (0), then a 10 N step: y_k = 10 (1 − e^{−k h / T_F}).
    c.step(&input([0.0; 6]));
    for k in 1..100 {
        let out = c.step(&input([10.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        let expected = 10.0 * (1.0 - (-(k as f64) * h / t_f).exp());
        assert!(
            (out.wrench_ext_at_control.force.x - expected).abs() < 1e-12,
            "k={k}"
        );
    }
}

#[test]
fn filter_is_seeded_with_the_first_sample() {
    let config = AdmittanceConfig {
        force_filter_time_constant_s: 0.05,
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    let out = c.step(&input([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.wrench_ext_at_control.force.z, -10.0);
}

#[test]
fn lateral_force_at_the_tip_translates_and_tip_torque_rotates_about_the_tip() {
    let tip = Isometry3::translation(0.0, 0.0, 0.2);
    let config = AdmittanceConfig {
        flange_from_control: tip,
        setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
        ..plain_config()
    };
    // A 5 N lateral force at the tip, seen by a sensor at the flange origin: τ = r × F.
    let f = Vector3::new(5.0, 0.0, 0.0);
    let torque_at_sensor = Vector3::new(0.0, 0.0, 0.2).cross(&f);
    let lateral = ControlInput {
        base_from_flange: Isometry3::identity(),
        wrench_ext_in_sensor: Wrench::new(f, torque_at_sensor),
    };
    let mut c = AdmittanceController::new(config.clone(), 0.002).unwrap();
    let out = run(&mut c, &lateral, 2000);
    assert!(out.wrench_ext_at_control.torque.norm() < 1e-15);
    assert!(out.twist_cmd_in_base.angular.norm() < 1e-15);
    assert!((out.twist_cmd_in_base.linear.x - 5.0 / 160.0).abs() < 1e-12);

    // The same reading with the compliance at the sensor: the lever arm turns it into a torque
    // and the peg would tilt (the jamming case of the compliance-centre criterion).
    let at_sensor = AdmittanceConfig {
        flange_from_control: Isometry3::identity(),
        ..config.clone()
    };
    let mut c = AdmittanceController::new(at_sensor, 0.002).unwrap();
    let out = run(&mut c, &lateral, 2000);
    assert!((out.twist_cmd_in_base.angular.y - 1.0 / 6.0).abs() < 1e-12);

    // A pure torque at the tip (flange tilted 30°): rotation about the tip, so the tip is still
    // and the flange origin moves by −ω × r.
    let tilted = Isometry3::from_parts(
        Translation3::new(0.4, 0.1, 0.3),
        UnitQuaternion::from_euler_angles(0.5, 0.0, 0.2),
    );
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    let torque = ControlInput {
        base_from_flange: tilted,
        wrench_ext_in_sensor: Wrench::new(Vector3::zeros(), Vector3::new(0.2, 0.0, 0.0)),
    };
    let out = run(&mut c, &torque, 500);
    let cmd = out.twist_cmd_in_base;
    let r = tilted.rotation * tip.translation.vector;
    let tip_velocity = cmd.linear + cmd.angular.cross(&r);
    assert!(cmd.angular.norm() > 0.03);
    assert!(tip_velocity.norm() < 1e-15, "{tip_velocity}");
    // The angular velocity is about the tool x axis, expressed in {B}.
    let expected_axis = tilted.rotation * Vector3::x();
    assert!((cmd.angular.normalize() - expected_axis).norm() < 1e-12);
}

#[test]
fn sensor_mounting_rotation_is_undone() {
    // Sensor rotated by θ = 30° about the flange z (paper eq. 9): a force along sensor x is a
    // force along flange (cos θ, sin θ, 0).
    let theta = 30f64.to_radians();
    let config = AdmittanceConfig {
        flange_from_sensor: Isometry3::rotation(Vector3::z() * theta),
        setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    let out = run(&mut c, &input([16.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 2000);
    let v = out.twist_cmd_in_base.linear;
    assert!((v.x - 0.1 * theta.cos()).abs() < 1e-12 && (v.y - 0.1 * theta.sin()).abs() < 1e-12);
}

#[test]
fn tool_frame_pushes_along_the_peg_and_base_frame_along_the_world() {
    // Flange pointing down (180° about x), as when inserting into a hole below.
    let down = Isometry3::from_parts(
        Translation3::new(0.3, 0.0, 0.2),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let free = ControlInput {
        base_from_flange: down,
        wrench_ext_in_sensor: Wrench::zero(),
    };
    let mut tool = AdmittanceController::new(plain_config(), 0.002).unwrap();
    let v = run(&mut tool, &free, 2000).twist_cmd_in_base.linear;
    assert!(
        (v.z + 0.0625).abs() < 1e-12,
        "tool frame moves down into the hole: {v}"
    );
    let base_cfg = AdmittanceConfig {
        control_frame: ControlFrame::Base,
        ..plain_config()
    };
    let mut base = AdmittanceController::new(base_cfg, 0.002).unwrap();
    let v = run(&mut base, &free, 2000).twist_cmd_in_base.linear;
    assert!((v.z - 0.0625).abs() < 1e-12, "base frame +z is up: {v}");

    // Base frame: a sensor-frame force along flange y is along base −y when flipped about x.
    let mut base = AdmittanceController::new(
        AdmittanceConfig {
            setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
            ..base_cfg_clone()
        },
        0.002,
    )
    .unwrap();
    let push = ControlInput {
        base_from_flange: down,
        wrench_ext_in_sensor: Wrench::from_array([0.0, 16.0, 0.0, 0.0, 0.0, 0.0]),
    };
    let out = run(&mut base, &push, 2000);
    assert!((out.wrench_ext_at_control.force.y + 16.0).abs() < 1e-12);
    assert!((out.twist_cmd_in_base.linear.y + 0.1).abs() < 1e-12);
}

fn base_cfg_clone() -> AdmittanceConfig {
    AdmittanceConfig {
        control_frame: ControlFrame::Base,
        ..plain_config()
    }
}

#[test]
fn speed_limit_clips_the_norm_and_keeps_the_direction() {
    let limits = Limits::new(0.05, 0.2, 1e12, 1e12, 1e9, 1e9).unwrap();
    let config = AdmittanceConfig {
        limits,
        setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    // Unlimited this would settle at (30, 40)/160 = 0.3125 m/s and 3/6 rad/s.
    let out = run(&mut c, &input([30.0, 40.0, 0.0, 0.0, 0.0, 3.0]), 500);
    let v = out.twist_cmd_in_base;
    assert!(out.limited);
    assert!((v.linear.norm() - 0.05).abs() < 1e-12);
    assert!((v.linear.y / v.linear.x - 4.0 / 3.0).abs() < 1e-12);
    assert!((v.angular.z - 0.2).abs() < 1e-12);
}

#[test]
fn acceleration_limit_ramps_and_anti_windup_prevents_overshoot() {
    let h = 0.002;
    let a_max = 1.0;
    let limits = Limits::new(1e9, 1e9, a_max, 1e12, 1e9, 1e9).unwrap();
    let config = AdmittanceConfig {
        limits,
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, h).unwrap();
    let free = input([0.0; 6]);
    let mut prev = 0.0;
    let mut saw_limit = false;
    for _ in 0..200 {
        let out = c.step(&free);
        let vz = out.twist_cmd_in_base.linear.z;
        assert!(vz - prev <= a_max * h * (1.0 + 1e-12), "step {}", vz - prev);
        saw_limit |= out.limited;
        // Anti-windup: the state follows the clipped command, so the ramp never overshoots the
        // unlimited steady value F_d / B.
        assert!(vz <= 0.0625 * (1.0 + 1e-12), "{vz}");
        prev = vz;
    }
    assert!(saw_limit);
    // 0.0625 m/s at 1 m/s² takes 62.5 ms; by 400 ms the first-order tail has settled.
    assert!((prev - 0.0625).abs() < 1e-9, "{prev}");
}

#[test]
fn angular_acceleration_limit_is_enforced() {
    let h = 0.001;
    let limits = Limits::new(1e9, 1e9, 1e12, 2.0, 1e9, 1e9).unwrap();
    let mut c = AdmittanceController::new(
        AdmittanceConfig {
            limits,
            ..plain_config()
        },
        h,
    )
    .unwrap();
    let out = c.step(&input([0.0, 0.0, -10.0, 0.0, 1.0, 0.0]));
    assert!(out.limited);
    assert!((out.twist_cmd_in_base.angular.y - 2.0 * h).abs() < 1e-15);
}

#[test]
fn force_and_torque_aborts_latch_until_reset() {
    let limits = Limits::new(1.0, 1.0, 10.0, 10.0, 50.0, 2.0).unwrap();
    let config = AdmittanceConfig {
        limits,
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    run(&mut c, &input([0.0; 6]), 50);
    let out = c.step(&input([30.0, 0.0, -45.0, 0.0, 0.0, 0.0])); // |F| = 54 N
    assert_eq!(out.twist_cmd_in_base, Twist::zero());
    match out.fault {
        Some(Fault::ForceLimit { force_n, limit_n }) => {
            assert!((force_n - (30f64.hypot(45.0))).abs() < 1e-12);
            assert_eq!(limit_n, 50.0);
        }
        other => panic!("expected a force fault, got {other:?}"),
    }
    // Latched: a quiet reading does not restart motion.
    let out = c.step(&input([0.0; 6]));
    assert!(out.fault.is_some() && out.twist_cmd_in_base == Twist::zero());
    assert!(c.fault().is_some());
    c.reset();
    let out = c.step(&input([0.0; 6]));
    assert!(out.fault.is_none() && out.twist_cmd_in_base.linear.z > 0.0);

    let out = c.step(&input([0.0, 0.0, 0.0, 1.5, 1.5, 0.0]));
    assert!(matches!(out.fault, Some(Fault::TorqueLimit { limit_nm, .. }) if limit_nm == 2.0));
    assert!(out.fault.unwrap().to_string().contains("torque"));
}

#[test]
fn non_finite_input_latches_a_fault() {
    let mut c = AdmittanceController::new(plain_config(), 0.002).unwrap();
    let out = c.step(&input([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.fault, Some(Fault::NonFiniteInput { what: "wrench" }));
    assert_eq!(out.twist_cmd_in_base, Twist::zero());
    c.reset();
    let mut pose = Isometry3::identity();
    pose.translation.vector.x = f64::INFINITY;
    let out = c.step(&ControlInput {
        base_from_flange: pose,
        wrench_ext_in_sensor: Wrench::zero(),
    });
    assert_eq!(out.fault, Some(Fault::NonFiniteInput { what: "pose" }));
    // Still faulted on good input.
    assert!(c.step(&input([0.0; 6])).fault.is_some());
}

#[test]
fn deadband_zeroes_small_readings_and_is_continuous_outside() {
    let config = AdmittanceConfig {
        deadband: [2.0, 2.0, 2.0, 0.1, 0.1, 0.1],
        setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, 0.002).unwrap();
    let out = run(&mut c, &input([1.9, -1.9, 0.0, 0.09, 0.0, 0.0]), 500);
    assert_eq!(out.twist_cmd_in_base, Twist::zero());
    let out = run(&mut c, &input([3.6, -3.6, 0.0, 0.0, 0.0, 0.0]), 2000);
    assert!((out.twist_cmd_in_base.linear.x - 1.6 / 160.0).abs() < 1e-12);
    assert!((out.twist_cmd_in_base.linear.y + 1.6 / 160.0).abs() < 1e-12);
}

#[test]
fn setpoint_switch_is_bumpless_and_feed_forward_is_followed() {
    let h = 0.002;
    let mut c = AdmittanceController::new(plain_config(), h).unwrap();
    let free = input([0.0; 6]);
    let before = run(&mut c, &free, 10).twist_cmd_in_base.linear.z;
    // Approach phase: no force set-point, feed-forward 20 mm/s along +z.
    let approach = Setpoint::new(
        Wrench::zero(),
        Twist::from_array([0.0, 0.0, 0.02, 0.0, 0.0, 0.0]),
    )
    .unwrap();
    c.set_setpoint(approach);
    assert_eq!(c.config().setpoint, approach);
    let after = c.step(&free).twist_cmd_in_base.linear.z;
    // One step of the unforced decay from `before`: continuous, no jump to 0.02.
    let decay = (-160.0 * h).exp();
    assert!(
        (after - (0.02 + (before - 0.02) * decay)).abs() < 1e-15,
        "{before} → {after}"
    );
    let settled = run(&mut c, &free, 1000).twist_cmd_in_base.linear.z;
    assert!((settled - 0.02).abs() < 1e-12);
}

#[test]
fn stiffness_gives_a_compliant_displacement_of_f_over_k() {
    let h = 0.001;
    let k = 2000.0;
    let gains = Gains::new([1.0; 6], [160.0; 6], [k; 6]).unwrap();
    let config = AdmittanceConfig {
        gains,
        setpoint: Setpoint::new(Wrench::zero(), Twist::zero()).unwrap(),
        ..plain_config()
    };
    let mut c = AdmittanceController::new(config, h).unwrap();
    let push = input([4.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let mut displacement = 0.0;
    let mut v_max = 0.0f64;
    let mut v = 0.0;
    for _ in 0..3000 {
        v = c.step(&push).twist_cmd_in_base.linear.x;
        v_max = v_max.max(v.abs());
        displacement += v * h;
    }
    assert!(v.abs() < 1e-9, "settles: {v}");
    // The commanded velocity is the state at the end of each period, so the Riemann sum differs
    // from the exact integral by at most h × the total variation of V (rise and fall: 2 v_max).
    assert!(
        (displacement - 4.0 / k).abs() <= 2.0 * h * v_max,
        "{displacement}"
    );
}

#[test]
fn bad_period_and_config_are_rejected() {
    assert!(matches!(
        AdmittanceController::new(plain_config(), 0.0),
        Err(ConfigError::OutOfRange {
            field: "period_s",
            ..
        })
    ));
    assert!(AdmittanceController::new(plain_config(), f64::NAN).is_err());
    let mut bad = plain_config();
    bad.deadband[0] = f64::NAN;
    assert!(AdmittanceController::new(bad, 0.002).is_err());
}
