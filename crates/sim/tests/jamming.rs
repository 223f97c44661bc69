//! Compliance centre and jamming (Whitney 1982; docs/contact.md §11.4, acceptance test 6): a
//! support whose compliance centre sits far above the tip turns the lateral contact force into
//! a moment that leaves the two-point sliding region — the peg jams at the entrance; with the
//! centre at the tip (RCC principle) it slides in.

mod common;

use common::{DESCENT_M_PER_S, descend, tip_loads, whitney_scene};

/// 3 s at 5 mm/s: 15 mm of flange travel.
const DURATION_S: f64 = 3.0;

#[test]
fn compliance_centre_at_the_sensor_jams_at_the_entrance() {
    let mut config = whitney_scene(0.3, 1.5);
    // L_g = 0.15 m: L_g/r = 12 ≫ μ(1 + λ) ≈ 0.3–0.7 at ℓ ≲ 10 mm.
    config.wrist.centre_above_tip_m = 0.15;
    let samples = descend(&config, DURATION_S);
    let last = samples.last().unwrap();
    let (fz, _, _) = tip_loads(last);
    let flange_travel = DESCENT_M_PER_S * DURATION_S;
    println!(
        "L_g 0.15 m: depth {:.2} mm after {:.1} mm of flange travel, F_z {fz:.1} N",
        last.inserted_depth_m * 1e3,
        flange_travel * 1e3
    );
    // Stalled: the tip has gone less than a third of the flange travel, while the axial
    // spring has taken up the rest (2e4 N/m × ≥ 8 mm ≥ 160 N).
    assert!(last.inserted_depth_m < flange_travel / 3.0);
    assert!(fz > 150.0, "F_z {fz} N");
}

#[test]
fn compliance_centre_at_the_tip_slides_in() {
    let config = whitney_scene(0.3, 1.5);
    let samples = descend(&config, DURATION_S);
    let last = samples.last().unwrap();
    let (fz, _, _) = tip_loads(last);
    let peak = samples.iter().map(|s| tip_loads(s).0).fold(0.0, f64::max);
    println!(
        "L_g 0: depth {:.2} mm, F_z {fz:.1} N, peak {peak:.1} N",
        last.inserted_depth_m * 1e3
    );
    // Sliding: the tip follows the flange (1 mm start height, ≤ 2 mm axial spring take-up
    // at ≤ 40 N) ...
    let flange_travel = DESCENT_M_PER_S * DURATION_S;
    assert!(
        last.inserted_depth_m > flange_travel - 0.001 - 0.002,
        "depth {} m",
        last.inserted_depth_m
    );
    // ... pushed by the two-point sliding force, ≈ 18 N here (whitney.rs), not the
    // hundreds of newtons of a jam. (θ₀ = 1.5° exceeds the wedging-free limit c/μ = 0.76°:
    // the peak at two-point onset is a brief wedge that the compliance breaks.)
    assert!(fz < 30.0, "final F_z {fz} N");
}
