//! The control loop shared by the simulator, the emulator and the real robot.
//!
//! One cycle: `observe` → compensate the raw wrench with the calibration (paper eqs. 20–21) →
//! task step (approach, or the admittance controller in contact) → `command` → push one log
//! record. The loop ends when the task is done or failed; on a plant error (a stalled stream, a
//! fault, Ctrl-C) it stops the arm at once and returns the error with what was measured so
//! far. The arm is stopped on every exit path; finishing the log is the caller's (it owns the
//! [`peghole_log::Logger`]), which it does whatever this returns.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use admittance::AdmittanceController;
use ft_calib::{Calibration, Wrench};
use nalgebra::Isometry3;
use peghole_log::{CycleRecord, Level, LogHandle};
use serde::Serialize;

use crate::plant::{Observation, Plant, PlantError};
use crate::scenario::Scenario;
use crate::task::{ContactController, Failure, Phase, Task, TaskOutput};

/// The phases in the order the log's `phase` index uses.
pub const PHASES: [Phase; 5] = [
    Phase::Approach,
    Phase::OrientationAdjustment,
    Phase::Insertion,
    Phase::Done,
    Phase::Failed,
];

/// The phase names for `RunMeta::phase_names`, in [`PHASES`] order.
pub fn phase_names() -> Vec<String> {
    PHASES.iter().map(|p| p.name().to_owned()).collect()
}

fn phase_index(phase: Phase) -> u8 {
    PHASES
        .iter()
        .position(|&p| p == phase)
        .expect("invariant: PHASES lists every phase") as u8
}

/// How the loop logs.
#[derive(Clone, Default)]
pub struct LogSink {
    /// Where records go; `None` runs without a log.
    pub handle: Option<LogHandle>,
    /// Wait for room in the queue instead of dropping (for simulated runs, which are not
    /// real-time and may outpace the logger). Never set on a robot.
    pub lossless: bool,
}

/// One phase's time span, s of plant time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseSpan {
    /// `approach`, `orientation_adjustment`, `insertion`, `done`, `failed`.
    pub name: &'static str,
    /// Plant time of the phase's first cycle, s.
    pub start_s: f64,
    /// Plant time of the cycle after its last (or of the last cycle), s.
    pub end_s: f64,
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// The task reached the target depth.
    pub success: bool,
    /// Why the task failed, if it did.
    pub failure: Option<Failure>,
    /// The phase timeline.
    pub phases: Vec<PhaseSpan>,
    /// Control cycles run.
    pub steps: u64,
    /// Plant time from the first to the last cycle, s.
    pub plant_time_s: f64,
    /// Wall-clock time of the loop, s.
    pub wall_time_s: f64,
    /// Largest compensated external force magnitude seen, N (unfiltered, the sensor's view).
    pub max_force_n: f64,
    /// Plant time of that peak, s.
    pub max_force_time_s: f64,
    /// Compensated external force magnitude on the last cycle, N.
    pub final_force_n: f64,
    /// Largest contact-wrench torque magnitude at the tip (filtered), N·m.
    pub max_torque_at_tip_nm: f64,
    /// The tip depth below the hole entry on the last cycle, m (from the flange pose).
    pub final_depth_m: f64,
    /// Flange pose on the last cycle.
    pub final_base_from_flange: Isometry3<f64>,
}

/// A run that ended on a plant error (the arm has been stopped).
#[derive(Debug, thiserror::Error)]
#[error("run stopped at cycle {} (t = {:.3} s)", report.steps, report.plant_time_s)]
pub struct RunError {
    /// What the plant reported.
    #[source]
    pub source: PlantError,
    /// What was measured up to the error.
    pub report: Box<RunReport>,
}

/// Why an insertion could not run to its end.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InsertionError {
    /// The controller configuration was refused (e.g. for this plant's period).
    #[error("building the controller: {0}")]
    Controller(#[from] admittance::ConfigError),
    /// The loop stopped on a plant error (the arm has been stopped).
    #[error(transparent)]
    Run(#[from] RunError),
}

/// Runs the scenario's insertion on any plant: the paper's admittance controller at the plant's
/// period, the task with the scenario's thresholds and geometry, compensation by `calibration`.
pub fn run_insertion<P: Plant>(
    plant: &mut P,
    scenario: &Scenario,
    calibration: &Calibration,
    log: &LogSink,
    interrupt: Option<&AtomicBool>,
) -> Result<RunReport, InsertionError> {
    let controller =
        AdmittanceController::new(scenario.controller_config(calibration), plant.period_s())?;
    let mut task = Task::new(
        scenario.task.clone(),
        scenario.task_geometry(calibration),
        controller,
    );
    Ok(run_task(plant, calibration, &mut task, log, interrupt)?)
}

/// Runs the task on `plant` until it is done or failed, or the plant fails.
///
/// `interrupt` is polled every cycle (set it from a Ctrl-C handler): the run then stops the
/// arm and returns [`PlantError::Interrupted`].
pub fn run_task<P: Plant, C: ContactController>(
    plant: &mut P,
    calibration: &Calibration,
    task: &mut Task<C>,
    log: &LogSink,
    interrupt: Option<&AtomicBool>,
) -> Result<RunReport, RunError> {
    let mut state = LoopState::new();
    let result = cycles(plant, calibration, task, log, interrupt, &mut state);
    // Stop on every path; a stop that fails after a failure is secondary, report the first.
    let stop = plant.stop();
    let report = state.report(task);
    match (result, stop) {
        (Ok(()), Ok(())) => Ok(report),
        (Err(source), _) | (Ok(()), Err(source)) => {
            if let Some(h) = &log.handle {
                h.log(Level::Error, format!("run stopped: {source}"));
            }
            Err(RunError {
                source,
                report: Box::new(report),
            })
        }
    }
}

fn cycles<P: Plant, C: ContactController>(
    plant: &mut P,
    calibration: &Calibration,
    task: &mut Task<C>,
    log: &LogSink,
    interrupt: Option<&AtomicBool>,
    state: &mut LoopState,
) -> Result<(), PlantError> {
    loop {
        if interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed)) {
            return Err(PlantError::Interrupted);
        }
        let obs = plant.observe()?;
        let wrench_ext_in_sensor =
            calibration.compensate(&obs.wrench_raw_in_sensor, &obs.base_from_flange.rotation);
        let out = task.step(&obs, &wrench_ext_in_sensor);
        plant.command(&out.twist_cmd_in_base)?;
        state.record(&obs, &wrench_ext_in_sensor, &out, log);
        if out.phase.is_terminal() {
            return Ok(());
        }
    }
}

/// Everything the loop accumulates for the report and the log.
struct LoopState {
    started: Instant,
    steps: u64,
    first_time_s: Option<f64>,
    last_time_s: f64,
    period_estimate_s: f64,
    phases: Vec<PhaseSpan>,
    current_phase: Option<Phase>,
    max_force_n: f64,
    max_force_time_s: f64,
    final_force_n: f64,
    max_torque_at_tip_nm: f64,
    final_depth_m: f64,
    final_base_from_flange: Isometry3<f64>,
}

impl LoopState {
    fn new() -> Self {
        Self {
            started: Instant::now(),
            steps: 0,
            first_time_s: None,
            last_time_s: 0.0,
            period_estimate_s: 0.0,
            phases: Vec::new(),
            current_phase: None,
            max_force_n: 0.0,
            max_force_time_s: 0.0,
            final_force_n: 0.0,
            max_torque_at_tip_nm: 0.0,
            final_depth_m: 0.0,
            final_base_from_flange: Isometry3::identity(),
        }
    }

    fn record(&mut self, obs: &Observation, ext: &Wrench, out: &TaskOutput, log: &LogSink) {
        let cycle = self.steps;
        let t = obs.time_s;
        if let Some(first) = self.first_time_s {
            if cycle == 1 {
                self.period_estimate_s = t - first;
            }
        } else {
            self.first_time_s = Some(t);
        }
        self.last_time_s = t;
        self.steps += 1;

        if self.current_phase != Some(out.phase) {
            if let Some(span) = self.phases.last_mut() {
                span.end_s = t;
            }
            self.phases.push(PhaseSpan {
                name: out.phase.name(),
                start_s: t,
                end_s: t,
            });
            if let Some(h) = &log.handle {
                h.phase_changed(cycle, phase_index(out.phase));
                let message = match &out.failure {
                    Some(f) => format!("phase {} at t = {t:.3} s: {f}", out.phase),
                    None => format!(
                        "phase {} at t = {t:.3} s, depth {:.2} mm",
                        out.phase,
                        out.depth_m * 1e3
                    ),
                };
                let level = if out.failure.is_some() {
                    Level::Error
                } else {
                    Level::Info
                };
                h.log(level, message);
            }
            self.current_phase = Some(out.phase);
        }

        let force_n = ext.force.norm();
        if force_n > self.max_force_n {
            self.max_force_n = force_n;
            self.max_force_time_s = t;
        }
        self.final_force_n = force_n;
        self.max_torque_at_tip_nm = self
            .max_torque_at_tip_nm
            .max(out.contact_wrench_at_tip_in_tool.torque.norm());
        self.final_depth_m = out.depth_m;
        self.final_base_from_flange = obs.base_from_flange;

        if let Some(h) = &log.handle {
            let rec = CycleRecord {
                cycle,
                time_s: t,
                phase: phase_index(out.phase),
                wrench_raw_in_sensor: obs.wrench_raw_in_sensor.to_array(),
                wrench_ext_in_sensor: ext.to_array(),
                wrench_filtered: out.wrench_ext_at_control.to_array(),
                twist_cmd_in_base: out.twist_cmd_in_base.to_array(),
                base_from_flange: pose_array(&obs.base_from_flange),
                depth_m: out.depth_m,
            };
            if log.lossless {
                h.push_wait(&rec);
            } else {
                h.push(&rec);
            }
        }
    }

    fn report<C: ContactController>(&mut self, task: &Task<C>) -> RunReport {
        if let Some(span) = self.phases.last_mut() {
            // The last phase lasts until the cycle after its last one.
            span.end_s = self.last_time_s + self.period_estimate_s;
        }
        RunReport {
            success: task.phase() == Phase::Done,
            failure: task.failure().cloned(),
            phases: self.phases.clone(),
            steps: self.steps,
            plant_time_s: self.last_time_s - self.first_time_s.unwrap_or(self.last_time_s),
            wall_time_s: self.started.elapsed().as_secs_f64(),
            max_force_n: self.max_force_n,
            max_force_time_s: self.max_force_time_s,
            final_force_n: self.final_force_n,
            max_torque_at_tip_nm: self.max_torque_at_tip_nm,
            final_depth_m: self.final_depth_m,
            final_base_from_flange: self.final_base_from_flange,
        }
    }
}

/// `[x, y, z, qx, qy, qz, qw]` as the log records poses.
pub fn pose_array(pose: &Isometry3<f64>) -> [f64; 7] {
    let t = pose.translation.vector;
    let q = pose.rotation.coords; // nalgebra stores (i, j, k, w)
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}
