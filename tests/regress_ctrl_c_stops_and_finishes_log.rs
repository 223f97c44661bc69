//! Ctrl-C (SIGINT) mid-insertion during `peghole insert --robot` against `peghole emulate`
//! (which runs in real time): the arm is stopped where it was, the command exits 1 naming the
//! interruption and the signal, and the run log is a complete, readable MCAP file with every
//! cycle up to the interruption and the reason the run stopped.
//!
//! It used to send SIGINT after a fixed 3 s, which on a stalled machine could land before the
//! handler existed or after the run ended; it now waits until the controller reports the tip
//! inside the bore.

use std::time::Duration;

mod signal_rig;

use signal_rig::{
    ArmWatcher, Run, insert_command, log_info_ok, log_lines, send_signal, slow_insertion,
    start_emulator, tip_depth_m, wait_for_depth, write_scenario, write_sim_calibration,
};

/// Its own loopback address: the peers' fixed ports must not collide with other tests.
const HOST: &str = "127.0.0.81";

#[test]
fn ctrl_c_mid_insertion_stops_the_arm_and_finishes_the_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = slow_insertion();
    let scenario_path = write_scenario(&scenario, dir.path());
    let calibration = write_sim_calibration(&scenario, dir.path());
    let _emulator = start_emulator(
        HOST,
        120.0,
        [
            std::ffi::OsStr::new("--scenario"),
            scenario_path.as_os_str(),
        ],
    );
    let watcher = ArmWatcher::start(HOST);
    let log = dir.path().join("interrupted.mcap");
    let mut run = Run::spawn(insert_command(HOST, &calibration, &scenario_path, &log));

    let target = scenario.task.target_depth_m;
    let depth = wait_for_depth(
        &watcher,
        &mut run,
        &scenario,
        0.006,
        target - 0.005,
        Duration::from_secs(90),
    );
    send_signal(run.pid(), "INT");
    let (status, stderr) = run.wait(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");
    assert!(stderr.contains("SIGINT received"), "stderr: {stderr}");

    let stopped_at = watcher.wait_until_still(Duration::from_secs(10));
    let stopped_depth = tip_depth_m(&scenario, &stopped_at);
    assert!(
        stopped_depth >= depth - 1e-3 && stopped_depth < target,
        "signalled at {depth} m, stopped at {stopped_depth} m"
    );

    log_info_ok(&log);
    let info = peghole_log::read::info(&log).expect("the log is a complete MCAP file");
    assert!(info.is_complete(), "problems: {:?}", info.problems());
    let lines = log_lines(&log);
    assert!(
        lines
            .iter()
            .any(|l| l.contains("run stopped: interrupted by the user")),
        "/log: {lines:#?}"
    );
    let cycles = peghole_log::read::cycles(&log).expect("cycles");
    // Well over a second at 500 Hz, contiguous (checked by is_complete), ending in the bore.
    assert!(cycles.len() > 500, "only {} cycles logged", cycles.len());
    let last = cycles.last().expect("cycles");
    assert!(
        last.depth_m > 0.005,
        "the log ends at depth {} m",
        last.depth_m
    );
}
