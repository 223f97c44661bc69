//! A UR controller and an ATI Net F/T box on loopback, speaking the real wire protocols, with
//! the arm and sensor simulated: what `peghole emulate` serves, and what a test of a robot
//! client (peghole's own `peghole-robot`, ur_rtde, urx, a ROS
//! driver) connects to.
//!
//! The model: one [`Controller`] (registers, program, safety state) owns an [`ArmPhysics`]
//! backend (`SimArm` for the rapier cell, feature `sim`; [`KinematicArm`] for wire tests). A ticker thread
//! runs one controller cycle per period (2 ms e-Series, 8 ms CB3) in real time and publishes a
//! [`Snapshot`]; each RTDE connection sends its recipe from the newest snapshot (never a
//! backlog, protocols.md §1.7 rule 10). Scripts on 30001–30003, dashboard lines on 29999 and
//! RTDE inputs go into the same controller. It runs three kinds of program: peghole's control
//! program, one-line `speedl`/`stopl`, and ur_rtde's `rtde_control` script. The last is run by
//! its register handshake (speedL, speedStop, blocking moveL, stopL, setWatchdog, stopScript);
//! any other of its commands ends the program with a logged reason. Other programs are
//! accepted and not interpreted. The primary and secondary ports push the 10 Hz robot state
//! urx reads. The Net F/T side streams 36-byte RDT records from the latest simulated wrench,
//! replying from the socket bound to 49152 (§6.3), and serves `/netftapi2.xml` and READCALINFO.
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
mod physics;
mod rtde_server;
#[cfg(feature = "sim")]
mod sim_arm;
mod tcp_servers;
mod ur_rtde_control;

pub use controller::{BOOT_TIMESTAMP_S, Controller, Snapshot};
pub use physics::{ArmPhysics, ArmState, KinematicArm, MotionCommand};
#[cfg(feature = "sim")]
pub use sim_arm::SimArm;
pub use tcp_servers::MAX_SCRIPT_LEN;
pub use ur_io::rtde::runtime_state;

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::watch;
use ur_io::rtde::ControllerVersion;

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
}

/// The emulated Net F/T box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtSettings {
    /// RDT output rate, Hz (the web setting `comrdtrate`; 7000/k on a real box). Default
    /// 500 Hz = the e-Series loop rate (protocols.md §6.3: set the RDT rate to the loop rate).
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
    /// Stop sending RTDE data (connections stay open) at this time.
    pub rtde_stall_after_s: Option<f64>,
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
    /// No RTDE data packages are sent while set.
    pub rtde_stalled: AtomicBool,
    /// Bumping it closes every open RTDE connection.
    pub rtde_close_generation: AtomicU64,
    /// Set to raise a protective stop in the next cycle.
    pub protective_stop_requested: AtomicBool,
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
    /// Controller cycles the ticker skipped because it woke too late.
    pub(crate) skipped_cycles: AtomicU64,
}

impl Shared {
    pub(crate) fn controller(&self) -> MutexGuard<'_, Controller> {
        // A panic in another thread while holding the lock leaves a usable controller (all
        // its fields are plain values); keep serving rather than cascade the panic.
        self.controller.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub(crate) fn netft(&self) -> MutexGuard<'_, netft_server::NetFtState> {
        self.netft_state.lock().unwrap_or_else(|p| p.into_inner())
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
        let version = config.personality.version();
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
        let local =
            |l: &std::net::TcpListener| l.local_addr().unwrap_or_else(|_| SocketAddr::new(host, 0));
        let addresses = BoundAddresses {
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

    /// Controller cycles skipped so far because the emulator's ticker woke too late (the host
    /// was busy): the emulator's own misses, as opposed to the client's.
    pub fn skipped_cycles(&self) -> u64 {
        self.shared.skipped_cycles.load(Ordering::Relaxed)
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

/// One controller cycle per period, in real time. A late cycle is not caught up in a burst:
/// like a controller short of CPU, the emulator skips it (RTDE guide).
fn run_ticker(shared: Arc<Shared>, tx: watch::Sender<Arc<Snapshot>>) {
    let period = Duration::from_secs_f64(1.0 / shared.base_rate_hz);
    let mut next = Instant::now() + period;
    let plan = shared.faults;
    let sw = shared.switches.clone();
    let mut closed_once = false;
    let mut stopped_once = false;
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else if now - next > period {
            let late = ((now - next).as_secs_f64() / period.as_secs_f64()).floor() as u64;
            shared.skipped_cycles.fetch_add(late, Ordering::Relaxed);
            next = now;
        }
        next += period;
        let snapshot = {
            let mut c = shared.controller();
            if sw.protective_stop_requested.swap(false, Ordering::SeqCst) {
                c.protective_stop();
            }
            let s = c.tick();
            if let Some(t) = s.run_elapsed_s {
                let due = |at: Option<f64>| at.is_some_and(|a| t >= a);
                // Each scheduled fault fires once per emulator run, so a test that unlocks the
                // protective stop does not get a second one.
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
                if due(plan.rtde_stall_after_s) {
                    sw.rtde_stalled.store(true, Ordering::Relaxed);
                }
                if due(plan.rtde_close_after_s) && !closed_once {
                    closed_once = true;
                    sw.close_rtde_connections();
                }
            }
            s
        };
        shared.netft().wrench_si = snapshot.arm.wrench_raw_in_sensor;
        tx.send_replace(Arc::new(snapshot));
    }
}
