//! The three wrist sensors the emulator serves (issue #13 item 4) and its catch-up after a
//! host stall (issue #15 item 5), over loopback with the kinematic arm so the expected values
//! are exact. The Robotiq stream is read here by a small client of the test's own (frames on
//! `(` … `)`, splits on commas), independent of `ur-io`.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use peghole_emulator::{
    Emulator, EmulatorConfig, FaultPlan, KinematicArm, MAX_CATCH_UP_S, Ports, ROBOTIQ_RATE_HZ,
    ROBOTIQ_ZERO_COMMAND, SensorKind, Ticker,
};
use peghole_ur_io::netft::CountsPerUnit;
use peghole_ur_io::rtde::{ControllerVersion, RecipeError, Value};
use peghole_ur_io::script;
use peghole_ur_io::{ClientError, NetFtClient, RtdeClient, ScriptClient};

const T: Duration = Duration::from_secs(2);
/// Standard gravity (the kinematic arm's 1 kg tool weighs this many newtons).
const G: f64 = 9.806_65;

fn start_with(config: EmulatorConfig, arm: KinematicArm) -> Emulator {
    let config = EmulatorConfig {
        ports: Ports::ephemeral(),
        ..config
    };
    Emulator::start(config, Box::new(arm)).expect("emulator starts on ephemeral ports")
}

fn arm() -> KinematicArm {
    KinematicArm::new(0.002, KinematicArm::default_pose())
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime")
}

async fn rtde(e: &Emulator) -> RtdeClient {
    let a = e.addresses().rtde;
    let mut c = RtdeClient::connect(&a.ip().to_string(), a.port(), T)
        .await
        .expect("connect");
    c.negotiate_v2().await.expect("v2");
    c
}

fn vector(v: &Value) -> [f64; 6] {
    v.as_vector6d().expect("VECTOR6D")
}

#[test]
fn ur_sensor_serves_the_raw_wrench_and_a_payload_compensated_tcp_force() {
    let e = start_with(
        EmulatorConfig {
            sensor: SensorKind::Ur,
            ..EmulatorConfig::default()
        },
        arm(),
    );
    rt().block_on(async {
        let mut c = rtde(&e).await;
        let recipe = c
            .setup_outputs(500.0, &["timestamp", "ft_raw_wrench", "actual_TCP_force"])
            .await
            .expect("a 5.12 controller has ft_raw_wrench");
        c.start().await.expect("start");
        for _ in 0..50 {
            let v = recipe
                .decode(&c.recv_data().await.expect("data").payload)
                .expect("fits");
            // The flange points down: the 1 kg tool pulls along +z of the sensor (the rest is
            // the rounding of a half-turn rotation, ~1e-15).
            let raw = vector(&v[1]);
            assert!((raw[2] - G).abs() < 1e-12, "{raw:?}");
            assert!(
                raw[..2].iter().chain(&raw[3..]).all(|w| w.abs() < 1e-12),
                "{raw:?}"
            );
            // Payload-compensated: nothing touches the tool.
            assert_eq!(vector(&v[2]), [0.0; 6]);
        }
    });
}

#[test]
fn a_5_8_controller_answers_not_found_for_ft_raw_wrench() {
    let e = start_with(
        EmulatorConfig {
            sensor: SensorKind::Ur,
            controller_version: Some(ControllerVersion {
                major: 5,
                minor: 8,
                bugfix: 0,
                build: 0,
            }),
            ..EmulatorConfig::default()
        },
        arm(),
    );
    rt().block_on(async {
        let mut c = rtde(&e).await;
        let v = c.controller_version().await.expect("version");
        assert_eq!((v.major, v.minor, v.bugfix), (5, 8, 0));
        let err = c
            .setup_outputs(500.0, &["timestamp", "ft_raw_wrench"])
            .await
            .expect_err("5.8 has no ft_raw_wrench");
        assert!(
            matches!(&err, ClientError::Recipe { source: RecipeError::NotFound { variable }, .. } if variable == "ft_raw_wrench"),
            "{err}"
        );
        // Everything else is still there, and the e-Series rate.
        let ok = c
            .setup_outputs(500.0, &["timestamp", "actual_TCP_force"])
            .await
            .expect("actual_TCP_force exists on 5.8");
        assert_eq!(ok.id, 1);
    });
}

/// Streams `ft_raw_wrench` and `actual_TCP_force` while the arm presses into a floor at
/// 0.01 m/s, so the true wrench changes every cycle; returns (served raw, TCP force) pairs.
async fn pressing_samples(e: &Emulator, n: usize) -> Vec<([f64; 6], [f64; 6])> {
    let mut c = rtde(e).await;
    let recipe = c
        .setup_outputs(500.0, &["ft_raw_wrench", "actual_TCP_force"])
        .await
        .expect("outputs");
    c.start().await.expect("start");
    let a = e.addresses().primary;
    let mut s = ScriptClient::connect(&a.ip().to_string(), a.port(), T)
        .await
        .expect("script port");
    s.send(&script::speedl_line(
        &[0.0, 0.0, -0.01, 0.0, 0.0, 0.0],
        1.0,
        10.0,
    ))
    .await
    .expect("speedl");
    let mut out = Vec::new();
    let mut moving = false;
    let deadline = Instant::now() + T;
    while out.len() < n {
        let v = recipe
            .decode(&c.recv_data().await.expect("data").payload)
            .expect("fits");
        let pair = (vector(&v[0]), vector(&v[1]));
        // Keep samples once the arm moves at full speed (the floor force then grows).
        moving |= e.snapshot().arm.twist_flange_in_base[2] <= -0.01 + 1e-12;
        if moving {
            out.push(pair);
        }
        assert!(Instant::now() < deadline, "the arm never reached its speed");
    }
    out
}

fn pressing_arm() -> KinematicArm {
    // 1 mm into a 10 kN/m floor at the start.
    arm().with_floor(0.301, 1e4)
}

#[test]
fn ur_sensor_drop_repeats_the_previous_wrench_and_corrupt_carries_a_nan() {
    let dropping = start_with(
        EmulatorConfig {
            sensor: SensorKind::Ur,
            faults: FaultPlan {
                ft_drop_probability: 1.0,
                ..FaultPlan::default()
            },
            ..EmulatorConfig::default()
        },
        pressing_arm(),
    );
    let samples = rt().block_on(pressing_samples(&dropping, 20));
    let first = samples[0].0;
    assert!(first.iter().all(|w| w.is_finite()));
    for (raw, tcp) in &samples {
        assert_eq!(
            raw.map(f64::to_bits),
            first.map(f64::to_bits),
            "every package repeats the first reading"
        );
        assert!(tcp[2] > 10.0, "the contact force grows meanwhile: {tcp:?}");
    }
    assert!(
        samples[19].1[2] > samples[0].1[2],
        "actual_TCP_force is live"
    );
    drop(dropping);

    let corrupting = start_with(
        EmulatorConfig {
            sensor: SensorKind::Ur,
            faults: FaultPlan {
                ft_corrupt_probability: 1.0,
                ..FaultPlan::default()
            },
            ..EmulatorConfig::default()
        },
        pressing_arm(),
    );
    for (raw, _) in rt().block_on(pressing_samples(&corrupting, 20)) {
        assert_eq!(raw.iter().filter(|w| w.is_nan()).count(), 1, "{raw:?}");
    }
}

#[test]
fn ur_sensor_stall_freezes_ft_raw_wrench_while_rtde_goes_on() {
    let e = start_with(
        EmulatorConfig {
            sensor: SensorKind::Ur,
            ..EmulatorConfig::default()
        },
        pressing_arm(),
    );
    e.faults().ft_stalled.store(true, Ordering::SeqCst);
    let samples = rt().block_on(pressing_samples(&e, 30));
    let frozen = samples[0].0.map(f64::to_bits);
    assert!(
        samples
            .iter()
            .all(|(raw, _)| raw.map(f64::to_bits) == frozen)
    );
    assert!(samples[29].1[2] > samples[0].1[2], "RTDE itself goes on");
}

/// A plain client of the Robotiq stream: reads what arrives, takes every complete `(` … `)`
/// tuple, splits it on commas. `Err(text)` for a tuple that does not parse.
struct RobotiqReader {
    stream: TcpStream,
    pending: String,
}

impl RobotiqReader {
    fn connect(e: &Emulator) -> Self {
        let addr = e.addresses().robotiq_stream.expect("robotiq stream bound");
        let stream = TcpStream::connect(addr).expect("connect 63351");
        stream.set_read_timeout(Some(T)).expect("timeout");
        Self {
            stream,
            pending: String::new(),
        }
    }

    /// The tuples in the next read (at least one complete tuple).
    fn next_tuples(&mut self) -> Vec<Result<Vec<f64>, String>> {
        let mut buf = [0u8; 4096];
        loop {
            let n = self.stream.read(&mut buf).expect("tuples arrive");
            assert!(n > 0, "the stream closed");
            self.pending
                .push_str(std::str::from_utf8(&buf[..n]).expect("ASCII"));
            let mut out = Vec::new();
            while let (Some(open), Some(close)) = (self.pending.find('('), self.pending.find(')')) {
                let tuple = self.pending[open + 1..close].to_string();
                self.pending.drain(..=close);
                let fields: Result<Vec<f64>, _> =
                    tuple.split(',').map(|f| f.trim().parse::<f64>()).collect();
                out.push(match fields {
                    Ok(v) if v.len() == 6 => Ok(v),
                    _ => Err(tuple),
                });
            }
            if !out.is_empty() {
                return out;
            }
        }
    }

    fn next_wrench(&mut self) -> Vec<f64> {
        let tuples = self.next_tuples();
        match tuples.last() {
            Some(Ok(v)) => v.clone(),
            other => panic!("no good tuple: {other:?}"),
        }
    }
}

fn robotiq(faults: FaultPlan) -> Emulator {
    start_with(
        EmulatorConfig {
            sensor: SensorKind::Robotiq,
            faults,
            ..EmulatorConfig::default()
        },
        arm(),
    )
}

#[test]
fn robotiq_streams_the_tool_weight_and_zeroes_on_set_zro() {
    let e = robotiq(FaultPlan::default());
    assert!(e.addresses().robotiq_command.is_some());
    let mut r = RobotiqReader::connect(&e);
    let w = r.next_wrench();
    // 0.01 N resolution: 9.81.
    assert_eq!(w, vec![0.0, 0.0, 9.81, 0.0, 0.0, 0.0]);
    // About 100 Hz: 50 tuples take about half a second of wall time; bounded loosely, and
    // from below by what a catch-up can deliver at once.
    let t0 = Instant::now();
    let mut n = 0;
    while n < 50 {
        n += r.next_tuples().len();
    }
    let dt = t0.elapsed().as_secs_f64();
    let nominal = 50.0 / f64::from(ROBOTIQ_RATE_HZ);
    assert!(dt > nominal - MAX_CATCH_UP_S - 0.02, "{n} tuples in {dt} s");
    // Zero, the way URScript sends it (no newline), on the command port.
    let mut cmd =
        TcpStream::connect(e.addresses().robotiq_command.expect("bound")).expect("connect 63350");
    cmd.write_all(ROBOTIQ_ZERO_COMMAND.as_bytes())
        .expect("send");
    let deadline = Instant::now() + T;
    loop {
        let w = r.next_wrench();
        if w.iter().all(|v| v.abs() < 0.005) {
            break;
        }
        assert!(Instant::now() < deadline, "not zeroed within {T:?}: {w:?}");
    }
    for _ in 0..20 {
        let w = r.next_wrench();
        assert!(w.iter().all(|v| v.abs() < 0.005), "{w:?}");
    }
}

#[test]
fn robotiq_faults_garble_drop_and_stall_tuples() {
    let e = robotiq(FaultPlan {
        ft_corrupt_probability: 1.0,
        ..FaultPlan::default()
    });
    let mut r = RobotiqReader::connect(&e);
    for t in r.next_tuples() {
        let garbage = t.expect_err("every tuple is garbage");
        assert!(garbage.contains("zz"), "{garbage}");
    }
    drop(r);
    drop(e);

    // Every tuple dropped: nothing arrives, and the connection stays open.
    let e = robotiq(FaultPlan {
        ft_drop_probability: 1.0,
        ..FaultPlan::default()
    });
    let mut r = RobotiqReader::connect(&e);
    r.stream
        .set_read_timeout(Some(Duration::from_millis(300)))
        .expect("timeout");
    let mut buf = [0u8; 64];
    let err = r
        .stream
        .read(&mut buf)
        .expect_err("every tuple dropped: nothing arrives");
    assert!(
        matches!(
            err.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
        "{err}"
    );
    drop(r);
    drop(e);

    // A stall stops the tuples; the connection stays open and they resume when it ends.
    let e = robotiq(FaultPlan::default());
    let mut r = RobotiqReader::connect(&e);
    r.next_wrench();
    e.faults().ft_stalled.store(true, Ordering::SeqCst);
    // What was written before the stall may still arrive; then silence.
    r.stream
        .set_read_timeout(Some(Duration::from_millis(300)))
        .expect("timeout");
    let deadline = Instant::now() + T;
    loop {
        match r.stream.read(&mut buf) {
            Ok(0) => panic!("the stall closed the connection"),
            Ok(_) => assert!(Instant::now() < deadline, "tuples still coming in a stall"),
            Err(_) => break,
        }
    }
    e.faults().ft_stalled.store(false, Ordering::SeqCst);
    r.stream.set_read_timeout(Some(T)).expect("timeout");
    r.pending.clear();
    assert_eq!(r.next_wrench()[2], 9.81, "the stream resumes");
}

#[test]
fn netft_catches_up_after_a_host_stall_with_contiguous_sequences() {
    let e = start_with(EmulatorConfig::default(), arm());
    let a = e.addresses().netft_rdt;
    rt().block_on(async {
        let mut c =
            NetFtClient::connect(&a.ip().to_string(), a.port(), CountsPerUnit::si(1e6, 1e6))
                .await
                .expect("UDP");
        c.start_streaming().await.expect("start");
        let mut last = c.recv(T).await.expect("record");
        for _ in 0..20 {
            last = c.recv(T).await.expect("record");
        }
        // The sender sleeps 200 ms once: 100 periods at 500 Hz are owed when it wakes.
        e.faults()
            .host_hiccup(Ticker::NetFt, Duration::from_millis(200));
        for _ in 0..400 {
            let s = c.recv(T).await.expect("record");
            assert_eq!(
                s.rdt_sequence,
                last.rdt_sequence.wrapping_add(1),
                "rdt_sequence contiguous across the stall"
            );
            assert_eq!(s.ft_sequence.wrapping_sub(last.ft_sequence), 14, "7000/500");
            last = s;
        }
        assert_eq!(c.sequence().lost, 0);
        let lag = e.lag().netft;
        assert!(lag.late_wakeups >= 1, "{lag:?}");
        assert!(lag.caught_up >= 90, "about 100 records owed: {lag:?}");
        assert!(lag.worst_late_s >= 0.19, "{lag:?}");
    });
}

#[test]
fn rtde_catches_up_after_a_host_stall_stamped_with_the_due_times() {
    let e = start_with(EmulatorConfig::default(), arm());
    rt().block_on(async {
        let mut c = rtde(&e).await;
        let recipe = c
            .setup_outputs(500.0, &["timestamp"])
            .await
            .expect("outputs");
        c.start().await.expect("start");
        let stamp = |d: peghole_ur_io::rtde::DataPackage| {
            recipe.decode(&d.payload).expect("fits")[0]
                .as_f64()
                .expect("double")
        };
        let mut last = stamp(c.recv_data().await.expect("data"));
        e.faults()
            .host_hiccup(Ticker::Controller, Duration::from_millis(200));
        for _ in 0..400 {
            let t = stamp(c.recv_data().await.expect("data"));
            // One package per 2 ms cycle, none skipped across the stall.
            assert!(((t - last) - 0.002).abs() < 1e-9, "step {} s", t - last);
            last = t;
        }
        let lag = e.lag().controller;
        assert!(lag.caught_up >= 90, "about 100 cycles owed: {lag:?}");
        assert_eq!(e.skipped_cycles(), 0);
    });
}

#[test]
fn robotiq_catches_up_after_a_host_stall() {
    let e = robotiq(FaultPlan::default());
    let mut r = RobotiqReader::connect(&e);
    r.next_wrench();
    e.faults()
        .host_hiccup(Ticker::Robotiq, Duration::from_millis(200));
    // 20 tuples owed at 100 Hz: they arrive together (one read holds several).
    let deadline = Instant::now() + T;
    let mut largest = 0;
    while e.lag().robotiq.caught_up < 15 || largest < 10 {
        largest = largest.max(r.next_tuples().len());
        assert!(
            Instant::now() < deadline,
            "no catch-up: {:?}, largest read {largest}",
            e.lag().robotiq
        );
    }
}

#[test]
fn periodic_rtde_stalls_gap_the_stream_for_their_length() {
    let e = start_with(
        EmulatorConfig {
            faults: FaultPlan {
                rtde_stall_after_s: Some(0.2),
                rtde_stall_s: Some(0.3),
                rtde_stall_every_s: Some(0.8),
                ..FaultPlan::default()
            },
            ..EmulatorConfig::default()
        },
        arm(),
    );
    rt().block_on(async {
        let mut c = rtde(&e).await;
        let recipe = c
            .setup_outputs(500.0, &["timestamp"])
            .await
            .expect("outputs");
        c.start().await.expect("start");
        // The run clock starts with peghole's control program.
        let a = e.addresses().secondary;
        let mut s = ScriptClient::connect(&a.ip().to_string(), a.port(), T)
            .await
            .expect("script port");
        s.send(&script::control_program(&Default::default()))
            .await
            .expect("upload");
        let mut gaps = Vec::new();
        let mut last: Option<f64> = None;
        let deadline = Instant::now() + Duration::from_secs(10);
        while gaps.len() < 2 {
            let d = c.recv_data().await.expect("data");
            let t = recipe.decode(&d.payload).expect("fits")[0]
                .as_f64()
                .expect("double");
            if let Some(l) = last
                && t - l > 0.1
            {
                gaps.push((l, t - l));
            }
            last = Some(t);
            assert!(Instant::now() < deadline, "gaps so far: {gaps:?}");
        }
        // Each gap is the 0.3 s stall (plus the cycle after it), 0.8 s apart.
        for (_, gap) in &gaps {
            assert!((gap - 0.302).abs() < 0.0021, "gap {gap} s");
        }
        let period = gaps[1].0 - gaps[0].0;
        assert!((period - 0.8).abs() < 0.0041, "stalls {period} s apart");
    });
}

#[test]
fn out_of_range_new_settings_are_refused_by_name() {
    let version = |major, minor, bugfix| EmulatorConfig {
        controller_version: Some(ControllerVersion {
            major,
            minor,
            bugfix,
            build: 0,
        }),
        ..EmulatorConfig::default()
    };
    let stall = |every: Option<f64>, d: Option<f64>| EmulatorConfig {
        faults: FaultPlan {
            rtde_stall_every_s: every,
            rtde_stall_s: d,
            ..FaultPlan::default()
        },
        ..EmulatorConfig::default()
    };
    for (key, config) in [
        ("controller_version.major", version(4, 0, 0)),
        ("controller_version.minor", version(5, 100, 0)),
        ("faults.rtde_stall_s", stall(None, Some(0.0))),
        ("faults.rtde_stall_s", stall(None, Some(f64::NAN))),
        ("faults.rtde_stall_every_s", stall(Some(1.0), None)),
        ("faults.rtde_stall_every_s", stall(Some(0.2), Some(0.3))),
        ("faults.rtde_stall_every_s", stall(Some(1e9), Some(0.3))),
    ] {
        let err = config.validate().expect_err(key);
        assert!(err.to_string().contains(key), "{key}: {err}");
    }
    assert!(version(5, 8, 0).validate().is_ok());
    assert!(stall(Some(20.0), Some(0.3)).validate().is_ok());
}
