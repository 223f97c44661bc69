//! The wire-level emulator in-process: `peghole emulate`'s servers on background threads.

use std::net::IpAddr;
use std::sync::Mutex;

use peghole_emulator::{
    ArmPhysics, Emulator, EmulatorConfig, EmulatorError, FaultPlan, KinematicArm, NetFtSettings,
    Personality, Ports, RTDE_STALL_EVERY_RANGE_S, RTDE_STALL_RANGE_S, SensorKind, SimArm,
};
use peghole_ur_io::rtde::ControllerVersion;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::sim::PyScenario;
use crate::{os_err, peghole_err, value_err};

/// A running emulator; `close()` stops it (the Python class is its context manager).
#[pyclass(module = "peghole._peghole", name = "EmulatorCore", frozen)]
pub struct PyEmulator {
    inner: Mutex<Option<Emulator>>,
}

fn probability(name: &str, p: f64) -> PyResult<f64> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(value_err(format!("{name} must be within 0..=1, got {p}")))
    }
}

fn version(text: &str) -> PyResult<ControllerVersion> {
    let bad = || {
        value_err(format!(
            "controller_version must be \"MAJOR.MINOR.BUGFIX\" with major 3 or 5, minor 0..=99, bugfix 0..=99999, got {text:?}"
        ))
    };
    let parts: Vec<&str> = text.trim().split('.').collect();
    let [major, minor, bugfix] = parts[..] else {
        return Err(bad());
    };
    let n = |s: &str, max: u32| s.parse::<u32>().ok().filter(|v| *v <= max).ok_or_else(bad);
    let major = n(major, 5)?;
    if !matches!(major, 3 | 5) {
        return Err(bad());
    }
    Ok(ControllerVersion {
        major,
        minor: n(minor, 99)?,
        bugfix: n(bugfix, 99_999)?,
        build: 0,
    })
}

#[pymethods]
impl PyEmulator {
    /// Binds every port and starts serving; see `peghole.Emulator` for the arguments.
    #[new]
    #[pyo3(signature = (host, sensor, scenario, seed, cb3, controller_version, kinematic, ports,
        netft_rate_hz, ft_drop_prob, ft_corrupt_prob, ft_delay_ms, ft_stall_after_s,
        ft_saturate_after_s, rtde_stall_after_s, rtde_stall_ms, rtde_stall_every_s,
        rtde_close_after_s, protective_stop_after_s))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        host: &str,
        sensor: &str,
        scenario: Option<&PyScenario>,
        seed: u64,
        cb3: bool,
        controller_version: Option<&str>,
        kinematic: bool,
        ports: [u16; 10],
        netft_rate_hz: u32,
        ft_drop_prob: f64,
        ft_corrupt_prob: f64,
        ft_delay_ms: f64,
        ft_stall_after_s: Option<f64>,
        ft_saturate_after_s: Option<f64>,
        rtde_stall_after_s: Option<f64>,
        rtde_stall_ms: Option<f64>,
        rtde_stall_every_s: Option<f64>,
        rtde_close_after_s: Option<f64>,
        protective_stop_after_s: Option<f64>,
    ) -> PyResult<Self> {
        let host: IpAddr = host
            .parse()
            .map_err(|_| value_err(format!("host must be an IP address, got {host:?}")))?;
        let sensor = match sensor {
            "ati" => SensorKind::Ati,
            "ur" => SensorKind::Ur,
            "robotiq" => SensorKind::Robotiq,
            other => {
                return Err(value_err(format!(
                    "sensor must be \"ati\", \"ur\" or \"robotiq\", got {other:?}"
                )));
            }
        };
        if !(ft_delay_ms.is_finite() && ft_delay_ms >= 0.0) {
            return Err(value_err(format!(
                "ft_delay_ms must be >= 0, got {ft_delay_ms}"
            )));
        }
        let rtde_stall_s = match rtde_stall_ms {
            None => None,
            Some(ms) => {
                let (lo, hi) = RTDE_STALL_RANGE_S;
                if !(ms.is_finite() && (lo * 1e3..=hi * 1e3).contains(&ms)) {
                    return Err(value_err(format!(
                        "rtde_stall_ms must be within {}..={} ms, got {ms}",
                        lo * 1e3,
                        hi * 1e3
                    )));
                }
                Some(ms / 1e3)
            }
        };
        if let Some(every) = rtde_stall_every_s {
            let (lo, hi) = RTDE_STALL_EVERY_RANGE_S;
            let Some(stall_s) = rtde_stall_s else {
                return Err(value_err(
                    "rtde_stall_every_s needs rtde_stall_ms (how long each stall lasts)",
                ));
            };
            if !(every.is_finite() && (lo..=hi).contains(&every) && every > stall_s) {
                return Err(value_err(format!(
                    "rtde_stall_every_s must be within {lo}..={hi} s and longer than the stall, got {every}"
                )));
            }
        }
        let config = EmulatorConfig {
            host,
            allow_non_loopback: false,
            ports: Ports {
                rtde: ports[0],
                primary: ports[1],
                secondary: ports[2],
                realtime: ports[3],
                dashboard: ports[4],
                netft_rdt: ports[5],
                netft_http: ports[6],
                netft_tcp: ports[7],
                robotiq_stream: ports[8],
                robotiq_command: ports[9],
            },
            personality: if cb3 {
                Personality::Cb3
            } else {
                Personality::ESeries
            },
            controller_version: controller_version.map(version).transpose()?,
            sensor,
            netft: NetFtSettings {
                rate_hz: netft_rate_hz,
                ..NetFtSettings::default()
            },
            faults: FaultPlan {
                ft_drop_probability: probability("ft_drop_prob", ft_drop_prob)?,
                ft_corrupt_probability: probability("ft_corrupt_prob", ft_corrupt_prob)?,
                ft_delay_s: ft_delay_ms / 1e3,
                ft_stall_after_s,
                ft_saturate_after_s,
                rtde_stall_after_s,
                rtde_stall_s,
                rtde_stall_every_s,
                rtde_close_after_s,
                protective_stop_after_s,
            },
            seed,
        };
        let sim_config = scenario
            .map(|s| s.inner.sim_config())
            .unwrap_or_else(|| peghole_scenario::Scenario::default().sim_config());
        let emulator = py.detach(move || {
            let physics: Box<dyn ArmPhysics> = if kinematic {
                Box::new(KinematicArm::new(0.002, KinematicArm::default_pose()))
            } else {
                Box::new(
                    SimArm::new(&sim_config, seed)
                        .map_err(|e| peghole_err("building the simulated cell", &e))?,
                )
            };
            Emulator::start(config, physics).map_err(|e| match &e {
                EmulatorError::Bind { service, addr, .. } => os_err(format!(
                    "cannot bind {service} on {addr} (port {} in use?): {}",
                    addr.port(),
                    crate::chain(&e)
                        .split_once(": ")
                        .map_or(String::new(), |(_, cause)| cause.to_owned())
                )),
                EmulatorError::OutOfRange { .. } => value_err(crate::chain(&e)),
                _ => peghole_err("starting the emulator", &e),
            })
        })?;
        Ok(Self {
            inner: Mutex::new(Some(emulator)),
        })
    }

    /// The bound addresses: service name → (host, port).
    fn addresses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let guard = self
            .inner
            .lock()
            .map_err(|_| value_err("emulator lock poisoned"))?;
        let emulator = guard
            .as_ref()
            .ok_or_else(|| value_err("the emulator is closed"))?;
        let a = emulator.addresses();
        let out = PyDict::new(py);
        for (name, addr) in [
            ("rtde", Some(a.rtde)),
            ("primary", Some(a.primary)),
            ("secondary", Some(a.secondary)),
            ("realtime", Some(a.realtime)),
            ("dashboard", Some(a.dashboard)),
            ("netft_rdt", Some(a.netft_rdt)),
            ("netft_http", Some(a.netft_http)),
            ("netft_tcp", Some(a.netft_tcp)),
            ("robotiq_stream", a.robotiq_stream),
            ("robotiq_command", a.robotiq_command),
        ] {
            if let Some(addr) = addr {
                out.set_item(name, (addr.ip().to_string(), addr.port()))?;
            }
        }
        Ok(out)
    }

    /// The controller's newest state: `tcp_pose` (UR pose, m and rad, base frame),
    /// `ft_raw_wrench` (N, N·m), `robot_mode`, `safety_mode`, `runtime_state`, `timestamp_s`.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let guard = self
            .inner
            .lock()
            .map_err(|_| value_err("emulator lock poisoned"))?;
        let emulator = guard
            .as_ref()
            .ok_or_else(|| value_err("the emulator is closed"))?;
        let s = emulator.snapshot();
        let out = PyDict::new(py);
        out.set_item("tcp_pose", s.tcp_pose.to_vec())?;
        out.set_item("ft_raw_wrench", s.ft_raw_wrench.to_vec())?;
        out.set_item("robot_mode", s.robot_mode)?;
        out.set_item("safety_mode", s.safety_mode)?;
        out.set_item("runtime_state", s.runtime_state)?;
        out.set_item("timestamp_s", s.timestamp_s)?;
        Ok(out)
    }

    /// Whether the servers are running.
    fn is_running(&self) -> bool {
        self.inner.lock().map(|g| g.is_some()).unwrap_or(false)
    }

    /// Stops every server and joins its threads; calling it again does nothing.
    fn close(&self, py: Python<'_>) {
        let emulator = self.inner.lock().ok().and_then(|mut g| g.take());
        if let Some(emulator) = emulator {
            py.detach(move || emulator.shutdown());
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEmulator>()?;
    Ok(())
}
