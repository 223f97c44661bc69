//! RTDE packages on the wire: the header, [`Request`] and [`Reply`] with their encoders and
//! decoders, and [`frame_len`] to find where a package ends in a byte stream.
//!
//! A decoder takes exactly one whole package and refuses a size field that disagrees with the
//! bytes given; the framing itself is described in the [`rtde`](super) module doc.

use super::types::{ControllerVersion, FieldType, ProtocolVersion, TextLevel, TextMessage};
use crate::bytes::{Reader, exact_len};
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

/// A `U` package: a recipe id and the packed values (decode them with
/// [`Recipe::decode`](super::Recipe::decode)).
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

fn decode_text(body: &[u8], version: ProtocolVersion) -> Result<TextMessage, DecodeError> {
    let mut r = Reader::new(body, "RTDE text message");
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
                exact_len("RTDE V request", body, 2)?;
                Ok(Request::RequestProtocolVersion {
                    version: u16::from_be_bytes([body[0], body[1]]),
                })
            }
            t::GET_URCONTROL_VERSION => {
                exact_len("RTDE v request", body, 0)?;
                Ok(Request::GetUrcontrolVersion)
            }
            t::SETUP_OUTPUTS => match version {
                ProtocolVersion::V2 => {
                    let mut r = Reader::new(body, "RTDE O request");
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
                exact_len("RTDE S request", body, 0)?;
                Ok(Request::Start)
            }
            t::PAUSE => {
                exact_len("RTDE P request", body, 0)?;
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
                exact_len("RTDE V reply", body, 1)?;
                Ok(Reply::ProtocolVersion {
                    accepted: body[0] != 0,
                })
            }
            t::GET_URCONTROL_VERSION => {
                exact_len("RTDE v reply", body, 16)?;
                let mut r = Reader::new(body, "RTDE v reply");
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
                exact_len("RTDE S reply", body, 1)?;
                Ok(Reply::Start {
                    accepted: body[0] != 0,
                })
            }
            t::PAUSE => {
                exact_len("RTDE P reply", body, 1)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rtde::test_vectors::{hex, roundtrip_reply, roundtrip_request, with_ascii};
    use crate::rtde::{DataType, FieldType};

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
    }
}
