//! The contact stiffness the controller sees, from force against displacement along the
//! commanded motion: an ordinary least-squares line `y = a + k x` through the samples of one
//! probe, its slope `k` the stiffness and its `R²` the fit quality. Pure: samples in, a fit out.
//!
//! What the samples are (the task's probe, docs/stiffness.md): for the normal stiffness, `x` is
//! the flange's travel along the hole axis since the probe began (m) and `y` the contact force
//! along the tool axis at the tip (N); for the rotational stiffness, `x` is the flange's rotation
//! since then about the direction it turned most (rad) and `y` the contact torque at the tip
//! about that direction (N·m). With the tip held by the surface the travel is the compression of
//! everything between the flange and the part (wrist, sensor, fixture), so the slope is the
//! stiffness that closes the admittance loop. A damper beside the spring adds `C·ẋ`, nearly
//! constant on a slow probe, so it moves the intercept, not the slope.

use serde::Serialize;

/// One least-squares fit of force against displacement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StiffnessFit {
    /// The slope, N/m (normal) or N·m/rad (rotational); NaN when the samples do not span any
    /// displacement (or are fewer than two).
    pub stiffness: f64,
    /// Coefficient of determination of the line, 0–1; NaN with the slope.
    pub r_squared: f64,
    /// Samples in the fit.
    pub samples: usize,
    /// Span of the displacement the samples cover, m or rad.
    pub span: f64,
}

/// Why a fit cannot be used to choose gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FitRejection {
    /// Fewer samples than `task.stiffness_min_samples`.
    TooFewSamples,
    /// The slope is NaN or infinite.
    NotFinite,
    /// The slope is zero or negative: force fell as the flange pressed on.
    NotPositive,
    /// `R²` is below `task.stiffness_min_r2`.
    PoorFit,
}

impl std::fmt::Display for FitRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FitRejection::TooFewSamples => "too few samples",
            FitRejection::NotFinite => "not finite",
            FitRejection::NotPositive => "not positive",
            FitRejection::PoorFit => "poor fit",
        })
    }
}

impl StiffnessFit {
    /// The least-squares line through `(x, y)` pairs (slices of one length; extra elements of
    /// the longer one are ignored).
    pub fn fit(x: &[f64], y: &[f64]) -> Self {
        let n = x.len().min(y.len());
        let nan = Self {
            stiffness: f64::NAN,
            r_squared: f64::NAN,
            samples: n,
            span: 0.0,
        };
        if n < 2 {
            return nan;
        }
        let (x, y) = (&x[..n], &y[..n]);
        let mean = |v: &[f64]| v.iter().sum::<f64>() / n as f64;
        let (mx, my) = (mean(x), mean(y));
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for (xi, yi) in x.iter().zip(y) {
            let (dx, dy) = (xi - mx, yi - my);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        let (lo, hi) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let span = hi - lo;
        if !(span > 0.0 && sxx > 0.0) {
            return Self { span, ..nan };
        }
        let stiffness = sxy / sxx;
        // A flat force (syy = 0) on a moving flange: zero stiffness, a perfect line.
        let r_squared = if syy > 0.0 {
            (sxy * sxy / (sxx * syy)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        Self {
            stiffness,
            r_squared,
            samples: n,
            span,
        }
    }

    /// The stiffness, if the fit can be trusted: at least `min_samples` samples, a finite
    /// positive slope and `R² ≥ min_r_squared`.
    pub fn accept(&self, min_samples: usize, min_r_squared: f64) -> Result<f64, FitRejection> {
        if self.samples < min_samples {
            Err(FitRejection::TooFewSamples)
        } else if !self.stiffness.is_finite() {
            Err(FitRejection::NotFinite)
        } else if self.stiffness <= 0.0 {
            Err(FitRejection::NotPositive)
        } else if self.r_squared.is_nan() || self.r_squared < min_r_squared {
            Err(FitRejection::PoorFit)
        } else {
            Ok(self.stiffness)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic, zero-mean "noise" of amplitude `a` (no RNG dependency needed).
    fn wobble(i: usize, a: f64) -> f64 {
        a * ((i as f64 * 12.9898).sin() * 43758.5453)
            .fract()
            .mul_add(2.0, -1.0)
    }

    #[test]
    fn a_noisy_spring_is_recovered_within_its_noise() {
        for k in [5e3, 2e4, 1e5, 2e5] {
            let x: Vec<f64> = (0..200).map(|i| i as f64 * 1e-7 * 5e3 / k * 10.0).collect();
            let y: Vec<f64> = x
                .iter()
                .enumerate()
                .map(|(i, &x)| 3.0 + 70.0 * 1e-3 + k * x + wobble(i, 0.03))
                .collect();
            let fit = StiffnessFit::fit(&x, &y);
            // Force span 1 N against 0.03 N of noise: the slope to a few per cent.
            assert!((fit.stiffness / k - 1.0).abs() < 0.05, "{k}: {fit:?}");
            assert!(fit.r_squared > 0.95, "{fit:?}");
            assert_eq!(fit.samples, 200);
            assert_eq!(fit.accept(20, 0.9), Ok(fit.stiffness));
        }
    }

    #[test]
    fn bad_samples_are_rejected_by_name_never_used() {
        let few = StiffnessFit::fit(&[0.0, 1e-5], &[3.0, 3.2]);
        assert_eq!(few.accept(20, 0.9), Err(FitRejection::TooFewSamples));
        let still = StiffnessFit::fit(&[1e-4; 30], &[3.0; 30]);
        assert!(still.stiffness.is_nan());
        assert_eq!(still.accept(20, 0.9), Err(FitRejection::NotFinite));
        let x: Vec<f64> = (0..30).map(|i| i as f64 * 1e-5).collect();
        let falling: Vec<f64> = x.iter().map(|x| 5.0 - 1e4 * x).collect();
        let fit = StiffnessFit::fit(&x, &falling);
        assert_eq!(fit.accept(20, 0.9), Err(FitRejection::NotPositive));
        let scattered: Vec<f64> = (0..30).map(|i| 3.0 + wobble(i, 1.0)).collect();
        let fit = StiffnessFit::fit(&x, &scattered);
        assert!(fit.r_squared < 0.5, "{fit:?}");
        assert!(fit.accept(20, 0.9).is_err());
        let with_nan = StiffnessFit::fit(&[0.0, f64::NAN, 2.0], &[1.0, 2.0, 3.0]);
        assert!(with_nan.accept(2, 0.0).is_err());
    }
}
