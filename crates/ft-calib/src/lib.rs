//! Wrist F/T sensor calibration (work in progress).
mod wrench;
pub use wrench::Wrench;
