//! The paper's method (eqs. 1–21, corrected per docs/method.md): two linear least-squares problems.

use nalgebra::{Matrix3, Vector3};

use crate::calibration::{Calibration, ModelKind};
use crate::error::CalibError;
use crate::fit::{ModelFit, Obs, PaperGravityEstimates, StdErrors, degenerate, sym_cov};
use crate::lstsq;
use peghole_spatial::Wrench;

/// Paper-model samples needed: eq. (6) asks for N ≥ 3 distinct orientations.
pub(crate) const MIN_SAMPLES: usize = 3;

/// The centroid/torque step (eqs. 5–8), shared by both models because it does not involve the
/// force model: `M = p × F + k` with the raw forces `F`, solved for `(p, k)` by least squares.
/// The raw forces' noise enters the residual as `p × noise`, so σ_T (and the standard errors)
/// include it; its bias on `p` (errors in variables) is of order σ_F²/G², negligible.
pub(crate) struct TorqueFit {
    pub centroid: Vector3<f64>,
    pub k: Vector3<f64>,
    /// σ_T² (AᵀA)⁻¹ of `(p, k)`, 6×6.
    pub cov: nalgebra::DMatrix<f64>,
    pub condition_number: f64,
}

pub(crate) fn fit_torque(
    obs: &[Obs],
    idx: &[usize],
    model: &'static str,
    spread_deg: f64,
) -> Result<TorqueFit, CalibError> {
    // eq. (5), paper: per axis, M_a = ([F]×ᵀ p)_a + k_a; k is the per-axis intercept.
    let rows = || {
        idx.iter().flat_map(|&i| {
            let f = obs[i].force;
            let m = obs[i].torque;
            lstsq::per_axis(
                [[0.0, f.z, -f.y], [-f.z, 0.0, f.x], [f.y, -f.x, 0.0]],
                [m.x, m.y, m.z],
            )
        })
    };
    let layout = lstsq::Layout {
        slopes: [0, 1, 2],
        intercepts: [3, 4, 5],
    };
    let s = lstsq::solve_grouped_one(rows, &layout)
        .map_err(|e| degenerate(e.condition_number, spread_deg, model))?;
    let sigma2 = s.rss / (3 * idx.len() - 6).max(1) as f64;
    Ok(TorqueFit {
        centroid: Vector3::new(s.x[0], s.x[1], s.x[2]),
        k: Vector3::new(s.x[3], s.x[4], s.x[5]),
        cov: s.inverse_normal * sigma2,
        condition_number: s.condition_number,
    })
}

/// `R_WB`'s third column: the base z axis seen from the wrist (docs/method.md, "Frames and symbols").
fn base_z_in_wrist(o: &Obs) -> Vector3<f64> {
    o.wrist_from_base.column(2).into_owned()
}

/// Fits the paper's model on the samples `idx`.
pub(crate) fn fit(obs: &[Obs], idx: &[usize], spread_deg: f64) -> Result<ModelFit, CalibError> {
    const MODEL: &str = "paper";
    if idx.len() < MIN_SAMPLES {
        return Err(CalibError::TooFewSamples {
            got: idx.len(),
            needed: MIN_SAMPLES,
            model: MODEL,
        });
    }
    let n_eq = 3 * idx.len();

    // Step 1 — centroid and k from the raw forces (eqs. 5–8).
    let torque = fit_torque(obs, idx, MODEL, spread_deg)?;

    // Step 2 — u = [G cosθ, G sinθ, G, Fx0, Fy0, Fz0] (eqs. 14–18, rows corrected per docs/method.md).
    let (linear, _) = linear_force(obs, idx).map_err(|e| degenerate(e, spread_deg, MODEL))?;
    let u = &linear.x;
    let (g_cos, g_sin) = (u[0], u[1]);
    // θ by atan2, not arccos (eq. 19 loses the sign; see docs/method.md).
    let theta = g_sin.atan2(g_cos);
    let sigma2_linear = linear.rss / (n_eq - 6).max(1) as f64;
    let cov_u = &linear.inverse_normal * sigma2_linear;
    let r2 = g_cos * g_cos + g_sin * g_sin;
    let grad_theta = [-g_sin / r2, g_cos / r2];
    let var_theta = grad_theta[0] * grad_theta[0] * cov_u[(0, 0)]
        + 2.0 * grad_theta[0] * grad_theta[1] * cov_u[(0, 1)]
        + grad_theta[1] * grad_theta[1] * cov_u[(1, 1)];

    // The linear solve estimates G twice; with θ fixed, G and F0 are re-solved under the
    // constraint (G cosθ, G sinθ) = G (cosθ, sinθ), so one G describes every axis.
    let (s, c) = theta.sin_cos();
    let sensor_from_wrist = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0); // eq. (9)
    // x = [G], intercepts F0 per axis.
    let rows = || {
        idx.iter().flat_map(|&i| {
            let dir = -(sensor_from_wrist * base_z_in_wrist(&obs[i]));
            let f = obs[i].force;
            lstsq::per_axis([[dir.x], [dir.y], [dir.z]], [f.x, f.y, f.z])
        })
    };
    let layout = lstsq::Layout {
        slopes: [0],
        intercepts: [1, 2, 3],
    };
    let constrained = lstsq::solve_grouped_one(rows, &layout)
        .map_err(|e| degenerate(e.condition_number, spread_deg, MODEL))?;
    let cov_g = &constrained.inverse_normal * (constrained.rss / (n_eq - 5).max(1) as f64);
    let gravity_n = constrained.x[0];
    let bias_force = Vector3::new(constrained.x[1], constrained.x[2], constrained.x[3]);

    let p = torque.centroid;
    let cov_f0 = Matrix3::from_fn(|i, j| cov_g[(i + 1, j + 1)]);
    let (bias_torque, cov_m0) = torque_bias(&torque, &bias_force, &cov_f0);

    let calibration =
        Calibration::paper(Wrench::new(bias_force, bias_torque), gravity_n, p, theta)?;
    let std_err = StdErrors {
        bias_force: sym_cov(&cov_f0),
        bias_torque: sym_cov(&cov_m0),
        gravity_n: cov_g[(0, 0)].max(0.0).sqrt(),
        mass_kg: cov_g[(0, 0)].max(0.0).sqrt() / crate::calibration::STANDARD_GRAVITY_M_PER_S2,
        centroid_m: [0, 1, 2].map(|k| torque.cov[(k, k)].max(0.0).sqrt()),
        mounting_angle_rad: var_theta.max(0.0).sqrt(),
        // R_SW = Rz(−θ): an error in θ is a rotation about the sensor z axis only.
        rotation_sensor_from_wrist: [0.0, 0.0, var_theta.max(0.0).sqrt()],
        gravity_dir_in_base: None,
    };
    debug_assert_eq!(calibration.model(), ModelKind::Paper);
    Ok(ModelFit {
        calibration,
        std_err,
        condition_number: linear.condition_number.max(torque.condition_number),
        paper_gravity: Some(PaperGravityEstimates {
            from_z_column_n: u[2],
            from_xy_columns_n: r2.sqrt(),
            constrained_n: gravity_n,
            bias_force_eq17_n: [u[3], u[4], u[5]],
        }),
    })
}

/// Torque bias from k (eq. 19, corrected per docs/method.md): `M0 = k + p × F0`, with its covariance
/// `dM0 = dk − [F0]× dp + [p]× dF0` (the force and torque fits are independent regressions).
pub(crate) fn torque_bias(
    torque: &TorqueFit,
    bias_force: &Vector3<f64>,
    cov_bias_force: &Matrix3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let p = torque.centroid;
    let bias_torque = torque.k + p.cross(bias_force);
    let mut jac_pk = nalgebra::Matrix3x6::zeros();
    jac_pk
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-bias_force.cross_matrix()));
    jac_pk
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    let cov_pk = nalgebra::Matrix6::from_fn(|i, j| torque.cov[(i, j)]);
    let px = p.cross_matrix();
    let cov = jac_pk * cov_pk * jac_pk.transpose() + px * cov_bias_force * px.transpose();
    (bias_torque, cov)
}

/// The unconstrained linear force problem of eq. (16); returns the solution and its
/// condition number (or the condition number of the singular regressor).
pub(crate) fn linear_force(obs: &[Obs], idx: &[usize]) -> Result<(lstsq::LsSolution, f64), f64> {
    // eq. (15), paper; corrected rows, see docs/method.md. Slopes (G cosθ, G sinθ, G), intercepts F0.
    let rows = || {
        idx.iter().flat_map(|&i| {
            let r = base_z_in_wrist(&obs[i]);
            let f = obs[i].force;
            lstsq::per_axis(
                [[-r.x, -r.y, 0.0], [-r.y, r.x, 0.0], [0.0, 0.0, -r.z]],
                [f.x, f.y, f.z],
            )
        })
    };
    let layout = lstsq::Layout {
        slopes: [0, 1, 2],
        intercepts: [3, 4, 5],
    };
    let s = lstsq::solve_grouped_one(rows, &layout).map_err(|e| e.condition_number)?;
    let k = s.condition_number;
    Ok((s, k))
}

/// Squared force residual of every sample under the linear paper force model `u`
/// (used by the robust start, where speed matters).
pub(crate) fn linear_force_residual2(o: &Obs, u: &nalgebra::DVector<f64>) -> f64 {
    let r = base_z_in_wrist(o);
    let fx = -r.x * u[0] - r.y * u[1] + u[3];
    let fy = -r.y * u[0] + r.x * u[1] + u[4];
    let fz = -r.z * u[2] + u[5];
    (o.force - Vector3::new(fx, fy, fz)).norm_squared()
}

/// Sanity: a `Matrix3x6` built above must be the Jacobian of `k + p × F0` w.r.t. `(p, k)`.
#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    #[test]
    fn torque_bias_jacobian_sign() {
        // M0 = k + p × F0 = k − F0 × p, so ∂M0/∂p = −[F0]×.
        let f0 = Vector3::new(1.0, 2.0, 3.0);
        let p = Vector3::new(-0.5, 0.25, 2.0);
        assert!(((-f0.cross_matrix()) * p - p.cross(&f0)).norm() < 1e-15);
    }
}
