//! What the stop-signal tests share: a slow insertion over `peghole emulate`, an independent RTDE
//! client that watches the emulated arm (so "mid-insertion" and "stopped" are read from the
//! controller, not from peghole's own account), and readers for the run log's `/log` lines.
//!
//! Every wait polls until a deadline: the CI machine's CPUs stall for 100–250 ms at a time.

// Each test binary uses a subset of these helpers.
#![allow(dead_code)]

#[path = "../robot_rig/mod.rs"]
mod robot_rig;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_scenario::Scenario;
use peghole_spatial::ur_pose_to_isometry;
use peghole_ur_io::RtdeClient;

pub use robot_rig::{KillOnDrop, LOADED_MACHINE_LIMITS, start_emulator, write_sim_calibration};

/// The default cell with the insertion slowed down: 2400 N·s/m of damping along the tool axis
/// makes the free insertion speed F_d/B_d = 10 N / 2400 N·s/m ≈ 4.2 mm/s, so the 25 mm insertion
/// lasts about 6 s — seconds of "mid-insertion" to catch, even on a stalling machine.
pub fn slow_insertion() -> Scenario {
    let mut s = Scenario::default();
    let g = &s.controller.gains;
    let mut damping = g.damping();
    damping[2] = 2400.0;
    s.controller.gains =
        peghole_admittance::Gains::new(g.mass(), damping, g.stiffness()).expect("valid gains");
    s
}

/// Depth of the peg tip below the hole entry along the hole axis, m, from a flange pose as the
/// controller reports it (`actual_TCP_pose`, zero TCP offset).
pub fn tip_depth_m(scenario: &Scenario, tcp_pose: &[f64; 6]) -> f64 {
    let base_from_flange = ur_pose_to_isometry(tcp_pose);
    let tip_in_base =
        base_from_flange * scenario.sim.flange_from_tip() * nalgebra::Point3::origin();
    let tip_in_hole = scenario.sim.base_from_hole().inverse() * tip_in_base;
    tip_in_hole.z
}

/// The newest state the watcher read.
#[derive(Debug, Clone, Copy)]
pub struct ArmSample {
    pub tcp_pose: [f64; 6],
    pub tcp_speed: [f64; 6],
    pub received: Instant,
}

impl ArmSample {
    /// Linear speed of the flange, m/s.
    pub fn linear_speed_m_per_s(&self) -> f64 {
        let v = &self.tcp_speed;
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }
}

/// A second RTDE client on the emulator (as a cell's monitoring PC would be), reading the
/// flange pose and speed at 50 Hz on its own thread.
pub struct ArmWatcher {
    latest: Arc<Mutex<Option<ArmSample>>>,
    closing: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl ArmWatcher {
    pub fn start(host: &str) -> ArmWatcher {
        let latest = Arc::new(Mutex::new(None));
        let closing = Arc::new(AtomicBool::new(false));
        let (l, c, host) = (Arc::clone(&latest), Arc::clone(&closing), host.to_owned());
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("runtime");
            rt.block_on(async move {
                let t = Duration::from_secs(5);
                let mut client = RtdeClient::connect(&host, 30004, t)
                    .await
                    .expect("the watcher connects to the emulator's RTDE port");
                client.negotiate_v2().await.expect("RTDE v2");
                let recipe = client
                    .setup_outputs(50.0, &["actual_TCP_pose", "actual_TCP_speed"])
                    .await
                    .expect("the watcher's recipe");
                client.start().await.expect("start");
                while !c.load(Ordering::Relaxed) {
                    let Ok(Ok(data)) = tokio::time::timeout(t, client.recv_data()).await else {
                        return;
                    };
                    let Ok(values) = recipe.decode(&data.payload) else {
                        return;
                    };
                    let (Some(pose), Some(speed)) =
                        (values[0].as_vector6d(), values[1].as_vector6d())
                    else {
                        return;
                    };
                    *l.lock().expect("watcher lock") = Some(ArmSample {
                        tcp_pose: pose,
                        tcp_speed: speed,
                        received: Instant::now(),
                    });
                }
            });
        });
        ArmWatcher {
            latest,
            closing,
            thread: Some(thread),
        }
    }

    pub fn latest(&self) -> Option<ArmSample> {
        *self.latest.lock().expect("watcher lock")
    }

    /// Waits until the flange has stood still (below 0.1 mm/s) in every sample for 0.5 s, and
    /// returns its pose then; panics after `timeout`.
    pub fn wait_until_still(&self, timeout: Duration) -> [f64; 6] {
        let deadline = Instant::now() + timeout;
        let mut still_since: Option<Instant> = None;
        loop {
            if let Some(s) = self.latest() {
                if s.linear_speed_m_per_s() < 1e-4 {
                    let since = *still_since.get_or_insert(s.received);
                    if s.received.duration_since(since) >= Duration::from_millis(500) {
                        return s.tcp_pose;
                    }
                } else {
                    still_since = None;
                }
            }
            assert!(
                Instant::now() < deadline,
                "the arm is still moving {timeout:?} after the stop: {:?}",
                self.latest()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for ArmWatcher {
    fn drop(&mut self) {
        self.closing.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A child whose stderr is collected on a thread (so a full pipe never blocks it).
pub struct Run {
    pub child: KillOnDrop,
    stderr: Option<JoinHandle<String>>,
}

impl Run {
    pub fn spawn(mut command: Command) -> Run {
        let mut child = command
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("peghole starts");
        let mut pipe = child.stderr.take().expect("piped stderr");
        let stderr = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = pipe.read_to_string(&mut text);
            text
        });
        Run {
            child: KillOnDrop(child),
            stderr: Some(stderr),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.0.id()
    }

    pub fn child(&mut self) -> &mut Child {
        &mut self.child.0
    }

    /// Waits for the exit (panics after `timeout`) and returns the status and all of stderr.
    pub fn wait(mut self, timeout: Duration) -> (ExitStatus, String) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.0.try_wait().expect("wait") {
                break status;
            }
            assert!(
                Instant::now() < deadline,
                "peghole did not exit within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let stderr = self
            .stderr
            .take()
            .expect("stderr reader")
            .join()
            .expect("stderr reader");
        (status, stderr)
    }
}

/// `peghole insert --robot` against the emulator on `host`, with the loaded-machine limits, the
/// calibration and scenario given, logging to `log`.
pub fn insert_command(host: &str, calibration: &Path, scenario: &Path, log: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_peghole"));
    c.args([
        "insert",
        "--robot",
        host,
        "--ft",
        host,
        "--netft-tcp-port",
        "49151",
    ])
    .args(LOADED_MACHINE_LIMITS)
    .arg("--calibration")
    .arg(calibration)
    .arg("--scenario")
    .arg(scenario)
    // The scenario's [cell] is the emulated cell's: what teaching it would give.
    .arg("--cell")
    .arg(scenario)
    .arg("--log")
    .arg(log)
    .stdin(Stdio::null());
    c
}

/// Writes `scenario` into `dir` and returns the path.
pub fn write_scenario(scenario: &Scenario, dir: &Path) -> PathBuf {
    let path = dir.join("cell.toml");
    std::fs::write(&path, scenario.to_toml().expect("toml")).expect("write scenario");
    path
}

/// Polls the watcher until the tip is between `from_m` and `to_m` deep in the hole (panics if
/// `run` exits first or after `timeout`); returns the depth seen.
pub fn wait_for_depth(
    watcher: &ArmWatcher,
    run: &mut Run,
    scenario: &Scenario,
    from_m: f64,
    to_m: f64,
    timeout: Duration,
) -> f64 {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = run.child().try_wait().expect("wait") {
            panic!("insert exited ({status}) before it was {from_m} m deep");
        }
        if let Some(s) = watcher.latest() {
            let depth = tip_depth_m(scenario, &s.tcp_pose);
            if depth >= from_m {
                assert!(
                    depth < to_m,
                    "the tip went from above {from_m} m to {depth} m between two looks"
                );
                return depth;
            }
        }
        assert!(
            Instant::now() < deadline,
            "the tip did not reach {from_m} m within {timeout:?}: {:?}",
            watcher.latest()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends `signal` (`TERM`, `INT`, `HUP`) to `pid`.
pub fn send_signal(pid: u32, signal: &str) {
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .expect("kill runs");
    assert!(
        status.success(),
        "kill -{signal} {pid} failed: the run had ended"
    );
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

/// `peghole log info FILE` succeeds (the file is complete: every chunk, the summary, the `run`
/// metadata, contiguous cycles), and returns its output.
pub fn log_info_ok(path: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_peghole"))
        .args(["log", "info"])
        .arg(path)
        .output()
        .expect("log info runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "log info: {text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The whole check of a stop signal mid-insertion: `peghole insert --robot` on a slow insertion
/// over the emulator on `host`; once the controller reports the tip 6 mm inside the bore (past
/// the 0.5 mm chamfer and the 2 mm the wrist gives under F_d, well short of the 25 mm target),
/// `kill -<signal>`; then exit 1 naming the interruption and `signal_name`, the arm standing
/// still where the signal found it, `peghole log info` OK, `/log` saying why the run stopped,
/// and the logged cycles ending inside the bore.
pub fn signal_mid_insertion_stops_the_arm_and_finishes_the_log(
    host: &str,
    signal: &str,
    signal_name: &str,
) {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario = slow_insertion();
    let scenario_path = write_scenario(&scenario, dir.path());
    let calibration = write_sim_calibration(&scenario, dir.path());
    let _emulator = start_emulator(
        host,
        120.0,
        [
            std::ffi::OsStr::new("--scenario"),
            scenario_path.as_os_str(),
        ],
    );
    let watcher = ArmWatcher::start(host);
    let log = dir.path().join("interrupted.mcap");
    let mut run = Run::spawn(insert_command(host, &calibration, &scenario_path, &log));

    let target = scenario.task.target_depth_m;
    let depth = wait_for_depth(
        &watcher,
        &mut run,
        &scenario,
        0.006,
        target - 0.005,
        Duration::from_secs(90),
    );
    send_signal(run.pid(), signal);
    let (status, stderr) = run.wait(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");
    assert!(
        stderr.contains(&format!("{signal_name} received")),
        "stderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "stderr: {stderr}");

    // The arm stands still where the signal found it: inside the bore, short of the target.
    let stopped_at = watcher.wait_until_still(Duration::from_secs(10));
    let stopped_depth = tip_depth_m(&scenario, &stopped_at);
    assert!(
        stopped_depth >= depth - 1e-3 && stopped_depth < target,
        "signalled at {depth} m, stopped at {stopped_depth} m"
    );

    // The log is complete (what `peghole log info` checks) and says why it stopped.
    log_info_ok(&log);
    let info = peghole_log::read::info(&log).expect("the log reads");
    assert!(info.is_complete(), "problems: {:?}", info.problems());
    let lines = log_lines(&log);
    assert!(
        lines
            .iter()
            .any(|l| l.contains("run stopped: interrupted by the user")),
        "/log: {lines:#?}"
    );
    let cycles = peghole_log::read::cycles(&log).expect("cycles");
    // Over a second at 500 Hz, contiguous (checked by is_complete), ending in the bore.
    assert!(cycles.len() > 500, "only {} cycles logged", cycles.len());
    let last = cycles.last().expect("cycles were logged");
    assert!(
        last.depth_m > 0.005,
        "the log ends at depth {} m",
        last.depth_m
    );
}
