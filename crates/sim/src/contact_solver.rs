//! The exact bore's contact solve. The tool is the only dynamic body and the block is fixed,
//! so a substep's contact problem has six unknowns, the tool's velocity; this module solves it
//! in those six (a Newton iteration on a 6×6 system) instead of by rapier's projected
//! Gauss–Seidel sweeps over the contact rows, and steps the tool itself.
//!
//! Why: in two-point contact the peg touches the bore at two points ℓ apart on a body whose
//! centre of mass is ~0.12 m above them; their 2×2 Delassus block has k₁₂²/(k₁₁k₂₂) ≈ 0.999,
//! so each Gauss–Seidel sweep removes only a few per cent of the error in the squeeze, and
//! rapier needed 40 sweeps per substep to hold the friction (`SolverConfig::pgs_iterations`).
//! Posed in the tool's velocity, the same soft-contact problem is a strictly convex,
//! piecewise-quadratic minimisation whose Newton iteration converges in a few steps whatever
//! the conditioning of the rows. Without rapier's pipeline around a one-body problem, a step
//! costs the contact generation and a few 6×6 factorisations.
//!
//! The model is rapier 0.36's TGS-soft contact with Coulomb friction (docs/contact.md §2–3),
//! step for step, per substep h = dt/substeps:
//! 1. the wrist spring's impulse (held over the step, as rapier's `add_force`) and the last
//!    relax sweep's friction impulses (rapier's warm start) are applied;
//! 2. the *biased* solve, normals only (rapier's `friction_in_bias_pass` is off), converged: a
//!    penetrating point (dist ≤ 0) is rapier's soft constraint at its fixed point,
//!    `λ = max(0, −(m_eff/cfm)(v_n + b))`, `b = clamp(dist·erp/h, −v_max, 0)` (steady state
//!    δ = F/(m_eff·ω²), docs/contact.md §3); a separated (speculative) point is rigid,
//!    `v_n ≥ −dist/h`, here a stiff row `λ = −K·m_eff·(v_n + dist/h)` (K = [`RIGID_GAIN`]);
//! 3. the pose is integrated with that velocity about the centre of mass;
//! 4. the *relax* pass (rapier's one stabilisation sweep, kept as one Gauss–Seidel sweep:
//!    it is what rapier's friction is): each point rigid and unbiased at the new pose from its
//!    biased impulse, then its friction by rapier's coupled 2×2 step capped at μλ_n.
//!
//! Contacts come from [`BoreDispatcher::contacts`] once per step (as rapier's narrow phase
//! runs once per step); lever arms and normals are frozen over the step and each point's
//! distance is tracked through the substeps by the motion of its anchor on the peg (rapier's
//! fixed-anchor separation tracking). A point's friction impulse carries to the next step's
//! nearest point of the same feature within 1 mm (rapier's manifold matching). Nothing
//! allocates once the buffers have grown to the largest contact set seen.

use nalgebra::{Matrix3, Matrix6, Vector6};
use rapier3d_f64::math::{Pose, Rotation, Vector};
use rapier3d_f64::parry::shape::Cylinder;
use rapier3d_f64::prelude::SpringCoefficients;

use crate::bore::{BoreContact, BoreDispatcher};

/// Old and new contact points closer than this (on the block, same feature) share the
/// friction warm start, m (as rapier's manifold matching did).
const WARM_START_MATCH_M: f64 = 1.0e-3;

/// Gain of a rigid (speculative) row, per substep: `λ = −K·m_eff·(v_n + b)` leaves
/// `1/(1 + K)` of a velocity error; 10⁶ keeps the 6×6 system well inside f64's precision.
const RIGID_GAIN: f64 = 1.0e6;

/// Newton iterations per solve at most (2–4 are typical: the problem is piecewise quadratic,
/// so once the set of loaded points is right one step solves it).
const MAX_NEWTON_ITERATIONS: usize = 30;

/// A Newton step below this (m/s, and rad/s × 0.1 m) ends the iteration.
const VELOCITY_TOLERANCE: f64 = 1.0e-13;

/// One contact point, frozen over the step (world frame).
#[derive(Debug, Clone, Copy)]
struct Row {
    /// The contact's feature key and its point on the block ({H}), for the warm start.
    key: (u32, u32),
    on_block: Vector,
    /// Rows of the contact Jacobian (linear, angular) acting on the tool's (v, ω): the normal
    /// (the force direction on the peg) and the two friction directions; and M⁻¹ times them.
    jn: Vector6<f64>,
    jt: [Vector6<f64>; 2],
    minv_jn: Vector6<f64>,
    minv_jt: [Vector6<f64>; 2],
    /// The friction directions (world).
    tangents: [Vector; 2],
    /// The tangent block of J M⁻¹ Jᵀ: k₁₁, k₂₂, k₁₂.
    k_t: [f64; 3],
    /// `1/(k₁₁k₂₂ − k₁₂²)`: the friction step's determinant, the same in every substep.
    k_t_inv_det: f64,
    /// The world-frame normal; the anchor's arm from the centre of mass at the start of the
    /// step, taken back by the tool's orientation then (`rotation0⁻¹ · arm0`: the tracking
    /// turns it by each substep's orientation, and it is the same for all of them); and the
    /// anchor's world position then, for the distance tracking.
    normal: Vector,
    arm0_in_body: Vector,
    point0: Vector,
    dist0: f64,
    /// Effective mass along the normal, kg.
    mass_n: f64,
    /// Normal impulse over the step so far, N·s.
    impulse_n: f64,
    /// The current solve's normal stiffness and bias (`λ = max(0, −k(v_n + b))`).
    k_n: f64,
    b_n: f64,
    /// The current substep's impulses, N·s.
    lambda_n: f64,
    lambda_t: [f64; 2],
}

impl Row {
    /// The friction impulse in the world frame, N·s.
    fn friction_world(&self) -> Vector {
        self.tangents[0] * self.lambda_t[0] + self.tangents[1] * self.lambda_t[1]
    }
}

/// The tool body's state: pose of the body frame, its centre of mass in that frame, and the
/// velocities of the centre of mass, in base.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ToolState {
    pub pose: Pose,
    pub local_com: Vector,
    pub linvel: Vector,
    pub angvel: Vector,
}

/// What the step left for the diagnostics.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ContactSummary {
    /// Points that carried a normal impulse over the step.
    pub count: usize,
    /// Deepest penetration among them at the start of the step, m (≥ 0).
    pub deepest_m: f64,
}

/// Solver settings that do not change during a run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SolverSettings {
    pub dt_s: f64,
    pub substeps: u32,
    pub softness: SpringCoefficients<f64>,
    pub max_corrective_velocity_m_per_s: f64,
    pub prediction_m: f64,
    pub friction: f64,
    pub mass_kg: f64,
    /// Principal moments of inertia about the centre of mass (the principal axes are the
    /// body axes), kg·m².
    pub principal_inertia: Vector,
}

/// The exact bore's contact generator and solver, with its reusable buffers.
#[derive(Debug, Clone)]
pub(crate) struct ExactContactSolver {
    bore: BoreDispatcher,
    peg: Cylinder,
    /// The peg collider in the tool body frame and the bore collider in base.
    body_from_peg: Pose,
    base_from_bore: Pose,
    settings: SolverSettings,
    contacts: Vec<BoreContact>,
    rows: Vec<Row>,
    /// Last step's rows, for the warm start.
    previous: Vec<Row>,
    /// The biased solve's contact velocity change in the last substep: the next one's first
    /// guess.
    warm: Vector6<f64>,
    summary: ContactSummary,
}

impl ExactContactSolver {
    pub(crate) fn new(
        bore: BoreDispatcher,
        peg: Cylinder,
        body_from_peg: Pose,
        base_from_bore: Pose,
        settings: SolverSettings,
    ) -> Self {
        Self {
            bore,
            peg,
            body_from_peg,
            base_from_bore,
            settings,
            contacts: Vec::with_capacity(64),
            rows: Vec::with_capacity(64),
            previous: Vec::with_capacity(64),
            warm: Vector6::zeros(),
            summary: ContactSummary::default(),
        }
    }

    /// Substeps per step.
    pub(crate) fn substeps(&self) -> u32 {
        self.settings.substeps
    }

    /// The contact state of the last step.
    pub(crate) fn summary(&self) -> ContactSummary {
        self.summary
    }

    /// Forget the warm start (after a teleport).
    pub(crate) fn reset(&mut self) {
        self.warm = Vector6::zeros();
        self.rows.clear();
        self.summary = ContactSummary::default();
    }

    /// Advance the tool by one step under the bore's contacts and an external force and
    /// torque (about the centre of mass, base) that `external` gives for the tool's state at
    /// the start of each substep (and the substep's index): a spring between the moving flange
    /// and the tool is then integrated at the substep, not held over the whole step.
    pub(crate) fn step(
        &mut self,
        state: &mut ToolState,
        mut external: impl FnMut(&ToolState, u32) -> (Vector, Vector),
    ) {
        let s = self.settings;
        let h = s.dt_s / s.substeps as f64;
        let rotation0 = state.pose.rotation;
        let r0 = rot_matrix(rotation0);
        let principal = nalgebra::Vector3::new(
            s.principal_inertia.x,
            s.principal_inertia.y,
            s.principal_inertia.z,
        );
        let inertia_world = r0 * Matrix3::from_diagonal(&principal) * r0.transpose();
        let inv_inertia_world =
            r0 * Matrix3::from_diagonal(&principal.map(|i| 1.0 / i)) * r0.transpose();
        let mut mass = Matrix6::zeros();
        mass.fixed_view_mut::<3, 3>(0, 0).fill_diagonal(s.mass_kg);
        mass.fixed_view_mut::<3, 3>(3, 3).copy_from(&inertia_world);
        let mut minv = Matrix6::zeros();
        minv.fixed_view_mut::<3, 3>(0, 0)
            .fill_diagonal(1.0 / s.mass_kg);
        minv.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&inv_inertia_world);

        self.generate(state, &minv);

        let erp_inv_dt = s.softness.erp_inv_dt(h);
        let cfm = s.softness.cfm_coeff(h);
        let inv_h = 1.0 / h;

        let mut v = to6(state.linvel, state.angvel);
        let mut com = state.pose * state.local_com;
        let mut rotation = rotation0;
        for k in 0..s.substeps {
            // 1. External impulse and the friction warm start.
            let mut at = *state;
            at.pose.rotation = rotation;
            at.pose.translation = com - rotation * state.local_com;
            at.linvel = Vector::new(v[0], v[1], v[2]);
            at.angvel = Vector::new(v[3], v[4], v[5]);
            let (force, torque_at_com) = external(&at, k);
            let dv_ext = minv * to6(force, torque_at_com) * h;
            let mut v_pre = v + dv_ext;
            for row in &self.rows {
                v_pre += row.minv_jt[0] * row.lambda_t[0] + row.minv_jt[1] * row.lambda_t[1];
            }
            // 2. The biased normal solve at the substep's starting pose.
            for row in &mut self.rows {
                let dist = track(row, com, rotation);
                row.b_n = dist.max(0.0) * inv_h
                    + (dist * erp_inv_dt).clamp(-s.max_corrective_velocity_m_per_s, 0.0);
                row.k_n = if dist <= 0.0 {
                    row.mass_n / cfm
                } else {
                    RIGID_GAIN * row.mass_n
                };
            }
            let mut v_biased = v_pre + self.warm;
            minimise(&mut self.rows, &mass, &v_pre, &mut v_biased);
            self.warm = v_biased - v_pre;

            // 3. The pose, about the centre of mass.
            com += Vector::new(v_biased[0], v_biased[1], v_biased[2]) * h;
            let turn = Vector::new(v_biased[3], v_biased[4], v_biased[5]) * h;
            rotation = (Rotation::from_scaled_axis(turn) * rotation).normalize();

            // 4. The relax sweep: rigid, unbiased, at the new pose, from the biased impulses;
            // friction is solved here only.
            v = v_biased;
            for row in &mut self.rows {
                let dist = track(row, com, rotation);
                let dvel = row.jn.dot(&v) + dist.max(0.0) * inv_h;
                let lambda_n = (row.lambda_n - row.mass_n * dvel).max(0.0);
                v += row.minv_jn * (lambda_n - row.lambda_n);
                row.lambda_n = lambda_n;
                row.impulse_n += lambda_n;
                // Rapier's exact coupled 2×2 friction step, capped at μλ_n.
                let d = [row.jt[0].dot(&v), row.jt[1].dot(&v)];
                let [k11, k22, k12] = row.k_t;
                let inv_det = row.k_t_inv_det;
                let mut lt = [
                    row.lambda_t[0] - (k22 * d[0] - k12 * d[1]) * inv_det,
                    row.lambda_t[1] - (k11 * d[1] - k12 * d[0]) * inv_det,
                ];
                let limit = s.friction * lambda_n;
                let norm = (lt[0] * lt[0] + lt[1] * lt[1]).sqrt();
                if norm > limit {
                    let scale = if norm > 0.0 { limit / norm } else { 0.0 };
                    lt = [lt[0] * scale, lt[1] * scale];
                }
                v += row.minv_jt[0] * (lt[0] - row.lambda_t[0])
                    + row.minv_jt[1] * (lt[1] - row.lambda_t[1]);
                row.lambda_t = lt;
            }
        }

        state.pose.rotation = rotation;
        state.pose.translation = com - rotation * state.local_com;
        state.linvel = Vector::new(v[0], v[1], v[2]);
        state.angvel = Vector::new(v[3], v[4], v[5]);

        let mut summary = ContactSummary::default();
        for row in &self.rows {
            if row.impulse_n > 0.0 {
                summary.count += 1;
                summary.deepest_m = summary.deepest_m.max(-row.dist0);
            }
        }
        self.summary = summary;
    }

    /// The contacts at the tool's current pose, as frozen rows.
    fn generate(&mut self, state: &ToolState, minv: &Matrix6<f64>) {
        let base_from_peg = state.pose * self.body_from_peg;
        let bore_from_peg = self.base_from_bore.inverse() * base_from_peg;
        self.bore.contacts(
            self.peg,
            &bore_from_peg,
            self.settings.prediction_m,
            &mut self.contacts,
        );
        reduce_flat_groups(&mut self.contacts);
        let com = state.pose * state.local_com;
        let rotation0_inverse = state.pose.rotation.inverse();
        std::mem::swap(&mut self.rows, &mut self.previous);
        self.rows.clear();
        for c in &self.contacts {
            let point0 = base_from_peg * c.on_peg;
            // The force on the peg pushes it out of the block: against the peg's outward normal.
            let normal = -(base_from_peg.rotation * c.normal_on_peg);
            let tangents = {
                let (t1, t2) = normal.any_orthonormal_pair();
                [t1, t2]
            };
            let arm0 = point0 - com;
            let row6 = |d: Vector| {
                let a = arm0.cross(d);
                Vector6::new(d.x, d.y, d.z, a.x, a.y, a.z)
            };
            let jn = row6(normal);
            let jt = [row6(tangents[0]), row6(tangents[1])];
            let minv_jn = minv * jn;
            let minv_jt = [minv * jt[0], minv * jt[1]];
            // The friction impulse of the nearest point of the same feature last step
            // (rapier's warm start by position), in this point's tangent directions.
            let mut friction = Vector::ZERO;
            let mut nearest = WARM_START_MATCH_M;
            for old in self.previous.iter().filter(|old| old.key == c.key) {
                let d = old.on_block.distance(c.on_block);
                if d < nearest {
                    nearest = d;
                    friction = old.friction_world();
                }
            }
            let k_t = [
                jt[0].dot(&minv_jt[0]),
                jt[1].dot(&minv_jt[1]),
                jt[0].dot(&minv_jt[1]),
            ];
            let [k11, k22, k12] = k_t;
            self.rows.push(Row {
                key: c.key,
                on_block: c.on_block,
                jn,
                jt,
                minv_jn,
                minv_jt,
                tangents,
                k_t,
                k_t_inv_det: 1.0 / (k11 * k22 - k12 * k12),
                normal,
                arm0_in_body: rotation0_inverse * arm0,
                point0,
                dist0: c.dist,
                mass_n: 1.0 / jn.dot(&minv_jn),
                impulse_n: 0.0,
                k_n: 0.0,
                b_n: 0.0,
                lambda_n: 0.0,
                lambda_t: [friction.dot(tangents[0]), friction.dot(tangents[1])],
            });
        }
    }
}

/// A row's distance with the tool at (`com`, `rotation`): its anchor's displacement since the
/// start of the step along the normal.
fn track(row: &Row, com: Vector, rotation: Rotation) -> f64 {
    let anchor = com + rotation * row.arm0_in_body;
    row.dist0 + (anchor - row.point0).dot(row.normal)
}

fn to6(lin: Vector, ang: Vector) -> Vector6<f64> {
    Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
}

fn rot_matrix(q: Rotation) -> Matrix3<f64> {
    let m = rapier3d_f64::math::Matrix::from_quat(q);
    Matrix3::new(
        m.x_axis.x, m.y_axis.x, m.z_axis.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, m.x_axis.z,
        m.y_axis.z, m.z_axis.z,
    )
}

/// The convex potential of the biased normal problem at `v`,
/// `E = ½(v − v_pre)ᵀM(v − v_pre) + Σ ½k·min(0, v_n + b)²`, whose gradient is the residual
/// `M(v − v_pre) − Σ J_nᵀλ_n(v)`; with `with_derivatives`, also the gradient and Hessian
/// (M plus positive semidefinite terms; only its lower triangle is formed beyond M's). Stores
/// each row's λ_n.
fn evaluate(
    rows: &mut [Row],
    mass: &Matrix6<f64>,
    v_pre: &Vector6<f64>,
    v: &Vector6<f64>,
    with_derivatives: bool,
) -> (f64, Vector6<f64>, Matrix6<f64>) {
    let dv = v - v_pre;
    let mdv = mass * dv;
    let mut energy = 0.5 * dv.dot(&mdv);
    let mut g = mdv;
    let mut hess = if with_derivatives {
        *mass
    } else {
        Matrix6::zeros()
    };
    for row in rows.iter_mut() {
        let vn = row.jn.dot(v) + row.b_n;
        let lambda_n = (-row.k_n * vn).max(0.0);
        row.lambda_n = lambda_n;
        if lambda_n > 0.0 {
            energy += 0.5 * row.k_n * vn * vn;
            if with_derivatives {
                g -= row.jn * lambda_n;
                // The rank-one term k·jn·jnᵀ, lower triangle only: the Cholesky factorisation
                // reads no other (nalgebra's `Cholesky::new`), and each entry is the product
                // the full outer product `(jn·k)·jnᵀ` forms, so the factor is the same.
                let scaled = row.jn * row.k_n;
                for j in 0..6 {
                    for i in j..6 {
                        hess[(i, j)] += scaled[i] * row.jn[j];
                    }
                }
            }
        }
    }
    (energy, g, hess)
}

/// Minimise the potential of [`evaluate`] from `v`: Newton with an Armijo backtracking line
/// search (the potential is strictly convex, so this converges); leaves each row's λ_n at
/// the result.
fn minimise(rows: &mut [Row], mass: &Matrix6<f64>, v_pre: &Vector6<f64>, v: &mut Vector6<f64>) {
    if rows.is_empty() {
        *v = *v_pre;
        return;
    }
    // Whether each row's λ_n is the one at `v`: every evaluation stores λ_n at its point, so
    // only a line search that rejected its last trial leaves them elsewhere.
    let mut lambdas_at_v = false;
    for _ in 0..MAX_NEWTON_ITERATIONS {
        let (energy, g, hess) = evaluate(rows, mass, v_pre, v, true);
        lambdas_at_v = true;
        let Some(step) = cholesky_solve(hess, -g) else {
            break;
        };
        let size = step
            .fixed_rows::<3>(0)
            .amax()
            .max(0.1 * step.fixed_rows::<3>(3).amax());
        if size < VELOCITY_TOLERANCE {
            break;
        }
        let slope = g.dot(&step);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..20 {
            let trial = *v + step * alpha;
            let (e_trial, _, _) = evaluate(rows, mass, v_pre, &trial, false);
            if e_trial <= energy + 1e-4 * alpha * slope {
                *v = trial;
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        lambdas_at_v = accepted;
        // No decrease left above rounding, or a step too small to matter: converged.
        if !accepted || size * alpha < VELOCITY_TOLERANCE {
            break;
        }
    }
    if !lambdas_at_v {
        evaluate(rows, mass, v_pre, v, false);
    }
}

/// Solves `A x = b` for a symmetric positive definite `A` by its Cholesky factor, reading
/// only `A`'s lower triangle; `None` where a pivot is not positive (as `Matrix::cholesky`).
///
/// The same operations in the same order as nalgebra 0.35's `Cholesky::new` and
/// `Cholesky::solve` (column axpy updates, the square root of each pivot, the column divided
/// by it; forward substitution by column axpys, back substitution by dot products summed in
/// index order), so the result is the same to the bit, without their generic views over
/// runtime ranges: the 6×6 solve runs up to 30 times per substep, and nalgebra's loops over
/// dynamically sized views of a fixed matrix were 12 % of the vector env's time.
fn cholesky_solve(a: Matrix6<f64>, b: Vector6<f64>) -> Option<Vector6<f64>> {
    let mut l = a;
    for j in 0..6 {
        for k in 0..j {
            let factor = -l[(j, k)];
            for i in j..6 {
                l[(i, j)] += factor * l[(i, k)];
            }
        }
        let diag = l[(j, j)];
        // nalgebra: a zero pivot, or one whose square root is not real, fails.
        if diag.is_nan() || diag <= 0.0 {
            return None;
        }
        let denom = diag.sqrt();
        l[(j, j)] = denom;
        for i in j + 1..6 {
            l[(i, j)] /= denom;
        }
    }
    // L y = b.
    let mut x = b;
    for i in 0..6 {
        let coeff = x[i] / l[(i, i)];
        x[i] = coeff;
        for k in i + 1..6 {
            x[k] += -coeff * l[(k, i)];
        }
    }
    // Lᵀ x = y.
    for i in (0..6).rev() {
        let mut dot = 0.0;
        for k in i + 1..6 {
            dot += l[(k, i)] * x[k];
        }
        x[i] = (x[i] - dot) / l[(i, i)];
    }
    Some(x)
}

/// Keeps at most four points of each flat-face group (same key): the extreme points along
/// two fixed directions of the face plane, in the peg's frame, so the choice does not hop
/// between samples from step to step — a peg standing on the floor rests like a box on a
/// table. In place, no allocation.
fn reduce_flat_groups(contacts: &mut Vec<BoreContact>) {
    let mut i = 0;
    while i < contacts.len() {
        let c = contacts[i];
        if !c.flat {
            i += 1;
            continue;
        }
        // Groups of four or fewer stay whole; a larger group is reduced at its first point.
        let members = contacts[i..]
            .iter()
            .filter(|o| o.flat && o.key == c.key)
            .count();
        if members <= 4 || contacts[..i].iter().any(|o| o.flat && o.key == c.key) {
            i += 1;
            continue;
        }
        let (u, w) = c.normal_on_peg.any_orthonormal_pair();
        let dirs = [u, -u, w, -w];
        let mut keep = [usize::MAX; 4];
        for (slot, dir) in keep.iter_mut().zip(dirs) {
            let mut best = f64::NEG_INFINITY;
            for (j, o) in contacts.iter().enumerate().skip(i) {
                if o.flat && o.key == c.key {
                    let x = o.on_peg.dot(dir);
                    if x > best {
                        best = x;
                        *slot = j;
                    }
                }
            }
        }
        // Drop the group's other points, keeping order.
        let mut j = i;
        let mut read = i;
        while read < contacts.len() {
            let o = contacts[read];
            let member = o.flat && o.key == c.key;
            if !member || keep.contains(&read) {
                contacts[j] = o;
                j += 1;
            }
            read += 1;
        }
        contacts.truncate(j);
        i += 1;
    }
}
