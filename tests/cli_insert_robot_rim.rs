//! `peghole insert --robot` over the wire against `peghole emulate --scenario`, the peg landing
//! 2 mm off the built-in hole: beyond its 0.5 mm chamfer, where the peg used to tip into the
//! hole and catch on the rim (issue 22). With the robot's real lag and the sensor's reading age,
//! the moment about the tip still steers it in (docs/insertion-cells.md).

use peghole_scenario::Scenario;

mod robot_rig;

/// A loopback address of its own (peers fix ports 30004/49152).
const HOST: &str = "127.0.0.72";

#[test]
fn a_peg_landing_beyond_the_chamfer_is_steered_in_over_the_wire() {
    let mut scenario = Scenario::default();
    scenario.sim.initial.lateral_error_in_base_m = [0.0018, -0.0009];
    let j = robot_rig::insert_robot_json(HOST, &scenario, &[], &[]);
    assert_eq!(j["outcome"], "inserted", "{j:#}");
    // The target depth below the surface it met, 25 mm by default.
    assert!(
        j["final_depth_m"].as_f64().expect("depth") >= 0.025,
        "{j:#}"
    );
    assert!(j["max_force_n"].as_f64().expect("force") < 50.0, "{j:#}");
}
