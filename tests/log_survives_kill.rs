//! `kill -9` during `insert --sim` and `insert --robot` (issue #15, item 3): the log keeps every
//! complete chunk. `peghole log info` reads it (exit 2, "truncated"), with contiguous cycle
//! indices from 0 and at most one cut record at the end; the Python `NonSeekingReader` yields
//! the same messages before it stops at the cut (`SeekingReader` refuses the file: it needs the
//! footer); `peghole log recover` rewrites it with a summary, which the Python `SeekingReader`
//! reads with CRC validation, message for message, and `peghole log info` reads with the same
//! cycles. `log recover` refuses to write over its input.
//!
//! The run is killed once the log holds three complete chunks: polled, never after a fixed time.

mod signal_rig;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use peghole_log::read::LogFile;
use peghole_log::{CHUNK_MAX_BYTES, CHUNK_MAX_S};

use signal_rig::{Run, slow_insertion, start_emulator, write_scenario, write_sim_calibration};

/// Its own loopback address: the peers' fixed ports must not collide with other tests.
const HOST: &str = "127.0.0.91";

fn peghole() -> Command {
    Command::new(env!("CARGO_BIN_EXE_peghole"))
}

fn python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: this test needs the Python test peers. Run `.ci/run`, or \
         `python3 -m venv .venv && .venv/bin/pip install -r tests/peers/requirements.txt`",
        python.display()
    );
    python
}

/// Polls `log` until it holds `chunks` complete chunks spanning at least 3 × `CHUNK_MAX_S` of
/// log time (so chunks closed by the time bound, not only at phase changes, are among them;
/// panics if `run` exits first or after `timeout`), then kills the run with SIGKILL and waits.
fn kill_after_chunks(mut run: Run, log: &Path, chunks: usize, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = run.child().try_wait().expect("wait") {
            let (_, stderr) = run.wait(Duration::from_secs(5));
            panic!("the run ended ({status}) before it was killed:\n{stderr}");
        }
        // The file appears, then grows: a failed open is a file not yet written.
        let done = LogFile::open(log)
            .ok()
            .filter(|f| f.truncation().is_some_and(|t| t.chunks >= chunks))
            .and_then(|f| cycle_time_span_s(&f))
            .is_some_and(|span| span >= 3.0 * CHUNK_MAX_S);
        if done {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the log did not reach {chunks} chunks within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    run.child().kill().expect("SIGKILL");
    let (status, _) = run.wait(Duration::from_secs(10));
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&status),
        Some(9),
        "{status}"
    );
}

/// Time from the first to the last cycle record of `file`, s (None without cycles or on an
/// error).
fn cycle_time_span_s(file: &LogFile) -> Option<f64> {
    let mut range: Option<(f64, f64)> = None;
    file.for_each_cycle(|c| {
        range = Some(range.map_or((c.time_s, c.time_s), |(a, _)| (a, c.time_s)));
    })
    .ok()?;
    range.map(|(a, b)| b - a)
}

/// Everything the module doc promises about a killed run's log.
fn check_killed_log(dir: &Path, log: &Path) {
    let file = LogFile::open(log).expect("a killed run's log opens");
    let t = file.truncation().expect("no end magic: truncated").clone();
    // At most the open chunk is lost: what is cut is less than one chunk.
    assert!(
        t.cut_bytes() <= CHUNK_MAX_BYTES,
        "{} bytes cut",
        t.cut_bytes()
    );
    let info = file.info().expect("the complete chunks read");
    assert!(info.chunks >= 3, "{info:?}");
    let (first, last) = info.cycle_range.expect("cycles logged");
    assert_eq!(first, 0);
    assert!(info.cycle_gaps.is_empty(), "{:?}", info.cycle_gaps);
    assert_eq!(info.cycles, last + 1);

    let out = peghole().args(["log", "info"]).arg(log).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{stdout}");
    let truncated_line = format!(
        "check        FAILED: truncated: no summary, {} complete chunks, {} messages, the last {} \
         bytes cut mid-record",
        info.chunks,
        info.message_count,
        t.cut_bytes()
    );
    assert!(stdout.contains(&truncated_line), "{stdout}");
    assert!(
        stdout.contains(&format!(
            "cycles       {} (0 .. {last}), contiguous",
            info.cycles
        )),
        "{stdout}"
    );

    // OUT == IN, by the same path and through `..`, is refused and leaves the input alone.
    let before = std::fs::read(log).unwrap();
    let parent = log.parent().unwrap();
    let dotted = parent
        .join("..")
        .join(parent.file_name().unwrap())
        .join(log.file_name().unwrap());
    for same in [log.to_path_buf(), dotted] {
        let out = peghole()
            .args(["log", "recover"])
            .arg(log)
            .arg(&same)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("is the input file"),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        std::fs::read(log).unwrap(),
        before,
        "the input was modified"
    );

    let recovered = dir.join("recovered.mcap");
    let out = peghole()
        .args(["log", "recover", "--json"])
        .arg(log)
        .arg(&recovered)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["messages"], info.message_count);
    assert_eq!(report["cut_bytes"], t.cut_bytes());
    assert_eq!(report["damage"], serde_json::Value::Null);

    let again = LogFile::open(&recovered).unwrap();
    assert!(again.truncation().is_none());
    let again = again.info().unwrap();
    assert_eq!(
        (again.message_count, again.cycles, again.cycle_range),
        (info.message_count, info.cycles, info.cycle_range)
    );

    let out = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/read_killed_mcap.py"))
        .arg(log)
        .arg(&recovered)
        .output()
        .expect("run the Python readers");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let n = info.message_count;
    eprintln!(
        "killed log: {} bytes, {} complete chunks, {} cycles over {:.3} s, {} messages, {} bytes \
         cut; Python: {py}",
        t.file_len,
        info.chunks,
        info.cycles,
        cycle_time_span_s(&file).unwrap_or(0.0),
        n,
        t.cut_bytes()
    );
    let killed = &py["killed"];
    assert_eq!(killed["non_seeking"]["messages"], n, "{py:#}");
    if t.cut_bytes() > 0 {
        assert!(killed["non_seeking"]["error"].is_string(), "{py:#}");
    }
    // Without a footer the seeking reader finds no summary to start from.
    assert!(killed["seeking"]["error"].is_string(), "{py:#}");
    let seeking = &py["recovered"]["seeking"];
    assert_eq!(seeking["error"], serde_json::Value::Null, "{py:#}");
    assert_eq!(seeking["messages"], n, "{py:#}");
    assert_eq!(seeking["summary_messages"], n, "{py:#}");
    assert_eq!(
        py["recovered"]["stream"]["error"],
        serde_json::Value::Null,
        "{py:#}"
    );
}

#[test]
fn kill_9_during_insert_sim_keeps_every_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    // The simulator runs faster than real time: ten times the slow insertion's damping along
    // the tool axis (F_d/B_d ≈ 0.4 mm/s) keeps it inserting for the task's 60 s timeout.
    let mut slower = slow_insertion();
    let g = slower.controller.gains;
    let mut damping = g.damping();
    damping[2] *= 10.0;
    slower.controller.gains =
        peghole_admittance::Gains::new(g.mass(), damping, g.stiffness()).unwrap();
    let scenario = write_scenario(&slower, dir.path());
    let log = dir.path().join("sim.mcap");
    let run = Run::spawn({
        let mut c = peghole();
        c.args(["insert", "--sim", "--scenario"])
            .arg(&scenario)
            .arg("--log")
            .arg(&log);
        c
    });
    kill_after_chunks(run, &log, 3, Duration::from_secs(240));
    check_killed_log(dir.path(), &log);
}

#[test]
fn kill_9_during_insert_robot_keeps_every_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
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
    let log = dir.path().join("robot.mcap");
    let run = Run::spawn(signal_rig::insert_command(
        HOST,
        &calibration,
        &scenario_path,
        &log,
    ));
    // The emulator runs in real time: three chunks are about 3 × CHUNK_MAX_S of the run.
    let timeout = Duration::from_secs_f64(60.0 + 10.0 * CHUNK_MAX_S);
    kill_after_chunks(run, &log, 3, timeout);
    check_killed_log(dir.path(), &log);
}
