//! The robot plant: setup, the control thread's RTDE halves, the wrist sensor, the hold
//! thread and the scheduling probe.
//!
//! The model: setup (dashboard checks, the sensor's stream, RTDE negotiation, the program
//! upload) runs on a tokio runtime inside the plant. The 500 Hz path then has no hop between
//! threads: the RTDE connection is handed to the control thread as blocking sockets
//! ([`peghole_ur_io::RtdeClient::into_blocking`]), so each state package wakes the thread that
//! answers it straight from the kernel. `observe()` reads the next package, drains any
//! backlog to the newest, pairs it with the sensor's newest reading (a [`WristSensor`]: an
//! ATI box or a Robotiq URCap stream read by a task on the runtime, or the e-Series sensor's
//! `ft_raw_wrench` from this very package) and checks both for staleness and faults; `command()` writes the `speedl` twist
//! into the input registers of peghole's control program ([`peghole_ur_io::script::control_program`])
//! at once, from the same thread.
//!
//! Safety layers, outermost first: the controller-side RTDE watchdog stops the program if no
//! input arrives for 1/`watchdog_min_hz` s (the PC or the link died); a hold thread commands
//! stop itself when the control thread has sent nothing for `hold_after_cycles` cycles (the
//! control thread is stuck, the process is alive); `observe()` turns stalls, sensor status
//! bits and safety modes into [`PlantError`]s, on which the task calls [`Plant::stop`]. A stall
//! that this process's own scheduling explains (see `host_stall`) is reported as a host stall,
//! not blamed on the device.
//!
//! Rates: the loop runs at the robot's rate and always uses the freshest reading; the F/T
//! stall limit scales with the sensor's period ([`ft_stall_limit_s`]).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_spatial::{Twist, Wrench, ur_pose_to_isometry};
use peghole_task::{Observation, Plant, PlantError};
use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
use peghole_ur_io::netft::CountsPerUnit;
use peghole_ur_io::rtde::{ControllerVersion, Recipe, RecipeError, Value};
use peghole_ur_io::script::{self, ControlMode, ControlProgramParams};
use peghole_ur_io::sensor::{RtdeFtSensor, SensorError, SensorInfo, StreamCounts, WristSensor};
use peghole_ur_io::{
    BlockingRtdeReader, BlockingRtdeWriter, ClientError, DashboardClient, NetFtClient, NetFtSensor,
    RobotiqSensor, RtdeClient, ScriptClient,
};

use crate::host_stall::{SchedulingMonitor, StallCause, classify_stall};

/// Where the Net F/T counts per unit come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CountsSource {
    /// The box's HTTP page `/netftapi2.xml` on this port (80 on a real box; pynetft's way).
    Http {
        /// TCP port.
        port: u16,
    },
    /// READCALINFO over the TCP command interface on this port (49151).
    Tcp {
        /// TCP port.
        port: u16,
    },
    /// Given values (no query).
    Fixed(CountsPerUnit),
}

/// Which wrist sensor the plant reads, and how to reach it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SensorConfig {
    /// An ATI Net F/T box: RDT over UDP, counts per unit from its HTTP page or READCALINFO.
    NetFt {
        /// The box's host name or address.
        host: String,
        /// RDT port (49152).
        rdt_port: u16,
        /// Counts-per-unit source.
        counts: CountsSource,
        /// The box's configured RDT output rate, Hz (not on the wire: set it to what the
        /// box's web page says; peghole's setup and the emulator use 500).
        rate_hz: f64,
    },
    /// The e-Series built-in sensor: RTDE output `ft_raw_wrench` (PolyScope 5.9+), read with
    /// the robot state at the RTDE rate.
    UrBuiltIn,
    /// A Robotiq FT 300 through its URCap on the UR controller.
    Robotiq {
        /// Host of the URCap's server (the UR controller).
        host: String,
        /// The stream port (63351).
        stream_port: u16,
        /// The command port (63350), for zeroing.
        command_port: u16,
    },
}

impl SensorConfig {
    /// An ATI Net F/T box at `host` on the standard ports, counts per unit over HTTP, 500 Hz.
    pub fn net_ft(host: impl Into<String>) -> Self {
        SensorConfig::NetFt {
            host: host.into(),
            rdt_port: 49152,
            counts: CountsSource::Http { port: 80 },
            rate_hz: 500.0,
        }
    }

    /// A Robotiq FT 300 URCap server at `host` on the standard ports (63351, 63350).
    pub fn robotiq(host: impl Into<String>) -> Self {
        SensorConfig::Robotiq {
            host: host.into(),
            stream_port: peghole_ur_io::robotiq::STREAM_PORT,
            command_port: peghole_ur_io::robotiq::COMMAND_PORT,
        }
    }

    /// The sensor in words, for messages ("the ATI Net F/T box at 192.168.1.1").
    pub fn describe(&self) -> String {
        match self {
            SensorConfig::NetFt { host, .. } => format!("the ATI Net F/T box at {host}"),
            SensorConfig::UrBuiltIn => "the e-Series built-in sensor (ft_raw_wrench)".into(),
            SensorConfig::Robotiq {
                host, stream_port, ..
            } => format!("the Robotiq FT 300 stream at {host}:{stream_port}"),
        }
    }
}

/// The F/T stall limit for a sensor of `nominal_rate_hz`, s: five periods, and never below
/// 10 ms (five periods at 500 Hz, the limit peghole has always used for the ATI box). 500 Hz and
/// faster: 10 ms; the FT 300's 100 Hz: 50 ms.
pub fn ft_stall_limit_s(nominal_rate_hz: f64) -> f64 {
    const PERIODS: f64 = 5.0;
    const FLOOR_S: f64 = 0.010;
    if nominal_rate_hz.is_finite() && nominal_rate_hz > 0.0 {
        (PERIODS / nominal_rate_hz).max(FLOOR_S)
    } else {
        FLOOR_S
    }
}

/// How to reach and supervise the robot and the sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    /// Controller host name or address.
    pub robot_host: String,
    /// The wrist sensor.
    pub sensor: SensorConfig,
    /// RTDE port (30004).
    pub rtde_port: u16,
    /// Script port for the control program (30002 secondary; 30003 works too).
    pub script_port: u16,
    /// Dashboard port (29999).
    pub dashboard_port: u16,
    /// RTDE output rate, Hz; `None` = the controller's maximum (500 e-Series, 125 CB3).
    pub rtde_frequency_hz: Option<f64>,
    /// An RTDE stall: no state package for this many control periods (5 = 10 ms at 500 Hz).
    pub rtde_stall_cycles: u32,
    /// An F/T stall: the newest reading older than this, s. `None`: derived from the sensor's
    /// nominal rate by [`ft_stall_limit_s`] (10 ms at 500 Hz, 50 ms at 100 Hz).
    pub ft_stall_s: Option<f64>,
    /// The hold thread commands stop when the control thread has not commanded for this many
    /// periods.
    pub hold_after_cycles: u32,
    /// `speedl` acceleration, m/s² (rad/s² rotational): above what the admittance law asks
    /// for in one cycle, so the arm tracks the command rather than its own ramp.
    pub accel_m_per_s2: f64,
    /// `stopl` deceleration, m/s².
    pub stop_accel_m_per_s2: f64,
    /// Parameters of the uploaded control program (speedl time, watchdog rate).
    pub program: ControlProgramParams,
    /// Limit for every connect and setup reply.
    pub connect_timeout: Duration,
    /// Refuse to start unless the dashboard reports remote control (e-Series).
    pub require_remote_control: bool,
    /// Run the control loop at Linux `SCHED_FIFO` priority (1–99): [`RobotPlant::connect`]
    /// gives it to the calling thread, the control thread, before it starts the plant's own
    /// threads, which inherit it (the sensor reader, the hold thread, the scheduling probe). A failed connect
    /// restores the thread's previous policy. `None` keeps the normal policy.
    pub rt_priority: Option<i32>,
}

impl RobotConfig {
    /// Defaults for a robot at `robot_host` with `sensor`, on the standard ports.
    pub fn new(robot_host: impl Into<String>, sensor: SensorConfig) -> Self {
        Self {
            robot_host: robot_host.into(),
            sensor,
            rtde_port: 30004,
            script_port: 30002,
            dashboard_port: 29999,
            rtde_frequency_hz: None,
            rtde_stall_cycles: 5,
            ft_stall_s: None,
            hold_after_cycles: 5,
            accel_m_per_s2: 1.0,
            stop_accel_m_per_s2: 1.0,
            program: ControlProgramParams::default(),
            connect_timeout: Duration::from_secs(2),
            require_remote_control: true,
            rt_priority: None,
        }
    }
}

/// Why the plant could not connect.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConnectError {
    /// A client call failed.
    #[error("{what}: {source}")]
    Client {
        /// The step.
        what: &'static str,
        /// The error.
        #[source]
        source: ClientError,
    },
    /// The robot is not ready to run a program.
    #[error("robot not ready: {0}")]
    NotReady(String),
    /// A setting is invalid.
    #[error("invalid robot configuration: {0}")]
    Invalid(String),
    /// The chosen sensor is not available on this setup (says why).
    #[error("sensor unavailable: {0}")]
    SensorUnavailable(String),
}

fn client(what: &'static str) -> impl FnOnce(ClientError) -> ConnectError {
    move |source| ConnectError::Client { what, source }
}

/// Output variables, in recipe order; [`FT_RAW_WRENCH`] follows them with the e-Series sensor.
const OUTPUTS: [&str; 8] = [
    "timestamp",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "safety_status_bits",
    "runtime_state",
    "output_int_register_24",
    "output_int_register_25",
];

/// The e-Series sensor's raw wrench (RTDE guide: uncompensated, PolyScope 5.9+).
const FT_RAW_WRENCH: &str = "ft_raw_wrench";

/// Input variables, in recipe order: mode, counter, xd (6), a.
fn input_names() -> Vec<String> {
    let mut v = vec![
        format!("input_int_register_{}", script::MODE_REGISTER),
        format!("input_int_register_{}", script::COUNTER_REGISTER),
    ];
    v.extend((0..6).map(|i| format!("input_double_register_{}", script::XD_REGISTER + i)));
    v.push(format!("input_double_register_{}", script::ACCEL_REGISTER));
    v
}

/// Why a state package could not be read.
#[derive(Debug, thiserror::Error)]
enum StateError {
    /// The payload does not match the recipe.
    #[error(transparent)]
    Decode(#[from] peghole_ur_io::DecodeError),
    /// A field decoded to another type than the recipe's.
    #[error("RTDE field {field} has the wrong type")]
    WrongType {
        /// The output variable.
        field: &'static str,
    },
}

/// One decoded RTDE state package.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RobotState {
    arrival: Instant,
    timestamp_s: f64,
    tcp_pose: [f64; 6],
    robot_mode: i32,
    safety_mode: i32,
    runtime_state: u32,
    /// `ft_raw_wrench`, when the recipe has it.
    ft_raw_wrench: Option<[f64; 6]>,
}

impl RobotState {
    fn decode(recipe: &Recipe, payload: &[u8], arrival: Instant) -> Result<Self, StateError> {
        let v = recipe.decode(payload)?;
        let bad = |field: &'static str| StateError::WrongType { field };
        Ok(Self {
            arrival,
            timestamp_s: v[0].as_f64().ok_or_else(|| bad("timestamp"))?,
            tcp_pose: v[1].as_vector6d().ok_or_else(|| bad("actual_TCP_pose"))?,
            robot_mode: v[2].as_i32().ok_or_else(|| bad("robot_mode"))?,
            safety_mode: v[3].as_i32().ok_or_else(|| bad("safety_mode"))?,
            runtime_state: v[5].as_u32().ok_or_else(|| bad("runtime_state"))?,
            ft_raw_wrench: match v.get(OUTPUTS.len()) {
                Some(w) => Some(w.as_vector6d().ok_or_else(|| bad(FT_RAW_WRENCH))?),
                None => None,
            },
        })
    }
}

/// The wrist sensor: one that rides in the RTDE packages, or one with a stream of its own.
enum Sensor {
    Rtde(RtdeFtSensor),
    Stream(Box<dyn WristSensor>),
}

impl Sensor {
    fn get(&mut self) -> &mut dyn WristSensor {
        match self {
            Sensor::Rtde(s) => s,
            Sensor::Stream(s) => s.as_mut(),
        }
    }

    fn get_ref(&self) -> &dyn WristSensor {
        match self {
            Sensor::Rtde(s) => s,
            Sensor::Stream(s) => s.as_ref(),
        }
    }
}

/// Loop-timing figures, for the benchmark and the log.
///
/// Two kinds of miss are kept apart. The control loop's own ([`LoopStats::missed_cycles`]):
/// a state package it never answered, or answered only after the next one was due. The
/// stream's ([`LoopStats::stream_gaps`]): controller cycles that never reached this side,
/// seen as jumps in the RTDE timestamp, which come from the controller, the link or (with
/// the emulator) the host that runs it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopStats {
    /// Per command: time from the RTDE package's arrival to the command's send.
    pub latency: LatencyHistogram,
    /// RTDE packages never answered because a newer one was already there.
    pub skipped_packages: u64,
    /// Commands sent more than one period after their package arrived.
    pub late_commands: u64,
    /// Controller cycles that never arrived: gaps in the RTDE timestamp beyond one period.
    pub stream_gaps: u64,
    /// Cycles observed.
    pub cycles: u64,
}

impl LoopStats {
    /// Cycles the control loop missed: packages skipped plus commands sent late.
    pub fn missed_cycles(&self) -> u64 {
        self.skipped_packages + self.late_commands
    }
}

/// Latencies in fixed memory (an HDR histogram, 3 significant digits, 1 ns to 1 min), so a
/// plant that runs for hours does not grow: about 200 KiB however many cycles it records.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyHistogram {
    ns: hdrhistogram::Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            ns: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3)
                .expect("invariant: constant bounds with low ≥ 1, high ≥ 2·low, 3 digits"),
        }
    }
}

impl LatencyHistogram {
    /// Records one latency (saturating at 1 min).
    pub fn record(&mut self, latency: Duration) {
        let ns = u64::try_from(latency.as_nanos()).unwrap_or(u64::MAX);
        self.ns.saturating_record(ns.max(1));
    }

    /// How many latencies were recorded.
    pub fn count(&self) -> u64 {
        self.ns.len()
    }

    /// The latency at quantile `q` (0–1), µs; NaN when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.ns.is_empty() {
            return f64::NAN;
        }
        self.ns.value_at_quantile(q) as f64 * 1e-3
    }

    /// The largest latency, µs; NaN when empty.
    pub fn max_us(&self) -> f64 {
        if self.ns.is_empty() {
            return f64::NAN;
        }
        self.ns.max() as f64 * 1e-3
    }
}

/// A UR arm and its wrist F/T sensor over the wire.
pub struct RobotPlant {
    config: RobotConfig,
    rt: tokio::runtime::Runtime,
    rtde: BlockingRtdeReader,
    writer: Arc<Mutex<BlockingRtdeWriter>>,
    output_recipe: Recipe,
    input_recipe: Recipe,
    hold: Option<JoinHandle<()>>,
    closing: Arc<AtomicBool>,
    sensor: Sensor,
    sensor_info: SensorInfo,
    ft_stall_s: f64,
    sched: SchedulingMonitor,
    script: ScriptClient,
    period_s: f64,
    counter: i32,
    last_arrival: Option<Instant>,
    /// The arrival of the newest package no command has answered yet.
    unanswered: Option<Instant>,
    last_timestamp_s: Option<f64>,
    last_command_ns: Arc<AtomicU64>,
    epoch: Instant,
    stopped: Arc<AtomicBool>,
    version: ControllerVersion,
    stats: LoopStats,
    /// `(robot_mode, safety_mode)` of the previous state package: a change is a `tracing`
    /// event (two integer compares a cycle; the event itself only on a change).
    modes: Option<(i32, i32)>,
}

impl std::fmt::Debug for RobotPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotPlant")
            .field("robot", &self.config.robot_host)
            .field("sensor", &self.sensor_info)
            .field("version", &self.version)
            .field("period_s", &self.period_s)
            .finish_non_exhaustive()
    }
}

fn inputs(
    recipe: &Recipe,
    mode: ControlMode,
    counter: i32,
    xd: [f64; 6],
    a: f64,
) -> peghole_ur_io::rtde::DataPackage {
    let mut values = vec![Value::Int32(mode.code()), Value::Int32(counter)];
    values.extend(xd.iter().map(|v| Value::Double(*v)));
    values.push(Value::Double(a));
    // The recipe is ours (input_names), so the values always fit it.
    recipe
        .encode(&values)
        .unwrap_or(peghole_ur_io::rtde::DataPackage {
            recipe_id: Some(recipe.id),
            payload: Vec::new(),
        })
}

impl RobotPlant {
    /// Connects to the dashboard, the sensor of `config.sensor` and RTDE, uploads the control
    /// program and waits until it runs. Refuses a robot that is not in remote control (if
    /// required), not in normal safety mode, or not running (robot mode); refuses `--ft ur`
    /// on a controller whose RTDE has no `ft_raw_wrench` ([`ConnectError::SensorUnavailable`]).
    pub fn connect(config: RobotConfig) -> Result<RobotPlant, ConnectError> {
        Self::connect_inner(config, None)
    }

    /// As [`connect`](Self::connect), with a sensor of the caller's own (any brand: see
    /// [`WristSensor`]); `config.sensor` is not used. The sensor must already be streaming:
    /// its first [`WristSensor::latest`] must give a reading.
    pub fn connect_with_sensor(
        config: RobotConfig,
        sensor: Box<dyn WristSensor>,
    ) -> Result<RobotPlant, ConnectError> {
        Self::connect_inner(config, Some(sensor))
    }

    fn connect_inner(
        config: RobotConfig,
        custom: Option<Box<dyn WristSensor>>,
    ) -> Result<RobotPlant, ConnectError> {
        if config.accel_m_per_s2.is_nan()
            || config.stop_accel_m_per_s2.is_nan()
            || config.accel_m_per_s2 <= 0.0
            || config.stop_accel_m_per_s2 <= 0.0
        {
            return Err(ConnectError::Invalid(
                "accelerations must be positive".into(),
            ));
        }
        if config
            .ft_stall_s
            .is_some_and(|s| s.is_nan() || s <= 0.0 || s.is_infinite())
            || config.rtde_stall_cycles == 0
        {
            return Err(ConnectError::Invalid(
                "stall limits must be positive".into(),
            ));
        }
        if let SensorConfig::NetFt { rate_hz, .. } = &config.sensor
            && !(rate_hz.is_finite() && *rate_hz > 0.0 && *rate_hz <= 7000.0)
        {
            return Err(ConnectError::Invalid(format!(
                "Net F/T RDT rate {rate_hz} Hz is outside 1..=7000 Hz"
            )));
        }
        let Some(p) = config.rt_priority else {
            return Self::connect_as_is(config, custom);
        };
        let previous =
            crate::set_current_thread_fifo(p).map_err(|e| ConnectError::Invalid(e.to_string()))?;
        let r = Self::connect_as_is(config, custom);
        if r.is_err() {
            // A failed connect leaves the caller's thread as it found it.
            let _ = previous.restore();
        }
        r
    }

    /// `connect` after validation and the scheduling policy.
    fn connect_as_is(
        config: RobotConfig,
        custom: Option<Box<dyn WristSensor>>,
    ) -> Result<RobotPlant, ConnectError> {
        // One worker: after setup it only runs the sensor's reader (if it has a stream).
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .thread_name("robot-io")
            .build()
            .map_err(|e| ConnectError::Invalid(format!("tokio runtime: {e}")))?;
        let t = config.connect_timeout;
        let c = config.clone();
        let setup = rt.block_on(async move {
            // 1. Dashboard: is the arm ready for a network program?
            let mut dash = DashboardClient::connect(&c.robot_host, c.dashboard_port, t)
                .await
                .map_err(client("dashboard"))?;
            if c.require_remote_control
                && !dash
                    .is_in_remote_control()
                    .await
                    .map_err(client("dashboard"))?
            {
                return Err(ConnectError::NotReady(
                    "the robot is not in remote control mode".into(),
                ));
            }
            let safety = dash
                .safety_mode()
                .await
                .map_err(client("dashboard safetymode"))?;
            if safety != SafetyMode::Normal {
                return Err(ConnectError::NotReady(format!(
                    "safety mode is {}",
                    safety.name()
                )));
            }
            let mode = dash
                .robot_mode()
                .await
                .map_err(client("dashboard robotmode"))?;
            if mode != RobotMode::Running {
                return Err(ConnectError::NotReady(format!(
                    "robot mode is {} (power on and release the brakes)",
                    mode.name()
                )));
            }
            // 2. The sensor's own stream, if it has one (the e-Series sensor rides in RTDE).
            let stream_sensor: Option<Box<dyn WristSensor>> = match (custom, &c.sensor) {
                (Some(sensor), _) => Some(sensor),
                (
                    None,
                    SensorConfig::NetFt {
                        host,
                        rdt_port,
                        counts,
                        rate_hz,
                    },
                ) => {
                    let counts = match counts {
                        CountsSource::Http { port } => {
                            peghole_ur_io::fetch_counts_http(host, *port, t)
                                .await
                                .map_err(client("Net F/T configuration"))?
                        }
                        CountsSource::Tcp { port } => {
                            peghole_ur_io::fetch_counts_tcp(host, *port, t)
                                .await
                                .map_err(client("Net F/T READCALINFO"))?
                        }
                        CountsSource::Fixed(cpu) => cpu.clone(),
                    };
                    let ft = NetFtClient::connect(host, *rdt_port, counts)
                        .await
                        .map_err(client("Net F/T"))?;
                    Some(Box::new(
                        NetFtSensor::start(ft, *rate_hz, t)
                            .await
                            .map_err(client("Net F/T first record"))?,
                    ))
                }
                (
                    None,
                    SensorConfig::Robotiq {
                        host,
                        stream_port,
                        command_port,
                    },
                ) => Some(Box::new(
                    RobotiqSensor::start(host, *stream_port, *command_port, t)
                        .await
                        .map_err(client("Robotiq FT 300 stream"))?,
                )),
                (None, SensorConfig::UrBuiltIn) => None,
            };
            // 3. RTDE.
            let mut rtde = RtdeClient::connect(&c.robot_host, c.rtde_port, t)
                .await
                .map_err(client("RTDE"))?;
            rtde.negotiate_v2().await.map_err(client("RTDE"))?;
            let version = rtde.controller_version().await.map_err(client("RTDE"))?;
            let frequency = c
                .rtde_frequency_hz
                .unwrap_or(version.max_output_hz())
                .min(version.max_output_hz());
            let rtde_sensor = stream_sensor.is_none();
            let mut outputs: Vec<&str> = OUTPUTS.to_vec();
            if rtde_sensor {
                outputs.push(FT_RAW_WRENCH);
            }
            let output = match rtde.setup_outputs(frequency, &outputs).await {
                Ok(r) => r,
                Err(ClientError::Recipe {
                    source: RecipeError::NotFound { variable },
                    ..
                }) if rtde_sensor && variable == FT_RAW_WRENCH => {
                    return Err(ConnectError::SensorUnavailable(format!(
                        "--ft ur needs RTDE output ft_raw_wrench (PolyScope 5.9 or later), and \
                         the controller at {} (version {}.{}.{}) answered NOT_FOUND for it; \
                         actual_TCP_force is no substitute: the controller has already \
                         subtracted its payload model from it, so it is not the raw reading the \
                         calibration fits. Update the controller, or use --ft HOST (ATI) or \
                         --ft robotiq",
                        c.robot_host, version.major, version.minor, version.bugfix
                    )));
                }
                Err(e) => return Err(client("RTDE outputs")(e)),
            };
            let names = input_names();
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            let input = rtde
                .setup_inputs(&refs)
                .await
                .map_err(client("RTDE inputs"))?;
            rtde.send_data(inputs(
                &input,
                ControlMode::Stop,
                0,
                [0.0; 6],
                c.stop_accel_m_per_s2,
            ))
            .await
            .map_err(client("RTDE"))?;
            rtde.start().await.map_err(client("RTDE start"))?;
            // 4. Upload the control program and wait until it runs, feeding its watchdog.
            let mut script = ScriptClient::connect(&c.robot_host, c.script_port, t)
                .await
                .map_err(client("script port"))?;
            script
                .send(&script::control_program(&c.program))
                .await
                .map_err(client("script upload"))?;
            let deadline = tokio::time::Instant::now() + t;
            let mut sensor = match stream_sensor {
                Some(s) => Sensor::Stream(s),
                None => Sensor::Rtde(RtdeFtSensor::new(
                    format!("{}:{}", c.robot_host, c.rtde_port),
                    frequency,
                )),
            };
            loop {
                let d = rtde.recv_data().await.map_err(client("RTDE stream"))?;
                let s = RobotState::decode(&output, &d.payload, Instant::now())
                    .map_err(|e| ConnectError::NotReady(format!("RTDE state: {e}")))?;
                if let (Sensor::Rtde(sensor), Some(w)) = (&mut sensor, s.ft_raw_wrench) {
                    sensor.push(w, s.arrival);
                }
                if s.runtime_state == peghole_ur_io::rtde::runtime_state::PLAYING {
                    break;
                }
                if tokio::time::Instant::now() > deadline {
                    return Err(ConnectError::NotReady(format!(
                        "control program not running {:.1} s after upload (runtime_state {})",
                        t.as_secs_f64(),
                        s.runtime_state
                    )));
                }
                rtde.send_data(inputs(
                    &input,
                    ControlMode::Stop,
                    0,
                    [0.0; 6],
                    c.stop_accel_m_per_s2,
                ))
                .await
                .map_err(client("RTDE"))?;
            }
            let (reader, writer) = rtde.into_blocking().map_err(client("RTDE"))?;
            // The first reading, or why there is none (a NaN ft_raw_wrench, a dead stream).
            sensor
                .get()
                .latest()
                .map_err(|e| ConnectError::SensorUnavailable(format!("first reading: {e}")))?;
            Ok((
                reader, writer, output, input, version, sensor, script, frequency,
            ))
        });
        let (reader, writer, output, input, version, sensor, script, frequency) = setup?;
        let sensor_info = sensor.get_ref().info();
        let ft_stall_s = config
            .ft_stall_s
            .unwrap_or_else(|| ft_stall_limit_s(sensor_info.nominal_rate_hz));
        tracing::info!(
            sensor = sensor_info.kind,
            peer = %sensor_info.peer,
            rate_hz = sensor_info.nominal_rate_hz,
            stall_limit_ms = ft_stall_s * 1e3,
            frame = sensor_info.frame,
            "wrist sensor"
        );
        let period_s = 1.0 / frequency;
        let writer = Arc::new(Mutex::new(writer));
        let epoch = Instant::now();
        let last_command_ns = Arc::new(AtomicU64::new(0));
        let stopped = Arc::new(AtomicBool::new(false));
        let closing = Arc::new(AtomicBool::new(false));

        // Hold thread: command stop when the control thread has been silent too long. It
        // sleeps until the silence would reach the limit, so a healthy loop wakes it once per
        // hold time; once holding, it feeds the controller's watchdog every period.
        let hold = {
            let writer = writer.clone();
            let last_command_ns = last_command_ns.clone();
            let closing = closing.clone();
            let hold_ns = (config.hold_after_cycles.max(1) as f64 * period_s * 1e9) as u64;
            let period = Duration::from_secs_f64(period_s);
            let stop = inputs(
                &input,
                ControlMode::Stop,
                0,
                [0.0; 6],
                config.stop_accel_m_per_s2,
            );
            std::thread::Builder::new()
                .name("rtde-hold".into())
                .spawn(move || {
                    while !closing.load(Ordering::Relaxed) {
                        let now_ns = (Instant::now() - epoch).as_nanos() as u64;
                        let silent_ns =
                            now_ns.saturating_sub(last_command_ns.load(Ordering::Relaxed));
                        if silent_ns > hold_ns {
                            let _ = writer
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .send_data(&stop);
                            std::thread::park_timeout(period);
                        } else {
                            // Drop unparks it, so closing does not wait out a long hold.
                            std::thread::park_timeout(
                                Duration::from_nanos(hold_ns - silent_ns).max(period),
                            );
                        }
                    }
                })
                .map_err(|e| ConnectError::Invalid(format!("hold thread: {e}")))?
        };
        // The scheduling probe: one wake-up per control period.
        let sched = SchedulingMonitor::start(Duration::from_secs_f64(period_s))
            .map_err(|e| ConnectError::Invalid(format!("scheduling probe thread: {e}")))?;
        last_command_ns.store(
            (Instant::now() - epoch).as_nanos() as u64,
            Ordering::Relaxed,
        );
        Ok(RobotPlant {
            config,
            rt,
            rtde: reader,
            writer,
            output_recipe: output,
            input_recipe: input,
            hold: Some(hold),
            closing,
            sensor,
            sensor_info,
            ft_stall_s,
            sched,
            script,
            period_s,
            counter: 0,
            last_arrival: None,
            unanswered: None,
            last_timestamp_s: None,
            last_command_ns,
            epoch,
            stopped,
            version,
            stats: LoopStats::default(),
            modes: None,
        })
    }

    /// The controller version.
    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// Loop-timing figures so far.
    pub fn loop_stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The sensor's loss and corruption counts so far.
    pub fn sensor_counts(&self) -> StreamCounts {
        self.sensor.get_ref().counts()
    }

    /// The sensor: kind, peer, frame, nominal rate.
    pub fn sensor_info(&self) -> &SensorInfo {
        &self.sensor_info
    }

    /// The F/T stall limit in force, s (`RobotConfig::ft_stall_s`, or derived from the
    /// sensor's rate by [`ft_stall_limit_s`]).
    pub fn ft_stall_limit_s(&self) -> f64 {
        self.ft_stall_s
    }

    /// How late the plant's scheduling probe woke, per wake-up: this process's own
    /// scheduling latency on this host.
    pub fn scheduling_lateness(&self) -> LatencyHistogram {
        self.sched.lateness()
    }

    /// A tripped stall of `stream`, silent over `[from, to]` against `limit`: a host stall if
    /// this process's own unscheduled time explains it (see `host_stall`), else the stream's.
    fn stall(
        &self,
        stream: &'static str,
        from: Instant,
        to: Instant,
        limit: Duration,
        own_overshoot: Duration,
    ) -> PlantError {
        let stalled = to.saturating_duration_since(from);
        let unscheduled = self.sched.unscheduled_within(from, to).max(own_overshoot);
        match classify_stall(stalled, limit, unscheduled) {
            StallCause::Host { unscheduled } => PlantError::HostStalled {
                stream,
                unscheduled_ms: unscheduled.as_secs_f64() * 1e3,
                stalled_ms: stalled.as_secs_f64() * 1e3,
                limit_ms: limit.as_secs_f64() * 1e3,
            },
            StallCause::Device => PlantError::Stalled {
                stream,
                stalled_ms: stalled.as_secs_f64() * 1e3,
                limit_ms: limit.as_secs_f64() * 1e3,
            },
        }
    }

    fn send(&mut self, mode: ControlMode, xd: [f64; 6], a: f64) -> Result<(), PlantError> {
        self.counter = self.counter.wrapping_add(1);
        let data = inputs(&self.input_recipe, mode, self.counter, xd, a);
        let r = self
            .writer
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .send_data(&data);
        let now = Instant::now();
        self.last_command_ns
            .store((now - self.epoch).as_nanos() as u64, Ordering::Relaxed);
        if let Some(arrival) = self.unanswered.take() {
            // Only the first command after a package answers it (stop() may follow).
            let latency = now - arrival;
            self.stats.latency.record(latency);
            if latency.as_secs_f64() > self.period_s {
                self.stats.late_commands += 1;
            }
        }
        r.map_err(|e| PlantError::Disconnected {
            peer: self.config.robot_host.clone(),
            source: Box::new(e),
        })
    }

    /// The next state package (text messages are logged and skipped).
    fn next_state(&mut self, timeout: Duration) -> Result<RobotState, ClientError> {
        loop {
            let (reply, arrival) = self.rtde.recv(timeout)?;
            match reply {
                peghole_ur_io::rtde::Reply::Data(d) => {
                    let peer = || self.config.robot_host.clone();
                    return RobotState::decode(&self.output_recipe, &d.payload, arrival).map_err(
                        |e| match e {
                            StateError::Decode(source) => ClientError::Decode {
                                peer: peer(),
                                source,
                            },
                            e @ StateError::WrongType { .. } => ClientError::Protocol {
                                peer: peer(),
                                detail: e.to_string(),
                            },
                        },
                    );
                }
                peghole_ur_io::rtde::Reply::Text(t) => {
                    tracing::info!(peer = %self.config.robot_host, message = %t.message, "RTDE text message");
                }
                other => {
                    return Err(ClientError::Protocol {
                        peer: self.config.robot_host.clone(),
                        detail: format!("unexpected RTDE package while streaming: {other:?}"),
                    });
                }
            }
        }
    }

    /// Reports a change of the robot or safety mode (and the modes of the first package) as a
    /// `tracing` event: a warning when the safety mode leaves normal (a protective or emergency
    /// stop, a violation: the loop then faults on this very package), information otherwise.
    fn note_mode_change(&mut self, state: &RobotState) {
        let now = (state.robot_mode, state.safety_mode);
        let before = self.modes.replace(now);
        if before == Some(now) {
            return;
        }
        let robot = |code: i32| RobotMode::from_code(code).map_or("unknown", |m| m.name());
        let safety = |code: i32| SafetyMode::from_code(code).map_or("unknown", |m| m.name());
        let peer = &self.config.robot_host;
        let Some(before) = before else {
            tracing::info!(
                %peer,
                robot_mode = %robot(now.0),
                safety_mode = %safety(now.1),
                "robot state at the start of the loop"
            );
            return;
        };
        if before.1 != now.1 {
            if now.1 == SafetyMode::Normal.code() {
                tracing::info!(%peer, from = %safety(before.1), to = %safety(now.1), code = now.1, "safety mode changed");
            } else {
                tracing::warn!(%peer, from = %safety(before.1), to = %safety(now.1), code = now.1, "safety mode changed");
            }
        }
        if before.0 != now.0 {
            tracing::info!(%peer, from = %robot(before.0), to = %robot(now.0), code = now.0, "robot mode changed");
        }
    }

    fn disconnected(&self, e: ClientError) -> PlantError {
        PlantError::Disconnected {
            peer: self.config.robot_host.clone(),
            source: Box::new(e),
        }
    }
}

impl Plant for RobotPlant {
    fn period_s(&self) -> f64 {
        self.period_s
    }

    fn observe(&mut self) -> Result<Observation, PlantError> {
        let limit =
            Duration::from_secs_f64(self.period_s * f64::from(self.config.rtde_stall_cycles));
        let waited_from = self.last_arrival.unwrap_or_else(Instant::now);
        let remaining = limit.saturating_sub(waited_from.elapsed());
        let asked_at = Instant::now();
        let mut state = match self.next_state(remaining) {
            Ok(s) => s,
            Err(ClientError::Timeout { .. }) => {
                // How much later than asked the read gave up: time this thread was not run.
                let now = Instant::now();
                let overshoot = (now - asked_at).saturating_sub(remaining);
                return Err(self.stall("rtde", waited_from, now, limit, overshoot));
            }
            Err(e) => return Err(self.disconnected(e)),
        };
        // Newest sample wins: a late observe() must not act on stale state.
        while self.rtde.has_buffered_frame() {
            match self.next_state(Duration::ZERO) {
                Ok(s) => {
                    self.stats.skipped_packages += 1;
                    state = s;
                }
                Err(e) => return Err(self.disconnected(e)),
            }
        }
        if let Some(t0) = self.last_timestamp_s {
            let gap = ((state.timestamp_s - t0) / self.period_s).round() as i64;
            if gap > 1 {
                self.stats.stream_gaps += (gap - 1) as u64;
            }
        }
        self.stats.cycles += 1;
        self.last_timestamp_s = Some(state.timestamp_s);
        self.last_arrival = Some(state.arrival);
        self.unanswered = Some(state.arrival);

        self.note_mode_change(&state);
        if state.safety_mode != SafetyMode::Normal.code() {
            let name = SafetyMode::from_code(state.safety_mode).map_or("unknown", |m| m.name());
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!("safety mode {name} ({})", state.safety_mode),
                cause: None,
            });
        }
        if state.robot_mode != RobotMode::Running.code() {
            let name = RobotMode::from_code(state.robot_mode).map_or("unknown", |m| m.name());
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!("robot mode {name}"),
                cause: None,
            });
        }
        if !self.stopped.load(Ordering::Relaxed)
            && state.runtime_state != peghole_ur_io::rtde::runtime_state::PLAYING
        {
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!(
                    "control program no longer running (runtime_state {}; watchdog or stop)",
                    state.runtime_state
                ),
                cause: None,
            });
        }
        if let (Sensor::Rtde(sensor), Some(w)) = (&mut self.sensor, state.ft_raw_wrench) {
            sensor.push(w, state.arrival);
        }
        let kind = self.sensor_info.kind;
        let reading = match self.sensor.get().latest() {
            Ok(r) => r,
            Err(e @ SensorError::NoReading { .. }) => {
                return Err(PlantError::Fault {
                    source_name: kind,
                    detail: e.to_string(),
                    cause: None,
                });
            }
            Err(e) => {
                return Err(PlantError::Fault {
                    source_name: kind,
                    detail: e.to_string(),
                    cause: Some(Box::new(e)),
                });
            }
        };
        let age = state.arrival.saturating_duration_since(reading.received);
        let limit = Duration::from_secs_f64(self.ft_stall_s);
        if age > limit {
            return Err(self.stall(kind, reading.received, state.arrival, limit, Duration::ZERO));
        }
        Ok(Observation {
            time_s: state.timestamp_s,
            base_from_flange: ur_pose_to_isometry(&state.tcp_pose),
            wrench_raw_in_sensor: Wrench::from_array(reading.wrench_in_sensor),
            wrench_age_s: age.as_secs_f64(),
        })
    }

    fn command(&mut self, twist_cmd_in_base: &Twist) -> Result<(), PlantError> {
        if self.stopped.load(Ordering::Relaxed) {
            return self.send(ControlMode::Stop, [0.0; 6], self.config.stop_accel_m_per_s2);
        }
        if !twist_cmd_in_base.is_finite() {
            let _ = self.stop();
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: "non-finite twist command refused".into(),
                cause: None,
            });
        }
        self.send(
            ControlMode::Speedl,
            twist_cmd_in_base.to_array(),
            self.config.accel_m_per_s2,
        )
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.stopped.store(true, Ordering::Relaxed);
        let a = self.config.stop_accel_m_per_s2;
        let via_rtde = self.send(ControlMode::Stop, [0.0; 6], a);
        // Also a one-line stopl on the script port: it works when RTDE is the broken link,
        // and replaces (ends) the control program.
        let line = script::stopl_line(a);
        let script = &mut self.script;
        let via_script = self.rt.block_on(script.send(&line));
        match (via_rtde, via_script) {
            (Ok(()), _) | (_, Ok(())) => Ok(()),
            (Err(e), Err(_)) => Err(e),
        }
    }
}

impl Drop for RobotPlant {
    fn drop(&mut self) {
        if !self.stopped.load(Ordering::Relaxed) {
            let _ = self.stop();
        }
        self.closing.store(true, Ordering::Relaxed);
        if let Some(h) = self.hold.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_histogram_quantiles_are_within_its_precision_and_it_saturates() {
        let mut h = LatencyHistogram::default();
        assert!(h.quantile_us(0.5).is_nan() && h.max_us().is_nan(), "empty");
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        assert_eq!(h.count(), 1000);
        // Three significant digits: within 0.1 %.
        assert!(
            (h.quantile_us(0.5) - 500.0).abs() <= 0.5,
            "{}",
            h.quantile_us(0.5)
        );
        assert!(
            (h.quantile_us(0.99) - 990.0).abs() <= 1.0,
            "{}",
            h.quantile_us(0.99)
        );
        assert!((h.max_us() - 1000.0).abs() <= 1.0, "{}", h.max_us());
        // A stall beyond the range is counted at the top, not lost or a panic.
        h.record(Duration::from_secs(3600));
        assert_eq!(h.count(), 1001);
        assert!(h.max_us() >= 59.9e6, "{}", h.max_us());
    }
}
