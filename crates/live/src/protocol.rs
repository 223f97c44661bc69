//! The Foxglove WebSocket protocol, server side, sans I/O: the subprotocol handshake choice,
//! the JSON ops the server sends (`serverInfo`, `advertise`, `status`), the client ops it
//! accepts (`subscribe`, `unsubscribe`), and the binary message-data frame
//! (spec: <https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md>).
//!
//! `foxglove.websocket.v1` (the `@foxglove/ws-protocol` client, Lichtblick) and
//! `foxglove.sdk.v1` (the Foxglove SDK's name for the same protocol, which Foxglove's app
//! offers) carry the same messages: channel advertisements with inline schemas (base64 for
//! binary schema encodings such as protobuf), subscriptions by channel id, and message data
//! frames `0x01 | subscription id u32 LE | log time u64 LE | payload`. `foxglove.sdk.v1.1`
//! advertises through a schema table instead and is not offered.

use base64::Engine;
use base64::prelude::BASE64_STANDARD;
use serde::Deserialize;
use serde_json::{Value, json};

use peghole_log::ChannelSchema;

/// The subprotocol `@foxglove/ws-protocol`'s `FoxgloveClient` (and Lichtblick) offers.
pub const SUBPROTOCOL_WEBSOCKET_V1: &str = "foxglove.websocket.v1";
/// The Foxglove SDK's name for the same protocol.
pub const SUBPROTOCOL_SDK_V1: &str = "foxglove.sdk.v1";

/// The opcode of a server message-data frame.
const OP_MESSAGE_DATA: u8 = 0x01;

/// Which subprotocol to answer a client that offers `offered` (the comma-separated values of
/// its `Sec-WebSocket-Protocol` headers): `foxglove.sdk.v1` if offered, else
/// `foxglove.websocket.v1`, else none.
pub fn select_subprotocol<'a>(offered: impl IntoIterator<Item = &'a str>) -> Option<&'static str> {
    let mut choice = None;
    for name in offered
        .into_iter()
        .flat_map(|h| h.split(','))
        .map(str::trim)
    {
        match name {
            SUBPROTOCOL_SDK_V1 => return Some(SUBPROTOCOL_SDK_V1),
            SUBPROTOCOL_WEBSOCKET_V1 => choice = Some(SUBPROTOCOL_WEBSOCKET_V1),
            _ => {}
        }
    }
    choice
}

/// One advertised channel: its id (the [`peghole_log::Topic::index`]), topic and schema.
#[derive(Debug, Clone)]
pub struct AdvertisedChannel {
    /// Channel id.
    pub id: u32,
    /// Topic name.
    pub topic: &'static str,
    /// Schema and message encoding.
    pub schema: ChannelSchema,
}

/// The `serverInfo` op: no capabilities (clients only subscribe), the run's facts as metadata.
pub fn server_info(name: &str, session_id: &str, metadata: &[(&str, String)]) -> String {
    let metadata: serde_json::Map<String, Value> = metadata
        .iter()
        .map(|(k, v)| ((*k).to_owned(), Value::String(v.clone())))
        .collect();
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": metadata,
        "sessionId": session_id,
    })
    .to_string()
}

/// The `advertise` op for `channels`. Binary schemas (protobuf, flatbuffer) are base64; text
/// schemas (ros2msg, jsonschema) go as they are (they are UTF-8).
pub fn advertise(channels: &[AdvertisedChannel]) -> String {
    let channels: Vec<Value> = channels
        .iter()
        .map(|c| {
            let s = &c.schema;
            let schema = match s.encoding.as_str() {
                "protobuf" | "flatbuffer" => BASE64_STANDARD.encode(&s.data),
                _ => String::from_utf8_lossy(&s.data).into_owned(),
            };
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": s.message_encoding,
                "schemaName": s.name,
                "schema": schema,
                "schemaEncoding": s.encoding,
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// Severity of a `status` op.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatusLevel {
    /// 0.
    Info = 0,
    /// 1.
    Warning = 1,
    /// 2.
    Error = 2,
}

/// The `status` op: a message the viewer shows in its problems list.
pub fn status(level: StatusLevel, message: &str) -> String {
    json!({ "op": "status", "level": level as u8, "message": message }).to_string()
}

/// A message-data frame: opcode 0x01, the client's subscription id and the log time (both
/// little-endian), then the message bytes as they are in the MCAP log.
pub fn message_data(subscription_id: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(OP_MESSAGE_DATA);
    frame.extend_from_slice(&subscription_id.to_le_bytes());
    frame.extend_from_slice(&log_time_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// One entry of a `subscribe` op.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Subscription {
    /// The client's id for this subscription (stamped on each message-data frame).
    pub id: u32,
    /// The advertised channel.
    #[serde(rename = "channelId")]
    pub channel_id: u32,
}

/// A client op this server acts on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientOp {
    /// `subscribe`.
    Subscribe(Vec<Subscription>),
    /// `unsubscribe`.
    Unsubscribe(Vec<u32>),
    /// A well-formed op of the protocol that needs a capability this server does not
    /// advertise (`advertise`, `getParameters`, …): answered with a status, not acted on.
    Unsupported(String),
}

/// Why a client's text message is not a protocol op: the client is dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ClientOpError {
    /// Not JSON, or JSON without a string `op`.
    #[error("not a Foxglove WebSocket op ({reason})")]
    NotAnOp {
        /// What the parser said.
        reason: String,
    },
    /// A `subscribe` or `unsubscribe` whose fields are missing or of the wrong type.
    #[error("malformed `{op}` op ({reason})")]
    Malformed {
        /// The op.
        op: String,
        /// What the parser said.
        reason: String,
    },
}

#[derive(Deserialize)]
struct SubscribeOp {
    subscriptions: Vec<Subscription>,
}

#[derive(Deserialize)]
struct UnsubscribeOp {
    #[serde(rename = "subscriptionIds")]
    subscription_ids: Vec<u32>,
}

/// Client ops of the protocol that need a capability (spec "Client messages").
const CAPABILITY_OPS: [&str; 11] = [
    "advertise",
    "unadvertise",
    "getParameters",
    "setParameters",
    "subscribeParameterUpdates",
    "unsubscribeParameterUpdates",
    "subscribeConnectionGraph",
    "unsubscribeConnectionGraph",
    "fetchAsset",
    "serviceCallRequest",
    "playbackControlRequest",
];

/// Parses a client's text message.
pub fn parse_client_op(text: &str) -> Result<ClientOp, ClientOpError> {
    let value: Value = serde_json::from_str(text).map_err(|e| ClientOpError::NotAnOp {
        reason: e.to_string(),
    })?;
    let Some(op) = value.get("op").and_then(Value::as_str) else {
        return Err(ClientOpError::NotAnOp {
            reason: "no string field `op`".to_owned(),
        });
    };
    let malformed = |e: serde_json::Error| ClientOpError::Malformed {
        op: op.to_owned(),
        reason: e.to_string(),
    };
    match op {
        "subscribe" => Ok(ClientOp::Subscribe(
            SubscribeOp::deserialize(&value)
                .map_err(malformed)?
                .subscriptions,
        )),
        "unsubscribe" => Ok(ClientOp::Unsubscribe(
            UnsubscribeOp::deserialize(&value)
                .map_err(malformed)?
                .subscription_ids,
        )),
        other if CAPABILITY_OPS.contains(&other) => Ok(ClientOp::Unsupported(other.to_owned())),
        other => Err(ClientOpError::NotAnOp {
            reason: format!(
                "unknown op `{}`",
                other.chars().take(64).collect::<String>()
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sdk_v1_is_preferred_and_v1_1_alone_is_refused() {
        assert_eq!(
            select_subprotocol(["foxglove.websocket.v1"]),
            Some(SUBPROTOCOL_WEBSOCKET_V1)
        );
        assert_eq!(
            select_subprotocol(["foxglove.websocket.v1, foxglove.sdk.v1"]),
            Some(SUBPROTOCOL_SDK_V1)
        );
        assert_eq!(
            select_subprotocol(["foxglove.sdk.v1.1", "foxglove.sdk.v1"]),
            Some(SUBPROTOCOL_SDK_V1)
        );
        assert_eq!(select_subprotocol(["foxglove.sdk.v1.1"]), None);
        // No prefix matching: `foxglove.sdk.v1.1` is not `foxglove.sdk.v1`.
        assert_eq!(select_subprotocol(["foxglove.sdk.v10", "chat"]), None);
        assert_eq!(select_subprotocol([]), None);
    }

    #[test]
    fn message_data_frame_golden_bytes() {
        let frame = message_data(0x0403_0201, 0x0c0b_0a09_0807_0605, b"xy");
        assert_eq!(
            frame,
            [
                0x01, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a, 0x0b, 0x0c, b'x',
                b'y'
            ]
        );
    }

    #[test]
    fn subscribe_and_unsubscribe_parse() {
        assert_eq!(
            parse_client_op(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":2},{"id":7,"channelId":0}]}"#
            ),
            Ok(ClientOp::Subscribe(vec![
                Subscription {
                    id: 0,
                    channel_id: 2
                },
                Subscription {
                    id: 7,
                    channel_id: 0
                }
            ]))
        );
        assert_eq!(
            parse_client_op(r#"{"op":"unsubscribe","subscriptionIds":[3]}"#),
            Ok(ClientOp::Unsubscribe(vec![3]))
        );
        assert_eq!(
            parse_client_op(r#"{"op":"getParameters","parameterNames":[]}"#),
            Ok(ClientOp::Unsupported("getParameters".to_owned()))
        );
    }

    #[test]
    fn garbage_is_an_error_naming_the_problem() {
        for (text, needle) in [
            ("\u{1}\u{2}not json", "not a Foxglove WebSocket op"),
            (r#"{"subscriptions":[]}"#, "no string field `op`"),
            (r#"{"op":"dance"}"#, "unknown op `dance`"),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":0}]}"#,
                "malformed `subscribe` op",
            ),
            (
                r#"{"op":"unsubscribe","subscriptionIds":"all"}"#,
                "malformed `unsubscribe` op",
            ),
        ] {
            let err = parse_client_op(text).unwrap_err();
            assert!(err.to_string().contains(needle), "{text}: {err}");
        }
    }

    #[test]
    fn advertise_base64s_binary_schemas_only() {
        let channel = |id, encoding: &str, data: &'static [u8]| AdvertisedChannel {
            id,
            topic: "/t",
            schema: ChannelSchema {
                name: "n".into(),
                encoding: encoding.into(),
                data: data.into(),
                message_encoding: "m".into(),
            },
        };
        let text = advertise(&[
            channel(0, "protobuf", b"\x00\xff"),
            channel(1, "ros2msg", b"float64 x"),
        ]);
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["op"], "advertise");
        assert_eq!(v["channels"][0]["schema"], "AP8=");
        assert_eq!(v["channels"][1]["schema"], "float64 x");
        assert_eq!(v["channels"][1]["schemaName"], "n");
        assert_eq!(v["channels"][1]["encoding"], "m");
        assert_eq!(v["channels"][1]["schemaEncoding"], "ros2msg");
    }
}
