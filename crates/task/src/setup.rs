//! What an insertion runs with, derived and checked once: [`InsertionSetup::new`] takes the cell
//! as taught ([`CellFrames`]: the hole, the peg tip, the sensor origin on the flange), the
//! calibration and the controller's configuration, derives the frames the task and the
//! controller work in, and refuses a configuration it could not run.
//!
//! The frames: the sensor frame {S} sits at the sensor origin from the tool's drawing, rotated
//! by the calibration's identified mounting rotation (`flange_from_sensor = R_SWᵀ`, paper
//! eq. 21: the rotation the drawing cannot give to a fraction of a degree). The compliance
//! point of the admittance law is the peg tip unless the caller moves it: Whitney's
//! quasi-static analysis (docs/contact.md §11.4) is why a centre far above the tip jams the peg.
//! Parse, don't validate: a setup that exists has a valid task configuration, finite frames
//! and a controller configuration that passed [`AdmittanceConfig::validate`]; only the checks
//! that need the plant's control period are left to [`run_insertion`](crate::run_insertion).

use nalgebra::{Isometry3, Translation3, Vector3};
use peghole_admittance::AdmittanceConfig;
use peghole_ft_calib::Calibration;

use crate::insertion::{TaskConfig, TaskConfigError, TaskGeometry};

/// The cell as the task believes it: what teaching the hole and the tool's drawing give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellFrames {
    /// The taught hole frame in the base frame: origin at the centre of the hole entry, z along
    /// the bore axis pointing into the hole (any orientation).
    pub base_from_hole: Isometry3<f64>,
    /// The tool frame {T} (peg tip, z out of the flange into the hole) in the flange frame.
    pub flange_from_tip: Isometry3<f64>,
    /// The sensor origin in the flange frame, m (from the mechanical drawing; its rotation comes
    /// from the calibration).
    pub sensor_origin_in_flange_m: Vector3<f64>,
}

impl CellFrames {
    /// The sensor frame in the flange frame: this cell's sensor origin, the calibration's
    /// mounting rotation (`flange_from_sensor = R_SWᵀ`).
    pub fn flange_from_sensor(&self, calibration: &Calibration) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.sensor_origin_in_flange_m),
            calibration.sensor_from_wrist().inverse(),
        )
    }

    /// The geometry the task works with: the taught hole, the tip and the calibrated sensor
    /// frame.
    pub fn task_geometry(&self, calibration: &Calibration) -> TaskGeometry {
        TaskGeometry {
            base_from_hole: self.base_from_hole,
            flange_from_tip: self.flange_from_tip,
            flange_from_sensor: self.flange_from_sensor(calibration),
        }
    }

    /// `controller` with its frames placed in this cell: the calibrated sensor frame, and the
    /// compliance point where `compliance` says.
    pub fn controller_config(
        &self,
        controller: AdmittanceConfig,
        compliance: CompliancePoint,
        calibration: &Calibration,
    ) -> AdmittanceConfig {
        AdmittanceConfig {
            flange_from_sensor: self.flange_from_sensor(calibration),
            flange_from_control: match compliance {
                CompliancePoint::Tip => self.flange_from_tip,
                CompliancePoint::InFlange(flange_from_control) => flange_from_control,
            },
            ..controller
        }
    }
}

/// Where the admittance law's compliance centre is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CompliancePoint {
    /// At the peg tip ([`CellFrames::flange_from_tip`]), as the paper's eq. 22 has it.
    Tip,
    /// A control frame given in the flange frame (an experiment with a moved centre).
    InFlange(Isometry3<f64>),
}

/// A setup [`InsertionSetup::new`] refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// A `[task]` value is out of range (the source names the key).
    #[error("invalid task configuration")]
    Task(#[from] TaskConfigError),
    /// A cell frame has a NaN or an infinity in it.
    #[error("the cell frame {frame} is not finite")]
    NonFiniteFrame {
        /// `base_from_hole`, `flange_from_tip` or `sensor_origin_in_flange_m`.
        frame: &'static str,
    },
    /// The controller's configuration, with the cell's frames in it, is refused (the source
    /// names the field).
    #[error("invalid controller configuration")]
    Controller(#[from] peghole_admittance::ConfigError),
}

/// What an insertion runs with: the task's thresholds, the cell as the task believes it, and the
/// controller (gains, limits, `F_d`, frames). Built by [`InsertionSetup::new`] only, so one that
/// exists has passed its checks.
#[derive(Debug, Clone, PartialEq)]
pub struct InsertionSetup {
    task: TaskConfig,
    geometry: TaskGeometry,
    controller: AdmittanceConfig,
}

impl InsertionSetup {
    /// Derives the task's geometry and the controller's frames from `cell` and `calibration`
    /// (see the module doc) and checks the result: `task` must pass [`TaskConfig::validate`],
    /// the cell's frames must be finite, and the controller configuration with those frames
    /// must pass [`AdmittanceConfig::validate`].
    pub fn new(
        task: TaskConfig,
        cell: &CellFrames,
        controller: AdmittanceConfig,
        compliance: CompliancePoint,
        calibration: &Calibration,
    ) -> Result<Self, SetupError> {
        task.validate()?;
        let finite = |iso: &Isometry3<f64>| {
            iso.translation.vector.iter().all(|v| v.is_finite())
                && iso.rotation.coords.iter().all(|v| v.is_finite())
        };
        for (frame, ok) in [
            ("base_from_hole", finite(&cell.base_from_hole)),
            ("flange_from_tip", finite(&cell.flange_from_tip)),
            (
                "sensor_origin_in_flange_m",
                cell.sensor_origin_in_flange_m.iter().all(|v| v.is_finite()),
            ),
        ] {
            if !ok {
                return Err(SetupError::NonFiniteFrame { frame });
            }
        }
        let controller = cell.controller_config(controller, compliance, calibration);
        controller.validate()?;
        Ok(Self {
            task,
            geometry: cell.task_geometry(calibration),
            controller,
        })
    }

    /// Phase thresholds, speeds and limits (valid).
    pub fn task(&self) -> &TaskConfig {
        &self.task
    }

    /// The taught hole, the tip and the calibrated sensor frame.
    pub fn geometry(&self) -> &TaskGeometry {
        &self.geometry
    }

    /// The admittance controller's configuration, its frames placed in the cell.
    pub fn controller(&self) -> &AdmittanceConfig {
        &self.controller
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;
    use peghole_spatial::Wrench;

    use super::*;

    fn calibration(theta_rad: f64) -> Calibration {
        Calibration::paper(Wrench::zero(), 10.0, Vector3::zeros(), theta_rad).expect("valid")
    }

    fn cell() -> CellFrames {
        CellFrames {
            base_from_hole: Isometry3::translation(0.4, 0.0, 0.1),
            flange_from_tip: Isometry3::translation(0.0, 0.0, 0.2),
            sensor_origin_in_flange_m: Vector3::new(0.0, 0.0, 0.01),
        }
    }

    #[test]
    fn frames_come_from_the_cell_and_the_calibration() {
        let cal = calibration(0.3);
        let setup = InsertionSetup::new(
            TaskConfig::default(),
            &cell(),
            AdmittanceConfig::default(),
            CompliancePoint::Tip,
            &cal,
        )
        .expect("valid");
        let sensor = setup.geometry().flange_from_sensor;
        assert_eq!(sensor.translation.vector, Vector3::new(0.0, 0.0, 0.01));
        assert_eq!(sensor.rotation, cal.sensor_from_wrist().inverse());
        assert_eq!(setup.controller().flange_from_sensor, sensor);
        assert_eq!(
            setup.controller().flange_from_control,
            cell().flange_from_tip
        );
        assert_eq!(setup.geometry().base_from_hole, cell().base_from_hole);

        let moved = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.15),
            UnitQuaternion::identity(),
        );
        let setup = InsertionSetup::new(
            TaskConfig::default(),
            &cell(),
            AdmittanceConfig::default(),
            CompliancePoint::InFlange(moved),
            &cal,
        )
        .expect("valid");
        assert_eq!(setup.controller().flange_from_control, moved);
    }

    #[test]
    fn a_bad_task_key_or_frame_is_refused_by_name() {
        let cal = calibration(0.0);
        let bad_task = TaskConfig {
            search_speed_m_per_s: f64::NAN,
            ..TaskConfig::default()
        };
        let err = InsertionSetup::new(
            bad_task,
            &cell(),
            AdmittanceConfig::default(),
            CompliancePoint::Tip,
            &cal,
        )
        .expect_err("NaN speed");
        let SetupError::Task(TaskConfigError::NotPositive { key, .. }) = &err else {
            panic!("expected a task error, got {err:?}");
        };
        assert_eq!(*key, "search_speed_m_per_s");
        // The message says what was refused, the source which key: printed once each.
        assert_eq!(err.to_string(), "invalid task configuration");
        let source = std::error::Error::source(&err).map(ToString::to_string);
        assert!(
            source
                .as_deref()
                .is_some_and(|s| s.contains("task.search_speed_m_per_s")),
            "{source:?}"
        );

        let mut bad_cell = cell();
        bad_cell.sensor_origin_in_flange_m.z = f64::INFINITY;
        let err = InsertionSetup::new(
            TaskConfig::default(),
            &bad_cell,
            AdmittanceConfig::default(),
            CompliancePoint::Tip,
            &cal,
        )
        .expect_err("infinite origin");
        assert_eq!(
            err,
            SetupError::NonFiniteFrame {
                frame: "sensor_origin_in_flange_m"
            }
        );
    }
}
