//! The connect-time setup, in order, each step refusing what would make the next one unsafe:
//!
//! 1. the dashboard: remote control (if required), normal safety mode, robot mode running;
//! 2. the sensor's own stream, if it has one (an ATI box: counts per unit, then RDT; a
//!    Robotiq URCap stream; or the caller's sensor); the e-Series sensor rides in RTDE;
//! 3. RTDE v2: the controller version, the output recipe at the controller's rate (with
//!    `ft_raw_wrench` for the e-Series sensor), the input recipe, a first stop package, start;
//! 4. the payload, if configured, as a secondary program with the function the controller's
//!    version has (`set_target_payload` from 5.10, `set_payload` before), so that it is set
//!    before the control program starts and anything moves;
//! 5. the control program upload, then RTDE state packages (each answered with stop, which
//!    feeds the program's watchdog) until its `runtime_state` is playing, and the sensor's
//!    first reading.
//!
//! All of it is async on the plant's runtime; the result hands RTDE over as blocking halves.

use std::time::{Duration, Instant};

use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
use peghole_ur_io::rtde::{ControllerVersion, Recipe, RecipeError, runtime_state};
use peghole_ur_io::script::{self, ControlMode, PayloadCommand};
use peghole_ur_io::sensor::{RtdeFtSensor, WristSensor};
use peghole_ur_io::{
    BlockingRtdeReader, BlockingRtdeWriter, ClientError, DashboardClient, NetFtClient, NetFtSensor,
    RobotiqSensor, RtdeClient, ScriptClient,
};

use super::Sensor;
use super::config::{CountsSource, RobotConfig, SensorConfig};
use super::error::{ConnectError, client};
use super::recipe::{FT_RAW_WRENCH, OUTPUTS, RobotState, input_names, inputs};

/// What setup hands to the plant.
pub(super) struct Setup {
    /// RTDE's read half, blocking, for the control thread.
    pub(super) reader: BlockingRtdeReader,
    /// RTDE's write half, blocking, shared by the control and hold threads.
    pub(super) writer: BlockingRtdeWriter,
    /// The output recipe the state packages follow.
    pub(super) output: Recipe,
    /// The input recipe of the program's registers.
    pub(super) input: Recipe,
    /// The controller's version.
    pub(super) version: ControllerVersion,
    /// The wrist sensor, with a first reading.
    pub(super) sensor: Sensor,
    /// The script port, for the `stopl` that works when RTDE is the broken link.
    pub(super) script: ScriptClient,
    /// The RTDE output rate, Hz: the control loop's rate.
    pub(super) frequency_hz: f64,
    /// The payload command sent (step 4), if any.
    pub(super) payload_sent: Option<PayloadCommand>,
}

/// Runs the setup steps against the robot of `c`, with the caller's sensor if `custom`.
pub(super) async fn run(
    c: RobotConfig,
    custom: Option<Box<dyn WristSensor>>,
) -> Result<Setup, ConnectError> {
    let t = c.connect_timeout;
    check_dashboard(&c, t).await?;
    let stream_sensor = start_stream_sensor(&c, custom, t).await?;
    let (mut rtde, rtde_setup) = negotiate_rtde(&c, stream_sensor.is_none(), t).await?;
    let sensor = match stream_sensor {
        Some(s) => Sensor::Stream(s),
        None => Sensor::Rtde(RtdeFtSensor::new(
            format!("{}:{}", c.robot_host, c.rtde_port),
            rtde_setup.frequency_hz,
        )),
    };
    let (script, mut sensor, payload_sent) =
        upload_program(&c, &mut rtde, &rtde_setup, sensor, t).await?;
    let (reader, writer) = rtde.into_blocking().map_err(client("RTDE"))?;
    // The first reading, or why there is none (a NaN ft_raw_wrench, a dead stream).
    if let Err(e) = sensor.get().latest() {
        return Err(ConnectError::SensorUnavailable {
            sensor: e.sensor(),
            reason: "first reading".into(),
            cause: Some(e),
        });
    }
    let RtdeSetup {
        version,
        frequency_hz,
        output,
        input,
    } = rtde_setup;
    Ok(Setup {
        reader,
        writer,
        output,
        input,
        version,
        sensor,
        script,
        frequency_hz,
        payload_sent,
    })
}

/// Step 1: is the arm ready for a network program?
async fn check_dashboard(c: &RobotConfig, t: Duration) -> Result<(), ConnectError> {
    let mut dash = DashboardClient::connect(&c.robot_host, c.dashboard_port, t)
        .await
        .map_err(client("dashboard"))?;
    if c.require_remote_control
        && !dash
            .is_in_remote_control()
            .await
            .map_err(client("dashboard"))?
    {
        return Err(ConnectError::NotInRemoteControl {
            robot_host: c.robot_host.clone(),
        });
    }
    let safety = dash
        .safety_mode()
        .await
        .map_err(client("dashboard safetymode"))?;
    if safety != SafetyMode::Normal {
        return Err(ConnectError::SafetyModeForbidsMotion {
            robot_host: c.robot_host.clone(),
            mode: safety,
        });
    }
    let mode = dash
        .robot_mode()
        .await
        .map_err(client("dashboard robotmode"))?;
    if mode != RobotMode::Running {
        return Err(ConnectError::RobotNotRunning {
            robot_host: c.robot_host.clone(),
            mode,
        });
    }
    Ok(())
}

/// Step 2: the sensor's own stream, if it has one; `None` for the e-Series sensor, which
/// rides in RTDE.
async fn start_stream_sensor(
    c: &RobotConfig,
    custom: Option<Box<dyn WristSensor>>,
    t: Duration,
) -> Result<Option<Box<dyn WristSensor>>, ConnectError> {
    Ok(match (custom, &c.sensor) {
        (Some(sensor), _) => Some(sensor),
        (
            None,
            SensorConfig::NetFt {
                host,
                rdt_port,
                counts,
                rate_hz,
            },
        ) => {
            let counts = match counts {
                CountsSource::Http { port } => peghole_ur_io::fetch_counts_http(host, *port, t)
                    .await
                    .map_err(client("Net F/T configuration"))?,
                CountsSource::Tcp { port } => peghole_ur_io::fetch_counts_tcp(host, *port, t)
                    .await
                    .map_err(client("Net F/T READCALINFO"))?,
                CountsSource::Fixed(cpu) => cpu.clone(),
            };
            let ft = NetFtClient::connect(host, *rdt_port, counts)
                .await
                .map_err(client("Net F/T"))?;
            Some(Box::new(
                NetFtSensor::start(ft, *rate_hz, t)
                    .await
                    .map_err(client("Net F/T first record"))?,
            ))
        }
        (
            None,
            SensorConfig::Robotiq {
                host,
                stream_port,
                command_port,
            },
        ) => Some(Box::new(
            RobotiqSensor::start(host, *stream_port, *command_port, t)
                .await
                .map_err(client("Robotiq FT 300 stream"))?,
        )),
        (None, SensorConfig::UrBuiltIn) => None,
    })
}

/// What RTDE negotiation settled.
struct RtdeSetup {
    version: ControllerVersion,
    frequency_hz: f64,
    output: Recipe,
    input: Recipe,
}

/// Step 3: RTDE v2, the recipes (with `ft_raw_wrench` if `rtde_sensor`), a first stop
/// package, and the start of the stream.
async fn negotiate_rtde(
    c: &RobotConfig,
    rtde_sensor: bool,
    t: Duration,
) -> Result<(RtdeClient, RtdeSetup), ConnectError> {
    let mut rtde = RtdeClient::connect(&c.robot_host, c.rtde_port, t)
        .await
        .map_err(client("RTDE"))?;
    rtde.negotiate_v2().await.map_err(client("RTDE"))?;
    let version = rtde.controller_version().await.map_err(client("RTDE"))?;
    let frequency_hz = c
        .rtde_frequency_hz
        .unwrap_or(version.max_output_hz())
        .min(version.max_output_hz());
    let mut outputs: Vec<&str> = OUTPUTS.to_vec();
    if rtde_sensor {
        outputs.push(FT_RAW_WRENCH);
    }
    let output = match rtde.setup_outputs(frequency_hz, &outputs).await {
        Ok(r) => r,
        Err(ClientError::Recipe {
            source: RecipeError::NotFound { variable },
            ..
        }) if rtde_sensor && variable == FT_RAW_WRENCH => {
            return Err(ConnectError::SensorUnavailable {
                sensor: RtdeFtSensor::KIND,
                reason: format!(
                    "--ft ur needs RTDE output ft_raw_wrench (PolyScope 5.9 or later), and the \
                     controller at {} (version {}.{}.{}) answered NOT_FOUND for it; \
                     actual_TCP_force is no substitute: the controller has already subtracted \
                     its payload model from it, so it is not the raw reading the calibration \
                     fits. Update the controller, or use --ft HOST (ATI) or --ft robotiq",
                    c.robot_host, version.major, version.minor, version.bugfix
                ),
                cause: None,
            });
        }
        Err(e) => return Err(client("RTDE outputs")(e)),
    };
    let names = input_names();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let input = rtde
        .setup_inputs(&refs)
        .await
        .map_err(client("RTDE inputs"))?;
    rtde.send_data(stop_package(&input, c))
        .await
        .map_err(client("RTDE"))?;
    rtde.start().await.map_err(client("RTDE start"))?;
    Ok((
        rtde,
        RtdeSetup {
            version,
            frequency_hz,
            output,
            input,
        },
    ))
}

/// Steps 4 and 5: set the payload (if configured), upload the control program and wait until
/// it runs, feeding its watchdog; the e-Series sensor is fed from the packages read meanwhile.
async fn upload_program(
    c: &RobotConfig,
    rtde: &mut RtdeClient,
    recipes: &RtdeSetup,
    mut sensor: Sensor,
    t: Duration,
) -> Result<(ScriptClient, Sensor, Option<PayloadCommand>), ConnectError> {
    let mut script = ScriptClient::connect(&c.robot_host, c.script_port, t)
        .await
        .map_err(client("script port"))?;
    let payload_sent = match c.payload {
        Some(p) => {
            let v = recipes.version;
            let command = PayloadCommand::for_version(v.major, v.minor);
            script
                .send(&script::payload_program(
                    command,
                    p.mass_kg,
                    &p.cog_in_flange_m,
                ))
                .await
                .map_err(client("payload script"))?;
            tracing::info!(
                function = command.name(),
                mass_kg = p.mass_kg,
                cog_in_flange_m = ?p.cog_in_flange_m,
                "payload set on the controller"
            );
            Some(command)
        }
        None => None,
    };
    script
        .send(&script::control_program(&c.program))
        .await
        .map_err(client("script upload"))?;
    let deadline = tokio::time::Instant::now() + t;
    loop {
        let d = rtde.recv_data().await.map_err(client("RTDE stream"))?;
        let s = RobotState::decode(&recipes.output, &d.payload, Instant::now(), &c.robot_host)
            .map_err(client("RTDE state"))?;
        if let (Sensor::Rtde(sensor), Some(w)) = (&mut sensor, s.ft_raw_wrench) {
            sensor.push(w, s.arrival);
        }
        if s.runtime_state == runtime_state::PLAYING {
            return Ok((script, sensor, payload_sent));
        }
        if tokio::time::Instant::now() > deadline {
            return Err(ConnectError::ProgramNotRunning {
                waited_s: t.as_secs_f64(),
                runtime_state: s.runtime_state,
            });
        }
        rtde.send_data(stop_package(&recipes.input, c))
            .await
            .map_err(client("RTDE"))?;
    }
}

/// The stop package setup sends: mode stop, zero twist, the configured deceleration.
fn stop_package(input: &Recipe, c: &RobotConfig) -> peghole_ur_io::rtde::DataPackage {
    inputs(input, ControlMode::Stop, 0, [0.0; 6], c.stop_accel_m_per_s2)
}
