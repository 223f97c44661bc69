//! `--live` through the real binary, watched by real Foxglove WebSocket clients: the Node peer
//! `tests/peers/foxglove_live_client.mjs` (`@foxglove/ws-protocol`'s `FoxgloveClient` offering
//! `foxglove.websocket.v1`, and the `ws` package offering `foxglove.sdk.v1`) subscribes to
//! every channel of an `insert --sim --live --live-wait` run and must receive every cycle; a
//! client that leaves mid-run leaves the run and its log whole; a client that sends garbage is
//! dropped and the run goes on; addresses not on loopback, or in use, are refused before
//! anything runs. The peer needs Node and `npm ci --prefix tests/peers` (`.ci/run` does it);
//! without them these tests fail, saying so. Every wait polls until a deadline.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;

/// Long enough for a loaded 2-core machine whose CPUs stall 100–250 ms; a run is ~2 s.
const DEADLINE: Duration = Duration::from_secs(120);

/// Simulated seconds per wall second: the 1.8 s default insertion in about 0.9 s.
const PACE: &str = "2";

fn peghole() -> Command {
    Command::new(assert_cmd::cargo::cargo_bin("peghole"))
}

fn peers() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers")
}

/// The Node peer, or a loud failure saying how to install it.
fn node_client(url: &str, mode: &str, extra: &[&str]) -> Child {
    let module = peers().join("node_modules/@foxglove/ws-protocol/package.json");
    assert!(
        module.is_file(),
        "the live-view peer is not installed ({} is missing): run `npm ci --prefix tests/peers` \
         (Node 20+; .ci/run does it)",
        module.display()
    );
    Command::new("node")
        .arg(peers().join("foxglove_live_client.mjs"))
        .args([url, mode])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("cannot run `node` for the live-view peer ({e}): install Node 20+")
        })
}

/// A running `peghole` with its stderr read line by line on a thread.
struct Run {
    child: Child,
    stderr: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Run {
    fn start(args: &[&str]) -> Run {
        let mut child = peghole()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("peghole runs");
        let (tx, rx) = mpsc::channel();
        let stderr = child.stderr.take().expect("piped stderr");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Run {
            child,
            stderr: rx,
            seen: Vec::new(),
        }
    }

    /// The `ws://` URL from the `live view:` line on stderr.
    fn url(&mut self) -> String {
        let deadline = Instant::now() + DEADLINE;
        while Instant::now() < deadline {
            match self.stderr.recv_timeout(Duration::from_millis(100)) {
                Ok(line) => {
                    let found = line
                        .strip_prefix("live view: ")
                        .and_then(|rest| rest.split_whitespace().next())
                        .filter(|u| u.starts_with("ws://"))
                        .map(str::to_owned);
                    self.seen.push(line);
                    if let Some(url) = found {
                        return url;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        panic!("no `live view: ws://…` line on stderr: {:?}", self.seen);
    }

    /// Waits for the exit; returns (status, stdout JSON, all of stderr).
    fn finish(self) -> (std::process::ExitStatus, Value, String) {
        let (status, out, stderr) = self.finish_text();
        let json = serde_json::from_str(&out)
            .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {out}\nstderr:\n{stderr}"));
        (status, json, stderr)
    }

    /// Waits for the exit; returns (status, stdout, all of stderr).
    fn finish_text(mut self) -> (std::process::ExitStatus, String, String) {
        let status = wait(&mut self.child, "peghole");
        let mut out = String::new();
        std::io::Read::read_to_string(&mut self.child.stdout.take().unwrap(), &mut out).unwrap();
        // The reader thread ends at EOF, which follows the exit.
        let deadline = Instant::now() + DEADLINE;
        loop {
            match self.stderr.recv_timeout(Duration::from_millis(100)) {
                Ok(line) => self.seen.push(line),
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) if Instant::now() < deadline => {}
                Err(mpsc::RecvTimeoutError::Timeout) => panic!("stderr never closed"),
            }
        }
        (status, out, self.seen.join("\n"))
    }
}

fn wait(child: &mut Child, what: &str) -> std::process::ExitStatus {
    let deadline = Instant::now() + DEADLINE;
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what} did not exit within {DEADLINE:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The peer's summary line (its exit must be 0).
fn client_summary(mut child: Child) -> Value {
    let status = wait(&mut child, "the Node live-view client");
    let mut out = String::new();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stdout.take().unwrap(), &mut out).unwrap();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(
        status.success(),
        "the Node client failed ({status}): {err}\n{out}"
    );
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("client summary ({e}): {out}"))
}

fn live_run(log: &Path, extra: &[&str]) -> Run {
    let mut args = vec![
        "insert",
        "--sim",
        "--json",
        "--live",
        "127.0.0.1:0",
        "--live-wait",
    ];
    args.extend(["--pace", PACE, "--log"]);
    args.push(log.to_str().unwrap());
    args.extend(extra);
    Run::start(&args)
}

fn logged_cycles(log: &Path) -> Vec<u64> {
    let info = peghole_log::read::info(log).expect("the run log reads");
    assert!(info.is_complete(), "{:?}", info.problems());
    peghole_log::read::cycles(log)
        .expect("cycles read")
        .iter()
        .map(|r| r.cycle)
        .collect()
}

fn every_cycle_reaches(mode: &str, subprotocol: &str) {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let mut run = live_run(&log, &[]);
    let client = node_client(&run.url(), mode, &[]);
    let summary = client_summary(client);
    let (status, report, stderr) = run.finish();
    assert!(status.success(), "{status}: {stderr}");

    assert_eq!(summary["subprotocol"], subprotocol);
    assert_eq!(summary["server_name"], "peghole");
    let topics: Vec<&str> = summary["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap())
        .collect();
    for topic in [
        "/control/cycle",
        "/ft/raw",
        "/ft/compensated",
        "/tf",
        "/scene",
        "/log",
        "/calib/sample",
    ] {
        assert!(
            topics.contains(&topic),
            "{topic} not advertised: {topics:?}"
        );
    }
    let logged = logged_cycles(&log);
    let steps = report["steps"].as_u64().unwrap();
    assert_eq!(logged.len() as u64, steps, "the log has every cycle");
    let cycles: Vec<u64> = summary["cycles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .collect();
    assert_eq!(cycles, logged, "{mode}: every cycle, in order, as logged");
    let counts = &summary["counts"];
    assert_eq!(counts["/ft/raw"].as_u64(), Some(steps));
    assert_eq!(counts["/ft/compensated"].as_u64(), Some(steps));
    assert!(counts["/tf"].as_u64().unwrap() > 0 && counts["/scene"].as_u64().unwrap() > 0);
    assert!(
        counts["/log"].as_u64().unwrap() > 0,
        "phase changes on /log"
    );
    assert_eq!(summary["ft_frame_ids"], serde_json::json!(["ft_sensor"]));
    assert_eq!(
        summary["wrench_mismatches"], 0,
        "each /ft/raw is its cycle's wrench"
    );
    assert_eq!(
        summary["close_code"], 1000,
        "the server closes normally at the end"
    );
    assert_eq!(report["live_clients"], 1);
    assert_eq!(report["live_dropped"], 0);
    assert_eq!(report["live_garbage_clients"], 0);
}

#[test]
fn every_cycle_reaches_a_foxglove_websocket_v1_client() {
    every_cycle_reaches("websocket.v1", "foxglove.websocket.v1");
}

#[test]
fn every_cycle_reaches_a_foxglove_sdk_v1_client() {
    every_cycle_reaches("sdk.v1", "foxglove.sdk.v1");
}

#[test]
fn a_client_that_leaves_mid_run_leaves_the_run_and_its_log_whole() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let mut run = live_run(&log, &[]);
    let client = node_client(&run.url(), "websocket.v1", &["--close-after", "300"]);
    let summary = client_summary(client);
    let (status, report, stderr) = run.finish();
    assert!(status.success(), "{status}: {stderr}");
    assert_eq!(summary["closed_by_client"], true);
    let received = summary["cycles"].as_array().unwrap().len();
    let steps = report["steps"].as_u64().unwrap();
    assert!(
        received >= 300 && (received as u64) < steps,
        "received {received} of {steps}"
    );
    let logged = logged_cycles(&log);
    assert_eq!(
        logged,
        (0..steps).collect::<Vec<_>>(),
        "the log has every cycle"
    );
    assert_eq!(report["log"]["dropped"], 0);
}

#[test]
fn a_client_that_sends_garbage_is_dropped_and_logged_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let mut run = live_run(&log, &[]);
    let client = node_client(&run.url(), "sdk.v1", &["--garbage"]);
    let summary = client_summary(client);
    let (status, report, stderr) = run.finish();
    assert!(status.success(), "{status}: {stderr}");
    assert_eq!(summary["close_code"], 1008, "closed for a policy violation");
    assert_eq!(report["live_garbage_clients"], 1);
    assert!(
        stderr.contains("live view: dropped 127.0.0.1:")
            && stderr.contains("not a Foxglove WebSocket op"),
        "{stderr}"
    );
    assert_eq!(report["outcome"], "inserted");
    assert_eq!(
        logged_cycles(&log).len() as u64,
        report["steps"].as_u64().unwrap()
    );
}

#[test]
fn a_simulated_calibration_shows_every_pose_and_sample() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("cal.mcap");
    let mut run = Run::start(&[
        "calibrate",
        "--sim",
        "--json",
        "--live",
        "127.0.0.1:0",
        "--live-wait",
        "--pace",
        "20",
        "--log",
        log.to_str().unwrap(),
    ]);
    let summary = client_summary(node_client(&run.url(), "websocket.v1", &[]));
    let (status, report, stderr) = run.finish();
    assert!(status.success(), "{status}: {stderr}");
    let samples = peghole_log::read::calib_samples(&log).unwrap().len() as u64;
    assert_eq!(samples, 24, "the default plan");
    assert_eq!(summary["counts"]["/calib/sample"].as_u64(), Some(samples));
    assert_eq!(
        summary["counts"]["/control/cycle"].as_u64(),
        Some(samples),
        "one record per pose"
    );
    assert!(summary["counts"]["/tf"].as_u64().unwrap() >= 4);
    assert_eq!(report["live_clients"], 1);
    assert_eq!(report["live_dropped"], 0);
}

#[test]
fn the_emulator_shows_its_cell_live() {
    // Its own loopback address: the emulator's ports are fixed (30004, 49152, …).
    let mut run = Run::start(&[
        "emulate",
        "--host",
        "127.0.0.57",
        "--kinematic",
        "--live",
        "127.0.0.1:0",
        "--duration-s",
        "3",
    ]);
    let summary = client_summary(node_client(&run.url(), "sdk.v1", &[]));
    let (status, out, stderr) = run.finish_text();
    assert!(status.success(), "{status}: {stderr}");
    assert!(
        out.contains("peghole emulate: ready on 127.0.0.57"),
        "{out}"
    );
    let counts = &summary["counts"];
    for topic in ["/control/cycle", "/ft/raw", "/tf", "/scene"] {
        assert!(counts[topic].as_u64().unwrap_or(0) > 0, "{topic}: {counts}");
    }
    let cycles = summary["cycles"].as_array().unwrap();
    let first = cycles[0].as_u64().unwrap();
    assert!(
        cycles
            .iter()
            .enumerate()
            .all(|(i, c)| c.as_u64() == Some(first + i as u64)),
        "contiguous samples of the cell"
    );
    assert!(
        stderr.contains("live view served 1 clients, lost 0 messages"),
        "{stderr}"
    );
}

fn refused(args: &[&str], log: &Path) -> Output {
    let output = peghole()
        .args(["insert", "--sim", "--json", "--log"])
        .arg(log)
        .args(args)
        .output()
        .expect("peghole runs");
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    assert!(output.stdout.is_empty(), "no report: nothing ran");
    assert!(!log.exists(), "refused before the run log was created");
    output
}

#[test]
fn addresses_not_on_loopback_or_in_use_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");

    let out = refused(&["--live", "0.0.0.0:8765"], &log);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("0.0.0.0:8765") && err.contains("--allow-non-loopback"),
        "{err}"
    );

    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = held.local_addr().unwrap().to_string();
    let out = refused(&["--live", &addr], &log);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&addr) && err.to_lowercase().contains("in use"),
        "{err}"
    );

    for (flags, needle) in [
        (&["--live", "localhost"][..], "is not IP:PORT"),
        (&["--pace", "0"][..], "--pace must be"),
        (&["--pace", "NaN"][..], "--pace must be"),
        (&["--live-wait"][..], "--live"),
    ] {
        let output = peghole()
            .args(["insert", "--sim", "--log"])
            .arg(&log)
            .args(flags)
            .output()
            .unwrap();
        assert_eq!(output.status.code(), Some(1), "a bad flag: {flags:?}");
        let err = String::from_utf8_lossy(&output.stderr);
        assert!(err.contains(needle), "{flags:?}: {err}");
        assert!(!log.exists());
    }
}
