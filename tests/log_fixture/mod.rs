//! A synthetic logged run for the CLI and peer tests: three phases, a contact force that rises
//! to 76 N at the end of the approach (the paper's Fig. 7), log lines and a calibration sample.

use std::path::Path;

use peghole_log::{CycleRecord, Level, Logger, RunMeta, SceneGeometry};

/// Phase names of the synthetic run.
pub const PHASES: [&str; 3] = ["approach", "align", "insert"];

/// Writes `cycles` cycles at 500 Hz to `path`; phases change at 40 % and 70 %.
pub fn write_run(path: &Path, cycles: u64) {
    let meta = RunMeta {
        command: "insert --sim".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        seed: Some(1),
        phase_names: PHASES.iter().map(|s| s.to_string()).collect(),
        config_toml: "[task]\nforce_n = 10.0\n".into(),
        gains_json: r#"{"M":[1,1,1,0.1,0.1,0.1],"B":[160,160,160,6,6,6]}"#.into(),
        calibration_json: r#"{"bias_in_sensor":[0.5,-0.2,1.0,0.01,0.0,0.0]}"#.into(),
        scene: SceneGeometry {
            peg_radius_m: 0.01,
            peg_length_m: 0.1,
            hole_radius_m: 0.0101,
            hole_depth_m: 0.03,
            base_from_hole: [0.5, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0],
            flange_from_sensor: [0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 1.0],
            flange_from_tip: [0.0, 0.0, 0.15, 0.0, 0.0, 0.0, 1.0],
        },
        time_offset_ns: 0,
    };
    let logger = Logger::create(path, &meta).expect("create the log");
    let log = logger.handle();
    log.log(Level::Info, "synthetic run");
    log.calib_sample(
        [0.4, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0],
        [0.5, -0.2, -14.0, 0.01, 0.0, 0.0],
    );
    let (align, insert) = (cycles * 4 / 10, cycles * 7 / 10);
    let mut phase = 0;
    for cycle in 0..cycles {
        if cycle == align || cycle == insert {
            phase += 1;
            log.phase_changed(cycle, phase);
        }
        let t = cycle as f64 * 0.002;
        let fz = match phase {
            0 => 76.0 * (cycle as f64 / align as f64).powi(4),
            1 => 76.0 * (1.0 - (cycle - align) as f64 / (insert - align) as f64),
            _ => 0.5 * (t * 40.0).sin(),
        };
        let ext = [
            0.3 * (t * 7.0).sin(),
            -0.2 * (t * 5.0).cos(),
            fz,
            0.01,
            -0.02,
            0.0,
        ];
        // Raw = external + bias + tool weight (about 14 N along −z of a hanging sensor).
        let raw = std::array::from_fn(|i| ext[i] + [0.5, -0.2, -14.0, 0.01, 0.0, 0.0][i]);
        log.push(&CycleRecord {
            cycle,
            time_s: t,
            phase,
            wrench_raw_in_sensor: raw,
            wrench_ext_in_sensor: ext,
            wrench_filtered: ext,
            twist_cmd_in_base: [0.0, 0.0, -0.005, 0.0, 0.0, 0.0],
            base_from_flange: [0.5, 0.0, 0.3 - t * 0.005, 1.0, 0.0, 0.0, 0.0],
            depth_m: if phase == 2 {
                (cycle - insert) as f64 * 1e-5
            } else {
                0.0
            },
        });
    }
    let summary = logger.finish().expect("finish the log");
    assert_eq!(
        (
            summary.cycles_written,
            summary.dropped,
            summary.dropped_events
        ),
        (cycles, 0, 0)
    );
}
