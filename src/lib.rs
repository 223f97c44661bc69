//! The internals of the `peghole` binary that its tests share: scenario files, the simulated
//! plant and the simulated calibration. Embedders depend on the crates instead —
//! `peghole-task` for the task, `peghole-robot` for a UR arm, `peghole-emulator` for the wire
//! emulator, `sim` for the simulator (see `docs/ARCHITECTURE.md`).

pub mod calib_sim;
pub mod scenario;
pub mod sim_plant;
