//! The sample sources of `peghole calibrate` beyond a CSV file: the simulated cell (`--sim`),
//! a robot driven through the plan over the wire (`--robot`) and a run log that recorded static
//! samples (`--from-log`).

use std::path::Path;

use anyhow::Context;
use nalgebra::{Quaternion, UnitQuaternion};
use peghole_ft_calib::{Calibration, CalibrationReport, FitOptions, Sample, Wrench};
use std::sync::atomic::AtomicBool;

use peghole_log::{CycleRecord, Level};

use crate::cli::live::Feeds;
use peghole_sim::Sim;
use peghole_spatial::Twist;

use peghole_robot::{Payload, PayloadCommand, RobotConfig, RobotPlant};
use peghole_scenario::Scenario;
use peghole_scenario::{CalibSimOptions, calib_sim};
use peghole_spatial::pose_array;
use peghole_task::Observation;
use peghole_task::calib_drive::{self, CalibPhase, DriveObserver, DriveOptions, DrivenSample};

/// The payload a robot run tells the controller, from a calibration: its mass, and its
/// centroid (identified in the sensor frame {S}) carried into the flange frame {W} through
/// the mounting (`flange_from_sensor`: the calibration's `R_SW` and the cell's sensor origin).
pub fn payload_from(
    calibration: &Calibration,
    flange_from_sensor: &nalgebra::Isometry3<f64>,
) -> anyhow::Result<Payload> {
    let cog = flange_from_sensor * nalgebra::Point3::from(*calibration.centroid_in_sensor_m());
    Payload::new(calibration.mass_kg(), [cog.x, cog.y, cog.z])
        .context("the calibration's tool is not a payload a UR arm can be told")
}

/// What a robot run did about the controller's payload, for the report (`payload` in
/// `--json`) and the table.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PayloadOut {
    /// The mass sent, kg; `None`: nothing was sent.
    pub mass_kg: Option<f64>,
    /// The centre of gravity sent, in the flange frame, m.
    pub cog_in_flange_m: Option<[f64; 3]>,
    /// The URScript function sent (`set_target_payload` or `set_payload`); `None`: none.
    pub command: Option<&'static str>,
    /// Why nothing was sent, when nothing was.
    pub not_set_because: Option<String>,
}

impl PayloadOut {
    /// `payload` was sent with `command`.
    pub fn sent(payload: &Payload, command: PayloadCommand) -> Self {
        PayloadOut {
            mass_kg: Some(payload.mass_kg),
            cog_in_flange_m: Some(payload.cog_in_flange_m),
            command: Some(command.name()),
            not_set_because: None,
        }
    }

    /// Nothing was sent, because of `reason` (also logged, so it is on `/log`).
    pub fn not_sent(reason: impl Into<String>) -> Self {
        let reason = reason.into();
        tracing::warn!(%reason, "payload not set on the controller");
        PayloadOut {
            mass_kg: None,
            cog_in_flange_m: None,
            command: None,
            not_set_because: Some(reason),
        }
    }

    /// One line for the readable report.
    pub fn line(&self) -> String {
        match (self.command, self.mass_kg, self.cog_in_flange_m) {
            (Some(command), Some(m), Some(c)) => format!(
                "payload      {command}({m:.4} kg, cog [{:.4}, {:.4}, {:.4}] m in the flange)",
                c[0], c[1], c[2]
            ),
            _ => format!(
                "payload      not set: {}",
                self.not_set_because.as_deref().unwrap_or("unknown")
            ),
        }
    }
}

/// A simulated calibration's result with the simulator's truth beside it.
pub struct SimCalibrationRun {
    /// The fit on the identified samples.
    pub report: CalibrationReport,
    /// The simulator's true sensor parameters, as a calibration of the same shape.
    pub truth: Calibration,
}

/// Drives the simulated arm through the pose plan, logs every static sample to `logger` (when
/// given), fits, and returns the fit with the truth.
pub fn calibrate_in_sim(
    scenario: &Scenario,
    seed: u64,
    poses: usize,
    fit_options: &FitOptions,
    feeds: &Feeds,
    pace: Option<f64>,
) -> anyhow::Result<SimCalibrationRun> {
    let config = scenario.sim_config();
    let mut sim = Sim::new(&config, seed).context("building the simulated cell")?;
    let options = CalibSimOptions {
        poses,
        ..CalibSimOptions::default()
    };
    feeds.log(
        Level::Info,
        &format!("simulated calibration: {poses} static poses"),
    );
    // Each pose takes its settling and averaging steps of simulated time.
    let pose_s = (options.settle_steps + options.average_steps) as f64 * config.solver.dt_s;
    let mut pacer = pace.map(crate::cli::live::Pacer::new);
    let mut index = 0u64;
    let cal = calib_sim::calibrate(&mut sim, &options, fit_options, |pose, wrench| {
        feeds.calib_sample(pose_array(pose), wrench.to_array());
        if feeds.live.is_some() {
            // One record per pose, so a viewer's 3D panel follows the arm from pose to pose.
            feeds.push(&CycleRecord {
                cycle: index,
                time_s: (index + 1) as f64 * pose_s,
                wrench_raw_in_sensor: wrench.to_array(),
                base_from_flange: pose_array(pose),
                ..CycleRecord::default()
            });
        }
        index += 1;
        if let Some(p) = &mut pacer {
            p.wait_for(index as f64 * pose_s);
        }
    })
    .context("simulated calibration")?;
    Ok(SimCalibrationRun {
        truth: calib_sim::truth_calibration(&cal.truth)
            .context("the simulator's truth is not a valid calibration")?,
        report: cal.report,
    })
}

/// Connects to the robot and the sensor, drives the arm through the plan and returns the static
/// samples with the plant (for the payload after the fit); every cycle and sample goes to
/// `log` (when given). The arm is stopped on return.
pub fn calibrate_on_robot(
    config: &RobotConfig,
    drive: &DriveOptions,
    log: Feeds,
    interrupt: &AtomicBool,
) -> anyhow::Result<(Vec<DrivenSample>, RobotPlant)> {
    let mut plant = RobotPlant::connect(config.clone()).with_context(|| {
        format!(
            "connecting to the robot at {} and {}",
            config.robot_host,
            config.sensor.describe()
        )
    })?;
    let mut observer = CycleLog {
        log,
        cycle: 0,
        t0: None,
        poses: drive.poses,
    };
    observer.note(&format!(
        "calibration on the robot: {} static poses, settle {} s, measure {} s",
        drive.poses, drive.settle_s, drive.measure_s
    ));
    let samples = calib_drive::collect_samples(&mut plant, drive, Some(interrupt), &mut observer)?;
    Ok((samples, plant))
}

/// Logs a driven calibration: every cycle on `/control/cycle`, samples on `/calib/sample`,
/// progress on `/log` and stderr.
struct CycleLog {
    log: Feeds,
    cycle: u64,
    t0: Option<f64>,
    poses: usize,
}

impl DriveObserver for CycleLog {
    fn cycle(&mut self, obs: &Observation, phase: CalibPhase, twist: &Twist) {
        let t0 = *self.t0.get_or_insert(obs.time_s);
        self.log.push(&CycleRecord {
            cycle: self.cycle,
            time_s: obs.time_s - t0,
            phase: phase as u8,
            wrench_raw_in_sensor: obs.wrench_raw_in_sensor.to_array(),
            twist_cmd_in_base: twist.to_array(),
            base_from_flange: pose_array(&obs.base_from_flange),
            ..CycleRecord::default()
        });
        self.cycle += 1;
    }

    fn sample(&mut self, index: usize, sample: &DrivenSample) {
        self.log.calib_sample(
            pose_array(&sample.base_from_flange),
            sample.sample.wrench_raw_in_sensor.to_array(),
        );
        let f = sample.sample.wrench_raw_in_sensor.force;
        self.note(&format!(
            "pose {} of {}: F = ({:.3}, {:.3}, {:.3}) N",
            index + 1,
            self.poses,
            f.x,
            f.y,
            f.z
        ));
    }

    fn note(&mut self, text: &str) {
        eprintln!("{text}");
        self.log.log(Level::Info, text);
    }
}

/// Reads the static samples a logged calibration run recorded (`/calib/sample`).
pub fn samples_from_log(path: &Path) -> anyhow::Result<Vec<Sample>> {
    let logged = peghole_log::read::calib_samples(path)
        .with_context(|| format!("reading calibration samples from {}", path.display()))?;
    anyhow::ensure!(
        !logged.is_empty(),
        "{} has a /calib/sample channel but no samples in it",
        path.display()
    );
    logged
        .iter()
        .enumerate()
        .map(|(row, s)| {
            let [_, _, _, qx, qy, qz, qw] = s.base_from_flange;
            let q = Quaternion::new(qw, qx, qy, qz);
            anyhow::ensure!(
                q.coords.iter().all(|c| c.is_finite()) && q.norm() > 0.5,
                "{}: calibration sample {row}: flange orientation {:?} is not a rotation",
                path.display(),
                [qx, qy, qz, qw]
            );
            let wrench = Wrench::from_array(s.wrench_raw_in_sensor);
            anyhow::ensure!(
                wrench.is_finite(),
                "{}: calibration sample {row}: non-finite wrench {:?}",
                path.display(),
                s.wrench_raw_in_sensor
            );
            Ok(Sample {
                base_from_flange_rotation: UnitQuaternion::from_quaternion(q),
                wrench_raw_in_sensor: wrench,
            })
        })
        .collect()
}
