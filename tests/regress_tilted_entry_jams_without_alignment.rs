//! What broke: with the default cell (peg 1.5° tilted, 0.4 mm off the axis, on the 0.5 mm
//! chamfer, μ 0.3) and no alignment during the approach, the admittance slid the tip down the
//! chamfer and across the axis, past the 0.05 mm radial clearance; the peg then sat on the
//! far bore edge on its face (contact wrench purely axial, no lateral force to recover) and
//! the task declared a jam at 0.6 mm true depth. 1.5° is twice Whitney's wedging-free limit
//! c/μ ≈ 0.76° (sim-rapier.md §11.3). Turning the tool toward the taught hole axis during the
//! approach (`task.approach_align_gain_per_s`, default 2/s) brings the tilt below 0.2° before
//! contact and the same cell inserts. This pins that default and the jam detector.

use ft_calib::FitOptions;
use peghole::calib_sim::{self, CalibSimOptions};
use peghole::run::LogSink;
use peghole::scenario::Scenario;
use peghole::sim_plant::run_sim_insertion;
use peghole::task::Failure;

#[test]
fn tilted_entry_needs_the_approach_alignment() {
    let aligned = Scenario::default();
    let mut sim = sim::Sim::new(&aligned.sim, 3).expect("default cell");
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .expect("calibrates")
    .report
    .calibration;

    let ok = run_sim_insertion(&aligned, 3, &calibration, &LogSink::default(), None).expect("runs");
    assert!(ok.report.success, "{:?}", ok.report.failure);
    let c_over_mu = 0.1 / 25.1 / aligned.sim.contact.friction;
    assert!(ok.diagnostics.tilt_rad < c_over_mu, "{:?}", ok.diagnostics);
    assert!(
        ok.diagnostics.inserted_depth_m > 0.02,
        "{:?}",
        ok.diagnostics
    );

    let mut unaligned = Scenario::default();
    unaligned.task.approach_align_gain_per_s = 0.0;
    assert!(
        unaligned.sim.initial.tilt_rad > c_over_mu,
        "the case needs θ₀ > c/μ"
    );
    let jam =
        run_sim_insertion(&unaligned, 3, &calibration, &LogSink::default(), None).expect("runs");
    assert!(!jam.report.success);
    assert!(
        matches!(jam.report.failure, Some(Failure::Jammed { .. })),
        "{:?}",
        jam.report.failure
    );
    // Stuck at the entry: below the chamfer plus a fraction of a millimetre.
    assert!(
        jam.diagnostics.inserted_depth_m < 0.001,
        "{:?}",
        jam.diagnostics
    );
}
