//! The crate layout's promises (docs/ARCHITECTURE.md, README "Workspace, and which crate to embed"): what each library
//! crate pulls in as a normal dependency. An embedder who takes `peghole-task` must not get a
//! CLI, an async runtime or a physics engine with it.

use std::collections::BTreeSet;
use std::process::Command;

/// Every package in `package`'s normal dependency tree, by name.
fn normal_dependencies(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--locked",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("cargo tree prints UTF-8");
    let names: BTreeSet<String> = text
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .map(str::to_owned)
        .collect();
    assert!(
        names.contains(package),
        "the tree of {package} does not list it: {text}"
    );
    names
}

fn assert_none_of(package: &str, forbidden: &[&str]) {
    let deps = normal_dependencies(package);
    let found: Vec<&&str> = forbidden.iter().filter(|f| deps.contains(**f)).collect();
    assert!(
        found.is_empty(),
        "{package} depends on {found:?} (its normal dependencies: {deps:?})"
    );
}

#[test]
fn the_task_crate_has_no_cli_runtime_or_physics() {
    assert_none_of(
        "peghole-task",
        &[
            "clap",
            "tokio",
            "rapier3d-f64",
            "plotters",
            "indicatif",
            "peghole-sim",
            "peghole-ur-io",
            "mcap",
        ],
    );
}

#[test]
fn the_pure_crates_depend_only_on_the_shared_types() {
    assert_none_of("peghole-admittance", &["faer", "peghole-ft-calib", "tokio"]);
    assert_none_of(
        "peghole-sim",
        &[
            "peghole-admittance",
            "peghole-ft-calib",
            "peghole-ur-io",
            "tokio",
        ],
    );
    assert_none_of(
        "peghole-ft-calib",
        &["peghole-admittance", "tokio", "rayon", "faer"],
    );
    assert_none_of(
        "peghole-spatial",
        &["faer", "peghole-ft-calib", "peghole-admittance"],
    );
}

#[test]
fn the_robot_path_has_no_simulator_and_the_io_crate_no_simulator() {
    assert_none_of(
        "peghole-robot",
        &["rapier3d-f64", "peghole-sim", "peghole-emulator", "clap"],
    );
    assert_none_of("peghole-ur-io", &["rapier3d-f64", "peghole-sim"]);
}

#[test]
fn the_scenario_crate_sits_above_sim_and_task_with_no_cli_runtime_or_robot_io() {
    // The one crate that joins the simulator and the task (which never depend on each other):
    // what an embedder or the Python package needs to run a scenario, and nothing of the CLI.
    let deps = normal_dependencies("peghole-scenario");
    for needed in ["peghole-sim", "peghole-task"] {
        assert!(deps.contains(needed), "peghole-scenario lacks {needed}");
    }
    assert_none_of(
        "peghole-scenario",
        &[
            "clap",
            "tokio",
            "plotters",
            "indicatif",
            "peghole-ur-io",
            "peghole-robot",
        ],
    );
    assert_none_of("peghole-sim", &["peghole-task", "peghole-scenario"]);
}
