//! The `peghole log info` summary: channels and counts, time range, cycle contiguity, drops.
//!
//! [`LogFile::info`] makes one pass over every message, decoding each CDR and JSON message
//! (protobuf ones are counted), and compares what it counted with the summary's statistics
//! and the `run` metadata's drop counts (written at the end of a run, so missing from an
//! unfinished log). [`LogInfo::problems`] lists, one line each, why a log is not complete:
//! truncated, drops, jumps in the cycle index, counts that disagree with the summary.

use std::collections::BTreeMap;
use std::path::PathBuf;

use mcap::records::op;
use serde::Serialize;

use super::{LogFile, Truncation};
use crate::cdr::decode_wrench_stamped;
use crate::error::ReadError;
use crate::fields::check_record;
use crate::writer::TOPIC_CYCLE;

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
    /// Chunks in the file (the complete ones, for a truncated file).
    pub chunks: usize,
    /// Set when the file has no end magic (a killed writer): what is left of it.
    pub truncated: Option<Truncation>,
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
        if let Some(t) = &self.truncated {
            p.push(format!(
                "truncated: no summary, {} complete chunks, {} messages, the last {} bytes cut \
                 mid-record (the logger did not finish; `peghole log recover` rewrites it)",
                t.chunks,
                self.message_count,
                t.cut_bytes()
            ));
        }
        match (self.dropped, self.dropped_events) {
            // A truncated file never has them: said above.
            _ if self.truncated.is_some() => {}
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
            attachments: match (&self.summary, &self.truncation) {
                (_, Some(t)) => t.attachments.iter().map(|a| a.0.clone()).collect(),
                (Some(s), None) => s
                    .attachment_indexes
                    .iter()
                    .map(|a| a.name.clone())
                    .collect(),
                (None, None) => Vec::new(),
            },
            chunks: self.chunk_count(),
            truncated: self.truncation.clone(),
        })
    }

    /// The header record's library, or empty when the file does not start with a whole
    /// header. (Through mcap's linear reader this was a seventh fuzz finding, `mcap` and
    /// `log_recover`: a cut file whose first record is a chunk that runs past the end had its
    /// records streamed, past the walk at open, into the overflow of finding 3.)
    fn library(&self) -> String {
        let body = self
            .reader()
            .and_then(|mut r| self.header_body(&mut *r))
            .ok()
            .flatten();
        match body {
            Some(body) if check_record(op::HEADER, &body).is_ok() => {
                match mcap::parse_record(op::HEADER, &body) {
                    Ok(mcap::records::Record::Header(h)) => h.library,
                    _ => String::new(),
                }
            }
            _ => String::new(),
        }
    }
}
