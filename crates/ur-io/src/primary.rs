//! The primary/secondary client interface (TCP 30001/30002): the messages a controller pushes
//! to every client, sans-I/O.
//!
//! Two messages are modelled (docs/protocols.md §5), the subset urx reads:
//! - the **version message** (type 20, robot-message type 3), sent once on connect;
//! - the **robot state** (type 16) at 10 Hz, with the robot-mode (0), joint (1),
//!   cartesian-info (4) and masterboard (3) sub-packages in their CB3.2+/e-Series layouts.
//!
//! Every field is big-endian; each package starts with `i32 size` (header included) and
//! `u8 type`. urx tells the software version from the robot-mode sub-package's size, 46 bytes
//! meaning 3.2 or later, so that is the size encoded here.

use crate::bytes::Reader;
use crate::error::DecodeError;

/// Package types.
pub mod package_type {
    /// Robot state, sub-packages inside.
    pub const ROBOT_STATE: u8 = 16;
    /// Robot message (version, text, errors…).
    pub const ROBOT_MESSAGE: u8 = 20;
}

/// Sub-package types of the robot state.
pub mod sub_type {
    /// Robot mode data.
    pub const ROBOT_MODE: u8 = 0;
    /// Joint data.
    pub const JOINT: u8 = 1;
    /// Masterboard data.
    pub const MASTERBOARD: u8 = 3;
    /// Cartesian info.
    pub const CARTESIAN: u8 = 4;
}

/// Robot-message type of the version message.
pub const VERSION_MESSAGE: u8 = 3;

/// Robot mode `RUNNING` on the primary interface (3.0+).
pub const ROBOT_MODE_RUNNING: i8 = 7;

/// Joint mode `RUNNING` (URCL `datatypes.h`).
pub const JOINT_MODE_RUNNING: u8 = 253;

/// The version message, once per connection.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionMessage {
    /// Controller time, ms.
    pub timestamp_ms: u64,
    /// Message source (-2 on a real controller: the robot controller).
    pub source: i8,
    /// "URControl".
    pub project_name: String,
    /// Major version.
    pub major: u8,
    /// Minor version.
    pub minor: u8,
    /// Bug-fix version.
    pub bugfix: i32,
    /// Build number.
    pub build: i32,
    /// Build date, free text (the rest of the package).
    pub build_date: String,
}

/// Robot-mode data (sub-package 0), the 3.2+ layout (46 bytes with its header).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotModeData {
    /// Controller time, µs.
    pub timestamp_us: u64,
    /// The arm is connected.
    pub connected: bool,
    /// A real robot (not simulation) is enabled.
    pub real_robot_enabled: bool,
    /// The arm is powered.
    pub power_on: bool,
    /// Emergency stop.
    pub emergency_stopped: bool,
    /// Protective stop.
    pub protective_stopped: bool,
    /// A program runs.
    pub program_running: bool,
    /// The program is paused.
    pub program_paused: bool,
    /// Robot mode (7 = running).
    pub robot_mode: i8,
    /// Control mode (0 = position).
    pub control_mode: u8,
    /// Target speed fraction (the speed slider).
    pub target_speed_fraction: f64,
    /// Speed scaling.
    pub speed_scaling: f64,
    /// Target speed fraction limit.
    pub target_speed_fraction_limit: f64,
}

/// Joint data (sub-package 1): six joints of `q, q_target, qd (f64), I, V, T_motor,
/// T_micro (f32), mode (u8)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointData {
    /// Actual joint positions, rad.
    pub q_actual: [f64; 6],
    /// Target joint positions, rad.
    pub q_target: [f64; 6],
    /// Actual joint speeds, rad/s.
    pub qd_actual: [f64; 6],
    /// Currents, A.
    pub current: [f32; 6],
    /// Voltages, V.
    pub voltage: [f32; 6],
    /// Motor temperatures, °C.
    pub motor_temperature: [f32; 6],
    /// Micro-controller temperatures, °C.
    pub micro_temperature: [f32; 6],
    /// Joint modes (253 = running).
    pub mode: [u8; 6],
}

/// Masterboard data (sub-package 3), 3.0+ layout (68 bytes with its header).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MasterboardData {
    /// Digital input bits.
    pub digital_inputs: i32,
    /// Digital output bits.
    pub digital_outputs: i32,
    /// Analog input ranges.
    pub analog_input_range: [i8; 2],
    /// Analog inputs.
    pub analog_input: [f64; 2],
    /// Analog output domains.
    pub analog_output_domain: [i8; 2],
    /// Analog outputs.
    pub analog_output: [f64; 2],
    /// Board temperature, °C.
    pub board_temperature: f32,
    /// Robot voltage, V (48 V bus).
    pub robot_voltage: f32,
    /// Robot current, A.
    pub robot_current: f32,
    /// I/O current, A.
    pub io_current: f32,
    /// Safety mode.
    pub safety_mode: u8,
    /// In reduced mode.
    pub in_reduced_mode: u8,
    /// Euromap67 interface installed.
    pub euromap67_installed: i8,
}

/// The robot state (type 16) this crate writes and reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Sub-package 0.
    pub mode: RobotModeData,
    /// Sub-package 1.
    pub joints: JointData,
    /// Sub-package 4: TCP pose (x, y, z, rx, ry, rz), m and rotation vector.
    pub tcp_pose: [f64; 6],
    /// Sub-package 4: TCP offset from the flange.
    pub tcp_offset: [f64; 6],
    /// Sub-package 3.
    pub masterboard: MasterboardData,
}

fn package(out: &mut Vec<u8>, kind: u8, body: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    out.push(kind);
    body(out);
    let size = (out.len() - start) as i32;
    out[start..start + 4].copy_from_slice(&size.to_be_bytes());
}

impl VersionMessage {
    /// Appends the whole package.
    pub fn encode(&self, out: &mut Vec<u8>) {
        package(out, package_type::ROBOT_MESSAGE, |o| {
            o.extend_from_slice(&self.timestamp_ms.to_be_bytes());
            o.push(self.source as u8);
            o.push(VERSION_MESSAGE);
            let name = &self.project_name.as_bytes()[..self.project_name.len().min(127)];
            o.push(name.len() as u8);
            o.extend_from_slice(name);
            o.push(self.major);
            o.push(self.minor);
            o.extend_from_slice(&self.bugfix.to_be_bytes());
            o.extend_from_slice(&self.build.to_be_bytes());
            o.extend_from_slice(self.build_date.as_bytes());
        });
    }

    /// Decodes exactly one whole package.
    pub fn decode(frame: &[u8]) -> Result<Self, DecodeError> {
        let body = split(
            frame,
            package_type::ROBOT_MESSAGE,
            "primary version message",
        )?;
        let mut r = Reader::new(body, "primary version message");
        let timestamp_ms = r.u64()?;
        let source = r.u8()? as i8;
        let kind = r.u8()?;
        if kind != VERSION_MESSAGE {
            return Err(DecodeError::UnknownType {
                what: "primary robot message",
                code: u32::from(kind),
            });
        }
        let n = usize::from(r.u8()?);
        let project_name = r.string(n)?;
        let major = r.u8()?;
        let minor = r.u8()?;
        let bugfix = r.u32()? as i32;
        let build = r.u32()? as i32;
        let rest = r.remaining();
        let build_date = r.string(rest)?;
        Ok(Self {
            timestamp_ms,
            source,
            project_name,
            major,
            minor,
            bugfix,
            build,
            build_date,
        })
    }
}

impl RobotState {
    /// Appends the whole package: robot mode, joints, cartesian info, masterboard.
    pub fn encode(&self, out: &mut Vec<u8>) {
        package(out, package_type::ROBOT_STATE, |o| {
            let m = &self.mode;
            package(o, sub_type::ROBOT_MODE, |o| {
                o.extend_from_slice(&m.timestamp_us.to_be_bytes());
                for b in [
                    m.connected,
                    m.real_robot_enabled,
                    m.power_on,
                    m.emergency_stopped,
                    m.protective_stopped,
                    m.program_running,
                    m.program_paused,
                ] {
                    o.push(u8::from(b));
                }
                o.push(m.robot_mode as u8);
                o.push(m.control_mode);
                for v in [
                    m.target_speed_fraction,
                    m.speed_scaling,
                    m.target_speed_fraction_limit,
                ] {
                    o.extend_from_slice(&v.to_be_bytes());
                }
            });
            let j = &self.joints;
            package(o, sub_type::JOINT, |o| {
                for i in 0..6 {
                    for v in [j.q_actual[i], j.q_target[i], j.qd_actual[i]] {
                        o.extend_from_slice(&v.to_be_bytes());
                    }
                    for v in [
                        j.current[i],
                        j.voltage[i],
                        j.motor_temperature[i],
                        j.micro_temperature[i],
                    ] {
                        o.extend_from_slice(&v.to_be_bytes());
                    }
                    o.push(j.mode[i]);
                }
            });
            package(o, sub_type::CARTESIAN, |o| {
                for v in self.tcp_pose.iter().chain(&self.tcp_offset) {
                    o.extend_from_slice(&v.to_be_bytes());
                }
            });
            let b = &self.masterboard;
            package(o, sub_type::MASTERBOARD, |o| {
                o.extend_from_slice(&b.digital_inputs.to_be_bytes());
                o.extend_from_slice(&b.digital_outputs.to_be_bytes());
                o.extend(b.analog_input_range.map(|v| v as u8));
                for v in b.analog_input {
                    o.extend_from_slice(&v.to_be_bytes());
                }
                o.extend(b.analog_output_domain.map(|v| v as u8));
                for v in b.analog_output {
                    o.extend_from_slice(&v.to_be_bytes());
                }
                for v in [
                    b.board_temperature,
                    b.robot_voltage,
                    b.robot_current,
                    b.io_current,
                ] {
                    o.extend_from_slice(&v.to_be_bytes());
                }
                o.push(b.safety_mode);
                o.push(b.in_reduced_mode);
                o.push(b.euromap67_installed as u8);
            });
        });
    }

    /// Decodes exactly one whole robot-state package. Sub-packages it does not model are
    /// skipped by their size; the four it writes must all be there.
    pub fn decode(frame: &[u8]) -> Result<Self, DecodeError> {
        const WHAT: &str = "primary robot state";
        let mut body = split(frame, package_type::ROBOT_STATE, WHAT)?;
        let (mut mode, mut joints, mut cart, mut board) = (None, None, None, None);
        while !body.is_empty() {
            let (sub, rest) = next_sub(body)?;
            body = rest;
            let kind = sub[4];
            let mut r = Reader::new(&sub[5..], WHAT);
            match kind {
                sub_type::ROBOT_MODE => {
                    let timestamp_us = r.u64()?;
                    let mut b = [false; 7];
                    for v in &mut b {
                        *v = r.u8()? != 0;
                    }
                    mode = Some(RobotModeData {
                        timestamp_us,
                        connected: b[0],
                        real_robot_enabled: b[1],
                        power_on: b[2],
                        emergency_stopped: b[3],
                        protective_stopped: b[4],
                        program_running: b[5],
                        program_paused: b[6],
                        robot_mode: r.u8()? as i8,
                        control_mode: r.u8()?,
                        target_speed_fraction: r.f64()?,
                        speed_scaling: r.f64()?,
                        target_speed_fraction_limit: r.f64()?,
                    });
                }
                sub_type::JOINT => {
                    let mut j = JointData::default();
                    for i in 0..6 {
                        j.q_actual[i] = r.f64()?;
                        j.q_target[i] = r.f64()?;
                        j.qd_actual[i] = r.f64()?;
                        j.current[i] = f32::from_bits(r.u32()?);
                        j.voltage[i] = f32::from_bits(r.u32()?);
                        j.motor_temperature[i] = f32::from_bits(r.u32()?);
                        j.micro_temperature[i] = f32::from_bits(r.u32()?);
                        j.mode[i] = r.u8()?;
                    }
                    joints = Some(j);
                }
                sub_type::CARTESIAN => {
                    let mut v = [0.0; 12];
                    for x in &mut v {
                        *x = r.f64()?;
                    }
                    cart = Some(v);
                }
                sub_type::MASTERBOARD => {
                    let digital_inputs = r.u32()? as i32;
                    let digital_outputs = r.u32()? as i32;
                    let analog_input_range = [r.u8()? as i8, r.u8()? as i8];
                    let analog_input = [r.f64()?, r.f64()?];
                    let analog_output_domain = [r.u8()? as i8, r.u8()? as i8];
                    let analog_output = [r.f64()?, r.f64()?];
                    let mut f = [0.0f32; 4];
                    for x in &mut f {
                        *x = f32::from_bits(r.u32()?);
                    }
                    board = Some(MasterboardData {
                        digital_inputs,
                        digital_outputs,
                        analog_input_range,
                        analog_input,
                        analog_output_domain,
                        analog_output,
                        board_temperature: f[0],
                        robot_voltage: f[1],
                        robot_current: f[2],
                        io_current: f[3],
                        safety_mode: r.u8()?,
                        in_reduced_mode: r.u8()?,
                        euromap67_installed: r.u8()? as i8,
                    });
                }
                _ => {}
            }
        }
        let missing = |name: &str| DecodeError::BadHeader {
            what: WHAT,
            detail: format!("no {name} sub-package"),
        };
        let cart = cart.ok_or_else(|| missing("cartesian-info"))?;
        Ok(Self {
            mode: mode.ok_or_else(|| missing("robot-mode"))?,
            joints: joints.ok_or_else(|| missing("joint"))?,
            tcp_pose: std::array::from_fn(|i| cart[i]),
            tcp_offset: std::array::from_fn(|i| cart[6 + i]),
            masterboard: board.ok_or_else(|| missing("masterboard"))?,
        })
    }
}

/// Checks a whole package's size and type and returns its body.
fn split<'a>(frame: &'a [u8], kind: u8, what: &'static str) -> Result<&'a [u8], DecodeError> {
    let (sub, rest) = next_sub(frame).map_err(|e| match e {
        DecodeError::Truncated { expected, got, .. } => DecodeError::Truncated {
            what,
            expected,
            got,
        },
        other => other,
    })?;
    if !rest.is_empty() {
        return Err(DecodeError::WrongLength {
            what,
            expected: sub.len(),
            got: frame.len(),
        });
    }
    if sub[4] != kind {
        return Err(DecodeError::UnknownType {
            what,
            code: u32::from(sub[4]),
        });
    }
    Ok(&sub[5..])
}

/// The next `i32 size, u8 type, body` package and what follows it.
fn next_sub(bytes: &[u8]) -> Result<(&[u8], &[u8]), DecodeError> {
    const WHAT: &str = "primary package";
    if bytes.len() < 5 {
        return Err(DecodeError::Truncated {
            what: WHAT,
            expected: 5,
            got: bytes.len(),
        });
    }
    let size = i32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
    let size = usize::try_from(size)
        .ok()
        .filter(|s| *s >= 5)
        .ok_or_else(|| DecodeError::BadHeader {
            what: WHAT,
            detail: format!("size {size} is below the 5-byte header"),
        })?;
    if bytes.len() < size {
        return Err(DecodeError::Truncated {
            what: WHAT,
            expected: size,
            got: bytes.len(),
        });
    }
    Ok(bytes.split_at(size))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> RobotState {
        RobotState {
            mode: RobotModeData {
                timestamp_us: 40_000_000,
                connected: true,
                real_robot_enabled: true,
                power_on: true,
                emergency_stopped: false,
                protective_stopped: false,
                program_running: true,
                program_paused: false,
                robot_mode: ROBOT_MODE_RUNNING,
                control_mode: 0,
                target_speed_fraction: 1.0,
                speed_scaling: 1.0,
                target_speed_fraction_limit: 1.0,
            },
            joints: JointData {
                q_actual: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                q_target: [0.0; 6],
                qd_actual: [0.0; 6],
                current: [0.5; 6],
                voltage: [48.0; 6],
                motor_temperature: [30.0; 6],
                micro_temperature: [35.0; 6],
                mode: [JOINT_MODE_RUNNING; 6],
            },
            tcp_pose: [0.4, -0.1, 0.3, 0.0, 3.0, 0.0],
            tcp_offset: [0.0; 6],
            masterboard: MasterboardData {
                robot_voltage: 48.0,
                ..Default::default()
            },
        }
    }

    #[test]
    fn robot_state_has_urx_sizes_and_round_trips() {
        let mut out = Vec::new();
        state().encode(&mut out);
        // 5 + robot mode 46 + joints 251 + cartesian 101 + masterboard 68 (docs/protocols.md §5).
        assert_eq!(out.len(), 5 + 46 + 251 + 101 + 68);
        assert_eq!(&out[..5], &[0, 0, 1, 215, 16], "size 471, type 16");
        // The robot-mode sub-package: size 46, type 0, then the µs timestamp.
        assert_eq!(&out[5..10], &[0, 0, 0, 46, 0]);
        assert_eq!(&out[10..18], &40_000_000u64.to_be_bytes());
        assert_eq!(out[10 + 8 + 7], 7, "robot mode RUNNING after the 7 flags");
        // The cartesian sub-package starts after robot mode and joints.
        let c = 5 + 46 + 251;
        assert_eq!(&out[c..c + 5], &[0, 0, 0, 101, 4]);
        assert_eq!(&out[c + 5..c + 13], &0.4f64.to_be_bytes());
        assert_eq!(RobotState::decode(&out), Ok(state()));
    }

    #[test]
    fn version_message_round_trips() {
        let v = VersionMessage {
            timestamp_ms: 1,
            source: -2,
            project_name: "URControl".into(),
            major: 5,
            minor: 12,
            bugfix: 2,
            build: 1_101_534,
            build_date: "12-12-2026, 12:00:00".into(),
        };
        let mut out = Vec::new();
        v.encode(&mut out);
        assert_eq!(out[4], 20);
        assert_eq!(&out[5..13], &1u64.to_be_bytes());
        assert_eq!(
            &out[13..16],
            &[0xFE, 3, 9],
            "source -2, type 3, name length"
        );
        assert_eq!(VersionMessage::decode(&out), Ok(v));
    }

    #[test]
    fn bad_packages_are_errors_that_name_the_problem() {
        let mut out = Vec::new();
        state().encode(&mut out);
        assert!(matches!(
            RobotState::decode(&out[..100]),
            Err(DecodeError::Truncated { .. })
        ));
        let mut small = out.clone();
        small[3] = 2;
        small[2] = 0;
        assert!(matches!(
            RobotState::decode(&small),
            Err(DecodeError::BadHeader { .. })
        ));
        let mut wrong = out.clone();
        wrong[4] = 20;
        assert!(matches!(
            RobotState::decode(&wrong),
            Err(DecodeError::UnknownType { code: 20, .. })
        ));
        // Without its cartesian sub-package the state is refused, by name.
        let c = 5 + 46 + 251;
        let mut cut: Vec<u8> = out[..c].iter().chain(&out[c + 101..]).copied().collect();
        let size = cut.len() as i32;
        cut[..4].copy_from_slice(&size.to_be_bytes());
        let err = RobotState::decode(&cut).expect_err("missing sub-package");
        assert!(err.to_string().contains("cartesian"), "{err}");
    }
}
