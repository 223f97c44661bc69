//! One peghole run as data, and the simulated cell it runs in.
//!
//! A [`Scenario`] is a TOML file with four tables: `[cell]` (what the program believes about
//! the cell: the taught hole, the peg tip, the sensor origin), `[sim]` (the simulated truth),
//! `[controller]` (the admittance controller) and `[task]` (the insertion's phases). The task
//! works from `[cell]` alone, on a robot and in simulation; `[sim]` only builds the simulated
//! cell. [`SimPlant`] puts `peghole_sim::Sim` behind `peghole_task`'s [`Plant`] seam, so the
//! same run loop drives rapier, the wire-level emulator and a real arm; [`calib_sim`]
//! calibrates the simulated sensor the way a real calibration does, so a simulated insertion
//! compensates with identified, not true, parameters. [`InsertSummary`] and [`sweep_run`] /
//! [`SweepSummary`] are the JSON reports of an insertion and of a sweep, one definition for the
//! CLI and the Python package.
//!
//! This crate sits above both `peghole-sim` and `peghole-task`, which never depend on each
//! other (see `docs/ARCHITECTURE.md`); it has no CLI, async runtime or robot I/O.
//!
//! ```
//! use peghole_scenario::{Scenario, SimPlant};
//! use peghole_task::Plant;
//!
//! let scenario = Scenario::from_toml_str(&Scenario::default().to_toml()?)?;
//! let mut plant = SimPlant::new(&scenario.sim_config(), 7)?;
//! let observation = plant.observe()?;
//! assert!((observation.time_s - plant.period_s()).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! [`Plant`]: peghole_task::Plant

pub mod calib_sim;
mod scenario;
mod sim_plant;
mod summary;
mod sweep;

pub use calib_sim::{CalibSimError, CalibSimOptions, SimCalibration, truth_calibration};
pub use scenario::{CellConfig, PoseSpec, Scenario, ScenarioError};
pub use sim_plant::{SimPlant, SimRun, SimRunError, run_sim_insertion};
pub use summary::{CalibrationSummary, InsertSummary, LogFileSummary};
pub use sweep::{
    Band, ForceStats, SearchStats, SweepBound, SweepDraw, SweepRangeError, SweepRanges, SweepRun,
    SweepRunError, SweepSummary, sweep_run,
};
