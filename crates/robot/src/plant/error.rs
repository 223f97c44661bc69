//! Why [`RobotPlant::connect`](super::RobotPlant::connect) refused or failed: a client call
//! that failed (with the client's error as the source), a robot that is not ready to run a
//! network program (remote control, safety mode, robot mode, the uploaded program), a sensor
//! that is not there, or a configuration or host that cannot run the plant.
//!
//! Each message says what was wrong and leaves its cause to the source chain (anyhow's `{:#}`
//! prints each once).

use peghole_ur_io::ClientError;
use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
use peghole_ur_io::sensor::SensorError;

use crate::RealtimeError;

/// Why the plant could not connect.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConnectError {
    /// A client call failed.
    #[error("{what}")]
    Client {
        /// The step ("dashboard", "RTDE outputs", "Net F/T READCALINFO").
        what: &'static str,
        /// The client's error, with its chain.
        #[source]
        source: ClientError,
    },
    /// The dashboard reports that the robot is not in remote control, and
    /// [`RobotConfig::require_remote_control`](super::RobotConfig::require_remote_control)
    /// asks for it (an e-Series in local control ignores programs sent over the network).
    #[error("robot not ready: the robot is not in remote control mode")]
    NotInRemoteControl {
        /// The controller's host.
        robot_host: String,
    },
    /// The dashboard reports a safety mode other than normal (a protective or emergency stop,
    /// reduced mode, a violation): the arm may not move.
    #[error("robot not ready: safety mode is {}", mode.name())]
    SafetyModeForbidsMotion {
        /// The controller's host.
        robot_host: String,
        /// The safety mode it reported.
        mode: SafetyMode,
    },
    /// The dashboard reports a robot mode other than running (powered off, idle with the
    /// brakes on, booting).
    #[error("robot not ready: robot mode is {} (power on and release the brakes)", mode.name())]
    RobotNotRunning {
        /// The controller's host.
        robot_host: String,
        /// The robot mode it reported.
        mode: RobotMode,
    },
    /// The uploaded control program did not start within the connect timeout.
    #[error(
        "robot not ready: control program not running {waited_s:.1} s after upload \
         (runtime_state {runtime_state})"
    )]
    ProgramNotRunning {
        /// How long connect waited for it, s (`RobotConfig::connect_timeout`).
        waited_s: f64,
        /// The RTDE `runtime_state` of the last package (2 = playing).
        runtime_state: u32,
    },
    /// The chosen sensor is not available on this setup.
    #[error("sensor unavailable: {reason}")]
    SensorUnavailable {
        /// The sensor's kind ("netft", "ur-ft", "robotiq", or a custom sensor's).
        sensor: &'static str,
        /// Why, and what to do about it.
        reason: String,
        /// The sensor's error, when one says why (its first reading failed).
        #[source]
        cause: Option<SensorError>,
    },
    /// A setting is invalid.
    #[error("invalid robot configuration: {detail}")]
    InvalidConfig {
        /// Which setting, and what is wrong with its value.
        detail: String,
    },
    /// `RobotConfig::rt_priority` could not be given to the calling thread.
    #[error("real-time priority for the control thread")]
    Realtime {
        /// The scheduler's refusal.
        #[source]
        source: RealtimeError,
    },
    /// The host could not start one of the plant's threads or its runtime.
    #[error("starting the plant's {what}")]
    Spawn {
        /// Which ("tokio runtime", "hold thread", "scheduling probe thread").
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// Maps a client error of step `what` to [`ConnectError::Client`].
pub(super) fn client(what: &'static str) -> impl FnOnce(ClientError) -> ConnectError {
    move |source| ConnectError::Client { what, source }
}
