//! The admittance wiring of the contact phases: the [`ContactController`] seam, and the
//! orientation adjustment and insertion steps that run the paper's controller, ramp its `F_d`
//! up after the contact, and watch the filtered tip wrench and the depth for settling, jams and
//! wedges. A fault the controller latches ends the task as [`Failure::ControllerAbort`].

use peghole_admittance::{AdmittanceController, ControlInput, ControlOutput, Gains, Setpoint};
use peghole_spatial::Wrench;

use super::{Failure, Phase, Task, TaskOutput};
use crate::plant::Observation;

/// The force controller the task hands the arm to once the peg touches the hole.
///
/// Implemented by the paper's admittance controller ([`AdmittanceController`]); the seam exists
/// so the phase logic can be tested against a scripted controller with no physics.
pub trait ContactController {
    /// Forgets all state (filter, velocity, fault latch) before the controller takes over.
    fn reset(&mut self);
    /// One control cycle: compensated wrench and flange pose in, `speedl` twist out (or a
    /// latched fault, with a zero twist).
    fn step(&mut self, input: &ControlInput) -> ControlOutput;
    /// The current `F_d`, `V_d`.
    fn setpoint(&self) -> Setpoint;
    /// Switches `F_d`, `V_d` without a jump in the commanded velocity.
    fn set_setpoint(&mut self, setpoint: Setpoint);
    /// The gains the law runs with now.
    fn gains(&self) -> Gains;
    /// Replaces the gains (more damping for a stiff contact), keeping the state.
    fn set_gains(&mut self, gains: Gains);
    /// The control period the law was discretised at, s.
    fn period_s(&self) -> f64;
    /// The time constant of the law's force filter `T_F`, s (part of the contact loop).
    fn force_filter_s(&self) -> f64;
}

impl ContactController for AdmittanceController {
    fn reset(&mut self) {
        AdmittanceController::reset(self);
    }
    fn setpoint(&self) -> Setpoint {
        self.config().setpoint
    }
    fn set_setpoint(&mut self, setpoint: Setpoint) {
        AdmittanceController::set_setpoint(self, setpoint);
    }
    fn step(&mut self, input: &ControlInput) -> ControlOutput {
        AdmittanceController::step(self, input)
    }
    fn gains(&self) -> Gains {
        self.config().gains
    }
    fn set_gains(&mut self, gains: Gains) {
        AdmittanceController::set_gains(self, gains);
    }
    fn period_s(&self) -> f64 {
        AdmittanceController::period_s(self)
    }
    fn force_filter_s(&self) -> f64 {
        self.config().force_filter_time_constant_s
    }
}

impl<C: ContactController> Task<C> {
    /// One cycle of the admittance controller; a latched fault is the task's failure.
    pub(super) fn step_controller(
        &mut self,
        obs: &Observation,
        wrench_ext_in_sensor: &Wrench,
    ) -> Result<ControlOutput, Failure> {
        let control = self.controller.step(&ControlInput {
            base_from_flange: obs.base_from_flange,
            wrench_ext_in_sensor: *wrench_ext_in_sensor,
        });
        self.wrench_ext_at_control = control.wrench_ext_at_control;
        match &control.fault {
            Some(fault) => Err(Failure::ControllerAbort { fault: *fault }),
            None => Ok(control),
        }
    }

    pub(super) fn comply(
        &mut self,
        now_s: f64,
        depth_m: f64,
        obs: &Observation,
        wrench_ext_in_sensor: &Wrench,
    ) -> TaskOutput {
        if self.ramping
            && let Some(full) = self.full_setpoint
        {
            self.ramp_setpoint(&full, now_s);
        }
        if let Err(failure) = self.probe_cycle(now_s, obs) {
            return self.fail(failure, depth_m);
        }
        let control = match self.step_controller(obs, wrench_ext_in_sensor) {
            Ok(control) => control,
            Err(failure) => return self.fail(failure, depth_m),
        };
        let mut twist = control.twist_cmd_in_base;
        if self.phase == Phase::OrientationAdjustment && self.at_rim(depth_m) {
            twist = self.hold_tilt(obs, &twist);
            if let Some(steered) = self.steer_off_the_rim(depth_m, obs, &twist) {
                twist = steered;
                // Moving toward the hole is progress of its own: the jam detector waits.
                self.progress_time_s = now_s;
            }
        }

        if depth_m > self.progress_depth_m + self.config.jam_min_progress_m {
            self.progress_time_s = now_s;
            self.progress_depth_m = depth_m;
        } else if now_s - self.progress_time_s > self.config.jam_window_s {
            if self.may_recover(depth_m) {
                return self.start_recovery(depth_m, obs);
            }
            let w = &self.contact_filtered;
            let inserted_m = depth_m - self.reference_depth_m;
            let failure = if w.torque.norm() > self.config.settled_torque_nm
                && w.force.xy().norm() > self.config.settled_lateral_force_n
            {
                Failure::Wedged {
                    depth_m: inserted_m,
                    window_s: self.config.jam_window_s,
                    torque_nm: w.torque.norm(),
                    lateral_force_n: w.force.xy().norm(),
                }
            } else {
                Failure::Jammed {
                    depth_m: inserted_m,
                    window_s: self.config.jam_window_s,
                    min_progress_m: self.config.jam_min_progress_m,
                }
            };
            return self.fail(failure, depth_m);
        }

        if self.phase == Phase::OrientationAdjustment {
            let w = &self.contact_filtered;
            let settled = w.torque.norm() < self.config.settled_torque_nm
                && w.force.xy().norm() < self.config.settled_lateral_force_n;
            // While F_d still ramps up the wrist is still being compressed: judge resting or
            // sinking only at the full force.
            if settled && self.ramping && self.config.search_radius_m > 0.0 {
                self.settled_since_s = None;
            } else if settled {
                if self.settled_since_s.is_none() {
                    self.settled_since_s = Some(now_s);
                    self.settled_depth_m = depth_m;
                }
                let since = self.settled_since_s.unwrap_or(now_s);
                if now_s - since >= self.config.settled_hold_s {
                    // A peg sinking freely moves F_d/B along the axis: with the damping a stiff
                    // contact needs that can be a fraction of a millimetre over the hold, so
                    // "not sinking" is judged against it as well as against the drop.
                    let free_sink_m = self.full_setpoint.map_or(f64::INFINITY, |sp| {
                        sp.wrench_desired().force.norm() / self.controller.gains().damping()[2]
                    }) * self.config.settled_hold_s;
                    let still_m = self.config.search_drop_m.min(0.3 * free_sink_m);
                    let resting = depth_m - self.contact_depth_m < self.config.insertion_progress_m
                        && (depth_m - self.settled_depth_m).abs() < still_m;
                    if resting && self.config.search_radius_m > 0.0 {
                        // Pressing on a flat surface with nothing pushing sideways and not
                        // sinking: the peg is beside the hole, not in it.
                        self.start_search(now_s, depth_m, obs);
                        return self.output(twist, depth_m);
                    }
                    if !resting {
                        self.phase = Phase::Insertion;
                    }
                }
            } else {
                self.settled_since_s = None;
            }
            if depth_m - self.contact_depth_m >= self.config.insertion_progress_m {
                self.phase = Phase::Insertion;
            }
        }
        self.output(twist, depth_m)
    }

    /// `F_d` on the ramp from `contact_force_n` (along the set-point's direction) to `full`.
    pub(super) fn ramp_setpoint(&mut self, full: &Setpoint, now_s: f64) {
        let full_wrench = full.wrench_desired();
        let magnitude = full_wrench.to_vector6().norm();
        let start = if magnitude > 0.0 {
            (self.config.contact_force_n / magnitude).min(1.0)
        } else {
            1.0
        };
        let progress = ((now_s - self.contact_time_s) / self.config.force_ramp_s).clamp(0.0, 1.0);
        let scale = start + (1.0 - start) * progress;
        if progress >= 1.0 {
            self.ramping = false;
            self.controller.set_setpoint(*full);
            return;
        }
        let v = full_wrench.to_vector6() * scale;
        // Finite by construction: a scaled finite set-point.
        if let Ok(sp) = Setpoint::new(Wrench::from_vector6(&v), full.twist_desired()) {
            self.controller.set_setpoint(sp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::insertion::test_support::*;
    use crate::insertion::{Outcome, TaskConfig};
    use peghole_admittance::Fault;
    use peghole_spatial::Twist;

    #[test]
    fn settles_into_insertion_then_done_at_target_depth() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.002));
        // Contact at the entry (depth ≥ 0): 10 N of axial reaction, no torque, no lateral force.
        let mut plant = surface_at_entry(g, -0.002, 10.0);
        let outputs = run(&mut task, &mut plant, 40_000);
        let phases: Vec<Phase> = outputs.iter().map(|o| o.phase).collect();
        let first = |p: Phase| phases.iter().position(|&q| q == p);
        let contact = first(Phase::OrientationAdjustment).expect("contact");
        let insertion = first(Phase::Insertion).expect("insertion");
        let done = first(Phase::Done).expect("done");
        assert!(contact < insertion && insertion < done);
        // Settled from the contact cycle on: once F_d has ramped up, the hold time decides
        // the switch (and the peg is sinking, so it is insertion, not a search).
        let held_s = (insertion - contact) as f64 * PERIOD_S;
        assert!(
            (held_s - config.force_ramp_s - config.settled_hold_s).abs() <= 2.0 * PERIOD_S,
            "{held_s}"
        );
        // Insertion counts from where the tip met the surface.
        assert!(outputs[done].inserted_m >= config.target_depth_m);
        assert!(outputs[done - 1].inserted_m < config.target_depth_m);
        let surface = task.surface_depth_m().expect("touched");
        assert!((outputs[done].depth_m - surface - outputs[done].inserted_m).abs() < 1e-12);
        assert_eq!(task.outcome(), Some(Outcome::Inserted));
        assert_eq!(outputs[done].twist_cmd_in_base, Twist::zero());
        assert!(task.failure().is_none());
    }

    #[test]
    fn unsettled_contact_switches_to_insertion_by_progress() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.005));
        // A steady 0.2 N·m tip torque about x_T: never settles, but the peg slides in.
        let sensor_from_tip = g.flange_from_sensor.inverse() * g.flange_from_tip;
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.001),
            wrench_ext_in_sensor: move |_, depth: f64| {
                if depth >= 0.0 {
                    Wrench::from_array([0.0, 0.0, -10.0, 0.2, 0.0, 0.0])
                        .transformed(&sensor_from_tip)
                } else {
                    Wrench::zero()
                }
            },
        };
        let outputs = run(&mut task, &mut plant, 40_000);
        let contact = outputs
            .iter()
            .position(|o| o.phase == Phase::OrientationAdjustment)
            .expect("contact");
        let insertion = outputs
            .iter()
            .position(|o| o.phase == Phase::Insertion)
            .expect("insertion by progress");
        let progress = outputs[insertion].depth_m - outputs[contact].depth_m;
        assert!(progress >= config.insertion_progress_m);
        assert!(progress < config.insertion_progress_m + 0.005 * PERIOD_S * 2.0);
        assert_eq!(outputs.last().map(|o| o.phase), Some(Phase::Done));
    }

    #[test]
    fn no_progress_is_a_jam() {
        let g = geometry();
        // No search: a peg resting on a surface is then stuck where it is; no recovery (the
        // next test): the jam is declared where it happens.
        let config = TaskConfig {
            search_radius_m: 0.0,
            max_recoveries: 0,
            ..TaskConfig::default()
        };
        // The controller commands nothing: the peg sits at the entry with 10 N on it.
        let mut task = Task::new(config.clone(), g, controller_pushing(0.0));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, 0.0),
            wrench_ext_in_sensor: move |_, _| push_back_at_tip_in_sensor(&g, 10.0),
        };
        let outputs = run(&mut task, &mut plant, 10_000);
        let last = outputs.last().expect("ran");
        assert!(
            matches!(last.failure, Some(Failure::Jammed { .. })),
            "{last:?}"
        );
        assert_eq!(task.outcome(), Some(Outcome::Jammed));
        let contact = outputs
            .iter()
            .position(|o| o.phase != Phase::Approach)
            .expect("contact");
        let stalled_s = (outputs.len() - 1 - contact) as f64 * PERIOD_S;
        assert!(
            (stalled_s - config.jam_window_s).abs() <= 2.0 * PERIOD_S,
            "{stalled_s}"
        );
        assert_eq!(task.phase(), Phase::Failed);
    }

    #[test]
    fn a_peg_stuck_at_the_rim_is_lifted_and_set_down_again_before_it_is_jammed() {
        let g = geometry();
        let config = TaskConfig {
            search_radius_m: 0.0,
            ..TaskConfig::default()
        };
        let mut task = Task::new(config.clone(), g, controller_pushing(0.0));
        // A surface at the entry that holds the peg wherever it is set down.
        let mut plant = surface_at_entry(g, -0.001, 10.0);
        let outputs = run(&mut task, &mut plant, 40_000);
        let last = outputs.last().expect("ran");
        assert!(
            matches!(last.failure, Some(Failure::Jammed { .. })),
            "{last:?}"
        );
        // Each recovery starts with a lift clear of the surface, then a new approach.
        let mut recoveries = 0;
        let mut lowest_in_recovery = f64::INFINITY;
        for pair in outputs.windows(2) {
            if pair[1].phase == Phase::Recover {
                lowest_in_recovery = lowest_in_recovery.min(pair[1].depth_m);
                if pair[0].phase != Phase::Recover {
                    recoveries += 1;
                }
            }
            if pair[0].phase == Phase::Recover && pair[1].phase != Phase::Recover {
                assert_eq!(pair[1].phase, Phase::Approach);
            }
        }
        assert_eq!(recoveries, config.max_recoveries);
        assert!(
            lowest_in_recovery <= -config.recover_lift_m + 1e-4,
            "lifted to {lowest_in_recovery} m"
        );
        assert!(
            task.take_notes()
                .iter()
                .any(|n| n.message.contains("recovery 3 of 3"))
        );
    }

    #[test]
    fn slow_progress_runs_into_the_timeout() {
        let g = geometry();
        let config = TaskConfig {
            timeout_s: 1.5,
            ..TaskConfig::default()
        };
        // 1 mm/s is progress enough for the jam detector but the target is 25 mm away.
        let mut task = Task::new(config.clone(), g, controller_pushing(0.001));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, 0.0),
            wrench_ext_in_sensor: move |_, _| push_back_at_tip_in_sensor(&g, 10.0),
        };
        let outputs = run(&mut task, &mut plant, 10_000);
        let last = outputs.last().expect("ran");
        let Some(Failure::Timeout {
            elapsed_s, phase, ..
        }) = &last.failure
        else {
            panic!("expected a timeout, got {:?}", last.failure);
        };
        assert!(*elapsed_s > config.timeout_s && *elapsed_s < config.timeout_s + 2.0 * PERIOD_S);
        assert_ne!(*phase, Phase::Approach);
    }

    #[test]
    fn controller_abort_fails_the_task_and_stops() {
        let g = geometry();
        let mut controller = controller_pushing(0.002);
        controller.fail_after_steps = Some(5);
        let mut task = Task::new(TaskConfig::default(), g, controller);
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, 0.0),
            wrench_ext_in_sensor: move |_, _| push_back_at_tip_in_sensor(&g, 10.0),
        };
        let outputs = run(&mut task, &mut plant, 1_000);
        let last = outputs.last().expect("ran");
        assert!(
            matches!(
                &last.failure,
                Some(Failure::ControllerAbort {
                    fault: Fault::ForceLimit { .. }
                })
            ),
            "{:?}",
            last.failure
        );
        assert_eq!(task.outcome(), Some(Outcome::OverForceAbort));
        // The message carries the controller's fault, as `--json`'s `failure` shows it.
        let message = last.failure.as_ref().map(ToString::to_string);
        assert_eq!(
            message.as_deref(),
            Some("controller abort: force 120.0 N exceeds the abort limit 100.0 N")
        );
        assert_eq!(last.twist_cmd_in_base, Twist::zero());
        // Once failed, the task stays failed and commands zero.
        let (obs, w) = plant.observe(&task);
        let after = task.step(&obs, &w);
        assert_eq!(after.phase, Phase::Failed);
        assert_eq!(after.twist_cmd_in_base, Twist::zero());
    }
}
