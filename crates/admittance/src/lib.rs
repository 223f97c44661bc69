//! Velocity admittance control for force-guided insertion, and its stability analysis.
//!
//! **The law** (paper eq. (22), sign fixed once in `docs/ARCHITECTURE.md`, see docs/method.md): per axis of
//! a control frame whose origin is the compliance point (by default the peg tip),
//!
//! ```text
//! M_d (V̇ − V̇_d) + B_d (V − V_d) + K x = F_d − W_c,      W_c = −W_ext,
//! ```
//!
//! where `W_ext` is the compensated external wrench on the tool (ft-calib's output) moved to the
//! control point, `V` the twist of the control point and `x = ∫(V − V_d)dt`. In free space the
//! tool drifts at `F_d/B_d` along +z (62.5 mm/s with the paper's gains); in contact it settles
//! where it pushes on the environment with `F_d`. The law is discretised exactly (zero-order
//! hold), so it is stable at any control period, and the control-point twist is mapped to the
//! flange-origin twist in the base frame that UR `speedl` takes. Speed and acceleration limits,
//! a force/torque abort and a NaN guard sit around it; a fault latches until `reset`.
//!
//! **The analysis** ([`stability`]): Routh array, right-half-plane roots, largest stable
//! environment stiffness, steady-state error, gain/phase margins with the delay kept exact,
//! and the range of `B` that keeps a 45° phase margin.
//!
//! ```
//! use peghole_admittance::{AdmittanceConfig, AdmittanceController, ControlInput, Twist};
//! use peghole_admittance::stability::{self, LoopParams, Model};
//! use peghole_spatial::Wrench;
//! use nalgebra::Isometry3;
//!
//! // The paper's gains, F_d = 10 N along the tool z axis, control point at the peg tip.
//! let mut controller = AdmittanceController::new(AdmittanceConfig::default(), 0.002)?;
//! let input = ControlInput {
//!     base_from_flange: Isometry3::identity(),
//!     wrench_ext_in_sensor: Wrench::zero(), // free space
//! };
//! let mut out = controller.step(&input);
//! for _ in 0..500 {
//!     out = controller.step(&input);
//! }
//! // Steady free-space drift F_d / B_d = 10 / 160 m/s along +z.
//! assert!((out.twist_cmd_in_base.linear.z - 0.0625).abs() < 1e-9);
//!
//! // Is B = 160 N·s/m stable against a 2e4 N/m spring with a 30 ms robot lag, 8 ms delay and
//! // a 10 ms filter? No: the loop gain K_env/B is too high for those lags.
//! let params = LoopParams::new(1.0, 160.0, 2e4, 0.03, 0.008, 0.01)?;
//! let report = stability::analyze(Model::Spring, &params);
//! assert!(!report.stable && !report.stable_exact_delay);
//! // The B that keep a 45° phase margin start well above the paper's 160.
//! let b_min = report.b_range_pm45[0].b_min.unwrap();
//! assert!(b_min > 160.0 && report.b_range_pm45[0].b_max.is_none());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod controller;
mod discrete;
pub mod stability;

pub use config::{AdmittanceConfig, ConfigError, ControlFrame, Gains, Limits, Setpoint};
pub use controller::{AdmittanceController, ControlInput, ControlOutput, Fault};
pub use peghole_spatial::{Twist, Wrench};
