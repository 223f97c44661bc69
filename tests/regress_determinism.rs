//! Same scenario and seed → a bit-identical run, calibration included (the promise of
//! `peghole insert --sim --seed N`); a different seed changes the sensor noise and so the run.

use peghole_ft_calib::FitOptions;
use peghole_log::LogSink;
use peghole_scenario::Scenario;
use peghole_scenario::run_sim_insertion;
use peghole_scenario::{CalibSimOptions, calib_sim};
use peghole_spatial::pose_array;

fn run(seed: u64) -> ([u64; 7], u64, u64) {
    let scenario = Scenario::default();
    let mut sim = peghole_sim::Sim::new(&scenario.sim, seed).expect("default cell");
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .expect("calibrates")
    .report
    .calibration;
    let run = run_sim_insertion(&scenario, seed, &calibration, &mut LogSink::default(), None)
        .expect("runs");
    let pose = pose_array(&run.report.final_base_from_flange).map(f64::to_bits);
    (pose, run.report.steps, run.report.max_force_n.to_bits())
}

#[test]
fn same_seed_gives_a_bit_identical_run() {
    let a = run(11);
    let b = run(11);
    assert_eq!(a, b);
}

#[test]
fn another_seed_gives_another_run() {
    // The noise differs, so at least the peak force's bits differ.
    assert_ne!(run(11), run(12));
}
