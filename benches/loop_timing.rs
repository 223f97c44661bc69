//! Loop timing over loopback at 500 Hz: `RobotPlant` against the in-process emulator
//! (e-Series personality, kinematic arm). Measures, per control cycle, the latency from the
//! RTDE state package's arrival (stamped by the reader task) to the command's send
//! (`write` returned), and counts missed controller cycles (timestamp gaps) and packages the
//! control thread never saw.
//!
//! Duration: `PEGHOLE_BENCH_SECS` (default 5 s; the figure is for 60 s).
//! Run: `CARGO_TARGET_DIR=/work/target-bench PEGHOLE_BENCH_SECS=60 cargo bench --bench loop_timing`

use std::time::{Duration, Instant};

use admittance::Twist;
use nalgebra::Vector3;
use peghole::emulate::{Emulator, EmulatorConfig, KinematicArm, Ports};
use peghole::plant::Plant;
use peghole::robot_plant::{CountsSource, RobotConfig, RobotPlant};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument that is not ours means "not me".
    if std::env::args()
        .skip(1)
        .any(|a| !a.starts_with('-') && !"loop_timing".contains(a.as_str()))
    {
        return;
    }
    let secs: f64 = std::env::var("PEGHOLE_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5.0);
    let ports = Ports {
        rtde: 0,
        primary: 0,
        secondary: 0,
        realtime: 0,
        dashboard: 0,
        netft_rdt: 0,
        netft_http: 0,
        netft_tcp: 0,
    };
    let config = EmulatorConfig {
        host: "127.0.0.31".parse().expect("literal address"),
        ports,
        ..EmulatorConfig::default()
    };
    let emulator = Emulator::start(
        config,
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
    )
    .expect("emulator starts");
    let a = *emulator.addresses();
    let host = a.rtde.ip().to_string();
    let mut rc = RobotConfig::new(host.clone(), host);
    rc.rtde_port = a.rtde.port();
    rc.script_port = a.secondary.port();
    rc.dashboard_port = a.dashboard.port();
    rc.netft_port = a.netft_rdt.port();
    rc.counts = CountsSource::Tcp {
        port: a.netft_tcp.port(),
    };
    // Measure, do not abort: a stall on a shared machine is reported as missed cycles.
    rc.rtde_stall_cycles = 500;
    rc.ft_stall_s = 1.0;
    rc.hold_after_cycles = 500;
    rc.program.watchdog_min_hz = 2.0;
    let mut plant = RobotPlant::connect(rc).expect("plant connects");

    // The host's own scheduling, measured alongside: a bare thread sleeping 2 ms, counting the
    // wake-ups that came more than one period late. A loop cannot miss fewer deadlines than
    // the machine's scheduler makes it (a shared VM preempts for tens of ms).
    let probe_secs = secs;
    let probe = std::thread::spawn(move || {
        let period = Duration::from_millis(2);
        let begin = Instant::now();
        let mut last = begin;
        let (mut late, mut worst) = (0u64, Duration::ZERO);
        while begin.elapsed() < Duration::from_secs_f64(probe_secs) {
            std::thread::sleep(period);
            let now = Instant::now();
            let gap = now - last;
            if gap > 2 * period {
                late += 1;
            }
            worst = worst.max(gap);
            last = now;
        }
        (late, worst)
    });
    let start = Instant::now();
    let mut errors = 0u64;
    while start.elapsed() < Duration::from_secs_f64(secs) {
        match plant.observe() {
            Ok(obs) => {
                // A small circle, so the command changes every cycle like a real controller's.
                let w = 2.0 * std::f64::consts::PI * 0.5 * obs.time_s;
                let twist = Twist::new(
                    Vector3::new(0.005 * w.cos(), 0.005 * w.sin(), 0.0),
                    Vector3::zeros(),
                );
                if plant.command(&twist).is_err() {
                    errors += 1;
                }
            }
            Err(e) => {
                errors += 1;
                eprintln!("cycle error: {e}");
            }
        }
    }
    let _ = plant.stop();
    let stats = plant.loop_stats().clone();
    let mut lat = stats.latency_us.clone();
    lat.sort_by(f64::total_cmp);
    let (lost, reordered) = plant.ft_sequence_counts();
    println!(
        "loop_timing/robot_plant/500Hz over loopback, {secs:.0} s, {} cycles",
        stats.cycles
    );
    println!(
        "  arrival→send latency: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "  missed controller cycles: {} ({:.3} %), packages skipped by the control thread: {}, errors: {errors}",
        stats.missed_cycles,
        100.0 * stats.missed_cycles as f64 / (stats.cycles + stats.missed_cycles).max(1) as f64,
        stats.skipped_packages
    );
    println!("  F/T records lost: {lost}, reordered: {reordered}");
    println!(
        "  cycles the emulator's own ticker skipped (host too busy; not in the count above): {}",
        emulator.skipped_cycles()
    );
    let (late, worst) = probe.join().expect("probe thread");
    println!(
        "  host baseline: a bare 2 ms sleep loop overslept > 4 ms {late} times, worst gap {:.1} ms",
        worst.as_secs_f64() * 1e3
    );
    drop(plant);
    emulator.shutdown();
}
