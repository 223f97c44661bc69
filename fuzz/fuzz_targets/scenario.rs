//! Scenario files: `Scenario::from_toml_str` (what `--scenario` and `--cell` read), and the
//! printing and derived configurations of whatever it accepts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use peghole_scenario::Scenario;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(scenario) = Scenario::from_toml_str(&text) {
        let _ = scenario.sim_config();
        // An accepted scenario prints as a file that reads back.
        let printed = scenario.to_toml().expect("an accepted scenario prints");
        Scenario::from_toml_str(&printed).expect("a printed scenario reads back");
    }
});
