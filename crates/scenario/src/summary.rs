//! The summary of one insertion as `peghole insert --json` prints it, and as the Python
//! package's `insert_sim` returns it.
//!
//! One struct, so the CLI and every embedder emit the same fields in the same order: a field
//! added here appears in both. It is built from the task's [`RunReport`] (what the program
//! measured) and, in simulation, the simulator's [`Diagnostics`] (the truth the program cannot
//! see: true depth, tilt, penetration). Fields are serialized in declaration order.

use std::path::PathBuf;

use peghole_ft_calib::Calibration;
use peghole_sim::Diagnostics;
use peghole_spatial::pose_array;
use peghole_task::{ContactStiffness, PhaseSpan, RunReport};
use serde::Serialize;

use crate::SimCalibration;

/// The `--json` summary of an insertion. `Extra` is flattened between `log` and
/// `final_pose_bits`: fields only some front ends have (the CLI's live view); `()` adds none.
#[derive(Debug, Clone, Serialize)]
pub struct InsertSummary<Extra: Serialize = ()> {
    /// The command that ran, e.g. `insert --sim`.
    pub command: String,
    /// Whether the peg reached the target depth.
    pub success: bool,
    /// What happened to the part: inserted, hole_not_found, jammed, wedged, over_force_abort,
    /// fault.
    pub outcome: &'static str,
    /// Why the run failed, if it did.
    pub failure: Option<String>,
    /// Insertion depth: the tip's depth below where it met the surface (from the measured
    /// flange pose), m.
    pub final_depth_m: f64,
    /// The tip's depth below the taught hole entry, m.
    pub final_tip_depth_m: f64,
    /// Where the tip first met a surface, m below the taught entry; `None`: no contact.
    pub surface_depth_m: Option<f64>,
    /// Time spent searching for the hole, s.
    pub search_time_s: f64,
    /// The simulator's true tip depth (the wrist deflection makes it differ), m; sim only.
    pub true_depth_m: Option<f64>,
    /// Largest compensated external force magnitude, N.
    pub max_force_n: f64,
    /// Plant time of that largest force, s.
    pub max_force_time_s: f64,
    /// Compensated external force magnitude at the end, N.
    pub final_force_n: f64,
    /// Largest external torque about the peg tip, N·m.
    pub max_torque_at_tip_nm: f64,
    /// The simulator's true final tilt of the peg from the hole axis, deg; sim only.
    pub final_tilt_deg: Option<f64>,
    /// The simulator's deepest contact penetration over the run, m; sim only.
    pub max_penetration_m: Option<f64>,
    /// The phases the run went through, with their plant times.
    pub phases: Vec<PhaseSpan>,
    /// Plant time of the run (simulated time in `--sim`), s.
    pub sim_time_s: f64,
    /// Wall-clock time of the run, s.
    pub wall_time_s: f64,
    /// Plant time over wall time.
    pub realtime_factor: f64,
    /// Control cycles run.
    pub steps: u64,
    /// The run's seed (sensor noise, simulated cell).
    pub seed: u64,
    /// The calibration that compensated the run.
    pub calibration: CalibrationSummary,
    /// The run log, if one was written.
    pub log: Option<LogFileSummary>,
    /// Front-end specific fields, flattened in place.
    #[serde(flatten)]
    pub extra: Extra,
    /// Bit pattern of the final flange pose `[x, y, z, qx, qy, qz, qw]`, for determinism checks.
    pub final_pose_bits: [u64; 7],
    /// The normal contact stiffness measured at the first touch, N/m (`None`: no contact, or
    /// a fit that was not usable; `contact_stiffness.normal_rejected` says why).
    pub contact_stiffness_n_per_m: Option<f64>,
    /// `R²` of that fit (`None` with no contact or a non-finite fit).
    pub contact_stiffness_r2: Option<f64>,
    /// Samples in that fit.
    pub contact_stiffness_samples: Option<usize>,
    /// The rotational contact stiffness measured after the first touch, N·m/rad (`None`: not
    /// measured, `contact_stiffness.rotational_rejected` says why).
    pub contact_rotational_stiffness_nm_per_rad: Option<f64>,
    /// `R²` of that fit.
    pub contact_rotational_stiffness_r2: Option<f64>,
    /// Samples in that fit.
    pub contact_rotational_stiffness_samples: Option<usize>,
    /// Both fits, the stiffness the margins were checked against, the damping per axis at the
    /// contact and after the rotational probe, and each axis's phase margin.
    pub contact_stiffness: Option<ContactStiffness>,
}

/// Which calibration compensated the run, and (when simulated) how close it came to the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationSummary {
    /// `simulated`, or where the calibration came from (a file's path).
    pub source: String,
    /// Identified sensor mounting angle about the flange z axis, deg.
    pub mounting_angle_deg: f64,
    /// Identified tool mass, kg.
    pub mass_kg: f64,
    /// The simulated sensor's true mounting angle, deg; simulated calibration only.
    pub true_mounting_angle_deg: Option<f64>,
    /// The simulated tool's true mass, kg; simulated calibration only.
    pub true_mass_kg: Option<f64>,
    /// RMS force residual of the fit, N; simulated calibration only.
    pub residual_rms_force_n: Option<f64>,
}

impl CalibrationSummary {
    /// A calibration identified in the simulated cell, next to that cell's truth.
    pub fn simulated(s: &SimCalibration) -> Self {
        let c = &s.report.calibration;
        Self {
            source: "simulated".to_owned(),
            mounting_angle_deg: c.mounting_angle_rad().to_degrees(),
            mass_kg: c.mass_kg(),
            true_mounting_angle_deg: Some(s.truth.theta_rad.to_degrees()),
            true_mass_kg: Some(s.truth.mass_kg),
            residual_rms_force_n: Some(s.report.residual_rms_force_n),
        }
    }

    /// A calibration from elsewhere (a file, a caller), named `source`; no truth to compare.
    pub fn given(source: String, c: &Calibration) -> Self {
        Self {
            source,
            mounting_angle_deg: c.mounting_angle_rad().to_degrees(),
            mass_kg: c.mass_kg(),
            true_mounting_angle_deg: None,
            true_mass_kg: None,
            residual_rms_force_n: None,
        }
    }
}

/// The run log a run wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogFileSummary {
    /// The log file.
    pub path: PathBuf,
    /// Control cycles written.
    pub cycles_written: u64,
    /// Records dropped (the writer fell behind).
    pub dropped: u64,
}

impl<Extra: Serialize + Default> InsertSummary<Extra> {
    /// The summary of run `r`; `truth` is the simulator's ground truth (sim runs only); `extra`
    /// starts as its default (set it afterwards).
    pub fn new(
        command: &str,
        r: &RunReport,
        truth: Option<&Diagnostics>,
        calibration: CalibrationSummary,
        log: Option<LogFileSummary>,
        seed: u64,
    ) -> Self {
        let cs = r.contact_stiffness.as_ref();
        let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
        Self {
            command: command.to_owned(),
            success: r.success,
            outcome: r.outcome.name(),
            failure: r.failure.as_ref().map(ToString::to_string),
            final_depth_m: r.final_depth_m,
            final_tip_depth_m: r.final_tip_depth_m,
            surface_depth_m: r.surface_depth_m,
            search_time_s: r.search_time_s,
            true_depth_m: truth.map(|d| d.inserted_depth_m),
            max_force_n: r.max_force_n,
            max_force_time_s: r.max_force_time_s,
            final_force_n: r.final_force_n,
            max_torque_at_tip_nm: r.max_torque_at_tip_nm,
            final_tilt_deg: truth.map(|d| d.tilt_rad.to_degrees()),
            max_penetration_m: truth.map(|d| d.max_penetration_m),
            phases: r.phases.clone(),
            sim_time_s: r.plant_time_s,
            wall_time_s: r.wall_time_s,
            realtime_factor: r.plant_time_s / r.wall_time_s.max(1e-9),
            steps: r.steps,
            seed,
            calibration,
            log,
            extra: Extra::default(),
            final_pose_bits: pose_array(&r.final_base_from_flange).map(f64::to_bits),
            contact_stiffness_n_per_m: cs
                .filter(|c| c.normal_rejected.is_none())
                .map(|c| c.normal.stiffness),
            contact_stiffness_r2: finite(cs.map(|c| c.normal.r_squared)),
            contact_stiffness_samples: cs.map(|c| c.normal.samples),
            contact_rotational_stiffness_nm_per_rad: cs
                .filter(|c| c.rotational_rejected.is_none())
                .map(|c| c.rotational.stiffness),
            contact_rotational_stiffness_r2: finite(cs.map(|c| c.rotational.r_squared)),
            contact_rotational_stiffness_samples: cs.map(|c| c.rotational.samples),
            contact_stiffness: cs.cloned(),
        }
    }
}
