//! The wrist force/torque sensor seam: one trait, [`WristSensor`], for any device that streams
//! six-axis readings, and the e-Series built-in sensor's backend, [`RtdeFtSensor`], which has no
//! socket of its own (its readings ride in the RTDE state packages the robot plant already
//! reads).
//!
//! The model: a backend keeps the newest reading it has received, stamped with the local
//! time it arrived; the control loop asks for it once per robot cycle ([`WristSensor::latest`])
//! and judges its age against a stall limit derived from the sensor's nominal rate. A reading
//! is **raw**: in the sensor's own frame, SI units (N, N·m), with the sensor's bias and the
//! tool's weight still in it — what the calibration (`ft-calib`) fits and the compensation
//! removes, whichever device produced it. A backend refuses values that cannot be a
//! measurement (non-finite, absurd) with an error that names the sensor.
//!
//! Backends: [`NetFtSensor`](crate::NetFtSensor) (ATI Net F/T, RDT over UDP),
//! [`RobotiqSensor`](crate::RobotiqSensor) (FT 300 URCap stream) and [`RtdeFtSensor`]
//! (`ft_raw_wrench`). A sensor of another brand plugs in by implementing the trait:
//!
//! ```
//! use std::time::Instant;
//! use peghole_ur_io::sensor::{FtReading, SensorError, SensorInfo, WristSensor};
//!
//! /// A sensor read by the user's own driver, here a stand-in that always reads 1 kg hanging
//! /// along +z.
//! struct MySensor {
//!     sequence: u64,
//! }
//!
//! impl WristSensor for MySensor {
//!     fn info(&self) -> SensorInfo {
//!         SensorInfo {
//!             kind: "acme",
//!             peer: "acme0 (USB)".into(),
//!             frame: "Acme's sensor frame (its datasheet's drawing)",
//!             nominal_rate_hz: 1000.0,
//!         }
//!     }
//!
//!     fn latest(&mut self) -> Result<FtReading, SensorError> {
//!         // A real driver returns the newest reading its reader thread kept, and an error
//!         // once its stream has failed.
//!         self.sequence += 1;
//!         Ok(FtReading {
//!             wrench_in_sensor: [0.0, 0.0, 9.806_65, 0.0, 0.0, 0.0],
//!             received: Instant::now(),
//!             sequence: self.sequence,
//!         })
//!     }
//!     // bias() keeps its default: "not supported by acme".
//! }
//!
//! let mut sensor: Box<dyn WristSensor> = Box::new(MySensor { sequence: 0 });
//! let reading = sensor.latest()?;
//! assert_eq!(reading.wrench_in_sensor[2], 9.806_65);
//! let refused = sensor.bias().unwrap_err().to_string();
//! assert!(refused.contains("acme") && refused.contains("not supported"), "{refused}");
//! # Ok::<(), SensorError>(())
//! ```
//!
//! `peghole_robot::RobotPlant::connect_with_sensor` runs the robot with such a sensor.

use std::sync::Arc;
use std::time::Instant;

use crate::client::ClientError;

/// One raw reading of a wrist F/T sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FtReading {
    /// `[Fx, Fy, Fz]` N, `[Tx, Ty, Tz]` N·m, in the sensor frame ([`SensorInfo::frame`]), raw:
    /// bias and tool weight included.
    pub wrench_in_sensor: [f64; 6],
    /// When this reading reached this process (for the e-Series sensor: when this value first
    /// arrived, see [`RtdeFtSensor`]).
    pub received: Instant,
    /// Counts the readings this backend has accepted, from 1; the same number twice means no
    /// new reading came in between.
    pub sequence: u64,
}

/// What a backend says about its device.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorInfo {
    /// Short name used in errors and logs: `netft`, `ur-ft`, `robotiq`, or the embedder's.
    pub kind: &'static str,
    /// Where it is read from (`host:port`, or a device name).
    pub peer: String,
    /// The frame its readings are expressed in, in words.
    pub frame: &'static str,
    /// The rate it delivers new readings at, Hz. Stall limits scale with its period.
    pub nominal_rate_hz: f64,
}

/// Why a sensor gave no reading or refused a command.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum SensorError {
    /// The device has no such command.
    #[error("{sensor}: {what} is not supported by this device")]
    Unsupported {
        /// The sensor kind.
        sensor: &'static str,
        /// The command ("bias").
        what: &'static str,
    },
    /// The stream or a command failed at the client level (socket, decoding, a fault status).
    #[error("{sensor}: client failed")]
    Client {
        /// The sensor kind.
        sensor: &'static str,
        /// The client's error, with its chain.
        #[source]
        source: Arc<ClientError>,
    },
    /// The device delivered a value that cannot be a measurement.
    #[error("{sensor}: {detail}")]
    Invalid {
        /// The sensor kind.
        sensor: &'static str,
        /// What was wrong, with the value.
        detail: String,
    },
    /// No reading has arrived yet.
    #[error("{sensor}: no reading received yet")]
    NoReading {
        /// The sensor kind.
        sensor: &'static str,
    },
}

impl SensorError {
    /// The sensor the error is about.
    pub fn sensor(&self) -> &'static str {
        match self {
            SensorError::Unsupported { sensor, .. }
            | SensorError::Client { sensor, .. }
            | SensorError::Invalid { sensor, .. }
            | SensorError::NoReading { sensor } => sensor,
        }
    }
}

/// Loss and corruption counts of a stream, where the device lets them be counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCounts {
    /// Readings known to be lost (sequence gaps).
    pub lost: u64,
    /// Readings that arrived out of order and were dropped.
    pub reordered: u64,
    /// Malformed datagrams or tuples dropped.
    pub malformed: u64,
}

/// A wrist force/torque stream.
///
/// `latest` must not block: the control loop calls it once per robot cycle (2 ms at 500 Hz).
/// A backend with a socket reads it on a thread or task of its own and keeps the newest
/// reading. An error from `latest` means the stream is broken for good (the arm is stopped);
/// a stream that merely went quiet keeps returning its last reading, whose `received` then
/// grows old, and the caller's stall limit decides.
pub trait WristSensor: Send {
    /// The device, its frame and its rate.
    fn info(&self) -> SensorInfo;

    /// The newest reading received so far, or the error that ended the stream.
    fn latest(&mut self) -> Result<FtReading, SensorError>;

    /// Tares the device (later readings are relative to the load now on it), where the device
    /// has such a command. peghole's calibration fits the bias itself and never calls this
    /// during a run: a bias after calibrating would shift every reading away from the fit.
    fn bias(&mut self) -> Result<(), SensorError> {
        Err(SensorError::Unsupported {
            sensor: self.info().kind,
            what: "bias",
        })
    }

    /// Loss and corruption counts so far (zeros where the device gives no sequence).
    fn counts(&self) -> StreamCounts {
        StreamCounts::default()
    }
}

/// Largest plausible `ft_raw_wrench` force component, N: the e-Series sensors measure ±50 N
/// (UR3e) to ±200 N; ten times the largest is no longer a reading.
pub const RTDE_MAX_ABS_FORCE_N: f64 = 2000.0;
/// Largest plausible `ft_raw_wrench` torque component, N·m (ten times ±20 N·m).
pub const RTDE_MAX_ABS_TORQUE_NM: f64 = 200.0;

/// The e-Series built-in sensor, read as RTDE output `ft_raw_wrench` (PolyScope 5.9+).
///
/// It has no socket: whoever reads the RTDE stream (the robot plant) hands each package's
/// `ft_raw_wrench` to [`push`](Self::push). A live sensor's noise never repeats all six
/// doubles bit for bit, so a value equal to the previous one is *not* a new reading: its
/// `received` stays at the time the value first arrived, and a controller that keeps sending
/// a frozen value is seen as a stalled sensor. A non-finite or absurd component ends the
/// stream with an error naming it.
///
/// Not `actual_TCP_force`: that is payload-compensated by the controller, at the TCP, in the
/// base frame, and is not a raw reading the calibration can fit.
#[derive(Debug, Clone)]
pub struct RtdeFtSensor {
    peer: String,
    rate_hz: f64,
    latest: Option<FtReading>,
    fault: Option<SensorError>,
    repeats: u64,
}

impl RtdeFtSensor {
    /// Kind name in errors.
    pub const KIND: &'static str = "ur-ft";

    /// A sensor fed from the RTDE stream of `peer` at `rate_hz` (the negotiated RTDE rate).
    pub fn new(peer: impl Into<String>, rate_hz: f64) -> Self {
        Self {
            peer: peer.into(),
            rate_hz,
            latest: None,
            fault: None,
            repeats: 0,
        }
    }

    /// Takes one state package's `ft_raw_wrench`, which arrived at `arrival`.
    pub fn push(&mut self, ft_raw_wrench: [f64; 6], arrival: Instant) {
        if self.fault.is_some() {
            return;
        }
        for (k, v) in ft_raw_wrench.iter().enumerate() {
            let (limit, unit) = if k < 3 {
                (RTDE_MAX_ABS_FORCE_N, "N")
            } else {
                (RTDE_MAX_ABS_TORQUE_NM, "N·m")
            };
            if !v.is_finite() || v.abs() > limit {
                self.fault = Some(SensorError::Invalid {
                    sensor: Self::KIND,
                    detail: format!(
                        "ft_raw_wrench[{k}] = {v} {unit} from {} (not a reading: limit ±{limit} {unit})",
                        self.peer
                    ),
                });
                return;
            }
        }
        match &mut self.latest {
            Some(last)
                if last
                    .wrench_in_sensor
                    .iter()
                    .zip(&ft_raw_wrench)
                    .all(|(a, b)| a.to_bits() == b.to_bits()) =>
            {
                self.repeats += 1;
            }
            _ => {
                let sequence = self.latest.map_or(1, |r| r.sequence + 1);
                self.latest = Some(FtReading {
                    wrench_in_sensor: ft_raw_wrench,
                    received: arrival,
                    sequence,
                });
            }
        }
    }

    /// Packages whose `ft_raw_wrench` repeated the previous one bit for bit.
    pub fn repeats(&self) -> u64 {
        self.repeats
    }
}

impl WristSensor for RtdeFtSensor {
    fn info(&self) -> SensorInfo {
        SensorInfo {
            kind: Self::KIND,
            peer: self.peer.clone(),
            frame: "tool flange (the e-Series sensor is built into the flange) [unverified, see docs/sensors.md]",
            nominal_rate_hz: self.rate_hz,
        }
    }

    fn latest(&mut self) -> Result<FtReading, SensorError> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        self.latest
            .ok_or(SensorError::NoReading { sensor: Self::KIND })
    }

    /// Not over RTDE: the controller's `zero_ftsensor()` is a URScript call, and whether it
    /// changes `ft_raw_wrench` is not confirmed (docs/sensors.md).
    fn bias(&mut self) -> Result<(), SensorError> {
        Err(SensorError::Unsupported {
            sensor: Self::KIND,
            what: "bias (zero_ftsensor() is a URScript call, not an RTDE one)",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn rtde_sensor_keeps_the_time_a_value_first_arrived_while_it_repeats() {
        let t0 = Instant::now();
        let mut s = RtdeFtSensor::new("ctl:30004", 500.0);
        assert!(matches!(s.latest(), Err(SensorError::NoReading { .. })));
        let w = [0.1, -0.2, 9.8, 0.01, 0.02, -0.03];
        s.push(w, t0);
        for k in 1..=5 {
            s.push(w, t0 + Duration::from_millis(2 * k));
        }
        let r = s.latest().expect("reading");
        assert_eq!((r.received, r.sequence, s.repeats()), (t0, 1, 5));
        // One bit of difference is a new reading.
        let mut w2 = w;
        w2[5] = f64::from_bits(w[5].to_bits() + 1);
        let t1 = t0 + Duration::from_millis(12);
        s.push(w2, t1);
        let r = s.latest().expect("reading");
        assert_eq!((r.received, r.sequence, r.wrench_in_sensor), (t1, 2, w2));
    }

    #[test]
    fn rtde_sensor_refuses_nan_and_absurd_values_for_good() {
        for (k, bad) in [(2, f64::NAN), (0, f64::INFINITY), (4, 1e6)] {
            let mut s = RtdeFtSensor::new("ctl:30004", 500.0);
            s.push([0.0; 6], Instant::now());
            let mut w = [0.0; 6];
            w[k] = bad;
            s.push(w, Instant::now());
            // A good value afterwards does not clear the fault.
            s.push([1.0; 6], Instant::now());
            let e = s.latest().expect_err("fault").to_string();
            assert!(
                e.contains("ur-ft") && e.contains(&format!("ft_raw_wrench[{k}]")),
                "{e}"
            );
        }
        let mut s = RtdeFtSensor::new("ctl:30004", 500.0);
        assert!(
            s.bias()
                .expect_err("no bias")
                .to_string()
                .contains("not supported")
        );
    }
}
