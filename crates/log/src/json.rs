//! Our own records as JSON + jsonschema: the per-cycle record on `/control/cycle` and the
//! calibration samples on `/calib/sample`. JSON rather than a derived protobuf because field
//! names are the schema: old files stay readable when fields are added (docs/logging.md §4).

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::record::{CalibSample, CycleRecord};

/// Schema name of `/control/cycle`.
pub const CYCLE_SCHEMA_NAME: &str = "peghole.ControlCycle";
/// Schema name of `/calib/sample`.
pub const CALIB_SCHEMA_NAME: &str = "peghole.CalibSample";

/// The `/control/cycle` message as written. Field names carry frames and units.
#[derive(Serialize)]
pub(crate) struct CycleOut<'a> {
    pub cycle: u64,
    pub time_s: f64,
    pub phase: u8,
    pub phase_name: &'a str,
    pub wrench_raw_in_sensor: [f64; 6],
    pub wrench_ext_in_sensor: [f64; 6],
    pub wrench_filtered: [f64; 6],
    pub twist_cmd_in_base: [f64; 6],
    pub base_from_flange: [f64; 7],
    pub depth_m: f64,
    /// Records lost by the queue up to this cycle (0 in a healthy run).
    pub dropped_total: u64,
}

impl<'a> CycleOut<'a> {
    pub fn new(r: &CycleRecord, phase_name: &'a str, dropped_total: u64) -> Self {
        Self {
            cycle: r.cycle,
            time_s: r.time_s,
            phase: r.phase,
            phase_name,
            wrench_raw_in_sensor: r.wrench_raw_in_sensor,
            wrench_ext_in_sensor: r.wrench_ext_in_sensor,
            wrench_filtered: r.wrench_filtered,
            twist_cmd_in_base: r.twist_cmd_in_base,
            base_from_flange: r.base_from_flange,
            depth_m: r.depth_m,
            dropped_total,
        }
    }
}

/// JSON has no NaN or infinity: serde_json writes them as `null`, so the reader maps `null`
/// back to NaN.
type Num = Option<f64>;

fn nan(v: Num) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn nans<const N: usize>(v: [Num; N]) -> [f64; N] {
    v.map(nan)
}

/// The `/control/cycle` message as read back (`phase_name` and `dropped_total` are for
/// viewers; the record and the metadata hold the same facts).
#[derive(Deserialize)]
pub(crate) struct CycleIn {
    pub cycle: u64,
    pub time_s: Num,
    pub phase: u8,
    pub wrench_raw_in_sensor: [Num; 6],
    pub wrench_ext_in_sensor: [Num; 6],
    pub wrench_filtered: [Num; 6],
    pub twist_cmd_in_base: [Num; 6],
    pub base_from_flange: [Num; 7],
    pub depth_m: Num,
}

impl CycleIn {
    pub fn record(&self) -> CycleRecord {
        CycleRecord {
            cycle: self.cycle,
            time_s: nan(self.time_s),
            phase: self.phase,
            wrench_raw_in_sensor: nans(self.wrench_raw_in_sensor),
            wrench_ext_in_sensor: nans(self.wrench_ext_in_sensor),
            wrench_filtered: nans(self.wrench_filtered),
            twist_cmd_in_base: nans(self.twist_cmd_in_base),
            base_from_flange: nans(self.base_from_flange),
            depth_m: nan(self.depth_m),
        }
    }
}

/// The `/calib/sample` message, written and read.
#[derive(Serialize, Deserialize)]
pub(crate) struct CalibSampleJson {
    /// 0-based index of the sample in the run.
    pub index: u64,
    pub base_from_flange: [Num; 7],
    pub wrench_raw_in_sensor: [Num; 6],
}

impl CalibSampleJson {
    pub fn new(index: u64, s: &CalibSample) -> Self {
        Self {
            index,
            base_from_flange: s.base_from_flange.map(Some),
            wrench_raw_in_sensor: s.wrench_raw_in_sensor.map(Some),
        }
    }

    pub fn sample(&self) -> CalibSample {
        CalibSample {
            base_from_flange: nans(self.base_from_flange),
            wrench_raw_in_sensor: nans(self.wrench_raw_in_sensor),
        }
    }
}

// Plain `"number"`, not `["number", "null"]`: Foxglove's schema parser for field
// autocomplete is not known to accept type arrays. A NaN is written as `null` (JSON has no
// NaN), as the schema description says; viewers do not validate messages.
fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn array(n: usize, description: &str) -> Value {
    json!({
        "type": "array",
        "items": { "type": "number" },
        "minItems": n,
        "maxItems": n,
        "description": description,
    })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

/// JSON Schema of `/control/cycle`; it drives Foxglove's field autocomplete.
pub fn cycle_schema() -> String {
    json!({
        "title": CYCLE_SCHEMA_NAME,
        "description": "One control cycle. Wrenches [fx,fy,fz,tx,ty,tz] N, N·m; twists [vx,vy,vz,wx,wy,wz] m/s, rad/s; poses [x,y,z,qx,qy,qz,qw] m. null = NaN.",
        "type": "object",
        "properties": {
            "cycle": integer("control-cycle index, contiguous"),
            "time_s": number("time since the start of the run, s"),
            "phase": integer("task phase index"),
            "phase_name": { "type": "string", "description": "task phase name" },
            "wrench_raw_in_sensor": array(6, "raw sensor reading in {S}, bias and tool weight included"),
            "wrench_ext_in_sensor": array(6, "external wrench in {S} after bias and gravity compensation"),
            "wrench_filtered": array(6, "filtered controller input wrench, control frame"),
            "twist_cmd_in_base": array(6, "commanded flange twist (speedl) in {B}"),
            "base_from_flange": array(7, "flange pose in {B}"),
            "depth_m": number("inserted depth below the hole's mouth, m"),
            "dropped_total": integer("records lost by the log queue so far"),
        },
        "required": [
            "cycle", "time_s", "phase", "phase_name", "wrench_raw_in_sensor",
            "wrench_ext_in_sensor", "wrench_filtered", "twist_cmd_in_base", "base_from_flange",
            "depth_m", "dropped_total"
        ],
    })
    .to_string()
}

/// JSON Schema of `/calib/sample`.
pub fn calib_schema() -> String {
    json!({
        "title": CALIB_SCHEMA_NAME,
        "description": "A static calibration sample: flange pose [x,y,z,qx,qy,qz,qw] m in {B} and the raw wrench [fx,fy,fz,tx,ty,tz] N, N·m in {S}.",
        "type": "object",
        "properties": {
            "index": integer("sample index in the run"),
            "base_from_flange": array(7, "flange pose in {B}"),
            "wrench_raw_in_sensor": array(6, "raw sensor reading in {S}"),
        },
        "required": ["index", "base_from_flange", "wrench_raw_in_sensor"],
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_record_round_trips_bit_exactly_including_nan() {
        let rec = CycleRecord {
            cycle: 42,
            time_s: 0.084,
            phase: 2,
            wrench_raw_in_sensor: [0.1, -0.2, -5.0, 1e-300, f64::MIN_POSITIVE, -0.0],
            wrench_ext_in_sensor: [f64::NAN, 1.0 / 3.0, 2.0, 3.0, 4.0, 5.0],
            wrench_filtered: [std::f64::consts::PI; 6],
            twist_cmd_in_base: [0.0, 0.0, 0.0625, 0.0, 0.0, -1e-9],
            base_from_flange: [0.4, -0.1, 0.3, 0.0, 1.0, 0.0, 0.0],
            depth_m: 0.012,
        };
        let text = serde_json::to_string(&CycleOut::new(&rec, "search", 0)).unwrap();
        let back: CycleIn = serde_json::from_str(&text).unwrap();
        let got = back.record();
        assert!(got.wrench_ext_in_sensor[0].is_nan());
        let bits = |r: &CycleRecord| {
            let mut v: Vec<u64> = [r.time_s, r.depth_m].iter().map(|x| x.to_bits()).collect();
            for a in [
                &r.wrench_raw_in_sensor,
                &r.wrench_filtered,
                &r.twist_cmd_in_base,
            ] {
                v.extend(a.iter().map(|x| x.to_bits()));
            }
            v.extend(r.wrench_ext_in_sensor[1..].iter().map(|x| x.to_bits()));
            v.extend(r.base_from_flange.iter().map(|x| x.to_bits()));
            (r.cycle, r.phase, v)
        };
        assert_eq!(bits(&got), bits(&rec));
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["phase_name"], "search");
    }

    #[test]
    fn schemas_list_every_written_field() {
        let rec = CycleRecord::default();
        let msg = serde_json::to_value(CycleOut::new(&rec, "approach", 0)).unwrap();
        let schema: Value = serde_json::from_str(&cycle_schema()).unwrap();
        let fields = msg.as_object().unwrap();
        let props = schema["properties"].as_object().unwrap();
        assert_eq!(
            fields.keys().collect::<Vec<_>>(),
            props.keys().collect::<Vec<_>>()
        );
        let calib = serde_json::to_value(CalibSampleJson::new(
            0,
            &CalibSample {
                base_from_flange: [0.0; 7],
                wrench_raw_in_sensor: [0.0; 6],
            },
        ))
        .unwrap();
        let schema: Value = serde_json::from_str(&calib_schema()).unwrap();
        assert_eq!(
            calib.as_object().unwrap().keys().collect::<Vec<_>>(),
            schema["properties"]
                .as_object()
                .unwrap()
                .keys()
                .collect::<Vec<_>>()
        );
    }
}
