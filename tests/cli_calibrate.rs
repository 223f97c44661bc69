//! `peghole calibrate`, run as a user would: the real binary on CSV files.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use predicates::prelude::*;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn peghole() -> Command {
    Command::cargo_bin("peghole").expect("binary built")
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let out = peghole().args(args).output().expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn close(v: &serde_json::Value, expected: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - expected).abs() < 1e-9)
}

#[test]
fn golden_csv_gives_the_hand_computed_calibration() {
    let golden = data("calib-golden-6.csv");
    let j = json_of(&["calibrate", "--samples", golden.to_str().unwrap(), "--json"]);
    assert_eq!(j["model"], "paper", "{j}");
    assert!(close(&j["gravity_n"], 10.0), "{j}");
    assert!(close(&j["mass_kg"], 10.0 / 9.80665));
    for (k, e) in [(0, 1.0), (1, 2.0), (2, 3.0)] {
        assert!(close(&j["bias_force"][k], e));
    }
    for (k, e) in [(0, 0.1), (1, 0.2), (2, 0.3)] {
        assert!(close(&j["bias_torque"][k], e));
    }
    assert!(close(&j["centroid_m"][2], 0.1));
    assert!(close(&j["mounting_angle_rad"], 0.0));
    assert!(close(&j["rotation_sensor_from_wrist"][0][0], 1.0));
    assert!(close(&j["gravity_dir_in_base"][2], -1.0));
    assert_eq!(j["outliers"], serde_json::json!([]));
    assert_eq!(j["samples_used"], 6);
    for key in [
        "residual_rms_force_n",
        "residual_rms_torque_nm",
        "condition_number",
        "std_err",
    ] {
        assert!(!j[key].is_null(), "missing {key}");
    }
    for key in [
        "bias_force",
        "bias_torque",
        "gravity_n",
        "mass_kg",
        "centroid_m",
        "mounting_angle_rad",
        "rotation_sensor_from_wrist",
    ] {
        assert!(!j["std_err"][key].is_null(), "std_err lacks {key}");
    }
}

#[test]
fn readable_report_and_output_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("calib.json");
    peghole()
        .args(["calibrate", "--samples"])
        .arg(data("calib-golden-6.csv"))
        .arg("-o")
        .arg(&out)
        .assert()
        .success()
        .stdout(
            predicate::str::contains("tool weight G (N)")
                .and(predicate::str::contains("residual RMS")),
        );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("written")).expect("JSON");
    assert!(close(&j["gravity_n"], 10.0));
    // The written file is a loadable calibration.
    let c: peghole_ft_calib::Calibration =
        serde_json::from_value(j).expect("loads as a Calibration");
    assert!((c.gravity_n() - 10.0).abs() < 1e-9);
}

#[test]
fn every_model_flag_works_on_real_data() {
    let real = data("ftcal-axia80/samples-100.csv");
    for model in ["paper", "full", "auto"] {
        let j = json_of(&[
            "calibrate",
            "--samples",
            real.to_str().unwrap(),
            "--model",
            model,
            "--json",
        ]);
        if model != "auto" {
            assert_eq!(j["model"], model);
        }
        let rms = j["residual_rms_force_n"].as_f64().expect("number");
        assert!(rms > 0.0 && rms < 1.0, "{model}: {rms}");
    }
}

#[test]
fn plan_prints_n_rotation_vectors() {
    let out = peghole()
        .args(["calibrate", "--plan", "12"])
        .output()
        .expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).expect("utf8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "tcp_rx,tcp_ry,tcp_rz");
    assert_eq!(lines.len(), 13);
    for l in &lines[1..] {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
        assert_eq!(v.len(), 3);
    }
    let j = json_of(&["calibrate", "--plan", "12", "--json"]);
    assert_eq!(
        j["flange_rotation_vectors_in_base"]
            .as_array()
            .map(Vec::len),
        Some(12)
    );
    assert!(j["condition_number"].as_f64().is_some_and(|k| k < 100.0));
    peghole()
        .args(["calibrate", "--plan", "2"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("at least 4"));
}

/// Runs the command on `csv` with `-o` pointing at an existing file, and checks it fails
/// with `message` and leaves the file untouched.
fn fails_without_touching_output(csv: &str, message: &str) {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("in.csv");
    std::fs::write(&input, csv).expect("write input");
    let out = dir.path().join("out.json");
    std::fs::write(&out, "previous").expect("write output");
    peghole()
        .args(["calibrate", "--samples"])
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .assert()
        .failure()
        .code(1)
        .stderr(predicate::str::contains(message));
    assert_eq!(
        std::fs::read_to_string(&out).expect("still there"),
        "previous"
    );
    let leftovers = std::fs::read_dir(dir.path()).expect("dir").count();
    assert_eq!(leftovers, 2, "temporary file left behind");
}

fn golden_text() -> String {
    std::fs::read_to_string(data("calib-golden-6.csv")).expect("fixture")
}

#[test]
fn missing_column_is_named() {
    let text = golden_text().replace(",fz,", ",force_z,");
    fails_without_touching_output(&text, "missing column `fz`");
}

#[test]
fn unparsable_number_names_row_column_and_value() {
    let text = golden_text().replacen(",13,", ",1x3,", 1);
    fails_without_touching_output(
        &text,
        "data row 4 (line 6), column `fz`: \"1x3\" is not a number",
    );
}

#[test]
fn non_finite_number_names_row_column_and_value() {
    let text = golden_text().replacen(",-0.9,", ",NaN,", 1);
    fails_without_touching_output(
        &text,
        "data row 1 (line 3), column `tx`: \"NaN\" is not finite",
    );
}

/// The calibration JSON of `text` as a samples CSV.
fn calibration_of(text: &str) -> serde_json::Value {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("in.csv");
    std::fs::write(&input, text).expect("write input");
    json_of(&["calibrate", "--samples", input.to_str().unwrap(), "--json"])
}

#[test]
fn every_decimal_spelling_of_a_value_parses_to_it() {
    // The reader parses fields from bytes (fast-float2): each spelling a CSV export may use
    // for 13 and −0.9 must give exactly the golden calibration.
    let golden = calibration_of(&golden_text());
    for (thirteen, minus_point_nine) in [
        ("1.3e1", "-9e-1"),
        ("+13", "-.9"),
        ("13.", "-0.90"),
        ("13.000000000000000000000001", "-0.9E0"),
        ("\"13\"", " -0.9 "),
    ] {
        let text = golden_text()
            .replacen(",13,", &format!(",{thirteen},"), 1)
            .replacen(",-0.9,", &format!(",{minus_point_nine},"), 1);
        let j = calibration_of(&text);
        assert_eq!(j, golden, "{thirteen} / {minus_point_nine}");
    }
}

#[test]
fn malformed_numbers_are_refused_by_name() {
    for (value, what) in [
        ("1.3.0", "not a number"),
        ("0x0d", "not a number"),
        ("1 3", "not a number"),
        ("13e", "not a number"),
        ("", "not a number"),
        ("nan13", "not a number"),
        ("inf", "not finite"),
        ("-Infinity", "not finite"),
        ("1e400", "not finite"),
    ] {
        let text = golden_text().replacen(",13,", &format!(",{value},"), 1);
        fails_without_touching_output(
            &text,
            &format!("data row 4 (line 6), column `fz`: {value:?} is {what}"),
        );
    }
}

#[test]
fn too_few_samples_is_reported() {
    let text: String = golden_text()
        .lines()
        .take(3)
        .map(|l| format!("{l}\n"))
        .collect();
    fails_without_touching_output(
        &text,
        "too few samples for the paper model: 2 usable, at least 3",
    );
}

#[test]
fn degenerate_pose_set_is_reported() {
    // The same orientation six times, tiny changes in the readings.
    let mut text = String::from("tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n");
    for i in 0..6 {
        let e = 0.001 * i as f64;
        text.push_str(&format!("3.14159,0.001,0,{e},0,10,0,{e},0\n"));
    }
    fails_without_touching_output(&text, "degenerate pose set");
}

#[test]
fn unreadable_file_is_reported() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out.json");
    peghole()
        .args(["calibrate", "--samples"])
        .arg(dir.path().join("no-such.csv"))
        .arg("-o")
        .arg(&out)
        .assert()
        .failure()
        .code(1)
        .stderr(
            predicate::str::contains("cannot read samples file")
                .and(predicate::str::contains("no-such.csv")),
        );
    assert!(!out.exists());
}

#[test]
fn ragged_row_is_reported() {
    let text = format!("{}1,2,3\n", golden_text());
    fails_without_touching_output(&text, "data row 6");
}

/// A long recording with many contact samples: the readable report names the first 40
/// excluded rows and says how many more there are; `--json` lists every one.
#[test]
fn long_outlier_lists_are_shortened_in_the_readable_report_only() {
    use nalgebra::{UnitQuaternion, Vector3};
    use peghole_ft_calib::Calibration;
    let truth = Calibration::paper(
        peghole_ft_calib::Wrench::new(Vector3::new(1.0, -2.0, 3.0), Vector3::new(0.1, 0.0, -0.1)),
        12.0,
        Vector3::new(0.0, 0.003, 0.05),
        0.3,
    )
    .expect("valid");
    let mut text = String::from("tcp_x,tcp_y,tcp_z,tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n");
    let mut contacts = Vec::new();
    for i in 0..400usize {
        // A deterministic spread of orientations over the sphere (golden-angle spiral).
        let t = i as f64 + 0.5;
        let polar = (1.0 - 2.0 * t / 400.0).acos() * 0.9;
        let azimuth = t * 2.399_963;
        let rotation = UnitQuaternion::from_scaled_axis(
            Vector3::new(azimuth.cos(), azimuth.sin(), 0.0) * polar,
        ) * UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7 * t.sin());
        let mut w = truth.predicted_raw_in_sensor(&rotation);
        w.force += Vector3::new((t * 1.3).sin(), (t * 2.1).cos(), (t * 0.7).sin()) * 0.01;
        if i % 8 == 5 {
            w.force += Vector3::new(6.0, -4.0, 9.0);
            contacts.push(i);
        }
        let rv = rotation.scaled_axis();
        let a = w.to_array();
        text.push_str(&format!(
            "0,0,0,{},{},{},{},{},{},{},{},{}\n",
            rv.x, rv.y, rv.z, a[0], a[1], a[2], a[3], a[4], a[5]
        ));
    }
    assert_eq!(contacts.len(), 50);
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("long.csv");
    std::fs::write(&csv, text).expect("write csv");
    let csv = csv.to_str().expect("utf-8 path");

    let j = json_of(&["calibrate", "--samples", csv, "--json", "--model", "paper"]);
    let listed: Vec<usize> = j["outliers"]
        .as_array()
        .expect("outliers array")
        .iter()
        .map(|v| v.as_u64().expect("index") as usize)
        .collect();
    assert_eq!(listed, contacts, "{j}");

    let out = peghole()
        .args(["calibrate", "--samples", csv, "--model", "paper"])
        .output()
        .expect("runs");
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("50 outliers excluded") && stdout.contains("… and 10 more"),
        "{stdout}"
    );
    let row_41 = format!(", {},", contacts[40]);
    assert!(
        !stdout.contains(&row_41),
        "row 41 should not be listed: {stdout}"
    );
}
