//! A Monte Carlo sweep's runs and summary, as `peghole sweep --sim` computes them and the
//! Python package's `sweep` returns them.
//!
//! Run `i` of a sweep seeded `s` draws its initial lateral error (uniform over a disc), tilt
//! (uniform, about a uniformly random horizontal axis) and friction coefficient (uniform) from
//! its own ChaCha8 generator seeded `s + i`, so its result depends on its index only, never on
//! the thread count or the process that ran it. The summary is a function of the runs in index
//! order (plain sequential sums, sorted quantiles), so a sweep and the merge of its shards
//! (docs/cluster.md) give the same numbers to the bit. Band edges are the theory's
//! (docs/contact.md §11.2–11.3): lateral error against the half clearance and the chamfer, tilt
//! against the wedging-free limit c/μ.

use peghole_ft_calib::Calibration;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use peghole_ft_calib::FitOptions;
use peghole_sim::Sim;

use crate::calib_sim::{self, CalibSimOptions};
use crate::{Scenario, SimRunError, run_sim_insertion};

/// What a sweep draws from: the `peghole sweep` flags of the same names.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepRanges {
    /// Largest lateral error of the tip from the hole axis, mm (uniform over the disc).
    pub lateral_max_mm: f64,
    /// Largest initial tilt, degrees (uniform), about a random horizontal axis.
    pub tilt_max_deg: f64,
    /// Smallest friction coefficient (uniform).
    pub friction_min: f64,
    /// Largest friction coefficient (uniform).
    pub friction_max: f64,
    /// Smallest and largest wrist stiffness, N/m: each run draws the simulated wrist's linear
    /// stiffness log-uniformly between them (its angular stiffness scaled by the same factor,
    /// its damping kept); `None`: the base scenario's wrist.
    pub stiffness_n_per_m: Option<[f64; 2]>,
    /// Smallest and largest diametral clearance, m: each run draws the hole's diameter as the
    /// peg's plus a clearance uniform between them; `None`: the base scenario's hole.
    pub clearance_m: Option<[f64; 2]>,
    /// Smallest and largest tool mass, kg: each run draws the simulated tool's mass uniformly
    /// between them (its centre of mass kept, its inertia scaled by the same factor) and is
    /// compensated with a calibration of that tool ([`sweep_run`]); `None`: the base
    /// scenario's tool.
    pub tool_mass_kg: Option<[f64; 2]>,
}

/// One bound of [`SweepRanges`], to say which one is wrong: the CLI names it by its flag
/// ([`SweepBound::flag`]), the Python package by its keyword argument ([`SweepBound::argument`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SweepBound {
    /// Largest lateral error, mm.
    LateralMax,
    /// Largest tilt, degrees.
    TiltMax,
    /// Smallest friction coefficient.
    FrictionMin,
    /// Largest friction coefficient.
    FrictionMax,
    /// Smallest wrist stiffness, N/m.
    StiffnessMin,
    /// Largest wrist stiffness, N/m.
    StiffnessMax,
    /// Smallest diametral clearance, µm.
    ClearanceMin,
    /// Largest diametral clearance, µm.
    ClearanceMax,
    /// Smallest tool mass, kg.
    ToolMassMin,
    /// Largest tool mass, kg.
    ToolMassMax,
}

impl SweepBound {
    /// The `peghole sweep` flag that sets it.
    pub fn flag(self) -> &'static str {
        match self {
            Self::LateralMax => "--lateral-max-mm",
            Self::TiltMax => "--tilt-max-deg",
            Self::FrictionMin => "--friction-min",
            Self::FrictionMax => "--friction-max",
            Self::StiffnessMin => "--stiffness-min",
            Self::StiffnessMax => "--stiffness-max",
            Self::ClearanceMin => "--clearance-min-um",
            Self::ClearanceMax => "--clearance-max-um",
            Self::ToolMassMin => "--tool-mass-min-kg",
            Self::ToolMassMax => "--tool-mass-max-kg",
        }
    }

    /// The keyword argument of the Python package's `peghole.sweep` that sets it.
    pub fn argument(self) -> &'static str {
        match self {
            Self::LateralMax => "lateral_max_mm",
            Self::TiltMax => "tilt_max_deg",
            Self::FrictionMin => "friction_min",
            Self::FrictionMax => "friction_max",
            Self::StiffnessMin => "stiffness_min_n_per_m",
            Self::StiffnessMax => "stiffness_max_n_per_m",
            Self::ClearanceMin => "clearance_min_um",
            Self::ClearanceMax => "clearance_max_um",
            Self::ToolMassMin => "tool_mass_min_kg",
            Self::ToolMassMax => "tool_mass_max_kg",
        }
    }
}

/// A sweep range [`SweepRanges::new`] refuses. Its `Display` names the bounds by their CLI
/// flags; [`SweepRangeError::message`] names them another way (the Python arguments).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SweepRangeError {
    /// A bound outside what it may be.
    #[error("{} must be finite and {allowed}, got {value}", bound.flag())]
    OutOfRange {
        /// Which bound.
        bound: SweepBound,
        /// Its value, in the bound's unit.
        value: f64,
        /// What it may be, with the unit ("in (0, 1e9] N/m").
        allowed: &'static str,
    },
    /// A range whose smallest value is larger than its largest.
    #[error("{} {min_value} is larger than {} {max_value}", min.flag(), max.flag())]
    Inverted {
        /// The range's lower bound.
        min: SweepBound,
        /// Its value.
        min_value: f64,
        /// The range's upper bound.
        max: SweepBound,
        /// Its value.
        max_value: f64,
    },
}

impl SweepRangeError {
    /// The message with the bounds named by `name` (e.g. [`SweepBound::argument`]).
    pub fn message(&self, name: impl Fn(SweepBound) -> &'static str) -> String {
        match *self {
            Self::OutOfRange {
                bound,
                value,
                allowed,
            } => format!("{} must be finite and {allowed}, got {value}", name(bound)),
            Self::Inverted {
                min,
                min_value,
                max,
                max_value,
            } => format!(
                "{} {min_value} is larger than {} {max_value}",
                name(min),
                name(max)
            ),
        }
    }
}

/// Largest wrist stiffness a sweep may draw, N/m: far above any wrist (a bare flange is
/// ~10⁷), low enough that a typo of several orders of magnitude is refused.
const STIFFNESS_LIMIT_N_PER_M: f64 = 1e9;

/// Largest diametral clearance a sweep may draw, µm (10 mm: the fit is no longer a fit).
const CLEARANCE_LIMIT_UM: f64 = 10_000.0;
/// The heaviest tool mass a sweep may draw, kg.
const TOOL_MASS_LIMIT_KG: f64 = 50.0;

impl SweepRanges {
    /// Checked ranges, as `peghole sweep` and the Python `peghole.sweep` take them: the lateral
    /// error (mm), the tilt (degrees) and the friction bounds finite and ≥ 0; the wrist
    /// stiffness range (N/m, `[min, max]`) finite and in (0, 1e9]; the diametral clearance
    /// range (µm, `[min, max]`, stored in m) finite and in (0, 10000]; the tool mass range (kg,
    /// `[min, max]`) finite and in (0, 50] (50 kg: beyond the heaviest UR payload, the UR30's
    /// 30 kg); every range's min ≤ max.
    pub fn new(
        lateral_max_mm: f64,
        tilt_max_deg: f64,
        friction: [f64; 2],
        stiffness_n_per_m: Option<[f64; 2]>,
        clearance_um: Option<[f64; 2]>,
        tool_mass_kg: Option<[f64; 2]>,
    ) -> Result<Self, SweepRangeError> {
        use SweepBound as B;
        let check = |bound, value: f64, ok: bool, allowed| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(SweepRangeError::OutOfRange {
                    bound,
                    value,
                    allowed,
                })
            }
        };
        let ordered = |min, max, [lo, hi]: [f64; 2]| {
            if lo > hi {
                Err(SweepRangeError::Inverted {
                    min,
                    min_value: lo,
                    max,
                    max_value: hi,
                })
            } else {
                Ok(())
            }
        };
        for (bound, value) in [
            (B::LateralMax, lateral_max_mm),
            (B::TiltMax, tilt_max_deg),
            (B::FrictionMin, friction[0]),
            (B::FrictionMax, friction[1]),
        ] {
            check(bound, value, value >= 0.0, ">= 0")?;
        }
        ordered(B::FrictionMin, B::FrictionMax, friction)?;
        if let Some(range) = stiffness_n_per_m {
            for (bound, value) in [(B::StiffnessMin, range[0]), (B::StiffnessMax, range[1])] {
                let ok = value > 0.0 && value <= STIFFNESS_LIMIT_N_PER_M;
                check(bound, value, ok, "in (0, 1e9] N/m")?;
            }
            ordered(B::StiffnessMin, B::StiffnessMax, range)?;
        }
        if let Some(range) = clearance_um {
            for (bound, value) in [(B::ClearanceMin, range[0]), (B::ClearanceMax, range[1])] {
                let ok = value > 0.0 && value <= CLEARANCE_LIMIT_UM;
                check(bound, value, ok, "in (0, 10000] µm")?;
            }
            ordered(B::ClearanceMin, B::ClearanceMax, range)?;
        }
        if let Some(range) = tool_mass_kg {
            for (bound, value) in [(B::ToolMassMin, range[0]), (B::ToolMassMax, range[1])] {
                let ok = value > 0.0 && value <= TOOL_MASS_LIMIT_KG;
                check(bound, value, ok, "in (0, 50] kg")?;
            }
            ordered(B::ToolMassMin, B::ToolMassMax, range)?;
        }
        Ok(Self {
            lateral_max_mm,
            tilt_max_deg,
            friction_min: friction[0],
            friction_max: friction[1],
            stiffness_n_per_m,
            clearance_m: clearance_um.map(|[lo, hi]| [lo * 1e-6, hi * 1e-6]),
            tool_mass_kg,
        })
    }
}

/// The values one run drew.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepDraw {
    /// Lateral error of the tip from the hole axis, m.
    pub lateral_error_m: f64,
    /// Initial tilt, rad.
    pub tilt_rad: f64,
    /// Friction coefficient.
    pub friction: f64,
    /// The wrist's linear stiffness, N/m, when the sweep draws it.
    pub wrist_stiffness_n_per_m: Option<f64>,
    /// The diametral clearance, m, when the sweep draws it.
    pub clearance_m: Option<f64>,
    /// The tool's mass, kg, when the sweep draws it.
    pub tool_mass_kg: Option<f64>,
}

impl SweepRanges {
    /// The scenario of the run seeded `seed`: `base` with its initial errors and friction
    /// replaced by the draws of a ChaCha8 generator seeded `seed` (the wrist stiffness drawn
    /// last, so a sweep without it draws what it always drew).
    pub fn draw(&self, base: &Scenario, seed: u64) -> (Scenario, SweepDraw) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tau = std::f64::consts::TAU;
        // Uniform over the disc: radius ∝ √u.
        let lateral = self.lateral_max_mm * 1e-3 * rng.random::<f64>().sqrt();
        let lateral_azimuth = tau * rng.random::<f64>();
        let tilt = self.tilt_max_deg.to_radians() * rng.random::<f64>();
        let tilt_azimuth = tau * rng.random::<f64>();
        let friction =
            self.friction_min + (self.friction_max - self.friction_min) * rng.random::<f64>();
        let mut scenario = base.clone();
        scenario.sim.initial.lateral_error_in_base_m = [
            lateral * lateral_azimuth.cos(),
            lateral * lateral_azimuth.sin(),
        ];
        scenario.sim.initial.tilt_rad = tilt;
        scenario.sim.initial.tilt_axis_azimuth_rad = tilt_azimuth;
        scenario.sim.contact.friction = friction;
        let wrist_stiffness_n_per_m = self.stiffness_n_per_m.map(|[lo, hi]| {
            let k = (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp();
            let wrist = &mut scenario.sim.wrist;
            let scale = k / base.sim.wrist.linear_stiffness_n_per_m[2];
            wrist.linear_stiffness_n_per_m = [k; 3];
            for a in &mut wrist.angular_stiffness_n_m_per_rad {
                *a *= scale;
            }
            k
        });
        // Drawn after everything else, so a sweep without it draws what it always drew.
        let clearance_m = self.clearance_m.map(|[lo, hi]| {
            let c = lo + (hi - lo) * rng.random::<f64>();
            let g = &mut scenario.sim.geometry;
            g.hole_diameter_m = g.peg_diameter_m + c;
            c
        });
        // Drawn last, so a sweep without it draws what it always drew. A heavier tool of the
        // same shape: the centre of mass stays, the inertia scales with the mass.
        let tool_mass_kg = self.tool_mass_kg.map(|[lo, hi]| {
            let m = lo + (hi - lo) * rng.random::<f64>();
            let tool = &mut scenario.sim.tool;
            let scale = m / base.sim.tool.mass_kg;
            tool.mass_kg = m;
            for i in &mut tool.principal_inertia_kg_m2 {
                *i *= scale;
            }
            m
        });
        let draw = SweepDraw {
            lateral_error_m: lateral,
            tilt_rad: tilt,
            friction,
            wrist_stiffness_n_per_m,
            clearance_m,
            tool_mass_kg,
        };
        (scenario, draw)
    }
}

/// One insertion of a sweep: an entry of `runs` in `sweep --json`, and a line of a shard file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRun {
    /// The run's index in the sweep.
    pub index: usize,
    /// The run's seed: the sweep's seed plus the index (wrapping).
    pub seed: u64,
    /// Drawn lateral error, m.
    pub lateral_error_m: f64,
    /// Drawn tilt, deg.
    pub tilt_deg: f64,
    /// Drawn friction coefficient.
    pub friction: f64,
    /// Whether the peg reached the target depth.
    pub success: bool,
    /// inserted, hole_not_found, jammed, wedged, over_force_abort, unstable_contact, fault.
    pub outcome: String,
    /// Why the run failed, if it did.
    pub failure: Option<String>,
    /// Largest compensated external force magnitude, N.
    pub max_force_n: f64,
    /// Insertion depth below where the tip met the surface, m.
    pub final_depth_m: f64,
    /// Time the run spent searching for the hole, s of plant time.
    pub search_time_s: f64,
    /// Plant time of the run, s.
    pub sim_time_s: f64,
    /// The only field that depends on the machine: not part of the summary.
    pub wall_time_s: f64,
    /// The drawn wrist stiffness, N/m (absent unless the sweep draws it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_stiffness_n_per_m: Option<f64>,
    /// The drawn diametral clearance, m (absent unless the sweep draws it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clearance_m: Option<f64>,
    /// The drawn tool mass, kg (absent unless the sweep draws it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool_mass_kg: Option<f64>,
    /// The normal contact stiffness the run measured at its first touch, N/m (absent: no
    /// contact, or a fit that was not usable).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_stiffness_n_per_m: Option<f64>,
}

/// A sweep run that could not run to an outcome.
#[derive(Debug, thiserror::Error)]
#[error("sweep run {index} (seed {seed})")]
pub struct SweepRunError {
    /// The run's index.
    pub index: usize,
    /// The run's seed.
    pub seed: u64,
    /// Why.
    #[source]
    pub source: SimRunError,
}

/// Runs index `index` of the sweep seeded `seed_base` over `base`, compensated with
/// `calibration` (the sweep's one simulated calibration), logging nothing.
///
/// A run that draws the tool's mass is compensated instead with a simulated calibration of its
/// own tool, seeded `seed_base` as the sweep's is: a cell whose tool changes is calibrated
/// again, and a compensation for another mass would leave the difference of the weights in
/// every reading. It is the calibration `peghole insert --sim --calibration-seed seed_base`
/// makes of the scenario `--print-run` prints, so the replay stays exact.
pub fn sweep_run(
    base: &Scenario,
    ranges: &SweepRanges,
    calibration: &Calibration,
    seed_base: u64,
    index: usize,
) -> Result<SweepRun, SweepRunError> {
    let seed = seed_base.wrapping_add(index as u64);
    let (scenario, draw) = ranges.draw(base, seed);
    let fail = |source: SimRunError| SweepRunError {
        index,
        seed,
        source,
    };
    let own_calibration = match draw.tool_mass_kg {
        Some(_) => Some(calibrate_tool(&scenario, seed_base).map_err(fail)?),
        None => None,
    };
    let calibration = own_calibration.as_ref().unwrap_or(calibration);
    let run = run_sim_insertion(&scenario, seed, calibration, &mut (), None).map_err(fail)?;
    let r = &run.report;
    Ok(SweepRun {
        index,
        seed,
        lateral_error_m: draw.lateral_error_m,
        tilt_deg: draw.tilt_rad.to_degrees(),
        friction: draw.friction,
        success: r.success,
        outcome: r.outcome.name().to_owned(),
        failure: r.failure.as_ref().map(ToString::to_string),
        max_force_n: r.max_force_n,
        final_depth_m: r.final_depth_m,
        search_time_s: r.search_time_s,
        sim_time_s: r.plant_time_s,
        wall_time_s: r.wall_time_s,
        wrist_stiffness_n_per_m: draw.wrist_stiffness_n_per_m,
        clearance_m: draw.clearance_m,
        tool_mass_kg: draw.tool_mass_kg,
        measured_stiffness_n_per_m: r
            .contact_stiffness
            .as_ref()
            .filter(|c| c.normal_rejected.is_none())
            .map(|c| c.normal.stiffness),
    })
}

/// The simulated calibration of `scenario`'s cell seeded `seed`, as `peghole insert --sim`
/// makes it.
fn calibrate_tool(scenario: &Scenario, seed: u64) -> Result<Calibration, SimRunError> {
    let mut sim = Sim::new(&scenario.sim_config(), seed)?;
    Ok(calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )?
    .report
    .calibration)
}

/// Success and peak force of the runs in one band of one variable.
#[derive(Debug, Clone, Serialize)]
pub struct Band {
    /// `lateral`, `tilt` or `friction`.
    pub variable: &'static str,
    /// The band, in words.
    pub range: String,
    /// Runs in the band.
    pub runs: usize,
    /// Of those, the successful ones.
    pub successes: usize,
    /// `successes / runs`; NaN (JSON `null`) for an empty band.
    pub success_rate: f64,
}

/// Peak-force statistics over the runs, N.
#[derive(Debug, Clone, Serialize)]
pub struct ForceStats {
    /// Mean of the runs' peak forces.
    pub mean_n: f64,
    /// Median (nearest rank).
    pub p50_n: f64,
    /// 95th percentile (nearest rank).
    pub p95_n: f64,
    /// Largest.
    pub max_n: f64,
}

/// How long the runs that searched for the hole searched, s of plant time.
#[derive(Debug, Clone, Serialize)]
pub struct SearchStats {
    /// Runs that searched.
    pub runs: usize,
    /// Of those, the ones that ended inserted.
    pub inserted: usize,
    /// Mean search time; 0 if none searched.
    pub mean_s: f64,
    /// Longest search time; 0 if none searched.
    pub max_s: f64,
}

/// `peghole sweep --json`. Everything but `wall_time_s`, `threads`, `merged_files` and the
/// runs' `wall_time_s` is a function of the runs' results in index order: identical between a
/// sweep and the merge of its shards.
#[derive(Debug, Serialize)]
pub struct SweepSummary {
    /// Runs.
    pub n: usize,
    /// The sweep's seed base.
    pub seed: u64,
    /// Successful runs.
    pub successes: usize,
    /// `successes / n`.
    pub success_rate: f64,
    /// Peak force over the runs.
    pub peak_force: ForceStats,
    /// Search time over the runs that searched for the hole.
    pub search: SearchStats,
    /// Success by band of each drawn variable.
    pub bands: Vec<Band>,
    /// Wall time of the sweep; `null` for a merge (the shards ran elsewhere).
    pub wall_time_s: Option<f64>,
    /// Worker threads of the sweep; `null` for a merge.
    pub threads: Option<usize>,
    /// Files a merge read; `null` for a sweep run here.
    pub merged_files: Option<usize>,
    /// Every run, in index order.
    pub runs: Vec<SweepRun>,
}

impl SweepSummary {
    /// The summary of a whole sweep over `base` seeded `seed`: `runs` must be every run, in
    /// index order (the sums and the quantiles then come out the same to the bit however the
    /// runs were computed), and not empty.
    pub fn new(
        base: &Scenario,
        seed: u64,
        runs: Vec<SweepRun>,
        wall_time_s: Option<f64>,
        threads: Option<usize>,
        merged_files: Option<usize>,
    ) -> Self {
        debug_assert!(runs.iter().enumerate().all(|(i, r)| r.index == i));
        let successes = runs.iter().filter(|r| r.success).count();
        Self {
            n: runs.len(),
            seed,
            successes,
            success_rate: successes as f64 / runs.len() as f64,
            peak_force: force_stats(&runs),
            search: search_stats(&runs),
            bands: bands(&runs, base),
            wall_time_s,
            threads,
            merged_files,
            runs,
        }
    }
}

fn search_stats(runs: &[SweepRun]) -> SearchStats {
    let searched: Vec<&SweepRun> = runs.iter().filter(|r| r.search_time_s > 0.0).collect();
    let total: f64 = searched.iter().map(|r| r.search_time_s).sum();
    SearchStats {
        runs: searched.len(),
        inserted: searched.iter().filter(|r| r.success).count(),
        mean_s: if searched.is_empty() {
            0.0
        } else {
            total / searched.len() as f64
        },
        max_s: searched.iter().map(|r| r.search_time_s).fold(0.0, f64::max),
    }
}

fn force_stats(runs: &[SweepRun]) -> ForceStats {
    let mut peaks: Vec<f64> = runs.iter().map(|r| r.max_force_n).collect();
    peaks.sort_by(f64::total_cmp);
    // An empty sweep has no statistics; NaN rather than a panic on indexing.
    let quantile = |q: f64| {
        let last = peaks.len().saturating_sub(1);
        peaks
            .get((last as f64 * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    ForceStats {
        mean_n: peaks.iter().sum::<f64>() / peaks.len() as f64,
        p50_n: quantile(0.5),
        p95_n: quantile(0.95),
        max_n: peaks.last().copied().unwrap_or(f64::NAN),
    }
}

/// Success rate by band. Entry without a search needs ε₀ < (D − d)/2 + chamfer
/// (docs/contact.md §11.2); wedging is impossible below the tilt c/μ (§11.3).
fn bands(runs: &[SweepRun], base: &Scenario) -> Vec<Band> {
    let g = &base.sim.geometry;
    let half_clearance = 0.5 * (g.hole_diameter_m - g.peg_diameter_m);
    let chamfer_limit = half_clearance + g.chamfer_m;
    let c = (g.hole_diameter_m - g.peg_diameter_m) / g.hole_diameter_m;
    let mut out = Vec::new();
    let mut band = |variable: &'static str, range: String, pick: &dyn Fn(&SweepRun) -> bool| {
        let members: Vec<&SweepRun> = runs.iter().filter(|r| pick(r)).collect();
        let successes = members.iter().filter(|r| r.success).count();
        out.push(Band {
            variable,
            range,
            runs: members.len(),
            successes,
            success_rate: if members.is_empty() {
                f64::NAN
            } else {
                successes as f64 / members.len() as f64
            },
        });
    };
    let mm = |m: f64| m * 1e3;
    band(
        "lateral",
        format!("< {:.3} mm (inside the clearance)", mm(half_clearance)),
        &|r| r.lateral_error_m < half_clearance,
    );
    band(
        "lateral",
        format!(
            "{:.3}–{:.3} mm (on the chamfer)",
            mm(half_clearance),
            mm(chamfer_limit)
        ),
        &|r| r.lateral_error_m >= half_clearance && r.lateral_error_m < chamfer_limit,
    );
    band(
        "lateral",
        format!("≥ {:.3} mm (beyond the chamfer)", mm(chamfer_limit)),
        &|r| r.lateral_error_m >= chamfer_limit,
    );
    band("tilt", "< c/μ (wedging-free)".to_owned(), &|r| {
        r.tilt_deg.to_radians() < c / r.friction.max(1e-9)
    });
    band("tilt", "≥ c/μ".to_owned(), &|r| {
        r.tilt_deg.to_radians() >= c / r.friction.max(1e-9)
    });
    band("friction", "< 0.3".to_owned(), &|r| r.friction < 0.3);
    band("friction", "0.3–0.4".to_owned(), &|r| {
        (0.3..0.4).contains(&r.friction)
    });
    band("friction", "≥ 0.4".to_owned(), &|r| r.friction >= 0.4);
    // Half-decade bands of the drawn wrist stiffness and clearance (only when the sweep drew
    // them): edges at 1, 2, 5 × 10ⁿ, those that hold none of the runs' range left out.
    let stiffness: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.wrist_stiffness_n_per_m)
        .collect();
    for (a, b) in half_decades(&stiffness) {
        band("stiffness", format!("{a:.0e}–{b:.0e} N/m"), &|r| {
            r.wrist_stiffness_n_per_m.is_some_and(|k| k >= a && k < b)
        });
    }
    let clearance_um: Vec<f64> = runs
        .iter()
        .filter_map(|r| r.clearance_m)
        .map(|c| c * 1e6)
        .collect();
    for (a, b) in half_decades(&clearance_um) {
        band("clearance", format!("{a:.0}–{b:.0} µm"), &|r| {
            r.clearance_m.is_some_and(|c| c * 1e6 >= a && c * 1e6 < b)
        });
    }
    let tool_mass_kg: Vec<f64> = runs.iter().filter_map(|r| r.tool_mass_kg).collect();
    for (a, b) in half_decades(&tool_mass_kg) {
        band("tool mass", format!("{a}–{b} kg"), &|r| {
            r.tool_mass_kg.is_some_and(|m| m >= a && m < b)
        });
    }
    out
}

/// The half-decade bands (edges 1, 2, 5 × 10ⁿ) that hold some of `values`' range.
fn half_decades(values: &[f64]) -> Vec<(f64, f64)> {
    let (Some(lo), Some(hi)) = (
        values.iter().copied().reduce(f64::min),
        values.iter().copied().reduce(f64::max),
    ) else {
        return Vec::new();
    };
    if !(lo > 0.0 && hi.is_finite()) {
        return Vec::new();
    }
    let mut edges = Vec::new();
    let mut decade = 10f64.powi(lo.log10().floor() as i32);
    while decade <= hi {
        for m in [1.0, 2.0, 5.0] {
            edges.push(m * decade);
        }
        decade *= 10.0;
    }
    edges.push(decade);
    edges
        .windows(2)
        .map(|pair| (pair[0], pair[1]))
        .filter(|&(a, b)| b > lo && a <= hi)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ranges() -> SweepRanges {
        SweepRanges {
            lateral_max_mm: 0.6,
            tilt_max_deg: 3.0,
            friction_min: 0.2,
            friction_max: 0.5,
            stiffness_n_per_m: None,
            clearance_m: None,
            tool_mass_kg: None,
        }
    }

    #[test]
    fn new_checks_every_range_and_names_the_bound() {
        let ok = SweepRanges::new(0.6, 3.0, [0.2, 0.5], None, None, None).expect("defaults");
        assert_eq!(ok, ranges());
        let both = SweepRanges::new(
            0.6,
            3.0,
            [0.2, 0.5],
            Some([5e3, 2e5]),
            Some([20.0, 200.0]),
            Some([0.5, 3.0]),
        )
        .expect("valid");
        assert_eq!(both.tool_mass_kg, Some([0.5, 3.0]));
        assert_eq!(both.stiffness_n_per_m, Some([5e3, 2e5]));
        assert_eq!(both.clearance_m, Some([20.0 * 1e-6, 200.0 * 1e-6]));
        let cases = [
            (
                SweepRanges::new(f64::NAN, 3.0, [0.2, 0.5], None, None, None),
                SweepBound::LateralMax,
            ),
            (
                SweepRanges::new(0.6, -1.0, [0.2, 0.5], None, None, None),
                SweepBound::TiltMax,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.6, 0.5], None, None, None),
                SweepBound::FrictionMin,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.2, 0.5], Some([0.0, 1e4]), None, None),
                SweepBound::StiffnessMin,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.2, 0.5], Some([1e3, 2e9]), None, None),
                SweepBound::StiffnessMax,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.2, 0.5], None, Some([200.0, 20.0]), None),
                SweepBound::ClearanceMin,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.2, 0.5], None, None, Some([0.5, 60.0])),
                SweepBound::ToolMassMax,
            ),
            (
                SweepRanges::new(0.6, 3.0, [0.2, 0.5], None, None, Some([f64::NAN, 1.0])),
                SweepBound::ToolMassMin,
            ),
        ];
        for (result, bound) in cases {
            let err = result.expect_err("refused");
            let named = match err {
                SweepRangeError::OutOfRange { bound, .. } => bound,
                SweepRangeError::Inverted { min, .. } => min,
            };
            assert_eq!(named, bound, "{err}");
            assert!(err.to_string().contains(bound.flag()), "{err}");
            let message = err.message(SweepBound::argument);
            assert!(message.contains(bound.argument()), "{message}");
        }
    }

    #[test]
    fn a_draw_depends_on_its_seed_only_and_stays_in_range() {
        let base = Scenario::default();
        let r = ranges();
        let (a, da) = r.draw(&base, 11);
        let (b, db) = r.draw(&base, 11);
        assert_eq!(da, db);
        assert_eq!(a.to_toml().expect("toml"), b.to_toml().expect("toml"));
        let (_, dc) = r.draw(&base, 12);
        assert_ne!(da, dc);
        for seed in 0..200 {
            let (s, d) = r.draw(&base, seed);
            assert!((0.0..=0.6e-3).contains(&d.lateral_error_m), "{d:?}");
            assert!((0.0..=3f64.to_radians()).contains(&d.tilt_rad), "{d:?}");
            assert!((0.2..=0.5).contains(&d.friction), "{d:?}");
            let [x, y] = s.sim.initial.lateral_error_in_base_m;
            assert!((x.hypot(y) - d.lateral_error_m).abs() < 1e-15);
            assert_eq!(s.sim.contact.friction, d.friction);
        }
    }

    #[test]
    fn a_drawn_tool_mass_stays_in_range_and_keeps_the_centre_of_mass() {
        let base = Scenario::default();
        let r = SweepRanges {
            tool_mass_kg: Some([0.5, 3.0]),
            ..ranges()
        };
        let mut masses = Vec::new();
        for seed in 0..200 {
            let (s, d) = r.draw(&base, seed);
            let m = d.tool_mass_kg.expect("drawn");
            assert!((0.5..=3.0).contains(&m), "{d:?}");
            assert_eq!(s.sim.tool.mass_kg, m);
            assert_eq!(
                s.sim.tool.centroid_in_flange_m,
                base.sim.tool.centroid_in_flange_m
            );
            let scale = m / base.sim.tool.mass_kg;
            for (i, i0) in s
                .sim
                .tool
                .principal_inertia_kg_m2
                .iter()
                .zip(base.sim.tool.principal_inertia_kg_m2)
            {
                assert!((i / i0 - scale).abs() < 1e-12);
            }
            // The other draws are those of a sweep that does not draw the mass.
            let (_, without) = ranges().draw(&base, seed);
            assert_eq!(
                (d.lateral_error_m, d.tilt_rad),
                (without.lateral_error_m, without.tilt_rad)
            );
            masses.push(m);
        }
        // Uniform: both halves of the range are drawn.
        assert!(masses.iter().any(|&m| m < 1.75) && masses.iter().any(|&m| m > 1.75));
    }

    fn run(index: usize, success: bool, max_force_n: f64, search_time_s: f64) -> SweepRun {
        SweepRun {
            index,
            seed: index as u64,
            lateral_error_m: 0.0,
            tilt_deg: 0.0,
            friction: 0.25,
            success,
            outcome: if success { "inserted" } else { "jammed" }.to_owned(),
            failure: None,
            max_force_n,
            final_depth_m: 0.0,
            search_time_s,
            sim_time_s: 1.0,
            wall_time_s: 0.1,
            wrist_stiffness_n_per_m: None,
            clearance_m: None,
            tool_mass_kg: None,
            measured_stiffness_n_per_m: None,
        }
    }

    #[test]
    fn the_summary_counts_quantiles_and_empty_bands() {
        let runs = vec![
            run(0, true, 30.0, 0.0),
            run(1, false, 10.0, 2.0),
            run(2, true, 20.0, 4.0),
        ];
        let s = SweepSummary::new(&Scenario::default(), 5, runs, None, None, Some(2));
        assert_eq!((s.n, s.seed, s.successes), (3, 5, 2));
        assert_eq!(s.peak_force.p50_n, 20.0);
        assert_eq!(s.peak_force.max_n, 30.0);
        assert_eq!(s.peak_force.mean_n, 20.0);
        assert_eq!((s.search.runs, s.search.inserted), (2, 1));
        assert_eq!((s.search.mean_s, s.search.max_s), (3.0, 4.0));
        let high_friction = s.bands.iter().find(|b| b.range == "≥ 0.4").expect("band");
        assert_eq!(high_friction.runs, 0);
        assert!(high_friction.success_rate.is_nan());
    }
}
