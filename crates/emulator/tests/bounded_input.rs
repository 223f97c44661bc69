//! Bad input to the emulator costs bounded memory and gets a clear refusal: a script client
//! that never ends its program or line is disconnected at `MAX_SCRIPT_LEN`, a dashboard
//! line over `MAX_LINE_LEN` ends the connection, and out-of-range settings are refused by name.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use peghole_emulator::{
    Emulator, EmulatorConfig, EmulatorError, FaultPlan, KinematicArm, MAX_SCRIPT_LEN,
    NetFtSettings, Ports,
};

fn emulator() -> Emulator {
    let config = EmulatorConfig {
        ports: Ports::ephemeral(),
        ..EmulatorConfig::default()
    };
    Emulator::start(
        config,
        Box::new(KinematicArm::new(0.002, KinematicArm::default_pose())),
    )
    .expect("emulator starts")
}

/// Resident set of this process, bytes (`VmRSS`, Linux).
fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("Linux /proc/self/status");
    let kib: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS in kB");
    kib * 1024
}

/// Writes `total` bytes of `fill` in 64 KiB pieces until the peer closes; returns what was
/// written before the write failed (None if all of it went through).
fn send_until_closed(stream: &mut TcpStream, fill: u8, total: usize) -> Option<usize> {
    let piece = vec![fill; 64 * 1024];
    let mut sent = 0;
    let deadline = Instant::now() + Duration::from_secs(60);
    while sent < total && Instant::now() < deadline {
        match stream.write(&piece) {
            Ok(n) => sent += n,
            Err(_) => return Some(sent),
        }
    }
    None
}

#[test]
fn an_unterminated_64_mb_program_disconnects_the_client_at_the_cap() {
    let emu = emulator();
    let before = rss_bytes();
    for (port, start) in [
        (emu.addresses().secondary, &b"def endless():\n"[..]),
        (emu.addresses().primary, &b""[..]),
    ] {
        let mut s = TcpStream::connect(port).unwrap();
        // Reading would block the writer: the port pushes robot state; drain it aside.
        let mut reader = s.try_clone().unwrap();
        let drain = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while matches!(reader.read(&mut buf), Ok(n) if n > 0) {}
        });
        s.write_all(start).unwrap();
        // A program that never says `end` (lines of `x`), or one line without a newline.
        let fill = if start.is_empty() { b'x' } else { b'\n' };
        let sent = send_until_closed(&mut s, fill, 64 << 20);
        let sent = sent.expect("the emulator closes the connection before 64 MB arrive");
        // The socket buffers hold a few MB beyond what the emulator read.
        assert!(
            sent < MAX_SCRIPT_LEN + (16 << 20),
            "sent {sent} bytes before the close"
        );
        drain.join().unwrap();
    }
    let grown = rss_bytes().saturating_sub(before);
    assert!(
        grown < 3 * MAX_SCRIPT_LEN as u64,
        "emulator RSS grew by {grown} bytes"
    );
    // The emulator still serves.
    let s = TcpStream::connect(emu.addresses().dashboard).unwrap();
    let mut greeting = String::new();
    BufReader::new(s).read_line(&mut greeting).unwrap();
    assert!(greeting.starts_with("Connected"), "{greeting:?}");
    emu.shutdown();
}

#[test]
fn a_dashboard_line_over_the_limit_ends_the_connection() {
    let emu = emulator();
    let mut s = TcpStream::connect(emu.addresses().dashboard).unwrap();
    let mut lines = BufReader::new(s.try_clone().unwrap());
    let mut greeting = String::new();
    lines.read_line(&mut greeting).unwrap();
    let sent = send_until_closed(&mut s, b'a', 64 << 20);
    assert!(sent.is_some(), "64 MB without a newline were all accepted");
    let mut rest = String::new();
    // No reply to the long line: the connection just ends.
    let n = lines.read_line(&mut rest).unwrap_or(0);
    assert_eq!(n, 0, "got {rest:?}");
    emu.shutdown();
}

#[test]
fn out_of_range_settings_are_refused_by_name() {
    let cases: [(&str, EmulatorConfig); 5] = [
        (
            "faults.ft_delay_s",
            EmulatorConfig {
                faults: FaultPlan {
                    ft_delay_s: 1e300,
                    ..FaultPlan::default()
                },
                ..EmulatorConfig::default()
            },
        ),
        (
            "faults.ft_stall_after_s",
            EmulatorConfig {
                faults: FaultPlan {
                    ft_stall_after_s: Some(f64::NAN),
                    ..FaultPlan::default()
                },
                ..EmulatorConfig::default()
            },
        ),
        (
            "faults.ft_drop_probability",
            EmulatorConfig {
                faults: FaultPlan {
                    ft_drop_probability: 1.5,
                    ..FaultPlan::default()
                },
                ..EmulatorConfig::default()
            },
        ),
        (
            "netft.rate_hz",
            EmulatorConfig {
                netft: NetFtSettings {
                    rate_hz: 0,
                    ..NetFtSettings::default()
                },
                ..EmulatorConfig::default()
            },
        ),
        (
            "netft.range",
            EmulatorConfig {
                netft: NetFtSettings {
                    range: [f64::INFINITY; 6],
                    ..NetFtSettings::default()
                },
                ..EmulatorConfig::default()
            },
        ),
    ];
    for (key, mut config) in cases {
        config.ports = Ports::ephemeral();
        let arm = KinematicArm::new(0.002, KinematicArm::default_pose());
        let e = Emulator::start(config, Box::new(arm)).expect_err("refused");
        assert!(
            matches!(&e, EmulatorError::OutOfRange { key: k, .. } if *k == key),
            "{key}: {e:?}"
        );
        assert!(e.to_string().contains(key), "{e}");
    }
    assert!(EmulatorConfig::default().validate().is_ok());
}
