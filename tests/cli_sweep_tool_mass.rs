//! `peghole sweep --tool-mass-min-kg/--tool-mass-max-kg`: each run draws its tool's mass from
//! the range, reports it, and is compensated with a calibration of that tool; `--print-run`
//! replays a run with the same mass and the same calibration; bad ranges name their flag.

use assert_cmd::Command;

mod sweep_rig;
use sweep_rig::{band_runs, sweep_json};

fn peghole() -> Command {
    Command::cargo_bin("peghole").expect("binary")
}

#[test]
fn a_sweep_draws_the_tool_mass_from_its_range_and_calibrates_for_it() {
    let j = sweep_json(&[
        "--n",
        "6",
        "--seed",
        "6061",
        "--tool-mass-min-kg",
        "0.5",
        "--tool-mass-max-kg",
        "3",
    ]);
    let runs = j["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 6);
    for r in runs {
        let m = r["tool_mass_kg"].as_f64().expect("drawn");
        assert!((0.5..=3.0).contains(&m), "{r:#}");
    }
    assert_eq!(band_runs(&j, "tool mass"), 6);

    // Replay run 2 as `--print-run` says: the scenario carries the drawn mass, the calibration
    // identifies it (the sweep compensated with that calibration), and the outcome is the
    // sweep's.
    let run = &runs[2];
    let printed = peghole()
        .args(["sweep", "--sim", "--seed", "6061", "--print-run", "2"])
        .args(["--tool-mass-min-kg", "0.5", "--tool-mass-max-kg", "3"])
        .output()
        .expect("runs");
    assert!(printed.status.success());
    let text = String::from_utf8(printed.stdout).expect("utf-8");
    let scenario = peghole_scenario::Scenario::from_toml_str(&text).expect("a valid scenario");
    assert_eq!(
        scenario.sim.tool.mass_kg,
        run["tool_mass_kg"].as_f64().expect("drawn")
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("run2.toml");
    std::fs::write(&path, &text).expect("write");
    let replay = peghole()
        .args(["insert", "--sim", "--no-log", "--json", "--scenario"])
        .arg(&path)
        .args(["--seed", "6063", "--calibration-seed", "6061"])
        .output()
        .expect("runs");
    let r: serde_json::Value = serde_json::from_slice(&replay.stdout).expect("json");
    let calibration = &r["calibration"];
    let (identified, truth) = (
        calibration["mass_kg"].as_f64().expect("mass"),
        calibration["true_mass_kg"].as_f64().expect("true mass"),
    );
    assert_eq!(truth, scenario.sim.tool.mass_kg);
    // The calibration tests hold the identified mass to 1 % of the truth.
    assert!((identified / truth - 1.0).abs() < 0.01, "{calibration:#}");
    assert_eq!(r["outcome"], run["outcome"], "{r:#}\n{run:#}");
    assert_eq!(r["max_force_n"], run["max_force_n"], "{r:#}\n{run:#}");
}

#[test]
fn bad_tool_mass_ranges_are_refused_naming_the_flag() {
    for (lo, hi, needle) in [
        ("NaN", "3", "--tool-mass-min-kg"),
        ("-1", "3", "--tool-mass-min-kg"),
        ("0.5", "inf", "--tool-mass-max-kg"),
        (
            "3",
            "0.5",
            "--tool-mass-min-kg 3 is larger than --tool-mass-max-kg 0.5",
        ),
    ] {
        let out = peghole()
            .args(["sweep", "--sim", "--n", "2"])
            .arg(format!("--tool-mass-min-kg={lo}"))
            .arg(format!("--tool-mass-max-kg={hi}"))
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(1), "{lo} {hi}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{lo} {hi}: {err}");
    }
}
