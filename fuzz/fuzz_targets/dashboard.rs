//! Dashboard server (TCP 29999): commands the emulator parses, replies the client parses.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::dashboard::{DashboardCommand, RobotMode, SafetyMode, reply_is_true};

fuzz_target!(|data: &[u8]| {
    let line = String::from_utf8_lossy(data);
    let _ = DashboardCommand::parse(&line);
    let _ = RobotMode::parse_reply(&line);
    let _ = SafetyMode::parse_reply(&line);
    let _ = reply_is_true(&line);
});
