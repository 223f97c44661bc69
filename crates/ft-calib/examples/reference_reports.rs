//! Prints, as one JSON object, the fit report (or the error) of every data set under every
//! option set of `tests/common/datasets.rs`. Its output at commit c89aed5 (the stacked-QR
//! implementation) is `tests/data/reference_c89aed5.json`, which `tests/equivalence.rs`
//! compares the current implementation with:
//! `cargo run -p ft-calib --example reference_reports > crates/ft-calib/tests/data/reference_c89aed5.json`.

#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    let mut out = serde_json::Map::new();
    for (data_name, samples) in common::datasets::all() {
        for (options_name, options) in common::datasets::option_sets() {
            let value = match peghole_ft_calib::fit(&samples, &options) {
                Ok(report) => serde_json::to_value(&report).expect("report encodes"),
                Err(e) => serde_json::json!({ "error": e.to_string() }),
            };
            out.insert(format!("{data_name}/{options_name}"), value);
        }
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::Value::Object(out)).expect("encodes")
    );
}
