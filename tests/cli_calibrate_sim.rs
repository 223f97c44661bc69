//! `peghole calibrate --sim` and `--from-log`, through the real binary: the simulated cell is
//! calibrated from a pose plan, the samples are logged, and re-fitting them from the log gives the
//! same calibration.

use std::process::Command;

use serde_json::Value;

fn peghole() -> Command {
    Command::new(env!("CARGO_BIN_EXE_peghole"))
}

fn json_of(output: &std::process::Output) -> Value {
    assert!(
        output.status.success(),
        "exit {:?}\nstderr: {}",
        output.status.code(),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("stdout is JSON")
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {v:#}"))
}

#[test]
fn sim_calibration_identifies_the_truth_and_replays_from_its_log() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("cal.mcap");
    let out = dir.path().join("cal.json");
    let sim = json_of(
        &peghole()
            .args(["calibrate", "--sim", "--json", "--seed", "3", "--log"])
            .arg(&log)
            .arg("-o")
            .arg(&out)
            .output()
            .expect("runs"),
    );
    let truth = &sim["truth"];
    assert_eq!(sim["samples_used"].as_u64(), Some(24), "{sim:#}");
    // Each identified parameter within 5 of its own standard errors (plus 1e-9 for exact zeros).
    for key in ["gravity_n", "mass_kg", "mounting_angle_rad"] {
        let (got, want, se) = (num(&sim, key), num(truth, key), num(&sim["std_err"], key));
        assert!(
            (got - want).abs() <= 5.0 * se + 1e-9,
            "{key}: {got} vs true {want} (std err {se})"
        );
    }
    for key in ["bias_force", "centroid_m"] {
        for i in 0..3 {
            let (got, want, se) = (
                sim[key][i].as_f64().expect("number"),
                truth[key][i].as_f64().expect("number"),
                sim["std_err"][key][i].as_f64().expect("number"),
            );
            assert!(
                (got - want).abs() <= 5.0 * se + 1e-9,
                "{key}[{i}]: {got} vs true {want} (std err {se})"
            );
        }
    }
    // The -o file is the calibration `insert --calibration` reads.
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("-o written")).expect("JSON");
    assert_eq!(written["gravity_n"], sim["gravity_n"]);

    // Re-fit from the log: the same 24 samples, the same parameters.
    let replay = json_of(
        &peghole()
            .args(["calibrate", "--json", "--from-log"])
            .arg(&log)
            .output()
            .expect("runs"),
    );
    assert_eq!(replay["samples_used"], sim["samples_used"]);
    for key in ["gravity_n", "mounting_angle_rad"] {
        let (a, b) = (num(&replay, key), num(&sim, key));
        // Same samples, same solver: equal up to the quaternion's round trip through the log.
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{key}: {a} vs {b}"
        );
    }
}

#[test]
fn from_log_rejects_a_file_that_is_not_mcap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bogus = dir.path().join("not.mcap");
    std::fs::write(&bogus, "tcp_rx,tcp_ry\n1,2\n").expect("write");
    let output = peghole()
        .args(["calibrate", "--from-log"])
        .arg(&bogus)
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("not.mcap"), "{stderr}");
}

#[test]
fn from_log_rejects_a_log_without_calibration_samples() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("insert.mcap");
    let insert = peghole()
        .args(["insert", "--sim", "--json", "--log"])
        .arg(&log)
        .output()
        .expect("runs");
    assert!(
        insert.status.success(),
        "{}",
        String::from_utf8_lossy(&insert.stderr)
    );
    let output = peghole()
        .args(["calibrate", "--from-log"])
        .arg(&log)
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("calib"), "{stderr}");
}
