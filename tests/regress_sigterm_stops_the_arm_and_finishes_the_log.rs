//! Regression (issue 12): SIGTERM — `kill`, `systemctl stop`, a cluster or container runtime
//! stopping the job — used to kill `peghole insert --robot` outright, leaving the arm to the
//! controller's watchdog and the run log without its summary. It must be handled like Ctrl-C:
//! mid-insertion over `peghole emulate`, the arm is stopped, the command exits 1 naming the
//! interruption and the signal, and the log is complete and says why the run stopped.

use std::time::Duration;

mod signal_rig;

use signal_rig::{ArmWatcher, Run, log_info_ok, send_signal, start_emulator};

/// Its own loopback address: the peers' fixed ports must not collide with other tests.
const HOST: &str = "127.0.0.83";

#[test]
fn sigterm_mid_insertion_stops_the_arm_exits_1_and_finishes_the_log() {
    signal_rig::signal_mid_insertion_stops_the_arm_and_finishes_the_log(HOST, "TERM", "SIGTERM");
}

/// Another loopback address for the calibration run.
const CAL_HOST: &str = "127.0.0.82";

/// SIGHUP (the terminal closed) during `peghole calibrate --robot`, the other command that
/// moves the arm, while it lifts the tool: stopped short of the lift, exit 1 naming the signal,
/// a complete log, and no calibration file written.
#[test]
fn sighup_mid_calibration_drive_stops_the_arm_and_finishes_the_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    let _emulator = start_emulator(CAL_HOST, 120.0, std::iter::empty::<&str>());
    let watcher = ArmWatcher::start(CAL_HOST);
    let parked = loop {
        if let Some(s) = watcher.latest() {
            break s.tcp_pose;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (cal, log) = (dir.path().join("cal.json"), dir.path().join("cal.mcap"));
    let lift_m = 0.3;
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_peghole"));
    command
        .args(["calibrate", "--robot", CAL_HOST, "--ft", CAL_HOST])
        .args([
            "--netft-tcp-port",
            "49151",
            "--poses",
            "8",
            "--keep-payload",
        ])
        // 0.3 m at 0.05 m/s: six seconds of lifting to catch.
        .args(["--lift-m", &lift_m.to_string(), "--max-speed", "0.05"])
        .args(signal_rig::LOADED_MACHINE_LIMITS)
        .arg("-o")
        .arg(&cal)
        .arg("--log")
        .arg(&log)
        .stdin(std::process::Stdio::null());
    let mut run = Run::spawn(command);

    // Mid-drive, read from the controller: the flange 30 mm above where it was parked.
    let deadline = std::time::Instant::now() + Duration::from_secs(90);
    loop {
        if let Some(status) = run.child().try_wait().expect("wait") {
            panic!("calibrate exited ({status}) before the arm moved");
        }
        if watcher
            .latest()
            .is_some_and(|s| s.tcp_pose[2] - parked[2] > 0.03)
        {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the arm did not lift within 90 s: {:?}",
            watcher.latest()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    send_signal(run.pid(), "HUP");
    // A closing terminal can deliver SIGHUP twice: the second must not cut the stop short. (It
    // may come after the exit on a fast run, so its `kill` may fail.)
    let _ = std::process::Command::new("kill")
        .args(["-HUP", &run.pid().to_string()])
        .status();
    let (status, stderr) = run.wait(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");
    assert!(stderr.contains("SIGHUP received"), "stderr: {stderr}");

    let stopped_at = watcher.wait_until_still(Duration::from_secs(10));
    let lifted = stopped_at[2] - parked[2];
    assert!(
        lifted > 0.03 && lifted < lift_m - 0.01,
        "stopped {lifted} m above the parked pose (lift {lift_m} m)"
    );
    log_info_ok(&log);
    assert!(
        !cal.exists(),
        "an interrupted calibration wrote {}",
        cal.display()
    );
}
