//! The insertion task: a pure, plant-agnostic state machine, one `step` per control cycle.
//!
//! The paper (section III-A, Fig. 5a) splits peg-in-hole into three phases, and so does this
//! machine:
//!
//! 1. **Approach** — position/velocity control: the tip moves along the (nominal) hole axis at a
//!    fixed, slow speed until the contact force crosses a threshold for a few cycles in a row.
//!    The paper does this by position control "until the peg contacts the hole's internal
//!    surface"; its Fig. 7 shows F_z overshooting to 76 N at the end of it, which is what a fast
//!    approach into a stiff contact does. Here the speed is chosen so the overshoot stays small.
//! 2. **Orientation adjustment** — the admittance controller (paper eq. 22, compliance at the
//!    peg tip) takes over with F_d = 10 N along +z_tool: contact torques about the tip rotate the
//!    peg parallel to the hole. Whitney's quasi-static analysis (docs/contact.md §11) is why the
//!    compliance centre must be the tip: a centre far above it turns lateral contact forces into a
//!    moment that leaves the jamming parallelogram.
//! 3. **Insertion** — the same controller keeps pushing with F_d; the phase only changes name
//!    once the tip wrench has settled (or the peg is already sliding in).
//!
//! The task ends **done** when the tip reaches the target depth, or **failed**: no contact within
//! the allowed travel, a jam (no depth progress for a while), the controller's abort latch, or
//! the overall timeout. Every threshold is a [`TaskConfig`] key.
//!
//! The task sees only what a real robot gives: the measured flange pose and the compensated
//! wrench. Depth is measured kinematically (flange pose · flange-from-tip, expressed in the
//! nominal hole frame), so it includes the wrist's elastic deflection exactly as it would on the
//! robot.

use nalgebra::{Isometry3, Vector3};
use peghole_admittance::{AdmittanceController, ControlInput, ControlOutput, Setpoint};
use peghole_spatial::{Twist, Wrench};
use serde::{Deserialize, Serialize};

use crate::plant::Observation;

/// Thresholds and speeds of the insertion task (the `[task]` table of a scenario file).
///
/// The defaults are chosen for the paper's setup (peg Ø 25.0 mm into a 25.1 mm, 30 mm deep bore,
/// wooden, μ ≈ 0.3) driven by a UR `speedl` loop with tens of ms of lag; each field says why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// Approach speed of the tip along the hole axis, m/s. 5 mm/s: after the contact is detected
    /// the robot keeps moving for its lag, delay and the detection filter (≈ 40 ms all told), so
    /// the overshoot is about k_wrist · v · 0.04 s ≈ 1 N with the default 5·10³ N/m wrist (4 N
    /// at 2·10⁴) — below the 10 N the controller then holds, instead of the paper's 76 N spike.
    pub approach_speed_m_per_s: f64,
    /// During the approach the tool axis is turned toward the taught hole axis at this rate
    /// (angular velocity = gain × the axis-angle error, rotating about the tip), 1/s; 0
    /// disables it. The paper's approach is position control that leaves "a small pose
    /// error"; Whitney's wedging condition (docs/contact.md §11.3) asks for a tilt below
    /// c/μ ≈ 0.76° (μ = 0.3) before two-point contact. 2/s takes a few-degree error below 0.2°
    /// within the ~1 s approach; tilt the task cannot see (a grasp error) is still the
    /// admittance's job.
    pub approach_align_gain_per_s: f64,
    /// Contact is declared when the low-passed contact force magnitude at the tip exceeds this,
    /// N. 3 N: an order of magnitude above the calibration residual and sensor noise of an
    /// ATI Mini45-class sensor (≈ 0.1 N), and well below F_d = 10 N.
    pub contact_force_n: f64,
    /// Cycles in a row above `contact_force_n` before contact is declared. 3 cycles reject a
    /// single noise spike while adding at most 3 ms (1 kHz) to 6 ms (500 Hz) of reaction time.
    pub contact_confirm_cycles: u32,
    /// The approach fails if the tip travels this far along the hole axis without contact, m.
    /// 50 mm: a few times the expected stand-off; more means the hole is not where it was taught.
    pub approach_max_travel_m: f64,
    /// Time constant of the task's own low-pass filter on the tip wrench used for contact and
    /// settling decisions, s. 10 ms: suppresses sensor noise yet reacts within a few cycles.
    pub detect_filter_s: f64,
    /// Orientation adjustment has settled when the tip torque magnitude stays below this, N·m.
    /// 0.05 N·m is a 2 N lateral force 25 mm away: the peg no longer presses against the rim.
    pub settled_torque_nm: f64,
    /// … and the lateral (x, y in the tool frame) force stays below this, N.
    pub settled_lateral_force_n: f64,
    /// … for this long, s. 0.2 s is several time constants of the rotational admittance
    /// (M/B = 0.1/6 ≈ 17 ms) so a transient pass through zero is not mistaken for alignment.
    pub settled_hold_s: f64,
    /// Orientation adjustment also ends once the tip is this far past the contact depth, m:
    /// a peg that is sliding in has been aligned by the contact itself (Whitney two-point
    /// contact fixes θ = cD/ℓ). 2 mm is past the two-point onset for tilts ≳ 3°.
    pub insertion_progress_m: f64,
    /// On contact, `F_d` ramps linearly from `contact_force_n` to the controller's full value
    /// over this time, s. Switching straight to the paper's 10 N makes the admittance (free
    /// speed F_d/B = 62.5 mm/s) slam the tip down the chamfer; its lateral speed then carries
    /// it across the hole axis, past the 0.05 mm radial clearance, onto the opposite bore edge,
    /// where it sits on its face and never enters. 0.5 s is several admittance time constants
    /// (M/B = 6 ms) and robot lags (T_R + T_d ≈ 12 ms) long, so the peg slides over the chamfer
    /// quasi-statically.
    pub force_ramp_s: f64,
    /// Target depth of the tip below the hole entry, m. 25 mm of the 30 mm bore: deep enough to
    /// be a completed fit, short of the bottom so bottoming out is not needed to succeed.
    pub target_depth_m: f64,
    /// A jam is declared when the depth grows by less than `jam_min_progress_m` within this
    /// window, s. 2 s: at the free sliding speed F_d/B_d = 62.5 mm/s a sliding peg advances
    /// millimetres per second even against friction.
    pub jam_window_s: f64,
    /// Minimum depth progress per `jam_window_s`, m. 0.5 mm.
    pub jam_min_progress_m: f64,
    /// The whole task fails after this long, s. 60 s: a full search (below) plus ten times a
    /// nominal insertion.
    pub timeout_s: f64,
    /// How far from the taught hole entry plane the cell may disagree with `[cell]`, m. A run
    /// whose tip starts more than this below the taught entry is refused (the hole is not
    /// where it was taught, or the tool is not the one described), and a surface met more than
    /// this above the entry ends the run: the depth would otherwise count the wrist's
    /// compression as insertion. 2 mm covers a fixture's tolerance stack and a hand-taught
    /// entry; more is a cell geometry error.
    pub entry_tolerance_m: f64,
    /// Radius of the hole search around the point where the tip met the surface, m; 0 turns
    /// the search off. 3 mm: a few times the error of a hand-taught hole.
    pub search_radius_m: f64,
    /// Distance between the turns of the search spiral, m. The peg drops in only where its
    /// axis passes within the radial clearance (plus the chamfer) of the hole's, so the pitch
    /// must be at most the diametral clearance plus twice the chamfer: 0.1 mm for the paper's
    /// 0.1 mm fit with no chamfer.
    pub search_pitch_m: f64,
    /// Speed of the tip along the search spiral, m/s. 13 mm/s covers the 3 mm disc at 0.1 mm
    /// pitch (283 mm of path) in 22 s. Slower lets a compliant tip hook its edge on the rim,
    /// faster skips the drop; the value was chosen by simulated sweeps (README, "Measured
    /// performance": measured figures, not a test's).
    pub search_speed_m_per_s: f64,
    /// The search gives up after this long, s.
    pub search_timeout_s: f64,
    /// Contact force along the tool axis while searching, N (the controller's `F_d` is scaled
    /// to it; full `F_d` again once the tip drops in). 3 N, the contact threshold: a third of
    /// the insertion force cuts the friction that drags a compliant tip behind the spiral and
    /// the force that hooks the peg's edge on the rim, and still seats the peg once it is over
    /// the hole (`tests/cli_insert.rs` inserts from 1, 2 and 2.5 mm off a hole with no
    /// chamfer at the defaults).
    pub search_force_n: f64,
    /// The search has found the hole when the tip sinks this far below the surface it slides
    /// on, m. 0.3 mm: well above the changes of the wrist's compression as friction varies, and
    /// below a chamfer's depth.
    pub search_drop_m: f64,
    /// A run that reaches the target depth without ever touching anything checks that it is in
    /// a bore: it moves the tip sideways at `verify_speed_m_per_s` until the wall pushes back
    /// with `contact_force_n`, for at most this far, m. 2 mm is the clearance plus the
    /// deflection of a soft wrist at the contact force; no wall within it means there is no
    /// hole where the cell says.
    pub verify_travel_m: f64,
    /// Sideways speed of that check, m/s. 2 mm/s.
    pub verify_speed_m_per_s: f64,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            approach_speed_m_per_s: 0.005,
            approach_align_gain_per_s: 2.0,
            contact_force_n: 3.0,
            contact_confirm_cycles: 3,
            approach_max_travel_m: 0.05,
            detect_filter_s: 0.01,
            settled_torque_nm: 0.05,
            settled_lateral_force_n: 2.0,
            settled_hold_s: 0.2,
            insertion_progress_m: 0.002,
            force_ramp_s: 0.5,
            target_depth_m: 0.025,
            jam_window_s: 2.0,
            jam_min_progress_m: 0.0005,
            timeout_s: 60.0,
            entry_tolerance_m: 0.002,
            search_radius_m: 0.003,
            search_pitch_m: 0.0001,
            search_speed_m_per_s: 0.013,
            search_timeout_s: 40.0,
            search_force_n: 3.0,
            search_drop_m: 0.0003,
            verify_travel_m: 0.002,
            verify_speed_m_per_s: 0.002,
        }
    }
}

/// A task configuration value that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TaskConfigError {
    /// A key that must be finite and positive is not.
    #[error("task.{key} must be finite and > 0, got {value}")]
    NotPositive {
        /// The scenario key (under `[task]`).
        key: &'static str,
        /// The value given.
        value: f64,
    },
    /// A key that must be finite and ≥ 0 is not.
    #[error("task.{key} must be finite and >= 0, got {value}")]
    Negative {
        /// The scenario key (under `[task]`).
        key: &'static str,
        /// The value given.
        value: f64,
    },
    /// `contact_confirm_cycles` is 0.
    #[error("task.contact_confirm_cycles must be at least 1, got 0")]
    ZeroConfirmCycles,
}

impl TaskConfig {
    /// Checks every key; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TaskConfigError> {
        let positive = [
            ("approach_speed_m_per_s", self.approach_speed_m_per_s),
            ("contact_force_n", self.contact_force_n),
            ("approach_max_travel_m", self.approach_max_travel_m),
            ("detect_filter_s", self.detect_filter_s),
            ("settled_torque_nm", self.settled_torque_nm),
            ("settled_lateral_force_n", self.settled_lateral_force_n),
            ("settled_hold_s", self.settled_hold_s),
            ("insertion_progress_m", self.insertion_progress_m),
            ("force_ramp_s", self.force_ramp_s),
            ("target_depth_m", self.target_depth_m),
            ("jam_window_s", self.jam_window_s),
            ("jam_min_progress_m", self.jam_min_progress_m),
            ("timeout_s", self.timeout_s),
            ("entry_tolerance_m", self.entry_tolerance_m),
            ("search_pitch_m", self.search_pitch_m),
            ("search_speed_m_per_s", self.search_speed_m_per_s),
            ("search_timeout_s", self.search_timeout_s),
            ("search_force_n", self.search_force_n),
            ("search_drop_m", self.search_drop_m),
            ("verify_travel_m", self.verify_travel_m),
            ("verify_speed_m_per_s", self.verify_speed_m_per_s),
        ];
        for (key, value) in [
            ("approach_align_gain_per_s", self.approach_align_gain_per_s),
            ("search_radius_m", self.search_radius_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(TaskConfigError::Negative { key, value });
            }
        }
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(TaskConfigError::NotPositive { key, value });
            }
        }
        if self.contact_confirm_cycles == 0 {
            return Err(TaskConfigError::ZeroConfirmCycles);
        }
        Ok(())
    }
}

/// Where things are, as the task believes: fixed for one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskGeometry {
    /// The hole frame in the base frame: origin at the centre of the hole entry, z along the
    /// bore axis pointing into the hole. On a robot this is the taught hole pose.
    pub base_from_hole: Isometry3<f64>,
    /// The tool frame {T} (peg tip, z out of the flange into the hole) in the flange frame.
    pub flange_from_tip: Isometry3<f64>,
    /// The sensor frame {S} in the flange frame (mounting rotation θ and offset).
    pub flange_from_sensor: Isometry3<f64>,
}

/// The phase the task is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Moving toward the hole at the approach speed until contact.
    Approach,
    /// Admittance control rotating the peg parallel to the hole.
    OrientationAdjustment,
    /// Admittance control pushing the aligned peg in.
    Insertion,
    /// Target depth reached.
    Done,
    /// The task gave up; see [`Failure`].
    Failed,
    /// The tip met the surface beside the hole: a spiral in the entry plane at constant
    /// contact force until the tip drops into the hole.
    Search,
    /// The target depth was reached without any contact: a sideways move to find the bore
    /// wall before calling it inserted.
    Verify,
}

impl Phase {
    /// Every phase, in the order of [`Phase::index`] (the run log's `phase` field).
    pub const ALL: [Phase; 7] = [
        Phase::Approach,
        Phase::OrientationAdjustment,
        Phase::Insertion,
        Phase::Done,
        Phase::Failed,
        Phase::Search,
        Phase::Verify,
    ];

    /// The phase's position in [`Phase::ALL`], as the run log records it.
    pub fn index(self) -> u8 {
        self as u8
    }

    /// The names of [`Phase::ALL`], in order (the log's phase-name table).
    pub fn names() -> Vec<String> {
        Self::ALL.iter().map(|p| p.name().to_owned()).collect()
    }

    /// The phase's name as it appears in logs and `--json` output.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Approach => "approach",
            Phase::OrientationAdjustment => "orientation_adjustment",
            Phase::Insertion => "insertion",
            Phase::Done => "done",
            Phase::Failed => "failed",
            Phase::Search => "search",
            Phase::Verify => "verify",
        }
    }

    /// True for `Done` and `Failed`.
    pub fn is_terminal(self) -> bool {
        matches!(self, Phase::Done | Phase::Failed)
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why the task failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Failure {
    /// The approach travelled its whole allowance without touching anything.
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
    #[error("controller abort: {detail}")]
    ControllerAbort {
        /// The controller's description of the fault.
        detail: String,
        /// True for the force or torque abort limit, false for a non-finite input.
        over_force: bool,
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
            Failure::ControllerAbort { over_force, .. } => {
                if *over_force {
                    Outcome::OverForceAbort
                } else {
                    Outcome::Fault
                }
            }
            Failure::StartsBelowEntry { .. } => Outcome::Fault,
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
}

/// The insertion state machine. Create one per run; feed it every cycle.
#[derive(Debug, Clone)]
pub struct Task<C> {
    config: TaskConfig,
    geometry: TaskGeometry,
    controller: C,
    phase: Phase,
    /// Time of the first cycle, s.
    start_time_s: Option<f64>,
    /// Time of the previous cycle, s (for the filter's dt).
    last_time_s: Option<f64>,
    /// Depth at the first cycle (approach travel reference), m.
    start_depth_m: f64,
    /// Low-passed contact wrench at the tip in {T}.
    contact_filtered: Wrench,
    /// The controller's filtered external wrench at the control point (zero in approach).
    wrench_ext_at_control: Wrench,
    /// Consecutive cycles above the contact threshold.
    contact_cycles: u32,
    /// Depth when contact was declared, m.
    contact_depth_m: f64,
    /// Time contact was declared, s.
    contact_time_s: f64,
    /// The controller's full set-point, taken when contact is declared.
    full_setpoint: Option<Setpoint>,
    /// True while `F_d` is still ramping up.
    ramping: bool,
    /// Since when the tip wrench has been below the settling limits, s.
    settled_since_s: Option<f64>,
    /// Jam detector checkpoint: time and depth of the last real progress.
    progress_time_s: f64,
    progress_depth_m: f64,
    /// Depth at the start of the current settled stretch (to tell a peg resting on a surface
    /// from one sinking in).
    settled_depth_m: f64,
    /// The depth insertion is measured from (see [`TaskOutput::inserted_m`]), m.
    reference_depth_m: f64,
    /// A contact has been declared at some point in the run.
    touched: bool,
    /// Where the approach met a surface: tip depth below the taught entry, m.
    surface_met_m: Option<f64>,
    /// The hole search, once one has started (kept to resume after a false drop).
    search: Option<Search>,
    /// The wall check after an insertion without contact.
    verify_start_in_hole: Option<Vector3<f64>>,
    /// Time spent in the search phase, s.
    search_time_s: f64,
    failure: Option<Failure>,
}

/// The state of the hole search: an Archimedean spiral `r = b·φ` (b = pitch/2π) about the
/// point where the tip met the surface, in the taught hole's entry plane.
#[derive(Debug, Clone, Copy)]
struct Search {
    /// Spiral centre, in the taught hole frame (x, y), m.
    centre_in_hole: Vector3<f64>,
    /// Spiral angle φ, rad.
    angle_rad: f64,
    /// Depth of the surface the tip slides on, m (at full contact force).
    surface_depth_m: f64,
    /// Time of the previous search cycle, s.
    last_s: f64,
    /// Since when the spiral has been held because the tip started to sink, s.
    paused_since_s: Option<f64>,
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
    fn tip_in_hole(&self, base_from_flange: &Isometry3<f64>) -> Isometry3<f64> {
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
            self.surface_met_m = Some(depth_m);
            self.phase = Phase::OrientationAdjustment;
            self.contact_depth_m = depth_m;
            self.progress_time_s = now_s;
            self.progress_depth_m = depth_m;
            self.settled_since_s = None;
            self.contact_time_s = now_s;
            self.controller.reset();
            let full = *self.full_setpoint.get_or_insert(self.controller.setpoint());
            self.ramping = true;
            self.ramp_setpoint(&full, now_s);
            return self.comply(now_s, depth_m, obs, wrench_ext_in_sensor);
        }
        let travel_m = depth_m - self.start_depth_m;
        if travel_m > self.config.approach_max_travel_m {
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
    fn move_tip(&self, obs: &Observation, tip_velocity_in_hole: &Vector3<f64>) -> Twist {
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

    /// One cycle of the admittance controller; a latched fault is the task's failure.
    fn step_controller(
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
            Some(fault) => Err(controller_abort(fault)),
            None => Ok(control),
        }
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

    /// One cycle of the hole search: the admittance controller keeps `F_d` along the tool
    /// axis and complies in rotation; the tip's position in the entry plane follows the spiral
    /// (feed-forward along it plus a proportional pull onto it). The search ends when the tip
    /// sinks `search_drop_m` below the surface it slides on — the hole — and the orientation
    /// adjustment takes over again; or when the spiral leaves `search_radius_m`.
    fn search(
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
        if depth_m - search.surface_depth_m > self.config.search_drop_m {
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

        let b = self.config.search_pitch_m / std::f64::consts::TAU;
        // A tip that starts to sink is over the hole: hold still and let it drop (moving on
        // would drag its edge back out over the rim), for up to `settled_hold_s`.
        let dipping = depth_m - search.surface_depth_m > self.config.search_drop_m / 3.0;
        let paused = match (dipping, search.paused_since_s) {
            (false, _) => {
                search.paused_since_s = None;
                false
            }
            (true, None) => {
                search.paused_since_s = Some(now_s);
                true
            }
            (true, Some(since)) => now_s - since < self.config.settled_hold_s,
        };
        // Arc length ds = b·√(1 + φ²)·dφ, at constant speed along the path.
        let phi = search.angle_rad;
        let speed = if paused {
            0.0
        } else {
            self.config.search_speed_m_per_s
        };
        search.angle_rad += speed * dt_s / (b * (1.0 + phi * phi).sqrt());
        let phi = search.angle_rad;
        let radius_m = b * phi;
        self.search = Some(search);
        if radius_m > self.config.search_radius_m
            || self.search_time_s > self.config.search_timeout_s
        {
            return self.fail(
                Failure::HoleNotFound {
                    searched_radius_m: radius_m.min(self.config.search_radius_m),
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

        // The controller's tip velocity, with its entry-plane components replaced.
        let adm = control.twist_cmd_in_base;
        let r = obs.base_from_flange.rotation * self.geometry.flange_from_tip.translation.vector;
        let hole_rotation = self.geometry.base_from_hole.rotation;
        let tip_in_hole = hole_rotation.inverse() * (adm.linear + adm.angular.cross(&r));
        let tip_cmd_in_hole = Vector3::new(lateral.x, lateral.y, tip_in_hole.z);
        let linear = hole_rotation * tip_cmd_in_hole - adm.angular.cross(&r);
        self.output(Twist::new(linear, adm.angular), depth_m)
    }

    fn start_search(&mut self, now_s: f64, depth_m: f64, obs: &Observation) {
        let here = self.tip_in_hole(&obs.base_from_flange).translation.vector;
        let search = self.search.get_or_insert(Search {
            centre_in_hole: Vector3::new(here.x, here.y, 0.0),
            angle_rad: 0.0,
            surface_depth_m: depth_m,
            last_s: now_s,
            paused_since_s: None,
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

    fn comply(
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
        let control = match self.step_controller(obs, wrench_ext_in_sensor) {
            Ok(control) => control,
            Err(failure) => return self.fail(failure, depth_m),
        };
        let twist = control.twist_cmd_in_base;

        if depth_m > self.progress_depth_m + self.config.jam_min_progress_m {
            self.progress_time_s = now_s;
            self.progress_depth_m = depth_m;
        } else if now_s - self.progress_time_s > self.config.jam_window_s {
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
                    let resting = depth_m - self.contact_depth_m < self.config.insertion_progress_m
                        && (depth_m - self.settled_depth_m).abs() < self.config.search_drop_m;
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
    fn ramp_setpoint(&mut self, full: &Setpoint, now_s: f64) {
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

    /// First-order low-pass of the contact wrench at the tip in {T}: `W_c = −W_ext` moved from
    /// the sensor origin to the tip (ARCHITECTURE.md, wrench sign convention).
    fn update_contact_filter(&mut self, wrench_ext_in_sensor: &Wrench, dt_s: f64) {
        let tip_from_sensor =
            self.geometry.flange_from_tip.inverse() * self.geometry.flange_from_sensor;
        let contact_at_tip_in_tool = -wrench_ext_in_sensor.transformed(&tip_from_sensor);
        // Exact discretisation of dW/dt = (W_in − W)/τ over dt (dt = ∞ → α = 1, dt = 0 → α = 0).
        let alpha = 1.0 - (-dt_s / self.config.detect_filter_s).exp();
        let previous = self.contact_filtered.to_vector6();
        let blended = previous + (contact_at_tip_in_tool.to_vector6() - previous) * alpha;
        self.contact_filtered = Wrench::from_vector6(&blended);
    }

    fn fail(&mut self, failure: Failure, depth_m: f64) -> TaskOutput {
        self.phase = Phase::Failed;
        self.failure = Some(failure);
        let mut out = self.output(Twist::zero(), depth_m);
        out.failure = self.failure.clone();
        out
    }

    fn output(&self, twist_cmd_in_base: Twist, depth_m: f64) -> TaskOutput {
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

fn controller_abort(fault: &peghole_admittance::Fault) -> Failure {
    Failure::ControllerAbort {
        detail: fault.to_string(),
        over_force: matches!(
            fault,
            peghole_admittance::Fault::ForceLimit { .. }
                | peghole_admittance::Fault::TorqueLimit { .. }
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    const PERIOD_S: f64 = 0.001;

    /// A controller that pushes along a fixed base-frame velocity and records resets.
    #[derive(Debug, Default)]
    struct ScriptedController {
        push_in_base: Vector3<f64>,
        resets: u32,
        steps: u32,
        fail_after_steps: Option<u32>,
        setpoint: Option<Setpoint>,
        setpoint_history: Vec<f64>,
    }

    impl ContactController for ScriptedController {
        fn reset(&mut self) {
            self.resets += 1;
        }
        fn setpoint(&self) -> Setpoint {
            self.setpoint.unwrap_or_default()
        }
        fn set_setpoint(&mut self, setpoint: Setpoint) {
            self.setpoint = Some(setpoint);
            self.setpoint_history
                .push(setpoint.wrench_desired().force.z);
        }
        fn step(&mut self, input: &ControlInput) -> ControlOutput {
            self.steps += 1;
            let fault = self
                .fail_after_steps
                .is_some_and(|n| self.steps > n)
                .then_some(peghole_admittance::Fault::ForceLimit {
                    force_n: 120.0,
                    limit_n: 100.0,
                });
            ControlOutput {
                twist_cmd_in_base: Twist::new(self.push_in_base, Vector3::zeros()),
                wrench_ext_at_control: input.wrench_ext_in_sensor,
                limited: false,
                fault,
            }
        }
    }

    /// A hole 0.1 m above the base, z pointing down (into the hole), as a real bore on a table.
    fn geometry() -> TaskGeometry {
        TaskGeometry {
            base_from_hole: Isometry3::from_parts(
                Translation3::new(0.4, 0.1, 0.1),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
            ),
            flange_from_tip: Isometry3::translation(0.0, 0.0, 0.15),
            flange_from_sensor: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.01),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
            ),
        }
    }

    /// The flange pose that puts the tip `depth_m` into the hole, aligned with the bore.
    fn flange_at_depth(g: &TaskGeometry, depth_m: f64) -> Isometry3<f64> {
        g.base_from_hole * Isometry3::translation(0.0, 0.0, depth_m) * g.flange_from_tip.inverse()
    }

    /// A kinematic fake plant: the flange follows the commanded twist exactly; the wrench is a
    /// script of (time, depth). No physics.
    struct FakePlant<F> {
        time_s: f64,
        base_from_flange: Isometry3<f64>,
        wrench_ext_in_sensor: F,
    }

    impl<F: FnMut(f64, f64) -> Wrench> FakePlant<F> {
        fn observe(&mut self, task: &Task<ScriptedController>) -> (Observation, Wrench) {
            let depth = task.depth_m(&self.base_from_flange);
            let w = (self.wrench_ext_in_sensor)(self.time_s, depth);
            let obs = Observation {
                time_s: self.time_s,
                base_from_flange: self.base_from_flange,
                wrench_raw_in_sensor: w,
                wrench_age_s: 0.0,
            };
            (obs, w)
        }
        fn command(&mut self, twist: &Twist) {
            self.base_from_flange
                .append_translation_mut(&Translation3::from(twist.linear * PERIOD_S));
            self.time_s += PERIOD_S;
        }
    }

    /// Runs until the task ends or `max_steps`; returns every output.
    fn run<F: FnMut(f64, f64) -> Wrench>(
        task: &mut Task<ScriptedController>,
        plant: &mut FakePlant<F>,
        max_steps: usize,
    ) -> Vec<TaskOutput> {
        let mut outputs = Vec::new();
        for _ in 0..max_steps {
            let (obs, w) = plant.observe(task);
            let out = task.step(&obs, &w);
            plant.command(&out.twist_cmd_in_base);
            let end = out.phase.is_terminal();
            outputs.push(out);
            if end {
                break;
            }
        }
        outputs
    }

    /// The external wrench on the tool, in {S}, of a pure push `f` N back up the hole axis at
    /// the tip (the hole pushing the peg out), for the test geometry.
    fn push_back_at_tip_in_sensor(g: &TaskGeometry, f: f64) -> Wrench {
        let ext_at_tip_in_tool = Wrench::from_array([0.0, 0.0, -f, 0.0, 0.0, 0.0]);
        let sensor_from_tip = g.flange_from_sensor.inverse() * g.flange_from_tip;
        ext_at_tip_in_tool.transformed(&sensor_from_tip)
    }

    fn controller_pushing(speed: f64) -> ScriptedController {
        ScriptedController {
            push_in_base: geometry().base_from_hole.rotation * Vector3::z() * speed,
            ..Default::default()
        }
    }

    #[test]
    fn defaults_validate_and_bad_keys_are_named() {
        TaskConfig::default()
            .validate()
            .expect("defaults are valid");
        let bad = TaskConfig {
            jam_window_s: -1.0,
            ..TaskConfig::default()
        };
        let err = bad.validate().expect_err("negative window");
        assert!(err.to_string().contains("task.jam_window_s"), "{err}");
        let nan = TaskConfig {
            contact_force_n: f64::NAN,
            ..TaskConfig::default()
        };
        assert!(
            nan.validate()
                .unwrap_err()
                .to_string()
                .contains("contact_force_n")
        );
        let zero = TaskConfig {
            contact_confirm_cycles: 0,
            ..TaskConfig::default()
        };
        assert_eq!(zero.validate(), Err(TaskConfigError::ZeroConfirmCycles));
    }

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
    fn settles_into_insertion_then_done_at_target_depth() {
        let g = geometry();
        let config = TaskConfig::default();
        let mut task = Task::new(config.clone(), g, controller_pushing(0.002));
        // Contact at the entry (depth ≥ 0): 10 N of axial reaction, no torque, no lateral force.
        let mut plant = FakePlant {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, -0.002),
            wrench_ext_in_sensor: move |_, depth: f64| {
                if depth >= 0.0 {
                    push_back_at_tip_in_sensor(&g, 10.0)
                } else {
                    Wrench::zero()
                }
            },
        };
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
        // No search: a peg resting on a surface is then stuck where it is.
        let config = TaskConfig {
            search_radius_m: 0.0,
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
            matches!(&last.failure, Some(Failure::ControllerAbort { detail, over_force: true }) if detail.contains("abort limit 100.0 N"))
        );
        assert_eq!(last.twist_cmd_in_base, Twist::zero());
        // Once failed, the task stays failed and commands zero.
        let (obs, w) = plant.observe(&task);
        let after = task.step(&obs, &w);
        assert_eq!(after.phase, Phase::Failed);
        assert_eq!(after.twist_cmd_in_base, Twist::zero());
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

    /// A kinematic cell with a real surface: the flange follows the command, but the tip
    /// cannot go below the entry plane (hole z = 0) except within `hole_radius_m` of the hole
    /// axis at `hole_xy_m`; on the surface the plant reports `surface_force_n` pushing back.
    /// Inside the bore, a wall `wall_gap_m` from the axis pushes back with 5 N per 0.1 mm.
    struct SurfacePlant {
        time_s: f64,
        base_from_flange: Isometry3<f64>,
        geometry: TaskGeometry,
        surface_z_m: f64,
        hole_xy_m: [f64; 2],
        hole_radius_m: f64,
        surface_force_n: f64,
        wall_gap_m: Option<f64>,
        in_bore: bool,
    }

    impl SurfacePlant {
        fn new(g: TaskGeometry, start_depth_m: f64) -> Self {
            Self {
                time_s: 0.0,
                base_from_flange: flange_at_depth(&g, start_depth_m),
                geometry: g,
                surface_z_m: 0.0,
                hole_xy_m: [0.0, 0.0],
                hole_radius_m: 6e-5,
                surface_force_n: 10.0,
                wall_gap_m: None,
                in_bore: false,
            }
        }

        fn tip_in_hole(&self) -> Vector3<f64> {
            (self.geometry.base_from_hole.inverse()
                * self.base_from_flange
                * self.geometry.flange_from_tip)
                .translation
                .vector
        }

        fn off_axis(&self, p: &Vector3<f64>) -> Vector3<f64> {
            Vector3::new(p.x - self.hole_xy_m[0], p.y - self.hole_xy_m[1], 0.0)
        }

        fn observe(&self) -> (Observation, Wrench) {
            let p = self.tip_in_hole();
            let g = &self.geometry;
            let sensor_from_tip = g.flange_from_sensor.inverse() * g.flange_from_tip;
            let off = self.off_axis(&p);
            let mut ext_at_tip_in_hole = Vector3::zeros();
            if p.z >= self.surface_z_m - 1e-12 && off.norm() > self.hole_radius_m {
                ext_at_tip_in_hole.z -= self.surface_force_n;
            }
            if let Some(gap) = self.wall_gap_m
                && p.z > self.surface_z_m
                && off.norm() > gap
            {
                ext_at_tip_in_hole -= off.normalize() * (off.norm() - gap) * 5e4;
            }
            // The tool frame is aligned with the hole frame in these tests.
            let w = Wrench::new(ext_at_tip_in_hole, Vector3::zeros()).transformed(&sensor_from_tip);
            let obs = Observation {
                time_s: self.time_s,
                base_from_flange: self.base_from_flange,
                wrench_raw_in_sensor: w,
                wrench_age_s: 0.0,
            };
            (obs, w)
        }

        fn command(&mut self, twist: &Twist) {
            self.base_from_flange
                .append_translation_mut(&Translation3::from(twist.linear * PERIOD_S));
            self.time_s += PERIOD_S;
            let p = self.tip_in_hole();
            let off = self.off_axis(&p);
            if p.z > self.surface_z_m && off.norm() > self.hole_radius_m {
                let hole_rotation = self.geometry.base_from_hole.rotation;
                let back = if self.in_bore {
                    // The bore wall holds a tip that is already in: back onto the wall.
                    off * (1.0 - self.hole_radius_m / off.norm())
                } else {
                    // The surface holds the tip: back up along the hole axis.
                    Vector3::z() * (p.z - self.surface_z_m)
                };
                self.base_from_flange
                    .append_translation_mut(&Translation3::from(-(hole_rotation * back)));
            }
            let p = self.tip_in_hole();
            self.in_bore = p.z > self.surface_z_m + 1e-6;
        }

        fn run(
            &mut self,
            task: &mut Task<ScriptedController>,
            max_steps: usize,
        ) -> Vec<TaskOutput> {
            let mut outputs = Vec::new();
            for _ in 0..max_steps {
                let (obs, w) = self.observe();
                let out = task.step(&obs, &w);
                self.command(&out.twist_cmd_in_base);
                let end = out.phase.is_terminal();
                outputs.push(out);
                if end {
                    break;
                }
            }
            outputs
        }
    }

    fn phases(outputs: &[TaskOutput]) -> Vec<Phase> {
        let mut seen: Vec<Phase> = Vec::new();
        for o in outputs {
            if seen.last() != Some(&o.phase) {
                seen.push(o.phase);
            }
        }
        seen
    }

    #[test]
    fn a_peg_beside_the_hole_searches_drops_in_and_inserts() {
        let g = geometry();
        let config = TaskConfig::default();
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
    fn no_hole_within_the_search_radius_is_hole_not_found() {
        let g = geometry();
        let config = TaskConfig {
            search_radius_m: 0.0005,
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
    fn reaching_depth_untouched_succeeds_only_against_a_bore_wall() {
        let g = geometry();
        let config = TaskConfig::default();
        // An open bore: nothing is touched on the way down; the wall pushes back from 0.02 mm
        // off the axis and holds the tip 0.1 mm off it.
        let mut task = Task::new(config.clone(), g, controller_pushing(0.01));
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
