//! What can go wrong building or driving the simulator.

/// An invalid scenario, or a request the plant cannot carry out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scenario value is out of range.
    #[error("scenario key `{field}` = {value}: must be {rule}")]
    InvalidValue {
        /// The scenario key, `section.key`.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What the value must be.
        rule: &'static str,
    },
    /// A count (substeps, iterations) is zero.
    #[error("scenario key `{field}` = {value}: must be at least 1")]
    InvalidCount {
        /// The scenario key, `section.key`.
        field: &'static str,
        /// The value given.
        value: u32,
    },
    /// A count (staves, substeps, iterations) above its documented maximum: the simulator
    /// would allocate or loop in proportion to it.
    #[error("scenario key `{field}` = {value}: must be at most {maximum}")]
    CountTooLarge {
        /// The scenario key, `section.key`.
        field: &'static str,
        /// The value given.
        value: u32,
        /// The largest accepted value.
        maximum: u32,
    },
    /// The peg is not smaller than the hole (zero or negative clearance).
    #[error(
        "peg diameter {peg_diameter_m} m does not fit hole diameter {hole_diameter_m} m: \
         the clearance geometry.hole_diameter_m − geometry.peg_diameter_m must be > 0"
    )]
    PegDoesNotFit {
        /// `geometry.peg_diameter_m`.
        peg_diameter_m: f64,
        /// `geometry.hole_diameter_m`.
        hole_diameter_m: f64,
    },
    /// Too few staves to approximate a round bore.
    #[error("geometry.bore_staves = {bore_staves}: at least {minimum} are needed")]
    TooFewStaves {
        /// The value given.
        bore_staves: u32,
        /// The smallest accepted value.
        minimum: u32,
    },
    /// A pose handed to the plant is not finite.
    #[error("flange pose is not finite: {what}")]
    NonFinitePose {
        /// Which part (translation, rotation) is not finite.
        what: &'static str,
    },
    /// A teleport would put the peg inside the hole block.
    #[error(
        "flange pose puts the peg inside the hole block (penetration {penetration_m} m); \
         move it clear first"
    )]
    PoseInCollision {
        /// How deep the peg would be inside the block, m.
        penetration_m: f64,
    },
}
