//! `peghole sweep --stiffness-min/-max` across the range the task is built for (5·10³–2·10⁵
//! N/m, docs/stiffness.md): the runs insert with no over-force abort, each run's measured
//! stiffness is close to the drawn wrist's, and the summary reports success per band.

use assert_cmd::Command;

mod sweep_rig;
use sweep_rig::{band_runs, bands, sweep_json};

#[test]
fn a_sweep_across_wrist_stiffness_inserts_and_measures_each_wrist() {
    let j = sweep_json(&[
        "--n",
        "24",
        "--seed",
        "31337",
        "--stiffness-min",
        "5e3",
        "--stiffness-max",
        "2e5",
    ]);
    let runs = j["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 24);
    let inserted = runs.iter().filter(|r| r["success"] == true).count();
    // docs/stiffness.md measures 499/500; one failure in 24 is allowed here.
    assert!(inserted >= 23, "{inserted}/24 inserted: {j:#}");
    for r in runs {
        assert_ne!(r["outcome"], "over_force_abort", "{r:#}");
        let wrist = r["wrist_stiffness_n_per_m"].as_f64().expect("drawn");
        assert!((5e3..=2e5).contains(&wrist), "{r:#}");
        // On a chamfer, sliding with friction, the fit reads (1 + μ²)/(1 + μ) of the wrist;
        // on the flat, the wrist itself.
        if let Some(k) = r["measured_stiffness_n_per_m"].as_f64() {
            let ratio = k / wrist;
            assert!(
                (0.7..=1.15).contains(&ratio),
                "measured {k} for {wrist}: {r:#}"
            );
        }
    }
    let stiffness_bands = bands(&j, "stiffness");
    assert_eq!(
        stiffness_bands.len(),
        5,
        "half-decade bands 5e3…2e5: {stiffness_bands:?}"
    );
    assert_eq!(band_runs(&j, "stiffness"), 24);
}

#[test]
fn a_contact_no_allowed_damping_holds_stops_as_unstable_contact_with_exit_2() {
    // A 2e5 N/m wrist, a worst case the limits can hold (so the run starts), and a damping
    // limit far below what the measured contact needs.
    let mut s = peghole_scenario::Scenario::default();
    let scale = 2e5 / s.sim.wrist.linear_stiffness_n_per_m[2];
    s.sim.wrist.linear_stiffness_n_per_m = [2e5; 3];
    for a in &mut s.sim.wrist.angular_stiffness_n_m_per_rad {
        *a *= scale;
    }
    s.task.worst_case_stiffness_n_per_m = 1e4;
    s.task.worst_case_rotational_stiffness_nm_per_rad = 40.0;
    s.task.max_damping_n_s_per_m = 1000.0;
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("stiff.toml");
    std::fs::write(&path, s.to_toml().expect("toml")).expect("write");
    let output = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["insert", "--sim", "--no-log", "--json", "--scenario"])
        .arg(&path)
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(2));
    let j: serde_json::Value = serde_json::from_slice(&output.stdout).expect("json");
    assert_eq!(j["outcome"], "unstable_contact", "{j:#}");
    let failure = j["failure"].as_str().expect("a failure");
    assert!(
        failure.contains("2.4") && failure.contains("N/m") && failure.contains("1.0000e3"),
        "names the stiffness and the limit: {failure}"
    );
    // Stopped at the first touch, long before F_d could ramp up, with the arm told to stop.
    assert!(j["max_force_n"].as_f64().expect("force") < 40.0, "{j:#}");
    assert!(j["contact_stiffness_n_per_m"].as_f64().is_some(), "{j:#}");
}

#[test]
fn a_sweep_draws_the_clearance_from_its_range_and_reports_bands() {
    let j = sweep_json(&[
        "--n",
        "6",
        "--seed",
        "5150",
        "--clearance-min-um",
        "20",
        "--clearance-max-um",
        "200",
    ]);
    for r in j["runs"].as_array().expect("runs") {
        let c = r["clearance_m"].as_f64().expect("drawn");
        assert!((20e-6..=200e-6).contains(&c), "{r:#}");
    }
    assert_eq!(band_runs(&j, "clearance"), 6);
    // A range the wrong way round is refused, naming both flags.
    let bad = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["sweep", "--sim", "--n", "2"])
        .args(["--clearance-min-um", "200", "--clearance-max-um", "20"])
        .output()
        .expect("runs");
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--clearance-min-um") && err.contains("--clearance-max-um"),
        "{err}"
    );
}
