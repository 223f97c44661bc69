//! Times the `sim/step/default_insertion` scene (`benches/step.rs`) by CPU time rather than
//! wall time, for a shared, loaded machine: `cargo run --release -p sim --example step_timing
//! [runs] [staves]`. Prints steps per CPU-second of this process, wall steps/s and the load
//! average.

use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// Same as the bench: 1 mm above the entry + 25 mm + spring take-up, at 5 mm/s.
const STEPS: u64 = 5500;

/// CPU time of this process (user + system), s.
fn cpu_time_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name: utime and stime are the 12th and 13th (clock ticks).
    let after = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let mut args = std::env::args().skip(1);
    let runs: u32 = args.next().and_then(|a| a.parse().ok()).unwrap_or(3);
    let mut config = SimConfig::reference_insertion();
    if args.next().as_deref() == Some("staves") {
        config.geometry.bore_contact = peghole_sim::BoreContact::Staves;
        config.solver.contact_clustering = true;
    }
    if let Some(n) = std::env::var("PGS").ok().and_then(|v| v.parse().ok()) {
        config.solver.pgs_iterations = n;
    }
    if let Some(n) = std::env::var("SUBSTEPS").ok().and_then(|v| v.parse().ok()) {
        config.solver.substeps = n;
    }
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
    let (cpu0, wall0) = (cpu_time_s(), std::time::Instant::now());
    let mut depth = 0.0;
    for _ in 0..runs {
        let mut sim = Sim::new(&config, 1).expect("the bench scene is valid");
        for _ in 0..STEPS {
            sim.step(&down);
        }
        depth = sim.diagnostics().inserted_depth_m;
    }
    let (cpu, wall) = (cpu_time_s() - cpu0, wall0.elapsed().as_secs_f64());
    let steps = (runs as u64 * STEPS) as f64;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "{steps} steps, final depth {:.2} mm: {:.0} steps per CPU-second ({:.1} µs/step), \
         {:.0} steps/s wall; load {}",
        depth * 1e3,
        steps / cpu,
        1e6 * cpu / steps,
        steps / wall,
        load.trim()
    );
}
