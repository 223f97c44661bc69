//! `peghole calibrate` end to end on a 100 000-row CSV: process start, CSV parse, the robust
//! `auto` fit (both models on the inliers, F-test), the report and the atomic `-o` write. The
//! data: a tool of 1.5 kg on a tilted base with a rolled sensor, 0.05 N / 0.003 N·m noise and
//! 10 % contact samples (a 10 N push in a random direction).
//!
//! Run: `cargo bench --bench cli_calibrate` (target: under 1 s per run).

// criterion's `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use std::io::Write;
use std::process::{Command, Stdio};

use criterion::{Criterion, criterion_group, criterion_main};
use ft_calib::{Calibration, CalibrationParts, ModelKind, Wrench};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ROWS: usize = 100_000;

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 1e-3 && n <= 1.0 {
            return v / n;
        }
    }
}

fn write_csv(path: &std::path::Path) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let truth = Calibration::new(CalibrationParts {
        model: ModelKind::Full,
        bias_in_sensor: Wrench::new(Vector3::new(2.0, -1.5, 4.0), Vector3::new(0.1, -0.05, 0.02)),
        gravity_n: 14.7,
        centroid_in_sensor_m: Vector3::new(0.002, -0.004, 0.06),
        sensor_from_wrist: UnitQuaternion::from_euler_angles(0.01, -0.015, 0.4),
        gravity_dir_in_base: Unit::new_normalize(Vector3::new(0.02, -0.01, -1.0)),
    })
    .expect("valid truth");
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).expect("create csv"));
    writeln!(
        out,
        "tcp_x,tcp_y,tcp_z,tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz"
    )
    .expect("write");
    for row in 0..ROWS {
        let axis = unit(&mut rng);
        let angle = rng.random_range(0.0..std::f64::consts::PI);
        let rotation = UnitQuaternion::from_scaled_axis(axis * angle);
        let mut w = truth.predicted_raw_in_sensor(&rotation);
        w.force += Vector3::from_fn(|_, _| rng.random_range(-0.087..0.087));
        w.torque += Vector3::from_fn(|_, _| rng.random_range(-0.0052..0.0052));
        if row % 10 == 3 {
            w.force += unit(&mut rng) * 10.0;
        }
        let rv = rotation.scaled_axis();
        let a = w.to_array();
        writeln!(
            out,
            "0.4,0.1,0.5,{},{},{},{},{},{},{},{},{}",
            rv.x, rv.y, rv.z, a[0], a[1], a[2], a[3], a[4], a[5]
        )
        .expect("write");
    }
    out.flush().expect("flush");
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("samples-100k.csv");
    let out = dir.path().join("cal.json");
    write_csv(&csv);
    let mut g = c.benchmark_group("cli");
    g.sample_size(10);
    g.bench_function("calibrate_csv/100000", |b| {
        b.iter(|| {
            let status = Command::new(env!("CARGO_BIN_EXE_peghole"))
                .arg("calibrate")
                .arg("--samples")
                .arg(&csv)
                .arg("-o")
                .arg(&out)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .expect("spawn peghole");
            assert!(status.success(), "peghole calibrate failed: {status}");
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: the workspace builds plotters with `ab_glyph` (no system fonts), under which
    // criterion's plot backend finds no font.
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
