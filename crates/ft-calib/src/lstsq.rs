//! Linear least squares with per-group intercepts, accumulated from the samples in passes.
//!
//! Every regression in this crate has the shape `y = c_g + xᵀβ` per equation, where the
//! equation's group `g` is the sensor axis it belongs to and `c_g` is that axis' bias (the
//! torque step's `k`, the force steps' `F0`), plus `P` slopes shared by all axes. Eliminating
//! the intercepts by centring each group leaves a `P × P` problem (`P` = 1 to 9):
//! `M β = Σ (x − x̄_g)(y − ȳ_g)` with `M = Σ (x − x̄_g)(x − x̄_g)ᵀ`, solved by Cholesky, and
//! `c_g = ȳ_g − x̄_gᵀ β`. So a solve is three passes over the samples, each cheap and none
//! allocating: the group means, the centred normal equations, and the exact residual sum of
//! squares `Σ (y − c_g − xᵀβ)²` (summed from residuals, not as `yᵀy − βᵀXᵀy`, so it is right
//! to rounding even on exact data).
//!
//! Accuracy. Normal equations square the condition number, but only that of the *centred*
//! slopes `κ_c`: the near-collinearity of a bias and the gravity term it is estimated against
//! (tool-down poses) is removed exactly by the centring, not by the factorisation. The slopes'
//! relative error is then of order `ε κ_c²` (Golub & Van Loan, *Matrix Computations*, 4th ed.,
//! §5.3.8), with `κ_c ≤ κ` of the whole regressor, against `ε κ` (plus `ε κ² ρ` for a large
//! residual) for a QR of the stacked regressor. Fits with `κ` above
//! [`crate::FitOptions::max_condition_number`] (1000 by default) are refused, so the loss is
//! at most about 6 of 16 digits; `tests/equivalence.rs` and the tests below check the results
//! against the stacked Householder QR this replaced (faer) within `ε κ²`-scaled tolerances.
//!
//! The reported condition number is that of the whole column-equilibrated regressor (unit
//! 2-norm columns, van der Sluis' near-optimal scaling, so it does not depend on units), as
//! before: its triangular factor follows from the centred one without another pass,
//! `R = [[diag √n_g, √n_g x̄_gᵀ], [0, Lᵀ]]` with `M = L Lᵀ` (`RᵀR = AᵀA` term by term), and
//! `(AᵀA)⁻¹ = R⁻¹R⁻ᵀ` gives the covariances.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

/// Above this condition number of the equilibrated regressor the solve is refused: the
/// estimate would carry no correct digit about the weakest direction.
const SINGULAR_CONDITION_NUMBER: f64 = 1e10;

/// The solution of one least-squares problem `A x ≈ b`.
#[derive(Debug, Clone)]
pub(crate) struct LsSolution {
    /// The estimate, in the problem's [`Layout`] order.
    pub x: DVector<f64>,
    /// `‖b − A x‖²`.
    pub rss: f64,
    /// `(AᵀA)⁻¹`, in the original (unscaled) units and layout order; times σ² it is the
    /// covariance of `x`.
    pub inverse_normal: DMatrix<f64>,
    /// 2-norm condition number of the column-equilibrated regressor.
    pub condition_number: f64,
}

/// The regressor could not be solved: it is rank deficient (or numerically so).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Singular {
    /// Condition number of the equilibrated regressor (∞ when a column is zero or the
    /// centred normal matrix is not positive definite).
    pub condition_number: f64,
}

/// Where the slopes and the group intercepts sit in the solution vector.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout<const P: usize, const G: usize> {
    /// Solution index of each slope.
    pub slopes: [usize; P],
    /// Solution index of each group's intercept.
    pub intercepts: [usize; G],
}

/// One equation: its group (`< G`), its `P` slope regressors, its `K` right-hand sides.
pub(crate) type Equation<const P: usize, const K: usize> = (usize, [f64; P], [f64; K]);

/// Solves the grouped problem whose equations `rows()` yields (it is called three times and
/// must yield the same equations each time), for each of the `K` right-hand sides with one
/// factorisation; the solutions come back in right-hand-side order.
pub(crate) fn solve_grouped<const P: usize, const G: usize, const K: usize, I>(
    rows: impl Fn() -> I,
    layout: &Layout<P, G>,
) -> Result<Vec<LsSolution>, Singular>
where
    I: Iterator<Item = Equation<P, K>>,
{
    let singular = Singular {
        condition_number: f64::INFINITY,
    };
    // Pass 1: group sizes and means.
    let mut count = [0usize; G];
    let mut sum_x = [SVector::<f64, P>::zeros(); G];
    let mut sum_y = [SVector::<f64, K>::zeros(); G];
    for (g, x, y) in rows() {
        count[g] += 1;
        sum_x[g] += SVector::from(x);
        sum_y[g] += SVector::from(y);
    }
    let equations: usize = count.iter().sum();
    if equations < P + G || count.contains(&0) {
        return Err(singular);
    }
    let mean_x: [SVector<f64, P>; G] = std::array::from_fn(|g| sum_x[g] / count[g] as f64);
    let mean_y: [SVector<f64, K>; G] = std::array::from_fn(|g| sum_y[g] / count[g] as f64);

    // Pass 2: the centred normal equations.
    let mut normal = SMatrix::<f64, P, P>::zeros();
    let mut rhs = SMatrix::<f64, P, K>::zeros();
    for (g, x, y) in rows() {
        let dx = SVector::from(x) - mean_x[g];
        let dy = SVector::from(y) - mean_y[g];
        for j in 0..P {
            for i in 0..=j {
                normal[(i, j)] += dx[i] * dx[j];
            }
            for k in 0..K {
                rhs[(j, k)] += dx[j] * dy[k];
            }
        }
    }
    for j in 0..P {
        for i in 0..j {
            normal[(j, i)] = normal[(i, j)];
        }
    }
    if !normal.iter().chain(rhs.iter()).all(|v| v.is_finite()) {
        return Err(singular);
    }
    let chol = normal.cholesky().ok_or(singular)?;
    let slopes = chol.solve(&rhs);
    let intercepts: [SVector<f64, K>; G] =
        std::array::from_fn(|g| mean_y[g] - slopes.transpose() * mean_x[g]);

    // The whole regressor's triangular factor, intercepts first, and its conditioning.
    let n = P + G;
    let mut r = DMatrix::<f64>::zeros(n, n);
    for g in 0..G {
        let root = (count[g] as f64).sqrt();
        r[(g, g)] = root;
        for j in 0..P {
            r[(g, G + j)] = root * mean_x[g][j];
        }
    }
    let l = chol.l();
    for i in 0..P {
        for j in i..P {
            r[(G + i, G + j)] = l[(j, i)];
        }
    }
    let col_scale: Vec<f64> = (0..n).map(|j| 1.0 / r.column(j).norm()).collect();
    if col_scale.iter().any(|s| !s.is_finite()) {
        return Err(singular);
    }
    let mut r_scaled = r;
    for (j, s) in col_scale.iter().enumerate() {
        r_scaled.column_mut(j).scale_mut(*s);
    }
    let condition_number = triangular_condition_number(&r_scaled);
    if condition_number.is_nan() || condition_number >= SINGULAR_CONDITION_NUMBER {
        return Err(Singular { condition_number });
    }
    // (AᵀA)⁻¹ = S (R̃ᵀR̃)⁻¹ S with R̃ = R S.
    let r_inv = r_scaled
        .solve_upper_triangular(&DMatrix::identity(n, n))
        .ok_or(Singular { condition_number })?;
    let scaled_inverse = &r_inv * r_inv.transpose();
    // Canonical index (intercepts, then slopes) → layout index.
    let slot: Vec<usize> = layout
        .intercepts
        .iter()
        .chain(layout.slopes.iter())
        .copied()
        .collect();
    let mut inverse_normal = DMatrix::zeros(n, n);
    for a in 0..n {
        for b in 0..n {
            inverse_normal[(slot[a], slot[b])] =
                scaled_inverse[(a, b)] * col_scale[a] * col_scale[b];
        }
    }

    // Pass 3: residual sums of squares, from the residuals.
    let mut rss = [0.0; K];
    for (g, x, y) in rows() {
        let fit = slopes.transpose() * SVector::from(x) + intercepts[g];
        for k in 0..K {
            rss[k] += (y[k] - fit[k]).powi(2);
        }
    }
    Ok((0..K)
        .map(|k| {
            let mut x = DVector::zeros(n);
            for j in 0..P {
                x[layout.slopes[j]] = slopes[(j, k)];
            }
            for g in 0..G {
                x[layout.intercepts[g]] = intercepts[g][k];
            }
            LsSolution {
                x,
                rss: rss[k],
                inverse_normal: inverse_normal.clone(),
                condition_number,
            }
        })
        .collect())
}

/// [`solve_grouped`] for one right-hand side.
pub(crate) fn solve_grouped_one<const P: usize, const G: usize, I>(
    rows: impl Fn() -> I,
    layout: &Layout<P, G>,
) -> Result<LsSolution, Singular>
where
    I: Iterator<Item = Equation<P, 1>>,
{
    let mut one = solve_grouped(rows, layout)?;
    Ok(one.swap_remove(0))
}

/// The grouped equations of one sample, one per sensor axis (group = axis).
pub(crate) fn per_axis<const P: usize>(x: [[f64; P]; 3], y: [f64; 3]) -> [Equation<P, 1>; 3] {
    [(0, x[0], [y[0]]), (1, x[1], [y[1]]), (2, x[2], [y[2]])]
}

/// Condition number of a square (triangular) factor from its singular values.
pub(crate) fn triangular_condition_number(r: &DMatrix<f64>) -> f64 {
    let sv = r.singular_values();
    let max = sv.max();
    let min = sv.min();
    if min > 0.0 { max / min } else { f64::INFINITY }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stacked Householder QR (faer) this module replaced, kept as the yardstick.
    fn reference(a_rows: &[f64], b: &[f64], cols: usize) -> LsSolution {
        use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
        use faer::linalg::qr::no_pivoting::{factor, solve as qr_solve};
        use faer::{Mat, Par};
        let rows = b.len();
        let mut col_norm = vec![0.0_f64; cols];
        for row in a_rows.chunks_exact(cols) {
            for (n, v) in col_norm.iter_mut().zip(row) {
                *n += v * v;
            }
        }
        let col_scale: Vec<f64> = col_norm.iter().map(|n| 1.0 / n.sqrt()).collect();
        let mut qr = Mat::from_fn(rows, cols, |i, j| a_rows[i * cols + j] * col_scale[j]);
        let par = Par::Seq;
        let block_size = factor::recommended_block_size::<f64>(rows, cols);
        let mut householder = Mat::<f64>::zeros(block_size, cols);
        let mut scratch = MemBuffer::new(StackReq::any_of(&[
            factor::qr_in_place_scratch::<f64>(rows, cols, block_size, par, Default::default()),
            qr_solve::solve_lstsq_in_place_scratch::<f64>(rows, cols, block_size, 1, par),
        ]));
        factor::qr_in_place(
            qr.as_mut(),
            householder.as_mut(),
            par,
            MemStack::new(&mut scratch),
            Default::default(),
        );
        let r = DMatrix::from_fn(cols, cols, |i, j| if j >= i { qr[(i, j)] } else { 0.0 });
        let condition_number = triangular_condition_number(&r);
        let mut x_scaled = Mat::from_fn(rows, 1, |i, _| b[i]);
        qr_solve::solve_lstsq_in_place(
            qr.as_ref(),
            householder.as_ref(),
            qr.as_ref(),
            x_scaled.as_mut(),
            par,
            MemStack::new(&mut scratch),
        );
        let r_inv = r
            .solve_upper_triangular(&DMatrix::identity(cols, cols))
            .expect("invertible");
        let scaled_inverse = &r_inv * r_inv.transpose();
        let inverse_normal = DMatrix::from_fn(cols, cols, |i, j| {
            scaled_inverse[(i, j)] * col_scale[i] * col_scale[j]
        });
        let x = DVector::from_fn(cols, |j, _| x_scaled[(j, 0)] * col_scale[j]);
        let rss = a_rows
            .chunks_exact(cols)
            .zip(b)
            .map(|(row, bi)| {
                (bi - row.iter().zip(x.iter()).map(|(a, x)| a * x).sum::<f64>()).powi(2)
            })
            .sum();
        LsSolution {
            x,
            rss,
            inverse_normal,
            condition_number,
        }
    }

    /// A small deterministic generator (SplitMix64), uniform in [−1, 1).
    fn uniform(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Torque-step shaped problems (`M = p × F + k`): forces of a ~15 N tool in directions
    /// within `spread` of one axis (small spread: poorly conditioned), torque noise `noise`.
    fn compare_torque_shaped(spread: f64, noise: f64, seed: u64) {
        let mut s = seed;
        let (p, k) = ([0.01, -0.02, 0.06], [0.1, -0.05, 0.02]);
        let mut eqs: Vec<Equation<3, 1>> = Vec::new();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for _ in 0..200 {
            let d =
                nalgebra::Vector3::new(spread * uniform(&mut s), spread * uniform(&mut s), -1.0)
                    .normalize();
            let f = d * 15.0 + nalgebra::Vector3::new(2.0, -1.0, 4.0);
            let x = [[0.0, f.z, -f.y], [-f.z, 0.0, f.x], [f.y, -f.x, 0.0]];
            for axis in 0..3 {
                let m = x[axis].iter().zip(&p).map(|(x, p)| x * p).sum::<f64>()
                    + k[axis]
                    + noise * uniform(&mut s);
                eqs.push((axis, x[axis], [m]));
                a.extend_from_slice(&x[axis]);
                let mut e = [0.0; 3];
                e[axis] = 1.0;
                a.extend_from_slice(&e);
                b.push(m);
            }
        }
        let layout = Layout {
            slopes: [0, 1, 2],
            intercepts: [3, 4, 5],
        };
        let new = solve_grouped_one(|| eqs.iter().copied(), &layout).expect("solvable");
        let old = reference(&a, &b, 6);
        let kappa = old.condition_number;
        // Both solvers are backward stable for their formulation; the normal equations'
        // forward error is of order ε κ² (ε κ for the QR), so the two agree to that.
        let tol = 64.0 * f64::EPSILON * kappa * kappa;
        assert!(
            (new.condition_number - kappa).abs() <= tol * kappa,
            "κ {} vs {kappa}",
            new.condition_number
        );
        let x_scale = old.x.amax();
        for j in 0..6 {
            assert!(
                (new.x[j] - old.x[j]).abs() <= tol * x_scale,
                "x[{j}]: {} vs {} (κ {kappa:.1})",
                new.x[j],
                old.x[j]
            );
            for i in 0..6 {
                let scale = (old.inverse_normal[(i, i)] * old.inverse_normal[(j, j)]).sqrt();
                assert!(
                    (new.inverse_normal[(i, j)] - old.inverse_normal[(i, j)]).abs() <= tol * scale,
                    "inverse normal ({i}, {j})"
                );
            }
        }
        assert!(
            (new.rss - old.rss).abs() <= tol * old.rss.max(f64::MIN_POSITIVE) + 1e-28,
            "rss {} vs {}",
            new.rss,
            old.rss
        );
    }

    #[test]
    fn matches_the_stacked_qr_well_conditioned() {
        compare_torque_shaped(1.0, 1e-3, 1);
    }

    #[test]
    fn matches_the_stacked_qr_poorly_conditioned() {
        // Directions within ~3° of one axis: κ in the hundreds.
        compare_torque_shaped(0.05, 1e-3, 2);
    }

    #[test]
    fn matches_the_stacked_qr_on_exact_data() {
        compare_torque_shaped(0.7, 0.0, 3);
    }

    #[test]
    fn fits_a_line_exactly() {
        // y = 2 + 3 t at t = 0, 1, 2, 3, intercept in slot 0.
        let eqs: Vec<Equation<1, 1>> = (0..4)
            .map(|t| (0, [t as f64], [2.0 + 3.0 * t as f64]))
            .collect();
        let layout = Layout {
            slopes: [1],
            intercepts: [0],
        };
        let s = solve_grouped_one(|| eqs.iter().copied(), &layout).expect("full rank");
        assert!((s.x[0] - 2.0).abs() < 1e-12 && (s.x[1] - 3.0).abs() < 1e-12);
        assert!(s.rss < 1e-20);
        // (AᵀA)⁻¹ for t = 0..3: AᵀA = [[4, 6], [6, 14]], inverse = [[14, −6], [−6, 4]] / 20.
        assert!((s.inverse_normal[(0, 0)] - 0.7).abs() < 1e-12);
        assert!((s.inverse_normal[(0, 1)] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn refuses_a_rank_deficient_regressor() {
        // The slope's regressor is constant: collinear with the intercept.
        let eqs: Vec<Equation<1, 1>> = (0..4).map(|t| (0, [2.0], [t as f64])).collect();
        let layout = Layout {
            slopes: [1],
            intercepts: [0],
        };
        assert!(solve_grouped_one(|| eqs.iter().copied(), &layout).is_err());
    }
}
