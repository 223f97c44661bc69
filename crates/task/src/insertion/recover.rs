//! Recovery from a rim catch: a peg that stops making progress less than `recover_max_depth_m`
//! below the surface it met is caught at the rim (tipped into the hole about its edge, or
//! resting on it), not jammed in the bore. Before calling it jammed the task lifts the tip
//! `recover_lift_m` above that surface with the tool squared to the taught axis, moves it
//! `recover_shift_m` toward the hole, and approaches again; `max_recoveries` times at most.
//!
//! Which way the hole is: a peg tipped into the hole pivots about the rim on the far side
//! from the hole, so its top leans toward the hole's centre. The tool axis (flange to tip) then
//! has a component away from the hole in the entry plane, and the hole lies along minus that.
//! A peg caught with no tilt to speak of (under `rim_max_tilt_deg` / 4) is re-centred by the
//! moment about the tip instead, as the rim steering reads it (`rim.rs`); with neither, it is
//! lifted and set down again where it was.

use nalgebra::{Vector2, Vector3};
use peghole_spatial::Twist;

use super::{ContactController, Failure, Phase, Task, TaskOutput};
use crate::plant::Observation;

/// Where a recovery is.
#[derive(Debug, Clone, Copy)]
pub(super) struct Recovery {
    /// Lifting (true) or moving sideways (false).
    lifting: bool,
    /// Where the tip goes in the taught entry plane (x, y), m.
    target_in_hole: Vector2<f64>,
    /// Depth the tip is lifted to, m below the taught entry.
    lift_to_depth_m: f64,
    /// Depth when the lift started (how far it has come, against a peg that holds fast), m.
    start_depth_m: f64,
}

impl<C: ContactController> Task<C> {
    /// True when a peg that stopped making progress may be caught at the rim and another
    /// recovery is allowed.
    pub(super) fn may_recover(&self, depth_m: f64) -> bool {
        self.recoveries < self.config.max_recoveries
            && depth_m - self.reference_depth_m < self.config.recover_max_depth_m
    }

    /// Starts a recovery: the controller's twist is dropped, and the tip is lifted.
    pub(super) fn start_recovery(&mut self, depth_m: f64, obs: &Observation) -> TaskOutput {
        self.recoveries += 1;
        let hole_from_tip = self.tip_in_hole(&obs.base_from_flange);
        let here = hole_from_tip.translation.vector.xy();
        // The tool axis in the hole frame; its in-plane part points away from the hole.
        let axis_in_hole = hole_from_tip.rotation * Vector3::z();
        let lean = axis_in_hole.xy();
        let tilt_floor = (self.config.rim_max_tilt_deg / 4.0).to_radians().sin();
        let direction = if lean.norm() > tilt_floor {
            Some(-lean / lean.norm())
        } else {
            let w = self.steer_filtered;
            let toward_in_tool = Vector3::new(w.torque.y, -w.torque.x, 0.0);
            (hole_from_tip.rotation * toward_in_tool)
                .xy()
                .try_normalize(1e-9)
        };
        let shift = direction.map_or(Vector2::zeros(), |d| d * self.config.recover_shift_m);
        self.recovery = Some(Recovery {
            lifting: true,
            target_in_hole: here + shift,
            lift_to_depth_m: self.reference_depth_m - self.config.recover_lift_m,
            start_depth_m: depth_m,
        });
        self.note(
            false,
            format!(
                "caught at the rim {:.2} mm below the surface: recovery {} of {} (lift {:.1} mm, \
                 move {:.2} mm toward the hole, approach again)",
                (depth_m - self.reference_depth_m) * 1e3,
                self.recoveries,
                self.config.max_recoveries,
                self.config.recover_lift_m * 1e3,
                shift.norm() * 1e3,
            ),
        );
        self.phase = Phase::Recover;
        self.output(Twist::zero(), depth_m)
    }

    /// One cycle of the recovery: lift along the taught axis (the tool squaring to it about the
    /// tip), then move sideways in the entry plane, then back to the approach. A peg that does
    /// not come up (the contact force still above twice `F_d` once the flange has lifted more
    /// than `recover_lift_m`) is jammed after all.
    pub(super) fn recover(&mut self, now_s: f64, depth_m: f64, obs: &Observation) -> TaskOutput {
        let mut recovery = self
            .recovery
            .expect("invariant: the recover phase starts with its state");
        let c = &self.config;
        let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
        if recovery.lifting {
            let full_n = self
                .full_setpoint
                .map_or(c.contact_force_n, |sp| sp.wrench_desired().force.norm());
            let lifted_m = recovery.start_depth_m - depth_m;
            if self.contact_filtered.force.norm() > 2.0 * full_n.max(c.contact_force_n)
                && lifted_m > c.recover_lift_m
            {
                return self.fail(
                    Failure::Jammed {
                        depth_m: depth_m - self.reference_depth_m,
                        window_s: c.jam_window_s,
                        min_progress_m: c.jam_min_progress_m,
                    },
                    depth_m,
                );
            }
            if depth_m > recovery.lift_to_depth_m {
                let twist = self.move_tip(obs, &(-Vector3::z() * c.approach_speed_m_per_s));
                self.recovery = Some(recovery);
                return self.output(twist, depth_m);
            }
            recovery.lifting = false;
        }
        let to_go = recovery.target_in_hole - here.xy();
        if to_go.norm() > 2e-5 {
            let speed = c.steer_speed_m_per_s.max(1e-3);
            let v = to_go.normalize() * speed.min(to_go.norm() * 20.0);
            let twist = self.move_tip(obs, &Vector3::new(v.x, v.y, 0.0));
            self.recovery = Some(recovery);
            return self.output(twist, depth_m);
        }
        // Set down again: the approach finds the surface (or the chamfer) and the contact
        // phases start over, with the gains the first touch chose.
        self.recovery = None;
        self.phase = Phase::Approach;
        self.contact_cycles = 0;
        self.progress_time_s = now_s;
        self.progress_depth_m = depth_m;
        let twist = self.move_tip(obs, &(Vector3::z() * c.approach_speed_m_per_s));
        self.output(twist, depth_m)
    }
}
