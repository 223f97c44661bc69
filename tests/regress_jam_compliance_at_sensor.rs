//! Whitney (sim-rapier.md §11.4): the admittance's compliance centre must sit at the peg tip.
//! Moved up to the sensor origin (0.188 m above the tip), a lateral contact force becomes a
//! large moment about the tip, the wrench leaves the jamming parallelogram and the peg jams
//! at the entry; at the tip, the same cell inserts. This pins the controller default
//! (`flange_from_control` at the tip) and the task's jam detector.

use ft_calib::FitOptions;
use nalgebra::Isometry3;
use peghole::calib_sim::{self, CalibSimOptions};
use peghole::run::LogSink;
use peghole::scenario::Scenario;
use peghole::sim_plant::run_sim_insertion;
use peghole::task::Failure;

#[test]
fn compliance_at_the_sensor_jams_at_the_tip_inserts() {
    let at_tip = Scenario::default();
    let mut sim = sim::Sim::new(&at_tip.sim, 3).expect("default cell");
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .expect("calibrates")
    .report
    .calibration;

    let ok = run_sim_insertion(&at_tip, 3, &calibration, &LogSink::default(), None).expect("runs");
    assert!(ok.report.success, "{:?}", ok.report.failure);
    assert!(
        ok.diagnostics.inserted_depth_m > 0.02,
        "{:?}",
        ok.diagnostics
    );

    let mut at_sensor = Scenario::default();
    let sensor_origin = at_sensor.controller.flange_from_sensor.translation.vector;
    at_sensor.controller.flange_from_control = Isometry3::translation(0.0, 0.0, sensor_origin.z);
    let lever_m = at_tip.sim.tool.tip_offset_m - sensor_origin.z;
    assert!(
        lever_m > 0.15,
        "the test needs L_g ≫ r μ (1 + λ): {lever_m}"
    );
    let jam =
        run_sim_insertion(&at_sensor, 3, &calibration, &LogSink::default(), None).expect("runs");
    assert!(!jam.report.success);
    assert!(
        matches!(jam.report.failure, Some(Failure::Jammed { .. })),
        "{:?}",
        jam.report.failure
    );
    // Stuck near the entry, well short of the two-point depths where the diagram widens.
    assert!(
        jam.diagnostics.inserted_depth_m < 0.005,
        "{:?}",
        jam.diagnostics
    );
}
