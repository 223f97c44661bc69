//! Reading a log back: what `peghole log info`, `plot` and `calibrate --from-log` need.
//!
//! The file is streamed, never read whole: opening it reads the magic bytes at both ends and
//! the summary (footer → summary section); each pass over the messages reads the data section
//! front to back through a buffered reader, chunk CRCs and the data-section CRC checked as it
//! goes. Memory is bounded by [`MAX_RECORD_LEN`] (the largest record or chunk piece held at
//! once), not by the file's size. Every length the file declares — a chunk, a record, an index
//! entry — is checked against the file's length and that cap before anything is allocated. A
//! file that is not MCAP, truncated, damaged, or lacks a channel gives a [`ReadError`] naming
//! the problem; nothing here panics on file content. Every record is also walked field by
//! field before `mcap` parses it ([`crate::fields`]): a string or map that declares more bytes
//! than its record holds is refused, not reserved.
//!
//! [`LogFile::for_each_cycle`] visits the cycle records one at a time, for callers that must
//! not hold a long run in memory; [`LogFile::cycles`] collects them.
//!
//! A file without its end magic is the log of a process that was killed (or a copy cut short):
//! it opens as *truncated*. Its top-level records are walked from the start (lengths only,
//! nothing allocated) to find the complete prefix, the records up to the first one that runs
//! past the end of the file; every pass then reads that prefix, with the same checks as a whole
//! file, and [`LogFile::truncation`] says what was cut. peghole's writer closes a chunk at least
//! every second of log time and writes it whole (`writer.rs`), so the prefix holds every cycle
//! but those of the open chunk. [`crate::recover()`] rewrites the prefix as a complete file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::read::ChannelAccumulator;
use mcap::records::{Record, op};
use mcap::sans_io::{
    LinearReadEvent, LinearReader, LinearReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};
use mcap::{MAGIC, Message, Summary};
use serde::Serialize;

use crate::cdr::decode_wrench_stamped;
use crate::error::ReadError;
use crate::fields::{FieldError, check_framed_record, check_record};
use crate::json::{CalibSampleJson, CycleIn};
use crate::record::{CalibSample, CycleRecord};
use crate::writer::{METADATA_RUN, TOPIC_CALIB, TOPIC_CYCLE};

/// The largest record (or chunk header, or decompressed record inside a chunk) the reader
/// holds in memory, bytes. peghole's records are a few kB (a cycle record is ≈ 1 kB of JSON;
/// the config and calibration attachments a few kB) and its chunks are closed at phase changes
/// or at the mcap writer's default chunk size (768 KiB); 64 MiB leaves room for other
/// writers' files while keeping a crafted length (a chunk that declares 2^40 bytes) from
/// turning into an allocation.
pub const MAX_RECORD_LEN: usize = 64 * 1024 * 1024;

/// Bytes buffered per read from the file.
const READ_BUFFER_LEN: usize = 256 * 1024;

/// Attachments a truncated file's walk lists (peghole writes two); later ones are skipped.
const MAX_TRUNCATED_ATTACHMENTS: usize = 256;

/// A record's opcode and length field, bytes.
const OPCODE_AND_LEN: u64 = 9;

/// Footer record (opcode, length, summary start, summary offset start, CRC) and end magic.
const FOOTER_AND_MAGIC_LEN: u64 = 1 + 8 + 8 + 8 + 4 + MAGIC.len() as u64;

/// Where the log's bytes come from.
enum Source {
    File(PathBuf),
    Memory(Arc<[u8]>),
}

/// A byte source the reader can seek in.
trait ReadSeek: Read + Seek {}
impl<T: Read + Seek> ReadSeek for T {}

/// An MCAP log, its ends and its summary checked; messages are streamed from the file on
/// each pass.
pub struct LogFile {
    path: PathBuf,
    source: Source,
    len: u64,
    summary: Option<Summary>,
    truncation: Option<Truncation>,
}

/// What a file without its end magic still holds: its complete top-level records up to
/// `complete_len`, then `file_len - complete_len` bytes of a record that was cut.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Truncation {
    /// The file's length, bytes.
    pub file_len: u64,
    /// Bytes of complete records from the start (magic included); every read stops here.
    pub complete_len: u64,
    /// Complete chunks in that prefix.
    pub chunks: usize,
    /// Attachments in that prefix (the first 256): name, record offset and length (opcode
    /// and length field included).
    pub attachments: Vec<(String, u64, u64)>,
}

impl Truncation {
    /// Bytes at the end that are not a complete record.
    pub fn cut_bytes(&self) -> u64 {
        self.file_len - self.complete_len
    }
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
    /// Opens and checks `path`: the magic bytes at both ends and the summary. Reads a few
    /// kB, whatever the file's size; a file without its end magic opens as truncated (module
    /// doc), which reads its record headers.
    pub fn open(path: &Path) -> Result<LogFile, ReadError> {
        let io = |source| ReadError::Io {
            path: path.to_owned(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        Self::check(Source::File(path.to_owned()), len, path)
    }

    /// Checks an in-memory file; `path` names it in errors.
    pub fn from_bytes(bytes: Vec<u8>, path: &Path) -> Result<LogFile, ReadError> {
        let len = bytes.len() as u64;
        Self::check(Source::Memory(bytes.into()), len, path)
    }

    fn check(source: Source, len: u64, path: &Path) -> Result<LogFile, ReadError> {
        let mut file = LogFile {
            path: path.to_owned(),
            source,
            len,
            summary: None,
            truncation: None,
        };
        let mut r = file.reader()?;
        let mut start = [0u8; MAGIC.len()];
        let got = read_up_to(&mut r, &mut start).map_err(|e| file.io(e))?;
        if start[..got] != MAGIC[..] {
            return Err(ReadError::NotMcap {
                path: file.path.clone(),
            });
        }
        file.check_header(&mut *r)?;
        let mut end = [0u8; MAGIC.len()];
        let has_end_magic = len >= 2 * MAGIC.len() as u64
            && r.seek(SeekFrom::Start(len - MAGIC.len() as u64))
                .and_then(|_| r.read_exact(&mut end))
                .map_err(|e| file.io(e))
                .map(|()| end == MAGIC)?;
        if !has_end_magic {
            drop(r);
            let truncation = file.walk_records()?;
            file.check_uncompressed_chunks(truncation.complete_len)?;
            file.truncation = Some(truncation);
            return Ok(file);
        }
        if len < MAGIC.len() as u64 + FOOTER_AND_MAGIC_LEN {
            return Err(file.corrupt(mcap::McapError::BadFooter));
        }
        let summary = file.read_summary(&mut r)?;
        drop(r);
        file.summary = summary;
        file.check_indexes()?;
        file.check_uncompressed_chunks(len)?;
        Ok(file)
    }

    /// Walks the top-level records of a file without end magic from the start, reading only
    /// each record's opcode and length (and an attachment's name), until a record runs past
    /// the end of the file or fewer bytes than a record header are left.
    fn walk_records(&self) -> Result<Truncation, ReadError> {
        // Small reads: the walker seeks over every record body.
        let mut r: Box<dyn ReadSeek + '_> = match &self.source {
            Source::File(p) => Box::new(BufReader::with_capacity(
                4096,
                File::open(p).map_err(|e| self.io(e))?,
            )),
            Source::Memory(b) => Box::new(Cursor::new(&b[..])),
        };
        let mut at = MAGIC.len() as u64;
        let mut chunks = 0;
        let mut attachments = Vec::new();
        loop {
            if self.len - at < OPCODE_AND_LEN {
                break;
            }
            r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
            let mut head = [0u8; OPCODE_AND_LEN as usize];
            r.read_exact(&mut head).map_err(|e| self.io(e))?;
            let opcode = head[0];
            let body_len = u64::from_le_bytes(head[1..].try_into().expect("8 length bytes"));
            let Some(end) = (at + OPCODE_AND_LEN)
                .checked_add(body_len)
                .filter(|end| *end <= self.len)
            else {
                break;
            };
            match opcode {
                mcap::records::op::CHUNK => chunks += 1,
                // A crafted file of tiny attachments must not grow the list without bound.
                mcap::records::op::ATTACHMENT if attachments.len() < MAX_TRUNCATED_ATTACHMENTS => {
                    if let Some(name) = attachment_name(&mut *r, body_len) {
                        attachments.push((name, at, end - at));
                    }
                }
                _ => {}
            }
            at = end;
            if opcode == mcap::records::op::FOOTER {
                break;
            }
        }
        Ok(Truncation {
            file_len: self.len,
            complete_len: at,
            chunks,
            attachments,
        })
    }

    /// The first record's fields, if it is a header that fits in the file and the reader's
    /// cap ([`crate::fields`]); anything else is left to the passes, which report it.
    fn check_header(&self, r: &mut dyn ReadSeek) -> Result<(), ReadError> {
        match self.header_body(r)? {
            Some(body) => check_record(op::HEADER, &body).map_err(|e| self.bad_field(e)),
            None => Ok(()),
        }
    }

    /// The body of the first record, if it is a header that fits in the file and under
    /// [`MAX_RECORD_LEN`]. Read by its own length, not by mcap's linear reader, which would
    /// stream the records of a chunk in its place before knowing that the chunk fits.
    fn header_body(&self, r: &mut dyn ReadSeek) -> Result<Option<Vec<u8>>, ReadError> {
        let at = MAGIC.len() as u64;
        if self.len.saturating_sub(at) < OPCODE_AND_LEN {
            return Ok(None);
        }
        r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
        let (opcode, body_len) = read_record_head(r).map_err(|e| self.io(e))?;
        let fits = body_len <= self.len - at - OPCODE_AND_LEN && body_len <= MAX_RECORD_LEN as u64;
        if opcode != op::HEADER || !fits {
            return Ok(None);
        }
        let mut body = vec![0; body_len as usize];
        r.read_exact(&mut body).map_err(|e| self.io(e))?;
        Ok(Some(body))
    }

    /// Walks the data section's top-level records up to `end` and, inside every chunk stored
    /// without compression, the record headers: each must fit in what is left of the chunk.
    /// mcap's linear reader reads such a chunk's records straight from the file and subtracts
    /// each record's length from what is left unchecked (a third fuzz finding: an overflow
    /// panic with overflow checks on, a reader that runs on past the chunk without them).
    /// Compressed chunks are decompressed into a buffer of their declared size, which mcap
    /// bounds; they are skipped here. Reads 9 bytes a record, nothing is allocated; the walk
    /// stops at the data end or footer record, or at a record that runs past `end` (the
    /// reader reports that one itself) — after the inner records of such a record if it is a
    /// chunk: mcap streams a chunk's records without first checking that the chunk fits in the
    /// file, so it parses every inner record whose header lies before `end` (a fifth fuzz
    /// finding, `mcap`: a chunk declaring 413 bytes in a 194-byte file, its first record 55
    /// bytes in 12).
    fn check_uncompressed_chunks(&self, end: u64) -> Result<(), ReadError> {
        let mut r: Box<dyn ReadSeek + '_> = match &self.source {
            Source::File(p) => Box::new(BufReader::with_capacity(
                4096,
                File::open(p).map_err(|e| self.io(e))?,
            )),
            Source::Memory(b) => Box::new(Cursor::new(&b[..])),
        };
        let io = |e| self.io(e);
        let mut at = MAGIC.len() as u64;
        while end.saturating_sub(at) >= OPCODE_AND_LEN {
            r.seek(SeekFrom::Start(at)).map_err(io)?;
            let (opcode, body_len) = read_record_head(&mut *r).map_err(io)?;
            // Times, uncompressed size and CRC (28 bytes), the compression string's length,
            // then (uncompressed) the compressed size (8) and the records.
            const CHUNK_HEAD: u64 = 40;
            let records_at = at + OPCODE_AND_LEN + CHUNK_HEAD;
            // A chunk shorter than its fixed fields is refused by the reader; one whose fixed
            // fields run past `end` ends the reader's pass before its records.
            if opcode == op::CHUNK && body_len >= CHUNK_HEAD && records_at <= end {
                let mut head = [0u8; 32];
                r.read_exact(&mut head).map_err(io)?;
                if head[28..32] == [0; 4] {
                    let mut size = [0u8; 8];
                    r.read_exact(&mut size).map_err(io)?;
                    let size = u64::from_le_bytes(size).min(body_len - CHUNK_HEAD);
                    self.check_chunk_records(&mut *r, records_at, size, end)?;
                }
            }
            let Some(next) = (at + OPCODE_AND_LEN)
                .checked_add(body_len)
                .filter(|next| *next <= end)
            else {
                return Ok(());
            };
            if matches!(opcode, op::DATA_END | op::FOOTER) {
                return Ok(());
            }
            at = next;
        }
        Ok(())
    }

    /// The record headers of an uncompressed chunk's `size` bytes of records at `from`, up to
    /// the last header that lies before `end` (the reader stops at the end of the data).
    fn check_chunk_records(
        &self,
        r: &mut dyn ReadSeek,
        from: u64,
        size: u64,
        end: u64,
    ) -> Result<(), ReadError> {
        let mut left = size;
        let mut at = from;
        while left > 0 {
            if end.saturating_sub(at) < OPCODE_AND_LEN {
                return Ok(());
            }
            let short = |declared| {
                self.bad_field(FieldError {
                    record: "chunk",
                    field: "inner record",
                    declared,
                    available: left,
                })
            };
            if left < OPCODE_AND_LEN {
                return Err(short(OPCODE_AND_LEN));
            }
            r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
            let (_, len) = read_record_head(r).map_err(|e| self.io(e))?;
            let whole = len.saturating_add(OPCODE_AND_LEN);
            if whole > left {
                return Err(short(whole));
            }
            left -= whole;
            at += whole;
        }
        Ok(())
    }

    /// Set when the file has no end magic: what is left of it (module doc).
    pub fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }

    /// A fresh reader over the file, at its start.
    fn reader(&self) -> Result<Box<dyn ReadSeek + '_>, ReadError> {
        Ok(match &self.source {
            Source::File(p) => Box::new(BufReader::with_capacity(
                READ_BUFFER_LEN,
                File::open(p).map_err(|e| self.io(e))?,
            )),
            Source::Memory(b) => Box::new(Cursor::new(&b[..])),
        })
    }

    fn io(&self, source: std::io::Error) -> ReadError {
        ReadError::Io {
            path: self.path.clone(),
            source,
        }
    }

    /// Drives mcap's sans-I/O summary reader: the footer, then the summary section, whose
    /// records' fields are checked first ([`Self::check_summary_fields`]).
    fn read_summary(&self, r: &mut dyn ReadSeek) -> Result<Option<Summary>, ReadError> {
        self.check_summary_fields(r)?;
        let mut reader = SummaryReader::new_with_options(
            SummaryReaderOptions::default()
                .with_file_size(self.len)
                .with_record_length_limit(MAX_RECORD_LEN),
        );
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| self.corrupt(e))? {
                SummaryReadEvent::ReadRequest(need) => {
                    let n = read_retrying(r, reader.insert(need)).map_err(|e| self.io(e))?;
                    reader.notify_read(n);
                }
                SummaryReadEvent::SeekRequest(to) => {
                    let at = r.seek(to).map_err(|e| self.io(e))?;
                    reader.notify_seeked(at);
                }
            }
        }
        Ok(reader.finish())
    }

    /// Walks the records mcap's summary reader will parse and checks their fields
    /// ([`crate::fields`]) first, and refuses a chunk record there (that reader would descend
    /// into it). That reader goes from the footer's summary start record by
    /// record through the footer to the end of the file, so this walk does too: it stops at
    /// the footer record, at a record over [`MAX_RECORD_LEN`] or past the end of the file
    /// (which the summary reader refuses without parsing), or at a summary start that is not
    /// in the file (the same).
    fn check_summary_fields(&self, r: &mut dyn ReadSeek) -> Result<(), ReadError> {
        let footer_at = self.len - FOOTER_AND_MAGIC_LEN;
        let mut footer = [0u8; (FOOTER_AND_MAGIC_LEN - MAGIC.len() as u64) as usize];
        r.seek(SeekFrom::Start(footer_at))
            .and_then(|_| r.read_exact(&mut footer))
            .map_err(|e| self.io(e))?;
        let mut at = u64::from_le_bytes(footer[9..17].try_into().expect("8 bytes"));
        if footer[0] != op::FOOTER || at == 0 || at > self.len {
            return Ok(());
        }
        r.seek(SeekFrom::Start(at)).map_err(|e| self.io(e))?;
        let mut body = Vec::new();
        while self.len - at >= OPCODE_AND_LEN {
            let mut head = [0u8; OPCODE_AND_LEN as usize];
            r.read_exact(&mut head).map_err(|e| self.io(e))?;
            if head[0] == op::FOOTER {
                return Ok(());
            }
            if head[0] == op::CHUNK {
                // The summary reader's linear reader would decompress it and parse its records
                // (the fourth fuzz finding: a channel inside with a 3.5 GB topic length).
                return Err(ReadError::ChunkInSummary {
                    path: self.path.clone(),
                    offset: at,
                });
            }
            let body_len = u64::from_le_bytes(head[1..].try_into().expect("8 length bytes"));
            let Some(n) = usize::try_from(body_len)
                .ok()
                .filter(|n| *n <= MAX_RECORD_LEN && body_len <= self.len - at - OPCODE_AND_LEN)
            else {
                return Ok(());
            };
            body.resize(n, 0);
            r.read_exact(&mut body).map_err(|e| self.io(e))?;
            check_record(head[0], &body).map_err(|e| self.bad_field(e))?;
            at += OPCODE_AND_LEN + body_len;
        }
        Ok(())
    }

    /// Every chunk, metadata and attachment the summary points at lies inside the file.
    fn check_indexes(&self) -> Result<(), ReadError> {
        let Some(summary) = &self.summary else {
            return Ok(());
        };
        let spans = summary
            .chunk_indexes
            .iter()
            .map(|c| ("chunk", c.chunk_start_offset, c.chunk_length))
            .chain(
                summary
                    .metadata_indexes
                    .iter()
                    .map(|m| ("metadata", m.offset, m.length)),
            )
            .chain(
                summary
                    .attachment_indexes
                    .iter()
                    .map(|a| ("attachment", a.offset, a.length)),
            );
        for (what, offset, length) in spans {
            if offset.checked_add(length).is_none_or(|end| end > self.len) {
                return Err(ReadError::BadLength {
                    path: self.path.clone(),
                    what,
                    offset,
                    length,
                    file_len: self.len,
                });
            }
        }
        Ok(())
    }

    /// The whole record an index entry points at, its length checked against the file and
    /// [`MAX_RECORD_LEN`].
    fn record_at(
        &self,
        what: &'static str,
        offset: u64,
        length: u64,
    ) -> Result<Vec<u8>, ReadError> {
        let bad = || ReadError::BadLength {
            path: self.path.clone(),
            what,
            offset,
            length,
            file_len: self.len,
        };
        if offset.checked_add(length).is_none_or(|end| end > self.len) {
            return Err(bad());
        }
        let n = usize::try_from(length)
            .ok()
            .filter(|n| *n <= MAX_RECORD_LEN)
            .ok_or_else(bad)?;
        let mut r = self.reader()?;
        r.seek(SeekFrom::Start(offset)).map_err(|e| self.io(e))?;
        let mut record = vec![0; n];
        r.read_exact(&mut record).map_err(|e| self.io(e))?;
        Ok(record)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn bad_field(&self, problem: FieldError) -> ReadError {
        ReadError::BadField {
            path: self.path.clone(),
            problem,
        }
    }

    fn corrupt(&self, source: mcap::McapError) -> ReadError {
        ReadError::Corrupt {
            path: self.path.clone(),
            source,
        }
    }

    /// Every message in file order, streamed: each chunk's CRC is checked before any of its
    /// messages is yielded (so a damaged chunk is reported as damaged, not as a message that
    /// does not decode), the data-section CRC at its end; chunks and records are capped at
    /// [`MAX_RECORD_LEN`]; every record's fields are checked before it is parsed.
    fn messages(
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

    /// What a pass reads: the whole file, or a truncated file's complete prefix.
    pub(crate) fn data(&self) -> Result<Box<dyn Read + '_>, ReadError> {
        let r = self.reader()?;
        Ok(match &self.truncation {
            Some(t) => Box::new(r.take(t.complete_len)),
            None => r,
        })
    }

    /// Options of a pass over [`Self::data`]: chunk CRCs checked before any of a chunk's
    /// records is yielded, the data-section CRC, records capped at [`MAX_RECORD_LEN`]; a
    /// truncated file's prefix has no end magic to expect.
    pub(crate) fn stream_options(&self) -> LinearReaderOptions {
        LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_record_length_limit(MAX_RECORD_LEN)
            .with_skip_end_magic(self.truncation.is_some())
    }

    /// Chunks in the file: the summary's chunk indexes, or a truncated file's complete chunks.
    pub fn chunk_count(&self) -> usize {
        match (&self.summary, &self.truncation) {
            (_, Some(t)) => t.chunks,
            (Some(s), None) => s.chunk_indexes.len(),
            (None, None) => 0,
        }
    }

    /// The file's length, bytes.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// True for a zero-length file (which never opens: it has no magic).
    pub fn is_empty(&self) -> bool {
        self.len == 0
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
                let record = self.record_at("metadata", index.offset, index.length)?;
                check_framed_record(&record).map_err(|e| self.bad_field(e))?;
                let m =
                    mcap::read::metadata(&record, &at_start(index)).map_err(|e| self.corrupt(e))?;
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

    /// Contents of the named attachment, if present.
    pub fn attachment(&self, name: &str) -> Result<Option<Vec<u8>>, ReadError> {
        if let Some(t) = &self.truncation {
            for (a_name, offset, length) in &t.attachments {
                if a_name == name {
                    let record = self.record_at("attachment", *offset, *length)?;
                    let body = &record[OPCODE_AND_LEN as usize..];
                    check_record(op::ATTACHMENT, body).map_err(|e| self.bad_field(e))?;
                    return match mcap::parse_record(op::ATTACHMENT, body) {
                        Ok(mcap::records::Record::Attachment { data, crc, .. }) => {
                            let calculated = crc32fast::hash(&body[..body.len() - 4]);
                            if crc != 0 && crc != calculated {
                                Err(self.corrupt(mcap::McapError::BadAttachmentCrc {
                                    saved: crc,
                                    calculated,
                                }))
                            } else {
                                Ok(Some(data.into_owned()))
                            }
                        }
                        Ok(_) => Ok(None),
                        Err(e) => Err(self.corrupt(e)),
                    };
                }
            }
            return Ok(None);
        }
        let Some(summary) = &self.summary else {
            return Ok(None);
        };
        for index in &summary.attachment_indexes {
            if index.name == name {
                let record = self.record_at("attachment", index.offset, index.length)?;
                let index = mcap::records::AttachmentIndex {
                    offset: 0,
                    ..index.clone()
                };
                check_framed_record(&record).map_err(|e| self.bad_field(e))?;
                let a = mcap::read::attachment(&record, &index).map_err(|e| self.corrupt(e))?;
                return Ok(Some(a.data.into_owned()));
            }
        }
        Ok(None)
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

/// A record's opcode and body length.
fn read_record_head(r: &mut dyn Read) -> std::io::Result<(u8, u64)> {
    let mut head = [0u8; OPCODE_AND_LEN as usize];
    r.read_exact(&mut head)?;
    let len = u64::from_le_bytes(head[1..].try_into().expect("8 length bytes"));
    Ok((head[0], len))
}

/// An index entry for a record read out on its own (at offset 0).
fn at_start(index: &mcap::records::MetadataIndex) -> mcap::records::MetadataIndex {
    mcap::records::MetadataIndex {
        offset: 0,
        ..index.clone()
    }
}

/// An attachment record's name, read from the start of its body (log time, create time, name);
/// None if the body is too short or the name is over 4 kB or not UTF-8.
fn attachment_name(r: &mut dyn Read, body_len: u64) -> Option<String> {
    let mut head = [0u8; 20];
    r.read_exact(&mut head).ok()?;
    let name_len = u32::from_le_bytes(head[16..20].try_into().ok()?);
    if name_len > 4096 || u64::from(name_len) + 20 > body_len {
        return None;
    }
    let mut name = vec![0; name_len as usize];
    r.read_exact(&mut name).ok()?;
    String::from_utf8(name).ok()
}

/// One `read`, retried on `Interrupted`.
fn read_retrying(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match r.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

/// Reads until `buf` is full or the source ends; returns the bytes read.
fn read_up_to(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match read_retrying(r, &mut buf[got..])? {
            0 => break,
            n => got += n,
        }
    }
    Ok(got)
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
