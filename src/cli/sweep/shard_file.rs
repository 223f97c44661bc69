//! The shard file of `--shard K/N --out FILE`: JSON lines, a header naming the sweep (its
//! [`SweepIdentity`] and the shard) and then one line per run as it finishes; and the reading
//! side of `peghole sweep merge`, which accepts files only if they are one sweep with every run
//! index exactly once, and says which file and line break that.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, LineWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

use super::shard_env::Shard;

/// One insertion of the sweep: a line of a shard file, and an entry of `runs` in the JSON.
pub(super) use peghole_scenario::SweepRun as RunResult;

/// Everything a run's result depends on besides its index. Two shard files merge only if
/// theirs are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct SweepIdentity {
    /// Version of this line format.
    pub(super) format: u32,
    pub(super) peghole_version: String,
    /// CRC-32 and length of the executable that ran the shard: a rebuilt binary may compute
    /// other results, and the version number alone does not change with every commit.
    pub(super) executable: String,
    pub(super) n: usize,
    pub(super) seed: u64,
    pub(super) lateral_max_mm: f64,
    pub(super) tilt_max_deg: f64,
    pub(super) friction_min: f64,
    pub(super) friction_max: f64,
    /// `--stiffness-min`, N/m (`None`: the scenario's wrist, not drawn).
    #[serde(default)]
    pub(super) stiffness_min_n_per_m: Option<f64>,
    /// `--stiffness-max`, N/m.
    #[serde(default)]
    pub(super) stiffness_max_n_per_m: Option<f64>,
    /// `--clearance-min-um`, µm (`None`: the scenario's hole, not drawn).
    #[serde(default)]
    pub(super) clearance_min_um: Option<f64>,
    /// `--clearance-max-um`, µm.
    #[serde(default)]
    pub(super) clearance_max_um: Option<f64>,
    /// `--tool-mass-min-kg`, kg (`None`: the scenario's tool, not drawn).
    #[serde(default)]
    pub(super) tool_mass_min_kg: Option<f64>,
    /// `--tool-mass-max-kg`, kg.
    #[serde(default)]
    pub(super) tool_mass_max_kg: Option<f64>,
    /// The effective base scenario, as `insert --print-scenario` writes it.
    pub(super) scenario_toml: String,
}

pub(super) const LINE_FORMAT: u32 = 2;

impl SweepIdentity {
    /// What differs between two sweeps, by field, for the error message.
    pub(super) fn differences(&self, other: &SweepIdentity) -> Vec<String> {
        let mut out = Vec::new();
        let mut field = |name: &str, a: String, b: String| {
            if a != b {
                out.push(format!("{name} {a} vs {b}"));
            }
        };
        field(
            "line format",
            self.format.to_string(),
            other.format.to_string(),
        );
        field(
            "peghole version",
            self.peghole_version.clone(),
            other.peghole_version.clone(),
        );
        field(
            "executable",
            self.executable.clone(),
            other.executable.clone(),
        );
        field("--n", self.n.to_string(), other.n.to_string());
        field("--seed", self.seed.to_string(), other.seed.to_string());
        field(
            "--lateral-max-mm",
            self.lateral_max_mm.to_string(),
            other.lateral_max_mm.to_string(),
        );
        field(
            "--tilt-max-deg",
            self.tilt_max_deg.to_string(),
            other.tilt_max_deg.to_string(),
        );
        field(
            "--friction-min",
            self.friction_min.to_string(),
            other.friction_min.to_string(),
        );
        field(
            "--friction-max",
            self.friction_max.to_string(),
            other.friction_max.to_string(),
        );
        let opt = |v: Option<f64>| v.map_or("none".to_owned(), |v| v.to_string());
        field(
            "--stiffness-min",
            opt(self.stiffness_min_n_per_m),
            opt(other.stiffness_min_n_per_m),
        );
        field(
            "--stiffness-max",
            opt(self.stiffness_max_n_per_m),
            opt(other.stiffness_max_n_per_m),
        );
        field(
            "--clearance-min-um",
            opt(self.clearance_min_um),
            opt(other.clearance_min_um),
        );
        field(
            "--clearance-max-um",
            opt(self.clearance_max_um),
            opt(other.clearance_max_um),
        );
        field(
            "--tool-mass-min-kg",
            opt(self.tool_mass_min_kg),
            opt(other.tool_mass_min_kg),
        );
        field(
            "--tool-mass-max-kg",
            opt(self.tool_mass_max_kg),
            opt(other.tool_mass_max_kg),
        );
        if self.scenario_toml != other.scenario_toml {
            out.push("the base scenario (--scenario) differs".to_owned());
        }
        out
    }
}

/// The first line of a shard file (and of each shard in a concatenated file).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct Header {
    pub(super) sweep: SweepIdentity,
    pub(super) shard: Shard,
}

/// One line of a shard file: `{"header": …}` or `{"run": …}`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(super) enum Line {
    Header(Box<Header>),
    Run(RunResult),
}

/// A CRC-32 and the length of the running executable: cheap (tens of ms for a 100 MB debug
/// build) and enough to tell two builds apart; not a security measure.
pub(super) fn executable_fingerprint() -> anyhow::Result<String> {
    let path = std::env::current_exe().context("locating the peghole executable")?;
    let mut file = File::open(&path).with_context(|| {
        format!(
            "reading the executable {} (for its fingerprint)",
            path.display()
        )
    })?;
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0_u8; 1 << 20];
    let mut len: u64 = 0;
    loop {
        let got = file
            .read(&mut buf)
            .with_context(|| format!("reading the executable {}", path.display()))?;
        if got == 0 {
            break;
        }
        hasher.update(&buf[..got]);
        len += got as u64;
    }
    Ok(format!("crc32 {:08x}, {len} bytes", hasher.finalize()))
}

/// `--out`: the header first, then each run's line as soon as it is done (a line at a time, so
/// a killed job leaves whole lines and at most one cut-off last line, which the merge reports).
pub(super) struct ShardWriter {
    pub(super) path: PathBuf,
    pub(super) file: Mutex<LineWriter<File>>,
}

impl ShardWriter {
    pub(super) fn create(path: &Path, header: &Header) -> anyhow::Result<ShardWriter> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let writer = ShardWriter {
            path: path.to_owned(),
            file: Mutex::new(LineWriter::new(file)),
        };
        writer.write_line(&Line::Header(Box::new(header.clone())))?;
        Ok(writer)
    }

    pub(super) fn write_run(&self, run: &RunResult) -> anyhow::Result<()> {
        // Serialising a `RunResult` cannot fail (no maps with non-string keys), but a
        // non-finite number would come out as `null` and not read back: refuse it here.
        for (name, value) in [
            ("lateral_error_m", run.lateral_error_m),
            ("tilt_deg", run.tilt_deg),
            ("friction", run.friction),
            ("max_force_n", run.max_force_n),
            ("final_depth_m", run.final_depth_m),
            ("sim_time_s", run.sim_time_s),
            ("wall_time_s", run.wall_time_s),
        ] {
            if !value.is_finite() {
                bail!(
                    "sweep run {} (seed {}): {name} is {value}, which a shard file cannot hold",
                    run.index,
                    run.seed
                );
            }
        }
        self.write_line(&Line::Run(run.clone()))
    }

    pub(super) fn write_line(&self, line: &Line) -> anyhow::Result<()> {
        let mut text = serde_json::to_string(line)?;
        text.push('\n');
        // A poisoned lock means another run panicked mid-write; its line is cut, the file
        // is reported broken by the merge either way.
        let mut file = self
            .file
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        file.write_all(text.as_bytes())
            .and_then(|()| file.flush())
            .with_context(|| format!("writing {}", self.path.display()))
    }
}

/// Where a line came from, for error messages.
#[derive(Debug, Clone)]
pub(super) struct Location {
    pub(super) file: PathBuf,
    pub(super) line: usize,
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// Reads the shard files of `peghole sweep merge` and checks that they are one sweep with every
/// index once: the sweep's identity and its runs in index order.
pub(super) fn read_shards(files: &[PathBuf]) -> anyhow::Result<(SweepIdentity, Vec<RunResult>)> {
    let mut identity: Option<(SweepIdentity, Location)> = None;
    let mut runs: BTreeMap<usize, (RunResult, Location)> = BTreeMap::new();
    let mut duplicates: Vec<(usize, Location, Location)> = Vec::new();
    for path in files {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let mut reader = BufReader::new(file);
        let mut shard: Option<Shard> = None;
        let mut text = String::new();
        let mut line_number = 0;
        loop {
            text.clear();
            line_number += 1;
            let here = Location {
                file: path.clone(),
                line: line_number,
            };
            let got = reader
                .read_line(&mut text)
                .with_context(|| format!("{here}: cannot read the line"))?;
            if got == 0 {
                break;
            }
            if !text.ends_with('\n') {
                bail!(
                    "{here}: the file ends in the middle of a line ({got} bytes after the last \
                     newline): the shard that wrote it was cut off (killed, or out of disk); \
                     run that shard again"
                );
            }
            if text.trim().is_empty() {
                continue;
            }
            let line: Line = serde_json::from_str(&text)
                .with_context(|| format!("{here}: not a line of a sweep shard file"))?;
            match line {
                Line::Header(header) => {
                    let Header { sweep, shard: s } = *header;
                    if Shard::new(s.number, s.count).is_err() {
                        bail!("{here}: the header names shard {s}, which does not exist");
                    }
                    if sweep.n == 0 {
                        bail!("{here}: the header names a sweep of --n 0 runs");
                    }
                    match &identity {
                        None => identity = Some((sweep, here.clone())),
                        Some((first, first_at)) => {
                            let differences = first.differences(&sweep);
                            if !differences.is_empty() {
                                bail!(
                                    "{here} is from a different sweep than {first_at}: {}",
                                    differences.join("; ")
                                );
                            }
                        }
                    }
                    shard = Some(s);
                }
                Line::Run(run) => {
                    let (Some(shard), Some((sweep, _))) = (shard, &identity) else {
                        bail!("{here}: a run line before the file's header line");
                    };
                    if run.index >= sweep.n {
                        bail!(
                            "{here}: run index {} is outside the sweep's --n {}",
                            run.index,
                            sweep.n
                        );
                    }
                    if !shard.holds(run.index) {
                        bail!(
                            "{here}: run index {} does not belong to shard {shard} named by the \
                             file's header",
                            run.index
                        );
                    }
                    let seed = sweep.seed.wrapping_add(run.index as u64);
                    if run.seed != seed {
                        bail!(
                            "{here}: run {} has seed {}, the sweep's seed base gives {seed}",
                            run.index,
                            run.seed
                        );
                    }
                    match runs.get(&run.index) {
                        Some((_, first_at)) => {
                            duplicates.push((run.index, first_at.clone(), here));
                        }
                        None => {
                            runs.insert(run.index, (run, here));
                        }
                    }
                }
            }
        }
        if shard.is_none() {
            bail!("{}: no header line: not a sweep shard file", path.display());
        }
    }
    let Some((identity, _)) = identity else {
        bail!("no shard files to merge");
    };
    if !duplicates.is_empty() {
        let listed: Vec<String> = duplicates
            .iter()
            .take(10)
            .map(|(index, a, b)| format!("{index} ({a} and {b})"))
            .collect();
        bail!(
            "run indices appear more than once: {}{} ({} in all); was a shard's file given twice?",
            listed.join(", "),
            if duplicates.len() > 10 { ", …" } else { "" },
            duplicates.len()
        );
    }
    let missing: Vec<usize> = (0..identity.n).filter(|i| !runs.contains_key(i)).collect();
    if !missing.is_empty() {
        bail!(
            "run indices missing from the merge: {} ({} of {}); a shard's file is missing or \
             its job did not finish",
            index_ranges(&missing),
            missing.len(),
            identity.n
        );
    }
    Ok((identity, runs.into_values().map(|(run, _)| run).collect()))
}

/// `0, 4, 5, 6, 9` → `0, 4–6, 9` (at most 20 items, then `…`).
pub(super) fn index_ranges(sorted: &[usize]) -> String {
    let mut items: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let start = sorted[i];
        let mut end = start;
        while i + 1 < sorted.len() && sorted[i + 1] == end + 1 {
            i += 1;
            end = sorted[i];
        }
        items.push(if end == start {
            start.to_string()
        } else {
            format!("{start}–{end}")
        });
        i += 1;
    }
    if items.len() > 20 {
        items.truncate(20);
        items.push("…".to_owned());
    }
    items.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_lists_collapse_runs_of_consecutive_indices() {
        assert_eq!(index_ranges(&[0, 4, 5, 6, 9]), "0, 4–6, 9");
        assert_eq!(index_ranges(&[3]), "3");
        let many: Vec<usize> = (0..100).map(|i| 2 * i).collect();
        assert!(index_ranges(&many).ends_with(", …"));
    }
}
