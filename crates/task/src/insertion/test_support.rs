//! Test doubles for the state machine's unit tests: a scripted contact controller and two
//! kinematic plants with no physics (one with a scripted wrench, one with a surface, a hole and
//! a bore wall).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use peghole_admittance::{ControlInput, ControlOutput, Gains, Setpoint};
use peghole_spatial::{Twist, Wrench};

use super::{ContactController, Phase, Task, TaskGeometry, TaskOutput};
use crate::plant::Observation;

pub(crate) const PERIOD_S: f64 = 0.001;

/// A controller that pushes along a fixed base-frame velocity and records resets.
#[derive(Debug, Default)]
pub(crate) struct ScriptedController {
    pub(crate) push_in_base: Vector3<f64>,
    pub(crate) resets: u32,
    pub(crate) steps: u32,
    pub(crate) fail_after_steps: Option<u32>,
    pub(crate) setpoint: Option<Setpoint>,
    pub(crate) setpoint_history: Vec<f64>,
    pub(crate) gains: Option<Gains>,
    pub(crate) gains_history: Vec<Gains>,
    /// `steps` when the gains were first set.
    pub(crate) gains_set_at_step: Option<u32>,
}

impl ContactController for ScriptedController {
    fn reset(&mut self) {
        self.resets += 1;
    }
    fn setpoint(&self) -> Setpoint {
        self.setpoint.unwrap_or_default()
    }
    fn set_setpoint(&mut self, setpoint: Setpoint) {
        self.setpoint = Some(setpoint);
        self.setpoint_history
            .push(setpoint.wrench_desired().force.z);
    }
    fn gains(&self) -> Gains {
        self.gains.unwrap_or_default()
    }
    fn set_gains(&mut self, gains: Gains) {
        self.gains = Some(gains);
        self.gains_history.push(gains);
        self.gains_set_at_step.get_or_insert(self.steps);
    }
    fn period_s(&self) -> f64 {
        PERIOD_S
    }
    fn force_filter_s(&self) -> f64 {
        0.01
    }
    fn step(&mut self, input: &ControlInput) -> ControlOutput {
        self.steps += 1;
        let fault = self
            .fail_after_steps
            .is_some_and(|n| self.steps > n)
            .then_some(peghole_admittance::Fault::ForceLimit {
                force_n: 120.0,
                limit_n: 100.0,
            });
        ControlOutput {
            twist_cmd_in_base: Twist::new(self.push_in_base, Vector3::zeros()),
            wrench_ext_at_control: input.wrench_ext_in_sensor,
            limited: false,
            fault,
        }
    }
}

/// A hole 0.1 m above the base, z pointing down (into the hole), as a real bore on a table.
pub(crate) fn geometry() -> TaskGeometry {
    TaskGeometry {
        base_from_hole: Isometry3::from_parts(
            Translation3::new(0.4, 0.1, 0.1),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        ),
        flange_from_tip: Isometry3::translation(0.0, 0.0, 0.15),
        flange_from_sensor: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.01),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        ),
    }
}

/// The flange pose that puts the tip `depth_m` into the hole, aligned with the bore.
pub(crate) fn flange_at_depth(g: &TaskGeometry, depth_m: f64) -> Isometry3<f64> {
    g.base_from_hole * Isometry3::translation(0.0, 0.0, depth_m) * g.flange_from_tip.inverse()
}

/// A kinematic fake plant: the flange follows the commanded twist exactly; the wrench is a
/// script of (time, depth). No physics.
pub(crate) struct FakePlant<F> {
    pub(crate) time_s: f64,
    pub(crate) base_from_flange: Isometry3<f64>,
    pub(crate) wrench_ext_in_sensor: F,
}

/// A flat surface at the hole entry pushing back with `force_n` once the tip is at or below it
/// (no torque, no lateral force), the flange starting with the tip at `start_depth_m`.
pub(crate) fn surface_at_entry(
    g: TaskGeometry,
    start_depth_m: f64,
    force_n: f64,
) -> FakePlant<impl FnMut(f64, f64) -> Wrench> {
    FakePlant {
        time_s: 0.0,
        base_from_flange: flange_at_depth(&g, start_depth_m),
        wrench_ext_in_sensor: move |_, depth: f64| {
            if depth >= 0.0 {
                push_back_at_tip_in_sensor(&g, force_n)
            } else {
                Wrench::zero()
            }
        },
    }
}

impl<F: FnMut(f64, f64) -> Wrench> FakePlant<F> {
    pub(crate) fn observe(&mut self, task: &Task<ScriptedController>) -> (Observation, Wrench) {
        let depth = task.depth_m(&self.base_from_flange);
        let w = (self.wrench_ext_in_sensor)(self.time_s, depth);
        let obs = Observation {
            time_s: self.time_s,
            base_from_flange: self.base_from_flange,
            wrench_raw_in_sensor: w,
            wrench_age_s: 0.0,
        };
        (obs, w)
    }
    pub(crate) fn command(&mut self, twist: &Twist) {
        self.base_from_flange
            .append_translation_mut(&Translation3::from(twist.linear * PERIOD_S));
        self.time_s += PERIOD_S;
    }
}

/// Runs until the task ends or `max_steps`; returns every output.
pub(crate) fn run<F: FnMut(f64, f64) -> Wrench>(
    task: &mut Task<ScriptedController>,
    plant: &mut FakePlant<F>,
    max_steps: usize,
) -> Vec<TaskOutput> {
    let mut outputs = Vec::new();
    for _ in 0..max_steps {
        let (obs, w) = plant.observe(task);
        let out = task.step(&obs, &w);
        plant.command(&out.twist_cmd_in_base);
        let end = out.phase.is_terminal();
        outputs.push(out);
        if end {
            break;
        }
    }
    outputs
}

/// The external wrench on the tool, in {S}, of a pure push `f` N back up the hole axis at
/// the tip (the hole pushing the peg out), for the test geometry.
pub(crate) fn push_back_at_tip_in_sensor(g: &TaskGeometry, f: f64) -> Wrench {
    let ext_at_tip_in_tool = Wrench::from_array([0.0, 0.0, -f, 0.0, 0.0, 0.0]);
    let sensor_from_tip = g.flange_from_sensor.inverse() * g.flange_from_tip;
    ext_at_tip_in_tool.transformed(&sensor_from_tip)
}

pub(crate) fn controller_pushing(speed: f64) -> ScriptedController {
    ScriptedController {
        push_in_base: geometry().base_from_hole.rotation * Vector3::z() * speed,
        ..Default::default()
    }
}

/// A kinematic cell with a real surface: the flange follows the command, but the tip
/// cannot go below the entry plane (hole z = 0) except within `hole_radius_m` of the hole
/// axis at `hole_xy_m`; on the surface the plant reports `surface_force_n` pushing back.
/// Inside the bore, a wall `wall_gap_m` from the axis pushes back with 5 N per 0.1 mm.
pub(crate) struct SurfacePlant {
    pub(crate) time_s: f64,
    pub(crate) base_from_flange: Isometry3<f64>,
    pub(crate) geometry: TaskGeometry,
    pub(crate) surface_z_m: f64,
    pub(crate) hole_xy_m: [f64; 2],
    pub(crate) hole_radius_m: f64,
    pub(crate) surface_force_n: f64,
    pub(crate) wall_gap_m: Option<f64>,
    pub(crate) in_bore: bool,
    /// A peg face partly over the hole: within this distance of the hole axis the surface's
    /// push acts `rim_lever_m` off the tip, on the side away from the hole (`None`: at the
    /// tip, as a face fully on the surface).
    pub(crate) rim_within_m: Option<f64>,
    pub(crate) rim_lever_m: f64,
}

impl SurfacePlant {
    pub(crate) fn new(g: TaskGeometry, start_depth_m: f64) -> Self {
        Self {
            time_s: 0.0,
            base_from_flange: flange_at_depth(&g, start_depth_m),
            geometry: g,
            surface_z_m: 0.0,
            hole_xy_m: [0.0, 0.0],
            hole_radius_m: 6e-5,
            surface_force_n: 10.0,
            wall_gap_m: None,
            in_bore: false,
            rim_within_m: None,
            rim_lever_m: 0.008,
        }
    }

    pub(crate) fn tip_in_hole(&self) -> Vector3<f64> {
        (self.geometry.base_from_hole.inverse()
            * self.base_from_flange
            * self.geometry.flange_from_tip)
            .translation
            .vector
    }

    pub(crate) fn off_axis(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(p.x - self.hole_xy_m[0], p.y - self.hole_xy_m[1], 0.0)
    }

    pub(crate) fn observe(&self) -> (Observation, Wrench) {
        let p = self.tip_in_hole();
        let g = &self.geometry;
        let sensor_from_tip = g.flange_from_sensor.inverse() * g.flange_from_tip;
        let off = self.off_axis(&p);
        let mut ext_at_tip_in_hole = Vector3::zeros();
        let mut ext_torque_at_tip_in_hole = Vector3::zeros();
        if p.z >= self.surface_z_m - 1e-12 && off.norm() > self.hole_radius_m {
            ext_at_tip_in_hole.z -= self.surface_force_n;
            if self.rim_within_m.is_some_and(|r| off.norm() < r) {
                // Support at −lever·u (u: tip toward the hole), the push (0, 0, −F):
                // torque about the tip (−lever·u) × (0, 0, −F).
                let u = -off / off.norm();
                let at = -u * self.rim_lever_m;
                ext_torque_at_tip_in_hole =
                    at.cross(&Vector3::new(0.0, 0.0, -self.surface_force_n));
            }
        }
        if let Some(gap) = self.wall_gap_m
            && p.z > self.surface_z_m
            && off.norm() > gap
        {
            ext_at_tip_in_hole -= off.normalize() * (off.norm() - gap) * 5e4;
        }
        // The tool frame is aligned with the hole frame in these tests.
        let w = Wrench::new(ext_at_tip_in_hole, ext_torque_at_tip_in_hole)
            .transformed(&sensor_from_tip);
        let obs = Observation {
            time_s: self.time_s,
            base_from_flange: self.base_from_flange,
            wrench_raw_in_sensor: w,
            wrench_age_s: 0.0,
        };
        (obs, w)
    }

    pub(crate) fn command(&mut self, twist: &Twist) {
        self.base_from_flange
            .append_translation_mut(&Translation3::from(twist.linear * PERIOD_S));
        self.time_s += PERIOD_S;
        let p = self.tip_in_hole();
        let off = self.off_axis(&p);
        if p.z > self.surface_z_m && off.norm() > self.hole_radius_m {
            let hole_rotation = self.geometry.base_from_hole.rotation;
            let back = if self.in_bore {
                // The bore wall holds a tip that is already in: back onto the wall.
                off * (1.0 - self.hole_radius_m / off.norm())
            } else {
                // The surface holds the tip: back up along the hole axis.
                Vector3::z() * (p.z - self.surface_z_m)
            };
            self.base_from_flange
                .append_translation_mut(&Translation3::from(-(hole_rotation * back)));
        }
        let p = self.tip_in_hole();
        self.in_bore = p.z > self.surface_z_m + 1e-6;
    }

    pub(crate) fn run(
        &mut self,
        task: &mut Task<ScriptedController>,
        max_steps: usize,
    ) -> Vec<TaskOutput> {
        let mut outputs = Vec::new();
        for _ in 0..max_steps {
            let (obs, w) = self.observe();
            let out = task.step(&obs, &w);
            self.command(&out.twist_cmd_in_base);
            let end = out.phase.is_terminal();
            outputs.push(out);
            if end {
                break;
            }
        }
        outputs
    }
}

pub(crate) fn phases(outputs: &[TaskOutput]) -> Vec<Phase> {
    let mut seen: Vec<Phase> = Vec::new();
    for o in outputs {
        if seen.last() != Some(&o.phase) {
            seen.push(o.phase);
        }
    }
    seen
}
