//! The calibration driver of `peghole-task` on the simulated cell: it identifies the
//! simulated sensor, waits for a lagging stream, stops on Ctrl-C and names bad options.
use std::sync::atomic::AtomicBool;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use peghole_ft_calib::Sample;
use peghole_scenario::SimPlant;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::{Twist, Wrench};
use peghole_task::calib_drive::{
    DriveError, DriveObserver, DriveOptions, DrivenSample, Quiet, collect_samples, targets,
};
use peghole_task::{Observation, Plant, PlantError};

/// A simulated cell with the flange parked 0.3 m above the hole: clear for every plan pose.
fn parked_plant() -> SimPlant {
    let config = SimConfig::default();
    let mut sim = Sim::new(&config, 3).expect("default cell");
    let park = Isometry3::from_parts(
        (sim.base_from_hole().translation.vector + Vector3::new(0.0, 0.0, 0.3)).into(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    sim.set_flange_pose(&park).expect("pose accepted");
    SimPlant::from_sim(sim)
}

fn fast() -> DriveOptions {
    DriveOptions {
        poses: 8,
        max_speed_m_per_s: 0.2,
        max_rot_speed_rad_per_s: 2.0,
        accel_m_per_s2: 1.0,
        rot_accel_rad_per_s2: 3.0,
        gain_per_s: 8.0,
        settle_s: 0.2,
        measure_s: 0.05,
        ..DriveOptions::default()
    }
}

#[test]
fn drives_the_simulated_arm_through_the_plan_and_identifies_the_sensor() {
    let mut plant = parked_plant();
    let start = plant.base_from_flange();
    let truth = plant.sim().truth();
    let options = fast();
    let mut samples_seen = 0;
    struct Count<'a>(&'a mut usize);
    impl DriveObserver for Count<'_> {
        fn sample(&mut self, _: usize, _: &DrivenSample) {
            *self.0 += 1;
        }
    }
    let samples = collect_samples(&mut plant, &options, None, &mut Count(&mut samples_seen))
        .expect("calibration run");
    assert_eq!(samples.len(), 8);
    assert_eq!(samples_seen, 8);
    // Each sample sits at its target orientation (within the servo tolerance).
    let goals = targets(&start, start.translation.vector, 8).expect("plan");
    for (s, goal) in samples.iter().zip(&goals) {
        let err = s.base_from_flange.rotation.angle_to(&goal.rotation);
        assert!(err < options.tolerance_rad * 1.5, "{err} rad");
    }
    // Back where it started.
    let end = plant.base_from_flange();
    assert!((end.translation.vector - start.translation.vector).norm() < 1e-3);
    assert!(end.rotation.angle_to(&start.rotation) < 0.5_f64.to_radians());

    let fit: Vec<Sample> = samples.iter().map(|s| s.sample).collect();
    let report =
        peghole_ft_calib::fit(&fit, &peghole_ft_calib::FitOptions::default()).expect("fits");
    let c = &report.calibration;
    assert!(
        (c.mass_kg() - truth.mass_kg).abs() < 2e-3,
        "{}",
        c.mass_kg()
    );
    assert!(
        (c.bias_in_sensor().force - truth.bias.force).norm() < 0.05,
        "{:?}",
        c.bias_in_sensor()
    );
    assert!((c.centroid_in_sensor_m() - truth.centroid_in_sensor).norm() < 2e-3);
}

/// The simulator with its sensor stream `delay` cycles late (as a lagging Net F/T stream
/// looks through `RobotPlant`: the newest reading, with its age).
struct LaggingSensor {
    inner: SimPlant,
    delay: usize,
    past: std::collections::VecDeque<Wrench>,
}

impl Plant for LaggingSensor {
    fn period_s(&self) -> f64 {
        self.inner.period_s()
    }
    fn observe(&mut self) -> Result<Observation, PlantError> {
        let mut obs = self.inner.observe()?;
        self.past.push_back(obs.wrench_raw_in_sensor);
        if self.past.len() > self.delay + 1 {
            self.past.pop_front();
        }
        let lag = self.past.len() - 1;
        obs.wrench_raw_in_sensor = self.past[0];
        obs.wrench_age_s = lag as f64 * self.inner.period_s();
        Ok(obs)
    }
    fn command(&mut self, twist: &Twist) -> Result<(), PlantError> {
        self.inner.command(twist)
    }
    fn stop(&mut self) -> Result<(), PlantError> {
        self.inner.stop()
    }
}

#[test]
fn a_lagging_sensor_stream_is_waited_for_not_averaged_in() {
    let mut plant = LaggingSensor {
        inner: parked_plant(),
        // 0.3 s late, longer than the 0.2 s settling time: the window's first readings
        // would come from the move.
        delay: 300,
        past: Default::default(),
    };
    let truth = plant.inner.sim().truth();
    let samples = collect_samples(&mut plant, &fast(), None, &mut Quiet).expect("calibration run");
    let fit: Vec<Sample> = samples.iter().map(|s| s.sample).collect();
    let report =
        peghole_ft_calib::fit(&fit, &peghole_ft_calib::FitOptions::default()).expect("fits");
    assert!(report.outliers.is_empty(), "{:?}", report.outliers);
    let c = &report.calibration;
    assert!(
        (c.mass_kg() - truth.mass_kg).abs() < 2e-3,
        "{}",
        c.mass_kg()
    );
    assert!((c.centroid_in_sensor_m() - truth.centroid_in_sensor).norm() < 2e-3);

    // A stream that never catches up is an error, not a sample.
    let mut stuck = LaggingSensor {
        inner: parked_plant(),
        delay: 100_000,
        past: Default::default(),
    };
    let err = collect_samples(&mut stuck, &fast(), None, &mut Quiet).unwrap_err();
    assert!(matches!(err, DriveError::StaleSensor { .. }), "{err}");
}

#[test]
fn ctrl_c_stops_the_run() {
    let mut plant = parked_plant();
    let flag = AtomicBool::new(true);
    let err = collect_samples(&mut plant, &fast(), Some(&flag), &mut Quiet).unwrap_err();
    assert!(
        matches!(
            err,
            DriveError::Plant {
                source: PlantError::Interrupted,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_move_that_cannot_converge_times_out() {
    let mut plant = parked_plant();
    let options = DriveOptions {
        max_rot_speed_rad_per_s: 1e-3,
        move_timeout_s: 0.2,
        ..fast()
    };
    let err = collect_samples(&mut plant, &options, None, &mut Quiet).unwrap_err();
    assert!(
        matches!(&err, DriveError::Timeout { what, .. } if what == "pose 2 of 8: move"),
        "{err}"
    );
}

#[test]
fn bad_options_are_named() {
    let mut plant = parked_plant();
    for (options, needle) in [
        (
            DriveOptions {
                max_speed_m_per_s: f64::NAN,
                ..fast()
            },
            "max speed",
        ),
        (
            DriveOptions {
                lift_m: -0.1,
                ..fast()
            },
            "lift",
        ),
        (
            DriveOptions {
                lift_m: 2.0,
                ..fast()
            },
            "more than 1 m",
        ),
    ] {
        let err = collect_samples(&mut plant, &options, None, &mut Quiet).unwrap_err();
        assert!(err.to_string().contains(needle), "{err}");
    }
    let err = collect_samples(
        &mut plant,
        &DriveOptions { poses: 2, ..fast() },
        None,
        &mut Quiet,
    )
    .unwrap_err();
    assert!(matches!(err, DriveError::Plan(_)), "{err}");
}
