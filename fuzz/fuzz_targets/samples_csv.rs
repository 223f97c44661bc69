//! The calibration samples CSV reader behind `peghole calibrate --samples FILE.csv`
//! (`peghole_ft_calib::read_samples_csv`), fed the input as it is.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = peghole_ft_calib::read_samples_csv(data);
});
