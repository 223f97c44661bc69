//! `peghole stability` end to end: the real binary, its JSON, table, plot and errors.
//!
//! Golden values were computed independently with numpy (not with this code):
//! `np.roots` of the characteristic polynomial for the right-half-plane count, bisection on
//! `max(np.roots(p).real) < 0` for `k_env_max`, and the open loop evaluated as a complex product
//! on a 200 001-point log grid over [1e-2, 1e4] rad/s (relative spacing 7e-5) for the margins.

use assert_cmd::Command;
use serde_json::Value;

const EXAMPLE: [&str; 12] = [
    "--m", "1", "--b", "160", "--k-env", "2e4", "--t-r", "0.03", "--t-d", "0.008", "--t-f", "0.01",
];

/// `peghole stability <args> --json`, parsed.
fn json_of(args: &[&str]) -> Value {
    let out = Command::cargo_bin("peghole")
        .unwrap()
        .arg("stability")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The issue's example plus `extra` flags.
fn json(extra: &[&str]) -> Value {
    json_of(&[&EXAMPLE[..], extra].concat())
}

fn close(v: &Value, expected: f64, rel: f64) -> bool {
    let x = v.as_f64().unwrap_or(f64::NAN);
    (x - expected).abs() <= rel * expected.abs()
}

#[test]
fn paper_gains_against_a_stiff_spring_are_unstable() {
    let r = json(&[]);
    assert_eq!(r["model"], "spring");
    assert_eq!(r["stable"], false);
    assert_eq!(r["rhp_roots"], 2);
    // numpy: k_env_max = 8377.98 N/m; the tool bisects to 1e-6, the issue asks 0.1 %.
    assert!(close(&r["k_env_max"], 8377.985, 1e-3), "{}", r["k_env_max"]);
    assert_eq!(r["steady_state_error"], 0.0);
    // numpy grid: GM −7.923 dB at 33.11 rad/s, PM −40.69° at 54.36 rad/s; grid spacing 7e-5.
    assert!(
        close(&r["gain_margin_db"], -7.9229, 2e-3),
        "{}",
        r["gain_margin_db"]
    );
    assert!(
        close(&r["phase_margin_deg"], -40.690, 1e-3),
        "{}",
        r["phase_margin_deg"]
    );
    assert!(
        close(&r["crossover_rad_s"], 54.3588, 1e-3),
        "{}",
        r["crossover_rad_s"]
    );
    assert_eq!(r["stable_exact_delay"], false);
    let routh = r["routh"].as_array().unwrap();
    assert_eq!(routh.len(), 6, "degree 5 → 6 rows");
    let poly = r["polynomial"].as_array().unwrap();
    assert!(close(&poly[0], 2.4e-6, 1e-12) && close(&poly[5], 2e4, 1e-12));
    // numpy scan of PM(B): 43.5° at B = 1000, 56.4° at 1500 → the edge lies between.
    let ranges = r["b_range_pm45"].as_array().unwrap();
    assert_eq!(ranges.len(), 1);
    let b_min = ranges[0]["b_min"].as_f64().unwrap();
    assert!(b_min > 1000.0 && b_min < 1500.0, "{b_min}");
    assert!(ranges[0]["b_max"].is_null());
}

#[test]
fn paper_model_reports_its_steady_state_error() {
    let r = json(&["--model", "paper"]);
    assert_eq!(r["model"], "paper");
    assert!(close(
        &r["steady_state_error"],
        160.0 / (160.0 + 2e4),
        1e-12
    ));
    assert_eq!(r["rhp_roots"], 2);
    // numpy: 933.22 (K here is the paper's damper-like gain).
    assert!(close(&r["k_env_max"], 933.2218, 1e-3), "{}", r["k_env_max"]);
}

#[test]
fn heavier_damping_is_stable_with_the_margin_the_tuning_range_promises() {
    let mut args = EXAMPLE;
    args[3] = "2000"; // --b
    let r = json_of(&args);
    assert_eq!(r["stable"], true);
    assert_eq!(r["rhp_roots"], 0);
    assert_eq!(r["stable_exact_delay"], true);
    // numpy grid: PM(B = 2000) = 63.86°.
    assert!(
        close(&r["phase_margin_deg"], 63.859, 1e-3),
        "{}",
        r["phase_margin_deg"]
    );
}

#[test]
fn table_is_the_default_and_names_the_verdict() {
    let out = Command::cargo_bin("peghole")
        .unwrap()
        .arg("stability")
        .args(EXAMPLE)
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "Routh array",
        "UNSTABLE",
        "gain margin",
        "phase margin",
        "K_env max",
        "45°",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

#[test]
fn plot_writes_an_svg_with_the_margins() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bode.svg");
    let out = Command::cargo_bin("peghole")
        .unwrap()
        .arg("stability")
        .args(EXAMPLE)
        .arg("--plot")
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg"));
    assert!(
        svg.contains("GM -7.92 dB") && svg.contains("PM -40.7"),
        "margins not labelled"
    );
    assert!(svg.contains("<polyline"), "no curves");
}

fn fails_with(args: &[&str], needle: &str) {
    let out = Command::cargo_bin("peghole")
        .unwrap()
        .arg("stability")
        .args(args)
        .output()
        .unwrap();
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(needle),
        "{args:?}: expected {needle:?} in {err}"
    );
}

#[test]
fn bad_input_is_a_clear_error() {
    fails_with(&["--m", "-1"], "m = -1 is invalid");
    fails_with(&["--b", "0"], "b = 0 is invalid");
    fails_with(&["--k-env", "-2e4"], "k_env = -20000 is invalid");
    fails_with(&["--t-d", "nan"], "t_d = NaN is invalid");
    fails_with(&["--t-r", "inf"], "t_r = inf is invalid");
    fails_with(&["--model", "damper"], "unknown model `damper`");
    fails_with(&["--m", "heavy"], "invalid value 'heavy'");
}
