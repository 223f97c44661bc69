//! The sweep's summary: success rate, peak-force quantiles, search times and success by band of
//! each drawn variable, as JSON or a table. A function of the runs in index order only, so a
//! sweep and the merge of its shards print the same numbers to the bit.

use anyhow::Context;
use serde::Serialize;

use peghole_scenario::Scenario;

use super::shard_file::{RunResult, SweepIdentity};

/// Success and peak force of the runs in one band of one variable.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Band {
    pub(super) variable: &'static str,
    pub(super) range: String,
    pub(super) runs: usize,
    pub(super) successes: usize,
    pub(super) success_rate: f64,
}

#[derive(Debug, Clone, Serialize)]
pub(super) struct ForceStats {
    pub(super) mean_n: f64,
    p50_n: f64,
    p95_n: f64,
    pub(super) max_n: f64,
}

/// How long the runs that searched for the hole searched, s of plant time.
#[derive(Debug, Clone, Serialize)]
pub(super) struct SearchStats {
    /// Runs that searched.
    pub(super) runs: usize,
    /// Of those, the ones that ended inserted.
    pub(super) inserted: usize,
    pub(super) mean_s: f64,
    pub(super) max_s: f64,
}

pub(super) fn search_stats(runs: &[RunResult]) -> SearchStats {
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
pub(super) struct Output {
    pub(super) n: usize,
    pub(super) seed: u64,
    pub(super) successes: usize,
    pub(super) success_rate: f64,
    pub(super) peak_force: ForceStats,
    /// Search time over the runs that searched for the hole.
    pub(super) search: SearchStats,
    pub(super) bands: Vec<Band>,
    /// Wall time of the sweep; `null` for a merge (the shards ran elsewhere).
    pub(super) wall_time_s: Option<f64>,
    /// Worker threads of the sweep; `null` for a merge.
    pub(super) threads: Option<usize>,
    /// Files a merge read; `null` for a sweep run here.
    pub(super) merged_files: Option<usize>,
    pub(super) runs: Vec<RunResult>,
}

/// The summary of a whole sweep: `runs` must be every run, in index order (the sums and the
/// quantiles then come out the same to the bit however the runs were computed).
pub(super) fn summarize(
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

pub(super) fn print_output(output: &Output, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(output)?);
    } else {
        print_table(output);
    }
    Ok(())
}

pub(super) fn force_stats(runs: &[RunResult]) -> ForceStats {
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
pub(super) fn bands(runs: &[RunResult], base: &Scenario) -> Vec<Band> {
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
    // Half-decade bands of the drawn wrist stiffness (only when `--stiffness-min/-max` drew it):
    // edges at 1, 2, 5 × 10ⁿ N/m, clipped to the runs' range.
    let drawn: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.wrist_stiffness_n_per_m)
        .collect();
    if let (Some(lo), Some(hi)) = (
        drawn.iter().copied().reduce(f64::min),
        drawn.iter().copied().reduce(f64::max),
    ) {
        let mut edges = Vec::new();
        let mut decade = 10f64.powi(lo.log10().floor() as i32);
        while decade <= hi {
            for m in [1.0, 2.0, 5.0] {
                edges.push(m * decade);
            }
            decade *= 10.0;
        }
        edges.push(decade);
        for pair in edges.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            if b <= lo || a > hi {
                continue;
            }
            band("stiffness", format!("{a:.0e}–{b:.0e} N/m"), &|r| {
                r.wrist_stiffness_n_per_m.is_some_and(|k| k >= a && k < b)
            });
        }
    }
    out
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
