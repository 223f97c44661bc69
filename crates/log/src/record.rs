//! The values that go into a log: the per-cycle record, the run description, calibration
//! samples, log levels, and what the logger reports at the end.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// The identity pose `[x, y, z, qx, qy, qz, qw]`.
pub const IDENTITY_POSE: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

/// One control cycle, as the control loop sees it. Fixed-size and `Copy`: the control thread
/// pushes one per cycle without allocating.
///
/// Wrenches are `[fx, fy, fz, tx, ty, tz]` in N and N·m; twists `[vx, vy, vz, wx, wy, wz]` in
/// m/s and rad/s; poses `[x, y, z, qx, qy, qz, qw]` in m with a unit quaternion. Sign
/// conventions are those of `docs/ARCHITECTURE.md`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Control-cycle index, counting from the first cycle of the run; consecutive records
    /// differ by one (a gap means a lost record).
    pub cycle: u64,
    /// Time of the cycle in s since the start of the run (sim time, or wall clock minus the
    /// run's start). The message log time is `RunMeta::time_offset_ns` plus this.
    pub time_s: f64,
    /// Index into `RunMeta::phase_names` of the task phase this cycle ran in.
    pub phase: u8,
    /// What the sensor reported, in {S}, bias and tool weight included (N, N·m).
    pub wrench_raw_in_sensor: [f64; 6],
    /// External wrench after bias and gravity compensation, in {S} about its origin
    /// (paper eqs. 20–21) (N, N·m).
    pub wrench_ext_in_sensor: [f64; 6],
    /// The controller's filtered input wrench, in the control frame (N, N·m).
    pub wrench_filtered: [f64; 6],
    /// Commanded `speedl` twist of the flange in {B} (m/s, rad/s).
    pub twist_cmd_in_base: [f64; 6],
    /// Measured flange pose in {B}.
    pub base_from_flange: [f64; 7],
    /// Inserted depth of the peg tip below the hole's mouth, m.
    pub depth_m: f64,
}

impl Default for CycleRecord {
    fn default() -> Self {
        Self {
            cycle: 0,
            time_s: 0.0,
            phase: 0,
            wrench_raw_in_sensor: [0.0; 6],
            wrench_ext_in_sensor: [0.0; 6],
            wrench_filtered: [0.0; 6],
            twist_cmd_in_base: [0.0; 6],
            base_from_flange: IDENTITY_POSE,
            depth_m: 0.0,
        }
    }
}

/// Geometry of the peg, the hole and the frames between them; drawn in the 3D scene and
/// stored in the `run` metadata.
///
/// Frames (`docs/ARCHITECTURE.md`): {B} base, {W} flange, {S} sensor, {T} peg tip (z along the
/// peg axis, out of the flange). The hole frame {H} has its origin at the centre of the hole's
/// mouth and z along the bore, pointing into the hole.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SceneGeometry {
    /// Peg radius, m.
    pub peg_radius_m: f64,
    /// Peg length from the flange side to the tip, m.
    pub peg_length_m: f64,
    /// Hole (bore) radius, m.
    pub hole_radius_m: f64,
    /// Hole depth, m.
    pub hole_depth_m: f64,
    /// Pose of the hole frame {H} in {B}.
    pub base_from_hole: [f64; 7],
    /// Pose of the sensor frame {S} in the flange frame {W}.
    pub flange_from_sensor: [f64; 7],
    /// Pose of the peg-tip frame {T} in the flange frame {W}.
    pub flange_from_tip: [f64; 7],
}

impl Default for SceneGeometry {
    fn default() -> Self {
        Self {
            peg_radius_m: 0.0,
            peg_length_m: 0.0,
            hole_radius_m: 0.0,
            hole_depth_m: 0.0,
            base_from_hole: IDENTITY_POSE,
            flange_from_sensor: IDENTITY_POSE,
            flange_from_tip: IDENTITY_POSE,
        }
    }
}

/// What a run was: stored in the file's `run` metadata record and its attachments.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunMeta {
    /// The command line or command name (`"insert --sim"`).
    pub command: String,
    /// Program version (`env!("CARGO_PKG_VERSION")` of the binary); also goes into the MCAP
    /// header's library string.
    pub version: String,
    /// Random seed of a simulated run, if any.
    pub seed: Option<u64>,
    /// Names of the task phases; `CycleRecord::phase` indexes this list.
    pub phase_names: Vec<String>,
    /// The effective configuration as TOML; stored as the attachment `config.toml`.
    pub config_toml: String,
    /// Controller gains as JSON.
    pub gains_json: String,
    /// The F/T calibration in use as JSON; also stored as the attachment `calibration.json`.
    pub calibration_json: String,
    /// Peg, hole and frame geometry for the 3D scene.
    pub scene: SceneGeometry,
    /// Added to every `time_s` to form message log times, ns. 0 for simulated runs
    /// (deterministic files; Foxglove shows 1970), the wall clock at start for robot runs.
    pub time_offset_ns: u64,
}

/// One static calibration sample: a pose and the raw wrench averaged while the arm held it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibSample {
    /// Flange pose in {B} at which the sample was taken.
    pub base_from_flange: [f64; 7],
    /// Raw sensor reading in {S} (N, N·m).
    pub wrench_raw_in_sensor: [f64; 6],
}

/// Severity of a program log line, as `foxglove.Log` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// Diagnostic detail.
    Debug,
    /// Normal events (phase changes, contact detected).
    Info,
    /// Something unexpected that the run survived.
    Warning,
    /// A failure.
    Error,
}

/// What the logger reports after `finish`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSummary {
    /// The file written.
    pub path: PathBuf,
    /// Cycle records written to the file.
    pub cycles_written: u64,
    /// Cycle records lost because the queue was full (or the logger had stopped). Must be 0.
    pub dropped: u64,
    /// Other events (log lines, phase changes, calibration samples) lost the same way.
    pub dropped_events: u64,
    /// All messages written, on every channel.
    pub messages_written: u64,
}
