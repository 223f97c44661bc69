//! Third-party clients against `peghole emulate`, unmodified: SDU ur_rtde's
//! `RTDEReceiveInterface` reads the pose the emulator serves and its `RTDEControlInterface`
//! drives the arm with its own control script; urx reads the secondary port's 10 Hz state
//! and sends its scripts there; pynetft (netft-cpp) streams and biases wrenches;
//! `RTDEReceiveInterface.getFtRawWrench()` reads the emulated e-Series sensor (`--sensor ur`).
//! All come from PyPI into `.venv` (tests/peers/requirements.txt); a missing venv or module
//! fails the test loudly. The Robotiq FT 300 stream has no client on PyPI: its peer is our own
//! script written the way the common ROS nodes read port 63351
//! (tests/peers/robotiq_ft300_stream.py).
//!
//! Each test serves on its own loopback address because ur_rtde and urx fix the UR ports and
//! the Net F/T box's 49152 is the peers' default.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use peghole_emulator::KinematicArm;

mod robot_rig;

/// Standard gravity (the kinematic arm's 1 kg tool weighs this many newtons).
const G: f64 = 9.806_65;

fn python() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let py = root.join(".venv/bin/python");
    assert!(
        py.exists(),
        "peer tests need the Python venv at {}: create it with \
         `python3 -m venv .venv && .venv/bin/pip install -r tests/peers/requirements.txt` \
         at the repository root",
        py.display()
    );
    py
}

struct Emulate(Child);

impl Drop for Emulate {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `peghole emulate` and waits for its ready line.
fn emulate(args: &[&str]) -> Emulate {
    let mut child = Command::new(env!("CARGO_BIN_EXE_peghole"))
        .arg("emulate")
        .args(args)
        .args(["--duration-s", "120"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("peghole emulate starts");
    let stdout = child.stdout.take().expect("stdout piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let guard = Emulate(child);
    match rx.recv_timeout(Duration::from_secs(30)) {
        Ok(line) if line.contains("ready on") => guard,
        other => panic!("peghole emulate did not report ready: {other:?}"),
    }
}

/// `peghole emulate --kinematic` on `host`, its Net F/T HTTP page on `http_port`.
fn emulate_kinematic(host: &str, http_port: &str, extra: &[&str]) -> Emulate {
    let mut args = vec![
        "--host",
        host,
        "--kinematic",
        "--netft-http-port",
        http_port,
    ];
    args.extend_from_slice(extra);
    emulate(&args)
}

/// The `pose` list a peer printed.
fn pose_of(out: &serde_json::Value) -> Vec<f64> {
    out["pose"]
        .as_array()
        .unwrap_or_else(|| panic!("no pose list: {out}"))
        .iter()
        .map(f)
        .collect()
}

/// The kinematic arm's resting pose as UR writes it: x, y, z, rotation vector.
fn default_pose() -> Vec<f64> {
    let p = KinematicArm::default_pose();
    let (t, r) = (p.translation.vector, p.rotation.scaled_axis());
    vec![t.x, t.y, t.z, r.x, r.y, r.z]
}

/// Runs a peer script with a timeout (ur_rtde blocks forever without data) and parses the
/// JSON object it prints.
fn run_peer(script: &str, args: &[&str], timeout: Duration) -> serde_json::Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/peers")
        .join(script);
    let mut child = Command::new(python())
        .arg(&path)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    let start = Instant::now();
    loop {
        match child.try_wait().expect("wait on python") {
            Some(_) => break,
            None if start.elapsed() > timeout => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("collect output");
                panic!(
                    "{script} timed out after {timeout:?}\nstdout: {}\nstderr: {}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    let out = child.wait_with_output().expect("collect output");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{script} failed ({}); if a module is missing, reinstall the venv: \
         `.venv/bin/pip install -r tests/peers/requirements.txt`\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    let line = stdout.lines().last().unwrap_or("");
    serde_json::from_str(line)
        .unwrap_or_else(|e| panic!("{script} printed no JSON ({e}): {stdout}\nstderr: {stderr}"))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn ur_rtde_receive_interface_reads_the_served_pose() {
    let _e = emulate_kinematic("127.0.0.21", "18021", &[]);
    let out = run_peer(
        "ur_rtde_receive.py",
        &["127.0.0.21"],
        Duration::from_secs(30),
    );
    // The idle kinematic arm does not move: the pose is exact, bit for bit through RTDE.
    assert_eq!(pose_of(&out), default_pose(), "actual_TCP_pose: {out}");
    assert!(f(&out["timestamp"]) >= 40.0);
    assert_eq!(out["robot_mode"], 7);
    assert_eq!(out["safety_mode"], 1);
    assert_eq!(out["runtime_state"], 1, "no program: STOPPED");
    // 1 s of polling every 10 ms sees the stream move (500 Hz).
    assert!(
        out["distinct_timestamps"].as_u64().is_some_and(|n| n > 20),
        "{out}"
    );
}

#[test]
fn pynetft_streams_and_biases_wrenches() {
    let _e = emulate_kinematic("127.0.0.22", "18022", &[]);
    let out = run_peer(
        "pynetft_stream.py",
        &["127.0.0.22", "18022"],
        Duration::from_secs(30),
    );
    assert_eq!(out["product"], "Emulated Net F/T (peghole)");
    assert_eq!(out["force_unit"], "N");
    assert!(out["n_before"].as_u64().is_some_and(|n| n >= 100), "{out}");
    assert!(out["n_after"].as_u64().is_some_and(|n| n >= 50), "{out}");
    let before: Vec<f64> = out["before"]
        .as_array()
        .expect("mean")
        .iter()
        .map(f)
        .collect();
    let after: Vec<f64> = out["after"]
        .as_array()
        .expect("mean")
        .iter()
        .map(f)
        .collect();
    // 1 kg tool hanging from a downward flange: +G along z_sensor, 1 µN count resolution.
    assert!((before[2] - G).abs() < 1e-6, "before bias {before:?}");
    assert!(
        before[..2]
            .iter()
            .chain(&before[3..])
            .all(|w| w.abs() < 1e-6),
        "{before:?}"
    );
    assert!(after.iter().all(|w| w.abs() < 1e-6), "after bias {after:?}");
    for counter in [
        "lost",
        "malformed",
        "ft_stalls",
        "ft_backward",
        "device_errors",
    ] {
        assert_eq!(out[counter], 0, "{counter}: {out}");
    }
}

#[test]
fn ur_rtde_receive_interface_works_with_a_cb3_personality() {
    // 3.15: ur_rtde asks for 125 Hz and its 57-name list (docs/protocols.md §1.8).
    let _e = emulate_kinematic("127.0.0.23", "18023", &["--cb3"]);
    let out = run_peer(
        "ur_rtde_receive.py",
        &["127.0.0.23"],
        Duration::from_secs(30),
    );
    assert_eq!(pose_of(&out)[..3], default_pose()[..3], "{out}");
    assert_eq!(out["robot_mode"], 7);
    // 125 Hz polled every 10 ms for 1 s.
    assert!(
        out["distinct_timestamps"].as_u64().is_some_and(|n| n > 20),
        "{out}"
    );
}

#[test]
fn ur_rtde_control_interface_drives_and_stops_the_arm() {
    // ur_rtde uploads its own rtde_control script; the emulator runs it by its register
    // handshake (src/emulate/ur_rtde_control.rs).
    let _e = emulate_kinematic("127.0.0.24", "18024", &[]);
    let out = run_peer(
        "ur_rtde_control.py",
        &["127.0.0.24"],
        Duration::from_secs(60),
    );
    assert_eq!(out["runtime_state_before"], 2, "script running: {out}");
    assert_eq!(out["speedl_ok"], true, "{out}");
    assert_eq!(out["speed_stop_ok"], true, "{out}");
    assert_eq!(out["watchdog_ok"], true, "{out}");
    // speedL at 0.02 m/s: the arm moved at that speed, and rose for roughly the 0.5 s sleep
    // (less the calls' own latency on a loaded machine).
    assert!(
        (f(&out["speed_z_while_moving"]) - 0.02).abs() < 1e-9,
        "{out}"
    );
    let rise = f(&out["rise_m"]);
    assert!((0.004..0.013).contains(&rise), "rise {rise} m: {out}");
    // speedStop returns once the arm is at rest: nothing moves afterwards.
    assert!(f(&out["drift_after_stop_m"]).abs() < 1e-9, "{out}");
    // moveL blocks until the arm is at rest on the target.
    assert_eq!(out["movel_ok"], true, "{out}");
    assert!(f(&out["movel_error_m"]) < 1e-4, "{out}");
    assert_eq!(out["runtime_state_after"], 1, "stopScript ends it: {out}");
}

#[test]
fn a_timed_fault_fires_for_a_ur_rtde_client() {
    // The fault clock starts with ur_rtde's control script as with peghole's: a protective
    // stop scheduled 0.5 s in reaches RTDEReceiveInterface.
    let _e = emulate_kinematic("127.0.0.29", "18029", &["--protective-stop-after-s", "0.5"]);
    let out = run_peer(
        "ur_rtde_timed_fault.py",
        &["127.0.0.29"],
        Duration::from_secs(60),
    );
    assert_eq!(out["protective_stopped"], true, "{out}");
    assert_eq!(out["safety_mode"], 3, "PROTECTIVE_STOP: {out}");
}

#[test]
fn urx_reads_the_secondary_state_and_drives_the_arm() {
    let _e = emulate_kinematic("127.0.0.25", "18025", &[]);
    let out = run_peer("urx_secondary.py", &["127.0.0.25"], Duration::from_secs(60));
    assert_eq!(out["running"], true, "urx calls the robot running: {out}");
    // Big-endian doubles in the cartesian-info sub-package: the pose is exact.
    assert_eq!(pose_of(&out), default_pose(), "{out}");
    assert_eq!(out["program_running_during"], true, "{out}");
    // speedl at 0.02 m/s for t_min = 0.5 s: 10 mm, less the ramps.
    let rise = f(&out["rise_m"]);
    assert!((0.008..0.0105).contains(&rise), "rise {rise} m: {out}");
    assert!(f(&out["drift_after_stop_m"]).abs() < 1e-9, "{out}");
    assert_eq!(out["program_running_after"], false, "{out}");
}

/// Six numbers a peer printed under `key`.
fn six(out: &serde_json::Value, key: &str) -> Vec<f64> {
    let v: Vec<f64> = out[key]
        .as_array()
        .unwrap_or_else(|| panic!("no {key} list: {out}"))
        .iter()
        .map(f)
        .collect();
    assert_eq!(v.len(), 6, "{key}: {out}");
    v
}

#[test]
fn ur_rtde_reads_the_e_series_sensor_with_the_tool_weight_in_it() {
    let _e = emulate_kinematic("127.0.0.26", "18026", &["--sensor", "ur"]);
    let out = run_peer(
        "ur_rtde_ft_raw.py",
        &["127.0.0.26"],
        Duration::from_secs(30),
    );
    assert!(
        out.get("ft_raw_error").is_none(),
        "5.12: ur_rtde asks for it: {out}"
    );
    let raw = six(&out, "ft_raw_wrench");
    assert!(raw.iter().all(|w| w.is_finite()), "{raw:?}");
    // The flange points down: the 1 kg tool pulls along +z of the sensor (the rest is the
    // rounding of a half-turn rotation, ~1e-15).
    let want = [0.0, 0.0, G, 0.0, 0.0, 0.0];
    assert!(
        raw.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
        "{raw:?}: {out}"
    );
    // actual_TCP_force is payload-compensated: the tool's weight is not in it.
    assert_eq!(six(&out, "actual_tcp_force"), vec![0.0; 6], "{out}");
}

#[test]
fn ur_rtde_on_a_5_8_controller_does_not_get_ft_raw_wrench() {
    // ur_rtde 1.6.5 requests ft_raw_wrench only from 5.9 on, so it connects to a 5.8
    // controller (which would answer NOT_FOUND) and its getter raises instead.
    let _e = emulate_kinematic(
        "127.0.0.27",
        "18027",
        &["--sensor", "ur", "--controller-version", "5.8.0"],
    );
    let out = run_peer(
        "ur_rtde_ft_raw.py",
        &["127.0.0.27"],
        Duration::from_secs(30),
    );
    assert_eq!(out["controller_connected"], true, "{out}");
    let err = out["ft_raw_error"]
        .as_str()
        .unwrap_or_else(|| panic!("getFtRawWrench worked on 5.8: {out}"));
    assert!(err.contains("ft_raw_wrench"), "{err}");
}

#[test]
fn an_ft300_ros_style_client_parses_the_robotiq_stream_and_zeroes_it() {
    let _e = emulate_kinematic("127.0.0.28", "18028", &["--sensor", "robotiq"]);
    let out = run_peer(
        "robotiq_ft300_stream.py",
        &["127.0.0.28", "63351", "63350"],
        Duration::from_secs(30),
    );
    assert_eq!(out["bad_tuples"], 0, "{out}");
    // 100 Hz for 0.5 s; a loaded machine delays, the emulator catches up.
    assert!(out["n_before"].as_u64().is_some_and(|n| n >= 25), "{out}");
    assert!(out["n_after"].as_u64().is_some_and(|n| n >= 25), "{out}");
    let before = six(&out, "before");
    // 0.01 N resolution: the 1 kg tool reads 9.81 N on z.
    assert!((before[2] - 9.81).abs() < 1e-9, "{before:?}");
    assert!(
        before[..2]
            .iter()
            .chain(&before[3..])
            .all(|w| w.abs() < 1e-9),
        "{before:?}"
    );
    let after = six(&out, "after");
    assert!(after.iter().all(|w| w.abs() < 0.005), "zeroed: {after:?}");
    // A reader that keeps up gets one tuple per recv (what the naive nodes rely on).
    assert!(
        out["single_tuple_recvs"].as_u64().is_some_and(|n| n > 0),
        "{out}"
    );
}

/// `calibrate --robot --cell` sets the controller's payload after its fit; ur_rtde's
/// `getPayload()` / `getPayloadCog()` read back exactly what the report says was sent (the
/// emulator applies the script line and serves RTDE `payload` and `payload_cog`), and the
/// mass is the simulated tool's within 1 % (the calibration's accuracy, cli_calibrate_robot.rs).
#[test]
fn ur_rtde_reads_back_the_payload_calibrate_sets() {
    let host = "127.0.0.27";
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = peghole_scenario::Scenario::default();
    let cell = robot_rig::write_cell(&scenario, dir.path());
    let _emulator = robot_rig::start_emulator(host, 240.0, ["--sensor", "ati"]);
    let before = run_peer("ur_rtde_payload.py", &[host], Duration::from_secs(30));
    assert_eq!(f(&before["mass_kg"]), 0.0, "no payload before: {before}");
    let mut args: Vec<&str> = vec![
        "calibrate",
        "--robot",
        host,
        "--ft",
        host,
        "--netft-tcp-port",
        "49151",
        "--poses",
        "8",
        "--lift-m",
        "0.3",
        "--max-speed",
        "0.3",
        "--max-rot-speed-deg",
        "90",
        "--settle-s",
        "0.3",
        "--measure-s",
        "0.2",
        "--json",
        "--no-log",
        "--cell",
        cell.to_str().expect("utf-8 path"),
    ];
    args.extend(robot_rig::LOADED_MACHINE_LIMITS);
    let out = Command::new(env!("CARGO_BIN_EXE_peghole"))
        .args(&args)
        .output()
        .expect("calibrate runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "calibrate failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(&stdout).expect("calibrate --json");
    let payload = &report["payload"];
    assert_eq!(payload["command"], "set_target_payload", "{payload}");
    let mass = f(&payload["mass_kg"]);
    let truth = scenario.sim.tool.mass_kg;
    assert!(
        (mass - truth).abs() < 0.01 * truth,
        "mass {mass} vs {truth}"
    );
    let cog: Vec<f64> = payload["cog_in_flange_m"]
        .as_array()
        .expect("cog")
        .iter()
        .map(f)
        .collect();
    // The emulator applies the script as it arrives; poll until the peer sees it.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let read = run_peer("ur_rtde_payload.py", &[host], Duration::from_secs(30));
        let read_cog: Vec<f64> = read["cog_m"]
            .as_array()
            .expect("cog")
            .iter()
            .map(f)
            .collect();
        if f(&read["mass_kg"]) == mass && read_cog == cog {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "ur_rtde reads {read}, calibrate sent {payload}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}
