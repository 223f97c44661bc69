//! Regression (fuzz finding, `mcap` target): a record whose string declares more bytes than
//! the record holds — a 24-byte header record with a 2 GiB profile — made `mcap`'s parser
//! reserve the declared length. Every string, byte array and map prefix of every record kind
//! the reader parses is now checked first (`peghole_log::fields`).
//!
//! This binary counts the largest single allocation request (a global allocator around the
//! system one) while each reader entry point runs over files with one length prefix set to
//! 2^31 − 16, in every place it occurs (data section, inside an uncompressed chunk, summary):
//! the largest request must stay below [`peghole_log::read::MAX_RECORD_LEN`], and each entry
//! point must return (an error or a value), not panic. Without the check the header case
//! requests 2 GiB.

// The counting allocator is the one unsafe thing here: it forwards to `System` unchanged.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use peghole_log::read::{LogFile, MAX_RECORD_LEN};
use peghole_log::{ReadError, recover_into};

/// The system allocator, recording the largest request.
struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

/// The tests of this binary take turns: the largest request is process-wide.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Largest = Largest;

/// The length every patched prefix declares: 2 GiB − 16.
const CRAFTED_LEN: u32 = 0x7FFF_FFF0;

/// The strings of the file below, each written once or more with its u32 length prefix.
const STRINGS: &[&str] = &[
    "profile-x",
    "library-x",
    "schema-name-x",
    "jsonschema",
    "/control/cycle",
    "channel-meta-key",
    "channel-meta-value",
    "run-x",
    "run-key-x",
    "run-value-x",
    "config.toml",
    "text/plain",
];

/// An MCAP file with every record kind that holds a string: header, schema, channel (with
/// metadata), messages in an uncompressed chunk, metadata, attachment, and a summary with
/// their indexes. No CRCs, so a patched length reaches the parser instead of a CRC check.
fn every_string_record() -> Vec<u8> {
    let cycle = a_cycle_message();
    let opts = mcap::WriteOptions::new()
        .compression(None)
        .profile("profile-x")
        .library("library-x")
        .calculate_chunk_crcs(false)
        .calculate_data_section_crc(false)
        .calculate_summary_section_crc(false)
        .calculate_attachment_crcs(false);
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    let sid = w.add_schema("schema-name-x", "jsonschema", b"{}").unwrap();
    let meta = BTreeMap::from([("channel-meta-key".into(), "channel-meta-value".into())]);
    let cid = w.add_channel(sid, "/control/cycle", "json", &meta).unwrap();
    for seq in 0..5u32 {
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time: u64::from(seq),
            publish_time: u64::from(seq),
        };
        w.write_to_known_channel(&header, &cycle).unwrap();
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "run-x".into(),
        metadata: BTreeMap::from([("run-key-x".into(), "run-value-x".into())]),
    })
    .unwrap();
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: "config.toml".into(),
        media_type: "text/plain".into(),
        data: std::borrow::Cow::Borrowed(b"[cell]"),
    })
    .unwrap();
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// A cycle message as peghole's writer encodes it (JSON).
fn a_cycle_message() -> Vec<u8> {
    let meta = peghole_log::RunMeta {
        version: "test".into(),
        ..peghole_log::RunMeta::default()
    };
    let mut w = peghole_log::LogWriter::new(Cursor::new(Vec::new()), &meta).unwrap();
    w.write(
        &peghole_log::Event::Cycle(peghole_log::CycleRecord::default()),
        0,
    )
    .unwrap();
    let bytes = w.finish(0, 0).unwrap().0.into_inner();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/control/cycle")
        .expect("a cycle message")
        .data
        .into_owned()
}

/// Byte offsets of `s` with its u32 length prefix.
fn prefixed_occurrences(bytes: &[u8], s: &str) -> Vec<usize> {
    let mut needle = (s.len() as u32).to_le_bytes().to_vec();
    needle.extend_from_slice(s.as_bytes());
    bytes
        .windows(needle.len())
        .enumerate()
        .filter(|(_, w)| *w == needle)
        .map(|(at, _)| at)
        .collect()
}

/// Every entry point `log info`, `plot`, `calibrate --from-log` and `log recover` use.
fn read_everything(bytes: Vec<u8>) -> Vec<Result<(), String>> {
    let log = match LogFile::from_bytes(bytes, Path::new("crafted.mcap")) {
        Ok(log) => log,
        Err(e) => return vec![Err(e.to_string())],
    };
    let s = |r: Result<(), ReadError>| r.map_err(|e| e.to_string());
    vec![
        s(log.info().map(drop)),
        s(log.for_each_cycle(drop)),
        s(log.run_metadata().map(drop)),
        s(log.attachment("config.toml").map(drop)),
        recover_into(&log, Cursor::new(Vec::new()), Path::new("out.mcap"))
            .map(drop)
            .map_err(|e| e.to_string()),
    ]
}

#[test]
fn no_declared_length_is_allocated_before_it_is_checked() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let clean = every_string_record();
    LARGEST.store(0, Ordering::Relaxed);
    let results = read_everything(clean.clone());
    assert!(
        results.iter().all(Result::is_ok),
        "the clean file must read: {results:?}"
    );
    let clean_largest = LARGEST.load(Ordering::Relaxed);

    let mut cases = 0;
    let mut refused = Vec::new();
    for s in STRINGS {
        let found = prefixed_occurrences(&clean, s);
        assert!(!found.is_empty(), "{s:?} is not in the file");
        for at in found {
            let mut crafted = clean.clone();
            crafted[at..at + 4].copy_from_slice(&CRAFTED_LEN.to_le_bytes());
            LARGEST.store(0, Ordering::Relaxed);
            let results = read_everything(crafted);
            let largest = LARGEST.load(Ordering::Relaxed);
            assert!(
                largest < MAX_RECORD_LEN,
                "{s:?} at byte {at} declared {CRAFTED_LEN} bytes and the reader requested \
                 {largest} at once (clean file: {clean_largest}): {results:?}"
            );
            cases += 1;
            if let Some(Err(e)) = results.iter().find(|r| r.is_err()) {
                refused.push(e.clone());
            }
        }
    }
    // Every string is in the header, a chunk or the summary; each crafted copy must be
    // refused by at least one entry point, with the record and field named.
    assert_eq!(refused.len(), cases, "{refused:#?}");
    assert!(
        refused
            .iter()
            .any(|e| e.contains("header record: its profile declares 2147483632 bytes")),
        "{refused:#?}"
    );
    println!("{cases} crafted files, largest clean request {clean_largest} bytes");
}

/// The fuzz input's shape, built from a real peghole log: its header record's profile
/// length set to 2^31 (the file itself is otherwise intact).
#[test]
fn a_peghole_log_whose_header_declares_a_2_gib_profile_is_refused() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let meta = peghole_log::RunMeta {
        version: "test".into(),
        ..peghole_log::RunMeta::default()
    };
    let w = peghole_log::LogWriter::new(Cursor::new(Vec::new()), &meta).unwrap();
    let mut bytes = w.finish(0, 0).unwrap().0.into_inner();
    // Magic (8), opcode (1), record length (8), then the profile's u32 length.
    assert_eq!(bytes[8], 0x01, "the first record is the header");
    bytes[17..21].copy_from_slice(&0x8000_0000u32.to_le_bytes());
    LARGEST.store(0, Ordering::Relaxed);
    let e = LogFile::from_bytes(bytes, Path::new("fuzz.mcap"))
        .and_then(|log| log.info().map(drop))
        .unwrap_err();
    assert!(LARGEST.load(Ordering::Relaxed) < MAX_RECORD_LEN);
    assert!(
        e.to_string()
            .contains("fuzz.mcap: header record: its profile declares 2147483648 bytes"),
        "{e}"
    );
}

/// The fuzz inputs themselves (`tests/data/`): a header declaring a 2 GiB profile; a summary
/// chunk index whose 14-byte map of 10-byte entries made mcap read on into the next field and
/// take its 2 GiB compression-string length from there; an uncompressed chunk whose record
/// runs past the chunk; a chunk in the summary section; a chunk cut by the end of the file
/// whose first record runs past the chunk; an attachment index longer than its attachment.
/// Each is refused with the record and field named, no entry point
/// panics, and no allocation reaches [`MAX_RECORD_LEN`].
#[test]
fn the_fuzz_inputs_are_refused_without_a_large_allocation() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for (file, expected) in [
        (
            "fuzz_header_profile.mcap",
            "header record: its profile declares 2147483648 bytes",
        ),
        (
            "fuzz_chunk_index_map.mcap",
            "chunk index record: its message index offsets declares 20 bytes, but only 14",
        ),
        // Found by the log_recover target: an uncompressed chunk whose inner record runs past
        // the chunk; mcap's linear reader subtracted its length from what was left unchecked
        // (an overflow panic in this, the test profile).
        (
            "fuzz_uncompressed_chunk_record.mcap",
            "chunk record: its inner record declares",
        ),
        // A chunk in the summary section, holding a channel whose topic declares 3.5 GB: mcap's
        // summary reader descends into chunks.
        (
            "fuzz_chunk_in_summary.mcap",
            "a chunk record at byte 6205 lies in the summary section",
        ),
        // Found by the mcap target: an uncompressed chunk that declares 413 bytes in a
        // 194-byte file (the end magic in place), its first record 55 bytes in 12 bytes of
        // records; mcap streams the chunk's records before it knows the chunk is cut.
        (
            "fuzz_chunk_past_the_file.mcap",
            "chunk record: its inner record declares 55 bytes, but only 12",
        ),
        // Found by the mcap target: an attachment index one byte longer than the attachment
        // it points at; mcap parses the 62-byte body the record declares, which has no room
        // for its CRC, and sliced out of bounds.
        (
            "fuzz_attachment_index_longer.mcap",
            "attachment record: its CRC declares 4 bytes, but only 3",
        ),
    ] {
        let bytes = std::fs::read(data.join(file)).unwrap();
        LARGEST.store(0, Ordering::Relaxed);
        let results = read_everything(bytes);
        assert!(
            LARGEST.load(Ordering::Relaxed) < MAX_RECORD_LEN,
            "{file}: {results:?}"
        );
        assert!(
            results
                .iter()
                .any(|r| r.as_ref().is_err_and(|e| e.contains(expected))),
            "{file}: {results:?}"
        );
    }
}

/// Found by the `mcap` and `log_recover` targets: files cut inside their first record, a chunk
/// that runs past the end with a record longer than the chunk's records. Every read stops at
/// the cut, so nothing of the chunk is read; the header lookup for `info`'s library once read
/// on through mcap's linear reader and overflowed (finding 3's subtraction, in another entry
/// point). Each opens as truncated with nothing complete, and no entry point panics.
#[test]
fn a_file_cut_inside_its_first_chunk_reads_as_empty_and_truncated() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for file in [
        "fuzz_cut_file_starting_with_a_chunk.mcap",
        "fuzz_cut_file_starting_with_a_chunk_2.mcap",
    ] {
        let bytes = std::fs::read(data.join(file)).unwrap();
        let len = bytes.len() as u64;
        let log = LogFile::from_bytes(bytes.clone(), Path::new(file)).unwrap();
        let info = log.info().unwrap();
        let cut = info.truncated.as_ref().expect("opens as truncated");
        assert_eq!((cut.complete_len, cut.chunks, cut.file_len), (8, 0, len));
        assert_eq!((info.message_count, info.library.as_str()), (0, ""));
        LARGEST.store(0, Ordering::Relaxed);
        let results = read_everything(bytes);
        assert!(
            LARGEST.load(Ordering::Relaxed) < MAX_RECORD_LEN,
            "{file}: {results:?}"
        );
    }
}
