//! Same scenario and seed → bit-identical run (rapier `issue_868_same_machine_determinism`).

use nalgebra::Vector3;
use peghole_sim::{Sim, SimConfig};
use peghole_spatial::Twist;

/// Bits of everything a run reports over the default insertion's first 400 ms: descent onto
/// the chamfer with a small rotation command, sensor noise on.
fn run(seed: u64) -> Vec<u64> {
    let mut sim = Sim::new(&SimConfig::default(), seed).unwrap();
    let cmd = Twist::new(Vector3::new(0.0, 0.0, -0.02), Vector3::new(0.0, 0.01, 0.0));
    let mut bits = Vec::new();
    for _ in 0..400 {
        let o = sim.step(&cmd);
        let d = sim.diagnostics();
        bits.extend(
            o.base_from_flange
                .translation
                .vector
                .iter()
                .map(|v| v.to_bits()),
        );
        bits.extend(
            o.wrench_raw_in_sensor
                .to_array()
                .iter()
                .map(|v| v.to_bits()),
        );
        bits.extend(
            d.base_from_tip
                .translation
                .vector
                .iter()
                .map(|v| v.to_bits()),
        );
        bits.extend(d.base_from_tip.rotation.coords.iter().map(|v| v.to_bits()));
        bits.extend(
            d.contact_wrench_on_tool_at_tip_in_base
                .to_array()
                .iter()
                .map(|v| v.to_bits()),
        );
    }
    bits
}

#[test]
fn same_seed_gives_bit_identical_runs() {
    let a = run(7);
    let b = run(7);
    assert_eq!(a.len(), b.len());
    let first_difference = a.iter().zip(&b).position(|(x, y)| x != y);
    assert_eq!(first_difference, None);
}

#[test]
fn another_seed_changes_only_the_noise() {
    let mut a = Sim::new(&SimConfig::default(), 1).unwrap();
    let mut b = Sim::new(&SimConfig::default(), 2).unwrap();
    let oa = a.step(&Twist::zero());
    let ob = b.step(&Twist::zero());
    assert_eq!(oa.base_from_flange, ob.base_from_flange);
    assert_ne!(oa.wrench_raw_in_sensor, ob.wrench_raw_in_sensor);
}
