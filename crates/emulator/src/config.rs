//! The emulator's configuration: which controller and wrist sensor it impersonates, the ports
//! it serves, the Net F/T box's settings and the faults to inject.
//!
//! An [`EmulatorConfig`] is plain data (what `peghole emulate`'s flags fill in);
//! [`EmulatorConfig::validate`] checks every numeric setting against its documented range
//! before anything is bound, so a typo is refused with the key's name instead of turning
//! into a stalled stream or a panic where a time becomes a `Duration`.

use std::net::IpAddr;

use peghole_ur_io::rtde::ControllerVersion;

use crate::error::EmulatorError;
use crate::faults::{
    FaultPlan, MAX_FAULT_TIME_S, MAX_FT_DELAY_S, RTDE_STALL_EVERY_RANGE_S, RTDE_STALL_RANGE_S,
};

/// Which controller the emulator impersonates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Personality {
    /// e-Series, software 5.12.2: RTDE up to 500 Hz.
    #[default]
    ESeries,
    /// CB3, software 3.15.7: RTDE up to 125 Hz.
    Cb3,
}

impl Personality {
    /// The controller version reported by RTDE `v` and the dashboard.
    pub fn version(self) -> ControllerVersion {
        match self {
            Personality::ESeries => ControllerVersion {
                major: 5,
                minor: 12,
                bugfix: 2,
                build: 0,
            },
            Personality::Cb3 => ControllerVersion {
                major: 3,
                minor: 15,
                bugfix: 7,
                build: 0,
            },
        }
    }
}

/// Which wrist force/torque sensor the emulated cell carries (issue #13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensorKind {
    /// An ATI Net F/T box: RDT over UDP, HTTP and TCP configuration (docs/protocols.md §6, §7).
    #[default]
    Ati,
    /// The UR e-Series built-in sensor: the simulated raw wrench in every RTDE package's
    /// `ft_raw_wrench` (controller 5.9 and later), faults applied there.
    Ur,
    /// A Robotiq FT 300 through its URCap: ASCII tuples on the controller's port 63351 at
    /// [`ROBOTIQ_RATE_HZ`](crate::ROBOTIQ_RATE_HZ), commands (zeroing) on 63350.
    Robotiq,
}

/// Ports to serve; 0 picks a free one (read it back from
/// [`Emulator::addresses`](crate::Emulator::addresses)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ports {
    /// RTDE (30004).
    pub rtde: u16,
    /// Primary script port (30001).
    pub primary: u16,
    /// Secondary script port (30002).
    pub secondary: u16,
    /// Realtime script port (30003).
    pub realtime: u16,
    /// Dashboard (29999).
    pub dashboard: u16,
    /// Net F/T RDT over UDP (49152).
    pub netft_rdt: u16,
    /// Net F/T HTTP configuration page (80 on a real box).
    pub netft_http: u16,
    /// Net F/T TCP command interface (49151).
    pub netft_tcp: u16,
    /// Robotiq FT 300 URCap stream (63351); served with [`SensorKind::Robotiq`] only.
    pub robotiq_stream: u16,
    /// Robotiq FT 300 URCap command port (63350); served with [`SensorKind::Robotiq`] only.
    pub robotiq_command: u16,
}

impl Ports {
    /// Every port 0: the system picks free ones (for tests, and several emulators at once).
    pub fn ephemeral() -> Self {
        Self {
            rtde: 0,
            primary: 0,
            secondary: 0,
            realtime: 0,
            dashboard: 0,
            netft_rdt: 0,
            netft_http: 0,
            netft_tcp: 0,
            robotiq_stream: 0,
            robotiq_command: 0,
        }
    }
}

impl Default for Ports {
    fn default() -> Self {
        Self {
            rtde: 30004,
            primary: 30001,
            secondary: 30002,
            realtime: 30003,
            dashboard: 29999,
            netft_rdt: 49152,
            netft_http: 80,
            netft_tcp: 49151,
            robotiq_stream: 63351,
            robotiq_command: 63350,
        }
    }
}

/// The emulated Net F/T box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtSettings {
    /// RDT output rate, Hz (the web setting `comrdtrate`; 7000/k on a real box). Default
    /// 500 Hz = the e-Series loop rate (docs/protocols.md §6.3: set the RDT rate to the loop rate).
    pub rate_hz: u32,
    /// Counts per N (`cfgcpf`); 1e6 as the Gamma SI-330-30 sample of §7.1.
    pub counts_per_force: u32,
    /// Counts per N·m (`cfgcpt`).
    pub counts_per_torque: u32,
    /// Calibrated range per axis, N and N·m: beyond it the saturation bit is set.
    pub range: [f64; 6],
}

impl Default for NetFtSettings {
    fn default() -> Self {
        Self {
            rate_hz: 500,
            counts_per_force: 1_000_000,
            counts_per_torque: 1_000_000,
            range: [330.0, 330.0, 990.0, 30.0, 30.0, 30.0],
        }
    }
}

/// Everything the emulator serves.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// Address to bind; must be loopback unless `allow_non_loopback`.
    pub host: IpAddr,
    /// Serve on a non-loopback address (off by default: the emulator accepts programs from
    /// anyone who can reach it).
    pub allow_non_loopback: bool,
    /// Ports.
    pub ports: Ports,
    /// Controller personality.
    pub personality: Personality,
    /// The controller software version to report, if not the personality's: RTDE variables
    /// are gated by it (below 5.9 `ft_raw_wrench` is `NOT_FOUND`), and major 3 means CB3
    /// rates (125 Hz).
    pub controller_version: Option<ControllerVersion>,
    /// The wrist sensor.
    pub sensor: SensorKind,
    /// The Net F/T box.
    pub netft: NetFtSettings,
    /// Faults.
    pub faults: FaultPlan,
    /// Seed of the fault-injection random numbers.
    pub seed: u64,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        Self {
            host: IpAddr::from([127, 0, 0, 1]),
            allow_non_loopback: false,
            ports: Ports::default(),
            personality: Personality::default(),
            controller_version: None,
            sensor: SensorKind::default(),
            netft: NetFtSettings::default(),
            faults: FaultPlan::default(),
            seed: 0,
        }
    }
}

impl EmulatorConfig {
    /// Checks every numeric setting against its range; the error names the key.
    ///
    /// | Key | Range |
    /// |---|---|
    /// | `netft.rate_hz` | 1..=7000 Hz (the box's internal rate) |
    /// | `netft.counts_per_force`, `netft.counts_per_torque` | ≥ 1 |
    /// | `netft.range` | each finite, > 0 |
    /// | `faults.ft_drop_probability`, `faults.ft_corrupt_probability` | 0..=1 |
    /// | `faults.ft_delay_s` | 0..=[`MAX_FT_DELAY_S`] |
    /// | `faults.*_after_s` | 0..=[`MAX_FAULT_TIME_S`] |
    /// | `faults.rtde_stall_s` | [`RTDE_STALL_RANGE_S`]: 0.002..=10 s |
    /// | `faults.rtde_stall_every_s` | [`RTDE_STALL_EVERY_RANGE_S`]: 0.1..=86400 s, > `rtde_stall_s`, which it needs |
    /// | `controller_version` | major 3 (CB3) or 5 (e-Series), minor 0..=99, bugfix 0..=99999 |
    pub fn validate(&self) -> Result<(), EmulatorError> {
        let check = |key: &'static str, value: f64, lo: f64, hi: f64, range: &'static str| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(EmulatorError::OutOfRange { key, value, range })
            }
        };
        let n = &self.netft;
        check(
            "netft.rate_hz",
            f64::from(n.rate_hz),
            1.0,
            7000.0,
            "1..=7000 Hz",
        )?;
        check(
            "netft.counts_per_force",
            f64::from(n.counts_per_force),
            1.0,
            f64::MAX,
            ">= 1",
        )?;
        check(
            "netft.counts_per_torque",
            f64::from(n.counts_per_torque),
            1.0,
            f64::MAX,
            ">= 1",
        )?;
        for r in n.range {
            check(
                "netft.range",
                r,
                f64::MIN_POSITIVE,
                f64::MAX,
                "finite and > 0",
            )?;
        }
        let f = &self.faults;
        check(
            "faults.ft_drop_probability",
            f.ft_drop_probability,
            0.0,
            1.0,
            "0..=1",
        )?;
        check(
            "faults.ft_corrupt_probability",
            f.ft_corrupt_probability,
            0.0,
            1.0,
            "0..=1",
        )?;
        check(
            "faults.ft_delay_s",
            f.ft_delay_s,
            0.0,
            MAX_FT_DELAY_S,
            "0..=10 s",
        )?;
        for (key, at) in [
            ("faults.ft_stall_after_s", f.ft_stall_after_s),
            ("faults.ft_saturate_after_s", f.ft_saturate_after_s),
            ("faults.rtde_stall_after_s", f.rtde_stall_after_s),
            ("faults.rtde_close_after_s", f.rtde_close_after_s),
            ("faults.protective_stop_after_s", f.protective_stop_after_s),
        ] {
            if let Some(at) = at {
                check(key, at, 0.0, MAX_FAULT_TIME_S, "0..=604800 s (one week)")?;
            }
        }
        if let Some(d) = f.rtde_stall_s {
            let (lo, hi) = RTDE_STALL_RANGE_S;
            check("faults.rtde_stall_s", d, lo, hi, "0.002..=10 s")?;
        }
        if let Some(every) = f.rtde_stall_every_s {
            let (lo, hi) = RTDE_STALL_EVERY_RANGE_S;
            check("faults.rtde_stall_every_s", every, lo, hi, "0.1..=86400 s")?;
            match f.rtde_stall_s {
                Some(d) if every > d => {}
                _ => {
                    return Err(EmulatorError::OutOfRange {
                        key: "faults.rtde_stall_every_s",
                        value: every,
                        range: "longer than faults.rtde_stall_s, which must be set",
                    });
                }
            }
        }
        if let Some(v) = self.controller_version {
            if !matches!(v.major, 3 | 5) {
                return Err(EmulatorError::OutOfRange {
                    key: "controller_version.major",
                    value: f64::from(v.major),
                    range: "3 (CB3) or 5 (e-Series)",
                });
            }
            check(
                "controller_version.minor",
                f64::from(v.minor),
                0.0,
                99.0,
                "0..=99",
            )?;
            check(
                "controller_version.bugfix",
                f64::from(v.bugfix),
                0.0,
                99_999.0,
                "0..=99999",
            )?;
        }
        Ok(())
    }
}
