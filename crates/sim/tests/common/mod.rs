//! Shared scenes for the fidelity tests: a passive wrist (no controller) driven down at
//! constant speed, as in docs/contact.md §11.6.

#![allow(dead_code)]

use nalgebra::Vector3;
use peghole_sim::{Diagnostics, Sim, SimConfig};
use peghole_spatial::Twist;

/// Flange descent speed, m/s (docs/contact.md §11.6).
pub const DESCENT_M_PER_S: f64 = 0.005;

/// The Whitney scene: chamferless hole (the theory has no chamfer), wrist compliance
/// 2e4 N/m and 20 N·m/rad about the tip, tilt θ₀ about the base x axis so that the tip
/// meets the +y wall and the peg side the −y rim — both at stave facet centres (N is a
/// multiple of 4), where the bore has no faceting error.
pub fn whitney_scene(friction: f64, tilt_deg: f64) -> SimConfig {
    let mut c = SimConfig::default();
    c.geometry.chamfer_m = 0.0;
    c.contact.friction = friction;
    c.wrist.linear_stiffness_n_per_m = [2.0e4; 3];
    c.wrist.angular_stiffness_n_m_per_rad = [20.0; 3];
    // ζ ≈ 0.5 on the 0.98 kg tool.
    c.wrist.linear_damping_n_s_per_m = [140.0; 3];
    c.wrist.angular_damping_n_m_s_per_rad = [0.6; 3];
    c.wrist.centre_above_tip_m = 0.0;
    c.initial.tilt_rad = tilt_deg.to_radians();
    c.initial.tilt_axis_azimuth_rad = 0.0;
    // ε₀ = 30 µm toward the wall the tip will touch: inside the 50 µm radial gap.
    c.initial.lateral_error_in_base_m = [0.0, 30e-6];
    c.initial.tip_height_m = 0.001;
    c
}

/// The Whitney scene for another peg: diameter `peg_d`, bore `hole_d`, the bore deep enough
/// for ℓ/d = 1 and the peg long enough to stand above the entry there.
pub fn whitney_scene_for(friction: f64, tilt_deg: f64, peg_d: f64, hole_d: f64) -> SimConfig {
    let mut c = whitney_scene(friction, tilt_deg);
    c.geometry.peg_diameter_m = peg_d;
    c.geometry.hole_diameter_m = hole_d;
    c.geometry.hole_depth_m = c.geometry.hole_depth_m.max(1.2 * peg_d);
    c.geometry.peg_length_m = c.geometry.peg_length_m.max(2.0 * c.geometry.hole_depth_m);
    c
}

/// Drive the flange straight down for `duration_s`, returning the diagnostics after each
/// step.
pub fn descend(config: &SimConfig, duration_s: f64) -> Vec<Diagnostics> {
    let mut sim = Sim::new(config, 1).expect("test scenario is valid");
    let down = Twist::new(Vector3::new(0.0, 0.0, -DESCENT_M_PER_S), Vector3::zeros());
    let steps = (duration_s / sim.dt_s()).round() as usize;
    (0..steps)
        .map(|_| {
            sim.step(&down);
            sim.diagnostics()
        })
        .collect()
}

/// The Whitney tip loads: what pushes the peg, the compliance wrench on the tool plus the
/// tool's weight (docs/contact.md §11.4 signs): (F_z pushing in, F_x toward the wall touched
/// at the tip (+y), M pressing the peg side into the rim (+x torque about the tip)). The bore
/// points down, so the weight adds m·|g| to F_z (9.6 N on the 0.98 kg tool) and, through the
/// centre of mass's 2 mm / 1 mm offset from the axis, ~0.02 N·m to the moment: Whitney's
/// balance is over every load on the peg, and since the simulator integrates the weight the
/// spring alone no longer is one.
pub fn tip_loads(d: &Diagnostics) -> (f64, f64, f64) {
    let c = d.compliance_wrench_on_tool_at_tip_in_base;
    let g = d.weight_wrench_on_tool_at_tip_in_base;
    let (force, torque) = (c.force + g.force, c.torque + g.torque);
    (-force.z, force.y, torque.x)
}

/// Two-point contact tilt from the geometry ℓ sin θ + d cos θ = D (docs/contact.md §11.4).
pub fn two_point_tilt(depth_m: f64, peg_d: f64, hole_d: f64) -> f64 {
    (hole_d / (depth_m * depth_m + peg_d * peg_d).sqrt()).asin() - peg_d.atan2(depth_m)
}

/// Whitney's two-point sliding equilibrium (1982; docs/contact.md §11.4) without the small-angle
/// approximation: the insertion force F_z that, with the measured lateral force `fx` and moment
/// `m` at the tip (signs of [`tip_loads`]), slides a peg tilted by `tilt` in two-point contact
/// at depth `depth` (tip centre below the entry).
///
/// In the plane of tilt, y across the bore toward the wall the tip touches and z up the bore
/// axis (entry plane z = 0), bore radius R, peg radius r, tilt θ: the tip centre is at
/// T = (R − r cos θ, −ℓ); the tip's rim point B = T + r(cos θ, sin θ) touches the wall y = R
/// (normal force f₂ along −y, friction μf₂ along +z); the sharp bore edge A = (−R, 0) touches
/// the peg's side (normal force f₁ along the peg's surface normal (cos θ, sin θ), friction μf₁
/// along the peg's axis (−sin θ, cos θ)). The lateral balance and the moments about T give f₁
/// and f₂; F_z is the axial balance. For θ → 0 it reduces to F_z = μ[F_x(1 + μd/ℓ) + 2M/ℓ];
/// the terms that form drops (rθ against ℓ, μ sin θ against 1) put it up to 3.1 % below this
/// one at ℓ/d = 0.3 in the scenes of `whitney.rs` (up to 1.1 % at ℓ/d = 0.9).
pub fn two_point_insertion_force(
    fx: f64,
    m: f64,
    depth: f64,
    tilt: f64,
    friction: f64,
    peg_d: f64,
    hole_d: f64,
) -> f64 {
    let (r, big_r, mu) = (0.5 * peg_d, 0.5 * hole_d, friction);
    let (s, c) = tilt.sin_cos();
    // Lateral and axial components of the edge's force per unit f₁.
    let (a_lat, a_ax) = (c - mu * s, s + mu * c);
    // Moment balance about T: m + r·a_ax·f₂ + [(r c − 2R)·a_ax − ℓ·a_lat]·f₁ = 0, with the
    // lateral balance f₂ = F_x + a_lat·f₁.
    let lever = r * a_ax * a_lat + (r * c - 2.0 * big_r) * a_ax - depth * a_lat;
    let f1 = -(m + r * a_ax * fx) / lever;
    let f2 = fx + a_lat * f1;
    mu * f2 + a_ax * f1
}

/// Whitney's small-angle two-point insertion force F_z = μ[F_x(1 + μd/ℓ) + 2M/ℓ]
/// (docs/contact.md §11.4), printed beside the exact form.
pub fn whitney_small_angle(fx: f64, m: f64, depth: f64, friction: f64, peg_d: f64) -> f64 {
    friction * (fx * (1.0 + friction * peg_d / depth) + 2.0 * m / depth)
}

/// Mean of `f` over the samples whose depth lies in [lo, hi).
pub fn mean_in_depth_bin(
    samples: &[Diagnostics],
    lo: f64,
    hi: f64,
    f: impl Fn(&Diagnostics) -> f64,
) -> Option<f64> {
    let v: Vec<f64> = samples
        .iter()
        .filter(|d| d.inserted_depth_m >= lo && d.inserted_depth_m < hi)
        .map(f)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}
