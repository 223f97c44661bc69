//! Net F/T READCALINFO reply (TCP 49151).
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::netft::CalInfo;

fuzz_target!(|data: &[u8]| {
    if let Ok(info) = CalInfo::decode(data) {
        let _ = info.counts_per_unit();
    }
});
