//! URScript classification (TCP 30001-30003): what the emulator runs.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = peghole_ur_io::script::classify(&text);
    for line in text.lines().take(64) {
        let _ = peghole_ur_io::script::parse_statement(line);
    }
});
