//! The live server against a WebSocket client (tungstenite's, blocking, with read timeouts):
//! both subprotocols, every message as the log encodes it, the latched state, a slow client,
//! garbage, and refused addresses. Every wait polls until a deadline.

use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use peghole_live::{LiveConfig, LiveError, LiveServer, protocol};
use peghole_log::{CycleRecord, Event, MessageEncoder, RunMeta, Topic};
use serde_json::Value;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

/// Long enough for a loaded 2-core machine whose CPUs stall 100–250 ms.
const DEADLINE: Duration = Duration::from_secs(20);

fn meta() -> RunMeta {
    RunMeta {
        command: "test".into(),
        version: "0".into(),
        phase_names: vec!["approach".into(), "insertion".into()],
        ..RunMeta::default()
    }
}

fn start() -> LiveServer {
    let config = LiveConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        allow_non_loopback: false,
    };
    LiveServer::start(&config, &meta()).expect("a free loopback port binds")
}

fn record(cycle: u64) -> CycleRecord {
    CycleRecord {
        cycle,
        time_s: cycle as f64 * 0.002,
        phase: u8::from(cycle >= 50),
        wrench_raw_in_sensor: [cycle as f64, 1.0, 2.0, 3.0, 4.0, 5.0],
        ..CycleRecord::default()
    }
}

type Client = WebSocket<TcpStream>;

fn connect(addr: SocketAddr, subprotocol: &str) -> Result<(Client, String), tungstenite::Error> {
    let stream = TcpStream::connect(addr).expect("the server listens");
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let mut request = format!("ws://{addr}").into_client_request()?;
    request.headers_mut().insert(
        "sec-websocket-protocol",
        HeaderValue::from_str(subprotocol).unwrap(),
    );
    let (ws, response) = tungstenite::client(request, stream).map_err(|e| match e {
        tungstenite::HandshakeError::Failure(e) => e,
        tungstenite::HandshakeError::Interrupted(_) => panic!("blocking handshake interrupted"),
    })?;
    let chosen = response
        .headers()
        .get("sec-websocket-protocol")
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    Ok((ws, chosen))
}

/// The next message, or None at the deadline; a read timeout is not an error.
fn next(ws: &mut Client, deadline: Instant) -> Option<Message> {
    while Instant::now() < deadline {
        match ws.read() {
            Ok(m) => return Some(m),
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => panic!("reading from the live server: {e}"),
        }
    }
    None
}

fn next_json(ws: &mut Client) -> Value {
    match next(ws, Instant::now() + DEADLINE) {
        Some(Message::Text(t)) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("expected a JSON op, got {other:?}"),
    }
}

/// Reads serverInfo and advertise, subscribes to every channel (subscription id = 100 +
/// channel id), and returns the advertised channels by id.
fn subscribe_all(ws: &mut Client) -> Vec<Value> {
    let info = next_json(ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["name"], "peghole");
    let adv = next_json(ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let channels = adv["channels"].as_array().unwrap().clone();
    let subs: Vec<Value> = channels
        .iter()
        .map(|c| serde_json::json!({"id": 100 + c["id"].as_u64().unwrap(), "channelId": c["id"]}))
        .collect();
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
    ))
    .unwrap();
    channels
}

/// A message-data frame: (subscription id, log time, payload).
fn data(frame: &[u8]) -> (u32, u64, Vec<u8>) {
    assert_eq!(frame[0], 1, "message-data opcode");
    (
        u32::from_le_bytes(frame[1..5].try_into().unwrap()),
        u64::from_le_bytes(frame[5..13].try_into().unwrap()),
        frame[13..].to_vec(),
    )
}

/// What the log writes for `records`, per topic: (log time, bytes).
fn expected(records: &[CycleRecord]) -> Vec<Vec<(u64, Vec<u8>)>> {
    let mut encoder = MessageEncoder::new(&meta());
    let mut out = vec![Vec::new(); Topic::ALL.len()];
    for r in records {
        encoder
            .encode(&Event::Cycle(*r), 0, &mut |topic, t, bytes| {
                out[topic.index()].push((t, bytes.to_vec()));
                Ok(())
            })
            .unwrap();
    }
    out
}

#[test]
fn both_subprotocols_get_every_message_as_the_log_encodes_it() {
    for subprotocol in [
        protocol::SUBPROTOCOL_WEBSOCKET_V1,
        protocol::SUBPROTOCOL_SDK_V1,
    ] {
        let server = start();
        let (mut ws, chosen) = connect(server.local_addr(), subprotocol).unwrap();
        assert_eq!(chosen, subprotocol);
        let channels = subscribe_all(&mut ws);
        let topics: Vec<&str> = channels
            .iter()
            .map(|c| c["topic"].as_str().unwrap())
            .collect();
        assert_eq!(
            topics,
            Topic::ALL.map(Topic::name),
            "every log channel is advertised"
        );
        assert_eq!(channels[Topic::Tf.index()]["schemaEncoding"], "protobuf");
        assert_eq!(channels[Topic::FtRaw.index()]["encoding"], "cdr");
        let mut stop = || false;
        server.wait_for_client(&mut stop).unwrap();

        let records: Vec<CycleRecord> = (0..200).map(record).collect();
        let live = server.handle();
        for r in &records {
            live.push(r);
        }
        let want = expected(&records);
        let total: usize = want.iter().map(Vec::len).sum();
        let mut got = vec![Vec::new(); Topic::ALL.len()];
        let deadline = Instant::now() + DEADLINE;
        let mut n = 0;
        while n < total {
            match next(&mut ws, deadline) {
                Some(Message::Binary(b)) => {
                    let (sub, t, payload) = data(&b);
                    got[(sub - 100) as usize].push((t, payload));
                    n += 1;
                }
                Some(other) => panic!("unexpected {other:?}"),
                None => panic!("{n} of {total} messages before the deadline"),
            }
        }
        assert_eq!(got, want, "{subprotocol}: the log's bytes, in order");
        let summary = server.finish().unwrap();
        assert_eq!((summary.clients, summary.dropped), (1, 0));
        // The server closes the connection at the end.
        let deadline = Instant::now() + DEADLINE;
        loop {
            match ws.read() {
                Ok(Message::Close(_)) | Err(tungstenite::Error::ConnectionClosed) => break,
                Ok(_) => {}
                Err(tungstenite::Error::Io(_)) if Instant::now() < deadline => {}
                Err(e) => panic!("{e}"),
            }
        }
    }
}

#[test]
fn a_client_offering_neither_subprotocol_is_refused() {
    let server = start();
    match connect(server.local_addr(), "foxglove.sdk.v1.1") {
        Err(tungstenite::Error::Http(response)) => {
            assert_eq!(response.status(), 400);
            let body = String::from_utf8_lossy(response.body().as_deref().unwrap_or_default())
                .into_owned();
            assert!(body.contains("foxglove.websocket.v1"), "{body}");
        }
        other => panic!("expected a 400, got {:?}", other.map(|(_, p)| p)),
    }
    assert_eq!(server.finish().unwrap().garbage_clients, 1);
}

#[test]
fn a_client_that_connects_mid_run_gets_the_current_state_first() {
    let server = start();
    let live = server.handle();
    for cycle in 0..100 {
        live.push(&record(cycle));
    }
    // The records reach the server thread: poll a second client's view of `/scene` below.
    let (mut ws, _) = connect(server.local_addr(), protocol::SUBPROTOCOL_SDK_V1).unwrap();
    let info = next_json(&mut ws);
    assert_eq!(info["op"], "serverInfo");
    let _ = next_json(&mut ws);
    // Wait until the server has taken every record: its latched /control/cycle is cycle 99.
    let deadline = Instant::now() + DEADLINE;
    let latest_cycle = loop {
        ws.send(Message::text(
            r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":2}]}"#,
        ))
        .unwrap();
        let Some(Message::Binary(b)) = next(&mut ws, deadline) else {
            panic!("no latched /control/cycle");
        };
        let v: Value = serde_json::from_slice(&data(&b).2).unwrap();
        ws.send(Message::text(
            r#"{"op":"unsubscribe","subscriptionIds":[1]}"#,
        ))
        .unwrap();
        if v["cycle"] == 99 || Instant::now() > deadline {
            break v["cycle"].clone();
        }
    };
    assert_eq!(latest_cycle, 99);
    // The latched /tf is the whole tree of the latest view tick: four transforms.
    ws.send(Message::text(
        r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":4}]}"#,
    ))
    .unwrap();
    let want = expected(&(0..100).map(record).collect::<Vec<_>>());
    let tf = &want[Topic::Tf.index()];
    let last_tick = &tf[tf.len() - 4..];
    let deadline = Instant::now() + DEADLINE;
    let mut got = Vec::new();
    // Skip /control/cycle frames still in flight from the unsubscribed subscription.
    while got.len() < 4 {
        match next(&mut ws, deadline) {
            Some(Message::Binary(b)) => {
                let (sub, t, payload) = data(&b);
                if sub == 7 {
                    got.push((t, payload));
                }
            }
            other => panic!("expected the latched /tf, got {other:?}"),
        }
    }
    assert_eq!(got, last_tick);
    server.finish().unwrap();
}

#[test]
fn garbage_drops_that_client_and_the_others_go_on() {
    let server = start();
    let (mut good, _) = connect(server.local_addr(), protocol::SUBPROTOCOL_WEBSOCKET_V1).unwrap();
    subscribe_all(&mut good);
    for garbage in [
        Message::text("GET / HTTP/1.1 — not an op"),
        Message::text(r#"{"op":"subscribe","subscriptions":"all of them"}"#),
        Message::binary(vec![0xde, 0xad, 0xbe, 0xef]),
    ] {
        let (mut bad, _) = connect(server.local_addr(), protocol::SUBPROTOCOL_SDK_V1).unwrap();
        bad.send(garbage).unwrap();
        let deadline = Instant::now() + DEADLINE;
        let code = loop {
            match bad.read() {
                Ok(Message::Close(frame)) => break frame.map(|f| f.code),
                Ok(_) => {}
                Err(tungstenite::Error::Io(_)) if Instant::now() < deadline => {}
                Err(e) => panic!("expected a close frame, got {e}"),
            }
        };
        assert_eq!(code, Some(CloseCode::Policy));
    }
    // Raw bytes that are not a WebSocket handshake at all.
    {
        use std::io::Write;
        let mut raw = TcpStream::connect(server.local_addr()).unwrap();
        raw.write_all(b"\x00\x01\x02 definitely not HTTP\r\n\r\n")
            .unwrap();
    }
    let live = server.handle();
    for cycle in 0..10 {
        live.push(&record(cycle));
    }
    let deadline = Instant::now() + DEADLINE;
    let mut cycles = 0;
    while cycles < 10 {
        match next(&mut good, deadline) {
            Some(Message::Binary(b)) if data(&b).0 == 100 + Topic::Cycle.index() as u32 => {
                cycles += 1
            }
            Some(_) => {}
            None => panic!("the good client got {cycles} of 10 cycles"),
        }
    }
    let summary = server.finish().unwrap();
    assert_eq!(summary.garbage_clients, 4, "{summary:?}");
    assert_eq!(summary.dropped, 0);
}

#[test]
fn a_client_that_stops_reading_loses_messages_not_the_run() {
    let server = start();
    let (mut slow, _) = connect(server.local_addr(), protocol::SUBPROTOCOL_SDK_V1).unwrap();
    subscribe_all(&mut slow);
    let mut stop = || false;
    server.wait_for_client(&mut stop).unwrap();
    let live = server.handle();
    // 30 000 cycles ≈ 90 000 messages of ~500 bytes: more than the socket buffers and the
    // client's queue hold, fed faster than any client reads. The pushes never wait.
    let t0 = Instant::now();
    let mut cycle = 0;
    while cycle < 30_000 {
        live.push(&record(cycle));
        cycle += 1;
        if cycle % 1000 == 0 {
            // Leave the server thread time to take the queue (it is not the control loop
            // that is being tested for losses here).
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let pushing = t0.elapsed();
    let summary = server.finish().unwrap();
    assert!(summary.dropped_clients > 0, "{summary:?}");
    assert_eq!(
        summary.dropped,
        summary.dropped_queue + summary.dropped_clients
    );
    // 30 pauses of 20 ms, plus the pushes themselves; far under what waiting on a client would take.
    assert!(
        pushing < Duration::from_secs(15),
        "pushing took {pushing:?}"
    );
    drop(slow);
}

#[test]
fn addresses_not_loopback_or_in_use_are_refused_naming_them() {
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = held.local_addr().unwrap();
    let err = LiveServer::start(
        &LiveConfig {
            addr,
            allow_non_loopback: false,
        },
        &meta(),
    )
    .err()
    .expect("an address in use is refused");
    assert!(
        matches!(&err, LiveError::Bind { source, .. } if source.kind() == std::io::ErrorKind::AddrInUse),
        "{err:?}"
    );
    assert!(err.to_string().contains(&addr.to_string()), "{err}");

    for text in ["0.0.0.0:0", "192.0.2.1:8765", "[::]:0"] {
        let err = LiveServer::start(
            &LiveConfig {
                addr: text.parse().unwrap(),
                allow_non_loopback: false,
            },
            &meta(),
        )
        .err()
        .expect("not loopback is refused");
        assert!(matches!(err, LiveError::NotLoopback { .. }));
        assert!(err.to_string().contains(text), "{err}");
    }
    // Allowed: the unspecified address binds.
    let server = LiveServer::start(
        &LiveConfig {
            addr: "0.0.0.0:0".parse().unwrap(),
            allow_non_loopback: true,
        },
        &meta(),
    )
    .unwrap();
    server.finish().unwrap();
}
