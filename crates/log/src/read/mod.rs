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
//!
//! The checks made before mcap parses anything (the walk of a truncated file, the header, the
//! records inside uncompressed chunks, the summary section, the index spans) are in
//! `read/validate.rs`; a pass over the messages and the cycle and calibration records it yields
//! in `read/messages.rs`; the `peghole log info` summary in `read/info.rs`.

mod info;
mod messages;
mod validate;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::op;
use mcap::sans_io::{LinearReaderOptions, SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::{MAGIC, Summary};
use serde::Serialize;

use crate::error::ReadError;
use crate::fields::{FieldError, check_framed_record, check_record};
use crate::record::{CalibSample, CycleRecord};
use crate::writer::METADATA_RUN;

pub use info::{ChannelInfo, CycleGap, LogInfo};

/// The largest record (or chunk header, or decompressed record inside a chunk) the reader
/// holds in memory, bytes. peghole's records are a few kB (a cycle record is ≈ 1 kB of JSON;
/// the config and calibration attachments a few kB) and its chunks are closed at phase changes
/// or at the mcap writer's default chunk size (768 KiB); 64 MiB leaves room for other
/// writers' files while keeping a crafted length (a chunk that declares 2^40 bytes) from
/// turning into an allocation.
pub const MAX_RECORD_LEN: usize = 64 * 1024 * 1024;

/// Bytes buffered per read from the file.
const READ_BUFFER_LEN: usize = 256 * 1024;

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

/// An index entry for a record read out on its own (at offset 0).
fn at_start(index: &mcap::records::MetadataIndex) -> mcap::records::MetadataIndex {
    mcap::records::MetadataIndex {
        offset: 0,
        ..index.clone()
    }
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
