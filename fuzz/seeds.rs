//! Writes the seed corpus: one directory per fuzz target under the directory given as the
//! only argument, filled with the golden vectors of the crates' unit tests (docs/protocols.md
//! §1.3, URCL's and pynetft's test vectors) and with messages of each crate's own encoders.
//! `run-all.sh` runs it before fuzzing, so the seeds follow the encoders when they change.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use peghole_log::{CalibSample, CycleRecord, Event, LogWriter, RunMeta, encode_wrench_stamped};
use peghole_ur_io::netft::{
    FtStatus, NetFtPage, RdtCommand, RdtRecord, RdtRequest, render_netftapi2,
};
use peghole_ur_io::primary::{JointData, MasterboardData, RobotModeData, RobotState, VersionMessage};
use peghole_ur_io::rtde::{DataType, Recipe, Reply, Request, Value};
use peghole_ur_io::script::{ControlProgramParams, control_program, speedl_line, stopl_line};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).expect("seed vector is hex"))
        .collect()
}

fn write(dir: &Path, target: &str, seeds: &[Vec<u8>]) -> std::io::Result<()> {
    let d = dir.join(target);
    std::fs::create_dir_all(&d)?;
    for (i, s) in seeds.iter().enumerate() {
        std::fs::write(d.join(format!("seed-{i:03}")), s)?;
    }
    Ok(())
}

fn rtde() -> Vec<Vec<u8>> {
    // Golden frames from crates/ur-io/src/rtde.rs's tests (URCL tests/test_rtde_*.cpp).
    let mut seeds = vec![
        hex("00 05 56 00 02"),
        hex("00 04 56 01"),
        hex("00 03 76"),
        hex("00 13 76 00 00 00 05 00 00 00 0c 00 00 00 02 00 00 00 00"),
        hex("00 1d 4f 40 7f 40 00 00 00 00 00 61 63 74 75 61 6c 5f 71 2c 61 63 74 75 61 6c 5f 71 64"),
    ];
    let mut push = |f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = Vec::new();
        f(&mut b);
        seeds.push(b);
    };
    push(&|b| Request::RequestProtocolVersion { version: 2 }.encode(b));
    push(&|b| {
        Request::SetupInputs {
            variables: vec!["input_double_register_24".into(), "input_int_register_24".into()],
        }
        .encode(b)
    });
    push(&|b| Reply::ProtocolVersion { accepted: true }.encode(b));
    let recipe = Recipe {
        id: 1,
        fields: vec![
            ("timestamp".into(), DataType::Double),
            ("actual_TCP_pose".into(), DataType::Vector6d),
            ("robot_mode".into(), DataType::Int32),
            ("runtime_state".into(), DataType::Uint32),
        ],
    };
    let data = recipe
        .encode(&[
            Value::Double(12.5),
            Value::Vector6d([0.4, -0.1, 0.3, 0.0, 3.14, 0.0]),
            Value::Int32(7),
            Value::Uint32(2),
        ])
        .expect("values match the recipe");
    push(&|b| Reply::Data(data.clone()).encode(b));
    seeds
}

fn rdt() -> Vec<Vec<u8>> {
    let mut seeds = Vec::new();
    let rec = RdtRecord {
        rdt_sequence: 1,
        ft_sequence: 1000,
        status: FtStatus(0),
        counts: [1_000_000, -2_000_000, 3_000_000, 1000, -2000, 3000],
    };
    let mut one = Vec::new();
    rec.encode(&mut one);
    let mut two = one.clone();
    rec.encode(&mut two);
    seeds.push(one);
    seeds.push(two);
    let mut req = Vec::new();
    RdtRequest { command: RdtCommand::StartRealtime, sample_count: 0 }.encode(&mut req);
    seeds.push(req);
    // Golden request from crates/ur-io/src/netft.rs's tests.
    seeds.push(vec![0x12, 0x34, 0, 2, 0, 0, 0, 0]);
    seeds
}

fn primary() -> Vec<Vec<u8>> {
    let state = RobotState {
        mode: RobotModeData {
            timestamp_us: 40_000_000,
            connected: true,
            real_robot_enabled: true,
            power_on: true,
            emergency_stopped: false,
            protective_stopped: false,
            program_running: true,
            program_paused: false,
            robot_mode: 7,
            control_mode: 0,
            target_speed_fraction: 1.0,
            speed_scaling: 1.0,
            target_speed_fraction_limit: 1.0,
        },
        joints: JointData {
            q_actual: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            voltage: [48.0; 6],
            mode: [253; 6],
            ..JointData::default()
        },
        tcp_pose: [0.4, -0.1, 0.3, 0.0, 3.0, 0.0],
        tcp_offset: [0.0; 6],
        masterboard: MasterboardData { robot_voltage: 48.0, ..Default::default() },
    };
    let mut s = Vec::new();
    state.encode(&mut s);
    let mut v = Vec::new();
    VersionMessage {
        timestamp_ms: 1,
        source: -2,
        project_name: "URControl".into(),
        major: 5,
        minor: 12,
        bugfix: 2,
        build: 1234,
        build_date: "01-01-2024, 12:00:00".into(),
    }
    .encode(&mut v);
    vec![s, v]
}

fn dashboard() -> Vec<Vec<u8>> {
    [
        "Robotmode: RUNNING",
        "Safetymode: NORMAL",
        "true",
        "false",
        "Connected: Universal Robots Dashboard Server",
        "load /programs/peghole.urp",
        "is in remote control",
        "power on\n",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect()
}

fn script() -> Vec<Vec<u8>> {
    vec![
        control_program(&ControlProgramParams::default()).into_bytes(),
        speedl_line(&[0.0, 0.0, -0.01, 0.0, 0.0, 0.0], 0.5, 0.004).into_bytes(),
        stopl_line(0.5).into_bytes(),
    ]
}

fn netft_xml() -> Vec<Vec<u8>> {
    let page = render_netftapi2(&NetFtPage {
        product_name: "Net F/T".into(),
        counts_per_force: 1_000_000,
        counts_per_torque: 1_000_000,
        rdt_rate_hz: 1000,
        status: FtStatus(0),
        bias_set: false,
        ranges: [660.0, 660.0, 1980.0, 60.0, 60.0, 60.0],
    });
    let http = format!(
        "HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\nContent-Length: {}\r\n\r\n{page}",
        page.len()
    );
    vec![page.into_bytes(), http.into_bytes(), b"HTTP/1.0 404 Not Found\r\n\r\n".to_vec()]
}

fn calinfo() -> Vec<Vec<u8>> {
    let mut b = vec![0x12, 0x34, 2, 3];
    b.extend_from_slice(&1_000_000u32.to_be_bytes());
    b.extend_from_slice(&1_000_000u32.to_be_bytes());
    for _ in 0..6 {
        b.extend_from_slice(&1u16.to_be_bytes());
    }
    vec![b]
}

fn cdr() -> Vec<Vec<u8>> {
    let mut b = Vec::new();
    encode_wrench_stamped(1_500_000_000, "ft_sensor", &[1.0, -2.0, 3.0, 0.1, -0.2, 0.3], &mut b);
    vec![b]
}

fn mcap_logs() -> Vec<Vec<u8>> {
    let meta = RunMeta {
        command: "fuzz seed".into(),
        version: "seed".into(),
        phase_names: vec!["approach".into(), "insert".into()],
        ..RunMeta::default()
    };
    let mut seeds = Vec::new();
    let mut w = LogWriter::new(Cursor::new(Vec::new()), &meta).expect("in-memory writer");
    for cycle in 0..20 {
        let rec = CycleRecord {
            cycle,
            time_s: cycle as f64 * 0.002,
            phase: u8::from(cycle >= 10),
            ..CycleRecord::default()
        };
        w.write(&Event::Cycle(rec), 0).expect("in-memory write");
    }
    w.write(
        &Event::CalibSample(CalibSample {
            base_from_flange: [0.4, -0.1, 0.3, 1.0, 0.0, 0.0, 0.0],
            wrench_raw_in_sensor: [1.0, 2.0, -9.0, 0.1, 0.2, 0.0],
        }),
        0,
    ).expect("in-memory write");
    seeds.push(w.finish(0, 0).expect("in-memory finish").0.into_inner());
    // Uncompressed chunks, so mutations reach record parsing rather than zstd.
    let opts = mcap::WriteOptions::new().compression(None).chunk_size(Some(512));
    let mut w = opts.create(Cursor::new(Vec::new())).expect("in-memory writer");
    let sid = w
        .add_schema("peghole.ControlCycle", "jsonschema", b"{}")
        .expect("schema");
    let cid = w
        .add_channel(sid, "/control/cycle", "json", &BTreeMap::new())
        .expect("channel");
    for seq in 0..5u32 {
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time: u64::from(seq),
            publish_time: u64::from(seq),
        };
        let body = format!(r#"{{"cycle":{seq},"time_s":0.0}}"#);
        w.write_to_known_channel(&header, body.as_bytes()).expect("message");
    }
    let mut run = BTreeMap::new();
    run.insert("dropped".to_owned(), "0".to_owned());
    run.insert("dropped_events".to_owned(), "0".to_owned());
    w.write_metadata(&mcap::records::Metadata { name: "run".into(), metadata: run })
        .expect("metadata");
    w.finish().expect("finish");
    seeds.push(w.into_inner().into_inner());
    seeds
}

fn scenario() -> Vec<Vec<u8>> {
    let default = peghole_scenario::Scenario::default()
        .to_toml()
        .expect("the default scenario prints");
    vec![
        default.into_bytes(),
        b"[task]\ntarget_depth_m = 0.02\n".to_vec(),
        b"[controller.gains]\nmass = [1,1,1,0.1,0.1,0.1]\ndamping = [160,160,2400,6,6,6]\n".to_vec(),
        b"[sim.geometry]\npeg_diameter_m = 0.025\nhole_diameter_m = 0.0251\n".to_vec(),
        b"[cell]\nsensor_origin_in_flange_m = [0.0, 0.0, 0.01]\n".to_vec(),
    ]
}

fn samples_csv() -> Vec<Vec<u8>> {
    // The `--samples` format (src/cli/calibrate.rs: columns by name, extra columns ignored).
    let header = "tcp_x,tcp_y,tcp_z,tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n";
    let mut rows = String::from(header);
    for i in 0..12 {
        let a = f64::from(i) * 0.4;
        rows.push_str(&format!(
            "0.4,0.0,0.3,{:.6},{:.6},0.0,{:.6},{:.6},{:.6},0.01,-0.02,0.0\n",
            3.0 + 0.1 * a.sin(),
            0.2 * a.cos(),
            0.5 + 14.0 * a.sin(),
            -0.2,
            -14.0 * a.cos()
        ));
    }
    vec![
        rows.into_bytes(),
        b"\"fx\",fy,fz,tx,ty,tz,tcp_rx,tcp_ry,tcp_rz\n1,2,3,0,0,0,3.14,0,0\n\n".to_vec(),
        b"tcp_rx,tcp_ry,tcp_rz,fx,fy,fz,tx,ty,tz\n0,0,0,nan,0,0,0,0,0\n".to_vec(),
    ]
}

fn log_recover() -> Vec<Vec<u8>> {
    // Whole logs and the same cut short, as a killed writer leaves them.
    let mut seeds = mcap_logs();
    let cut: Vec<Vec<u8>> = seeds.iter().map(|s| s[..s.len() * 2 / 3].to_vec()).collect();
    seeds.extend(cut);
    seeds
}

/// FT 300 URCap stream: single tuples as the encoder writes them, a run of tuples with no
/// separator (as the stream arrives), and the other line conventions the decoder accepts.
fn robotiq() -> Vec<Vec<u8>> {
    let wrenches = [
        [0.0; 6],
        [1.25, -2.5, 9.81, 0.012, -0.034, 0.005],
        [-300.0, 299.99, -2999.0, 29.999, -0.001, 0.0],
    ];
    let mut seeds: Vec<Vec<u8>> = wrenches
        .iter()
        .map(|w| {
            let mut out = Vec::new();
            peghole_ur_io::robotiq::encode_tuple(w, &mut out);
            out
        })
        .collect();
    seeds.push(seeds.concat());
    seeds.push(b"(1.00,2.00,3.00,0.100,0.200,0.300)\r\n(4.00,5.00,6.00,0,0,0)\n".to_vec());
    seeds
}

fn main() -> std::io::Result<()> {
    let Some(dir) = std::env::args_os().nth(1) else {
        eprintln!("usage: seeds CORPUS_DIR");
        std::process::exit(1);
    };
    let dir = Path::new(&dir);
    write(dir, "rtde", &rtde())?;
    write(dir, "rdt", &rdt())?;
    write(dir, "primary", &primary())?;
    write(dir, "dashboard", &dashboard())?;
    write(dir, "script", &script())?;
    write(dir, "netft_xml", &netft_xml())?;
    write(dir, "calinfo", &calinfo())?;
    write(dir, "cdr", &cdr())?;
    write(dir, "mcap", &mcap_logs())?;
    write(dir, "scenario", &scenario())?;
    write(dir, "samples_csv", &samples_csv())?;
    write(dir, "log_recover", &log_recover())?;
    write(dir, "robotiq", &robotiq())?;
    Ok(())
}
