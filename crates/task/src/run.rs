//! The control loop shared by the simulator, the emulator and the real robot.
//!
//! One cycle: `observe` → compensate the raw wrench with the calibration (paper eqs. 20–21) →
//! task step (approach, or the admittance controller in contact) → `command` → push one log
//! record to the [`RunSink`]. The loop ends when the task is done or failed; on a plant error (a
//! stalled stream, a fault, Ctrl-C) it stops the arm at once and returns the error with what was
//! measured so far. The arm is stopped on every exit path; finishing the log is the caller's
//! (it owns whatever the sink writes to), which it does whatever this returns.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::Isometry3;
use peghole_admittance::AdmittanceController;
use peghole_ft_calib::{Calibration, Wrench};
use serde::Serialize;

use crate::insertion::{
    ContactController, ContactStiffness, Failure, Outcome, Phase, Task, TaskOutput,
};
use crate::plant::{Observation, Plant, PlantError};
use crate::setup::{InsertionSetup, SetupError};

/// How urgent a [`RunSink`] message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Normal progress (a phase change).
    Info,
    /// Something the operator should look at; the run goes on.
    Warning,
    /// The run failed or stopped.
    Error,
}

/// One control cycle as the run loop saw it, handed to [`RunSink::cycle`].
#[derive(Debug, Clone, Copy)]
pub struct CycleView<'a> {
    /// Cycle index from 0.
    pub cycle: u64,
    /// What the plant delivered.
    pub observation: &'a Observation,
    /// The raw wrench compensated by the calibration (paper eqs. 20–21), in {S}.
    pub wrench_ext_in_sensor: &'a Wrench,
    /// What the task decided, the command sent included.
    pub output: &'a TaskOutput,
}

/// Where the run loop reports, cycle by cycle: the seam to a log.
///
/// `peghole-log` implements it for its MCAP logger (feature `task`); a test or an embedder can
/// collect into memory, and `()` discards everything. Called on the control thread, so an
/// implementation must not block on a real robot.
pub trait RunSink {
    /// A control cycle ended (its command has been sent).
    fn cycle(&mut self, _view: &CycleView<'_>) {}
    /// The task entered `phase` on `cycle`; `message` is a line for the operator.
    fn phase_changed(&mut self, _cycle: u64, _phase: Phase, _severity: Severity, _message: &str) {}
    /// The run stopped on a plant error (the arm has been told to stop).
    fn stopped(&mut self, _error: &PlantError) {}
    /// A line for the operator the task produced on `cycle` (the contact stiffness, the gains
    /// chosen for it, a measurement that could not be used).
    fn log(&mut self, _cycle: u64, _severity: Severity, _message: &str) {}
}

impl RunSink for () {}

/// One phase's time span, s of plant time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseSpan {
    /// The phase's [`Phase::name`]: `approach`, `orientation_adjustment`, `insertion`,
    /// `search`, `verify`, `done` or `failed`.
    pub name: &'static str,
    /// Plant time of the phase's first cycle, s.
    pub start_s: f64,
    /// Plant time of the cycle after its last (or of the last cycle), s.
    pub end_s: f64,
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    /// The task reached the target depth after a contact ([`Outcome::Inserted`](crate::Outcome::Inserted)).
    pub success: bool,
    /// What happened to the part; [`Outcome::Fault`](crate::Outcome::Fault) for a run the plant stopped.
    pub outcome: Outcome,
    /// Why the task failed, if it did.
    pub failure: Option<Failure>,
    /// Time spent searching for the hole, s (0 when the peg found it by itself).
    pub search_time_s: f64,
    /// Where the tip first met a surface: its depth below the taught entry, m (`None`: no
    /// contact).
    pub surface_depth_m: Option<f64>,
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
    /// The insertion depth on the last cycle, m: below where the tip met the surface
    /// ([`TaskOutput::inserted_m`](crate::TaskOutput::inserted_m)), never the wrist's compression on a surface.
    pub final_depth_m: f64,
    /// The tip depth below the taught entry on the last cycle, m (from the flange pose).
    pub final_tip_depth_m: f64,
    /// Flange pose on the last cycle.
    pub final_base_from_flange: Isometry3<f64>,
    /// The contact stiffness the probe measured and the gains chosen for it (`None`: the run
    /// ended before the probe did).
    pub contact_stiffness: Option<ContactStiffness>,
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
    /// The setup was refused before anything ran (for a caller that builds the
    /// [`InsertionSetup`] and runs it in one go).
    #[error("the insertion setup was refused")]
    Setup(#[from] SetupError),
    /// The controller configuration was refused for this plant's period.
    #[error("building the controller")]
    Controller(#[from] peghole_admittance::ConfigError),
    /// The loop stopped on a plant error (the arm has been stopped).
    #[error(transparent)]
    Run(#[from] RunError),
}

/// Runs an insertion on any plant: the paper's admittance controller at the plant's period, the
/// task with `setup`'s thresholds and geometry, compensation by `calibration`.
///
/// `setup` was checked when it was built; what is left to check needs the plant: its period
/// (the [`Plant::period_s`] contract: a plant that breaks it ends the run with
/// [`PlantError::InvalidPeriod`], the arm stopped) and the controller at that period.
pub fn run_insertion<P: Plant + ?Sized>(
    plant: &mut P,
    setup: &InsertionSetup,
    calibration: &Calibration,
    sink: &mut dyn RunSink,
    interrupt: Option<&AtomicBool>,
) -> Result<RunReport, InsertionError> {
    let period_s = plant.period_s();
    if let Err(source) = check_period(period_s, None) {
        // Nothing has moved, but the arm is stopped on every exit path all the same.
        let _secondary = plant.stop();
        sink.stopped(&source);
        return Err(RunError {
            source,
            report: Box::new(LoopState::new().report(None)),
        }
        .into());
    }
    let controller = AdmittanceController::new(setup.controller().clone(), period_s)?;
    let mut task = Task::new(setup.task().clone(), *setup.geometry(), controller);
    Ok(run_task(plant, calibration, &mut task, sink, interrupt)?)
}

/// The [`Plant::period_s`] contract: finite, positive, and the value it had at the start of the
/// run (`first_s`), bit for bit (a plant's period is a constant, not a measurement).
fn check_period(period_s: f64, first_s: Option<f64>) -> Result<(), PlantError> {
    let valid = period_s.is_finite() && period_s > 0.0;
    let constant = first_s.is_none_or(|first| first.to_bits() == period_s.to_bits());
    if valid && constant {
        Ok(())
    } else {
        Err(PlantError::InvalidPeriod {
            period_s,
            first_period_s: first_s,
        })
    }
}

/// Runs the task on `plant` until it is done or failed, or the plant fails.
///
/// `interrupt` is polled every cycle (set it from a Ctrl-C handler): the run then stops the
/// arm and returns [`PlantError::Interrupted`].
pub fn run_task<P: Plant + ?Sized, C: ContactController>(
    plant: &mut P,
    calibration: &Calibration,
    task: &mut Task<C>,
    sink: &mut dyn RunSink,
    interrupt: Option<&AtomicBool>,
) -> Result<RunReport, RunError> {
    let mut state = LoopState::new();
    let result = cycles(plant, calibration, task, sink, interrupt, &mut state);
    // Stop on every path; a stop that fails after a failure is secondary, report the first.
    let stop = plant.stop();
    let report = state.report(Some(&TaskEnd::of(task)));
    match (result, stop) {
        (Ok(()), Ok(())) => Ok(report),
        (Err(source), _) | (Ok(()), Err(source)) => {
            sink.stopped(&source);
            Err(RunError {
                source,
                report: Box::new(report),
            })
        }
    }
}

fn cycles<P: Plant + ?Sized, C: ContactController>(
    plant: &mut P,
    calibration: &Calibration,
    task: &mut Task<C>,
    sink: &mut dyn RunSink,
    interrupt: Option<&AtomicBool>,
    state: &mut LoopState,
) -> Result<(), PlantError> {
    let period_s = plant.period_s();
    check_period(period_s, None)?;
    loop {
        if interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed)) {
            return Err(PlantError::Interrupted);
        }
        // The controller was discretised at the first period: a plant whose period changes
        // would run it at the wrong rate, unnoticed.
        check_period(plant.period_s(), Some(period_s))?;
        let obs = plant.observe()?;
        let wrench_ext_in_sensor =
            calibration.compensate(&obs.wrench_raw_in_sensor, &obs.base_from_flange.rotation);
        let out = task.step(&obs, &wrench_ext_in_sensor);
        plant.command(&out.twist_cmd_in_base)?;
        for note in task.take_notes() {
            let severity = if note.warning {
                Severity::Warning
            } else {
                Severity::Info
            };
            sink.log(state.steps, severity, &note.message);
        }
        state.record(&obs, &wrench_ext_in_sensor, &out, sink);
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
    final_tip_depth_m: f64,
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
            final_tip_depth_m: 0.0,
            final_base_from_flange: Isometry3::identity(),
        }
    }

    fn record(
        &mut self,
        obs: &Observation,
        ext: &Wrench,
        out: &TaskOutput,
        sink: &mut dyn RunSink,
    ) {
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
            let message = match &out.failure {
                Some(f) => format!("phase {} at t = {t:.3} s: {f}", out.phase),
                None => format!(
                    "phase {} at t = {t:.3} s, depth {:.2} mm (tip {:.2} mm below the taught entry)",
                    out.phase,
                    out.inserted_m * 1e3,
                    out.depth_m * 1e3
                ),
            };
            let severity = if out.failure.is_some() {
                Severity::Error
            } else {
                Severity::Info
            };
            sink.phase_changed(cycle, out.phase, severity, &message);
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
        self.final_depth_m = out.inserted_m;
        self.final_tip_depth_m = out.depth_m;
        self.final_base_from_flange = obs.base_from_flange;

        sink.cycle(&CycleView {
            cycle,
            observation: obs,
            wrench_ext_in_sensor: ext,
            output: out,
        });
    }

    /// The report; `task` is `None` for a run that stopped before its first cycle.
    fn report(&mut self, task: Option<&TaskEnd>) -> RunReport {
        if let Some(span) = self.phases.last_mut() {
            // The last phase lasts until the cycle after its last one.
            span.end_s = self.last_time_s + self.period_estimate_s;
        }
        RunReport {
            success: task.is_some_and(|t| t.phase == Phase::Done),
            outcome: task.and_then(|t| t.outcome).unwrap_or(Outcome::Fault),
            failure: task.and_then(|t| t.failure.clone()),
            search_time_s: task.map_or(0.0, |t| t.search_time_s),
            surface_depth_m: task.and_then(|t| t.surface_depth_m),
            phases: self.phases.clone(),
            steps: self.steps,
            plant_time_s: self.last_time_s - self.first_time_s.unwrap_or(self.last_time_s),
            wall_time_s: self.started.elapsed().as_secs_f64(),
            max_force_n: self.max_force_n,
            max_force_time_s: self.max_force_time_s,
            final_force_n: self.final_force_n,
            max_torque_at_tip_nm: self.max_torque_at_tip_nm,
            final_depth_m: self.final_depth_m,
            final_tip_depth_m: self.final_tip_depth_m,
            final_base_from_flange: self.final_base_from_flange,
            contact_stiffness: task.and_then(|t| t.contact_stiffness.clone()),
        }
    }
}

/// What the report takes from the task at the end of a run.
struct TaskEnd {
    phase: Phase,
    outcome: Option<Outcome>,
    failure: Option<Failure>,
    search_time_s: f64,
    surface_depth_m: Option<f64>,
    contact_stiffness: Option<ContactStiffness>,
}

impl TaskEnd {
    fn of<C: ContactController>(task: &Task<C>) -> Self {
        Self {
            phase: task.phase(),
            outcome: task.outcome(),
            failure: task.failure().cloned(),
            search_time_s: task.search_time_s(),
            surface_depth_m: task.surface_depth_m(),
            contact_stiffness: task.contact_stiffness().cloned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use peghole_spatial::Twist;

    use super::*;
    use crate::setup::{CellFrames, CompliancePoint};
    use crate::{AdmittanceConfig, TaskConfig};

    /// A plant that holds still in free space, with a period script.
    struct Still {
        cycles: u32,
        period_s: Box<dyn Fn(u32) -> f64>,
        stopped: bool,
        /// The sensor reads the tool's weight and bias only: nothing touches it.
        sensor_truth: Calibration,
    }

    impl Plant for Still {
        fn period_s(&self) -> f64 {
            (self.period_s)(self.cycles)
        }
        fn observe(&mut self) -> Result<Observation, PlantError> {
            self.cycles += 1;
            Ok(Observation {
                time_s: f64::from(self.cycles) * 0.002,
                base_from_flange: Isometry3::translation(0.0, 0.0, 0.5),
                wrench_raw_in_sensor: self
                    .sensor_truth
                    .predicted_raw_in_sensor(&Isometry3::identity().rotation),
                wrench_age_s: 0.0,
            })
        }
        fn command(&mut self, _twist_cmd_in_base: &Twist) -> Result<(), PlantError> {
            Ok(())
        }
        fn stop(&mut self) -> Result<(), PlantError> {
            self.stopped = true;
            Ok(())
        }
    }

    fn run(period_s: impl Fn(u32) -> f64 + 'static) -> (Result<RunReport, InsertionError>, Still) {
        let calibration = Calibration::paper(Wrench::zero(), 10.0, Vector3::zeros(), 0.0)
            .expect("valid calibration");
        let cell = CellFrames {
            // The hole axis points down, its entry 0.6 m below the tip: an approach.
            base_from_hole: Isometry3::rotation(Vector3::x() * std::f64::consts::PI),
            flange_from_tip: Isometry3::translation(0.0, 0.0, 0.1),
            sensor_origin_in_flange_m: Vector3::zeros(),
        };
        let setup = InsertionSetup::new(
            TaskConfig::default(),
            &cell,
            AdmittanceConfig::default(),
            CompliancePoint::Tip,
            &calibration,
        )
        .expect("valid setup");
        let mut plant = Still {
            cycles: 0,
            period_s: Box::new(period_s),
            stopped: false,
            sensor_truth: calibration.clone(),
        };
        let result = run_insertion(&mut plant, &setup, &calibration, &mut (), None);
        (result, plant)
    }

    #[test]
    fn a_period_that_is_not_finite_and_positive_stops_before_the_first_cycle() {
        for bad in [f64::NAN, 0.0, -0.002, f64::INFINITY] {
            let (result, plant) = run(move |_| bad);
            let Err(InsertionError::Run(err)) = result else {
                panic!("{bad}: expected a run error, got {result:?}");
            };
            assert!(
                matches!(
                    err.source,
                    PlantError::InvalidPeriod {
                        first_period_s: None,
                        ..
                    }
                ),
                "{bad}: {:?}",
                err.source
            );
            assert_eq!(plant.cycles, 0, "{bad}: nothing observed");
            assert!(plant.stopped, "{bad}: the arm is stopped");
            assert_eq!(err.report.outcome, Outcome::Fault);
        }
    }

    #[test]
    fn a_period_that_changes_during_the_run_stops_it() {
        let (result, plant) = run(|cycle| if cycle < 10 { 0.002 } else { 0.001 });
        let Err(InsertionError::Run(err)) = result else {
            panic!("expected a run error, got {result:?}");
        };
        let PlantError::InvalidPeriod {
            period_s,
            first_period_s,
        } = err.source
        else {
            panic!("expected InvalidPeriod, got {:?}", err.source);
        };
        assert_eq!((period_s, first_period_s), (0.001, Some(0.002)));
        assert_eq!(err.report.steps, 10, "ten cycles at the first period");
        assert!(plant.stopped);
        assert!(
            err.source
                .to_string()
                .contains("the run started at 0.002 s")
        );
    }
}
