//! Benchmarks of the two hot paths: the control thread's `push` (target p99 ≤ 2 µs) and the
//! logger thread's encoding + writing (target ≥ 20 kHz of cycles on one core, 20× the 1 kHz
//! control rate).
//!
//! Besides criterion's means, `main` prints what criterion cannot: the latency distribution
//! of `push` while the logger thread runs (p50/p99/p99.9/max), and the sustained rate of the
//! writer into a real file.

use std::hint::black_box;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use peghole_log::{CycleRecord, Event, LogWriter, Logger, QUEUE_CAPACITY, RunMeta};

fn meta() -> RunMeta {
    RunMeta {
        command: "bench".into(),
        version: "bench".into(),
        phase_names: vec!["approach".into(), "insert".into()],
        ..RunMeta::default()
    }
}

fn record(cycle: u64) -> CycleRecord {
    let t = cycle as f64 * 0.001;
    let w = |k: f64| std::array::from_fn(|i| (t * k + i as f64).sin() * 10.0);
    CycleRecord {
        cycle,
        time_s: t,
        phase: 1,
        wrench_raw_in_sensor: w(1.0),
        wrench_ext_in_sensor: w(2.0),
        wrench_filtered: w(3.0),
        twist_cmd_in_base: w(0.5),
        base_from_flange: [0.5, 0.0, 0.2 - t * 1e-3, 1.0, 0.0, 0.0, 0.0],
        depth_m: t * 1e-3,
    }
}

/// A `Write + Seek` that keeps nothing: measures encoding and compression without the disk.
#[derive(Default)]
struct Discard {
    pos: u64,
    len: u64,
}

impl Write for Discard {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Discard {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = match to {
            SeekFrom::Start(p) => p,
            SeekFrom::End(d) => self.len.saturating_add_signed(d),
            SeekFrom::Current(d) => self.pos.saturating_add_signed(d),
        };
        Ok(self.pos)
    }
}

fn criterion_benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("log");
    g.throughput(Throughput::Elements(1));

    // log/push/1: mean cost of a push that succeeds. Batches stay below the queue capacity
    // and the untimed pause lets the logger drain, so no push meets a full queue.
    let dir = tempfile::tempdir().unwrap();
    let logger = Logger::create(&dir.path().join("push.mcap"), &meta()).unwrap();
    let handle = logger.handle();
    let mut cycle = 0;
    g.bench_function("push/1", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let n = left.min(QUEUE_CAPACITY as u64 / 2);
                let rec = record(cycle);
                let start = Instant::now();
                for _ in 0..n {
                    handle.push(black_box(&rec));
                }
                total += start.elapsed();
                cycle += n;
                left -= n;
                // 60 ms ≫ 4096 cycles at the writer's rate: the queue is empty again.
                std::thread::sleep(Duration::from_millis(60));
            }
            total
        });
    });
    let summary = logger.finish().unwrap();
    assert_eq!(summary.dropped, 0, "push bench dropped records");

    // log/write_cycle/1: the logger thread's work per cycle (CDR ×2, JSON, 30 Hz tf/scene,
    // zstd), into a sink that discards.
    let mut w = LogWriter::new(Discard::default(), &meta()).unwrap();
    let mut cycle = 0;
    g.bench_function("write_cycle/1", |b| {
        b.iter(|| {
            w.write(&Event::Cycle(record(cycle)), 0).unwrap();
            cycle += 1;
        });
    });
    g.finish();
}

/// p50/p99/p99.9/max of `push` at `rate_hz` for `n` pushes, while the logger writes a file.
fn push_latency(rate_hz: f64, n: usize) {
    let dir = tempfile::tempdir().unwrap();
    let logger = Logger::create(&dir.path().join("latency.mcap"), &meta()).unwrap();
    let handle = logger.handle();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut lat = Vec::with_capacity(n);
    let mut next = Instant::now();
    for cycle in 0..n as u64 {
        let rec = record(cycle);
        // Spin to the next deadline like a control loop would (sleeping would add wake-up
        // jitter to the wait, not to the push).
        while Instant::now() < next {
            std::hint::spin_loop();
        }
        next += period;
        let start = Instant::now();
        handle.push(&rec);
        lat.push(start.elapsed().as_nanos() as u64);
    }
    let summary = logger.finish().unwrap();
    lat.sort_unstable();
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0;
    println!(
        "log/push latency at {rate_hz:.0} Hz, {n} pushes (logger running): \
         p50 {:.3} µs, p99 {:.3} µs, p99.9 {:.3} µs, max {:.1} µs; dropped {}; \
         (includes ~0.02–0.04 µs of Instant::now)",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0),
        summary.dropped
    );
}

/// Cycles per second the writer sustains on one core, into a real file.
fn writer_rate(n: u64) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rate.mcap");
    let file = std::fs::File::create(&path).unwrap();
    let mut w = LogWriter::new(BufWriter::with_capacity(1 << 16, file), &meta()).unwrap();
    let records: Vec<CycleRecord> = (0..n).map(record).collect();
    let start = Instant::now();
    for r in &records {
        w.write(&Event::Cycle(*r), 0).unwrap();
    }
    let (mut f, _) = w.finish(0, 0).unwrap();
    f.flush().unwrap();
    let s = start.elapsed().as_secs_f64();
    let size = std::fs::metadata(&path).unwrap().len();
    println!(
        "log/writer sustained: {n} cycles in {s:.3} s = {:.0} cycles/s on one thread \
         ({:.1}× the 20 kHz target); file {:.0} B/cycle",
        n as f64 / s,
        n as f64 / s / 20_000.0,
        size as f64 / n as f64
    );
}

fn main() {
    // `cargo test --benches` runs this binary with no `--bench`: keep that quick.
    let bench = std::env::args().any(|a| a == "--bench");
    if bench {
        push_latency(10_000.0, 50_000);
        writer_rate(200_000);
    } else {
        push_latency(10_000.0, 2_000);
        writer_rate(2_000);
    }
    let mut c = Criterion::default().configure_from_args();
    if bench {
        criterion_benches(&mut c);
    }
    c.final_summary();
}
