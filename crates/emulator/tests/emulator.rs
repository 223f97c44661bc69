//! Client ↔ emulator integration tests over loopback: every test starts its own in-process
//! emulator on ephemeral ports (so tests run in parallel), backed by the kinematic arm so the
//! expected values are exact.

use std::time::{Duration, Instant};

use peghole_emulator::{
    Emulator, EmulatorConfig, FaultPlan, KinematicArm, MAX_CATCH_UP_S, Personality, Ports,
};
use peghole_ur_io::dashboard::{RobotMode, SafetyMode};
use peghole_ur_io::netft::CountsPerUnit;
use peghole_ur_io::rtde::{RecipeError, Reply, Value};
use peghole_ur_io::script::{self, ControlProgramParams};
use peghole_ur_io::{ClientError, DashboardClient, NetFtClient, RtdeClient, ScriptClient};

const T: Duration = Duration::from_secs(2);
/// Standard gravity (the kinematic arm's 1 kg tool weighs this many newtons).
const G: f64 = 9.806_65;

fn ephemeral() -> Ports {
    Ports::ephemeral()
}

fn start(personality: Personality, faults: FaultPlan) -> Emulator {
    let config = EmulatorConfig {
        ports: ephemeral(),
        personality,
        faults,
        ..EmulatorConfig::default()
    };
    Emulator::start(
        config,
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
    )
    .expect("emulator starts on ephemeral loopback ports")
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime")
}

fn host(e: &Emulator) -> String {
    e.addresses().rtde.ip().to_string()
}

#[test]
fn rtde_handshake_streams_the_pose_at_the_controller_rate() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let (h, port) = (host(&e), e.addresses().rtde.port());
    rt().block_on(async {
        let mut c = RtdeClient::connect(&h, port, T).await.expect("connect");
        c.negotiate_v2().await.expect("v2");
        let v = c.controller_version().await.expect("version");
        assert_eq!((v.major, v.minor, v.bugfix), (5, 12, 2));
        let recipe = c
            .setup_outputs(500.0, &["timestamp", "actual_TCP_pose", "runtime_state"])
            .await
            .expect("outputs");
        assert_eq!(recipe.id, 1);
        assert_eq!(recipe.payload_len(), 8 + 48 + 4);
        c.start().await.expect("start");
        let mut stamps = Vec::new();
        let t0 = Instant::now();
        let mut pose = [0.0; 6];
        // One second of controller time: the packages' own clock, not the test machine's.
        while stamps.len() < 2 || stamps[stamps.len() - 1] - stamps[0] < 1.0 {
            let d = c.recv_data().await.expect("data");
            let values = recipe.decode(&d.payload).expect("payload fits the recipe");
            stamps.push(values[0].as_f64().expect("timestamp is a double"));
            pose = values[1].as_vector6d().expect("pose is 6 doubles");
            assert_eq!(values[2], Value::Uint32(1), "STOPPED before any program");
        }
        let elapsed = t0.elapsed().as_secs_f64();
        assert!(stamps[0] >= 40.0, "controller clock starts at 40 s");
        // Consecutive packages are whole 2 ms cycles apart (a late emulator sends the cycles it
        // owes, stamped with their due times; a reader that falls behind skips some).
        for w in stamps.windows(2) {
            let dt = w[1] - w[0];
            assert!(
                dt > 0.0 && (dt / 0.002 - (dt / 0.002).round()).abs() < 1e-6,
                "step {dt}"
            );
        }
        // Never ahead of real time: a cycle runs at or after its due time, and a late wake-up
        // delivers at most MAX_CATCH_UP_S of owed cycles at once.
        let span = stamps[stamps.len() - 1] - stamps[0];
        assert!(
            elapsed > span - MAX_CATCH_UP_S - 0.01,
            "{span} s of packages in {elapsed} s of wall time: faster than the controller rate"
        );
        let expected = KinematicArm::default_pose();
        let t = expected.translation.vector;
        let r = expected.rotation.scaled_axis();
        let want = [t.x, t.y, t.z, r.x, r.y, r.z];
        for (a, b) in pose.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "pose {pose:?} vs {want:?}");
        }
        c.pause().await.expect("pause");
    });
}

#[test]
fn not_found_and_in_use_are_errors_naming_the_variable() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let (h, port) = (host(&e), e.addresses().rtde.port());
    rt().block_on(async {
        let mut a = RtdeClient::connect(&h, port, T).await.expect("connect");
        a.negotiate_v2().await.expect("v2");
        let err = a.setup_outputs(500.0, &["timestamp", "actual_tcp_pose_typo"]).await.expect_err("NOT_FOUND");
        assert!(
            matches!(&err, ClientError::Recipe { source: RecipeError::NotFound { variable }, .. } if variable == "actual_tcp_pose_typo"),
            "{err}"
        );
        a.setup_inputs(&["input_int_register_24"]).await.expect("first owner");
        // Same connection, second recipe sharing the field: allowed (ur_rtde does this).
        let second = a.setup_inputs(&["input_int_register_24", "input_double_register_24"]).await.expect("same owner");
        assert_eq!(second.id, 2, "input recipe ids count per connection");
        let mut b = RtdeClient::connect(&h, port, T).await.expect("connect");
        b.negotiate_v2().await.expect("v2");
        let err = b.setup_inputs(&["input_double_register_30", "input_int_register_24"]).await.expect_err("IN_USE");
        assert!(
            matches!(&err, ClientError::Recipe { source: RecipeError::InUse { variable }, .. } if variable == "input_int_register_24"),
            "{err}"
        );
        drop(a);
        // Ownership ends with the connection.
        let deadline = Instant::now() + T;
        loop {
            match b.setup_inputs(&["input_int_register_24"]).await {
                Ok(r) => {
                    assert_eq!(r.id, 1);
                    break;
                }
                Err(e) if Instant::now() < deadline => {
                    let _ = e;
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                Err(e) => panic!("input still in use after the owner left: {e}"),
            }
        }
    });
}

#[test]
fn cb3_personality_streams_at_125_hz() {
    let e = start(Personality::Cb3, FaultPlan::default());
    let (h, port) = (host(&e), e.addresses().rtde.port());
    rt().block_on(async {
        let mut c = RtdeClient::connect(&h, port, T).await.expect("connect");
        c.negotiate_v2().await.expect("v2");
        let v = c.controller_version().await.expect("version");
        assert_eq!(v.major, 3);
        assert_eq!(v.max_output_hz(), 125.0);
        // Asking for more than the controller can do gets its maximum.
        let recipe = c
            .setup_outputs(500.0, &["timestamp"])
            .await
            .expect("outputs");
        c.start().await.expect("start");
        let a = recipe
            .decode(&c.recv_data().await.expect("data").payload)
            .expect("fits")[0]
            .as_f64()
            .expect("double");
        let b = recipe
            .decode(&c.recv_data().await.expect("data").payload)
            .expect("fits")[0]
            .as_f64()
            .expect("double");
        let steps = (b - a) / 0.008;
        assert!(
            steps >= 1.0 - 1e-9 && (steps - steps.round()).abs() < 1e-6,
            "8 ms cycles, got {}",
            b - a
        );
    });
}

#[test]
fn dashboard_reports_modes_and_remote_control() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let a = *e.addresses();
    rt().block_on(async {
        let mut d = DashboardClient::connect(&a.dashboard.ip().to_string(), a.dashboard.port(), T)
            .await
            .expect("connect");
        assert_eq!(d.greeting(), peghole_ur_io::dashboard::GREETING);
        assert!(d.is_in_remote_control().await.expect("reply"));
        assert_eq!(d.robot_mode().await.expect("reply"), RobotMode::Running);
        assert_eq!(d.safety_mode().await.expect("reply"), SafetyMode::Normal);
        assert!(
            d.polyscope_version()
                .await
                .expect("reply")
                .contains("5.12.2")
        );
        e.faults().protective_stop();
        // The stop takes effect in the next controller cycle: poll until it shows.
        let deadline = Instant::now() + T;
        loop {
            let mode = d.safety_mode().await.expect("reply");
            if mode == SafetyMode::ProtectiveStop {
                break;
            }
            assert!(Instant::now() < deadline, "still {mode:?} after {T:?}");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        d.play().await.expect_err("play refused in protective stop");
    });
}

#[test]
fn netft_streams_counts_biases_and_stops() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let a = *e.addresses();
    let h = a.netft_rdt.ip().to_string();
    rt().block_on(async {
        let from_http = peghole_ur_io::fetch_counts_http(&h, a.netft_http.port(), T)
            .await
            .expect("HTTP page");
        let from_tcp = peghole_ur_io::fetch_counts_tcp(&h, a.netft_tcp.port(), T)
            .await
            .expect("READCALINFO");
        assert_eq!(from_http, CountsPerUnit::si(1e6, 1e6));
        assert_eq!(from_tcp, from_http);
        let mut c = NetFtClient::connect(&h, a.netft_rdt.port(), from_http)
            .await
            .expect("UDP");
        c.start_streaming().await.expect("start");
        let first = c.recv(T).await.expect("record");
        assert_eq!(
            first.rdt_sequence, 1,
            "rdt_sequence starts at 1 per request"
        );
        let mut last_ft = first.ft_sequence;
        for _ in 0..50 {
            let s = c.recv(T).await.expect("record");
            assert_eq!(
                s.ft_sequence.wrapping_sub(last_ft) % 14,
                0,
                "7000/500 = 14 per record"
            );
            assert!(s.ft_sequence != last_ft, "ft_sequence strictly increasing");
            last_ft = s.ft_sequence;
            // Flange points down: the 1 kg tool pulls along +z_sensor; 1e6 counts/N quantise
            // to 1 µN.
            assert!(
                (s.wrench_raw_in_sensor[2] - G).abs() < 1e-6,
                "{:?}",
                s.wrench_raw_in_sensor
            );
        }
        assert_eq!(c.sequence().lost, 0);
        c.bias().await.expect("bias");
        // Records sent before the box handled the bias are still in flight (more of them on
        // a loaded machine): the bias must show within 1 s, then hold for every record.
        let biased =
            |s: &peghole_ur_io::NetFtSample| s.wrench_raw_in_sensor.iter().all(|w| w.abs() < 1e-6);
        let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
        loop {
            let s = c.recv(T).await.expect("record");
            if biased(&s) {
                break;
            }
            assert!(
                tokio::time::Instant::now() < deadline,
                "no biased record within 1 s: {:?}",
                s.wrench_raw_in_sensor
            );
        }
        for _ in 0..20 {
            let s = c.recv(T).await.expect("record");
            assert!(biased(&s), "biased {:?}", s.wrench_raw_in_sensor);
        }
        c.stop_streaming().await.expect("stop");
        // Drain what was in flight until 100 ms pass without a record; that must come within
        // the deadline (a stream that never stops keeps the loop going past it).
        let deadline = Instant::now() + T;
        loop {
            match c.recv(Duration::from_millis(100)).await {
                Err(ClientError::Timeout { .. }) => break,
                Err(e) => panic!("{e}"),
                Ok(_) => assert!(Instant::now() < deadline, "records still coming after stop"),
            }
        }
    });
}

#[test]
fn netft_drops_and_corruption_are_counted_not_fatal() {
    let faults = FaultPlan {
        ft_drop_probability: 0.2,
        ft_corrupt_probability: 0.05,
        ..FaultPlan::default()
    };
    let e = start(Personality::ESeries, faults);
    let a = *e.addresses();
    rt().block_on(async {
        let mut c = NetFtClient::connect(
            &a.netft_rdt.ip().to_string(),
            a.netft_rdt.port(),
            CountsPerUnit::si(1e6, 1e6),
        )
        .await
        .expect("UDP");
        c.start_streaming().await.expect("start");
        for _ in 0..400 {
            c.recv(T).await.expect("lossy stream still delivers");
        }
        let s = c.sequence();
        let sent = s.received + s.lost;
        let lost_fraction = s.lost as f64 / sent as f64;
        // Lost = dropped (p = 0.2) or corrupt (0.05·0.8): p ≈ 0.24; binomial sd over ~500 sent
        // records ≈ 0.019, so 5 sd either side.
        assert!(
            (0.14..0.34).contains(&lost_fraction),
            "lost fraction {lost_fraction}"
        );
        assert!(c.malformed > 0, "corrupt datagrams counted");
    });
}

#[test]
fn netft_saturation_bit_is_a_sensor_fault() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let a = *e.addresses();
    rt().block_on(async {
        let mut c = NetFtClient::connect(
            &a.netft_rdt.ip().to_string(),
            a.netft_rdt.port(),
            CountsPerUnit::si(1e6, 1e6),
        )
        .await
        .expect("UDP");
        c.start_streaming().await.expect("start");
        c.recv(T).await.expect("healthy record");
        e.faults()
            .ft_saturated
            .store(true, std::sync::atomic::Ordering::SeqCst);
        let err = loop {
            match c.recv(T).await {
                Ok(_) => continue,
                Err(e) => break e,
            }
        };
        assert!(matches!(err, ClientError::SensorFault { .. }), "{err}");
        assert!(err.to_string().contains("saturation"), "{err}");
    });
}

/// Streams peghole's register protocol by hand: the control program moves the arm, echoes
/// the counter, and its watchdog stops the program when the inputs stop.
#[test]
fn control_program_moves_the_arm_and_its_watchdog_stops_it() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let a = *e.addresses();
    let h = host(&e);
    rt().block_on(async {
        let mut c = RtdeClient::connect(&h, a.rtde.port(), T)
            .await
            .expect("connect");
        c.negotiate_v2().await.expect("v2");
        let out = c
            .setup_outputs(
                500.0,
                &[
                    "timestamp",
                    "actual_TCP_speed",
                    "runtime_state",
                    "output_int_register_24",
                ],
            )
            .await
            .expect("outputs");
        let names: Vec<String> = ["input_int_register_24", "input_int_register_25"]
            .into_iter()
            .map(String::from)
            .chain((24..=30).map(|i| format!("input_double_register_{i}")))
            .collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let input = c.setup_inputs(&refs).await.expect("inputs");
        c.start().await.expect("start");
        let mut s = ScriptClient::connect(&h, a.secondary.port(), T)
            .await
            .expect("script port");
        // A 5 Hz watchdog (200 ms): the default 50 Hz (20 ms) trips on a loaded test machine
        // while this loop is still streaming; it must still trip well within the 1 s below.
        let params = ControlProgramParams {
            watchdog_min_hz: 5.0,
            ..ControlProgramParams::default()
        };
        s.send(&script::control_program(&params))
            .await
            .expect("upload");
        let send = |mode: i32, counter: i32, vz: f64| {
            let mut v = vec![Value::Int32(mode), Value::Int32(counter)];
            v.extend([0.0, 0.0, vz, 0.0, 0.0, 0.0, 2.0].map(Value::Double));
            input.encode(&v).expect("values fit")
        };
        let mut speed_z = 0.0;
        let mut echoed = -1;
        let mut playing = false;
        for k in 0..200 {
            let d = c.recv_data().await.expect("data");
            let v = out.decode(&d.payload).expect("fits");
            speed_z = v[1].as_vector6d().expect("speed")[2];
            playing |= v[2] == Value::Uint32(2);
            echoed = v[3].as_i32().expect("echo");
            c.send_data(send(1, k, 0.02)).await.expect("send");
        }
        assert!(playing, "runtime_state PLAYING after the upload");
        assert!(
            (speed_z - 0.02).abs() < 1e-12,
            "speedl reached 0.02 m/s, got {speed_z}"
        );
        // The counter comes back. After a host stall the packages read last may be owed ones
        // from before the newest inputs (stamped with their due times), so keep sending the
        // last counter until its echo arrives.
        let deadline = Instant::now() + T;
        while echoed != 199 {
            let d = c.recv_data().await.expect("data");
            echoed = out.decode(&d.payload).expect("fits")[3]
                .as_i32()
                .expect("echo");
            c.send_data(send(1, 199, 0.02)).await.expect("send");
            assert!(
                Instant::now() < deadline,
                "counter not echoed, got {echoed}"
            );
        }
        // Stop sending: the watchdog stops the program, the arm comes to rest.
        let stopped_after = Instant::now();
        let mut state = 2;
        while state == 2 {
            let v = out
                .decode(&c.recv_data().await.expect("data").payload)
                .expect("fits");
            state = v[2].as_u32().expect("runtime_state");
            assert!(
                stopped_after.elapsed() < Duration::from_secs(1),
                "watchdog never tripped"
            );
        }
        assert_eq!(state, 1);
        for _ in 0..100 {
            let v = out
                .decode(&c.recv_data().await.expect("data").payload)
                .expect("fits");
            speed_z = v[1].as_vector6d().expect("speed")[2];
        }
        assert_eq!(speed_z, 0.0, "arm at rest after the watchdog stop");
    });
}

#[test]
fn one_line_speedl_and_stopl_on_the_script_port() {
    let e = start(Personality::ESeries, FaultPlan::default());
    let a = *e.addresses();
    let h = host(&e);
    rt().block_on(async {
        let mut s = ScriptClient::connect(&h, a.primary.port(), T)
            .await
            .expect("script port");
        s.send(&script::speedl_line(
            &[0.0, 0.01, 0.0, 0.0, 0.0, 0.0],
            1.0,
            5.0,
        ))
        .await
        .expect("speedl");
        // At 1 m/s² the arm reaches 0.01 m/s in 10 ms: poll the snapshots until it has.
        let snap = poll_snapshot(&e, |s| {
            s.runtime_state == 2 && (s.arm.twist_flange_in_base[1] - 0.01).abs() < 1e-12
        })
        .await;
        assert_eq!(snap.runtime_state, 2);
        s.send(&script::stopl_line(1.0)).await.expect("stopl");
        let snap = poll_snapshot(&e, |s| s.runtime_state == 1).await;
        assert_eq!(
            snap.arm.twist_flange_in_base, [0.0; 6],
            "stopl ends at rest"
        );
    });
    // The realtime port pushes 1220-byte state messages.
    rt().block_on(async {
        use tokio::io::AsyncReadExt;
        let mut rt_port = tokio::net::TcpStream::connect(a.realtime)
            .await
            .expect("realtime port");
        let mut msg = vec![0u8; 1220];
        tokio::time::timeout(T, rt_port.read_exact(&mut msg))
            .await
            .expect("in time")
            .expect("read");
        assert_eq!(i32::from_be_bytes([msg[0], msg[1], msg[2], msg[3]]), 1220);
        let x = f64::from_be_bytes(msg[444..452].try_into().expect("8 bytes"));
        assert!(
            (x - e.snapshot().tcp_pose[0]).abs() < 1e-3,
            "TCP pose x at byte 444"
        );
    });
    let _ = Reply::Start { accepted: true };
}

#[test]
fn secondary_port_sends_the_version_then_the_robot_state_at_10_hz() {
    use std::io::Read;
    let e = start(Personality::ESeries, FaultPlan::default());
    let mut s = std::net::TcpStream::connect(e.addresses().secondary).expect("connect 30002");
    s.set_read_timeout(Some(T)).expect("timeout");
    // Whole packages: i32 size (header included), u8 type.
    let mut read_package = || -> Vec<u8> {
        let mut head = [0u8; 5];
        s.read_exact(&mut head).expect("header");
        let size = i32::from_be_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let mut p = head.to_vec();
        p.resize(size, 0);
        s.read_exact(&mut p[5..]).expect("body");
        p
    };
    let v = peghole_ur_io::primary::VersionMessage::decode(&read_package()).expect("version first");
    assert_eq!((v.major, v.minor), (5, 12), "{v:?}");
    let first = peghole_ur_io::primary::RobotState::decode(&read_package()).expect("state");
    let mut last = first;
    for _ in 0..5 {
        last = peghole_ur_io::primary::RobotState::decode(&read_package()).expect("state");
    }
    let expected = KinematicArm::default_pose();
    let t = expected.translation.vector;
    assert_eq!(&last.tcp_pose[..3], &[t.x, t.y, t.z]);
    assert_eq!(
        last.mode.robot_mode,
        peghole_ur_io::primary::ROBOT_MODE_RUNNING
    );
    assert!(last.mode.power_on && !last.mode.program_running);
    // Five more states 0.1 s apart in controller time (one may come a few cycles late on a
    // loaded machine). Wall time is not asserted: the machine's load decides it, and the
    // reads' timeout bounds it.
    let dt_us = last.mode.timestamp_us - first.mode.timestamp_us;
    assert!(
        (450_000..=560_000).contains(&dt_us),
        "{dt_us} µs for 5 states"
    );
}

/// Polls the emulator's snapshots every 5 ms until `done` holds, for at most [`T`].
async fn poll_snapshot(
    e: &Emulator,
    done: impl Fn(&peghole_emulator::Snapshot) -> bool,
) -> std::sync::Arc<peghole_emulator::Snapshot> {
    let deadline = Instant::now() + T;
    loop {
        let snap = e.snapshot();
        if done(&snap) {
            return snap;
        }
        assert!(
            Instant::now() < deadline,
            "condition not met within {T:?}: {snap:?}"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}
