//! The RTDE recipes of peghole's control program and one state package decoded.
//!
//! Outputs: the state the loop checks every cycle (pose, robot and safety mode, the program's
//! runtime state), plus `ft_raw_wrench` when the e-Series sensor is the wrist sensor. Inputs:
//! the registers the uploaded program reads ([`peghole_ur_io::script::control_program`]):
//! mode, a counter, the `speedl` twist and its acceleration (docs/protocols.md).

use std::time::Instant;

use peghole_ur_io::ClientError;
use peghole_ur_io::rtde::{DataPackage, Recipe, Value};
use peghole_ur_io::script::{self, ControlMode};

/// Output variables, in recipe order; [`FT_RAW_WRENCH`] follows them with the e-Series sensor.
pub(super) const OUTPUTS: [&str; 8] = [
    "timestamp",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "safety_status_bits",
    "runtime_state",
    "output_int_register_24",
    "output_int_register_25",
];

/// The e-Series sensor's raw wrench (RTDE guide: uncompensated, PolyScope 5.9+).
pub(super) const FT_RAW_WRENCH: &str = "ft_raw_wrench";

/// Input variables, in recipe order: mode, counter, xd (6), a.
pub(super) fn input_names() -> Vec<String> {
    let mut v = vec![
        format!("input_int_register_{}", script::MODE_REGISTER),
        format!("input_int_register_{}", script::COUNTER_REGISTER),
    ];
    v.extend((0..6).map(|i| format!("input_double_register_{}", script::XD_REGISTER + i)));
    v.push(format!("input_double_register_{}", script::ACCEL_REGISTER));
    v
}

/// Why a state package could not be read.
#[derive(Debug, thiserror::Error)]
enum StateError {
    /// The payload does not match the recipe.
    #[error(transparent)]
    Decode(#[from] peghole_ur_io::DecodeError),
    /// A field decoded to another type than the recipe's.
    #[error("RTDE field {field} has the wrong type")]
    WrongType {
        /// The output variable.
        field: &'static str,
    },
}

/// One decoded RTDE state package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RobotState {
    /// When the package was read off the socket.
    pub(super) arrival: Instant,
    /// The controller's `timestamp`, s since its start.
    pub(super) timestamp_s: f64,
    /// `actual_TCP_pose`: position (m) and rotation vector (rad) in the base frame.
    pub(super) tcp_pose: [f64; 6],
    /// `robot_mode` code (docs/protocols.md §1.6).
    pub(super) robot_mode: i32,
    /// `safety_mode` code (docs/protocols.md §1.6).
    pub(super) safety_mode: i32,
    /// `runtime_state`: whether the uploaded program is playing.
    pub(super) runtime_state: u32,
    /// `ft_raw_wrench`, when the recipe has it.
    pub(super) ft_raw_wrench: Option<[f64; 6]>,
}

impl RobotState {
    /// Decodes `payload` against the output `recipe`; a payload that does not fit it is the
    /// peer's fault, reported as the client error a read from `peer` would give.
    pub(super) fn decode(
        recipe: &Recipe,
        payload: &[u8],
        arrival: Instant,
        peer: &str,
    ) -> Result<Self, ClientError> {
        Self::decode_fields(recipe, payload, arrival).map_err(|e| match e {
            StateError::Decode(source) => ClientError::Decode {
                peer: peer.to_owned(),
                source,
            },
            e @ StateError::WrongType { .. } => ClientError::Protocol {
                peer: peer.to_owned(),
                detail: e.to_string(),
            },
        })
    }

    fn decode_fields(
        recipe: &Recipe,
        payload: &[u8],
        arrival: Instant,
    ) -> Result<Self, StateError> {
        let v = recipe.decode(payload)?;
        let bad = |field: &'static str| StateError::WrongType { field };
        Ok(Self {
            arrival,
            timestamp_s: v[0].as_f64().ok_or_else(|| bad("timestamp"))?,
            tcp_pose: v[1].as_vector6d().ok_or_else(|| bad("actual_TCP_pose"))?,
            robot_mode: v[2].as_i32().ok_or_else(|| bad("robot_mode"))?,
            safety_mode: v[3].as_i32().ok_or_else(|| bad("safety_mode"))?,
            runtime_state: v[5].as_u32().ok_or_else(|| bad("runtime_state"))?,
            ft_raw_wrench: match v.get(OUTPUTS.len()) {
                Some(w) => Some(w.as_vector6d().ok_or_else(|| bad(FT_RAW_WRENCH))?),
                None => None,
            },
        })
    }
}

/// The input package for `mode` with the twist `xd` (m/s, rad/s, base frame) and the
/// acceleration `a` (m/s²).
pub(super) fn inputs(
    recipe: &Recipe,
    mode: ControlMode,
    counter: i32,
    xd: [f64; 6],
    a: f64,
) -> DataPackage {
    let mut values = vec![Value::Int32(mode.code()), Value::Int32(counter)];
    values.extend(xd.iter().map(|v| Value::Double(*v)));
    values.push(Value::Double(a));
    // The recipe is ours (input_names), so the values always fit it.
    recipe.encode(&values).unwrap_or(DataPackage {
        recipe_id: Some(recipe.id),
        payload: Vec::new(),
    })
}
