//! `peghole stability`: is one admittance axis stable against an environment stiffness, with
//! which margins, and which damping would give a 45° phase margin? See `peghole_admittance::stability`
//! for the models.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, anyhow};
use peghole_admittance::stability::{self, BRange, LoopParams, Model, StabilityReport};
use plotters::prelude::*;

use crate::cli::font::{FONT_FAMILY, register_font};

/// Flags of `peghole stability`. Defaults: the paper's linear gains against a 2e4 N/m spring,
/// with an illustrative UR lag (30 ms), delay (8 ms, one 125 Hz cycle) and filter (10 ms) —
/// measure your robot's `T_R`, `T_d` before trusting the verdict.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Admittance mass M, kg (kg·m² for a rotational axis).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub m: f64,
    /// Admittance damping B, N·s/m (N·m·s/rad).
    #[arg(long, default_value_t = 160.0, allow_negative_numbers = true)]
    pub b: f64,
    /// Environment stiffness K_env, N/m (N·s/m in the paper model).
    #[arg(long = "k-env", default_value_t = 2e4, allow_negative_numbers = true)]
    pub k_env: f64,
    /// Robot velocity-loop time constant T_R, s.
    #[arg(long = "t-r", default_value_t = 0.03, allow_negative_numbers = true)]
    pub t_r: f64,
    /// Robot delay T_d, s (a first-order lag in the polynomial, exact in the margins).
    #[arg(long = "t-d", default_value_t = 0.008, allow_negative_numbers = true)]
    pub t_d: f64,
    /// Force-filter time constant T_F, s.
    #[arg(long = "t-f", default_value_t = 0.01, allow_negative_numbers = true)]
    pub t_f: f64,
    /// The environment's damping beside its spring C_env, N·s/m (N·m·s/rad), spring model only:
    /// a compliant wrist or fixture is `K_env + C_env s` (docs/stiffness.md). 0 by default.
    #[arg(long = "c-env", default_value_t = 0.0, allow_negative_numbers = true)]
    pub c_env: f64,
    /// `spring` (environment integrates velocity to force; default) or `paper` (eq. 23 as printed).
    #[arg(long, default_value = "spring")]
    pub model: String,
    /// Print the full report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write a Bode plot of the open loop (delay exact) with the margins marked, as SVG.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
}

/// Runs `peghole stability`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let model: Model = args.model.parse()?;
    let params = LoopParams::new(args.m, args.b, args.k_env, args.t_r, args.t_d, args.t_f)?
        .with_env_damping(args.c_env)?;
    if model == Model::Paper && args.c_env != 0.0 {
        anyhow::bail!("--c-env applies to the spring model only (--model spring)");
    }
    let report = stability::analyze(model, &params);
    if let Some(path) = &args.plot {
        write_bode_svg(path, &report)
            .with_context(|| format!("writing the Bode plot {}", path.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
        if let Some(path) = &args.plot {
            println!("Bode plot written to {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn polynomial_text(coeffs: &[f64]) -> String {
    let n = coeffs.len() - 1;
    let terms: Vec<String> = coeffs
        .iter()
        .enumerate()
        .map(|(i, c)| match n - i {
            0 => format!("{c:.6e}"),
            1 => format!("{c:.6e}·s"),
            p => format!("{c:.6e}·s^{p}"),
        })
        .collect();
    terms.join(" + ")
}

fn or_infinite(v: Option<f64>, unit: &str, precision: usize) -> String {
    v.map_or_else(
        || "infinite".to_owned(),
        |x| format!("{x:.precision$} {unit}"),
    )
}

fn verdict(stable: bool) -> &'static str {
    if stable { "STABLE" } else { "UNSTABLE" }
}

fn b_range_text(r: &BRange) -> String {
    match (r.b_min, r.b_max) {
        (Some(lo), Some(hi)) => format!("{lo:.4} ≤ B ≤ {hi:.4} N·s/m"),
        (Some(lo), None) => format!("B ≥ {lo:.4} N·s/m"),
        (None, Some(hi)) => format!("B ≤ {hi:.4} N·s/m"),
        (None, None) => "every B > 0".to_owned(),
    }
}

/// The human-readable report.
fn table(r: &StabilityReport) -> String {
    let p = &r.params;
    let mut s = String::new();
    let formula = match r.model {
        Model::Spring => "s(Ms+B)(T_R s+1)(T_d s+1)(T_F s+1) + K_env",
        Model::Paper => {
            "(Ms+B)(T_R s+1)(T_d s+1)(T_F s+1) + K   (paper eq. 23; K acts as a damper)"
        }
    };
    let k_unit = match r.model {
        Model::Spring => "N/m",
        Model::Paper => "N·s/m",
    };
    // `write!` to a String cannot fail.
    let _ = writeln!(s, "model        {}: {formula}", r.model);
    let _ = writeln!(
        s,
        "parameters   M = {} kg, B = {} N·s/m, K_env = {} {k_unit}, C_env = {} N·s/m, T_R = {} s, T_d = {} s, T_F = {} s",
        p.m, p.b, p.k_env, p.c_env, p.t_r, p.t_d, p.t_f
    );
    let _ = writeln!(
        s,
        "\ncharacteristic polynomial (delay as the lag T_d s + 1)\n  {}",
        polynomial_text(&r.polynomial)
    );
    let _ = writeln!(s, "\nRouth array");
    let n = r.routh.len() - 1;
    for (i, row) in r.routh.iter().enumerate() {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>14.6e}")).collect();
        let mut note = String::new();
        if r.routh_epsilon_rows.contains(&i) {
            note.push_str("  (zero pivot → ε)");
        }
        if r.routh_auxiliary_rows.contains(&i) {
            note.push_str("  (zero row → auxiliary polynomial)");
        }
        let _ = writeln!(s, "  s^{:<2} |{}{note}", n - i, cells.join(""));
    }
    let eig_rhp = r.roots.iter().filter(|z| z[0] > 0.0).count();
    let _ = writeln!(
        s,
        "\nverdict      {} — {} right-half-plane root(s) (companion-matrix eigenvalues: {eig_rhp})",
        verdict(r.stable),
        r.rhp_roots
    );
    let roots: Vec<String> = r
        .roots
        .iter()
        .map(|z| format!("{:.4}{:+.4}j", z[0], z[1]))
        .collect();
    let _ = writeln!(s, "roots        {}", roots.join(", "));
    let _ = writeln!(
        s,
        "K_env max    {} (Routh, delay as a lag)",
        or_infinite(r.k_env_max, k_unit, 4)
    );
    let _ = writeln!(s, "step error   {:.6} per unit F_d", r.steady_state_error);
    let _ = writeln!(s, "\nopen loop with the exact delay e^(-T_d s)");
    let _ = writeln!(
        s,
        "  gain margin    {} at {}",
        or_infinite(r.gain_margin_db, "dB", 3),
        or_infinite(r.phase_crossover_rad_s, "rad/s", 3)
    );
    let _ = writeln!(
        s,
        "  phase margin   {} at crossover {}",
        or_infinite(r.phase_margin_deg, "deg", 3),
        or_infinite(r.crossover_rad_s, "rad/s", 3)
    );
    let _ = writeln!(
        s,
        "  closed loop    {}; K_env max {}",
        verdict(r.stable_exact_delay),
        or_infinite(r.k_env_max_exact_delay, k_unit, 4)
    );
    let ranges: Vec<String> = r.b_range_pm45.iter().map(b_range_text).collect();
    let _ = writeln!(
        s,
        "\nphase margin ≥ 45° (M = {}, K_env = {}): {}",
        p.m,
        p.k_env,
        if ranges.is_empty() {
            "no B".to_owned()
        } else {
            ranges.join(", ")
        }
    );
    s
}

fn write_bode_svg(path: &Path, r: &StabilityReport) -> anyhow::Result<()> {
    register_font()?;
    let drawing = |e: &dyn std::fmt::Display| anyhow!("drawing: {e}");

    // Two decades either side of the crossovers.
    let marks: Vec<f64> = [r.crossover_rad_s, r.phase_crossover_rad_s]
        .into_iter()
        .flatten()
        .collect();
    let (w_lo, w_hi) = if marks.is_empty() {
        (0.1, 1e4)
    } else {
        let lo = marks.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = marks.iter().cloned().fold(0.0, f64::max);
        (lo / 100.0, hi * 100.0)
    };
    let n = 600;
    let points: Vec<(f64, f64, f64)> = (0..=n)
        .map(|i| {
            let w = w_lo * (w_hi / w_lo).powf(i as f64 / n as f64);
            let (mag, phase) = stability::open_loop(r.model, &r.params, w);
            (w, 20.0 * mag.log10(), phase.to_degrees())
        })
        .collect();
    let db_min = points
        .iter()
        .map(|p| p.1)
        .fold(f64::INFINITY, f64::min)
        .max(-200.0);
    let db_max = points
        .iter()
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max)
        .min(200.0);
    let deg_min = points
        .iter()
        .map(|p| p.2)
        .fold(f64::INFINITY, f64::min)
        .max(-1080.0);
    let deg_max = points.iter().map(|p| p.2).fold(f64::NEG_INFINITY, f64::max);

    let root = SVGBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| drawing(&e))?;
    let (upper, lower) = root.split_vertically(380);
    let title = format!(
        "Open loop L(jω), {} model, delay exact — M {} B {} K_env {} T_R {} T_d {} T_F {}",
        r.model, r.params.m, r.params.b, r.params.k_env, r.params.t_r, r.params.t_d, r.params.t_f
    );

    let mut mag = ChartBuilder::on(&upper)
        .caption(title, (FONT_FAMILY, 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (w_lo..w_hi).log_scale(),
            (db_min - 5.0)..(db_max.max(5.0) + 5.0),
        )
        .map_err(|e| drawing(&e))?;
    mag.configure_mesh()
        .y_desc("|L| (dB)")
        .label_style((FONT_FAMILY, 12))
        .draw()
        .map_err(|e| drawing(&e))?;
    mag.draw_series(LineSeries::new(
        points.iter().map(|p| (p.0, p.1)),
        BLUE.stroke_width(2),
    ))
    .map_err(|e| drawing(&e))?;
    mag.draw_series(LineSeries::new([(w_lo, 0.0), (w_hi, 0.0)], BLACK.mix(0.5)))
        .map_err(|e| drawing(&e))?;

    let mut ph = ChartBuilder::on(&lower)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (w_lo..w_hi).log_scale(),
            (deg_min.min(-190.0) - 10.0)..(deg_max + 10.0),
        )
        .map_err(|e| drawing(&e))?;
    ph.configure_mesh()
        .x_desc("ω (rad/s)")
        .y_desc("arg L (deg)")
        .label_style((FONT_FAMILY, 12))
        .draw()
        .map_err(|e| drawing(&e))?;
    ph.draw_series(LineSeries::new(
        points.iter().map(|p| (p.0, p.2)),
        BLUE.stroke_width(2),
    ))
    .map_err(|e| drawing(&e))?;
    ph.draw_series(LineSeries::new(
        [(w_lo, -180.0), (w_hi, -180.0)],
        BLACK.mix(0.5),
    ))
    .map_err(|e| drawing(&e))?;

    // Gain margin: at ω₁₈₀, from |L| up (or down) to 0 dB; phase margin: at ω_c, from −180° to arg L.
    if let (Some(w), Some(gm)) = (r.phase_crossover_rad_s, r.gain_margin_db) {
        mag.draw_series(LineSeries::new([(w, -gm), (w, 0.0)], RED.stroke_width(3)))
            .map_err(|e| drawing(&e))?;
        mag.draw_series([Text::new(
            format!("GM {gm:.2} dB @ {w:.1} rad/s"),
            (w * 1.1, -gm / 2.0),
            (FONT_FAMILY, 14).into_font().color(&RED),
        )])
        .map_err(|e| drawing(&e))?;
        ph.draw_series(LineSeries::new(
            [(w, deg_min - 10.0), (w, deg_max + 10.0)],
            RED.mix(0.4),
        ))
        .map_err(|e| drawing(&e))?;
    }
    if let (Some(w), Some(pm)) = (r.crossover_rad_s, r.phase_margin_deg) {
        ph.draw_series(LineSeries::new(
            [(w, -180.0), (w, -180.0 + pm)],
            GREEN.stroke_width(3),
        ))
        .map_err(|e| drawing(&e))?;
        ph.draw_series([Text::new(
            format!("PM {pm:.1}° @ {w:.1} rad/s"),
            (w * 1.1, -180.0 + pm / 2.0),
            (FONT_FAMILY, 14).into_font().color(&GREEN),
        )])
        .map_err(|e| drawing(&e))?;
        mag.draw_series(LineSeries::new(
            [(w, db_min - 5.0), (w, db_max.max(5.0) + 5.0)],
            GREEN.mix(0.4),
        ))
        .map_err(|e| drawing(&e))?;
    }
    root.present().map_err(|e| drawing(&e))?;
    Ok(())
}
