//! RTDE (TCP 30004): frame length, requests and replies in both protocol versions, and a data
//! payload against a recipe built from the input's first bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::rtde::{DataType, ProtocolVersion, Recipe, Reply, Request, frame_len};

const TYPES: [DataType; 10] = [
    DataType::Bool,
    DataType::Uint8,
    DataType::Uint32,
    DataType::Uint64,
    DataType::Int32,
    DataType::Double,
    DataType::Vector3d,
    DataType::Vector6d,
    DataType::Vector6Int32,
    DataType::Vector6Uint32,
];

fuzz_target!(|data: &[u8]| {
    let _ = frame_len(data);
    for v in [ProtocolVersion::V1, ProtocolVersion::V2] {
        let _ = Request::decode(data, v);
        if let Ok(reply) = Reply::decode(data, v) {
            // What decodes re-encodes to a frame that decodes again.
            let mut out = Vec::new();
            reply.encode(&mut out);
            assert!(Reply::decode(&out, v).is_ok(), "re-encoded {reply:?} does not decode");
        }
    }
    // Byte 0: how many fields (0..8), the next bytes their types, the rest the payload.
    if let Some((&n, rest)) = data.split_first() {
        let n = usize::from(n % 8).min(rest.len());
        let fields = rest[..n]
            .iter()
            .enumerate()
            .map(|(i, b)| (format!("f{i}"), TYPES[usize::from(*b) % TYPES.len()]))
            .collect();
        let recipe = Recipe { id: 1, fields };
        let _ = recipe.decode(&rest[n..]);
    }
});
