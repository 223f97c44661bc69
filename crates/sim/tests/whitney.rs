//! Two-point contact against Whitney's quasi-static theory (Whitney 1982; sim-rapier.md
//! §11.4–11.6): the geometry fixes the tilt, and the insertion force follows
//! F_z = μ[F_x(1 + μd/ℓ) + 2M/ℓ]. Both bore contact models pass: the exact cylinder-in-bore
//! generator (the default) and the 128-stave compound it replaced (the cross-check).

mod common;

use sim::BoreContact;

use common::{descend, mean_in_depth_bin, tip_loads, two_point_tilt, whitney_scene};

/// Depth bins (m) over ℓ/d ≈ 0.3–0.5 (d = 25 mm), 1 mm wide: each averages ~0.2 s of
/// sliding, long against the wrist's ~25 Hz ringing, short against the 1/ℓ trend.
const BINS: [(f64, f64); 5] = [
    (0.0075, 0.0085),
    (0.0085, 0.0095),
    (0.0095, 0.0105),
    (0.0105, 0.0115),
    (0.0115, 0.0125),
];

/// Descend until the tip is past ℓ = 0.5 d: 1 mm above the entry + 12.5 mm + the lag of the
/// tip behind the flange under ~20 N on the 2e4 N/m axial spring (1 mm), at 5 mm/s.
const DURATION_S: f64 = 3.2;

fn check_case(friction: f64, tilt_deg: f64, bore: BoreContact) {
    let mut config = whitney_scene(friction, tilt_deg);
    config.geometry.bore_contact = bore;
    let d = config.geometry.peg_diameter_m;
    let hole_d = config.geometry.hole_diameter_m;
    let samples = descend(&config, DURATION_S);
    let deepest = samples.last().unwrap().inserted_depth_m;
    assert!(
        deepest > BINS[4].1,
        "μ {friction}: stopped at ℓ = {deepest} m"
    );

    for (lo, hi) in BINS {
        let tilt = mean_in_depth_bin(&samples, lo, hi, |s| s.tilt_rad).unwrap();
        let geometry = mean_in_depth_bin(&samples, lo, hi, |s| {
            two_point_tilt(s.inserted_depth_m, d, hole_d)
        })
        .unwrap();
        let fz = mean_in_depth_bin(&samples, lo, hi, |s| tip_loads(s).0).unwrap();
        let whitney = mean_in_depth_bin(&samples, lo, hi, |s| {
            let (_, fx, m) = tip_loads(s);
            let l = s.inserted_depth_m;
            friction * (fx * (1.0 + friction * d / l) + 2.0 * m / l)
        })
        .unwrap();
        println!(
            "{bore:?} μ {friction} θ0 {tilt_deg}° ℓ {:.1} mm: tilt {:.4}° vs cD/ℓ {:.4}°; F_z {fz:.2} N vs Whitney {whitney:.2} N",
            0.5e3 * (lo + hi),
            tilt.to_degrees(),
            geometry.to_degrees()
        );
        // The contact must not eat into the 50 µm radial gap that sets the tilt: ≤ 10 % of it.
        let pen = mean_in_depth_bin(&samples, lo, hi, |s| s.penetration_m).unwrap();
        assert!(
            pen < 5e-6,
            "μ {friction}, ℓ ∈ [{lo}, {hi}): mean penetration {pen} m"
        );
        // Acceptance bounds of issue 4: tilt within 10 %, force within 15 %.
        assert!(
            (tilt / geometry - 1.0).abs() < 0.10,
            "μ {friction}, ℓ ∈ [{lo}, {hi}): tilt {tilt} rad vs two-point geometry {geometry} rad"
        );
        assert!(
            (fz / whitney - 1.0).abs() < 0.15,
            "μ {friction}, ℓ ∈ [{lo}, {hi}): F_z {fz} N vs Whitney {whitney} N"
        );
    }
    // Over the whole run, two-point onset included, the contact stays within 10 % of the gap.
    let max_pen = samples.last().unwrap().max_penetration_m;
    println!("μ {friction}: peak penetration {:.1} µm", max_pen * 1e6);
    assert!(max_pen < 5e-6, "μ {friction}: peak penetration {max_pen} m");
}

#[test]
fn two_point_contact_follows_whitney_at_dry_wood_friction() {
    check_case(0.3, 1.5, BoreContact::Exact);
}

#[test]
fn two_point_contact_follows_whitney_at_high_friction() {
    check_case(0.5, 1.0, BoreContact::Exact);
}

#[test]
fn stave_bore_follows_whitney_too() {
    check_case(0.3, 1.5, BoreContact::Staves);
    check_case(0.5, 1.0, BoreContact::Staves);
}
