//! How to reach and supervise the robot and its wrist sensor: [`RobotConfig`] and
//! [`SensorConfig`], plain data the caller fills in; [`RobotPlant::connect`](super::RobotPlant::connect)
//! checks them before it opens a socket.
//!
//! Defaults are the controller's standard ports (docs/protocols.md) and limits that suit a
//! 500 Hz e-Series; the F/T stall limit follows the sensor's own rate ([`ft_stall_limit_s`]).

use std::time::Duration;

use peghole_ur_io::netft::CountsPerUnit;
use peghole_ur_io::script::ControlProgramParams;

use super::ConnectError;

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

/// The heaviest payload a robot run may declare, kg: the largest rated payload of a UR arm
/// (UR30, 30 kg; Universal Robots technical specifications). Above it the number is a mistake.
pub const MAX_PAYLOAD_KG: f64 = 30.0;

/// The farthest centre of gravity from the flange a robot run may declare, m.
pub const MAX_PAYLOAD_COG_M: f64 = 1.0;

/// The tool as the controller is told it (URScript `set_target_payload` / `set_payload`): the
/// controller's dynamics model and collision detection assume it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Mass, kg: in (0, [`MAX_PAYLOAD_KG`]].
    pub mass_kg: f64,
    /// Centre of gravity in the tool flange frame {W}, m: within [`MAX_PAYLOAD_COG_M`].
    pub cog_in_flange_m: [f64; 3],
}

impl Payload {
    /// Refuses a mass or centre of gravity that no UR tool has (NaN, ≤ 0, absurd).
    pub fn new(mass_kg: f64, cog_in_flange_m: [f64; 3]) -> Result<Payload, ConnectError> {
        let distance = cog_in_flange_m.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(mass_kg > 0.0 && mass_kg <= MAX_PAYLOAD_KG) {
            return Err(ConnectError::InvalidConfig {
                detail: format!("payload mass {mass_kg} kg is outside (0, {MAX_PAYLOAD_KG}] kg"),
            });
        }
        if !distance.is_finite() || distance > MAX_PAYLOAD_COG_M {
            return Err(ConnectError::InvalidConfig {
                detail: format!(
                    "payload centre of gravity {cog_in_flange_m:?} m is farther than \
                     {MAX_PAYLOAD_COG_M} m from the flange (or not finite)"
                ),
            });
        }
        Ok(Payload {
            mass_kg,
            cog_in_flange_m,
        })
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
    /// Run the control loop at Linux `SCHED_FIFO` priority (1–99): [`RobotPlant::connect`](super::RobotPlant::connect)
    /// gives it to the calling thread, the control thread, before it starts the plant's own
    /// threads, which inherit it (the sensor reader, the hold thread, the scheduling probe). A failed connect
    /// restores the thread's previous policy. `None` keeps the normal policy.
    pub rt_priority: Option<i32>,
    /// The payload to set before the control program starts, with the function the
    /// controller's version has ([`PayloadCommand::for_version`](peghole_ur_io::script::PayloadCommand::for_version)).
    /// `None` sends nothing: the controller keeps whatever payload it had.
    pub payload: Option<Payload>,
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
            payload: None,
        }
    }

    /// Refuses settings the plant cannot run with, before any socket opens.
    pub(super) fn validate(&self) -> Result<(), ConnectError> {
        let invalid = |detail: String| Err(ConnectError::InvalidConfig { detail });
        if self.accel_m_per_s2.is_nan()
            || self.stop_accel_m_per_s2.is_nan()
            || self.accel_m_per_s2 <= 0.0
            || self.stop_accel_m_per_s2 <= 0.0
        {
            return invalid("accelerations must be positive".into());
        }
        if self
            .ft_stall_s
            .is_some_and(|s| s.is_nan() || s <= 0.0 || s.is_infinite())
            || self.rtde_stall_cycles == 0
        {
            return invalid("stall limits must be positive".into());
        }
        if let Some(p) = self.payload {
            Payload::new(p.mass_kg, p.cog_in_flange_m)?;
        }
        if let SensorConfig::NetFt { rate_hz, .. } = &self.sensor
            && !(rate_hz.is_finite() && *rate_hz > 0.0 && *rate_hz <= 7000.0)
        {
            return invalid(format!(
                "Net F/T RDT rate {rate_hz} Hz is outside 1..=7000 Hz"
            ));
        }
        Ok(())
    }
}
