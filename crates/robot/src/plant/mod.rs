//! The robot plant: setup, the control thread's RTDE halves, the wrist sensor, the hold
//! thread and the scheduling probe.
//!
//! The model: setup (dashboard checks, the sensor's stream, RTDE negotiation, the program
//! upload) runs on a tokio runtime inside the plant. The 500 Hz path then has no hop between
//! threads: the RTDE connection is handed to the control thread as blocking sockets
//! ([`peghole_ur_io::RtdeClient::into_blocking`]), so each state package wakes the thread that
//! answers it straight from the kernel. `observe()` reads the next package, drains any
//! backlog to the newest, pairs it with the sensor's newest reading (a [`WristSensor`]: an
//! ATI box or a Robotiq URCap stream read by a task on the runtime, or the e-Series sensor's
//! `ft_raw_wrench` from this very package) and checks both for staleness and faults;
//! `command()` writes the `speedl` twist into the input registers of peghole's control
//! program ([`peghole_ur_io::script::control_program`]) at once, from the same thread.
//!
//! Safety layers, outermost first: the controller-side RTDE watchdog stops the program if no
//! input arrives for 1/`watchdog_min_hz` s (the PC or the link died); a hold thread commands
//! stop itself when the control thread has sent nothing for `hold_after_cycles` cycles (the
//! control thread is stuck, the process is alive); `observe()` turns stalls, sensor status
//! bits and safety modes into [`PlantError`]s, on which the task calls [`Plant::stop`]. A stall
//! that this process's own scheduling explains (see `host_stall`) is reported as a host stall,
//! not blamed on the device.
//!
//! Rates: the loop runs at the robot's rate and always uses the freshest reading; the F/T
//! stall limit scales with the sensor's period ([`ft_stall_limit_s`]).
//!
//! Layout: `config` (what the caller sets), `error` (why connect refused), `setup` (the
//! connect-time steps, async), `recipe` (the RTDE registers and one state package),
//! `runtime` (the plant's own tokio runtime, safe to block on from a caller's runtime),
//! `hold` (the hold thread), `stats` (loop timing); the loop itself is here.

mod config;
mod error;
mod hold;
mod recipe;
mod runtime;
mod setup;
mod stats;

pub use config::{
    CountsSource, MAX_PAYLOAD_COG_M, MAX_PAYLOAD_KG, Payload, RobotConfig, SensorConfig,
    ft_stall_limit_s,
};
pub use error::ConnectError;
pub use stats::{LatencyHistogram, LoopStats};

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use peghole_spatial::{Twist, Wrench, ur_pose_to_isometry};
use peghole_task::{Observation, Plant, PlantError};
use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
use peghole_ur_io::rtde::{ControllerVersion, Recipe};
use peghole_ur_io::script::{self, ControlMode, PayloadCommand};
use peghole_ur_io::sensor::{RtdeFtSensor, SensorError, SensorInfo, StreamCounts, WristSensor};
use peghole_ur_io::{BlockingRtdeReader, BlockingRtdeWriter, ClientError, ScriptClient};

use crate::host_stall::{SchedulingMonitor, StallCause, classify_stall};
use hold::HoldThread;
use recipe::{RobotState, inputs};
use runtime::IoRuntime;

/// The wrist sensor: one that rides in the RTDE packages, or one with a stream of its own.
enum Sensor {
    Rtde(RtdeFtSensor),
    Stream(Box<dyn WristSensor>),
}

impl Sensor {
    fn get(&mut self) -> &mut dyn WristSensor {
        match self {
            Sensor::Rtde(s) => s,
            Sensor::Stream(s) => s.as_mut(),
        }
    }

    fn get_ref(&self) -> &dyn WristSensor {
        match self {
            Sensor::Rtde(s) => s,
            Sensor::Stream(s) => s.as_ref(),
        }
    }
}

/// A UR arm and its wrist F/T sensor over the wire.
///
/// `connect`, [`Plant::stop`] and drop block on the plant's own runtime; they may be called
/// from inside a caller's tokio runtime (current-thread or multi-thread) too: there the work
/// runs on a helper thread (see `runtime`).
pub struct RobotPlant {
    config: RobotConfig,
    /// Held for its drop, which ends the thread. Fields drop in order: the hold thread ends
    /// before the runtime and the sockets go.
    _hold: HoldThread,
    rt: IoRuntime,
    rtde: BlockingRtdeReader,
    writer: Arc<Mutex<BlockingRtdeWriter>>,
    output_recipe: Recipe,
    input_recipe: Recipe,
    sensor: Sensor,
    sensor_info: SensorInfo,
    ft_stall_s: f64,
    sched: SchedulingMonitor,
    script: ScriptClient,
    period_s: f64,
    counter: i32,
    last_arrival: Option<Instant>,
    /// The arrival of the newest package no command has answered yet.
    unanswered: Option<Instant>,
    last_timestamp_s: Option<f64>,
    last_command_ns: Arc<AtomicU64>,
    epoch: Instant,
    stopped: Arc<AtomicBool>,
    version: ControllerVersion,
    payload_sent: Option<PayloadCommand>,
    stats: LoopStats,
    /// `(robot_mode, safety_mode)` of the previous state package: a change is a `tracing`
    /// event (two integer compares a cycle; the event itself only on a change).
    modes: Option<(i32, i32)>,
}

impl std::fmt::Debug for RobotPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotPlant")
            .field("robot", &self.config.robot_host)
            .field("sensor", &self.sensor_info)
            .field("version", &self.version)
            .field("period_s", &self.period_s)
            .finish_non_exhaustive()
    }
}

impl RobotPlant {
    /// Connects to the dashboard, the sensor of `config.sensor` and RTDE, uploads the control
    /// program and waits until it runs. Refuses a robot that is not in remote control (if
    /// required) ([`ConnectError::NotInRemoteControl`]), not in normal safety mode
    /// ([`ConnectError::SafetyModeForbidsMotion`]), or not running (robot mode,
    /// [`ConnectError::RobotNotRunning`]); refuses `--ft ur` on a controller whose RTDE has no
    /// `ft_raw_wrench` ([`ConnectError::SensorUnavailable`]).
    pub fn connect(config: RobotConfig) -> Result<RobotPlant, ConnectError> {
        Self::connect_inner(config, None)
    }

    /// As [`connect`](Self::connect), with a sensor of the caller's own (any brand: see
    /// [`WristSensor`]); `config.sensor` is not used. The sensor must already be streaming:
    /// its first [`WristSensor::latest`] must give a reading.
    pub fn connect_with_sensor(
        config: RobotConfig,
        sensor: Box<dyn WristSensor>,
    ) -> Result<RobotPlant, ConnectError> {
        Self::connect_inner(config, Some(sensor))
    }

    fn connect_inner(
        config: RobotConfig,
        custom: Option<Box<dyn WristSensor>>,
    ) -> Result<RobotPlant, ConnectError> {
        config.validate()?;
        let Some(p) = config.rt_priority else {
            return Self::connect_as_is(config, custom);
        };
        let previous = crate::set_current_thread_fifo(p)
            .map_err(|source| ConnectError::Realtime { source })?;
        let r = Self::connect_as_is(config, custom);
        if r.is_err() {
            // A failed connect leaves the caller's thread as it found it.
            let _ = previous.restore();
        }
        r
    }

    /// `connect` after validation and the scheduling policy.
    fn connect_as_is(
        config: RobotConfig,
        custom: Option<Box<dyn WristSensor>>,
    ) -> Result<RobotPlant, ConnectError> {
        let spawn = |what| move |source| ConnectError::Spawn { what, source };
        let rt = IoRuntime::new().map_err(spawn("tokio runtime"))?;
        let setup::Setup {
            reader,
            writer,
            output,
            input,
            version,
            sensor,
            script,
            frequency_hz,
            payload_sent,
        } = rt
            .block_on(setup::run(config.clone(), custom))
            .map_err(spawn("setup thread"))??;
        let sensor_info = sensor.get_ref().info();
        let ft_stall_s = config
            .ft_stall_s
            .unwrap_or_else(|| ft_stall_limit_s(sensor_info.nominal_rate_hz));
        tracing::info!(
            sensor = sensor_info.kind,
            peer = %sensor_info.peer,
            rate_hz = sensor_info.nominal_rate_hz,
            stall_limit_ms = ft_stall_s * 1e3,
            frame = sensor_info.frame,
            "wrist sensor"
        );
        let period_s = 1.0 / frequency_hz;
        let period = Duration::from_secs_f64(period_s);
        let writer = Arc::new(Mutex::new(writer));
        let epoch = Instant::now();
        let last_command_ns = Arc::new(AtomicU64::new(0));
        let hold = HoldThread::spawn(
            writer.clone(),
            last_command_ns.clone(),
            epoch,
            period * config.hold_after_cycles.max(1),
            period,
            inputs(
                &input,
                ControlMode::Stop,
                0,
                [0.0; 6],
                config.stop_accel_m_per_s2,
            ),
        )
        .map_err(spawn("hold thread"))?;
        // The scheduling probe: one wake-up per control period.
        let sched = SchedulingMonitor::start(period).map_err(spawn("scheduling probe thread"))?;
        last_command_ns.store(
            (Instant::now() - epoch).as_nanos() as u64,
            Ordering::Relaxed,
        );
        Ok(RobotPlant {
            config,
            _hold: hold,
            rt,
            rtde: reader,
            writer,
            output_recipe: output,
            input_recipe: input,
            sensor,
            sensor_info,
            ft_stall_s,
            sched,
            script,
            period_s,
            counter: 0,
            last_arrival: None,
            unanswered: None,
            last_timestamp_s: None,
            last_command_ns,
            epoch,
            stopped: Arc::new(AtomicBool::new(false)),
            version,
            payload_sent,
            stats: LoopStats::default(),
            modes: None,
        })
    }

    /// The controller version.
    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// The payload function sent at connect ([`RobotConfig::payload`]), or by the last
    /// [`set_payload`](Self::set_payload); `None` if none was.
    pub fn payload_command(&self) -> Option<PayloadCommand> {
        self.payload_sent
    }

    /// Tells the controller a new payload (after a calibration's fit), as a secondary
    /// program beside the running control program, with the function the controller's
    /// version has. Call it with the arm at rest.
    pub fn set_payload(&mut self, payload: Payload) -> Result<PayloadCommand, ConnectError> {
        let payload = Payload::new(payload.mass_kg, payload.cog_in_flange_m)?;
        let command = PayloadCommand::for_version(self.version.major, self.version.minor);
        let text = script::payload_program(command, payload.mass_kg, &payload.cog_in_flange_m);
        let script = &mut self.script;
        match self.rt.block_on(script.send(&text)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(error::client("payload script")(e)),
            Err(source) => {
                return Err(ConnectError::Spawn {
                    what: "payload script",
                    source,
                });
            }
        }
        tracing::info!(
            function = command.name(),
            mass_kg = payload.mass_kg,
            cog_in_flange_m = ?payload.cog_in_flange_m,
            "payload set on the controller"
        );
        self.payload_sent = Some(command);
        Ok(command)
    }

    /// Loop-timing figures so far.
    pub fn loop_stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The sensor's loss and corruption counts so far.
    pub fn sensor_counts(&self) -> StreamCounts {
        self.sensor.get_ref().counts()
    }

    /// The sensor: kind, peer, frame, nominal rate.
    pub fn sensor_info(&self) -> &SensorInfo {
        &self.sensor_info
    }

    /// The F/T stall limit in force, s (`RobotConfig::ft_stall_s`, or derived from the
    /// sensor's rate by [`ft_stall_limit_s`]).
    pub fn ft_stall_limit_s(&self) -> f64 {
        self.ft_stall_s
    }

    /// How late the plant's scheduling probe woke, per wake-up: this process's own
    /// scheduling latency on this host.
    pub fn scheduling_lateness(&self) -> LatencyHistogram {
        self.sched.lateness()
    }

    /// A tripped stall of `stream`, silent over `[from, to]` against `limit`: a host stall if
    /// this process's own unscheduled time explains it (see `host_stall`), else the stream's.
    fn stall(
        &self,
        stream: &'static str,
        from: Instant,
        to: Instant,
        limit: Duration,
        own_overshoot: Duration,
    ) -> PlantError {
        let stalled = to.saturating_duration_since(from);
        let unscheduled = self.sched.unscheduled_within(from, to).max(own_overshoot);
        match classify_stall(stalled, limit, unscheduled) {
            StallCause::Host { unscheduled } => PlantError::HostStalled {
                stream,
                unscheduled_ms: unscheduled.as_secs_f64() * 1e3,
                stalled_ms: stalled.as_secs_f64() * 1e3,
                limit_ms: limit.as_secs_f64() * 1e3,
            },
            StallCause::Device => PlantError::Stalled {
                stream,
                stalled_ms: stalled.as_secs_f64() * 1e3,
                limit_ms: limit.as_secs_f64() * 1e3,
            },
        }
    }

    fn send(&mut self, mode: ControlMode, xd: [f64; 6], a: f64) -> Result<(), PlantError> {
        self.counter = self.counter.wrapping_add(1);
        let data = inputs(&self.input_recipe, mode, self.counter, xd, a);
        let r = self
            .writer
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .send_data(&data);
        let now = Instant::now();
        self.last_command_ns
            .store((now - self.epoch).as_nanos() as u64, Ordering::Relaxed);
        if let Some(arrival) = self.unanswered.take() {
            // Only the first command after a package answers it (stop() may follow).
            let latency = now - arrival;
            self.stats.latency.record(latency);
            if latency.as_secs_f64() > self.period_s {
                self.stats.late_commands += 1;
            }
        }
        r.map_err(|e| PlantError::Disconnected {
            peer: self.config.robot_host.clone(),
            source: Box::new(e),
        })
    }

    /// The next state package (text messages are logged and skipped).
    fn next_state(&mut self, timeout: Duration) -> Result<RobotState, ClientError> {
        loop {
            let (reply, arrival) = self.rtde.recv(timeout)?;
            match reply {
                peghole_ur_io::rtde::Reply::Data(d) => {
                    return RobotState::decode(
                        &self.output_recipe,
                        &d.payload,
                        arrival,
                        &self.config.robot_host,
                    );
                }
                peghole_ur_io::rtde::Reply::Text(t) => {
                    tracing::info!(peer = %self.config.robot_host, message = %t.message, "RTDE text message");
                }
                other => {
                    return Err(ClientError::Protocol {
                        peer: self.config.robot_host.clone(),
                        detail: format!("unexpected RTDE package while streaming: {other:?}"),
                    });
                }
            }
        }
    }

    /// Reports a change of the robot or safety mode (and the modes of the first package) as a
    /// `tracing` event: a warning when the safety mode leaves normal (a protective or emergency
    /// stop, a violation: the loop then faults on this very package), information otherwise.
    fn note_mode_change(&mut self, state: &RobotState) {
        let now = (state.robot_mode, state.safety_mode);
        let before = self.modes.replace(now);
        if before == Some(now) {
            return;
        }
        let robot = |code: i32| RobotMode::from_code(code).map_or("unknown", |m| m.name());
        let safety = |code: i32| SafetyMode::from_code(code).map_or("unknown", |m| m.name());
        let peer = &self.config.robot_host;
        let Some(before) = before else {
            tracing::info!(
                %peer,
                robot_mode = %robot(now.0),
                safety_mode = %safety(now.1),
                "robot state at the start of the loop"
            );
            return;
        };
        if before.1 != now.1 {
            if now.1 == SafetyMode::Normal.code() {
                tracing::info!(%peer, from = %safety(before.1), to = %safety(now.1), code = now.1, "safety mode changed");
            } else {
                tracing::warn!(%peer, from = %safety(before.1), to = %safety(now.1), code = now.1, "safety mode changed");
            }
        }
        if before.0 != now.0 {
            tracing::info!(%peer, from = %robot(before.0), to = %robot(now.0), code = now.0, "robot mode changed");
        }
    }

    fn disconnected(&self, e: ClientError) -> PlantError {
        PlantError::Disconnected {
            peer: self.config.robot_host.clone(),
            source: Box::new(e),
        }
    }
}

impl Plant for RobotPlant {
    fn period_s(&self) -> f64 {
        self.period_s
    }

    fn observe(&mut self) -> Result<Observation, PlantError> {
        let limit =
            Duration::from_secs_f64(self.period_s * f64::from(self.config.rtde_stall_cycles));
        let waited_from = self.last_arrival.unwrap_or_else(Instant::now);
        let remaining = limit.saturating_sub(waited_from.elapsed());
        let asked_at = Instant::now();
        let mut state = match self.next_state(remaining) {
            Ok(s) => s,
            Err(ClientError::Timeout { .. }) => {
                // How much later than asked the read gave up: time this thread was not run.
                let now = Instant::now();
                let overshoot = (now - asked_at).saturating_sub(remaining);
                return Err(self.stall("rtde", waited_from, now, limit, overshoot));
            }
            Err(e) => return Err(self.disconnected(e)),
        };
        // Newest sample wins: a late observe() must not act on stale state.
        while self.rtde.has_buffered_frame() {
            match self.next_state(Duration::ZERO) {
                Ok(s) => {
                    self.stats.skipped_packages += 1;
                    state = s;
                }
                Err(e) => return Err(self.disconnected(e)),
            }
        }
        if let Some(t0) = self.last_timestamp_s {
            let gap = ((state.timestamp_s - t0) / self.period_s).round() as i64;
            if gap > 1 {
                self.stats.stream_gaps += (gap - 1) as u64;
            }
        }
        self.stats.cycles += 1;
        self.last_timestamp_s = Some(state.timestamp_s);
        self.last_arrival = Some(state.arrival);
        self.unanswered = Some(state.arrival);

        self.note_mode_change(&state);
        if state.safety_mode != SafetyMode::Normal.code() {
            let name = SafetyMode::from_code(state.safety_mode).map_or("unknown", |m| m.name());
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!("safety mode {name} ({})", state.safety_mode),
                cause: None,
            });
        }
        if state.robot_mode != RobotMode::Running.code() {
            let name = RobotMode::from_code(state.robot_mode).map_or("unknown", |m| m.name());
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!("robot mode {name}"),
                cause: None,
            });
        }
        if !self.stopped.load(Ordering::Relaxed)
            && state.runtime_state != peghole_ur_io::rtde::runtime_state::PLAYING
        {
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: format!(
                    "control program no longer running (runtime_state {}; watchdog or stop)",
                    state.runtime_state
                ),
                cause: None,
            });
        }
        if let (Sensor::Rtde(sensor), Some(w)) = (&mut self.sensor, state.ft_raw_wrench) {
            sensor.push(w, state.arrival);
        }
        let kind = self.sensor_info.kind;
        let reading = match self.sensor.get().latest() {
            Ok(r) => r,
            Err(e @ SensorError::NoReading { .. }) => {
                return Err(PlantError::Fault {
                    source_name: kind,
                    detail: e.to_string(),
                    cause: None,
                });
            }
            // A client failure's detail is its cause (printed by the error chain); a fault the
            // device reported itself is the detail, with no cause behind it.
            Err(SensorError::Client { source, .. }) => {
                return Err(PlantError::Fault {
                    source_name: kind,
                    detail: "reading failed".to_owned(),
                    cause: Some(Box::new(source)),
                });
            }
            Err(e) => {
                return Err(PlantError::Fault {
                    source_name: kind,
                    detail: e.to_string(),
                    cause: None,
                });
            }
        };
        let age = state.arrival.saturating_duration_since(reading.received);
        let limit = Duration::from_secs_f64(self.ft_stall_s);
        if age > limit {
            return Err(self.stall(kind, reading.received, state.arrival, limit, Duration::ZERO));
        }
        Ok(Observation {
            time_s: state.timestamp_s,
            base_from_flange: ur_pose_to_isometry(&state.tcp_pose),
            wrench_raw_in_sensor: Wrench::from_array(reading.wrench_in_sensor),
            wrench_age_s: age.as_secs_f64(),
        })
    }

    fn command(&mut self, twist_cmd_in_base: &Twist) -> Result<(), PlantError> {
        if self.stopped.load(Ordering::Relaxed) {
            return self.send(ControlMode::Stop, [0.0; 6], self.config.stop_accel_m_per_s2);
        }
        if !twist_cmd_in_base.is_finite() {
            let _ = self.stop();
            return Err(PlantError::Fault {
                source_name: "robot",
                detail: "non-finite twist command refused".into(),
                cause: None,
            });
        }
        self.send(
            ControlMode::Speedl,
            twist_cmd_in_base.to_array(),
            self.config.accel_m_per_s2,
        )
    }

    fn stop(&mut self) -> Result<(), PlantError> {
        self.stopped.store(true, Ordering::Relaxed);
        let a = self.config.stop_accel_m_per_s2;
        let via_rtde = self.send(ControlMode::Stop, [0.0; 6], a);
        // Also a one-line stopl on the script port: it works when RTDE is the broken link,
        // and replaces (ends) the control program.
        let line = script::stopl_line(a);
        let script = &mut self.script;
        let via_script_ok = matches!(self.rt.block_on(script.send(&line)), Ok(Ok(())));
        match via_rtde {
            Err(e) if !via_script_ok => Err(e),
            _ => Ok(()),
        }
    }
}

impl Drop for RobotPlant {
    fn drop(&mut self) {
        if !self.stopped.load(Ordering::Relaxed) {
            let _ = self.stop();
        }
        // Then the fields: the hold thread is joined, the runtime shut down (see `runtime`).
    }
}
