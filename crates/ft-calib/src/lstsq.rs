//! Dense linear least squares on a stacked regressor, via faer's Householder QR.
//!
//! Every solve in this crate goes through [`solve`]: it equilibrates the columns (unit
//! 2-norm, van der Sluis' near-optimal diagonal scaling) so that the reported condition number
//! does not depend on units (N against N·m against a dimensionless direction), factors the
//! scaled regressor once, and returns the estimate, the residual sum of squares and the
//! unscaled inverse normal matrix `(AᵀA)⁻¹` from which covariances follow.
//!
//! The factorisation runs single-threaded (`Par::Seq`) through faer's low-level QR API: the
//! regressors here are tall and thin (at most a few hundred thousand rows by nine columns), and
//! faer's default global parallelism hands even a 72 × 6 problem to rayon, where waking the
//! pool costs ten times the arithmetic. A caller that wants parallelism runs fits side by side.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::qr::no_pivoting::{factor, solve as qr_solve};
use faer::{Mat, Par};
use nalgebra::{DMatrix, DVector};

/// Above this condition number of the equilibrated regressor the solve is refused: the
/// estimate would carry no correct digit about the weakest direction.
const SINGULAR_CONDITION_NUMBER: f64 = 1e10;

/// The solution of one least-squares problem `A x ≈ b`.
#[derive(Debug, Clone)]
pub(crate) struct LsSolution {
    /// The estimate.
    pub x: DVector<f64>,
    /// `‖b − A x‖²`.
    pub rss: f64,
    /// `(AᵀA)⁻¹`, in the original (unscaled) units; times σ² it is the covariance of `x`.
    pub inverse_normal: DMatrix<f64>,
    /// 2-norm condition number of the column-equilibrated regressor.
    pub condition_number: f64,
}

/// The regressor could not be solved: it is rank deficient (or numerically so).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Singular {
    /// Condition number of the equilibrated regressor (∞ when a column is zero).
    pub condition_number: f64,
}

/// Solves `A x ≈ b` where `a` is `rows × cols`, row-major in `a_rows` (`rows · cols` values).
pub(crate) fn solve(a_rows: &[f64], b: &[f64], cols: usize) -> Result<LsSolution, Singular> {
    let mut one = solve_many(a_rows, &[b], cols)?;
    Ok(one.swap_remove(0))
}

/// Solves `A x ≈ b` for every right-hand side in `rhs` (each of `rows` values) with one
/// factorisation of `A`; the solutions come back in `rhs` order.
pub(crate) fn solve_many(
    a_rows: &[f64],
    rhs: &[&[f64]],
    cols: usize,
) -> Result<Vec<LsSolution>, Singular> {
    let rows = rhs.first().map_or(0, |b| b.len());
    debug_assert_eq!(a_rows.len(), rows * cols, "regressor shape");
    debug_assert!(
        rhs.iter().all(|b| b.len() == rows),
        "right-hand side length"
    );
    if rows < cols {
        return Err(Singular {
            condition_number: f64::INFINITY,
        });
    }
    let mut col_norm = vec![0.0_f64; cols];
    for row in a_rows.chunks_exact(cols) {
        for (n, v) in col_norm.iter_mut().zip(row) {
            *n += v * v;
        }
    }
    let mut col_scale = Vec::with_capacity(cols);
    for n in col_norm {
        if n == 0.0 || !n.is_finite() {
            return Err(Singular {
                condition_number: f64::INFINITY,
            });
        }
        col_scale.push(1.0 / n.sqrt());
    }
    let mut qr = Mat::from_fn(rows, cols, |i, j| a_rows[i * cols + j] * col_scale[j]);
    let par = Par::Seq;
    let block_size = factor::recommended_block_size::<f64>(rows, cols);
    let mut householder = Mat::<f64>::zeros(block_size, cols);
    let mut scratch = MemBuffer::new(StackReq::any_of(&[
        factor::qr_in_place_scratch::<f64>(rows, cols, block_size, par, Default::default()),
        qr_solve::solve_lstsq_in_place_scratch::<f64>(rows, cols, block_size, rhs.len(), par),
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
    if condition_number.is_nan() || condition_number >= SINGULAR_CONDITION_NUMBER {
        return Err(Singular { condition_number });
    }
    let mut x_scaled = Mat::from_fn(rows, rhs.len(), |i, k| rhs[k][i]);
    qr_solve::solve_lstsq_in_place(
        qr.as_ref(),
        householder.as_ref(),
        qr.as_ref(),
        x_scaled.as_mut(),
        par,
        MemStack::new(&mut scratch),
    );
    // (AᵀA)⁻¹ = S (RᵀR)⁻¹ S with A·S = QR; R is invertible because κ is finite.
    let r_inv = r
        .solve_upper_triangular(&DMatrix::identity(cols, cols))
        .ok_or(Singular { condition_number })?;
    let scaled_inverse = &r_inv * r_inv.transpose();
    let inverse_normal = DMatrix::from_fn(cols, cols, |i, j| {
        scaled_inverse[(i, j)] * col_scale[i] * col_scale[j]
    });
    let solutions = rhs
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let x = DVector::from_fn(cols, |j, _| x_scaled[(j, k)] * col_scale[j]);
            let rss = a_rows
                .chunks_exact(cols)
                .zip(b.iter())
                .map(|(row, bi)| {
                    let fit: f64 = row.iter().zip(x.iter()).map(|(a, x)| a * x).sum();
                    (bi - fit).powi(2)
                })
                .sum();
            LsSolution {
                x,
                rss,
                inverse_normal: inverse_normal.clone(),
                condition_number,
            }
        })
        .collect();
    Ok(solutions)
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

    #[test]
    fn fits_a_line_exactly() {
        // y = 2 + 3 t at t = 0, 1, 2, 3.
        let a: Vec<f64> = (0..4).flat_map(|t| [1.0, t as f64]).collect();
        let b: Vec<f64> = (0..4).map(|t| 2.0 + 3.0 * t as f64).collect();
        let s = solve(&a, &b, 2).expect("full rank");
        assert!((s.x[0] - 2.0).abs() < 1e-12 && (s.x[1] - 3.0).abs() < 1e-12);
        assert!(s.rss < 1e-20);
        // (AᵀA)⁻¹ for t = 0..3: AᵀA = [[4, 6], [6, 14]], inverse = [[14, −6], [−6, 4]] / 20.
        assert!((s.inverse_normal[(0, 0)] - 0.7).abs() < 1e-12);
        assert!((s.inverse_normal[(0, 1)] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn refuses_a_rank_deficient_regressor() {
        let a = [1.0, 2.0, 2.0, 4.0, 3.0, 6.0];
        let b = [1.0, 2.0, 3.0];
        assert!(solve(&a, &b, 2).is_err());
    }
}
