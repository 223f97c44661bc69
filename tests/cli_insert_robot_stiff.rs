//! `peghole insert --robot` over the wire against `peghole emulate --scenario` of a stiff cell
//! (a 6·10⁴ N/m wrist, twelve times the built-in one): the robot's lag and the sensor's reading
//! age are real here, and the run measures the contact stiffness at its first touch, raises the
//! damping to keep its phase margins, inserts without an over-force abort, and reports the
//! stiffness in its JSON.

use peghole_scenario::Scenario;

mod robot_rig;

/// A loopback address of its own (peers fix ports 30004/49152).
const HOST: &str = "127.0.0.71";

/// The emulated wrist's linear stiffness, N/m.
const WRIST_N_PER_M: f64 = 6.0e4;

#[test]
fn a_stiff_cell_over_the_wire_measures_its_stiffness_and_inserts() {
    let mut scenario = Scenario::default();
    let scale = WRIST_N_PER_M / scenario.sim.wrist.linear_stiffness_n_per_m[2];
    scenario.sim.wrist.linear_stiffness_n_per_m = [WRIST_N_PER_M; 3];
    for a in &mut scenario.sim.wrist.angular_stiffness_n_m_per_rad {
        *a *= scale;
    }
    let j = robot_rig::insert_robot_json(HOST, &scenario, &[], &[]);
    assert_eq!(j["outcome"], "inserted", "{j:#}");
    // Measured along the contact normal at the first touch: on the chamfer, sliding with
    // friction, it reads (1 + μ²)/(1 + μ) of the wrist (0.84 at μ = 0.3), docs/stiffness.md.
    let k = j["contact_stiffness_n_per_m"]
        .as_f64()
        .unwrap_or_else(|| panic!("a measured stiffness: {j:#}"));
    assert!(
        (0.7 * WRIST_N_PER_M..=1.15 * WRIST_N_PER_M).contains(&k),
        "measured {k} N/m for a {WRIST_N_PER_M} N/m wrist"
    );
    assert!(
        j["contact_stiffness_r2"].as_f64().expect("r2") > 0.9,
        "{j:#}"
    );
    // The damping was raised above the paper's 160 N·s/m and keeps 45° on every axis.
    let cs = &j["contact_stiffness"];
    let damping: Vec<f64> = cs["damping"]
        .as_array()
        .expect("damping")
        .iter()
        .map(|d| d.as_f64().expect("number"))
        .collect();
    assert!(damping[..3].iter().all(|&d| d > 160.0), "{damping:?}");
    for pm in cs["phase_margin_deg"].as_array().expect("margins") {
        assert!(
            pm.is_null() || pm.as_f64().expect("deg") >= 45.0 - 1e-6,
            "{cs:#}"
        );
    }
    // No over-force: the peak stays far below the abort limits.
    assert!(j["max_force_n"].as_f64().expect("force") < 50.0, "{j:#}");
}
