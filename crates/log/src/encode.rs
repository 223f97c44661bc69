//! The messages of a run, independent of where they go: [`MessageEncoder`] turns each
//! [`Event`] into the messages of every channel ([`Topic`]), with their schemas. The
//! [`LogWriter`](crate::LogWriter) writes them to MCAP; a live view (the `peghole-live` crate)
//! sends the same bytes to WebSocket clients.

use std::borrow::Cow;

use foxglove::Encode;
use foxglove::messages::{FrameTransform, Log, SceneUpdate};

use crate::cdr::{WRENCH_STAMPED_SCHEMA_NAME, WRENCH_STAMPED_SCHEMA_TEXT, encode_wrench_stamped};
use crate::error::LogError;
use crate::json::{
    CALIB_SCHEMA_NAME, CYCLE_SCHEMA_NAME, CalibSampleJson, CycleOut, calib_schema, cycle_schema,
};
use crate::record::{CycleRecord, Level, RunMeta};
use crate::viz::{self, FRAME_SENSOR};
use crate::writer::{
    Event, TOPIC_CALIB, TOPIC_CYCLE, TOPIC_FT_COMPENSATED, TOPIC_FT_RAW, TOPIC_LOG, TOPIC_SCENE,
    TOPIC_TF, VIEW_RATE_HZ,
};

/// One channel of a run: its topic, message encoding and schema (docs/logging.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Topic {
    /// `/ft/raw`, `geometry_msgs/msg/WrenchStamped` (CDR).
    FtRaw,
    /// `/ft/compensated`, `geometry_msgs/msg/WrenchStamped` (CDR).
    FtCompensated,
    /// `/control/cycle`, `peghole.ControlCycle` (JSON).
    Cycle,
    /// `/calib/sample`, `peghole.CalibSample` (JSON).
    Calib,
    /// `/tf`, `foxglove.FrameTransform` (protobuf).
    Tf,
    /// `/scene`, `foxglove.SceneUpdate` (protobuf).
    Scene,
    /// `/log`, `foxglove.Log` (protobuf).
    Log,
}

/// A channel's schema and message encoding, as MCAP and the Foxglove WebSocket protocol
/// describe a channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSchema {
    /// Schema name (`geometry_msgs/msg/WrenchStamped`, `foxglove.SceneUpdate`, …).
    pub name: String,
    /// Schema encoding: `ros2msg`, `jsonschema` or `protobuf`.
    pub encoding: String,
    /// Schema data: message definition text, JSON schema, or a protobuf `FileDescriptorSet`.
    pub data: Cow<'static, [u8]>,
    /// Message encoding: `cdr`, `json` or `protobuf`.
    pub message_encoding: String,
}

impl Topic {
    /// Every channel, in the order the log registers them.
    pub const ALL: [Topic; 7] = [
        Topic::FtRaw,
        Topic::FtCompensated,
        Topic::Cycle,
        Topic::Calib,
        Topic::Tf,
        Topic::Scene,
        Topic::Log,
    ];

    /// The topic name (`/ft/raw`, …).
    pub fn name(self) -> &'static str {
        match self {
            Topic::FtRaw => TOPIC_FT_RAW,
            Topic::FtCompensated => TOPIC_FT_COMPENSATED,
            Topic::Cycle => TOPIC_CYCLE,
            Topic::Calib => TOPIC_CALIB,
            Topic::Tf => TOPIC_TF,
            Topic::Scene => TOPIC_SCENE,
            Topic::Log => TOPIC_LOG,
        }
    }

    /// Position in [`Topic::ALL`].
    pub fn index(self) -> usize {
        Topic::ALL
            .iter()
            .position(|t| *t == self)
            .expect("Topic::ALL lists every topic")
    }

    /// The channel's schema and message encoding.
    pub fn schema(self) -> Result<ChannelSchema, LogError> {
        let text =
            |name: &str, encoding: &str, data: Vec<u8>, message_encoding: &str| ChannelSchema {
                name: name.to_owned(),
                encoding: encoding.to_owned(),
                data: Cow::Owned(data),
                message_encoding: message_encoding.to_owned(),
            };
        Ok(match self {
            Topic::FtRaw | Topic::FtCompensated => ChannelSchema {
                name: WRENCH_STAMPED_SCHEMA_NAME.to_owned(),
                encoding: "ros2msg".to_owned(),
                data: Cow::Borrowed(WRENCH_STAMPED_SCHEMA_TEXT.as_bytes()),
                message_encoding: "cdr".to_owned(),
            },
            Topic::Cycle => text(
                CYCLE_SCHEMA_NAME,
                "jsonschema",
                cycle_schema().into_bytes(),
                "json",
            ),
            Topic::Calib => text(
                CALIB_SCHEMA_NAME,
                "jsonschema",
                calib_schema().into_bytes(),
                "json",
            ),
            Topic::Tf => proto_schema::<FrameTransform>(self)?,
            Topic::Scene => proto_schema::<SceneUpdate>(self)?,
            Topic::Log => proto_schema::<Log>(self)?,
        })
    }
}

fn proto_schema<T: Encode>(topic: Topic) -> Result<ChannelSchema, LogError> {
    let schema = T::get_schema().ok_or(LogError::Schema {
        topic: topic.name().to_owned(),
    })?;
    Ok(ChannelSchema {
        name: schema.name,
        encoding: schema.encoding,
        data: Cow::Owned(schema.data.into_owned()),
        message_encoding: T::get_message_encoding(),
    })
}

/// Where [`MessageEncoder::encode`] hands each message: `(topic, log_time_ns, bytes)`.
pub type Emit<'a> = dyn FnMut(Topic, u64, &[u8]) -> Result<(), LogError> + 'a;

/// Log time of `time_s` after `offset_ns`, ns. Negative or NaN times clamp to the offset (`as`
/// saturates).
fn time_ns(offset_ns: u64, time_s: f64) -> u64 {
    offset_ns.saturating_add((time_s * 1e9).round() as u64)
}

/// Turns events into messages: per cycle the two wrenches (CDR) and the cycle record (JSON),
/// at [`VIEW_RATE_HZ`] the transform tree and the scene (protobuf); log lines and calibration
/// samples as they come, stamped with the latest cycle's time. Holds no clock: message times
/// are `RunMeta::time_offset_ns` plus the cycles' `time_s`, never going backwards.
pub struct MessageEncoder {
    meta: RunMeta,
    /// Log time of the latest cycle, ns; stamps log lines and calibration samples.
    last_t_ns: u64,
    next_view_ns: Option<u64>,
    calib_count: u64,
    buf: Vec<u8>,
}

impl MessageEncoder {
    /// An encoder for the run `meta` describes (its phase names, scene and time offset).
    pub fn new(meta: &RunMeta) -> Self {
        Self {
            meta: meta.clone(),
            last_t_ns: meta.time_offset_ns,
            next_view_ns: None,
            calib_count: 0,
            buf: Vec::with_capacity(1024),
        }
    }

    /// The run this encoder describes.
    pub fn meta(&self) -> &RunMeta {
        &self.meta
    }

    /// Log time of the latest cycle encoded (the time offset before the first), ns.
    pub fn last_time_ns(&self) -> u64 {
        self.last_t_ns
    }

    /// Name of `phase`: `RunMeta::phase_names[phase]`, or `phase_<n>` if the list is short.
    pub fn phase_name(&self, phase: u8) -> Cow<'_, str> {
        match self.meta.phase_names.get(usize::from(phase)) {
            Some(name) => name.as_str().into(),
            None => format!("phase_{phase}").into(),
        }
    }

    /// Encodes `event` and hands each message to `emit(topic, log_time_ns, bytes)`, in order.
    /// `dropped_total` is the queue's loss count so far, recorded in each cycle message. The
    /// first error (from encoding or from `emit`) is returned.
    pub fn encode(
        &mut self,
        event: &Event,
        dropped_total: u64,
        emit: &mut Emit<'_>,
    ) -> Result<(), LogError> {
        match event {
            Event::Cycle(rec) => self.cycle(rec, dropped_total, emit),
            Event::PhaseChanged { cycle, phase } => {
                let message = format!(
                    "phase {} ({phase}) from cycle {cycle}",
                    self.phase_name(*phase)
                );
                self.log_line(Level::Info, message, emit)
            }
            Event::Log { level, message } => self.log_line(*level, message.clone(), emit),
            Event::CalibSample(s) => {
                self.buf.clear();
                serde_json::to_writer(&mut self.buf, &CalibSampleJson::new(self.calib_count, s))?;
                self.calib_count += 1;
                emit(Topic::Calib, self.last_t_ns, &self.buf)
            }
        }
    }

    fn proto(
        &mut self,
        topic: Topic,
        t_ns: u64,
        msg: &impl Encode,
        emit: &mut Emit<'_>,
    ) -> Result<(), LogError> {
        self.buf.clear();
        msg.encode(&mut self.buf).map_err(|e| LogError::Encode {
            topic: topic.name(),
            reason: e.to_string(),
        })?;
        emit(topic, t_ns, &self.buf)
    }

    fn log_line(
        &mut self,
        level: Level,
        message: String,
        emit: &mut Emit<'_>,
    ) -> Result<(), LogError> {
        let t_ns = self.last_t_ns;
        self.proto(Topic::Log, t_ns, &viz::log_line(t_ns, level, message), emit)
    }

    fn cycle(
        &mut self,
        rec: &CycleRecord,
        dropped_total: u64,
        emit: &mut Emit<'_>,
    ) -> Result<(), LogError> {
        let t_ns = time_ns(self.meta.time_offset_ns, rec.time_s);
        // Log times must not go backwards within a channel; a clock step back is clamped.
        let t_ns = t_ns.max(self.last_t_ns);
        self.last_t_ns = t_ns;

        self.buf.clear();
        encode_wrench_stamped(t_ns, FRAME_SENSOR, &rec.wrench_raw_in_sensor, &mut self.buf);
        emit(Topic::FtRaw, t_ns, &self.buf)?;
        self.buf.clear();
        encode_wrench_stamped(t_ns, FRAME_SENSOR, &rec.wrench_ext_in_sensor, &mut self.buf);
        emit(Topic::FtCompensated, t_ns, &self.buf)?;

        self.buf.clear();
        let name = match self.meta.phase_names.get(usize::from(rec.phase)) {
            Some(name) => Cow::Borrowed(name.as_str()),
            None => Cow::Owned(format!("phase_{}", rec.phase)),
        };
        serde_json::to_writer(&mut self.buf, &CycleOut::new(rec, &name, dropped_total))?;
        emit(Topic::Cycle, t_ns, &self.buf)?;

        if self.next_view_ns.is_none_or(|next| t_ns >= next) {
            let period_ns = (1e9 / VIEW_RATE_HZ) as u64;
            self.next_view_ns = Some(t_ns + period_ns);
            for tf in viz::transforms(t_ns, rec, &self.meta.scene) {
                self.proto(Topic::Tf, t_ns, &tf, emit)?;
            }
            let scene = viz::scene_update(t_ns, rec, &self.meta.scene);
            self.proto(Topic::Scene, t_ns, &scene, emit)?;
        }
        Ok(())
    }
}
