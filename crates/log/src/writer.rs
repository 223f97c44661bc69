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

use foxglove::Encode;
use foxglove::messages::{FrameTransform, Log, SceneUpdate};
use mcap::records::{MessageHeader, Metadata};
use mcap::write::NoSeek;
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde_json::json;

use crate::cdr::{WRENCH_STAMPED_SCHEMA_NAME, WRENCH_STAMPED_SCHEMA_TEXT, encode_wrench_stamped};
use crate::error::LogError;
use crate::json::{
    CALIB_SCHEMA_NAME, CYCLE_SCHEMA_NAME, CalibSampleJson, CycleOut, calib_schema, cycle_schema,
};
use crate::record::{CalibSample, CycleRecord, Level, RunMeta};
use crate::viz::{self, FRAME_SENSOR};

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

#[derive(Clone, Copy)]
struct Channel {
    id: u16,
    sequence: u32,
    topic: &'static str,
}

impl Channel {
    fn header(&mut self, t_ns: u64) -> MessageHeader {
        let h = MessageHeader {
            channel_id: self.id,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        h
    }
}

struct Channels {
    ft_raw: Channel,
    ft_compensated: Channel,
    cycle: Channel,
    calib: Channel,
    tf: Channel,
    scene: Channel,
    log: Channel,
}

/// Counts a [`LogWriter`] has written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriteCounts {
    /// Cycle records written.
    pub cycles: u64,
    /// Messages written on all channels.
    pub messages: u64,
}

/// Encodes events into an MCAP file: every channel with a schema, zstd chunks closed at phase
/// changes and at [`CHUNK_MAX_S`] / [`CHUNK_MAX_BYTES`], each written whole, `run` metadata at
/// the end. Synchronous: the logger thread owns one so the control thread never pays for
/// encoding, compression or I/O. The stream is never seeked: a file, a pipe or a `Vec`.
pub struct LogWriter<W: Write> {
    mcap: Writer<NoSeek<W>>,
    meta: RunMeta,
    channels: Channels,
    /// Log time of the latest cycle, ns; stamps log lines and calibration samples.
    last_t_ns: u64,
    next_view_ns: Option<u64>,
    calib_count: u64,
    counts: WriteCounts,
    buf: Vec<u8>,
    /// Log time of the first cycle in the open chunk, ns (None: no cycle in it yet).
    chunk_start_ns: Option<u64>,
    /// Message bytes in the open chunk (0: no chunk open).
    chunk_bytes: u64,
}

fn time_ns(offset_ns: u64, time_s: f64) -> u64 {
    // Negative or NaN times clamp to the offset; `as` saturates.
    offset_ns.saturating_add((time_s * 1e9).round() as u64)
}

fn register_proto<T: Encode>(
    mcap: &mut Writer<NoSeek<impl Write>>,
    topic: &'static str,
) -> Result<Channel, LogError> {
    let schema = T::get_schema().ok_or(LogError::Schema {
        topic: topic.to_owned(),
    })?;
    let sid = mcap.add_schema(&schema.name, &schema.encoding, &schema.data)?;
    let id = mcap.add_channel(sid, topic, &T::get_message_encoding(), &BTreeMap::new())?;
    Ok(Channel {
        id,
        sequence: 0,
        topic,
    })
}

fn register(
    mcap: &mut Writer<NoSeek<impl Write>>,
    topic: &'static str,
    schema: (&str, &str, &[u8]),
    message_encoding: &str,
) -> Result<Channel, LogError> {
    let sid = mcap.add_schema(schema.0, schema.1, schema.2)?;
    let id = mcap.add_channel(sid, topic, message_encoding, &BTreeMap::new())?;
    Ok(Channel {
        id,
        sequence: 0,
        topic,
    })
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
        let ros = (
            WRENCH_STAMPED_SCHEMA_NAME,
            "ros2msg",
            WRENCH_STAMPED_SCHEMA_TEXT.as_bytes(),
        );
        let cycle_schema = cycle_schema();
        let calib_schema = calib_schema();
        let channels = Channels {
            ft_raw: register(&mut mcap, TOPIC_FT_RAW, ros, "cdr")?,
            ft_compensated: register(&mut mcap, TOPIC_FT_COMPENSATED, ros, "cdr")?,
            cycle: register(
                &mut mcap,
                TOPIC_CYCLE,
                (CYCLE_SCHEMA_NAME, "jsonschema", cycle_schema.as_bytes()),
                "json",
            )?,
            calib: register(
                &mut mcap,
                TOPIC_CALIB,
                (CALIB_SCHEMA_NAME, "jsonschema", calib_schema.as_bytes()),
                "json",
            )?,
            tf: register_proto::<FrameTransform>(&mut mcap, TOPIC_TF)?,
            scene: register_proto::<SceneUpdate>(&mut mcap, TOPIC_SCENE)?,
            log: register_proto::<Log>(&mut mcap, TOPIC_LOG)?,
        };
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
            meta: meta.clone(),
            channels,
            last_t_ns: t0,
            next_view_ns: None,
            calib_count: 0,
            counts: WriteCounts::default(),
            buf: Vec::with_capacity(1024),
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

    /// Name of `phase`: `RunMeta::phase_names[phase]`, or `phase_<n>` if the list is short.
    fn phase_name(meta: &RunMeta, phase: u8) -> std::borrow::Cow<'_, str> {
        match meta.phase_names.get(usize::from(phase)) {
            Some(name) => name.as_str().into(),
            None => format!("phase_{phase}").into(),
        }
    }

    fn put(
        &mut self,
        channel: fn(&mut Channels) -> &mut Channel,
        t_ns: u64,
    ) -> Result<(), LogError> {
        let header = channel(&mut self.channels).header(t_ns);
        self.mcap.write_to_known_channel(&header, &self.buf)?;
        self.counts.messages += 1;
        // A message record's framing: opcode, length, channel, sequence, two times.
        self.chunk_bytes += self.buf.len() as u64 + 31;
        Ok(())
    }

    fn put_proto(
        &mut self,
        channel: fn(&mut Channels) -> &mut Channel,
        t_ns: u64,
        msg: &impl Encode,
    ) -> Result<(), LogError> {
        self.buf.clear();
        let topic = channel(&mut self.channels).topic;
        msg.encode(&mut self.buf).map_err(|e| LogError::Encode {
            topic,
            reason: e.to_string(),
        })?;
        self.put(channel, t_ns)
    }

    /// Writes one event. `dropped_total` is the queue's loss count so far, recorded in each
    /// cycle message.
    pub fn write(&mut self, event: &Event, dropped_total: u64) -> Result<(), LogError> {
        match event {
            Event::Cycle(rec) => self.write_cycle(rec, dropped_total),
            Event::PhaseChanged { cycle, phase } => {
                let message = format!(
                    "phase {} ({phase}) from cycle {cycle}",
                    Self::phase_name(&self.meta, *phase)
                );
                self.write_log(Level::Info, message)?;
                // Close the chunk: a phase's first cycles start a chunk of their own.
                self.close_chunk()
            }
            Event::Log { level, message } => self.write_log(*level, message.clone()),
            Event::CalibSample(s) => {
                self.buf.clear();
                serde_json::to_writer(&mut self.buf, &CalibSampleJson::new(self.calib_count, s))?;
                self.calib_count += 1;
                self.put(|c| &mut c.calib, self.last_t_ns)
            }
        }
    }

    fn write_log(&mut self, level: Level, message: String) -> Result<(), LogError> {
        let t_ns = self.last_t_ns;
        self.put_proto(|c| &mut c.log, t_ns, &viz::log_line(t_ns, level, message))
    }

    fn write_cycle(&mut self, rec: &CycleRecord, dropped_total: u64) -> Result<(), LogError> {
        let t_ns = time_ns(self.meta.time_offset_ns, rec.time_s);
        // Log times must not go backwards within a channel; a clock step back is clamped.
        let t_ns = t_ns.max(self.last_t_ns);
        self.last_t_ns = t_ns;

        self.buf.clear();
        encode_wrench_stamped(t_ns, FRAME_SENSOR, &rec.wrench_raw_in_sensor, &mut self.buf);
        self.put(|c| &mut c.ft_raw, t_ns)?;
        self.buf.clear();
        encode_wrench_stamped(t_ns, FRAME_SENSOR, &rec.wrench_ext_in_sensor, &mut self.buf);
        self.put(|c| &mut c.ft_compensated, t_ns)?;

        self.buf.clear();
        let name = Self::phase_name(&self.meta, rec.phase);
        serde_json::to_writer(&mut self.buf, &CycleOut::new(rec, &name, dropped_total))?;
        self.put(|c| &mut c.cycle, t_ns)?;

        if self.next_view_ns.is_none_or(|next| t_ns >= next) {
            let period_ns = (1e9 / VIEW_RATE_HZ) as u64;
            self.next_view_ns = Some(t_ns + period_ns);
            for tf in viz::transforms(t_ns, rec, &self.meta.scene) {
                self.put_proto(|c| &mut c.tf, t_ns, &tf)?;
            }
            let scene = viz::scene_update(t_ns, rec, &self.meta.scene);
            self.put_proto(|c| &mut c.scene, t_ns, &scene)?;
        }
        self.counts.cycles += 1;
        let start = *self.chunk_start_ns.get_or_insert(t_ns);
        if t_ns - start >= (CHUNK_MAX_S * 1e9) as u64 || self.chunk_bytes >= CHUNK_MAX_BYTES {
            self.close_chunk()?;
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
        let m = &self.meta;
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
