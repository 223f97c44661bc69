//! The MCAP run-log reader: everything `peghole log info`, `plot` and `calibrate --from-log`
//! call on a file.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use peghole_log::read::LogFile;

fuzz_target!(|data: &[u8]| {
    let Ok(file) = LogFile::from_bytes(data.to_vec(), Path::new("fuzz.mcap")) else {
        return;
    };
    let _ = file.info();
    let _ = file.cycles();
    let _ = file.calib_samples();
    let _ = file.phase_names();
    let _ = file.attachment("config.toml");
});
