//! The rapier simulator of `crates/sim` behind [`ArmPhysics`] (feature `sim`, on by default).

use nalgebra::Vector3;
use peghole_spatial::Twist;

use crate::physics::{ArmPhysics, ArmState, MotionCommand};

/// The rapier simulator of `crates/sim` as the emulator's physics. `speedl` dynamics are the
/// simulator's own (its controller-lag model), so the command's acceleration is not used.
pub struct SimArm {
    sim: peghole_sim::Sim,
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
    pub fn new(config: &peghole_sim::SimConfig, seed: u64) -> Result<Self, peghole_sim::SimError> {
        let mut sim = peghole_sim::Sim::new(config, seed)?;
        // One zero-twist step gives a complete first observation (sensor reading included).
        let obs = sim.step(&Twist::zero());
        let state = from_observation(&sim, &obs);
        Ok(Self { sim, state })
    }
}

fn from_observation(sim: &peghole_sim::Sim, obs: &peghole_sim::SimObservation) -> ArmState {
    let raw = obs.wrench_raw_in_sensor.to_array();
    ArmState {
        time_s: obs.time_s,
        base_from_flange: obs.base_from_flange,
        twist_flange_in_base: obs.twist_flange_in_base.to_array(),
        wrench_raw_in_sensor: raw,
        wrench_tcp_in_base: payload_compensated(sim, obs, &raw),
    }
}

/// `actual_TCP_force` as a UR controller computes it with the payload set right: the raw
/// reading less the sensor bias and the tool's weight at its centroid (the simulator's truth,
/// what `ft-calib` identifies), rotated into the base, torque moved from the sensor origin to
/// the flange origin.
fn payload_compensated(
    sim: &peghole_sim::Sim,
    obs: &peghole_sim::SimObservation,
    raw: &[f64; 6],
) -> [f64; 6] {
    let truth = sim.truth();
    let base_from_sensor = obs.base_from_flange * sim.flange_from_sensor();
    let to_sensor = base_from_sensor.rotation.inverse();
    let weight_in_sensor = to_sensor * (truth.gravity_in_base * truth.mass_kg);
    let weight_torque_in_sensor = truth.centroid_in_sensor.cross(&weight_in_sensor);
    let bias = truth.bias.to_array();
    let f_in_sensor = Vector3::new(raw[0], raw[1], raw[2])
        - Vector3::new(bias[0], bias[1], bias[2])
        - weight_in_sensor;
    let t_in_sensor = Vector3::new(raw[3], raw[4], raw[5])
        - Vector3::new(bias[3], bias[4], bias[5])
        - weight_torque_in_sensor;
    let f = base_from_sensor.rotation * f_in_sensor;
    let sensor_origin_from_flange =
        base_from_sensor.translation.vector - obs.base_from_flange.translation.vector;
    // Torque about the flange origin = torque about the sensor origin + r × F.
    let t = base_from_sensor.rotation * t_in_sensor + sensor_origin_from_flange.cross(&f);
    [f.x, f.y, f.z, t.x, t.y, t.z]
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
        self.state = from_observation(&self.sim, &obs);
        self.state
    }
}
