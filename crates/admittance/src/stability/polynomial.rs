//! Real polynomials with coefficients in descending powers (the Routh convention).

use nalgebra::{Complex, DMatrix};

/// A real polynomial `a₀ sⁿ + a₁ sⁿ⁻¹ + … + aₙ`, coefficients in descending powers; the leading
/// coefficient is non-zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Polynomial {
    coeffs: Vec<f64>,
}

impl Polynomial {
    /// From coefficients in descending powers; leading exact zeros are dropped. An empty or
    /// all-zero list is the zero polynomial of degree 0 (`[0.0]`).
    pub fn new(coeffs: &[f64]) -> Self {
        let first = coeffs.iter().position(|&c| c != 0.0);
        let coeffs = match first {
            Some(i) => coeffs[i..].to_vec(),
            None => vec![0.0],
        };
        Self { coeffs }
    }

    /// Coefficients in descending powers, `[a₀, …, aₙ]`.
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// The degree `n`.
    pub fn degree(&self) -> usize {
        self.coeffs.len() - 1
    }

    /// The product of two polynomials.
    pub fn mul(&self, other: &Polynomial) -> Polynomial {
        let mut out = vec![0.0; self.coeffs.len() + other.coeffs.len() - 1];
        for (i, a) in self.coeffs.iter().enumerate() {
            for (j, b) in other.coeffs.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        Polynomial::new(&out)
    }

    /// The polynomial plus a constant.
    pub fn add_constant(&self, c: f64) -> Polynomial {
        let mut coeffs = self.coeffs.clone();
        let last = coeffs.len() - 1;
        coeffs[last] += c;
        Polynomial::new(&coeffs)
    }

    /// Value at a complex point (Horner).
    pub fn eval(&self, s: Complex<f64>) -> Complex<f64> {
        self.coeffs
            .iter()
            .fold(Complex::new(0.0, 0.0), |acc, &c| acc * s + c)
    }

    /// All roots, as the eigenvalues of the companion matrix (nalgebra's real Schur form).
    ///
    /// The variable is first scaled, `s = σz` with `σ = |aₙ/a₀|^{1/n}`, so the companion matrix
    /// of a polynomial whose coefficients span many decades (as `M·T_R·T_d·T_F` ≈ 1e-6 against
    /// `K` ≈ 1e4 do) is balanced.
    pub fn roots(&self) -> Vec<Complex<f64>> {
        let n = self.degree();
        if n == 0 {
            return Vec::new();
        }
        let a0 = self.coeffs[0];
        let an = self.coeffs[n];
        let sigma = if an != 0.0 {
            (an / a0).abs().powf(1.0 / n as f64)
        } else {
            1.0
        };
        // Monic in z: z^n + Σ c_k z^{n−k}, c_k = a_k σ^{−k} / a₀.
        let mut companion = DMatrix::<f64>::zeros(n, n);
        for k in 1..=n {
            companion[(0, k - 1)] = -self.coeffs[k] / a0 / sigma.powi(k as i32);
        }
        for i in 1..n {
            companion[(i, i - 1)] = 1.0;
        }
        companion
            .complex_eigenvalues()
            .iter()
            .map(|z| z * sigma)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multiply_and_roots_of_known_factors() {
        // (s + 1)(s + 2)(s² + 4) = s⁴ + 3s³ + 6s² + 12s + 8
        let p = Polynomial::new(&[1.0, 1.0])
            .mul(&Polynomial::new(&[1.0, 2.0]))
            .mul(&Polynomial::new(&[1.0, 0.0, 4.0]));
        assert_eq!(p.coeffs(), &[1.0, 3.0, 6.0, 12.0, 8.0]);
        let mut roots = p.roots();
        roots.sort_by(|a, b| (a.re, a.im).partial_cmp(&(b.re, b.im)).unwrap());
        let expected = [(-2.0, 0.0), (-1.0, 0.0), (0.0, -2.0), (0.0, 2.0)];
        for (r, (re, im)) in roots.iter().zip(expected) {
            assert!((r.re - re).abs() < 1e-9 && (r.im - im).abs() < 1e-9, "{r}");
        }
        for r in &roots {
            assert!(p.eval(*r).norm() < 1e-9);
        }
    }

    #[test]
    fn leading_zeros_are_dropped() {
        let p = Polynomial::new(&[0.0, 0.0, 2.0, 1.0]);
        assert_eq!(p.degree(), 1);
        assert_eq!(Polynomial::new(&[]).coeffs(), &[0.0]);
    }
}
