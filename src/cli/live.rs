//! `--live [ADDR]`, `--live-wait`, `--allow-non-loopback` and `--pace` (docs/live.md): the run
//! served to Foxglove or Lichtblick while it goes on, fed beside the run log.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use peghole_live::{LiveConfig, LiveHandle, LiveServer, LiveSink, LiveSummary};
use peghole_log::{CycleRecord, Level, LogHandle, LogSink, RunMeta};
use peghole_task::{CycleView, Phase, PlantError, RunSink, Severity};
use serde::Serialize;

/// The live-view flags, shared by `insert`, `calibrate` and `emulate`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LiveArgs {
    /// Serve the run live over the Foxglove WebSocket protocol (Foxglove, Lichtblick) at
    /// IP:PORT; loopback only unless --allow-non-loopback.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = peghole_live::DEFAULT_ADDR,
        value_parser = parse_addr,
    )]
    pub live: Option<SocketAddr>,
    /// With --live: wait for a viewer to subscribe before anything moves.
    #[arg(long, requires = "live")]
    pub live_wait: bool,
    /// With --live: serve on an address that is not loopback (the live view has no
    /// authentication; anyone who reaches the port sees the run).
    #[arg(long, requires = "live")]
    pub allow_non_loopback: bool,
}

pub(crate) fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    text.parse().map_err(|_| {
        format!(
            "`{text}` is not IP:PORT (e.g. 127.0.0.1:8765, or [::1]:8765; port 0 picks a free one)"
        )
    })
}

/// `--pace FACTOR` of simulated runs.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct PaceArgs {
    /// Simulated seconds per wall-clock second (1: real time). Default: as fast as the machine
    /// runs, or 1 with --live.
    #[arg(long, value_name = "FACTOR", value_parser = parse_pace, requires = "sim")]
    pub pace: Option<f64>,
}

fn parse_pace(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(p) if p.is_finite() && p > 0.0 && p <= 1e6 => Ok(p),
        Ok(p) => Err(format!(
            "--pace must be a positive number of simulated seconds per wall second, at most 1e6; got {p}"
        )),
        Err(_) => Err(format!("`{text}` is not a number")),
    }
}

impl PaceArgs {
    /// The pace a simulated run keeps: `--pace`, else 1 with a live view, else none.
    pub fn effective(&self, live: &LiveArgs) -> Option<f64> {
        self.pace.or(live.live.map(|_| 1.0))
    }
}

/// A started live view.
pub struct LiveView {
    server: LiveServer,
    wait: bool,
}

/// The live view's part of a command's `--json` report.
#[derive(Debug, Clone, Serialize)]
pub struct LiveReport {
    /// `ws://IP:PORT` served.
    pub live_url: String,
    /// WebSocket clients that connected.
    pub live_clients: u64,
    /// Messages lost: the queue's drops plus every slow client's.
    pub live_dropped: u64,
    /// Clients dropped for sending something that is not a protocol op.
    pub live_garbage_clients: u64,
}

impl LiveReport {
    fn new(s: &LiveSummary) -> Self {
        Self {
            live_url: format!("ws://{}", s.addr),
            live_clients: s.clients,
            live_dropped: s.dropped,
            live_garbage_clients: s.garbage_clients,
        }
    }
}

impl LiveView {
    /// Starts the live view `args` asks for (none without `--live`), and says where on stderr.
    /// An address that is not loopback, or in use, is an error here, before anything moves.
    pub fn start(args: &LiveArgs, meta: &RunMeta) -> anyhow::Result<Option<LiveView>> {
        let Some(addr) = args.live else {
            return Ok(None);
        };
        let config = LiveConfig {
            addr,
            allow_non_loopback: args.allow_non_loopback,
        };
        let server = LiveServer::start(&config, meta)?;
        eprintln!(
            "live view: {} (Foxglove or Lichtblick: open a connection, Foxglove WebSocket){}",
            server.url(),
            if args.live_wait {
                "; waiting for a viewer"
            } else {
                ""
            }
        );
        Ok(Some(LiveView {
            server,
            wait: args.live_wait,
        }))
    }

    /// The control loop's handle.
    pub fn handle(&self) -> LiveHandle {
        self.server.handle()
    }

    /// With `--live-wait`: blocks until a viewer has subscribed, or a stop signal.
    pub fn wait(&self, stop: &AtomicBool) -> anyhow::Result<()> {
        if !self.wait {
            return Ok(());
        }
        self.server
            .wait_for_client(&mut || stop.load(Ordering::Relaxed))
            .with_context(|| match crate::cli::signals::received() {
                Some(signal) => format!("{signal} while waiting for a live-view client"),
                None => "waiting for a live-view client".to_owned(),
            })
    }

    /// Sends what is left, closes the connections, and reports; losses also go to the run
    /// log's `/log` (`log`) and to stderr.
    pub fn finish(self, log: Option<&LogHandle>) -> anyhow::Result<LiveReport> {
        let summary = self.server.finish().context("closing the live view")?;
        if summary.dropped > 0 {
            let line = format!(
                "live view: {} messages lost ({} by the queue, {} by slow clients)",
                summary.dropped, summary.dropped_queue, summary.dropped_clients
            );
            tracing::warn!("{line}");
            if let Some(h) = log {
                h.log(Level::Warning, line);
            }
        }
        Ok(LiveReport::new(&summary))
    }
}

/// Finishes an optional live view (a helper for commands where it is optional).
pub fn finish(
    view: Option<LiveView>,
    log: Option<&LogHandle>,
) -> anyhow::Result<Option<LiveReport>> {
    view.map(|v| v.finish(log)).transpose()
}

/// Keeps a simulated run at `pace` simulated seconds per wall second: before each cycle
/// returns, sleeps until the wall clock has caught up with the cycle's simulated time. A run
/// slower than the pace is never slowed further.
pub struct Pacer {
    pace: f64,
    start: Option<(Instant, f64)>,
}

impl Pacer {
    /// A pacer for `pace` simulated seconds per wall second.
    pub fn new(pace: f64) -> Self {
        Self { pace, start: None }
    }

    /// Waits until the wall clock reaches simulated time `time_s`.
    pub fn wait_for(&mut self, time_s: f64) {
        let (t0, sim0) = *self.start.get_or_insert((Instant::now(), time_s));
        let due = Duration::from_secs_f64(((time_s - sim0) / self.pace).max(0.0));
        if let Some(left) = due.checked_sub(t0.elapsed()) {
            std::thread::sleep(left);
        }
    }
}

/// A run's records to the log, to the live view, and paced: the run loop's one sink.
pub struct RunSinks {
    /// The run log.
    pub log: LogSink,
    /// The live view.
    pub live: LiveSink,
    /// The pace of a simulated run.
    pub pacer: Option<Pacer>,
}

impl RunSinks {
    /// The sinks for `log`, `live` and `pace`.
    pub fn new(log: LogSink, live: Option<&LiveView>, pace: Option<f64>) -> Self {
        Self {
            log,
            live: LiveSink {
                handle: live.map(LiveView::handle),
            },
            pacer: pace.map(Pacer::new),
        }
    }
}

impl RunSink for RunSinks {
    fn cycle(&mut self, view: &CycleView<'_>) {
        self.log.cycle(view);
        self.live.cycle(view);
        if let Some(p) = &mut self.pacer {
            p.wait_for(view.observation.time_s);
        }
    }

    fn phase_changed(&mut self, cycle: u64, phase: Phase, severity: Severity, message: &str) {
        self.log.phase_changed(cycle, phase, severity, message);
        self.live.phase_changed(cycle, phase, severity, message);
    }

    fn log(&mut self, cycle: u64, severity: Severity, message: &str) {
        self.log.log(cycle, severity, message);
        self.live.log(cycle, severity, message);
    }

    fn stopped(&mut self, error: &PlantError) {
        self.log.stopped(error);
        self.live.stopped(error);
    }
}

/// The log's and the live view's handles together, for runs that feed them by hand
/// (calibration), with the calls both take.
#[derive(Clone, Default)]
pub struct Feeds {
    /// The run log.
    pub log: Option<LogHandle>,
    /// The live view.
    pub live: Option<LiveHandle>,
}

impl Feeds {
    /// One cycle record to both.
    pub fn push(&self, rec: &CycleRecord) {
        if let Some(h) = &self.log {
            h.push(rec);
        }
        if let Some(h) = &self.live {
            h.push(rec);
        }
    }

    /// One log line to both.
    pub fn log(&self, level: Level, message: &str) {
        if let Some(h) = &self.log {
            h.log(level, message);
        }
        if let Some(h) = &self.live {
            h.log(level, message);
        }
    }

    /// One calibration sample to both.
    pub fn calib_sample(&self, base_from_flange: [f64; 7], wrench_raw_in_sensor: [f64; 6]) {
        if let Some(h) = &self.log {
            h.calib_sample(base_from_flange, wrench_raw_in_sensor);
        }
        if let Some(h) = &self.live {
            h.calib_sample(base_from_flange, wrench_raw_in_sensor);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pace_must_be_positive_and_finite() {
        assert_eq!(parse_pace("2.5"), Ok(2.5));
        for bad in ["0", "-1", "NaN", "inf", "1e9"] {
            let err = parse_pace(bad).unwrap_err();
            assert!(err.contains("--pace must be"), "{bad}: {err}");
        }
        assert!(
            parse_pace("fast")
                .unwrap_err()
                .contains("`fast` is not a number")
        );
    }

    #[test]
    fn live_defaults_the_pace_to_real_time() {
        let live = LiveArgs {
            live: Some(peghole_live::DEFAULT_ADDR.parse().unwrap()),
            ..LiveArgs::default()
        };
        assert_eq!(PaceArgs::default().effective(&live), Some(1.0));
        assert_eq!(PaceArgs { pace: Some(4.0) }.effective(&live), Some(4.0));
        assert_eq!(PaceArgs::default().effective(&LiveArgs::default()), None);
    }

    #[test]
    fn a_pacer_keeps_simulated_time_behind_the_wall_clock() {
        let mut pacer = Pacer::new(10.0);
        let t0 = Instant::now();
        for i in 0..=50 {
            pacer.wait_for(i as f64 * 0.002);
        }
        // 0.1 s of simulated time at 10× is at least 10 ms of wall time (never less; a stall
        // only makes it more).
        assert!(
            t0.elapsed() >= Duration::from_millis(10),
            "{:?}",
            t0.elapsed()
        );
    }
}
