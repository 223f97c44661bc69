//! Peg-in-hole contact simulator: a UR `speedl` plant holding a compliant tool with a
//! cylindrical peg over a 0.1 mm-clearance blind hole, read through a wrist F/T sensor.
//!
//! The model (see docs/contact.md for the rapier facts it rests on):
//! - **Robot**: the flange is kinematic and follows a `speedl` model — a pure delay T_d,
//!   a first-order lag T_R and an acceleration limit (paper Fig. 4).
//! - **Wrist compliance**: a 6-DoF spring-damper between the flange and a dynamic tool body
//!   (gripper + peg mass, centroid, inertia), applied as an explicit force each step about a
//!   compliance centre on the peg axis (at the tip by default, L_g above it for the jamming
//!   cases of Whitney 1982).
//! - **Gravity**: the tool's weight acts at its centre of mass in the dynamics; the linear wrist
//!   spring carries it and sags `K⁻¹·m·g`, a rotational preload holds its moment, and the true
//!   hole is the taught one moved by that sag at the teach (`SimConfig::base_from_hole`;
//!   docs/contact.md §6.1).
//! - **Sensor**: the reading is the wrench the compliance carries (the tool's weight at rest), in a
//!   frame mounted at θ about the flange z (plus optional roll/pitch), with bias, seeded
//!   Gaussian noise and count quantisation — `F = g_S + F0 + F_ext` (docs/ARCHITECTURE.md).
//! - **Contact**: rapier3d-f64's stiff soft contact (δ = F/(m_eff·ω²)) with Coulomb friction.
//!   The round, chamfered bore has its own contact generator (`bore.rs`: exact signed
//!   distances of the two solids of revolution, a patch of sample points per contact region)
//!   and its own solve (`contact_solver.rs`): the tool is the only dynamic body, so each
//!   substep's contact problem is solved in the tool's six velocities by Newton's method —
//!   rapier's soft-contact model term for term (its biased normal solve converged, its one
//!   relax sweep with the friction) — and the tool is stepped there, not by rapier's pipeline,
//!   which keeps the world (bodies, colliders) and is what `geometry.bore_contact = "staves"`
//!   runs: a bore of 128 convex staves through rapier's general GJK/EPA path and PGS solver
//!   (the cross-check).
//!
//! Deterministic: the same scenario and seed give a bit-identical run.
//!
//! Fidelity (tests in `crates/sim/tests/`): resting penetration equals F/(Σm_eff·ω²) within
//! 1 %. In two-point contact (`whitney.rs`: pegs of 25.0 mm in a 25.1 mm bore and 16.0 mm in
//! 16.05 mm, μ 0.2, 0.3 and 0.5, θ₀ 1.0° and 1.5°, seven depth bins over ℓ/d 0.3–0.9) every
//! bin's mean tilt is within 3 % of ℓ sin θ + d cos θ = D and its mean insertion force within
//! 3 % of Whitney's two-point sliding equilibrium (his force and moment balance with the exact
//! contact geometry, whose small-angle form is F_z = μ[F_x(1 + μd/ℓ) + 2M/ℓ]), with the
//! penetration below 5 µm throughout; the 128-stave compound meets the same tilt and
//! penetration bounds and 10 % on the force. Wedging (`wedging.rs`, μ 0.3 and 0.5, a
//! rotationally stiff support): tilted 2(D − d)/(μd), the peg meets two-point contact before
//! ℓ = μd and, once the wrist is unloaded, stays squeezed by its contact forces (> 40 % of the
//! loaded penetration kept); tilted 0.7(D − d)/(μd) it meets it past μd and the squeeze lets
//! go (< 2 % kept). A compliance centre
//! 0.15 m above the tip jams, at the tip the peg slides in (`jamming.rs`). In a horizontal bore
//! (`horizontal_bore.rs`) the contact carries the tool's weight less at most
//! k·(c_r + δ + flange miss + (d/2)·sin θ), and the compensated reading shows it (docs/contact.md
//! §12, test 11). Through rapier's
//! PGS solver (the staves) the two-point contact needs 40 sweeps per substep
//! ([`SolverConfig::pgs_iterations`]); the exact bore's direct solve has no sweep count. A
//! step on the exact bore allocates nothing once warmed up (`step_allocations.rs`).
//! Cost: see docs/benchmarks.md (`benches/step.rs`).
//!
//! ```
//! use peghole_sim::{Sim, SimConfig};
//! use peghole_spatial::Twist;
//! use nalgebra::Vector3;
//!
//! let mut sim = Sim::new(&SimConfig::default(), 42).unwrap();
//! // Move down at 5 mm/s for 10 ms: the peg is still above the hole.
//! let down = Twist::new(Vector3::new(0.0, 0.0, -0.005), Vector3::zeros());
//! let mut obs = sim.step(&down);
//! for _ in 1..10 {
//!     obs = sim.step(&down);
//! }
//! assert!((obs.time_s - 0.010).abs() < 1e-12);
//! // At rest in free space the sensor reads the tool's weight plus its bias.
//! assert!(obs.wrench_raw_in_sensor.force.norm() > 5.0);
//! assert!(sim.diagnostics().inserted_depth_m < 0.0);
//! ```

mod bore;
mod config;
mod contact_solver;
mod error;
mod hole;
mod sensor;
mod sim;
mod speedl;
mod ur5;

pub use config::{
    BoreContact, ContactConfig, GeometryConfig, InitialConfig, RobotConfig, SensorConfig,
    SimConfig, SolverConfig, ToolConfig, WristComplianceConfig, default_hole_in_base,
};
pub use error::SimError;
pub use sim::{Diagnostics, SensorTruth, Sim, SimObservation};
pub use ur5::{IkError, Ur5};
