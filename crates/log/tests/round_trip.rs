//! Round trip: a run logged through `Logger` is read back with the `mcap` crate, every message
//! decoded, counts equal to what was pushed, nothing dropped.

use std::collections::BTreeMap;
use std::io::Cursor;

use foxglove::messages::{FrameTransform, Log, SceneUpdate};
use mcap::MessageStream;
use mcap::read::Options;
use peghole_log::read::{self, LogFile};
use peghole_log::{
    CycleRecord, Level, LogWriter, Logger, RunMeta, SceneGeometry, TOPIC_CALIB, TOPIC_CYCLE,
    TOPIC_FT_COMPENSATED, TOPIC_FT_RAW, TOPIC_LOG, TOPIC_SCENE, TOPIC_TF, VIEW_RATE_HZ,
    decode_wrench_stamped,
};
use prost::Message as _;

const PERIOD_S: f64 = 0.002; // UR e-Series control period

fn meta() -> RunMeta {
    RunMeta {
        command: "insert --sim".into(),
        version: "0.1.0-test".into(),
        seed: Some(7),
        phase_names: vec!["approach".into(), "align".into(), "insert".into()],
        config_toml: "[task]\nforce_n = 10.0\n".into(),
        gains_json: r#"{"M":[1,1,1,0.1,0.1,0.1],"B":[160,160,160,6,6,6]}"#.into(),
        calibration_json: r#"{"bias":[0,0,0,0,0,0]}"#.into(),
        scene: SceneGeometry {
            peg_radius_m: 0.01,
            peg_length_m: 0.1,
            hole_radius_m: 0.0101,
            hole_depth_m: 0.03,
            base_from_hole: [0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0],
            flange_from_sensor: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 1.0],
            flange_from_tip: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0, 1.0],
        },
        time_offset_ns: 1_765_500_000_000_000_000,
    }
}

/// A deterministic, varied record: every field differs per cycle.
fn record(cycle: u64, phase: u8) -> CycleRecord {
    let t = cycle as f64 * PERIOD_S;
    let w = |k: f64| std::array::from_fn(|i| (t * k + i as f64).sin() * 10.0);
    CycleRecord {
        cycle,
        time_s: t,
        phase,
        wrench_raw_in_sensor: w(1.0),
        wrench_ext_in_sensor: w(2.0),
        wrench_filtered: w(3.0),
        twist_cmd_in_base: w(0.5),
        base_from_flange: [0.5, 0.0, 0.2 - t * 1e-3, 1.0, 0.0, 0.0, 0.0],
        depth_m: t * 1e-3,
    }
}

const N: u64 = 3000;
const PHASE_STARTS: [u64; 2] = [1000, 2000];

#[test]
fn logged_run_reads_back_message_for_message() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let logger = Logger::create(&path, &meta()).unwrap();
    let log = logger.handle();
    let mut phase = 0;
    let mut records = Vec::new();
    log.log(Level::Info, "start");
    for cycle in 0..N {
        if PHASE_STARTS.contains(&cycle) {
            phase += 1;
            log.phase_changed(cycle, phase);
        }
        let r = record(cycle, phase);
        log.push(&r);
        records.push(r);
    }
    log.calib_sample(
        [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0],
        [1.0, 2.0, -9.0, 0.1, 0.2, 0.0],
    );
    let summary = logger.finish().unwrap();
    assert_eq!(summary.cycles_written, N);
    assert_eq!((summary.dropped, summary.dropped_events), (0, 0));

    // Read with the mcap crate's own stream reader, chunk CRCs checked.
    let bytes = std::fs::read(&path).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_log_time: BTreeMap<String, u64> = BTreeMap::new();
    let mut cycles_back = Vec::new();
    let mut log_lines = Vec::new();
    for m in MessageStream::new_with_options(&bytes, Options::ValidateChunkCrcs.into()).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.clone();
        assert!(m.channel.schema.is_some(), "{topic} has no schema");
        assert!(
            m.log_time >= *last_log_time.get(&topic).unwrap_or(&0),
            "{topic}: log time goes back"
        );
        last_log_time.insert(topic.clone(), m.log_time);
        *counts.entry(topic.clone()).or_default() += 1;
        match topic.as_str() {
            TOPIC_FT_RAW | TOPIC_FT_COMPENSATED => {
                let w = decode_wrench_stamped(&m.data).unwrap();
                assert_eq!(w.frame_id, "ft_sensor");
                assert_eq!(w.stamp_ns, m.log_time);
                let cycle = counts[&topic] - 1;
                let r = record(cycle, 0);
                let want = if topic == TOPIC_FT_RAW {
                    r.wrench_raw_in_sensor
                } else {
                    r.wrench_ext_in_sensor
                };
                assert_eq!(w.wrench, want, "{topic} cycle {cycle}");
            }
            TOPIC_CYCLE => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                cycles_back.push(v["cycle"].as_u64().unwrap());
                let phase = v["phase"].as_u64().unwrap() as usize;
                assert_eq!(v["phase_name"], meta().phase_names[phase]);
                assert_eq!(v["dropped_total"], 0);
            }
            TOPIC_TF => {
                let tf = FrameTransform::decode(&*m.data).unwrap();
                assert!(!tf.parent_frame_id.is_empty() && tf.rotation.is_some());
            }
            TOPIC_SCENE => {
                let s = SceneUpdate::decode(&*m.data).unwrap();
                let ids: Vec<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
                assert_eq!(ids, ["peg", "hole", "force"]);
            }
            TOPIC_LOG => log_lines.push(Log::decode(&*m.data).unwrap().message),
            TOPIC_CALIB => {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                assert_eq!(v["wrench_raw_in_sensor"][2], -9.0);
            }
            other => panic!("unexpected channel {other}"),
        }
    }
    assert_eq!(cycles_back, (0..N).collect::<Vec<_>>());
    // The view tick fires on the first cycle at least one view period after the last one.
    let cycles_per_tick = (1.0 / VIEW_RATE_HZ / PERIOD_S).ceil() as u64;
    let ticks = N.div_ceil(cycles_per_tick);
    let expected: BTreeMap<String, u64> = [
        (TOPIC_FT_RAW, N),
        (TOPIC_FT_COMPENSATED, N),
        (TOPIC_CYCLE, N),
        (TOPIC_TF, 4 * ticks),
        (TOPIC_SCENE, ticks),
        (TOPIC_LOG, 1 + PHASE_STARTS.len() as u64),
        (TOPIC_CALIB, 1),
    ]
    .into_iter()
    .map(|(t, n)| (t.to_owned(), n))
    .collect();
    assert_eq!(counts, expected);
    assert_eq!(log_lines[0], "start");
    assert!(
        log_lines[1].contains("align") && log_lines[1].contains("1000"),
        "{}",
        log_lines[1]
    );

    // The crate's own reader agrees, and the records come back bit for bit.
    let file = LogFile::open(&path).unwrap();
    let info = file.info().unwrap();
    assert!(info.is_complete(), "{:?}", info.problems());
    assert_eq!(info.cycle_range, Some((0, N - 1)));
    assert_eq!(info.dropped, Some(0));
    // Chunks are closed at each phase change, so there are at least as many as phases.
    assert!(info.chunks > PHASE_STARTS.len(), "{} chunks", info.chunks);
    assert_eq!(info.attachments, ["config.toml", "calibration.json"]);
    let run = info.run.as_ref().unwrap();
    assert_eq!(run["seed"], "7");
    assert_eq!(run["cycles_written"], N.to_string());
    assert_eq!(file.phase_names().unwrap(), meta().phase_names);
    assert_eq!(
        file.attachment("config.toml").unwrap().unwrap(),
        meta().config_toml.as_bytes()
    );
    let back = file.cycles().unwrap();
    assert_eq!(back, records);
    let samples = read::calib_samples(&path).unwrap();
    assert_eq!(samples.len(), 1);
    assert_eq!(
        samples[0].base_from_flange,
        [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]
    );
    let duration = (N - 1) as f64 * PERIOD_S;
    assert!(
        (info.duration_s - duration).abs() < 1e-9,
        "{}",
        info.duration_s
    );
}

#[test]
fn dropping_an_unfinished_logger_finishes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dropped.mcap");
    {
        let logger = Logger::create(&path, &meta()).unwrap();
        let log = logger.handle();
        for cycle in 0..10 {
            log.push(&record(cycle, 0));
        }
    }
    let info = read::info(&path).unwrap();
    assert!(info.is_complete(), "{:?}", info.problems());
    assert_eq!(info.cycles, 10);
}

#[test]
fn pushes_after_finish_are_counted_as_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let logger = Logger::create(&dir.path().join("late.mcap"), &meta()).unwrap();
    let log = logger.handle();
    log.push(&record(0, 0));
    let summary = logger.finish().unwrap();
    assert_eq!((summary.cycles_written, summary.dropped), (1, 0));
    log.push(&record(1, 0));
    log.log(Level::Warning, "too late");
    assert_eq!(log.dropped(), 1);
}

/// Writes cycles with `LogWriter` into memory and returns the checked info.
fn info_of(cycles: &[u64], dropped: u64) -> read::LogInfo {
    let mut w = LogWriter::new(Cursor::new(Vec::new()), &meta()).unwrap();
    for &c in cycles {
        w.write(&peghole_log::Event::Cycle(record(c, 0)), 0)
            .unwrap();
    }
    let (cursor, counts) = w.finish(dropped, 0).unwrap();
    assert_eq!(counts.cycles, cycles.len() as u64);
    let file = LogFile::from_bytes(cursor.into_inner(), "mem.mcap".as_ref()).unwrap();
    file.info().unwrap()
}

#[test]
fn info_reports_gaps_and_drops() {
    let ok = info_of(&[5, 6, 7], 0);
    assert!(ok.is_complete(), "{:?}", ok.problems());
    assert_eq!(ok.cycle_range, Some((5, 7)));

    let gap = info_of(&[0, 1, 4, 5], 0);
    assert_eq!(gap.cycle_gaps, [read::CycleGap { after: 1, next: 4 }]);
    assert!(
        gap.problems()[0].contains("from 1 to 4 (2 missing)"),
        "{:?}",
        gap.problems()
    );

    let dropped = info_of(&[0, 1], 3);
    assert_eq!(dropped.dropped, Some(3));
    assert!(!dropped.is_complete());
}
