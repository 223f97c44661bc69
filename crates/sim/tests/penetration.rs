//! Resting penetration against the configured contact stiffness (docs/contact.md §3, acceptance
//! test 1): rapier's soft contact is a spring k = m_eff·ω², so a steady force F penetrates
//! δ = F/(m_eff·ω²); and δ must stay far below the 50 µm radial gap at the task's largest force.

use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// Press the aligned, centred peg onto the hole floor until the axial wrist spring carries
/// `force_n`, hold still, and return (contact force N, penetration m, contact points).
fn press_on_floor(config: &SimConfig, force_n: f64) -> (f64, f64, usize) {
    let mut sim = Sim::new(config, 0).unwrap();
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.01), Vector3::zeros());
    let mut steps = 0;
    while -sim
        .diagnostics()
        .compliance_wrench_on_tool_at_tip_in_base
        .force
        .z
        < force_n
    {
        sim.step(&down);
        steps += 1;
        assert!(steps < 5000, "never reached {force_n} N");
    }
    // Hold: the speedl lag and delay bring the flange to rest; the wrist settles (ζ 0.5,
    // ~25 Hz) well within 0.3 s.
    for _ in 0..300 {
        sim.step(&Twist::zero());
    }
    let d = sim.diagnostics();
    (
        d.contact_wrench_on_tool_at_tip_in_base.force.z,
        d.penetration_m,
        d.contact_count,
    )
}

fn floor_scene() -> SimConfig {
    let mut c = SimConfig::default();
    c.initial.tilt_rad = 0.0;
    c.initial.lateral_error_in_base_m = [0.0, 0.0];
    // Tip 0.3 mm above the floor, inside the bore.
    c.initial.tip_height_m = -(c.geometry.hole_depth_m - 0.0003);
    c.wrist.linear_stiffness_n_per_m = [2.0e4; 3];
    c.wrist.linear_damping_n_s_per_m = [140.0; 3];
    // Centroid on the peg axis and equal lateral inertia: every point of the cap's contact
    // feature then has the same effective mass, whatever its azimuth.
    c.tool.centroid_in_flange_m = [0.0, 0.0, 0.075];
    c.tool.principal_inertia_kg_m2 = [2.4e-3, 2.4e-3, 1.1e-3];
    c
}

/// Effective mass of one cap contact point along the axis: 1/(1/m + |r×n|²/I), with r from
/// the centre of mass to a point on the rim (radius ρ, lateral lever ρ) (docs/contact.md §3).
fn cap_point_effective_mass(c: &SimConfig) -> f64 {
    let rho = 0.5 * c.geometry.peg_diameter_m;
    let i_lateral = c.tool.principal_inertia_kg_m2[0];
    1.0 / (1.0 / c.tool.mass_kg + rho * rho / i_lateral)
}

#[test]
fn resting_penetration_matches_contact_stiffness() {
    for frequency_hz in [300.0, 1000.0] {
        let mut config = floor_scene();
        config.contact.stiffness_frequency_hz = frequency_hz;
        let (force, penetration, points) = press_on_floor(&config, 20.0);
        let omega = 2.0 * std::f64::consts::PI * frequency_hz;
        // rapier solves each contact point as its own soft constraint, k_i = m_eff,i·ω²; the
        // flat cap gives parry's square feature (4 rim points, docs/contact.md §4.1), all at the
        // same depth, so F = δ·Σk_i.
        assert_eq!(points, 4, "cap-on-floor contact points");
        let stiffness = points as f64 * cap_point_effective_mass(&config) * omega * omega;
        let expected = force / stiffness;
        println!(
            "{frequency_hz} Hz: F {force:.3} N on {points} points, δ {penetration:.4e} m vs F/(Σm_eff·ω²) {expected:.4e} m"
        );
        // The steady state of a soft constraint is exact up to the solver's convergence.
        assert!(
            (penetration / expected - 1.0).abs() < 0.02,
            "{frequency_hz} Hz: δ {penetration} m vs {expected} m"
        );
    }
}

#[test]
fn penetration_stays_far_below_the_clearance_at_the_largest_task_force() {
    let config = floor_scene();
    // The paper's peak contact force is 76 N (Fig. 7); press with 100 N.
    let (force, penetration, _) = press_on_floor(&config, 100.0);
    let radial_gap = 0.5 * config.clearance_m();
    println!("F {force:.1} N: δ {penetration:.3e} m, gap {radial_gap:.1e} m");
    assert!(force > 95.0);
    assert!(penetration < 0.01 * radial_gap, "δ {penetration} m");
}
