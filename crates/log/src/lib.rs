//! Per-control-cycle MCAP logging for Foxglove and ROS 2 tools, off the control thread.
//!
//! The control loop builds a fixed-size [`CycleRecord`] every cycle and hands it to a
//! [`LogHandle`]: a `try_send` into a bounded queue that never blocks, allocates or touches
//! the file; when the queue is full the record is dropped and counted. A logger thread, owned
//! by the [`Logger`], drains the queue into an [`mcap::Writer`] (zstd chunks, each written
//! whole when it closes: at phase changes, after [`CHUNK_MAX_S`] of log or wall time, after
//! [`CHUNK_MAX_BYTES`]; so a killed process loses at most the open chunk). Channels, each with a schema
//! (docs/logging.md §5):
//!
//! | Topic | Schema (encoding) | Rate |
//! |---|---|---|
//! | `/ft/raw`, `/ft/compensated` | `geometry_msgs/msg/WrenchStamped` (ros2msg, CDR), frame `ft_sensor` | every cycle |
//! | `/control/cycle` | `peghole.ControlCycle` (jsonschema, JSON): every record field and the phase name | every cycle |
//! | `/tf` | `foxglove.FrameTransform` (protobuf): base → flange → ft_sensor → peg_tip, base → hole | [`VIEW_RATE_HZ`] |
//! | `/scene` | `foxglove.SceneUpdate` (protobuf): peg, hole, force arrow | [`VIEW_RATE_HZ`] |
//! | `/log` | `foxglove.Log` (protobuf): program log lines, phase changes | events |
//! | `/calib/sample` | `peghole.CalibSample` (jsonschema, JSON): static calibration samples | events |
//!
//! The `run` metadata record (command, version, seed, phase names, gains, calibration, scene,
//! drop counts) is written at [`Logger::finish`]; the effective config (`config.toml`) and the
//! calibration (`calibration.json`) are attachments written at the start. Message log times
//! are `RunMeta::time_offset_ns + time_s`.
//!
//! `cargo bench -p peghole-log` measures the control thread's cost of `push` and the rate
//! the writer sustains on one thread (the figures are in docs/benchmarks.md).
//!
//! [`read`] opens a log again: channel counts, duration, drops, a cycle-contiguity check, and
//! the cycle records and calibration samples; a killed writer's file opens as truncated, with
//! every complete chunk. [`recover()`] rewrites such a file as a complete one with a summary.
//!
//! ```
//! use peghole_log::{CycleRecord, Logger, RunMeta, read};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("run.mcap");
//! let meta = RunMeta {
//!     command: "insert --sim".into(),
//!     version: "0.1.0".into(),
//!     phase_names: vec!["approach".into(), "search".into()],
//!     ..RunMeta::default()
//! };
//! let logger = Logger::create(&path, &meta)?;
//! let log = logger.handle(); // give this to the control loop
//! for cycle in 0..100 {
//!     if cycle == 50 {
//!         log.phase_changed(cycle, 1);
//!     }
//!     let phase = u8::from(cycle >= 50);
//!     log.push(&CycleRecord { cycle, time_s: cycle as f64 * 0.002, phase, ..CycleRecord::default() });
//! }
//! let summary = logger.finish()?;
//! assert_eq!((summary.cycles_written, summary.dropped), (100, 0));
//!
//! let info = read::info(&path)?;
//! assert!(info.is_complete(), "{:?}", info.problems());
//! assert_eq!(read::cycles(&path)?.len(), 100);
//! # Ok(())
//! # }
//! ```

mod cdr;
mod encode;
mod error;
pub mod fields;
mod json;
mod logger;
mod record;
mod recover;
#[cfg(feature = "task")]
mod task_sink;
mod viz;
mod writer;

pub mod read;

pub use cdr::{
    CdrError, WRENCH_STAMPED_SCHEMA_NAME, WRENCH_STAMPED_SCHEMA_TEXT, WrenchStamped,
    decode_wrench_stamped, encode_wrench_stamped,
};
pub use encode::{ChannelSchema, Emit, MessageEncoder, Topic};
pub use error::{LogError, ReadError, RecoverError};
pub use json::{CALIB_SCHEMA_NAME, CYCLE_SCHEMA_NAME, calib_schema, cycle_schema};
pub use logger::{LogHandle, Logger, POLL_INTERVAL, QUEUE_CAPACITY};
pub use record::{
    CalibSample, CycleRecord, IDENTITY_POSE, Level, LogSummary, RunMeta, SceneGeometry,
};
pub use recover::{METADATA_RECOVER, RecoverReport, recover, recover_into};
#[cfg(feature = "task")]
pub use task_sink::{LogSink, cycle_record, level_of};
pub use viz::{FRAME_BASE, FRAME_FLANGE, FRAME_HOLE, FRAME_SENSOR, FRAME_TIP};
pub use writer::{
    ATTACHMENT_CALIBRATION, ATTACHMENT_CONFIG, CHUNK_MAX_BYTES, CHUNK_MAX_S, Event, LogWriter,
    METADATA_RUN, TOPIC_CALIB, TOPIC_CYCLE, TOPIC_FT_COMPENSATED, TOPIC_FT_RAW, TOPIC_LOG,
    TOPIC_SCENE, TOPIC_TF, VIEW_RATE_HZ, WriteCounts,
};
