//! `RobotPlant` against the in-process emulator: the [`Plant`] seam over the wire, and every
//! fault path (F/T stall, RTDE stall, saturation, protective stop, dropped connection).

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use peghole_emulator::{Emulator, EmulatorConfig, FaultPlan, KinematicArm, Ports, SensorKind};
use peghole_robot::{CountsSource, Payload, PayloadCommand, RobotConfig, RobotPlant, SensorConfig};
use peghole_robot::{Plant, PlantError};
use peghole_spatial::Twist;

/// Standard gravity (the kinematic arm's 1 kg tool weighs this many newtons).
const G: f64 = 9.806_65;

fn start(faults: FaultPlan) -> Emulator {
    start_with(EmulatorConfig {
        faults,
        ..EmulatorConfig::default()
    })
}

fn start_with(config: EmulatorConfig) -> Emulator {
    let config = EmulatorConfig {
        ports: Ports::ephemeral(),
        ..config
    };
    Emulator::start(
        config,
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
    )
    .expect("emulator starts")
}

fn config_for(e: &Emulator) -> RobotConfig {
    let a = e.addresses();
    let host = a.rtde.ip().to_string();
    let sensor = SensorConfig::NetFt {
        host: host.clone(),
        rdt_port: a.netft_rdt.port(),
        counts: CountsSource::Tcp {
            port: a.netft_tcp.port(),
        },
        rate_hz: 500.0,
    };
    let mut c = RobotConfig::new(host, sensor);
    c.rtde_port = a.rtde.port();
    c.script_port = a.secondary.port();
    c.dashboard_port = a.dashboard.port();
    // Generous stall limits: the test machine is a shared VM whose CPUs stop for up to
    // ~250 ms (benches/loop_timing.rs's probes), and a 10 ms limit would trip on that. The
    // fault tests stall for ever, so the limit only sets how fast they notice. The hold
    // thread stays quick: its test waits 400 ms for it.
    c.rtde_stall_cycles = 250;
    c.ft_stall_s = Some(0.5);
    c.hold_after_cycles = 50;
    c.program.watchdog_min_hz = 2.0;
    c
}

/// The error and its causes, joined as anyhow's `{:#}` joins them: the messages leave their
/// causes to the chain.
fn chain(e: &dyn std::error::Error) -> String {
    let mut message = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        message.push_str(": ");
        message.push_str(&c.to_string());
        cause = c.source();
    }
    message
}

/// Polls `condition` until it holds, failing after `limit` with `what` (a loaded machine
/// stalls for hundreds of ms, so no fixed sleep decides a test).
fn poll_until(limit: Duration, what: &str, mut condition: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !condition() {
        assert!(Instant::now() < deadline, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs `cycles` control cycles commanding `twist`; returns the first error.
fn run(
    plant: &mut RobotPlant,
    cycles: usize,
    twist: &Twist,
) -> Result<Vec<peghole_robot::Observation>, PlantError> {
    let mut out = Vec::new();
    for _ in 0..cycles {
        out.push(plant.observe()?);
        plant.command(twist)?;
    }
    Ok(out)
}

#[test]
fn robot_plant_moves_the_arm_and_reads_the_sensor() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    assert_eq!(plant.period_s(), 0.002);
    assert_eq!(plant.controller_version().major, 5);
    let vz = 0.01;
    let obs = run(
        &mut plant,
        250,
        &Twist::new(Vector3::new(0.0, 0.0, vz), Vector3::zeros()),
    )
    .expect("healthy run");
    let first = obs.first().expect("cycles ran");
    let last = obs.last().expect("cycles ran");
    let dz = last.base_from_flange.translation.z - first.base_from_flange.translation.z;
    let dt = last.time_s - first.time_s;
    // Ramp at a = 1 m/s² costs vz²/(2a) = 50 µm of distance against constant speed; a command
    // takes effect one or two cycles late (0.02 mm at 10 mm/s). Bound: vz·dt minus those.
    let expected = vz * dt - vz * vz / 2.0;
    assert!(
        (dz - expected).abs() < vz * 0.006,
        "moved {dz} m in {dt} s, expected ≈ {expected}"
    );
    assert!(
        (last.wrench_raw_in_sensor.force.z - G).abs() < 1e-6,
        "{:?}",
        last.wrench_raw_in_sensor
    );
    // Timestamps advance one cycle per observation, apart from cycles this loaded machine
    // missed (counted, not hidden).
    let stats = plant.loop_stats();
    assert_eq!(stats.cycles, 250);
    assert_eq!(stats.latency.count(), 250, "one answer per package");
    let (p50, max) = (stats.latency.quantile_us(0.5), stats.latency.max_us());
    assert!(
        0.0 < p50 && p50 <= max && max.is_finite(),
        "p50 {p50} µs, max {max} µs"
    );
    plant.stop().expect("stop");
    poll_until(Duration::from_secs(5), "the arm stops", || {
        e.snapshot().arm.twist_flange_in_base == [0.0; 6]
    });
}

fn run_until_error(plant: &mut RobotPlant) -> PlantError {
    for _ in 0..5000 {
        if let Err(e) = plant.observe().and_then(|_| plant.command(&Twist::zero())) {
            return e;
        }
    }
    panic!("no fault within 5000 cycles");
}

#[test]
fn netft_stall_is_detected() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    run(&mut plant, 20, &Twist::zero()).expect("healthy");
    e.faults().ft_stalled.store(true, Ordering::SeqCst);
    let err = run_until_error(&mut plant);
    assert!(
        matches!(
            err,
            PlantError::Stalled {
                stream: "netft",
                ..
            }
        ),
        "{err}"
    );
    plant.stop().expect("stop over RTDE");
}

#[test]
fn rtde_stall_is_detected() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    run(&mut plant, 20, &Twist::zero()).expect("healthy");
    e.faults().rtde_stalled.store(true, Ordering::SeqCst);
    let err = run_until_error(&mut plant);
    match err {
        PlantError::Stalled {
            stream: "rtde",
            stalled_ms,
            limit_ms,
        } => {
            assert!(stalled_ms >= limit_ms, "{stalled_ms} < {limit_ms}");
        }
        other => panic!("expected an RTDE stall, got {other}"),
    }
    plant.stop().expect("stop");
}

#[test]
fn saturation_bit_is_a_fault() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    run(&mut plant, 20, &Twist::zero()).expect("healthy");
    e.faults().ft_saturated.store(true, Ordering::SeqCst);
    let err = run_until_error(&mut plant);
    // The status bits are the client's report, so they come in the error chain, once.
    let message = chain(&err);
    assert!(
        matches!(
            &err,
            PlantError::Fault {
                source_name: "netft",
                ..
            }
        ) && message.contains("saturation"),
        "{message}"
    );
    assert_eq!(message.matches("saturation").count(), 1, "{message}");
}

#[test]
fn scheduled_protective_stop_is_a_robot_fault() {
    let e = start(FaultPlan {
        protective_stop_after_s: Some(0.2),
        ..FaultPlan::default()
    });
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    let err = run_until_error(&mut plant);
    assert!(
        matches!(&err, PlantError::Fault { source_name: "robot", detail, .. } if detail.contains("PROTECTIVE_STOP")),
        "{err}"
    );
    assert!(e.snapshot().run_elapsed_s.is_some_and(|t| t >= 0.2));
}

#[test]
fn dropped_rtde_connection_is_reported() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    run(&mut plant, 20, &Twist::zero()).expect("healthy");
    e.faults().close_rtde_connections();
    let err = run_until_error(&mut plant);
    assert!(matches!(err, PlantError::Disconnected { .. }), "{err}");
    // stop() still reaches the arm through the script port.
    plant.stop().expect("stopl over the script port");
}

#[test]
fn stalled_control_thread_is_held_by_the_hold_thread_then_the_watchdog() {
    let e = start(FaultPlan::default());
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects");
    run(
        &mut plant,
        50,
        &Twist::new(Vector3::new(0.02, 0.0, 0.0), Vector3::zeros()),
    )
    .expect("healthy");
    // The control thread stops calling command(): after hold_after_cycles the hold thread
    // commands stop, so the arm comes to rest although the process is alive.
    poll_until(
        Duration::from_secs(5),
        "the hold thread stops the arm",
        || e.snapshot().arm.twist_flange_in_base == [0.0; 6],
    );
    // Held well past the controller watchdog's 0.5 s (2 Hz): the program still runs, since
    // the hold thread feeds it.
    let held_since = Instant::now();
    poll_until(Duration::from_secs(10), "a second of holding", || {
        held_since.elapsed() > Duration::from_secs(1)
    });
    assert_eq!(
        e.snapshot().runtime_state,
        2,
        "the program keeps running: the hold thread feeds it"
    );
    assert_eq!(e.snapshot().arm.twist_flange_in_base, [0.0; 6]);
    // Dropping the plant ends everything with stopl.
    drop(plant);
    poll_until(Duration::from_secs(5), "the program stops", || {
        e.snapshot().runtime_state == 1
    });
}

#[test]
fn connect_refuses_a_robot_in_protective_stop() {
    let e = start(FaultPlan::default());
    e.faults().protective_stop();
    poll_until(
        Duration::from_secs(5),
        "the emulator reports the stop",
        || e.snapshot().safety_mode == 3,
    );
    let err = RobotPlant::connect(config_for(&e)).expect_err("refused");
    assert!(err.to_string().contains("PROTECTIVE_STOP"), "{err}");
}

#[cfg(target_os = "linux")]
#[test]
#[allow(unsafe_code)] // reads the thread's policy back through libc
fn a_failed_connect_with_rt_priority_leaves_the_thread_as_it_was() {
    // Nothing listens on these ports: connect fails after the priority was applied (or was
    // refused, on a machine that does not allow SCHED_FIFO: the error says which).
    let mut c = RobotConfig::new("127.0.0.1", SensorConfig::net_ft("127.0.0.1"));
    c.dashboard_port = 9;
    c.connect_timeout = Duration::from_millis(200);
    c.rt_priority = Some(10);
    let (err, policy) = std::thread::spawn(move || {
        let err = RobotPlant::connect(c).expect_err("nothing listens");
        // SAFETY: pid 0 is the calling thread.
        (err, unsafe { libc::sched_getscheduler(0) })
    })
    .join()
    .expect("thread");
    assert_ne!(policy, libc::SCHED_FIFO, "still SCHED_FIFO after: {err}");
    let msg = chain(&err);
    assert!(
        msg.contains("dashboard") || msg.contains("CAP_SYS_NICE"),
        "{msg}"
    );
}

/// A sensor of the user's own, fed by the test: the seam for any other brand.
struct TestSensor {
    shared: std::sync::Arc<std::sync::Mutex<Result<peghole_robot::FtReading, String>>>,
}

impl peghole_robot::WristSensor for TestSensor {
    fn info(&self) -> peghole_robot::SensorInfo {
        peghole_robot::SensorInfo {
            kind: "acme",
            peer: "test".into(),
            frame: "test frame",
            nominal_rate_hz: 100.0,
        }
    }

    fn latest(&mut self) -> Result<peghole_robot::FtReading, peghole_robot::SensorError> {
        self.shared
            .lock()
            .expect("test lock")
            .clone()
            .map_err(|detail| peghole_robot::SensorError::Invalid {
                sensor: "acme",
                detail,
            })
    }
}

#[test]
fn a_custom_sensor_drives_the_plant_and_its_stall_and_fault_name_it() {
    let e = start(FaultPlan::default());
    let reading = |sequence| peghole_robot::FtReading {
        wrench_in_sensor: [0.5, 0.0, 3.0, 0.0, 0.0, 0.0],
        received: Instant::now(),
        sequence,
    };
    let shared = std::sync::Arc::new(std::sync::Mutex::new(Ok(reading(1))));
    let mut c = config_for(&e);
    c.ft_stall_s = None; // derived from its 100 Hz: 50 ms
    let mut plant = RobotPlant::connect_with_sensor(
        c,
        Box::new(TestSensor {
            shared: shared.clone(),
        }),
    )
    .expect("connects");
    assert_eq!(plant.sensor_info().kind, "acme");
    assert!((plant.ft_stall_limit_s() - 0.05).abs() < 1e-12);
    // Fresh readings, kept fresh by the test, pass through unchanged.
    for k in 0..20 {
        *shared.lock().expect("lock") = Ok(reading(k + 2));
        let obs = plant.observe().expect("healthy");
        assert_eq!(obs.wrench_raw_in_sensor.force.z, 3.0);
        plant.command(&Twist::zero()).expect("command");
    }
    // No new reading: after 50 ms (plus whatever this machine adds) a stall naming "acme",
    // or a host stall if this process was held for most of it.
    let err = run_until_error(&mut plant);
    assert!(
        matches!(
            err,
            PlantError::Stalled { stream: "acme", .. }
                | PlantError::HostStalled { stream: "acme", .. }
        ),
        "{err}"
    );
    drop(plant);

    // A sensor error is a fault naming the sensor, with its detail.
    let mut plant = RobotPlant::connect_with_sensor(
        config_for(&e),
        Box::new(TestSensor {
            shared: shared.clone(),
        }),
    )
    .expect("connects");
    *shared.lock().expect("lock") = Err("strain gauge 3 open".into());
    let err = run_until_error(&mut plant);
    assert!(
        matches!(&err, PlantError::Fault { source_name: "acme", detail, .. } if detail.contains("strain gauge 3")),
        "{err}"
    );
}

#[test]
fn the_e_series_sensor_is_read_from_ft_raw_wrench_and_a_frozen_value_is_a_stall() {
    // The in-process kinematic arm's sensor has no noise: at rest its ft_raw_wrench repeats
    // bit for bit, which is exactly what a frozen sensor looks like.
    let e = start(FaultPlan::default());
    let mut c = config_for(&e);
    c.sensor = SensorConfig::UrBuiltIn;
    c.ft_stall_s = None;
    let mut plant = RobotPlant::connect(c).expect("connects");
    assert_eq!(plant.sensor_info().kind, "ur-ft");
    assert_eq!(plant.sensor_info().nominal_rate_hz, 500.0);
    assert!((plant.ft_stall_limit_s() - 0.010).abs() < 1e-12);
    let obs = plant.observe().expect("first cycle");
    // The emulated tool's weight, raw, along the sensor's z.
    assert!(
        (obs.wrench_raw_in_sensor.force.z - G).abs() < 1e-6,
        "{:?}",
        obs.wrench_raw_in_sensor
    );
    plant.command(&Twist::zero()).expect("command");
    let err = run_until_error(&mut plant);
    match err {
        PlantError::Stalled {
            stream: "ur-ft",
            stalled_ms,
            limit_ms,
        } => assert!(stalled_ms > limit_ms && limit_ms == 10.0, "{err}"),
        other => panic!("expected a ur-ft stall, got {other}"),
    }
    plant.stop().expect("stop");
}

#[test]
fn the_robotiq_stream_drives_the_plant_at_100_hz_and_its_stall_names_it() {
    let e = start_with(EmulatorConfig {
        sensor: SensorKind::Robotiq,
        ..EmulatorConfig::default()
    });
    let a = e.addresses();
    let mut c = config_for(&e);
    c.sensor = SensorConfig::Robotiq {
        host: a.rtde.ip().to_string(),
        stream_port: a.robotiq_stream.expect("the URCap's stream").port(),
        command_port: a.robotiq_command.expect("the URCap's commands").port(),
    };
    c.ft_stall_s = Some(0.5);
    let mut plant = RobotPlant::connect(c).expect("connects");
    assert_eq!(plant.sensor_info().kind, "robotiq");
    assert_eq!(plant.sensor_info().nominal_rate_hz, 100.0);
    let obs = run(&mut plant, 100, &Twist::zero()).expect("healthy");
    let last = obs.last().expect("cycles ran");
    // The tool's weight at the stream's 0.01 N resolution.
    assert!(
        (last.wrench_raw_in_sensor.force.z - G).abs() <= 0.005 + 1e-9,
        "{:?}",
        last.wrench_raw_in_sensor
    );
    // A 100 Hz reading paired with 500 Hz packages: up to a period old, plus delivery.
    assert!(obs.iter().any(|o| o.wrench_age_s > 0.0));
    e.faults().ft_stalled.store(true, Ordering::SeqCst);
    let err = run_until_error(&mut plant);
    assert!(
        matches!(
            err,
            PlantError::Stalled {
                stream: "robotiq",
                ..
            }
        ),
        "{err}"
    );
    plant.stop().expect("stop");
}

#[test]
fn the_default_stall_limit_follows_the_sensors_rate() {
    assert!((peghole_robot::ft_stall_limit_s(500.0) - 0.010).abs() < 1e-12);
    assert!((peghole_robot::ft_stall_limit_s(7000.0) - 0.010).abs() < 1e-12);
    assert!((peghole_robot::ft_stall_limit_s(100.0) - 0.050).abs() < 1e-12);
    assert!((peghole_robot::ft_stall_limit_s(50.0) - 0.100).abs() < 1e-12);
}

#[test]
fn the_e_series_sensor_is_refused_on_a_controller_without_ft_raw_wrench() {
    let e = start_with(EmulatorConfig {
        sensor: SensorKind::Ur,
        controller_version: Some(peghole_ur_io::rtde::ControllerVersion {
            major: 5,
            minor: 8,
            bugfix: 0,
            build: 0,
        }),
        ..EmulatorConfig::default()
    });
    let mut c = config_for(&e);
    c.sensor = SensorConfig::UrBuiltIn;
    let err = RobotPlant::connect(c).expect_err("refused");
    let msg = err.to_string();
    for needle in [
        "ft_raw_wrench",
        "5.8.0",
        "5.9",
        "NOT_FOUND",
        "actual_TCP_force",
    ] {
        assert!(msg.contains(needle), "{needle:?} missing: {msg}");
    }
    assert!(
        matches!(
            err,
            peghole_robot::ConnectError::SensorUnavailable {
                sensor: "ur-ft",
                cause: None,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_garbled_sensor_stream_stops_the_arm_naming_the_sensor() {
    // ur: a NaN component in ft_raw_wrench; robotiq: a tuple with an unparsable field. Each
    // package or tuple is garbled with probability 0.3, so three in a row (Robotiq's limit)
    // come within a few hundred cycles, and the first NaN ends the e-Series stream.
    for (kind, needle) in [
        (SensorKind::Ur, "ft_raw_wrench["),
        (SensorKind::Robotiq, "field"),
    ] {
        let e = start_with(EmulatorConfig {
            sensor: kind,
            faults: FaultPlan {
                ft_corrupt_probability: 0.3,
                ..FaultPlan::default()
            },
            ..EmulatorConfig::default()
        });
        let a = e.addresses();
        let mut c = config_for(&e);
        c.sensor = match kind {
            SensorKind::Ur => SensorConfig::UrBuiltIn,
            _ => SensorConfig::Robotiq {
                host: a.rtde.ip().to_string(),
                stream_port: a.robotiq_stream.expect("stream").port(),
                command_port: a.robotiq_command.expect("commands").port(),
            },
        };
        // The fault may already show at connect (the first reading) or in the loop.
        let err = match RobotPlant::connect(c) {
            Err(e) => chain(&e),
            Ok(mut plant) => chain(&run_until_error(&mut plant)),
        };
        let name = if kind == SensorKind::Ur {
            "ur-ft"
        } else {
            "robotiq"
        };
        assert!(
            err.contains(name) && err.contains(needle),
            "{kind:?}: {err}"
        );
    }
}

/// Connects, runs a few cycles, stops and drops a plant from inside a caller's tokio runtime:
/// the plant blocks on a runtime of its own, which must not panic there ("Cannot start a
/// runtime from within a runtime", or dropping a runtime in an async context).
async fn connect_run_stop_and_drop_inside_a_runtime() {
    // The emulator's own runtime may not be shut down (waiting) in async context either, so
    // it starts and stops on a thread of its own: only the plant is under test here.
    let e = std::thread::spawn(|| start(FaultPlan::default()))
        .join()
        .expect("emulator thread");
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects inside a runtime");
    run(&mut plant, 20, &Twist::zero()).expect("runs");
    plant.stop().expect("stops inside a runtime");
    drop(plant);
    // Dropped without a stop first: Drop stops it, on the same path.
    let mut plant = RobotPlant::connect(config_for(&e)).expect("connects again");
    run(&mut plant, 5, &Twist::zero()).expect("runs");
    drop(plant);
    // The caller's runtime still works afterwards.
    tokio::task::yield_now().await;
    std::thread::spawn(move || e.shutdown())
        .join()
        .expect("emulator thread");
}

#[tokio::test(flavor = "current_thread")]
async fn the_plant_connects_stops_and_drops_inside_a_current_thread_runtime() {
    connect_run_stop_and_drop_inside_a_runtime().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_plant_connects_stops_and_drops_inside_a_multi_thread_runtime() {
    connect_run_stop_and_drop_inside_a_runtime().await;
}

/// The payload of [`RobotConfig::payload`] is on the controller once `connect` returns (sent
/// before the control program, so before anything moves), with the function the emulated
/// 5.x controller has; `set_payload` changes it beside the running program, and the loop
/// still runs.
#[test]
fn the_payload_is_set_at_connect_and_can_be_changed_while_the_program_runs() {
    let e = start(FaultPlan::default());
    let mut config = config_for(&e);
    config.payload = Some(Payload::new(1.25, [0.001, -0.002, 0.06]).expect("a payload"));
    let mut plant = RobotPlant::connect(config).expect("connects");
    assert_eq!(
        plant.payload_command(),
        Some(PayloadCommand::SetTargetPayload)
    );
    poll_until(Duration::from_secs(5), "the payload is applied", || {
        let s = e.snapshot();
        s.payload_kg == 1.25 && s.payload_cog_m == [0.001, -0.002, 0.06]
    });
    let sent = plant
        .set_payload(Payload::new(2.5, [0.0, 0.0, 0.08]).expect("a payload"))
        .expect("sent");
    assert_eq!(sent, PayloadCommand::SetTargetPayload);
    poll_until(Duration::from_secs(5), "the new payload is applied", || {
        let s = e.snapshot();
        s.payload_kg == 2.5 && s.payload_cog_m == [0.0, 0.0, 0.08]
    });
    run(&mut plant, 50, &Twist::zero()).expect("the control program still runs");
    plant.stop().expect("stop");
}

/// A mass or centre of gravity no UR tool has is refused when the payload is made, and a
/// config carrying one (built field by field) is refused by `connect` before it sends
/// anything.
#[test]
fn an_absurd_payload_is_refused() {
    for (m, cog) in [
        (0.0, [0.0; 3]),
        (-1.0, [0.0; 3]),
        (f64::NAN, [0.0; 3]),
        (31.0, [0.0; 3]),
        (1.0, [0.0, 0.0, 1.5]),
        (1.0, [f64::INFINITY, 0.0, 0.0]),
    ] {
        assert!(Payload::new(m, cog).is_err(), "{m} kg at {cog:?}");
    }
    let e = start(FaultPlan::default());
    let mut config = config_for(&e);
    config.payload = Some(Payload {
        mass_kg: 40.0,
        cog_in_flange_m: [0.0; 3],
    });
    let err = RobotPlant::connect(config).expect_err("refused");
    assert!(chain(&err).contains("payload mass"), "{}", chain(&err));
    assert_eq!(e.snapshot().payload_kg, 0.0);
}
