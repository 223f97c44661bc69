//! The encoder that owns the `mcap::Writer`: [`LogWriter`] turns events into messages on
//! every channel. The logger thread runs one; tests and benchmarks drive one directly.
//!
//! Crash safety (issue #15): a chunk is assembled in memory (mcap's buffered chunk mode) and
//! reaches the stream as one `write_all` when it closes, followed by its message indexes and a
//! flush. A chunk closes at a phase change, after [`CHUNK_MAX_S`] of log time and after
//! [`CHUNK_MAX_BYTES`] of messages, so a process killed at any instant leaves a file whose
//! records are complete up to the last closed chunk, then at most one cut record: the open
//! chunk (≤ 1 s of cycles) is all it loses. [`crate::read`] reads such a file and
//! [`crate::recover()`] rewrites it with a summary.

use std::collections::BTreeMap;
use std::io::Write;

use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde_json::json;

use crate::encode::{MessageEncoder, Topic};
use crate::error::LogError;
use crate::record::{CalibSample, CycleRecord, Level, RunMeta};

/// Topic of the raw wrench, `geometry_msgs/msg/WrenchStamped` (CDR).
pub const TOPIC_FT_RAW: &str = "/ft/raw";
/// Topic of the compensated external wrench, `geometry_msgs/msg/WrenchStamped` (CDR).
pub const TOPIC_FT_COMPENSATED: &str = "/ft/compensated";
/// Topic of the per-cycle record, `peghole.ControlCycle` (JSON).
pub const TOPIC_CYCLE: &str = "/control/cycle";
/// Topic of static calibration samples, `peghole.CalibSample` (JSON).
pub const TOPIC_CALIB: &str = "/calib/sample";
/// Topic of the transform tree, `foxglove.FrameTransform` (protobuf).
pub const TOPIC_TF: &str = "/tf";
/// Topic of the 3D scene, `foxglove.SceneUpdate` (protobuf).
pub const TOPIC_SCENE: &str = "/scene";
/// Topic of program log lines, `foxglove.Log` (protobuf).
pub const TOPIC_LOG: &str = "/log";

/// Name of the metadata record written by [`LogWriter::finish`].
pub const METADATA_RUN: &str = "run";
/// Attachment holding `RunMeta::config_toml`.
pub const ATTACHMENT_CONFIG: &str = "config.toml";
/// Attachment holding `RunMeta::calibration_json`.
pub const ATTACHMENT_CALIBRATION: &str = "calibration.json";

/// Log time after which the open chunk is closed, s: a killed run loses at most this much of
/// its cycles (500 cycles at 500 Hz, ≈ 200 kB before compression).
pub const CHUNK_MAX_S: f64 = 1.0;

/// Message bytes (uncompressed) after which the open chunk is closed: the mcap writer's
/// default chunk size, and the most a chunk holds in memory before it is written.
pub const CHUNK_MAX_BYTES: u64 = 1 << 20;

/// Rate of `/tf` and `/scene`, Hz: smooth to the eye, and 1/33 of the data of a per-cycle
/// scene at 1 kHz (docs/logging.md §5: "10–30 Hz — never per cycle").
pub const VIEW_RATE_HZ: f64 = 30.0;

/// One thing to log, in the order the control thread produced it.
#[derive(Debug, Clone)]
pub enum Event {
    /// A control cycle.
    Cycle(CycleRecord),
    /// The task entered `phase` at `cycle`; closes the current chunk.
    PhaseChanged {
        /// First cycle of the new phase.
        cycle: u64,
        /// Index into `RunMeta::phase_names`.
        phase: u8,
    },
    /// A program log line, stamped with the latest cycle's time.
    Log {
        /// Severity.
        level: Level,
        /// The text.
        message: String,
    },
    /// A static calibration sample, stamped with the latest cycle's time.
    CalibSample(CalibSample),
}

/// Counts a [`LogWriter`] has written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriteCounts {
    /// Cycle records written.
    pub cycles: u64,
    /// Messages written on all channels.
    pub messages: u64,
}

/// Per channel (indexed by [`Topic::index`]): the MCAP channel id and the next sequence number.
#[derive(Clone, Copy, Default)]
struct Channel {
    id: u16,
    sequence: u32,
}

/// Encodes events into an MCAP file: every channel with a schema, zstd chunks closed at phase
/// changes and at [`CHUNK_MAX_S`] / [`CHUNK_MAX_BYTES`], each written whole, `run` metadata at
/// the end. Synchronous: the logger thread owns one so the control thread never pays for
/// encoding, compression or I/O. The stream is never seeked: a file, a pipe or a `Vec`. The
/// messages are those of a [`MessageEncoder`].
pub struct LogWriter<W: Write> {
    mcap: Writer<NoSeek<W>>,
    encoder: MessageEncoder,
    channels: [Channel; Topic::ALL.len()],
    counts: WriteCounts,
    /// Log time of the first cycle in the open chunk, ns (None: no cycle in it yet).
    chunk_start_ns: Option<u64>,
    /// Message bytes in the open chunk (0: no chunk open).
    chunk_bytes: u64,
}

impl<W: Write> LogWriter<W> {
    /// Starts a log on `w`: header, schemas, channels, and the config and calibration
    /// attachments, flushed (so a killed run still has them).
    pub fn new(w: W, meta: &RunMeta) -> Result<Self, LogError> {
        let opts = WriteOptions::new()
            // zstd: Foxglove reads it, and JSON compresses to ~24 % (lz4 ~35 %, docs/logging.md §2).
            .compression(Some(Compression::Zstd))
            // Compress inline in the logger thread: helper threads would compete with the
            // control loop for the cores.
            .compression_threads(0)
            // Chunks are assembled in memory and written whole (module doc); this writer
            // closes them itself, so every close is followed by a flush.
            .disable_seeking(true)
            .chunk_size(None)
            .library(format!(
                "peghole/{} {}",
                meta.version,
                mcap::LIBRARY_IDENTIFIER
            ));
        let mut mcap = Writer::with_options(NoSeek::new(w), opts)?;
        let mut channels = [Channel::default(); Topic::ALL.len()];
        for topic in Topic::ALL {
            let schema = topic.schema()?;
            let sid = mcap.add_schema(&schema.name, &schema.encoding, &schema.data)?;
            channels[topic.index()].id = mcap.add_channel(
                sid,
                topic.name(),
                &schema.message_encoding,
                &BTreeMap::new(),
            )?;
        }
        let t0 = meta.time_offset_ns;
        mcap.attach(&Attachment {
            log_time: t0,
            create_time: t0,
            name: ATTACHMENT_CONFIG.to_owned(),
            media_type: "application/toml".to_owned(),
            data: meta.config_toml.as_bytes().into(),
        })?;
        if !meta.calibration_json.is_empty() {
            mcap.attach(&Attachment {
                log_time: t0,
                create_time: t0,
                name: ATTACHMENT_CALIBRATION.to_owned(),
                media_type: "application/json".to_owned(),
                data: meta.calibration_json.as_bytes().into(),
            })?;
        }
        // No chunk is open: this writes the header, schemas and attachments through.
        mcap.flush()?;
        Ok(Self {
            mcap,
            encoder: MessageEncoder::new(meta),
            channels,
            counts: WriteCounts::default(),
            chunk_start_ns: None,
            chunk_bytes: 0,
        })
    }

    /// True while a chunk holds messages not yet written to the stream.
    pub fn has_open_chunk(&self) -> bool {
        self.chunk_bytes > 0
    }

    /// Closes the open chunk (if any): writes it whole, with its message indexes, and flushes
    /// the stream. The logger thread also calls it when a chunk has been open for
    /// [`CHUNK_MAX_S`] of wall time (a run whose cycles stopped).
    pub fn close_chunk(&mut self) -> Result<(), LogError> {
        self.mcap.flush()?;
        self.chunk_start_ns = None;
        self.chunk_bytes = 0;
        Ok(())
    }

    /// What has been written so far.
    pub fn counts(&self) -> WriteCounts {
        self.counts
    }

    /// Writes one event. `dropped_total` is the queue's loss count so far, recorded in each
    /// cycle message.
    pub fn write(&mut self, event: &Event, dropped_total: u64) -> Result<(), LogError> {
        let Self {
            mcap,
            encoder,
            channels,
            counts,
            chunk_bytes,
            ..
        } = self;
        encoder.encode(event, dropped_total, &mut |topic, t_ns, data| {
            let channel = &mut channels[topic.index()];
            let header = MessageHeader {
                channel_id: channel.id,
                sequence: channel.sequence,
                log_time: t_ns,
                publish_time: t_ns,
            };
            channel.sequence = channel.sequence.wrapping_add(1);
            mcap.write_to_known_channel(&header, data)?;
            counts.messages += 1;
            // A message record's framing: opcode, length, channel, sequence, two times.
            *chunk_bytes += data.len() as u64 + 31;
            Ok(())
        })?;
        match event {
            // Close the chunk: a phase's first cycles start a chunk of their own.
            Event::PhaseChanged { .. } => self.close_chunk()?,
            Event::Cycle(_) => {
                self.counts.cycles += 1;
                let t_ns = self.encoder.last_time_ns();
                let start = *self.chunk_start_ns.get_or_insert(t_ns);
                if t_ns - start >= (CHUNK_MAX_S * 1e9) as u64 || self.chunk_bytes >= CHUNK_MAX_BYTES
                {
                    self.close_chunk()?;
                }
            }
            Event::Log { .. } | Event::CalibSample(_) => {}
        }
        Ok(())
    }

    /// Writes the `run` metadata (with the loss counts) and the summary, and returns the
    /// stream. `dropped` / `dropped_events`: what the queue lost.
    pub fn finish(
        mut self,
        dropped: u64,
        dropped_events: u64,
    ) -> Result<(W, WriteCounts), LogError> {
        let m = self.encoder.meta();
        let mut run = BTreeMap::new();
        let mut put = |k: &str, v: String| run.insert(k.to_owned(), v);
        put("command", m.command.clone());
        put("version", m.version.clone());
        put(
            "seed",
            m.seed.map_or_else(|| "none".to_owned(), |s| s.to_string()),
        );
        put("phase_names", json!(m.phase_names).to_string());
        put("gains", m.gains_json.clone());
        put("calibration", m.calibration_json.clone());
        put("scene", serde_json::to_string(&m.scene)?);
        put("time_offset_ns", m.time_offset_ns.to_string());
        put("cycles_written", self.counts.cycles.to_string());
        put("dropped", dropped.to_string());
        put("dropped_events", dropped_events.to_string());
        self.mcap.write_metadata(&Metadata {
            name: METADATA_RUN.to_owned(),
            metadata: run,
        })?;
        self.mcap.finish()?;
        Ok((self.mcap.into_inner().into_inner(), self.counts))
    }
}
