//! `sim/step/default_insertion`: the default scenario (1.5° tilt, 0.4 mm lateral error onto
//! the chamfer, μ 0.3, 128-stave bore) driven down at 5 mm/s with the passive wrist until the
//! peg is 25 mm deep; one iteration is the whole insertion. Throughput is reported in steps/s;
//! real-time factor = steps/s × dt.

use admittance::Twist;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use sim::{Sim, SimConfig};

/// 5 mm above the entry + 25 mm + spring take-up, at 5 mm/s.
const STEPS: u64 = 6500;

fn insertion(config: &SimConfig) -> f64 {
    let mut sim = Sim::new(config, 1).expect("default scenario is valid");
    let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
    for _ in 0..STEPS {
        sim.step(&down);
    }
    sim.diagnostics().inserted_depth_m
}

fn bench(c: &mut Criterion) {
    let config = SimConfig::default();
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

criterion_group!(benches, bench);
criterion_main!(benches);
