//! Regression: in the exact bore's first version, a tip rim sliding over the wall-to-chamfer
//! edge met an end-face contact there whose axial normal held the peg on the edge like a
//! step; 35 % of the default sweep succeeded (the stave bore: 92 %) and the rest "jammed"
//! at 3.7 mm with the full 10 N set-point. The default sweep must succeed as the stave bore
//! does.

use assert_cmd::Command;

#[test]
fn default_sweep_succeeds_like_the_stave_bore() {
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args(["sweep", "--sim", "--n", "24", "--json"])
        .output()
        .expect("runs");
    assert!(
        out.status.success() || out.status.code() == Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rate = j["success_rate"].as_f64().expect("success_rate");
    let jams = j["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .filter(|r| {
            r["failure"]
                .as_str()
                .is_some_and(|f| f.starts_with("jammed at depth 0.00"))
        })
        .count();
    assert!(rate >= 0.8, "success rate {rate}: {j}");
    assert!(jams <= 2, "{jams} runs jammed at the bore edge: {j}");
}
