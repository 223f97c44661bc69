//! The live view as `peghole-task`'s [`RunSink`] (feature `task`): the records the run log
//! gets, sent to the live server instead.

use peghole_log::{Level, cycle_record, level_of};
use peghole_task::{CycleView, Phase, PlantError, RunSink, Severity};

use crate::server::LiveHandle;

/// Where a run's records go live: a [`LiveHandle`], or nowhere. Never waits: a full queue
/// drops and counts.
#[derive(Clone, Default)]
pub struct LiveSink {
    /// Where records go; `None` runs without a live view.
    pub handle: Option<LiveHandle>,
}

impl std::fmt::Debug for LiveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSink")
            .field("live", &self.handle.is_some())
            .finish()
    }
}

impl RunSink for LiveSink {
    fn cycle(&mut self, view: &CycleView<'_>) {
        if let Some(h) = &self.handle {
            h.push(&cycle_record(view));
        }
    }

    fn phase_changed(&mut self, cycle: u64, phase: Phase, severity: Severity, message: &str) {
        if let Some(h) = &self.handle {
            h.phase_changed(cycle, phase.index());
            h.log(level_of(severity), message);
        }
    }

    fn stopped(&mut self, error: &PlantError) {
        if let Some(h) = &self.handle {
            h.log(Level::Error, format!("run stopped: {error:#}"));
        }
    }
}
