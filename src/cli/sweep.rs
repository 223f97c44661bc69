//! `peghole sweep --sim`: Monte Carlo over the initial lateral and tilt errors and the friction
//! coefficient; success rates per error band and peak-force statistics.
//!
//! One simulated calibration is run first (the sensor truth does not change between runs) and
//! its result compensates every insertion, as on a real cell calibrated once. Runs go in
//! parallel over every core (rayon); each draws its errors from its own seeded generator, so the
//! results do not depend on the thread count.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use ft_calib::FitOptions;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use peghole::calib_sim::{self, CalibSimOptions};
use peghole::scenario::Scenario;
use peghole::sim_plant::run_sim_insertion;
use peghole_log::LogSink;

/// Flags of `peghole sweep`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run against the simulator (the only plant a sweep supports).
    #[arg(long)]
    pub sim: bool,
    /// Number of insertions.
    #[arg(long, default_value_t = 50)]
    pub n: usize,
    /// Base seed: run i draws its errors and its sensor noise from seed + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON (every run and the summary) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Base scenario (TOML); its initial errors and friction are replaced by the draws.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Largest lateral error of the tip from the hole axis, mm (uniform over the disc).
    #[arg(long, default_value_t = 0.6)]
    pub lateral_max_mm: f64,
    /// Largest initial tilt, degrees (uniform), about a random horizontal axis.
    #[arg(long, default_value_t = 3.0)]
    pub tilt_max_deg: f64,
    /// Smallest friction coefficient (uniform).
    #[arg(long, default_value_t = 0.2)]
    pub friction_min: f64,
    /// Largest friction coefficient (uniform).
    #[arg(long, default_value_t = 0.5)]
    pub friction_max: f64,
}

/// One insertion of the sweep.
#[derive(Debug, Clone, Serialize)]
struct RunResult {
    index: usize,
    seed: u64,
    lateral_error_m: f64,
    tilt_deg: f64,
    friction: f64,
    success: bool,
    failure: Option<String>,
    max_force_n: f64,
    final_depth_m: f64,
    sim_time_s: f64,
    wall_time_s: f64,
}

/// Success and peak force of the runs in one band of one variable.
#[derive(Debug, Clone, Serialize)]
struct Band {
    variable: &'static str,
    range: String,
    runs: usize,
    successes: usize,
    success_rate: f64,
}

#[derive(Debug, Clone, Serialize)]
struct ForceStats {
    mean_n: f64,
    p50_n: f64,
    p95_n: f64,
    max_n: f64,
}

#[derive(Debug, Serialize)]
struct Output {
    n: usize,
    seed: u64,
    successes: usize,
    success_rate: f64,
    peak_force: ForceStats,
    bands: Vec<Band>,
    wall_time_s: f64,
    threads: usize,
    runs: Vec<RunResult>,
}

/// Runs `peghole sweep`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.sim {
        bail!("`peghole sweep` runs in simulation only: pass --sim");
    }
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let ranges = [
        ("--lateral-max-mm", args.lateral_max_mm),
        ("--tilt-max-deg", args.tilt_max_deg),
        ("--friction-min", args.friction_min),
        ("--friction-max", args.friction_max),
    ];
    for (flag, value) in ranges {
        if !(value.is_finite() && value >= 0.0) {
            bail!("{flag} must be finite and >= 0, got {value}");
        }
    }
    if args.friction_min > args.friction_max {
        bail!(
            "--friction-min {} is larger than --friction-max {}",
            args.friction_min,
            args.friction_max
        );
    }
    let base = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };

    let mut sim = sim::Sim::new(&base.sim, args.seed).context("building the simulated cell")?;
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .context("simulated calibration")?
    .report
    .calibration;

    let progress = ProgressBar::with_draw_target(Some(args.n as u64), ProgressDrawTarget::stderr());
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let results: Vec<anyhow::Result<RunResult>> = (0..args.n)
        .into_par_iter()
        .map(|index| {
            let seed = args.seed.wrapping_add(index as u64);
            let (scenario, lateral, tilt, friction) = draw(&base, &args, seed);
            let run = run_sim_insertion(&scenario, seed, &calibration, &LogSink::default(), None)
                .with_context(|| format!("sweep run {index} (seed {seed})"))?;
            progress.inc(1);
            let r = &run.report;
            Ok(RunResult {
                index,
                seed,
                lateral_error_m: lateral,
                tilt_deg: tilt.to_degrees(),
                friction,
                success: r.success,
                failure: r.failure.as_ref().map(ToString::to_string),
                max_force_n: r.max_force_n,
                final_depth_m: r.final_depth_m,
                sim_time_s: r.plant_time_s,
                wall_time_s: r.wall_time_s,
            })
        })
        .collect();
    progress.finish_and_clear();
    let runs = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;

    let successes = runs.iter().filter(|r| r.success).count();
    let output = Output {
        n: runs.len(),
        seed: args.seed,
        successes,
        success_rate: successes as f64 / runs.len() as f64,
        peak_force: force_stats(&runs),
        bands: bands(&runs, &base),
        wall_time_s: started.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
        runs,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&output)?);
    } else {
        print_table(&output);
    }
    Ok(ExitCode::SUCCESS)
}

/// The scenario of one run: the base with drawn initial errors and friction.
fn draw(base: &Scenario, args: &Args, seed: u64) -> (Scenario, f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tau = std::f64::consts::TAU;
    // Uniform over the disc: radius ∝ √u.
    let lateral = args.lateral_max_mm * 1e-3 * rng.random::<f64>().sqrt();
    let lateral_azimuth = tau * rng.random::<f64>();
    let tilt = args.tilt_max_deg.to_radians() * rng.random::<f64>();
    let tilt_azimuth = tau * rng.random::<f64>();
    let friction =
        args.friction_min + (args.friction_max - args.friction_min) * rng.random::<f64>();
    let mut scenario = base.clone();
    scenario.sim.initial.lateral_error_in_base_m = [
        lateral * lateral_azimuth.cos(),
        lateral * lateral_azimuth.sin(),
    ];
    scenario.sim.initial.tilt_rad = tilt;
    scenario.sim.initial.tilt_axis_azimuth_rad = tilt_azimuth;
    scenario.sim.contact.friction = friction;
    (scenario, lateral, tilt, friction)
}

fn force_stats(runs: &[RunResult]) -> ForceStats {
    let mut peaks: Vec<f64> = runs.iter().map(|r| r.max_force_n).collect();
    peaks.sort_by(f64::total_cmp);
    let quantile = |q: f64| peaks[((peaks.len() - 1) as f64 * q).round() as usize];
    ForceStats {
        mean_n: peaks.iter().sum::<f64>() / peaks.len() as f64,
        p50_n: quantile(0.5),
        p95_n: quantile(0.95),
        max_n: peaks[peaks.len() - 1],
    }
}

/// Success rate by band. The band edges are the theory's: lateral error against the half
/// clearance and the chamfer (entry without a search needs ε₀ < (D − d)/2 + chamfer,
/// sim-rapier.md §11.2); tilt against the wedging-free limit c/μ (§11.3, at the mean friction).
fn bands(runs: &[RunResult], base: &Scenario) -> Vec<Band> {
    let g = &base.sim.geometry;
    let half_clearance = 0.5 * (g.hole_diameter_m - g.peg_diameter_m);
    let chamfer_limit = half_clearance + g.chamfer_m;
    let c = (g.hole_diameter_m - g.peg_diameter_m) / g.hole_diameter_m;
    let mut out = Vec::new();
    let mut band = |variable: &'static str, range: String, pick: &dyn Fn(&RunResult) -> bool| {
        let members: Vec<&RunResult> = runs.iter().filter(|r| pick(r)).collect();
        let successes = members.iter().filter(|r| r.success).count();
        out.push(Band {
            variable,
            range,
            runs: members.len(),
            successes,
            success_rate: if members.is_empty() {
                f64::NAN
            } else {
                successes as f64 / members.len() as f64
            },
        });
    };
    let mm = |m: f64| m * 1e3;
    band(
        "lateral",
        format!("< {:.3} mm (inside the clearance)", mm(half_clearance)),
        &|r| r.lateral_error_m < half_clearance,
    );
    band(
        "lateral",
        format!(
            "{:.3}–{:.3} mm (on the chamfer)",
            mm(half_clearance),
            mm(chamfer_limit)
        ),
        &|r| r.lateral_error_m >= half_clearance && r.lateral_error_m < chamfer_limit,
    );
    band(
        "lateral",
        format!("≥ {:.3} mm (beyond the chamfer)", mm(chamfer_limit)),
        &|r| r.lateral_error_m >= chamfer_limit,
    );
    band("tilt", "< c/μ (wedging-free)".to_owned(), &|r| {
        r.tilt_deg.to_radians() < c / r.friction.max(1e-9)
    });
    band("tilt", "≥ c/μ".to_owned(), &|r| {
        r.tilt_deg.to_radians() >= c / r.friction.max(1e-9)
    });
    band("friction", "< 0.3".to_owned(), &|r| r.friction < 0.3);
    band("friction", "0.3–0.4".to_owned(), &|r| {
        (0.3..0.4).contains(&r.friction)
    });
    band("friction", "≥ 0.4".to_owned(), &|r| r.friction >= 0.4);
    out
}

fn print_table(o: &Output) {
    println!(
        "peghole sweep --sim: {} runs, seed {}, {} threads, {:.1} s wall",
        o.n, o.seed, o.threads, o.wall_time_s
    );
    println!(
        "success      {}/{} ({:.1} %)",
        o.successes,
        o.n,
        100.0 * o.success_rate
    );
    let f = &o.peak_force;
    println!(
        "peak force   mean {:.1} N, p50 {:.1} N, p95 {:.1} N, max {:.1} N",
        f.mean_n, f.p50_n, f.p95_n, f.max_n
    );
    println!(
        "{:<10} {:<38} {:>5} {:>8}",
        "variable", "band", "runs", "success"
    );
    for b in &o.bands {
        let rate = if b.runs == 0 {
            "—".to_owned()
        } else {
            format!("{:.0} %", 100.0 * b.success_rate)
        };
        println!(
            "{:<10} {:<38} {:>5} {:>8}",
            b.variable, b.range, b.runs, rate
        );
    }
    let failures: Vec<&RunResult> = o.runs.iter().filter(|r| !r.success).collect();
    if !failures.is_empty() {
        println!("failures");
        for r in failures.iter().take(10) {
            println!(
                "  run {:>4}: lateral {:.3} mm, tilt {:.2}°, μ {:.2}: {}",
                r.index,
                r.lateral_error_m * 1e3,
                r.tilt_deg,
                r.friction,
                r.failure.as_deref().unwrap_or("?")
            );
        }
    }
}
