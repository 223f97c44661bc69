//! The diagnostics subscriber (issue 12, item 7): `tracing` events reach stderr at the level
//! `-v`/`-q`/`RUST_LOG` set and, while a run log is open, its `/log` channel. A protective stop
//! raised by the emulator mid-run is shown on stderr and logged as a safety-mode change; `-qq`
//! silences stderr but not the log; stdout stays the command's JSON; a bad `RUST_LOG` is an
//! error naming it.

use std::process::Command;
use std::time::Duration;

mod signal_rig;

use peghole_scenario::Scenario;
use signal_rig::{
    Run, insert_command, log_info_ok, log_lines, start_emulator, write_scenario,
    write_sim_calibration,
};

fn peghole() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_peghole"));
    c.env_remove("RUST_LOG");
    c
}

/// `insert --robot` against an emulator on `host` that raises a protective stop 0.5 s into the
/// program, with `extra` flags appended; returns stderr and the log's `/log` lines.
fn protective_stop_run(host: &str, extra: &[&str]) -> (String, Vec<String>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = Scenario::default();
    let scenario_path = write_scenario(&scenario, dir.path());
    let calibration = write_sim_calibration(&scenario, dir.path());
    let _emulator = start_emulator(host, 60.0, ["--protective-stop-after-s", "0.5"]);
    let log = dir.path().join("stop.mcap");
    // `-v`, `-q` are global flags: after the subcommand's as well as before.
    let mut command = insert_command(host, &calibration, &scenario_path, &log);
    command.args(extra).env_remove("RUST_LOG");
    let (status, stderr) = Run::spawn(command).wait(Duration::from_secs(60));
    // A fault: an error (exit 1), not a task that ran and failed.
    assert_eq!(status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("PROTECTIVE_STOP"), "stderr: {stderr}");
    log_info_ok(&log);
    (stderr, log_lines(&log))
}

#[test]
fn a_protective_stop_is_shown_on_stderr_and_logged_on_the_log_channel() {
    let (stderr, lines) = protective_stop_run("127.0.0.84", &[]);
    // The plant's event, at warning level: shown by default.
    let shown = stderr
        .lines()
        .find(|l| l.contains("safety mode changed"))
        .unwrap_or_else(|| panic!("no safety-mode event on stderr: {stderr}"));
    assert!(shown.contains("WARN"), "{shown}");
    assert!(shown.contains("to=PROTECTIVE_STOP"), "{shown}");
    assert!(shown.contains("from=NORMAL"), "{shown}");
    // The same event in the log, with the information events stderr did not show.
    let logged: Vec<&String> = lines
        .iter()
        .filter(|l| l.contains("safety mode changed"))
        .collect();
    assert_eq!(logged.len(), 1, "/log: {lines:#?}");
    assert!(logged[0].contains("peghole_robot"), "{}", logged[0]);
    assert!(logged[0].contains("to=PROTECTIVE_STOP"), "{}", logged[0]);
    assert!(
        lines
            .iter()
            .any(|l| l.contains("robot state at the start of the loop")),
        "/log: {lines:#?}"
    );
    assert!(
        !stderr.contains("robot state at the start of the loop"),
        "information shown at the default level: {stderr}"
    );
}

#[test]
fn quiet_silences_stderr_but_not_the_run_log() {
    let (stderr, lines) = protective_stop_run("127.0.0.85", &["-qq"]);
    assert!(!stderr.contains("safety mode changed"), "stderr: {stderr}");
    // The command's own error line is not a diagnostic: it is always printed.
    assert!(stderr.contains("error: "), "stderr: {stderr}");
    assert!(
        lines.iter().any(|l| l.contains("safety mode changed")),
        "/log: {lines:#?}"
    );
}

#[test]
fn verbose_and_rust_log_reach_stderr_while_stdout_stays_json() {
    // `-v` shows information events; stdout is still exactly the JSON report.
    let out = peghole()
        .args(["-v", "insert", "--sim", "--no-log", "--json"])
        .output()
        .expect("runs");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON alone");
    assert_eq!(j["success"], true);

    let bad = peghole()
        .env("RUST_LOG", "peghole=[loud")
        .args(["insert", "--sim", "--no-log"])
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(1), "{err}");
    assert!(err.contains("RUST_LOG"), "{err}");
    assert!(bad.stdout.is_empty());

    let both = peghole()
        .args(["-v", "-q", "log", "info", "nothing.mcap"])
        .output()
        .expect("runs");
    assert_eq!(both.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&both.stderr).contains("--quiet"));
}
