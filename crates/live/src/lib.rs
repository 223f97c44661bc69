//! A run's channels, live: the messages of the MCAP run log (`peghole-log`'s channels and
//! schemas, the same bytes) served over the Foxglove WebSocket protocol to any number of
//! viewers while the run goes on (docs/live.md).
//!
//! The control loop feeds a [`LiveHandle`] as it feeds the logger: a `try_send` of a
//! fixed-size event into a bounded queue that never blocks; a full queue drops and counts. The
//! [`LiveServer`]'s thread encodes each event with `peghole_log::MessageEncoder`, keeps the
//! latest messages of every channel for clients that connect mid-run, and offers each message
//! to every subscribed client's own bounded queue: a slow client loses messages (counted in
//! [`LiveSummary`], reported on `/log`), never the run. Clients that offer the subprotocol
//! `foxglove.websocket.v1` (`@foxglove/ws-protocol`, Lichtblick) and `foxglove.sdk.v1`
//! (Foxglove) are both served; [`protocol`] is the sans-I/O codec.
//!
//! The address is checked and bound in [`LiveServer::start`], before anything moves: one that
//! is not loopback is refused unless [`LiveConfig::allow_non_loopback`], one in use is refused,
//! each naming the address.
//!
//! ```
//! use peghole_live::{LiveConfig, LiveServer};
//! use peghole_log::{CycleRecord, RunMeta};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let config = LiveConfig { addr: "127.0.0.1:0".parse()?, allow_non_loopback: false };
//! let server = LiveServer::start(&config, &RunMeta::default())?;
//! println!("open {} in Foxglove", server.url());
//! let live = server.handle(); // give this to the control loop
//! for cycle in 0..100 {
//!     live.push(&CycleRecord { cycle, time_s: cycle as f64 * 0.002, ..CycleRecord::default() });
//! }
//! let summary = server.finish()?;
//! assert_eq!((summary.clients, summary.dropped), (0, 0));
//!
//! // Not loopback: refused, naming the address.
//! let public = LiveConfig { addr: "0.0.0.0:8765".parse()?, allow_non_loopback: false };
//! let err = LiveServer::start(&public, &RunMeta::default()).err().unwrap();
//! assert!(err.to_string().contains("0.0.0.0:8765"));
//! # Ok(())
//! # }
//! ```

mod error;
pub mod protocol;
mod server;
#[cfg(feature = "task")]
mod task_sink;

pub use error::LiveError;
pub use server::{
    CLIENT_QUEUE_CAPACITY, DEFAULT_ADDR, FLUSH_TIMEOUT, HANDSHAKE_TIMEOUT, LiveConfig, LiveHandle,
    LiveServer, LiveSummary, POLL_INTERVAL, QUEUE_CAPACITY, SUBSCRIBE_SETTLE,
};
#[cfg(feature = "task")]
pub use task_sink::LiveSink;
