//! `peghole emulate`: serve the UR and Net F/T wire protocols (and, with `--sensor robotiq`,
//! the Robotiq FT 300 URCap's ports) on a loopback address, backed by the simulator (see the
//! `peghole-emulator` crate).

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;

use peghole_emulator::{
    ArmPhysics, Emulator, EmulatorConfig, FaultPlan, KinematicArm, LagStats, NetFtSettings,
    Personality, Ports, RTDE_STALL_EVERY_RANGE_S, RTDE_STALL_RANGE_S, SensorKind, SimArm,
};
use peghole_scenario::Scenario;
use peghole_ur_io::rtde::ControllerVersion;

/// The wrist sensor the emulated cell carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Sensor {
    /// ATI Net F/T box (UDP RDT, HTTP, TCP 49151).
    Ati,
    /// UR e-Series built-in sensor: RTDE `ft_raw_wrench` (controller 5.9+).
    Ur,
    /// Robotiq FT 300 URCap: ASCII stream on 63351, commands (`SET ZRO`) on 63350.
    Robotiq,
}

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
    /// Controller software version to report, MAJOR.MINOR.BUGFIX (default 5.12.2, or 3.15.7
    /// with --cb3). Major 3 (CB3, 125 Hz) or 5 (e-Series, 500 Hz), minor 0..=99, bugfix
    /// 0..=99999. RTDE variables follow it: below 5.9 `ft_raw_wrench` is NOT_FOUND.
    #[arg(long, value_name = "MAJOR.MINOR.BUGFIX")]
    pub controller_version: Option<String>,
    /// Wrist force/torque sensor to serve.
    #[arg(long, value_enum, default_value_t = Sensor::Ati)]
    pub sensor: Sensor,
    /// Use a kinematic arm (no contact mechanics, constant tool weight) instead of the rapier
    /// simulator: for wire-level tests and loop-timing benchmarks.
    #[arg(long)]
    pub kinematic: bool,
    /// Exit after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Show the emulated cell live (arm pose, sensor wrench, hole) over the Foxglove WebSocket
    /// protocol at IP:PORT, whoever drives it (docs/live.md); loopback only unless
    /// --allow-non-loopback.
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = peghole_live::DEFAULT_ADDR,
        value_parser = crate::cli::live::parse_addr,
    )]
    pub live: Option<std::net::SocketAddr>,
    /// With --live: wait for a viewer to subscribe before serving the robot's ports.
    #[arg(long, requires = "live")]
    pub live_wait: bool,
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
    /// Robotiq FT 300 stream port (with --sensor robotiq).
    #[arg(long, default_value_t = 63351)]
    pub robotiq_port: u16,
    /// Robotiq FT 300 command port (with --sensor robotiq).
    #[arg(long, default_value_t = 63350)]
    pub robotiq_command_port: u16,
    /// Net F/T RDT output rate, Hz (1..=7000).
    #[arg(long, default_value_t = 500)]
    pub netft_rate_hz: u32,
    /// Fault: probability (0..=1) of dropping each F/T sample: an RDT datagram (ati), a tuple
    /// (robotiq), or a fresh `ft_raw_wrench` (ur: the package repeats the previous one).
    #[arg(long, default_value_t = 0.0)]
    pub ft_drop_prob: f64,
    /// Fault: probability (0..=1) of corrupting each F/T sample: a 35-byte datagram (ati), an
    /// unparsable tuple (robotiq), a NaN component in `ft_raw_wrench` (ur).
    #[arg(long, default_value_t = 0.0)]
    pub ft_corrupt_prob: f64,
    /// Fault: delay every F/T datagram by this many ms.
    #[arg(long, default_value_t = 0.0)]
    pub ft_delay_ms: f64,
    /// Fault: stop the F/T stream this many seconds after the control program starts (ur:
    /// `ft_raw_wrench` freezes bit for bit while RTDE goes on; robotiq: the tuples stop, the
    /// connection stays open).
    #[arg(long)]
    pub ft_stall_after_s: Option<f64>,
    /// Fault: set the F/T saturation bit this many seconds after the control program starts.
    #[arg(long)]
    pub ft_saturate_after_s: Option<f64>,
    /// Fault: stop RTDE data this many seconds after the control program starts (for good,
    /// unless --rtde-stall-ms bounds it).
    #[arg(long)]
    pub rtde_stall_after_s: Option<f64>,
    /// Fault: each RTDE stall lasts this many ms (2..=10000); with --rtde-stall-every-s it
    /// repeats.
    #[arg(long)]
    pub rtde_stall_ms: Option<f64>,
    /// Fault: repeat the RTDE stall every this many seconds of the run (0.1..=86400, longer
    /// than the stall; needs --rtde-stall-ms). The first comes at --rtde-stall-after-s, or one
    /// period in.
    #[arg(long)]
    pub rtde_stall_every_s: Option<f64>,
    /// Fault: close RTDE connections this many seconds after the control program starts.
    #[arg(long)]
    pub rtde_close_after_s: Option<f64>,
    /// Fault: raise a protective stop this many seconds after the control program starts.
    #[arg(long)]
    pub protective_stop_after_s: Option<f64>,
}

/// Parses `--controller-version MAJOR.MINOR.BUGFIX` and checks its documented ranges.
fn controller_version(text: &str) -> anyhow::Result<ControllerVersion> {
    let parts: Vec<&str> = text.trim().split('.').collect();
    let [major, minor, bugfix] = parts[..] else {
        anyhow::bail!("--controller-version must be MAJOR.MINOR.BUGFIX (e.g. 5.8.0), got {text:?}");
    };
    let number = |what: &str, s: &str, max: u32| -> anyhow::Result<u32> {
        match s.parse::<u32>() {
            Ok(n) if n <= max => Ok(n),
            _ => anyhow::bail!(
                "--controller-version {what} must be a whole number in 0..={max}, got {s:?} in {text:?}"
            ),
        }
    };
    let major = number("major", major, 5)?;
    anyhow::ensure!(
        matches!(major, 3 | 5),
        "--controller-version major must be 3 (CB3) or 5 (e-Series), got {major} in {text:?}"
    );
    Ok(ControllerVersion {
        major,
        minor: number("minor", minor, 99)?,
        bugfix: number("bugfix", bugfix, 99_999)?,
        build: 0,
    })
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
        let rtde_stall_s = match self.rtde_stall_ms {
            None => None,
            Some(ms) => {
                let (lo, hi) = RTDE_STALL_RANGE_S;
                anyhow::ensure!(
                    ms.is_finite() && (lo * 1e3..=hi * 1e3).contains(&ms),
                    "--rtde-stall-ms must be within {}..={} ms, got {ms}",
                    lo * 1e3,
                    hi * 1e3
                );
                Some(ms / 1e3)
            }
        };
        if let Some(every) = self.rtde_stall_every_s {
            let (lo, hi) = RTDE_STALL_EVERY_RANGE_S;
            anyhow::ensure!(
                every.is_finite() && (lo..=hi).contains(&every),
                "--rtde-stall-every-s must be within {lo}..={hi} s, got {every}"
            );
            let Some(stall_s) = rtde_stall_s else {
                anyhow::bail!(
                    "--rtde-stall-every-s needs --rtde-stall-ms (how long each stall lasts)"
                );
            };
            anyhow::ensure!(
                every > stall_s,
                "--rtde-stall-every-s ({every} s) must be longer than --rtde-stall-ms ({} ms)",
                stall_s * 1e3
            );
        }
        let controller_version = self
            .controller_version
            .as_deref()
            .map(controller_version)
            .transpose()?;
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
                robotiq_stream: self.robotiq_port,
                robotiq_command: self.robotiq_command_port,
            },
            personality: if self.cb3 {
                Personality::Cb3
            } else {
                Personality::ESeries
            },
            controller_version,
            sensor: match self.sensor {
                Sensor::Ati => SensorKind::Ati,
                Sensor::Ur => SensorKind::Ur,
                Sensor::Robotiq => SensorKind::Robotiq,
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
                rtde_stall_s,
                rtde_stall_every_s: self.rtde_stall_every_s,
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
    let scenario = match &args.scenario {
        Some(path) => {
            Scenario::load(path).with_context(|| format!("loading scenario {}", path.display()))?
        }
        None => Scenario::default(),
    };
    // The live view starts first: a refused address stops here, before any port serves.
    let live_args = crate::cli::live::LiveArgs {
        live: args.live,
        live_wait: args.live_wait,
        allow_non_loopback: args.allow_non_loopback,
    };
    let mut meta = crate::cli::insert::run_meta(&scenario, "emulate", args.seed, None, true)?;
    meta.phase_names = vec!["emulate".to_owned()];
    let live = crate::cli::live::LiveView::start(&live_args, &meta)?;
    if let Some(view) = &live {
        view.wait(&std::sync::atomic::AtomicBool::new(false))?;
    }
    let physics: Box<dyn ArmPhysics> = if args.kinematic {
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose()))
    } else {
        Box::new(
            SimArm::new(&scenario.sim_config(), args.seed)
                .context("building the simulated cell")?,
        )
    };
    let emulator = Emulator::start(config, physics).context("starting the emulator")?;
    let a = emulator.addresses();
    let robotiq = match (a.robotiq_stream, a.robotiq_command) {
        (Some(s), Some(c)) => format!(", robotiq stream {}, command {}", s.port(), c.port()),
        _ => String::new(),
    };
    // One line on stdout once every port is bound: tests and scripts wait for it.
    println!(
        "peghole emulate: ready on {} (rtde {}, script {}/{}/{}, dashboard {}, netft udp {}, http {}, tcp {}{robotiq}; sensor {})",
        a.rtde.ip(),
        a.rtde.port(),
        a.primary.port(),
        a.secondary.port(),
        a.realtime.port(),
        a.dashboard.port(),
        a.netft_rdt.port(),
        a.netft_http.port(),
        a.netft_tcp.port(),
        match args.sensor {
            Sensor::Ati => "ati",
            Sensor::Ur => "ur",
            Sensor::Robotiq => "robotiq",
        }
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let stop_sampling = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        if let Some(view) = &live {
            let handle = view.handle();
            let (emulator, stop) = (&emulator, &stop_sampling);
            scope.spawn(move || show_cell(emulator, &handle, stop));
        }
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
        stop_sampling.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    if let Some(report) = crate::cli::live::finish(live, None)? {
        eprintln!(
            "peghole emulate: live view served {} clients, lost {} messages",
            report.live_clients, report.live_dropped
        );
    }
    // What the emulator owed and sent late, or skipped, because the host stalled it: the
    // warnings were rate-limited, this is the whole count.
    let lag = emulator.lag();
    for (ticker, s) in [
        ("controller (RTDE)", lag.controller),
        ("Net F/T RDT", lag.netft),
        ("Robotiq stream", lag.robotiq),
    ] {
        if s != LagStats::default() {
            eprintln!(
                "peghole emulate: {ticker} fell behind {} times (worst {:.1} ms late): {} periods sent late, {} skipped",
                s.late_wakeups,
                s.worst_late_s * 1e3,
                s.caught_up,
                s.skipped
            );
        }
    }
    emulator.shutdown();
    Ok(ExitCode::SUCCESS)
}

/// How often the live view samples the emulated cell: 100 Hz, above the view's 30 Hz.
const LIVE_SAMPLE_PERIOD: Duration = Duration::from_millis(10);

/// Feeds the live view the emulator's newest controller state (arm pose, raw wrench, commanded
/// speed) until `stop`: the cell as whoever drives it sees it.
fn show_cell(
    emulator: &Emulator,
    live: &peghole_live::LiveHandle,
    stop: &std::sync::atomic::AtomicBool,
) {
    let mut cycle = 0;
    let mut last_tick = None;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let s = emulator.snapshot();
        if last_tick != Some(s.tick) {
            last_tick = Some(s.tick);
            live.push(&peghole_log::CycleRecord {
                cycle,
                time_s: s.timestamp_s,
                wrench_raw_in_sensor: s.arm.wrench_raw_in_sensor,
                twist_cmd_in_base: s.target_tcp_speed,
                base_from_flange: peghole_spatial::pose_array(&s.arm.base_from_flange),
                ..peghole_log::CycleRecord::default()
            });
            cycle += 1;
        }
        std::thread::sleep(LIVE_SAMPLE_PERIOD);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn config(flags: &[&str]) -> anyhow::Result<EmulatorConfig> {
        let cli = Cli::try_parse_from(std::iter::once("emulate").chain(flags.iter().copied()))?;
        cli.args.config()
    }

    fn refusal(flags: &[&str]) -> String {
        format!("{:#}", config(flags).expect_err("refused"))
    }

    #[test]
    fn controller_versions_parse_within_their_ranges() {
        let v = config(&["--controller-version", "5.8.0"])
            .expect("5.8.0")
            .controller_version
            .expect("set");
        assert_eq!((v.major, v.minor, v.bugfix), (5, 8, 0));
        assert_eq!(config(&[]).expect("default").controller_version, None);
        for bad in [
            "4.0.0",
            "5.100.0",
            "5.8",
            "5.8.0.1",
            "5.-1.0",
            "x.y.z",
            "5.8.100000",
        ] {
            let e = refusal(&["--controller-version", bad]);
            assert!(e.contains("--controller-version"), "{bad}: {e}");
        }
    }

    #[test]
    fn periodic_rtde_stall_flags_are_checked_by_name() {
        let c = config(&["--rtde-stall-ms", "300", "--rtde-stall-every-s", "20"]).expect("soak");
        assert_eq!(c.faults.rtde_stall_s, Some(0.3));
        assert_eq!(c.faults.rtde_stall_every_s, Some(20.0));
        assert!(c.validate().is_ok());
        for (flags, name) in [
            (&["--rtde-stall-ms", "1"][..], "--rtde-stall-ms"),
            (&["--rtde-stall-ms", "20000"][..], "--rtde-stall-ms"),
            (&["--rtde-stall-ms", "NaN"][..], "--rtde-stall-ms"),
            (&["--rtde-stall-every-s", "5"][..], "--rtde-stall-every-s"),
            (
                &["--rtde-stall-ms", "300", "--rtde-stall-every-s", "0.2"][..],
                "--rtde-stall-every-s",
            ),
            (
                &["--rtde-stall-ms", "300", "--rtde-stall-every-s", "1e9"][..],
                "--rtde-stall-every-s",
            ),
        ] {
            let e = refusal(flags);
            assert!(e.contains(name), "{flags:?}: {e}");
        }
    }

    #[test]
    fn sensor_kinds_and_robotiq_ports_reach_the_config() {
        let c = config(&["--sensor", "robotiq", "--robotiq-port", "1234"]).expect("robotiq");
        assert_eq!(c.sensor, SensorKind::Robotiq);
        assert_eq!(c.ports.robotiq_stream, 1234);
        assert_eq!(c.ports.robotiq_command, 63350);
        assert_eq!(config(&[]).expect("default").sensor, SensorKind::Ati);
        assert_eq!(
            config(&["--sensor", "ur"]).expect("ur").sensor,
            SensorKind::Ur
        );
    }
}
