//! Net F/T RDT over UDP (49152): datagrams of records, and requests.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::netft::{RdtRecord, RdtRequest};

fuzz_target!(|data: &[u8]| {
    let _ = RdtRecord::decode(data);
    let _ = RdtRecord::decode_datagram(data);
    let _ = RdtRequest::decode(data);
});
