//! The logger thread and the control thread's handle to it.
//!
//! The control thread only `try_send`s a fixed-size event into a bounded queue; when the queue
//! is full it counts a drop and moves on. The logger thread owns the [`LogWriter`]. It polls
//! the queue (sleeping [`POLL_INTERVAL`] when it is empty) instead of blocking on it: a
//! blocked receiver makes every send wake it through a futex syscall, microseconds on the
//! control thread, while polling keeps `push` a handful of atomic operations.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};

use crate::error::LogError;
use crate::record::{CalibSample, CycleRecord, Level, LogSummary, RunMeta};
use crate::writer::{CHUNK_MAX_S, Event, LogWriter};

/// Queue capacity in events: 8 s of cycles at 1 kHz, far more than the worst chunk-close
/// stall of the writer (~4 ms, docs/logging.md §2) or a scheduling hiccup of the logger thread.
pub const QUEUE_CAPACITY: usize = 8192;

/// How long the logger thread sleeps when the queue is empty. At 1 kHz 5 ms is 5 events, 0.06 %
/// of the queue.
pub const POLL_INTERVAL: Duration = Duration::from_millis(5);

#[derive(Default)]
struct Counters {
    dropped_cycles: AtomicU64,
    dropped_events: AtomicU64,
}

// Fixed-size by design: boxing the record would allocate on the control thread.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Event(Event),
    Finish,
}

/// The control thread's handle to the logger: cheap to clone, `Send`, never blocks.
#[derive(Clone)]
pub struct LogHandle {
    tx: Sender<Msg>,
    counters: Arc<Counters>,
}

impl LogHandle {
    /// Queues one control cycle (a copy of `rec`, no allocation). If the queue is full, or
    /// the logger has finished, the record is dropped and counted.
    #[inline]
    pub fn push(&self, rec: &CycleRecord) {
        if self.tx.try_send(Msg::Event(Event::Cycle(*rec))).is_err() {
            self.counters.dropped_cycles.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Queues one control cycle, waiting for room if the queue is full: lossless, for runs
    /// that are not real-time (a simulation stepping faster than the logger writes, a sweep).
    /// Never call it from a real-time control loop. Counts a drop only if the logger has
    /// finished.
    pub fn push_wait(&self, rec: &CycleRecord) {
        if self.tx.send(Msg::Event(Event::Cycle(*rec))).is_err() {
            self.counters.dropped_cycles.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn send_event(&self, event: Event) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            self.tx.try_send(Msg::Event(event))
        {
            self.counters.dropped_events.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Marks the start of `phase` at `cycle` (logged on `/log`; the logger closes the
    /// current chunk, so a phase's cycles start a chunk of their own).
    pub fn phase_changed(&self, cycle: u64, phase: u8) {
        self.send_event(Event::PhaseChanged { cycle, phase });
    }

    /// Queues a program log line for `/log`, stamped with the latest cycle's time. Formats and
    /// allocates: for events, not for every cycle.
    pub fn log(&self, level: Level, msg: impl Into<String>) {
        self.send_event(Event::Log {
            level,
            message: msg.into(),
        });
    }

    /// Queues a static calibration sample for `/calib/sample` (read back by
    /// `read::calib_samples`, for `calibrate --from-log`).
    pub fn calib_sample(&self, base_from_flange: [f64; 7], wrench_raw_in_sensor: [f64; 6]) {
        self.send_event(Event::CalibSample(CalibSample {
            base_from_flange,
            wrench_raw_in_sensor,
        }));
    }

    /// Cycle records dropped so far (0 in a healthy run).
    pub fn dropped(&self) -> u64 {
        self.counters.dropped_cycles.load(Ordering::Relaxed)
    }
}

type ThreadResult = Result<crate::writer::WriteCounts, LogError>;

/// Owns the logger thread, which owns the file. Create one per run, hand
/// [`handle`](Self::handle)s to the control loop, and [`finish`](Self::finish) it at the end
/// (also on Ctrl-C). Dropping an unfinished `Logger` finishes the file and prints an error to
/// stderr if that fails.
pub struct Logger {
    handle: LogHandle,
    thread: Option<JoinHandle<ThreadResult>>,
    path: PathBuf,
}

impl Logger {
    /// Creates `path` (truncating it), writes the header, schemas and attachments, and starts
    /// the logger thread.
    pub fn create(path: &Path, meta: &RunMeta) -> Result<Logger, LogError> {
        let file = File::create(path).map_err(|source| LogError::Create {
            path: path.to_owned(),
            source,
        })?;
        // Written on this thread so setup errors are returned here, not at `finish`.
        let writer = LogWriter::new(BufWriter::with_capacity(1 << 16, file), meta)?;
        let (tx, rx) = crossbeam_channel::bounded(QUEUE_CAPACITY);
        let counters = Arc::new(Counters::default());
        let thread_counters = Arc::clone(&counters);
        let thread = std::thread::Builder::new()
            .name("peghole-log".to_owned())
            .spawn(move || run(writer, &rx, &thread_counters))
            .map_err(|source| LogError::Spawn { source })?;
        Ok(Logger {
            handle: LogHandle { tx, counters },
            thread: Some(thread),
            path: path.to_owned(),
        })
    }

    /// A handle for the control loop (or any thread).
    pub fn handle(&self) -> LogHandle {
        self.handle.clone()
    }

    /// Writes everything queued so far, then the `run` metadata with the drop counts and the
    /// summary, and closes the file. Events pushed after this are dropped and counted (the
    /// returned counts are those at the time the file was closed).
    pub fn finish(mut self) -> Result<LogSummary, LogError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<LogSummary, LogError> {
        let Some(thread) = self.thread.take() else {
            return Err(LogError::LoggerPanicked);
        };
        // Blocking send: the caller is not the control thread, and a full queue drains.
        // It fails only if the thread has already exited (a panic), reported by `join`.
        let _ = self.handle.tx.send(Msg::Finish);
        let counts = thread.join().map_err(|_| LogError::LoggerPanicked)??;
        Ok(LogSummary {
            path: self.path.clone(),
            cycles_written: counts.cycles,
            dropped: self.handle.counters.dropped_cycles.load(Ordering::Relaxed),
            dropped_events: self.handle.counters.dropped_events.load(Ordering::Relaxed),
            messages_written: counts.messages,
        })
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        if self.thread.is_some()
            && let Err(e) = self.finish_inner()
        {
            // Drop cannot return the error; not reporting it would hide a broken log.
            eprintln!("peghole-log: finishing {} failed: {e}", self.path.display());
        }
    }
}

fn run(
    mut writer: LogWriter<BufWriter<File>>,
    rx: &Receiver<Msg>,
    counters: &Counters,
) -> ThreadResult {
    let dropped = || {
        (
            counters.dropped_cycles.load(Ordering::Relaxed),
            counters.dropped_events.load(Ordering::Relaxed),
        )
    };
    // After a write error the MCAP writer is poisoned: keep draining (so senders never see a
    // stuck queue) and report the first error at the end.
    let mut failure: Option<LogError> = None;
    // When the open chunk got its first message: a chunk is also closed after `CHUNK_MAX_S`
    // of wall time, so events of a run whose cycles stopped (log lines, calibration samples)
    // reach the file too.
    let mut chunk_opened: Option<Instant> = None;
    let max_open = Duration::from_secs_f64(CHUNK_MAX_S);
    loop {
        match rx.try_recv() {
            Ok(Msg::Event(event)) => {
                if failure.is_none()
                    && let Err(e) = writer.write(&event, dropped().0)
                {
                    failure = Some(e);
                }
                if !writer.has_open_chunk() {
                    chunk_opened = None;
                } else if chunk_opened.is_none() {
                    chunk_opened = Some(Instant::now());
                }
            }
            Ok(Msg::Finish) | Err(TryRecvError::Disconnected) => break,
            Err(TryRecvError::Empty) => {
                if failure.is_none() && chunk_opened.is_some_and(|t| t.elapsed() >= max_open) {
                    chunk_opened = None;
                    if let Err(e) = writer.close_chunk() {
                        failure = Some(e);
                    }
                }
                std::thread::sleep(POLL_INTERVAL);
            }
        }
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let (cycles, events) = dropped();
    let (mut file, counts) = writer.finish(cycles, events)?;
    std::io::Write::flush(&mut file).map_err(|e| LogError::Mcap { source: e.into() })?;
    Ok(counts)
}
