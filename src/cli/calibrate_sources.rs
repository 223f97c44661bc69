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

use peghole_robot::{RobotConfig, RobotPlant};
use peghole_scenario::Scenario;
use peghole_scenario::{CalibSimOptions, calib_sim};
use peghole_spatial::pose_array;
use peghole_task::Observation;
use peghole_task::calib_drive::{self, CalibPhase, DriveObserver, DriveOptions, DrivenSample};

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
/// samples; every cycle and sample goes to `log` (when given). The arm is stopped on return.
pub fn calibrate_on_robot(
    config: &RobotConfig,
    drive: &DriveOptions,
    log: Feeds,
    interrupt: &AtomicBool,
) -> anyhow::Result<Vec<DrivenSample>> {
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
    Ok(samples)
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
