//! `peghole emulate`: serve the UR and Net F/T wire protocols on a loopback address, backed by
//! the simulator (see the `peghole-emulator` crate).

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;

use peghole::scenario::Scenario;
use peghole_emulator::{
    ArmPhysics, Emulator, EmulatorConfig, FaultPlan, KinematicArm, NetFtSettings, Personality,
    Ports, SimArm,
};

/// Flags of `peghole emulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address to serve on. Loopback only (127.0.0.0/8, ::1) unless --allow-non-loopback;
    /// give each parallel test its own 127.0.0.x, since some peers fix ports 30004/49152.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: IpAddr,
    /// Allow a non-loopback address: anyone who can reach it can then move the emulated arm.
    #[arg(long)]
    pub allow_non_loopback: bool,
    /// Scenario file whose `[sim]` table builds the simulated cell (default: the built-in
    /// default scenario).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Seed of the sensor noise and of fault injection.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Impersonate a CB3 controller (software 3.15, RTDE at 125 Hz) instead of an e-Series
    /// (5.12, 500 Hz).
    #[arg(long)]
    pub cb3: bool,
    /// Use a kinematic arm (no contact mechanics, constant tool weight) instead of the rapier
    /// simulator: for wire-level tests and loop-timing benchmarks.
    #[arg(long)]
    pub kinematic: bool,
    /// Exit after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// RTDE port.
    #[arg(long, default_value_t = 30004)]
    pub rtde_port: u16,
    /// Primary script port.
    #[arg(long, default_value_t = 30001)]
    pub primary_port: u16,
    /// Secondary script port.
    #[arg(long, default_value_t = 30002)]
    pub secondary_port: u16,
    /// Realtime script port.
    #[arg(long, default_value_t = 30003)]
    pub realtime_port: u16,
    /// Dashboard port.
    #[arg(long, default_value_t = 29999)]
    pub dashboard_port: u16,
    /// Net F/T RDT (UDP) port.
    #[arg(long, default_value_t = 49152)]
    pub netft_port: u16,
    /// Net F/T HTTP configuration page port (80 on a real box; binding it may need privileges).
    #[arg(long, default_value_t = 80)]
    pub netft_http_port: u16,
    /// Net F/T TCP command interface port.
    #[arg(long, default_value_t = 49151)]
    pub netft_tcp_port: u16,
    /// Net F/T RDT output rate, Hz (1..=7000).
    #[arg(long, default_value_t = 500)]
    pub netft_rate_hz: u32,
    /// Fault: probability of dropping each F/T datagram.
    #[arg(long, default_value_t = 0.0)]
    pub ft_drop_prob: f64,
    /// Fault: probability of corrupting each F/T datagram (sent 35 bytes long).
    #[arg(long, default_value_t = 0.0)]
    pub ft_corrupt_prob: f64,
    /// Fault: delay every F/T datagram by this many ms.
    #[arg(long, default_value_t = 0.0)]
    pub ft_delay_ms: f64,
    /// Fault: stop the F/T stream this many seconds after the control program starts.
    #[arg(long)]
    pub ft_stall_after_s: Option<f64>,
    /// Fault: set the F/T saturation bit this many seconds after the control program starts.
    #[arg(long)]
    pub ft_saturate_after_s: Option<f64>,
    /// Fault: stop RTDE data this many seconds after the control program starts.
    #[arg(long)]
    pub rtde_stall_after_s: Option<f64>,
    /// Fault: close RTDE connections this many seconds after the control program starts.
    #[arg(long)]
    pub rtde_close_after_s: Option<f64>,
    /// Fault: raise a protective stop this many seconds after the control program starts.
    #[arg(long)]
    pub protective_stop_after_s: Option<f64>,
}

fn probability(name: &str, p: f64) -> anyhow::Result<f64> {
    anyhow::ensure!(
        (0.0..=1.0).contains(&p),
        "--{name} must be within 0..=1, got {p}"
    );
    Ok(p)
}

impl Args {
    /// The emulator configuration these flags describe.
    pub fn config(&self) -> anyhow::Result<EmulatorConfig> {
        anyhow::ensure!(
            self.ft_delay_ms.is_finite() && self.ft_delay_ms >= 0.0,
            "--ft-delay-ms must be ≥ 0, got {}",
            self.ft_delay_ms
        );
        Ok(EmulatorConfig {
            host: self.host,
            allow_non_loopback: self.allow_non_loopback,
            ports: Ports {
                rtde: self.rtde_port,
                primary: self.primary_port,
                secondary: self.secondary_port,
                realtime: self.realtime_port,
                dashboard: self.dashboard_port,
                netft_rdt: self.netft_port,
                netft_http: self.netft_http_port,
                netft_tcp: self.netft_tcp_port,
            },
            personality: if self.cb3 {
                Personality::Cb3
            } else {
                Personality::ESeries
            },
            netft: NetFtSettings {
                rate_hz: self.netft_rate_hz,
                ..NetFtSettings::default()
            },
            faults: FaultPlan {
                ft_drop_probability: probability("ft-drop-prob", self.ft_drop_prob)?,
                ft_corrupt_probability: probability("ft-corrupt-prob", self.ft_corrupt_prob)?,
                ft_delay_s: self.ft_delay_ms / 1e3,
                ft_stall_after_s: self.ft_stall_after_s,
                ft_saturate_after_s: self.ft_saturate_after_s,
                rtde_stall_after_s: self.rtde_stall_after_s,
                rtde_close_after_s: self.rtde_close_after_s,
                protective_stop_after_s: self.protective_stop_after_s,
            },
            seed: self.seed,
        })
    }
}

/// Runs `peghole emulate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    /// A year: any longer run of the emulator is a typo, and `Duration` cannot hold 1e300 s.
    const MAX_DURATION_S: f64 = 365.0 * 24.0 * 3600.0;
    let duration = match args.duration_s {
        None => None,
        Some(d) if d.is_finite() && d > 0.0 && d <= MAX_DURATION_S => {
            Some(Duration::from_secs_f64(d))
        }
        Some(d) => anyhow::bail!(
            "--duration-s must be a number of seconds in (0, {MAX_DURATION_S}] (a year), got {d:e}"
        ),
    };
    let config = args.config()?;
    let physics: Box<dyn ArmPhysics> = if args.kinematic {
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose()))
    } else {
        let scenario = match &args.scenario {
            Some(path) => Scenario::load(path)
                .with_context(|| format!("loading scenario {}", path.display()))?,
            None => Scenario::default(),
        };
        Box::new(
            SimArm::new(&scenario.sim_config(), args.seed)
                .context("building the simulated cell")?,
        )
    };
    let emulator = Emulator::start(config, physics).context("starting the emulator")?;
    let a = emulator.addresses();
    // One line on stdout once every port is bound: tests and scripts wait for it.
    println!(
        "peghole emulate: ready on {} (rtde {}, script {}/{}/{}, dashboard {}, netft udp {}, http {}, tcp {})",
        a.rtde.ip(),
        a.rtde.port(),
        a.primary.port(),
        a.secondary.port(),
        a.realtime.port(),
        a.dashboard.port(),
        a.netft_rdt.port(),
        a.netft_http.port(),
        a.netft_tcp.port()
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    rt.block_on(async {
        match duration {
            Some(d) => {
                let _ = tokio::time::timeout(d, tokio::signal::ctrl_c()).await;
            }
            None => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    });
    emulator.shutdown();
    Ok(ExitCode::SUCCESS)
}
