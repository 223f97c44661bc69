//! Two-point contact against Whitney's quasi-static theory (Whitney 1982; docs/contact.md
//! §11.4–11.6) over ℓ/d = 0.3–0.9: the geometry ℓ sin θ + d cos θ = D fixes the tilt, and the
//! insertion force is the two-point sliding equilibrium
//! ([`common::two_point_insertion_force`]: Whitney's force and moment balance with the exact
//! contact geometry; its small-angle form F_z = μ[F_x(1 + μd/ℓ) + 2M/ℓ], up to 3.1 % lower at
//! ℓ/d 0.3, is printed beside it).
//!
//! The matrix, exact bore (the default): two pegs (d 25.0 mm in a 25.1 mm bore, c = 0.4 %; d
//! 16.0 mm in 16.05 mm, c = 0.31 %) × μ 0.2, 0.3, 0.5 × θ₀ 1.0° and 1.5°. In every depth bin the
//! mean tilt and the mean F_z must lie within 3 % of theory, the mean penetration below 5 µm, and
//! the peak penetration over the whole run (two-point onset included) below 5 µm. The 128-stave
//! compound (the cross-check) is held to the same tilt and penetration bounds and to 10 % in
//! F_z: its facets tilt each contact's normal, and its insertion force runs 2–8 % high.
//!
//! Below ~30 PGS sweeps per substep these tests fail: the two-point contact's internal force
//! is badly conditioned for Gauss–Seidel (see `SolverConfig::pgs_iterations`), rings at
//! ~150 Hz, and the friction sticks through part of every cycle — F_z fell 10–26 % short of
//! theory at ℓ/d 0.5–0.9 on the 25 mm peg with 10 sweeps, 50–90 % on the 16 mm one.

mod common;

use peghole_sim::{BoreContact, SimConfig};

use common::{
    descend, mean_in_depth_bin, tip_loads, two_point_insertion_force, two_point_tilt,
    whitney_scene_for, whitney_small_angle,
};

/// The bins' centres in ℓ/d; each bin is 0.04 d wide (1 mm on the 25 mm peg: ~0.2 s of
/// sliding, long against the wrist's ~25 Hz ringing, short against the 1/ℓ trend).
const BIN_CENTRES: [f64; 7] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
const BIN_HALF_WIDTH: f64 = 0.02;

/// The relative error every bin's tilt and F_z must stay within.
const TOLERANCE: f64 = 0.03;
/// The stave compound's bound on F_z.
const STAVE_FORCE_TOLERANCE: f64 = 0.10;
/// 10 % of the 50 µm radial gap of the 25 mm peg (20 % of the 16 mm peg's 25 µm).
const MAX_PENETRATION_M: f64 = 5e-6;

/// The two pegs: (d, D), m.
const PEGS: [(f64, f64); 2] = [(0.0250, 0.0251), (0.0160, 0.01605)];

fn check_case(
    friction: f64,
    tilt_deg: f64,
    (peg_d, hole_d): (f64, f64),
    bore: BoreContact,
    force_tolerance: f64,
) {
    let mut config: SimConfig = whitney_scene_for(friction, tilt_deg, peg_d, hole_d);
    config.geometry.bore_contact = bore;
    // 1 mm above the entry + 0.92 d + the tip's lag behind the flange (F_z up to 40 N on the
    // 2e4 N/m axial spring: ≤ 2 mm; 3 mm allowed), at 5 mm/s.
    let duration_s = (0.001 + 0.92 * peg_d + 0.003) / common::DESCENT_M_PER_S;
    let samples = descend(&config, duration_s);
    let case = format!("{bore:?} d {peg_d} D {hole_d} μ {friction} θ0 {tilt_deg}°");
    let deepest = samples.last().unwrap().inserted_depth_m;
    let last_bin_end = (BIN_CENTRES[6] + BIN_HALF_WIDTH) * peg_d;
    assert!(deepest > last_bin_end, "{case}: stopped at ℓ = {deepest} m");

    for centre in BIN_CENTRES {
        let (lo, hi) = (
            (centre - BIN_HALF_WIDTH) * peg_d,
            (centre + BIN_HALF_WIDTH) * peg_d,
        );
        let mean = |f: &dyn Fn(&peghole_sim::Diagnostics) -> f64| {
            mean_in_depth_bin(&samples, lo, hi, f).expect("the descent crosses every bin")
        };
        let tilt = mean(&|s| s.tilt_rad);
        let geometry = mean(&|s| two_point_tilt(s.inserted_depth_m, peg_d, hole_d));
        let fz = mean(&|s| tip_loads(s).0);
        let theory = mean(&|s| {
            let (_, fx, m) = tip_loads(s);
            two_point_insertion_force(
                fx,
                m,
                s.inserted_depth_m,
                s.tilt_rad,
                friction,
                peg_d,
                hole_d,
            )
        });
        let small_angle = mean(&|s| {
            let (_, fx, m) = tip_loads(s);
            whitney_small_angle(fx, m, s.inserted_depth_m, friction, peg_d)
        });
        let pen = mean(&|s| s.penetration_m);
        println!(
            "{case} ℓ/d {centre}: tilt {:.4}° vs {:.4}° ({:+.2} %); F_z {fz:.3} N vs {theory:.3} N \
             ({:+.2} %; small-angle {small_angle:.3} N); penetration {:.2} µm",
            tilt.to_degrees(),
            geometry.to_degrees(),
            100.0 * (tilt / geometry - 1.0),
            100.0 * (fz / theory - 1.0),
            pen * 1e6
        );
        assert!(
            pen < MAX_PENETRATION_M,
            "{case}, ℓ/d {centre}: mean penetration {pen} m"
        );
        assert!(
            (tilt / geometry - 1.0).abs() < TOLERANCE,
            "{case}, ℓ/d {centre}: tilt {tilt} rad vs two-point geometry {geometry} rad"
        );
        assert!(
            (fz / theory - 1.0).abs() < force_tolerance,
            "{case}, ℓ/d {centre}: F_z {fz} N vs two-point equilibrium {theory} N"
        );
    }
    let max_pen = samples.last().unwrap().max_penetration_m;
    println!("{case}: peak penetration {:.2} µm", max_pen * 1e6);
    assert!(
        max_pen < MAX_PENETRATION_M,
        "{case}: peak penetration {max_pen} m"
    );
}

fn check_exact(friction: f64, peg: (f64, f64)) {
    for tilt_deg in [1.0, 1.5] {
        check_case(friction, tilt_deg, peg, BoreContact::Exact, TOLERANCE);
    }
}

#[test]
fn peg_25_mm_follows_whitney_at_low_friction() {
    check_exact(0.2, PEGS[0]);
}

#[test]
fn peg_25_mm_follows_whitney_at_dry_wood_friction() {
    check_exact(0.3, PEGS[0]);
}

#[test]
fn peg_25_mm_follows_whitney_at_high_friction() {
    check_exact(0.5, PEGS[0]);
}

#[test]
fn peg_16_mm_follows_whitney_at_low_friction() {
    check_exact(0.2, PEGS[1]);
}

#[test]
fn peg_16_mm_follows_whitney_at_dry_wood_friction() {
    check_exact(0.3, PEGS[1]);
}

#[test]
fn peg_16_mm_follows_whitney_at_high_friction() {
    check_exact(0.5, PEGS[1]);
}

#[test]
fn stave_bore_follows_whitney_too() {
    check_case(
        0.3,
        1.5,
        PEGS[0],
        BoreContact::Staves,
        STAVE_FORCE_TOLERANCE,
    );
}
