//! The rapier simulator of `crates/sim` behind [`ArmPhysics`] (feature `sim`, on by default).

use peghole_spatial::Twist;

use crate::physics::{ArmPhysics, ArmState, MotionCommand};

/// The rapier simulator of `crates/sim` as the emulator's physics. `speedl` dynamics are the
/// simulator's own (its controller-lag model), so the command's acceleration is not used.
pub struct SimArm {
    sim: sim::Sim,
    state: ArmState,
}

impl std::fmt::Debug for SimArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimArm")
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

impl SimArm {
    /// A simulated cell from a scenario's `[sim]` table and the noise seed.
    pub fn new(config: &sim::SimConfig, seed: u64) -> Result<Self, sim::SimError> {
        let mut sim = sim::Sim::new(config, seed)?;
        // One zero-twist step gives a complete first observation (sensor reading included).
        let obs = sim.step(&Twist::zero());
        Ok(Self {
            sim,
            state: from_observation(&obs),
        })
    }
}

fn from_observation(obs: &sim::SimObservation) -> ArmState {
    ArmState {
        time_s: obs.time_s,
        base_from_flange: obs.base_from_flange,
        twist_flange_in_base: obs.twist_flange_in_base.to_array(),
        wrench_raw_in_sensor: obs.wrench_raw_in_sensor.to_array(),
    }
}

impl ArmPhysics for SimArm {
    fn dt_s(&self) -> f64 {
        self.sim.dt_s()
    }

    fn state(&self) -> ArmState {
        self.state
    }

    fn step(&mut self, command: &MotionCommand) -> ArmState {
        let obs = self.sim.step(&Twist::from_array(command.twist_in_base));
        self.state = from_observation(&obs);
        self.state
    }
}
