//! URScript for the script ports (30001–30003): peghole's velocity-streaming control program,
//! one-line `speedl`/`stopl`, and a parser for both (the emulator's side).
//!
//! The control program follows docs/protocols.md §2.3 pattern 2: it is uploaded once, then loops
//! `speedl(xd, a, t=T)` with `xd` read from RTDE input registers, so a new setpoint takes
//! effect within one period T. `rtde_set_watchdog` on the mode register stops the program
//! (and so the arm) when the PC stops sending, which is the controller-side half of the stall
//! protection. Register map (external-client range 24–47, UR RTDE guide):
//!
//! | Register | Meaning |
//! |---|---|
//! | `input_double_register_24..29` | `xd`, base frame, m/s and rad/s |
//! | `input_double_register_30` | `a`, m/s², for `speedl`/`stopl` |
//! | `input_int_register_24` | mode: 0 stop (`stopl`), 1 `speedl`, 2 end program; watchdog |
//! | `input_int_register_25` | cycle counter, echoed back |
//! | `output_int_register_24` | echoed counter |
//! | `output_int_register_25` | program state: 0 idle, 1 moving, 2 stopping |

use crate::error::DecodeError;

/// First register of `xd` (`input_double_register_24..29`).
pub const XD_REGISTER: usize = 24;
/// Acceleration register (`input_double_register_30`).
pub const ACCEL_REGISTER: usize = 30;
/// Mode register (`input_int_register_24`), also the watchdog variable.
pub const MODE_REGISTER: usize = 24;
/// Counter register (`input_int_register_25`).
pub const COUNTER_REGISTER: usize = 25;
/// Echoed counter (`output_int_register_24`).
pub const ECHO_REGISTER: usize = 24;
/// Program state (`output_int_register_25`).
pub const STATE_REGISTER: usize = 25;

/// The marker comment by which the emulator recognises this program (with its version).
pub const CONTROL_PROGRAM_MARKER: &str = "# peghole-control-program v1";

/// Values of the mode register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlMode {
    /// 0: decelerate to rest with `stopl(a)`.
    Stop,
    /// 1: track `xd` with `speedl`.
    Speedl,
    /// 2: end the program.
    End,
}

impl ControlMode {
    /// The register value.
    pub fn code(self) -> i32 {
        match self {
            ControlMode::Stop => 0,
            ControlMode::Speedl => 1,
            ControlMode::End => 2,
        }
    }
    /// From the register value; unknown values mean stop (fail safe).
    pub fn from_code(code: i32) -> Self {
        match code {
            1 => ControlMode::Speedl,
            2 => ControlMode::End,
            _ => ControlMode::Stop,
        }
    }
}

/// Parameters baked into the control program.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlProgramParams {
    /// `t` of each `speedl` call, s: the longest the arm keeps a setpoint without a new
    /// loop pass. Two RTDE periods (4 ms at 500 Hz) so one late package does not jerk the arm.
    pub speedl_time_s: f64,
    /// Watchdog minimum update rate of the mode register, Hz. The program stops if the mode
    /// register is not written for 1/f s: at 500 Hz, 50 Hz means 10 missed cycles.
    pub watchdog_min_hz: f64,
    /// Acceleration used before the PC has written one, m/s².
    pub default_accel: f64,
}

impl Default for ControlProgramParams {
    fn default() -> Self {
        Self {
            speedl_time_s: 0.004,
            watchdog_min_hz: 50.0,
            default_accel: 0.5,
        }
    }
}

/// The full program text to upload (`def peghole_control(): … end`).
pub fn control_program(p: &ControlProgramParams) -> String {
    let xd: Vec<String> = (0..6)
        .map(|i| format!("read_input_float_register({})", XD_REGISTER + i))
        .collect();
    format!(
        "def peghole_control():\n\
         \x20 {marker}\n\
         \x20 # speedl_time_s={t} watchdog_min_hz={w} default_accel={a0}\n\
         \x20 write_output_integer_register({state}, 0)\n\
         \x20 rtde_set_watchdog(\"input_int_register_{mode}\", {w}, \"stop\")\n\
         \x20 mode = read_input_integer_register({mode})\n\
         \x20 a = {a0}\n\
         \x20 while mode != 2:\n\
         \x20   write_output_integer_register({echo}, read_input_integer_register({counter}))\n\
         \x20   a = read_input_float_register({accel})\n\
         \x20   if a <= 0:\n\
         \x20     a = {a0}\n\
         \x20   end\n\
         \x20   if mode == 1:\n\
         \x20     write_output_integer_register({state}, 1)\n\
         \x20     speedl([{xd}], a, {t})\n\
         \x20   else:\n\
         \x20     write_output_integer_register({state}, 2)\n\
         \x20     stopl(a)\n\
         \x20     write_output_integer_register({state}, 0)\n\
         \x20     sync()\n\
         \x20   end\n\
         \x20   mode = read_input_integer_register({mode})\n\
         \x20 end\n\
         \x20 stopl(a)\n\
         \x20 write_output_integer_register({state}, 0)\n\
         end\n",
        marker = CONTROL_PROGRAM_MARKER,
        t = fmt_f64(p.speedl_time_s),
        w = fmt_f64(p.watchdog_min_hz),
        a0 = fmt_f64(p.default_accel),
        state = STATE_REGISTER,
        mode = MODE_REGISTER,
        echo = ECHO_REGISTER,
        counter = COUNTER_REGISTER,
        accel = ACCEL_REGISTER,
        xd = xd.join(", "),
    )
}

/// A float as URScript reads it (always with a decimal point: `2` would be an integer).
fn fmt_f64(x: f64) -> String {
    let s = format!("{x}");
    if s.contains(['.', 'e', 'E']) || !x.is_finite() {
        s
    } else {
        format!("{s}.0")
    }
}

/// A one-line `speedl(xd, a, t)` program (the naive streaming pattern, §2.3 pattern 1).
pub fn speedl_line(xd: &[f64; 6], a: f64, t: f64) -> String {
    let v: Vec<String> = xd.iter().map(|x| fmt_f64(*x)).collect();
    format!(
        "speedl([{}], a={}, t={})\n",
        v.join(", "),
        fmt_f64(a),
        fmt_f64(t)
    )
}

/// A one-line `stopl(a)` program.
pub fn stopl_line(a: f64) -> String {
    format!("stopl({})\n", fmt_f64(a))
}

/// The URScript function that tells the controller its payload (URScript manual, "Module
/// interfaces"): `set_target_payload(m, cog)` from PolyScope 5.10 (e-Series) and in
/// PolyScope X; `set_payload(m, cog)` before (CB3 and 5.0–5.9), deprecated from 5.10.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PayloadCommand {
    /// `set_target_payload(m, cog)`: 5.10 and later.
    SetTargetPayload,
    /// `set_payload(m, cog)`: before 5.10.
    SetPayload,
}

impl PayloadCommand {
    /// The function a controller of software version `major.minor` has.
    pub fn for_version(major: u32, minor: u32) -> Self {
        if major > 5 || (major == 5 && minor >= 10) {
            PayloadCommand::SetTargetPayload
        } else {
            PayloadCommand::SetPayload
        }
    }

    /// The URScript function name.
    pub fn name(self) -> &'static str {
        match self {
            PayloadCommand::SetTargetPayload => "set_target_payload",
            PayloadCommand::SetPayload => "set_payload",
        }
    }
}

/// The name of the secondary program [`payload_program`] sends.
pub const PAYLOAD_PROGRAM_NAME: &str = "peghole_payload";

/// A secondary program (`sec`, docs/protocols.md §2.1: it runs beside the primary program
/// without replacing it) that sets the payload: mass `mass_kg`, centre of gravity `cog_m` in
/// the tool flange frame.
pub fn payload_program(command: PayloadCommand, mass_kg: f64, cog_m: &[f64; 3]) -> String {
    let cog: Vec<String> = cog_m.iter().map(|x| fmt_f64(*x)).collect();
    format!(
        "sec {PAYLOAD_PROGRAM_NAME}():\n  {}({}, [{}])\nend\n",
        command.name(),
        fmt_f64(mass_kg),
        cog.join(", ")
    )
}

/// What a received script is (docs/protocols.md §2.4).
#[derive(Debug, Clone, PartialEq)]
pub enum Program {
    /// peghole's control program, recognised by its marker, with its parameters.
    PegholeControl(ControlProgramParams),
    /// ur_rtde's `def rtde_control():` program.
    RtdeControl,
    /// A single bare motion statement.
    Statement(Statement),
    /// Any other `def`/`sec` program, by name.
    Other {
        /// The program name (`def name():`).
        name: String,
    },
}

/// A single bare motion statement.
#[derive(Debug, Clone, PartialEq)]
pub enum Statement {
    /// `speedl(xd, a, t)`; `t` None = until the speed is reached (then held while nothing
    /// else runs: the arm decelerates when the program ends).
    Speedl {
        /// Tool speed in the base frame, m/s and rad/s.
        xd: [f64; 6],
        /// Acceleration, m/s².
        a: f64,
        /// Duration, s.
        t: Option<f64>,
    },
    /// `stopl(a)`.
    Stopl {
        /// Deceleration, m/s².
        a: f64,
    },
    /// `set_target_payload(m, cog)` or `set_payload(m, cog)`, the two-argument form (the
    /// optional inertia and transition time are refused as not understood). Numbers only:
    /// whether they make sense is the controller's call.
    SetPayload {
        /// Which function.
        command: PayloadCommand,
        /// Payload mass, kg.
        mass_kg: f64,
        /// Centre of gravity in the tool flange frame, m.
        cog_m: [f64; 3],
    },
}

/// Why a script line is not understood.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScriptError {
    /// The text is not a program or a known one-line statement.
    #[error("unsupported script: {detail}")]
    Unsupported {
        /// What was found.
        detail: String,
    },
    /// A statement's arguments do not parse.
    #[error("bad arguments to {function}: {detail}")]
    BadArguments {
        /// The function.
        function: &'static str,
        /// What was wrong.
        detail: String,
    },
}

impl From<ScriptError> for DecodeError {
    fn from(e: ScriptError) -> Self {
        DecodeError::BadText {
            what: "URScript",
            detail: e.to_string(),
        }
    }
}

/// Classifies a received script (a whole `def … end` program or one bare line).
pub fn classify(text: &str) -> Result<Program, ScriptError> {
    let first = text
        .lines()
        .map(str::trim_end)
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    if let Some(rest) = first
        .strip_prefix("def ")
        .or_else(|| first.strip_prefix("sec "))
    {
        let name = rest.split('(').next().unwrap_or("").trim().to_string();
        if name == PAYLOAD_PROGRAM_NAME {
            let body = text
                .lines()
                .map(str::trim)
                .find(|l| l.starts_with("set_"))
                .unwrap_or("");
            return parse_statement(body).map(Program::Statement);
        }
        if text.lines().any(|l| l.trim() == CONTROL_PROGRAM_MARKER) {
            return Ok(Program::PegholeControl(parse_params(text)));
        }
        if name == "rtde_control" {
            return Ok(Program::RtdeControl);
        }
        return Ok(Program::Other { name });
    }
    parse_statement(first).map(Program::Statement)
}

/// Reads the parameter comment of peghole's program; missing values take their defaults.
fn parse_params(text: &str) -> ControlProgramParams {
    let mut p = ControlProgramParams::default();
    for line in text.lines() {
        let Some(rest) = line.trim().strip_prefix('#') else {
            continue;
        };
        for kv in rest.split_whitespace() {
            let Some((k, v)) = kv.split_once('=') else {
                continue;
            };
            let Ok(v) = v.parse::<f64>() else { continue };
            match k {
                "speedl_time_s" if v > 0.0 => p.speedl_time_s = v,
                "watchdog_min_hz" if v > 0.0 => p.watchdog_min_hz = v,
                "default_accel" if v > 0.0 => p.default_accel = v,
                _ => {}
            }
        }
    }
    p
}

/// Parses one bare `speedl(...)`/`stopl(...)` line with literal arguments, positional or
/// keyword (`a=`, `t=`, and urx's CB2 spelling `t_min=`, accepted so urx peers work).
pub fn parse_statement(line: &str) -> Result<Statement, ScriptError> {
    let l = line.trim();
    let (function, args) = l
        .split_once('(')
        .and_then(|(f, rest)| rest.trim_end().strip_suffix(')').map(|a| (f.trim(), a)))
        .ok_or_else(|| ScriptError::Unsupported {
            detail: format!("{l:?}"),
        })?;
    match function {
        "speedl" => {
            let (vector, rest) = split_vector(args, "speedl")?;
            let xd: [f64; 6] =
                vector
                    .try_into()
                    .map_err(|v: Vec<f64>| ScriptError::BadArguments {
                        function: "speedl",
                        detail: format!("xd has {} components, expected 6", v.len()),
                    })?;
            let mut a = 1.2;
            let mut t = None;
            for (i, arg) in rest.iter().enumerate() {
                match arg {
                    (None, v) if i == 0 => a = *v,
                    (None, v) if i == 1 => t = Some(*v),
                    (Some(k), v) if k == "a" => a = *v,
                    (Some(k), v) if k == "t" || k == "t_min" => t = Some(*v),
                    (Some(k), _) if k == "aRot" => {}
                    (k, v) => {
                        return Err(ScriptError::BadArguments {
                            function: "speedl",
                            detail: format!("unexpected argument {k:?}={v}"),
                        });
                    }
                }
            }
            Ok(Statement::Speedl { xd, a, t })
        }
        "stopl" => {
            let (_, rest) = split_scalars(args, "stopl")?;
            let a = rest
                .first()
                .map(|(_, v)| *v)
                .ok_or(ScriptError::BadArguments {
                    function: "stopl",
                    detail: "missing deceleration".into(),
                })?;
            Ok(Statement::Stopl { a })
        }
        "set_target_payload" | "set_payload" => {
            let (command, function) = if function == "set_payload" {
                (PayloadCommand::SetPayload, "set_payload")
            } else {
                (PayloadCommand::SetTargetPayload, "set_target_payload")
            };
            let (mass, rest) = args.split_once(',').ok_or(ScriptError::BadArguments {
                function,
                detail: "expected (mass, [x, y, z])".into(),
            })?;
            let mass_kg = parse_number(mass, function)?;
            let (vector, extra) = split_vector(rest, function)?;
            let cog_m: [f64; 3] =
                vector
                    .try_into()
                    .map_err(|v: Vec<f64>| ScriptError::BadArguments {
                        function,
                        detail: format!("cog has {} components, expected 3", v.len()),
                    })?;
            if !extra.is_empty() {
                return Err(ScriptError::BadArguments {
                    function,
                    detail: "only (mass, [x, y, z]) is understood".into(),
                });
            }
            Ok(Statement::SetPayload {
                command,
                mass_kg,
                cog_m,
            })
        }
        other => Err(ScriptError::Unsupported {
            detail: format!("function {other:?}"),
        }),
    }
}

type Args = Vec<(Option<String>, f64)>;

fn split_vector(args: &str, function: &'static str) -> Result<(Vec<f64>, Args), ScriptError> {
    let a = args.trim();
    let inner_end = a.find(']').ok_or(ScriptError::BadArguments {
        function,
        detail: "missing [..]".into(),
    })?;
    let inner = a[..inner_end]
        .trim_start()
        .strip_prefix('[')
        .ok_or(ScriptError::BadArguments {
            function,
            detail: "first argument must be a [..] list".into(),
        })?;
    let vector = inner
        .split(',')
        .map(|s| parse_number(s, function))
        .collect::<Result<Vec<f64>, _>>()?;
    let rest = a[inner_end + 1..]
        .trim_start()
        .strip_prefix(',')
        .unwrap_or("");
    let (_, scalars) = split_scalars(rest, function)?;
    Ok((vector, scalars))
}

fn split_scalars(args: &str, function: &'static str) -> Result<((), Args), ScriptError> {
    let mut out = Vec::new();
    for item in args.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match item.split_once('=') {
            Some((k, v)) => out.push((Some(k.trim().to_string()), parse_number(v, function)?)),
            None => out.push((None, parse_number(item, function)?)),
        }
    }
    Ok(((), out))
}

fn parse_number(s: &str, function: &'static str) -> Result<f64, ScriptError> {
    let t = s.trim();
    t.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| ScriptError::BadArguments {
            function,
            detail: format!("{t:?} is not a number"),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_program_is_recognised_with_its_parameters() {
        let p = ControlProgramParams {
            speedl_time_s: 0.008,
            watchdog_min_hz: 20.0,
            default_accel: 0.3,
        };
        let text = control_program(&p);
        assert!(text.starts_with("def peghole_control():\n"));
        assert!(text.ends_with("end\n"));
        assert!(text.contains("rtde_set_watchdog(\"input_int_register_24\", 20.0, \"stop\")"));
        assert!(
            text.contains("speedl([read_input_float_register(24), read_input_float_register(25)")
        );
        assert_eq!(classify(&text), Ok(Program::PegholeControl(p)));
    }

    #[test]
    fn one_liners_round_trip() {
        let line = speedl_line(&[0.01, 0.0, -0.02, 0.0, 0.0, 0.1], 0.5, 0.004);
        assert_eq!(
            classify(&line),
            Ok(Program::Statement(Statement::Speedl {
                xd: [0.01, 0.0, -0.02, 0.0, 0.0, 0.1],
                a: 0.5,
                t: Some(0.004)
            }))
        );
        assert_eq!(
            classify(&stopl_line(2.0)),
            Ok(Program::Statement(Statement::Stopl { a: 2.0 }))
        );
        // urx's CB2 keyword and positional arguments.
        assert_eq!(
            parse_statement("speedl([0,0,0.1,0,0,0], a=0.5, t_min=0.5)"),
            Ok(Statement::Speedl {
                xd: [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
                a: 0.5,
                t: Some(0.5)
            })
        );
        assert_eq!(
            parse_statement("speedl([0,0,0,0,0,0], 0.3, 2)"),
            Ok(Statement::Speedl {
                xd: [0.0; 6],
                a: 0.3,
                t: Some(2.0)
            })
        );
    }

    #[test]
    fn payload_program_round_trips_and_follows_the_version() {
        assert_eq!(
            PayloadCommand::for_version(5, 10),
            PayloadCommand::SetTargetPayload
        );
        assert_eq!(
            PayloadCommand::for_version(10, 7),
            PayloadCommand::SetTargetPayload
        );
        assert_eq!(
            PayloadCommand::for_version(5, 9),
            PayloadCommand::SetPayload
        );
        assert_eq!(
            PayloadCommand::for_version(3, 15),
            PayloadCommand::SetPayload
        );
        let text = payload_program(
            PayloadCommand::SetTargetPayload,
            0.98,
            &[0.002, -0.001, 0.075],
        );
        assert_eq!(
            text,
            "sec peghole_payload():\n  set_target_payload(0.98, [0.002, -0.001, 0.075])\nend\n"
        );
        assert_eq!(
            classify(&text),
            Ok(Program::Statement(Statement::SetPayload {
                command: PayloadCommand::SetTargetPayload,
                mass_kg: 0.98,
                cog_m: [0.002, -0.001, 0.075],
            }))
        );
        assert_eq!(
            parse_statement("set_payload(1.5, [0, 0, 0.1])"),
            Ok(Statement::SetPayload {
                command: PayloadCommand::SetPayload,
                mass_kg: 1.5,
                cog_m: [0.0, 0.0, 0.1],
            })
        );
        for bad in [
            "set_payload(1.5)",
            "set_payload(1.5, [0, 0])",
            "set_payload(nan, [0, 0, 0.1])",
            "set_target_payload(1.5, [0, 0, 0.1], [0, 0, 0, 0, 0, 0], 3)",
        ] {
            assert!(
                matches!(parse_statement(bad), Err(ScriptError::BadArguments { .. })),
                "{bad}"
            );
        }
    }

    #[test]
    fn unknown_scripts_are_named() {
        assert_eq!(
            classify("def foo():\n  sleep(1)\nend\n"),
            Ok(Program::Other { name: "foo".into() })
        );
        assert_eq!(
            classify("def rtde_control():\nend\n"),
            Ok(Program::RtdeControl)
        );
        assert!(matches!(
            parse_statement("movej([0,0,0,0,0,0])"),
            Err(ScriptError::Unsupported { .. })
        ));
        assert!(matches!(
            parse_statement("speedl([0,0,0], 0.5, 1)"),
            Err(ScriptError::BadArguments {
                function: "speedl",
                ..
            })
        ));
        assert!(matches!(
            parse_statement("speedl([0,0,x,0,0,0], 0.5)"),
            Err(ScriptError::BadArguments { .. })
        ));
        assert!(matches!(
            parse_statement("stopl()"),
            Err(ScriptError::BadArguments { .. })
        ));
    }
}
