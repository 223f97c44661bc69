//! The values RTDE carries: protocol and controller versions, text-message levels, the data
//! types of recipe fields with their setup-reply spellings, and field values with their
//! big-endian wire form (RTDE guide, "Data types"). Every multi-byte field is big-endian; a
//! vector is its components in order.

use crate::bytes::Reader;
use crate::error::DecodeError;

/// Values of the `runtime_state` output (RTDE guide, output table; ur_rtde
/// `rtde_control_interface.h`): whether a program runs on the controller.
pub mod runtime_state {
    /// No program running.
    pub const STOPPED: u32 = 1;
    /// A program runs.
    pub const PLAYING: u32 = 2;
}

/// The RTDE protocol version in force on a connection (v1 until a `V` request is accepted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProtocolVersion {
    /// Version 1: no output frequency, no recipe ids in data packages.
    #[default]
    V1,
    /// Version 2 (CB3 3.4+/e-Series): output frequency and recipe ids.
    V2,
}

impl ProtocolVersion {
    /// The number sent in a `V` request.
    pub fn number(self) -> u16 {
        match self {
            ProtocolVersion::V1 => 1,
            ProtocolVersion::V2 => 2,
        }
    }
}

/// Controller software version, as the `v` reply carries it (`5.12.2.0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ControllerVersion {
    /// Major (3 = CB3, 5 = e-Series).
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Bugfix.
    pub bugfix: u32,
    /// Build.
    pub build: u32,
}

impl ControllerVersion {
    /// The maximum RTDE output rate of this controller, Hz: 500 on e-Series (major ≥ 5),
    /// 125 on CB-series (RTDE guide, "Frequency").
    pub fn max_output_hz(&self) -> f64 {
        if self.major >= 5 { 500.0 } else { 125.0 }
    }
}

impl std::fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{}.{}.{}",
            self.major, self.minor, self.bugfix, self.build
        )
    }
}

/// Severity of a text message (RTDE guide, TEXT_MESSAGE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextLevel {
    /// 0: the sender failed.
    Exception,
    /// 1.
    Error,
    /// 2.
    Warning,
    /// 3.
    Info,
    /// Any other byte value, kept as received.
    Other(u8),
}

impl TextLevel {
    pub(super) fn from_byte(b: u8) -> Self {
        match b {
            0 => TextLevel::Exception,
            1 => TextLevel::Error,
            2 => TextLevel::Warning,
            3 => TextLevel::Info,
            other => TextLevel::Other(other),
        }
    }
    pub(super) fn to_byte(self) -> u8 {
        match self {
            TextLevel::Exception => 0,
            TextLevel::Error => 1,
            TextLevel::Warning => 2,
            TextLevel::Info => 3,
            TextLevel::Other(b) => b,
        }
    }
}

/// A `M` text message. In v2 it carries a source; v1 (controller → client) has none.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// The message text.
    pub message: String,
    /// Who sent it (v2 only; `None` encodes the v1 layout `u8 level` + message).
    pub source: Option<String>,
    /// Severity.
    pub level: TextLevel,
}

/// The data types of RTDE fields, with the exact spellings of setup replies (guide, "Data types").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// 1 byte, 0 = false.
    Bool,
    /// 1 byte.
    Uint8,
    /// 4 bytes.
    Uint32,
    /// 8 bytes.
    Uint64,
    /// 4 bytes, two's complement.
    Int32,
    /// 8-byte IEEE 754.
    Double,
    /// 3 doubles.
    Vector3d,
    /// 6 doubles.
    Vector6d,
    /// 6 × INT32.
    Vector6Int32,
    /// 6 × UINT32.
    Vector6Uint32,
}

impl DataType {
    /// Size on the wire, bytes.
    pub fn size(self) -> usize {
        match self {
            DataType::Bool | DataType::Uint8 => 1,
            DataType::Uint32 | DataType::Int32 => 4,
            DataType::Uint64 | DataType::Double => 8,
            DataType::Vector3d | DataType::Vector6Int32 | DataType::Vector6Uint32 => 24,
            DataType::Vector6d => 48,
        }
    }

    /// The spelling used in setup replies.
    pub fn name(self) -> &'static str {
        match self {
            DataType::Bool => "BOOL",
            DataType::Uint8 => "UINT8",
            DataType::Uint32 => "UINT32",
            DataType::Uint64 => "UINT64",
            DataType::Int32 => "INT32",
            DataType::Double => "DOUBLE",
            DataType::Vector3d => "VECTOR3D",
            DataType::Vector6d => "VECTOR6D",
            DataType::Vector6Int32 => "VECTOR6INT32",
            DataType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// Parses a reply spelling (`"VECTOR6D"`); `None` for anything else.
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "BOOL" => DataType::Bool,
            "UINT8" => DataType::Uint8,
            "UINT32" => DataType::Uint32,
            "UINT64" => DataType::Uint64,
            "INT32" => DataType::Int32,
            "DOUBLE" => DataType::Double,
            "VECTOR3D" => DataType::Vector3d,
            "VECTOR6D" => DataType::Vector6d,
            "VECTOR6INT32" => DataType::Vector6Int32,
            "VECTOR6UINT32" => DataType::Vector6Uint32,
            _ => return None,
        })
    }

    /// The value of this type with every component zero (what an unmodelled field reads).
    pub fn zero(self) -> Value {
        match self {
            DataType::Bool => Value::Bool(false),
            DataType::Uint8 => Value::Uint8(0),
            DataType::Uint32 => Value::Uint32(0),
            DataType::Uint64 => Value::Uint64(0),
            DataType::Int32 => Value::Int32(0),
            DataType::Double => Value::Double(0.0),
            DataType::Vector3d => Value::Vector3d([0.0; 3]),
            DataType::Vector6d => Value::Vector6d([0.0; 6]),
            DataType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            DataType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }
}

/// One entry of a setup reply: a field's type, or why the controller refused it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FieldType {
    /// The field exists and has this type.
    Known(DataType),
    /// `NOT_FOUND`: the controller has no such variable (the whole recipe is rejected).
    NotFound,
    /// `IN_USE`: another live connection owns this input.
    InUse,
}

impl FieldType {
    /// The reply spelling.
    pub fn name(self) -> &'static str {
        match self {
            FieldType::Known(t) => t.name(),
            FieldType::NotFound => "NOT_FOUND",
            FieldType::InUse => "IN_USE",
        }
    }

    /// Parses a reply spelling.
    pub fn from_name(name: &str) -> Result<Self, DecodeError> {
        match name {
            "NOT_FOUND" => Ok(FieldType::NotFound),
            "IN_USE" => Ok(FieldType::InUse),
            other => DataType::from_name(other)
                .map(FieldType::Known)
                .ok_or_else(|| DecodeError::UnknownDataType {
                    name: other.to_string(),
                }),
        }
    }
}

/// One field value of a data package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// BOOL.
    Bool(bool),
    /// UINT8.
    Uint8(u8),
    /// UINT32.
    Uint32(u32),
    /// UINT64.
    Uint64(u64),
    /// INT32.
    Int32(i32),
    /// DOUBLE.
    Double(f64),
    /// VECTOR3D.
    Vector3d([f64; 3]),
    /// VECTOR6D.
    Vector6d([f64; 6]),
    /// VECTOR6INT32.
    Vector6Int32([i32; 6]),
    /// VECTOR6UINT32.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The data type of this value.
    pub fn data_type(&self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Bool,
            Value::Uint8(_) => DataType::Uint8,
            Value::Uint32(_) => DataType::Uint32,
            Value::Uint64(_) => DataType::Uint64,
            Value::Int32(_) => DataType::Int32,
            Value::Double(_) => DataType::Double,
            Value::Vector3d(_) => DataType::Vector3d,
            Value::Vector6d(_) => DataType::Vector6d,
            Value::Vector6Int32(_) => DataType::Vector6Int32,
            Value::Vector6Uint32(_) => DataType::Vector6Uint32,
        }
    }

    /// Appends the big-endian wire form.
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Decodes one value of type `data_type` from the front of `bytes` (which must hold at
    /// least `data_type.size()` bytes; the caller checks).
    pub(super) fn decode_exact(data_type: DataType, bytes: &[u8]) -> Value {
        let mut r = Reader::new(bytes, "RTDE value");
        // Sizes were checked by the caller, so these reads cannot fail; fall back to zero to
        // stay panic-free regardless.
        let v = (|| -> Result<Value, DecodeError> {
            Ok(match data_type {
                DataType::Bool => Value::Bool(r.u8()? != 0),
                DataType::Uint8 => Value::Uint8(r.u8()?),
                DataType::Uint32 => Value::Uint32(r.u32()?),
                DataType::Uint64 => Value::Uint64(r.u64()?),
                DataType::Int32 => Value::Int32(r.u32()? as i32),
                DataType::Double => Value::Double(r.f64()?),
                DataType::Vector3d => Value::Vector3d([r.f64()?, r.f64()?, r.f64()?]),
                DataType::Vector6d => {
                    Value::Vector6d([r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?])
                }
                DataType::Vector6Int32 => {
                    let mut a = [0i32; 6];
                    for x in &mut a {
                        *x = r.u32()? as i32;
                    }
                    Value::Vector6Int32(a)
                }
                DataType::Vector6Uint32 => {
                    let mut a = [0u32; 6];
                    for x in &mut a {
                        *x = r.u32()?;
                    }
                    Value::Vector6Uint32(a)
                }
            })
        })();
        v.unwrap_or_else(|_| data_type.zero())
    }

    /// As a double, if this is a DOUBLE.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(v) => Some(*v),
            _ => None,
        }
    }
    /// As an i32, if this is an INT32.
    pub fn as_i32(&self) -> Option<i32> {
        match self {
            Value::Int32(v) => Some(*v),
            _ => None,
        }
    }
    /// As a u32, if this is a UINT32.
    pub fn as_u32(&self) -> Option<u32> {
        match self {
            Value::Uint32(v) => Some(*v),
            _ => None,
        }
    }
    /// As six doubles, if this is a VECTOR6D.
    pub fn as_vector6d(&self) -> Option<[f64; 6]> {
        match self {
            Value::Vector6d(v) => Some(*v),
            _ => None,
        }
    }
}
