//! Rewriting a log that its writer never finished (`peghole log recover IN OUT`).
//!
//! The input's complete records ([`crate::read`]: the whole file, or a truncated file's
//! complete prefix) are streamed through mcap's sans-I/O linear reader, chunk CRCs checked
//! before any of a chunk's records is used, and re-written by an `mcap::Writer`: header
//! (profile and library kept), schemas and channels with their ids, every message, attachment
//! and metadata record, then a fresh summary and footer, plus a `recover` metadata record
//! saying what was cut. Memory is the largest chunk (capped at [`crate::read::MAX_RECORD_LEN`]),
//! whatever the file's size. The output is written to a temporary file beside it and renamed
//! into place, so it is either absent or complete; the input is never opened for writing, and
//! an output that is the input is refused.
//!
//! Nothing is invented: the output holds exactly the messages of the input's complete records
//! up to the first damaged one ([`RecoverReport::damage`]), in file order.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Metadata, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde::Serialize;

use crate::error::RecoverError;
use crate::read::LogFile;

/// Name of the metadata record [`recover()`] adds.
pub const METADATA_RECOVER: &str = "recover";

/// What [`recover()`] wrote.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecoverReport {
    /// The input file.
    pub input: PathBuf,
    /// The recovered file.
    pub output: PathBuf,
    /// The input's length, bytes.
    pub input_len: u64,
    /// Bytes at the input's end that were not a complete record (0 for a finished file).
    pub cut_bytes: u64,
    /// Whether the input lacked its end magic (a killed writer).
    pub truncated: bool,
    /// Complete chunks in the input.
    pub chunks: usize,
    /// Messages written to the output (all of the input's complete records').
    pub messages: u64,
    /// Attachments copied.
    pub attachments: u64,
    /// Metadata records copied (the added `recover` record not counted).
    pub metadata: u64,
    /// Set when the input's complete records hold damage (a bad chunk CRC, a record that does
    /// not parse): what it was. Everything before it was recovered, nothing after it.
    pub damage: Option<String>,
}

/// Rewrites the log at `input` as a complete MCAP file at `output` (module doc).
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecoverError> {
    refuse_same_file(input, output)?;
    let log = LogFile::open(input)?;
    let tmp = temporary_path(output);
    let write_error = |source| RecoverError::Write {
        path: output.to_owned(),
        source,
    };
    let file = File::create(&tmp).map_err(write_error)?;
    let result = recover_into(&log, BufWriter::new(file), output);
    let result = result.and_then(|(report, file)| {
        let file = file.into_inner().map_err(|e| write_error(e.into_error()))?;
        file.sync_all().map_err(write_error)?;
        drop(file);
        std::fs::rename(&tmp, output).map_err(write_error)?;
        Ok(report)
    });
    if result.is_err() {
        // Best effort: the error being returned is the one that matters.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `output`'s directory, file name `.NAME.recover-PID.tmp`.
fn temporary_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map_or_else(|| "recovered".into(), |n| n.to_string_lossy().into_owned());
    output.with_file_name(format!(".{name}.recover-{}.tmp", std::process::id()))
}

fn refuse_same_file(input: &Path, output: &Path) -> Result<(), RecoverError> {
    let same = || RecoverError::SameFile {
        path: output.to_owned(),
    };
    if input == output {
        return Err(same());
    }
    // An existing output may be the input under another name (a link, `./`, `..`).
    if let (Ok(a), Ok(b)) = (std::fs::metadata(input), std::fs::metadata(output)) {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            if (a.dev(), a.ino()) == (b.dev(), b.ino()) {
                return Err(same());
            }
        }
        #[cfg(not(unix))]
        {
            let _ = (a, b);
            if std::fs::canonicalize(input).ok() == std::fs::canonicalize(output).ok() {
                return Err(same());
            }
        }
    }
    Ok(())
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

/// Writes the recovered log into `out` (a file, or a `Cursor<Vec<u8>>` in tests) and returns
/// it; `output` names it in the report and in errors.
pub fn recover_into<W: Write + Seek>(
    log: &LogFile,
    out: W,
    output: &Path,
) -> Result<(RecoverReport, W), RecoverError> {
    let mcap_error = |source| RecoverError::Mcap {
        path: output.to_owned(),
        source,
    };
    let io_error = |source| {
        RecoverError::Read(crate::ReadError::Io {
            path: log.path().to_owned(),
            source,
        })
    };
    let mut report = RecoverReport {
        input: log.path().to_owned(),
        output: output.to_owned(),
        input_len: log.len(),
        cut_bytes: log.truncation().map_or(0, |t| t.cut_bytes()),
        truncated: log.truncation().is_some(),
        chunks: log.chunk_count(),
        messages: 0,
        attachments: 0,
        metadata: 0,
        damage: None,
    };
    let mut out = Some(out);
    let mut writer: Option<Writer<W>> = None;
    let mut src = log.data()?;
    let mut reader = LinearReader::new_with_options(log.stream_options());
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Err(e) => {
                report.damage = Some(format!("{e}"));
                break;
            }
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let got = read_retrying(&mut src, reader.insert(need)).map_err(io_error)?;
                reader.notify_read(got);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
        };
        let raw = data;
        if opcode == op::DATA_END {
            // The rest is the summary: the writer makes a new one.
            break;
        }
        if let Err(e) = crate::fields::check_record(opcode, raw) {
            report.damage = Some(e.to_string());
            break;
        }
        let record = match mcap::parse_record(opcode, raw) {
            Ok(r) => r,
            Err(e) => {
                report.damage = Some(format!("record with opcode {opcode:#04x}: {e}"));
                break;
            }
        };
        let w = match (&mut writer, record) {
            (None, Record::Header(h)) => {
                let opts = WriteOptions::new()
                    .compression(Some(Compression::Zstd))
                    .compression_threads(0)
                    .profile(h.profile)
                    .library(h.library);
                let out = out.take().expect("the output is taken once, at the header");
                writer = Some(opts.create(out).map_err(mcap_error)?);
                continue;
            }
            (None, _) => {
                report.damage = Some("the first record is not a header".into());
                break;
            }
            (Some(w), record) => (w, record),
        };
        match w {
            (w, Record::Schema { header, data }) => {
                w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(mcap_error)?;
            }
            (w, Record::Channel(c)) => {
                w.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )
                .map_err(mcap_error)?;
            }
            (w, Record::Message { header, data }) => {
                w.write_to_known_channel(&header, &data)
                    .map_err(mcap_error)?;
                report.messages += 1;
            }
            (w, Record::Attachment { header, data, crc }) => {
                // The CRC (0: not computed) covers the record body before it.
                let calculated = crc32fast::hash(&raw[..raw.len().saturating_sub(4)]);
                if crc != 0 && crc != calculated {
                    report.damage = Some(format!(
                        "attachment {:?}: {}",
                        header.name,
                        mcap::McapError::BadAttachmentCrc {
                            saved: crc,
                            calculated
                        }
                    ));
                    break;
                }
                w.attach(&Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .map_err(mcap_error)?;
                report.attachments += 1;
            }
            (w, Record::Metadata(m)) => {
                w.write_metadata(&m).map_err(mcap_error)?;
                report.metadata += 1;
            }
            _ => {}
        }
    }
    let Some(mut w) = writer else {
        return Err(RecoverError::NothingToRecover {
            path: log.path().to_owned(),
        });
    };
    let mut note = BTreeMap::new();
    note.insert("input".to_owned(), log.path().display().to_string());
    note.insert("input_bytes".to_owned(), report.input_len.to_string());
    note.insert("cut_bytes".to_owned(), report.cut_bytes.to_string());
    note.insert("messages".to_owned(), report.messages.to_string());
    note.insert(
        "damage".to_owned(),
        report.damage.clone().unwrap_or_else(|| "none".into()),
    );
    w.write_metadata(&Metadata {
        name: METADATA_RECOVER.to_owned(),
        metadata: note,
    })
    .map_err(mcap_error)?;
    w.finish().map_err(mcap_error)?;
    Ok((report, w.into_inner()))
}
