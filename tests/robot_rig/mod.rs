//! What the `insert --robot` tests against `peghole emulate` share: the calibration a user would
//! bring, and the stall limits a loaded test machine needs.

// Each test binary uses a subset of these helpers.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use peghole_ft_calib::FitOptions;
use peghole_scenario::Scenario;
use peghole_scenario::{CalibSimOptions, calib_sim};

/// Stall and watchdog limits for `insert --robot` on a shared CI machine. The defaults (5 RTDE
/// cycles, 10 ms F/T, a 50 Hz controller watchdog) suit a real robot but trip on scheduling
/// hiccups of tens of ms here; the stall paths themselves are tested in `emulator_plant.rs`.
pub const LOADED_MACHINE_LIMITS: [&str; 6] = [
    "--rtde-stall-cycles",
    "250",
    "--ft-stall-ms",
    "500",
    "--watchdog-min-hz",
    "2",
];

/// Calibrates `scenario`'s simulated sensor (as `peghole calibrate --sim -o` would) and writes
/// the calibration JSON into `dir`, returning its path.
pub fn write_sim_calibration(scenario: &Scenario, dir: &Path) -> PathBuf {
    let mut sim =
        peghole_sim::Sim::new(&scenario.sim_config(), 0).expect("the scenario's cell builds");
    let cal = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .expect("calibrates")
    .report
    .calibration;
    let path = dir.join("cal.json");
    std::fs::write(&path, serde_json::to_string(&cal).expect("json")).expect("write");
    path
}

/// Writes `scenario`'s `[cell]` (what `peghole teach` would have taught for the emulated cell)
/// into `dir`, returning its path: `insert --robot` refuses to start without one.
pub fn write_cell(scenario: &Scenario, dir: &Path) -> PathBuf {
    #[derive(serde::Serialize)]
    struct CellFile<'a> {
        cell: &'a peghole_scenario::CellConfig,
    }
    let path = dir.join("cell.toml");
    let text = toml::to_string_pretty(&CellFile {
        cell: &scenario.cell,
    })
    .expect("toml");
    std::fs::write(&path, text).expect("write");
    path
}

/// A child process (an emulator, a `peghole` run) killed when the test ends, however it ends.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `peghole emulate` on `host` (its own loopback address: the peers fix ports 30004 and
/// 49152), without the HTTP page, for `duration_s`, with `extra` flags; returns once it has
/// printed its ready line.
pub fn start_emulator<I, S>(host: &str, duration_s: f64, extra: I) -> KillOnDrop
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let mut child = Command::new(env!("CARGO_BIN_EXE_peghole"))
        .args([
            "emulate",
            "--host",
            host,
            "--netft-http-port",
            "0",
            "--duration-s",
        ])
        .arg(duration_s.to_string())
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("emulator starts");
    let stdout = child.stdout.take().expect("piped stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("emulator prints its ready line");
    assert!(line.contains("ready"), "emulator said {line:?}");
    KillOnDrop(child)
}

/// The text of every `/log` message of an MCAP file (`foxglove.Log`, protobuf: its message
/// string is carried as plain UTF-8 bytes, so the lossy text of the record contains it).
pub fn log_lines(path: &Path) -> Vec<String> {
    let bytes = std::fs::read(path).expect("read the log");
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| m.expect("a readable message"))
        .filter(|m| m.channel.topic == "/log")
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .collect()
}

/// `peghole insert --robot --json` against `peghole emulate --scenario` of `scenario` on
/// `host`, with the calibration and the cell a user would bring (see above); the emulator gets
/// `emulator_flags` too, the insertion `extra`. Asserts that it exits 0 having inserted and
/// returns its JSON.
pub fn insert_robot_json(
    host: &str,
    scenario: &Scenario,
    emulator_flags: &[&str],
    extra: &[&str],
) -> serde_json::Value {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario_path = dir.path().join("scenario.toml");
    std::fs::write(&scenario_path, scenario.to_toml().expect("toml")).expect("write");
    let cal_path = write_sim_calibration(scenario, dir.path());
    let cell_path = write_cell(scenario, dir.path());
    let mut flags: Vec<&OsStr> = vec![OsStr::new("--scenario"), scenario_path.as_os_str()];
    flags.extend(emulator_flags.iter().map(OsStr::new));
    let _emulator = start_emulator(host, 120.0, flags);
    let output = assert_cmd::Command::cargo_bin("peghole")
        .expect("binary")
        .args(["insert", "--robot", host, "--ft", host])
        .args(["--netft-tcp-port", "49151", "--no-log", "--json"])
        .args(LOADED_MACHINE_LIMITS)
        .args(extra)
        .arg("--calibration")
        .arg(&cal_path)
        .arg("--cell")
        .arg(&cell_path)
        .timeout(std::time::Duration::from_secs(120))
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
    j
}
