//! `peghole teach`: write the `[cell]` table — where the hole is — from the arm's pose.
//!
//! The operator jogs the arm (freedrive, or the pendant) until the peg stands coaxial in the
//! hole entry: its tip centred on the entry, its axis along the bore. The hole entry frame is
//! then the tip frame: `base_from_hole = base_from_flange · flange_from_tip`. `teach` reads the
//! flange pose over RTDE (`actual_TCP_pose`, with the pendant's TCP offset required to be zero
//! so that it is the flange), averages it over `--average-s`, refuses if the arm moved in that
//! time, and writes the `[cell]` table atomically, with the tip and the sensor origin from
//! `--scenario`'s `[cell]` (or the defaults). `--from-pose` takes a flange pose copied from the
//! pendant instead.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3, Vector4};
use serde::Serialize;

use peghole_scenario::{CellConfig, PoseSpec, Scenario};
use peghole_spatial::ur_pose_to_isometry;
use peghole_ur_io::RtdeClient;

/// Flags of `peghole teach`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("source").args(["robot", "from_pose"]).required(true)))]
pub struct Args {
    /// Read the flange pose from the UR controller at this address (RTDE).
    #[arg(long, value_name = "HOST")]
    pub robot: Option<String>,
    /// RTDE port of the controller.
    #[arg(long, default_value_t = 30004)]
    pub rtde_port: u16,
    /// The flange pose as the pendant shows it (TCP offset zero): "x,y,z,rx,ry,rz" in m and
    /// rad (base frame, rotation vector).
    #[arg(long, value_name = "x,y,z,rx,ry,rz", allow_hyphen_values = true)]
    pub from_pose: Option<String>,
    /// Scenario (or cell file) whose `[cell]` gives the tip and the sensor origin on the
    /// flange (default: the built-in tool).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Write the `[cell]` table here (atomically).
    #[arg(short = 'o', long, value_name = "cell.toml")]
    pub output: PathBuf,
    /// Average the pose over this long, s.
    #[arg(long, default_value_t = 0.5)]
    pub average_s: f64,
    /// Refuse when the flange moves more than this while averaging, mm.
    #[arg(long, default_value_t = 0.02)]
    pub max_motion_mm: f64,
    /// Refuse when the flange turns more than this while averaging, degrees.
    #[arg(long, default_value_t = 0.02)]
    pub max_rotation_deg: f64,
    /// Print the taught hole as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The cell file `teach` writes.
#[derive(Serialize)]
struct CellFile<'a> {
    cell: &'a CellConfig,
}

/// What `teach` measured.
#[derive(Debug, Serialize)]
struct Taught {
    source: String,
    samples: usize,
    /// Largest distance of a sample's flange origin from the mean, m.
    spread_m: f64,
    /// Largest angle of a sample's flange orientation from the mean, rad.
    spread_rad: f64,
    hole_in_base: PoseSpec,
    output: PathBuf,
}

/// Runs `peghole teach`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    check_limits(&args)?;
    let tool = match &args.scenario {
        Some(path) => tool_cell(path)?,
        None => CellConfig::default(),
    };
    let (base_from_flange, source, samples, spread_m, spread_rad) =
        match (&args.robot, &args.from_pose) {
            (_, Some(text)) => (
                ur_pose_to_isometry(&parse_pose(text)?),
                "--from-pose".to_owned(),
                1,
                0.0,
                0.0,
            ),
            (Some(host), None) => {
                let poses = read_poses(host, args.rtde_port, args.average_s)?;
                let (mean, spread_m, spread_rad) = average(&poses);
                if spread_m > args.max_motion_mm * 1e-3
                    || spread_rad > args.max_rotation_deg.to_radians()
                {
                    bail!(
                        "the arm moved while the pose was averaged ({:.3} mm, {:.3}° over {:.2} s; \
                         limits {} mm, {}°): hold it still (freedrive released) and teach again",
                        spread_m * 1e3,
                        spread_rad.to_degrees(),
                        args.average_s,
                        args.max_motion_mm,
                        args.max_rotation_deg
                    );
                }
                (
                    mean,
                    format!("RTDE {host}:{}", args.rtde_port),
                    poses.len(),
                    spread_m,
                    spread_rad,
                )
            }
            (None, None) => bail!("give --robot HOST or --from-pose \"x,y,z,rx,ry,rz\""),
        };
    let base_from_hole = base_from_flange * tool.flange_from_tip();
    let cell = CellConfig {
        hole_in_base: PoseSpec::from_isometry(&base_from_hole),
        ..tool
    };
    cell.validate()?;
    write_cell(&args.output, &cell, &source)?;
    let taught = Taught {
        source,
        samples,
        spread_m,
        spread_rad,
        hole_in_base: cell.hole_in_base,
        output: args.output.clone(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&taught)?);
    } else {
        let t = taught.hole_in_base.translation_m;
        let axis = base_from_hole.rotation * Vector3::z();
        println!(
            "peghole teach ({}, {} samples)",
            taught.source, taught.samples
        );
        println!(
            "hole entry   ({:.5}, {:.5}, {:.5}) m, axis into the hole ({:.4}, {:.4}, {:.4}) in the base",
            t[0], t[1], t[2], axis.x, axis.y, axis.z
        );
        println!(
            "stillness    {:.4} mm, {:.4}° over the average",
            taught.spread_m * 1e3,
            taught.spread_rad.to_degrees()
        );
        println!("written      {}", taught.output.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn check_limits(args: &Args) -> anyhow::Result<()> {
    for (flag, value, max) in [
        ("--average-s", args.average_s, 60.0),
        ("--max-motion-mm", args.max_motion_mm, 10.0),
        ("--max-rotation-deg", args.max_rotation_deg, 10.0),
    ] {
        if !(value.is_finite() && value > 0.0 && value <= max) {
            bail!("{flag} must be in (0, {max}], got {value}");
        }
    }
    Ok(())
}

/// The tool part of a `[cell]` (tip and sensor origin) from a scenario or a cell file; keys it
/// leaves out are the built-in tool's (a `[cell]`-only file reads as a scenario).
fn tool_cell(path: &Path) -> anyhow::Result<CellConfig> {
    Ok(Scenario::load(path)?.cell)
}

/// `"x,y,z,rx,ry,rz"` (commas or spaces, optional brackets, as the pendant prints `p[…]`).
fn parse_pose(text: &str) -> anyhow::Result<[f64; 6]> {
    let inner = text
        .trim()
        .trim_start_matches('p')
        .trim_start_matches('[')
        .trim_end_matches(']');
    let values: Vec<f64> = inner
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<f64>()
                .with_context(|| format!("--from-pose: `{s}` is not a number"))
        })
        .collect::<anyhow::Result<_>>()?;
    let pose: [f64; 6] = values.try_into().map_err(|v: Vec<f64>| {
        anyhow::anyhow!(
            "--from-pose needs 6 numbers \"x,y,z,rx,ry,rz\" (m, rad), got {}",
            v.len()
        )
    })?;
    if let Some(bad) = pose.iter().find(|v| !v.is_finite()) {
        bail!("--from-pose: {bad} is not a finite number");
    }
    if pose[..3].iter().any(|v| v.abs() > 5.0) {
        bail!("--from-pose: a position beyond 5 m is not a UR flange pose (m, not mm?)");
    }
    Ok(pose)
}

/// Flange poses over `average_s` of controller time, read over RTDE.
fn read_poses(host: &str, port: u16, average_s: f64) -> anyhow::Result<Vec<Isometry3<f64>>> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    rt.block_on(async {
        let timeout = Duration::from_secs(5);
        let mut rtde = RtdeClient::connect(host, port, timeout)
            .await
            .with_context(|| format!("connecting to RTDE at {host}:{port}"))?;
        rtde.negotiate_v2().await.context("RTDE protocol v2")?;
        let version = rtde
            .controller_version()
            .await
            .context("controller version")?;
        let recipe = rtde
            .setup_outputs(
                version.max_output_hz(),
                &["timestamp", "actual_TCP_pose", "tcp_offset"],
            )
            .await
            .context("RTDE output recipe")?;
        rtde.start().await.context("starting the RTDE stream")?;
        let mut poses = Vec::new();
        let mut first_s = None;
        loop {
            let data = tokio::time::timeout(timeout, rtde.recv_data())
                .await
                .map_err(|_| anyhow::anyhow!("no RTDE data from {host} within 5 s"))?
                .context("reading RTDE data")?;
            let values = recipe.decode(&data.payload).context("decoding RTDE data")?;
            let (Some(t), Some(pose), Some(tcp)) = (
                values[0].as_f64(),
                values[1].as_vector6d(),
                values[2].as_vector6d(),
            ) else {
                bail!("RTDE data of unexpected types from {host}");
            };
            if tcp.iter().any(|v| v.abs() > 1e-9) {
                bail!(
                    "the controller's TCP offset is {tcp:?}: set it to zero on the pendant \
                     (peghole's tip is in the cell file, and actual_TCP_pose must be the flange)"
                );
            }
            if pose.iter().any(|v| !v.is_finite()) {
                bail!("non-finite pose from the controller: {pose:?}");
            }
            let start = *first_s.get_or_insert(t);
            poses.push(ur_pose_to_isometry(&pose));
            if t - start >= average_s {
                break;
            }
        }
        rtde.pause().await.ok();
        Ok(poses)
    })
}

/// The mean pose (translation mean, sign-aligned quaternion mean) and the largest deviation of
/// a sample from it in position (m) and angle (rad).
fn average(poses: &[Isometry3<f64>]) -> (Isometry3<f64>, f64, f64) {
    let n = poses.len() as f64;
    let first = poses[0].rotation.coords;
    let mut t = Vector3::zeros();
    let mut q = Vector4::zeros();
    for p in poses {
        t += p.translation.vector;
        let c = p.rotation.coords;
        q += if c.dot(&first) < 0.0 { -c } else { c };
    }
    let mean = Isometry3::from_parts(
        (t / n).into(),
        UnitQuaternion::from_quaternion(Quaternion::from(q / n)),
    );
    let spread_m = poses
        .iter()
        .map(|p| (p.translation.vector - mean.translation.vector).norm())
        .fold(0.0, f64::max);
    let spread_rad = poses
        .iter()
        .map(|p| p.rotation.angle_to(&mean.rotation))
        .fold(0.0, f64::max);
    (mean, spread_m, spread_rad)
}

fn write_cell(path: &Path, cell: &CellConfig, source: &str) -> anyhow::Result<()> {
    let body = toml::to_string_pretty(&CellFile { cell }).context("writing the cell as TOML")?;
    let text = format!(
        "# The cell as peghole teach taught it from {source}: the hole entry frame (z into the\n\
         # hole), the peg tip and the sensor origin on the flange. Use it with\n\
         # `peghole insert --robot … --cell {}`.\n{body}",
        path.display()
    );
    crate::cli::calibrate::write_atomically(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pendant_poses_parse_and_bad_ones_are_named() {
        assert_eq!(
            parse_pose("p[0.1, -0.2, 0.3, 3.0, 0, 0]").expect("parses"),
            [0.1, -0.2, 0.3, 3.0, 0.0, 0.0]
        );
        assert_eq!(parse_pose("0.1,-0.2,0.3,3.0,0,0").expect("parses")[1], -0.2);
        for (text, needle) in [
            ("0.1,0.2", "6 numbers"),
            ("0.1,0.2,0.3,a,0,0", "`a` is not a number"),
            ("0.1,0.2,0.3,NaN,0,0", "finite"),
            ("100,200,300,0,0,0", "beyond 5 m"),
        ] {
            let err = parse_pose(text).expect_err(text).to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
    }

    #[test]
    fn the_average_is_the_mean_pose_and_reports_the_spread() {
        let a = ur_pose_to_isometry(&[0.4, 0.0, 0.3, 3.0, 0.0, 0.0]);
        let b = ur_pose_to_isometry(&[0.4002, 0.0, 0.3, 3.0, 0.0, 0.002]);
        let (mean, spread_m, spread_rad) = average(&[a, b]);
        assert!((mean.translation.x - 0.4001).abs() < 1e-12);
        assert!((spread_m - 1e-4).abs() < 1e-9);
        let half = a.rotation.angle_to(&b.rotation) / 2.0;
        assert!((spread_rad - half).abs() < 1e-6, "{spread_rad} vs {half}");
    }
}
