//! `peghole insert`: run the peg-in-hole task — in simulation (`--sim`) or on a robot
//! (`--robot HOST --ft SENSOR`) — and report the phase timeline, forces, depth and timing.
//!
//! In simulation the compensation comes from a simulated calibration run first (the same pose
//! plan and fit as on the robot), unless `--calibration FILE` gives one, so the whole chain —
//! calibration, compensation, task, admittance, plant — is exercised.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, bail};
use peghole_ft_calib::{Calibration, FitOptions};
use peghole_log::{LogSummary, Logger, RunMeta, SceneGeometry};

use nalgebra::{Isometry3, Vector3};
use peghole_log::LogSink;
use peghole_robot::{CountsSource, PayloadCommand, RobotConfig, RobotPlant, SensorConfig};

use crate::cli::calibrate_sources::{PayloadOut, payload_from};
use peghole_scenario::run_sim_insertion;
use peghole_scenario::{CalibSimOptions, calib_sim};
use peghole_scenario::{CalibrationSummary, InsertSummary, LogFileSummary, Scenario};
use peghole_spatial::pose_array;
use peghole_task::TaskGeometry;
use peghole_task::{Phase, RunReport, RunSink, run_insertion};

use crate::cli::live::{LiveArgs, LiveReport, LiveView, PaceArgs, RunSinks};

/// Flags of `peghole insert`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("plant").args(["sim", "robot"])))]
pub struct Args {
    /// Run against the simulator.
    #[arg(long)]
    pub sim: bool,
    /// Run on a UR controller at this address (with `--ft`).
    #[arg(long, value_name = "HOST", requires = "ft")]
    pub robot: Option<String>,
    /// The wrist sensor (with `--robot`): HOST or ati:HOST (an ATI Net F/T box), ur (the
    /// e-Series built-in sensor, PolyScope 5.9+), or robotiq[:HOST[:PORT[:CMDPORT]]] (a Robotiq
    /// FT 300 through its URCap; default the --robot host, ports 63351 and 63350).
    #[arg(long, value_name = "SENSOR", requires = "robot", value_parser = FtSpec::parse)]
    pub ft: Option<FtSpec>,
    /// Scenario file (TOML); the built-in default mirrors the paper's experiment.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// The cell as taught: a file with a `[cell]` table (`peghole teach -o cell.toml`) or a
    /// whole scenario. Required with `--robot`; in simulation it replaces the scenario's
    /// `[cell]` (the simulated hole is built there).
    #[arg(long, value_name = "FILE")]
    pub cell: Option<PathBuf>,
    /// Seed of the simulated sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed of the simulated calibration's sensor noise (default: `--seed`). A sweep
    /// calibrates once with its base seed: `peghole sweep --print-run` gives the value that
    /// replays one of its runs exactly.
    #[arg(long, value_name = "SEED", conflicts_with = "calibration")]
    pub calibration_seed: Option<u64>,
    /// Print a JSON summary instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Print the scenario (the default, or `--scenario`'s) as a valid scenario file and exit.
    #[arg(long)]
    pub print_scenario: bool,
    /// Compensate with this calibration (`peghole calibrate -o FILE.json`) instead of running
    /// a simulated calibration first. Required with `--robot`.
    #[arg(long, value_name = "FILE.json")]
    pub calibration: Option<PathBuf>,
    /// Write the run log here (default: `runs/insert-<UTC time>.mcap`).
    #[arg(long, value_name = "FILE.mcap", conflicts_with = "no_log")]
    pub log: Option<PathBuf>,
    /// Do not write a run log.
    #[arg(long)]
    pub no_log: bool,
    /// Robot and sensor ports (with `--robot`).
    #[command(flatten)]
    pub ports: RobotPorts,
    /// The live view (docs/live.md).
    #[command(flatten)]
    pub live: LiveArgs,
    /// The pace of a simulated run.
    #[command(flatten)]
    pub pace: PaceArgs,
    /// With `--robot`: do not set the controller's payload from the calibration; the
    /// integrator has set it (the report says so).
    #[arg(long, requires = "robot")]
    pub keep_payload: bool,
}

/// Runs `peghole insert`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };
    if args.print_scenario {
        print!("{}", scenario.to_toml()?);
        return Ok(ExitCode::SUCCESS);
    }
    let mut robot = match (&args.robot, &args.ft) {
        (Some(robot), Some(ft)) => Some(robot_config(&args.ports, robot, ft)?),
        _ => None,
    };
    if robot.is_none() && !args.sim {
        bail!("choose a plant: --sim (simulator) or --robot HOST --ft SENSOR");
    }
    if robot.is_some() && args.pace.pace.is_some() {
        bail!("--pace is for simulated runs; a robot runs in real time");
    }
    match &args.cell {
        Some(path) => {
            scenario
                .set_cell(Scenario::load_cell(path)?)
                .with_context(|| format!("the scenario with the cell of {}", path.display()))?;
        }
        None if args.robot.is_some() => bail!(
            "--robot refuses to start without the cell geometry (where the hole is, where the \
             tip is): teach the hole with `peghole teach --robot HOST -o cell.toml` (or \
             `--from-pose` with the pendant's pose) and pass `--cell cell.toml`"
        ),
        None => {}
    }

    let calibration = match (&args.calibration, &robot) {
        (Some(path), _) => CalibrationSource::File {
            path: path.clone(),
            calibration: Box::new(load_calibration(path)?),
        },
        (None, Some(_)) => bail!(
            "--robot refuses to start without a sensor calibration: run `peghole calibrate \
             --robot HOST --ft SENSOR -o cal.json` (or fit samples recorded at the poses of \
             `peghole calibrate --plan 24` with `peghole calibrate --samples FILE.csv -o \
             cal.json`) and pass `--calibration cal.json`"
        ),
        (None, None) => {
            simulated_calibration(&scenario, args.calibration_seed.unwrap_or(args.seed))?
        }
    };
    // The controller is told the tool before anything moves (set at connect), from the
    // calibration and the cell's mounting; `--keep-payload` leaves it to the integrator.
    let payload = match &mut robot {
        Some(config) if !args.keep_payload => {
            let cal = calibration.get();
            let p = payload_from(cal, &scenario.flange_from_sensor(cal))?;
            config.payload = Some(p);
            Some(p)
        }
        _ => None,
    };

    let command = if robot.is_some() {
        "insert --robot"
    } else {
        "insert --sim"
    };
    let log_path = log_path(args.log.as_deref(), args.no_log, "insert")?;
    let meta = run_meta(
        &scenario,
        command,
        args.seed,
        Some(calibration.get()),
        robot.is_some(),
    )?;
    // Before anything moves: an address in use or not on loopback is refused here.
    let live = LiveView::start(&args.live, &meta)?;
    let logger = match &log_path {
        Some(path) => Some(
            Logger::create(path, &meta)
                .with_context(|| format!("creating the run log {}", path.display()))?,
        ),
        None => None,
    };
    let log_handle = logger.as_ref().map(Logger::handle);
    let sink = LogSink {
        handle: log_handle.clone(),
        // A simulation is not real-time: wait for the logger rather than drop. A robot loop
        // never blocks on the log.
        lossless: robot.is_none(),
    };
    let pace = if robot.is_some() {
        None
    } else {
        args.pace.effective(&args.live)
    };
    let mut sinks = RunSinks::new(sink, live.as_ref(), pace);

    let stop = crate::cli::signals::StopSignals::install()?;
    let _events_to_log = crate::cli::diagnostics::attach_run_log(sinks.log.handle.clone());
    let mut payload_out = None;
    if robot.is_some() && args.keep_payload {
        payload_out = Some(PayloadOut::not_sent(
            "--keep-payload: the controller keeps the payload the integrator set",
        ));
    }
    let result = match live.as_ref().map(|v| v.wait(stop.flag())) {
        Some(Err(e)) => Err(e),
        _ => match &robot {
            Some(config) => run_robot(
                config,
                &scenario,
                calibration.get(),
                &mut sinks,
                stop.flag(),
            )
            .map(|(report, diagnostics, command)| {
                if let (Some(p), Some(command)) = (&payload, command) {
                    payload_out = Some(PayloadOut::sent(p, command));
                }
                (report, diagnostics)
            }),
            None => run_sim_insertion(
                &scenario,
                args.seed,
                calibration.get(),
                &mut sinks,
                Some(stop.flag()),
            )
            .map(|run| (run.report, Some(run.diagnostics)))
            .map_err(anyhow::Error::new),
        },
    };
    drop(sinks);
    let live = crate::cli::live::finish(live, log_handle.as_ref())?;
    drop(log_handle);
    // Finish the log whatever happened, so a failed or interrupted run is still readable.
    let summary = match logger {
        Some(logger) => Some(logger.finish().context("finishing the run log")?),
        None => None,
    };
    let (report, diagnostics) = match result {
        Ok(run) => run,
        Err(e) => {
            let log_note = summary
                .map(|s| format!(" (log: {})", s.path.display()))
                .unwrap_or_default();
            return Err(e.context(format!("insertion aborted{log_note}")));
        }
    };

    let mut out = insert_summary(
        command,
        &report,
        diagnostics.as_ref(),
        &calibration,
        summary.as_ref(),
        args.seed,
    );
    out.extra = CliExtra {
        payload: payload_out,
        live,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        print_table(&out, &report);
    }
    Ok(if report.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}

/// What `--ft` names: which wrist sensor, and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FtSpec {
    /// `HOST` or `ati:HOST`: an ATI Net F/T box.
    Ati {
        /// The box's address.
        host: String,
    },
    /// `ur`: the e-Series built-in sensor, over the robot's RTDE connection.
    Ur,
    /// `robotiq[:HOST[:PORT[:CMDPORT]]]`: the FT 300 URCap's stream and command ports.
    Robotiq {
        /// The URCap's host; `None`: the `--robot` host (the URCap runs on the controller).
        host: Option<String>,
        /// The stream port (63351).
        port: u16,
        /// The command port (63350).
        command_port: u16,
    },
}

impl FtSpec {
    /// Parses a `--ft` value. A plain host is an ATI box (as before the other sensors came);
    /// an IPv6 address goes in brackets (`ati:[fe80::1]`, `robotiq:[::1]:63351`).
    pub fn parse(value: &str) -> Result<FtSpec, String> {
        const FORMS: &str = "HOST or ati:HOST (ATI Net F/T), ur (e-Series built-in), \
                             robotiq[:HOST[:PORT[:CMDPORT]]] (Robotiq FT 300 URCap)";
        let value = value.trim();
        if value.is_empty() {
            return Err(format!("empty sensor; expected {FORMS}"));
        }
        let (kind, rest) = match value.split_once(':') {
            Some((kind, rest)) if !kind.starts_with('[') => (kind, Some(rest)),
            _ => (value, None),
        };
        match (kind, rest) {
            ("ur", None) => Ok(FtSpec::Ur),
            ("ur", Some(_)) => Err(format!(
                "--ft {value}: ur takes no host or port: the e-Series sensor is read over the \
                 robot's own RTDE connection (--robot)"
            )),
            ("robotiq", None) => Ok(FtSpec::Robotiq {
                host: None,
                port: peghole_ur_io::robotiq::STREAM_PORT,
                command_port: peghole_ur_io::robotiq::COMMAND_PORT,
            }),
            ("robotiq", Some(rest)) => {
                let (host, ports) = split_host(rest).map_err(|e| format!("--ft {value}: {e}"))?;
                let ports: Vec<&str> = match ports {
                    None => Vec::new(),
                    Some(p) => p.split(':').collect(),
                };
                if ports.len() > 2 {
                    return Err(format!(
                        "--ft {value}: too many fields; expected robotiq[:HOST[:PORT[:CMDPORT]]]"
                    ));
                }
                let port_at = |i: usize, default: u16, name: &str| match ports.get(i) {
                    None => Ok(default),
                    Some(p) => parse_port(p).map_err(|e| format!("--ft {value}: {name} {e}")),
                };
                Ok(FtSpec::Robotiq {
                    host: Some(host),
                    port: port_at(0, peghole_ur_io::robotiq::STREAM_PORT, "stream port")?,
                    command_port: port_at(1, peghole_ur_io::robotiq::COMMAND_PORT, "command port")?,
                })
            }
            ("ati", Some(rest)) => {
                match split_host(rest).map_err(|e| format!("--ft {value}: {e}"))? {
                    (host, None) => Ok(FtSpec::Ati { host }),
                    (_, Some(_)) => Err(format!(
                        "--ft {value}: ati takes a host only (the ports are --netft-port and \
                     --netft-http-port / --netft-tcp-port)"
                    )),
                }
            }
            ("ati", None) => Err("--ft ati: the box's host is missing (ati:HOST)".to_string()),
            (host, None) => match split_host(host).map_err(|e| format!("--ft {value}: {e}"))? {
                (host, None) => Ok(FtSpec::Ati { host }),
                (_, Some(_)) => Err(format!("--ft {value}: expected {FORMS}")),
            },
            (other, Some(_)) => Err(format!(
                "--ft {value}: unknown sensor kind {other:?}; expected {FORMS}"
            )),
        }
    }

    /// The plant's sensor configuration; `robot_host` is the Robotiq URCap's default host.
    fn sensor_config(&self, ports: &RobotPorts, robot_host: &str) -> SensorConfig {
        match self {
            FtSpec::Ati { host } => SensorConfig::NetFt {
                host: host.clone(),
                rdt_port: ports.netft_port,
                counts: match ports.netft_tcp_port {
                    Some(port) => CountsSource::Tcp { port },
                    None => CountsSource::Http {
                        port: ports.netft_http_port,
                    },
                },
                rate_hz: ports.netft_rate_hz,
            },
            FtSpec::Ur => SensorConfig::UrBuiltIn,
            FtSpec::Robotiq {
                host,
                port,
                command_port,
            } => SensorConfig::Robotiq {
                host: host.clone().unwrap_or_else(|| robot_host.to_owned()),
                stream_port: *port,
                command_port: *command_port,
            },
        }
    }
}

/// `HOST` or `[IPV6]`, then an optional `:rest`.
fn split_host(s: &str) -> Result<(String, Option<&str>), String> {
    let (host, rest) = if let Some(inner) = s.strip_prefix('[') {
        let (h, after) = inner
            .split_once(']')
            .ok_or_else(|| "an IPv6 address opened with '[' is not closed with ']'".to_owned())?;
        match after {
            "" => (h, None),
            _ => match after.strip_prefix(':') {
                Some(r) => (h, Some(r)),
                None => return Err(format!("unexpected {after:?} after ']'")),
            },
        }
    } else {
        match s.split_once(':') {
            Some((h, r)) => (h, Some(r)),
            None => (s, None),
        }
    };
    if host.is_empty() {
        return Err("the host is empty".into());
    }
    Ok((host.to_owned(), rest))
}

fn parse_port(p: &str) -> Result<u16, String> {
    match p.parse::<u16>() {
        Ok(0) => Err("0 is not a port to connect to".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("{p:?} is not a port number (1–65535)")),
    }
}

/// Ports of the robot controller and the sensor box (defaults: the standard ones; the
/// emulator can serve others).
#[derive(Debug, Clone, clap::Args)]
pub struct RobotPorts {
    /// RTDE port of the controller.
    #[arg(long, default_value_t = 30004)]
    pub rtde_port: u16,
    /// Script port the control program is uploaded to.
    #[arg(long, default_value_t = 30002)]
    pub script_port: u16,
    /// Dashboard port.
    #[arg(long, default_value_t = 29999)]
    pub dashboard_port: u16,
    /// Net F/T RDT (UDP) port.
    #[arg(long, default_value_t = 49152)]
    pub netft_port: u16,
    /// Net F/T HTTP port for the counts per unit.
    #[arg(long, default_value_t = 80, conflicts_with = "netft_tcp_port")]
    pub netft_http_port: u16,
    /// Read the counts per unit over the Net F/T TCP interface on this port instead of HTTP.
    #[arg(long)]
    pub netft_tcp_port: Option<u16>,
    /// An RTDE stall: no state package for this many control periods.
    #[arg(long, default_value_t = 5)]
    pub rtde_stall_cycles: u32,
    /// An F/T stall: the newest sensor reading older than this, ms. Default: five sensor
    /// periods and at least 10 ms (10 ms for an ATI box at 500 Hz and the e-Series sensor,
    /// 50 ms for the FT 300's 100 Hz).
    #[arg(long)]
    pub ft_stall_ms: Option<f64>,
    /// The Net F/T box's configured RDT output rate, Hz (its web page's "RDT Output Rate"):
    /// the default stall limit scales with it.
    #[arg(long, default_value_t = 500.0)]
    pub netft_rate_hz: f64,
    /// The controller-side watchdog of the uploaded program: it stops the arm when peghole's
    /// command updates arrive at less than this rate, Hz (50 Hz: 20 ms without an update).
    #[arg(long, default_value_t = 50.0)]
    pub watchdog_min_hz: f64,
    /// Run the control loop and its I/O threads at Linux SCHED_FIFO priority N (1–99; 80 is
    /// usual). Needs root, CAP_SYS_NICE or an rtprio limit; best on a PREEMPT_RT kernel.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
}

pub(crate) fn robot_config(
    ports: &RobotPorts,
    robot: &str,
    ft: &FtSpec,
) -> anyhow::Result<RobotConfig> {
    if let Some(ms) = ports.ft_stall_ms
        && !(ms.is_finite() && ms > 0.0)
    {
        bail!("--ft-stall-ms must be finite and > 0, got {ms}");
    }
    if !(ports.netft_rate_hz.is_finite()
        && ports.netft_rate_hz >= 1.0
        && ports.netft_rate_hz <= 7000.0)
    {
        bail!(
            "--netft-rate-hz must be within 1..=7000 (the box's RDT rate), got {}",
            ports.netft_rate_hz
        );
    }
    if ports.rtde_stall_cycles == 0 {
        bail!("--rtde-stall-cycles must be at least 1");
    }
    if !(ports.watchdog_min_hz.is_finite() && ports.watchdog_min_hz > 0.0) {
        bail!(
            "--watchdog-min-hz must be finite and > 0, got {}",
            ports.watchdog_min_hz
        );
    }
    let mut c = RobotConfig::new(robot, ft.sensor_config(ports, robot));
    c.rtde_stall_cycles = ports.rtde_stall_cycles;
    c.ft_stall_s = ports.ft_stall_ms.map(|ms| ms * 1e-3);
    c.program.watchdog_min_hz = ports.watchdog_min_hz;
    c.rt_priority = ports.rt_priority;
    c.rtde_port = ports.rtde_port;
    c.script_port = ports.script_port;
    c.dashboard_port = ports.dashboard_port;
    Ok(c)
}

/// The insertion over the wire: connect, run the same loop, and the plant stops the arm on
/// every exit path (`run_task` calls `stop`, and dropping the plant stops it again).
fn run_robot(
    config: &RobotConfig,
    scenario: &Scenario,
    calibration: &Calibration,
    sink: &mut dyn RunSink,
    interrupt: &AtomicBool,
) -> anyhow::Result<(
    RunReport,
    Option<peghole_sim::Diagnostics>,
    Option<PayloadCommand>,
)> {
    let mut plant = RobotPlant::connect(config.clone()).with_context(|| {
        format!(
            "connecting to the robot at {} and {}",
            config.robot_host,
            config.sensor.describe()
        )
    })?;
    let setup = scenario.insertion_setup(calibration)?;
    let report = run_insertion(&mut plant, &setup, calibration, sink, Some(interrupt))?;
    Ok((report, None, plant.payload_command()))
}

/// Where the compensation came from.
enum CalibrationSource {
    Simulated(Box<calib_sim::SimCalibration>),
    File {
        path: PathBuf,
        calibration: Box<Calibration>,
    },
}

impl CalibrationSource {
    fn get(&self) -> &Calibration {
        match self {
            CalibrationSource::Simulated(c) => &c.report.calibration,
            CalibrationSource::File { calibration, .. } => calibration,
        }
    }
}

/// Reads a calibration written by `peghole calibrate -o` (the calibration's JSON, possibly
/// with report fields around it).
pub fn load_calibration(path: &Path) -> anyhow::Result<Calibration> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading calibration {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("invalid calibration {}", path.display()))
}

/// Runs the simulated calibration on its own copy of the cell (the insertion starts from the
/// scenario's initial pose in a fresh one).
fn simulated_calibration(scenario: &Scenario, seed: u64) -> anyhow::Result<CalibrationSource> {
    let mut sim = peghole_sim::Sim::new(&scenario.sim_config(), seed)
        .context("building the simulated cell")?;
    let cal = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .context("simulated calibration")?;
    Ok(CalibrationSource::Simulated(Box::new(cal)))
}

/// The log file to write, creating `runs/` for the default name `runs/<command>-<UTC>.mcap`.
pub(crate) fn log_path(
    explicit: Option<&Path>,
    no_log: bool,
    command: &str,
) -> anyhow::Result<Option<PathBuf>> {
    if no_log {
        return Ok(None);
    }
    if let Some(path) = explicit {
        return Ok(Some(path.to_owned()));
    }
    let dir = PathBuf::from("runs");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(Some(
        dir.join(format!("{command}-{}.mcap", utc_timestamp())),
    ))
}

/// `YYYYMMDDTHHMMSSZ` for now, UTC (civil-from-days, H. Hinnant's algorithm).
fn utc_timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The log's run description. `calibration` is `None` for a calibration run, which has none yet
/// (the sensor frame is then the scenario's nominal mounting).
pub(crate) fn run_meta(
    scenario: &Scenario,
    command: &str,
    seed: u64,
    calibration: Option<&Calibration>,
    robot: bool,
) -> anyhow::Result<RunMeta> {
    let mut geometry = TaskGeometry {
        base_from_hole: scenario.cell.base_from_hole(),
        flange_from_tip: scenario.cell.flange_from_tip(),
        flange_from_sensor: Isometry3::from_parts(
            Vector3::from(scenario.cell.sensor_origin_in_flange_m).into(),
            scenario.sim.flange_from_sensor().rotation,
        ),
    };
    if let Some(calibration) = calibration {
        geometry = scenario.task_geometry(calibration);
    }
    let g = &scenario.sim.geometry;
    Ok(RunMeta {
        command: command.to_owned(),
        version: env!("CARGO_PKG_VERSION").to_owned(),
        seed: (!robot).then_some(seed),
        phase_names: Phase::names(),
        config_toml: scenario.to_toml()?,
        gains_json: serde_json::to_string(&scenario.controller.gains)?,
        calibration_json: match calibration {
            Some(c) => serde_json::to_string(c)?,
            None => String::new(),
        },
        scene: SceneGeometry {
            peg_radius_m: 0.5 * g.peg_diameter_m,
            peg_length_m: g.peg_length_m,
            hole_radius_m: 0.5 * g.hole_diameter_m,
            hole_depth_m: g.hole_depth_m,
            base_from_hole: pose_array(&geometry.base_from_hole),
            flange_from_sensor: pose_array(&geometry.flange_from_sensor),
            flange_from_tip: pose_array(&geometry.flange_from_tip),
        },
        // Simulated runs: deterministic files. Robot runs: wall-clock log times.
        time_offset_ns: if robot {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0)
        } else {
            0
        },
    })
}

/// The `--json` output: the shared insertion summary, with the live view's fields (`live_url`,
/// `live_clients`, `live_dropped`, `live_garbage_clients`) when `--live` ran.
type Summary = InsertSummary<CliExtra>;

/// The fields only the CLI's summary has, flattened into it.
#[derive(Debug, Default, serde::Serialize)]
struct CliExtra {
    /// What the controller was told about the tool (`--robot`); absent in simulation, so the
    /// simulated summary is the one the Python package's `insert_sim` returns.
    #[serde(skip_serializing_if = "Option::is_none")]
    payload: Option<PayloadOut>,
    /// The live view (`live_url`, `live_clients`, `live_dropped`, `live_garbage_clients`),
    /// with `--live`.
    #[serde(flatten)]
    live: Option<LiveReport>,
}

fn insert_summary(
    command: &str,
    r: &RunReport,
    truth: Option<&peghole_sim::Diagnostics>,
    cal: &CalibrationSource,
    log: Option<&LogSummary>,
    seed: u64,
) -> Summary {
    let calibration = match cal {
        CalibrationSource::Simulated(s) => CalibrationSummary::simulated(s),
        CalibrationSource::File { path, calibration } => {
            CalibrationSummary::given(path.display().to_string(), calibration)
        }
    };
    let log = log.map(|l| LogFileSummary {
        path: l.path.clone(),
        cycles_written: l.cycles_written,
        dropped: l.dropped,
    });
    InsertSummary::new(command, r, truth, calibration, log, seed)
}

/// The stiffness and gains lines of the table (docs/stiffness.md, "Reading a report").
fn print_stiffness(cs: &peghole_task::ContactStiffness) {
    let normal = match cs.normal_rejected {
        None => format!(
            "{:.3e} N/m (R² {:.3}, {} samples)",
            cs.normal.stiffness, cs.normal.r_squared, cs.normal.samples
        ),
        Some(why) => format!(
            "not usable ({why}, {} samples): the worst case's gains",
            cs.normal.samples
        ),
    };
    let rotation = match cs.rotational_rejected {
        None => format!(
            "{:.3e} N·m/rad (R² {:.3}, {} samples)",
            cs.rotational.stiffness, cs.rotational.r_squared, cs.rotational.samples
        ),
        Some(why) => format!("not measured ({why}, {} samples)", cs.rotational.samples),
    };
    println!("stiffness    {normal}; rotation {rotation}");
    let d = &cs.damping;
    let pm = cs
        .phase_margin_deg
        .iter()
        .map(|p| p.map_or("∞".to_owned(), |p| format!("{p:.0}°")))
        .collect::<Vec<_>>()
        .join(" ");
    println!(
        "gains        damping [{:.0} {:.0} {:.0}] N·s/m [{:.2} {:.2} {:.2}] N·m·s/rad \
         against {:.3e} N/m, {:.3e} N·m/rad; phase margins {pm}",
        d[0],
        d[1],
        d[2],
        d[3],
        d[4],
        d[5],
        cs.normal_checked_n_per_m,
        cs.rotational_checked_nm_per_rad
    );
}

fn print_table(s: &Summary, report: &RunReport) {
    println!("peghole {} (seed {})", s.command, s.seed);
    let c = &s.calibration;
    match (c.true_mounting_angle_deg, c.true_mass_kg) {
        (Some(theta), Some(mass)) => println!(
            "calibration  {}: θ {:.2}° (true {theta:.2}°), tool {:.4} kg (true {mass:.4} kg)",
            c.source, c.mounting_angle_deg, c.mass_kg
        ),
        _ => println!(
            "calibration  {}: θ {:.2}°, tool {:.4} kg",
            c.source, c.mounting_angle_deg, c.mass_kg
        ),
    }
    if let Some(p) = &s.extra.payload {
        println!("{}", p.line());
    }
    println!("phases");
    for p in &report.phases {
        println!("  {:<24} {:>8.3} s → {:>8.3} s", p.name, p.start_s, p.end_s);
    }
    println!(
        "peak force   {:.2} N at {:.3} s (compensated, at the sensor)",
        s.max_force_n, s.max_force_time_s
    );
    println!("final force  {:.2} N", s.final_force_n);
    let surface = match s.surface_depth_m {
        Some(d) => format!("surface met {:.2} mm below the taught entry", d * 1e3),
        None => "no surface met".to_owned(),
    };
    match (s.true_depth_m, s.final_tilt_deg) {
        (Some(depth), Some(tilt)) => println!(
            "depth        {:.2} mm measured below the surface, {:.2} mm true (tilt {tilt:.3}°); {surface}",
            s.final_depth_m * 1e3,
            depth * 1e3
        ),
        _ => println!(
            "depth        {:.2} mm measured below the surface; {surface}",
            s.final_depth_m * 1e3
        ),
    }
    if s.search_time_s > 0.0 {
        println!("search       {:.2} s", s.search_time_s);
    }
    if let Some(cs) = &s.contact_stiffness {
        print_stiffness(cs);
    }
    let outcome = s.outcome.replace('_', " ").to_uppercase();
    match &s.failure {
        None => println!("result       {outcome}"),
        Some(f) => println!("result       {outcome}: {f}"),
    }
    println!(
        "time         {:.3} s plant, {:.3} s wall ({:.1}× real time), {} steps",
        s.sim_time_s, s.wall_time_s, s.realtime_factor, s.steps
    );
    if let Some(l) = &s.log {
        println!(
            "log          {} ({} cycles, {} dropped)",
            l.path.display(),
            l.cycles_written,
            l.dropped
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robotiq(host: Option<&str>, port: u16, command_port: u16) -> FtSpec {
        FtSpec::Robotiq {
            host: host.map(str::to_owned),
            port,
            command_port,
        }
    }

    #[test]
    fn every_ft_form_parses() {
        let ati = |h: &str| FtSpec::Ati { host: h.into() };
        for (value, spec) in [
            ("192.168.1.1", ati("192.168.1.1")),
            ("netft.local", ati("netft.local")),
            ("ati:192.168.1.1", ati("192.168.1.1")),
            ("ati:[fe80::1]", ati("fe80::1")),
            ("[::1]", ati("::1")),
            ("ur", FtSpec::Ur),
            ("robotiq", robotiq(None, 63351, 63350)),
            ("robotiq:10.0.0.2", robotiq(Some("10.0.0.2"), 63351, 63350)),
            (
                "robotiq:10.0.0.2:40000",
                robotiq(Some("10.0.0.2"), 40000, 63350),
            ),
            (
                "robotiq:10.0.0.2:40000:40001",
                robotiq(Some("10.0.0.2"), 40000, 40001),
            ),
            ("robotiq:[::1]:40000", robotiq(Some("::1"), 40000, 63350)),
        ] {
            assert_eq!(FtSpec::parse(value), Ok(spec), "{value}");
        }
    }

    #[test]
    fn wrong_ft_forms_say_what_is_wrong() {
        for (value, needle) in [
            (
                "robotiq:host:notaport",
                "stream port \"notaport\" is not a port",
            ),
            (
                "robotiq:host:1:70000",
                "command port \"70000\" is not a port",
            ),
            ("robotiq:host:0", "0 is not a port"),
            ("robotiq:host:1:2:3", "too many fields"),
            ("robotiq::63351", "host is empty"),
            ("foo:x", "unknown sensor kind \"foo\""),
            ("ur:host", "ur takes no host"),
            ("ati", "host is missing"),
            ("ati:host:49152", "ati takes a host only"),
            ("", "empty sensor"),
            ("ati:[::1", "not closed"),
        ] {
            let e = FtSpec::parse(value).expect_err(value);
            assert!(e.contains(needle), "{value:?}: {e}");
        }
    }

    #[test]
    fn robotiq_defaults_to_the_robot_host_and_ati_keeps_its_ports() {
        let ports = RobotPorts {
            rtde_port: 30004,
            script_port: 30002,
            dashboard_port: 29999,
            netft_port: 49152,
            netft_http_port: 80,
            netft_tcp_port: Some(49151),
            rtde_stall_cycles: 5,
            ft_stall_ms: None,
            netft_rate_hz: 500.0,
            watchdog_min_hz: 50.0,
            rt_priority: None,
        };
        let c =
            robot_config(&ports, "ctl", &FtSpec::parse("robotiq").expect("form")).expect("config");
        assert_eq!(
            c.sensor,
            SensorConfig::Robotiq {
                host: "ctl".into(),
                stream_port: 63351,
                command_port: 63350
            }
        );
        assert_eq!(
            c.ft_stall_s, None,
            "derived from the sensor's rate at connect"
        );
        let c = robot_config(&ports, "ctl", &FtSpec::parse("box").expect("form")).expect("config");
        assert_eq!(
            c.sensor,
            SensorConfig::NetFt {
                host: "box".into(),
                rdt_port: 49152,
                counts: CountsSource::Tcp { port: 49151 },
                rate_hz: 500.0
            }
        );
        let bad = RobotPorts {
            netft_rate_hz: 0.0,
            ..ports.clone()
        };
        let e = robot_config(&bad, "ctl", &FtSpec::Ur)
            .expect_err("rate")
            .to_string();
        assert!(e.contains("--netft-rate-hz"), "{e}");
        let bad = RobotPorts {
            ft_stall_ms: Some(f64::NAN),
            ..ports
        };
        let e = robot_config(&bad, "ctl", &FtSpec::Ur)
            .expect_err("stall")
            .to_string();
        assert!(e.contains("--ft-stall-ms"), "{e}");
    }
}
