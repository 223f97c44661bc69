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

mod controller;
mod netft_server;
mod pacing;
mod physics;
mod robotiq;
mod rtde_server;
#[cfg(feature = "sim")]
mod sim_arm;
mod tcp_servers;
mod ur_rtde_control;

pub use controller::{BOOT_TIMESTAMP_S, Controller, Snapshot};
pub use pacing::{LAG_REPORT_INTERVAL, LAG_WARN_LATE, LagReport, LagStats, MAX_CATCH_UP_S};
pub use peghole_ur_io::rtde::runtime_state;
pub use physics::{ArmPhysics, ArmState, KinematicArm, MotionCommand};
pub use robotiq::{ROBOTIQ_RATE_HZ, ROBOTIQ_ZERO_COMMAND};
#[cfg(feature = "sim")]
pub use sim_arm::SimArm;
pub use tcp_servers::MAX_SCRIPT_LEN;

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_ur_io::rtde::ControllerVersion;
use tokio::sync::watch;

/// Which controller the emulator impersonates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Personality {
    /// e-Series, software 5.12.2: RTDE up to 500 Hz.
    #[default]
    ESeries,
    /// CB3, software 3.15.7: RTDE up to 125 Hz.
    Cb3,
}

impl Personality {
    /// The controller version reported by RTDE `v` and the dashboard.
    pub fn version(self) -> ControllerVersion {
        match self {
            Personality::ESeries => ControllerVersion {
                major: 5,
                minor: 12,
                bugfix: 2,
                build: 0,
            },
            Personality::Cb3 => ControllerVersion {
                major: 3,
                minor: 15,
                bugfix: 7,
                build: 0,
            },
        }
    }
}

/// Which wrist force/torque sensor the emulated cell carries (issue #13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensorKind {
    /// An ATI Net F/T box: RDT over UDP, HTTP and TCP configuration (docs/protocols.md §6, §7).
    #[default]
    Ati,
    /// The UR e-Series built-in sensor: the simulated raw wrench in every RTDE package's
    /// `ft_raw_wrench` (controller 5.9 and later), faults applied there.
    Ur,
    /// A Robotiq FT 300 through its URCap: ASCII tuples on the controller's port 63351 at
    /// [`ROBOTIQ_RATE_HZ`], commands (zeroing) on 63350.
    Robotiq,
}

/// Ports to serve; 0 picks a free one (read it back from [`Emulator::addresses`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ports {
    /// RTDE (30004).
    pub rtde: u16,
    /// Primary script port (30001).
    pub primary: u16,
    /// Secondary script port (30002).
    pub secondary: u16,
    /// Realtime script port (30003).
    pub realtime: u16,
    /// Dashboard (29999).
    pub dashboard: u16,
    /// Net F/T RDT over UDP (49152).
    pub netft_rdt: u16,
    /// Net F/T HTTP configuration page (80 on a real box).
    pub netft_http: u16,
    /// Net F/T TCP command interface (49151).
    pub netft_tcp: u16,
    /// Robotiq FT 300 URCap stream (63351); served with [`SensorKind::Robotiq`] only.
    pub robotiq_stream: u16,
    /// Robotiq FT 300 URCap command port (63350); served with [`SensorKind::Robotiq`] only.
    pub robotiq_command: u16,
}

impl Ports {
    /// Every port 0: the system picks free ones (for tests, and several emulators at once).
    pub fn ephemeral() -> Self {
        Self {
            rtde: 0,
            primary: 0,
            secondary: 0,
            realtime: 0,
            dashboard: 0,
            netft_rdt: 0,
            netft_http: 0,
            netft_tcp: 0,
            robotiq_stream: 0,
            robotiq_command: 0,
        }
    }
}

impl Default for Ports {
    fn default() -> Self {
        Self {
            rtde: 30004,
            primary: 30001,
            secondary: 30002,
            realtime: 30003,
            dashboard: 29999,
            netft_rdt: 49152,
            netft_http: 80,
            netft_tcp: 49151,
            robotiq_stream: 63351,
            robotiq_command: 63350,
        }
    }
}

/// The ports actually bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoundAddresses {
    /// RTDE.
    pub rtde: SocketAddr,
    /// Primary script port.
    pub primary: SocketAddr,
    /// Secondary script port.
    pub secondary: SocketAddr,
    /// Realtime script port.
    pub realtime: SocketAddr,
    /// Dashboard.
    pub dashboard: SocketAddr,
    /// Net F/T UDP.
    pub netft_rdt: SocketAddr,
    /// Net F/T HTTP.
    pub netft_http: SocketAddr,
    /// Net F/T TCP command interface.
    pub netft_tcp: SocketAddr,
    /// Robotiq stream (63351), with [`SensorKind::Robotiq`].
    pub robotiq_stream: Option<SocketAddr>,
    /// Robotiq command port (63350), with [`SensorKind::Robotiq`].
    pub robotiq_command: Option<SocketAddr>,
}

/// The emulated Net F/T box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtSettings {
    /// RDT output rate, Hz (the web setting `comrdtrate`; 7000/k on a real box). Default
    /// 500 Hz = the e-Series loop rate (docs/protocols.md §6.3: set the RDT rate to the loop rate).
    pub rate_hz: u32,
    /// Counts per N (`cfgcpf`); 1e6 as the Gamma SI-330-30 sample of §7.1.
    pub counts_per_force: u32,
    /// Counts per N·m (`cfgcpt`).
    pub counts_per_torque: u32,
    /// Calibrated range per axis, N and N·m: beyond it the saturation bit is set.
    pub range: [f64; 6],
}

impl Default for NetFtSettings {
    fn default() -> Self {
        Self {
            rate_hz: 500,
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            range: [330.0, 330.0, 990.0, 30.0, 30.0, 30.0],
        }
    }
}

/// Faults to inject. Times are seconds after peghole's control program first starts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultPlan {
    /// Probability of dropping each F/T datagram.
    pub ft_drop_probability: f64,
    /// Probability of sending a corrupt (35-byte) datagram instead of a record.
    pub ft_corrupt_probability: f64,
    /// Delay added to every F/T datagram, s.
    pub ft_delay_s: f64,
    /// Stop sending F/T records at this time.
    pub ft_stall_after_s: Option<f64>,
    /// Set the saturation status bit at this time.
    pub ft_saturate_after_s: Option<f64>,
    /// Stop sending RTDE data (connections stay open) at this time: for good, or for
    /// `rtde_stall_s` when that is set.
    pub rtde_stall_after_s: Option<f64>,
    /// Length of each RTDE stall, s; `None` = the stall never ends.
    pub rtde_stall_s: Option<f64>,
    /// Repeat the RTDE stall every this many seconds of the run (the first at
    /// `rtde_stall_after_s`, or at this period when that is unset); needs `rtde_stall_s`.
    pub rtde_stall_every_s: Option<f64>,
    /// Close every RTDE connection at this time.
    pub rtde_close_after_s: Option<f64>,
    /// Raise a protective stop at this time.
    pub protective_stop_after_s: Option<f64>,
}

/// Fault switches, flipped by the [`FaultPlan`] or directly by a test.
#[derive(Debug, Default)]
pub struct FaultSwitches {
    /// No F/T records are sent while set.
    pub ft_stalled: AtomicBool,
    /// Records carry the saturation status bit while set.
    pub ft_saturated: AtomicBool,
    /// No RTDE data packages are sent while set (for the cycles run meanwhile).
    pub rtde_stalled: AtomicBool,
    /// Bumping it closes every open RTDE connection.
    pub rtde_close_generation: AtomicU64,
    /// Set to raise a protective stop in the next cycle.
    pub protective_stop_requested: AtomicBool,
    /// Host hiccups to inject, ms, one per [`Ticker`]: the ticker sleeps that long once
    /// before its next period, as a busy host would stall it (tests of the catch-up).
    hiccup_ms: [AtomicU64; 3],
}

/// One of the emulator's periodic senders (see [`FaultSwitches::host_hiccup`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ticker {
    /// The controller cycle that feeds RTDE.
    Controller,
    /// The Net F/T RDT stream.
    NetFt,
    /// The Robotiq stream (the next connection to wake takes it).
    Robotiq,
}

impl FaultSwitches {
    /// Closes every open RTDE connection.
    pub fn close_rtde_connections(&self) {
        self.rtde_close_generation.fetch_add(1, Ordering::SeqCst);
    }
    /// Raises a protective stop.
    pub fn protective_stop(&self) {
        self.protective_stop_requested.store(true, Ordering::SeqCst);
    }
    /// Stalls `ticker` once for `pause` (capped at 10 s), as a busy host would: it then
    /// catches up (crate `pacing`), which is what the pause tests.
    pub fn host_hiccup(&self, ticker: Ticker, pause: Duration) {
        let ms = pause.as_millis().min(10_000) as u64;
        self.hiccup_ms[ticker as usize].store(ms, Ordering::SeqCst);
    }
    /// Takes the pending hiccup of `ticker`, if any.
    pub(crate) fn take_hiccup(&self, ticker: Ticker) -> Option<Duration> {
        let ms = self.hiccup_ms[ticker as usize].swap(0, Ordering::SeqCst);
        (ms > 0).then(|| Duration::from_millis(ms))
    }
}

/// Everything the emulator serves.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// Address to bind; must be loopback unless `allow_non_loopback`.
    pub host: IpAddr,
    /// Serve on a non-loopback address (off by default: the emulator accepts programs from
    /// anyone who can reach it).
    pub allow_non_loopback: bool,
    /// Ports.
    pub ports: Ports,
    /// Controller personality.
    pub personality: Personality,
    /// The controller software version to report, if not the personality's: RTDE variables
    /// are gated by it (below 5.9 `ft_raw_wrench` is `NOT_FOUND`), and major 3 means CB3
    /// rates (125 Hz).
    pub controller_version: Option<ControllerVersion>,
    /// The wrist sensor.
    pub sensor: SensorKind,
    /// The Net F/T box.
    pub netft: NetFtSettings,
    /// Faults.
    pub faults: FaultPlan,
    /// Seed of the fault-injection random numbers.
    pub seed: u64,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            host: IpAddr::from([127, 0, 0, 1]),
            allow_non_loopback: false,
            ports: Ports::default(),
            personality: Personality::default(),
            controller_version: None,
            sensor: SensorKind::default(),
            netft: NetFtSettings::default(),
            faults: FaultPlan::default(),
            seed: 0,
        }
    }
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// The address is not loopback and non-loopback was not allowed.
    #[error(
        "refusing to serve on non-loopback address {host} (pass --allow-non-loopback to override)"
    )]
    NotLoopback {
        /// The address.
        host: IpAddr,
    },
    /// A port could not be bound.
    #[error("cannot bind {service} on {addr}: {source}")]
    Bind {
        /// Which service.
        service: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A numeric setting outside its documented range.
    #[error("emulator setting {key} = {value} is outside {range}")]
    OutOfRange {
        /// The setting (`netft.rate_hz`, `faults.ft_delay_s`, …).
        key: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range, as text.
        range: &'static str,
    },
}

/// The latest time a scheduled fault may be set to, s (one week): a larger value is a typo,
/// and seconds beyond `Duration`'s range would panic where they are turned into one.
pub const MAX_FAULT_TIME_S: f64 = 7.0 * 24.0 * 3600.0;

/// The largest added F/T datagram delay, s: far beyond any stall limit a client sets.
pub const MAX_FT_DELAY_S: f64 = 10.0;

/// Shortest and longest RTDE stall, s (`faults.rtde_stall_s`): one 2 ms cycle to 10 s, far
/// beyond any client's stall limit.
pub const RTDE_STALL_RANGE_S: (f64, f64) = (0.002, 10.0);

/// Shortest and longest period of repeated RTDE stalls, s (`faults.rtde_stall_every_s`):
/// 0.1 s to a day. It must also exceed the stall itself.
pub const RTDE_STALL_EVERY_RANGE_S: (f64, f64) = (0.1, 86_400.0);

impl FaultPlan {
    /// Whether the scheduled RTDE stall holds at `t` s of the run: from `rtde_stall_after_s`
    /// (or the first period), for `rtde_stall_s` (or for good), repeated every
    /// `rtde_stall_every_s`. `None` when the plan schedules no RTDE stall (then the switch is
    /// left to the test).
    pub fn rtde_stall_at(&self, t: f64) -> Option<bool> {
        let first = self.rtde_stall_after_s.or(self.rtde_stall_every_s)?;
        if t < first {
            return Some(false);
        }
        Some(match (self.rtde_stall_s, self.rtde_stall_every_s) {
            (None, _) => true,
            (Some(d), None) => t < first + d,
            (Some(d), Some(every)) => (t - first) % every < d,
        })
    }
}

impl EmulatorConfig {
    /// Checks every numeric setting against its range; the error names the key.
    ///
    /// | Key | Range |
    /// |---|---|
    /// | `netft.rate_hz` | 1..=7000 Hz (the box's internal rate) |
    /// | `netft.counts_per_force`, `netft.counts_per_torque` | ≥ 1 |
    /// | `netft.range` | each finite, > 0 |
    /// | `faults.ft_drop_probability`, `faults.ft_corrupt_probability` | 0..=1 |
    /// | `faults.ft_delay_s` | 0..=[`MAX_FT_DELAY_S`] |
    /// | `faults.*_after_s` | 0..=[`MAX_FAULT_TIME_S`] |
    /// | `faults.rtde_stall_s` | [`RTDE_STALL_RANGE_S`]: 0.002..=10 s |
    /// | `faults.rtde_stall_every_s` | [`RTDE_STALL_EVERY_RANGE_S`]: 0.1..=86400 s, > `rtde_stall_s`, which it needs |
    /// | `controller_version` | major 3 (CB3) or 5 (e-Series), minor 0..=99, bugfix 0..=99999 |
    pub fn validate(&self) -> Result<(), EmulatorError> {
        let check = |key: &'static str, value: f64, lo: f64, hi: f64, range: &'static str| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(EmulatorError::OutOfRange { key, value, range })
            }
        };
        let n = &self.netft;
        check(
            "netft.rate_hz",
            f64::from(n.rate_hz),
            1.0,
            7000.0,
            "1..=7000 Hz",
        )?;
        check(
            "netft.counts_per_force",
            f64::from(n.counts_per_force),
            1.0,
            f64::MAX,
            ">= 1",
        )?;
        check(
            "netft.counts_per_torque",
            f64::from(n.counts_per_torque),
            1.0,
            f64::MAX,
            ">= 1",
        )?;
        for r in n.range {
            check(
                "netft.range",
                r,
                f64::MIN_POSITIVE,
                f64::MAX,
                "finite and > 0",
            )?;
        }
        let f = &self.faults;
        check(
            "faults.ft_drop_probability",
            f.ft_drop_probability,
            0.0,
            1.0,
            "0..=1",
        )?;
        check(
            "faults.ft_corrupt_probability",
            f.ft_corrupt_probability,
            0.0,
            1.0,
            "0..=1",
        )?;
        check(
            "faults.ft_delay_s",
            f.ft_delay_s,
            0.0,
            MAX_FT_DELAY_S,
            "0..=10 s",
        )?;
        for (key, at) in [
            ("faults.ft_stall_after_s", f.ft_stall_after_s),
            ("faults.ft_saturate_after_s", f.ft_saturate_after_s),
            ("faults.rtde_stall_after_s", f.rtde_stall_after_s),
            ("faults.rtde_close_after_s", f.rtde_close_after_s),
            ("faults.protective_stop_after_s", f.protective_stop_after_s),
        ] {
            if let Some(at) = at {
                check(key, at, 0.0, MAX_FAULT_TIME_S, "0..=604800 s (one week)")?;
            }
        }
        if let Some(d) = f.rtde_stall_s {
            let (lo, hi) = RTDE_STALL_RANGE_S;
            check("faults.rtde_stall_s", d, lo, hi, "0.002..=10 s")?;
        }
        if let Some(every) = f.rtde_stall_every_s {
            let (lo, hi) = RTDE_STALL_EVERY_RANGE_S;
            check("faults.rtde_stall_every_s", every, lo, hi, "0.1..=86400 s")?;
            match f.rtde_stall_s {
                Some(d) if every > d => {}
                _ => {
                    return Err(EmulatorError::OutOfRange {
                        key: "faults.rtde_stall_every_s",
                        value: every,
                        range: "longer than faults.rtde_stall_s, which must be set",
                    });
                }
            }
        }
        if let Some(v) = self.controller_version {
            if !matches!(v.major, 3 | 5) {
                return Err(EmulatorError::OutOfRange {
                    key: "controller_version.major",
                    value: f64::from(v.major),
                    range: "3 (CB3) or 5 (e-Series)",
                });
            }
            check(
                "controller_version.minor",
                f64::from(v.minor),
                0.0,
                99.0,
                "0..=99",
            )?;
            check(
                "controller_version.bugfix",
                f64::from(v.bugfix),
                0.0,
                99_999.0,
                "0..=99999",
            )?;
        }
        Ok(())
    }
}

/// State shared by the ticker, the servers and the handle.
pub(crate) struct Shared {
    controller: Mutex<Controller>,
    pub(crate) snapshot_rx: watch::Receiver<Arc<Snapshot>>,
    pub(crate) switches: Arc<FaultSwitches>,
    /// Input variables owned by a live RTDE connection (guide: one client per input).
    pub(crate) input_owners: Mutex<std::collections::HashMap<String, u64>>,
    pub(crate) next_connection_id: AtomicU64,
    pub(crate) stop: AtomicBool,
    pub(crate) version: ControllerVersion,
    /// Controller cycle rate, Hz (500 e-Series, 125 CB3).
    pub(crate) base_rate_hz: f64,
    pub(crate) netft: NetFtSettings,
    pub(crate) faults: FaultPlan,
    pub(crate) seed: u64,
    /// The Net F/T box's live state (latest wrench, bias, stream).
    pub(crate) netft_state: Mutex<netft_server::NetFtState>,
    /// Controller cycles the ticker skipped because it woke more than
    /// [`MAX_CATCH_UP_S`] late.
    pub(crate) skipped_cycles: AtomicU64,
    /// The wrist sensor served.
    pub(crate) sensor: SensorKind,
    /// When controller cycle 0 was due (set by the ticker as it starts): cycle k is due at
    /// `clock_start + k·period`, so the controller time of an instant is
    /// `BOOT_TIMESTAMP_S + (instant − clock_start)`.
    pub(crate) clock_start: std::sync::OnceLock<Instant>,
    /// The newest snapshots, oldest first, [`RECENT_SNAPSHOTS`] at most: an RTDE connection
    /// sends every cycle since its last package from here, so a burst of cycles after a late
    /// wake-up reaches the client whole (the watch channel keeps the newest only).
    pub(crate) recent: Mutex<std::collections::VecDeque<Arc<Snapshot>>>,
    /// Robotiq zero (`SET ZRO`): subtracted from every tuple.
    pub(crate) robotiq_bias: Mutex<[f64; 6]>,
    /// Late wake-ups of the controller ticker, the RDT sender and the Robotiq streams.
    pub(crate) lag: [pacing::LagCounters; 3],
}

/// Snapshots kept for RTDE catch-up: more than a full burst (250 cycles at 500 Hz) so a
/// connection task that wakes late as well still finds its cycles.
pub(crate) const RECENT_SNAPSHOTS: usize = 512;

impl Shared {
    pub(crate) fn controller(&self) -> MutexGuard<'_, Controller> {
        // A panic in another thread while holding the lock leaves a usable controller (all
        // its fields are plain values); keep serving rather than cascade the panic.
        self.controller.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn netft(&self) -> MutexGuard<'_, netft_server::NetFtState> {
        self.netft_state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The controller time of `instant`, s (what a cycle due then is stamped with).
    pub(crate) fn controller_time_at(&self, instant: Instant) -> f64 {
        let start = *self.clock_start.get_or_init(Instant::now);
        BOOT_TIMESTAMP_S + instant.saturating_duration_since(start).as_secs_f64()
    }

    /// The kept snapshots of cycles `after + 1 ..= up_to`, oldest first.
    pub(crate) fn snapshots_between(&self, after: u64, up_to: u64) -> Vec<Arc<Snapshot>> {
        let recent = self.recent.lock().unwrap_or_else(|p| p.into_inner());
        recent
            .iter()
            .filter(|s| s.tick > after && s.tick <= up_to)
            .cloned()
            .collect()
    }

    pub(crate) fn lag_counters(&self, ticker: Ticker) -> &pacing::LagCounters {
        &self.lag[ticker as usize]
    }
}

/// A running emulator. Dropping it (or [`Emulator::shutdown`]) stops every server.
pub struct Emulator {
    runtime: Option<tokio::runtime::Runtime>,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    addresses: BoundAddresses,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("addresses", &self.addresses)
            .finish_non_exhaustive()
    }
}

impl Emulator {
    /// Binds every port and starts serving, backed by `physics`.
    pub fn start(
        config: EmulatorConfig,
        physics: Box<dyn ArmPhysics>,
    ) -> Result<Emulator, EmulatorError> {
        if !config.host.is_loopback() && !config.allow_non_loopback {
            return Err(EmulatorError::NotLoopback { host: config.host });
        }
        config.validate()?;
        let version = config
            .controller_version
            .unwrap_or_else(|| config.personality.version());
        let controller = Controller::new(physics, version);
        let period_s = controller.period_s();
        let first = controller.snapshot();
        // The sensor reads the arm's load from the first record on, not zeros until the
        // ticker's first cycle (which a loaded machine can delay past a client's start).
        let mut netft_state = netft_server::NetFtState::default();
        netft_state.wrench_si = first.arm.wrench_raw_in_sensor;
        let (snapshot_tx, snapshot_rx) = watch::channel(Arc::new(first));
        let shared = Arc::new(Shared {
            controller: Mutex::new(controller),
            snapshot_rx,
            switches: Arc::new(FaultSwitches::default()),
            input_owners: Mutex::new(Default::default()),
            next_connection_id: AtomicU64::new(1),
            stop: AtomicBool::new(false),
            version,
            base_rate_hz: 1.0 / period_s,
            netft: config.netft,
            faults: config.faults,
            seed: config.seed,
            netft_state: Mutex::new(netft_state),
            skipped_cycles: AtomicU64::new(0),
            sensor: config.sensor,
            clock_start: std::sync::OnceLock::new(),
            recent: Mutex::new(std::collections::VecDeque::with_capacity(RECENT_SNAPSHOTS)),
            robotiq_bias: Mutex::new([0.0; 6]),
            lag: Default::default(),
        });
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .thread_name("emulate-io")
            .build()
            .map_err(|source| EmulatorError::Bind {
                service: "tokio runtime",
                addr: SocketAddr::new(config.host, 0),
                source,
            })?;
        let host = config.host;
        let p = config.ports;
        let bind = |service: &'static str,
                    port: u16|
         -> Result<std::net::TcpListener, EmulatorError> {
            let addr = SocketAddr::new(host, port);
            let l = std::net::TcpListener::bind(addr).map_err(|source| EmulatorError::Bind {
                service,
                addr,
                source,
            })?;
            l.set_nonblocking(true)
                .map_err(|source| EmulatorError::Bind {
                    service,
                    addr,
                    source,
                })?;
            Ok(l)
        };
        let rtde = bind("RTDE", p.rtde)?;
        let primary = bind("primary script port", p.primary)?;
        let secondary = bind("secondary script port", p.secondary)?;
        let realtime = bind("realtime script port", p.realtime)?;
        let dashboard = bind("dashboard", p.dashboard)?;
        let http = bind("Net F/T HTTP", p.netft_http)?;
        let ft_tcp = bind("Net F/T TCP", p.netft_tcp)?;
        let udp_addr = SocketAddr::new(host, p.netft_rdt);
        let udp = std::net::UdpSocket::bind(udp_addr).map_err(|source| EmulatorError::Bind {
            service: "Net F/T RDT",
            addr: udp_addr,
            source,
        })?;
        let robotiq = if config.sensor == SensorKind::Robotiq {
            Some((
                bind("Robotiq stream", p.robotiq_stream)?,
                bind("Robotiq command port", p.robotiq_command)?,
            ))
        } else {
            None
        };
        let local =
            |l: &std::net::TcpListener| l.local_addr().unwrap_or_else(|_| SocketAddr::new(host, 0));
        let addresses = BoundAddresses {
            robotiq_stream: robotiq.as_ref().map(|(s, _)| local(s)),
            robotiq_command: robotiq.as_ref().map(|(_, c)| local(c)),
            rtde: local(&rtde),
            primary: local(&primary),
            secondary: local(&secondary),
            realtime: local(&realtime),
            dashboard: local(&dashboard),
            netft_rdt: udp.local_addr().unwrap_or(udp_addr),
            netft_http: local(&http),
            netft_tcp: local(&ft_tcp),
        };

        {
            let _guard = runtime.enter();
            let to_tokio = |l: std::net::TcpListener, service: &'static str| {
                let addr = local(&l);
                tokio::net::TcpListener::from_std(l).map_err(|source| EmulatorError::Bind {
                    service,
                    addr,
                    source,
                })
            };
            runtime.spawn(rtde_server::serve(to_tokio(rtde, "RTDE")?, shared.clone()));
            runtime.spawn(tcp_servers::serve_script(
                to_tokio(primary, "primary")?,
                shared.clone(),
                false,
            ));
            runtime.spawn(tcp_servers::serve_script(
                to_tokio(secondary, "secondary")?,
                shared.clone(),
                false,
            ));
            runtime.spawn(tcp_servers::serve_script(
                to_tokio(realtime, "realtime")?,
                shared.clone(),
                true,
            ));
            runtime.spawn(tcp_servers::serve_dashboard(
                to_tokio(dashboard, "dashboard")?,
                shared.clone(),
            ));
            runtime.spawn(tcp_servers::serve_netft_http(
                to_tokio(http, "Net F/T HTTP")?,
                shared.clone(),
            ));
            runtime.spawn(tcp_servers::serve_netft_tcp(
                to_tokio(ft_tcp, "Net F/T TCP")?,
                shared.clone(),
            ));
            if let Some((stream, command)) = robotiq {
                runtime.spawn(robotiq::serve_stream(
                    to_tokio(stream, "Robotiq stream")?,
                    shared.clone(),
                ));
                runtime.spawn(robotiq::serve_commands(
                    to_tokio(command, "Robotiq command port")?,
                    shared.clone(),
                ));
            }
        }

        let mut threads = Vec::new();
        let s = shared.clone();
        threads.push(spawn_thread("emulate-ticker", move || {
            run_ticker(s, snapshot_tx)
        })?);
        threads.extend(netft_server::start(udp, shared.clone())?);
        Ok(Emulator {
            runtime: Some(runtime),
            shared,
            threads,
            addresses,
        })
    }

    /// The addresses bound.
    pub fn addresses(&self) -> &BoundAddresses {
        &self.addresses
    }

    /// Fault switches, for tests that inject faults at a moment of their choosing.
    pub fn faults(&self) -> &FaultSwitches {
        &self.shared.switches
    }

    /// The newest controller snapshot.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.shared.snapshot_rx.borrow().clone()
    }

    /// Controller cycles skipped so far because the emulator's ticker woke more than
    /// [`MAX_CATCH_UP_S`] late (the host was busy): the emulator's own misses, as opposed to
    /// the client's. Shorter delays are caught up (see [`Emulator::lag`]).
    pub fn skipped_cycles(&self) -> u64 {
        self.shared.skipped_cycles.load(Ordering::Relaxed)
    }

    /// How each of the emulator's tickers fell behind so far (late wake-ups, periods sent
    /// late, periods skipped).
    pub fn lag(&self) -> LagReport {
        LagReport {
            controller: self.shared.lag_counters(Ticker::Controller).read(),
            netft: self.shared.lag_counters(Ticker::NetFt).read(),
            robotiq: self.shared.lag_counters(Ticker::Robotiq).read(),
        }
    }

    /// The flag that stops every server thread when set.
    pub fn stop_flag(&self) -> &AtomicBool {
        &self.shared.stop
    }

    /// Stops every server and thread.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(500));
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop_now();
    }
}

pub(crate) fn spawn_thread(
    name: &str,
    f: impl FnOnce() + Send + 'static,
) -> Result<JoinHandle<()>, EmulatorError> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map_err(|source| EmulatorError::Bind {
            service: "thread",
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
            source,
        })
}

/// One controller cycle per period, in real time. A late wake-up runs the owed cycles back to
/// back (up to [`MAX_CATCH_UP_S`] of them, older ones skipped: the clock jumps), each stamped
/// with its due time, so RTDE clients get every package a real controller would have sent
/// (issue #15 item 5; see `pacing`).
fn run_ticker(shared: Arc<Shared>, tx: watch::Sender<Arc<Snapshot>>) {
    let period = Duration::from_secs_f64(1.0 / shared.base_rate_hz);
    let start = *shared.clock_start.get_or_init(Instant::now);
    let mut pacer = pacing::Pacer::new(start, period, pacing::max_burst(period));
    let mut lag_log = pacing::LagLog::new(LAG_REPORT_INTERVAL, LAG_WARN_LATE);
    let plan = shared.faults;
    let sw = shared.switches.clone();
    let mut closed_once = false;
    let mut stopped_once = false;
    let mut ur_sensor = UrSensorFaults::new(
        shared.seed,
        shared.snapshot_rx.borrow().arm.wrench_raw_in_sensor,
    );
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if pacer.next_due() > now {
            std::thread::sleep(pacer.next_due() - now);
        }
        if let Some(pause) = sw.take_hiccup(Ticker::Controller) {
            std::thread::sleep(pause);
        }
        let woke = Instant::now();
        let due = pacer.due(woke);
        if due.send == 0 {
            continue;
        }
        shared.lag_counters(Ticker::Controller).add(&due);
        if let Some(summary) = lag_log.note(woke, &due) {
            pacing::warn_lag("controller (RTDE)", period, &summary);
        }
        if due.skipped > 0 {
            shared
                .skipped_cycles
                .fetch_add(due.skipped, Ordering::Relaxed);
            shared.controller().skip_cycles(due.skipped);
        }
        for _ in 0..due.send {
            let mut snapshot = {
                let mut c = shared.controller();
                if sw.protective_stop_requested.swap(false, Ordering::SeqCst) {
                    c.protective_stop();
                }
                let s = c.tick();
                if let Some(t) = s.run_elapsed_s {
                    let due = |at: Option<f64>| at.is_some_and(|a| t >= a);
                    // Each scheduled fault fires once per emulator run, so a test that unlocks
                    // the protective stop does not get a second one.
                    if due(plan.protective_stop_after_s) && !stopped_once {
                        stopped_once = true;
                        c.protective_stop();
                    }
                    if due(plan.ft_stall_after_s) {
                        sw.ft_stalled.store(true, Ordering::Relaxed);
                    }
                    if due(plan.ft_saturate_after_s) {
                        sw.ft_saturated.store(true, Ordering::Relaxed);
                    }
                    if let Some(stalled) = plan.rtde_stall_at(t) {
                        sw.rtde_stalled.store(stalled, Ordering::Relaxed);
                    }
                    if due(plan.rtde_close_after_s) && !closed_once {
                        closed_once = true;
                        sw.close_rtde_connections();
                    }
                }
                s
            };
            snapshot.rtde_stalled = sw.rtde_stalled.load(Ordering::Relaxed);
            if shared.sensor == SensorKind::Ur {
                snapshot.ft_raw_wrench = ur_sensor.serve(
                    snapshot.arm.wrench_raw_in_sensor,
                    sw.ft_stalled.load(Ordering::Relaxed),
                    &plan,
                );
            }
            shared.netft().wrench_si = snapshot.arm.wrench_raw_in_sensor;
            let snapshot = Arc::new(snapshot);
            {
                let mut recent = shared.recent.lock().unwrap_or_else(|p| p.into_inner());
                if recent.len() == RECENT_SNAPSHOTS {
                    recent.pop_front();
                }
                recent.push_back(snapshot.clone());
            }
            tx.send_replace(snapshot);
        }
    }
}

/// The UR built-in sensor's faults (contract with `ur-io`): a drop repeats the previous
/// `ft_raw_wrench`, a stall freezes it bit for bit, a corrupt package carries a NaN component.
struct UrSensorFaults {
    rng: netft_server::SplitMix64,
    last: [f64; 6],
}

impl UrSensorFaults {
    fn new(seed: u64, first: [f64; 6]) -> Self {
        Self {
            rng: netft_server::SplitMix64(seed ^ 0x7572_5f66_7400_0000),
            last: first,
        }
    }

    /// The `ft_raw_wrench` to serve for the simulated `raw` reading.
    fn serve(&mut self, raw: [f64; 6], stalled: bool, plan: &FaultPlan) -> [f64; 6] {
        if stalled {
            return self.last;
        }
        if plan.ft_drop_probability > 0.0 && self.rng.next_f64() < plan.ft_drop_probability {
            return self.last;
        }
        self.last = raw;
        let mut served = raw;
        if plan.ft_corrupt_probability > 0.0 && self.rng.next_f64() < plan.ft_corrupt_probability {
            let axis = (self.rng.next_f64() * 6.0) as usize;
            served[axis.min(5)] = f64::NAN;
        }
        served
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_rtde_stalls_follow_the_plan() {
        let plan = FaultPlan {
            rtde_stall_after_s: Some(2.0),
            rtde_stall_s: Some(0.3),
            rtde_stall_every_s: Some(10.0),
            ..FaultPlan::default()
        };
        let at = |t| plan.rtde_stall_at(t);
        assert_eq!(at(1.99), Some(false));
        assert_eq!(at(2.0), Some(true));
        assert_eq!(at(2.29), Some(true));
        assert_eq!(at(2.31), Some(false));
        assert_eq!(at(12.1), Some(true));
        assert_eq!(at(12.4), Some(false));
        // Without a first time the first stall comes one period in.
        let every = FaultPlan {
            rtde_stall_after_s: None,
            ..plan
        };
        assert_eq!(every.rtde_stall_at(5.0), Some(false));
        assert_eq!(every.rtde_stall_at(10.1), Some(true));
        // One bounded stall, and the old permanent one.
        let once = FaultPlan {
            rtde_stall_every_s: None,
            ..plan
        };
        assert_eq!(once.rtde_stall_at(2.1), Some(true));
        assert_eq!(once.rtde_stall_at(12.1), Some(false));
        let forever = FaultPlan {
            rtde_stall_after_s: Some(2.0),
            ..FaultPlan::default()
        };
        assert_eq!(forever.rtde_stall_at(1e5), Some(true));
        assert_eq!(FaultPlan::default().rtde_stall_at(3.0), None);
    }

    #[test]
    fn ur_sensor_faults_repeat_freeze_and_corrupt() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [1.5, 2.5, 3.5, 4.5, 5.5, 6.5];
        let clean = FaultPlan::default();
        let mut f = UrSensorFaults::new(0, a);
        assert_eq!(f.serve(b, false, &clean), b);
        assert_eq!(
            f.serve(a, true, &clean),
            b,
            "a stall freezes the last value"
        );
        let drop_all = FaultPlan {
            ft_drop_probability: 1.0,
            ..clean
        };
        assert_eq!(
            f.serve(a, false, &drop_all),
            b,
            "a drop repeats the last value"
        );
        let corrupt_all = FaultPlan {
            ft_corrupt_probability: 1.0,
            ..clean
        };
        let served = f.serve(a, false, &corrupt_all);
        assert_eq!(
            served.iter().filter(|v| v.is_nan()).count(),
            1,
            "{served:?}"
        );
        assert_eq!(f.serve(a, false, &drop_all), a, "the good reading is kept");
    }
}
