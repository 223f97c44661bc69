//! `peghole sweep --sim`: Monte Carlo over the initial lateral and tilt errors and the friction
//! coefficient; success rates per error band and peak-force statistics.
//!
//! One simulated calibration is run first (the sensor truth does not change between runs) and
//! its result compensates every insertion, as on a real cell calibrated once. Runs go in
//! parallel over every core (rayon); run `i` draws its errors from its own generator seeded
//! `seed + i`, so a run's result depends on its index only, not on the thread count or on which
//! process ran it.
//!
//! That is what makes a sweep shardable across machines (docs/cluster.md):
//! `--shard K/N --out FILE` runs the indices `i ≡ K−1 (mod N)` and writes a header line (what
//! identifies the sweep: `--n`, the seed base, the draw ranges, the base scenario, the peghole
//! version and a fingerprint of the executable) and then one JSON line per run as it finishes;
//! `peghole sweep merge FILES…` checks that every file belongs to the same sweep and that every
//! index is there exactly once, and computes the summary from the runs in index order with the
//! same code as the unsharded sweep, so the numbers are identical to the last bit. `--shard auto`
//! takes K and N from a Slurm job array or a Kubernetes Indexed Job.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use peghole_ft_calib::FitOptions;
use rayon::prelude::*;

mod shard_env;
mod shard_file;
mod stats;

use peghole_scenario::{CalibSimOptions, calib_sim};
use peghole_scenario::{Scenario, SweepRanges, sweep_run};
pub use shard_env::{Shard, ShardArg};
use shard_env::{parse_shard_arg, shard_from_env};
use shard_file::{
    Header, LINE_FORMAT, RunResult, ShardWriter, SweepIdentity, executable_fingerprint, read_shards,
};
use stats::{print_output, summarize};

/// Flags of `peghole sweep`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    /// `merge`: combine the files of a sharded sweep.
    #[command(subcommand)]
    pub action: Option<Action>,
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
    /// Smallest wrist stiffness, N/m: with `--stiffness-max`, each run draws the simulated
    /// wrist's linear stiffness log-uniformly between the two (its angular stiffness scaled by
    /// the same factor, its damping kept) and the summary reports success per half-decade.
    #[arg(long, value_name = "N/m", requires = "stiffness_max")]
    pub stiffness_min: Option<f64>,
    /// Largest wrist stiffness, N/m (see `--stiffness-min`).
    #[arg(long, value_name = "N/m", requires = "stiffness_min")]
    pub stiffness_max: Option<f64>,
    /// Smallest diametral clearance, µm: with `--clearance-max-um`, each run draws the hole's
    /// diameter as the peg's plus a clearance uniform between the two, and the summary reports
    /// success per band.
    #[arg(long, value_name = "µm", requires = "clearance_max_um")]
    pub clearance_min_um: Option<f64>,
    /// Largest diametral clearance, µm (see `--clearance-min-um`).
    #[arg(long, value_name = "µm", requires = "clearance_min_um")]
    pub clearance_max_um: Option<f64>,
    /// Smallest tool mass, kg: with `--tool-mass-max-kg`, each run draws the simulated tool's
    /// mass uniformly between the two (its centre of mass kept, its inertia scaled with the
    /// mass), is compensated with a simulated calibration of that tool, and the summary
    /// reports success per band.
    #[arg(long, value_name = "kg", requires = "tool_mass_max_kg")]
    pub tool_mass_min_kg: Option<f64>,
    /// Largest tool mass, kg (see `--tool-mass-min-kg`).
    #[arg(long, value_name = "kg", requires = "tool_mass_min_kg")]
    pub tool_mass_max_kg: Option<f64>,
    /// Print the scenario run I of this sweep draws (a valid scenario file, whose first
    /// comment line gives the `peghole insert` command that replays the run exactly) and exit:
    /// a failure in a sweep's table can be rerun, logged and plotted on its own.
    #[arg(long, value_name = "I", conflicts_with_all = ["shard", "out", "json"])]
    pub print_run: Option<u64>,
    /// Run only shard K of N: the runs whose index is K−1 modulo N (K counts from 1). `auto`
    /// takes K and N from a Slurm job array or a Kubernetes Indexed Job (docs/cluster.md).
    /// Needs `--out`; `peghole sweep merge` combines the shards' files.
    #[arg(long, value_name = "K/N|auto", value_parser = parse_shard_arg, requires = "out")]
    pub shard: Option<ShardArg>,
    /// Write a header line naming the sweep, then one JSON line per run as it finishes, to
    /// this file (for `peghole sweep merge`). Truncates the file.
    #[arg(long, value_name = "FILE.jsonl")]
    pub out: Option<PathBuf>,
}

/// `peghole sweep` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// Merge the files of a sharded sweep (`--shard K/N --out FILE`) and print the summary the
    /// unsharded sweep prints, with identical numbers.
    Merge(MergeArgs),
}

/// Flags of `peghole sweep merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The shards' files, in any order (a file holding several shards one after the other,
    /// as `cat` makes, is fine).
    #[arg(required = true, value_name = "FILE")]
    pub files: Vec<PathBuf>,
    /// Print JSON (every run and the summary) instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `peghole sweep` (or `peghole sweep merge`).
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(Action::Merge(merge_args)) = &args.action {
        return merge(merge_args);
    }
    if !args.sim {
        bail!("`peghole sweep` runs in simulation only: pass --sim");
    }
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let pair = |lo: Option<f64>, hi: Option<f64>| lo.zip(hi).map(|(lo, hi)| [lo, hi]);
    // The checks are peghole-scenario's, shared with the Python `peghole.sweep`; the error
    // names the flags.
    let ranges = SweepRanges::new(
        args.lateral_max_mm,
        args.tilt_max_deg,
        [args.friction_min, args.friction_max],
        pair(args.stiffness_min, args.stiffness_max),
        pair(args.clearance_min_um, args.clearance_max_um),
        pair(args.tool_mass_min_kg, args.tool_mass_max_kg),
    )?;
    if let Some(index) = args.print_run {
        let base = match &args.scenario {
            Some(path) => Scenario::load(path)?,
            None => Scenario::default(),
        };
        let seed = args.seed.checked_add(index).ok_or_else(|| {
            anyhow::anyhow!("--seed {} + --print-run {index} overflows", args.seed)
        })?;
        let (scenario, _) = ranges.draw(&base, seed);
        println!(
            "# run {index} of `peghole sweep --seed {base_seed}`: replay with \
             `peghole insert --sim --scenario FILE --seed {seed} --calibration-seed {base_seed}`",
            base_seed = args.seed
        );
        print!("{}", scenario.to_toml()?);
        return Ok(ExitCode::SUCCESS);
    }
    let (shard, shard_source) = match args.shard {
        None => (Shard::WHOLE, None),
        Some(ShardArg::Explicit(shard)) => (shard, None),
        Some(ShardArg::Auto) => {
            let (shard, source) = shard_from_env(&|name| std::env::var(name).ok())?;
            (shard, Some(source))
        }
    };
    let base = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };
    let identity = SweepIdentity {
        format: LINE_FORMAT,
        peghole_version: env!("CARGO_PKG_VERSION").to_owned(),
        // Read only when it goes into a file: hashing the executable costs tens of ms.
        executable: match &args.out {
            Some(_) => executable_fingerprint()?,
            None => String::new(),
        },
        n: args.n,
        seed: args.seed,
        lateral_max_mm: args.lateral_max_mm,
        tilt_max_deg: args.tilt_max_deg,
        friction_min: args.friction_min,
        friction_max: args.friction_max,
        stiffness_min_n_per_m: args.stiffness_min,
        stiffness_max_n_per_m: args.stiffness_max,
        clearance_min_um: args.clearance_min_um,
        clearance_max_um: args.clearance_max_um,
        tool_mass_min_kg: args.tool_mass_min_kg,
        tool_mass_max_kg: args.tool_mass_max_kg,
        scenario_toml: base.to_toml()?,
    };
    // Opened before any work, so a bad path fails at once, not after the runs.
    let out = match &args.out {
        Some(path) => Some(ShardWriter::create(
            path,
            &Header {
                sweep: identity.clone(),
                shard,
            },
        )?),
        None => None,
    };
    let indices: Vec<usize> = (0..args.n).filter(|&i| shard.holds(i)).collect();

    let mut sim =
        peghole_sim::Sim::new(&base.sim, args.seed).context("building the simulated cell")?;
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .context("simulated calibration")?
    .report
    .calibration;

    let progress =
        ProgressBar::with_draw_target(Some(indices.len() as u64), ProgressDrawTarget::stderr());
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = std::time::Instant::now();
    let results: Vec<anyhow::Result<RunResult>> = indices
        .par_iter()
        .map(|&index| {
            let result = sweep_run(&base, &ranges, &calibration, args.seed, index)?;
            progress.inc(1);
            if let Some(out) = &out {
                out.write_run(&result)?;
            }
            Ok(result)
        })
        .collect();
    progress.finish_and_clear();
    let runs = results.into_iter().collect::<anyhow::Result<Vec<_>>>()?;
    let wall_time_s = started.elapsed().as_secs_f64();

    if args.shard.is_some() {
        let path = args.out.as_deref().unwrap_or(Path::new("-"));
        let from = shard_source.map(|s| format!(" ({s})")).unwrap_or_default();
        if args.json {
            let report = serde_json::json!({
                "shard": shard,
                "runs": runs.len(),
                "out": path,
                "wall_time_s": wall_time_s,
            });
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            println!(
                "peghole sweep --sim: shard {shard}{from}: {} of {} runs written to {} in {wall_time_s:.1} s; \
                 combine the shards with `peghole sweep merge`",
                runs.len(),
                args.n,
                path.display()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let output = summarize(&identity, runs, Some(wall_time_s), None)?;
    print_output(&output, args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// `peghole sweep merge`: read every file, check that they are one sweep with every index once,
/// and print the sweep's summary.
fn merge(args: &MergeArgs) -> anyhow::Result<ExitCode> {
    let (identity, runs) = read_shards(&args.files)?;
    let output = summarize(&identity, runs, None, Some(args.files.len()))?;
    print_output(&output, args.json)?;
    Ok(ExitCode::SUCCESS)
}
