//! The sweep's summary: success rate, peak-force quantiles, search times and success by band of
//! each drawn variable, as JSON or a table. A function of the runs in index order only, so a
//! sweep and the merge of its shards print the same numbers to the bit.

use anyhow::Context;
use peghole_scenario::{Scenario, SweepSummary};

use super::shard_file::{RunResult, SweepIdentity};

/// The `--json` output (peghole-scenario's, shared with the Python package).
pub(super) type Output = SweepSummary;

/// The summary of a whole sweep: `runs` must be every run, in index order (the sums and the
/// quantiles then come out the same to the bit however the runs were computed).
pub(super) fn summarize(
    identity: &SweepIdentity,
    runs: Vec<RunResult>,
    wall_time_s: Option<f64>,
    merged_files: Option<usize>,
) -> anyhow::Result<Output> {
    // The band edges come from the scenario as the header records it, so a sweep and a merge
    // (which has only the header) use the very same numbers.
    let base = Scenario::from_toml_str(&identity.scenario_toml)
        .context("the sweep's base scenario does not parse")?;
    Ok(SweepSummary::new(
        &base,
        identity.seed,
        runs,
        wall_time_s,
        wall_time_s.map(|_| rayon::current_num_threads()),
        merged_files,
    ))
}

pub(super) fn print_output(output: &Output, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(output)?);
    } else {
        print_table(output);
    }
    Ok(())
}

pub(super) fn print_table(o: &Output) {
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
