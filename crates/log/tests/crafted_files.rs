//! Crafted files: lengths that lie, truncated records, bad CRCs. Each gives a `ReadError`
//! naming the problem — never a panic, never an allocation of the declared size (a 2^40-byte
//! allocation would abort the test process).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use peghole_log::read::LogFile;
use peghole_log::{CycleRecord, Event, LogWriter, ReadError, RunMeta};

const OP_CHUNK: u8 = 0x06;
const OP_DATA_END: u8 = 0x0f;
const OP_CHUNK_INDEX: u8 = 0x08;
const TERA: u64 = 1 << 40;

/// A peghole log (zstd chunks) with `cycles` cycle records.
fn peghole_log(cycles: u64) -> Vec<u8> {
    let meta = RunMeta {
        version: "test".into(),
        ..RunMeta::default()
    };
    let mut w = LogWriter::new(Cursor::new(Vec::new()), &meta).unwrap();
    for cycle in 0..cycles {
        let rec = CycleRecord {
            cycle,
            time_s: cycle as f64 * 0.002,
            ..CycleRecord::default()
        };
        w.write(&Event::Cycle(rec), 0).unwrap();
    }
    w.finish(0, 0).unwrap().0.into_inner()
}

/// An uncompressed MCAP file with JSON cycle messages, so byte offsets are predictable.
fn plain_log() -> Vec<u8> {
    let opts = mcap::WriteOptions::new().compression(None);
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    let sid = w
        .add_schema("peghole.ControlCycle", "jsonschema", b"{}")
        .unwrap();
    let cid = w
        .add_channel(sid, "/control/cycle", "json", &BTreeMap::new())
        .unwrap();
    for seq in 0..10u32 {
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time: u64::from(seq),
            publish_time: u64::from(seq),
        };
        w.write_to_known_channel(&header, format!(r#"{{"cycle":{seq}}}"#).as_bytes())
            .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// Byte offsets of the top-level records with `opcode` (walking records from the magic).
fn records(bytes: &[u8], opcode: u8) -> Vec<usize> {
    let mut at = 8;
    let mut found = Vec::new();
    while at + 9 <= bytes.len() - 8 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == opcode {
            found.push(at);
        }
        at += 9 + len;
    }
    found
}

fn set_u64(bytes: &mut [u8], at: usize, v: u64) {
    bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

fn open(bytes: Vec<u8>) -> Result<LogFile, ReadError> {
    LogFile::from_bytes(bytes, Path::new("crafted.mcap"))
}

/// Opens and reads everything `log info`, `plot` and `calibrate --from-log` read.
fn read_all(bytes: Vec<u8>) -> Result<(), ReadError> {
    let f = open(bytes)?;
    f.info()?;
    f.cycles()?;
    f.attachment("config.toml")?;
    Ok(())
}

#[test]
fn a_chunk_that_declares_2_pow_40_bytes_is_refused() {
    for bytes in [peghole_log(500), plain_log()] {
        let chunk = records(&bytes, OP_CHUNK)[0];
        // The chunk record's own length.
        let mut b = bytes.clone();
        set_u64(&mut b, chunk + 1, TERA);
        let e = read_all(b).unwrap_err();
        assert!(matches!(e, ReadError::Corrupt { .. }), "{e:?}");
        // Its uncompressed size (chunk body: start time, end time, uncompressed size).
        let mut b = bytes.clone();
        set_u64(&mut b, chunk + 9 + 16, TERA);
        let e = read_all(b).unwrap_err();
        assert!(
            matches!(e, ReadError::Corrupt { .. } | ReadError::BadMessage { .. }),
            "{e:?}"
        );
        // Its compressed size (after the uncompressed CRC and the compression string).
        let mut b = bytes.clone();
        let clen = u32::from_le_bytes(b[chunk + 9 + 28..chunk + 9 + 32].try_into().unwrap());
        set_u64(&mut b, chunk + 9 + 32 + clen as usize, TERA);
        let e = read_all(b).unwrap_err();
        assert!(matches!(e, ReadError::Corrupt { .. }), "{e:?}");
    }
}

#[test]
fn a_chunk_index_past_the_end_of_the_file_is_refused_at_open() {
    let bytes = peghole_log(500);
    let index = *records(&bytes, OP_CHUNK_INDEX)
        .first()
        .expect("a chunk index");
    // Chunk index body: start time, end time, chunk start offset, chunk length.
    let mut b = bytes.clone();
    set_u64(&mut b, index + 9 + 24, TERA);
    let e = open(b).err().expect("refused");
    assert!(
        matches!(
            e,
            ReadError::BadLength {
                what: "chunk",
                length: TERA,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("declares 1099511627776 bytes"),
        "{e}"
    );
    let mut b = bytes;
    set_u64(&mut b, index + 9 + 16, u64::MAX - 1);
    let e = open(b).err().expect("refused");
    assert!(matches!(e, ReadError::BadLength { .. }), "{e:?}");
}

#[test]
fn a_message_record_that_declares_2_pow_40_bytes_is_refused() {
    let mut b = plain_log();
    let chunk = records(&b, OP_CHUNK)[0];
    let clen = u32::from_le_bytes(b[chunk + 9 + 28..chunk + 9 + 32].try_into().unwrap());
    // The first record inside the uncompressed chunk: opcode, then its length.
    let first = chunk + 9 + 32 + clen as usize + 8;
    set_u64(&mut b, first + 1, TERA);
    let e = read_all(b).unwrap_err();
    // Refused at open: the record does not fit in its uncompressed chunk (read.rs,
    // `check_uncompressed_chunks`), before mcap's linear reader sees it.
    assert!(
        matches!(
            &e,
            ReadError::BadField { problem, .. }
                if problem.record == "chunk"
                    && problem.field == "inner record"
                    && problem.declared == TERA + 9
        ),
        "{e:?}"
    );
}

#[test]
fn truncated_records_with_the_end_magic_put_back_are_an_error() {
    let bytes = peghole_log(500);
    let step = bytes.len() / 41;
    for cut in (16..bytes.len() - 8).step_by(step) {
        let mut b = bytes[..cut].to_vec();
        b.extend_from_slice(mcap::MAGIC);
        assert!(read_all(b).is_err(), "cut at {cut} read as a whole file");
    }
}

#[test]
fn bad_crcs_are_reported() {
    // A message byte inside an uncompressed chunk: the chunk CRC.
    let mut b = plain_log();
    let i = b
        .windows(9)
        .position(|w| w == br#"{"cycle":"#)
        .expect("a cycle message");
    b[i + 9] = b'7';
    let e = read_all(b).unwrap_err();
    assert!(
        matches!(
            &e,
            ReadError::Corrupt {
                source: mcap::McapError::BadChunkCrc { .. },
                ..
            }
        ),
        "{e:?}"
    );
    // The data-section CRC in the DataEnd record.
    let mut b = peghole_log(100);
    let data_end = records(&b, OP_DATA_END)[0];
    b[data_end + 9] ^= 0x55;
    let e = read_all(b).unwrap_err();
    assert!(
        matches!(
            &e,
            ReadError::Corrupt {
                source: mcap::McapError::BadDataCrc { .. },
                ..
            }
        ),
        "{e:?}"
    );
}
