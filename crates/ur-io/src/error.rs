//! The one error type of every sans-I/O decoder in this crate.

/// Why a byte string (or a text line) is not a valid message.
///
/// Every decoder returns this instead of panicking: external input is never trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// Fewer bytes than the message needs.
    #[error("truncated {what}: expected {expected} bytes, got {got}")]
    Truncated {
        /// Which message or field.
        what: &'static str,
        /// Bytes the message needs.
        expected: usize,
        /// Bytes available.
        got: usize,
    },
    /// More bytes than the message may have (a body whose size is fixed by the protocol).
    #[error("{what} has {got} bytes, expected exactly {expected}")]
    WrongLength {
        /// Which message.
        what: &'static str,
        /// The size the protocol fixes.
        expected: usize,
        /// The size received.
        got: usize,
    },
    /// A header field that must hold a fixed value does not, or a size field is impossible.
    #[error("bad header in {what}: {detail}")]
    BadHeader {
        /// Which message.
        what: &'static str,
        /// What was wrong, with the value found.
        detail: String,
    },
    /// A message type code this protocol does not define.
    #[error("unknown {what} type code {code:#04x}")]
    UnknownType {
        /// Which protocol ("RTDE package", "RDT command").
        what: &'static str,
        /// The code found.
        code: u32,
    },
    /// A text field that is not valid ASCII/UTF-8 or does not parse.
    #[error("bad text in {what}: {detail}")]
    BadText {
        /// Which field.
        what: &'static str,
        /// What was wrong.
        detail: String,
    },
    /// A data type name (RTDE reply) that is not one of the protocol's spellings.
    #[error("unknown RTDE data type {name:?}")]
    UnknownDataType {
        /// The type string found.
        name: String,
    },
}
