//! A real cell's procedure against `peghole emulate`, with the hole tilted 30° at a
//! non-default position: `teach` (the arm parked with the peg coaxial in the entry) reproduces
//! the hole pose, `calibrate --robot --lift-m` identifies the sensor from there, and
//! `insert --robot --cell` inserts into the taught hole. `teach --from-pose` takes a pendant
//! pose; bad poses and a missing source are refused.

use std::process::Command;
use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_scenario::Scenario;

mod robot_rig;

/// A loopback address of its own (the peers fix the UR ports).
const HOST: &str = "127.0.0.67";

/// The emulated cell: the hole 30° from vertical at (0.40, 0.12, 0.08) m, the peg parked
/// coaxial in its entry (no start error), as an operator leaves it after freedrive.
const CELL_TOML: &str = "\
[cell.hole_in_base]
translation_m = [0.40, 0.12, 0.08]
rotation_vector_rad = [3.0345439, 0.0, -0.8131001]
[sim.initial]
tip_height_m = 0.0
lateral_error_in_base_m = [0.0, 0.0]
tilt_rad = 0.0
";

fn peghole() -> Command {
    Command::new(env!("CARGO_BIN_EXE_peghole"))
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

/// The taught hole's distance from the truth: position (m) and angle (rad).
fn error_to(taught: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    (
        (taught.translation.vector - truth.translation.vector).norm(),
        taught.rotation.angle_to(&truth.rotation),
    )
}

#[test]
fn teach_calibrate_and_insert_into_a_tilted_hole_over_the_emulator() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scenario_path = dir.path().join("tilted.toml");
    std::fs::write(&scenario_path, CELL_TOML).expect("write");
    let truth = Scenario::load(&scenario_path)
        .expect("scenario")
        .cell
        .base_from_hole();
    let _emulator = robot_rig::start_emulator(
        HOST,
        400.0,
        [
            std::ffi::OsStr::new("--scenario"),
            scenario_path.as_os_str(),
        ],
    );

    // Teach: the peg stands in the entry; the hole pose is read back within 0.1 mm and 0.1°.
    let cell = dir.path().join("cell.toml");
    let taught = json(
        &peghole()
            .args(["teach", "--robot", HOST, "--json", "-o"])
            .arg(&cell)
            .output()
            .expect("runs"),
    );
    assert!(
        taught["samples"].as_u64().expect("samples") > 10,
        "{taught}"
    );
    let cell_config = Scenario::load_cell(&cell).expect("teach writes a complete [cell]");
    let (dp, da) = error_to(&cell_config.base_from_hole(), &truth);
    assert!(dp < 1e-4 && da < 0.1_f64.to_radians(), "{dp} m, {da} rad");

    // Calibrate from there: lift clear of the entry first.
    let cal = dir.path().join("cal.json");
    let out = peghole()
        .args([
            "calibrate",
            "--robot",
            HOST,
            "--ft",
            HOST,
            "--netft-tcp-port",
            "49151",
            "--poses",
            "8",
            "--lift-m",
            "0.2",
            "--max-speed",
            "0.3",
            "--max-rot-speed-deg",
            "90",
            "--settle-s",
            "0.3",
            "--measure-s",
            "0.2",
            "--no-log",
            "--json",
            "-o",
        ])
        .arg(&cal)
        .arg("--cell")
        .arg(&cell)
        .args(robot_rig::LOADED_MACHINE_LIMITS)
        .output()
        .expect("runs");
    let c = json(&out);
    let mass = c["mass_kg"].as_f64().expect("mass");
    let true_mass = Scenario::default().sim.tool.mass_kg;
    assert!((mass - true_mass).abs() < 0.01 * true_mass, "{c}");

    // Insert into the taught hole. The arm is back at the entry, coaxial: the peg enters
    // without touching anything, and the task checks for the bore wall before calling it in.
    let out = peghole()
        .args([
            "insert",
            "--robot",
            HOST,
            "--ft",
            HOST,
            "--netft-tcp-port",
            "49151",
            "--no-log",
            "--json",
            "--calibration",
        ])
        .arg(&cal)
        .arg("--cell")
        .arg(&cell)
        .args(robot_rig::LOADED_MACHINE_LIMITS)
        .output()
        .expect("runs");
    let run = json(&out);
    assert_eq!(run["outcome"], "inserted", "{run}");
    assert!(
        run["final_depth_m"].as_f64().expect("depth") >= Scenario::default().task.target_depth_m,
        "{run}"
    );
}

#[test]
fn teach_from_a_pendant_pose_writes_the_tip_frame_as_the_hole() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cell = dir.path().join("cell.toml");
    // The flange 0.3 m up, pointing (nearly: rx = 3.1 rad) down.
    let out = peghole()
        .args([
            "teach",
            "--from-pose",
            "p[0.45, -0.1, 0.3, 3.1, 0, 0]",
            "-o",
        ])
        .arg(&cell)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let taught = Scenario::load_cell(&cell).expect("complete [cell]");
    let tip = Scenario::default().cell.flange_from_tip();
    let flange = Isometry3::from_parts(
        Translation3::new(0.45, -0.1, 0.3),
        UnitQuaternion::from_scaled_axis(Vector3::new(3.1, 0.0, 0.0)),
    );
    let (dp, da) = error_to(&taught.base_from_hole(), &(flange * tip));
    assert!(dp < 1e-12 && da < 1e-12, "{dp} {da}");
    // The default tool's tip is 0.2 m out along the flange z, which points down at 3.1 rad.
    let expected_z = 0.3 + 0.2 * 3.1_f64.cos();
    assert!((taught.hole_in_base.translation_m[2] - expected_z).abs() < 1e-9);

    // Refused: no source, a bad pose, a robot that is not there.
    for (args, needle) in [
        (vec!["teach", "-o", "x.toml"], "--robot"),
        (
            vec!["teach", "--from-pose", "1,2,3", "-o", "x.toml"],
            "6 numbers",
        ),
        (
            vec!["teach", "--robot", "127.0.0.68", "-o", "x.toml"],
            "connecting to RTDE",
        ),
    ] {
        let out = assert_cmd::Command::cargo_bin("peghole")
            .expect("binary")
            .args(&args)
            .current_dir(dir.path())
            .timeout(Duration::from_secs(30))
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(
            !dir.path().join("x.toml").exists(),
            "nothing written on failure"
        );
    }
}
