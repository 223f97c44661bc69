//! What the `peghole sweep` tests share: running a sweep and reading its JSON.

// Each test binary uses a subset of these helpers.
#![allow(dead_code)]

use assert_cmd::Command;

/// `peghole sweep --sim --json` followed by `args`; panics with the command's stderr unless it
/// exits 0.
pub fn sweep_json(args: &[&str]) -> serde_json::Value {
    let output = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["sweep", "--sim", "--json"])
        .args(args)
        .output()
        .expect("runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("json")
}

/// The sweep's runs.
pub fn runs(j: &serde_json::Value) -> &Vec<serde_json::Value> {
    j["runs"].as_array().expect("runs")
}

/// How many runs ended with one of `outcomes`.
pub fn count_outcomes(j: &serde_json::Value, outcomes: &[&str]) -> usize {
    runs(j)
        .iter()
        .filter(|r| outcomes.iter().any(|o| r["outcome"] == *o))
        .count()
}

/// The bands the summary reports for `variable`.
pub fn bands<'a>(j: &'a serde_json::Value, variable: &str) -> Vec<&'a serde_json::Value> {
    j["bands"]
        .as_array()
        .expect("bands")
        .iter()
        .filter(|b| b["variable"] == variable)
        .collect()
}

/// The runs counted in `variable`'s bands, all together.
pub fn band_runs(j: &serde_json::Value, variable: &str) -> u64 {
    bands(j, variable)
        .iter()
        .map(|b| b["runs"].as_u64().expect("runs"))
        .sum()
}
