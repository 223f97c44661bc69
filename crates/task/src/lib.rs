//! The peg-in-hole task over any plant: the seam to whatever moves the arm, the phase state
//! machine, the control loop and the calibration driver.
//!
//! The model: a [`Plant`] delivers one [`Observation`] per control cycle (flange pose, raw F/T
//! reading) and takes a `speedl` [`Twist`](peghole_spatial::Twist). The loop ([`run_task`],
//! [`run_insertion`]) compensates the raw reading with an `peghole_ft_calib::Calibration` (paper
//! eqs. 20–21), steps the [`Task`] — approach at a fixed speed, then the paper's admittance
//! controller through orientation adjustment and insertion — sends the command and reports the
//! cycle to a [`RunSink`]. The same code drives the rapier simulator, the wire-level emulator
//! and a real UR arm; the task never knows which. [`calib_drive`] drives any plant through a
//! pose plan and returns static samples for `peghole_ft_calib::fit`.
//!
//! Synchronous and single-threaded: no async runtime, no simulator, no sockets. The loop reads
//! the wall clock only to report how long it ran.
//!
//! ```
//! use peghole_admittance::{AdmittanceConfig, AdmittanceController};
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use peghole_spatial::Wrench;
//! use peghole_task::{Observation, Phase, Task, TaskConfig, TaskGeometry};
//!
//! // A hole whose entry is at the base origin, its axis pointing down (z into the hole); the
//! // flange points down too, with the peg tip 0.1 m beyond it.
//! let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
//! let geometry = TaskGeometry {
//!     base_from_hole: Isometry3::from_parts(Translation3::identity(), down),
//!     flange_from_tip: Isometry3::translation(0.0, 0.0, 0.1),
//!     flange_from_sensor: Isometry3::identity(),
//! };
//! let config = TaskConfig::default();
//! config.validate()?;
//! let controller = AdmittanceController::new(AdmittanceConfig::default(), 0.002)?;
//! let mut task = Task::new(config.clone(), geometry, controller);
//!
//! // The tip 10 mm above the entry, nothing touching: approach along the hole axis.
//! let obs = Observation {
//!     time_s: 0.0,
//!     base_from_flange: Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.11), down),
//!     wrench_raw_in_sensor: Wrench::zero(),
//!     wrench_age_s: 0.0,
//! };
//! let out = task.step(&obs, &Wrench::zero());
//! assert_eq!(out.phase, Phase::Approach);
//! assert!((out.depth_m + 0.010).abs() < 1e-12);
//! let v = out.twist_cmd_in_base.linear;
//! assert!((v - Vector3::new(0.0, 0.0, -config.approach_speed_m_per_s)).norm() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/own_plant.rs` writes a plant of its own and runs the whole task on it to success:
//! `cargo run -p peghole-task --example own_plant`.

pub mod calib_drive;
mod insertion;
mod plant;
mod run;

pub use insertion::{
    ContactController, Failure, Outcome, Phase, Task, TaskConfig, TaskConfigError, TaskGeometry,
    TaskOutput,
};
pub use plant::{BoxError, Observation, Plant, PlantError};
pub use run::{
    CycleView, InsertionError, InsertionSetup, PhaseSpan, RunError, RunReport, RunSink, Severity,
    run_insertion, run_task,
};
