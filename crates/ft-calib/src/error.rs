//! Errors of the calibration.

/// Why a calibration could not be fitted, built or applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibError {
    /// Fewer samples than the model has to have (after removing outliers, if any).
    #[error(
        "too few samples for the {model} model: {got} usable, at least {needed} needed \
         (each at a different orientation)"
    )]
    TooFewSamples {
        /// Usable samples.
        got: usize,
        /// The minimum for this model.
        needed: usize,
        /// Which model ("paper" or "full").
        model: &'static str,
    },
    /// A sample holds NaN or ±∞.
    #[error("sample {index}: {field} is not finite ({value})")]
    NonFinite {
        /// 0-based index of the sample.
        index: usize,
        /// Which field (`fx` … `tz`, `rotation`).
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The orientations do not excite every parameter: the regressor is (nearly) singular.
    #[error(
        "degenerate pose set for the {model} model: condition number {condition_number:.3e} \
         (limit {limit:.0}), gravity directions span only {gravity_spread_deg:.2}° \
         (minimum {min_spread_deg:.1}°); tilt the tool in two directions and turn it about \
         its axis (see `peghole calibrate --plan N`)"
    )]
    DegeneratePoses {
        /// Condition number of the equilibrated regressor (∞ when singular).
        condition_number: f64,
        /// Largest angle between a sample's gravity direction (flange frame) and their mean, deg.
        gravity_spread_deg: f64,
        /// The condition-number limit in force.
        limit: f64,
        /// The minimum spread in force, deg.
        min_spread_deg: f64,
        /// Which model ("paper" or "full").
        model: &'static str,
    },
    /// A calibration parameter is out of its domain (non-finite, G ≤ 0, not a rotation).
    #[error("invalid calibration: {field} = {value} ({reason})")]
    InvalidCalibration {
        /// The field, as named in the JSON form.
        field: &'static str,
        /// The offending value (for a matrix: its largest deviation).
        value: f64,
        /// What is required of it.
        reason: &'static str,
    },
    /// A pose plan needs more orientations than were asked for.
    #[error("a pose plan needs at least {minimum} orientations, {requested} requested")]
    TooFewPoses {
        /// Orientations requested.
        requested: usize,
        /// The minimum.
        minimum: usize,
    },
}
