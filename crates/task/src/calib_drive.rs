//! Calibration on a moving arm: drive any [`Plant`] through a pose plan with `speedl`, hold each
//! pose still, average the raw readings, and hand the static samples to `ft-calib`.
//!
//! This is what `peghole calibrate --robot` runs over the wire, and it runs unchanged on the
//! simulator. The plan (`peghole_ft_calib::plan_poses`) is taken *relative to the orientation the arm
//! starts in*: pose 0 is the start, the others tilt the tool by up to 60° and turn it about its
//! own axis by up to ±90°, with the flange position held (after an optional straight lift).
//! Park the arm tool-down, with nothing within a tool length of it in any direction.
//!
//! Motion is a saturated proportional servo on the measured pose (rotation error as a rotation
//! vector in {B}, position error in {B}), converging to a tolerance; then a zero command, a
//! settling time, and the average of the readings over a measuring window. The sample keeps the
//! *measured* orientation, so the servo's tolerance does not enter the fit; a pose whose
//! orientation drifts while it is measured is refused as not static. Every exit — done, fault,
//! timeout, Ctrl-C — stops the arm.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use peghole_ft_calib::Sample;
use peghole_spatial::{Twist, Wrench};

use crate::plant::{Observation, Plant, PlantError};
use peghole_spatial::{approach, pose_error};

/// Phases of a calibration run, as logged (index = `CalibPhase as u8`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibPhase {
    /// Straight up from the start position.
    Lift,
    /// Servoing to the next pose.
    Move,
    /// Holding still before measuring.
    Settle,
    /// Averaging the readings.
    Measure,
    /// Back to the start orientation and position.
    Return,
}

impl CalibPhase {
    /// Logged phase names, in index order.
    pub const NAMES: [&'static str; 5] = ["lift", "move", "settle", "measure", "return"];
}

/// How the arm is driven through the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveOptions {
    /// Orientations in the plan (`peghole_ft_calib::plan_poses`), the start included.
    pub poses: usize,
    /// Straight lift along {B} +z before the first pose (and back down at the end), m.
    pub lift_m: f64,
    /// Linear speed limit, m/s.
    pub max_speed_m_per_s: f64,
    /// Rotational speed limit, rad/s.
    pub max_rot_speed_rad_per_s: f64,
    /// Linear deceleration the servo plans with, m/s²: the approach speed is capped at
    /// `√(a·e)` (half the braking distance margin), below `speedl`'s own acceleration limit.
    pub accel_m_per_s2: f64,
    /// Rotational deceleration the servo plans with, rad/s².
    pub rot_accel_rad_per_s2: f64,
    /// Servo gain, 1/s: commanded velocity = gain × error, saturated.
    pub gain_per_s: f64,
    /// A move is done when the position error is below this, m …
    pub tolerance_m: f64,
    /// … and the orientation error below this, rad.
    pub tolerance_rad: f64,
    /// Held still before measuring, s: the wrist and the sensor settle.
    pub settle_s: f64,
    /// Averaging window, s.
    pub measure_s: f64,
    /// A move that has not converged after this long is an error, s.
    pub move_timeout_s: f64,
    /// Largest orientation change allowed during the averaging window, rad.
    pub max_drift_rad: f64,
}

impl Default for DriveOptions {
    fn default() -> Self {
        Self {
            poses: 24,
            lift_m: 0.0,
            // Slow enough to stop within a few mm from a careful operator's reach of the
            // e-stop; calibration is not time-critical.
            max_speed_m_per_s: 0.05,
            max_rot_speed_rad_per_s: 0.35,
            accel_m_per_s2: 0.25,
            rot_accel_rad_per_s2: 1.0,
            // 4/s against a 30 ms speedl lag and 8 ms delay: loop gain crossover far below the
            // lag's corner, no overshoot.
            gain_per_s: 4.0,
            // Tight enough that the return leaves the arm where it was parked (a later task
            // may start from there), loose against the arm's 0.03 mm repeatability.
            tolerance_m: 0.1e-3,
            tolerance_rad: 0.05_f64.to_radians(),
            settle_s: 0.5,
            measure_s: 0.25,
            move_timeout_s: 30.0,
            max_drift_rad: 0.05_f64.to_radians(),
        }
    }
}

impl DriveOptions {
    /// Checks every option; the error names the bad one.
    pub fn validate(&self) -> Result<(), DriveError> {
        let positive = [
            ("max speed", self.max_speed_m_per_s),
            ("max rotational speed", self.max_rot_speed_rad_per_s),
            ("acceleration", self.accel_m_per_s2),
            ("rotational acceleration", self.rot_accel_rad_per_s2),
            ("servo gain", self.gain_per_s),
            ("position tolerance", self.tolerance_m),
            ("orientation tolerance", self.tolerance_rad),
            ("measuring window", self.measure_s),
            ("move timeout", self.move_timeout_s),
            ("drift limit", self.max_drift_rad),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(DriveError::Invalid(format!(
                    "{name} must be finite and > 0, got {v}"
                )));
            }
        }
        for (name, v) in [("lift", self.lift_m), ("settling time", self.settle_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(DriveError::Invalid(format!(
                    "{name} must be finite and ≥ 0, got {v}"
                )));
            }
        }
        if self.lift_m > 1.0 {
            return Err(DriveError::Invalid(format!(
                "lift {} m is more than 1 m: move the arm to a clear spot instead",
                self.lift_m
            )));
        }
        Ok(())
    }
}

/// Why a driven calibration stopped. The arm has been stopped in every case.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriveError {
    /// The options are unusable.
    #[error("{0}")]
    Invalid(String),
    /// The pose plan could not be made.
    #[error("making the pose plan")]
    Plan(#[from] peghole_ft_calib::CalibError),
    /// The plant faulted (stream stall, sensor or robot fault, lost connection, Ctrl-C).
    #[error("{phase}")]
    Plant {
        /// What the run was doing ("pose 3 of 24: move", …).
        phase: String,
        /// The plant's error.
        source: PlantError,
    },
    /// A move did not converge in time.
    #[error(
        "{what}: the arm did not reach the target within {timeout_s} s (still {error_deg:.2}° \
         and {error_mm:.2} mm away): blocked, or speed limits too low"
    )]
    Timeout {
        /// Which move ("pose 3 of 24: move", "lift", "return").
        what: String,
        /// Limit, s.
        timeout_s: f64,
        /// Remaining orientation error, deg.
        error_deg: f64,
        /// Remaining position error, mm.
        error_mm: f64,
    },
    /// The sensor's readings stayed older than the measuring window.
    #[error(
        "pose {pose}: no sensor reading newer than the measuring window arrived (the last was \
         {age_ms:.1} ms old): the F/T stream lags"
    )]
    StaleSensor {
        /// Plan index.
        pose: usize,
        /// Age of the last reading, ms.
        age_ms: f64,
    },
    /// The orientation changed while the readings were averaged.
    #[error(
        "pose {pose}: the arm was not still while measuring (orientation drifted {drift_deg:.3}°, \
         limit {limit_deg:.3}°)"
    )]
    NotStatic {
        /// Plan index.
        pose: usize,
        /// Drift over the window, deg.
        drift_deg: f64,
        /// Limit, deg.
        limit_deg: f64,
    },
}

/// A measuring window may take this many times its length in cycles while it waits for sensor
/// readings taken inside it.
const STALE_CYCLES_FACTOR: usize = 10;

/// One static sample and where it was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivenSample {
    /// The sample for `peghole_ft_calib::fit` (measured orientation, mean raw reading).
    pub sample: Sample,
    /// The measured flange pose at the middle of the averaging window.
    pub base_from_flange: Isometry3<f64>,
}

/// Everything a driven calibration sees, cycle by cycle (for logging).
pub trait DriveObserver {
    /// Every control cycle: its observation, the phase, and the twist commanded in it.
    fn cycle(&mut self, _obs: &Observation, _phase: CalibPhase, _twist: &Twist) {}
    /// A pose's averaged sample.
    fn sample(&mut self, _index: usize, _sample: &DrivenSample) {}
    /// A line for the operator.
    fn note(&mut self, _text: &str) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct Quiet;

impl DriveObserver for Quiet {}

/// The targets: the plan's orientations re-expressed about the start orientation
/// (`R_i · R_0ᵀ · R_start`), at `position`.
pub fn targets(
    start: &Isometry3<f64>,
    position: Vector3<f64>,
    poses: usize,
) -> Result<Vec<Isometry3<f64>>, DriveError> {
    let plan = peghole_ft_calib::plan_poses(poses)?;
    let rotations: Vec<UnitQuaternion<f64>> = plan
        .flange_rotation_vectors_in_base
        .iter()
        .map(|rv| UnitQuaternion::from_scaled_axis(*rv))
        .collect();
    let to_start = rotations[0].inverse() * start.rotation;
    Ok(rotations
        .iter()
        .map(|r| Isometry3::from_parts(position.into(), r * to_start))
        .collect())
}

/// Drives `plant` through the plan and returns one static sample per pose. The arm is stopped
/// on return, whatever happened.
pub fn collect_samples(
    plant: &mut dyn Plant,
    options: &DriveOptions,
    interrupt: Option<&AtomicBool>,
    observer: &mut dyn DriveObserver,
) -> Result<Vec<DrivenSample>, DriveError> {
    options.validate()?;
    let mut driver = Driver {
        plant,
        options,
        interrupt,
        observer,
    };
    let result = driver.run();
    // Stop on every path; a stop that fails after an earlier error does not hide that error.
    let stopped = driver.plant.stop();
    match (result, stopped) {
        (Ok(samples), Ok(())) => Ok(samples),
        (Ok(_), Err(source)) => Err(DriveError::Plant {
            phase: "stopping the arm".into(),
            source,
        }),
        (Err(e), _) => Err(e),
    }
}

struct Driver<'a> {
    plant: &'a mut dyn Plant,
    options: &'a DriveOptions,
    interrupt: Option<&'a AtomicBool>,
    observer: &'a mut dyn DriveObserver,
}

impl Driver<'_> {
    fn run(&mut self) -> Result<Vec<DrivenSample>, DriveError> {
        let first = self.observe("start")?;
        let start = first.base_from_flange;
        let lifted = start.translation.vector + Vector3::new(0.0, 0.0, self.options.lift_m);
        let targets = targets(&start, lifted, self.options.poses)?;
        let n = targets.len();
        if self.options.lift_m > 0.0 {
            self.observer.note(&format!(
                "lifting {:.0} mm before the first pose",
                self.options.lift_m * 1e3
            ));
            let up = Isometry3::from_parts(lifted.into(), start.rotation);
            self.move_to(&up, CalibPhase::Lift, "lift")?;
        }
        let mut samples = Vec::with_capacity(n);
        for (index, target) in targets.iter().enumerate() {
            let label = format!("pose {} of {n}", index + 1);
            self.move_to(target, CalibPhase::Move, &label)?;
            let sample = self.hold_and_measure(index, &label)?;
            self.observer.sample(index, &sample);
            samples.push(sample);
        }
        let up = Isometry3::from_parts(lifted.into(), start.rotation);
        self.move_to(&up, CalibPhase::Return, "return")?;
        if self.options.lift_m > 0.0 {
            self.move_to(&start, CalibPhase::Return, "return")?;
        }
        Ok(samples)
    }

    fn observe(&mut self, phase: &str) -> Result<Observation, DriveError> {
        if self.interrupt.is_some_and(|f| f.load(Ordering::Relaxed)) {
            return Err(DriveError::Plant {
                phase: phase.to_owned(),
                source: PlantError::Interrupted,
            });
        }
        self.plant.observe().map_err(|source| DriveError::Plant {
            phase: phase.to_owned(),
            source,
        })
    }

    fn command(&mut self, phase: &str, twist: &Twist) -> Result<(), DriveError> {
        self.plant
            .command(twist)
            .map_err(|source| DriveError::Plant {
                phase: phase.to_owned(),
                source,
            })
    }

    /// Servo to `target`; returns when within tolerance (the last command was a zero twist).
    fn move_to(
        &mut self,
        target: &Isometry3<f64>,
        phase: CalibPhase,
        label: &str,
    ) -> Result<(), DriveError> {
        let o = self.options;
        let what = format!("{label}: {}", CalibPhase::NAMES[phase as usize]);
        let mut started: Option<f64> = None;
        loop {
            let obs = self.observe(&what)?;
            let t0 = *started.get_or_insert(obs.time_s);
            let (position_error, rotation_error) = pose_error(&obs.base_from_flange, target);
            let done =
                position_error.norm() < o.tolerance_m && rotation_error.norm() < o.tolerance_rad;
            let twist = if done {
                Twist::zero()
            } else {
                Twist::new(
                    approach(
                        position_error,
                        o.gain_per_s,
                        o.accel_m_per_s2,
                        o.max_speed_m_per_s,
                    ),
                    approach(
                        rotation_error,
                        o.gain_per_s,
                        o.rot_accel_rad_per_s2,
                        o.max_rot_speed_rad_per_s,
                    ),
                )
            };
            self.command(&what, &twist)?;
            self.observer.cycle(&obs, phase, &twist);
            if done {
                return Ok(());
            }
            if obs.time_s - t0 > o.move_timeout_s {
                return Err(DriveError::Timeout {
                    what,
                    timeout_s: o.move_timeout_s,
                    error_deg: rotation_error.norm().to_degrees(),
                    error_mm: position_error.norm() * 1e3,
                });
            }
        }
    }

    /// Zero command for the settling time, then the mean reading over the measuring window.
    fn hold_and_measure(&mut self, index: usize, label: &str) -> Result<DrivenSample, DriveError> {
        let o = self.options;
        let period = self.plant.period_s();
        let settle_cycles = (o.settle_s / period).ceil() as usize;
        let measure_cycles = ((o.measure_s / period).ceil() as usize).max(1);
        let zero = Twist::zero();
        let what = format!("{label}: settle");
        for _ in 0..settle_cycles {
            let obs = self.observe(&what)?;
            self.command(&what, &zero)?;
            self.observer.cycle(&obs, CalibPhase::Settle, &zero);
        }
        let what = format!("{label}: measure");
        let mut sum = Wrench::zero();
        let mut first: Option<UnitQuaternion<f64>> = None;
        let mut middle = None;
        let mut drift = 0.0_f64;
        let mut window_start: Option<f64> = None;
        let (mut counted, mut cycles) = (0usize, 0usize);
        while counted < measure_cycles {
            let obs = self.observe(&what)?;
            self.command(&what, &zero)?;
            self.observer.cycle(&obs, CalibPhase::Measure, &zero);
            let start = *window_start.get_or_insert(obs.time_s);
            cycles += 1;
            // Only readings taken inside the window count: a late sensor stream would
            // otherwise average in readings from the move.
            if obs.time_s - obs.wrench_age_s < start {
                if cycles > STALE_CYCLES_FACTOR * measure_cycles {
                    return Err(DriveError::StaleSensor {
                        pose: index,
                        age_ms: obs.wrench_age_s * 1e3,
                    });
                }
                continue;
            }
            sum = sum + obs.wrench_raw_in_sensor;
            let r0 = *first.get_or_insert(obs.base_from_flange.rotation);
            drift = drift.max(r0.angle_to(&obs.base_from_flange.rotation));
            if counted == measure_cycles / 2 {
                middle = Some(obs.base_from_flange);
            }
            counted += 1;
        }
        if drift > o.max_drift_rad {
            return Err(DriveError::NotStatic {
                pose: index,
                drift_deg: drift.to_degrees(),
                limit_deg: o.max_drift_rad.to_degrees(),
            });
        }
        let n = measure_cycles as f64;
        let base_from_flange = middle.expect("at least one measuring cycle");
        Ok(DrivenSample {
            sample: Sample {
                base_from_flange_rotation: base_from_flange.rotation,
                wrench_raw_in_sensor: Wrench::new(sum.force / n, sum.torque / n),
            },
            base_from_flange,
        })
    }
}
