//! A large log is read in memory independent of its size: the reader streams it.
//!
//! One test in its own binary, so the process's peak RSS (`VmHWM`) is this test's. The file
//! is `PEGHOLE_LARGE_LOG_MB` MiB (default 1024), written uncompressed with 64 KiB messages so
//! it is generated at disk speed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;

use peghole_log::read::LogFile;

/// Peak resident set of this process, bytes (Linux `/proc/self/status`).
fn peak_rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("Linux /proc/self/status");
    let line = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .expect("VmHWM in /proc/self/status");
    let kib: u64 = line
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .expect("VmHWM value in kB");
    kib * 1024
}

#[test]
fn a_1_gib_log_is_read_in_bounded_memory() {
    let mib: u64 = std::env::var("PEGHOLE_LARGE_LOG_MB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1024);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("large.mcap");
    let message = vec![0x5a_u8; 64 * 1024];
    let messages = mib * 16;
    {
        let opts = mcap::WriteOptions::new().compression(None);
        let mut w = opts
            .create(BufWriter::new(File::create(&path).unwrap()))
            .unwrap();
        let sid = w.add_schema("foxglove.Log", "protobuf", b"").unwrap();
        let cid = w
            .add_channel(sid, "/log", "protobuf", &BTreeMap::new())
            .unwrap();
        for seq in 0..messages {
            let header = mcap::records::MessageHeader {
                channel_id: cid,
                sequence: seq as u32,
                log_time: seq,
                publish_time: seq,
            };
            w.write_to_known_channel(&header, &message).unwrap();
        }
        w.finish().unwrap();
    }
    let len = std::fs::metadata(&path).unwrap().len();
    assert!(len >= mib << 20, "wrote {len} bytes");
    let before = peak_rss_bytes();
    let info = LogFile::open(&path).unwrap().info().unwrap();
    assert_eq!(info.message_count, messages);
    let after = peak_rss_bytes();
    // The reader holds one chunk (the writer's default chunk size, 768 KiB) and its read
    // buffer; 64 MiB of growth is far above that and far below a 1 GiB file.
    let grown = after.saturating_sub(before);
    eprintln!(
        "file {} MiB, peak RSS {} MiB before reading, {} MiB after (+{} MiB)",
        len >> 20,
        before >> 20,
        after >> 20,
        grown >> 20
    );
    assert!(
        grown < 64 << 20,
        "reading grew the peak RSS by {grown} bytes"
    );
    assert!(after < 200 << 20, "peak RSS {after} bytes");
}
