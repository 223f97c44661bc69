//! The fit equals the stacked-QR implementation it replaced (commit c89aed5), on the real
//! Axia80 samples and on synthetic sets (a level base, a tilted base with 10 % contacts, a
//! narrow tool-down pose set with κ ≈ 300, exact data): every report field of every model,
//! robust or not, against `tests/data/reference_c89aed5.json`
//! (`examples/reference_reports.rs`, run at c89aed5).
//!
//! Exactly equal: the model kept, the outliers (by sample index), the samples used, the
//! errors, the warnings. Numbers within a tolerance that scales with the conditioning:
//! the centred normal equations (`src/lstsq.rs`) have a forward error of order `ε κ²`
//! against the QR's `ε κ`, so a value `v` of a field whose magnitude is `s` may differ by
//! `C_ROUND · ε · κ² · s`, with κ the report's condition number. The full model's
//! Levenberg–Marquardt stops where the cost changes by less than 1e-14 of itself, which
//! leaves a parameter within `√(1e-14 · 3n) · σ_x` of the minimum (σ_x its standard error,
//! n the samples used); two runs that round differently may stop at different such points,
//! so the full model's parameters (and the gravity spread, measured about the full model's
//! gravity direction when it classified the outliers) get that much more.

#[path = "common/mod.rs"]
mod common;

use peghole_ft_calib::fit;
use serde_json::Value;

/// Rounding multiplier of the `ε κ²` tolerance.
const C_ROUND: f64 = 1e3;

struct Check<'a> {
    case: &'a str,
    kappa: f64,
    lm_scale: f64,
    worst: f64,
}

impl Check<'_> {
    /// Compares two numbers of magnitude `scale` with an extra allowance `extra`.
    fn num(&mut self, field: &str, new: f64, old: f64, scale: f64, extra: f64) {
        let tol = C_ROUND * f64::EPSILON * self.kappa * self.kappa * scale + extra;
        let diff = (new - old).abs();
        assert!(
            diff <= tol,
            "{}: {field}: {new:e} vs reference {old:e}: differs by {diff:.3e} > {tol:.3e} \
             (κ {:.1})",
            self.case,
            self.kappa
        );
        if tol > 0.0 && diff / tol > self.worst {
            self.worst = diff / tol;
            if std::env::var_os("EQUIV_DEBUG").is_some() {
                eprintln!("{}: {field}: {diff:.3e} of {tol:.3e}", self.case);
            }
        }
    }
}

fn as_vec(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(as_vec).collect(),
        Value::Number(n) => vec![n.as_f64().expect("number")],
        Value::Null => vec![],
        other => panic!("not numeric: {other}"),
    }
}

fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

#[test]
fn fit_equals_the_stacked_qr_reference() {
    let path = format!(
        "{}/tests/data/reference_c89aed5.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let reference: serde_json::Map<String, Value> =
        serde_json::from_str(&text).expect("reference JSON");
    let mut compared = 0;
    let mut worst = (0.0, String::new());
    for (data_name, samples) in common::datasets::all() {
        let force_scale = samples
            .iter()
            .map(|s| s.wrench_raw_in_sensor.force.norm())
            .fold(0.0, f64::max);
        let torque_scale = samples
            .iter()
            .map(|s| s.wrench_raw_in_sensor.torque.norm())
            .fold(0.0, f64::max);
        for (options_name, options) in common::datasets::option_sets() {
            let case = format!("{data_name}/{options_name}");
            let old = reference
                .get(&case)
                .unwrap_or_else(|| panic!("{case}: not in the reference"));
            compared += 1;
            let new = match fit(&samples, &options) {
                Ok(r) => serde_json::to_value(&r).expect("encodes"),
                Err(e) => {
                    assert_eq!(
                        old.get("error").and_then(Value::as_str),
                        Some(e.to_string().as_str()),
                        "{case}"
                    );
                    continue;
                }
            };
            assert!(
                old.get("error").is_none(),
                "{case}: reference failed: {old}"
            );
            for key in ["model", "outliers", "samples_used", "warnings"] {
                assert_eq!(new[key], old[key], "{case}: {key}");
            }
            let kappa = old["condition_number"].as_f64().expect("κ");
            let n = old["samples_used"].as_f64().expect("n");
            let full = old["model"] == "full";
            let mut check = Check {
                case: &case,
                kappa,
                lm_scale: if full { (1e-14 * 3.0 * n).sqrt() } else { 0.0 },
                worst: 0.0,
            };
            check.num("condition_number", kappa, kappa, kappa, 0.0);
            // The full model's κ is that of its Jacobian at the solution, a smooth function of
            // the fitted angles: the LM allowance of the angles (rad), relative.
            let angle_se = amax(&as_vec(&old["std_err"]["rotation_sensor_from_wrist"]));
            check.num(
                "condition_number",
                new["condition_number"].as_f64().expect("κ"),
                kappa,
                kappa,
                kappa * check.lm_scale * angle_se,
            );
            // Parameters: magnitude of the field (forces against the data's), plus the LM
            // allowance in standard errors for the full model.
            for (key, scale) in [
                ("bias_force", force_scale),
                ("bias_torque", torque_scale),
                ("gravity_n", force_scale),
                (
                    "mass_kg",
                    force_scale / peghole_ft_calib::STANDARD_GRAVITY_M_PER_S2,
                ),
                ("centroid_m", amax(&as_vec(&old["centroid_m"]))),
                ("mounting_angle_rad", 1.0),
                ("rotation_sensor_from_wrist", 1.0),
                ("gravity_dir_in_base", 1.0),
            ] {
                let (a, b) = (as_vec(&new[key]), as_vec(&old[key]));
                assert_eq!(a.len(), b.len(), "{case}: {key}");
                let se = as_vec(&old["std_err"][key]);
                let se_max = amax(&se);
                for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                    let se_k = se.get(k).copied().unwrap_or(se_max).max(se_max);
                    check.num(&format!("{key}[{k}]"), *x, *y, scale, check.lm_scale * se_k);
                }
            }
            // Standard errors: σ² from the residuals, so relative to themselves, with a floor
            // at the parameters' rounding scale (exact data has σ ≈ 0).
            for (key, scale) in [
                ("bias_force", force_scale),
                ("bias_torque", torque_scale),
                ("gravity_n", force_scale),
                (
                    "mass_kg",
                    force_scale / peghole_ft_calib::STANDARD_GRAVITY_M_PER_S2,
                ),
                ("centroid_m", amax(&as_vec(&old["centroid_m"]))),
                ("mounting_angle_rad", 1.0),
                ("rotation_sensor_from_wrist", 1.0),
                ("gravity_dir_in_base", 1.0),
            ] {
                let (a, b) = (as_vec(&new["std_err"][key]), as_vec(&old["std_err"][key]));
                assert_eq!(a.len(), b.len(), "{case}: std_err.{key}");
                for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                    let rel =
                        C_ROUND * f64::EPSILON * kappa * kappa * y.abs() + check.lm_scale * y.abs();
                    check.num(&format!("std_err.{key}[{k}]"), *x, *y, scale, rel);
                }
            }
            for (key, scale) in [
                ("residual_rms_force_n", force_scale),
                ("residual_rms_torque_nm", torque_scale),
            ] {
                let (x, y) = (new[key].as_f64().expect(key), old[key].as_f64().expect(key));
                // An RMS at the minimum moves by second order in the parameters.
                check.num(key, x, y, scale, check.lm_scale * y);
            }
            // The spread is measured about the classifying model's gravity direction, the full
            // model's for `full` and `auto`: that direction carries the LM allowance, in its
            // standard error σ_F / (G √n).
            let classified_full = !options_name.starts_with("paper");
            let dir_se_deg = (old["residual_rms_force_n"].as_f64().expect("rms")
                / old["gravity_n"].as_f64().expect("G")
                / n.sqrt())
            .to_degrees();
            let lm_dir = if classified_full {
                (1e-14 * 3.0 * n).sqrt() * dir_se_deg
            } else {
                0.0
            };
            check.num(
                "gravity_spread_deg",
                new["gravity_spread_deg"].as_f64().expect("spread"),
                old["gravity_spread_deg"].as_f64().expect("spread"),
                180.0,
                lm_dir,
            );
            if let Some(g) = old.get("paper_gravity") {
                for key in ["from_z_column_n", "from_xy_columns_n", "constrained_n"] {
                    check.num(
                        key,
                        new["paper_gravity"][key].as_f64().expect(key),
                        g[key].as_f64().expect(key),
                        force_scale,
                        0.0,
                    );
                }
                let (a, b) = (
                    as_vec(&new["paper_gravity"]["bias_force_eq17_n"]),
                    as_vec(&g["bias_force_eq17_n"]),
                );
                for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                    check.num(&format!("bias_force_eq17_n[{k}]"), *x, *y, force_scale, 0.0);
                }
            } else {
                assert!(new.get("paper_gravity").is_none(), "{case}");
            }
            // The model reason's numbers are printed to 3–4 digits; its verdict must agree.
            let verdict = |v: &Value| {
                v["model_reason"]
                    .as_str()
                    .expect("reason")
                    .split(['(', ':'])
                    .next()
                    .map(str::to_owned)
            };
            assert_eq!(verdict(&new), verdict(old), "{case}: model_reason");
            if check.worst > worst.0 {
                worst = (check.worst, case.clone());
            }
        }
    }
    assert_eq!(compared, reference.len(), "every reference case compared");
    eprintln!(
        "largest difference: {:.3} of its tolerance ({})",
        worst.0, worst.1
    );
}
