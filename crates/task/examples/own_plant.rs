//! Your own plant, driven through the whole insertion task.
//!
//! This is the first thing to read when embedding peghole: a [`Plant`] written here, with no
//! simulator and no robot, and the task run on it to success. The plant is deliberately
//! simple so the contract stays visible:
//!
//! - the flange follows the commanded `speedl` twist exactly (no lag, no compliance);
//! - the peg meets the hole entry at a known depth and, inside the bore, feels a sliding
//!   friction of about 5 N against its motion along the hole axis (smoothed with `tanh` so it
//!   has no discontinuity at rest);
//! - the sensor reports what a real wrist sensor reports: the tool's weight and the bias
//!   (here from a known calibration) plus the external wrench, in the sensor frame.
//!
//! The task approaches at 5 mm/s, declares contact when the friction builds up at the entry,
//! hands over to the paper's admittance controller (F_d = 10 N along the tool axis), and ends
//! when the tip is 25 mm deep. Run it with `cargo run -p peghole-task --example own_plant`.

use std::process::ExitCode;

use peghole_task::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_task::{
    AdmittanceConfig, Calibration, CellFrames, CompliancePoint, InsertionSetup, Observation, Phase,
    Plant, PlantError, RunSink, Severity, TaskConfig, TaskGeometry, Twist, Wrench, run_insertion,
};

/// Control period, s: a UR e-Series runs RTDE at 500 Hz.
const PERIOD_S: f64 = 0.002;
/// Sliding friction inside the bore, N.
const FRICTION_N: f64 = 5.0;
/// Speed at which the friction reaches 76 % of its full value, m/s (the `tanh` smoothing).
const FRICTION_SPEED_M_PER_S: f64 = 0.001;

/// A flange that tracks the commanded twist perfectly, over a frictional bore.
struct FrictionBore {
    time_s: f64,
    base_from_flange: Isometry3<f64>,
    /// The last commanded twist: this plant's flange moves at exactly that.
    twist_in_base: Twist,
    geometry: TaskGeometry,
    /// What the sensor's bias and the tool's weight are; the plant adds them to the contact.
    sensor_truth: Calibration,
}

impl FrictionBore {
    /// The wrench the environment applies to the tool, in the sensor frame about its origin.
    fn external_wrench_in_sensor(&self) -> Wrench {
        let base_from_tip = self.base_from_flange * self.geometry.flange_from_tip;
        let hole_from_tip = self.geometry.base_from_hole.inverse() * base_from_tip;
        let depth_m = hole_from_tip.translation.vector.z;
        if depth_m <= 0.0 {
            return Wrench::zero(); // above the entry: free space
        }
        // Friction opposes the tip's motion along the hole axis.
        let axis_in_base = self.geometry.base_from_hole.rotation * Vector3::z();
        let speed_along_axis = self.twist_in_base.linear.dot(&axis_in_base);
        let friction_in_base =
            -axis_in_base * FRICTION_N * (speed_along_axis / FRICTION_SPEED_M_PER_S).tanh();
        // Applied at the tip: move it to the sensor origin and frame.
        let base_from_sensor = self.base_from_flange * self.geometry.flange_from_sensor;
        let force_in_sensor = base_from_sensor.rotation.inverse() * friction_in_base;
        let tip_in_sensor = (base_from_sensor.inverse() * base_from_tip)
            .translation
            .vector;
        Wrench::new(force_in_sensor, tip_in_sensor.cross(&force_in_sensor))
    }
}

impl Plant for FrictionBore {
    fn period_s(&self) -> f64 {
        PERIOD_S
    }

    fn observe(&mut self) -> Result<Observation, PlantError> {
        // Advance one period under the last command (a real plant would wait for its robot).
        self.time_s += PERIOD_S;
        let v = self.twist_in_base;
        self.base_from_flange.translation.vector += v.linear * PERIOD_S;
        self.base_from_flange.rotation =
            UnitQuaternion::from_scaled_axis(v.angular * PERIOD_S) * self.base_from_flange.rotation;
        let raw = self
            .sensor_truth
            .predicted_raw_in_sensor(&self.base_from_flange.rotation)
            + self.external_wrench_in_sensor();
        Ok(Observation {
            time_s: self.time_s,
            base_from_flange: self.base_from_flange,
            wrench_raw_in_sensor: raw,
            wrench_age_s: 0.0,
        })
    }

    fn command(&mut self, twist_cmd_in_base: &Twist) -> Result<(), PlantError> {
        self.twist_in_base = *twist_cmd_in_base;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.twist_in_base = Twist::zero();
        Ok(())
    }
}

/// Prints each phase as the task enters it.
struct PrintPhases;

impl RunSink for PrintPhases {
    fn phase_changed(&mut self, cycle: u64, _phase: Phase, severity: Severity, message: &str) {
        println!("cycle {cycle:>5} [{severity:?}] {message}");
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        Err(e) => {
            // Each error in the chain once: what failed, then why.
            let mut message = e.to_string();
            let mut cause = e.source();
            while let Some(c) = cause {
                message.push_str(&format!(": {c}"));
                cause = c.source();
            }
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<bool, Box<dyn std::error::Error>> {
    // The hole entry 0.3 m in front of the base, its axis pointing down; the flange points
    // down too, the peg tip 0.1 m beyond it, the sensor at the flange.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let cell = CellFrames {
        base_from_hole: Isometry3::from_parts(Translation3::new(0.3, 0.0, 0.0), down),
        flange_from_tip: Isometry3::translation(0.0, 0.0, 0.1),
        sensor_origin_in_flange_m: Vector3::zeros(),
    };
    // A 1 kg tool whose centre of mass is 5 cm down the sensor axis, a little bias; in a real
    // cell this comes from `peghole calibrate`.
    let calibration = Calibration::paper(
        Wrench::from_array([0.4, -0.2, 1.5, 0.01, 0.02, -0.005]),
        9.806_65,
        Vector3::new(0.0, 0.0, 0.05),
        0.0,
    )?;
    // The sensor frame (origin from the cell, rotation from the calibration) and the compliance
    // point at the peg tip are derived here, and the configuration is checked once.
    let setup = InsertionSetup::new(
        TaskConfig::default(),
        &cell,
        AdmittanceConfig::default(),
        CompliancePoint::Tip,
        &calibration,
    )?;

    // Start with the tip 10 mm above the entry.
    let mut plant = FrictionBore {
        time_s: 0.0,
        base_from_flange: Isometry3::from_parts(Translation3::new(0.3, 0.0, 0.11), down),
        twist_in_base: Twist::zero(),
        geometry: *setup.geometry(),
        sensor_truth: calibration.clone(),
    };
    let report = run_insertion(&mut plant, &setup, &calibration, &mut PrintPhases, None)?;

    println!("phases:");
    for span in &report.phases {
        println!(
            "  {:<24} {:>7.3} s .. {:>7.3} s",
            span.name, span.start_s, span.end_s
        );
    }
    println!(
        "{} after {} cycles ({:.2} s of plant time): depth {:.2} mm, peak force {:.1} N",
        if report.success { "inserted" } else { "failed" },
        report.steps,
        report.plant_time_s,
        report.final_depth_m * 1e3,
        report.max_force_n,
    );
    if let Some(failure) = &report.failure {
        println!("failure: {failure}");
    }
    Ok(report.success)
}
