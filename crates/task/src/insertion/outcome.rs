//! What the task reports: the [`TaskOutput`] of every step, the [`Failure`] that ended a run
//! and its one-word [`Outcome`].

use peghole_admittance::Fault;
use peghole_spatial::{Twist, Wrench};
use serde::{Deserialize, Serialize};

use super::Phase;

/// Why the task failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Failure {
    /// The approach travelled its whole allowance without touching anything, and the tip is
    /// not past the taught entry (a tip below it is in the bore and goes on to the bore check).
    #[error("no contact after {travel_m:.4} m of approach (limit {limit_m:.4} m)")]
    NoContact {
        /// Distance travelled along the hole axis, m.
        travel_m: f64,
        /// `task.approach_max_travel_m`.
        limit_m: f64,
    },
    /// The depth stopped growing.
    #[error(
        "jammed at depth {depth_m:.4} m: less than {min_progress_m:.4} m progress in {window_s:.2} s"
    )]
    Jammed {
        /// Depth of the tip when the jam was declared, m.
        depth_m: f64,
        /// `task.jam_window_s`.
        window_s: f64,
        /// `task.jam_min_progress_m`.
        min_progress_m: f64,
    },
    /// The overall time limit ran out.
    #[error("timeout after {elapsed_s:.2} s in phase {phase} (limit {limit_s:.2} s)")]
    Timeout {
        /// Time since the task's first cycle, s.
        elapsed_s: f64,
        /// The phase it was in.
        phase: Phase,
        /// `task.timeout_s`.
        limit_s: f64,
    },
    /// The admittance controller latched a fault (force/torque abort limit, non-finite input).
    ///
    /// The fault is part of this failure's message, not its `source()`: a failure is reported
    /// on its own (`--json`'s `failure`, the log's phase line), where a cause would be lost.
    #[error("controller abort: {fault}")]
    ControllerAbort {
        /// The controller's latched fault.
        fault: Fault,
    },
    /// The stuck peg is held by a two-point contact: large tip torque and lateral force near
    /// the entry (Whitney's wedging, docs/contact.md §11.3). A heuristic label: stuck with the
    /// tip torque above `settled_torque_nm` and the lateral force above
    /// `settled_lateral_force_n`; otherwise a stuck peg is [`Failure::Jammed`].
    #[error(
        "wedged at depth {depth_m:.4} m: no progress in {window_s:.2} s with {torque_nm:.2} N·m \
         and {lateral_force_n:.1} N sideways at the tip"
    )]
    Wedged {
        /// Insertion depth below the surface contact when the wedge was declared, m.
        depth_m: f64,
        /// `task.jam_window_s`.
        window_s: f64,
        /// Filtered contact torque at the tip, N·m.
        torque_nm: f64,
        /// Filtered lateral contact force at the tip, N.
        lateral_force_n: f64,
    },
    /// The tip starts further below the taught hole entry than the tolerance allows: the hole
    /// is not where `[cell]` says, or the arm is already in it. Nothing was moved.
    #[error(
        "the tip starts {depth_m:.4} m below the taught hole entry (tolerance {tolerance_m:.4} m): \
         the cell geometry is wrong (re-teach the hole with `peghole teach`) or the peg is already \
         in the hole"
    )]
    StartsBelowEntry {
        /// Tip depth below the taught entry at the first cycle, m.
        depth_m: f64,
        /// `task.entry_tolerance_m`.
        tolerance_m: f64,
    },
    /// The tip met a surface well above the taught hole entry.
    #[error(
        "the tip met a surface {height_m:.4} m above the taught hole entry (tolerance \
         {tolerance_m:.4} m): the cell geometry is wrong (re-teach the hole with `peghole teach`)"
    )]
    SurfaceAboveEntry {
        /// Height of the contact above the taught entry plane, m.
        height_m: f64,
        /// `task.entry_tolerance_m`.
        tolerance_m: f64,
    },
    /// The search covered its radius (or ran out of time) without the tip dropping in.
    #[error(
        "hole not found: searched {searched_radius_m:.4} m around the contact point in \
         {search_time_s:.1} s (limit {radius_m:.4} m)"
    )]
    HoleNotFound {
        /// How far from the contact point the spiral got, m.
        searched_radius_m: f64,
        /// `task.search_radius_m`.
        radius_m: f64,
        /// Time spent searching, s.
        search_time_s: f64,
    },
    /// No gains within the task's damping limits keep `task.min_phase_margin_deg` on some axis
    /// against the contact's stiffness (× the safety factor): the run stopped before pushing
    /// harder, instead of finding out at the abort limit (docs/stiffness.md).
    #[error(
        "unstable contact: axis {axis} against {stiffness:.4e} {unit} needs {needed} for a {margin_deg:.0}° phase margin, above the limit {damping_max:.4e} {damping_unit}{}",
        if *measured { " (measured stiffness × safety factor)" } else { " (the worst case: no usable measurement)" },
        needed = match damping_needed { Some(b) => format!("damping {b:.4e} {}", if axis.starts_with('r') { "N·m·s/rad" } else { "N·s/m" }), None => "more damping than any".to_owned() },
        damping_unit = if axis.starts_with('r') { "N·m·s/rad" } else { "N·s/m" },
        unit = if axis.starts_with('r') { "N·m/rad" } else { "N/m" }
    )]
    UnstableContact {
        /// The axis (`x`, `y`, `z`, `rx`, `ry`, `rz`).
        axis: &'static str,
        /// The stiffness it was checked against, N/m or N·m/rad (× the safety factor when
        /// measured).
        stiffness: f64,
        /// True when that stiffness was measured, false when it is the configured worst case.
        measured: bool,
        /// The damping that would keep the margin, N·s/m or N·m·s/rad; `None`: none up to 1e9.
        damping_needed: Option<f64>,
        /// `task.max_damping_n_s_per_m` or `task.max_rotational_damping_nm_s_per_rad`.
        damping_max: f64,
        /// `task.min_phase_margin_deg`.
        margin_deg: f64,
    },
    /// The plant delivered a reading that is not a number (a non-finite flange pose or
    /// compensated wrench): the task stops the arm on the cycle it arrives instead of acting
    /// on it, in every phase.
    #[error("the {reading} is not finite: stopped the arm rather than act on it")]
    NonFiniteReading {
        /// `flange pose` or `compensated wrench`.
        reading: &'static str,
    },
    /// The tip reached the target depth without touching anything and found no bore wall.
    #[error(
        "reached the target depth without touching anything and found no wall within \
         {travel_m:.4} m sideways: there is no hole where the cell geometry says (re-teach it \
         with `peghole teach`)"
    )]
    NoWall {
        /// Sideways travel of the check, m.
        travel_m: f64,
    },
}

impl Failure {
    /// What this failure means for the part.
    pub fn outcome(&self) -> Outcome {
        match self {
            Failure::NoContact { .. }
            | Failure::SurfaceAboveEntry { .. }
            | Failure::HoleNotFound { .. }
            | Failure::NoWall { .. } => Outcome::HoleNotFound,
            Failure::Jammed { .. } => Outcome::Jammed,
            Failure::Wedged { .. } => Outcome::Wedged,
            Failure::Timeout { phase, .. } => match phase {
                Phase::Approach | Phase::Search | Phase::Verify => Outcome::HoleNotFound,
                _ => Outcome::Jammed,
            },
            Failure::ControllerAbort { fault } => match fault {
                Fault::ForceLimit { .. } | Fault::TorqueLimit { .. } => Outcome::OverForceAbort,
                // A non-finite input, or a fault a later controller adds.
                _ => Outcome::Fault,
            },
            Failure::StartsBelowEntry { .. } | Failure::NonFiniteReading { .. } => Outcome::Fault,
            Failure::UnstableContact { .. } => Outcome::UnstableContact,
        }
    }
}

/// What happened to the part, in one word (the `outcome` of `--json` output).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Outcome {
    /// The peg reached the target depth below the surface it met, after a contact.
    Inserted,
    /// No hole where the cell says: no contact, the search covered its radius, a surface far
    /// above the taught entry, or no bore wall at the target depth.
    HoleNotFound,
    /// The peg stopped progressing in the bore.
    Jammed,
    /// The peg stopped progressing held by a two-point contact (see [`Failure::Wedged`]).
    Wedged,
    /// The contact force or torque exceeded the controller's abort limit.
    OverForceAbort,
    /// No allowed gains keep the contact loop's phase margin at the contact's stiffness (see
    /// [`Failure::UnstableContact`]); the run stopped before pushing harder.
    UnstableContact,
    /// The run stopped for another reason: a plant fault (stream stall, safety stop, lost
    /// connection, the operator's interrupt), a non-finite input, or a start the task refused.
    Fault,
}

impl Outcome {
    /// The outcome's name as it appears in `--json` output and logs.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Inserted => "inserted",
            Outcome::HoleNotFound => "hole_not_found",
            Outcome::Jammed => "jammed",
            Outcome::Wedged => "wedged",
            Outcome::OverForceAbort => "over_force_abort",
            Outcome::UnstableContact => "unstable_contact",
            Outcome::Fault => "fault",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What one task step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOutput {
    /// The `speedl` command for this cycle: flange linear velocity (m/s) and angular velocity
    /// (rad/s) in the base frame. Zero once the task has ended.
    pub twist_cmd_in_base: Twist,
    /// The phase after this step.
    pub phase: Phase,
    /// Depth of the tip below the taught hole entry along the hole axis, m (negative above
    /// it), from the measured flange pose: a position, which includes the wrist's deflection.
    pub depth_m: f64,
    /// Insertion depth, m: the tip depth below where it met the surface (below the taught
    /// entry when the first contact was inside the bore or there was none), and, after a
    /// search, below the surface it slid on at full contact force — so the wrist compressed by
    /// `F_d` on a surface is not counted. Success is this reaching `task.target_depth_m`.
    pub inserted_m: f64,
    /// The contact wrench the tool applies to the environment (`W_c = −W_ext`), about the tip,
    /// in the tool frame, low-passed with `detect_filter_s`.
    pub contact_wrench_at_tip_in_tool: Wrench,
    /// The controller's filtered external wrench at the control point in the control frame
    /// (what its law saw this cycle); zero during the approach.
    pub wrench_ext_at_control: Wrench,
    /// Set on the step that failed the task.
    pub failure: Option<Failure>,
}
