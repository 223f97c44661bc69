//! The scenario: every physical quantity of the simulated cell, with the paper's set-up as the
//! default.
//!
//! Each section is `#[serde(default, deny_unknown_fields)]`: a scenario file may give only the
//! keys it changes, and a misspelt key is an error rather than a silently ignored value.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// The whole simulated cell. `SimConfig::default()` mirrors the paper's experiment (UR5, ATI
/// Mini45, Robotiq 2F-85, wooden Ø 25 mm peg, 0.1 mm diametral clearance).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Peg and hole dimensions, hole placement.
    pub geometry: GeometryConfig,
    /// Friction and contact stiffness.
    pub contact: ContactConfig,
    /// Time step and rapier solver settings.
    pub solver: SolverConfig,
    /// Mass properties of everything on the tool side of the sensor.
    pub tool: ToolConfig,
    /// The finite 6-DoF compliance between the flange and the tool.
    pub wrist: WristComplianceConfig,
    /// The F/T sensor's true mounting, bias and noise (what calibration has to find).
    pub sensor: SensorConfig,
    /// The UR `speedl` velocity loop and the gravity direction in the base frame.
    pub robot: RobotConfig,
    /// Where the peg starts relative to the hole, and how far the true hole is from the
    /// taught one.
    pub initial: InitialConfig,
    /// The hole entry frame as taught, in the robot base: origin at the entry centre, z along
    /// the bore axis into the hole, any orientation (default: 0.45 m in front of the base at
    /// 0.05 m height, axis straight down). The true hole is this pose moved by the teaching
    /// error of [`InitialConfig`]. Not a key of `[sim]`: a scenario sets it from its
    /// `[cell.hole_in_base]`, so the simulated cell and what the program believes cannot
    /// disagree by accident.
    #[serde(skip, default = "default_hole_in_base")]
    pub hole_in_base: Isometry3<f64>,
}

/// The default taught hole: entry centre at (0.45, 0, 0.05) m, axis along −z of the base.
pub fn default_hole_in_base() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.45, 0.0, 0.05),
        UnitQuaternion::from_scaled_axis(Vector3::new(std::f64::consts::PI, 0.0, 0.0)),
    )
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            geometry: GeometryConfig::default(),
            contact: ContactConfig::default(),
            solver: SolverConfig::default(),
            tool: ToolConfig::default(),
            wrist: WristComplianceConfig::default(),
            sensor: SensorConfig::default(),
            robot: RobotConfig::default(),
            initial: InitialConfig::default(),
            hole_in_base: default_hole_in_base(),
        }
    }
}

impl SimConfig {
    /// The reference two-point insertion (the `sim/step/default_insertion` bench, the
    /// allocation test and the `step_timing` example run it): the default cell with the peg
    /// tilted 1.5° about the entry plane's x direction, its tip 30 µm off the hole axis along
    /// base y and 1 mm above the entry, on a passive wrist compliance at the tip (2e4 N/m,
    /// 20 N·m/rad, 140 N·s/m). Driven straight down at 5 mm/s (no controller), it meets
    /// one-point contact, then two-point contact from ℓ ≈ 4 mm, and slides: the contact load of
    /// an insertion (`tests/step_allocations.rs` checks two or more contacts over steps
    /// 2000–3000).
    pub fn reference_insertion() -> Self {
        let mut c = Self::default();
        c.wrist.linear_stiffness_n_per_m = [2.0e4; 3];
        c.wrist.angular_stiffness_n_m_per_rad = [20.0; 3];
        c.wrist.linear_damping_n_s_per_m = [140.0; 3];
        c.initial.tilt_rad = 1.5_f64.to_radians();
        c.initial.tilt_axis_azimuth_rad = 0.0;
        c.initial.lateral_error_in_base_m = [0.0, 30e-6];
        c.initial.tip_height_m = 0.001;
        c
    }
}

/// Peg and hole geometry (m). The hole is a blind bore in a block whose top face is the hole
/// entry plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometryConfig {
    /// Peg diameter d, m. Paper: 25.0 mm wood peg.
    pub peg_diameter_m: f64,
    /// Peg length, m (the part below the gripper fingers that can touch the hole block).
    pub peg_length_m: f64,
    /// Hole diameter D, m. Paper: 0.1 mm clearance → 25.1 mm.
    pub hole_diameter_m: f64,
    /// Bore depth, m.
    pub hole_depth_m: f64,
    /// Width (= height) of the 45° chamfer at the hole entry, m; 0 for a sharp rim.
    /// 0.5 mm is a typical machined break-edge and lets a peg that lands up to
    /// chamfer + (D − d)/2 off-axis slide in (docs/contact.md §4.4, §11.2).
    pub chamfer_m: f64,
    /// How the bore's contacts are computed: `exact` (the round, chamfered bore's own contact
    /// generator: no facets, a handful of contacts) or `staves` (a compound of
    /// `bore_staves` convex staves through rapier's general GJK/EPA path, the cross-check).
    pub bore_contact: BoreContact,
    /// Number of flat staves approximating the round bore with `bore_contact = "staves"`. The peg can sink
    /// R(1/cos(π/N) − 1) ≈ Rπ²/(2N²) further into a facet corner (3.8 µm at N = 128, 0.95 µm
    /// at 256, against a 50 µm radial gap; docs/contact.md §4.2); cost grows linearly with N.
    pub bore_staves: u32,
    /// Thickness of the floor plate under the bore, m (≥ 3 mm keeps parry's EPA away from
    /// thin-plate failures, docs/contact.md §4.3).
    pub wall_thickness_m: f64,
}

impl Default for GeometryConfig {
    fn default() -> Self {
        Self {
            peg_diameter_m: 0.0250,
            peg_length_m: 0.060,
            hole_diameter_m: 0.0251,
            hole_depth_m: 0.030,
            chamfer_m: 0.0005,
            bore_contact: BoreContact::Exact,
            bore_staves: 128,
            wall_thickness_m: 0.003,
        }
    }
}

/// The bore's contact model (see [`GeometryConfig::bore_contact`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoreContact {
    /// Exact cylinder-in-bore contact from the signed distances of the two solids.
    Exact,
    /// A ring of convex staves, through rapier's general convex–convex contact.
    Staves,
}

/// Contact law between the peg and the hole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactConfig {
    /// Coulomb friction coefficient μ (wood on wood ≈ 0.3–0.4).
    pub friction: f64,
    /// Natural frequency of rapier's soft contact, Hz. The contact acts as a spring
    /// k = m_eff·ω² (ω = 2πf), so a force F on effective mass m_eff penetrates
    /// δ = F/(m_eff·ω²) (docs/contact.md §3). 2 kHz on the ~1 kg tool gives 0.3 µm at 20 N,
    /// far below the 50 µm radial gap, and k ≫ the wrist compliance.
    pub stiffness_frequency_hz: f64,
    /// Damping ratio of the soft contact. rapier's default ζ = 10 is load-bearing: it makes
    /// the contact a heavily over-damped correction rather than a bouncing spring.
    pub damping_ratio: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        Self {
            friction: 0.3,
            stiffness_frequency_hz: 2000.0,
            damping_ratio: 10.0,
        }
    }
}

/// Time step and solver settings (docs/contact.md §2 explains each departure from rapier's
/// defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverConfig {
    /// Physics step = control period, s. 1 ms: a 1 kHz controller-in-the-loop.
    pub dt_s: f64,
    /// TGS substeps per step (rapier's `num_solver_iterations`).
    pub substeps: u32,
    /// PGS sweeps per substep of rapier's solver, which the stave bore runs (the exact bore
    /// solves its contacts directly, `contact_solver.rs`, and ignores this). 40, because a peg
    /// in two-point contact is squeezed between the
    /// bore's opposite walls, and the internal force that sets its friction is badly
    /// conditioned for Gauss–Seidel: the two contacts lie ℓ (5–25 mm) apart on a tool whose
    /// centre of mass is ~0.12 m above them, so an impulse at one is almost undone at the other
    /// (their 2×2 Delassus block has k₁₂²/(k₁₁k₂₂) ≈ 0.999 at ℓ = 15 mm with the default tool),
    /// and each sweep removes only a few per cent of the error in that force. Unconverged, it
    /// rang at ~150 Hz, the friction stuck through part of every cycle and the insertion force
    /// fell 10–26 % below Whitney's at ℓ/d 0.5–0.9 with 10 sweeps (50–90 % on a 16 mm peg);
    /// the 25 mm peg converged with 15–20 in the cases tried, the 16 mm peg of
    /// `tests/whitney.rs` needs 30–40. The wrist is an explicit force, so the joint-spring
    /// pitfall of docs/contact.md §7 does not arise.
    pub pgs_iterations: u32,
    /// Contact prediction distance, m: contacts closer than this are tracked speculatively.
    /// It must exceed the distance the peg moves in one step (5 µm at 5 mm/s) with margin,
    /// but a value above the 50 µm gap makes every stave around a centred peg a contact.
    pub prediction_distance_m: f64,
    /// rapier's `length_unit`, m: scales its slop, velocity caps and thresholds; 1 cm
    /// matches a 25 mm part (docs/contact.md §2).
    pub length_unit_m: f64,
    /// Merge manifolds with normals within ~5° before the solver (docs/contact.md §2). Off by
    /// default: the exact bore's contact patch points each carry their own normal and a
    /// warm start matched by position, which clustering would re-match at the prediction
    /// distance (the floor test then settles 5 % off). For `bore_contact = "staves"` it cuts
    /// the adjacent staves' contacts to a few clusters, ~1.3× faster at equal two-point
    /// accuracy; docs/contact.md measured it 7–21 % low on force at ℓ/d ≈ 0.9.
    pub contact_clustering: bool,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            dt_s: 1.0e-3,
            substeps: 4,
            pgs_iterations: 40,
            prediction_distance_m: 5.0e-5,
            length_unit_m: 0.01,
            contact_clustering: false,
        }
    }
}

/// Everything mounted on the tool side of the sensor (adapter, gripper, fingers, peg),
/// carried by one rigid body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ToolConfig {
    /// Total tool-side mass, kg. Robotiq 2F-85 0.925 kg + coupling + 17.7 g wood peg.
    pub mass_kg: f64,
    /// Centre of mass in the flange frame {W}, m.
    pub centroid_in_flange_m: [f64; 3],
    /// Principal moments of inertia about the centre of mass, along the flange axes, kg·m².
    pub principal_inertia_kg_m2: [f64; 3],
    /// Distance of the peg tip from the flange along the flange z axis, m
    /// (sensor + coupling + gripper + the part of the peg below the fingers).
    pub tip_offset_m: f64,
}

impl Default for ToolConfig {
    fn default() -> Self {
        Self {
            mass_kg: 0.98,
            centroid_in_flange_m: [0.002, -0.001, 0.075],
            principal_inertia_kg_m2: [2.6e-3, 2.2e-3, 1.1e-3],
            tip_offset_m: 0.20,
        }
    }
}

/// The 6-DoF spring-damper between the flange and the tool (arm, coupling and grasp
/// compliance lumped), diagonal in axes parallel to the flange, about a compliance centre on
/// the peg axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WristComplianceConfig {
    /// Height L_g of the compliance centre above the peg tip along the peg axis, m.
    /// 0 = at the tip (RCC-like: slides in); 0.15 m ≈ at the sensor (jams, Whitney 1982).
    pub centre_above_tip_m: f64,
    /// Translational stiffness along the flange x, y, z axes, N/m.
    pub linear_stiffness_n_per_m: [f64; 3],
    /// Rotational stiffness about the flange x, y, z axes, N·m/rad.
    pub angular_stiffness_n_m_per_rad: [f64; 3],
    /// Translational damping, N·s/m (≈ ζ 0.5 on the tool mass with the default stiffness).
    pub linear_damping_n_s_per_m: [f64; 3],
    /// Rotational damping, N·m·s/rad.
    pub angular_damping_n_m_s_per_rad: [f64; 3],
}

impl Default for WristComplianceConfig {
    fn default() -> Self {
        Self {
            centre_above_tip_m: 0.0,
            // Soft enough that the paper's admittance gains (B = 160 N·s/m) keep a phase
            // margin with the default speedl lag and delay: crossover K/B ≈ 30 rad/s.
            linear_stiffness_n_per_m: [5.0e3, 5.0e3, 5.0e3],
            angular_stiffness_n_m_per_rad: [20.0, 20.0, 20.0],
            linear_damping_n_s_per_m: [70.0, 70.0, 70.0],
            angular_damping_n_m_s_per_rad: [0.6, 0.6, 0.3],
        }
    }
}

/// The F/T sensor's true parameters: mounting, bias, noise and resolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Mounting angle θ about the flange z axis, rad: `R_SW = Rz(θ)ᵀ` (paper eq. 9).
    pub theta_rad: f64,
    /// Extra mounting roll about the flange x axis, rad (a misalignment the paper's model
    /// cannot see; 0 by default).
    pub roll_rad: f64,
    /// Extra mounting pitch about the flange y axis, rad.
    pub pitch_rad: f64,
    /// Origin of the sensor measurement frame in the flange frame, m.
    pub origin_in_flange_m: [f64; 3],
    /// Force bias F0, N, in {S}.
    pub bias_force_n: [f64; 3],
    /// Torque bias M0, N·m, in {S}.
    pub bias_torque_n_m: [f64; 3],
    /// Standard deviation of the white force noise per axis, N (Mini45 ≈ 1/16 N resolution).
    pub noise_force_std_n: f64,
    /// Standard deviation of the white torque noise per axis, N·m.
    pub noise_torque_std_n_m: f64,
    /// Counts per newton of the reported force (ATI `cfgcpf`; the Net F/T default is 1e6).
    pub counts_per_force: f64,
    /// Counts per newton-metre of the reported torque (ATI `cfgcpt`).
    pub counts_per_torque: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            theta_rad: 15.0_f64.to_radians(),
            roll_rad: 0.0,
            pitch_rad: 0.0,
            origin_in_flange_m: [0.0, 0.0, 0.012],
            bias_force_n: [1.8, -0.9, 3.2],
            bias_torque_n_m: [0.04, -0.025, 0.012],
            noise_force_std_n: 0.03,
            noise_torque_std_n_m: 5.0e-4,
            counts_per_force: 1.0e6,
            counts_per_torque: 1.0e6,
        }
    }
}

/// The UR velocity loop behind `speedl`, and the world it stands in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// First-order lag T_R of the velocity loop, s (paper Fig. 4); 0 = none.
    pub lag_s: f64,
    /// Pure delay T_d between the command and the motion, s (paper Fig. 4); rounded to whole
    /// steps.
    pub delay_s: f64,
    /// Limit on the flange's linear acceleration (the `a` of `speedl`), m/s².
    pub max_linear_acceleration_m_per_s2: f64,
    /// Limit on the flange's angular acceleration, rad/s².
    pub max_angular_acceleration_rad_per_s2: f64,
    /// Gravity in the robot base frame, m/s² (a level base: (0, 0, −9.81)).
    pub gravity_in_base_m_per_s2: [f64; 3],
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            lag_s: 0.008,
            delay_s: 0.004,
            max_linear_acceleration_m_per_s2: 2.0,
            max_angular_acceleration_rad_per_s2: 4.0,
            gravity_in_base_m_per_s2: [0.0, 0.0, -9.81],
        }
    }
}

/// The peg's starting pose relative to the taught hole — the position error left by an
/// approach without force feedback — and the teaching error (where the true hole is).
///
/// The lateral error and the tilt axis are given in the entry plane: base x and y for a hole
/// whose axis points straight down; for any other axis, those two directions turned by the
/// smallest rotation that takes −z of the base onto the hole axis (about base x for a hole
/// that points straight up).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialConfig {
    /// Height of the peg tip centre above the hole entry plane, m.
    pub tip_height_m: f64,
    /// Lateral offset ε₀ of the tip centre from the hole axis, in base x, y, m. The default
    /// 0.4 mm lands the peg on the 0.5 mm chamfer (entry needs |ε₀| < 0.05 mm without one).
    pub lateral_error_in_base_m: [f64; 2],
    /// Tilt θ₀ of the peg axis from the hole axis, rad (rotation about the tip). The default
    /// 1.5° exceeds the wedging-free limit c/μ ≈ 0.76° (docs/contact.md §11.3): the orientation
    /// adjustment has work to do.
    pub tilt_rad: f64,
    /// Direction of the tilt axis in the entry plane, rad from its x direction.
    pub tilt_axis_azimuth_rad: f64,
    /// The true hole entry's offset from the taught one, in the taught hole frame, m (z
    /// along the bore axis: positive means the real entry is deeper than taught), beyond the
    /// tip's sag under the tool's weight at the teach, which the simulator always adds
    /// ([`SimConfig::base_from_hole`]).
    pub teach_error_in_hole_m: [f64; 3],
    /// The true hole's rotation from the taught one, as a rotation vector in the taught hole
    /// frame, rad.
    pub teach_error_rotation_vector_rad: [f64; 3],
}

impl Default for InitialConfig {
    fn default() -> Self {
        Self {
            tip_height_m: 0.005,
            lateral_error_in_base_m: [0.0004, 0.0],
            tilt_rad: 1.5_f64.to_radians(),
            tilt_axis_azimuth_rad: std::f64::consts::FRAC_PI_2,
            teach_error_in_hole_m: [0.0; 3],
            teach_error_rotation_vector_rad: [0.0; 3],
        }
    }
}

/// Check one value: finite, and positive (or ≥ 0) where asked.
fn check(field: &'static str, value: f64, rule: Rule) -> Result<(), SimError> {
    let ok = value.is_finite()
        && match rule {
            Rule::Finite => true,
            Rule::Positive => value > 0.0,
            Rule::NonNegative => value >= 0.0,
        };
    if ok {
        Ok(())
    } else {
        Err(SimError::InvalidValue {
            field,
            value,
            rule: rule.describe(),
        })
    }
}

#[derive(Clone, Copy)]
enum Rule {
    Finite,
    Positive,
    NonNegative,
}

impl Rule {
    fn describe(self) -> &'static str {
        match self {
            Rule::Finite => "a finite number",
            Rule::Positive => "finite and > 0",
            Rule::NonNegative => "finite and ≥ 0",
        }
    }
}

/// Upper bounds of the keys the simulator allocates or loops in proportion to (a count of
/// 10^9 staves asked for 72 GB and aborted the process): far above any useful value, far
/// below what exhausts memory or time.
const MAX_BORE_STAVES: u32 = 4096;
/// See [`MAX_BORE_STAVES`].
const MAX_SUBSTEPS: u32 = 1000;
/// See [`MAX_BORE_STAVES`].
const MAX_PGS_ITERATIONS: u32 = 1000;
/// Range of `solver.dt_s`, s: 10 µs .. 100 ms.
const DT_S_RANGE: (f64, f64) = (1e-5, 0.1);
/// Largest `robot.delay_s` and `robot.lag_s`, s: the delay is a queue of `delay_s / dt_s`
/// commands (at most 10^5 at these bounds).
const MAX_ROBOT_DELAY_S: f64 = 1.0;
/// See [`MAX_ROBOT_DELAY_S`].
const MAX_ROBOT_LAG_S: f64 = 10.0;

fn at_most_count(field: &'static str, value: u32, maximum: u32) -> Result<(), SimError> {
    if value > maximum {
        return Err(SimError::CountTooLarge {
            field,
            value,
            maximum,
        });
    }
    Ok(())
}

fn at_most(field: &'static str, value: f64, max: f64, rule: &'static str) -> Result<(), SimError> {
    if value > max {
        return Err(SimError::InvalidValue { field, value, rule });
    }
    Ok(())
}

fn check3(field: &'static str, values: &[f64], rule: Rule) -> Result<(), SimError> {
    values.iter().try_for_each(|&v| check(field, v, rule))
}

impl SimConfig {
    /// Check every value: finite, positive where physics needs it, and a peg that fits the
    /// hole. The error names the offending key.
    pub fn validate(&self) -> Result<(), SimError> {
        use Rule::*;
        let g = &self.geometry;
        check("geometry.peg_diameter_m", g.peg_diameter_m, Positive)?;
        check("geometry.peg_length_m", g.peg_length_m, Positive)?;
        check("geometry.hole_diameter_m", g.hole_diameter_m, Positive)?;
        check("geometry.hole_depth_m", g.hole_depth_m, Positive)?;
        check("geometry.chamfer_m", g.chamfer_m, NonNegative)?;
        check("geometry.wall_thickness_m", g.wall_thickness_m, Positive)?;
        let hole = self.hole_in_base.to_homogeneous();
        if !hole.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidValue {
                field: "hole_in_base",
                value: f64::NAN,
                rule: Rule::Finite.describe(),
            });
        }
        check3(
            "initial.teach_error_in_hole_m",
            &self.initial.teach_error_in_hole_m,
            Finite,
        )?;
        check3(
            "initial.teach_error_rotation_vector_rad",
            &self.initial.teach_error_rotation_vector_rad,
            Finite,
        )?;
        if g.hole_diameter_m <= g.peg_diameter_m {
            return Err(SimError::PegDoesNotFit {
                peg_diameter_m: g.peg_diameter_m,
                hole_diameter_m: g.hole_diameter_m,
            });
        }
        if g.bore_staves < 16 {
            return Err(SimError::TooFewStaves {
                bore_staves: g.bore_staves,
                minimum: 16,
            });
        }
        at_most_count("geometry.bore_staves", g.bore_staves, MAX_BORE_STAVES)?;
        if g.chamfer_m >= g.hole_depth_m {
            return Err(SimError::InvalidValue {
                field: "geometry.chamfer_m",
                value: g.chamfer_m,
                rule: "smaller than geometry.hole_depth_m",
            });
        }

        let c = &self.contact;
        check("contact.friction", c.friction, NonNegative)?;
        check(
            "contact.stiffness_frequency_hz",
            c.stiffness_frequency_hz,
            Positive,
        )?;
        check("contact.damping_ratio", c.damping_ratio, Positive)?;

        let s = &self.solver;
        check("solver.dt_s", s.dt_s, Positive)?;
        check(
            "solver.prediction_distance_m",
            s.prediction_distance_m,
            Positive,
        )?;
        check("solver.length_unit_m", s.length_unit_m, Positive)?;
        if s.substeps == 0 {
            return Err(SimError::InvalidCount {
                field: "solver.substeps",
                value: 0,
            });
        }
        if s.pgs_iterations == 0 {
            return Err(SimError::InvalidCount {
                field: "solver.pgs_iterations",
                value: 0,
            });
        }
        at_most_count("solver.substeps", s.substeps, MAX_SUBSTEPS)?;
        at_most_count(
            "solver.pgs_iterations",
            s.pgs_iterations,
            MAX_PGS_ITERATIONS,
        )?;
        if s.dt_s < DT_S_RANGE.0 || s.dt_s > DT_S_RANGE.1 {
            return Err(SimError::InvalidValue {
                field: "solver.dt_s",
                value: s.dt_s,
                rule: "within 1e-5 ..= 0.1 s",
            });
        }

        let t = &self.tool;
        check("tool.mass_kg", t.mass_kg, Positive)?;
        check3("tool.centroid_in_flange_m", &t.centroid_in_flange_m, Finite)?;
        check3(
            "tool.principal_inertia_kg_m2",
            &t.principal_inertia_kg_m2,
            Positive,
        )?;
        check("tool.tip_offset_m", t.tip_offset_m, Positive)?;
        if t.tip_offset_m < g.peg_length_m {
            return Err(SimError::InvalidValue {
                field: "tool.tip_offset_m",
                value: t.tip_offset_m,
                rule: "at least geometry.peg_length_m (the peg hangs below the flange)",
            });
        }

        let w = &self.wrist;
        check("wrist.centre_above_tip_m", w.centre_above_tip_m, Finite)?;
        check3(
            "wrist.linear_stiffness_n_per_m",
            &w.linear_stiffness_n_per_m,
            Positive,
        )?;
        check3(
            "wrist.angular_stiffness_n_m_per_rad",
            &w.angular_stiffness_n_m_per_rad,
            Positive,
        )?;
        check3(
            "wrist.linear_damping_n_s_per_m",
            &w.linear_damping_n_s_per_m,
            NonNegative,
        )?;
        check3(
            "wrist.angular_damping_n_m_s_per_rad",
            &w.angular_damping_n_m_s_per_rad,
            NonNegative,
        )?;

        let n = &self.sensor;
        check("sensor.theta_rad", n.theta_rad, Finite)?;
        check("sensor.roll_rad", n.roll_rad, Finite)?;
        check("sensor.pitch_rad", n.pitch_rad, Finite)?;
        check3("sensor.origin_in_flange_m", &n.origin_in_flange_m, Finite)?;
        check3("sensor.bias_force_n", &n.bias_force_n, Finite)?;
        check3("sensor.bias_torque_n_m", &n.bias_torque_n_m, Finite)?;
        check("sensor.noise_force_std_n", n.noise_force_std_n, NonNegative)?;
        check(
            "sensor.noise_torque_std_n_m",
            n.noise_torque_std_n_m,
            NonNegative,
        )?;
        check("sensor.counts_per_force", n.counts_per_force, Positive)?;
        check("sensor.counts_per_torque", n.counts_per_torque, Positive)?;

        let r = &self.robot;
        check("robot.lag_s", r.lag_s, NonNegative)?;
        check("robot.delay_s", r.delay_s, NonNegative)?;
        at_most("robot.lag_s", r.lag_s, MAX_ROBOT_LAG_S, "at most 10 s")?;
        at_most("robot.delay_s", r.delay_s, MAX_ROBOT_DELAY_S, "at most 1 s")?;
        check(
            "robot.max_linear_acceleration_m_per_s2",
            r.max_linear_acceleration_m_per_s2,
            Positive,
        )?;
        check(
            "robot.max_angular_acceleration_rad_per_s2",
            r.max_angular_acceleration_rad_per_s2,
            Positive,
        )?;
        check3(
            "robot.gravity_in_base_m_per_s2",
            &r.gravity_in_base_m_per_s2,
            Finite,
        )?;

        let i = &self.initial;
        check("initial.tip_height_m", i.tip_height_m, Finite)?;
        check3(
            "initial.lateral_error_in_base_m",
            &i.lateral_error_in_base_m,
            Finite,
        )?;
        check("initial.tilt_rad", i.tilt_rad, Finite)?;
        check(
            "initial.tilt_axis_azimuth_rad",
            i.tilt_axis_azimuth_rad,
            Finite,
        )?;
        Ok(())
    }

    /// Diametral clearance D − d, m.
    pub fn clearance_m(&self) -> f64 {
        self.geometry.hole_diameter_m - self.geometry.peg_diameter_m
    }

    /// The sensor frame {S} in the flange frame: yaw θ about the flange z (paper eq. 9), then
    /// the pitch and roll misalignment, at `sensor.origin_in_flange_m` (what `Sim` builds).
    pub fn flange_from_sensor(&self) -> Isometry3<f64> {
        let n = &self.sensor;
        Isometry3::from_parts(
            Translation3::from(Vector3::from(n.origin_in_flange_m)),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), n.theta_rad)
                * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), n.pitch_rad)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), n.roll_rad),
        )
    }

    /// The nominal peg-tip frame {T} in the flange frame: `tool.tip_offset_m` along the
    /// flange z, axes parallel to the flange.
    pub fn flange_from_tip(&self) -> Isometry3<f64> {
        Isometry3::translation(0.0, 0.0, self.tool.tip_offset_m)
    }

    /// The tool's static sag on the wrist spring with the flange turned to
    /// `base_from_flange_rotation`, in base, m: `R·K⁻¹·Rᵀ·m·g` (the compliance axes are the
    /// flange's, `K` their linear stiffness). The tool translates by it and does not turn (the
    /// simulator's rotational preload holds the weight's moment, `Sim`'s wrist spring). Along
    /// gravity for an isotropic wrist: 1.9 mm for the built-in 0.98 kg tool on 5·10³ N/m,
    /// 5.9 mm for 3 kg.
    pub fn static_sag_in_base(
        &self,
        base_from_flange_rotation: &UnitQuaternion<f64>,
    ) -> Vector3<f64> {
        let weight_in_base = Vector3::from(self.robot.gravity_in_base_m_per_s2) * self.tool.mass_kg;
        let weight_in_flange = base_from_flange_rotation.inverse() * weight_in_base;
        base_from_flange_rotation
            * weight_in_flange.component_div(&Vector3::from(self.wrist.linear_stiffness_n_per_m))
    }

    /// The sag the tip had when the hole was taught, in base, m: the tool's
    /// [`SimConfig::static_sag_in_base`] with the flange turned as it is with the peg coaxial
    /// in the taught entry. A hole is taught by jogging the real tip, sagged under the tool's
    /// weight, into the entry and recording `base_from_flange · flange_from_tip`
    /// (`peghole teach`), so the taught pose is the true entry minus this sag.
    pub fn teach_sag_in_base(&self) -> Vector3<f64> {
        let teach_rotation = self.hole_in_base.rotation * self.flange_from_tip().rotation.inverse();
        self.static_sag_in_base(&teach_rotation)
    }

    /// The true hole entry frame in the base (origin at the entry centre, z into the hole): the
    /// taught [`SimConfig::hole_in_base`] moved by the sag the tip had when it was taught
    /// ([`SimConfig::teach_sag_in_base`], in base) and then by the teaching error (in the
    /// taught hole frame). A run that starts from the taught hole then lands where it would on
    /// a real cell taught with the same tool.
    pub fn base_from_hole(&self) -> Isometry3<f64> {
        let i = &self.initial;
        Translation3::from(self.teach_sag_in_base())
            * self.hole_in_base
            * Isometry3::from_parts(
                Translation3::from(Vector3::from(i.teach_error_in_hole_m)),
                UnitQuaternion::from_scaled_axis(Vector3::from(i.teach_error_rotation_vector_rad)),
            )
    }

    /// The rotation that carries base x and y into the entry plane, in which the initial
    /// errors are given: the smallest rotation from −z of the base onto the taught hole axis
    /// (half a revolution about base x for a hole pointing straight up; identity for the
    /// default, downward hole). See [`InitialConfig`].
    pub fn entry_plane_turn(&self) -> UnitQuaternion<f64> {
        let axis = self.hole_in_base.rotation * Vector3::z();
        UnitQuaternion::rotation_between(&-Vector3::z(), &axis).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid() {
        SimConfig::default().validate().unwrap();
    }

    #[test]
    fn peg_larger_than_hole_is_named() {
        let mut c = SimConfig::default();
        c.geometry.peg_diameter_m = 0.0252;
        assert!(matches!(c.validate(), Err(SimError::PegDoesNotFit { .. })));
    }

    #[test]
    fn non_finite_value_names_its_field() {
        let mut c = SimConfig::default();
        c.wrist.linear_stiffness_n_per_m[1] = f64::NAN;
        match c.validate() {
            Err(SimError::InvalidValue { field, .. }) => {
                assert_eq!(field, "wrist.linear_stiffness_n_per_m")
            }
            other => panic!("expected InvalidValue, got {other:?}"),
        }
    }

    #[test]
    fn negative_chamfer_is_rejected() {
        let mut c = SimConfig::default();
        c.geometry.chamfer_m = -1e-4;
        assert!(matches!(
            c.validate(),
            Err(SimError::InvalidValue {
                field: "geometry.chamfer_m",
                ..
            })
        ));
    }
}
