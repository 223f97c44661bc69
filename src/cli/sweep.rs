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

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, LineWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use peghole_ft_calib::FitOptions;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use peghole_log::LogSink;
use peghole_scenario::Scenario;
use peghole_scenario::run_sim_insertion;
use peghole_scenario::{CalibSimOptions, calib_sim};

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

/// What `--shard` asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `--shard K/N`.
    Explicit(Shard),
    /// `--shard auto`: from the cluster engine's environment.
    Auto,
}

/// Shard `number` of `count`: the runs whose index is `number − 1` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based, as in `--shard K/N`.
    number: usize,
    count: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    const WHOLE: Shard = Shard {
        number: 1,
        count: 1,
    };

    fn new(number: usize, count: usize) -> Result<Shard, String> {
        if count == 0 {
            return Err(format!("{number}/{count}: N must be at least 1"));
        }
        if number == 0 || number > count {
            return Err(format!(
                "{number}/{count}: K counts from 1 to N (the first of 4 shards is 1/4)"
            ));
        }
        Ok(Shard { number, count })
    }

    fn holds(&self, index: usize) -> bool {
        index % self.count == self.number - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.number, self.count)
    }
}

fn parse_shard_arg(text: &str) -> Result<ShardArg, String> {
    if text == "auto" {
        return Ok(ShardArg::Auto);
    }
    let parse = |part: &str| part.trim().parse::<usize>().ok();
    match text.split_once('/').map(|(k, n)| (parse(k), parse(n))) {
        Some((Some(k), Some(n))) => Shard::new(k, n).map(ShardArg::Explicit),
        _ => Err(format!(
            "{text:?}: expected K/N with whole numbers 1 ≤ K ≤ N (e.g. 2/4), or auto"
        )),
    }
}

/// Environment variable of a Kubernetes Indexed Job that carries the completion count: the
/// control plane sets only the index (`JOB_COMPLETION_INDEX`), so the manifest must pass
/// `spec.completions` itself (deploy/k8s/sweep-job.yaml, docs/cluster.md).
pub const K8S_SHARD_COUNT_VAR: &str = "PEGHOLE_SHARD_COUNT";

/// `--shard auto`: K and N from a Slurm job array or a Kubernetes Indexed Job, read through
/// `var` (the process environment in use, a map in the tests). The error names the variable
/// that is missing or wrong. Returns the shard and where it came from, for the report.
fn shard_from_env(var: &dyn Fn(&str) -> Option<String>) -> anyhow::Result<(Shard, String)> {
    let number = |name: &str| -> anyhow::Result<usize> {
        let Some(value) = var(name) else {
            bail!("--shard auto: {name} is not set");
        };
        value.trim().parse::<usize>().map_err(|_| {
            anyhow::anyhow!("--shard auto: {name}={value:?} is not a whole number >= 0")
        })
    };
    match (var("SLURM_ARRAY_TASK_ID"), var("JOB_COMPLETION_INDEX")) {
        (Some(_), Some(_)) => bail!(
            "--shard auto: both SLURM_ARRAY_TASK_ID (Slurm) and JOB_COMPLETION_INDEX \
             (Kubernetes) are set; pass --shard K/N"
        ),
        (None, None) => bail!(
            "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor \
             JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; pass --shard K/N"
        ),
        (Some(_), None) => {
            // An array `--array=MIN-MAX:STEP` numbers its tasks MIN, MIN+STEP, …, MAX; the
            // shard is the task's position in that progression. A list such as `1,3,7` is no
            // progression, and its count gives it away (docs/cluster.md).
            let id = number("SLURM_ARRAY_TASK_ID")?;
            let min = number("SLURM_ARRAY_TASK_MIN")?;
            let max = number("SLURM_ARRAY_TASK_MAX")?;
            let step = number("SLURM_ARRAY_TASK_STEP")?;
            let count = number("SLURM_ARRAY_TASK_COUNT")?;
            if step == 0 {
                bail!("--shard auto: SLURM_ARRAY_TASK_STEP=0 is not a step");
            }
            if min > max {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_MIN={min} is above SLURM_ARRAY_TASK_MAX={max}"
                );
            }
            if id < min || id > max || (id - min) % step != 0 {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_ID={id} is not one of the tasks \
                     {min}..={max} in steps of {step} (SLURM_ARRAY_TASK_MIN/MAX/STEP)"
                );
            }
            let in_range = (max - min) / step + 1;
            if count != in_range {
                bail!(
                    "--shard auto: SLURM_ARRAY_TASK_COUNT={count}, but {min}..={max} in steps of \
                     {step} holds {in_range} tasks: the array is not one evenly stepped range \
                     (e.g. --array=1,3,7); submit --array=A-B[:S] or pass --shard K/N"
                );
            }
            let shard = Shard::new((id - min) / step + 1, count)
                .map_err(|e| anyhow::anyhow!("--shard auto from Slurm: {e}"))?;
            Ok((
                shard,
                format!("Slurm array task {id} of {min}..={max} step {step}"),
            ))
        }
        (None, Some(_)) => {
            let index = number("JOB_COMPLETION_INDEX")?;
            if var(K8S_SHARD_COUNT_VAR).is_none() {
                bail!(
                    "--shard auto: JOB_COMPLETION_INDEX is set but {K8S_SHARD_COUNT_VAR} is not: \
                     Kubernetes does not tell a pod its Job's completion count; set \
                     {K8S_SHARD_COUNT_VAR} to spec.completions in the Job's manifest \
                     (deploy/k8s/sweep-job.yaml)"
                );
            }
            let count = number(K8S_SHARD_COUNT_VAR)?;
            if count == 0 || index >= count {
                bail!(
                    "--shard auto: JOB_COMPLETION_INDEX={index} is not below \
                     {K8S_SHARD_COUNT_VAR}={count} (the index counts from 0 to \
                     spec.completions − 1)"
                );
            }
            let shard = Shard::new(index + 1, count)
                .map_err(|e| anyhow::anyhow!("--shard auto from Kubernetes: {e}"))?;
            Ok((shard, format!("Kubernetes completion index {index}")))
        }
    }
}

/// One insertion of the sweep: a line of a shard file, and an entry of `runs` in the JSON.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct RunResult {
    index: usize,
    seed: u64,
    lateral_error_m: f64,
    tilt_deg: f64,
    friction: f64,
    success: bool,
    /// inserted, hole_not_found, jammed, wedged, over_force_abort, fault.
    outcome: String,
    failure: Option<String>,
    max_force_n: f64,
    final_depth_m: f64,
    /// Time the run spent searching for the hole, s of plant time.
    search_time_s: f64,
    sim_time_s: f64,
    /// The only field that depends on the machine: not part of the summary.
    wall_time_s: f64,
}

/// Everything a run's result depends on besides its index. Two shard files merge only if
/// theirs are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SweepIdentity {
    /// Version of this line format.
    format: u32,
    peghole_version: String,
    /// CRC-32 and length of the executable that ran the shard: a rebuilt binary may compute
    /// other results, and the version number alone does not change with every commit.
    executable: String,
    n: usize,
    seed: u64,
    lateral_max_mm: f64,
    tilt_max_deg: f64,
    friction_min: f64,
    friction_max: f64,
    /// The effective base scenario, as `insert --print-scenario` writes it.
    scenario_toml: String,
}

const LINE_FORMAT: u32 = 2;

impl SweepIdentity {
    /// What differs between two sweeps, by field, for the error message.
    fn differences(&self, other: &SweepIdentity) -> Vec<String> {
        let mut out = Vec::new();
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                out.push(format!("{name} {a} vs {b}"));
            }
        };
        field(
            "line format",
            self.format.to_string(),
            other.format.to_string(),
        );
        field(
            "peghole version",
            self.peghole_version.clone(),
            other.peghole_version.clone(),
        );
        field(
            "executable",
            self.executable.clone(),
            other.executable.clone(),
        );
        field("--n", self.n.to_string(), other.n.to_string());
        field("--seed", self.seed.to_string(), other.seed.to_string());
        field(
            "--lateral-max-mm",
            self.lateral_max_mm.to_string(),
            other.lateral_max_mm.to_string(),
        );
        field(
            "--tilt-max-deg",
            self.tilt_max_deg.to_string(),
            other.tilt_max_deg.to_string(),
        );
        field(
            "--friction-min",
            self.friction_min.to_string(),
            other.friction_min.to_string(),
        );
        field(
            "--friction-max",
            self.friction_max.to_string(),
            other.friction_max.to_string(),
        );
        if self.scenario_toml != other.scenario_toml {
            out.push("the base scenario (--scenario) differs".to_owned());
        }
        out
    }
}

/// The first line of a shard file (and of each shard in a concatenated file).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Header {
    sweep: SweepIdentity,
    shard: Shard,
}

/// One line of a shard file: `{"header": …}` or `{"run": …}`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Line {
    Header(Box<Header>),
    Run(RunResult),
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

/// How long the runs that searched for the hole searched, s of plant time.
#[derive(Debug, Clone, Serialize)]
struct SearchStats {
    /// Runs that searched.
    runs: usize,
    /// Of those, the ones that ended inserted.
    inserted: usize,
    mean_s: f64,
    max_s: f64,
}

fn search_stats(runs: &[RunResult]) -> SearchStats {
    let searched: Vec<&RunResult> = runs.iter().filter(|r| r.search_time_s > 0.0).collect();
    let total: f64 = searched.iter().map(|r| r.search_time_s).sum();
    SearchStats {
        runs: searched.len(),
        inserted: searched.iter().filter(|r| r.success).count(),
        mean_s: if searched.is_empty() {
            0.0
        } else {
            total / searched.len() as f64
        },
        max_s: searched.iter().map(|r| r.search_time_s).fold(0.0, f64::max),
    }
}

/// The `--json` output. Everything but `wall_time_s`, `threads`, `merged_files` and the runs'
/// `wall_time_s` is a function of the runs' results in index order: identical between a sweep
/// and the merge of its shards.
#[derive(Debug, Serialize)]
struct Output {
    n: usize,
    seed: u64,
    successes: usize,
    success_rate: f64,
    peak_force: ForceStats,
    /// Search time over the runs that searched for the hole.
    search: SearchStats,
    bands: Vec<Band>,
    /// Wall time of the sweep; `null` for a merge (the shards ran elsewhere).
    wall_time_s: Option<f64>,
    /// Worker threads of the sweep; `null` for a merge.
    threads: Option<usize>,
    /// Files a merge read; `null` for a sweep run here.
    merged_files: Option<usize>,
    runs: Vec<RunResult>,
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
            let seed = args.seed.wrapping_add(index as u64);
            let (scenario, lateral, tilt, friction) = draw(&base, &args, seed);
            let run =
                run_sim_insertion(&scenario, seed, &calibration, &mut LogSink::default(), None)
                    .with_context(|| format!("sweep run {index} (seed {seed})"))?;
            progress.inc(1);
            let r = &run.report;
            let result = RunResult {
                index,
                seed,
                lateral_error_m: lateral,
                tilt_deg: tilt.to_degrees(),
                friction,
                success: r.success,
                outcome: r.outcome.name().to_owned(),
                failure: r.failure.as_ref().map(ToString::to_string),
                max_force_n: r.max_force_n,
                final_depth_m: r.final_depth_m,
                search_time_s: r.search_time_s,
                sim_time_s: r.plant_time_s,
                wall_time_s: r.wall_time_s,
            };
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

/// The summary of a whole sweep: `runs` must be every run, in index order (the sums and the
/// quantiles then come out the same to the bit however the runs were computed).
fn summarize(
    identity: &SweepIdentity,
    runs: Vec<RunResult>,
    wall_time_s: Option<f64>,
    merged_files: Option<usize>,
) -> anyhow::Result<Output> {
    debug_assert!(runs.iter().enumerate().all(|(i, r)| r.index == i));
    // The band edges come from the scenario as the header records it, so a sweep and a merge
    // (which has only the header) use the very same numbers.
    let base = Scenario::from_toml_str(&identity.scenario_toml)
        .context("the sweep's base scenario does not parse")?;
    let successes = runs.iter().filter(|r| r.success).count();
    Ok(Output {
        n: runs.len(),
        seed: identity.seed,
        successes,
        success_rate: successes as f64 / runs.len() as f64,
        peak_force: force_stats(&runs),
        search: search_stats(&runs),
        bands: bands(&runs, &base),
        wall_time_s,
        threads: wall_time_s.map(|_| rayon::current_num_threads()),
        merged_files,
        runs,
    })
}

fn print_output(output: &Output, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(output)?);
    } else {
        print_table(output);
    }
    Ok(())
}

/// A CRC-32 and the length of the running executable: cheap (tens of ms for a 100 MB debug
/// build) and enough to tell two builds apart; not a security measure.
fn executable_fingerprint() -> anyhow::Result<String> {
    let path = std::env::current_exe().context("locating the peghole executable")?;
    let mut file = File::open(&path).with_context(|| {
        format!(
            "reading the executable {} (for its fingerprint)",
            path.display()
        )
    })?;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0_u8; 1 << 20];
    let mut len: u64 = 0;
    loop {
        let got = file
            .read(&mut buf)
            .with_context(|| format!("reading the executable {}", path.display()))?;
        if got == 0 {
            break;
        }
        hasher.update(&buf[..got]);
        len += got as u64;
    }
    Ok(format!("crc32 {:08x}, {len} bytes", hasher.finalize()))
}

/// `--out`: the header first, then each run's line as soon as it is done (a line at a time, so
/// a killed job leaves whole lines and at most one cut-off last line, which the merge reports).
struct ShardWriter {
    path: PathBuf,
    file: Mutex<LineWriter<File>>,
}

impl ShardWriter {
    fn create(path: &Path, header: &Header) -> anyhow::Result<ShardWriter> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let writer = ShardWriter {
            path: path.to_owned(),
            file: Mutex::new(LineWriter::new(file)),
        };
        writer.write_line(&Line::Header(Box::new(header.clone())))?;
        Ok(writer)
    }

    fn write_run(&self, run: &RunResult) -> anyhow::Result<()> {
        // Serialising a `RunResult` cannot fail (no maps with non-string keys), but a
        // non-finite number would come out as `null` and not read back: refuse it here.
        for (name, value) in [
            ("lateral_error_m", run.lateral_error_m),
            ("tilt_deg", run.tilt_deg),
            ("friction", run.friction),
            ("max_force_n", run.max_force_n),
            ("final_depth_m", run.final_depth_m),
            ("sim_time_s", run.sim_time_s),
            ("wall_time_s", run.wall_time_s),
        ] {
            if !value.is_finite() {
                bail!(
                    "sweep run {} (seed {}): {name} is {value}, which a shard file cannot hold",
                    run.index,
                    run.seed
                );
            }
        }
        self.write_line(&Line::Run(run.clone()))
    }

    fn write_line(&self, line: &Line) -> anyhow::Result<()> {
        let mut text = serde_json::to_string(line)?;
        text.push('\n');
        // A poisoned lock means another run panicked mid-write; its line is cut, the file
        // is reported broken by the merge either way.
        let mut file = self
            .file
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        file.write_all(text.as_bytes())
            .and_then(|()| file.flush())
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// Where a line came from, for error messages.
#[derive(Debug, Clone)]
struct Location {
    file: PathBuf,
    line: usize,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// `peghole sweep merge`: read every file, check that they are one sweep with every index once,
/// and print the sweep's summary.
fn merge(args: &MergeArgs) -> anyhow::Result<ExitCode> {
    let mut identity: Option<(SweepIdentity, Location)> = None;
    let mut runs: BTreeMap<usize, (RunResult, Location)> = BTreeMap::new();
    let mut duplicates: Vec<(usize, Location, Location)> = Vec::new();
    for path in &args.files {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let mut reader = BufReader::new(file);
        let mut shard: Option<Shard> = None;
        let mut text = String::new();
        let mut line_number = 0;
        loop {
            text.clear();
            line_number += 1;
            let here = Location {
                file: path.clone(),
                line: line_number,
            };
            let got = reader
                .read_line(&mut text)
                .with_context(|| format!("{here}: cannot read the line"))?;
            if got == 0 {
                break;
            }
            if !text.ends_with('\n') {
                bail!(
                    "{here}: the file ends in the middle of a line ({got} bytes after the last \
                     newline): the shard that wrote it was cut off (killed, or out of disk); \
                     run that shard again"
                );
            }
            if text.trim().is_empty() {
                continue;
            }
            let line: Line = serde_json::from_str(&text)
                .with_context(|| format!("{here}: not a line of a sweep shard file"))?;
            match line {
                Line::Header(header) => {
                    let Header { sweep, shard: s } = *header;
                    if Shard::new(s.number, s.count).is_err() {
                        bail!("{here}: the header names shard {s}, which does not exist");
                    }
                    if sweep.n == 0 {
                        bail!("{here}: the header names a sweep of --n 0 runs");
                    }
                    match &identity {
                        None => identity = Some((sweep, here.clone())),
                        Some((first, first_at)) => {
                            let differences = first.differences(&sweep);
                            if !differences.is_empty() {
                                bail!(
                                    "{here} is from a different sweep than {first_at}: {}",
                                    differences.join("; ")
                                );
                            }
                        }
                    }
                    shard = Some(s);
                }
                Line::Run(run) => {
                    let (Some(shard), Some((sweep, _))) = (shard, &identity) else {
                        bail!("{here}: a run line before the file's header line");
                    };
                    if run.index >= sweep.n {
                        bail!(
                            "{here}: run index {} is outside the sweep's --n {}",
                            run.index,
                            sweep.n
                        );
                    }
                    if !shard.holds(run.index) {
                        bail!(
                            "{here}: run index {} does not belong to shard {shard} named by the \
                             file's header",
                            run.index
                        );
                    }
                    let seed = sweep.seed.wrapping_add(run.index as u64);
                    if run.seed != seed {
                        bail!(
                            "{here}: run {} has seed {}, the sweep's seed base gives {seed}",
                            run.index,
                            run.seed
                        );
                    }
                    match runs.get(&run.index) {
                        Some((_, first_at)) => {
                            duplicates.push((run.index, first_at.clone(), here));
                        }
                        None => {
                            runs.insert(run.index, (run, here));
                        }
                    }
                }
            }
        }
        if shard.is_none() {
            bail!("{}: no header line: not a sweep shard file", path.display());
        }
    }
    let Some((identity, _)) = identity else {
        bail!("no shard files to merge");
    };
    if !duplicates.is_empty() {
        let listed: Vec<String> = duplicates
            .iter()
            .take(10)
            .map(|(index, a, b)| format!("{index} ({a} and {b})"))
            .collect();
        bail!(
            "run indices appear more than once: {}{} ({} in all); was a shard's file given twice?",
            listed.join(", "),
            if duplicates.len() > 10 { ", …" } else { "" },
            duplicates.len()
        );
    }
    let missing: Vec<usize> = (0..identity.n).filter(|i| !runs.contains_key(i)).collect();
    if !missing.is_empty() {
        bail!(
            "run indices missing from the merge: {} ({} of {}); a shard's file is missing or \
             its job did not finish",
            index_ranges(&missing),
            missing.len(),
            identity.n
        );
    }
    let runs: Vec<RunResult> = runs.into_values().map(|(run, _)| run).collect();
    let output = summarize(&identity, runs, None, Some(args.files.len()))?;
    print_output(&output, args.json)?;
    Ok(ExitCode::SUCCESS)
}

/// `0, 4, 5, 6, 9` → `0, 4–6, 9` (at most 20 items, then `…`).
fn index_ranges(sorted: &[usize]) -> String {
    let mut items: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let start = sorted[i];
        let mut end = start;
        while i + 1 < sorted.len() && sorted[i + 1] == end + 1 {
            i += 1;
            end = sorted[i];
        }
        items.push(if end == start {
            start.to_string()
        } else {
            format!("{start}–{end}")
        });
        i += 1;
    }
    if items.len() > 20 {
        items.truncate(20);
        items.push("…".to_owned());
    }
    items.join(", ")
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
/// docs/contact.md §11.2); tilt against the wedging-free limit c/μ (§11.3, at the mean friction).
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
    // The first line is the only one that differs between a sweep and a merge of its shards.
    match (o.threads, o.wall_time_s, o.merged_files) {
        (Some(threads), Some(wall), _) => println!(
            "peghole sweep --sim: {} runs, seed {}, {threads} threads, {wall:.1} s wall",
            o.n, o.seed
        ),
        (_, _, files) => println!(
            "peghole sweep merge: {} runs, seed {}, from {} files",
            o.n,
            o.seed,
            files.unwrap_or(0)
        ),
    }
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
    let s = &o.search;
    if s.runs > 0 {
        println!(
            "search       {} runs searched ({} inserted): mean {:.1} s, max {:.1} s",
            s.runs, s.inserted, s.mean_s, s.max_s
        );
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn from(vars: &[(&str, &str)]) -> anyhow::Result<Shard> {
        let map: HashMap<String, String> = vars
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        shard_from_env(&|name| map.get(name).cloned()).map(|(shard, _)| shard)
    }

    fn slurm(id: &str, count: &str, min: &str, max: &str, step: &str) -> anyhow::Result<Shard> {
        from(&[
            ("SLURM_ARRAY_TASK_ID", id),
            ("SLURM_ARRAY_TASK_COUNT", count),
            ("SLURM_ARRAY_TASK_MIN", min),
            ("SLURM_ARRAY_TASK_MAX", max),
            ("SLURM_ARRAY_TASK_STEP", step),
        ])
    }

    #[test]
    fn slurm_tasks_are_numbered_by_their_place_in_the_range() {
        // --array=0-3
        for id in 0..4 {
            let s = slurm(&id.to_string(), "4", "0", "3", "1").expect("shard");
            assert_eq!((s.number, s.count), (id + 1, 4));
        }
        // --array=5-8: an array that does not start at 0.
        assert_eq!(slurm("5", "4", "5", "8", "1").expect("shard").number, 1);
        assert_eq!(slurm("8", "4", "5", "8", "1").expect("shard").number, 4);
        // --array=1-7:2 → 1, 3, 5, 7.
        assert_eq!(slurm("5", "4", "1", "7", "2").expect("shard").number, 3);
        // --array=0-15:4 → 0, 4, 8, 12 (MAX is the highest task, 12).
        assert_eq!(slurm("12", "4", "0", "12", "4").expect("shard").number, 4);
        // A one-task array.
        let s = slurm("9", "1", "9", "9", "1").expect("shard");
        assert_eq!((s.number, s.count), (1, 1));
    }

    #[test]
    fn slurm_arrays_that_are_no_even_range_are_refused() {
        // --array=1,3,7 (COUNT 3; what Slurm puts in STEP for a list is not relied on).
        for step in ["1", "2"] {
            let e = slurm("3", "3", "1", "7", step).expect_err("a list");
            assert!(e.to_string().contains("SLURM_ARRAY_TASK_COUNT=3"), "{e}");
        }
        let e = slurm("4", "4", "1", "7", "2").expect_err("off the progression");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_ID=4"), "{e}");
        let e = slurm("1", "4", "1", "7", "0").expect_err("no step");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_STEP=0"), "{e}");
        let e = slurm("1", "4", "8", "7", "1").expect_err("min above max");
        assert!(e.to_string().contains("SLURM_ARRAY_TASK_MIN=8"), "{e}");
        let e = slurm("1", "-4", "0", "3", "1").expect_err("negative");
        assert!(
            e.to_string().contains("SLURM_ARRAY_TASK_COUNT=\"-4\""),
            "{e}"
        );
    }

    #[test]
    fn kubernetes_index_counts_from_zero_against_the_passed_count() {
        let s = from(&[("JOB_COMPLETION_INDEX", "3"), (K8S_SHARD_COUNT_VAR, "4")]).expect("shard");
        assert_eq!((s.number, s.count), (4, 4));
        let e = from(&[("JOB_COMPLETION_INDEX", "0"), (K8S_SHARD_COUNT_VAR, "0")])
            .expect_err("no completions");
        assert!(e.to_string().contains("PEGHOLE_SHARD_COUNT=0"), "{e}");
    }

    #[test]
    fn shards_partition_the_indices() {
        let shards: Vec<Shard> = (1..=3).map(|k| Shard::new(k, 3).expect("shard")).collect();
        for index in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.holds(index)).count(), 1);
            assert!(shards[index % 3].holds(index));
        }
        assert!(Shard::WHOLE.holds(17));
    }

    #[test]
    fn index_lists_collapse_runs_of_consecutive_indices() {
        assert_eq!(index_ranges(&[0, 4, 5, 6, 9]), "0, 4–6, 9");
        assert_eq!(index_ranges(&[3]), "3");
        let many: Vec<usize> = (0..100).map(|i| 2 * i).collect();
        assert!(index_ranges(&many).ends_with(", …"));
    }
}
