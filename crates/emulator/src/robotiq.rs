//! The Robotiq FT 300 as its URCap serves it on the UR controller (issue #13; docs/protocols.md
//! §10): TCP 63351 streams one ASCII tuple per sample, TCP 63350 takes commands.
//!
//! Stream format, as the common FT 300 ROS nodes read it (they `recv`, strip the parentheses
//! and split on `" , "` or `","`, then `float()` each field): `(fx , fy , fz , mx , my , mz)`
//! in N and N·m, no line terminator. Forces carry 2 decimals and moments 3: the sensor's own
//! resolution (its serial stream sends Fx·100 and Mx·1000 as 16-bit integers, FT 300 manual
//! §4.4.2). No terminator because two of those readers parse one `recv` as one tuple (one
//! slices off its first and last byte, one strips `()` from both ends); a trailing newline
//! would break both. Each tuple is one write, and the socket has `TCP_NODELAY`, so a reader
//! that keeps up gets one tuple per `recv`; after a catch-up burst tuples arrive back to back.
//!
//! Commands: [`ROBOTIQ_ZERO_COMMAND`] (`SET ZRO`, the zero command of Robotiq's FT 300 driver)
//! makes later tuples relative to the wrench at that moment. A command ends at a newline, or
//! when what arrived so far is exactly a known command (URScript's `socket_send_string` sends
//! no newline). No reply is sent: none is documented, so a client must not wait for one; it
//! sees the zero in the stream. Other commands are logged and ignored.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::netft_server::SplitMix64;
use super::pacing::{LagLog, Pacer, max_burst, warn_lag};
use super::server::Shared;
use super::tcp_servers::accept_with_backoff;
use super::{LAG_REPORT_INTERVAL, LAG_WARN_LATE, Ticker};

/// Tuples per second on the stream port (the FT 300 streams at 100 Hz, manual §4.4.2).
pub const ROBOTIQ_RATE_HZ: u32 = 100;

/// The zero command on the command port.
pub const ROBOTIQ_ZERO_COMMAND: &str = "SET ZRO";

/// Commands the command port knows (for the no-newline rule); only the zero acts.
const KNOWN_COMMANDS: [&str; 4] = [ROBOTIQ_ZERO_COMMAND, "GET PYE", "GET FMW", "GET SNU"];

/// The longest command line held, bytes: a client that sends more without a newline is
/// disconnected.
const MAX_COMMAND_LEN: usize = 256;

/// One stream tuple: `(fx , fy , fz , mx , my , mz)`, forces to 0.01 N, moments to 0.001 N·m.
pub(crate) fn format_tuple(w: &[f64; 6]) -> String {
    format!(
        "({:.2} , {:.2} , {:.2} , {:.3} , {:.3} , {:.3})",
        w[0], w[1], w[2], w[3], w[4], w[5]
    )
}

/// A corrupt tuple for fault injection: framed like a good one, with an unparsable field.
fn garbage_tuple(w: &[f64; 6]) -> String {
    format!(
        "({:.2} , zz , {:.2} , {:.3} , {:.3} , {:.3})",
        w[0], w[2], w[3], w[4], w[5]
    )
}

/// Complete commands in `buf`, removed from it: lines ended by `\n` (a `\r` before it and
/// surrounding blanks trimmed), then an unterminated rest that is exactly a known command.
fn take_commands(buf: &mut Vec<u8>) -> Vec<String> {
    let mut out = Vec::new();
    while let Some(pos) = buf.iter().position(|b| *b == b'\n') {
        let line: Vec<u8> = buf.drain(..=pos).collect();
        let text = String::from_utf8_lossy(&line).trim().to_string();
        if !text.is_empty() {
            out.push(text);
        }
    }
    let rest = String::from_utf8_lossy(buf).trim().to_string();
    if KNOWN_COMMANDS.contains(&rest.as_str()) {
        buf.clear();
        out.push(rest);
    }
    out
}

pub(crate) async fn serve_stream(listener: TcpListener, shared: Arc<Shared>) {
    let mut next_id = 0u64;
    loop {
        let (stream, peer) = accept_with_backoff(&listener, "Robotiq stream").await;
        if shared.stop.load(Ordering::Relaxed) {
            return;
        }
        let _ = stream.set_nodelay(true);
        next_id += 1;
        tracing::debug!(%peer, id = next_id, "Robotiq stream connection");
        tokio::spawn(stream_connection(stream, shared.clone(), next_id));
    }
}

/// Streams tuples at [`ROBOTIQ_RATE_HZ`] until the client goes away. A late wake-up writes
/// the owed tuples at once (`pacing`), each from the newest wrench. Faults: a drop skips a
/// tuple, a corrupt one has an unparsable field, a stall stops the tuples (the connection
/// stays open).
async fn stream_connection(mut stream: TcpStream, shared: Arc<Shared>, id: u64) {
    let period = Duration::from_secs_f64(1.0 / f64::from(ROBOTIQ_RATE_HZ));
    let mut pacer = Pacer::new(Instant::now(), period, max_burst(period));
    let mut lag_log = LagLog::new(LAG_REPORT_INTERVAL, LAG_WARN_LATE);
    let plan = shared.faults;
    let mut rng = SplitMix64(shared.seed ^ 0x7271_5f66_7400_0000 ^ id.wrapping_mul(0x9E37_79B9));
    let mut text = String::new();
    loop {
        tokio::time::sleep_until(tokio::time::Instant::from_std(pacer.next_due())).await;
        if shared.stop.load(Ordering::Relaxed) {
            return;
        }
        if let Some(pause) = shared.switches.take_hiccup(Ticker::Robotiq) {
            // What a busy host does to this task: it runs again `pause` later.
            tokio::time::sleep(pause).await;
        }
        let woke = Instant::now();
        let due = pacer.due(woke);
        if due.send == 0 {
            continue;
        }
        shared.lag_counters(Ticker::Robotiq).add(&due);
        if let Some(summary) = lag_log.note(woke, &due) {
            warn_lag("Robotiq stream", period, &summary);
        }
        if shared.switches.ft_stalled.load(Ordering::Relaxed) {
            continue;
        }
        let raw = shared.snapshot_rx.borrow().arm.wrench_raw_in_sensor;
        let bias = *shared
            .robotiq_bias
            .lock()
            .unwrap_or_else(|p| p.into_inner());
        let wrench: [f64; 6] = std::array::from_fn(|i| raw[i] - bias[i]);
        text.clear();
        for _ in 0..due.send {
            if plan.ft_drop_probability > 0.0 && rng.next_f64() < plan.ft_drop_probability {
                continue;
            }
            if plan.ft_corrupt_probability > 0.0 && rng.next_f64() < plan.ft_corrupt_probability {
                text.push_str(&garbage_tuple(&wrench));
            } else {
                text.push_str(&format_tuple(&wrench));
            }
        }
        if text.is_empty() {
            continue;
        }
        if let Err(e) = stream.write_all(text.as_bytes()).await {
            tracing::debug!(id, error = %e, "Robotiq stream connection ended");
            return;
        }
    }
}

pub(crate) async fn serve_commands(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        let (stream, peer) = accept_with_backoff(&listener, "Robotiq command port").await;
        if shared.stop.load(Ordering::Relaxed) {
            return;
        }
        tracing::debug!(%peer, "Robotiq command connection");
        tokio::spawn(command_connection(stream, shared.clone()));
    }
}

async fn command_connection(mut stream: TcpStream, shared: Arc<Shared>) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 512];
    loop {
        let n = match stream.read(&mut chunk).await {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        buf.extend_from_slice(&chunk[..n]);
        for command in take_commands(&mut buf) {
            if command == ROBOTIQ_ZERO_COMMAND {
                let raw = shared.snapshot_rx.borrow().arm.wrench_raw_in_sensor;
                *shared
                    .robotiq_bias
                    .lock()
                    .unwrap_or_else(|p| p.into_inner()) = raw;
                tracing::info!(?raw, "Robotiq: zeroed (SET ZRO)");
            } else {
                tracing::warn!(%command, "Robotiq: command ignored (only SET ZRO acts)");
            }
        }
        if buf.len() > MAX_COMMAND_LEN {
            tracing::warn!(
                held = buf.len(),
                limit = MAX_COMMAND_LEN,
                "Robotiq: command longer than the limit without a newline; disconnecting"
            );
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the common ROS nodes do with one `recv`: strip the parentheses, split on commas.
    fn ros_parse(tuple: &str) -> Vec<f64> {
        tuple
            .trim_matches(|c| c == '(' || c == ')')
            .split(',')
            .map(|v| v.trim().parse().expect("a float"))
            .collect()
    }

    #[test]
    fn tuples_have_the_urcap_shape_and_the_sensor_resolution() {
        let w = [1.0, -2.345, 9.80665, 0.0123, -0.0004, 1.5];
        let t = format_tuple(&w);
        assert_eq!(t, "(1.00 , -2.35 , 9.81 , 0.012 , -0.000 , 1.500)");
        assert_eq!(ros_parse(&t), vec![1.0, -2.35, 9.81, 0.012, -0.0, 1.5]);
        // The other reader: slice off the first and last byte, split on " , ".
        let fields: Vec<f64> = t[1..t.len() - 1]
            .split(" , ")
            .map(|v| v.parse().expect("float"))
            .collect();
        assert_eq!(fields.len(), 6);
    }

    #[test]
    fn a_garbage_tuple_is_framed_but_does_not_parse() {
        let g = garbage_tuple(&[1.0; 6]);
        assert!(g.starts_with('(') && g.ends_with(')'), "{g}");
        let fields: Vec<&str> = g
            .trim_matches(|c| c == '(' || c == ')')
            .split(',')
            .collect();
        assert_eq!(fields.len(), 6);
        assert!(fields.iter().any(|f| f.trim().parse::<f64>().is_err()));
    }

    #[test]
    fn commands_end_at_a_newline_or_when_complete() {
        let mut buf = b"SET ZRO\r\nGET FMW\nSET".to_vec();
        assert_eq!(take_commands(&mut buf), vec!["SET ZRO", "GET FMW"]);
        assert_eq!(buf, b"SET");
        buf.extend_from_slice(b" ZRO");
        assert_eq!(
            take_commands(&mut buf),
            vec!["SET ZRO"],
            "no newline needed"
        );
        assert!(buf.is_empty());
        let mut junk = b"HELLO".to_vec();
        assert!(take_commands(&mut junk).is_empty());
        assert_eq!(
            junk, b"HELLO",
            "an unknown unterminated text waits for its newline"
        );
    }
}
