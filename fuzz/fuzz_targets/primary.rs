//! The primary/secondary interface (TCP 30001/30002): version message and robot state.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::primary::{RobotState, VersionMessage};

fuzz_target!(|data: &[u8]| {
    let _ = VersionMessage::decode(data);
    let _ = RobotState::decode(data);
});
