//! The checks of a log's records made before mcap parses them, each for a fuzz finding.
//!
//! mcap's readers trust the lengths a file declares: a record, a chunk, a string inside a
//! record, an index entry. A crafted file turned such a length into an overflow panic, a reader
//! running past a chunk, or an allocation of gigabytes. So every record mcap will parse is first
//! walked here, reading opcodes and length fields only (nothing allocated beyond
//! [`MAX_RECORD_LEN`]): a truncated file's top-level records (to find its complete prefix), the
//! header, the records inside every uncompressed chunk, the summary section, and the spans the
//! summary's indexes point at. Record fields are checked by [`crate::fields`]. A record that
//! fails is reported as a [`ReadError`] naming the record and lengths; one this walk cannot
//! judge (it runs past the end of the file) is left to mcap, which refuses it itself.

use std::fs::File;
use std::io::{BufReader, Cursor, Read, SeekFrom};

use mcap::MAGIC;
use mcap::records::op;

use super::{
    FOOTER_AND_MAGIC_LEN, LogFile, MAX_RECORD_LEN, OPCODE_AND_LEN, ReadSeek, Source, Truncation,
};
use crate::error::ReadError;
use crate::fields::{FieldError, check_record};

/// Attachments a truncated file's walk lists (peghole writes two); later ones are skipped.
const MAX_TRUNCATED_ATTACHMENTS: usize = 256;

impl LogFile {
    /// Walks the top-level records of a file without end magic from the start, reading only
    /// each record's opcode and length (and an attachment's name), until a record runs past
    /// the end of the file or fewer bytes than a record header are left.
    pub(super) fn walk_records(&self) -> Result<Truncation, ReadError> {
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
    pub(super) fn check_header(&self, r: &mut dyn ReadSeek) -> Result<(), ReadError> {
        match self.header_body(r)? {
            Some(body) => check_record(op::HEADER, &body).map_err(|e| self.bad_field(e)),
            None => Ok(()),
        }
    }

    /// The body of the first record, if it is a header that fits in the file and under
    /// [`MAX_RECORD_LEN`]. Read by its own length, not by mcap's linear reader, which would
    /// stream the records of a chunk in its place before knowing that the chunk fits.
    pub(super) fn header_body(&self, r: &mut dyn ReadSeek) -> Result<Option<Vec<u8>>, ReadError> {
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
    pub(super) fn check_uncompressed_chunks(&self, end: u64) -> Result<(), ReadError> {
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

    /// Walks the records mcap's summary reader will parse and checks their fields
    /// ([`crate::fields`]) first, and refuses a chunk record there (that reader would descend
    /// into it). That reader goes from the footer's summary start record by
    /// record through the footer to the end of the file, so this walk does too: it stops at
    /// the footer record, at a record over [`MAX_RECORD_LEN`] or past the end of the file
    /// (which the summary reader refuses without parsing), or at a summary start that is not
    /// in the file (the same).
    pub(super) fn check_summary_fields(&self, r: &mut dyn ReadSeek) -> Result<(), ReadError> {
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
    pub(super) fn check_indexes(&self) -> Result<(), ReadError> {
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
}

/// A record's opcode and body length.
fn read_record_head(r: &mut dyn Read) -> std::io::Result<(u8, u64)> {
    let mut head = [0u8; OPCODE_AND_LEN as usize];
    r.read_exact(&mut head)?;
    let len = u64::from_le_bytes(head[1..].try_into().expect("8 length bytes"));
    Ok((head[0], len))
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
