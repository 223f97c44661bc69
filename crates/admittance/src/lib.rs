//! Velocity admittance control (work in progress).
mod twist;
pub use twist::Twist;
