//! Never-panic properties for the decoders `codec_props.rs` does not cover: the primary
//! interface, READCALINFO, the `/netftapi2.xml` page and its HTTP reply, dashboard replies.
//! Arbitrary bytes, and valid messages with bytes flipped, give `Ok` or an error.

use peghole_ur_io::dashboard::{DashboardCommand, RobotMode, SafetyMode, reply_is_true};
use peghole_ur_io::netft::{
    CalInfo, FtStatus, NetFtPage, parse_http_reply, parse_netftapi2, render_netftapi2,
};
use peghole_ur_io::primary::{JointData, RobotState, VersionMessage};
use proptest::prelude::*;

fn valid_state() -> Vec<u8> {
    let mut out = Vec::new();
    RobotState {
        mode: peghole_ur_io::primary::RobotModeData {
            timestamp_us: 1,
            connected: true,
            real_robot_enabled: true,
            power_on: true,
            emergency_stopped: false,
            protective_stopped: false,
            program_running: true,
            program_paused: false,
            robot_mode: 7,
            control_mode: 0,
            target_speed_fraction: 1.0,
            speed_scaling: 1.0,
            target_speed_fraction_limit: 1.0,
        },
        joints: JointData::default(),
        tcp_pose: [0.4, -0.1, 0.3, 0.0, 3.0, 0.0],
        tcp_offset: [0.0; 6],
        masterboard: Default::default(),
    }
    .encode(&mut out);
    out
}

fn page() -> String {
    render_netftapi2(&NetFtPage {
        product_name: "Net F/T".into(),
        counts_per_force: 1_000_000,
        counts_per_torque: 1_000_000,
        rdt_rate_hz: 500,
        status: FtStatus(0),
        bias_set: false,
        ranges: [330.0, 330.0, 990.0, 30.0, 30.0, 30.0],
    })
}

/// `bytes` with the byte at each `(index, xor)` flipped (indices wrap).
fn mutate(mut bytes: Vec<u8>, flips: &[(usize, u8)]) -> Vec<u8> {
    if !bytes.is_empty() {
        for (i, x) in flips {
            let n = bytes.len();
            bytes[i % n] ^= x;
        }
    }
    bytes
}

proptest! {
    #[test]
    fn primary_decoders_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let _ = RobotState::decode(&bytes);
        let _ = VersionMessage::decode(&bytes);
    }

    #[test]
    fn mutated_robot_state_never_panics(flips in prop::collection::vec((any::<usize>(), 1u8..), 1..8), cut in any::<usize>()) {
        let bytes = mutate(valid_state(), &flips);
        let _ = RobotState::decode(&bytes);
        let _ = RobotState::decode(&bytes[..cut % (bytes.len() + 1)]);
    }

    #[test]
    fn calinfo_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..40)) {
        if let Ok(info) = CalInfo::decode(&bytes) {
            let _ = info.counts_per_unit();
        }
    }

    #[test]
    fn netftapi2_never_panics(text in ".{0,400}", flips in prop::collection::vec((any::<usize>(), 1u8..), 0..8)) {
        let _ = parse_netftapi2(&text);
        let _ = parse_http_reply(text.as_bytes());
        let mutated = mutate(page().into_bytes(), &flips);
        let _ = parse_netftapi2(&String::from_utf8_lossy(&mutated));
        let mut http = b"HTTP/1.0 200 OK\r\n\r\n".to_vec();
        http.extend_from_slice(&mutated);
        let _ = parse_http_reply(&http);
    }

    #[test]
    fn dashboard_replies_never_panic(line in ".{0,200}") {
        let _ = RobotMode::parse_reply(&line);
        let _ = SafetyMode::parse_reply(&line);
        let _ = reply_is_true(&line);
        let _ = DashboardCommand::parse(&line);
    }
}

#[test]
fn the_valid_inputs_of_the_mutation_properties_decode() {
    assert!(RobotState::decode(&valid_state()).is_ok());
    assert!(parse_netftapi2(&page()).is_ok());
}
