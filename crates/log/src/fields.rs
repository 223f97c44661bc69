//! The length prefixes inside an MCAP record, checked against the record before `mcap` parses
//! it.
//!
//! `mcap`'s record parser (0.26, through binrw) reserves a string's declared length before it
//! reads the string, so a 24-byte header record that declares a 2 GiB profile string costs
//! 2 GiB of address space — found by the `mcap` fuzz target; under an address-space limit that
//! is an abort, not an error. Every record the reader parses — top-level, inside a chunk, in
//! the summary, or read out on its own through an index — is first walked here: each string,
//! byte array and map must fit in what is left of the record, and a fixed-size field must be
//! there at all. The walk reads the record in place and allocates nothing.
//!
//! The layouts are the MCAP specification's (records of opcodes 0x01–0x0F), walked the way
//! mcap's parser reads them — a map is read entry by entry while short of its length, so a
//! length that is not a whole number of entries is refused here (the second fuzz finding: a
//! chunk index whose 14-byte map of 10-byte entries made mcap read on into the next field and
//! take a 2 GiB string length from there). A record of an unknown opcode is left to the
//! caller (mcap keeps it as raw bytes).

use mcap::records::op;

/// A record whose field does not fit in it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{record} record: its {field} declares {declared} bytes, but only {available} remain in the \
     record"
)]
pub struct FieldError {
    /// The kind of record (`header`, `channel`, …).
    pub record: &'static str,
    /// The field whose length does not fit.
    pub field: &'static str,
    /// The bytes the field needs (its declared length, or its fixed size).
    pub declared: u64,
    /// The bytes left in the record where the field starts.
    pub available: u64,
}

/// One field of a record layout.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size integers, this many bytes in all.
    Fixed(usize, &'static str),
    /// A string: u32 length, then the bytes.
    Str(&'static str),
    /// A byte array with a u32 length.
    Bytes32(&'static str),
    /// A byte array with a u64 length.
    Bytes64(&'static str),
    /// A map of strings to strings: u32 length in bytes, then key and value strings.
    StrMap(&'static str),
    /// A map or array of entries of this many bytes: u32 length in bytes, then the entries.
    /// The length must be a whole number of entries: mcap's parser reads entries while it is
    /// short of the length, so a partial last entry would run into the next field and the
    /// fields after it would be parsed from other offsets than the ones checked here.
    FixedMap(&'static str, usize),
}

use Field::{Bytes32, Bytes64, Fixed, FixedMap, Str, StrMap};

/// The kind and layout of the records with a known opcode; the bytes after the last field
/// are the record's payload (a message's data) or ignored.
fn layout(opcode: u8) -> Option<(&'static str, &'static [Field])> {
    Some(match opcode {
        op::HEADER => ("header", &[Str("profile"), Str("library")]),
        op::FOOTER => ("footer", &[Fixed(20, "summary offsets and CRC")]),
        op::SCHEMA => (
            "schema",
            &[
                Fixed(2, "id"),
                Str("name"),
                Str("encoding"),
                Bytes32("data"),
            ],
        ),
        op::CHANNEL => (
            "channel",
            &[
                Fixed(4, "ids"),
                Str("topic"),
                Str("message encoding"),
                StrMap("metadata"),
            ],
        ),
        op::MESSAGE => ("message", &[Fixed(22, "header")]),
        op::CHUNK => (
            "chunk",
            &[
                Fixed(28, "times, size and CRC"),
                Str("compression"),
                Bytes64("records"),
            ],
        ),
        op::MESSAGE_INDEX => (
            "message index",
            &[Fixed(2, "channel id"), FixedMap("entries", 16)],
        ),
        op::CHUNK_INDEX => (
            "chunk index",
            &[
                Fixed(32, "times and offsets"),
                FixedMap("message index offsets", 10),
                Fixed(8, "message index length"),
                Str("compression"),
                Fixed(16, "sizes"),
            ],
        ),
        op::ATTACHMENT => (
            "attachment",
            &[
                Fixed(16, "times"),
                Str("name"),
                Str("media type"),
                Bytes64("data"),
                Fixed(4, "CRC"),
            ],
        ),
        op::ATTACHMENT_INDEX => (
            "attachment index",
            &[
                Fixed(40, "offsets and times"),
                Str("name"),
                Str("media type"),
            ],
        ),
        op::STATISTICS => (
            "statistics",
            &[
                Fixed(42, "counts and times"),
                FixedMap("channel message counts", 10),
            ],
        ),
        op::METADATA => ("metadata", &[Str("name"), StrMap("metadata")]),
        op::METADATA_INDEX => (
            "metadata index",
            &[Fixed(16, "offset and length"), Str("name")],
        ),
        op::SUMMARY_OFFSET => ("summary offset", &[Fixed(17, "group")]),
        op::DATA_END => ("data end", &[Fixed(4, "CRC")]),
        _ => return None,
    })
}

/// Checks that every field of a record of `opcode` fits in `body` (the record without its
/// opcode and length). Records of unknown opcodes pass.
pub fn check_record(opcode: u8, body: &[u8]) -> Result<(), FieldError> {
    let Some((record, fields)) = layout(opcode) else {
        return Ok(());
    };
    let mut rest = body;
    for field in fields {
        rest = match *field {
            Fixed(n, name) => take(record, name, rest, n as u64)?.1,
            Str(name) | Bytes32(name) => take_prefixed32(record, name, rest)?.1,
            FixedMap(name, entry) => {
                let (map, after) = take_prefixed32(record, name, rest)?;
                if map.len() % entry != 0 {
                    return Err(FieldError {
                        record,
                        field: name,
                        declared: map.len().next_multiple_of(entry) as u64,
                        available: map.len() as u64,
                    });
                }
                after
            }
            Bytes64(name) => {
                let (len, after) = take(record, name, rest, 8)?;
                let len = u64::from_le_bytes(len.try_into().expect("8 bytes"));
                take(record, name, after, len)?.1
            }
            StrMap(name) => {
                let (mut map, after) = take_prefixed32(record, name, rest)?;
                while !map.is_empty() {
                    map = take_prefixed32(record, name, map)?.1;
                    map = take_prefixed32(record, name, map)?.1;
                }
                after
            }
        };
    }
    Ok(())
}

/// Checks a whole record as an index points at it: opcode, u64 length, body.
///
/// mcap splits the bytes an index points at by the record's own length, not the index's, so
/// the body checked is the one that length declares (a sixth fuzz finding: an attachment
/// index one byte longer than the attachment it points at had the 63 bytes it spans checked,
/// while mcap parsed the 62 the record declares, too short for its CRC, and sliced out of
/// bounds).
/// A record longer than the bytes indexed is refused; one shorter leaves bytes after it,
/// which mcap refuses as a bad index.
pub fn check_framed_record(record: &[u8]) -> Result<(), FieldError> {
    match record {
        [opcode, l0, l1, l2, l3, l4, l5, l6, l7, body @ ..] => {
            let declared = u64::from_le_bytes([*l0, *l1, *l2, *l3, *l4, *l5, *l6, *l7]);
            let (own, _) = take("indexed", "record", body, declared)?;
            check_record(*opcode, own)
        }
        _ => Err(FieldError {
            record: "indexed",
            field: "opcode and length",
            declared: 9,
            available: record.len() as u64,
        }),
    }
}

/// Splits `n` bytes off the front of `bytes`.
fn take<'a>(
    record: &'static str,
    field: &'static str,
    bytes: &'a [u8],
    n: u64,
) -> Result<(&'a [u8], &'a [u8]), FieldError> {
    match usize::try_from(n) {
        Ok(n) if n <= bytes.len() => Ok(bytes.split_at(n)),
        _ => Err(FieldError {
            record,
            field,
            declared: n,
            available: bytes.len() as u64,
        }),
    }
}

/// Splits a u32-length-prefixed field off the front of `bytes`: (its contents, the rest).
fn take_prefixed32<'a>(
    record: &'static str,
    field: &'static str,
    bytes: &'a [u8],
) -> Result<(&'a [u8], &'a [u8]), FieldError> {
    let (len, after) = take(record, field, bytes, 4)?;
    let len = u32::from_le_bytes(len.try_into().expect("4 bytes"));
    take(record, field, after, u64::from(len))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn a_header_that_fits_passes_and_an_oversized_string_is_named() {
        let mut body = string("ros2");
        body.extend(string("peghole"));
        assert_eq!(check_record(op::HEADER, &body), Ok(()));

        // The fuzz finding: a 2 GiB profile inside a 24-byte record.
        let mut crafted = 0x8000_0000u32.to_le_bytes().to_vec();
        crafted.extend([0; 20]);
        let e = check_record(op::HEADER, &crafted).unwrap_err();
        assert_eq!(
            (e.record, e.field, e.declared, e.available),
            ("header", "profile", 0x8000_0000, 20)
        );
        assert!(
            e.to_string().contains("profile declares 2147483648 bytes"),
            "{e}"
        );
    }

    #[test]
    fn map_entries_are_checked_inside_the_map() {
        let mut map = string("key");
        map.extend(0xFFFF_FFFFu32.to_le_bytes()); // a value that claims 4 GiB
        let mut body = vec![1, 0, 1, 0];
        body.extend(string("/control/cycle"));
        body.extend(string("json"));
        body.extend((map.len() as u32).to_le_bytes());
        body.extend(&map);
        let e = check_record(op::CHANNEL, &body).unwrap_err();
        assert_eq!((e.record, e.field), ("channel", "metadata"));

        // The map's own length past the record.
        let mut body = vec![1, 0, 1, 0];
        body.extend(string("/t"));
        body.extend(string("json"));
        body.extend(1000u32.to_le_bytes());
        assert_eq!(check_record(op::CHANNEL, &body).unwrap_err().declared, 1000);
    }

    /// An attachment body up to its data: times, name `config`, media type `text/plain`,
    /// the data length `data_len`.
    fn attachment_up_to_data(data_len: u64) -> Vec<u8> {
        let mut body = vec![0; 16];
        body.extend(string("config"));
        body.extend(string("text/plain"));
        body.extend(data_len.to_le_bytes());
        body
    }

    #[test]
    fn missing_fixed_fields_and_u64_lengths_are_refused() {
        // An attachment whose data length runs past the record (and leaves no CRC).
        let mut body = attachment_up_to_data(3);
        body.extend(b"abc");
        let e = check_record(op::ATTACHMENT, &body).unwrap_err();
        assert_eq!((e.field, e.declared, e.available), ("CRC", 4, 0));
        body.extend([0; 4]);
        assert_eq!(check_record(op::ATTACHMENT, &body), Ok(()));
        body[16 + 10 + 14 + 7] = 0xFF; // the data length's top byte
        assert_eq!(
            check_record(op::ATTACHMENT, &body).unwrap_err().field,
            "data"
        );

        assert!(check_record(op::MESSAGE, &[0; 21]).is_err());
        assert_eq!(check_record(op::MESSAGE, &[0; 22]), Ok(()));
        assert_eq!(check_record(0x80, &[]), Ok(()), "unknown opcodes pass");
        assert!(check_framed_record(&[op::FOOTER, 0, 0]).is_err());
    }

    #[test]
    fn a_framed_record_is_checked_by_its_own_length() {
        // The sixth fuzz finding's shape: the index spans one byte more than the attachment
        // declares, and that byte would have served as the last byte of its CRC.
        let mut body = attachment_up_to_data(0);
        body.extend([0; 3]);
        let mut framed = vec![op::ATTACHMENT];
        framed.extend((body.len() as u64).to_le_bytes());
        framed.extend(&body);
        framed.push(0);
        let e = check_framed_record(&framed).unwrap_err();
        assert_eq!((e.field, e.declared, e.available), ("CRC", 4, 3));
        // A record that declares more than the bytes indexed.
        framed[1..9].copy_from_slice(&(body.len() as u64 + 2).to_le_bytes());
        let e = check_framed_record(&framed).unwrap_err();
        assert_eq!((e.record, e.field), ("indexed", "record"));
        // Declared and indexed agree, CRC whole.
        framed[1..9].copy_from_slice(&(body.len() as u64 + 1).to_le_bytes());
        assert_eq!(check_framed_record(&framed), Ok(()));
    }

    #[test]
    fn a_map_of_fixed_entries_must_hold_whole_entries() {
        // The second fuzz finding's shape: a chunk index whose 14-byte offsets map holds one
        // 10-byte entry and a part of another.
        let index = |map_len: u32| {
            let mut body = vec![0; 32];
            body.extend(map_len.to_le_bytes());
            body.extend(vec![0; map_len as usize]);
            body.extend([0; 8]);
            body.extend(string("zstd"));
            body.extend([0; 16]);
            body
        };
        assert_eq!(check_record(op::CHUNK_INDEX, &index(20)), Ok(()));
        let e = check_record(op::CHUNK_INDEX, &index(14)).unwrap_err();
        assert_eq!(
            (e.field, e.declared, e.available),
            ("message index offsets", 20, 14)
        );
        let message_index = [&[0, 0][..], &8u32.to_le_bytes(), &[0; 8]].concat();
        assert!(check_record(op::MESSAGE_INDEX, &message_index).is_err());
    }
}
