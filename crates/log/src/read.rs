//! Reading a log back: what `peghole log info`, `plot` and `calibrate --from-log` need.
//!
//! The file is read into memory whole and checked (magic bytes at both ends, the summary,
//! chunk CRCs as messages are read). A file that is not MCAP, truncated, damaged, or lacks a
//! channel gives a [`ReadError`] naming the problem; nothing here panics on file content.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::read::Options;
use mcap::{MAGIC, Message, MessageStream, Summary};
use serde::Serialize;

use crate::cdr::decode_wrench_stamped;
use crate::error::ReadError;
use crate::json::{CalibSampleJson, CycleIn};
use crate::record::{CalibSample, CycleRecord};
use crate::writer::{METADATA_RUN, TOPIC_CALIB, TOPIC_CYCLE};

/// An MCAP log in memory, its summary checked.
pub struct LogFile {
    path: PathBuf,
    bytes: Vec<u8>,
    summary: Option<Summary>,
}

/// One channel of a log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ChannelInfo {
    /// The topic.
    pub topic: String,
    /// `cdr`, `json`, `protobuf`, …
    pub message_encoding: String,
    /// Schema name (`geometry_msgs/msg/WrenchStamped`); empty if the channel has none.
    pub schema_name: String,
    /// Schema encoding (`ros2msg`, `jsonschema`, `protobuf`).
    pub schema_encoding: String,
    /// Messages counted while reading the file.
    pub message_count: u64,
    /// Messages according to the summary's statistics, if it has them.
    pub summary_count: Option<u64>,
}

/// A jump in the cycle index: `next` followed `after` instead of `after + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CycleGap {
    /// The cycle before the gap.
    pub after: u64,
    /// The cycle after it.
    pub next: u64,
}

/// What `peghole log info` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogInfo {
    /// The file.
    pub path: PathBuf,
    /// Header library string (`peghole/0.1.0 mcap-rust/0.26.0`).
    pub library: String,
    /// Channels by topic.
    pub channels: Vec<ChannelInfo>,
    /// Messages on all channels.
    pub message_count: u64,
    /// Earliest and latest message log time, ns (None for a file without messages).
    pub time_range_ns: Option<(u64, u64)>,
    /// `time_range_ns` as a duration, s.
    pub duration_s: f64,
    /// Cycle records on `/control/cycle`.
    pub cycles: u64,
    /// First and last cycle index.
    pub cycle_range: Option<(u64, u64)>,
    /// Where cycle indices jump (should be empty).
    pub cycle_gaps: Vec<CycleGap>,
    /// Dropped cycle records from the `run` metadata; None if it is missing (an unfinished
    /// log) or unreadable.
    pub dropped: Option<u64>,
    /// Dropped other events from the `run` metadata.
    pub dropped_events: Option<u64>,
    /// The `run` metadata record, if present.
    pub run: Option<BTreeMap<String, String>>,
    /// Attachment names.
    pub attachments: Vec<String>,
    /// Chunks in the file.
    pub chunks: usize,
}

impl LogInfo {
    /// True if the log is complete: `run` metadata present, no records dropped, cycle indices
    /// contiguous, and the counted messages agree with the summary.
    pub fn is_complete(&self) -> bool {
        self.problems().is_empty()
    }

    /// Why the log is not complete, one line each.
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        match (self.dropped, self.dropped_events) {
            (None, _) | (_, None) => {
                p.push("no `run` metadata with drop counts (the logger did not finish)".to_owned())
            }
            (Some(0), Some(0)) => {}
            (Some(c), Some(e)) => p.push(format!("{c} cycle records and {e} events were dropped")),
        }
        for g in &self.cycle_gaps {
            p.push(format!(
                "cycle index jumps from {} to {} ({} missing)",
                g.after,
                g.next,
                g.next.wrapping_sub(g.after).wrapping_sub(1)
            ));
        }
        for c in &self.channels {
            if let Some(s) = c.summary_count
                && s != c.message_count
            {
                p.push(format!(
                    "{}: {} messages read but the summary says {s}",
                    c.topic, c.message_count
                ));
            }
        }
        p
    }
}

impl LogFile {
    /// Reads and checks `path`.
    pub fn open(path: &Path) -> Result<LogFile, ReadError> {
        let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_bytes(bytes, path)
    }

    /// Checks an in-memory file; `path` names it in errors.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<LogFile, ReadError> {
        let path = path.to_owned();
        if !bytes.starts_with(MAGIC) {
            return Err(ReadError::NotMcap { path });
        }
        if bytes.len() < 2 * MAGIC.len() || !bytes.ends_with(MAGIC) {
            return Err(ReadError::Truncated {
                len: bytes.len(),
                path,
            });
        }
        let summary = match Summary::read(&bytes) {
            Ok(s) => s,
            Err(source) => return Err(ReadError::Corrupt { path, source }),
        };
        check_data_crc(&bytes).map_err(|source| ReadError::Corrupt {
            path: path.clone(),
            source,
        })?;
        Ok(LogFile {
            path,
            bytes,
            summary,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn corrupt(&self, source: mcap::McapError) -> ReadError {
        ReadError::Corrupt {
            path: self.path.clone(),
            source,
        }
    }

    /// Every message in file order, chunk CRCs checked.
    fn messages(
        &self,
    ) -> Result<impl Iterator<Item = Result<Message<'static>, ReadError>> + '_, ReadError> {
        let stream =
            MessageStream::new_with_options(&self.bytes, Options::ValidateChunkCrcs.into())
                .map_err(|e| self.corrupt(e))?;
        Ok(stream.map(|m| m.map_err(|e| self.corrupt(e))))
    }

    /// Topics in the file, from the summary (or from the messages of a file without one).
    fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = match &self.summary {
            Some(s) => s.channels.values().map(|c| c.topic.clone()).collect(),
            None => Vec::new(),
        };
        t.sort();
        t
    }

    fn require(&self, topic: &str) -> Result<(), ReadError> {
        let topics = self.topics();
        // Without a summary the channel list is unknown up front; the read finds out.
        if self.summary.is_none() || topics.iter().any(|t| t == topic) {
            Ok(())
        } else {
            Err(ReadError::MissingChannel {
                path: self.path.clone(),
                topic: topic.to_owned(),
                present: topics.join(", "),
            })
        }
    }

    fn bad(&self, m: &Message, reason: impl ToString) -> ReadError {
        ReadError::BadMessage {
            path: self.path.clone(),
            topic: m.channel.topic.clone(),
            sequence: m.sequence,
            reason: reason.to_string(),
        }
    }

    /// The `run` metadata record, if the file has one.
    pub fn run_metadata(&self) -> Result<Option<BTreeMap<String, String>>, ReadError> {
        let Some(summary) = &self.summary else {
            return Ok(None);
        };
        for index in &summary.metadata_indexes {
            if index.name == METADATA_RUN {
                let m = mcap::read::metadata(&self.bytes, index).map_err(|e| self.corrupt(e))?;
                return Ok(Some(m.metadata));
            }
        }
        Ok(None)
    }

    /// Phase names from the `run` metadata (empty if absent).
    pub fn phase_names(&self) -> Result<Vec<String>, ReadError> {
        let Some(run) = self.run_metadata()? else {
            return Ok(Vec::new());
        };
        match run.get("phase_names") {
            Some(text) => serde_json::from_str(text).map_err(|e| ReadError::BadMessage {
                path: self.path.clone(),
                topic: "metadata run.phase_names".to_owned(),
                sequence: 0,
                reason: e.to_string(),
            }),
            None => Ok(Vec::new()),
        }
    }

    fn decode_cycle(&self, m: &Message) -> Result<CycleRecord, ReadError> {
        let c: CycleIn = serde_json::from_slice(&m.data).map_err(|e| self.bad(m, e))?;
        Ok(c.record())
    }

    /// The cycle records on `/control/cycle`, in file order.
    pub fn cycles(&self) -> Result<Vec<CycleRecord>, ReadError> {
        self.require(TOPIC_CYCLE)?;
        let mut out = Vec::new();
        for m in self.messages()? {
            let m = m?;
            if m.channel.topic == TOPIC_CYCLE {
                out.push(self.decode_cycle(&m)?);
            }
        }
        Ok(out)
    }

    /// The static calibration samples on `/calib/sample`, in file order.
    pub fn calib_samples(&self) -> Result<Vec<CalibSample>, ReadError> {
        self.require(TOPIC_CALIB)?;
        let mut out = Vec::new();
        for m in self.messages()? {
            let m = m?;
            if m.channel.topic == TOPIC_CALIB {
                let s: CalibSampleJson =
                    serde_json::from_slice(&m.data).map_err(|e| self.bad(&m, e))?;
                out.push(s.sample());
            }
        }
        Ok(out)
    }

    /// Reads every message, decodes the CDR and JSON ones (protobuf ones are counted), and
    /// checks the cycle index.
    pub fn info(&self) -> Result<LogInfo, ReadError> {
        let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
        let mut range: Option<(u64, u64)> = None;
        let mut cycles = 0;
        let mut cycle_range: Option<(u64, u64)> = None;
        let mut gaps = Vec::new();
        let mut total = 0;
        for m in self.messages()? {
            let m = m?;
            total += 1;
            let entry = channels.entry(m.channel.id).or_insert_with(|| ChannelInfo {
                topic: m.channel.topic.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                schema_name: m
                    .channel
                    .schema
                    .as_ref()
                    .map_or(String::new(), |s| s.name.clone()),
                schema_encoding: m
                    .channel
                    .schema
                    .as_ref()
                    .map_or(String::new(), |s| s.encoding.clone()),
                message_count: 0,
                summary_count: None,
            });
            entry.message_count += 1;
            range = Some(match range {
                None => (m.log_time, m.log_time),
                Some((a, b)) => (a.min(m.log_time), b.max(m.log_time)),
            });
            if m.channel.message_encoding == "cdr" {
                decode_wrench_stamped(&m.data).map_err(|e| self.bad(&m, e))?;
            } else if m.channel.topic == TOPIC_CYCLE {
                let c = self.decode_cycle(&m)?.cycle;
                cycles += 1;
                cycle_range = Some(match cycle_range {
                    None => (c, c),
                    Some((first, last)) => {
                        if c != last.wrapping_add(1) {
                            gaps.push(CycleGap {
                                after: last,
                                next: c,
                            });
                        }
                        (first, c)
                    }
                });
            } else if m.channel.message_encoding == "json" {
                serde_json::from_slice::<serde_json::Value>(&m.data)
                    .map_err(|e| self.bad(&m, e))?;
            }
        }
        if let Some(summary) = &self.summary {
            // Channels with no messages still belong in the list.
            for (id, c) in &summary.channels {
                channels.entry(*id).or_insert_with(|| ChannelInfo {
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name: c.schema.as_ref().map_or(String::new(), |s| s.name.clone()),
                    schema_encoding: c
                        .schema
                        .as_ref()
                        .map_or(String::new(), |s| s.encoding.clone()),
                    message_count: 0,
                    summary_count: None,
                });
            }
            if let Some(stats) = &summary.stats {
                for (id, c) in channels.iter_mut() {
                    c.summary_count =
                        Some(stats.channel_message_counts.get(id).copied().unwrap_or(0));
                }
            }
        }
        let run = self.run_metadata()?;
        let count = |key: &str| {
            run.as_ref()
                .and_then(|r| r.get(key))
                .and_then(|v| v.parse().ok())
        };
        let mut channels: Vec<ChannelInfo> = channels.into_values().collect();
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(LogInfo {
            path: self.path.clone(),
            library: self.library(),
            channels,
            message_count: total,
            time_range_ns: range,
            duration_s: range.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-9),
            cycles,
            cycle_range,
            cycle_gaps: gaps,
            dropped: count("dropped"),
            dropped_events: count("dropped_events"),
            run,
            attachments: self
                .summary
                .as_ref()
                .map(|s| {
                    s.attachment_indexes
                        .iter()
                        .map(|a| a.name.clone())
                        .collect()
                })
                .unwrap_or_default(),
            chunks: self.summary.as_ref().map_or(0, |s| s.chunk_indexes.len()),
        })
    }

    fn library(&self) -> String {
        // The header is the first record, right after the magic.
        mcap::read::LinearReader::new(&self.bytes)
            .ok()
            .and_then(|mut r| r.next())
            .and_then(|r| r.ok())
            .and_then(|r| match r {
                mcap::records::Record::Header(h) => Some(h.library),
                _ => None,
            })
            .unwrap_or_default()
    }

    /// Contents of the named attachment, if present.
    pub fn attachment(&self, name: &str) -> Result<Option<Vec<u8>>, ReadError> {
        let Some(summary) = &self.summary else {
            return Ok(None);
        };
        for index in &summary.attachment_indexes {
            if index.name == name {
                let a = mcap::read::attachment(&self.bytes, index).map_err(|e| self.corrupt(e))?;
                return Ok(Some(a.data.into_owned()));
            }
        }
        Ok(None)
    }
}

/// Checks the CRC of the data section (everything before the DataEnd record), which the
/// chunk CRCs do not cover: message indexes, attachments and metadata between chunks.
fn check_data_crc(bytes: &[u8]) -> Result<(), mcap::McapError> {
    const DATA_END_LEN: usize = 1 + 8 + 4; // opcode, record length, crc
    let footer = mcap::read::footer(bytes)?;
    // The DataEnd record sits just before the summary, or before the footer without one.
    let end = if footer.summary_start != 0 {
        usize::try_from(footer.summary_start).map_err(|_| mcap::McapError::BadFooter)?
    } else {
        bytes.len() - MAGIC.len() - (1 + 8 + 20)
    };
    let start = end
        .checked_sub(DATA_END_LEN)
        .ok_or(mcap::McapError::BadFooter)?;
    let record = bytes.get(start..end).ok_or(mcap::McapError::BadFooter)?;
    if record[0] != 0x0f || record[1..9] != 4u64.to_le_bytes() {
        return Err(mcap::McapError::BadFooter);
    }
    let saved = u32::from_le_bytes([record[9], record[10], record[11], record[12]]);
    let calculated = crc32fast::hash(&bytes[..start]);
    // 0 means the writer did not compute one (MCAP spec, DataEnd).
    if saved != 0 && saved != calculated {
        return Err(mcap::McapError::BadDataCrc { saved, calculated });
    }
    Ok(())
}

/// Reads the cycle records of the log at `path`.
pub fn cycles(path: &Path) -> Result<Vec<CycleRecord>, ReadError> {
    LogFile::open(path)?.cycles()
}

/// Reads the static calibration samples of the log at `path`.
pub fn calib_samples(path: &Path) -> Result<Vec<CalibSample>, ReadError> {
    LogFile::open(path)?.calib_samples()
}

/// Reads and checks the log at `path`: channels, counts, duration, drops, cycle contiguity.
pub fn info(path: &Path) -> Result<LogInfo, ReadError> {
    LogFile::open(path)?.info()
}
