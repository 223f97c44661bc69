//! Never-panic properties of the log's decoders: the CDR wrench and the MCAP reader, on
//! arbitrary bytes, on a valid log with bytes flipped, cut or its CRCs left intact, and on an
//! uncompressed file without CRCs with bytes overwritten or cut.

use std::io::Cursor;
use std::path::Path;

use peghole_log::read::LogFile;
use peghole_log::{
    CycleRecord, Event, LogWriter, RunMeta, decode_wrench_stamped, encode_wrench_stamped,
};
use proptest::prelude::*;

fn valid_log() -> Vec<u8> {
    let meta = RunMeta {
        version: "test".into(),
        ..RunMeta::default()
    };
    let mut w = LogWriter::new(Cursor::new(Vec::new()), &meta).unwrap();
    for cycle in 0..50 {
        let rec = CycleRecord {
            cycle,
            time_s: cycle as f64 * 0.002,
            ..CycleRecord::default()
        };
        w.write(&Event::Cycle(rec), 0).unwrap();
    }
    w.finish(0, 0).unwrap().0.into_inner()
}

/// An MCAP file with uncompressed chunks and no CRCs, so a flipped byte reaches the record
/// parsers instead of a CRC check (where the fuzzer found mcap's unchecked inner-record
/// lengths): schema, channel with metadata, messages, metadata, attachment, summary.
fn plain_file() -> Vec<u8> {
    let opts = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(400))
        .calculate_chunk_crcs(false)
        .calculate_data_section_crc(false)
        .calculate_summary_section_crc(false)
        .calculate_attachment_crcs(false);
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    let sid = w
        .add_schema("peghole.ControlCycle", "jsonschema", b"{}")
        .unwrap();
    let meta = std::collections::BTreeMap::from([("k".to_owned(), "v".to_owned())]);
    let cid = w.add_channel(sid, "/control/cycle", "json", &meta).unwrap();
    for seq in 0..20u32 {
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time: u64::from(seq),
            publish_time: u64::from(seq),
        };
        w.write_to_known_channel(&header, b"{\"cycle\":1}").unwrap();
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "run".into(),
        metadata: meta,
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

fn read_everything(bytes: Vec<u8>) {
    if let Ok(f) = LogFile::from_bytes(bytes, Path::new("p.mcap")) {
        let _ = f.info();
        let _ = f.cycles();
        let _ = f.calib_samples();
        let _ = f.phase_names();
        let _ = f.attachment("config.toml");
        let _ = f.run_metadata();
        let _ = peghole_log::recover_into(&f, Cursor::new(Vec::new()), Path::new("out.mcap"));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn cdr_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = decode_wrench_stamped(&bytes);
    }

    #[test]
    fn mutated_cdr_never_panics(flips in prop::collection::vec((any::<usize>(), 1u8..), 1..6), cut in any::<usize>()) {
        let mut b = Vec::new();
        encode_wrench_stamped(7, "ft_sensor", &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut b);
        let n = b.len();
        for (i, x) in &flips { b[i % n] ^= x; }
        let _ = decode_wrench_stamped(&b);
        let _ = decode_wrench_stamped(&b[..cut % (n + 1)]);
    }

    #[test]
    fn mcap_reader_never_panics_on_arbitrary_bytes(tail in prop::collection::vec(any::<u8>(), 0..400)) {
        // With the magic at both ends, so the reader gets past its first checks.
        let mut b = mcap::MAGIC.to_vec();
        b.extend_from_slice(&tail);
        b.extend_from_slice(mcap::MAGIC);
        read_everything(b);
        read_everything(tail);
    }

    #[test]
    fn mcap_reader_never_panics_on_a_mutated_log(flips in prop::collection::vec((any::<usize>(), 1u8..), 1..6), cut in any::<usize>()) {
        let mut b = valid_log();
        let n = b.len();
        for (i, x) in &flips { b[i % n] ^= x; }
        read_everything(b.clone());
        let mut cut_b = b[..cut % (n + 1)].to_vec();
        cut_b.extend_from_slice(mcap::MAGIC);
        read_everything(cut_b);
    }

    #[test]
    fn mcap_reader_never_panics_on_a_mutated_uncompressed_file(flips in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6), cut in any::<usize>()) {
        let mut b = plain_file();
        let n = b.len();
        for (i, x) in &flips { b[i % n] = *x; }
        read_everything(b.clone());
        read_everything(b[..cut % (n + 1)].to_vec());
    }
}
