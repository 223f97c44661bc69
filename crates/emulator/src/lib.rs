//! A UR controller and an ATI Net F/T box on loopback, speaking the real wire protocols, with
//! the arm and sensor simulated: what `peghole emulate` serves, and what a test of a robot
//! client (peghole's own `peghole-robot`, ur_rtde, urx, a ROS
//! driver) connects to.
//!
//! The model: one [`Controller`] (registers, program, safety state) owns an [`ArmPhysics`]
//! backend (`SimArm` for the rapier cell, feature `sim`; [`KinematicArm`] for wire tests). A ticker thread
//! runs one controller cycle per period (2 ms e-Series, 8 ms CB3) in real time and publishes a
//! [`Snapshot`]; each RTDE connection sends its recipe from the newest snapshot (never a
//! backlog, docs/protocols.md §1.7 rule 10). Scripts on 30001–30003, dashboard lines on 29999 and
//! RTDE inputs go into the same controller. It runs three kinds of program: peghole's control
//! program, one-line `speedl`/`stopl`, and ur_rtde's `rtde_control` script. The last is run by
//! its register handshake (speedL, speedStop, blocking moveL, stopL, setWatchdog, stopScript);
//! any other of its commands ends the program with a logged reason. Other programs are
//! accepted and not interpreted. The primary and secondary ports push the 10 Hz robot state
//! urx reads. The Net F/T side streams 36-byte RDT records from the latest simulated wrench,
//! replying from the socket bound to 49152 (§6.3), and serves `/netftapi2.xml` and READCALINFO.
//! The wrist sensor is chosen by [`SensorKind`]: the Net F/T box (always served), the UR
//! e-Series built-in sensor in RTDE `ft_raw_wrench` (gated by the controller version: 5.9+),
//! or a Robotiq FT 300's URCap ports (63351 stream, 63350 commands).
//!
//! A ticker that wakes late (a busy host) sends the periods it owes, stamped with their due
//! times, up to [`MAX_CATCH_UP_S`]; see [`Emulator::lag`].
//!
//! Faults for tests ([`FaultPlan`], or at run time through [`FaultSwitches`]): drop, delay or
//! corrupt F/T datagrams; stall the F/T or RTDE stream; set the saturation bit; close RTDE
//! connections; raise a protective stop. Scheduled faults count time from the start of
//! peghole's control program (the "run").
//!
//! ```
//! use std::io::{BufRead, BufReader, Write};
//! use std::net::TcpStream;
//!
//! use peghole_emulator::{Emulator, EmulatorConfig, KinematicArm, Ports};
//!
//! // The standard ports are 30004, 29999, …; ephemeral ones let tests run side by side.
//! let config = EmulatorConfig { ports: Ports::ephemeral(), ..EmulatorConfig::default() };
//! let arm = KinematicArm::new(0.002, KinematicArm::default_pose());
//! let emulator = Emulator::start(config, Box::new(arm))?;
//!
//! // Any dashboard client works: a greeting line, then one reply line per command.
//! let mut dashboard = TcpStream::connect(emulator.addresses().dashboard)?;
//! let mut lines = BufReader::new(dashboard.try_clone()?);
//! let mut greeting = String::new();
//! lines.read_line(&mut greeting)?;
//! assert!(greeting.starts_with("Connected: Universal Robots Dashboard Server"));
//! dashboard.write_all(b"robotmode\n")?;
//! let mut mode = String::new();
//! lines.read_line(&mut mode)?;
//! assert_eq!(mode.trim(), "Robotmode: RUNNING");
//! emulator.shutdown();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod controller;
mod error;
mod faults;
mod netft_server;
mod pacing;
mod physics;
mod robotiq;
mod rtde_server;
mod server;
#[cfg(feature = "sim")]
mod sim_arm;
mod tcp_servers;
mod ticker;
mod ur_rtde_control;

pub use config::{EmulatorConfig, NetFtSettings, Personality, Ports, SensorKind};
pub use controller::{BOOT_TIMESTAMP_S, Controller, Snapshot};
pub use error::EmulatorError;
pub use faults::{
    FaultPlan, FaultSwitches, MAX_FAULT_TIME_S, MAX_FT_DELAY_S, RTDE_STALL_EVERY_RANGE_S,
    RTDE_STALL_RANGE_S,
};
pub use pacing::{LAG_REPORT_INTERVAL, LAG_WARN_LATE, LagReport, LagStats, MAX_CATCH_UP_S};
pub use peghole_ur_io::rtde::runtime_state;
pub use physics::{ArmPhysics, ArmState, KinematicArm, MotionCommand};
pub use robotiq::{ROBOTIQ_RATE_HZ, ROBOTIQ_ZERO_COMMAND};
pub use server::{BoundAddresses, Emulator};
#[cfg(feature = "sim")]
pub use sim_arm::SimArm;
pub use tcp_servers::MAX_SCRIPT_LEN;
pub use ticker::Ticker;
