//! The peg at the rim: what the task does while the tip has met a surface but is not yet in the
//! bore (less than `insertion_progress_m` below where it met it).
//!
//! A peg whose face lands partly over the hole is supported only on the part that rests on the
//! surface (beyond the chamfer) or on the rim's edge. The contact force then acts off the peg's
//! axis, and the paper's orientation adjustment reads that moment as a misalignment: it turns
//! the peg to null it. The moment never goes away, since it comes from where the support is and
//! not from the tilt, so the peg keeps turning, tips into the hole about the rim and catches
//! there on its edge (a *rim catch*: the peg tilted by degrees, a millimetre or two in, stuck).
//!
//! Two things stop that here:
//! - **The tilt is held near the taught axis.** While shallow, the admittance may turn the tool
//!   axis at most `rim_max_tilt_deg` from the taught hole axis; any rotation that would open the
//!   tilt further is removed, about the tip, so the tip's own velocity is the law's. The paper's
//!   orientation adjustment still corrects a taught axis that is off by less than that; the
//!   Whitney analysis (docs/contact.md) needs the peg aligned within `c/μ` in the bore anyway,
//!   so a larger tilt at the rim is never one that inserts.
//! - **The moment steers the tip.** The contact force `F` (from the part onto the surface,
//!   along +z of {T}) acting at `p` in the face makes `τ = p × F` about the tip, so the support
//!   lies at `p = (−τ_y, τ_x)/F` and the hole on the far side of the tip, along `(τ_y, −τ_x)`.
//!   When the support is at least `steer_min_offset_m` off the axis, the tip moves that way at
//!   `steer_speed_m_per_s` until the face is over the chamfer or the bore and sinks.

use nalgebra::Vector3;
use peghole_spatial::Twist;

use super::{ContactController, Task};
use crate::plant::Observation;

/// A lateral contact force above this many times the axial one is not friction (μ > 1, beyond
/// the cells the task is built for, μ ≤ 0.8): something is in the way, the bore's far wall
/// with the peg's edge dipped in. On a stiff wrist that push grows to the abort limit within a
/// tenth of a second, so the rule must act at once.
pub(super) const NOT_FRICTION: f64 = 1.0;

impl<C: ContactController> Task<C> {
    /// True while the tip is at the rim: in contact, and less than `insertion_progress_m` past
    /// the depth where it met the surface.
    pub(super) fn at_rim(&self, depth_m: f64) -> bool {
        depth_m - self.contact_depth_m <= self.config.insertion_progress_m
    }

    /// The tool axis's angle from the taught hole axis, rad, and the unit axis about which a
    /// rotation opens it (`None` when the axes coincide).
    fn tilt_from_taught(&self, obs: &Observation) -> (f64, Option<Vector3<f64>>) {
        let hole_axis = self.geometry.base_from_hole.rotation * Vector3::z();
        let tool_axis =
            (obs.base_from_flange * self.geometry.flange_from_tip).rotation * Vector3::z();
        // d(tool axis)/dt = ω × a, so a rotation about h × a moves a away from h.
        let opening = hole_axis.cross(&tool_axis);
        let tilt_rad = opening.norm().atan2(hole_axis.dot(&tool_axis));
        (tilt_rad, opening.try_normalize(1e-12))
    }

    /// `twist` with its rotation kept from tilting the tool more than `rim_max_tilt_deg` from
    /// the taught hole axis: past the limit the part of `ω` that opens the tilt is removed and
    /// the tilt is pulled back at `approach_align_gain_per_s`; the linear part is corrected so
    /// the tip's velocity (`v + ω × r`) stays what the law commanded.
    pub(super) fn hold_tilt(&self, obs: &Observation, twist: &Twist) -> Twist {
        let limit_rad = self.config.rim_max_tilt_deg.to_radians();
        let (tilt_rad, Some(opening_axis)) = self.tilt_from_taught(obs) else {
            return *twist;
        };
        if tilt_rad <= limit_rad {
            return *twist;
        }
        let mut angular = twist.angular;
        let opening_rate = angular.dot(&opening_axis);
        if opening_rate > 0.0 {
            angular -= opening_axis * opening_rate;
        }
        angular -= opening_axis * ((tilt_rad - limit_rad) * self.config.approach_align_gain_per_s);
        let r = obs.base_from_flange.rotation * self.geometry.flange_from_tip.translation.vector;
        let linear = twist.linear + twist.angular.cross(&r) - angular.cross(&r);
        Twist::new(linear, angular)
    }

    /// `twist` with its rotation replaced by a turn of the tool axis toward the taught hole
    /// axis at `approach_align_gain_per_s` (about the tip, whose velocity stays the law's).
    /// The search holds the peg square to the surface this way: with any freedom to turn, a
    /// peg whose face is partly over the hole tips onto the hole's edge, and the moment then
    /// points away from the hole.
    pub(super) fn square_to_taught(&self, obs: &Observation, twist: &Twist) -> Twist {
        let hole_axis = self.geometry.base_from_hole.rotation * Vector3::z();
        let tool_axis =
            (obs.base_from_flange * self.geometry.flange_from_tip).rotation * Vector3::z();
        let angular = tool_axis.cross(&hole_axis) * self.config.approach_align_gain_per_s;
        let r = obs.base_from_flange.rotation * self.geometry.flange_from_tip.translation.vector;
        let linear = twist.linear + twist.angular.cross(&r) - angular.cross(&r);
        Twist::new(linear, angular)
    }

    /// Steering off a rim (module doc): while at the rim with at least half `contact_force_n`
    /// along the axis, the support point `steer_min_offset_m` or more off the axis and no
    /// lateral push of more than `settled_lateral_force_n` toward the hole already (a chamfer
    /// sliding the tip in, which the admittance follows by itself), the tip moves toward the
    /// hole at `steer_speed_m_per_s`, at most `search_radius_m` from where it first met the
    /// surface.
    /// Friction against the move is not a reason to stop: it points along the move. `None`: no
    /// steering this cycle.
    pub(super) fn steer_off_the_rim(
        &mut self,
        depth_m: f64,
        obs: &Observation,
        adm: &Twist,
    ) -> Option<Twist> {
        let c = &self.config;
        if c.steer_speed_m_per_s <= 0.0 || !self.at_rim(depth_m) {
            return None;
        }
        // The fast filter says whether the face is still on something; the slow one where.
        if self.contact_filtered.force.z < 0.5 * c.contact_force_n {
            return None;
        }
        let w = self.steer_filtered;
        let axial_n = w.force.z;
        if axial_n < 0.5 * c.contact_force_n {
            return None;
        }
        let torque = w.torque.xy();
        let offset_m = torque.norm() / axial_n;
        if offset_m < c.steer_min_offset_m {
            return None;
        }
        let toward_in_tool = nalgebra::Vector2::new(torque.y, -torque.x) / torque.norm();
        // The contact force on the surface points away from the hole when a chamfer pushes the
        // tip toward it.
        let pushed_in_n = -w.force.xy().dot(&toward_in_tool);
        if pushed_in_n > c.settled_lateral_force_n {
            return None;
        }
        // Pushing along the move harder than friction could (`NOT_FRICTION`) is the tip
        // running into something: the bore's far wall, with its edge dipped in.
        let f = self.contact_filtered;
        if f.force.xy().dot(&toward_in_tool) > NOT_FRICTION * f.force.z.max(0.0) {
            return None;
        }
        // A moment from a tilted face's edge says nothing about the hole: only a face square
        // to the taught axis steers (the orientation adjustment squares it first).
        if self.tilt_from_taught(obs).0 > (c.rim_max_tilt_deg / 4.0).to_radians() {
            return None;
        }
        let hole_from_tip = self.tip_in_hole(&obs.base_from_flange);
        let toward_in_hole =
            (hole_from_tip.rotation * Vector3::new(toward_in_tool.x, toward_in_tool.y, 0.0)).xy();
        let direction = toward_in_hole.try_normalize(1e-12)?;
        let here = hole_from_tip.translation.vector.xy();
        let origin = *self.steer_origin_in_hole.get_or_insert(here);
        if (here - origin).norm() > c.search_radius_m {
            return None;
        }
        let lateral = direction * c.steer_speed_m_per_s;
        Some(self.with_tip_lateral(obs, adm, &Vector3::new(lateral.x, lateral.y, 0.0)))
    }
}
