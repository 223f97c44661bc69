//! One pass over a log's messages, and the cycle records and calibration samples it yields.
//!
//! A pass streams [`LogFile::data`] (the whole file, or a truncated file's complete prefix)
//! through mcap's sans-I/O linear reader, one buffered read at a time: each chunk's CRC is
//! checked before any of its messages is yielded, the data-section CRC at its end, and every
//! record's fields ([`crate::fields`]) before mcap parses it. Schemas and channels are linked
//! as they come; the summary's copies after the data end record are parsed (so checked) but
//! not linked again. Cycle records (`/control/cycle`) and calibration samples
//! (`/calib/sample`) are JSON ([`crate::json`]); a message that does not decode ends the pass
//! with [`ReadError::BadMessage`].

use std::io::Read;

use mcap::Message;
use mcap::read::ChannelAccumulator;
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader};

use super::{LogFile, read_retrying};
use crate::error::ReadError;
use crate::fields::check_record;
use crate::json::{CalibSampleJson, CycleIn};
use crate::record::{CalibSample, CycleRecord};
use crate::writer::{TOPIC_CALIB, TOPIC_CYCLE};

impl LogFile {
    /// Every message in file order, streamed: each chunk's CRC is checked before any of its
    /// messages is yielded (so a damaged chunk is reported as damaged, not as a message that
    /// does not decode), the data-section CRC at its end; chunks and records are capped at
    /// [`MAX_RECORD_LEN`]; every record's fields are checked before it is parsed.
    pub(super) fn messages(
        &self,
    ) -> Result<impl Iterator<Item = Result<Message<'static>, ReadError>> + '_, ReadError> {
        Ok(Messages {
            log: self,
            source: self.data()?,
            reader: LinearReader::new_with_options(self.stream_options().with_emit_chunks(false)),
            channels: ChannelAccumulator::default(),
            skip_end_magic: self.truncation.is_some(),
            past_data_end: false,
            done: false,
        })
    }

    /// The cycle records on `/control/cycle`, in file order.
    pub fn cycles(&self) -> Result<Vec<CycleRecord>, ReadError> {
        let mut out = Vec::new();
        self.for_each_cycle(|c| out.push(c))?;
        Ok(out)
    }

    /// Calls `visit` with each cycle record on `/control/cycle`, in file order, holding one
    /// at a time: a long run's log costs its largest chunk piece in memory, not its length.
    pub fn for_each_cycle(&self, mut visit: impl FnMut(CycleRecord)) -> Result<(), ReadError> {
        self.require(TOPIC_CYCLE)?;
        for m in self.messages()? {
            let m = m?;
            if m.channel.topic == TOPIC_CYCLE {
                visit(self.decode_cycle(&m)?);
            }
        }
        Ok(())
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

    pub(super) fn decode_cycle(&self, m: &Message) -> Result<CycleRecord, ReadError> {
        let c: CycleIn = serde_json::from_slice(&m.data).map_err(|e| self.bad(m, e))?;
        Ok(c.record())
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

    pub(super) fn bad(&self, m: &Message, reason: impl ToString) -> ReadError {
        ReadError::BadMessage {
            path: self.path.clone(),
            topic: m.channel.topic.clone(),
            sequence: m.sequence,
            reason: reason.to_string(),
        }
    }
}

/// The messages of one pass over [`LogFile::data`], in file order: mcap's sans-I/O linear
/// reader, each record's fields checked ([`crate::fields`]) before mcap parses it, schemas and
/// channels linked the way `mcap::io::MessageReader` links them (which parses first). Nothing
/// is yielded after the first error.
struct Messages<'a> {
    log: &'a LogFile,
    source: Box<dyn Read + 'a>,
    reader: LinearReader,
    channels: ChannelAccumulator<'static>,
    /// A truncated file's prefix ends at its data end record, if it reaches one.
    skip_end_magic: bool,
    /// After the data end record come the summary's copies of schemas and channels: parsed
    /// (so checked) but not linked again.
    past_data_end: bool,
    done: bool,
}

impl Iterator for Messages<'_> {
    type Item = Result<Message<'static>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_message();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

impl Messages<'_> {
    fn next_message(&mut self) -> Option<Result<Message<'static>, ReadError>> {
        let log = self.log;
        loop {
            let event = match self.reader.next_event()? {
                Ok(event) => event,
                Err(e) => return Some(Err(log.corrupt(e))),
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    match read_retrying(&mut self.source, self.reader.insert(need)) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(e) => return Some(Err(log.io(e))),
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            if let Err(e) = check_record(opcode, data) {
                return Some(Err(log.bad_field(e)));
            }
            if opcode == op::DATA_END {
                if self.skip_end_magic {
                    return None;
                }
                self.past_data_end = true;
                continue;
            }
            let record = match mcap::parse_record(opcode, data) {
                Ok(record) => record,
                Err(e) => return Some(Err(log.corrupt(e))),
            };
            if self.past_data_end {
                continue;
            }
            let linked = match record {
                Record::Schema { header, data } => {
                    self.channels.add_schema_from_slice(header, &data)
                }
                Record::Channel(channel) => self.channels.add_channel(channel),
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(header.channel_id) else {
                        return Some(Err(log.corrupt(mcap::McapError::UnknownChannel(
                            header.sequence,
                            header.channel_id,
                        ))));
                    };
                    return Some(Ok(Message {
                        channel,
                        sequence: header.sequence,
                        log_time: header.log_time,
                        publish_time: header.publish_time,
                        data: std::borrow::Cow::Owned(data.into_owned()),
                    }));
                }
                _ => Ok(()),
            };
            if let Err(e) = linked {
                return Some(Err(log.corrupt(e)));
            }
        }
    }
}
