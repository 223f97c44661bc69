//! The Gymnasium environment's core: the simulated cell and the task, stepped `decimation`
//! control cycles per policy step, with a residual tool-frame twist on top of the task's command.
//! `peghole/gym.py` documents the observation, action, reward and termination.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use peghole_ft_calib::Calibration;
use peghole_scenario::{Scenario, SimPlant, SweepRanges};
use peghole_spatial::Twist;
use peghole_task::{AdmittanceController, InsertionSetup, Observation, Plant, Task, TaskOutput};
use pyo3::prelude::*;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::sim::PyScenario;
use crate::{peghole_err, value_err};

/// Length of the observation vector.
const OBS_LEN: usize = 18;
/// Largest residual tip speed along each tool axis an action of 1 asks for, m/s.
const LINEAR_MAX_M_PER_S: f64 = 0.005;
/// Largest residual angular speed about each tool axis an action of 1 asks for, rad/s.
const ANGULAR_MAX_RAD_PER_S: f64 = 0.05;
/// Reward per metre of insertion progress.
const REWARD_PER_M: f64 = 1000.0;
/// Reward per newton of contact force, per step.
const REWARD_PER_N: f64 = -0.001;
/// Reward on the step that ends the episode inserted (and minus it for any other outcome).
const REWARD_TERMINAL: f64 = 10.0;

/// How a reset draws its cell: the sweep's ranges and a wrist-stiffness scale range.
#[derive(Clone, Copy)]
struct Randomization {
    ranges: SweepRanges,
    stiffness_scale: (f64, f64),
}

/// What one policy step returns.
struct StepResult {
    reward: f64,
    terminated: bool,
    truncated: bool,
    outcome: Option<&'static str>,
}

/// One environment.
struct EnvCore {
    base: Scenario,
    calibration: Calibration,
    setup: InsertionSetup,
    decimation: u32,
    max_sim_time_s: f64,
    randomization: Randomization,
    plant: Option<SimPlant>,
    task: Option<Task<AdmittanceController>>,
    /// Seeds the next automatic reset (vector env).
    seeds: ChaCha8Rng,
    hole_from_tip: Isometry3<f64>,
    hole_from_tip_prev: Isometry3<f64>,
    period_s: f64,
    last_out: Option<TaskOutput>,
    inserted_m: f64,
    sim_time_s: f64,
    done: bool,
    draw: [f64; 4],
}

impl EnvCore {
    fn new(
        base: Scenario,
        calibration: Calibration,
        decimation: u32,
        max_sim_time_s: f64,
        randomization: Randomization,
    ) -> PyResult<Self> {
        let setup = base
            .insertion_setup(&calibration)
            .map_err(|e| peghole_err("the scenario's insertion setup", &e))?;
        Ok(Self {
            base,
            calibration,
            setup,
            decimation,
            max_sim_time_s,
            randomization,
            plant: None,
            task: None,
            seeds: ChaCha8Rng::seed_from_u64(0),
            hole_from_tip: Isometry3::identity(),
            hole_from_tip_prev: Isometry3::identity(),
            period_s: 0.002,
            last_out: None,
            inserted_m: 0.0,
            sim_time_s: 0.0,
            done: true,
            draw: [0.0; 4],
        })
    }

    /// A fresh cell drawn from `seed` (the sweep's draw for run seed `seed`, plus the wrist
    /// stiffness scale from its own stream), one control cycle run.
    fn reset(&mut self, seed: u64) -> Result<(), String> {
        let (mut scenario, drawn) = self.randomization.ranges.draw(&self.base, seed);
        let (lo, hi) = self.randomization.stiffness_scale;
        let mut stiffness_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5354_4946_464e_4553);
        let scale = lo + (hi - lo) * stiffness_rng.random::<f64>();
        let wrist = &mut scenario.sim.wrist;
        for k in wrist.linear_stiffness_n_per_m.iter_mut() {
            *k *= scale;
        }
        for k in wrist.angular_stiffness_n_m_per_rad.iter_mut() {
            *k *= scale;
        }
        self.draw = [drawn.lateral_error_m, drawn.tilt_rad, drawn.friction, scale];
        self.seeds = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x9E37_79B9_7F4A_7C15));
        let plant = SimPlant::new(&scenario.sim_config(), seed)
            .map_err(|e| format!("building the simulated cell: {}", crate::chain(&e)))?;
        self.period_s = plant.period_s();
        let controller = AdmittanceController::new(self.setup.controller().clone(), self.period_s)
            .map_err(|e| format!("the admittance controller: {}", crate::chain(&e)))?;
        self.task = Some(Task::new(
            self.setup.task().clone(),
            *self.setup.geometry(),
            controller,
        ));
        self.plant = Some(plant);
        self.inserted_m = 0.0;
        self.done = false;
        self.last_out = None;
        let first = self.cycle(&Twist::zero())?;
        self.hole_from_tip_prev = self.hole_from_tip;
        self.inserted_m = first.inserted_m;
        self.last_out = Some(first);
        Ok(())
    }

    /// One control cycle: observe, compensate, step the task, command its twist plus the
    /// residual (tip velocities in {T}).
    fn cycle(&mut self, residual_in_tool: &Twist) -> Result<TaskOutput, String> {
        let (Some(plant), Some(task)) = (self.plant.as_mut(), self.task.as_mut()) else {
            return Err("call reset() before step()".to_owned());
        };
        let obs: Observation = plant.observe().map_err(|e| crate::chain(&e))?;
        let ext = self
            .calibration
            .compensate(&obs.wrench_raw_in_sensor, &obs.base_from_flange.rotation);
        let out = task.step(&obs, &ext);
        let geometry = self.setup.geometry();
        let base_from_tip = obs.base_from_flange * geometry.flange_from_tip;
        self.hole_from_tip_prev = self.hole_from_tip;
        self.hole_from_tip = geometry.base_from_hole.inverse() * base_from_tip;
        self.sim_time_s = obs.time_s;
        if out.phase.is_terminal() {
            plant.stop().map_err(|e| crate::chain(&e))?;
        } else {
            let angular_in_base = base_from_tip.rotation * residual_in_tool.angular;
            let tip_velocity_in_base = base_from_tip.rotation * residual_in_tool.linear;
            let flange_to_tip_in_base =
                base_from_tip.translation.vector - obs.base_from_flange.translation.vector;
            // v_flange = v_tip + ω × (p_flange − p_tip)
            let flange_velocity_in_base =
                tip_velocity_in_base - angular_in_base.cross(&flange_to_tip_in_base);
            let twist = Twist::new(
                out.twist_cmd_in_base.linear + flange_velocity_in_base,
                out.twist_cmd_in_base.angular + angular_in_base,
            );
            plant.command(&twist).map_err(|e| crate::chain(&e))?;
        }
        Ok(out)
    }

    fn step(&mut self, action: &[f64]) -> Result<StepResult, String> {
        if self.done {
            return Err("the episode has ended: call reset()".to_owned());
        }
        let a = |i: usize| action[i].clamp(-1.0, 1.0);
        let residual = Twist::new(
            Vector3::new(a(0), a(1), a(2)) * LINEAR_MAX_M_PER_S,
            Vector3::new(a(3), a(4), a(5)) * ANGULAR_MAX_RAD_PER_S,
        );
        let before = self.inserted_m;
        let mut out = None;
        for _ in 0..self.decimation {
            let o = self.cycle(&residual)?;
            let terminal = o.phase.is_terminal();
            out = Some(o);
            if terminal {
                break;
            }
        }
        let out = out.ok_or("decimation is at least 1")?;
        let terminated = out.phase.is_terminal();
        let truncated = !terminated && self.sim_time_s >= self.max_sim_time_s;
        let outcome = if terminated {
            self.task
                .as_ref()
                .and_then(|t| t.outcome())
                .map(|o| o.name())
        } else {
            None
        };
        self.inserted_m = out.inserted_m;
        let force_n = out.contact_wrench_at_tip_in_tool.force.norm();
        let mut reward = REWARD_PER_M * (out.inserted_m - before) + REWARD_PER_N * force_n;
        if terminated {
            reward += if outcome == Some("inserted") {
                REWARD_TERMINAL
            } else {
                -REWARD_TERMINAL
            };
        }
        self.done = terminated || truncated;
        self.last_out = Some(out);
        Ok(StepResult {
            reward,
            terminated,
            truncated,
            outcome,
        })
    }

    /// The observation (see `peghole/gym.py`).
    fn observation(&self) -> [f64; OBS_LEN] {
        let mut v = [0.0; OBS_LEN];
        if let Some(out) = &self.last_out {
            // The environment's wrench on the tool at the tip, in {T}: −W_c.
            let w = out.contact_wrench_at_tip_in_tool.to_array();
            for i in 0..6 {
                v[i] = -w[i];
            }
        }
        let p = self.hole_from_tip.translation.vector;
        let tip_axis_in_hole = self.hole_from_tip.rotation * Vector3::z();
        let tilt = UnitQuaternion::rotation_between(&tip_axis_in_hole, &Vector3::z())
            .map_or(Vector3::new(std::f64::consts::PI, 0.0, 0.0), |q| {
                q.scaled_axis()
            });
        let dp = (p - self.hole_from_tip_prev.translation.vector) / self.period_s;
        let dq = (self.hole_from_tip.rotation * self.hole_from_tip_prev.rotation.inverse())
            .scaled_axis()
            / self.period_s;
        v[6..9].copy_from_slice(p.as_slice());
        v[9..12].copy_from_slice(tilt.as_slice());
        v[12..15].copy_from_slice(dp.as_slice());
        v[15..18].copy_from_slice(dq.as_slice());
        v
    }
}

fn randomization(
    lateral_max_mm: f64,
    tilt_max_deg: f64,
    friction: (f64, f64),
    stiffness_scale: (f64, f64),
) -> PyResult<Randomization> {
    for (name, value) in [
        ("lateral_max_mm", lateral_max_mm),
        ("tilt_max_deg", tilt_max_deg),
        ("friction[0]", friction.0),
        ("friction[1]", friction.1),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(value_err(format!(
                "{name} must be finite and >= 0, got {value}"
            )));
        }
    }
    if friction.0 > friction.1 {
        return Err(value_err(format!(
            "friction must be (min, max) with min <= max, got {friction:?}"
        )));
    }
    let (lo, hi) = stiffness_scale;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
        return Err(value_err(format!(
            "stiffness_scale must be (min, max) with 0 < min <= max, got {stiffness_scale:?}"
        )));
    }
    Ok(Randomization {
        ranges: SweepRanges {
            lateral_max_mm,
            tilt_max_deg,
            friction_min: friction.0,
            friction_max: friction.1,
            stiffness_n_per_m: None,
            clearance_m: None,
            tool_mass_kg: None,
        },
        stiffness_scale,
    })
}

fn cores(
    scenario: Option<&PyScenario>,
    num_envs: usize,
    decimation: u32,
    max_sim_time_s: f64,
    calibration_seed: u64,
) -> PyResult<(Scenario, Calibration, Vec<EnvCore>)> {
    if decimation == 0 || decimation > 10_000 {
        return Err(value_err(format!(
            "decimation must be within 1..=10000 control cycles, got {decimation}"
        )));
    }
    if !(max_sim_time_s.is_finite() && max_sim_time_s > 0.0) {
        return Err(value_err(format!(
            "max_sim_time_s must be finite and > 0, got {max_sim_time_s}"
        )));
    }
    if num_envs == 0 || num_envs > 4096 {
        return Err(value_err(format!(
            "num_envs must be within 1..=4096, got {num_envs}"
        )));
    }
    let base = scenario.map(|s| s.inner.clone()).unwrap_or_default();
    let calibration = crate::sim::simulated_calibration(&base, calibration_seed)?
        .report
        .calibration;
    let default = randomization(0.6, 3.0, (0.2, 0.5), (1.0, 1.0))?;
    let envs = (0..num_envs)
        .map(|_| {
            EnvCore::new(
                base.clone(),
                calibration.clone(),
                decimation,
                max_sim_time_s,
                default,
            )
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((base, calibration, envs))
}

/// One simulated cell for `peghole.gym.InsertEnv`.
#[pyclass(module = "peghole._peghole", name = "EnvCore")]
pub struct PyEnv {
    core: EnvCore,
}

#[pymethods]
impl PyEnv {
    /// Builds the cell (and calibrates its sensor once, as a real cell is calibrated once).
    #[new]
    #[pyo3(signature = (scenario=None, decimation=20, max_sim_time_s=20.0))]
    fn new(
        py: Python<'_>,
        scenario: Option<PyScenario>,
        decimation: u32,
        max_sim_time_s: f64,
    ) -> PyResult<Self> {
        let (_, _, mut envs) =
            py.detach(|| cores(scenario.as_ref(), 1, decimation, max_sim_time_s, 0))?;
        Ok(Self {
            core: envs.remove(0),
        })
    }

    /// Simulated seconds per policy step.
    #[getter]
    fn dt(&self) -> f64 {
        self.core.setup_period() * f64::from(self.core.decimation)
    }

    /// Sets the reset ranges.
    fn set_randomization(
        &mut self,
        lateral_max_mm: f64,
        tilt_max_deg: f64,
        friction: (f64, f64),
        stiffness_scale: (f64, f64),
    ) -> PyResult<()> {
        self.core.randomization =
            randomization(lateral_max_mm, tilt_max_deg, friction, stiffness_scale)?;
        Ok(())
    }

    /// Starts an episode from `seed`; returns the observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let core = &mut self.core;
        py.detach(|| core.reset(seed))
            .map_err(crate::PegholeError::new_err)?;
        Ok(PyArray1::from_slice(py, &self.core.observation()))
    }

    /// One policy step: (observation, reward, terminated, truncated, outcome).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        f64,
        bool,
        bool,
        Option<&'static str>,
    )> {
        let action = action.as_slice()?.to_vec();
        if action.len() != 6 || !action.iter().all(|a| a.is_finite()) {
            return Err(value_err(format!(
                "action must be 6 finite numbers (shape (6,)), got {action:?}"
            )));
        }
        let core = &mut self.core;
        let r = py
            .detach(|| core.step(&action))
            .map_err(crate::PegholeError::new_err)?;
        Ok((
            PyArray1::from_slice(py, &self.core.observation()),
            r.reward,
            r.terminated,
            r.truncated,
            r.outcome,
        ))
    }

    /// `(phase, inserted_m, sim_time_s, [lateral_m, tilt_rad, friction, stiffness_scale])`.
    fn status(&self) -> (&'static str, f64, f64, [f64; 4]) {
        self.core.status()
    }

    /// The simulator's true inserted depth now, m.
    fn true_depth_m(&self) -> Option<f64> {
        self.core
            .plant
            .as_ref()
            .map(|p| p.sim().diagnostics().inserted_depth_m)
    }
}

impl EnvCore {
    fn setup_period(&self) -> f64 {
        self.base.sim.solver.dt_s
    }

    fn status(&self) -> (&'static str, f64, f64, [f64; 4]) {
        let phase = self.last_out.as_ref().map_or("none", |o| o.phase.name());
        (phase, self.inserted_m, self.sim_time_s, self.draw)
    }
}

/// N simulated cells stepped in parallel (rayon, every core), for `InsertVectorEnv`.
#[pyclass(module = "peghole._peghole", name = "VecEnvCore")]
pub struct PyVecEnv {
    envs: Vec<EnvCore>,
    needs_reset: Vec<bool>,
}

#[pymethods]
impl PyVecEnv {
    /// Builds `num_envs` cells sharing one sensor calibration.
    #[new]
    #[pyo3(signature = (num_envs, scenario=None, decimation=20, max_sim_time_s=20.0))]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        scenario: Option<PyScenario>,
        decimation: u32,
        max_sim_time_s: f64,
    ) -> PyResult<Self> {
        let (_, _, envs) =
            py.detach(|| cores(scenario.as_ref(), num_envs, decimation, max_sim_time_s, 0))?;
        Ok(Self {
            needs_reset: vec![false; envs.len()],
            envs,
        })
    }

    /// Simulated seconds per policy step.
    #[getter]
    fn dt(&self) -> f64 {
        self.envs[0].setup_period() * f64::from(self.envs[0].decimation)
    }

    /// Sets every env's reset ranges.
    fn set_randomization(
        &mut self,
        lateral_max_mm: f64,
        tilt_max_deg: f64,
        friction: (f64, f64),
        stiffness_scale: (f64, f64),
    ) -> PyResult<()> {
        let r = randomization(lateral_max_mm, tilt_max_deg, friction, stiffness_scale)?;
        for env in &mut self.envs {
            env.randomization = r;
        }
        Ok(())
    }

    /// Resets env i from `seeds[i]`; returns the observations `(N, 18)`.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        if seeds.len() != self.envs.len() {
            return Err(value_err(format!(
                "seeds must hold one seed per env ({}), got {}",
                self.envs.len(),
                seeds.len()
            )));
        }
        let envs = &mut self.envs;
        py.detach(|| {
            envs.par_iter_mut()
                .zip(seeds.par_iter())
                .map(|(env, seed)| env.reset(*seed))
                .collect::<Result<Vec<()>, String>>()
        })
        .map_err(crate::PegholeError::new_err)?;
        self.needs_reset.iter_mut().for_each(|r| *r = false);
        self.observations(py)
    }

    /// One step of every env with `actions` `(N, 6)`; an env whose episode ended on the
    /// previous step is reset instead (Gymnasium's next-step autoreset), its action ignored.
    /// Returns (observations, rewards, terminated, truncated, outcomes).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Vec<Option<&'static str>>,
    )> {
        let view = actions.as_array();
        if view.shape() != [self.envs.len(), 6] {
            return Err(value_err(format!(
                "actions must have shape ({}, 6), got {:?}",
                self.envs.len(),
                view.shape()
            )));
        }
        let rows: Vec<[f64; 6]> = view
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2], r[3], r[4], r[5]])
            .collect();
        if let Some(i) = rows.iter().position(|r| !r.iter().all(|a| a.is_finite())) {
            return Err(value_err(format!(
                "actions row {i} holds a non-finite value: {:?}",
                rows[i]
            )));
        }
        let envs = &mut self.envs;
        let needs_reset = &mut self.needs_reset;
        let results = py
            .detach(|| {
                envs.par_iter_mut()
                    .zip(needs_reset.par_iter_mut())
                    .zip(rows.par_iter())
                    .map(|((env, reset), action)| {
                        if *reset {
                            let seed = env.seeds.next_u64();
                            env.reset(seed)?;
                            *reset = false;
                            return Ok(StepResult {
                                reward: 0.0,
                                terminated: false,
                                truncated: false,
                                outcome: None,
                            });
                        }
                        let r = env.step(action)?;
                        *reset = r.terminated || r.truncated;
                        Ok(r)
                    })
                    .collect::<Result<Vec<StepResult>, String>>()
            })
            .map_err(crate::PegholeError::new_err)?;
        Ok((
            self.observations(py)?,
            PyArray1::from_vec(py, results.iter().map(|r| r.reward).collect()),
            PyArray1::from_vec(py, results.iter().map(|r| r.terminated).collect()),
            PyArray1::from_vec(py, results.iter().map(|r| r.truncated).collect()),
            results.iter().map(|r| r.outcome).collect(),
        ))
    }
}

impl PyVecEnv {
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows: Vec<Vec<f64>> = self.envs.iter().map(|e| e.observation().to_vec()).collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| value_err(e.to_string()))
    }
}

/// Seconds of wall time the bare Rust loop (no Python) takes for `steps` policy steps of a
/// zero action, restarting episodes from seeds 0, 1, …: the yardstick of the env's overhead.
#[pyfunction]
#[pyo3(signature = (steps, decimation=20))]
fn bench_rust_steps(py: Python<'_>, steps: u64, decimation: u32) -> PyResult<(f64, f64)> {
    let (_, _, mut envs) = py.detach(|| cores(None, 1, decimation, 20.0, 0))?;
    let mut env = envs.remove(0);
    py.detach(move || {
        let mut seed = 0;
        env.reset(seed).map_err(crate::PegholeError::new_err)?;
        let started = std::time::Instant::now();
        let mut sim_s = 0.0;
        for _ in 0..steps {
            let t0 = env.sim_time_s;
            let r = env.step(&[0.0; 6]).map_err(crate::PegholeError::new_err)?;
            sim_s += env.sim_time_s - t0;
            if r.terminated || r.truncated {
                seed += 1;
                env.reset(seed).map_err(crate::PegholeError::new_err)?;
            }
        }
        Ok((started.elapsed().as_secs_f64(), sim_s))
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_function(wrap_pyfunction!(bench_rust_steps, m)?)?;
    Ok(())
}
