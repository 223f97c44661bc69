//! The emulated UR controller: registers, the running program, safety state and the arm.
//!
//! No sockets here: the servers call [`Controller::load_script`], [`Controller::write_inputs`]
//! and [`Controller::dashboard`], the ticker calls [`Controller::tick`] once per controller
//! cycle and publishes the returned [`Snapshot`] to every RTDE connection.

use peghole_ur_io::dashboard::{DashboardCommand, RobotMode, SafetyMode};
use peghole_ur_io::rtde::{ControllerVersion, Value};
use peghole_ur_io::script::{
    self, ControlMode, ControlProgramParams, PayloadCommand, Program, Statement,
};

use super::physics::{ArmPhysics, ArmState, MotionCommand};
use super::ur_rtde_control::{Outcome, UrRtdeControl};
use peghole_spatial::isometry_to_ur_pose;
use peghole_ur_io::rtde::runtime_state;

/// The controller clock at power-up, s. URCL's `isRobotBooted()` waits a second unless
/// `timestamp ≥ 40` (docs/protocols.md §1.7 rule 9), so the emulated controller has been up 40 s.
pub const BOOT_TIMESTAMP_S: f64 = 40.0;

/// The heaviest payload the emulated arm accepts, kg: the UR5's (and UR5e's) rated payload
/// (Universal Robots technical specifications).
pub const MAX_PAYLOAD_KG: f64 = 5.0;

/// The farthest centre of gravity from the flange the emulated arm accepts, m: beyond this a
/// value is a unit or frame mistake for any tool a UR5 can hold, not a tool.
pub const MAX_PAYLOAD_COG_M: f64 = 1.0;

/// What the controller is running.
#[derive(Debug, Clone, PartialEq)]
enum Running {
    /// peghole's control program (§2.3 register semantics).
    Peghole {
        params: ControlProgramParams,
        watchdog_last_s: f64,
    },
    /// A one-line `speedl`, until `until_s` (or until the speed is reached when `None`).
    Speedl {
        xd: [f64; 6],
        a: f64,
        until_s: Option<f64>,
    },
    /// A one-line `stopl`: decelerate, then end.
    Stopl { a: f64 },
    /// ur_rtde's `rtde_control` program, by its register handshake.
    UrRtde(UrRtdeControl),
    /// Any other program: accepted, logged, runs until replaced or stopped.
    Other,
}

/// The controller model. Physics is behind [`ArmPhysics`].
pub struct Controller {
    physics: Box<dyn ArmPhysics>,
    version: ControllerVersion,
    period_s: f64,
    ticks: u64,
    arm: ArmState,
    input_int: [i32; 48],
    input_double: [f64; 48],
    output_int: [i32; 48],
    output_double: [f64; 48],
    speed_slider_fraction: f64,
    running: Option<Running>,
    twist_cmd: [f64; 6],
    accel: f64,
    safety_mode: SafetyMode,
    /// When the first control program (peghole's, or ur_rtde's `rtde_control` script)
    /// started, controller time s (the fault plan's clock).
    first_program_start_s: Option<f64>,
    /// The payload the controller was told (RTDE `payload`, `payload_cog`): kg, and m in the
    /// flange frame. Zero until a script sets it.
    payload_kg: f64,
    payload_cog_m: [f64; 3],
    /// Scripts received, for logs and tests.
    pub scripts_received: u64,
    /// Why the last program stopped, for the log.
    pub last_stop_reason: Option<String>,
}

impl std::fmt::Debug for Controller {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Controller")
            .field("time_s", &self.time_s())
            .field("running", &self.running)
            .field("safety_mode", &self.safety_mode)
            .finish_non_exhaustive()
    }
}

/// Everything an RTDE output recipe can ask for, frozen at the end of one controller cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Controller cycle number.
    pub tick: u64,
    /// `timestamp`, s since controller start.
    pub timestamp_s: f64,
    /// Arm and sensor state.
    pub arm: ArmState,
    /// `actual_TCP_pose` `[x, y, z, rx, ry, rz]`.
    pub tcp_pose: [f64; 6],
    /// `ft_raw_wrench` as served: the raw reading, or with `SensorKind::Ur` the reading after
    /// the sensor faults (a repeated, frozen or NaN value).
    pub ft_raw_wrench: [f64; 6],
    /// Target pose (= actual: the emulated arm tracks perfectly at the pose level).
    pub target_tcp_pose: [f64; 6],
    /// `target_TCP_speed` = the commanded twist.
    pub target_tcp_speed: [f64; 6],
    /// Input registers (read back).
    pub input_int: [i32; 48],
    /// Input double registers.
    pub input_double: [f64; 48],
    /// Output integer registers.
    pub output_int: [i32; 48],
    /// Output double registers.
    pub output_double: [f64; 48],
    /// `payload`, kg.
    pub payload_kg: f64,
    /// `payload_cog`, m in the flange frame.
    pub payload_cog_m: [f64; 3],
    /// `runtime_state`.
    pub runtime_state: u32,
    /// `robot_mode`.
    pub robot_mode: i32,
    /// `safety_mode`.
    pub safety_mode: i32,
    /// `safety_status_bits`.
    pub safety_status_bits: u32,
    /// `robot_status_bits`.
    pub robot_status_bits: u32,
    /// `speed_scaling`.
    pub speed_scaling: f64,
    /// Seconds since the first control program (peghole's or ur_rtde's) started (`None`
    /// before): the clock of scheduled faults.
    pub run_elapsed_s: Option<f64>,
    /// Whether an injected RTDE stall holds this cycle's package back (set by the ticker).
    pub rtde_stalled: bool,
}

impl Controller {
    /// A powered, idle arm in normal safety mode with no program (runtime_state STOPPED, as
    /// ur_rtde needs before its upload, docs/protocols.md §1.8).
    pub fn new(physics: Box<dyn ArmPhysics>, version: ControllerVersion) -> Self {
        let period_s = 1.0 / version.max_output_hz();
        let arm = physics.state();
        Self {
            physics,
            version,
            period_s,
            ticks: 0,
            arm,
            input_int: [0; 48],
            input_double: [0.0; 48],
            output_int: [0; 48],
            output_double: [0.0; 48],
            speed_slider_fraction: 1.0,
            running: None,
            twist_cmd: [0.0; 6],
            accel: 1.0,
            safety_mode: SafetyMode::Normal,
            first_program_start_s: None,
            payload_kg: 0.0,
            payload_cog_m: [0.0; 3],
            scripts_received: 0,
            last_stop_reason: None,
        }
    }

    /// Controller cycle, s (2 ms e-Series, 8 ms CB3).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The controller version this emulator impersonates.
    pub fn version(&self) -> ControllerVersion {
        self.version
    }

    /// Controller time, s.
    pub fn time_s(&self) -> f64 {
        BOOT_TIMESTAMP_S + self.ticks as f64 * self.period_s
    }

    /// The latest arm state.
    pub fn arm(&self) -> &ArmState {
        &self.arm
    }

    /// Whether a program runs.
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }

    fn stop_program(&mut self, reason: impl Into<String>) {
        if self.running.take().is_some() {
            let reason = reason.into();
            tracing::info!(%reason, "emulator: program stopped");
            self.last_stop_reason = Some(reason);
        }
        self.twist_cmd = [0.0; 6];
    }

    /// A script received on 30001–30003. A new program replaces the running one
    /// (docs/protocols.md §2.1). Refused (logged) while not in normal safety mode.
    pub fn load_script(&mut self, text: &str) {
        self.scripts_received += 1;
        if self.safety_mode != SafetyMode::Normal {
            tracing::warn!(
                safety_mode = self.safety_mode.name(),
                "emulator: script refused, robot not in normal safety mode"
            );
            return;
        }
        let now = self.time_s();
        match script::classify(text) {
            Ok(Program::PegholeControl(params)) => {
                tracing::info!(?params, "emulator: peghole control program started");
                self.stop_program("replaced by a new program");
                self.output_int[script::STATE_REGISTER] = 0;
                self.first_program_start_s.get_or_insert(now);
                self.running = Some(Running::Peghole {
                    params,
                    watchdog_last_s: now,
                });
            }
            Ok(Program::Statement(Statement::Speedl { xd, a, t })) => {
                self.stop_program("replaced by speedl");
                self.running = Some(Running::Speedl {
                    xd,
                    a,
                    until_s: t.map(|t| now + t),
                });
            }
            Ok(Program::Statement(Statement::Stopl { a })) => {
                self.running = Some(Running::Stopl { a });
            }
            Ok(Program::Statement(Statement::SetPayload {
                command,
                mass_kg,
                cog_m,
            })) => self.set_payload(command, mass_kg, cog_m),
            Ok(Program::RtdeControl) => {
                tracing::info!("emulator: ur_rtde control program started (register handshake)");
                self.stop_program("replaced by a new program");
                // ur_rtde's control script is a control program like peghole's: the fault
                // plan's clock starts with it, or a ur_rtde client would never see a timed fault.
                self.first_program_start_s.get_or_insert(now);
                let program = UrRtdeControl::start();
                self.output_int[0] = program.answer();
                self.running = Some(Running::UrRtde(program));
            }
            Ok(Program::Other { .. }) => {
                tracing::info!(
                    bytes = text.len(),
                    "emulator: program accepted (not interpreted)"
                );
                self.stop_program("replaced by a new program");
                self.running = Some(Running::Other);
            }
            Err(e) => tracing::warn!(error = %e, "emulator: script ignored"),
        }
    }

    /// Applies a payload script line as the controller would, or refuses it with a logged
    /// error (the controller's runtime exception) and keeps the payload it had: a function
    /// this controller version lacks, a negative mass or one above the UR5's rated
    /// [`MAX_PAYLOAD_KG`], a centre of gravity farther than [`MAX_PAYLOAD_COG_M`] from the
    /// flange.
    fn set_payload(&mut self, command: PayloadCommand, mass_kg: f64, cog_m: [f64; 3]) {
        let v = self.version;
        let refusal = if command != PayloadCommand::for_version(v.major, v.minor)
            && command == PayloadCommand::SetTargetPayload
        {
            Some(format!(
                "{} is not a function on controller {}.{}.{} (PolyScope 5.10 or later)",
                command.name(),
                v.major,
                v.minor,
                v.bugfix
            ))
        } else if !(0.0..=MAX_PAYLOAD_KG).contains(&mass_kg) {
            Some(format!(
                "payload mass {mass_kg} kg outside 0–{MAX_PAYLOAD_KG} kg (UR5 rated payload)"
            ))
        } else {
            let distance = cog_m.iter().map(|c| c * c).sum::<f64>().sqrt();
            (distance > MAX_PAYLOAD_COG_M).then(|| {
                format!(
                    "payload centre of gravity {cog_m:?} m is {distance} m from the flange \
                     (at most {MAX_PAYLOAD_COG_M} m)"
                )
            })
        };
        match refusal {
            Some(reason) => tracing::error!(
                function = command.name(),
                %reason,
                "emulator: payload refused; the controller keeps its previous payload"
            ),
            None => {
                tracing::info!(
                    function = command.name(),
                    mass_kg,
                    ?cog_m,
                    "emulator: payload set"
                );
                self.payload_kg = mass_kg;
                self.payload_cog_m = cog_m;
            }
        }
    }

    /// Values of an RTDE input recipe, applied in the cycle they arrive in (RTDE guide).
    pub fn write_inputs(&mut self, fields: &[(String, Value)]) {
        self.write_inputs_at(fields, self.time_s());
    }

    /// [`Controller::write_inputs`] for inputs that arrived at controller time `arrival_s`
    /// (from the wall clock). After a host stall the controller runs the owed cycles in a
    /// burst; inputs that arrived during the stall count for the watchdog at their arrival,
    /// not at the burst's first cycle, so a host hiccup does not trip it.
    pub fn write_inputs_at(&mut self, fields: &[(String, Value)], arrival_s: f64) {
        let now = self.time_s().max(arrival_s);
        for (name, value) in fields {
            match (name.as_str(), value) {
                (_, Value::Int32(v)) => {
                    if let Some(n) = register(name, "input_int_register_") {
                        self.input_int[n] = *v;
                        if n == script::MODE_REGISTER
                            && let Some(Running::Peghole {
                                watchdog_last_s, ..
                            }) = &mut self.running
                        {
                            *watchdog_last_s = now;
                        }
                    }
                }
                ("speed_slider_fraction", Value::Double(v)) => {
                    self.speed_slider_fraction = v.clamp(0.0, 1.0);
                }
                (_, Value::Double(v)) => {
                    if let Some(n) = register(name, "input_double_register_") {
                        self.input_double[n] = *v;
                    }
                }
                _ => {}
            }
        }
        // ur_rtde's program acts on every update of its command register.
        if let Some(Running::UrRtde(program)) = &mut self.running
            && fields.iter().any(|(n, _)| n == "input_int_register_0")
        {
            let outcome = program.command(
                self.input_int[0],
                &self.input_double,
                self.input_int[1],
                now,
            );
            self.output_int[0] = program.answer();
            if let Outcome::Ends(reason) = outcome {
                self.stop_program(reason);
            }
        }
    }

    /// Enters protective stop: the program stops and the arm halts (the real controller brakes
    /// along the path within its stop time; here within one physics step's acceleration).
    pub fn protective_stop(&mut self) {
        if self.safety_mode != SafetyMode::ProtectiveStop {
            tracing::warn!("emulator: protective stop");
            self.safety_mode = SafetyMode::ProtectiveStop;
            self.stop_program("protective stop");
        }
    }

    /// Advances the clock by `cycles` without running them: the controller fell further
    /// behind than it catches up (`pacing`), and its timestamps jump like a real controller's
    /// skipped cycles.
    pub fn skip_cycles(&mut self, cycles: u64) {
        self.ticks = self.ticks.saturating_add(cycles);
    }

    /// Runs one controller cycle: the program logic, then the physics substeps.
    pub fn tick(&mut self) -> Snapshot {
        let now = self.time_s();
        let mut end: Option<String> = None;
        match &mut self.running {
            Some(Running::Peghole {
                params,
                watchdog_last_s,
            }) => {
                let watchdog_s = 1.0 / params.watchdog_min_hz;
                self.output_int[script::ECHO_REGISTER] = self.input_int[script::COUNTER_REGISTER];
                let a = self.input_double[script::ACCEL_REGISTER];
                self.accel = if a > 0.0 { a } else { params.default_accel };
                if now - *watchdog_last_s > watchdog_s {
                    // rtde_set_watchdog(..., "stop"): the program stops, the arm decelerates.
                    end = Some(format!(
                        "RTDE watchdog: input_int_register_{} not updated for {:.1} ms (limit {:.1} ms)",
                        script::MODE_REGISTER,
                        (now - *watchdog_last_s) * 1e3,
                        watchdog_s * 1e3
                    ));
                } else {
                    match ControlMode::from_code(self.input_int[script::MODE_REGISTER]) {
                        ControlMode::Speedl => {
                            let mut xd = [0.0; 6];
                            xd.copy_from_slice(
                                &self.input_double[script::XD_REGISTER..script::XD_REGISTER + 6],
                            );
                            self.twist_cmd = if xd.iter().all(|v| v.is_finite()) {
                                xd
                            } else {
                                [0.0; 6]
                            };
                            self.output_int[script::STATE_REGISTER] = 1;
                        }
                        ControlMode::Stop => {
                            self.twist_cmd = [0.0; 6];
                            self.output_int[script::STATE_REGISTER] =
                                if arm_at_rest(&self.arm) { 0 } else { 2 };
                        }
                        ControlMode::End => end = Some("program ended (mode 2)".into()),
                    }
                }
            }
            Some(Running::Speedl { xd, a, until_s }) => {
                self.twist_cmd = *xd;
                self.accel = *a;
                let reached = self
                    .arm
                    .twist_flange_in_base
                    .iter()
                    .zip(xd.iter())
                    .all(|(v, t)| (v - t).abs() < 1e-9);
                if until_s.map_or(reached, |u| now >= u) {
                    end = Some("speedl finished".into());
                }
            }
            Some(Running::Stopl { a }) => {
                self.twist_cmd = [0.0; 6];
                self.accel = *a;
                if arm_at_rest(&self.arm) {
                    end = Some("stopl finished".into());
                }
            }
            Some(Running::UrRtde(program)) => {
                let pose = self.arm.base_from_flange;
                if let Outcome::Ends(reason) = program.tick(arm_at_rest(&self.arm), &pose, now) {
                    end = Some(reason);
                }
                self.output_int[0] = program.answer();
                (self.twist_cmd, self.accel) =
                    program.twist(&pose).unwrap_or(([0.0; 6], self.accel));
            }
            Some(Running::Other) | None => {}
        }
        if let Some(reason) = end {
            self.stop_program(reason);
            self.output_int[script::STATE_REGISTER] = 0;
        }
        if self.running.is_none() {
            self.twist_cmd = [0.0; 6];
        }
        // A protective stop brakes hard: far above any speedl acceleration a run uses.
        let accel = if self.safety_mode == SafetyMode::Normal {
            self.accel
        } else {
            10.0
        };
        let scaled: [f64; 6] = self.twist_cmd.map(|v| v * self.speed_slider_fraction);
        let command = MotionCommand {
            twist_in_base: scaled,
            accel,
        };
        let substeps = (self.period_s / self.physics.dt_s()).round().max(1.0) as usize;
        for _ in 0..substeps {
            self.arm = self.physics.step(&command);
        }
        self.ticks += 1;
        self.snapshot()
    }

    /// The state as RTDE outputs it.
    pub fn snapshot(&self) -> Snapshot {
        let pose = isometry_to_ur_pose(&self.arm.base_from_flange);
        let program_running = self.running.is_some();
        let safety_status_bits = match self.safety_mode {
            SafetyMode::Normal => 1,
            SafetyMode::ProtectiveStop => (1 << 2) | (1 << 10),
            _ => 1 << 10,
        };
        Snapshot {
            tick: self.ticks,
            timestamp_s: self.time_s(),
            arm: self.arm,
            tcp_pose: pose,
            ft_raw_wrench: self.arm.wrench_raw_in_sensor,
            target_tcp_pose: pose,
            target_tcp_speed: self.twist_cmd,
            input_int: self.input_int,
            input_double: self.input_double,
            output_int: self.output_int,
            output_double: self.output_double,
            payload_kg: self.payload_kg,
            payload_cog_m: self.payload_cog_m,
            runtime_state: if program_running {
                runtime_state::PLAYING
            } else {
                runtime_state::STOPPED
            },
            robot_mode: RobotMode::Running.code(),
            safety_mode: self.safety_mode.code(),
            safety_status_bits,
            robot_status_bits: 1 | (u32::from(program_running) << 1),
            speed_scaling: self.speed_slider_fraction,
            run_elapsed_s: self.first_program_start_s.map(|t0| self.time_s() - t0),
            rtde_stalled: false,
        }
    }

    /// Answers one dashboard line (docs/protocols.md §3).
    pub fn dashboard(&mut self, command: &DashboardCommand) -> String {
        let v = self.version;
        match command {
            DashboardCommand::PolyscopeVersion => {
                format!(
                    "URSoftware {}.{}.{}.1101534 (Jun 16 2022)",
                    v.major, v.minor, v.bugfix
                )
            }
            DashboardCommand::GetSerialNumber => "20185500571".into(),
            DashboardCommand::GetRobotModel => "UR5".into(),
            DashboardCommand::IsInRemoteControl => "true".into(),
            DashboardCommand::Play => {
                if self.safety_mode == SafetyMode::Normal {
                    "Starting program".into()
                } else {
                    "Failed to execute: play".into()
                }
            }
            DashboardCommand::Stop => {
                self.stop_program("dashboard stop");
                "Stopped".into()
            }
            DashboardCommand::Pause => "Pausing program".into(),
            DashboardCommand::Load(f) => format!("Loading program: {f}"),
            DashboardCommand::UnlockProtectiveStop => {
                if self.safety_mode == SafetyMode::ProtectiveStop {
                    self.safety_mode = SafetyMode::Normal;
                }
                "Protective stop releasing".into()
            }
            DashboardCommand::Running => format!("Program running: {}", self.running.is_some()),
            DashboardCommand::RobotMode => format!("Robotmode: {}", RobotMode::Running.name()),
            DashboardCommand::SafetyMode => format!("Safetymode: {}", self.safety_mode.name()),
            DashboardCommand::SafetyStatus => format!("Safetystatus: {}", self.safety_mode.name()),
            DashboardCommand::ProgramState => {
                if self.running.is_some() {
                    "PLAYING <remote>".into()
                } else {
                    "STOPPED <unnamed>".into()
                }
            }
            DashboardCommand::PowerOn => "Powering on".into(),
            DashboardCommand::BrakeRelease => "Brake releasing".into(),
            DashboardCommand::Other(line) => format!("could not understand: '{line}'"),
        }
    }
}

fn register(name: &str, prefix: &str) -> Option<usize> {
    let n: usize = name.strip_prefix(prefix)?.parse().ok()?;
    (n < 48).then_some(n)
}

/// Whether the flange is at rest (every twist component below 1 nm/s or 1 nrad/s).
fn arm_at_rest(arm: &ArmState) -> bool {
    arm.twist_flange_in_base.iter().all(|v| v.abs() < 1e-9)
}

/// Whether a controller of `version` has RTDE output `name`. Only the variables a client of
/// this emulator asks for are gated: `ft_raw_wrench` is PolyScope 5.9+ (RTDE guide; ur_rtde
/// 1.6.5 asks for it only when major = 5 and minor ≥ 9), so a CB3 or a 5.8 controller answers
/// `NOT_FOUND`.
pub(crate) fn output_available(version: ControllerVersion, name: &str) -> bool {
    match name {
        "ft_raw_wrench" => version.major > 5 || (version.major == 5 && version.minor >= 9),
        _ => peghole_ur_io::output_type(name).is_some(),
    }
}

impl Snapshot {
    /// The value of output variable `name`, or `None` if the controller has no such output.
    /// Variables the emulator does not model (joint data, currents, temperatures) read as
    /// zero of their type.
    pub fn value(&self, name: &str) -> Option<Value> {
        let data_type = peghole_ur_io::output_type(name)?;
        if let Some(n) = register(name, "output_int_register_") {
            return Some(Value::Int32(self.output_int[n]));
        }
        if let Some(n) = register(name, "output_double_register_") {
            return Some(Value::Double(self.output_double[n]));
        }
        if let Some(n) = register(name, "input_int_register_") {
            return Some(Value::Int32(self.input_int[n]));
        }
        if let Some(n) = register(name, "input_double_register_") {
            return Some(Value::Double(self.input_double[n]));
        }
        Some(match name {
            "timestamp" => Value::Double(self.timestamp_s),
            "actual_TCP_pose" => Value::Vector6d(self.tcp_pose),
            "target_TCP_pose" => Value::Vector6d(self.target_tcp_pose),
            "actual_TCP_speed" => Value::Vector6d(self.arm.twist_flange_in_base),
            // peghole works with the flange as the TCP (no offset on the pendant).
            "tcp_offset" => Value::Vector6d([0.0; 6]),
            "target_TCP_speed" => Value::Vector6d(self.target_tcp_speed),
            "actual_TCP_force" => Value::Vector6d(self.arm.wrench_tcp_in_base),
            "ft_raw_wrench" => Value::Vector6d(self.ft_raw_wrench),
            "runtime_state" => Value::Uint32(self.runtime_state),
            "robot_mode" => Value::Int32(self.robot_mode),
            "safety_mode" | "safety_status" => Value::Int32(self.safety_mode),
            "safety_status_bits" => Value::Uint32(self.safety_status_bits),
            "robot_status_bits" => Value::Uint32(self.robot_status_bits),
            "speed_scaling" | "target_speed_fraction" => Value::Double(self.speed_scaling),
            "joint_mode" => Value::Vector6Int32([253; 6]), // JOINT_RUNNING_MODE (URCL datatypes.h)
            "actual_main_voltage" | "actual_robot_voltage" => Value::Double(48.0),
            "payload" => Value::Double(self.payload_kg),
            "payload_cog" => Value::Vector3d(self.payload_cog_m),
            _ => data_type.zero(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::KinematicArm;

    fn controller() -> Controller {
        Controller::new(
            Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
            ControllerVersion {
                major: 5,
                minor: 12,
                bugfix: 2,
                build: 0,
            },
        )
    }

    fn modes(c: &mut Controller, mode: i32, xd: [f64; 6], counter: i32) {
        let mut fields = vec![
            ("input_int_register_24".to_string(), Value::Int32(mode)),
            ("input_int_register_25".to_string(), Value::Int32(counter)),
            ("input_double_register_30".to_string(), Value::Double(2.0)),
        ];
        for (i, v) in xd.iter().enumerate() {
            fields.push((
                format!("input_double_register_{}", 24 + i),
                Value::Double(*v),
            ));
        }
        c.write_inputs(&fields);
    }

    #[test]
    fn starts_stopped_and_runs_peghole_program() {
        let mut c = controller();
        assert_eq!(c.snapshot().runtime_state, runtime_state::STOPPED);
        assert!(c.snapshot().timestamp_s >= 40.0);
        c.load_script(&script::control_program(&ControlProgramParams::default()));
        let xd = [0.01, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut s = c.snapshot();
        for k in 0..100 {
            modes(&mut c, 1, xd, k);
            s = c.tick();
        }
        assert_eq!(s.runtime_state, runtime_state::PLAYING);
        assert_eq!(s.robot_status_bits, 0b11);
        assert_eq!(s.output_int[24], 99, "counter echoed");
        assert_eq!(s.output_int[25], 1, "moving");
        assert!((s.arm.twist_flange_in_base[0] - 0.01).abs() < 1e-12);
    }

    #[test]
    fn watchdog_stops_the_program_when_updates_stop() {
        let mut c = controller();
        c.load_script(&script::control_program(&ControlProgramParams {
            watchdog_min_hz: 50.0,
            ..Default::default()
        }));
        modes(&mut c, 1, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0);
        // 20 ms limit = 10 cycles at 2 ms; the 11th cycle without an update trips it.
        for _ in 0..10 {
            assert_eq!(c.tick().runtime_state, runtime_state::PLAYING);
        }
        let mut stopped_at = None;
        for k in 0..5 {
            if c.tick().runtime_state == runtime_state::STOPPED {
                stopped_at = Some(k);
                break;
            }
        }
        assert!(stopped_at.is_some(), "watchdog never tripped");
        assert!(
            c.last_stop_reason
                .as_deref()
                .is_some_and(|r| r.contains("watchdog"))
        );
        // And the arm decelerates to rest.
        for _ in 0..200 {
            c.tick();
        }
        assert!(c.arm().twist_flange_in_base.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn protective_stop_stops_program_and_reports_safety_mode() {
        let mut c = controller();
        c.load_script(&script::control_program(&ControlProgramParams::default()));
        modes(&mut c, 1, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0);
        c.tick();
        c.protective_stop();
        let s = c.tick();
        assert_eq!(s.safety_mode, 3);
        assert_eq!(s.safety_status_bits & (1 << 2), 1 << 2);
        assert_eq!(s.runtime_state, runtime_state::STOPPED);
        assert_eq!(
            c.dashboard(&DashboardCommand::SafetyMode),
            "Safetymode: PROTECTIVE_STOP"
        );
        c.dashboard(&DashboardCommand::UnlockProtectiveStop);
        assert_eq!(c.snapshot().safety_mode, 1);
    }

    #[test]
    fn the_fault_clock_starts_with_the_first_control_program_peghole_or_ur_rtde() {
        // ur_rtde's script starts it as peghole's does (timed faults fire for either client);
        // a one-line speedl does not, and a later program does not restart it.
        for first in [
            script::control_program(&ControlProgramParams::default()),
            "def rtde_control():\nend\n".to_owned(),
        ] {
            let mut c = controller();
            c.load_script(&script::speedl_line(&[0.0; 6], 1.0, 0.01));
            c.tick();
            assert_eq!(
                c.snapshot().run_elapsed_s,
                None,
                "speedl is no control program"
            );
            c.load_script(&first);
            assert_eq!(c.snapshot().run_elapsed_s, Some(0.0), "{first}");
            for _ in 0..10 {
                c.tick();
            }
            c.load_script("def rtde_control():\nend\n");
            let t = c.snapshot().run_elapsed_s.expect("clock runs");
            assert!((t - 10.0 * c.period_s()).abs() < 1e-9, "{t}");
        }
    }

    #[test]
    fn one_line_speedl_runs_for_t_then_stops() {
        let mut c = controller();
        c.load_script(&script::speedl_line(
            &[0.0, 0.0, 0.01, 0.0, 0.0, 0.0],
            1.0,
            0.02,
        ));
        assert_eq!(c.tick().runtime_state, runtime_state::PLAYING);
        let mut ticks = 1;
        while c.tick().runtime_state == runtime_state::PLAYING {
            ticks += 1;
            assert!(ticks < 100, "speedl with t = 20 ms never ended");
        }
        // t = 20 ms = 10 cycles.
        assert!((10..=11).contains(&ticks), "{ticks}");
        c.load_script(&script::stopl_line(1.0));
        for _ in 0..50 {
            c.tick();
        }
        assert!(!c.is_running());
    }

    #[test]
    fn payload_is_applied_and_absurd_values_are_refused() {
        let mut c = controller();
        let v = c.version();
        let command = PayloadCommand::for_version(v.major, v.minor);
        c.load_script(&script::payload_program(
            command,
            1.25,
            &[0.01, -0.02, 0.08],
        ));
        let s = c.snapshot();
        assert_eq!(s.value("payload"), Some(Value::Double(1.25)));
        assert_eq!(
            s.value("payload_cog"),
            Some(Value::Vector3d([0.01, -0.02, 0.08]))
        );
        // Refused: the previous payload stays.
        for (m, cog) in [(-0.1, [0.0; 3]), (5.5, [0.0; 3]), (1.0, [0.0, 0.0, 1.5])] {
            c.load_script(&script::payload_program(command, m, &cog));
            assert_eq!(c.snapshot().payload_kg, 1.25, "{m} kg at {cog:?}");
        }
        // A payload line does not replace the running program.
        c.load_script(&script::control_program(&ControlProgramParams::default()));
        c.load_script(&script::payload_program(command, 2.0, &[0.0; 3]));
        assert!(c.is_running());
        assert_eq!(c.snapshot().payload_kg, 2.0);
    }

    #[test]
    fn set_target_payload_needs_5_10() {
        let mut c = Controller::new(
            Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
            ControllerVersion {
                major: 5,
                minor: 9,
                bugfix: 0,
                build: 0,
            },
        );
        c.load_script(&script::payload_program(
            PayloadCommand::SetTargetPayload,
            1.0,
            &[0.0; 3],
        ));
        assert_eq!(c.snapshot().payload_kg, 0.0);
        c.load_script(&script::payload_program(
            PayloadCommand::SetPayload,
            1.0,
            &[0.0; 3],
        ));
        assert_eq!(c.snapshot().payload_kg, 1.0);
    }

    #[test]
    fn snapshot_values_have_their_table_types() {
        let c = controller();
        let s = c.snapshot();
        for name in [
            "timestamp",
            "actual_TCP_pose",
            "joint_mode",
            "runtime_state",
            "actual_digital_input_bits",
            "payload_cog",
            "payload",
            "output_int_register_24",
        ] {
            let v = s.value(name).expect("known output");
            assert_eq!(
                Some(v.data_type()),
                peghole_ur_io::output_type(name),
                "{name}"
            );
        }
        assert_eq!(s.value("no_such_variable"), None);
    }
}
