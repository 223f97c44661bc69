//! `peghole calibrate`: fit the wrist F/T sensor's calibration from static samples, or print a
//! pose plan to record them at.
//!
//! The input source is an enum ([`Source`]) so that later sources (`--sim`, `--robot`,
//! `--from-log`) only add a variant and a loader; the fit and the output ([`report_and_write`],
//! [`print_report`]) are shared.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use nalgebra::UnitQuaternion;
use peghole_ft_calib::{
    Calibration, CalibrationReport, FitOptions, Model, Sample, SampleSet, SamplesCsvError,
};
use peghole_log::Logger;

use crate::cli::calibrate_sources as sources;
use crate::cli::insert::RobotPorts;
use peghole_scenario::Scenario;
use peghole_task::calib_drive::DriveOptions;

/// Flags of `peghole calibrate`.
#[derive(Debug, Clone, clap::Args)]
#[command(group(clap::ArgGroup::new("driven").args(["sim", "robot"]).multiple(false)))]
pub struct Args {
    /// Static samples: CSV with a header row; columns found by name (extra columns ignored):
    /// tcp_rx,tcp_ry,tcp_rz (flange rotation vector in the base, rad, as UR reports it) and
    /// fx,fy,fz,tx,ty,tz (raw sensor reading in the sensor frame, N and N·m). tcp_x,tcp_y,tcp_z
    /// may be present and are not needed.
    #[arg(long, value_name = "FILE.csv", required_unless_present_any = ["plan", "sim", "from_log", "robot"], conflicts_with_all = ["sim", "from_log", "robot"])]
    pub samples: Option<PathBuf>,

    /// Calibrate the simulated cell: drive the simulated arm through a pose plan, record static
    /// samples, fit, and print identified vs. true parameters side by side.
    #[arg(long, conflicts_with_all = ["from_log", "robot"])]
    pub sim: bool,

    /// Calibrate on a UR controller at this address (with `--ft`): drive the arm from where it
    /// is parked through the pose plan (about that orientation: tilts up to 60°, turns about
    /// the tool axis up to ±90°, flange position held), hold each pose, average the raw
    /// readings, fit. Park it tool-down with nothing within a tool length of it.
    #[arg(
        long,
        value_name = "HOST",
        requires = "ft",
        conflicts_with = "from_log"
    )]
    pub robot: Option<String>,

    /// With --robot: the wrist sensor: HOST or ati:HOST (ATI Net F/T), ur (the e-Series
    /// built-in sensor, PolyScope 5.9+) or robotiq[:HOST[:PORT[:CMDPORT]]] (Robotiq FT 300
    /// URCap; default the --robot host, ports 63351 and 63350).
    #[arg(long, value_name = "SENSOR", requires = "robot", value_parser = crate::cli::insert::FtSpec::parse)]
    pub ft: Option<crate::cli::insert::FtSpec>,

    /// Re-run the calibration on the static samples a logged calibration run recorded.
    #[arg(long, value_name = "FILE.mcap")]
    pub from_log: Option<PathBuf>,

    /// With --sim: the scenario file (default: the built-in cell).
    #[arg(long, value_name = "FILE.toml", requires = "sim")]
    pub scenario: Option<PathBuf>,

    /// With --sim: the random seed (sensor noise).
    #[arg(long, default_value_t = 1, requires = "sim")]
    pub seed: u64,

    /// With --sim or --robot: number of static poses to record (the start included).
    #[arg(long, default_value_t = 24, requires = "driven")]
    pub poses: usize,

    /// With --sim or --robot: the run log to write (default: a timestamped file under ./runs/).
    #[arg(
        long,
        value_name = "FILE.mcap",
        requires = "driven",
        conflicts_with = "no_log"
    )]
    pub log: Option<PathBuf>,

    /// With --sim or --robot: write no run log.
    #[arg(long, requires = "driven")]
    pub no_log: bool,

    /// With --robot: the cell as taught (`peghole teach -o cell.toml`), for the sensor's
    /// origin in the flange: after the fit the controller's payload is set from the
    /// calibration's mass and centroid carried into the flange frame. Required unless
    /// `--keep-payload`: nothing physical comes from a built-in default.
    #[arg(long, value_name = "FILE", requires = "robot")]
    pub cell: Option<PathBuf>,

    /// With --robot: do not set the controller's payload after the fit; the integrator has
    /// set it (the report says so).
    #[arg(long, requires = "robot")]
    pub keep_payload: bool,

    /// With --robot: also write the static samples as a CSV (`--samples` format), to re-fit
    /// later without moving the arm again.
    #[arg(long, value_name = "FILE.csv", requires = "robot")]
    pub samples_out: Option<PathBuf>,

    /// With --robot: how the arm is driven.
    #[command(flatten)]
    pub drive: DriveArgs,

    /// With --robot: robot and sensor ports and stall limits.
    #[command(flatten)]
    pub ports: RobotPorts,
    /// The live view (docs/live.md), with --sim or --robot.
    #[command(flatten)]
    pub live: crate::cli::live::LiveArgs,
    /// The pace of --sim.
    #[command(flatten)]
    pub pace: crate::cli::live::PaceArgs,

    /// Model: the paper's (level base, mounting angle about the flange axis only), the full
    /// one (mounting rotation and base tilt), or auto (full only where an F-test needs it).
    #[arg(long, value_enum, default_value_t = ModelArg::Auto)]
    pub model: ModelArg,

    /// Print the result as JSON instead of the readable report.
    #[arg(long)]
    pub json: bool,

    /// Also write the result as JSON to FILE (atomically: nothing is written on failure).
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,

    /// Fit every sample by plain least squares, without outlier rejection.
    #[arg(long)]
    pub no_robust: bool,

    /// Print N flange orientations (rotation vectors, rad) that make the fit well-conditioned,
    /// instead of fitting.
    #[arg(long, value_name = "N", conflicts_with_all = ["samples", "sim", "from_log"])]
    pub plan: Option<usize>,
}

/// How `--robot` drives the arm through the plan (see [`DriveOptions`]).
#[derive(Debug, Clone, clap::Args)]
pub struct DriveArgs {
    /// Lift the flange straight up by this much before the first pose (and lower it back at
    /// the end), m.
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    pub lift_m: f64,
    /// Linear speed limit of the moves, m/s.
    #[arg(long, default_value_t = 0.05, value_name = "M/S")]
    pub max_speed: f64,
    /// Rotational speed limit of the moves, deg/s.
    #[arg(long, default_value_t = 20.0, value_name = "DEG/S")]
    pub max_rot_speed_deg: f64,
    /// Time held still at each pose before measuring, s.
    #[arg(long, default_value_t = 0.5, value_name = "S")]
    pub settle_s: f64,
    /// Averaging window at each pose, s.
    #[arg(long, default_value_t = 0.25, value_name = "S")]
    pub measure_s: f64,
    /// A move that has not arrived after this long stops the run, s.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    pub move_timeout_s: f64,
}

impl DriveArgs {
    /// The drive options for `poses` poses.
    pub fn options(&self, poses: usize) -> DriveOptions {
        DriveOptions {
            poses,
            lift_m: self.lift_m,
            max_speed_m_per_s: self.max_speed,
            max_rot_speed_rad_per_s: self.max_rot_speed_deg.to_radians(),
            settle_s: self.settle_s,
            measure_s: self.measure_s,
            move_timeout_s: self.move_timeout_s,
            ..DriveOptions::default()
        }
    }
}

/// `--model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    /// Level base, mounting angle θ about the flange z axis (Zou et al., eqs. 1–21).
    Paper,
    /// Full mounting rotation and gravity direction in the base.
    Full,
    /// Paper unless the residuals show the full model is needed.
    Auto,
}

impl From<ModelArg> for Model {
    fn from(m: ModelArg) -> Model {
        match m {
            ModelArg::Paper => Model::Paper,
            ModelArg::Full => Model::Full,
            ModelArg::Auto => Model::Auto,
        }
    }
}

/// Where the samples come from.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Source {
    /// A samples CSV (`--samples`).
    SamplesCsv(PathBuf),
    /// The simulated cell (`--sim`).
    Sim,
    /// A run log's `/calib/sample` channel (`--from-log`).
    Log(PathBuf),
    /// A robot driven through the plan (`--robot HOST --ft SENSOR`).
    Robot {
        /// Controller address.
        robot: String,
        /// The wrist sensor.
        ft: crate::cli::insert::FtSpec,
    },
}

impl Args {
    /// The fit options these flags ask for.
    pub fn fit_options(&self) -> FitOptions {
        FitOptions {
            model: self.model.into(),
            robust: !self.no_robust,
            ..FitOptions::default()
        }
    }

    /// The input source these flags name.
    pub fn source(&self) -> anyhow::Result<Source> {
        if let (Some(robot), Some(ft)) = (&self.robot, &self.ft) {
            return Ok(Source::Robot {
                robot: robot.clone(),
                ft: ft.clone(),
            });
        }
        match (&self.samples, self.sim, &self.from_log) {
            (Some(path), _, _) => Ok(Source::SamplesCsv(path.clone())),
            (None, true, _) => Ok(Source::Sim),
            (None, false, Some(path)) => Ok(Source::Log(path.clone())),
            (None, false, None) => bail!(
                "no input: give --samples FILE.csv, --sim or --from-log FILE.mcap (or --plan N \
                 for a pose plan)"
            ),
        }
    }
}

/// Runs `peghole calibrate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(n) = args.plan {
        print_plan(n, args.json)?;
        return Ok(ExitCode::SUCCESS);
    }
    let report = match args.source()? {
        Source::SamplesCsv(path) => {
            let samples = read_samples_file(&path)?;
            peghole_ft_calib::fit_set(&samples, &args.fit_options())
        }
        Source::Log(path) => {
            peghole_ft_calib::fit(&sources::samples_from_log(&path)?, &args.fit_options())
        }
        Source::Sim => return run_sim(&args),
        Source::Robot { robot, ft } => return run_robot(&args, &robot, &ft),
    }
    .context("calibration failed")?;
    report_and_write(&report, &args, None)?;
    Ok(ExitCode::SUCCESS)
}

/// `--sim`: calibrate the simulated cell, log the run, print identified vs. true.
fn run_sim(args: &Args) -> anyhow::Result<ExitCode> {
    let scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };
    let log_path = crate::cli::insert::log_path(args.log.as_deref(), args.no_log, "calibrate")?;
    let meta = crate::cli::insert::run_meta(&scenario, "calibrate --sim", args.seed, None, false)?;
    // Before anything moves: an address in use or not on loopback is refused here.
    let live = crate::cli::live::LiveView::start(&args.live, &meta)?;
    let logger = match &log_path {
        Some(path) => Some(
            Logger::create(path, &meta)
                .with_context(|| format!("creating the run log {}", path.display()))?,
        ),
        None => None,
    };
    let feeds = crate::cli::live::Feeds {
        log: logger.as_ref().map(Logger::handle),
        live: live.as_ref().map(crate::cli::live::LiveView::handle),
    };
    let stop = crate::cli::signals::StopSignals::install()?;
    let result = match live.as_ref().map(|v| v.wait(stop.flag())) {
        Some(Err(e)) => Err(e),
        _ => sources::calibrate_in_sim(
            &scenario,
            args.seed,
            args.poses,
            &args.fit_options(),
            &feeds,
            args.pace.effective(&args.live),
        ),
    };
    drop(feeds);
    let live = crate::cli::live::finish(live, logger.as_ref().map(Logger::handle).as_ref())?;
    // Finish the log whatever happened: the samples recorded so far are kept.
    if let Some(logger) = logger {
        let summary = logger.finish().context("finishing the run log")?;
        eprintln!("log: {}", summary.path.display());
    }
    let run = result?;
    if let Some(path) = &args.output {
        let text = report_json(&run.report)?;
        write_atomically(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        let mut value = serde_json::to_value(&run.report).context("cannot encode the report")?;
        let truth = serde_json::to_value(&run.truth).context("cannot encode the truth")?;
        if let serde_json::Value::Object(map) = &mut value {
            map.insert("truth".into(), truth);
            if let Some(serde_json::Value::Object(live)) =
                live.map(serde_json::to_value).transpose()?
            {
                map.extend(live);
            }
        }
        let mut text = serde_json::to_string_pretty(&value).context("cannot encode the report")?;
        text.push('\n');
        std::io::stdout()
            .lock()
            .write_all(text.as_bytes())
            .context("cannot write to stdout")?;
    } else {
        print_report(&run.report, false, Some(&run.truth))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `--robot`: drive the arm through the plan over the wire, log every cycle, fit, report.
fn run_robot(
    args: &Args,
    robot: &str,
    ft: &crate::cli::insert::FtSpec,
) -> anyhow::Result<ExitCode> {
    let config = crate::cli::insert::robot_config(&args.ports, robot, ft)?;
    let drive = args.drive.options(args.poses);
    drive.validate()?;
    // The plan is checked before anything connects: a bad --poses never moves the arm.
    peghole_ft_calib::plan_poses(args.poses).context("pose plan")?;
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::default(),
    };
    anyhow::ensure!(
        args.pace.pace.is_none(),
        "--pace is for simulated runs; a robot runs in real time"
    );
    match &args.cell {
        Some(path) => scenario
            .set_cell(Scenario::load_cell(path)?)
            .with_context(|| format!("the scenario with the cell of {}", path.display()))?,
        // Refused before anything connects: without the cell the sensor's origin in the
        // flange, and so the tool's centre of gravity there, would be the built-in tool's,
        // and a real arm must not be told a made-up payload (docs/protocols.md §2.5).
        None if !args.keep_payload => bail!(
            "calibrate --robot sets the controller's payload after the fit and needs the cell \
             for the sensor's origin in the flange: pass the taught cell (`--cell cell.toml`, \
             from `peghole teach`), or `--keep-payload` to leave the payload to the integrator"
        ),
        None => {}
    }
    let log_path = crate::cli::insert::log_path(args.log.as_deref(), args.no_log, "calibrate")?;
    let mut meta = crate::cli::insert::run_meta(&scenario, "calibrate --robot", 0, None, true)?;
    meta.phase_names = peghole_task::calib_drive::CalibPhase::NAMES
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
    // Before anything connects or moves: an address in use or not on loopback is refused here.
    let live = crate::cli::live::LiveView::start(&args.live, &meta)?;
    let logger = match &log_path {
        Some(path) => Some(
            Logger::create(path, &meta)
                .with_context(|| format!("creating the run log {}", path.display()))?,
        ),
        None => None,
    };
    let stop = crate::cli::signals::StopSignals::install()?;
    let _events_to_log =
        crate::cli::diagnostics::attach_run_log(logger.as_ref().map(Logger::handle));
    let feeds = crate::cli::live::Feeds {
        log: logger.as_ref().map(Logger::handle),
        live: live.as_ref().map(crate::cli::live::LiveView::handle),
    };
    let result = match live.as_ref().map(|v| v.wait(stop.flag())) {
        Some(Err(e)) => Err(e),
        _ => sources::calibrate_on_robot(&config, &drive, feeds.clone(), stop.flag()),
    }
    // The fit and the payload come while the plant (and its log) still stand, so that the
    // payload command is on `/log`; the arm is stopped by then.
    .and_then(|(samples, mut plant)| {
        let fit: Vec<Sample> = samples.iter().map(|s| s.sample).collect();
        let report =
            peghole_ft_calib::fit(&fit, &args.fit_options()).context("calibration failed")?;
        let payload = if args.keep_payload {
            sources::PayloadOut::not_sent(
                "--keep-payload: the controller keeps the payload the integrator set",
            )
        } else {
            let cal = &report.calibration;
            let p = sources::payload_from(cal, &scenario.flange_from_sensor(cal))?;
            let command = plant
                .set_payload(p)
                .context("setting the payload on the controller")?;
            sources::PayloadOut::sent(&p, command)
        };
        Ok((samples, report, payload))
    });

    drop(feeds);
    crate::cli::live::finish(live, logger.as_ref().map(Logger::handle).as_ref())?;
    // Finish the log whatever happened: every sample and cycle recorded so far is kept.
    let log_note = match logger {
        Some(logger) => {
            let summary = logger.finish().context("finishing the run log")?;
            eprintln!("log: {}", summary.path.display());
            format!(" (log: {})", summary.path.display())
        }
        None => String::new(),
    };
    let (samples, report, payload) =
        result.with_context(|| format!("calibration on the robot aborted{log_note}"))?;
    if let Some(path) = &args.samples_out {
        write_atomically(path, samples_csv(&samples).as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.output {
        let text = report_json(&report)?;
        write_atomically(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    if args.json {
        let mut value = serde_json::to_value(&report).context("cannot encode the report")?;
        if let serde_json::Value::Object(map) = &mut value {
            map.insert(
                "payload".into(),
                serde_json::to_value(&payload).context("cannot encode the payload")?,
            );
        }
        let mut text = serde_json::to_string_pretty(&value).context("cannot encode the report")?;
        text.push('\n');
        std::io::stdout()
            .write_all(text.as_bytes())
            .context("cannot write to stdout")?;
    } else {
        print_report(&report, false, None)?;
        println!("{}", payload.line());
    }
    Ok(ExitCode::SUCCESS)
}

/// Driven samples as a `--samples` CSV (flange pose as UR reports it, raw reading).
fn samples_csv(samples: &[peghole_task::calib_drive::DrivenSample]) -> String {
    let mut text = String::from("tcp_x,tcp_y,tcp_z,tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n");
    for s in samples {
        let p = s.base_from_flange.translation.vector;
        let rv = s.sample.base_from_flange_rotation.scaled_axis();
        let w = s.sample.wrench_raw_in_sensor.to_array();
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            p.x, p.y, p.z, rv.x, rv.y, rv.z, w[0], w[1], w[2], w[3], w[4], w[5]
        );
    }
    text
}

/// Writes `-o FILE` (if given) and prints the report (JSON with `--json`), with the true
/// calibration side by side when one is known (simulation).
pub fn report_and_write(
    report: &CalibrationReport,
    args: &Args,
    truth: Option<&Calibration>,
) -> anyhow::Result<()> {
    if let Some(path) = &args.output {
        let text = report_json(report)?;
        write_atomically(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print_report(report, args.json, truth)
}

/// Prints the report on stdout: JSON (`json`) or the readable form, with `truth` side by side.
pub fn print_report(
    report: &CalibrationReport,
    json: bool,
    truth: Option<&Calibration>,
) -> anyhow::Result<()> {
    let text = if json {
        report_json(report)?
    } else {
        format_report(report, truth)
    };
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to stdout")
}

/// The report as pretty JSON with a trailing newline.
pub fn report_json(report: &CalibrationReport) -> anyhow::Result<String> {
    let mut text = serde_json::to_string_pretty(report).context("cannot encode the report")?;
    text.push('\n');
    Ok(text)
}

/// The readable report.
pub fn format_report(report: &CalibrationReport, truth: Option<&Calibration>) -> String {
    let c = &report.calibration;
    let e = &report.std_err;
    let mut s = String::new();
    let _ = writeln!(s, "model: {} — {}", c.model().name(), report.model_reason);
    let _ = write!(s, "samples: {} used", report.samples_used);
    if report.outliers.is_empty() {
        let _ = writeln!(s, ", no outliers");
    } else {
        // A long recording can exclude thousands of rows: the readable report names the
        // first ones, `--json` and `-o` carry every index.
        let shown = report.outliers.len().min(REPORT_MAX_OUTLIER_ROWS);
        let rows: Vec<String> = report.outliers[..shown]
            .iter()
            .map(usize::to_string)
            .collect();
        let more = report.outliers.len() - shown;
        let _ = writeln!(
            s,
            ", {} outliers excluded (0-based data rows): {}{}",
            report.outliers.len(),
            rows.join(", "),
            if more > 0 {
                format!(", … and {more} more (all in --json)")
            } else {
                String::new()
            }
        );
    }
    let _ = writeln!(
        s,
        "{:<28} {:>36}   {:>30}{}",
        "parameter",
        "identified",
        "± std err",
        if truth.is_some() { "   true" } else { "" }
    );
    let row3 = |s: &mut String, name: &str, v: [f64; 3], se: [f64; 3], t: Option<[f64; 3]>| {
        let _ = write!(
            s,
            "{name:<28} [{:>10.5}, {:>10.5}, {:>10.5}]   [{:>8.2e}, {:>8.2e}, {:>8.2e}]",
            v[0], v[1], v[2], se[0], se[1], se[2]
        );
        if let Some(t) = t {
            let _ = write!(s, "   [{:.5}, {:.5}, {:.5}]", t[0], t[1], t[2]);
        }
        s.push('\n');
    };
    let row1 = |s: &mut String, name: &str, v: f64, se: f64, t: Option<f64>| {
        let _ = write!(s, "{name:<28} {v:>36.6}   {se:>30.2e}");
        if let Some(t) = t {
            let _ = write!(s, "   {t:.6}");
        }
        s.push('\n');
    };
    let bias = c.bias_in_sensor();
    row3(
        &mut s,
        "bias force (N)",
        bias.force.into(),
        e.bias_force,
        truth.map(|t| t.bias_in_sensor().force.into()),
    );
    row3(
        &mut s,
        "bias torque (N·m)",
        bias.torque.into(),
        e.bias_torque,
        truth.map(|t| t.bias_in_sensor().torque.into()),
    );
    row1(
        &mut s,
        "tool weight G (N)",
        c.gravity_n(),
        e.gravity_n,
        truth.map(Calibration::gravity_n),
    );
    row1(
        &mut s,
        "tool mass (kg)",
        c.mass_kg(),
        e.mass_kg,
        truth.map(Calibration::mass_kg),
    );
    row3(
        &mut s,
        "centroid in sensor (m)",
        (*c.centroid_in_sensor_m()).into(),
        e.centroid_m,
        truth.map(|t| (*t.centroid_in_sensor_m()).into()),
    );
    row1(
        &mut s,
        "mounting angle θ (deg)",
        c.mounting_angle_rad().to_degrees(),
        e.mounting_angle_rad.to_degrees(),
        truth.map(|t| t.mounting_angle_rad().to_degrees()),
    );
    let rpy = |q: &UnitQuaternion<f64>| {
        let (r, p, y) = q.euler_angles();
        [r.to_degrees(), p.to_degrees(), y.to_degrees()]
    };
    row3(
        &mut s,
        "R_SW roll/pitch/yaw (deg)",
        rpy(c.sensor_from_wrist()),
        e.rotation_sensor_from_wrist.map(f64::to_degrees),
        truth.map(|t| rpy(t.sensor_from_wrist())),
    );
    row3(
        &mut s,
        "gravity dir in base",
        c.gravity_dir_in_base().into_inner().into(),
        e.gravity_dir_in_base.unwrap_or([0.0; 3]),
        truth.map(|t| t.gravity_dir_in_base().into_inner().into()),
    );
    if let Some(g) = &report.paper_gravity {
        let _ = writeln!(
            s,
            "paper's G estimates (eq. 18): {:.5} N from z, {:.5} N from x/y; kept {:.5} N (θ fixed)",
            g.from_z_column_n, g.from_xy_columns_n, g.constrained_n
        );
    }
    let _ = writeln!(
        s,
        "residual RMS: force {:.5} N, torque {:.6} N·m",
        report.residual_rms_force_n, report.residual_rms_torque_nm
    );
    let _ = writeln!(
        s,
        "condition number {:.1}, gravity directions within {:.1}° of their mean",
        report.condition_number, report.gravity_spread_deg
    );
    for w in &report.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}

fn print_plan(n: usize, json: bool) -> anyhow::Result<()> {
    let plan = peghole_ft_calib::plan_poses(n).context("cannot plan poses")?;
    let mut text = String::new();
    if json {
        text = serde_json::to_string_pretty(&plan).context("cannot encode the plan")?;
        text.push('\n');
    } else {
        text.push_str("tcp_rx,tcp_ry,tcp_rz\n");
        for rv in &plan.flange_rotation_vectors_in_base {
            let _ = writeln!(text, "{:.6},{:.6},{:.6}", rv.x, rv.y, rv.z);
        }
        eprintln!(
            "{n} flange orientations (UR rotation vectors, rad; tool pointing down, tilted up to \
             {:.0}° and turned ±{:.0}° about its axis); full-model condition number {:.1}",
            peghole_ft_calib::PLAN_MAX_TILT_RAD.to_degrees(),
            peghole_ft_calib::PLAN_MAX_YAW_RAD.to_degrees(),
            plan.condition_number
        );
    }
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("cannot write to stdout")
}

/// Outlier rows the readable report lists before it says "and N more".
const REPORT_MAX_OUTLIER_ROWS: usize = 40;

/// Opens `--samples FILE.csv` and reads it with [`peghole_ft_calib::read_samples_csv`]; the
/// error names the file first (`FILE: data row 4 (line 6), column …`).
pub fn read_samples_file(path: &Path) -> anyhow::Result<SampleSet> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot read samples file {}", path.display()))?;
    // 1 MiB: few reads for a file of 10⁶ rows.
    let input = std::io::BufReader::with_capacity(1 << 20, file);
    peghole_ft_calib::read_samples_csv(input).map_err(|e| {
        let place = match &e {
            // The first line could not be read at all: the file, not a row, is at fault.
            SamplesCsvError::Read { row: None, .. }
            | SamplesCsvError::LineTooLong { row: None, .. } => {
                format!("cannot read samples file {}", path.display())
            }
            _ => path.display().to_string(),
        };
        anyhow::Error::new(e).context(place)
    })
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so
/// `path` is either left untouched or holds the complete new content.
pub(crate) fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
