//! Wedging (Whitney 1982; docs/contact.md §11.3, acceptance test 7). Two-point contact begins at
//! ℓ₂ ≈ (D − d)/θ₀. If ℓ₂ < μd, the line joining the rim contact and the tip contact lies
//! inside both friction cones (it leans ℓ/D from the contact normals), so the two contact forces
//! can point at each other and hold the peg with nothing applied: it is wedged. The criterion
//! used here is that form of Whitney's wedging-free condition |θ₀| < c/μ:
//!
//!   wedging possible ⇔ θ₀ > (D − d)/(μd), i.e. c = (D − d)/d
//!
//! (docs/contact.md §11.3 writes c = (D − d)/D; the two differ by D/d = 1.004).
//!
//! The test drives the peg into two-point contact with a rotationally stiff support
//! (500 N·m/rad about the tip, so the contact is squeezed), pushes 0.3 s further, then moves the
//! flange onto the tool until the wrist carries nothing (< 1 % of its load). At θ₀ = 2 c/μ the
//! contact began before μd, and the peg stays squeezed in the bore: with no applied wrench the
//! contacts keep more than 40 % of their loaded penetration — internal forces hold it. At
//! θ₀ = 0.7 c/μ it began past μd, and the squeeze lets go: the penetration falls below 2 % of
//! its loaded value. While it is pushed, the peg slides in both cases, its insertion force the
//! two-point sliding force ([`common::two_point_insertion_force`]) within 10 %: a peg that
//! arrives moving keeps sliding, both outcomes being admissible to rigid-body statics once
//! ℓ < μd; the wedge shows when the push stops.

mod common;

use nalgebra::Vector3;
use peghole_sim::{Diagnostics, Sim};
use peghole_spatial::Twist;

use common::{DESCENT_M_PER_S, tip_loads, two_point_insertion_force, whitney_scene};

/// Rotational stiffness of the support about the tip, N·m/rad, and its damping, N·m·s/rad
/// (an explicit spring: √(K/I_tip) ≈ 170 rad/s, well inside the 1 ms step's limit).
const STIFF_ROTATION: (f64, f64) = (500.0, 1.5);

/// Push this long past two-point onset before unloading, s.
const PUSH_S: f64 = 0.3;

/// The unloading: the flange follows the tool at this rate, 1/s (far below the speedl loop's
/// 8 ms lag and 4 ms delay), for this long, s.
const UNLOAD_GAIN_PER_S: f64 = 5.0;
const UNLOAD_S: f64 = 3.0;

struct Outcome {
    onset_depth_m: f64,
    peg_d: f64,
    /// Mean F_z and two-point sliding force over the push, N.
    push_fz: f64,
    push_sliding_fz: f64,
    loaded: Diagnostics,
    unloaded: Diagnostics,
}

/// The load applied to the peg: the wrist's force plus the tool's weight. The simulator
/// integrates the weight and the wrist carries it, so "nothing applied" is the wrist holding
/// just the weight, not the wrist carrying nothing.
fn wrist_load(s: &Diagnostics) -> f64 {
    (s.compliance_wrench_on_tool_at_tip_in_base.force
        + s.weight_wrench_on_tool_at_tip_in_base.force)
        .norm()
}

fn run(friction: f64, ratio: f64) -> Outcome {
    let nominal = whitney_scene(friction, 0.0);
    let (d, big_d) = (
        nominal.geometry.peg_diameter_m,
        nominal.geometry.hole_diameter_m,
    );
    let limit = (big_d - d) / (friction * d);
    let mut config = whitney_scene(friction, (ratio * limit).to_degrees());
    config.wrist.angular_stiffness_n_m_per_rad = [STIFF_ROTATION.0; 3];
    config.wrist.angular_damping_n_m_s_per_rad = [STIFF_ROTATION.1; 3];
    let mut sim = Sim::new(&config, 1).expect("test scenario is valid");
    let down = Twist::new(Vector3::new(0.0, 0.0, -DESCENT_M_PER_S), Vector3::zeros());
    let steps = |s: f64| (s / config.solver.dt_s).round() as usize;

    // Descend to two-point onset: the support's moment appears once the side meets the rim.
    let mut onset = None;
    for _ in 0..steps(6.0) {
        sim.step(&down);
        let s = sim.diagnostics();
        if s.inserted_depth_m > 0.0 && tip_loads(&s).2 > 0.01 {
            onset = Some(s.inserted_depth_m);
            break;
        }
    }
    let onset_depth_m = onset.expect("two-point contact begins within 30 mm of travel");

    let (mut fz, mut sliding) = (0.0, 0.0);
    for _ in 0..steps(PUSH_S) {
        sim.step(&down);
        let s = sim.diagnostics();
        let (f, fx, m) = tip_loads(&s);
        fz += f;
        sliding +=
            two_point_insertion_force(fx, m, s.inserted_depth_m, s.tilt_rad, friction, d, big_d);
    }
    let n = steps(PUSH_S) as f64;
    let loaded = sim.diagnostics();

    // Unload: the flange follows the tool (the compliance frame's axes are the flange's) to
    // where the wrist holds only the weight: its deflection the weight's sag, W/k.
    let weight = Vector3::from(config.robot.gravity_in_base_m_per_s2) * config.tool.mass_kg;
    let stiffness = Vector3::from(config.wrist.linear_stiffness_n_per_m);
    for _ in 0..steps(UNLOAD_S) {
        let s = sim.diagnostics();
        let r = sim.base_from_flange().rotation;
        let sag = (r.inverse() * weight).component_div(&stiffness);
        let follow = Twist::new(
            r * (s.wrist_deflection_m - sag) * UNLOAD_GAIN_PER_S,
            r * s.wrist_rotation_rad * UNLOAD_GAIN_PER_S,
        );
        sim.step(&follow);
    }
    let unloaded = sim.diagnostics();
    let outcome = Outcome {
        onset_depth_m,
        peg_d: d,
        push_fz: fz / n,
        push_sliding_fz: sliding / n,
        loaded,
        unloaded,
    };
    println!(
        "μ {friction}, θ0 = {ratio} c/μ = {:.3}°: onset at ℓ {:.2} mm (μd {:.1} mm); pushed: F_z \
         {:.2} N vs two-point sliding {:.2} N; loaded: wrist {:.2} N, penetration {:.3} µm; \
         unloaded: wrist {:.2e} N, penetration {:.4} µm, {} contacts",
        (ratio * limit).to_degrees(),
        onset_depth_m * 1e3,
        friction * d * 1e3,
        outcome.push_fz,
        outcome.push_sliding_fz,
        wrist_load(&outcome.loaded),
        outcome.loaded.penetration_m * 1e6,
        wrist_load(&outcome.unloaded),
        outcome.unloaded.penetration_m * 1e6,
        outcome.unloaded.contact_count
    );
    outcome
}

fn check_common(o: &Outcome) {
    assert!(
        (o.push_fz / o.push_sliding_fz - 1.0).abs() < 0.10,
        "pushed: F_z {} N vs two-point sliding {} N",
        o.push_fz,
        o.push_sliding_fz
    );
    assert!(
        wrist_load(&o.unloaded) < 0.01 * wrist_load(&o.loaded),
        "the wrist still carries {} N",
        wrist_load(&o.unloaded)
    );
}

fn check_wedges(friction: f64) {
    let o = run(friction, 2.0);
    assert!(
        o.onset_depth_m < friction * o.peg_d,
        "onset at {} m",
        o.onset_depth_m
    );
    check_common(&o);
    assert!(
        o.unloaded.penetration_m > 0.4 * o.loaded.penetration_m,
        "the squeeze let go: {} m of {} m",
        o.unloaded.penetration_m,
        o.loaded.penetration_m
    );
}

fn check_slides(friction: f64) {
    let o = run(friction, 0.7);
    assert!(
        o.onset_depth_m > friction * o.peg_d,
        "onset at {} m",
        o.onset_depth_m
    );
    check_common(&o);
    assert!(
        o.unloaded.penetration_m < 0.02 * o.loaded.penetration_m,
        "still squeezed: {} m of {} m",
        o.unloaded.penetration_m,
        o.loaded.penetration_m
    );
}

#[test]
fn above_the_wedging_limit_the_peg_wedges_at_dry_wood_friction() {
    check_wedges(0.3);
}

#[test]
fn above_the_wedging_limit_the_peg_wedges_at_high_friction() {
    check_wedges(0.5);
}

#[test]
fn below_the_wedging_limit_the_squeeze_lets_go_at_dry_wood_friction() {
    check_slides(0.3);
}

#[test]
fn below_the_wedging_limit_the_squeeze_lets_go_at_high_friction() {
    check_slides(0.5);
}
