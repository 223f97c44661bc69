//! Ctrl-C during `peghole insert --robot` (against `peghole emulate`, which runs in real time):
//! the arm is stopped, the command exits 1 naming the interruption, and the run log is a
//! complete, readable MCAP file with every cycle up to the interruption.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use peghole::scenario::Scenario;

mod robot_rig;

/// Its own loopback address: the peers' fixed ports must not collide with other tests.
const HOST: &str = "127.0.0.63";

fn peghole() -> Command {
    Command::new(env!("CARGO_BIN_EXE_peghole"))
}

#[test]
fn ctrl_c_mid_approach_stops_the_arm_and_finishes_the_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A slow approach (0.5 mm/s from 40 mm up): the run is still approaching when Ctrl-C comes.
    let mut scenario = Scenario::default();
    scenario.sim.initial.tip_height_m = 0.04;
    scenario.task.approach_speed_m_per_s = 0.0005;
    let scenario_path = dir.path().join("slow.toml");
    std::fs::write(&scenario_path, scenario.to_toml().expect("toml")).expect("write");
    let cal_path = robot_rig::write_sim_calibration(&scenario, dir.path());

    let _emulator = robot_rig::start_emulator(
        HOST,
        60.0,
        [
            std::ffi::OsStr::new("--scenario"),
            scenario_path.as_os_str(),
        ],
    );

    let log = dir.path().join("interrupted.mcap");
    let insert = peghole()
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
        .args(["--calibration"])
        .arg(&cal_path)
        .arg("--scenario")
        .arg(&scenario_path)
        .arg("--cell")
        .arg(&scenario_path)
        .arg("--log")
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("insert starts");
    let pid = insert.id();
    let insert = robot_rig::KillOnDrop(insert);
    // Well into the approach (80 s long), well after start-up.
    std::thread::sleep(Duration::from_secs(3));
    let status = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "the run ended before Ctrl-C");
    let started = Instant::now();
    let mut insert = insert;
    let output = loop {
        if let Some(status) = insert.0.try_wait().expect("wait") {
            break status;
        }
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "insert did not stop within 10 s of Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    if let Some(mut e) = insert.0.stderr.take() {
        use std::io::Read as _;
        let _ = e.read_to_string(&mut stderr);
    }
    assert_eq!(output.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");

    let info = peghole_log::read::info(&log).expect("the log is a complete MCAP file");
    assert!(info.is_complete(), "problems: {:?}", info.problems());
    let cycles = peghole_log::read::cycles(&log).expect("cycles");
    // 3 s at 500 Hz, less start-up: hundreds of cycles, contiguous (checked by is_complete).
    assert!(cycles.len() > 500, "only {} cycles logged", cycles.len());
}
