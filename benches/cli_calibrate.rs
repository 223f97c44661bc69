//! `peghole calibrate` end to end: process start, CSV parse, the fit, the report and the
//! atomic `-o` write. The data: a tool of 1.5 kg on a tilted base with a rolled sensor,
//! 0.05 N / 0.003 N·m noise and 10 % contact samples (a 10 N push in a random direction).
//!
//! Cases (issue 14): the robust `auto` fit (both models on the inliers, F-test) and the
//! robust `full` fit on 100 000 rows (≤ 0.2 s), `--model paper --no-robust` on 100 000 rows
//! (≤ 0.1 s), the robust `auto` fit on 10⁶ rows (≤ 2 s); and, on the same 100 000-row file,
//! the paper's method vectorised in numpy (`benches/numpy_calib.py`, the whole Python
//! process) when a Python with numpy is found: `$PEGHOLE_BENCH_PYTHON`, else
//! `.venv-bench/bin/python` (`python3 -m venv .venv-bench && .venv-bench/bin/pip install
//! numpy`). Without one that case is left out, and the bench says so.
//!
//! The CSVs are written once to `target/cli_calibrate/` (fixed seed) and reused.
//!
//! Run: `cargo bench --bench cli_calibrate`.

// criterion's `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use peghole_ft_calib::{Calibration, CalibrationParts, ModelKind, Wrench};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

fn write_csv(path: &std::path::Path, rows: usize) {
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
    for row in 0..rows {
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

/// The cached CSV of `rows` rows (written on first use).
fn csv(rows: usize) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/cli_calibrate");
    std::fs::create_dir_all(&dir).expect("create target/cli_calibrate");
    let path = dir.join(format!("samples-{rows}.csv"));
    if !path.exists() {
        let tmp = dir.join(format!(".samples-{rows}.csv.tmp"));
        write_csv(&tmp, rows);
        std::fs::rename(&tmp, &path).expect("rename csv");
    }
    path
}

fn run_peghole(csv: &Path, out: &Path, flags: &[&str]) {
    let status = Command::new(env!("CARGO_BIN_EXE_peghole"))
        .arg("calibrate")
        .arg("--samples")
        .arg(csv)
        .args(flags)
        .arg("-o")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("spawn peghole");
    assert!(
        status.success(),
        "peghole calibrate {flags:?} failed: {status}"
    );
}

/// The Python with numpy for the comparison, if there is one.
fn numpy_python() -> Option<PathBuf> {
    let python = std::env::var_os("PEGHOLE_BENCH_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv-bench/bin/python")
        });
    let ok = Command::new(&python)
        .args(["-c", "import numpy"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    ok.then_some(python)
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("cal.json");
    let small = csv(100_000);
    let mut g = c.benchmark_group("cli");
    g.sample_size(10);
    g.bench_function("calibrate_csv/100000", |b| {
        b.iter(|| run_peghole(&small, &out, &[]))
    });
    g.bench_function("calibrate_csv_full/100000", |b| {
        b.iter(|| run_peghole(&small, &out, &["--model", "full"]))
    });
    g.bench_function("calibrate_csv_paper_no_robust/100000", |b| {
        b.iter(|| run_peghole(&small, &out, &["--model", "paper", "--no-robust"]))
    });
    match numpy_python() {
        Some(python) => {
            // Same answer first: the script checks itself against peghole's report.
            run_peghole(&small, &out, &["--model", "paper", "--no-robust"]);
            let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("benches/numpy_calib.py");
            let check = Command::new(&python)
                .arg(&script)
                .arg(&small)
                .arg("--check")
                .arg(&out)
                .stdout(Stdio::null())
                .status()
                .expect("spawn python");
            assert!(
                check.success(),
                "numpy_calib.py disagrees with peghole: {check}"
            );
            g.bench_function("numpy_paper/100000", |b| {
                b.iter(|| {
                    let status = Command::new(&python)
                        .arg(&script)
                        .arg(&small)
                        .stdout(Stdio::null())
                        .status()
                        .expect("spawn python");
                    assert!(status.success(), "numpy_calib.py failed: {status}");
                })
            });
        }
        None => eprintln!(
            "cli/numpy_paper/100000 not run: no Python with numpy (set PEGHOLE_BENCH_PYTHON or \
             make .venv-bench)"
        ),
    }
    let large = csv(1_000_000);
    g.bench_function("calibrate_csv/1000000", |b| {
        b.iter(|| run_peghole(&large, &out, &[]))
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
