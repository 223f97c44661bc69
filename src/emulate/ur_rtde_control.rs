//! ur_rtde's `rtde_control` program, emulated by its register handshake (protocols.md §1.8)
//! rather than by running its URScript.
//!
//! `RTDEControlInterface` writes a command code into `input_int_register_0` and its arguments
//! into `input_double_register_0..`, and reads the program's answer in
//! `output_int_register_0`: 1 = ready, 2 = done. Realtime commands (speedL) keep it at 1;
//! the others set 2 once done and wait for NO_CMD (0) to return to 1. Only the commands below
//! are emulated; any other ends the program with a logged reason, so the client sees the
//! script stop instead of a command that returns `true` without doing anything.

/// Command codes (`rtde_control_interface.h`, `RTDE::RobotCommand::Type`).
pub(crate) mod cmd {
    /// NO_CMD: the client saw "done" and releases the program.
    pub const NO_CMD: i32 = 0;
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
}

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
    pub(crate) fn motion(&self) -> Motion {
        self.motion
    }

    /// One update of `input_int_register_0` (`code`), with the double registers as written.
    pub(crate) fn command(&mut self, code: i32, doubles: &[f64], now_s: f64) -> Outcome {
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

    /// One controller cycle: the watchdog, and "done" for a stop once the arm is at rest.
    pub(crate) fn tick(&mut self, arm_at_rest: bool, now_s: f64) -> Outcome {
        if let Some((hz, last)) = self.watchdog
            && now_s - last > 1.0 / hz
        {
            return Outcome::Ends(format!(
                "RTDE watchdog: input_int_register_0 not updated for {:.1} ms (limit {:.1} ms)",
                (now_s - last) * 1e3,
                1e3 / hz
            ));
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
        assert_eq!(p.command(cmd::SPEEDL, &d, 0.0), Outcome::Runs);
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
        p.command(cmd::SPEED_STOP, &doubles(&[2.0]), 0.1);
        assert_eq!(p.motion(), Motion::Stop { a: 2.0 });
        p.tick(false, 0.102);
        assert_eq!(p.answer(), READY, "not done while moving");
        p.tick(true, 0.104);
        assert_eq!(p.answer(), DONE);
        // While executing, another non-realtime command waits for NO_CMD.
        p.command(cmd::STOPL, &doubles(&[5.0]), 0.106);
        assert_eq!(p.motion(), Motion::Stop { a: 2.0 });
        p.command(cmd::NO_CMD, &doubles(&[]), 0.108);
        assert_eq!(p.answer(), READY);
    }

    #[test]
    fn unknown_commands_end_the_program_instead_of_pretending() {
        for code in [3, 6, 42] {
            let mut p = UrRtdeControl::start();
            let out = p.command(code, &doubles(&[]), 0.0);
            assert!(
                matches!(&out, Outcome::Ends(r) if r.contains(&code.to_string())),
                "{code}: {out:?}"
            );
        }
        let mut p = UrRtdeControl::start();
        let nan = doubles(&[f64::NAN]);
        assert!(matches!(
            p.command(cmd::SPEEDL, &nan, 0.0),
            Outcome::Ends(_)
        ));
        assert!(matches!(
            UrRtdeControl::start().command(cmd::STOP_SCRIPT, &nan, 0.0),
            Outcome::Ends(_)
        ));
    }

    #[test]
    fn the_watchdog_ends_the_program_when_updates_stop() {
        let mut p = UrRtdeControl::start();
        p.command(cmd::WATCHDOG, &doubles(&[10.0]), 1.0);
        assert_eq!(p.answer(), DONE);
        p.command(cmd::NO_CMD, &doubles(&[]), 1.05);
        assert_eq!(
            p.tick(true, 1.14),
            Outcome::Runs,
            "fed 90 ms ago, limit 100 ms"
        );
        assert!(matches!(p.tick(true, 1.16), Outcome::Ends(r) if r.contains("watchdog")));
        let mut bad = UrRtdeControl::start();
        assert!(matches!(
            bad.command(cmd::WATCHDOG, &doubles(&[0.0]), 0.0),
            Outcome::Ends(_)
        ));
    }
}
