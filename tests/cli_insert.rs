//! `peghole insert` and `peghole sweep` through the real binary: the default simulated
//! insertion succeeds, the log holds every cycle, the printed scenario reads back, and bad
//! flags and bad scenarios fail with errors that name the problem.

use std::path::Path;

use assert_cmd::Command;
use peghole_scenario::Scenario;
use serde_json::Value;

fn peghole() -> Command {
    Command::cargo_bin("peghole").expect("the peghole binary is built")
}

fn json_of(output: &std::process::Output) -> Value {
    serde_json::from_slice(&output.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}):\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        )
    })
}

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write temp file");
    path
}

#[test]
fn default_insertion_succeeds_and_logs_every_cycle() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("run.mcap");
    let output = peghole()
        .args(["insert", "--sim", "--json", "--log"])
        .arg(&log)
        .output()
        .expect("runs");
    let j = json_of(&output);
    assert_eq!(output.status.code(), Some(0), "{j:#}");
    assert_eq!(j["success"], true, "{j:#}");

    let scenario = Scenario::default();
    assert_eq!(j["outcome"], "inserted", "{j:#}");
    // Insertion depth counts from where the tip met the surface (the chamfer, here).
    let inserted = j["final_depth_m"].as_f64().expect("final_depth_m");
    assert!(inserted >= scenario.task.target_depth_m, "{inserted}");
    let surface = j["surface_depth_m"].as_f64().expect("a surface was met");
    let depth = j["final_tip_depth_m"].as_f64().expect("final_tip_depth_m");
    assert!((depth - surface - inserted).abs() < 1e-12, "{j:#}");
    // The wrist spring deflects under the 10 N push, so the true tip lags the flange-based
    // estimate by F/k_z ≈ 10 N / 5e3 N/m = 2 mm at most (less while friction carries part).
    let true_depth = j["true_depth_m"].as_f64().expect("true_depth_m");
    let k_z = scenario.sim.wrist.linear_stiffness_n_per_m[2];
    assert!(true_depth <= depth + 1e-4, "{true_depth} vs {depth}");
    assert!(true_depth > depth - 20.0 / k_z, "{true_depth} vs {depth}");

    let names: Vec<&str> = j["phases"]
        .as_array()
        .expect("phases")
        .iter()
        .map(|p| p["name"].as_str().expect("name"))
        .collect();
    assert_eq!(names.first(), Some(&"approach"), "{names:?}");
    assert_eq!(names.last(), Some(&"done"), "{names:?}");
    assert!(names.contains(&"orientation_adjustment"), "{names:?}");
    // Spans are contiguous and ordered.
    let phases = j["phases"].as_array().expect("phases");
    for pair in phases.windows(2) {
        assert_eq!(pair[0]["end_s"], pair[1]["start_s"], "{pair:?}");
    }

    // Below the controller's abort limit, and above the contact threshold.
    let max_force = j["max_force_n"].as_f64().expect("max_force_n");
    assert!(max_force > scenario.task.contact_force_n, "{max_force}");
    assert!(
        max_force < scenario.controller.limits.abort_force_n(),
        "{max_force}"
    );

    let steps = j["steps"].as_u64().expect("steps");
    let sim_time = j["sim_time_s"].as_f64().expect("sim_time_s");
    assert!((sim_time - (steps - 1) as f64 * scenario.sim.solver.dt_s).abs() < 1e-9);
    assert!(j["wall_time_s"].as_f64().expect("wall") > 0.0);
    assert!(j["realtime_factor"].as_f64().expect("rtf") > 0.0);

    assert_eq!(j["log"]["dropped"], 0, "{j:#}");
    assert_eq!(j["log"]["cycles_written"].as_u64(), Some(steps));
    let file = peghole_log::read::LogFile::open(&log).expect("log opens");
    let cycles = file.cycles().expect("cycles decode");
    assert_eq!(cycles.len() as u64, steps);
    assert!(cycles.windows(2).all(|w| w[1].cycle == w[0].cycle + 1));
    let last = cycles.last().expect("cycles");
    assert!((last.depth_m - depth).abs() < 1e-12);
}

#[test]
fn human_output_has_the_timeline_and_the_verdict() {
    let output = peghole()
        .args(["insert", "--sim", "--no-log"])
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{text}");
    for needle in [
        "approach",
        "done",
        "peak force",
        "final force",
        "depth",
        "INSERTED",
        "real time",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

#[test]
fn printed_scenario_parses_back_to_the_default() {
    let output = peghole()
        .args(["insert", "--sim", "--print-scenario"])
        .output()
        .expect("runs");
    assert!(output.status.success());
    let text = String::from_utf8(output.stdout).expect("utf-8");
    let parsed = Scenario::from_toml_str(&text).expect("the printed scenario is valid");
    let default = Scenario::default();
    assert_eq!(parsed.sim, default.sim);
    assert_eq!(parsed.task, default.task);
    assert_eq!(parsed.controller.gains, default.controller.gains);
    assert_eq!(parsed.controller.setpoint, default.controller.setpoint);

    // Fed back with --scenario, it prints the same text.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = write(dir.path(), "default.toml", &text);
    let again = peghole()
        .args(["insert", "--sim", "--print-scenario", "--scenario"])
        .arg(&path)
        .output()
        .expect("runs");
    assert!(again.status.success());
    assert_eq!(String::from_utf8(again.stdout).expect("utf-8"), text);
}

#[test]
fn bad_scenarios_fail_with_the_key_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases = [
        (
            "unknown.toml",
            "[task]\napproach_sped_m_per_s = 0.01\n",
            "approach_sped_m_per_s",
        ),
        (
            "negative-clearance.toml",
            "[sim.geometry]\npeg_diameter_m = 0.0252\nhole_diameter_m = 0.0251\n",
            "geometry.hole_diameter_m",
        ),
        (
            "negative-hole.toml",
            "[sim.geometry]\nhole_diameter_m = -0.0251\n",
            "geometry.hole_diameter_m",
        ),
        ("bad-task.toml", "[task]\ntimeout_s = 0\n", "task.timeout_s"),
        ("not-toml.toml", "[task\n", "invalid scenario"),
    ];
    for (name, text, needle) in cases {
        let path = write(dir.path(), name, text);
        let output = peghole()
            .args(["insert", "--sim", "--no-log", "--scenario"])
            .arg(&path)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{name}: {stderr}");
        assert!(stderr.contains(needle), "{name}: {stderr}");
        assert!(stderr.starts_with("error: "), "{name}: {stderr}");
    }
    let output = peghole()
        .args([
            "insert",
            "--sim",
            "--scenario",
            "/nonexistent/scenario.toml",
        ])
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("/nonexistent/scenario.toml"));
}

#[test]
fn bad_flags_are_refused() {
    // No plant.
    let output = peghole()
        .args(["insert", "--no-log"])
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--sim"));
    // --robot without the cell geometry refuses before anything connects (nothing listens
    // on 127.0.0.1's robot ports here: a connect attempt would fail with another message).
    let output = peghole()
        .args(["insert", "--robot", "127.0.0.1", "--ft", "127.0.0.1"])
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("without the cell geometry") && stderr.contains("peghole teach"),
        "{stderr}"
    );
    // A cell file that lacks a key is refused too: a robot run takes nothing from a default.
    let dir = tempfile::tempdir().expect("tempdir");
    let partial = write(
        dir.path(),
        "partial.toml",
        "[cell.hole_in_base]\ntranslation_m = [0.4, 0.0, 0.1]\nrotation_vector_rad = [3.14159, 0.0, 0.0]\n",
    );
    let output = peghole()
        .args([
            "insert",
            "--robot",
            "127.0.0.1",
            "--ft",
            "127.0.0.1",
            "--cell",
        ])
        .arg(&partial)
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("tip_in_flange"), "{stderr}");
    // With a cell but without a calibration it refuses as well.
    let cell = write(
        dir.path(),
        "cell.toml",
        "[cell]\nsensor_origin_in_flange_m = [0.0, 0.0, 0.012]\n[cell.hole_in_base]\ntranslation_m = [0.4, 0.0, 0.1]\nrotation_vector_rad = [3.14159, 0.0, 0.0]\n[cell.tip_in_flange]\ntranslation_m = [0.0, 0.0, 0.2]\nrotation_vector_rad = [0.0, 0.0, 0.0]\n",
    );
    let output = peghole()
        .args([
            "insert",
            "--robot",
            "127.0.0.1",
            "--ft",
            "127.0.0.1",
            "--cell",
        ])
        .arg(&cell)
        .output()
        .expect("runs");
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("calibration"));
    // Usage errors (clap): --robot without --ft, --sim with --robot, --log with --no-log.
    for args in [
        &["insert", "--robot", "127.0.0.1"][..],
        &["insert", "--sim", "--robot", "h", "--ft", "h"],
        &["insert", "--sim", "--log", "x.mcap", "--no-log"],
        &["insert", "--sim", "--seed", "minus-one"],
    ] {
        let output = peghole().args(args).output().expect("runs");
        assert!(!output.status.success(), "{args:?}");
        assert!(!output.stderr.is_empty(), "{args:?}");
    }
    // A real-time priority outside SCHED_FIFO's 1..=99 is a usage error that names the flag.
    for p in ["0", "100"] {
        let output = peghole()
            .args(["insert", "--robot", "h", "--ft", "h", "--rt-priority", p])
            .output()
            .expect("runs");
        assert_eq!(output.status.code(), Some(1), "--rt-priority {p}");
        assert!(
            String::from_utf8_lossy(&output.stderr).contains("--rt-priority"),
            "--rt-priority {p}"
        );
    }
}

#[test]
fn a_hole_beyond_the_search_radius_ends_hole_not_found_with_exit_2() {
    // 9 mm off the axis, no chamfer: the tip lands on the flat top face, the moment about it
    // says nothing (docs/insertion-cells.md: the face's support surrounds the tip beyond
    // 1.1 mm), the search spirals out to its 6 mm radius and gives up with "hole not found" —
    // not a false success, not a hang, and the wrist compressed on the surface is not
    // reported as depth.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = write(
        dir.path(),
        "off.toml",
        "[sim.geometry]\nchamfer_m = 0.0\n[sim.initial]\nlateral_error_in_base_m = [0.009, 0.0]\n",
    );
    let output = peghole()
        .args(["insert", "--sim", "--json", "--no-log", "--scenario"])
        .arg(&path)
        .output()
        .expect("runs");
    let j = json_of(&output);
    assert_eq!(output.status.code(), Some(2), "{j:#}");
    assert_eq!(j["success"], false);
    assert_eq!(j["outcome"], "hole_not_found", "{j:#}");
    assert!(
        j["failure"]
            .as_str()
            .expect("failure")
            .contains("hole not found"),
        "{j:#}"
    );
    assert!(
        j["search_time_s"].as_f64().expect("search time") > 1.0,
        "{j:#}"
    );
    assert!(
        j["final_depth_m"].as_f64().expect("depth").abs() < 5e-4,
        "{j:#}"
    );
    assert!(
        j["true_depth_m"].as_f64().expect("true depth") < 1e-4,
        "{j:#}"
    );
    assert_eq!(
        j["phases"]
            .as_array()
            .and_then(|p| p.last())
            .map(|p| &p["name"]),
        Some(&Value::from("failed"))
    );
}

#[test]
fn a_peg_beside_an_unchamfered_hole_searches_and_inserts() {
    // 1, 2 and 2.5 mm off the axis of a hole with no chamfer: left alone the peg would sit on
    // the surface; the moment about the tip steers it, or the search finds the hole, and it
    // inserts.
    let dir = tempfile::tempdir().expect("tempdir");
    for lateral_mm in [1.0, 2.0, 2.5] {
        let path = write(
            dir.path(),
            "off.toml",
            &format!(
                "[sim.geometry]\nchamfer_m = 0.0\n[sim.initial]\nlateral_error_in_base_m = [{}, 0.0]\n",
                lateral_mm * 1e-3
            ),
        );
        let output = peghole()
            .args(["insert", "--sim", "--json", "--no-log", "--scenario"])
            .arg(&path)
            .output()
            .expect("runs");
        let j = json_of(&output);
        assert_eq!(output.status.code(), Some(0), "{lateral_mm} mm: {j:#}");
        assert_eq!(j["outcome"], "inserted", "{lateral_mm} mm: {j:#}");
        assert!(
            j["true_depth_m"].as_f64().expect("true depth") >= 0.025,
            "{lateral_mm} mm: {j:#}"
        );
    }
}

#[test]
fn tilted_and_horizontal_holes_insert_in_simulation() {
    // The hole where [cell] puts it, in any orientation: 30° from vertical at a non-default
    // position, and horizontal (gravity across the bore axis). Approach, alignment, depth and
    // every frame follow the taught hole frame.
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, cell) in [
        (
            "tilted",
            "[cell.hole_in_base]\ntranslation_m = [0.40, 0.12, 0.08]\nrotation_vector_rad = [3.0345439, 0.0, -0.8131001]\n",
        ),
        (
            "horizontal",
            "[cell.hole_in_base]\ntranslation_m = [0.55, 0.0, 0.25]\nrotation_vector_rad = [0.0, 1.5707963267948966, 0.0]\n",
        ),
    ] {
        let path = write(dir.path(), &format!("{name}.toml"), cell);
        let output = peghole()
            .args(["insert", "--sim", "--json", "--no-log", "--scenario"])
            .arg(&path)
            .output()
            .expect("runs");
        let j = json_of(&output);
        assert_eq!(output.status.code(), Some(0), "{name}: {j:#}");
        assert_eq!(j["outcome"], "inserted", "{name}: {j:#}");
        let true_depth = j["true_depth_m"].as_f64().expect("true depth");
        assert!(true_depth >= 0.025, "{name}: {j:#}");
        assert!(
            j["final_tilt_deg"].as_f64().expect("tilt") < 0.5,
            "{name}: {j:#}"
        );
    }
}

#[test]
fn sweep_reports_rates_and_forces() {
    let output = peghole()
        .args([
            "sweep",
            "--sim",
            "--n",
            "2",
            "--json",
            "--tilt-max-deg",
            "1.0",
            "--lateral-max-mm",
            "0.3",
        ])
        .output()
        .expect("runs");
    let j = json_of(&output);
    assert_eq!(output.status.code(), Some(0), "{j:#}");
    assert_eq!(j["n"], 2);
    assert_eq!(j["runs"].as_array().map(Vec::len), Some(2));
    let successes = j["successes"].as_u64().expect("successes");
    assert!((j["success_rate"].as_f64().expect("rate") - successes as f64 / 2.0).abs() < 1e-12);
    assert!(
        j["peak_force"]["max_n"].as_f64().expect("max")
            >= j["peak_force"]["p50_n"].as_f64().expect("p50")
    );
    // Not a terminal: no progress bar escape codes on stderr.
    assert!(!String::from_utf8_lossy(&output.stderr).contains('\u{1b}'));

    let bad = peghole()
        .args([
            "sweep",
            "--sim",
            "--n",
            "2",
            "--friction-min",
            "0.6",
            "--friction-max",
            "0.2",
        ])
        .output()
        .expect("runs");
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--friction-min"));
}
