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
//!
//! The code is in three parts: the data types and values (`types`), the packages and their
//! framing (`messages`), and recipe negotiation (`recipe`); everything public is re-exported
//! here, so paths are `rtde::Reply`, `rtde::Recipe`, `rtde::Value`.

mod messages;
mod recipe;
mod types;

pub use messages::{DataPackage, HEADER_LEN, Reply, Request, frame_len, package_type};
pub use recipe::{Recipe, RecipeError};
pub use types::{
    ControllerVersion, DataType, FieldType, ProtocolVersion, TextLevel, TextMessage, Value,
    runtime_state,
};

/// Helpers of the golden-vector tests in `messages` and `recipe` (docs/protocols.md §1.3).
#[cfg(test)]
mod test_vectors {
    use super::{ProtocolVersion, Reply, Request};

    /// Bytes from space-separated hex (`"00 05 56"`).
    pub(super) fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).expect("test vector is hex"))
            .collect()
    }

    /// `prefix` (hex) followed by `text` as ASCII.
    pub(super) fn with_ascii(prefix: &str, text: &str) -> Vec<u8> {
        let mut v = hex(prefix);
        v.extend_from_slice(text.as_bytes());
        v
    }

    /// Decodes a golden request and checks that it re-encodes to the same bytes.
    pub(super) fn roundtrip_request(bytes: &[u8], v: ProtocolVersion) -> Request {
        let r = Request::decode(bytes, v).expect("golden request decodes");
        let mut out = Vec::new();
        r.encode(&mut out);
        assert_eq!(out, bytes, "re-encoding {r:?}");
        r
    }

    /// Decodes a golden reply and checks that it re-encodes to the same bytes.
    pub(super) fn roundtrip_reply(bytes: &[u8], v: ProtocolVersion) -> Reply {
        let r = Reply::decode(bytes, v).expect("golden reply decodes");
        let mut out = Vec::new();
        r.encode(&mut out);
        assert_eq!(out, bytes, "re-encoding {r:?}");
        r
    }
}
