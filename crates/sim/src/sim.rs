//! The plant: a kinematic flange driven through the `speedl` model, a dynamic tool body hung
//! from it by an explicit 6-DoF spring-damper, the peg collider on the tool, the hole block,
//! and the F/T sensor that reads the spring.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use peghole_spatial::Twist;
use peghole_spatial::Wrench;
use rapier3d_f64::math::{Pose, Vector};
use rapier3d_f64::prelude::*;

use crate::bore::{BoreDispatcher, BoreProfile};
use crate::config::{BoreContact, SimConfig};
use crate::contact_solver::{ExactContactSolver, SolverSettings, ToolState};
use crate::error::SimError;
use crate::hole::hole_shapes;
use crate::sensor::SensorModel;
use crate::speedl::Speedl;

/// What the robot and the sensor report after one step: the control loop's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimObservation {
    /// Simulated time of this observation, s.
    pub time_s: f64,
    /// Flange pose in the base (UR `actual_TCP_pose` with a zero TCP offset).
    pub base_from_flange: Isometry3<f64>,
    /// Flange twist in the base: linear velocity of the flange origin (m/s), angular (rad/s)
    /// (UR `actual_TCP_speed`).
    pub twist_flange_in_base: Twist,
    /// Raw F/T reading in {S}: the wrench the tool applies to the sensor, about the {S}
    /// origin, with tool weight, bias, noise and count quantisation (docs/ARCHITECTURE.md).
    pub wrench_raw_in_sensor: Wrench,
}

/// The true sensor and tool parameters: what `ft-calib` should identify.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorTruth {
    /// Sensor bias (F0, M0) in {S}.
    pub bias: Wrench,
    /// Tool-side mass, kg (G = mass·|g|).
    pub mass_kg: f64,
    /// Tool centre of mass in {S}, m (the paper's (x, y, z)), with the wrist undeflected;
    /// the spring's sag under the weight moves it by `m·|g|/k` along gravity (for an
    /// isotropic wrist), which changes no moment about the sensor.
    pub centroid_in_sensor: Vector3<f64>,
    /// Sensor mounting: the transform from flange to sensor coordinates
    /// (`R_SW = Rz(θ)ᵀ` when roll = pitch = 0, paper eq. 9).
    pub sensor_from_flange: Isometry3<f64>,
    /// The mounting angle θ about the flange z axis, rad.
    pub theta_rad: f64,
    /// Gravity in the base frame, m/s².
    pub gravity_in_base: Vector3<f64>,
}

/// Ground truth about the contact state, for tests and logs (no real robot has these).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// Simulated time, s.
    pub time_s: f64,
    /// Depth ℓ of the peg tip centre below the hole entry plane along the hole axis, m
    /// (negative above the entry).
    pub inserted_depth_m: f64,
    /// True pose of the peg tip frame {T} in the base.
    pub base_from_tip: Isometry3<f64>,
    /// Offset of the tip centre from the hole axis, in hole-frame x, y, m.
    pub tip_offset_in_hole_m: Vector2<f64>,
    /// Angle between the peg axis and the hole axis, rad.
    pub tilt_rad: f64,
    /// The wrench the wrist compliance applies to the tool, in the base, torque about the
    /// peg tip. Quasi-statically it and the weight balance the contact wrench.
    pub compliance_wrench_on_tool_at_tip_in_base: Wrench,
    /// The wrench the hole applies to the tool over the last step (contact normal forces and
    /// friction), in the base, torque about the peg tip; from the tool's momentum change.
    pub contact_wrench_on_tool_at_tip_in_base: Wrench,
    /// The tool's weight (its mass at its centre of mass), in the base, torque about the peg
    /// tip. Quasi-statically compliance + weight + contact = 0.
    pub weight_wrench_on_tool_at_tip_in_base: Wrench,
    /// Contact points that carried a force in the last step.
    pub contact_count: usize,
    /// Deepest penetration among this step's contact points, m (≥ 0).
    pub penetration_m: f64,
    /// Deepest penetration since the start (or the last teleport), m.
    pub max_penetration_m: f64,
    /// Wrist compliance deflection of the tool from the flange, in the compliance frame, m.
    pub wrist_deflection_m: Vector3<f64>,
    /// Wrist compliance rotation of the tool from the flange (rotation vector), rad.
    pub wrist_rotation_rad: Vector3<f64>,
    /// `speedl` commands replaced by a stop because they were not finite.
    pub rejected_commands: u64,
}

/// The simulated cell: UR5 flange, wrist compliance, tool with peg, F/T sensor, hole block.
pub struct Sim {
    config: SimConfig,
    world: PhysicsWorld,
    tool: RigidBodyHandle,
    peg: ColliderHandle,
    hole: ColliderHandle,
    /// The exact bore's contact generator (`bore_contact = "exact"`), for the clearance check.
    bore: Option<BoreDispatcher>,
    /// The exact bore's contact solve, which steps the tool in place of rapier's pipeline.
    exact: Option<ExactContactSolver>,
    speedl: Speedl,
    sensor: SensorModel,
    dt_s: f64,
    time_s: f64,
    base_from_flange: Isometry3<f64>,
    twist_flange_in_base: Twist,
    base_from_hole: Isometry3<f64>,
    base_from_taught_hole: Isometry3<f64>,
    flange_from_tip: Isometry3<f64>,
    flange_from_sensor: Isometry3<f64>,
    /// The compliance centre (on the peg axis, L_g above the tip), axes parallel to {W}.
    flange_from_compliance: Isometry3<f64>,
    linear_stiffness: Vector3<f64>,
    angular_stiffness: Vector3<f64>,
    linear_damping: Vector3<f64>,
    angular_damping: Vector3<f64>,
    mass_kg: f64,
    centroid_in_flange: Vector3<f64>,
    inertia_in_body: Matrix3<f64>,
    gravity_in_base: Vector3<f64>,
    /// The compliance wrench on the tool at the current time, in base, torque about the
    /// tool body's centre of mass; applied (explicitly) over the next step.
    spring: Spring,
    contact_wrench_at_com: Wrench,
    max_penetration_m: f64,
    rejected_commands: u64,
}

/// The flange pose after moving at `twist` (base) for `dt` from `base_from_flange`.
fn advance(base_from_flange: &Isometry3<f64>, twist: &Twist, dt: f64) -> Isometry3<f64> {
    let translation = base_from_flange.translation.vector + twist.linear * dt;
    let mut rotation =
        UnitQuaternion::from_scaled_axis(twist.angular * dt) * base_from_flange.rotation;
    rotation.renormalize_fast();
    Isometry3::from_parts(Translation3::from(translation), rotation)
}

/// The wrist compliance's spring-damper, for any flange and tool state.
#[derive(Debug, Clone, Copy)]
struct Wrist {
    flange_from_compliance: Isometry3<f64>,
    /// The tool's weight, in base, N.
    weight_in_base: Vector3<f64>,
    /// The tool's centre of mass in the flange frame (undeflected), m.
    centroid_in_flange: Vector3<f64>,
    linear_stiffness: Vector3<f64>,
    angular_stiffness: Vector3<f64>,
    linear_damping: Vector3<f64>,
    angular_damping: Vector3<f64>,
}

impl Wrist {
    fn of(sim: &Sim) -> Self {
        Self {
            flange_from_compliance: sim.flange_from_compliance,
            weight_in_base: sim.gravity_in_base * sim.mass_kg,
            centroid_in_flange: sim.centroid_in_flange,
            linear_stiffness: sim.linear_stiffness,
            angular_stiffness: sim.angular_stiffness,
            linear_damping: sim.linear_damping,
            angular_damping: sim.angular_damping,
        }
    }

    /// The wrench on the tool (body pose `base_from_tool`, centre of mass `com`, velocities
    /// in base) from the flange at `base_from_flange` moving at `twist`.
    fn spring(
        &self,
        base_from_flange: &Isometry3<f64>,
        twist: &Twist,
        base_from_tool: &Isometry3<f64>,
        com: &Vector3<f64>,
        linvel: &Vector3<f64>,
        angvel: &Vector3<f64>,
    ) -> Spring {
        let flange_centre = base_from_flange * self.flange_from_compliance;
        let tool_centre = base_from_tool * self.flange_from_compliance;
        let r_fc = flange_centre.rotation;

        let deflection =
            r_fc.inverse() * (tool_centre.translation.vector - flange_centre.translation.vector);
        let rotation = (r_fc.inverse() * tool_centre.rotation).scaled_axis();

        let tool_point = tool_centre.translation.vector;
        let v_tool = linvel + angvel.cross(&(tool_point - com));
        let v_flange = twist.linear
            + twist
                .angular
                .cross(&(tool_point - base_from_flange.translation.vector));
        let v_rel = r_fc.inverse() * (v_tool - v_flange);
        let w_rel = r_fc.inverse() * (angvel - twist.angular);

        let f = -self.linear_stiffness.component_mul(&deflection)
            - self.linear_damping.component_mul(&v_rel);
        let tau = -self.angular_stiffness.component_mul(&rotation)
            - self.angular_damping.component_mul(&w_rel);
        // The rotational preload: minus the weight's moment about the compliance centre with
        // the tool undeflected, at the flange's current orientation (as if the rotational rest
        // pose were pre-turned against it). The linear spring carries the weight itself and
        // sags under it along gravity, so the weight acts at the configured centroid and a
        // bore that supports the peg takes the weight off the spring. Without the preload the
        // weight's moment (3.7 N·m for 3 kg at 0.125 m from the tip) would turn the tool
        // 0.18 rad on the 20 N·m/rad wrist and move the centroid across gravity with the
        // arm's orientation, which the calibration's rigid-tool model (Yu et al., eq. 5)
        // cannot represent.
        let arm = base_from_flange.rotation
            * (self.centroid_in_flange - self.flange_from_compliance.translation.vector);
        let preload = -arm.cross(&self.weight_in_base);
        Spring {
            force_in_base: r_fc * f,
            torque_at_centre_in_base: r_fc * tau + preload,
            centre_in_base: tool_point,
            deflection_m: deflection,
            rotation_rad: rotation,
        }
    }
}

/// The spring-damper state at one instant.
#[derive(Debug, Clone, Copy, Default)]
struct Spring {
    /// Force on the tool, in base, N.
    force_in_base: Vector3<f64>,
    /// Torque on the tool about the compliance centre (tool side), in base, N·m.
    torque_at_centre_in_base: Vector3<f64>,
    /// The tool-side compliance centre in base, m.
    centre_in_base: Vector3<f64>,
    deflection_m: Vector3<f64>,
    rotation_rad: Vector3<f64>,
}

fn to_glam(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn from_glam(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

impl Sim {
    /// Build the cell from a validated scenario. `seed` drives the sensor noise only: the
    /// same scenario and seed give a bit-identical run.
    pub fn new(config: &SimConfig, seed: u64) -> Result<Sim, SimError> {
        config.validate()?;
        let g = &config.geometry;
        let s = &config.solver;

        let contact = SpringCoefficients::new(
            config.contact.stiffness_frequency_hz,
            config.contact.damping_ratio,
        );
        let mut world = PhysicsWorld::new();
        // The tool's weight is applied as an external force at its centre of mass in `step`,
        // in both contact paths (the exact bore never steps the world, so rapier's gravity
        // would reach only the stave path): rapier's own gravity stays off.
        world.gravity = Vector::ZERO;
        world.integration_parameters = IntegrationParameters {
            dt: s.dt_s,
            num_solver_iterations: s.substeps as usize,
            num_internal_pgs_iterations: s.pgs_iterations as usize,
            contact_softness: contact,
            static_contact_softness: contact,
            // Recycled manifolds freeze until the pose drifts by 5 cm × length_unit: a
            // tilted peg then stalls on the rim (docs/contact.md §2).
            contact_recycling: false,
            contact_clustering: s.contact_clustering,
            // Simplified friction under-reports the insertion force 4× (docs/contact.md §2).
            friction_model: FrictionModel::Coulomb,
            length_unit: s.length_unit_m,
            normalized_prediction_distance: s.prediction_distance_m / s.length_unit_m,
            max_ccd_substeps: 0,
            ..IntegrationParameters::default()
        };

        let base_from_hole = config.base_from_hole();
        let hole_body =
            world.insert_body(RigidBodyBuilder::fixed().pose(Pose::from(base_from_hole)));
        let (hole_shape, bore) = match g.bore_contact {
            BoreContact::Staves => (SharedShape::compound(hole_shapes(g)), None),
            BoreContact::Exact => {
                // The collider's own shape only bounds the block in the world; its contacts
                // with the peg come from the bore's generator and solve
                // (`contact_solver.rs`), which step the tool instead of rapier's pipeline.
                let profile = BoreProfile::new(g);
                let (half_width, bottom) = profile.extent();
                let shape = SharedShape::compound(vec![(
                    Pose::from_translation(Vector::Z * (0.5 * bottom)),
                    SharedShape::cuboid(half_width, half_width, 0.5 * bottom),
                )]);
                (shape, Some(BoreDispatcher::new(profile)))
            }
        };
        let hole = world.insert_collider(
            ColliderBuilder::new(hole_shape)
                .friction(config.contact.friction)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .density(0.0),
            Some(hole_body),
        );

        let t = &config.tool;
        let flange_from_tip = config.flange_from_tip();
        let flange_from_compliance =
            Isometry3::translation(0.0, 0.0, t.tip_offset_m - config.wrist.centre_above_tip_m);
        let flange_from_sensor = config.flange_from_sensor();

        let base_from_flange = initial_flange_pose(config, &flange_from_tip);
        let centroid_in_flange = Vector3::from(t.centroid_in_flange_m);
        let principal = Vector3::from(t.principal_inertia_kg_m2);
        let tool = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(Pose::from(base_from_flange))
                .additional_mass_properties(MassProperties::new(
                    to_glam(&centroid_in_flange),
                    t.mass_kg,
                    to_glam(&principal),
                ))
                .gravity_scale(0.0)
                // A peg creeping at mm/s is below rapier's sleep threshold (docs/contact.md §8).
                .can_sleep(false),
        );
        // Rapier cylinders are Y-up: turn the axis onto the tool z.
        let flange_from_peg_centre = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, t.tip_offset_m - 0.5 * g.peg_length_m),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        let peg = world.insert_collider(
            ColliderBuilder::cylinder(0.5 * g.peg_length_m, 0.5 * g.peg_diameter_m)
                .position(Pose::from(flange_from_peg_centre))
                .friction(config.contact.friction)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .density(0.0),
            Some(tool),
        );

        // Rapier merges the tool's mass properties into the body on its first step; the exact
        // bore never steps the world, so merge them now (the centre of mass, and through it
        // `velocity_at_point`, the spring's damping and the contact wrench, depend on it).
        {
            let colliders = &world.colliders;
            world.bodies[tool].recompute_mass_properties_from_colliders(colliders);
        }
        let exact = bore.as_ref().map(|bore| {
            let peg_shape = world.colliders[peg]
                .shape()
                .as_cylinder()
                .copied()
                .expect("invariant: the peg collider is a cylinder");
            ExactContactSolver::new(
                bore.clone(),
                peg_shape,
                Pose::from(flange_from_peg_centre),
                Pose::from(base_from_hole),
                SolverSettings {
                    dt_s: s.dt_s,
                    substeps: s.substeps,
                    softness: contact,
                    max_corrective_velocity_m_per_s: world
                        .integration_parameters
                        .max_corrective_velocity(),
                    prediction_m: s.prediction_distance_m,
                    // Both colliders carry the same coefficient (combine rule Min).
                    friction: config.contact.friction,
                    mass_kg: t.mass_kg,
                    principal_inertia: to_glam(&principal),
                },
            )
        });
        let w = &config.wrist;
        let mut sim = Sim {
            config: config.clone(),
            world,
            tool,
            peg,
            hole,
            bore,
            exact,
            speedl: Speedl::new(&config.robot, s.dt_s),
            sensor: SensorModel::new(&config.sensor, seed),
            dt_s: s.dt_s,
            time_s: 0.0,
            base_from_flange,
            twist_flange_in_base: Twist::zero(),
            base_from_hole,
            base_from_taught_hole: config.hole_in_base,
            flange_from_tip,
            flange_from_sensor,
            flange_from_compliance,
            linear_stiffness: Vector3::from(w.linear_stiffness_n_per_m),
            angular_stiffness: Vector3::from(w.angular_stiffness_n_m_per_rad),
            linear_damping: Vector3::from(w.linear_damping_n_s_per_m),
            angular_damping: Vector3::from(w.angular_damping_n_m_s_per_rad),
            mass_kg: t.mass_kg,
            centroid_in_flange,
            inertia_in_body: Matrix3::from_diagonal(&principal),
            gravity_in_base: Vector3::from(config.robot.gravity_in_base_m_per_s2),
            spring: Spring::default(),
            contact_wrench_at_com: Wrench::zero(),
            max_penetration_m: 0.0,
            rejected_commands: 0,
        };
        sim.check_clear_of_block(&base_from_flange)?;
        sim.place_tool_at_rest(&base_from_flange);
        sim.spring = sim.compute_spring();
        Ok(sim)
    }

    /// The scenario this cell was built from.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Physics step = control period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Advance one step with the `speedl` command (flange linear m/s + angular rad/s, in
    /// base) and return the observation at the new time. A non-finite command is replaced by
    /// a stop (a real controller would reject it) and counted in
    /// [`Diagnostics::rejected_commands`].
    pub fn step(&mut self, twist_cmd_in_base: &peghole_spatial::Twist) -> SimObservation {
        let cmd = if twist_cmd_in_base.is_finite() {
            *twist_cmd_in_base
        } else {
            self.rejected_commands += 1;
            Twist::zero()
        };
        let twist = self.speedl.step(&cmd);

        let dt = self.dt_s;
        let (linvel_before, angmom_before) = self.tool_momentum();
        // The wrist spring's impulse on the tool over the step: force, torque about the centre
        // of mass.
        let mut impulse_force = Vector3::zeros();
        let mut impulse_torque = Vector3::zeros();
        let base_from_flange0 = self.base_from_flange;
        let wrist = Wrist::of(self);
        // The weight acts at the centre of mass: a force, no torque about it.
        let weight = wrist.weight_in_base;
        if let Some(solver) = &mut self.exact {
            // The spring is evaluated at every substep, with the flange where the commanded
            // twist has it then: a symplectic step of the wrist at h = dt/substeps. Held over
            // the whole control step instead (explicit at dt), a stiff wrist on the tool's
            // small effective mass at the tip (ω·dt > 1 at 2·10⁵ N/m) gains energy each step.
            let h = dt / f64::from(solver.substeps());
            let body = &mut self.world.bodies[self.tool];
            let mut state = ToolState {
                pose: *body.position(),
                local_com: to_glam(&self.centroid_in_flange),
                linvel: body.linvel(),
                angvel: body.angvel(),
            };
            solver.step(&mut state, |at, k| {
                let flange = advance(&base_from_flange0, &twist, h * f64::from(k));
                let com = from_glam(at.pose * at.local_com);
                let spring = wrist.spring(
                    &flange,
                    &twist,
                    &Isometry3::from(at.pose),
                    &com,
                    &from_glam(at.linvel),
                    &from_glam(at.angvel),
                );
                let torque_at_com = spring.torque_at_centre_in_base
                    + (spring.centre_in_base - com).cross(&spring.force_in_base);
                impulse_force += (spring.force_in_base + weight) * h;
                impulse_torque += torque_at_com * h;
                (
                    to_glam(&(spring.force_in_base + weight)),
                    to_glam(&torque_at_com),
                )
            });
            body.set_position(state.pose, false);
            body.set_linvel(state.linvel, false);
            body.set_angvel(state.angvel, false);
        } else {
            // Rapier's pipeline substeps internally: the spring's wrench at the start of the
            // step is held over it.
            let spring = self.spring;
            let body = &mut self.world.bodies[self.tool];
            let com = from_glam(body.center_of_mass());
            let torque_at_com = spring.torque_at_centre_in_base
                + (spring.centre_in_base - com).cross(&spring.force_in_base);
            impulse_force = (spring.force_in_base + weight) * dt;
            impulse_torque = torque_at_com * dt;
            body.reset_forces(false);
            body.reset_torques(false);
            body.add_force(to_glam(&(spring.force_in_base + weight)), false);
            body.add_torque(to_glam(&torque_at_com), false);
            self.world.step();
        }

        // The flange follows the commanded twist exactly (kinematic arm).
        self.base_from_flange = advance(&base_from_flange0, &twist, dt);
        self.twist_flange_in_base = twist;
        self.time_s += dt;

        // Contact wrench = momentum change minus the spring's and the weight's impulses.
        let (linvel_after, angmom_after) = self.tool_momentum();
        let force = (linvel_after - linvel_before) * self.mass_kg / dt - impulse_force / dt;
        let torque = (angmom_after - angmom_before) / dt - impulse_torque / dt;
        self.contact_wrench_at_com = Wrench::new(force, torque);

        self.spring = self.compute_spring();
        let (_, deepest) = self.contact_points();
        self.max_penetration_m = self.max_penetration_m.max(deepest);
        self.observe()
    }

    fn observe(&mut self) -> SimObservation {
        let true_wrench = self.sensor_wrench();
        SimObservation {
            time_s: self.time_s,
            base_from_flange: self.base_from_flange,
            twist_flange_in_base: self.twist_flange_in_base,
            wrench_raw_in_sensor: self.sensor.read(&true_wrench),
        }
    }

    /// The noise-free wrench the tool applies to the sensor, in {S}, about its origin: minus
    /// the compliance wrench on the tool. The sensor sits on the flange side of the wrist
    /// compliance, so it reads the tool's weight, inertia and contact load through the
    /// spring: in free air at rest the spring carries the weight (the tool sags `K⁻¹·m·g`,
    /// along gravity for an isotropic wrist, which moves no moment: mass and centroid read as
    /// configured); a bore that supports the peg takes that load off the spring, and off the
    /// sensor with it.
    fn sensor_wrench(&self) -> Wrench {
        let base_from_sensor = self.base_from_flange * self.flange_from_sensor;
        let sensor_origin = base_from_sensor.translation.vector;
        let force = -self.spring.force_in_base;
        let torque = -self.spring.torque_at_centre_in_base
            + (self.spring.centre_in_base - sensor_origin).cross(&(-self.spring.force_in_base));
        let to_sensor = base_from_sensor.rotation.inverse();
        Wrench::new(to_sensor * force, to_sensor * torque)
    }

    /// Put the tool at rest where the wrist spring holds its weight with the flange at
    /// `base_from_flange`: translated by the weight's sag ([`SimConfig::static_sag_in_base`]), not
    /// turned (the rotational preload in [`Wrist::spring`] holds the weight's moment).
    /// Without this, every teleport would start the tool bouncing on the spring.
    fn place_tool_at_rest(&mut self, base_from_flange: &Isometry3<f64>) {
        let base_from_tool = self.base_from_resting_tool(base_from_flange);
        let body = &mut self.world.bodies[self.tool];
        body.set_position(Pose::from(base_from_tool), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
    }

    /// The tool body's pose at rest on the wrist spring with the flange at `base_from_flange`.
    fn base_from_resting_tool(&self, base_from_flange: &Isometry3<f64>) -> Isometry3<f64> {
        let sag = self.config.static_sag_in_base(&base_from_flange.rotation);
        Translation3::from(sag) * base_from_flange
    }

    /// Linear velocity of the centre of mass and angular momentum, in base.
    fn tool_momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        let body = &self.world.bodies[self.tool];
        let r = body_rotation(body);
        let inertia_in_base = r * self.inertia_in_body * r.transpose();
        (
            from_glam(body.linvel()),
            inertia_in_base * from_glam(body.angvel()),
        )
    }

    fn base_from_tool_body(&self) -> Isometry3<f64> {
        Isometry3::from(*self.world.bodies[self.tool].position())
    }

    fn compute_spring(&self) -> Spring {
        let body = &self.world.bodies[self.tool];
        Wrist::of(self).spring(
            &self.base_from_flange,
            &self.twist_flange_in_base,
            &self.base_from_tool_body(),
            &from_glam(body.center_of_mass()),
            &from_glam(body.linvel()),
            &from_glam(body.angvel()),
        )
    }

    /// (solver contact points that carried force in the last step, deepest penetration
    /// among them).
    fn contact_points(&self) -> (usize, f64) {
        if let Some(solver) = &self.exact {
            let summary = solver.summary();
            return (summary.count, summary.deepest_m);
        }
        let Some(pair) = self.world.narrow_phase.contact_pair(self.peg, self.hole) else {
            return (0, 0.0);
        };
        let mut count = 0;
        let mut deepest: f64 = 0.0;
        // With clustering the impulses live on the clusters the solver saw.
        for m in pair.solver_manifolds() {
            for p in &m.points {
                if p.data.impulse > 0.0 {
                    count += 1;
                    deepest = deepest.max(-p.dist);
                }
            }
        }
        (count, deepest)
    }

    /// The true sensor and tool parameters.
    pub fn truth(&self) -> SensorTruth {
        let sensor_from_flange = self.flange_from_sensor.inverse();
        let (theta, ..) = {
            // Yaw of R_WS about the flange z axis.
            let r = self.flange_from_sensor.rotation.to_rotation_matrix();
            (r[(1, 0)].atan2(r[(0, 0)]), ())
        };
        SensorTruth {
            bias: self.sensor.bias(),
            mass_kg: self.mass_kg,
            centroid_in_sensor: (sensor_from_flange * Point3::from(self.centroid_in_flange)).coords,
            sensor_from_flange,
            theta_rad: theta,
            gravity_in_base: self.gravity_in_base,
        }
    }

    /// The sensor frame in the flange frame.
    pub fn flange_from_sensor(&self) -> Isometry3<f64> {
        self.flange_from_sensor
    }

    /// The nominal peg tip frame {T} in the flange frame (undeflected compliance): the
    /// controller's default compliance point.
    pub fn flange_from_tip(&self) -> Isometry3<f64> {
        self.flange_from_tip
    }

    /// The true hole entry frame in the base: origin at the entry centre, z into the hole
    /// (the taught pose moved by the teaching error).
    pub fn base_from_hole(&self) -> Isometry3<f64> {
        self.base_from_hole
    }

    /// The hole entry frame as taught ([`SimConfig::hole_in_base`]): where the program
    /// believes the hole is.
    pub fn base_from_taught_hole(&self) -> Isometry3<f64> {
        self.base_from_taught_hole
    }

    /// The current flange pose in the base.
    pub fn base_from_flange(&self) -> Isometry3<f64> {
        self.base_from_flange
    }

    /// Ground truth about the contact state at the current time.
    pub fn diagnostics(&self) -> Diagnostics {
        let base_from_tip = self.base_from_tool_body() * self.flange_from_tip;
        let tip_in_hole = self.base_from_hole.inverse() * base_from_tip;
        let tip = base_from_tip.translation.vector;
        let axis_in_hole = tip_in_hole.rotation * Vector3::z();
        let tilt = axis_in_hole.z.clamp(-1.0, 1.0).acos();
        let spring = &self.spring;
        let compliance_at_tip = Wrench::new(
            spring.force_in_base,
            spring.torque_at_centre_in_base
                + (spring.centre_in_base - tip).cross(&spring.force_in_base),
        );
        let com = from_glam(self.world.bodies[self.tool].center_of_mass());
        let contact_at_tip = Wrench::new(
            self.contact_wrench_at_com.force,
            self.contact_wrench_at_com.torque
                + (com - tip).cross(&self.contact_wrench_at_com.force),
        );
        let weight = self.gravity_in_base * self.mass_kg;
        let weight_at_tip = Wrench::new(weight, (com - tip).cross(&weight));
        let (count, deepest) = self.contact_points();
        Diagnostics {
            time_s: self.time_s,
            inserted_depth_m: tip_in_hole.translation.vector.z,
            base_from_tip,
            tip_offset_in_hole_m: tip_in_hole.translation.vector.xy(),
            tilt_rad: tilt,
            compliance_wrench_on_tool_at_tip_in_base: compliance_at_tip,
            contact_wrench_on_tool_at_tip_in_base: contact_at_tip,
            weight_wrench_on_tool_at_tip_in_base: weight_at_tip,
            contact_count: count,
            penetration_m: deepest,
            max_penetration_m: self.max_penetration_m,
            wrist_deflection_m: spring.deflection_m,
            wrist_rotation_rad: spring.rotation_rad,
            rejected_commands: self.rejected_commands,
        }
    }

    /// For static calibration samples: put the flange at a pose (a kinematic teleport), the
    /// tool at rest where the wrist spring holds its weight, the robot stopped. Step with a zero twist to read
    /// samples. Fails if the pose is not finite or puts the peg inside the hole block.
    pub fn set_flange_pose(&mut self, base_from_flange: &Isometry3<f64>) -> Result<(), SimError> {
        if !base_from_flange
            .translation
            .vector
            .iter()
            .all(|c| c.is_finite())
        {
            return Err(SimError::NonFinitePose {
                what: "translation",
            });
        }
        if !base_from_flange
            .rotation
            .coords
            .iter()
            .all(|c| c.is_finite())
        {
            return Err(SimError::NonFinitePose { what: "rotation" });
        }
        self.check_clear_of_block(base_from_flange)?;
        self.base_from_flange = *base_from_flange;
        self.twist_flange_in_base = Twist::zero();
        self.speedl.reset();
        self.place_tool_at_rest(base_from_flange);
        self.contact_wrench_at_com = Wrench::zero();
        self.max_penetration_m = 0.0;
        if let Some(solver) = &mut self.exact {
            solver.reset();
        }
        self.spring = self.compute_spring();
        Ok(())
    }

    fn check_clear_of_block(&self, base_from_flange: &Isometry3<f64>) -> Result<(), SimError> {
        let peg = &self.world.colliders[self.peg];
        let hole = &self.world.colliders[self.hole];
        // The tool rests sagged on the wrist spring (`place_tool_at_rest`): check where it is.
        let peg_pose = Pose::from(self.base_from_resting_tool(base_from_flange))
            * *peg
                .position_wrt_parent()
                .expect("invariant: the peg collider is attached to the tool body");
        if let Some(bore) = &self.bore {
            let cylinder = peg
                .shape()
                .as_cylinder()
                .expect("invariant: the peg collider is a cylinder");
            let penetration = bore.penetration(cylinder, &hole.position().inv_mul(&peg_pose));
            return if penetration > 0.0 {
                Err(SimError::PoseInCollision {
                    penetration_m: penetration,
                })
            } else {
                Ok(())
            };
        }
        let contact = rapier3d_f64::parry::query::contact(
            &peg_pose,
            peg.shape(),
            hole.position(),
            hole.shape(),
            0.0,
        );
        match contact {
            Ok(Some(c)) if c.dist < 0.0 => Err(SimError::PoseInCollision {
                penetration_m: -c.dist,
            }),
            _ => Ok(()),
        }
    }
}

fn body_rotation(body: &RigidBody) -> Matrix3<f64> {
    let q: UnitQuaternion<f64> = (*body.rotation()).into();
    q.to_rotation_matrix().into_inner()
}

/// The flange pose that puts the tip at the configured start: above the taught hole entry,
/// with lateral error ε₀ and tilt θ₀ about the tip, both in the entry plane.
fn initial_flange_pose(config: &SimConfig, flange_from_tip: &Isometry3<f64>) -> Isometry3<f64> {
    let i = &config.initial;
    let turn = config.entry_plane_turn();
    // The taught hole frame's own rotation orients the tip (tool z along the hole axis).
    let aligned_tip = config.hole_in_base * Isometry3::translation(0.0, 0.0, -i.tip_height_m);
    let tip = aligned_tip.translation.vector
        + turn
            * Vector3::new(
                i.lateral_error_in_base_m[0],
                i.lateral_error_in_base_m[1],
                0.0,
            );
    let axis = turn
        * Vector3::new(
            i.tilt_axis_azimuth_rad.cos(),
            i.tilt_axis_azimuth_rad.sin(),
            0.0,
        );
    let tilt = UnitQuaternion::from_scaled_axis(axis * i.tilt_rad);
    let base_from_tip = Isometry3::from_parts(Translation3::from(tip), tilt * aligned_tip.rotation);
    base_from_tip * flange_from_tip.inverse()
}
