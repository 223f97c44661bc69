//! Starting the emulator: binding every server, the shared state they serve from, and the
//! [`Emulator`] handle that stops them.
//!
//! [`Emulator::start`] binds every port up front (so a port in use is an error before
//! anything runs), then spawns the TCP servers on a two-thread tokio runtime and the ticker
//! and Net F/T sender on their own threads (they sleep to deadlines, which a tokio timer
//! would round). All of them share one [`Shared`]: the controller behind a mutex, the
//! newest snapshots, the fault switches and the stop flag.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_ur_io::rtde::ControllerVersion;
use tokio::sync::watch;

use crate::config::{EmulatorConfig, NetFtSettings, SensorKind};
use crate::controller::{BOOT_TIMESTAMP_S, Controller, Snapshot};
use crate::error::EmulatorError;
use crate::faults::{FaultPlan, FaultSwitches};
use crate::pacing::{self, LagReport};
use crate::physics::ArmPhysics;
use crate::ticker::{Ticker, run_ticker};
use crate::{netft_server, robotiq, rtde_server, tcp_servers};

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
    /// [`MAX_CATCH_UP_S`](crate::MAX_CATCH_UP_S) late.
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
    /// [`MAX_CATCH_UP_S`](crate::MAX_CATCH_UP_S) late (the host was busy): the emulator's own
    /// misses, as opposed to the client's. Shorter delays are caught up (see
    /// [`Emulator::lag`]).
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
