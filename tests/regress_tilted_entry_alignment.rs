//! What broke: with the default cell (peg 1.5° tilted, 0.4 mm off the axis, on the 0.5 mm
//! chamfer, μ 0.3) and no alignment during the approach, the admittance slid the tip down the
//! chamfer and across the axis; on the 128-stave bore the peg then sat with its end face on
//! a stave's edge (contact wrench purely axial, no lateral force to recover) and the task
//! declared a jam at 0.6 mm. 1.5° is twice Whitney's wedging-free limit c/μ ≈ 0.76°
//! (docs/contact.md §11.3). Turning the tool toward the taught hole axis during the approach
//! (`task.approach_align_gain_per_s`, default 2/s) brings the tilt below 0.2° before contact.
//!
//! With the exact bore the unaligned peg gets in too — its rim slides over the bore edge
//! rather than standing on it — but against about three times the contact force and 40 %
//! slower. This pins the alignment default by what it buys: a low-force, quick entry.

use peghole_ft_calib::FitOptions;
use peghole_log::LogSink;
use peghole_scenario::Scenario;
use peghole_scenario::run_sim_insertion;
use peghole_scenario::{CalibSimOptions, calib_sim};

#[test]
fn approach_alignment_makes_the_tilted_entry_gentle() {
    let aligned = Scenario::default();
    let mut sim = peghole_sim::Sim::new(&aligned.sim, 3).expect("default cell");
    let calibration = calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .expect("calibrates")
    .report
    .calibration;

    let ok =
        run_sim_insertion(&aligned, 3, &calibration, &mut LogSink::default(), None).expect("runs");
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
    let hard = run_sim_insertion(&unaligned, 3, &calibration, &mut LogSink::default(), None)
        .expect("runs");
    println!(
        "aligned: peak {:.2} N in {:.2} s; unaligned: success {}, peak {:.2} N in {:.2} s",
        ok.report.max_force_n,
        ok.report.plant_time_s,
        hard.report.success,
        hard.report.max_force_n,
        hard.report.plant_time_s
    );
    assert!(
        hard.report.max_force_n > 2.0 * ok.report.max_force_n,
        "unaligned peak {} N vs aligned {} N",
        hard.report.max_force_n,
        ok.report.max_force_n
    );
    assert!(hard.report.plant_time_s > ok.report.plant_time_s);
}
