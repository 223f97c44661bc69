//! Scenario files: everything one insertion run needs — what the program believes about the
//! cell, the simulated cell, the controller and the task — in one TOML file with four tables,
//! `[cell]`, `[sim]`, `[controller]` and `[task]`.
//!
//! `[cell]` is the belief: the taught hole pose (any orientation), the peg tip and the sensor
//! origin on the flange. The task works from it alone, on a robot and in simulation, and a
//! robot run never takes it from anywhere else. `[sim]` is the simulated truth: the simulator
//! builds its hole where `[cell]` puts it, moved by `[sim.initial]`'s teaching error, and
//! starts the peg at `[sim.initial]`'s errors from the taught hole.
//!
//! Every table is `deny_unknown_fields` and `default`: a file gives only the keys it changes,
//! and a misspelt key is an error that names it. [`Scenario::default`] mirrors the paper's
//! experiment (peg Ø 25.0 mm, hole Ø 25.1 mm × 30 mm, wood μ 0.3, the paper's gains
//! `M = [1,1,1,0.1,0.1,0.1]`, `B = [160,160,160,6,6,6]`, `F_d = 10 N` along +z_tool, compliance
//! centre at the peg tip); `peghole insert --sim --print-scenario` prints it as a valid file.
//!
//! ```
//! use peghole_scenario::Scenario;
//!
//! let text = Scenario::default().to_toml().unwrap();
//! let back = Scenario::from_toml_str(&text).unwrap();
//! assert_eq!(back.task, Scenario::default().task);
//!
//! let err = Scenario::from_toml_str("[sim.geometry]\npeg_diameter_m = 0.0252\n").unwrap_err();
//! // The section is the error, the key its source (`{:#}` in anyhow prints both).
//! assert_eq!(err.to_string(), "invalid [sim] section");
//! let cause = std::error::Error::source(&err).unwrap().to_string();
//! assert!(cause.contains("geometry.hole_diameter_m"));
//! ```

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_admittance::AdmittanceConfig;
use peghole_ft_calib::Calibration;
use peghole_sim::SimConfig;
use serde::{Deserialize, Serialize};

use peghole_task::{
    CellFrames, CompliancePoint, InsertionError, InsertionSetup, TaskConfig, TaskConfigError,
    TaskGeometry,
};

/// A pose as a scenario file writes it: a translation and a rotation vector (axis × angle),
/// as a UR pendant shows `[x, y, z, rx, ry, rz]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation, m.
    pub translation_m: [f64; 3],
    /// Rotation vector, rad.
    pub rotation_vector_rad: [f64; 3],
}

impl PoseSpec {
    /// The pose as an isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation_m)),
            UnitQuaternion::from_scaled_axis(Vector3::from(self.rotation_vector_rad)),
        )
    }

    /// An isometry as a pose spec.
    pub fn from_isometry(pose: &Isometry3<f64>) -> Self {
        let t = pose.translation.vector;
        let r = pose.rotation.scaled_axis();
        Self {
            translation_m: [t.x, t.y, t.z],
            rotation_vector_rad: [r.x, r.y, r.z],
        }
    }

    fn is_finite(&self) -> bool {
        self.translation_m
            .iter()
            .chain(&self.rotation_vector_rad)
            .all(|v| v.is_finite())
    }
}

/// `[cell]`: what the program believes about the cell. `peghole teach` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellConfig {
    /// The hole entry frame in the robot base: origin at the centre of the entry, z along the
    /// bore axis into the hole; any orientation.
    pub hole_in_base: PoseSpec,
    /// The peg-tip frame {T} in the flange frame: origin at the tip centre, z along the peg
    /// axis out of the flange (into the hole once inserted).
    pub tip_in_flange: PoseSpec,
    /// The F/T sensor's measuring origin in the flange frame, m (from the mechanical drawing;
    /// the calibration identifies the rotation).
    pub sensor_origin_in_flange_m: [f64; 3],
}

impl Default for CellConfig {
    /// The default simulated cell's geometry: the hole 0.45 m in front of the base at 0.05 m,
    /// axis down; the tip and sensor where the default tool has them.
    fn default() -> Self {
        let sim = SimConfig::default();
        Self {
            hole_in_base: PoseSpec {
                translation_m: [0.45, 0.0, 0.05],
                rotation_vector_rad: [std::f64::consts::PI, 0.0, 0.0],
            },
            tip_in_flange: PoseSpec::from_isometry(&sim.flange_from_tip()),
            sensor_origin_in_flange_m: sim.sensor.origin_in_flange_m,
        }
    }
}

impl CellConfig {
    /// The taught hole frame in the base.
    pub fn base_from_hole(&self) -> Isometry3<f64> {
        self.hole_in_base.to_isometry()
    }

    /// The tip frame in the flange.
    pub fn flange_from_tip(&self) -> Isometry3<f64> {
        self.tip_in_flange.to_isometry()
    }

    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (key, pose) in [
            ("cell.hole_in_base", &self.hole_in_base),
            ("cell.tip_in_flange", &self.tip_in_flange),
        ] {
            if !pose.is_finite() {
                return Err(ScenarioError::Cell {
                    key,
                    problem: "every value must be a finite number".into(),
                });
            }
        }
        if !self.sensor_origin_in_flange_m.iter().all(|v| v.is_finite()) {
            return Err(ScenarioError::Cell {
                key: "cell.sensor_origin_in_flange_m",
                problem: "every value must be a finite number".into(),
            });
        }
        let tip = Vector3::from(self.tip_in_flange.translation_m).norm();
        if !(0.005..=2.0).contains(&tip) {
            return Err(ScenarioError::Cell {
                key: "cell.tip_in_flange.translation_m",
                problem: format!(
                    "the tip is {tip:.4} m from the flange; a peg tip is between 5 mm and 2 m from it"
                ),
            });
        }
        let hole = Vector3::from(self.hole_in_base.translation_m).norm();
        if hole > 5.0 {
            return Err(ScenarioError::Cell {
                key: "cell.hole_in_base.translation_m",
                problem: format!(
                    "the hole is {hole:.2} m from the base, beyond any UR arm's reach"
                ),
            });
        }
        Ok(())
    }
}

/// One run's complete configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// What the program believes about the cell: the taught hole, the tip, the sensor origin.
    /// The task's geometry comes from here alone.
    #[serde(default)]
    pub cell: CellConfig,
    /// The simulated cell (geometry, contact, tool, wrist, sensor truth, robot lag, initial
    /// errors). Ignored, apart from the geometry the task needs, on a real robot.
    #[serde(default)]
    pub sim: SimConfig,
    /// The admittance controller: gains, limits, `F_d`, control frame and the compliance point
    /// (`flange_from_control`, the peg tip by default). At run time the rotation of
    /// `flange_from_sensor` is replaced by the calibration's identified `R_SW`; its translation
    /// (the sensor origin, from the mechanical drawing) is used as given.
    #[serde(default = "default_controller")]
    pub controller: AdmittanceConfig,
    /// Phase thresholds, speeds and limits of the insertion task.
    #[serde(default)]
    pub task: TaskConfig,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            cell: CellConfig::default(),
            sim: SimConfig::default(),
            controller: default_controller(),
            task: TaskConfig::default(),
        }
    }
}

/// The paper's controller, with its frames placed where the default simulated cell has them:
/// the sensor at its true mounting and the compliance point at the peg tip (Whitney: a
/// compliance centre far above the tip jams the peg, docs/contact.md §11.4).
fn default_controller() -> AdmittanceConfig {
    let sim = SimConfig::default();
    AdmittanceConfig {
        flange_from_sensor: sim.flange_from_sensor(),
        flange_from_control: sim.flange_from_tip(),
        ..AdmittanceConfig::default()
    }
}

/// A scenario that cannot be read or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, has an unknown key, or a value of the wrong type. The TOML
    /// error names the key and shows the line.
    #[error("invalid scenario{}: {message}", origin_suffix(origin))]
    Parse {
        /// The file, if read from one.
        origin: Option<PathBuf>,
        /// The parser's message (line, column and key included).
        message: String,
    },
    /// A `[sim]` value is out of range.
    #[error("invalid [sim] section")]
    Sim(#[from] peghole_sim::SimError),
    /// A `[controller]` value is out of range.
    #[error("invalid [controller] section")]
    Controller(#[from] peghole_admittance::ConfigError),
    /// A `[task]` value is out of range.
    #[error("invalid [task] section")]
    Task(#[from] TaskConfigError),
    /// A `[cell]` value is unusable.
    #[error("invalid [cell] section: {key}: {problem}")]
    Cell {
        /// The key.
        key: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// The target depth cannot be reached in this hole.
    #[error(
        "task.target_depth_m = {target_depth_m} m must be less than sim.geometry.hole_depth_m = \
         {hole_depth_m} m (the peg bottoms out first)"
    )]
    TargetBelowBottom {
        /// `task.target_depth_m`.
        target_depth_m: f64,
        /// `sim.geometry.hole_depth_m`.
        hole_depth_m: f64,
    },
    /// The scenario could not be written as TOML.
    #[error("cannot write the scenario as TOML")]
    Serialize(#[from] toml::ser::Error),
}

fn origin_suffix(origin: &Option<PathBuf>) -> String {
    origin
        .as_ref()
        .map(|p| format!(" {}", p.display()))
        .unwrap_or_default()
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, Some(path))
    }

    /// Parses and validates scenario text.
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        Self::parse(text, None)
    }

    fn parse(text: &str, origin: Option<&Path>) -> Result<Self, ScenarioError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.map(Path::to_owned),
            message: e.to_string(),
        })?;
        scenario.validate()?;
        scenario.sync_sim_hole();
        Ok(scenario)
    }

    /// Replaces `[cell]` (a taught cell) and re-checks the whole scenario with it.
    pub fn set_cell(&mut self, cell: CellConfig) -> Result<(), ScenarioError> {
        self.cell = cell;
        self.sync_sim_hole();
        self.validate()
    }

    /// `[sim]`'s hole is always `[cell]`'s: the one place they are tied.
    fn sync_sim_hole(&mut self) {
        self.sim.hole_in_base = self.cell.base_from_hole();
    }

    /// The simulated cell as a run builds it: `[sim]` with its hole placed where `[cell]`
    /// says (the teaching error of `[sim.initial]` moves the true hole from there).
    pub fn sim_config(&self) -> SimConfig {
        SimConfig {
            hole_in_base: self.cell.base_from_hole(),
            ..self.sim.clone()
        }
    }

    /// Checks every section and the keys that tie them together; the error names the key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.cell.validate()?;
        self.sim_config().validate()?;
        self.controller.validate()?;
        // The documented ranges of every [controller] key (`AdmittanceConfig::check_ranges`).
        self.controller.check_ranges()?;
        self.task.validate()?;
        if self.task.target_depth_m >= self.sim.geometry.hole_depth_m {
            return Err(ScenarioError::TargetBelowBottom {
                target_depth_m: self.task.target_depth_m,
                hole_depth_m: self.sim.geometry.hole_depth_m,
            });
        }
        Ok(())
    }

    /// The cell as the task believes it, all from `[cell]`: the taught hole pose (any
    /// orientation), the peg tip and the sensor origin.
    pub fn cell_frames(&self) -> CellFrames {
        CellFrames {
            base_from_hole: self.cell.base_from_hole(),
            flange_from_tip: self.cell.flange_from_tip(),
            sensor_origin_in_flange_m: Vector3::from(self.cell.sensor_origin_in_flange_m),
        }
    }

    /// The compliance point at `[cell]`'s peg tip unless `[controller].flange_from_control` was
    /// moved off the built-in tip (a robot run must not keep the built-in tool's tip when the
    /// cell has another). The file format has no "unset" for that key, hence the comparison.
    fn compliance_point(&self) -> CompliancePoint {
        if self.controller.flange_from_control == default_controller().flange_from_control {
            CompliancePoint::Tip
        } else {
            CompliancePoint::InFlange(self.controller.flange_from_control)
        }
    }

    /// The controller configuration for a run: the scenario's, with the frames
    /// [`CellFrames::controller_config`] derives from `[cell]` and the calibration.
    pub fn controller_config(&self, calibration: &Calibration) -> AdmittanceConfig {
        self.cell_frames().controller_config(
            self.controller.clone(),
            self.compliance_point(),
            calibration,
        )
    }

    /// The sensor frame in the flange frame as a run uses it (see
    /// [`CellFrames::flange_from_sensor`]).
    pub fn flange_from_sensor(&self, calibration: &Calibration) -> Isometry3<f64> {
        self.cell_frames().flange_from_sensor(calibration)
    }

    /// The geometry the task works with (see [`CellFrames::task_geometry`]).
    pub fn task_geometry(&self, calibration: &Calibration) -> TaskGeometry {
        self.cell_frames().task_geometry(calibration)
    }

    /// Everything [`peghole_task::run_insertion`] needs for this scenario, with the sensor
    /// mounting from `calibration`, checked by [`InsertionSetup::new`].
    pub fn insertion_setup(
        &self,
        calibration: &Calibration,
    ) -> Result<InsertionSetup, InsertionError> {
        Ok(InsertionSetup::new(
            self.task.clone(),
            &self.cell_frames(),
            self.controller.clone(),
            self.compliance_point(),
            calibration,
        )?)
    }

    /// The scenario as a TOML document that [`Scenario::from_toml_str`] reads back.
    pub fn to_toml(&self) -> Result<String, ScenarioError> {
        Ok(toml::to_string_pretty(self)?)
    }

    /// Reads the `[cell]` table of a file: a whole scenario, or a file with only `[cell]` (what
    /// `peghole teach` writes). A file without a `[cell]` table is refused: a robot run must
    /// not fall back to a built-in hole.
    pub fn load_cell(path: &Path) -> Result<CellConfig, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_owned(),
            source,
        })?;
        let parse_error = |message: String| ScenarioError::Parse {
            origin: Some(path.to_owned()),
            message,
        };
        let table: toml::Table = toml::from_str(&text).map_err(|e| parse_error(e.to_string()))?;
        if !table.contains_key("cell") {
            return Err(parse_error(
                "no [cell] table (the taught hole): write one with `peghole teach`".into(),
            ));
        }
        // Every physical key must be in the file: a robot run takes nothing from a default.
        if let Some(cell) = table.get("cell").and_then(toml::Value::as_table) {
            for key in ["hole_in_base", "tip_in_flange", "sensor_origin_in_flange_m"] {
                if !cell.contains_key(key) {
                    return Err(parse_error(format!(
                        "[cell] has no `{key}`: a robot run needs every key of [cell] \
                         (`peghole teach` writes them all)"
                    )));
                }
            }
        }
        if table.len() > 1 {
            // A whole scenario: every table is checked, the [cell] included.
            return Ok(Self::parse(&text, Some(path))?.cell);
        }
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct CellOnly {
            cell: CellConfig,
        }
        let only: CellOnly = toml::from_str(&text).map_err(|e| parse_error(e.to_string()))?;
        only.cell.validate()?;
        Ok(only.cell)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error and its causes joined with ": ", as anyhow's `{:#}` prints them.
    fn chain(e: &dyn std::error::Error) -> String {
        let mut message = e.to_string();
        let mut cause = e.source();
        while let Some(c) = cause {
            message.push_str(": ");
            message.push_str(&c.to_string());
            cause = c.source();
        }
        message
    }

    #[test]
    fn default_is_valid_and_mirrors_the_paper() {
        let s = Scenario::default();
        s.validate().expect("the default scenario is valid");
        assert_eq!(s.controller.gains, peghole_admittance::Gains::paper());
        assert_eq!(
            s.controller.setpoint.wrench_desired().to_array(),
            [0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
        );
        // Compliance centre at the peg tip.
        assert_eq!(s.controller.flange_from_control, s.sim.flange_from_tip());
        let clearance = s.sim.geometry.hole_diameter_m - s.sim.geometry.peg_diameter_m;
        assert!((clearance - 1e-4).abs() < 1e-12);
    }

    #[test]
    fn the_compliance_point_follows_the_cells_tip_unless_moved() {
        let calibration = Calibration::paper(
            peghole_ft_calib::Wrench::zero(),
            10.0,
            Vector3::zeros(),
            0.0,
        )
        .expect("valid");
        let mut s = Scenario::default();
        s.cell.tip_in_flange.translation_m = [0.0, 0.0, 0.31];
        let c = s.controller_config(&calibration);
        assert_eq!(c.flange_from_control, s.cell.flange_from_tip());
        s.controller.flange_from_control = Isometry3::translation(0.0, 0.0, 0.15);
        let c = s.controller_config(&calibration);
        assert_eq!(
            c.flange_from_control,
            Isometry3::translation(0.0, 0.0, 0.15)
        );
    }

    #[test]
    fn printed_default_parses_back_equal() {
        let text = Scenario::default().to_toml().expect("serialises");
        let back = Scenario::from_toml_str(&text).expect("parses");
        assert_eq!(back.sim, Scenario::default().sim);
        assert_eq!(back.task, Scenario::default().task);
        assert_eq!(back.controller.gains, Scenario::default().controller.gains);
        // Poses go through a rotation vector: printing the parsed scenario again is a fixed
        // point, so a second round trip is exact.
        let again = Scenario::from_toml_str(&back.to_toml().expect("serialises")).expect("parses");
        assert_eq!(again, back);
    }

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(
            Scenario::from_toml_str("").expect("parses").task,
            TaskConfig::default()
        );
    }

    #[test]
    fn unknown_keys_are_named() {
        for (text, key) in [
            ("[task]\napproach_speed = 0.01\n", "approach_speed"),
            ("[sim.geometry]\npeg_diam_m = 0.02\n", "peg_diam_m"),
            ("[bogus]\nx = 1\n", "bogus"),
        ] {
            let err = chain(&Scenario::from_toml_str(text).expect_err(text));
            assert!(err.contains(key), "{err}");
        }
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases = [
            (
                "[sim.geometry]\nhole_diameter_m = -0.0251\n",
                "geometry.hole_diameter_m",
            ),
            (
                "[sim.geometry]\npeg_diameter_m = 0.0252\n",
                "geometry.hole_diameter_m",
            ),
            ("[task]\ncontact_force_n = -3.0\n", "task.contact_force_n"),
            ("[task]\ntarget_depth_m = 0.031\n", "task.target_depth_m"),
            (
                "[controller.gains]\nmass = [1,1,1,1,1,1]\ndamping = [1,1,0,1,1,1]\n",
                "gains.damping[2]",
            ),
            (
                "[controller.gains]\nmass = [1,1,1,1,1,1]\ndamping = [160,160,1e7,6,6,6]\n",
                "gains.damping[2] (z) = 10000000 N·s/m is outside its range 1 ..= 100000",
            ),
            (
                "[controller]\nforce_filter_time_constant_s = 5.0\n",
                "force_filter_time_constant_s = 5 s is outside its range",
            ),
        ];
        for (text, key) in cases {
            let err = chain(&Scenario::from_toml_str(text).expect_err(text));
            assert!(err.contains(key), "{text}: {err}");
        }
    }
}
