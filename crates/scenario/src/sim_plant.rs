//! The simulator behind the [`Plant`] seam.
//!
//! A cycle is: `observe()` steps the simulator by one period with the twist commanded in the
//! previous cycle (zero before the first command) and returns the new state; `command()` stores
//! the twist for the next step. So the task sees exactly what it would on a robot: the state
//! produced by its last command, one period later.

use std::sync::atomic::AtomicBool;

use nalgebra::Isometry3;
use peghole_ft_calib::Calibration;
use peghole_sim::{Diagnostics, Sim, SimConfig, SimError};
use peghole_spatial::Twist;

use peghole_task::{
    InsertionError, Observation, Plant, PlantError, RunReport, RunSink, TaskGeometry, run_insertion,
};

use crate::Scenario;

/// A [`Plant`] backed by [`peghole_sim::Sim`].
pub struct SimPlant {
    sim: Sim,
    twist_cmd_in_base: Twist,
    stopped: bool,
}

impl SimPlant {
    /// A simulated cell from a scenario's `[sim]` table; `seed` drives the sensor noise.
    pub fn new(config: &SimConfig, seed: u64) -> Result<Self, SimError> {
        Ok(Self::from_sim(Sim::new(config, seed)?))
    }

    /// Wraps an existing simulator (e.g. one a calibration run has already moved).
    pub fn from_sim(sim: Sim) -> Self {
        Self {
            sim,
            twist_cmd_in_base: Twist::zero(),
            stopped: false,
        }
    }

    /// The simulator, for ground truth (`diagnostics()`, `truth()`).
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The simulator, mutably (calibration moves it with `set_flange_pose`).
    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    /// The task geometry as the simulated cell was taught: the taught hole pose (the true
    /// one differs by the teaching error), the nominal tip and the true sensor mounting.
    pub fn task_geometry(&self) -> TaskGeometry {
        TaskGeometry {
            base_from_hole: self.sim.base_from_taught_hole(),
            flange_from_tip: self.sim.flange_from_tip(),
            flange_from_sensor: self.sim.flange_from_sensor(),
        }
    }

    /// The flange pose now.
    pub fn base_from_flange(&self) -> Isometry3<f64> {
        self.sim.base_from_flange()
    }
}

impl std::fmt::Debug for SimPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimPlant")
            .field("time_s", &self.sim.time_s())
            .field("twist_cmd_in_base", &self.twist_cmd_in_base)
            .field("stopped", &self.stopped)
            .finish_non_exhaustive()
    }
}

impl Plant for SimPlant {
    fn period_s(&self) -> f64 {
        self.sim.dt_s()
    }

    fn observe(&mut self) -> Result<Observation, PlantError> {
        let twist = if self.stopped {
            Twist::zero()
        } else {
            self.twist_cmd_in_base
        };
        let obs = self.sim.step(&twist);
        Ok(Observation {
            time_s: obs.time_s,
            base_from_flange: obs.base_from_flange,
            wrench_raw_in_sensor: obs.wrench_raw_in_sensor,
            wrench_age_s: 0.0,
        })
    }

    fn command(&mut self, twist_cmd_in_base: &Twist) -> Result<(), PlantError> {
        if !twist_cmd_in_base.is_finite() {
            return Err(PlantError::Fault {
                source_name: "sim",
                detail: format!(
                    "non-finite speedl command {:?}",
                    twist_cmd_in_base.to_array()
                ),
                cause: None,
            });
        }
        self.stopped = false;
        self.twist_cmd_in_base = *twist_cmd_in_base;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.stopped = true;
        self.twist_cmd_in_base = Twist::zero();
        Ok(())
    }
}

/// A finished simulated insertion: what the task measured and the simulator's ground truth at
/// the end.
#[derive(Debug, Clone)]
pub struct SimRun {
    /// The loop's report (plant time = simulated time).
    pub report: RunReport,
    /// Ground truth on the last step (true inserted depth, tilt, penetration…).
    pub diagnostics: Diagnostics,
}

/// Why a simulated insertion could not run to its end.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimRunError {
    /// The cell could not be built.
    #[error("building the simulated cell")]
    Sim(#[from] SimError),
    /// The controller was refused, or the loop stopped on a plant error (e.g. Ctrl-C).
    #[error(transparent)]
    Insertion(#[from] InsertionError),
    /// The run's own simulated calibration failed (a sweep that draws the tool's mass).
    #[error("simulated calibration")]
    Calibration(#[from] crate::calib_sim::CalibSimError),
}

/// Runs the scenario's insertion in a fresh simulated cell (see [`run_insertion`]), reporting
/// each cycle to `sink` (peghole-log's `LogSink` writes the MCAP run log).
pub fn run_sim_insertion(
    scenario: &Scenario,
    seed: u64,
    calibration: &Calibration,
    sink: &mut dyn RunSink,
    interrupt: Option<&AtomicBool>,
) -> Result<SimRun, SimRunError> {
    let mut plant = SimPlant::new(&scenario.sim_config(), seed)?;
    let setup = scenario.insertion_setup(calibration)?;
    let report = run_insertion(&mut plant, &setup, calibration, sink, interrupt)?;
    Ok(SimRun {
        report,
        diagnostics: plant.sim().diagnostics(),
    })
}
