//! The independent reader: Python `mcap`, `mcap-ros2-support` and `mcap-protobuf-support`
//! (`tests/peers/requirements.txt`, installed in `.venv` by `.ci/run`) open a log with CRC
//! validation and decode every channel (`tests/peers/validate_mcap.py`).

mod log_fixture;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: the MCAP peer test needs the Python test peers. Run `.ci/run`, or \
         `python3 -m venv .venv && .venv/bin/pip install -r tests/peers/requirements.txt`",
        python.display()
    );
    python
}

fn validate(file: &Path, expect_cycles: u64) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/validate_mcap.py");
    let out = Command::new(python())
        .arg(script)
        .arg(file)
        .arg("--expect-cycles")
        .arg(expect_cycles.to_string())
        .output()
        .expect("run the Python validator");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // A missing package is a broken environment, not a verdict on the file.
    assert!(
        !stderr.contains("ModuleNotFoundError"),
        "the Python test peers are not installed in .venv: run \
         `.venv/bin/pip install -r tests/peers/requirements.txt`\n{stderr}"
    );
    out
}

#[test]
fn python_mcap_readers_validate_and_decode_a_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    log_fixture::write_run(&path, 2500);
    let out = validate(&path, 2500);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "validator failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for topic in [
        "/ft/raw",
        "/ft/compensated",
        "/control/cycle",
        "/tf",
        "/scene",
        "/log",
        "/calib/sample",
    ] {
        assert!(stdout.contains(topic), "{topic} missing from\n{stdout}");
    }
}

#[test]
fn python_validator_rejects_damaged_logs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    log_fixture::write_run(&path, 2500);
    let bytes = std::fs::read(&path).unwrap();

    // Wrong expectation: the validator really compares counts.
    assert!(!validate(&path, 2499).status.success());

    let truncated = dir.path().join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = validate(&truncated, 2500);
    assert!(!out.status.success(), "a truncated file passed");

    let corrupt = dir.path().join("corrupt.mcap");
    let mut flipped = bytes.clone();
    let i = flipped.len() / 2;
    flipped[i] ^= 0x55;
    std::fs::write(&corrupt, &flipped).unwrap();
    assert!(
        !validate(&corrupt, 2500).status.success(),
        "a corrupted file passed"
    );
}
