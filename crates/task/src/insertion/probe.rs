//! The contact's stiffness, measured, and the gains that keep the loop's margins against it.
//!
//! 1. **First touch.** On the task's first cycle the gains are set for the configured worst
//!    case (`task.worst_case_stiffness_n_per_m`, `…_rotational_…`): the controller takes over at
//!    the contact with damping that is stable however stiff the contact turns out to be (up to
//!    that worst case). If no damping within the limits is, the run stops before it moves.
//! 2. **Probe.** The normal stiffness comes from the loading branch of the first touch: the tip
//!    depth (from the flange pose) against the contact force along the tool axis, from where
//!    the force rose past a sixth of `task.contact_force_n` during the approach up to its
//!    largest value within the probe, after which the admittance unloads it. The rotational one
//!    comes from the flange's rotation against the tip's contact torque for
//!    `task.stiffness_probe_s` after the contact, while `F_d` ramps up (`stiffness`).
//! 3. **Gains.** At the end of the probe each axis gets the least damping (not below the
//!    configured gains) whose phase margin reaches `task.min_phase_margin_deg` against the
//!    measured stiffness × `task.stiffness_safety_factor` (`tuning`). A fit that is NaN,
//!    negative, too short or too scattered is not used: the worst-case gains stay, and a
//!    warning says so (a rotational fit that is not usable, beside a usable normal one, is
//!    replaced by the rotational worst case scaled by normal measured / normal worst case).
//!    A stiffness no allowed damping can hold ends the run as
//!    [`Failure::UnstableContact`] before `F_d` climbs further.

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
    /// Force along the tool axis against the flange's travel: N/m.
    pub normal: StiffnessFit,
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
    /// The damping per axis the first touch used, N·s/m and N·m·s/rad.
    pub first_touch_damping: [f64; 6],
    /// The damping per axis after the probe, N·s/m and N·m·s/rad (the first-touch damping when
    /// the run stopped as unstable).
    pub damping: [f64; 6],
    /// Each axis's phase margin with that damping, degrees (`None`: no gain crossover).
    pub phase_margin_deg: [Option<f64>; 6],
    /// The loop timing the check used.
    pub timing: LoopTiming,
}

/// The probe's running state.
#[derive(Debug, Clone, Default)]
pub(super) struct Probe {
    /// Samples are being taken (between the contact and the end of the probe).
    active: bool,
    /// The probe has ended (it runs once, at the first contact).
    pub(super) done: bool,
    start_rotation: UnitQuaternion<f64>,
    /// The loading branch: tip depth and contact force along the tool axis from where the force
    /// last rose past a sixth of the contact threshold (cut at its peak when the probe ends).
    travel_m: Vec<f64>,
    force_n: Vec<f64>,
    rotation_rad: Vec<Vector2<f64>>,
    torque_nm: Vec<Vector2<f64>>,
    /// The gains the first touch used.
    pub(super) first_touch: Option<Gains>,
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

    fn note(&mut self, warning: bool, message: String) {
        self.notes.push(TaskNote { warning, message });
    }

    /// Step 1: the gains for the worst case, set before anything moves.
    pub(super) fn set_first_touch_gains(&mut self) -> Result<(), Failure> {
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
            [
                c.max_damping_n_s_per_m,
                c.max_rotational_damping_nm_s_per_rad,
            ],
        )
        .map_err(|u| self.unstable(u, false))?;
        self.configured_gains = Some(base);
        self.controller.set_gains(gains);
        self.probe.first_touch = Some(gains);
        self.note(
            false,
            format!(
                "first touch: damping {} for the worst case {k_lin:.3e} N/m, {k_rot:.3e} N·m/rad",
                fmt_damping(&gains.damping())
            ),
        );
        Ok(())
    }

    /// During the approach, every cycle: the loading branch so far (restarted whenever the
    /// force is below a sixth of the contact threshold, so it holds the rise into the contact).
    pub(super) fn approach_sample(&mut self, depth_m: f64) {
        if self.probe.done {
            return;
        }
        let force_n = self.contact_raw.force.z;
        if force_n.is_nan() || force_n < self.config.contact_force_n / 6.0 {
            self.probe.travel_m.clear();
            self.probe.force_n.clear();
            return;
        }
        self.loading_sample(depth_m, force_n);
    }

    fn loading_sample(&mut self, depth_m: f64, force_n: f64) {
        self.probe.travel_m.push(depth_m);
        self.probe.force_n.push(force_n);
    }

    /// Step 2 goes on: the contact was just declared.
    pub(super) fn start_probe(&mut self, obs: &Observation) {
        if self.probe.done {
            return;
        }
        self.probe.active = true;
        self.probe.start_rotation = obs.base_from_flange.rotation;
    }

    /// Step 2, every contact cycle; step 3 at the probe's end. `Err` ends the run.
    pub(super) fn probe_cycle(
        &mut self,
        now_s: f64,
        depth_m: f64,
        obs: &Observation,
    ) -> Result<(), Failure> {
        if !self.probe.active {
            return Ok(());
        }
        if now_s - self.contact_time_s < self.config.stiffness_probe_s {
            let tool_from_flange = self.geometry.flange_from_tip.rotation.inverse();
            let turned = self.probe.start_rotation.inverse() * obs.base_from_flange.rotation;
            let rotation_in_tool: Vector3<f64> = tool_from_flange * turned.scaled_axis();
            self.loading_sample(depth_m, self.contact_raw.force.z);
            self.probe.rotation_rad.push(rotation_in_tool.xy());
            self.probe.torque_nm.push(self.contact_raw.torque.xy());
            return Ok(());
        }
        self.probe.active = false;
        self.probe.done = true;
        self.finish_probe()
    }

    fn finish_probe(&mut self) -> Result<(), Failure> {
        // The loading branch ends at the largest force: past it the admittance unloads the
        // contact, and a slide down the chamfer would read as a softer spring.
        let peak = self
            .probe
            .force_n
            .iter()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |(i, m), (j, &f)| if f > m { (j, f) } else { (i, m) },
            )
            .0;
        let end = (peak + 1).min(self.probe.force_n.len());
        let normal = StiffnessFit::fit(&self.probe.travel_m[..end], &self.probe.force_n[..end]);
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
        let min_samples = c.stiffness_min_samples as usize;
        let sf = c.stiffness_safety_factor;
        let normal_ok = normal.accept(min_samples, c.stiffness_min_r2);
        let rotational_ok = rotational.accept(min_samples, c.stiffness_min_r2);
        let k_lin = normal_ok.map_or(c.worst_case_stiffness_n_per_m, |k| k * sf);
        // Without a usable rotational fit (the probe rarely turns the flange enough) but with
        // a normal one, the rotational worst case is scaled by the normal measurement against
        // its worst case: the same structure between flange and part carries both. With
        // neither, the worst case stands.
        let rot_fallback = match normal_ok {
            Ok(_) => {
                c.worst_case_rotational_stiffness_nm_per_rad * k_lin
                    / c.worst_case_stiffness_n_per_m
            }
            Err(_) => c.worst_case_rotational_stiffness_nm_per_rad,
        };
        let k_rot = rotational_ok.map_or(rot_fallback, |k| k * sf);
        for (what, fit, ok, unit, worst) in [
            ("normal", &normal, normal_ok, "N/m", k_lin),
            ("rotational", &rotational, rotational_ok, "N·m/rad", k_rot),
        ] {
            match ok {
                Ok(k) => self.note(
                    false,
                    format!(
                        "contact stiffness, {what}: {k:.3e} {unit} (R² {:.3}, {} samples)",
                        fit.r_squared, fit.samples
                    ),
                ),
                Err(why) => self.note(
                    true,
                    format!(
                        "contact stiffness, {what}: not usable ({why}: {:.3e} {unit}, R² {:.3}, \
                         {} samples); checked against {worst:.3e} {unit} instead (the worst \
                         case, scaled by the normal measurement for rotation)",
                        fit.stiffness, fit.r_squared, fit.samples
                    ),
                ),
            }
        }
        let timing = self.loop_timing();
        let first_touch = self
            .probe
            .first_touch
            .unwrap_or_else(|| self.controller.gains());
        let base = self.configured_gains.unwrap_or(first_touch);
        let chosen = gains_for_margin(
            &base,
            k_lin,
            k_rot,
            &timing,
            c.min_phase_margin_deg,
            [
                c.max_damping_n_s_per_m,
                c.max_rotational_damping_nm_s_per_rad,
            ],
        );
        let mut report = ContactStiffness {
            normal,
            rotational,
            normal_rejected: normal_ok.err(),
            rotational_rejected: rotational_ok.err(),
            normal_checked_n_per_m: k_lin,
            rotational_checked_nm_per_rad: k_rot,
            first_touch_damping: first_touch.damping(),
            damping: first_touch.damping(),
            phase_margin_deg: [None; 6],
            timing,
        };
        match chosen {
            Ok((gains, margins)) => {
                // Never below the first touch on an axis whose fit was not used.
                let mut damping = gains.damping();
                for (i, d) in damping.iter_mut().enumerate() {
                    let measured = if i < 3 {
                        normal_ok.is_ok()
                    } else {
                        rotational_ok.is_ok()
                    };
                    if !measured {
                        *d = first_touch.damping()[i];
                    }
                }
                let gains = Gains::new(gains.mass(), damping, gains.stiffness())
                    .expect("invariant: damping taken from valid gains");
                self.controller.set_gains(gains);
                report.damping = damping;
                report.phase_margin_deg = margins;
                self.note(
                    false,
                    format!(
                        "contact gains: damping {} for {k_lin:.3e} N/m, {k_rot:.3e} N·m/rad \
                         (phase margin ≥ {:.0}°)",
                        fmt_damping(&damping),
                        c.min_phase_margin_deg
                    ),
                );
                self.contact_stiffness = Some(report);
                Ok(())
            }
            Err(u) => {
                let measured = if u.axis.starts_with('r') {
                    rotational_ok.is_ok() || normal_ok.is_ok()
                } else {
                    normal_ok.is_ok()
                };
                self.contact_stiffness = Some(report);
                Err(self.unstable(u, measured))
            }
        }
    }

    /// The probe's result and the gains after it (`None` before the probe ended).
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

    /// A surface at the entry that pushes back like a spring of `k` N/m (plus an offset so the
    /// contact is declared at once), the flange pushed into it at 0.2 mm/s.
    fn spring_run(config: TaskConfig, k: f64) -> (Task<ScriptedController>, Vec<TaskOutput>) {
        let g = geometry();
        let mut task = Task::new(config, g, controller_pushing(0.0002));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, 0.0),
            wrench_ext_in_sensor: move |_, depth: f64| {
                push_back_at_tip_in_sensor(&g, 4.0 + k * depth.max(0.0))
            },
        };
        let outputs = run(&mut task, &mut plant, 2_000);
        (task, outputs)
    }

    #[test]
    fn the_probe_measures_the_spring_and_raises_only_the_damping_it_needs() {
        let config = TaskConfig::default();
        for k in [5e3, 5e4, 2e5] {
            let (mut task, _) = spring_run(config.clone(), k);
            let cs = task.contact_stiffness().expect("the probe ended").clone();
            assert!(
                (cs.normal.stiffness / k - 1.0).abs() < 1e-6,
                "{k}: {:?}",
                cs.normal
            );
            assert!(cs.normal.r_squared > 0.999 && cs.normal_rejected.is_none());
            assert!(cs.normal.samples >= config.stiffness_min_samples as usize);
            // The first touch had the worst case's damping; after the probe the linear axes
            // have what k × the safety factor needs: less than the worst case, and 45° kept.
            let checked = k * config.stiffness_safety_factor;
            assert!((cs.normal_checked_n_per_m / checked - 1.0).abs() < 1e-6);
            for i in 0..3 {
                // Below the worst case less damping than the first touch, above it more.
                let softer = checked <= config.worst_case_stiffness_n_per_m;
                assert_eq!(cs.damping[i] <= cs.first_touch_damping[i], softer, "{k}");
                assert!(cs.phase_margin_deg[i].is_none_or(|p| p >= 45.0 - 1e-6));
            }
            // No rotation in this probe: the rotational fit is rejected, the rotational worst
            // case is scaled by the normal measurement, and the log says so.
            assert!(cs.rotational_rejected.is_some());
            let scaled = config.worst_case_rotational_stiffness_nm_per_rad * checked
                / config.worst_case_stiffness_n_per_m;
            assert!((cs.rotational_checked_nm_per_rad / scaled - 1.0).abs() < 1e-6);
            let notes = task.take_notes();
            assert!(
                notes
                    .iter()
                    .any(|n| n.warning && n.message.contains("rotational: not usable")),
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
        // Stopped at the end of the probe, well before F_d reached its full value.
        let contact = outputs
            .iter()
            .position(|o| o.phase == Phase::OrientationAdjustment)
            .expect("contact");
        let probe_s = (outputs.len() - 1 - contact) as f64 * PERIOD_S;
        assert!((probe_s - config.stiffness_probe_s).abs() <= 2.0 * PERIOD_S);
        let message = last
            .failure
            .as_ref()
            .map(ToString::to_string)
            .unwrap_or_default();
        assert!(message.contains("5.0000e5 N/m"), "{message}");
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
    fn a_flat_or_nan_force_keeps_the_worst_case_gains_and_says_so() {
        let g = geometry();
        for force in [5.0, f64::NAN] {
            let mut task = Task::new(TaskConfig::default(), g, controller_pushing(0.0002));
            let mut plant = FakePlant {
                time_s: 0.0,
                base_from_flange: flange_at_depth(&g, 0.0),
                wrench_ext_in_sensor: move |t: f64, _| {
                    // Contact for the detector, then a reading that carries no stiffness.
                    push_back_at_tip_in_sensor(&g, if t < 0.02 { 5.0 } else { force })
                },
            };
            // The scripted controller does not latch a NaN as the real one would: the probe
            // itself must end with the worst case, not a NaN gain.
            let _ = run(&mut task, &mut plant, 1_000);
            let cs = task.contact_stiffness().expect("probe ended").clone();
            assert!(cs.normal_rejected.is_some(), "{force}: {cs:?}");
            assert_eq!(cs.damping, cs.first_touch_damping);
            assert!(cs.damping.iter().all(|d| d.is_finite()));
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
