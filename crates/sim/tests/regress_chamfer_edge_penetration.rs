//! Regression: with 0.6 mm-wide cuboid staves, the tilted peg's rim crossing the chamfer-to-bore
//! edge got EPA contact normals along a stave's thin tangential direction and sat up to 1.4 mm
//! inside the wall for 0.2 s (found with the default scenario, passive wrist). The thick convex
//! staves of `hole.rs` keep every contact shallow.

use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

#[test]
fn default_descent_onto_the_chamfer_never_sinks_into_the_wall() {
    let config = SimConfig::default();
    let mut sim = Sim::new(&config, 0).unwrap();
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
    // 5 mm to the entry, then 1.5 s riding the chamfer and its lower edge (the failure
    // appeared at 2.3–2.5 s).
    for _ in 0..3000 {
        sim.step(&down);
    }
    let d = sim.diagnostics();
    assert!(d.inserted_depth_m > 0.0, "never reached the chamfer");
    // 10 % of the 50 µm radial gap.
    assert!(
        d.max_penetration_m < 5e-6,
        "peak penetration {} m",
        d.max_penetration_m
    );
}
