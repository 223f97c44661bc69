//! What the task is given: its thresholds and speeds ([`TaskConfig`], the `[task]` table of a
//! scenario file, with the reasons for each default) and where things are in the cell
//! ([`TaskGeometry`]).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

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
    /// Speed at which the tip moves toward the hole when the moment about it says the peg's
    /// face is partly over the hole (docs/insertion-cells.md), m/s; 0 turns it off. 4 mm/s:
    /// the move is at most the moment's reach (3.75 mm at the built-in cell) and slow enough
    /// that the admittance keeps the axial force while the face slides; 2 mm/s made the 5 mm
    /// search slower without inserting more in the sweeps.
    pub steer_speed_m_per_s: f64,
    /// The tip steers by the moment only when the support point the moment implies
    /// (`|τ_xy| / F_z` about the tip) is at least this far off the peg's axis, m. 1 mm: a face
    /// whose support surrounds the tip reads under 0.4 mm (noise, friction, the simulator's
    /// spread points), one partly over the hole has it near the far edge; 1.5 mm missed a
    /// hole with no chamfer whose moment is weak (docs/insertion-cells.md). A peg of less than
    /// about 2 mm diameter never steers; the spiral finds its hole.
    pub steer_min_offset_m: f64,
    /// Time constant of the low-pass on the tip wrench the moment steering reads, s. 50 ms:
    /// the moments a sliding tip's inertia and the wrist's lag make turn with the spiral and
    /// average out over it, while a support off the axis keeps pointing the same way.
    pub steer_filter_s: f64,
    /// While the tip is at the rim (less than `insertion_progress_m` past where it met the
    /// surface), the tool axis may turn at most this far from the taught hole axis, degrees.
    /// 1°: the orientation adjustment still corrects a taught axis that far off, while a peg
    /// supported off its axis on the rim is no longer turned into the hole until it catches
    /// (a tilt the bore would have to undo: Whitney's jam-free tilt at 0.1 mm in 25 mm is
    /// c/μ ≈ 0.76° at μ = 0.3).
    pub rim_max_tilt_deg: f64,
    /// A peg that stops making progress less than this below the surface it met is caught at
    /// the rim, not jammed in the bore: it is lifted and set down again nearer the hole (see
    /// `max_recoveries`), m. 3 mm: a rim catch holds the tipped peg 1.7–2 mm in (the wrist's
    /// compression at `F_d` on top); a peg stuck deeper is in the bore.
    pub recover_max_depth_m: f64,
    /// How many times a run recovers from a rim catch before it is called jammed; 0: never.
    pub max_recoveries: u32,
    /// A recovery lifts the tip this far above the surface it met, m. 1 mm: clear of a 0.5 mm
    /// chamfer with the wrist's compression let go.
    pub recover_lift_m: f64,
    /// … and moves it this far toward the hole before approaching again, m. 0.5 mm: a catch
    /// means the face landed beyond the chamfer by a fraction of a millimetre to a few.
    pub recover_shift_m: f64,
    /// Radius of the hole search around the point where the tip met the surface, m; 0 turns
    /// the search off. 6 mm: a hole up to 5 mm off (the search's target), with the moment's
    /// reach and the wrist's lag to spare.
    pub search_radius_m: f64,
    /// Distance between the turns of the search spiral, m. The moment about the tip points at
    /// the hole from `e_c = √((r_h + c)² − r_p²)` of its axis (docs/insertion-cells.md), so
    /// the spiral must pass within `e_c` of every point: a pitch of at most `2·e_c`. 0.7 mm:
    /// below the 2.2 mm of the built-in hole with no chamfer (`e_c` 1.12 mm); a small peg in a
    /// tight hole needs less (each pass that covers `search_radius_m` halves it), and one too
    /// small to steer needs the diametral clearance.
    pub search_pitch_m: f64,
    /// Speed of the tip along the search spiral where its turns allow, m/s (see
    /// `search_max_acceleration_m_per_s2`). 13 mm/s covers the 6 mm disc at 0.7 mm pitch
    /// (162 mm of path) in about 15 s; the value was chosen by simulated sweeps with the old
    /// 0.1 mm pitch (docs/benchmarks.md) and kept.
    pub search_speed_m_per_s: f64,
    /// Largest centripetal acceleration of the tip along the spiral, m/s²: near its centre the
    /// spiral runs slower than `search_speed_m_per_s`. 0.02 m/s²: a 1 kg tool whose centre of
    /// mass is 0.125 m above the tip then makes at most 2.5 mN·m about it, a support 0.8 mm off
    /// the axis at the 3 N search force, below `steer_min_offset_m`.
    pub search_max_acceleration_m_per_s2: f64,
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
    /// below a chamfer's depth. On a contact whose measured stiffness makes half the search
    /// force's compression, `0.5·F/k`, smaller, that is the drop instead (at least 50 µm): a
    /// 10⁵ N/m wrist on a chamfer sinks less than 0.3 mm.
    pub search_drop_m: f64,
    /// A run that reaches the target depth without ever touching anything checks that it is in
    /// a bore: it moves the tip sideways at `verify_speed_m_per_s` until the wall pushes back
    /// with `contact_force_n`, for at most this far, m. 2 mm is the clearance plus the
    /// deflection of a soft wrist at the contact force; no wall within it means there is no
    /// hole where the cell says.
    pub verify_travel_m: f64,
    /// Sideways speed of that check, m/s. 2 mm/s.
    pub verify_speed_m_per_s: f64,
    /// The phase margin every axis of the contact loop must keep, degrees, in [0, 90). 45°: the
    /// usual design margin (a step response with little overshoot); the damping is raised until
    /// each axis has it against the stiffness below (docs/stiffness.md). 0 keeps the configured
    /// gains whatever the contact (the paper's fixed gains): the stiffness is still measured
    /// and each axis's margin reported.
    pub min_phase_margin_deg: f64,
    /// The stiffest contact the first touch must be stable against, N/m, before any has been
    /// measured: the gains the controller takes over with are chosen for it. 3·10⁵ N/m covers
    /// the 5·10³–2·10⁵ N/m range docs/stiffness.md measures with 50 % to spare; a stiffer
    /// cell (a rigid peg in a metal fixture on a stiff arm) should say so here.
    pub worst_case_stiffness_n_per_m: f64,
    /// The same for rotation about the tip, N·m/rad. 1200 N·m/rad: the simulator's
    /// 20 N·m/rad wrist scaled like its 5·10³ N/m linear one to 3·10⁵ N/m.
    pub worst_case_rotational_stiffness_nm_per_rad: f64,
    /// The measured stiffness is multiplied by this before the margin check, in [1, 100]. 1.5:
    /// the fit reads the stiffness along the contact normal at the first touch; the rest covers
    /// a contact that stiffens as it closes and a wrist stiffer across its axis than along it.
    pub stiffness_safety_factor: f64,
    /// The rotational axes are checked against the normal stiffness (× the safety factor) times
    /// this, m² (N·m/rad per N/m), unless the rotational probe measures more. 0.004 m²: a
    /// compliance about 63 mm from the tip, the ratio of the simulator's built-in wrist
    /// (20 N·m/rad beside 5·10³ N/m); a cell whose rotation is stiffer than that relative to its
    /// translation should raise it.
    pub rotational_stiffness_per_linear_m2: f64,
    /// Largest damping the margin check may give a linear axis, N·s/m. 2·10⁴: the free
    /// insertion speed `F_d/B` is then still 0.5 mm/s with the paper's 10 N, above the jam
    /// detector's 0.25 mm/s. A contact needing more ends the run as `unstable_contact`.
    pub max_damping_n_s_per_m: f64,
    /// Largest damping the margin check may give a rotational axis, N·m·s/rad. 200.
    pub max_rotational_damping_nm_s_per_rad: f64,
    /// The robot's velocity-loop lag `T_R` the margin check assumes, s. 8 ms: a UR `speedl`
    /// step response's time constant, as the simulator's `[sim.robot]` default; measure a real
    /// arm's (docs/stiffness.md).
    pub robot_lag_s: f64,
    /// The robot's delay `T_d` from a command to motion the margin check assumes, s, before the
    /// sensor's measured reading age and half a control period are added. 4 ms.
    pub robot_delay_s: f64,
    /// How long after the contact the rotational stiffness is measured, s (less than
    /// `force_ramp_s`): the probe fits the tip torque against the flange's rotation while `F_d`
    /// ramps up; a stiffer rotation than assumed raises the rotational damping. 0.2 s.
    pub stiffness_probe_s: f64,
    /// A stiffness fit from fewer samples than this is not used (the worst case is), ≥ 3. 6:
    /// the loading branch into a 2·10⁵ N/m contact at 5 mm/s, from a sixth of the contact
    /// threshold to the confirmed contact (the detector's 10 ms filter and 3 cycles), lasts
    /// about 15 cycles at 1 kHz and 7 at 500 Hz.
    pub stiffness_min_samples: u32,
    /// A stiffness fit with `R²` below this is not used (the worst case is), in [0, 1]. 0.9.
    pub stiffness_min_r2: f64,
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
            steer_speed_m_per_s: 0.004,
            steer_min_offset_m: 0.001,
            steer_filter_s: 0.05,
            rim_max_tilt_deg: 1.0,
            recover_max_depth_m: 0.003,
            max_recoveries: 3,
            recover_lift_m: 0.001,
            recover_shift_m: 0.0005,
            search_radius_m: 0.006,
            search_pitch_m: 0.0007,
            search_speed_m_per_s: 0.013,
            search_max_acceleration_m_per_s2: 0.02,
            search_timeout_s: 40.0,
            search_force_n: 3.0,
            search_drop_m: 0.0003,
            verify_travel_m: 0.002,
            verify_speed_m_per_s: 0.002,
            min_phase_margin_deg: 45.0,
            worst_case_stiffness_n_per_m: 3.0e5,
            worst_case_rotational_stiffness_nm_per_rad: 1200.0,
            stiffness_safety_factor: 1.5,
            rotational_stiffness_per_linear_m2: 0.004,
            max_damping_n_s_per_m: 2.0e4,
            max_rotational_damping_nm_s_per_rad: 200.0,
            robot_lag_s: 0.008,
            robot_delay_s: 0.004,
            stiffness_probe_s: 0.2,
            stiffness_min_samples: 6,
            stiffness_min_r2: 0.9,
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
    /// A key outside its range.
    #[error("task.{key} must be {expected}, got {value}")]
    OutOfRange {
        /// The scenario key (under `[task]`).
        key: &'static str,
        /// The value given.
        value: f64,
        /// The range it must lie in.
        expected: &'static str,
    },
}

impl TaskConfig {
    /// Checks every key; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TaskConfigError> {
        let positive = [
            ("approach_speed_m_per_s", self.approach_speed_m_per_s),
            ("contact_force_n", self.contact_force_n),
            ("approach_max_travel_m", self.approach_max_travel_m),
            ("detect_filter_s", self.detect_filter_s),
            ("steer_filter_s", self.steer_filter_s),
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
            (
                "search_max_acceleration_m_per_s2",
                self.search_max_acceleration_m_per_s2,
            ),
            ("search_timeout_s", self.search_timeout_s),
            ("search_force_n", self.search_force_n),
            ("search_drop_m", self.search_drop_m),
            ("verify_travel_m", self.verify_travel_m),
            ("verify_speed_m_per_s", self.verify_speed_m_per_s),
            (
                "worst_case_stiffness_n_per_m",
                self.worst_case_stiffness_n_per_m,
            ),
            (
                "worst_case_rotational_stiffness_nm_per_rad",
                self.worst_case_rotational_stiffness_nm_per_rad,
            ),
            ("max_damping_n_s_per_m", self.max_damping_n_s_per_m),
            (
                "max_rotational_damping_nm_s_per_rad",
                self.max_rotational_damping_nm_s_per_rad,
            ),
            ("stiffness_probe_s", self.stiffness_probe_s),
            (
                "rotational_stiffness_per_linear_m2",
                self.rotational_stiffness_per_linear_m2,
            ),
        ];
        for (key, value) in [
            ("robot_lag_s", self.robot_lag_s),
            ("robot_delay_s", self.robot_delay_s),
            ("approach_align_gain_per_s", self.approach_align_gain_per_s),
            ("search_radius_m", self.search_radius_m),
            ("steer_speed_m_per_s", self.steer_speed_m_per_s),
            ("steer_min_offset_m", self.steer_min_offset_m),
            ("rim_max_tilt_deg", self.rim_max_tilt_deg),
            ("recover_max_depth_m", self.recover_max_depth_m),
            ("recover_lift_m", self.recover_lift_m),
            ("recover_shift_m", self.recover_shift_m),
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
        let out_of_range = |key, value: f64, ok: bool, expected| {
            if ok {
                Ok(())
            } else {
                Err(TaskConfigError::OutOfRange {
                    key,
                    value,
                    expected,
                })
            }
        };
        let pm = self.min_phase_margin_deg;
        out_of_range(
            "min_phase_margin_deg",
            pm,
            (0.0..90.0).contains(&pm),
            "in [0, 90) degrees",
        )?;
        let sf = self.stiffness_safety_factor;
        out_of_range(
            "stiffness_safety_factor",
            sf,
            sf.is_finite() && (1.0..=100.0).contains(&sf),
            "in [1, 100]",
        )?;
        let r2 = self.stiffness_min_r2;
        out_of_range(
            "stiffness_min_r2",
            r2,
            (0.0..=1.0).contains(&r2),
            "in [0, 1]",
        )?;
        out_of_range(
            "stiffness_min_samples",
            f64::from(self.stiffness_min_samples),
            self.stiffness_min_samples >= 3,
            "at least 3",
        )?;
        out_of_range(
            "stiffness_probe_s",
            self.stiffness_probe_s,
            self.stiffness_probe_s < self.force_ramp_s,
            "less than task.force_ramp_s",
        )?;
        for (key, value) in [
            ("robot_lag_s", self.robot_lag_s),
            ("robot_delay_s", self.robot_delay_s),
        ] {
            out_of_range(key, value, value <= 1.0, "at most 1 s")?;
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

#[cfg(test)]
mod tests {
    use super::*;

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
    fn the_stiffness_keys_are_checked_with_their_units_and_ranges() {
        for (config, key) in [
            (
                TaskConfig {
                    min_phase_margin_deg: 95.0,
                    ..TaskConfig::default()
                },
                "task.min_phase_margin_deg must be in [0, 90) degrees, got 95",
            ),
            (
                TaskConfig {
                    worst_case_stiffness_n_per_m: f64::NAN,
                    ..TaskConfig::default()
                },
                "task.worst_case_stiffness_n_per_m must be finite and > 0, got NaN",
            ),
            (
                TaskConfig {
                    stiffness_safety_factor: 0.5,
                    ..TaskConfig::default()
                },
                "task.stiffness_safety_factor must be in [1, 100], got 0.5",
            ),
            (
                TaskConfig {
                    max_damping_n_s_per_m: -1.0,
                    ..TaskConfig::default()
                },
                "task.max_damping_n_s_per_m must be finite and > 0, got -1",
            ),
            (
                TaskConfig {
                    stiffness_probe_s: 0.6,
                    ..TaskConfig::default()
                },
                "task.stiffness_probe_s must be less than task.force_ramp_s, got 0.6",
            ),
            (
                TaskConfig {
                    robot_delay_s: -0.001,
                    ..TaskConfig::default()
                },
                "task.robot_delay_s must be finite and >= 0, got -0.001",
            ),
        ] {
            let err = config.validate().expect_err(key);
            assert_eq!(err.to_string(), key);
        }
    }
}
