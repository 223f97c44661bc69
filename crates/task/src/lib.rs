//! The peg-in-hole task over any plant: the seam to whatever moves the arm, the phase state
//! machine, the control loop and the calibration driver.
//!
//! The model: a [`Plant`] delivers one [`Observation`] per control cycle (flange pose, raw F/T
//! reading) and takes a `speedl` [`Twist`]. The loop ([`run_task`], [`run_insertion`])
//! compensates the raw reading with a [`Calibration`] (paper eqs. 20–21), steps the [`Task`] —
//! approach at a fixed speed, then the paper's admittance controller through orientation
//! adjustment and insertion, with a hole search beside the hole and a bore check when nothing
//! was touched (five working [`Phase`]s) — sends the command and reports the cycle to a
//! [`RunSink`]. [`InsertionSetup::new`] derives the frames a run works in from the taught cell
//! ([`CellFrames`]) and the calibration, and checks the configuration once. The same code
//! drives the rapier simulator, the wire-level emulator and a real UR arm; the task never knows
//! which. [`calib_drive`] drives any plant through a pose plan and returns static samples for
//! `peghole_ft_calib::fit`.
//!
//! The types of the other peghole crates that appear in this crate's signatures
//! ([`AdmittanceConfig`], [`Fault`], [`Calibration`], [`Wrench`], …) and [`nalgebra`] are
//! re-exported here: an embedder needs no direct dependency to name them.
//!
//! Synchronous and single-threaded: no async runtime, no simulator, no sockets. The loop reads
//! the wall clock only to report how long it ran.
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
//! use peghole_task::{
//!     AdmittanceConfig, AdmittanceController, Observation, Phase, Task, TaskConfig, TaskGeometry,
//!     Wrench,
//! };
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
mod setup;

pub use insertion::{
    AXES, ContactController, ContactStiffness, Failure, FitRejection, LoopTiming, Outcome, Phase,
    StiffnessFit, Task, TaskConfig, TaskConfigError, TaskGeometry, TaskNote, TaskOutput,
};
pub use plant::{BoxError, Observation, Plant, PlantError};
pub use run::{
    CycleView, InsertionError, PhaseSpan, RunError, RunReport, RunSink, Severity, run_insertion,
    run_task,
};
pub use setup::{CellFrames, CompliancePoint, InsertionSetup, SetupError};

// The types of other peghole crates that appear in this crate's public signatures, so an
// embedder can name them without depending on those crates directly.
/// The linear algebra of every pose and vector in this crate's signatures.
pub use nalgebra;
pub use peghole_admittance::{
    AdmittanceConfig, AdmittanceController, ConfigError, ControlInput, ControlOutput, Fault, Gains,
    Setpoint,
};
pub use peghole_ft_calib::{Calibration, Sample};
pub use peghole_spatial::{Twist, Wrench};
