//! The hole search: the tip settled on the surface beside the hole, so it slides along an
//! Archimedean spiral `r = b·φ` (b = pitch/2π) about the point where it met the surface, in the
//! taught hole's entry plane, while the admittance controller keeps a lighter `F_d` along the
//! tool axis and the tool is held square to the taught axis. Where the moment about the tip
//! says the face is partly over the hole, the tip steers there instead (`rim.rs`); the moment
//! reaches `e_c` from the hole's axis, which is what bounds the pitch
//! (`TaskConfig::search_pitch_m`, docs/insertion-cells.md). The search ends when the tip sinks
//! far enough below the surface it slides on (`search_drop_m`, less on a stiff contact). A
//! pass that covers `search_radius_m` starts again from the contact point at half the pitch;
//! the search fails when `search_timeout_s` runs out.

use nalgebra::Vector3;
use peghole_admittance::Setpoint;
use peghole_spatial::{Twist, Wrench};

use super::{ContactController, Failure, Phase, Task, TaskOutput};
use crate::plant::Observation;

/// The state of the hole search: an Archimedean spiral `r = b·φ` (b = pitch/2π) about the
/// point where the tip met the surface, in the taught hole's entry plane.
#[derive(Debug, Clone, Copy)]
pub(super) struct Search {
    /// Spiral centre, in the taught hole frame (x, y), m.
    pub(super) centre_in_hole: Vector3<f64>,
    /// Spiral angle φ, rad.
    pub(super) angle_rad: f64,
    /// Depth of the surface the tip slides on, m (at full contact force).
    pub(super) surface_depth_m: f64,
    /// Time of the previous search cycle, s.
    pub(super) last_s: f64,
    /// Since when the spiral has been held because the tip started to sink, s.
    pub(super) paused_since_s: Option<f64>,
    /// This pass's pitch, m: `search_pitch_m`, halved for each pass that covered
    /// `search_radius_m` without finding the hole.
    pub(super) pitch_m: f64,
    /// Where the tip first met the surface, in the taught hole frame, m: each finer pass
    /// starts there.
    pub(super) origin_in_hole: Vector3<f64>,
    /// Whether a pass has covered `search_radius_m`.
    pub(super) covered: bool,
}

impl<C: ContactController> Task<C> {
    /// One cycle of the hole search: the admittance controller keeps `F_d` along the tool
    /// axis, the tool is held square to the taught axis, and the tip's position in the entry plane follows the spiral
    /// (feed-forward along it plus a proportional pull onto it). The search ends when the tip
    /// sinks `search_drop_m` below the surface it slides on — the hole — and the orientation
    /// adjustment takes over again; or when `search_timeout_s` runs out (a pass that leaves
    /// `search_radius_m` starts again at half the pitch).
    pub(super) fn search(
        &mut self,
        now_s: f64,
        depth_m: f64,
        obs: &Observation,
        wrench_ext_in_sensor: &Wrench,
    ) -> TaskOutput {
        /// Pull of the tip onto the spiral, 1/s: corrects the flange's tracking error within a
        /// few tens of ms without fighting the wrist's compliance.
        const TRACK_GAIN_PER_S: f64 = 20.0;
        let control = match self.step_controller(obs, wrench_ext_in_sensor) {
            Ok(control) => control,
            Err(failure) => return self.fail(failure, depth_m),
        };
        let mut search = self
            .search
            .expect("invariant: the search phase starts with its state");
        let dt_s = (now_s - search.last_s).max(0.0);
        search.last_s = now_s;
        self.search_time_s += dt_s;

        // The wrist relaxes to the lighter search force: the surface is the highest the tip
        // has been since.
        search.surface_depth_m = search.surface_depth_m.min(depth_m);
        self.reference_depth_m = search.surface_depth_m;
        let drop_m = self.search_drop_m();
        if depth_m - search.surface_depth_m > drop_m {
            // Dropped in: back to the paper's phases at full force, depth counted from the
            // surface.
            if let Some(full) = self.full_setpoint {
                self.controller.set_setpoint(full);
            }
            self.reference_depth_m = search.surface_depth_m;
            self.search = Some(search);
            self.phase = Phase::OrientationAdjustment;
            self.contact_depth_m = search.surface_depth_m;
            self.progress_time_s = now_s;
            self.progress_depth_m = depth_m;
            self.settled_since_s = None;
            return self.output(control.twist_cmd_in_base, depth_m);
        }

        // A tip that starts to sink, or a face that loses its support, is over the hole: hold
        // still and let it drop (moving on would drag its edge back out over the rim, or into
        // the far wall: a stiff wrist sinks slowly), for up to `settled_hold_s`.
        // A face with nothing under it holds for as long as it sinks; a sinking depth alone
        // (which the wrist's relaxing can fake) for `settled_hold_s`.
        let unloaded = self.contact_filtered.force.z < 0.5 * self.config.search_force_n;
        let dipping = depth_m - search.surface_depth_m > drop_m / 3.0;
        let paused = match (dipping || unloaded, search.paused_since_s) {
            (false, _) => {
                search.paused_since_s = None;
                false
            }
            (true, None) => {
                search.paused_since_s = Some(now_s);
                true
            }
            (true, Some(since)) => unloaded || now_s - since < self.config.settled_hold_s,
        };

        let b = search.pitch_m / std::f64::consts::TAU;
        // The moment about the tip points at a hole the face is partly over: go there rather
        // than on along the spiral. The spiral holds its angle meanwhile and moves with the
        // tip, so it goes on from wherever the steering leaves it.
        let held = self.square_to_taught(obs, &control.twist_cmd_in_base);
        // Pushed sideways harder than friction could (`NOT_FRICTION`): the peg's edge has
        // dipped into the hole and meets its wall. The admittance then has the tip, sideways
        // too: it moves off the wall, over the hole.
        let f = &self.contact_filtered.force;
        if f.xy().norm() > super::rim::NOT_FRICTION * f.z.max(self.config.search_force_n) {
            self.search = Some(search);
            return self.output(held, depth_m);
        }
        if paused {
            self.search = Some(search);
            let still = self.with_tip_lateral(obs, &held, &Vector3::zeros());
            return self.output(still, depth_m);
        }
        if let Some(steered) = self.steer_off_the_rim(depth_m, obs, &held) {
            let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
            let phi = search.angle_rad;
            let (sin, cos) = phi.sin_cos();
            search.centre_in_hole =
                Vector3::new(here.x, here.y, 0.0) - Vector3::new(b * phi * cos, b * phi * sin, 0.0);
            self.search = Some(search);
            return self.output(steered, depth_m);
        }

        // Arc length ds = b·√(1 + φ²)·dφ, at constant speed along the path where the turns
        // allow it: the spiral's curvature κ = (φ² + 2) / (b·(1 + φ²)^{3/2}) makes a
        // centripetal acceleration v²·κ, and the tool's mass, far above the tip, turns that
        // into a moment about the tip that the steering would read as a rim. So v ≤ √(a/κ).
        let phi = search.angle_rad;
        let curvature_per_m = (phi * phi + 2.0) / (b * (1.0 + phi * phi).powf(1.5));
        let speed = if paused {
            0.0
        } else {
            self.config
                .search_speed_m_per_s
                .min((self.config.search_max_acceleration_m_per_s2 / curvature_per_m).sqrt())
        };
        search.angle_rad += speed * dt_s / (b * (1.0 + phi * phi).sqrt());
        let mut phi = search.angle_rad;
        let mut radius_m = b * phi;
        if radius_m > self.config.search_radius_m {
            // The whole disc at this pitch, and no hole: a moment fainter than the pitch
            // assumed (a small peg in a hole with no chamfer). Again from the contact point,
            // at half the pitch, while the time lasts.
            search.covered = true;
            search.pitch_m *= 0.5;
            search.angle_rad = 0.0;
            search.centre_in_hole = search.origin_in_hole;
            phi = 0.0;
            radius_m = 0.0;
        }
        self.search = Some(search);
        if self.search_time_s > self.config.search_timeout_s {
            let searched_radius_m = if search.covered {
                self.config.search_radius_m
            } else {
                radius_m.min(self.config.search_radius_m)
            };
            return self.fail(
                Failure::HoleNotFound {
                    searched_radius_m,
                    radius_m: self.config.search_radius_m,
                    search_time_s: self.search_time_s,
                },
                depth_m,
            );
        }
        let (sin, cos) = phi.sin_cos();
        let target = search.centre_in_hole + Vector3::new(radius_m * cos, radius_m * sin, 0.0);
        let tangent = Vector3::new(cos - phi * sin, sin + phi * cos, 0.0).normalize();
        let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
        let lateral = tangent * speed + (target - here) * TRACK_GAIN_PER_S;
        let twist = self.with_tip_lateral(obs, &held, &lateral);
        self.output(twist, depth_m)
    }

    /// How far the tip must sink below the surface it slides on to have found the hole, m:
    /// `search_drop_m`, or less on a contact stiff enough that half the search force's
    /// compression of it, `0.5·F/k`, is less (a 10⁵ N/m wrist on a chamfer sinks a fraction
    /// of `search_drop_m` and would slide on it for good), but never below 50 µm.
    fn search_drop_m(&self) -> f64 {
        let measured = self
            .contact_stiffness
            .as_ref()
            .filter(|c| c.normal_rejected.is_none())
            .map(|c| c.normal.stiffness);
        match measured {
            Some(k) if k > 0.0 => (0.5 * self.config.search_force_n / k).clamp(
                5e-5_f64.min(self.config.search_drop_m),
                self.config.search_drop_m,
            ),
            _ => self.config.search_drop_m,
        }
    }

    /// The controller's twist with the tip's velocity in the taught entry plane replaced by
    /// `lateral_in_hole` (x, y of the hole frame; z ignored): the axial push and the rotation
    /// stay the admittance law's.
    pub(super) fn with_tip_lateral(
        &self,
        obs: &Observation,
        adm: &Twist,
        lateral_in_hole: &Vector3<f64>,
    ) -> Twist {
        let r = obs.base_from_flange.rotation * self.geometry.flange_from_tip.translation.vector;
        let hole_rotation = self.geometry.base_from_hole.rotation;
        let tip_in_hole = hole_rotation.inverse() * (adm.linear + adm.angular.cross(&r));
        let tip_cmd_in_hole = Vector3::new(lateral_in_hole.x, lateral_in_hole.y, tip_in_hole.z);
        let linear = hole_rotation * tip_cmd_in_hole - adm.angular.cross(&r);
        Twist::new(linear, adm.angular)
    }

    pub(super) fn start_search(&mut self, now_s: f64, depth_m: f64, obs: &Observation) {
        let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
        let search = self.search.get_or_insert(Search {
            centre_in_hole: Vector3::new(here.x, here.y, 0.0),
            angle_rad: 0.0,
            surface_depth_m: depth_m,
            last_s: now_s,
            paused_since_s: None,
            pitch_m: self.config.search_pitch_m,
            // The finer passes start where the tip first met the surface: the steering may
            // have taken it away from there on a moment that pointed wrong.
            origin_in_hole: self
                .steer_origin_in_hole
                .map_or(Vector3::new(here.x, here.y, 0.0), |o| {
                    Vector3::new(o.x, o.y, 0.0)
                }),
            covered: false,
        });
        // Resumed after a false drop: same spiral, the surface as it is now.
        search.surface_depth_m = depth_m;
        search.last_s = now_s;
        // Slide at a lighter push: less friction to drag the tip off the spiral, less force to
        // hook its edge on the rim.
        if let Some(full) = self.full_setpoint {
            let magnitude = full.wrench_desired().to_vector6().norm();
            if magnitude > self.config.search_force_n {
                let v =
                    full.wrench_desired().to_vector6() * (self.config.search_force_n / magnitude);
                if let Ok(sp) = Setpoint::new(Wrench::from_vector6(&v), full.twist_desired()) {
                    self.controller.set_setpoint(sp);
                }
            }
        }
        // The wrist is compressed by F_d on the surface: insertion counts from here.
        self.reference_depth_m = depth_m;
        self.phase = Phase::Search;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::insertion::test_support::*;
    use crate::insertion::{Outcome, TaskConfig};

    #[test]
    fn a_peg_beside_the_hole_searches_drops_in_and_inserts() {
        let g = geometry();
        // A face that tells nothing (no moment) over a hole that only takes the tip within
        // 60 µm: the spiral alone must pass over it, so its pitch is below that and its
        // speed constant.
        let config = TaskConfig {
            search_pitch_m: 0.0001,
            search_max_acceleration_m_per_s2: 1e3,
            ..TaskConfig::default()
        };
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.001);
        plant.hole_xy_m = [0.0010, -0.0006];
        let outputs = plant.run(&mut task, 200_000);
        let seen = phases(&outputs);
        assert_eq!(
            seen,
            [
                Phase::Approach,
                Phase::OrientationAdjustment,
                Phase::Search,
                Phase::OrientationAdjustment,
                Phase::Insertion,
                Phase::Done
            ],
            "{:?}",
            task.failure()
        );
        assert_eq!(task.outcome(), Some(Outcome::Inserted));
        // The spiral reached the hole's radius at the configured speed and pitch: its path
        // to radius r is about π r² / pitch long.
        let r = (1.0e-3f64.powi(2) + 0.6e-3f64.powi(2)).sqrt();
        let path_s =
            std::f64::consts::PI * r * r / config.search_pitch_m / config.search_speed_m_per_s;
        let t = task.search_time_s();
        assert!(t > 0.5 * path_s && t < 1.5 * path_s, "{t} s vs {path_s} s");
        let last = outputs.last().expect("ran");
        assert!(last.inserted_m >= config.target_depth_m);
        // The tip ends in the bore: on its axis or against its wall (the fake clamps it there).
        let tip = plant.tip_in_hole();
        assert!(
            plant.off_axis(&tip).norm() <= plant.hole_radius_m * (1.0 + 1e-6),
            "{tip:?}"
        );
    }

    #[test]
    fn a_moment_about_the_tip_steers_it_straight_to_the_hole() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.001);
        plant.hole_xy_m = [0.0020, -0.0012];
        // Within 3 mm the face is partly over the hole, the support 8 mm off the tip away
        // from it; a 60 µm hole the default 0.7 mm spiral would pass by.
        plant.rim_within_m = Some(0.003);
        let outputs = plant.run(&mut task, 200_000);
        assert_eq!(
            task.outcome(),
            Some(Outcome::Inserted),
            "{:?}",
            task.failure()
        );
        assert!(outputs.last().expect("ran").inserted_m >= config.target_depth_m);
        // Straight there at the steering speed (after the force ramp and the settle, the
        // first moments point the way already): no spiral of 2.3 mm at 0.7 mm pitch, which
        // takes π r²/(pitch·v) ≈ 1.8 s even at full speed.
        let distance_m = (0.0020f64.powi(2) + 0.0012f64.powi(2)).sqrt();
        let straight_s = distance_m / config.steer_speed_m_per_s;
        let contact = outputs
            .iter()
            .position(|o| o.phase != Phase::Approach)
            .expect("contact");
        let dropped = outputs
            .iter()
            .rposition(|o| o.inserted_m < 0.0003)
            .expect("a drop");
        let took_s = (dropped - contact) as f64 * PERIOD_S;
        assert!(took_s < 1.5 * straight_s, "{took_s} s vs {straight_s} s");
    }

    #[test]
    fn no_hole_within_the_search_radius_is_hole_not_found() {
        let g = geometry();
        let config = TaskConfig {
            search_radius_m: 0.0005,
            search_pitch_m: 0.0001,
            ..TaskConfig::default()
        };
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
        let mut plant = SurfacePlant::new(g, -0.001);
        plant.hole_xy_m = [0.005, 0.0];
        let outputs = plant.run(&mut task, 200_000);
        let last = outputs.last().expect("ran");
        let Some(Failure::HoleNotFound {
            searched_radius_m,
            search_time_s,
            ..
        }) = last.failure.clone()
        else {
            panic!("expected HoleNotFound, got {:?}", last.failure);
        };
        assert!((searched_radius_m - 0.0005).abs() < 1e-12);
        assert!(search_time_s > 0.0 && (search_time_s - task.search_time_s()).abs() < 1e-12);
        assert_eq!(task.outcome(), Some(Outcome::HoleNotFound));
        assert_eq!(last.twist_cmd_in_base, Twist::zero());
        // A compressed wrist on the surface is not insertion depth.
        assert!(last.inserted_m.abs() < 1e-3, "{}", last.inserted_m);
    }
}
