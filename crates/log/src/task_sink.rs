//! The run log as `peghole-task`'s [`RunSink`] (feature `task`): one [`CycleRecord`] per
//! control cycle, a `/log` line and a chunk boundary at each phase change, and the reason a run
//! stopped.

use peghole_spatial::pose_array;
use peghole_task::{CycleView, Phase, PlantError, RunSink, Severity};

use crate::logger::LogHandle;
use crate::record::{CycleRecord, Level};

/// Where a run's records go: a [`LogHandle`], or nowhere.
#[derive(Clone, Default)]
pub struct LogSink {
    /// Where records go; `None` runs without a log.
    pub handle: Option<LogHandle>,
    /// Wait for room in the queue instead of dropping (for simulated runs, which are not
    /// real-time and may outpace the logger). Never set on a robot.
    pub lossless: bool,
}

impl std::fmt::Debug for LogSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogSink")
            .field("logging", &self.handle.is_some())
            .field("lossless", &self.lossless)
            .finish()
    }
}

/// The log's record of one control cycle (what [`LogSink`] queues; a live view sends the same).
pub fn cycle_record(view: &CycleView<'_>) -> CycleRecord {
    let obs = view.observation;
    let out = view.output;
    CycleRecord {
        cycle: view.cycle,
        time_s: obs.time_s,
        phase: out.phase.index(),
        wrench_raw_in_sensor: obs.wrench_raw_in_sensor.to_array(),
        wrench_ext_in_sensor: view.wrench_ext_in_sensor.to_array(),
        wrench_filtered: out.wrench_ext_at_control.to_array(),
        twist_cmd_in_base: out.twist_cmd_in_base.to_array(),
        base_from_flange: pose_array(&obs.base_from_flange),
        depth_m: out.depth_m,
    }
}

/// The [`Level`] of a run event's [`Severity`].
pub fn level_of(severity: Severity) -> Level {
    match severity {
        Severity::Info => Level::Info,
        Severity::Warning => Level::Warning,
        Severity::Error => Level::Error,
    }
}

impl RunSink for LogSink {
    fn cycle(&mut self, view: &CycleView<'_>) {
        let Some(h) = &self.handle else { return };
        let rec = cycle_record(view);
        if self.lossless {
            h.push_wait(&rec);
        } else {
            h.push(&rec);
        }
    }

    fn phase_changed(&mut self, cycle: u64, phase: Phase, severity: Severity, message: &str) {
        if let Some(h) = &self.handle {
            h.phase_changed(cycle, phase.index());
            h.log(level_of(severity), message);
        }
    }

    fn log(&mut self, _cycle: u64, severity: Severity, message: &str) {
        if let Some(h) = &self.handle {
            h.log(level_of(severity), message);
        }
    }

    fn stopped(&mut self, error: &PlantError) {
        if let Some(h) = &self.handle {
            h.log(Level::Error, format!("run stopped: {error:#}"));
        }
    }
}
