//! A real UR arm with a wrist force/torque sensor behind `peghole-task`'s [`Plant`] seam.
//!
//! The model: [`RobotPlant::connect`] does the setup on a tokio runtime of its own — dashboard
//! checks (robot mode, safety mode), the sensor ([`SensorConfig`]: an ATI Net F/T box, the
//! e-Series built-in sensor's `ft_raw_wrench`, a Robotiq FT 300 URCap stream, or any
//! [`WristSensor`] through [`RobotPlant::connect_with_sensor`]), RTDE v2
//! negotiation and recipes, the upload of peghole's control program — and then hands the RTDE
//! connection to the calling thread as blocking sockets. From there the control loop runs on
//! that thread at the controller's rate (500 Hz e-Series, 125 Hz CB3): [`Plant::observe`]
//! blocks for the next state package and pairs it with the sensor's newest reading; [`Plant::command`]
//! writes the `speedl` twist into the program's input registers. Stalls, sensor status bits,
//! safety modes and dropped connections become [`PlantError`]s, and the task stops the arm.
//! Below that, a hold thread sends stop when the control thread is stuck, and the controller's
//! own RTDE watchdog stops the program when the PC goes silent.
//!
//! [`set_current_thread_fifo`] gives the control thread `SCHED_FIFO` (`RobotConfig::rt_priority`
//! does it for you at connect time).
//!
//! ```
//! use peghole_emulator::{Emulator, EmulatorConfig, KinematicArm, Ports};
//! // The Plant seam's types come re-exported: no direct dependency on peghole-task needed.
//! use peghole_robot::{CountsSource, Plant, RobotConfig, RobotPlant, SensorConfig, Twist};
//!
//! // A real cell is `RobotConfig::new("192.168.1.10", SensorConfig::net_ft("192.168.1.1"))`
//! // with the standard ports; here the emulator stands in for both on loopback.
//! let config = EmulatorConfig { ports: Ports::ephemeral(), ..EmulatorConfig::default() };
//! let arm = KinematicArm::new(0.002, KinematicArm::default_pose()); // 1 kg tool, pointing down
//! let emulator = Emulator::start(config, Box::new(arm))?;
//! let a = emulator.addresses();
//! let host = a.rtde.ip().to_string();
//! let mut sensor = SensorConfig::net_ft(host.clone());
//! if let SensorConfig::NetFt { rdt_port, counts, .. } = &mut sensor {
//!     *rdt_port = a.netft_rdt.port();
//!     *counts = CountsSource::Tcp { port: a.netft_tcp.port() };
//! }
//! let mut robot = RobotConfig::new(host, sensor);
//! robot.rtde_port = a.rtde.port();
//! robot.script_port = a.secondary.port();
//! robot.dashboard_port = a.dashboard.port();
//! // A doctest shares the machine with other tests: allow for scheduling stalls.
//! robot.rtde_stall_cycles = 250;
//! robot.ft_stall_s = Some(0.5);
//! robot.program.watchdog_min_hz = 2.0;
//!
//! let mut plant = RobotPlant::connect(robot)?;
//! assert_eq!(plant.period_s(), 0.002);
//! let obs = plant.observe()?;
//! // The tool hangs down the sensor's z axis: about 9.8 N of weight along +z.
//! assert!((obs.wrench_raw_in_sensor.force.z - 9.806_65).abs() < 0.1);
//! plant.command(&Twist::zero())?;
//! plant.stop()?;
//! # drop(plant);
//! # emulator.shutdown();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod host_stall;
mod plant;
mod realtime;

pub use host_stall::{StallCause, classify_stall};
pub use plant::{
    ConnectError, CountsSource, LatencyHistogram, LoopStats, MAX_PAYLOAD_COG_M, MAX_PAYLOAD_KG,
    Payload, RobotConfig, RobotPlant, SensorConfig, ft_stall_limit_s,
};
pub use realtime::{PreviousScheduling, RealtimeError, set_current_thread_fifo};

// The other crates' types in this crate's public signatures, so an embedder can name them
// without depending on those crates: the Plant seam and what crosses it,
pub use peghole_spatial::{Twist, Wrench};
pub use peghole_task::{BoxError, Observation, Plant, PlantError};
// the sensor seam,
pub use peghole_ur_io::sensor::{FtReading, SensorError, SensorInfo, StreamCounts, WristSensor};
// and the controller's side: settings, the version, the modes and errors connect reports.
pub use peghole_ur_io::ClientError;
pub use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
pub use peghole_ur_io::netft::CountsPerUnit;
pub use peghole_ur_io::rtde::ControllerVersion;
pub use peghole_ur_io::script::{ControlProgramParams, PayloadCommand};
