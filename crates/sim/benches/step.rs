//! `sim/step/default_insertion`: the default cell (exact round bore with chamfer, μ 0.3, default
//! solver and tool) inserting a peg tilted 1.5° with 30 µm lateral error under a passive wrist
//! compliance at the tip (2e4 N/m, 20 N·m/rad), the flange driven down at 5 mm/s until the peg
//! is ~25 mm deep: one-point contact, two-point contact from ℓ ≈ 4 mm, sliding. One iteration
//! is the whole insertion. Throughput is in steps/s; real-time factor = steps/s × dt.
//!
//! (The default initial error, 0.4 mm onto the chamfer, needs the admittance controller to
//! enter; without one the passive wrist stalls on the chamfer edge, which is not the contact
//! load of an insertion.)

// criterion's `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// 1 mm above the entry + 25 mm + spring take-up, at 5 mm/s.
const STEPS: u64 = 5500;

fn insertion(config: &SimConfig) -> f64 {
    let mut sim = Sim::new(config, 1).expect("default scenario is valid");
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
    for _ in 0..STEPS {
        sim.step(&down);
    }
    sim.diagnostics().inserted_depth_m
}

fn bench(c: &mut Criterion) {
    let config = SimConfig::reference_insertion();
    let depth = insertion(&config);
    let started = std::time::Instant::now();
    insertion(&config);
    let steps_per_s = STEPS as f64 / started.elapsed().as_secs_f64();
    println!(
        "default insertion: final depth {:.1} mm, {steps_per_s:.0} steps/s, real-time factor {:.2} at dt {} s",
        depth * 1e3,
        steps_per_s * config.solver.dt_s,
        config.solver.dt_s
    );
    let mut group = c.benchmark_group("sim/step");
    group.sample_size(10);
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("default_insertion", |b| b.iter(|| insertion(&config)));
    group.finish();
}

/// The same insertion through the 128-stave compound (`bore_contact = "staves"`), for the
/// comparison in docs/benchmarks.md.
fn bench_staves(c: &mut Criterion) {
    let mut config = SimConfig::reference_insertion();
    config.geometry.bore_contact = peghole_sim::BoreContact::Staves;
    // Manifold clustering pays off for the stave compound's many adjacent contacts.
    config.solver.contact_clustering = true;
    let mut group = c.benchmark_group("sim/step");
    group.sample_size(10);
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("default_insertion_staves", |b| {
        b.iter(|| insertion(&config))
    });
    group.finish();
}

criterion_group!(benches, bench, bench_staves);
criterion_main!(benches);
