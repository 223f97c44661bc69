//! ur_rtde's `rtde_control` program, emulated by its register handshake (docs/protocols.md §1.8)
//! rather than by running its URScript.
//!
//! `RTDEControlInterface` writes a command code into `input_int_register_0` and its arguments
//! into `input_double_register_0..` (and `input_int_register_1`), and reads the program's
//! answer in `output_int_register_0`: 1 = ready, 2 = done. Realtime commands (speedL) keep it
//! at 1; the others set 2 once done and wait for NO_CMD (0) to return to 1. Only the commands
//! below are emulated; any other ends the program with a logged reason, so the client sees the
//! script stop instead of a command that returns `true` without doing anything.

use nalgebra::Isometry3;

use peghole_spatial::{approach, pose_error, ur_pose_to_isometry};

/// Command codes (`rtde_control_interface.h`, `RTDE::RobotCommand::Type`).
pub(crate) mod cmd {
    /// NO_CMD: the client saw "done" and releases the program.
    pub const NO_CMD: i32 = 0;
    /// moveL(pose, v, a, async): pose in doubles 0–5, v in 6, a in 7, async in int 1.
    pub const MOVEL: i32 = 3;
    /// speedL(xd, a, t): realtime.
    pub const SPEEDL: i32 = 10;
    /// speedStop(a).
    pub const SPEED_STOP: i32 = 15;
    /// stopL(a, async).
    pub const STOPL: i32 = 33;
    /// setWatchdog(min_frequency).
    pub const WATCHDOG: i32 = 35;
    /// stopScript(): the program ends.
    pub const STOP_SCRIPT: i32 = 255;
    /// Commands the real script treats as realtime (no "done" handshake).
    pub const REALTIME: [i32; 16] = [6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71];
}

/// `output_int_register_0` values.
const READY: i32 = 1;
const DONE: i32 = 2;

/// What the program asks of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Motion {
    /// No motion command yet.
    Hold,
    /// `speedl(xd, a)`, repeated by the script until the next command.
    Speed {
        /// Tool speed in {B}, m/s and rad/s.
        xd: [f64; 6],
        /// Acceleration, m/s².
        a: f64,
    },
    /// Decelerate to rest.
    Stop {
        /// Deceleration, m/s².
        a: f64,
    },
    /// `movel(pose, a, v)`: a straight line to `target`, braking to arrive at rest.
    MoveL {
        /// Target TCP pose in {B}.
        target: Isometry3<f64>,
        /// Tool speed, m/s.
        v: f64,
        /// Tool acceleration, m/s².
        a: f64,
    },
}

/// Rotation speed limit of an emulated moveL, rad/s (UR's default tool rotation speed).
const MOVEL_MAX_ROT_SPEED: f64 = 1.05;
/// Proportional gain of the last stretch of an emulated moveL, 1/s.
const MOVEL_GAIN_PER_S: f64 = 20.0;
/// A moveL has arrived within these, m and rad.
const MOVEL_TOLERANCE_M: f64 = 2e-5;
const MOVEL_TOLERANCE_RAD: f64 = 2e-4;

/// The program's state.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct UrRtdeControl {
    answer: i32,
    /// A non-realtime command ran: the program ignores others until NO_CMD.
    executing: bool,
    /// "Done" is due once the arm is at rest (speedStop, stopL).
    done_at_rest: bool,
    motion: Motion,
    /// `setWatchdog`: (minimum rate, Hz; last update of `input_int_register_0`, s).
    watchdog: Option<(f64, f64)>,
}

/// Whether the program goes on.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Outcome {
    /// It runs.
    Runs,
    /// It ends, for this reason.
    Ends(String),
}

impl UrRtdeControl {
    /// The program as uploaded: ready at once.
    pub(crate) fn start() -> Self {
        Self {
            answer: READY,
            executing: false,
            done_at_rest: false,
            motion: Motion::Hold,
            watchdog: None,
        }
    }

    /// The value of `output_int_register_0`.
    pub(crate) fn answer(&self) -> i32 {
        self.answer
    }

    /// What the arm is asked to do.
    #[cfg(test)]
    fn motion(&self) -> Motion {
        self.motion
    }

    /// The `speedl` twist and acceleration that carry out the motion from `pose` (the TCP in
    /// {B}).
    pub(crate) fn twist(&self, pose: &Isometry3<f64>) -> Option<([f64; 6], f64)> {
        match self.motion {
            Motion::Hold => None,
            Motion::Speed { xd, a } => Some((xd, a)),
            Motion::Stop { a } => Some(([0.0; 6], a)),
            Motion::MoveL { target, v, a } => {
                let (dp, dr) = pose_error(pose, &target);
                let lin = approach(dp, MOVEL_GAIN_PER_S, a, v);
                // Turn in step with the translation, so both end together.
                let d = dp.norm();
                let rot_cap = if d > MOVEL_TOLERANCE_M {
                    MOVEL_MAX_ROT_SPEED.min(dr.norm() * lin.norm() / d)
                } else {
                    MOVEL_MAX_ROT_SPEED
                };
                let rot = approach(dr, MOVEL_GAIN_PER_S, a, rot_cap);
                Some(([lin.x, lin.y, lin.z, rot.x, rot.y, rot.z], a))
            }
        }
    }

    /// One update of `input_int_register_0` (`code`), with the double registers as written
    /// and `input_int_register_1` (`int1`, moveL's async flag).
    pub(crate) fn command(&mut self, code: i32, doubles: &[f64], int1: i32, now_s: f64) -> Outcome {
        if let Some((_, last)) = &mut self.watchdog {
            *last = now_s;
        }
        let d = |i: usize| doubles.get(i).copied().unwrap_or(0.0);
        let positive_or = |v: f64, default: f64| if v.is_finite() && v > 0.0 { v } else { default };
        if code == cmd::NO_CMD {
            self.executing = false;
            self.answer = READY;
            return Outcome::Runs;
        }
        if code == cmd::STOP_SCRIPT {
            return Outcome::Ends("ur_rtde stopScript".into());
        }
        if cmd::REALTIME.contains(&code) {
            if code != cmd::SPEEDL {
                return Outcome::Ends(format!("ur_rtde realtime command {code} is not emulated"));
            }
            let xd: [f64; 6] = std::array::from_fn(d);
            if !xd.iter().all(|v| v.is_finite()) {
                return Outcome::Ends("ur_rtde speedL with a non-finite speed".into());
            }
            self.motion = Motion::Speed {
                xd,
                a: positive_or(d(6), 0.25),
            };
            self.done_at_rest = false;
            return Outcome::Runs;
        }
        if self.executing {
            // The real script only takes a new command after NO_CMD.
            return Outcome::Runs;
        }
        match code {
            cmd::MOVEL => {
                if int1 != 0 {
                    return Outcome::Ends("ur_rtde asynchronous moveL is not emulated".into());
                }
                let target: [f64; 6] = std::array::from_fn(d);
                let (v, a) = (d(6), d(7));
                if !(target.iter().all(|x| x.is_finite())
                    && v.is_finite()
                    && v > 0.0
                    && a.is_finite()
                    && a > 0.0)
                {
                    return Outcome::Ends(format!(
                        "ur_rtde moveL with a non-finite pose or a speed/acceleration ≤ 0 ({v}, {a})"
                    ));
                }
                self.motion = Motion::MoveL {
                    target: ur_pose_to_isometry(&target),
                    v,
                    a,
                };
                self.executing = true;
                self.done_at_rest = false;
            }
            cmd::SPEED_STOP | cmd::STOPL => {
                self.motion = Motion::Stop {
                    a: positive_or(d(0), 10.0),
                };
                self.executing = true;
                self.done_at_rest = true;
            }
            cmd::WATCHDOG => {
                let hz = d(0);
                if !(hz.is_finite() && hz > 0.0) {
                    return Outcome::Ends(format!("ur_rtde setWatchdog with rate {hz}"));
                }
                self.watchdog = Some((hz, now_s));
                self.executing = true;
                self.answer = DONE;
            }
            other => {
                return Outcome::Ends(format!("ur_rtde command {other} is not emulated"));
            }
        }
        Outcome::Runs
    }

    /// One controller cycle: the watchdog, a moveL's arrival, and "done" for a stop or a
    /// moveL once the arm is at rest. `pose` is the TCP in {B}.
    pub(crate) fn tick(&mut self, arm_at_rest: bool, pose: &Isometry3<f64>, now_s: f64) -> Outcome {
        if let Some((hz, last)) = self.watchdog
            && now_s - last > 1.0 / hz
        {
            return Outcome::Ends(format!(
                "RTDE watchdog: input_int_register_0 not updated for {:.1} ms (limit {:.1} ms)",
                (now_s - last) * 1e3,
                1e3 / hz
            ));
        }
        if let Motion::MoveL { target, a, .. } = self.motion {
            let (dp, dr) = pose_error(pose, &target);
            if dp.norm() < MOVEL_TOLERANCE_M && dr.norm() < MOVEL_TOLERANCE_RAD {
                self.motion = Motion::Stop { a };
                self.done_at_rest = true;
            }
        }
        if self.done_at_rest && arm_at_rest {
            self.done_at_rest = false;
            self.answer = DONE;
        }
        Outcome::Runs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{ArmPhysics, KinematicArm, MotionCommand};

    fn doubles(v: &[f64]) -> [f64; 48] {
        let mut d = [0.0; 48];
        d[..v.len()].copy_from_slice(v);
        d
    }

    #[test]
    fn speedl_is_realtime_and_a_stop_answers_done_at_rest_then_ready_after_no_cmd() {
        let mut p = UrRtdeControl::start();
        assert_eq!(p.answer(), READY);
        let d = doubles(&[0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.5, 0.0]);
        assert_eq!(p.command(cmd::SPEEDL, &d, 0, 0.0), Outcome::Runs);
        assert_eq!(
            p.motion(),
            Motion::Speed {
                xd: [0.0, 0.0, 0.02, 0.0, 0.0, 0.0],
                a: 0.5
            }
        );
        assert_eq!(
            p.answer(),
            READY,
            "realtime commands keep the program ready"
        );
        p.command(cmd::SPEED_STOP, &doubles(&[2.0]), 0, 0.1);
        assert_eq!(p.motion(), Motion::Stop { a: 2.0 });
        p.tick(false, &Isometry3::identity(), 0.102);
        assert_eq!(p.answer(), READY, "not done while moving");
        p.tick(true, &Isometry3::identity(), 0.104);
        assert_eq!(p.answer(), DONE);
        // While executing, another non-realtime command waits for NO_CMD.
        p.command(cmd::STOPL, &doubles(&[5.0]), 0, 0.106);
        assert_eq!(p.motion(), Motion::Stop { a: 2.0 });
        p.command(cmd::NO_CMD, &doubles(&[]), 0, 0.108);
        assert_eq!(p.answer(), READY);
    }

    #[test]
    fn unknown_commands_end_the_program_instead_of_pretending() {
        for code in [4, 6, 42] {
            let mut p = UrRtdeControl::start();
            let out = p.command(code, &doubles(&[]), 0, 0.0);
            assert!(
                matches!(&out, Outcome::Ends(r) if r.contains(&code.to_string())),
                "{code}: {out:?}"
            );
        }
        let mut p = UrRtdeControl::start();
        let nan = doubles(&[f64::NAN]);
        assert!(matches!(
            p.command(cmd::SPEEDL, &nan, 0, 0.0),
            Outcome::Ends(_)
        ));
        assert!(matches!(
            UrRtdeControl::start().command(cmd::STOP_SCRIPT, &nan, 0, 0.0),
            Outcome::Ends(_)
        ));
    }

    #[test]
    fn the_watchdog_ends_the_program_when_updates_stop() {
        let mut p = UrRtdeControl::start();
        p.command(cmd::WATCHDOG, &doubles(&[10.0]), 0, 1.0);
        assert_eq!(p.answer(), DONE);
        p.command(cmd::NO_CMD, &doubles(&[]), 0, 1.05);
        assert_eq!(
            p.tick(true, &Isometry3::identity(), 1.14),
            Outcome::Runs,
            "fed 90 ms ago, limit 100 ms"
        );
        assert!(
            matches!(p.tick(true, &Isometry3::identity(), 1.16), Outcome::Ends(r) if r.contains("watchdog"))
        );
        let mut bad = UrRtdeControl::start();
        assert!(matches!(
            bad.command(cmd::WATCHDOG, &doubles(&[0.0]), 0, 0.0),
            Outcome::Ends(_)
        ));
    }

    #[test]
    fn movel_drives_to_the_target_and_answers_done_at_rest() {
        // The emulator's kinematic arm: the commanded twist, reached at `a`, 2 ms steps.
        let start = ur_pose_to_isometry(&[0.4, 0.0, 0.3, std::f64::consts::PI, 0.0, 0.0]);
        let mut arm = KinematicArm::new(0.002, start);
        let mut p = UrRtdeControl::start();
        let target = [0.42, -0.01, 0.29, 3.0, 0.1, 0.0];
        let mut d = doubles(&target);
        d[6] = 0.1;
        d[7] = 1.0;
        assert_eq!(p.command(cmd::MOVEL, &d, 0, 0.0), Outcome::Runs);
        let mut state = arm.state();
        while p.answer() != DONE {
            let (twist_in_base, accel) = p.twist(&state.base_from_flange).expect("moving");
            state = arm.step(&MotionCommand {
                twist_in_base,
                accel,
            });
            let at_rest = state.twist_flange_in_base.iter().all(|v| v.abs() < 1e-9);
            let (pose, t) = (state.base_from_flange, state.time_s);
            assert_eq!(p.tick(at_rest, &pose, t), Outcome::Runs);
            assert!(t < 5.0, "moveL did not arrive: {pose:?}");
        }
        let t = state.time_s;
        let (dp, dr) = pose_error(&state.base_from_flange, &ur_pose_to_isometry(&target));
        assert!(dp.norm() < 1e-4 && dr.norm() < 1e-3, "{dp:?} {dr:?}");
        // 24 mm at 0.1 m/s with 1 m/s² ramps: about 0.34 s, well under a second.
        assert!(t < 1.0, "{t} s");
        // Asynchronous moveL and a bad speed end the program by name.
        let mut q = UrRtdeControl::start();
        assert!(
            matches!(q.command(cmd::MOVEL, &d, 1, 0.0), Outcome::Ends(r) if r.contains("asynchronous"))
        );
        d[6] = 0.0;
        let mut q = UrRtdeControl::start();
        assert!(
            matches!(q.command(cmd::MOVEL, &d, 0, 0.0), Outcome::Ends(r) if r.contains("moveL"))
        );
    }
}
