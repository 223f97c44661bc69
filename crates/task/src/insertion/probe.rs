//! The contact's stiffness, measured, and the gains that keep the loop's margins against it.
//!
//! 1. **Before anything moves** the gains for the configured worst case
//!    (`task.worst_case_stiffness_n_per_m`, `…_rotational_…`) are computed: if no damping within
//!    the limits holds it, the run stops at once as [`Failure::UnstableContact`]. Those gains are
//!    the fallback whenever a measurement cannot be used.
//! 2. **First touch.** During the approach the flange moves at a constant speed, so the rise of
//!    the contact force is a clean spring probe: from where the force passed a sixth of
//!    `task.contact_force_n` up to the cycle the contact is confirmed, the task keeps the tip's
//!    position (from the flange pose) and the contact force. The force's direction at the end of
//!    that branch is the contact normal; the slope of the force along it against the tip's travel
//!    along it is the normal stiffness. On a flat face that is the axial stiffness; on a chamfer
//!    the tip slides sideways as the wrist compresses, so the axial slope alone would read about
//!    half the wrist's stiffness on a 45° chamfer, while the projection on the normal reads the
//!    stiffness the bore wall will later load the lateral axes with (docs/stiffness.md).
//! 3. **Gains at the contact.** Before the admittance law takes over, each axis gets the least
//!    damping (not below the configured gains) whose phase margin reaches
//!    `task.min_phase_margin_deg` against the measured stiffness × `task.stiffness_safety_factor`
//!    (`tuning`); the rotational axes against the normal measurement × `task.
//!    rotational_stiffness_per_linear_m2`. A fit that is NaN, not positive, too short or too
//!    scattered is not used: the worst-case gains are, and a warning says so.
//! 4. **Rotation.** For `task.stiffness_probe_s` after the contact the flange's rotation and the
//!    tip's contact torque are fitted the same way. A usable rotational fit that is stiffer than
//!    what the rotational axes were set for raises their damping; it never lowers it.
//!
//! A stiffness no allowed damping can hold ends the run as [`Failure::UnstableContact`] before
//! the force set-point climbs further.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use peghole_admittance::Gains;
use serde::Serialize;

use super::stiffness::{FitRejection, StiffnessFit};
use super::tuning::{LoopTiming, Unreachable, gains_for_margin};
use super::{ContactController, Failure, Task};
use crate::plant::Observation;

/// A line for the operator (and the run log's `/log` channel) that the task produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskNote {
    /// True for a warning (the run goes on, but something is not as it should be).
    pub warning: bool,
    /// The line.
    pub message: String,
}

/// What the probe measured and the gains the run used from then on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactStiffness {
    /// Contact force along the contact normal against the tip's travel along it, over the
    /// first touch's loading branch: N/m.
    pub normal: StiffnessFit,
    /// The contact normal the normal fit used, in the taught hole frame (unit; z into the hole).
    pub normal_direction_in_hole: [f64; 3],
    /// Torque at the tip against the flange's rotation: N·m/rad.
    pub rotational: StiffnessFit,
    /// Why the normal fit was not used (`None`: it was).
    pub normal_rejected: Option<FitRejection>,
    /// Why the rotational fit was not used (`None`: it was).
    pub rotational_rejected: Option<FitRejection>,
    /// The linear stiffness the margins were checked against, N/m: measured × safety factor,
    /// or the worst case.
    pub normal_checked_n_per_m: f64,
    /// The rotational stiffness the margins were checked against, N·m/rad.
    pub rotational_checked_nm_per_rad: f64,
    /// The damping per axis the admittance law took over with at the contact, N·s/m and
    /// N·m·s/rad.
    pub first_touch_damping: [f64; 6],
    /// The damping per axis after the rotational probe, N·s/m and N·m·s/rad (the damping at
    /// the contact when the run stopped as unstable).
    pub damping: [f64; 6],
    /// Each axis's phase margin with that damping, degrees (`None`: no gain crossover).
    pub phase_margin_deg: [Option<f64>; 6],
    /// The loop timing the check used.
    pub timing: LoopTiming,
}

/// The probe's running state.
#[derive(Debug, Clone, Default)]
pub(super) struct Probe {
    /// Rotational samples are being taken (between the contact and the end of the probe).
    active: bool,
    /// The probe has ended (it runs once, at the first contact).
    pub(super) done: bool,
    start_rotation: UnitQuaternion<f64>,
    /// The loading branch of the approach: the tip's position and the contact force, both in
    /// the taught hole frame, from where the force last rose past a sixth of the contact
    /// threshold.
    tip_in_hole_m: Vec<Vector3<f64>>,
    force_in_hole_n: Vec<Vector3<f64>>,
    rotation_rad: Vec<Vector2<f64>>,
    torque_nm: Vec<Vector2<f64>>,
    /// The worst case's gains, computed before anything moved.
    pub(super) worst_case: Option<Gains>,
}

/// The normal fit of a loading branch: the direction of the last force sample is the contact
/// normal; force and travel are projected on it. Returns the fit and the direction (zero when
/// there is no usable force).
pub(super) fn normal_fit(
    tip_m: &[Vector3<f64>],
    force_n: &[Vector3<f64>],
) -> (StiffnessFit, Vector3<f64>) {
    let direction = force_n
        .last()
        .and_then(|f| f.try_normalize(1e-9))
        .unwrap_or_else(Vector3::zeros);
    let origin = tip_m.first().copied().unwrap_or_else(Vector3::zeros);
    let travel: Vec<f64> = tip_m.iter().map(|p| (p - origin).dot(&direction)).collect();
    let force: Vec<f64> = force_n.iter().map(|f| f.dot(&direction)).collect();
    (StiffnessFit::fit(&travel, &force), direction)
}

impl<C: ContactController> Task<C> {
    fn loop_timing(&self) -> LoopTiming {
        LoopTiming {
            robot_lag_s: self.config.robot_lag_s,
            delay_s: self.config.robot_delay_s
                + self.max_reading_age_s
                + 0.5 * self.controller.period_s(),
            force_filter_s: self.controller.force_filter_s(),
        }
    }

    fn unstable(&self, u: Unreachable, measured: bool) -> Failure {
        Failure::UnstableContact {
            axis: u.axis,
            stiffness: u.stiffness,
            measured,
            damping_needed: u.damping_needed,
            damping_max: u.damping_max,
            margin_deg: self.config.min_phase_margin_deg,
        }
    }

    pub(super) fn note(&mut self, warning: bool, message: String) {
        self.notes.push(TaskNote { warning, message });
    }

    fn damping_limits(&self) -> [f64; 2] {
        [
            self.config.max_damping_n_s_per_m,
            self.config.max_rotational_damping_nm_s_per_rad,
        ]
    }

    /// Step 1: the worst case's gains, computed before anything moves; a worst case no
    /// allowed damping holds is refused here.
    pub(super) fn check_worst_case(&mut self) -> Result<(), Failure> {
        let c = &self.config;
        let (k_lin, k_rot) = (
            c.worst_case_stiffness_n_per_m,
            c.worst_case_rotational_stiffness_nm_per_rad,
        );
        let base = self.controller.gains();
        let (gains, _) = gains_for_margin(
            &base,
            k_lin,
            k_rot,
            &self.loop_timing(),
            c.min_phase_margin_deg,
            self.damping_limits(),
        )
        .map_err(|u| self.unstable(u, false))?;
        self.configured_gains = Some(base);
        self.probe.worst_case = Some(gains);
        Ok(())
    }

    /// During the approach, every cycle: the loading branch so far (restarted whenever the
    /// force is below a sixth of the contact threshold, so it holds the rise into the contact).
    pub(super) fn approach_sample(&mut self, obs: &Observation) {
        if self.probe.done {
            return;
        }
        let force = self.contact_raw.force;
        if !force.iter().all(|f| f.is_finite()) || force.norm() < self.config.contact_force_n / 6.0
        {
            self.probe.tip_in_hole_m.clear();
            self.probe.force_in_hole_n.clear();
            return;
        }
        let hole_from_tip = self.tip_in_hole(&obs.base_from_flange);
        self.probe
            .tip_in_hole_m
            .push(hole_from_tip.translation.vector);
        self.probe
            .force_in_hole_n
            .push(hole_from_tip.rotation * force);
    }

    /// Steps 2 and 3: the contact was just declared. Fits the loading branch, sets the gains
    /// the law takes over with and starts the rotational probe. `Err` ends the run.
    pub(super) fn first_touch(&mut self, obs: &Observation) -> Result<(), Failure> {
        if self.probe.done || self.probe.active {
            return Ok(());
        }
        self.probe.active = true;
        self.probe.start_rotation = obs.base_from_flange.rotation;
        let (normal, direction) =
            normal_fit(&self.probe.tip_in_hole_m, &self.probe.force_in_hole_n);
        let c = self.config.clone();
        let normal_ok = normal.accept(c.stiffness_min_samples as usize, c.stiffness_min_r2);
        let (k_lin, k_rot) = match normal_ok {
            Ok(k) => {
                let k_lin = k * c.stiffness_safety_factor;
                self.note(
                    false,
                    format!(
                        "contact stiffness, normal: {k:.3e} N/m (R² {:.3}, {} samples)",
                        normal.r_squared, normal.samples
                    ),
                );
                (k_lin, k_lin * c.rotational_stiffness_per_linear_m2)
            }
            Err(why) => {
                self.note(
                    true,
                    format!(
                        "contact stiffness, normal: not usable ({why}: {:.3e} N/m, R² {:.3}, \
                         {} samples); the worst case's gains instead",
                        normal.stiffness, normal.r_squared, normal.samples
                    ),
                );
                (
                    c.worst_case_stiffness_n_per_m,
                    c.worst_case_rotational_stiffness_nm_per_rad,
                )
            }
        };
        let timing = self.loop_timing();
        let base = self
            .configured_gains
            .unwrap_or_else(|| self.controller.gains());
        let chosen = gains_for_margin(
            &base,
            k_lin,
            k_rot,
            &timing,
            c.min_phase_margin_deg,
            self.damping_limits(),
        );
        let mut report = ContactStiffness {
            normal,
            normal_direction_in_hole: direction.into(),
            rotational: StiffnessFit::fit(&[], &[]),
            normal_rejected: normal_ok.err(),
            rotational_rejected: Some(FitRejection::TooFewSamples),
            normal_checked_n_per_m: k_lin,
            rotational_checked_nm_per_rad: k_rot,
            first_touch_damping: base.damping(),
            damping: base.damping(),
            phase_margin_deg: [None; 6],
            timing,
        };
        match chosen {
            Ok((gains, margins)) => {
                self.controller.set_gains(gains);
                report.first_touch_damping = gains.damping();
                report.damping = gains.damping();
                report.phase_margin_deg = margins;
                self.note(
                    false,
                    format!(
                        "contact gains: damping {} for {k_lin:.3e} N/m, {k_rot:.3e} N·m/rad \
                         (phase margin ≥ {:.0}°)",
                        fmt_damping(&gains.damping()),
                        c.min_phase_margin_deg
                    ),
                );
                self.contact_stiffness = Some(report);
                Ok(())
            }
            Err(u) => {
                self.probe.active = false;
                self.probe.done = true;
                self.contact_stiffness = Some(report);
                Err(self.unstable(u, normal_ok.is_ok()))
            }
        }
    }

    /// Step 4, every contact cycle while the rotational probe runs. `Err` ends the run.
    pub(super) fn probe_cycle(&mut self, now_s: f64, obs: &Observation) -> Result<(), Failure> {
        if !self.probe.active {
            return Ok(());
        }
        if now_s - self.contact_time_s < self.config.stiffness_probe_s {
            let tool_from_flange = self.geometry.flange_from_tip.rotation.inverse();
            let turned = self.probe.start_rotation.inverse() * obs.base_from_flange.rotation;
            let rotation_in_tool: Vector3<f64> = tool_from_flange * turned.scaled_axis();
            self.probe.rotation_rad.push(rotation_in_tool.xy());
            self.probe.torque_nm.push(self.contact_raw.torque.xy());
            return Ok(());
        }
        self.probe.active = false;
        self.probe.done = true;
        self.finish_rotational_probe()
    }

    fn finish_rotational_probe(&mut self) -> Result<(), Failure> {
        let rotational = {
            let last = self.probe.rotation_rad.last().copied().unwrap_or_default();
            let direction = last.try_normalize(1e-12).unwrap_or_default();
            let angle: Vec<f64> = self
                .probe
                .rotation_rad
                .iter()
                .map(|r| r.dot(&direction))
                .collect();
            let torque: Vec<f64> = self
                .probe
                .torque_nm
                .iter()
                .map(|t| t.dot(&direction))
                .collect();
            StiffnessFit::fit(&angle, &torque)
        };
        let c = self.config.clone();
        let ok = rotational.accept(c.stiffness_min_samples as usize, c.stiffness_min_r2);
        let Some(mut report) = self.contact_stiffness.clone() else {
            return Ok(());
        };
        report.rotational = rotational;
        report.rotational_rejected = ok.err();
        let raise = match ok {
            Ok(k) => {
                let checked = k * c.stiffness_safety_factor;
                self.note(
                    false,
                    format!(
                        "contact stiffness, rotational: {k:.3e} N·m/rad (R² {:.3}, {} samples)",
                        rotational.r_squared, rotational.samples
                    ),
                );
                (checked > report.rotational_checked_nm_per_rad).then_some(checked)
            }
            Err(why) => {
                self.note(
                    false,
                    format!(
                        "contact stiffness, rotational: not measured ({why}, {} samples); \
                         the rotational axes stay checked against {:.3e} N·m/rad",
                        rotational.samples, report.rotational_checked_nm_per_rad
                    ),
                );
                None
            }
        };
        let Some(k_rot) = raise else {
            self.contact_stiffness = Some(report);
            return Ok(());
        };
        let current = self.controller.gains();
        let chosen = gains_for_margin(
            &current,
            report.normal_checked_n_per_m,
            k_rot,
            &report.timing,
            c.min_phase_margin_deg,
            self.damping_limits(),
        );
        match chosen {
            Ok((gains, margins)) => {
                self.controller.set_gains(gains);
                report.rotational_checked_nm_per_rad = k_rot;
                report.damping = gains.damping();
                report.phase_margin_deg = margins;
                self.note(
                    false,
                    format!(
                        "contact gains: damping {} for the rotation measured",
                        fmt_damping(&gains.damping())
                    ),
                );
                self.contact_stiffness = Some(report);
                Ok(())
            }
            Err(u) => {
                self.contact_stiffness = Some(report);
                Err(self.unstable(u, true))
            }
        }
    }

    /// The probe's result and the gains after it (`None` before the first touch).
    pub fn contact_stiffness(&self) -> Option<&ContactStiffness> {
        self.contact_stiffness.as_ref()
    }

    /// The lines the task produced since the last call, oldest first.
    pub fn take_notes(&mut self) -> Vec<TaskNote> {
        std::mem::take(&mut self.notes)
    }
}

fn fmt_damping(d: &[f64; 6]) -> String {
    format!(
        "[{:.0}, {:.0}, {:.0}, {:.2}, {:.2}, {:.2}]",
        d[0], d[1], d[2], d[3], d[4], d[5]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::insertion::test_support::*;
    use crate::insertion::{Outcome, Phase, TaskConfig, TaskOutput};

    /// A flat surface at the entry that pushes back like a spring of `k` N/m; the approach
    /// starts 1 mm above it and the scripted controller pushes on at 0.2 mm/s once in contact.
    fn spring_run(config: TaskConfig, k: f64) -> (Task<ScriptedController>, Vec<TaskOutput>) {
        let g = geometry();
        let mut task = Task::new(config, g, controller_pushing(0.0002));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.001),
            wrench_ext_in_sensor: move |_, depth: f64| {
                push_back_at_tip_in_sensor(&g, k * depth.max(0.0))
            },
        };
        let outputs = run(&mut task, &mut plant, 2_000);
        (task, outputs)
    }

    #[test]
    fn the_first_touch_measures_the_spring_and_raises_only_the_damping_it_needs() {
        let config = TaskConfig::default();
        for k in [2e3, 5e4, 2e5] {
            let (mut task, outputs) = spring_run(config.clone(), k);
            let cs = task.contact_stiffness().expect("touched").clone();
            assert!(
                (cs.normal.stiffness / k - 1.0).abs() < 1e-6,
                "{k}: {:?}",
                cs.normal
            );
            assert!(cs.normal.r_squared > 0.999 && cs.normal_rejected.is_none());
            assert!(cs.normal.samples >= config.stiffness_min_samples as usize);
            // The flat surface's normal is the hole axis.
            assert!(
                (cs.normal_direction_in_hole[2] - 1.0).abs() < 1e-9,
                "{cs:?}"
            );
            let checked = k * config.stiffness_safety_factor;
            assert!((cs.normal_checked_n_per_m / checked - 1.0).abs() < 1e-6);
            let rot = checked * config.rotational_stiffness_per_linear_m2;
            assert!((cs.rotational_checked_nm_per_rad / rot - 1.0).abs() < 1e-6);
            let paper = peghole_admittance::Gains::paper().damping();
            for (i, ((&d, &b), margin)) in cs
                .damping
                .iter()
                .zip(&paper)
                .zip(&cs.phase_margin_deg)
                .enumerate()
            {
                // Never below the configured damping; raised exactly as far as 45° needs.
                assert!(d >= b, "{k}: {:?}", cs.damping);
                match *margin {
                    Some(p) if d > b => assert!((p - 45.0).abs() < 0.01, "{k} {i}: {p}"),
                    Some(p) => assert!(p >= 45.0 - 1e-6, "{k} {i}: {p}"),
                    None => {}
                }
            }
            // The soft spring keeps the paper's linear damping, the stiff ones need more.
            assert_eq!(cs.damping[2] > paper[2], k > 1e4, "{k}: {:?}", cs.damping);
            // The gains were set on the contact cycle, before the law's first step.
            assert!(outputs.iter().any(|o| o.phase != Phase::Approach));
            assert_eq!(task.controller.gains_set_at_step, Some(0));
            assert_eq!(cs.first_touch_damping, cs.damping);
            let notes = task.take_notes();
            assert!(
                notes
                    .iter()
                    .any(|n| !n.warning && n.message.contains("contact stiffness, normal")),
                "{notes:?}"
            );
            assert_eq!(
                task.controller.gains.map(|g| g.damping()),
                Some(cs.damping),
                "the controller runs with the reported gains"
            );
        }
    }

    #[test]
    fn a_chamfer_reads_the_wrist_along_its_normal_not_half_of_it_along_the_axis() {
        // A 45° face: the tip slides down it as the wrist compresses, so the force along the
        // axis grows at k/2 per metre of flange travel while the force is k·d/√2 along the
        // normal (x + z)/√2 and the travel along it d/√2.
        let (tip, force): (Vec<_>, Vec<_>) = (0..20)
            .map(|i| {
                let d = 1e-5 * f64::from(i);
                let k = 4e4;
                let f = k * d / 2.0;
                (Vector3::new(0.0, 0.0, d), Vector3::new(f, 0.0, f))
            })
            .unzip();
        let (fit, direction) = normal_fit(&tip, &force);
        assert!((fit.stiffness / 4e4 - 1.0).abs() < 1e-9, "{fit:?}");
        assert!((direction - Vector3::new(1.0, 0.0, 1.0).normalize()).norm() < 1e-12);
    }

    #[test]
    fn a_contact_too_stiff_for_the_damping_limit_stops_before_pushing_on() {
        let config = TaskConfig {
            worst_case_stiffness_n_per_m: 1e4,
            max_damping_n_s_per_m: 1000.0,
            ..TaskConfig::default()
        };
        let (task, outputs) = spring_run(config.clone(), 2e5);
        let last = outputs.last().expect("ran");
        let Some(Failure::UnstableContact {
            axis,
            stiffness,
            measured,
            damping_needed,
            damping_max,
            ..
        }) = last.failure.clone()
        else {
            panic!("expected an unstable contact, got {:?}", last.failure);
        };
        assert_eq!(axis, "x");
        assert!((stiffness / (2e5 * config.stiffness_safety_factor) - 1.0).abs() < 1e-6);
        assert!(measured);
        assert!(damping_needed.is_some_and(|b| b > 1000.0));
        assert_eq!(damping_max, 1000.0);
        assert_eq!(task.outcome(), Some(Outcome::UnstableContact));
        assert_eq!(last.twist_cmd_in_base, peghole_spatial::Twist::zero());
        // Stopped on the contact cycle: the law never took over.
        assert!(
            outputs[..outputs.len() - 1]
                .iter()
                .all(|o| o.phase == Phase::Approach)
        );
        assert_eq!(task.controller.steps, 0);
        let message = last
            .failure
            .as_ref()
            .map(ToString::to_string)
            .unwrap_or_default();
        assert!(message.contains("3.0000e5 N/m"), "{message}");
    }

    #[test]
    fn a_worst_case_no_damping_can_hold_is_refused_before_moving() {
        let config = TaskConfig {
            max_damping_n_s_per_m: 500.0,
            ..TaskConfig::default()
        };
        let (task, outputs) = spring_run(config, 5e3);
        assert_eq!(outputs.len(), 1, "refused on the first cycle");
        assert!(matches!(
            task.failure(),
            Some(Failure::UnstableContact {
                measured: false,
                ..
            })
        ));
    }

    #[test]
    fn a_jump_or_nan_force_takes_the_worst_case_gains_and_says_so() {
        let g = geometry();
        let config = TaskConfig::default();
        // A force that jumps to 5 N (no loading branch: too few samples), and one that jumps
        // to 6 N and then falls as the flange presses on (a slope that is not positive).
        for falling in [0.0, 2e4] {
            let mut task = Task::new(config.clone(), g, controller_pushing(0.0002));
            let mut plant = FakePlant {
                time_s: 0.0,
                base_from_flange: flange_at_depth(&g, -0.001),
                wrench_ext_in_sensor: move |_, depth: f64| {
                    let f = if depth < 0.0 {
                        0.0
                    } else if falling > 0.0 {
                        6.0 - falling * depth
                    } else {
                        5.0
                    };
                    push_back_at_tip_in_sensor(&g, f)
                },
            };
            let _ = run(&mut task, &mut plant, 1_000);
            let cs = task.contact_stiffness().expect("touched").clone();
            assert!(cs.normal_rejected.is_some(), "{falling}: {cs:?}");
            assert_eq!(
                cs.normal_checked_n_per_m, config.worst_case_stiffness_n_per_m,
                "{falling}"
            );
            assert!(cs.damping.iter().all(|d| d.is_finite()));
            let worst = task.probe.worst_case.expect("computed").damping();
            assert_eq!(cs.damping, worst);
            let notes = task.take_notes();
            assert!(
                notes
                    .iter()
                    .any(|n| n.warning && n.message.contains("normal: not usable")),
                "{notes:?}"
            );
        }
    }
}
