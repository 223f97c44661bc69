//! RTDE (Real-Time Data Exchange, TCP 30004): sans-I/O codec.
//!
//! Framing (RTDE guide, "Protocol"): every package is `u16 size` (whole package, header
//! included), `u8 type` (an ASCII letter), then `size − 3` payload bytes, big-endian. The same
//! letter means a request when the client sends it and a reply when the controller sends it, so
//! there are two message enums, [`Request`] (client → controller) and [`Reply`]
//! (controller → client). The payload of `O`, `U` and `M` depends on the negotiated protocol
//! version, so decoders take a [`ProtocolVersion`]; encoders read it off the message itself
//! (`frequency_hz: None` is a v1 `O`, `recipe_id: None` a v1 `U`).
//!
//! Data packages carry values packed in recipe order with no names: a [`Recipe`] (names and
//! their [`DataType`]s, built from a setup reply) turns a payload into [`Value`]s and back.

use crate::error::DecodeError;

/// Bytes of the package header: `u16 size` + `u8 type`.
pub const HEADER_LEN: usize = 3;

/// Package type codes (RTDE guide table; `rtde.py:41-49`).
pub mod package_type {
    /// REQUEST_PROTOCOL_VERSION.
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    /// GET_URCONTROL_VERSION.
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    /// TEXT_MESSAGE.
    pub const TEXT_MESSAGE: u8 = b'M';
    /// DATA_PACKAGE.
    pub const DATA_PACKAGE: u8 = b'U';
    /// CONTROL_PACKAGE_SETUP_OUTPUTS.
    pub const SETUP_OUTPUTS: u8 = b'O';
    /// CONTROL_PACKAGE_SETUP_INPUTS.
    pub const SETUP_INPUTS: u8 = b'I';
    /// CONTROL_PACKAGE_START.
    pub const START: u8 = b'S';
    /// CONTROL_PACKAGE_PAUSE.
    pub const PAUSE: u8 = b'P';
}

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
    fn from_byte(b: u8) -> Self {
        match b {
            0 => TextLevel::Exception,
            1 => TextLevel::Error,
            2 => TextLevel::Warning,
            3 => TextLevel::Info,
            other => TextLevel::Other(other),
        }
    }
    fn to_byte(self) -> u8 {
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
    fn decode_exact(data_type: DataType, bytes: &[u8]) -> Value {
        let mut r = Reader {
            bytes,
            pos: 0,
            what: "RTDE value",
        };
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

/// A client → controller package.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// `V`: ask to speak `version`.
    RequestProtocolVersion {
        /// 1 or 2.
        version: u16,
    },
    /// `v`: ask for the controller version.
    GetUrcontrolVersion,
    /// `O`: set up the output recipe.
    SetupOutputs {
        /// Output rate, Hz (v2); `None` in v1, which has no frequency field.
        frequency_hz: Option<f64>,
        /// Variable names, in recipe order.
        variables: Vec<String>,
    },
    /// `I`: set up an input recipe.
    SetupInputs {
        /// Variable names, in recipe order.
        variables: Vec<String>,
    },
    /// `S`: start streaming outputs.
    Start,
    /// `P`: pause streaming.
    Pause,
    /// `U`: input values for a recipe.
    Data(DataPackage),
    /// `M`: a text message for the controller log.
    Text(TextMessage),
}

/// A controller → client package.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// `V` reply.
    ProtocolVersion {
        /// Whether the requested version was accepted.
        accepted: bool,
    },
    /// `v` reply.
    UrcontrolVersion(ControllerVersion),
    /// `O` reply.
    SetupOutputs {
        /// Recipe id (v2; 0 = rejected); `None` in v1.
        recipe_id: Option<u8>,
        /// One type per requested variable.
        types: Vec<FieldType>,
    },
    /// `I` reply.
    SetupInputs {
        /// Recipe id, 0 = rejected.
        recipe_id: u8,
        /// One type per requested variable.
        types: Vec<FieldType>,
    },
    /// `S` reply.
    Start {
        /// Whether streaming started.
        accepted: bool,
    },
    /// `P` reply.
    Pause {
        /// Whether streaming paused.
        accepted: bool,
    },
    /// `U`: output values for a recipe.
    Data(DataPackage),
    /// `M`: a text message.
    Text(TextMessage),
}

/// A `U` package: a recipe id and the packed values (decode them with [`Recipe::decode`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataPackage {
    /// The recipe the values belong to (v2); `None` in v1.
    pub recipe_id: Option<u8>,
    /// The values, packed in recipe order.
    pub payload: Vec<u8>,
}

/// The size of the package at the front of `buf`, once its header has arrived.
///
/// `Ok(None)`: fewer than 3 bytes so far. Errors when the size field is smaller than the
/// header, which no valid package has (the stream cannot be resynchronised after that).
pub fn frame_len(buf: &[u8]) -> Result<Option<usize>, DecodeError> {
    if buf.len() < HEADER_LEN {
        return Ok(None);
    }
    let size = usize::from(u16::from_be_bytes([buf[0], buf[1]]));
    if size < HEADER_LEN {
        return Err(DecodeError::BadHeader {
            what: "RTDE package",
            detail: format!("size field {size} is smaller than the 3-byte header"),
        });
    }
    Ok(Some(size))
}

/// Splits one whole package off `frame` and checks its size field against the bytes given.
fn split_header(frame: &[u8]) -> Result<(u8, &[u8]), DecodeError> {
    let size = frame_len(frame)?.ok_or(DecodeError::Truncated {
        what: "RTDE header",
        expected: HEADER_LEN,
        got: frame.len(),
    })?;
    if frame.len() < size {
        return Err(DecodeError::Truncated {
            what: "RTDE package",
            expected: size,
            got: frame.len(),
        });
    }
    if frame.len() > size {
        return Err(DecodeError::WrongLength {
            what: "RTDE package",
            expected: size,
            got: frame.len(),
        });
    }
    Ok((frame[2], &frame[HEADER_LEN..]))
}

fn write_package(out: &mut Vec<u8>, package_type: u8, body: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.extend_from_slice(&[0, 0, package_type]);
    body(out);
    // Packages over 65 535 bytes cannot be framed; the names list is capped at 2048 bytes by
    // the guide, so only a caller error gets here. Saturate rather than wrap.
    let size = u16::try_from(out.len() - start).unwrap_or(u16::MAX);
    out[start..start + 2].copy_from_slice(&size.to_be_bytes());
}

fn names_to_text(names: &[String]) -> String {
    names.join(",")
}

/// Splits a comma-separated list, dropping empty items: ur_rtde ends every list with a comma
/// (`src/rtde.cpp:137,156`, docs/protocols.md §1.7 rule 1).
fn split_names(bytes: &[u8], what: &'static str) -> Result<Vec<String>, DecodeError> {
    let text = std::str::from_utf8(bytes).map_err(|e| DecodeError::BadText {
        what,
        detail: e.to_string(),
    })?;
    Ok(text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::to_string)
        .collect())
}

fn parse_types(bytes: &[u8]) -> Result<Vec<FieldType>, DecodeError> {
    split_names(bytes, "RTDE setup reply types")?
        .iter()
        .map(|n| FieldType::from_name(n))
        .collect()
}

fn types_to_text(types: &[FieldType]) -> String {
    types.iter().map(|t| t.name()).collect::<Vec<_>>().join(",")
}

fn exact_body(what: &'static str, body: &[u8], expected: usize) -> Result<(), DecodeError> {
    if body.len() < expected {
        Err(DecodeError::Truncated {
            what,
            expected,
            got: body.len(),
        })
    } else if body.len() > expected {
        Err(DecodeError::WrongLength {
            what,
            expected,
            got: body.len(),
        })
    } else {
        Ok(())
    }
}

fn decode_text(body: &[u8], version: ProtocolVersion) -> Result<TextMessage, DecodeError> {
    let mut r = Reader {
        bytes: body,
        pos: 0,
        what: "RTDE text message",
    };
    match version {
        ProtocolVersion::V2 => {
            let n = usize::from(r.u8()?);
            let message = r.string(n)?;
            let n = usize::from(r.u8()?);
            let source = r.string(n)?;
            let level = TextLevel::from_byte(r.u8()?);
            if r.remaining() != 0 {
                return Err(DecodeError::WrongLength {
                    what: "RTDE text message",
                    expected: body.len() - r.remaining(),
                    got: body.len(),
                });
            }
            Ok(TextMessage {
                message,
                source: Some(source),
                level,
            })
        }
        ProtocolVersion::V1 => {
            let level = TextLevel::from_byte(r.u8()?);
            let message = r.string(r.remaining())?;
            Ok(TextMessage {
                message,
                source: None,
                level,
            })
        }
    }
}

fn encode_text(t: &TextMessage, out: &mut Vec<u8>) {
    match &t.source {
        Some(source) => {
            // v2 length fields are one byte: longer strings are cut at 255 bytes.
            let msg = &t.message.as_bytes()[..t.message.len().min(255)];
            let src = &source.as_bytes()[..source.len().min(255)];
            out.push(msg.len() as u8);
            out.extend_from_slice(msg);
            out.push(src.len() as u8);
            out.extend_from_slice(src);
            out.push(t.level.to_byte());
        }
        None => {
            out.push(t.level.to_byte());
            out.extend_from_slice(t.message.as_bytes());
        }
    }
}

fn decode_data(body: &[u8], version: ProtocolVersion) -> Result<DataPackage, DecodeError> {
    match version {
        ProtocolVersion::V2 => {
            let (&id, rest) = body.split_first().ok_or(DecodeError::Truncated {
                what: "RTDE data package recipe id",
                expected: 1,
                got: 0,
            })?;
            Ok(DataPackage {
                recipe_id: Some(id),
                payload: rest.to_vec(),
            })
        }
        ProtocolVersion::V1 => Ok(DataPackage {
            recipe_id: None,
            payload: body.to_vec(),
        }),
    }
}

fn encode_data(d: &DataPackage, out: &mut Vec<u8>) {
    if let Some(id) = d.recipe_id {
        out.push(id);
    }
    out.extend_from_slice(&d.payload);
}

impl Request {
    /// Decodes exactly one whole package (`frame` = header + payload).
    pub fn decode(frame: &[u8], version: ProtocolVersion) -> Result<Request, DecodeError> {
        use package_type as t;
        let (kind, body) = split_header(frame)?;
        match kind {
            t::REQUEST_PROTOCOL_VERSION => {
                exact_body("RTDE V request", body, 2)?;
                Ok(Request::RequestProtocolVersion {
                    version: u16::from_be_bytes([body[0], body[1]]),
                })
            }
            t::GET_URCONTROL_VERSION => {
                exact_body("RTDE v request", body, 0)?;
                Ok(Request::GetUrcontrolVersion)
            }
            t::SETUP_OUTPUTS => match version {
                ProtocolVersion::V2 => {
                    let mut r = Reader {
                        bytes: body,
                        pos: 0,
                        what: "RTDE O request",
                    };
                    let frequency_hz = r.f64()?;
                    Ok(Request::SetupOutputs {
                        frequency_hz: Some(frequency_hz),
                        variables: split_names(&body[8..], "RTDE O request variables")?,
                    })
                }
                ProtocolVersion::V1 => Ok(Request::SetupOutputs {
                    frequency_hz: None,
                    variables: split_names(body, "RTDE O request variables")?,
                }),
            },
            t::SETUP_INPUTS => Ok(Request::SetupInputs {
                variables: split_names(body, "RTDE I request variables")?,
            }),
            t::START => {
                exact_body("RTDE S request", body, 0)?;
                Ok(Request::Start)
            }
            t::PAUSE => {
                exact_body("RTDE P request", body, 0)?;
                Ok(Request::Pause)
            }
            t::DATA_PACKAGE => Ok(Request::Data(decode_data(body, version)?)),
            t::TEXT_MESSAGE => Ok(Request::Text(decode_text(body, version)?)),
            other => Err(DecodeError::UnknownType {
                what: "RTDE package",
                code: u32::from(other),
            }),
        }
    }

    /// Appends the whole package (header included).
    pub fn encode(&self, out: &mut Vec<u8>) {
        use package_type as t;
        match self {
            Request::RequestProtocolVersion { version } => {
                write_package(out, t::REQUEST_PROTOCOL_VERSION, |o| {
                    o.extend_from_slice(&version.to_be_bytes())
                })
            }
            Request::GetUrcontrolVersion => write_package(out, t::GET_URCONTROL_VERSION, |_| {}),
            Request::SetupOutputs {
                frequency_hz,
                variables,
            } => write_package(out, t::SETUP_OUTPUTS, |o| {
                if let Some(f) = frequency_hz {
                    o.extend_from_slice(&f.to_be_bytes());
                }
                o.extend_from_slice(names_to_text(variables).as_bytes());
            }),
            Request::SetupInputs { variables } => write_package(out, t::SETUP_INPUTS, |o| {
                o.extend_from_slice(names_to_text(variables).as_bytes())
            }),
            Request::Start => write_package(out, t::START, |_| {}),
            Request::Pause => write_package(out, t::PAUSE, |_| {}),
            Request::Data(d) => write_package(out, t::DATA_PACKAGE, |o| encode_data(d, o)),
            Request::Text(m) => write_package(out, t::TEXT_MESSAGE, |o| encode_text(m, o)),
        }
    }
}

impl Reply {
    /// Decodes exactly one whole package (`frame` = header + payload).
    pub fn decode(frame: &[u8], version: ProtocolVersion) -> Result<Reply, DecodeError> {
        use package_type as t;
        let (kind, body) = split_header(frame)?;
        match kind {
            t::REQUEST_PROTOCOL_VERSION => {
                // Exactly one byte: rtde.py:420-425 rejects anything else.
                exact_body("RTDE V reply", body, 1)?;
                Ok(Reply::ProtocolVersion {
                    accepted: body[0] != 0,
                })
            }
            t::GET_URCONTROL_VERSION => {
                exact_body("RTDE v reply", body, 16)?;
                let mut r = Reader {
                    bytes: body,
                    pos: 0,
                    what: "RTDE v reply",
                };
                Ok(Reply::UrcontrolVersion(ControllerVersion {
                    major: r.u32()?,
                    minor: r.u32()?,
                    bugfix: r.u32()?,
                    build: r.u32()?,
                }))
            }
            t::SETUP_OUTPUTS => match version {
                ProtocolVersion::V2 => {
                    let (&id, rest) = body.split_first().ok_or(DecodeError::Truncated {
                        what: "RTDE O reply",
                        expected: 1,
                        got: 0,
                    })?;
                    Ok(Reply::SetupOutputs {
                        recipe_id: Some(id),
                        types: parse_types(rest)?,
                    })
                }
                ProtocolVersion::V1 => Ok(Reply::SetupOutputs {
                    recipe_id: None,
                    types: parse_types(body)?,
                }),
            },
            t::SETUP_INPUTS => {
                let (&id, rest) = body.split_first().ok_or(DecodeError::Truncated {
                    what: "RTDE I reply",
                    expected: 1,
                    got: 0,
                })?;
                Ok(Reply::SetupInputs {
                    recipe_id: id,
                    types: parse_types(rest)?,
                })
            }
            t::START => {
                exact_body("RTDE S reply", body, 1)?;
                Ok(Reply::Start {
                    accepted: body[0] != 0,
                })
            }
            t::PAUSE => {
                exact_body("RTDE P reply", body, 1)?;
                Ok(Reply::Pause {
                    accepted: body[0] != 0,
                })
            }
            t::DATA_PACKAGE => Ok(Reply::Data(decode_data(body, version)?)),
            t::TEXT_MESSAGE => Ok(Reply::Text(decode_text(body, version)?)),
            other => Err(DecodeError::UnknownType {
                what: "RTDE package",
                code: u32::from(other),
            }),
        }
    }

    /// Appends the whole package (header included). Type lists never end with a comma
    /// (`rtde.py` would parse the empty item as a type, docs/protocols.md §1.7 rule 1).
    pub fn encode(&self, out: &mut Vec<u8>) {
        use package_type as t;
        match self {
            Reply::ProtocolVersion { accepted } => {
                write_package(out, t::REQUEST_PROTOCOL_VERSION, |o| {
                    o.push(u8::from(*accepted))
                })
            }
            Reply::UrcontrolVersion(v) => write_package(out, t::GET_URCONTROL_VERSION, |o| {
                for x in [v.major, v.minor, v.bugfix, v.build] {
                    o.extend_from_slice(&x.to_be_bytes());
                }
            }),
            Reply::SetupOutputs { recipe_id, types } => write_package(out, t::SETUP_OUTPUTS, |o| {
                if let Some(id) = recipe_id {
                    o.push(*id);
                }
                o.extend_from_slice(types_to_text(types).as_bytes());
            }),
            Reply::SetupInputs { recipe_id, types } => write_package(out, t::SETUP_INPUTS, |o| {
                o.push(*recipe_id);
                o.extend_from_slice(types_to_text(types).as_bytes());
            }),
            Reply::Start { accepted } => {
                write_package(out, t::START, |o| o.push(u8::from(*accepted)))
            }
            Reply::Pause { accepted } => {
                write_package(out, t::PAUSE, |o| o.push(u8::from(*accepted)))
            }
            Reply::Data(d) => write_package(out, t::DATA_PACKAGE, |o| encode_data(d, o)),
            Reply::Text(m) => write_package(out, t::TEXT_MESSAGE, |o| encode_text(m, o)),
        }
    }
}

/// Why a setup reply does not give a usable recipe.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RecipeError {
    /// The controller has no variable of this name (`NOT_FOUND`).
    #[error("RTDE variable {variable:?} not found on the controller")]
    NotFound {
        /// The variable.
        variable: String,
    },
    /// Another live RTDE connection already controls this input (`IN_USE`).
    #[error("RTDE input {variable:?} is in use by another connection")]
    InUse {
        /// The variable.
        variable: String,
    },
    /// The reply lists a different number of types than variables were requested.
    #[error("RTDE setup reply has {got} types for {expected} requested variables")]
    CountMismatch {
        /// Variables requested.
        expected: usize,
        /// Types returned.
        got: usize,
    },
    /// The controller rejected the recipe (id 0) without naming a field.
    #[error("RTDE recipe rejected by the controller (recipe id 0)")]
    Rejected,
    /// A value does not match its recipe field's type.
    #[error("value for RTDE field {variable:?} is {got}, recipe says {expected}")]
    TypeMismatch {
        /// The field.
        variable: String,
        /// Its type in the recipe.
        expected: &'static str,
        /// The type given.
        got: &'static str,
    },
}

/// A negotiated recipe: its id and its fields in order, each with its type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recipe {
    /// Recipe id, as returned by the controller (never 0).
    pub id: u8,
    /// `(name, type)` in recipe order.
    pub fields: Vec<(String, DataType)>,
}

impl Recipe {
    /// Builds a recipe from the requested names and the controller's reply, turning the first
    /// `NOT_FOUND`/`IN_USE` into an error that names the variable.
    pub fn from_reply(
        recipe_id: u8,
        variables: &[String],
        types: &[FieldType],
    ) -> Result<Recipe, RecipeError> {
        if variables.len() != types.len() {
            return Err(RecipeError::CountMismatch {
                expected: variables.len(),
                got: types.len(),
            });
        }
        let mut fields = Vec::with_capacity(variables.len());
        for (name, t) in variables.iter().zip(types) {
            match t {
                FieldType::Known(dt) => fields.push((name.clone(), *dt)),
                FieldType::NotFound => {
                    return Err(RecipeError::NotFound {
                        variable: name.clone(),
                    });
                }
                FieldType::InUse => {
                    return Err(RecipeError::InUse {
                        variable: name.clone(),
                    });
                }
            }
        }
        if recipe_id == 0 {
            return Err(RecipeError::Rejected);
        }
        Ok(Recipe {
            id: recipe_id,
            fields,
        })
    }

    /// Bytes of one data payload for this recipe (recipe id excluded).
    pub fn payload_len(&self) -> usize {
        self.fields.iter().map(|(_, t)| t.size()).sum()
    }

    /// Position of a field by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.fields.iter().position(|(n, _)| n == name)
    }

    /// Decodes a data payload; its size must be exactly [`Recipe::payload_len`] (URCL fails a
    /// package that is not fully consumed, `rtde_parser.cpp`).
    pub fn decode(&self, payload: &[u8]) -> Result<Vec<Value>, DecodeError> {
        exact_body("RTDE data payload", payload, self.payload_len())?;
        let mut values = Vec::with_capacity(self.fields.len());
        let mut pos = 0;
        for (_, t) in &self.fields {
            values.push(Value::decode_exact(*t, &payload[pos..pos + t.size()]));
            pos += t.size();
        }
        Ok(values)
    }

    /// Packs `values` (one per field, in order) into a data package for this recipe.
    pub fn encode(&self, values: &[Value]) -> Result<DataPackage, RecipeError> {
        if values.len() != self.fields.len() {
            return Err(RecipeError::CountMismatch {
                expected: self.fields.len(),
                got: values.len(),
            });
        }
        let mut payload = Vec::with_capacity(self.payload_len());
        for ((name, t), v) in self.fields.iter().zip(values) {
            if v.data_type() != *t {
                return Err(RecipeError::TypeMismatch {
                    variable: name.clone(),
                    expected: t.name(),
                    got: v.data_type().name(),
                });
            }
            v.encode(&mut payload);
        }
        Ok(DataPackage {
            recipe_id: Some(self.id),
            payload,
        })
    }
}

/// A bounds-checked big-endian reader.
pub(crate) struct Reader<'a> {
    pub(crate) bytes: &'a [u8],
    pub(crate) pos: usize,
    pub(crate) what: &'static str,
}

impl<'a> Reader<'a> {
    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if self.bytes.len() - self.pos < n {
            return Err(DecodeError::Truncated {
                what: self.what,
                expected: self.pos + n,
                got: self.bytes.len(),
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub(crate) fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }
    pub(crate) fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.take(1)?[0])
    }
    pub(crate) fn u16(&mut self) -> Result<u16, DecodeError> {
        let b = self.take(2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }
    pub(crate) fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take(4)?;
        Ok(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    pub(crate) fn u64(&mut self) -> Result<u64, DecodeError> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_be_bytes(a))
    }
    pub(crate) fn f64(&mut self) -> Result<f64, DecodeError> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn string(&mut self, n: usize) -> Result<String, DecodeError> {
        let what = self.what;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|e| DecodeError::BadText {
            what,
            detail: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).expect("test vector is hex"))
            .collect()
    }

    fn with_ascii(prefix: &str, text: &str) -> Vec<u8> {
        let mut v = hex(prefix);
        v.extend_from_slice(text.as_bytes());
        v
    }

    fn roundtrip_request(bytes: &[u8], v: ProtocolVersion) -> Request {
        let r = Request::decode(bytes, v).expect("golden request decodes");
        let mut out = Vec::new();
        r.encode(&mut out);
        assert_eq!(out, bytes, "re-encoding {r:?}");
        r
    }

    fn roundtrip_reply(bytes: &[u8], v: ProtocolVersion) -> Reply {
        let r = Reply::decode(bytes, v).expect("golden reply decodes");
        let mut out = Vec::new();
        r.encode(&mut out);
        assert_eq!(out, bytes, "re-encoding {r:?}");
        r
    }

    // Golden vectors: docs/protocols.md §1.3, from URCL tests/test_rtde_*.cpp.
    #[test]
    fn golden_protocol_version() {
        let r = roundtrip_request(&hex("00 05 56 00 02"), ProtocolVersion::V1);
        assert_eq!(r, Request::RequestProtocolVersion { version: 2 });
        let r = roundtrip_reply(&hex("00 04 56 01"), ProtocolVersion::V1);
        assert_eq!(r, Reply::ProtocolVersion { accepted: true });
    }

    #[test]
    fn golden_controller_version() {
        roundtrip_request(&hex("00 03 76"), ProtocolVersion::V2);
        let r = roundtrip_reply(
            &hex("00 13 76 00 00 00 05 00 00 00 0c 00 00 00 02 00 00 00 00"),
            ProtocolVersion::V2,
        );
        assert_eq!(
            r,
            Reply::UrcontrolVersion(ControllerVersion {
                major: 5,
                minor: 12,
                bugfix: 2,
                build: 0
            })
        );
    }

    #[test]
    fn golden_setup_outputs_v2() {
        let bytes = hex(
            "00 1d 4f 40 7f 40 00 00 00 00 00 61 63 74 75 61 6c 5f 71 2c 61 63 74 75 61 6c 5f 71 64",
        );
        let r = roundtrip_request(&bytes, ProtocolVersion::V2);
        assert_eq!(
            r,
            Request::SetupOutputs {
                frequency_hz: Some(500.0),
                variables: vec!["actual_q".into(), "actual_qd".into()]
            }
        );
        let reply = roundtrip_reply(
            &with_ascii("00 15 4f 01", "VECTOR6D,VECTOR6D"),
            ProtocolVersion::V2,
        );
        assert_eq!(
            reply,
            Reply::SetupOutputs {
                recipe_id: Some(1),
                types: vec![FieldType::Known(DataType::Vector6d); 2]
            }
        );
    }

    #[test]
    fn golden_setup_outputs_v1_and_rejected() {
        let r = roundtrip_request(
            &with_ascii("00 15 4f", "actual_q,actual_qd"),
            ProtocolVersion::V1,
        );
        assert_eq!(
            r,
            Request::SetupOutputs {
                frequency_hz: None,
                variables: vec!["actual_q".into(), "actual_qd".into()]
            }
        );
        let body = with_ascii("00 00 4f 00", "NOT_FOUND,VECTOR6D");
        let mut framed = body.clone();
        framed[1] = body.len() as u8;
        let reply = roundtrip_reply(&framed, ProtocolVersion::V2);
        let Reply::SetupOutputs {
            recipe_id: Some(0),
            types,
        } = reply
        else {
            panic!("expected a rejected O reply, got {reply:?}")
        };
        let err = Recipe::from_reply(0, &["bogus".into(), "actual_q".into()], &types)
            .expect_err("NOT_FOUND rejects the recipe");
        assert_eq!(
            err,
            RecipeError::NotFound {
                variable: "bogus".into()
            }
        );
        assert!(err.to_string().contains("bogus"));
    }

    #[test]
    fn golden_setup_inputs_and_in_use() {
        let r = roundtrip_request(
            &with_ascii("00 2a 49", "speed_slider_mask,speed_slider_fraction"),
            ProtocolVersion::V2,
        );
        assert!(matches!(r, Request::SetupInputs { ref variables } if variables.len() == 2));
        let mut reply = with_ascii("00 00 49 01", "UINT32,DOUBLE");
        reply[1] = reply.len() as u8;
        roundtrip_reply(&reply, ProtocolVersion::V2);
        let mut in_use = with_ascii("00 00 49 00", "IN_USE,IN_USE");
        in_use[1] = in_use.len() as u8;
        let Reply::SetupInputs { recipe_id, types } = roundtrip_reply(&in_use, ProtocolVersion::V2)
        else {
            panic!("expected an I reply")
        };
        let err =
            Recipe::from_reply(recipe_id, &["a".into(), "b".into()], &types).expect_err("IN_USE");
        assert_eq!(
            err,
            RecipeError::InUse {
                variable: "a".into()
            }
        );
    }

    #[test]
    fn golden_start_pause() {
        assert_eq!(
            roundtrip_request(&hex("00 03 53"), ProtocolVersion::V2),
            Request::Start
        );
        assert_eq!(
            roundtrip_reply(&hex("00 04 53 01"), ProtocolVersion::V2),
            Reply::Start { accepted: true }
        );
        assert_eq!(
            roundtrip_request(&hex("00 03 50"), ProtocolVersion::V2),
            Request::Pause
        );
        assert_eq!(
            roundtrip_reply(&hex("00 04 50 01"), ProtocolVersion::V2),
            Reply::Pause { accepted: true }
        );
    }

    #[test]
    fn golden_data_package() {
        let bytes = hex("00 08 55 01 00 00 00 01");
        let Request::Data(d) = roundtrip_request(&bytes, ProtocolVersion::V2) else {
            panic!("expected U")
        };
        let recipe = Recipe {
            id: 1,
            fields: vec![("speed_slider_mask".into(), DataType::Uint32)],
        };
        assert_eq!(
            recipe.decode(&d.payload).expect("payload fits"),
            vec![Value::Uint32(1)]
        );
        assert_eq!(recipe.encode(&[Value::Uint32(1)]).expect("types match"), d);
    }

    #[test]
    fn output_data_timestamp_actual_q_is_60_bytes() {
        let recipe = Recipe {
            id: 1,
            fields: vec![
                ("timestamp".into(), DataType::Double),
                ("actual_q".into(), DataType::Vector6d),
            ],
        };
        let d = recipe
            .encode(&[
                Value::Double(41.5),
                Value::Vector6d([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
            ])
            .expect("types match");
        let mut out = Vec::new();
        Reply::Data(d).encode(&mut out);
        assert_eq!(out.len(), 60);
        assert_eq!(&out[..4], &hex("00 3c 55 01")[..]);
        assert_eq!(&out[4..12], &41.5f64.to_be_bytes());
    }

    #[test]
    fn trailing_comma_names_are_dropped_and_replies_have_no_trailing_comma() {
        let r = Request::decode(&with_ascii("00 00 49", ""), ProtocolVersion::V2);
        assert!(r.is_err(), "size field 0 must be rejected");
        let mut b = with_ascii(
            "00 00 49",
            "input_int_register_24,input_double_register_24,",
        );
        b[1] = b.len() as u8;
        let Ok(Request::SetupInputs { variables }) = Request::decode(&b, ProtocolVersion::V2)
        else {
            panic!("trailing comma request decodes")
        };
        assert_eq!(
            variables,
            vec!["input_int_register_24", "input_double_register_24"]
        );
        let mut out = Vec::new();
        Reply::SetupInputs {
            recipe_id: 1,
            types: vec![FieldType::Known(DataType::Int32)],
        }
        .encode(&mut out);
        assert!(!out.ends_with(b","));
    }

    #[test]
    fn text_message_v1_v2() {
        let m = TextMessage {
            message: "hello".into(),
            source: Some("peghole".into()),
            level: TextLevel::Info,
        };
        let mut out = Vec::new();
        Reply::Text(m.clone()).encode(&mut out);
        assert_eq!(
            Reply::decode(&out, ProtocolVersion::V2).expect("decodes"),
            Reply::Text(m)
        );
        let v1 = TextMessage {
            message: "boot".into(),
            source: None,
            level: TextLevel::Warning,
        };
        let mut out = Vec::new();
        Reply::Text(v1.clone()).encode(&mut out);
        assert_eq!(
            Reply::decode(&out, ProtocolVersion::V1).expect("decodes"),
            Reply::Text(v1)
        );
    }

    #[test]
    fn malformed_packages_give_named_errors() {
        assert_eq!(
            Reply::decode(&hex("00 04"), ProtocolVersion::V2),
            Err(DecodeError::Truncated {
                what: "RTDE header",
                expected: 3,
                got: 2
            })
        );
        assert_eq!(
            Reply::decode(&hex("00 05 56 01"), ProtocolVersion::V2),
            Err(DecodeError::Truncated {
                what: "RTDE package",
                expected: 5,
                got: 4
            })
        );
        assert_eq!(
            Reply::decode(&hex("00 05 56 01 00"), ProtocolVersion::V2),
            Err(DecodeError::WrongLength {
                what: "RTDE V reply",
                expected: 1,
                got: 2
            })
        );
        assert!(matches!(
            Reply::decode(&hex("00 04 7a 00"), ProtocolVersion::V2),
            Err(DecodeError::UnknownType { code: 0x7a, .. })
        ));
        assert!(matches!(
            Reply::decode(&with_ascii("00 0b 4f 01", "FLOAT32"), ProtocolVersion::V2),
            Err(DecodeError::UnknownDataType { ref name }) if name == "FLOAT32"
        ));
        let recipe = Recipe {
            id: 1,
            fields: vec![("timestamp".into(), DataType::Double)],
        };
        assert_eq!(
            recipe.decode(&[0; 7]),
            Err(DecodeError::Truncated {
                what: "RTDE data payload",
                expected: 8,
                got: 7
            })
        );
    }
}
