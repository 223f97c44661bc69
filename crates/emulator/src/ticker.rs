//! The controller ticker: one controller cycle per period, in real time, on its own thread.
//!
//! Each cycle steps the controller (and so the arm's physics), applies the faults the plan
//! schedules for the run's time, serves the UR built-in sensor's `ft_raw_wrench`, hands the
//! raw wrench to the Net F/T box, and publishes the [`Snapshot`] every RTDE connection sends
//! from. Pacing (catching up after a late wake-up, skipping beyond
//! [`MAX_CATCH_UP_S`](crate::MAX_CATCH_UP_S)) is in `pacing.rs`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::config::SensorKind;
use crate::controller::Snapshot;
use crate::faults::UrSensorFaults;
use crate::pacing::{self, LAG_REPORT_INTERVAL, LAG_WARN_LATE};
use crate::server::{RECENT_SNAPSHOTS, Shared};

/// One of the emulator's periodic senders (see
/// [`FaultSwitches::host_hiccup`](crate::FaultSwitches::host_hiccup)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ticker {
    /// The controller cycle that feeds RTDE.
    Controller,
    /// The Net F/T RDT stream.
    NetFt,
    /// The Robotiq stream (the next connection to wake takes it).
    Robotiq,
}

/// One controller cycle per period, in real time. A late wake-up runs the owed cycles back to
/// back (up to [`MAX_CATCH_UP_S`](crate::MAX_CATCH_UP_S) of them, older ones skipped: the
/// clock jumps), each stamped with its due time, so RTDE clients get every package a real
/// controller would have sent (issue #15 item 5; see `pacing`).
pub(crate) fn run_ticker(shared: Arc<Shared>, tx: watch::Sender<Arc<Snapshot>>) {
    let period = Duration::from_secs_f64(1.0 / shared.base_rate_hz);
    let start = *shared.clock_start.get_or_init(Instant::now);
    let mut pacer = pacing::Pacer::new(start, period, pacing::max_burst(period));
    let mut lag_log = pacing::LagLog::new(LAG_REPORT_INTERVAL, LAG_WARN_LATE);
    let plan = shared.faults;
    let sw = shared.switches.clone();
    let mut closed_once = false;
    let mut stopped_once = false;
    let mut ur_sensor = UrSensorFaults::new(
        shared.seed,
        shared.snapshot_rx.borrow().arm.wrench_raw_in_sensor,
    );
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if pacer.next_due() > now {
            std::thread::sleep(pacer.next_due() - now);
        }
        if let Some(pause) = sw.take_hiccup(Ticker::Controller) {
            std::thread::sleep(pause);
        }
        let woke = Instant::now();
        let due = pacer.due(woke);
        if due.send == 0 {
            continue;
        }
        shared.lag_counters(Ticker::Controller).add(&due);
        if let Some(summary) = lag_log.note(woke, &due) {
            pacing::warn_lag("controller (RTDE)", period, &summary);
        }
        if due.skipped > 0 {
            shared
                .skipped_cycles
                .fetch_add(due.skipped, Ordering::Relaxed);
            shared.controller().skip_cycles(due.skipped);
        }
        for _ in 0..due.send {
            let mut snapshot = {
                let mut c = shared.controller();
                if sw.protective_stop_requested.swap(false, Ordering::SeqCst) {
                    c.protective_stop();
                }
                let s = c.tick();
                if let Some(t) = s.run_elapsed_s {
                    let due = |at: Option<f64>| at.is_some_and(|a| t >= a);
                    // Each scheduled fault fires once per emulator run, so a test that unlocks
                    // the protective stop does not get a second one.
                    if due(plan.protective_stop_after_s) && !stopped_once {
                        stopped_once = true;
                        c.protective_stop();
                    }
                    if due(plan.ft_stall_after_s) {
                        sw.ft_stalled.store(true, Ordering::Relaxed);
                    }
                    if due(plan.ft_saturate_after_s) {
                        sw.ft_saturated.store(true, Ordering::Relaxed);
                    }
                    if let Some(stalled) = plan.rtde_stall_at(t) {
                        sw.rtde_stalled.store(stalled, Ordering::Relaxed);
                    }
                    if due(plan.rtde_close_after_s) && !closed_once {
                        closed_once = true;
                        sw.close_rtde_connections();
                    }
                }
                s
            };
            snapshot.rtde_stalled = sw.rtde_stalled.load(Ordering::Relaxed);
            if shared.sensor == SensorKind::Ur {
                snapshot.ft_raw_wrench = ur_sensor.serve(
                    snapshot.arm.wrench_raw_in_sensor,
                    sw.ft_stalled.load(Ordering::Relaxed),
                    &plan,
                );
            }
            shared.netft().wrench_si = snapshot.arm.wrench_raw_in_sensor;
            let snapshot = Arc::new(snapshot);
            {
                let mut recent = shared.recent.lock().unwrap_or_else(|p| p.into_inner());
                if recent.len() == RECENT_SNAPSHOTS {
                    recent.pop_front();
                }
                recent.push_back(snapshot.clone());
            }
            tx.send_replace(snapshot);
        }
    }
}
