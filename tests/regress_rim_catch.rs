//! Issue 22: a peg that lands beyond the built-in hole's 0.5 mm chamfer used to tip into the
//! hole about the rim (the orientation adjustment turning it to null the moment of a support
//! off its axis) and catch there, a millimetre or two in: 21 of 60 inserted at ≤ 1 mm lateral
//! error, 9 of 60 at ≤ 2.5 mm. Now the tilt is held near the taught axis at the rim, the
//! moment about the tip steers the tip to the hole, and the search spiral (holding the peg
//! square) covers 5 mm. The rates docs/insertion-cells.md measures over 100 runs are ≥ 99 %;
//! these sweeps of 24 allow one failure (≥ 95 % in 24 is 23).

use assert_cmd::Command;

mod sweep_rig;
use sweep_rig::{count_outcomes, runs, sweep_json};

/// The built-in scenario with `[task]` keys replaced (`key = value` lines).
fn scenario_with(dir: &tempfile::TempDir, keys: &[(&str, &str)]) -> std::path::PathBuf {
    let output = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["insert", "--sim", "--print-scenario"])
        .output()
        .expect("runs");
    assert!(output.status.success());
    let mut text = String::from_utf8(output.stdout).expect("utf-8");
    for (key, value) in keys {
        let start = text
            .find(&format!("\n{key} = "))
            .unwrap_or_else(|| panic!("{key} in the printed scenario"));
        let end = start + 1 + text[start + 1..].find('\n').expect("line end");
        text.replace_range(start + 1..end, &format!("{key} = {value}"));
    }
    let path = dir.path().join(format!("scenario-{}.toml", keys.len()));
    std::fs::write(&path, text).expect("write");
    path
}

fn sweep(args: &[&str]) -> serde_json::Value {
    let j = sweep_json(&[&["--n", "24"], args].concat());
    assert_eq!(runs(&j).len(), 24);
    j
}

fn inserted(j: &serde_json::Value) -> usize {
    count_outcomes(j, &["inserted"])
}

#[test]
fn beyond_the_chamfer_by_up_to_2_5_mm_the_peg_inserts_without_a_rim_catch() {
    let j = sweep(&["--seed", "70100", "--lateral-max-mm", "2.5"]);
    let n = inserted(&j);
    assert!(n >= 23, "{n}/24 inserted: {j:#}");
    let jammed = count_outcomes(&j, &["jammed", "wedged"]);
    assert!(jammed <= 1, "{jammed} jammed or wedged: {j:#}");
}

#[test]
fn from_5_mm_away_the_search_finds_the_hole_within_5_s_on_average() {
    let j = sweep(&["--seed", "70200", "--lateral-max-mm", "5"]);
    let n = inserted(&j);
    assert!(n >= 23, "{n}/24 inserted: {j:#}");
    let searched: Vec<f64> = runs(&j)
        .iter()
        .filter_map(|r| r["search_time_s"].as_f64())
        .filter(|&t| t > 0.0)
        .collect();
    assert!(
        !searched.is_empty(),
        "some runs start beyond the steering's reach: {j:#}"
    );
    let mean_s = searched.iter().sum::<f64>() / searched.len() as f64;
    assert!(
        mean_s <= 5.0,
        "mean search {mean_s} s over {} runs",
        searched.len()
    );
}

#[test]
fn a_peg_caught_at_the_rim_is_lifted_re_centred_and_inserted() {
    // The catch as it was: the tilt free to follow the moment and no steering. Without the
    // recovery most runs from 1 mm beyond the chamfer jam at the rim; with it they insert.
    let dir = tempfile::tempdir().expect("tempdir");
    let base = [("rim_max_tilt_deg", "90.0"), ("steer_speed_m_per_s", "0.0")];
    let without = scenario_with(&dir, &[base[0], base[1], ("max_recoveries", "0")]);
    let with = scenario_with(&dir, &base);
    let args = |path: &std::path::Path| {
        let p = path.to_str().expect("utf-8 path").to_owned();
        vec![
            "--seed".to_owned(),
            "70300".to_owned(),
            "--lateral-max-mm".to_owned(),
            "1".to_owned(),
            "--scenario".to_owned(),
            p,
        ]
    };
    let a = args(&without);
    let j = sweep(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let caught = count_outcomes(&j, &["jammed", "wedged"]);
    assert!(
        caught >= 6,
        "only {caught}/24 caught without the recovery: {j:#}"
    );
    let a = args(&with);
    let j = sweep(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let still_caught = count_outcomes(&j, &["jammed", "wedged"]);
    assert_eq!(still_caught, 0, "caught with the recovery: {j:#}");
    // With the steering off the spiral alone finds the hole after a recovery that set the
    // peg down beside it; it misses a few (100 runs of this seed: 97 inserted).
    let n = inserted(&j);
    assert!(n >= 21, "{n}/24 inserted with the recovery: {j:#}");
}
