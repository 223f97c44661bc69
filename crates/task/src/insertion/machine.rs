//! The phase state machine [`Task`]: one [`Task::step`] per control cycle, the checks every
//! cycle makes (start below the entry, target depth, overall timeout), the approach and the
//! bore check. The contact phases are in `controller`, the hole search in `search`.

use nalgebra::{Isometry3, Vector3};
use peghole_admittance::Setpoint;
use peghole_spatial::{Twist, Wrench};

use super::probe::{ContactStiffness, Probe, TaskNote};
use super::recover::Recovery;
use super::search::Search;
use super::{ContactController, Failure, Outcome, Phase, TaskConfig, TaskGeometry, TaskOutput};
use crate::plant::Observation;

/// The insertion state machine. Create one per run; feed it every cycle.
#[derive(Debug, Clone)]
pub struct Task<C> {
    pub(super) config: TaskConfig,
    pub(super) geometry: TaskGeometry,
    pub(super) controller: C,
    pub(super) phase: Phase,
    /// Time of the first cycle, s.
    pub(super) start_time_s: Option<f64>,
    /// Time of the previous cycle, s (for the filter's dt).
    pub(super) last_time_s: Option<f64>,
    /// Depth at the first cycle (approach travel reference), m.
    pub(super) start_depth_m: f64,
    /// Low-passed contact wrench at the tip in {T}.
    pub(super) contact_filtered: Wrench,
    /// The same through the slower `steer_filter_s` low-pass: the moment steering reads it.
    pub(super) steer_filtered: Wrench,
    /// The controller's filtered external wrench at the control point (zero in approach).
    pub(super) wrench_ext_at_control: Wrench,
    /// Consecutive cycles above the contact threshold.
    pub(super) contact_cycles: u32,
    /// Depth when contact was declared, m.
    pub(super) contact_depth_m: f64,
    /// Time contact was declared, s.
    pub(super) contact_time_s: f64,
    /// The controller's full set-point, taken when contact is declared.
    pub(super) full_setpoint: Option<Setpoint>,
    /// True while `F_d` is still ramping up.
    pub(super) ramping: bool,
    /// Since when the tip wrench has been below the settling limits, s.
    pub(super) settled_since_s: Option<f64>,
    /// Jam detector checkpoint: time and depth of the last real progress.
    pub(super) progress_time_s: f64,
    pub(super) progress_depth_m: f64,
    /// Depth at the start of the current settled stretch (to tell a peg resting on a surface
    /// from one sinking in).
    pub(super) settled_depth_m: f64,
    /// The depth insertion is measured from (see [`TaskOutput::inserted_m`]), m.
    pub(super) reference_depth_m: f64,
    /// A contact has been declared at some point in the run.
    pub(super) touched: bool,
    /// Where the approach met a surface: tip depth below the taught entry, m.
    pub(super) surface_met_m: Option<f64>,
    /// The hole search, once one has started (kept to resume after a false drop).
    pub(super) search: Option<Search>,
    /// The wall check after an insertion without contact.
    pub(super) verify_start_in_hole: Option<Vector3<f64>>,
    /// Time spent in the search phase, s.
    pub(super) search_time_s: f64,
    pub(super) failure: Option<Failure>,
    /// The unfiltered contact wrench at the tip in {T} (the stiffness probe's samples).
    pub(super) contact_raw: Wrench,
    /// The oldest sensor reading seen so far, s (part of the loop's delay).
    pub(super) max_reading_age_s: f64,
    /// The controller's gains as configured, before the first touch raised them.
    pub(super) configured_gains: Option<peghole_admittance::Gains>,
    /// The stiffness probe.
    pub(super) probe: Probe,
    /// Its result.
    pub(super) contact_stiffness: Option<ContactStiffness>,
    /// Lines for the operator not yet taken.
    pub(super) notes: Vec<TaskNote>,
    /// Where the tip first met a surface (taught entry plane, x, y): the steering stays within
    /// `search_radius_m` of it, and the search's finer passes start there.
    pub(super) steer_origin_in_hole: Option<nalgebra::Vector2<f64>>,
    /// The rim-catch recovery under way.
    pub(super) recovery: Option<Recovery>,
    /// Recoveries started so far.
    pub(super) recoveries: u32,
}

impl<C: ContactController> Task<C> {
    /// A task that has not run yet. `config` must have passed [`TaskConfig::validate`].
    pub fn new(config: TaskConfig, geometry: TaskGeometry, controller: C) -> Self {
        Self {
            config,
            geometry,
            controller,
            phase: Phase::Approach,
            start_time_s: None,
            last_time_s: None,
            start_depth_m: 0.0,
            contact_filtered: Wrench::zero(),
            steer_filtered: Wrench::zero(),
            wrench_ext_at_control: Wrench::zero(),
            contact_cycles: 0,
            contact_depth_m: 0.0,
            contact_time_s: 0.0,
            full_setpoint: None,
            ramping: false,
            settled_since_s: None,
            progress_time_s: 0.0,
            progress_depth_m: 0.0,
            settled_depth_m: 0.0,
            reference_depth_m: 0.0,
            touched: false,
            surface_met_m: None,
            search: None,
            verify_start_in_hole: None,
            search_time_s: 0.0,
            failure: None,
            contact_raw: Wrench::zero(),
            max_reading_age_s: 0.0,
            configured_gains: None,
            probe: Probe::default(),
            contact_stiffness: None,
            notes: Vec::new(),
            steer_origin_in_hole: None,
            recovery: None,
            recoveries: 0,
        }
    }

    /// Time spent searching for the hole so far, s.
    pub fn search_time_s(&self) -> f64 {
        self.search_time_s
    }

    /// Depth of the tip below the taught entry where it first met a surface, m; `None` before
    /// any contact.
    pub fn surface_depth_m(&self) -> Option<f64> {
        self.surface_met_m
    }

    /// What happened to the part so far: `None` while the task runs.
    pub fn outcome(&self) -> Option<Outcome> {
        match self.phase {
            Phase::Done => Some(Outcome::Inserted),
            Phase::Failed => Some(
                self.failure
                    .as_ref()
                    .map_or(Outcome::Fault, Failure::outcome),
            ),
            _ => None,
        }
    }

    /// The tip in the taught hole frame for a flange pose.
    pub(super) fn tip_in_hole(&self, base_from_flange: &Isometry3<f64>) -> Isometry3<f64> {
        self.geometry.base_from_hole.inverse() * base_from_flange * self.geometry.flange_from_tip
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Why the task failed, once it has.
    pub fn failure(&self) -> Option<&Failure> {
        self.failure.as_ref()
    }

    /// The task's configuration.
    pub fn config(&self) -> &TaskConfig {
        &self.config
    }

    /// The geometry the task was given.
    pub fn geometry(&self) -> &TaskGeometry {
        &self.geometry
    }

    /// Depth of the tip below the hole entry along the hole axis for a flange pose, m.
    pub fn depth_m(&self, base_from_flange: &Isometry3<f64>) -> f64 {
        let hole_from_tip = self.geometry.base_from_hole.inverse()
            * base_from_flange
            * self.geometry.flange_from_tip;
        hole_from_tip.translation.vector.z
    }

    /// One control cycle: the plant's observation and the compensated external wrench on the
    /// tool in the sensor frame (`F − F0 − g_S`, paper eqs. 20–21) in, the command out.
    pub fn step(&mut self, obs: &Observation, wrench_ext_in_sensor: &Wrench) -> TaskOutput {
        let depth_m = self.depth_m(&obs.base_from_flange);
        if !self.phase.is_terminal() {
            // A NaN would poison the contact filter for the rest of the run (and the approach
            // does not run the controller, whose own check would catch it): stop here.
            let pose = &obs.base_from_flange;
            let reading = if !(pose.translation.vector.iter().all(|v| v.is_finite())
                && pose.rotation.coords.iter().all(|v| v.is_finite()))
            {
                Some("flange pose")
            } else if !wrench_ext_in_sensor
                .to_vector6()
                .iter()
                .all(|v| v.is_finite())
            {
                Some("compensated wrench")
            } else {
                None
            };
            if let Some(reading) = reading {
                let depth_m = if depth_m.is_finite() { depth_m } else { 0.0 };
                return self.fail(Failure::NonFiniteReading { reading }, depth_m);
            }
        }
        let now_s = obs.time_s;
        let first_cycle = self.start_time_s.is_none();
        let start_s = *self.start_time_s.get_or_insert_with(|| {
            self.start_depth_m = depth_m;
            now_s
        });
        // The first cycle takes the sample as is; later ones blend by their real dt.
        let dt_s = self
            .last_time_s
            .map_or(f64::INFINITY, |last| (now_s - last).max(0.0));
        self.last_time_s = Some(now_s);
        self.update_contact_filter(wrench_ext_in_sensor, dt_s);
        if obs.wrench_age_s.is_finite() && obs.wrench_age_s > self.max_reading_age_s {
            self.max_reading_age_s = obs.wrench_age_s;
        }

        if self.phase.is_terminal() {
            return self.output(Twist::zero(), depth_m);
        }
        if first_cycle && depth_m > self.config.entry_tolerance_m {
            return self.fail(
                Failure::StartsBelowEntry {
                    depth_m,
                    tolerance_m: self.config.entry_tolerance_m,
                },
                depth_m,
            );
        }
        if first_cycle && let Err(failure) = self.check_worst_case() {
            return self.fail(failure, depth_m);
        }
        if depth_m - self.reference_depth_m >= self.config.target_depth_m {
            if self.touched {
                self.phase = Phase::Done;
                return self.output(Twist::zero(), depth_m);
            }
            if self.phase != Phase::Verify {
                // Deep enough, yet nothing was ever touched: an open bore or thin air. Only a
                // wall found sideways tells them apart.
                self.phase = Phase::Verify;
                self.contact_cycles = 0;
                self.verify_start_in_hole =
                    Some(self.tip_in_hole(&obs.base_from_flange).translation.vector);
            }
        }
        let elapsed_s = now_s - start_s;
        if elapsed_s > self.config.timeout_s {
            return self.fail(
                Failure::Timeout {
                    elapsed_s,
                    phase: self.phase,
                    limit_s: self.config.timeout_s,
                },
                depth_m,
            );
        }

        match self.phase {
            Phase::Approach => self.approach(now_s, depth_m, obs, wrench_ext_in_sensor),
            Phase::OrientationAdjustment | Phase::Insertion => {
                self.comply(now_s, depth_m, obs, wrench_ext_in_sensor)
            }
            Phase::Search => self.search(now_s, depth_m, obs, wrench_ext_in_sensor),
            Phase::Verify => self.verify(depth_m, obs),
            Phase::Recover => self.recover(now_s, depth_m, obs),
            Phase::Done | Phase::Failed => unreachable!("terminal phases returned above"),
        }
    }

    fn approach(
        &mut self,
        now_s: f64,
        depth_m: f64,
        obs: &Observation,
        wrench_ext_in_sensor: &Wrench,
    ) -> TaskOutput {
        self.approach_sample(obs);
        if self.contact_confirmed() {
            let tolerance_m = self.config.entry_tolerance_m;
            if depth_m < -tolerance_m {
                return self.fail(
                    Failure::SurfaceAboveEntry {
                        height_m: -depth_m,
                        tolerance_m,
                    },
                    depth_m,
                );
            }
            // A contact near the entry plane is the surface the depth counts from; one deeper
            // down is the bore wall of a peg that entered untouched, and the depth keeps
            // counting from the taught entry.
            self.reference_depth_m = if depth_m <= tolerance_m { depth_m } else { 0.0 };
            self.touched = true;
            // A recovery's second approach meets the same surface: the first contact stays
            // the one reported.
            self.surface_met_m.get_or_insert(depth_m);
            let here = self
                .tip_in_hole(&obs.base_from_flange)
                .translation
                .vector
                .xy();
            self.steer_origin_in_hole.get_or_insert(here);
            self.phase = Phase::OrientationAdjustment;
            self.contact_depth_m = depth_m;
            self.progress_time_s = now_s;
            self.progress_depth_m = depth_m;
            self.settled_since_s = None;
            self.contact_time_s = now_s;
            self.controller.reset();
            if let Err(failure) = self.first_touch(obs) {
                return self.fail(failure, depth_m);
            }
            let full = *self.full_setpoint.get_or_insert(self.controller.setpoint());
            self.ramping = true;
            self.ramp_setpoint(&full, now_s);
            return self.comply(now_s, depth_m, obs, wrench_ext_in_sensor);
        }
        let travel_m = depth_m - self.start_depth_m;
        // Past the taught entry (by more than its tolerance) the tip is in the bore, whatever
        // the force said: a peg that slid in below the contact threshold goes on to the target
        // depth and the bore check, not to `NoContact`.
        let in_bore = depth_m > self.config.entry_tolerance_m;
        if travel_m > self.config.approach_max_travel_m && !in_bore {
            return self.fail(
                Failure::NoContact {
                    travel_m,
                    limit_m: self.config.approach_max_travel_m,
                },
                depth_m,
            );
        }
        let twist = self.move_tip(obs, &(Vector3::z() * self.config.approach_speed_m_per_s));
        self.output(twist, depth_m)
    }

    /// The flange twist that moves the tip at `tip_velocity_in_hole` (taught hole frame) while
    /// the tool axis turns toward the hole axis about the tip: `v_flange = v_tip − ω × r`,
    /// `r` = tip − flange origin in {B}.
    pub(super) fn move_tip(&self, obs: &Observation, tip_velocity_in_hole: &Vector3<f64>) -> Twist {
        let hole_rotation = self.geometry.base_from_hole.rotation;
        let hole_axis_in_base = hole_rotation * Vector3::z();
        let base_from_tip = obs.base_from_flange * self.geometry.flange_from_tip;
        let tool_axis_in_base = base_from_tip.rotation * Vector3::z();
        let angular =
            tool_axis_in_base.cross(&hole_axis_in_base) * self.config.approach_align_gain_per_s;
        let r = obs.base_from_flange.rotation * self.geometry.flange_from_tip.translation.vector;
        let linear = hole_rotation * tip_velocity_in_hole - angular.cross(&r);
        Twist::new(linear, angular)
    }

    /// Counts the cycles in a row with the filtered contact force above `contact_force_n`;
    /// true once there are `contact_confirm_cycles` of them.
    fn contact_confirmed(&mut self) -> bool {
        if self.contact_filtered.force.norm() > self.config.contact_force_n {
            self.contact_cycles += 1;
        } else {
            self.contact_cycles = 0;
        }
        self.contact_cycles >= self.config.contact_confirm_cycles
    }

    /// The wall check: the tip moves sideways (taught hole x) until the wall pushes back.
    fn verify(&mut self, depth_m: f64, obs: &Observation) -> TaskOutput {
        if self.contact_confirmed() {
            self.touched = true;
            self.phase = Phase::Done;
            return self.output(Twist::zero(), depth_m);
        }
        let start = self
            .verify_start_in_hole
            .expect("invariant: the verify phase starts with its start point");
        let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
        let travel_m = (here - start).xy().norm();
        if travel_m > self.config.verify_travel_m {
            return self.fail(Failure::NoWall { travel_m }, depth_m);
        }
        let twist = self.move_tip(obs, &(Vector3::x() * self.config.verify_speed_m_per_s));
        self.output(twist, depth_m)
    }

    /// First-order low-pass of the contact wrench at the tip in {T}: `W_c = −W_ext` moved from
    /// the sensor origin to the tip (ARCHITECTURE.md, wrench sign convention).
    fn update_contact_filter(&mut self, wrench_ext_in_sensor: &Wrench, dt_s: f64) {
        let tip_from_sensor =
            self.geometry.flange_from_tip.inverse() * self.geometry.flange_from_sensor;
        let contact_at_tip_in_tool = -wrench_ext_in_sensor.transformed(&tip_from_sensor);
        self.contact_raw = contact_at_tip_in_tool;
        // Exact discretisation of dW/dt = (W_in − W)/τ over dt (dt = ∞ → α = 1, dt = 0 → α = 0).
        let blend = |previous: &Wrench, tau_s: f64| {
            let alpha = 1.0 - (-dt_s / tau_s).exp();
            let previous = previous.to_vector6();
            Wrench::from_vector6(
                &(previous + (contact_at_tip_in_tool.to_vector6() - previous) * alpha),
            )
        };
        self.contact_filtered = blend(&self.contact_filtered, self.config.detect_filter_s);
        self.steer_filtered = blend(&self.steer_filtered, self.config.steer_filter_s);
    }

    pub(super) fn fail(&mut self, failure: Failure, depth_m: f64) -> TaskOutput {
        self.phase = Phase::Failed;
        self.failure = Some(failure);
        let mut out = self.output(Twist::zero(), depth_m);
        out.failure = self.failure.clone();
        out
    }

    pub(super) fn output(&self, twist_cmd_in_base: Twist, depth_m: f64) -> TaskOutput {
        TaskOutput {
            twist_cmd_in_base,
            phase: self.phase,
            depth_m,
            inserted_m: depth_m - self.reference_depth_m,
            contact_wrench_at_tip_in_tool: self.contact_filtered,
            wrench_ext_at_control: self.wrench_ext_at_control,
            failure: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;
    use crate::insertion::test_support::*;

    #[test]
    fn approach_moves_along_hole_axis_and_fails_without_contact() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.0));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.1),
            wrench_ext_in_sensor: |_, _| Wrench::zero(),
        };
        let outputs = run(&mut task, &mut plant, 20_000);
        let first = &outputs[0];
        assert_eq!(first.phase, Phase::Approach);
        // Hole z points down in the base frame: the approach goes down at the approach speed.
        let expected = Vector3::new(0.0, 0.0, -config.approach_speed_m_per_s);
        assert!((first.twist_cmd_in_base.linear - expected).norm() < 1e-12);
        assert_eq!(first.twist_cmd_in_base.angular, Vector3::zeros());
        let last = outputs.last().expect("ran");
        assert_eq!(last.phase, Phase::Failed);
        let Some(Failure::NoContact { travel_m, .. }) = &last.failure else {
            panic!("expected NoContact, got {:?}", last.failure);
        };
        // Fails on the first cycle past the allowance: one step of travel at most beyond it.
        let step_m = config.approach_speed_m_per_s * PERIOD_S;
        assert!(*travel_m > config.approach_max_travel_m);
        assert!(*travel_m <= config.approach_max_travel_m + step_m + 1e-12);
        assert_eq!(task.controller.resets, 0, "controller never engaged");
        assert_eq!(last.twist_cmd_in_base, Twist::zero());
    }

    #[test]
    fn approach_turns_the_tool_toward_the_hole_axis_about_the_tip() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.0));
        // Tool tilted 2° about the hole's x axis, rotated about the tip.
        let tilt = 2.0_f64.to_radians();
        let hole_from_tip = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, -0.01),
            UnitQuaternion::from_euler_angles(tilt, 0.0, 0.0),
        );
        let base_from_flange = g.base_from_hole * hole_from_tip * g.flange_from_tip.inverse();
        let obs = Observation {
            time_s: 0.0,
            base_from_flange,
            wrench_raw_in_sensor: Wrench::zero(),
            wrench_age_s: 0.0,
        };
        let out = task.step(&obs, &Wrench::zero());
        let hole_axis = g.base_from_hole.rotation * Vector3::z();
        let tool_axis = (base_from_flange * g.flange_from_tip).rotation * Vector3::z();
        let omega = out.twist_cmd_in_base.angular;
        // |ω| = gain · sin(tilt), and turning by ω reduces the angle to the hole axis.
        let expected = config.approach_align_gain_per_s * tilt.sin();
        assert!((omega.norm() - expected).abs() < 1e-12, "{omega:?}");
        let turned = UnitQuaternion::from_scaled_axis(omega * 0.01) * tool_axis;
        assert!(turned.angle(&hole_axis) < tool_axis.angle(&hole_axis));
        // The tip itself moves along the hole axis at the approach speed: v_tip = v + ω × r.
        let r = base_from_flange.rotation * g.flange_from_tip.translation.vector;
        let v_tip = out.twist_cmd_in_base.linear + omega.cross(&r);
        assert!((v_tip - hole_axis * config.approach_speed_m_per_s).norm() < 1e-12);
    }

    #[test]
    fn single_spike_does_not_count_as_contact_but_sustained_force_does() {
        let g = geometry();
        let config = TaskConfig {
            // No filtering: the test targets the debounce alone.
            detect_filter_s: 1e-9,
            ..TaskConfig::default()
        };
        let spike = push_back_at_tip_in_sensor(&g, 50.0);
        let mut task = Task::new(config, g, controller_pushing(0.0));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.001),
            // One cycle of 50 N at step 10, then a sustained 5 N from step 100 on.
            wrench_ext_in_sensor: move |t: f64, _| {
                let step = (t / PERIOD_S).round() as u64;
                if step == 10 {
                    spike
                } else if step >= 100 {
                    push_back_at_tip_in_sensor(&g, 5.0)
                } else {
                    Wrench::zero()
                }
            },
        };
        let outputs = run(&mut task, &mut plant, 103);
        assert!(outputs[..102].iter().all(|o| o.phase == Phase::Approach));
        // Steps 100, 101, 102 are above 3 N: contact on the third.
        assert_eq!(outputs[102].phase, Phase::OrientationAdjustment);
        assert_eq!(task.controller.resets, 1);
        assert_eq!(
            task.controller.steps, 1,
            "the controller runs on the contact cycle"
        );
        // The filtered contact wrench is W_c = −W_ext at the tip in {T}: +5 N along +z_T.
        let w = outputs[102].contact_wrench_at_tip_in_tool;
        assert!(
            (w.force - Vector3::new(0.0, 0.0, 5.0)).norm() < 1e-9,
            "{w:?}"
        );
        assert!(w.torque.norm() < 1e-9, "{w:?}");
    }

    #[test]
    fn depth_is_measured_along_the_hole_axis_from_the_entry() {
        let g = geometry();
        let task = Task::new(TaskConfig::default(), g, controller_pushing(0.0));
        for depth in [-0.05, 0.0, 0.0123, 0.03] {
            let got = task.depth_m(&flange_at_depth(&g, depth));
            assert!((got - depth).abs() < 1e-12, "{got} vs {depth}");
        }
        // A lateral offset does not change the depth.
        let shifted = g.base_from_hole
            * Isometry3::translation(0.003, -0.002, 0.01)
            * g.flange_from_tip.inverse();
        assert!((task.depth_m(&shifted) - 0.01).abs() < 1e-12);
    }

    #[test]
    fn a_tip_that_starts_below_the_taught_entry_is_refused_before_moving() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config, g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, 0.045);
        plant.hole_radius_m = 1.0; // no surface: the peg "is" 45 mm deep
        let outputs = plant.run(&mut task, 10);
        assert_eq!(outputs.len(), 1, "fails on the first cycle");
        assert!(
            matches!(outputs[0].failure, Some(Failure::StartsBelowEntry { .. })),
            "{:?}",
            outputs[0].failure
        );
        assert_eq!(outputs[0].twist_cmd_in_base, Twist::zero());
        assert_eq!(task.outcome(), Some(Outcome::Fault));
        let msg = task.failure().expect("failed").to_string();
        assert!(msg.contains("cell geometry is wrong"), "{msg}");
    }

    #[test]
    fn a_surface_far_above_the_taught_entry_is_a_cell_error() {
        let g = geometry();
        let mut task = Task::new(TaskConfig::default(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.02);
        plant.surface_z_m = -0.01;
        plant.hole_xy_m = [0.01, 0.0];
        let outputs = plant.run(&mut task, 100_000);
        let last = outputs.last().expect("ran");
        assert!(
            matches!(last.failure, Some(Failure::SurfaceAboveEntry { height_m, .. }) if (height_m - 0.01).abs() < 1e-4),
            "{:?}",
            last.failure
        );
        assert_eq!(task.outcome(), Some(Outcome::HoleNotFound));
    }

    #[test]
    fn a_non_finite_reading_stops_the_arm_in_the_approach() {
        let g = geometry();
        let mut task = Task::new(TaskConfig::default(), g, controller_pushing(0.0));
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.005),
            // Ten good cycles, then a NaN force.
            wrench_ext_in_sensor: |t: f64, _| {
                if t < 0.01 {
                    Wrench::zero()
                } else {
                    Wrench::from_array([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0])
                }
            },
        };
        let outputs = run(&mut task, &mut plant, 1_000);
        let last = outputs.last().expect("ran");
        assert!(
            outputs.len() < 20,
            "stopped on the bad cycle: {}",
            outputs.len()
        );
        assert_eq!(
            last.failure,
            Some(Failure::NonFiniteReading {
                reading: "compensated wrench"
            })
        );
        assert_eq!(last.twist_cmd_in_base, Twist::zero());
        assert_eq!(task.outcome(), Some(Outcome::Fault));
    }

    /// An open bore, starting 2 mm above it: nothing is touched on the way down; the wall
    /// pushes back from 0.02 mm off the axis. Asserts the run goes approach → verify → done.
    fn inserts_into_an_open_bore(config: TaskConfig) -> Task<ScriptedController> {
        let g = geometry();
        let mut task = Task::new(config, g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.002);
        plant.hole_radius_m = 1e-4;
        plant.wall_gap_m = Some(2e-5);
        let outputs = plant.run(&mut task, 100_000);
        assert_eq!(
            phases(&outputs),
            [Phase::Approach, Phase::Verify, Phase::Done],
            "{:?}",
            task.failure()
        );
        assert_eq!(task.outcome(), Some(Outcome::Inserted));
        task
    }

    #[test]
    fn a_tip_that_slid_into_the_bore_untouched_is_not_called_no_contact() {
        let g = geometry();
        // The approach allowance runs out 3 mm down the bore, short of the target depth: the
        // tip is in the bore, so it goes on to the target and the wall check.
        let config = TaskConfig {
            approach_max_travel_m: 0.005,
            ..TaskConfig::default()
        };
        inserts_into_an_open_bore(config.clone());
        // Above the entry the allowance still ends the approach.
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.02);
        plant.hole_radius_m = 1.0;
        let outputs = plant.run(&mut task, 100_000);
        assert!(
            matches!(
                outputs.last().and_then(|o| o.failure.clone()),
                Some(Failure::NoContact { .. })
            ),
            "{:?}",
            task.failure()
        );
    }

    #[test]
    fn reaching_depth_untouched_succeeds_only_against_a_bore_wall() {
        let g = geometry();
        let config = TaskConfig::default();
        // An open bore: nothing is touched on the way down; the wall pushes back from 0.02 mm
        // off the axis and holds the tip 0.1 mm off it.
        let task = inserts_into_an_open_bore(config.clone());
        assert_eq!(task.surface_depth_m(), None, "no surface was met");

        // Thin air: no wall within the check's travel.
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.002);
        plant.hole_radius_m = 1.0;
        let outputs = plant.run(&mut task, 100_000);
        let last = outputs.last().expect("ran");
        assert!(
            matches!(last.failure, Some(Failure::NoWall { travel_m }) if travel_m > config.verify_travel_m),
            "{:?}",
            last.failure
        );
        assert_eq!(task.outcome(), Some(Outcome::HoleNotFound));
        assert!(
            last.failure
                .as_ref()
                .is_some_and(|f| f.to_string().contains("peghole teach"))
        );
    }
}
