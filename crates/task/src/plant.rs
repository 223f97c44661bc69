//! The seam between the insertion task and whatever moves the arm: the simulator, the wire-level
//! emulator, or a real UR controller with a wrist force/torque sensor.
//!
//! The task never knows which one it talks to. A control cycle is: `observe()` (blocks until the
//! next cycle's data), run the pure controller, `command()` the resulting `speedl` twist.

use nalgebra::Isometry3;
use peghole_spatial::{Twist, Wrench};

/// What the task sees at the start of one control cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Plant time at this cycle, s (simulated time, or controller timestamp on a robot).
    pub time_s: f64,
    /// Measured flange pose in the robot base frame (UR `actual_TCP_pose`, zero TCP offset).
    pub base_from_flange: Isometry3<f64>,
    /// Raw F/T reading in the sensor frame, bias and tool weight included (ATI convention,
    /// see docs/ARCHITECTURE.md).
    pub wrench_raw_in_sensor: Wrench,
    /// Age of that reading when this cycle's robot state arrived, s (0 in simulation, where
    /// both come from the same step).
    pub wrench_age_s: f64,
}

/// An error from a plant's own layer (its client library), kept whole so the chain survives.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why a plant could not deliver a cycle or take a command. Every variant means: stop the arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlantError {
    /// A data stream (RTDE or F/T) delivered nothing for too long.
    #[error("{stream} stream stalled: no data for {stalled_ms:.1} ms (limit {limit_ms:.1} ms)")]
    Stalled {
        /// Which stream stalled ("rtde", or the sensor's kind: "netft", "ur-ft", "robotiq").
        stream: &'static str,
        /// How long it has been silent, ms.
        stalled_ms: f64,
        /// The configured limit, ms.
        limit_ms: f64,
    },
    /// A stall limit tripped, but this process itself was not scheduled for most of that time
    /// (the host's scheduler or hypervisor held it), so the data may well have been there: the
    /// arm is stopped all the same, and the message does not blame the device.
    #[error(
        "host stall: this process was not scheduled for {unscheduled_ms:.1} ms while the {stream} \
         stream went {stalled_ms:.1} ms without data (limit {limit_ms:.1} ms); the {stream} \
         device is not known to have stopped"
    )]
    HostStalled {
        /// Which stream's limit tripped ("rtde", "netft", "ur-ft", "robotiq").
        stream: &'static str,
        /// How long this process was runnable but not run within the stall, ms.
        unscheduled_ms: f64,
        /// How long the stream had been silent, ms.
        stalled_ms: f64,
        /// The configured limit, ms.
        limit_ms: f64,
    },
    /// The sensor or robot reported a fault (saturation, protective stop, safety mode…).
    #[error("{source_name} fault: {detail}")]
    Fault {
        /// "robot", "sim", or the sensor's kind ("netft", "ur-ft", "robotiq").
        source_name: &'static str,
        /// What was reported, in the device's terms; not the text of `cause`, which an error
        /// chain (`{:#}`) prints after it.
        detail: String,
        /// The error behind the report, when there is one (a decoding error on the sensor
        /// stream); `None` for a state the device reported itself (a safety mode).
        #[source]
        cause: Option<BoxError>,
    },
    /// A connection failed or closed.
    #[error("connection to {peer} lost")]
    Disconnected {
        /// Which peer.
        peer: String,
        /// Why: the client's error, with its own chain.
        #[source]
        source: BoxError,
    },
    /// The user interrupted the run (Ctrl-C).
    #[error("interrupted by the user")]
    Interrupted,
    /// The plant broke the [`Plant::period_s`] contract: the run loop found a period that is
    /// not finite and positive, or not the one the run started with.
    #[error(
        "the plant's control period {period_s} s is unusable (it must be finite, > 0 and \
         constant{})",
        first_period_s.map(|first| format!("; the run started at {first} s")).unwrap_or_default()
    )]
    InvalidPeriod {
        /// The period the plant returned, s.
        period_s: f64,
        /// The period at the start of the run, s, when it was valid and has since changed.
        first_period_s: Option<f64>,
    },
}

/// Something that moves the arm and reads the sensor, one control cycle at a time.
pub trait Plant {
    /// The control period, s: the plant time between two observations (0.001 for the
    /// simulator at 1 kHz, 0.002 for an e-Series at 500 Hz).
    ///
    /// The contract: finite, > 0, and the same value for the whole run. The admittance
    /// controller is discretised at this period when a run starts (zero-order hold, paper
    /// eq. 22), so a period that changes would run it at the wrong rate. The run loop reads it
    /// every cycle and stops the arm with [`PlantError::InvalidPeriod`] if the contract is
    /// broken. It is the nominal period, not a measured one: jitter in the plant's own clock
    /// shows in [`Observation::time_s`], not here.
    fn period_s(&self) -> f64;
    /// Waits for (or, in simulation, advances to) the next control cycle and returns its data.
    fn observe(&mut self) -> Result<Observation, PlantError>;
    /// Sends the `speedl` twist for this cycle: flange linear velocity (m/s) and angular
    /// velocity (rad/s), both in the base frame.
    fn command(&mut self, twist_cmd_in_base: &Twist) -> Result<(), PlantError>;
    /// Stops the arm (UR `stopl`); called on completion and on every fault.
    fn stop(&mut self) -> Result<(), PlantError>;
}
