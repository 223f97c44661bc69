//! `peghole calibrate --robot` over the wire against `peghole emulate`: the arm is driven
//! through the pose plan by `speedl`, each pose is held and measured, the fit identifies the
//! emulated sensor, and the calibration it writes then carries `insert --robot` to success.
//! The samples it records (CSV and run log) re-fit to the same calibration. The same holds
//! for each wrist sensor the emulator serves (`--sensor ati|ur|robotiq`, read with `--ft HOST`,
//! `--ft ur`, `--ft robotiq`): mass within 1 %, centroid within 2 mm, and the insertion
//! succeeds with every cycle logged. `--ft ur` on a 5.8 controller is refused, saying why.

use assert_cmd::Command;
use peghole_scenario::Scenario;
use peghole_scenario::truth_calibration;

mod robot_rig;

/// A loopback address of its own (peers fix ports 30004/49152).
const HOST: &str = "127.0.0.64";

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

#[test]
fn robot_calibration_against_the_emulator_identifies_the_sensor_and_carries_the_insertion() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cal = dir.path().join("cal.json");
    let cell = robot_rig::write_cell(&Scenario::default(), dir.path());
    let csv = dir.path().join("samples.csv");
    let log = dir.path().join("cal.mcap");
    let _emulator = robot_rig::start_emulator(HOST, 240.0, std::iter::empty::<&str>());

    let mut args: Vec<String> = [
        "calibrate",
        "--robot",
        HOST,
        "--ft",
        HOST,
        "--netft-tcp-port",
        "49151",
        "--poses",
        "8",
        // The emulated arm starts with the peg just above the hole: lift it clear first.
        "--lift-m",
        "0.3",
        "--max-speed",
        "0.3",
        "--max-rot-speed-deg",
        "90",
        "--settle-s",
        "0.3",
        "--measure-s",
        "0.2",
        "--json",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    args.extend(
        robot_rig::LOADED_MACHINE_LIMITS
            .iter()
            .map(|s| (*s).to_owned()),
    );
    for (flag, path) in [
        ("-o", &cal),
        ("--samples-out", &csv),
        ("--log", &log),
        ("--cell", &cell),
    ] {
        args.push(flag.to_owned());
        args.push(path.to_str().expect("utf-8 path").to_owned());
    }
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args(&args)
        .timeout(std::time::Duration::from_secs(180))
        .output()
        .expect("runs");
    let j = json(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("pose 8 of 8"), "{stderr}");

    // After the fit the controller is told the tool: the fitted mass, and the centroid carried
    // into the flange frame, with the function the emulated 5.x controller (5.10 or later)
    // has; the run log's `/log` says so too.
    let payload = &j["payload"];
    assert_eq!(payload["command"], "set_target_payload", "{payload}");
    assert_eq!(payload["mass_kg"], j["mass_kg"], "{payload}");
    assert!(payload["not_set_because"].is_null(), "{payload}");
    assert!(
        robot_rig::log_lines(&log).iter().any(
            |l| l.contains("payload set on the controller") && l.contains("set_target_payload")
        ),
        "no payload line on /log"
    );

    // Identified against the emulated sensor's truth.
    let scenario = Scenario::default();
    let truth = truth_calibration(
        &peghole_sim::Sim::new(&scenario.sim, 0)
            .expect("cell")
            .truth(),
    )
    .expect("truth");
    // Every pose kept. Before issue 15 the robust fit excluded one of the 8 clean poses in
    // about one run of five; the cause was the outlier test itself (a χ²₆ cut that ignored
    // leverage and the estimated noise scale flagged a clean pose in 30 % of 8-pose fits),
    // not the robot path: see ft-calib's `regress_small_pose_set_false_outliers`.
    let used = j["samples_used"].as_u64().expect("samples_used");
    assert_eq!(used, 8, "{j}");
    let mass = j["mass_kg"].as_f64().expect("mass");
    assert!(
        (mass - truth.mass_kg()).abs() < 5e-3,
        "mass {mass} vs {}",
        truth.mass_kg()
    );
    for k in 0..3 {
        let b = j["bias_force"][k].as_f64().expect("bias");
        let t = truth.bias_in_sensor().force[k];
        assert!((b - t).abs() < 0.1, "bias_force[{k}] {b} vs {t}");
        let c = j["centroid_m"][k].as_f64().expect("centroid");
        let t = truth.centroid_in_sensor_m()[k];
        assert!((c - t).abs() < 3e-3, "centroid[{k}] {c} vs {t}");
    }

    // The recorded samples re-fit to the same calibration, from the CSV and from the log.
    for source in [
        vec!["--samples", csv.to_str().expect("utf-8")],
        vec!["--from-log", log.to_str().expect("utf-8")],
    ] {
        let mut a = vec!["calibrate", "--json"];
        a.extend(source);
        let refit = json(
            &Command::cargo_bin("peghole")
                .expect("binary")
                .args(&a)
                .output()
                .expect("runs"),
        );
        let m = refit["mass_kg"].as_f64().expect("mass");
        assert!((m - mass).abs() < 1e-6, "{a:?}: mass {m} vs {mass}");
    }

    // The calibration carries the insertion over the same wire.
    let mut insert: Vec<&str> = vec![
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
        cal.to_str().expect("utf-8"),
        "--cell",
        cell.to_str().expect("utf-8"),
    ];
    insert.extend(robot_rig::LOADED_MACHINE_LIMITS);
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args(&insert)
        .timeout(std::time::Duration::from_secs(120))
        .output()
        .expect("runs");
    let run = json(&out);
    assert_eq!(run["success"], true, "{run}");
    // insert --robot sets the same payload at connect, before the control program runs.
    assert_eq!(run["payload"]["command"], "set_target_payload", "{run}");
    assert_eq!(run["payload"]["mass_kg"], j["mass_kg"], "{run}");
    assert_eq!(
        run["payload"]["cog_in_flange_m"], payload["cog_in_flange_m"],
        "{run}"
    );
}

#[test]
fn robot_calibration_refuses_bad_drive_flags_before_connecting() {
    // Nothing listens on this address: a connect attempt would fail differently.
    for (flag, value, needle) in [
        ("--max-speed", "=-1", "max speed"),
        ("--lift-m", "=5", "more than 1 m"),
        ("--poses", "=2", "pose plan"),
    ] {
        let arg = format!("{flag}{value}");
        let out = Command::cargo_bin("peghole")
            .expect("binary")
            .args([
                "calibrate",
                "--robot",
                "127.0.0.65",
                "--ft",
                "127.0.0.65",
                "--no-log",
                &arg,
            ])
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(1), "{arg}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{arg}: {stderr}");
    }
}

/// Without the cell there is no centre of gravity in the flange frame to tell the controller:
/// `calibrate --robot` refuses before connecting (nothing listens on this address, so a
/// connect attempt would fail differently) unless `--keep-payload` leaves the payload to the
/// integrator.
#[test]
fn robot_calibration_without_the_cell_is_refused_before_connecting() {
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args([
            "calibrate",
            "--robot",
            "127.0.0.65",
            "--ft",
            "127.0.0.65",
            "--no-log",
        ])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    for needle in ["payload", "--cell", "--keep-payload"] {
        assert!(stderr.contains(needle), "{needle:?} missing: {stderr}");
    }
    assert!(!stderr.contains("connecting"), "{stderr}");
}

/// `calibrate --robot` then `insert --robot` against an emulator serving `sensor`, read with
/// `--ft ft` (plus `ft_extra` flags); checks the identification (mass within 1 %, centroid
/// within 2 mm of the emulated tool's truth) and that the insertion succeeds with every cycle
/// logged. Prints the errors (docs/benchmarks.md quotes them).
fn calibrate_and_insert_with(host: &str, sensor: &str, ft: &str, ft_extra: &[&str]) {
    let dir = tempfile::tempdir().expect("tempdir");
    let cal = dir.path().join("cal.json");
    let cell = robot_rig::write_cell(&Scenario::default(), dir.path());
    let _emulator = robot_rig::start_emulator(host, 240.0, ["--sensor", sensor]);
    let mut args: Vec<&str> = vec![
        "calibrate",
        "--robot",
        host,
        "--ft",
        ft,
        "--poses",
        "8",
        "--lift-m",
        "0.3",
        "--max-speed",
        "0.3",
        "--max-rot-speed-deg",
        "90",
        "--settle-s",
        "0.3",
        "--measure-s",
        "0.2",
        "--json",
        "--no-log",
    ];
    args.extend(ft_extra);
    args.extend(robot_rig::LOADED_MACHINE_LIMITS);
    for (flag, path) in [("-o", &cal), ("--cell", &cell)] {
        args.push(flag);
        args.push(path.to_str().expect("utf-8 path"));
    }
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args(&args)
        .timeout(std::time::Duration::from_secs(180))
        .output()
        .expect("runs");
    let j = json(&out);
    let scenario = Scenario::default();
    let truth = truth_calibration(
        &peghole_sim::Sim::new(&scenario.sim, 0)
            .expect("cell")
            .truth(),
    )
    .expect("truth");
    let mass = j["mass_kg"].as_f64().expect("mass");
    let mass_error = (mass - truth.mass_kg()).abs() / truth.mass_kg();
    let centroid_error_m = (0..3)
        .map(|k| {
            let c = j["centroid_m"][k].as_f64().expect("centroid");
            (c - truth.centroid_in_sensor_m()[k]).powi(2)
        })
        .sum::<f64>()
        .sqrt();
    eprintln!(
        "--ft {ft}: mass {mass:.4} kg (truth {:.4}, error {:.3} %), centroid error {:.3} mm, {} of 8 samples used",
        truth.mass_kg(),
        mass_error * 100.0,
        centroid_error_m * 1e3,
        j["samples_used"]
    );
    assert!(
        mass_error < 0.01,
        "--ft {ft}: mass {mass} vs {}",
        truth.mass_kg()
    );
    assert!(
        centroid_error_m < 2e-3,
        "--ft {ft}: centroid {} off by {centroid_error_m} m",
        j["centroid_m"]
    );

    let log = dir.path().join("insert.mcap");
    let mut insert: Vec<&str> = vec!["insert", "--robot", host, "--ft", ft, "--json"];
    insert.extend(ft_extra);
    insert.extend(robot_rig::LOADED_MACHINE_LIMITS);
    for (flag, path) in [("--calibration", &cal), ("--cell", &cell), ("--log", &log)] {
        insert.push(flag);
        insert.push(path.to_str().expect("utf-8 path"));
    }
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args(&insert)
        .timeout(std::time::Duration::from_secs(120))
        .output()
        .expect("runs");
    let run = json(&out);
    eprintln!(
        "--ft {ft}: insert {} ({}), depth {} m, {} cycles logged of {}",
        run["outcome"],
        run["success"],
        run["final_depth_m"],
        run["log"]["cycles_written"],
        run["steps"]
    );
    assert_eq!(run["success"], true, "--ft {ft}: {run}");
    assert_eq!(run["log"]["dropped"], 0, "--ft {ft}: {run}");
    assert_eq!(
        run["log"]["cycles_written"], run["steps"],
        "--ft {ft}: {run}"
    );
}

#[test]
fn each_sensor_calibrates_and_inserts_ati_box() {
    calibrate_and_insert_with(
        "127.0.0.66",
        "ati",
        "ati:127.0.0.66",
        &["--netft-tcp-port", "49151"],
    );
}

#[test]
fn each_sensor_calibrates_and_inserts_e_series_ft_raw_wrench() {
    calibrate_and_insert_with("127.0.0.67", "ur", "ur", &[]);
}

#[test]
fn each_sensor_calibrates_and_inserts_robotiq_ft300() {
    calibrate_and_insert_with("127.0.0.68", "robotiq", "robotiq", &[]);
}

#[test]
fn ft_ur_on_a_controller_without_ft_raw_wrench_is_refused_saying_why() {
    const H: &str = "127.0.0.69";
    let _emulator =
        robot_rig::start_emulator(H, 60.0, ["--sensor", "ur", "--controller-version", "5.8.0"]);
    let out = Command::cargo_bin("peghole")
        .expect("binary")
        .args([
            "calibrate",
            "--robot",
            H,
            "--ft",
            "ur",
            "--no-log",
            "--keep-payload",
            "--poses",
            "8",
        ])
        .timeout(std::time::Duration::from_secs(60))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    for needle in [
        "ft_raw_wrench",
        "5.8.0",
        "PolyScope 5.9",
        "actual_TCP_force",
    ] {
        assert!(stderr.contains(needle), "{needle:?} missing: {stderr}");
    }
}

#[test]
fn wrong_ft_values_are_refused_before_connecting() {
    for (value, needle) in [
        ("robotiq:127.0.0.65:notaport", "is not a port"),
        ("foo:x", "unknown sensor kind"),
        ("ur:127.0.0.65", "ur takes no host"),
    ] {
        let out = Command::cargo_bin("peghole")
            .expect("binary")
            .args([
                "calibrate",
                "--robot",
                "127.0.0.65",
                "--ft",
                value,
                "--no-log",
            ])
            .output()
            .expect("runs");
        assert_eq!(out.status.code(), Some(1), "{value}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{value}: {stderr}");
    }
}
