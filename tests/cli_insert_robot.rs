//! `peghole insert --robot` over the wire against `peghole emulate`: the same task and loop as
//! `--sim`, through RTDE, the script port, the dashboard and Net F/T on loopback, completes the
//! default insertion and logs every cycle; without a calibration it refuses to start.

use assert_cmd::Command;
use peghole_scenario::Scenario;

mod robot_rig;

/// A loopback address of its own: peers fix ports 30004/49152, so each test that serves them
/// takes a distinct 127.0.0.x (the emulator's `--host` advice).
const HOST: &str = "127.0.0.61";

#[test]
fn robot_insertion_against_the_emulator_succeeds_and_logs() {
    let dir = tempfile::tempdir().expect("tempdir");
    // The calibration a user would bring from `peghole calibrate`: here the simulated one.
    let scenario = Scenario::default();
    let cal_path = robot_rig::write_sim_calibration(&scenario, dir.path());
    let cell_path = robot_rig::write_cell(&scenario, dir.path());
    let log = dir.path().join("robot.mcap");

    let _emulator = robot_rig::start_emulator(HOST, 60.0, std::iter::empty::<&str>());
    // Refuses without a calibration, before touching the arm.
    let refused = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["insert", "--robot", HOST, "--ft", HOST, "--no-log"])
        .output()
        .expect("runs");
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("peghole teach"));
    // ... and, with the cell, without a calibration.
    let refused = Command::cargo_bin("peghole")
        .expect("binary")
        .args([
            "insert", "--robot", HOST, "--ft", HOST, "--no-log", "--cell",
        ])
        .arg(&cell_path)
        .output()
        .expect("runs");
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("calibration"));

    let output = Command::cargo_bin("peghole")
        .expect("binary")
        .args([
            "insert",
            "--robot",
            HOST,
            "--ft",
            HOST,
            "--netft-tcp-port",
            "49151",
        ])
        .args(robot_rig::LOADED_MACHINE_LIMITS)
        .args(["--json", "--calibration"])
        .arg(&cal_path)
        .arg("--cell")
        .arg(&cell_path)
        .arg("--log")
        .arg(&log)
        .output()
        .expect("runs");
    let j: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap_or_else(|e| {
        panic!(
            "not JSON ({e}): {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    assert_eq!(output.status.code(), Some(0), "{j:#}");
    assert_eq!(j["success"], true, "{j:#}");
    assert_eq!(j["outcome"], "inserted", "{j:#}");
    assert_eq!(j["command"], "insert --robot");
    assert!(j["final_depth_m"].as_f64().expect("depth") >= scenario.task.target_depth_m);
    assert_eq!(j["log"]["dropped"], 0, "{j:#}");
    assert_eq!(j["log"]["cycles_written"], j["steps"]);
    // Ground truth is not available over the wire.
    assert!(j["true_depth_m"].is_null());
}
