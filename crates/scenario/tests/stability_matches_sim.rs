//! The loop analysis and the simulator agree on where the paper's fixed gains stop being
//! stable (docs/stiffness.md, "The analysis against the simulator").
//!
//! The simulated cell presses the peg's face on the flat beside the hole (5 mm off it, no
//! search) with the paper's admittance gains kept fixed (`task.min_phase_margin_deg = 0`). The environment the axial loop sees is the wrist:
//! its spring `k` with its damper `C` = 70 N·s/m beside it. A run is unstable when its force
//! rings on instead of settling on `F_d`; the wrist stiffness where that starts is found by
//! bisection. The analysis (`k_env_max_exact_delay`, spring model with `C_env`) gets the same
//! robot lag, the delay the loop has in the simulator (the robot's 4 ms, the half control
//! period of the zero-order hold), and the force filter.

use peghole_admittance::stability::{LoopParams, Model, k_env_max_exact_delay};
use peghole_scenario::{Scenario, run_sim_insertion, truth_calibration};
use peghole_task::{CycleView, Outcome, RunSink};

/// The compensated force magnitude each cycle, with its plant time.
#[derive(Default)]
struct Forces(Vec<(f64, f64)>);

impl RunSink for Forces {
    fn cycle(&mut self, view: &CycleView<'_>) {
        self.0.push((
            view.observation.time_s,
            view.wrench_ext_in_sensor.force.norm(),
        ));
    }
}

/// The built-in scenario at wrist stiffness `k` (angular scaled with it), the peg beside the
/// hole on the flat, the search off and the gains fixed.
fn pressing(k: f64) -> Scenario {
    let mut s = Scenario::default();
    let scale = k / s.sim.wrist.linear_stiffness_n_per_m[2];
    s.sim.wrist.linear_stiffness_n_per_m = [k; 3];
    for a in &mut s.sim.wrist.angular_stiffness_n_m_per_rad {
        *a *= scale;
    }
    s.sim.initial.lateral_error_in_base_m = [0.005, 0.0];
    s.sim.initial.tilt_rad = 0.0;
    s.task.search_radius_m = 0.0;
    s.task.steer_speed_m_per_s = 0.0;
    s.task.jam_window_s = 100.0;
    s.task.timeout_s = 4.0;
    s.task.min_phase_margin_deg = 0.0;
    s
}

/// True when pressing at wrist stiffness `k` with the fixed gains is unstable: the run aborts
/// on force, or the force still swings by more than a fifth of `F_d` peak to peak over the last
/// second (the arm's acceleration limit turns a diverging loop into a limit cycle rather than
/// letting it grow without bound; a stable one has settled on `F_d` by then).
fn unstable(k: f64) -> bool {
    let s = pressing(k);
    let sim = peghole_sim::Sim::new(&s.sim_config(), 1).expect("cell builds");
    let calibration = truth_calibration(&sim.truth()).expect("calibration");
    let mut forces = Forces::default();
    let run = run_sim_insertion(&s, 1, &calibration, &mut forces, None).expect("runs");
    if run.report.outcome == Outcome::OverForceAbort {
        return true;
    }
    let end = forces.0.last().map_or(0.0, |&(t, _)| t);
    let late: Vec<f64> = forces
        .0
        .iter()
        .filter(|&&(t, _)| t > end - 1.0)
        .map(|&(_, f)| f)
        .collect();
    let swing = late.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - late.iter().copied().fold(f64::INFINITY, f64::min);
    swing > 0.2 * s.controller.setpoint.wrench_desired().force.z
}

#[test]
fn the_largest_stable_wrist_stiffness_agrees_within_25_percent() {
    let s = Scenario::default();
    // The stable side and the unstable side of the bracket, by construction of the test.
    let (mut lo, mut hi) = (5.0e3, 8.0e4);
    assert!(!unstable(lo), "the built-in 5e3 N/m cell presses stably");
    assert!(unstable(hi), "8e4 N/m with the paper's gains rings");
    while hi / lo > 1.02 {
        let mid = (lo * hi).sqrt();
        if unstable(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let simulated = (lo * hi).sqrt();

    let g = &s.controller.gains;
    let delay_s = s.sim.robot.delay_s + 0.5 * s.sim.solver.dt_s;
    let params = LoopParams::new(
        g.mass()[2],
        g.damping()[2],
        1.0,
        s.sim.robot.lag_s,
        delay_s,
        s.controller.force_filter_time_constant_s,
    )
    .expect("valid")
    .with_env_damping(s.sim.wrist.linear_damping_n_s_per_m[2])
    .expect("valid");
    let analysed = k_env_max_exact_delay(Model::Spring, &params).expect("a limit");
    let ratio = analysed / simulated;
    eprintln!(
        "largest stable wrist stiffness: analysis {analysed:.0} N/m, simulator {simulated:.0} N/m"
    );
    assert!(
        (0.75..=1.25).contains(&ratio),
        "analysis {analysed:.0} N/m against the simulator's {simulated:.0} N/m ({ratio:.2})"
    );
}
