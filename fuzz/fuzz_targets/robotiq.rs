//! Robotiq FT 300 URCap stream (63351): one tuple, and a stream cut into pieces at the first
//! byte's value; every accepted value is finite and within the decoder's limits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::robotiq::{MAX_ABS_FORCE_N, MAX_ABS_TORQUE_NM, TupleFramer, decode_tuple};

fn check(w: &[f64; 6]) {
    for (k, v) in w.iter().enumerate() {
        let limit = if k < 3 { MAX_ABS_FORCE_N } else { MAX_ABS_TORQUE_NM };
        assert!(v.is_finite() && v.abs() <= limit, "{k}: {v}");
    }
}

fuzz_target!(|data: &[u8]| {
    if let Ok(w) = decode_tuple(data) {
        check(&w);
    }
    let step = usize::from(data.first().copied().unwrap_or(1)).max(1);
    let mut framer = TupleFramer::new();
    for chunk in data.chunks(step) {
        framer.push(chunk);
        while let Some(r) = framer.next_tuple() {
            if let Ok(w) = r {
                check(&w);
            }
        }
    }
});
