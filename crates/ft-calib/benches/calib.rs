//! Hot paths of ft-calib: compensation of one reading, the paper fit on a usual pose set, and
//! a robust full fit on a long recording with contacts.

// criterion's `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

#[path = "../tests/common/mod.rs"]
mod common;

use common::{Rng, full_truth, samples};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::UnitQuaternion;
use peghole_ft_calib::{FitOptions, Model, Sample, fit, plan_poses};
use std::hint::black_box;

fn data(n: usize, outlier_every: usize) -> Vec<Sample> {
    let mut rng = Rng(42);
    let truth = full_truth(&mut rng, 15.0, 0.4, 2f64.to_radians(), 1f64.to_radians());
    let rotations: Vec<UnitQuaternion<f64>> = if n <= 64 {
        plan_poses(n)
            .expect("plan")
            .flange_rotation_vectors_in_base
            .iter()
            .map(|rv| UnitQuaternion::from_scaled_axis(*rv))
            .collect()
    } else {
        (0..n).map(|_| rng.rotation()).collect()
    };
    let mut s = samples(&mut rng, &truth, &rotations, 0.05, 0.003);
    if outlier_every > 0 {
        for w in s.iter_mut().step_by(outlier_every) {
            w.wrench_raw_in_sensor.force += rng.unit() * 10.0;
        }
    }
    s
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("ft-calib");

    let small = data(24, 0);
    let calibration = fit(&small, &FitOptions::default())
        .expect("fits")
        .calibration;
    let one = small[3];
    g.bench_with_input(BenchmarkId::new("compensate", 1), &one, |b, s| {
        b.iter(|| {
            calibration.compensate(
                black_box(&s.wrench_raw_in_sensor),
                black_box(&s.base_from_flange_rotation),
            )
        })
    });

    let paper = FitOptions {
        model: Model::Paper,
        robust: false,
        ..FitOptions::default()
    };
    g.bench_with_input(BenchmarkId::new("fit_paper", 24), &small, |b, s| {
        b.iter(|| fit(black_box(s), &paper).expect("fits"))
    });

    let large = data(100_000, 10);
    let full = FitOptions {
        model: Model::Full,
        robust: true,
        ..FitOptions::default()
    };
    g.sample_size(10);
    g.bench_with_input(
        BenchmarkId::new("fit_full_robust", 100_000),
        &large,
        |b, s| b.iter(|| fit(black_box(s), &full).expect("fits")),
    );
    g.finish();
}

criterion_group!(calib, benches);
criterion_main!(calib);
