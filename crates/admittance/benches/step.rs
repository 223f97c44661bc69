//! One control cycle of the 6-DoF admittance controller: the whole `step` (guards, filter,
//! frame change to the peg tip, six exact-ZOH axis updates, twist mapping, limits).

// criterion's `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_admittance::{AdmittanceConfig, AdmittanceController, ControlFrame, ControlInput};
use peghole_spatial::Wrench;

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("admittance/step");
    for (name, frame) in [
        ("6dof", ControlFrame::Tool),
        ("6dof_base_frame", ControlFrame::Base),
    ] {
        let config = AdmittanceConfig {
            control_frame: frame,
            flange_from_sensor: Isometry3::rotation(Vector3::z() * 0.5),
            deadband: [0.2, 0.2, 0.2, 0.01, 0.01, 0.01],
            ..AdmittanceConfig::default()
        };
        let mut controller =
            AdmittanceController::new(config, 0.001).expect("valid default config");
        let input = ControlInput {
            base_from_flange: Isometry3::from_parts(
                Translation3::new(0.4, -0.1, 0.3),
                UnitQuaternion::from_euler_angles(3.0, 0.1, 0.4),
            ),
            // A contact reading: the peg pressing into the hole, slightly off axis.
            wrench_ext_in_sensor: Wrench::from_array([1.5, -0.8, -12.0, 0.05, 0.12, -0.01]),
        };
        group.bench_function(name, |b| {
            b.iter(|| black_box(controller.step(black_box(&input))))
        });
    }
    group.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
