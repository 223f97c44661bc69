//! Net F/T configuration over HTTP: the whole reply to `GET /netftapi2.xml` and the page.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_ur_io::netft::{parse_http_reply, parse_netftapi2};

fuzz_target!(|data: &[u8]| {
    let _ = parse_http_reply(data);
    let _ = parse_netftapi2(&String::from_utf8_lossy(data));
});
