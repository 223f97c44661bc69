//! `peghole insert --robot` over the wire against `peghole emulate`: the same task and loop as
//! `--sim`, through RTDE, the script port, the dashboard and Net F/T on loopback, completes the
//! default insertion and logs every cycle; without a calibration it refuses to start. Before
//! anything moves it tells the controller the calibration's tool (`set_target_payload` from
//! PolyScope 5.10, `set_payload` before; `--keep-payload` sends none), and a tool no UR arm
//! can carry is refused before connecting.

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
    // The controller was told the calibration's tool before the control program started,
    // with the function a 5.10-or-later controller has, and the run log says so.
    let cal: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&cal_path).expect("read cal")).expect("cal JSON");
    assert_eq!(j["payload"]["command"], "set_target_payload", "{j:#}");
    let mass = j["payload"]["mass_kg"].as_f64().expect("mass");
    let cal_mass = cal["gravity_n"].as_f64().expect("gravity_n") / 9.806_65;
    assert!((mass - cal_mass).abs() < 1e-12, "{mass} vs {cal_mass}");
    assert!(
        robot_rig::log_lines(&log)
            .iter()
            .any(|l| l.contains("payload set on the controller")),
        "no payload line on /log"
    );
}

/// Runs `insert --robot` against an emulator on `host` started with `emulator_flags`, with
/// `extra` flags, and returns its JSON report (the run must succeed).
fn insert_against(host: &str, emulator_flags: &[&str], extra: &[&str]) -> serde_json::Value {
    robot_rig::insert_robot_json(host, &Scenario::default(), emulator_flags, extra)
}

/// Before PolyScope 5.10 the controller has `set_payload`, not `set_target_payload`.
#[test]
fn robot_insertion_on_a_5_9_controller_sets_the_payload_with_set_payload() {
    let j = insert_against("127.0.0.62", &["--controller-version", "5.9.0"], &[]);
    assert_eq!(j["payload"]["command"], "set_payload", "{j:#}");
}

/// `--keep-payload` sends no payload and the report says why.
#[test]
fn keep_payload_leaves_the_controller_payload_alone_and_says_so() {
    let j = insert_against("127.0.0.63", &[], &["--keep-payload"]);
    assert!(j["payload"]["command"].is_null(), "{j:#}");
    assert!(j["payload"]["mass_kg"].is_null(), "{j:#}");
    let why = j["payload"]["not_set_because"].as_str().expect("a reason");
    assert!(why.contains("--keep-payload"), "{why}");
}

/// A calibration whose tool no UR arm can carry (40 kg: above the largest rated payload) is
/// an error before anything connects (nothing listens on this address), never a default
/// payload.
#[test]
fn a_calibration_without_a_usable_mass_is_refused_before_connecting() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = Scenario::default();
    let cal_path = robot_rig::write_sim_calibration(&scenario, dir.path());
    let cell_path = robot_rig::write_cell(&scenario, dir.path());
    let mut cal: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&cal_path).expect("read cal")).expect("cal JSON");
    cal["gravity_n"] = serde_json::json!(40.0 * 9.806_65);
    std::fs::write(&cal_path, cal.to_string()).expect("write cal");
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args([
            "insert",
            "--robot",
            "127.0.0.60",
            "--ft",
            "127.0.0.60",
            "--no-log",
        ])
        .arg("--calibration")
        .arg(&cal_path)
        .arg("--cell")
        .arg(&cell_path)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("payload mass"), "{stderr}");
    assert!(!stderr.contains("connecting"), "{stderr}");
}
