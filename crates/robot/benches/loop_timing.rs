//! Loop timing over loopback at 500 Hz: `RobotPlant` against the in-process emulator
//! (e-Series personality, kinematic arm). Measures, per control cycle, the latency from the
//! RTDE state package's arrival (the control thread's `read` returned) to the command's send
//! (`write` returned), and counts the control loop's missed cycles (packages it skipped or
//! answered more than a period late) apart from the stream's gaps (controller cycles the
//! emulator, on this same host, never sent).
//!
//! One run per wrist sensor, each against a fresh emulator: `ati` (the Net F/T box over UDP, a
//! reader task on the plant's runtime), `ur` (the e-Series `ft_raw_wrench` in the RTDE package
//! itself) and `robotiq` (the FT 300 URCap's TCP text stream at 100 Hz). The latency figure is the same for all three — the sensor never sits
//! between a state package and its command — but each run reports its sensor's freshness: how
//! old the reading paired with each package was (p50/p99/max).
//!
//! Duration: `PEGHOLE_BENCH_SECS` per sensor (default 5 s; the figure is for 60 s).
//! Sensors: `PEGHOLE_BENCH_SENSORS` (default `ati,ur,robotiq`), comma-separated.
//! Run: `CARGO_TARGET_DIR=target-bench PEGHOLE_BENCH_SECS=60 cargo bench --bench loop_timing`

use std::time::{Duration, Instant};

use nalgebra::Vector3;
use peghole_emulator::{Emulator, EmulatorConfig, KinematicArm, Ports, SensorKind};
use peghole_robot::Plant;
use peghole_robot::{CountsSource, LatencyHistogram, RobotConfig, RobotPlant, SensorConfig};
use peghole_spatial::Twist;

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
    let sensors = std::env::var("PEGHOLE_BENCH_SENSORS").unwrap_or_else(|_| DEFAULT_SENSORS.into());
    for kind in sensors.split(',').map(str::trim).filter(|k| !k.is_empty()) {
        run_one(kind, secs);
    }
}

/// The sensors measured by default.
const DEFAULT_SENSORS: &str = "ati,ur,robotiq";

/// The plant's sensor configuration for `kind` against the emulator at `a`.
fn sensor_config(kind: &str, a: &peghole_emulator::BoundAddresses) -> SensorConfig {
    let host = a.rtde.ip().to_string();
    match kind {
        "ati" => SensorConfig::NetFt {
            host,
            rdt_port: a.netft_rdt.port(),
            counts: CountsSource::Tcp {
                port: a.netft_tcp.port(),
            },
            rate_hz: 500.0,
        },
        "ur" => SensorConfig::UrBuiltIn,
        "robotiq" => SensorConfig::Robotiq {
            host,
            stream_port: a.robotiq_stream.expect("emulator serves the URCap").port(),
            command_port: a.robotiq_command.expect("emulator serves the URCap").port(),
        },
        other => panic!("PEGHOLE_BENCH_SENSORS: unknown sensor {other:?} (ati, ur, robotiq)"),
    }
}

fn run_one(kind: &str, secs: f64) {
    let ports = Ports::ephemeral();
    let config = EmulatorConfig {
        host: "127.0.0.31".parse().expect("literal address"),
        ports,
        sensor: match kind {
            "ur" => SensorKind::Ur,
            "robotiq" => SensorKind::Robotiq,
            _ => SensorKind::Ati,
        },
        ..EmulatorConfig::default()
    };
    let emulator = Emulator::start(
        config,
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
    )
    .expect("emulator starts");
    let a = *emulator.addresses();
    let host = a.rtde.ip().to_string();
    let mut rc = RobotConfig::new(host, sensor_config(kind, &a));
    rc.rtde_port = a.rtde.port();
    rc.script_port = a.secondary.port();
    rc.dashboard_port = a.dashboard.port();
    // Measure, do not abort: a stall on a shared machine is reported as missed cycles.
    rc.rtde_stall_cycles = 500;
    rc.ft_stall_s = Some(1.0);
    rc.hold_after_cycles = 500;
    rc.program.watchdog_min_hz = 2.0;
    // PEGHOLE_BENCH_RT=N: the plant's threads at SCHED_FIFO priority N (`--rt-priority`).
    let rt_priority: Option<i32> = std::env::var("PEGHOLE_BENCH_RT")
        .ok()
        .and_then(|s| s.parse().ok());
    rc.rt_priority = rt_priority;
    let mut plant = RobotPlant::connect(rc).expect("plant connects");

    // The host's own scheduling, measured alongside: on each CPU a bare thread sleeping 2 ms,
    // keeping the wake-ups that came more than one period late as stall intervals. A loop
    // cannot miss fewer deadlines than the machine's scheduler makes it (a shared VM preempts
    // for tens of ms), so each miss of the loop is checked against these intervals below.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let probes: Vec<_> = (0..cpus).map(|cpu| spawn_probe(cpu, secs)).collect();
    // When the loop noticed each of its misses and each stream gap.
    let mut loop_misses: Vec<(Instant, u64)> = Vec::new();
    let mut gaps: Vec<(Instant, u64)> = Vec::new();
    let (mut missed_before, mut gaps_before) = (0u64, 0u64);
    let start = Instant::now();
    let mut errors = 0u64;
    let mut freshness = LatencyHistogram::default();
    while start.elapsed() < Duration::from_secs_f64(secs) {
        match plant.observe() {
            Ok(obs) => {
                freshness.record(Duration::from_secs_f64(obs.wrench_age_s));
                // A small circle, so the command changes every cycle like a real controller's,
                // with a slight rocking about x (±0.02 rad), so the kinematic arm's noiseless
                // sensor reading changes every cycle too (a frozen ft_raw_wrench is a stall).
                let w = 2.0 * std::f64::consts::PI * 0.5 * obs.time_s;
                let twist = Twist::new(
                    Vector3::new(0.005 * w.cos(), 0.005 * w.sin(), 0.0),
                    Vector3::new(0.06 * w.cos(), 0.0, 0.0),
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
        let s = plant.loop_stats();
        let now = Instant::now();
        if s.missed_cycles() > missed_before {
            loop_misses.push((now, s.missed_cycles() - missed_before));
            missed_before = s.missed_cycles();
        }
        if s.stream_gaps > gaps_before {
            gaps.push((now, s.stream_gaps - gaps_before));
            gaps_before = s.stream_gaps;
        }
    }
    let _ = plant.stop();
    let stats = plant.loop_stats().clone();
    let counts = plant.sensor_counts();
    let info = plant.sensor_info().clone();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "loop_timing/robot_plant/{kind}/500Hz over loopback, {secs:.0} s, {} cycles, control thread {}, load average {}",
        stats.cycles,
        rt_priority.map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}")),
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "  arrival→send latency: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        stats.latency.quantile_us(0.5),
        stats.latency.quantile_us(0.99),
        stats.latency.max_us()
    );
    let period_us = plant.period_s() * 1e6;
    println!(
        "  missed cycles of the control loop: {} (packages skipped {}, answered later than {period_us:.0} µs {}), errors: {errors}",
        stats.missed_cycles(),
        stats.skipped_packages,
        stats.late_commands
    );
    println!(
        "  gaps in the state stream (cycles the emulator never sent; host, not loop): {} ({:.3} %)",
        stats.stream_gaps,
        100.0 * stats.stream_gaps as f64 / (stats.cycles + stats.stream_gaps).max(1) as f64
    );
    println!(
        "  sensor {} ({} Hz): reading age at each package p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; lost {}, reordered {}, malformed {}",
        info.kind,
        info.nominal_rate_hz,
        freshness.quantile_us(0.5),
        freshness.quantile_us(0.99),
        freshness.max_us(),
        counts.lost,
        counts.reordered,
        counts.malformed
    );
    let sched = plant.scheduling_lateness();
    println!(
        "  the plant's scheduling probe woke late by p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        sched.quantile_us(0.5),
        sched.quantile_us(0.99),
        sched.max_us()
    );
    println!(
        "  cycles the emulator's own ticker skipped (host too busy; not in the count above): {}",
        emulator.skipped_cycles()
    );
    let mut stalls = Vec::new();
    for (cpu, p) in probes.into_iter().enumerate() {
        let (s, w, pinned) = p.join().expect("probe thread");
        println!(
            "  host baseline, CPU {cpu}{}: a bare 2 ms sleep loop overslept > 4 ms {} times, worst gap {:.1} ms",
            if pinned { "" } else { " (not pinned)" },
            s.len(),
            w.as_secs_f64() * 1e3
        );
        stalls.extend(s);
    }

    // A miss noticed at t belongs to a host stall [a, b] when a − 4 ms ≤ t ≤ b + 4 ms: both
    // threads resume together, in either order.
    let slack = Duration::from_millis(4);
    let in_stall = |t: Instant| {
        stalls
            .iter()
            .any(|&(a, b)| t + slack >= a && t <= b + slack)
    };
    let attributed = |events: &[(Instant, u64)]| -> (u64, u64) {
        let total = events.iter().map(|e| e.1).sum();
        let inside = events.iter().filter(|e| in_stall(e.0)).map(|e| e.1).sum();
        (total, inside)
    };
    let (m_total, m_inside) = attributed(&loop_misses);
    let (g_total, g_inside) = attributed(&gaps);
    println!(
        "  coinciding with a probe stall (±4 ms): loop misses {m_inside} of {m_total}, stream gaps {g_inside} of {g_total}"
    );
    drop(plant);
    emulator.shutdown();
}

/// What a probe saw: its stalls as `(slept_at, woke_at)`, the worst gap, and whether it ran
/// pinned to its CPU.
type ProbeReport = (Vec<(Instant, Instant)>, Duration, bool);

/// A thread pinned to `cpu` (Linux) that sleeps 2 ms at a time for `secs`, keeping the
/// wake-ups that came more than one period late.
fn spawn_probe(cpu: usize, secs: f64) -> std::thread::JoinHandle<ProbeReport> {
    std::thread::spawn(move || {
        let pinned = pin_to(cpu);
        let period = Duration::from_millis(2);
        let begin = Instant::now();
        let mut last = begin;
        let mut stalls = Vec::new();
        let mut worst = Duration::ZERO;
        while begin.elapsed() < Duration::from_secs_f64(secs) {
            std::thread::sleep(period);
            let now = Instant::now();
            let gap = now - last;
            if gap > 2 * period {
                stalls.push((last, now));
            }
            worst = worst.max(gap);
            last = now;
        }
        (stalls, worst, pinned)
    })
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)] // sched_setaffinity(2) through libc, as the real-time helpers do
fn pin_to(cpu: usize) -> bool {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET and sched_setaffinity get a valid
    // pointer to it and its size; pid 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

#[cfg(not(target_os = "linux"))]
fn pin_to(_cpu: usize) -> bool {
    false
}
