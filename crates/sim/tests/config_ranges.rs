//! Numeric keys the simulator allocates or loops in proportion to are refused above their
//! documented maximum, with an error naming the key (`bore_staves = 1000000000` used to abort
//! the process on a 72 GB allocation).

use peghole_sim::{SimConfig, SimError};

fn refused(edit: impl FnOnce(&mut SimConfig), key: &str) {
    let mut c = SimConfig::default();
    edit(&mut c);
    let e = c.validate().expect_err(key);
    let named = match &e {
        SimError::CountTooLarge { field, .. } | SimError::InvalidValue { field, .. } => *field,
        other => panic!("{key}: unexpected {other:?}"),
    };
    assert_eq!(named, key, "{e}");
    assert!(e.to_string().contains(key), "{e}");
}

#[test]
fn absurd_counts_and_times_are_refused_by_key() {
    refused(
        |c| c.geometry.bore_staves = 1_000_000_000,
        "geometry.bore_staves",
    );
    refused(|c| c.geometry.bore_staves = 4097, "geometry.bore_staves");
    refused(|c| c.solver.substeps = u32::MAX, "solver.substeps");
    refused(
        |c| c.solver.pgs_iterations = 1_000_000,
        "solver.pgs_iterations",
    );
    refused(|c| c.solver.dt_s = 1e-12, "solver.dt_s");
    refused(|c| c.solver.dt_s = 10.0, "solver.dt_s");
    refused(|c| c.robot.delay_s = 1e300, "robot.delay_s");
    refused(|c| c.robot.lag_s = 1e9, "robot.lag_s");
}

#[test]
fn the_bounds_themselves_are_accepted() {
    let mut c = SimConfig::default();
    c.geometry.bore_staves = 4096;
    c.solver.substeps = 1000;
    c.solver.pgs_iterations = 1000;
    c.robot.delay_s = 1.0;
    c.robot.lag_s = 10.0;
    c.validate().expect("the documented maxima are valid");
    assert!(SimConfig::default().validate().is_ok());
}
