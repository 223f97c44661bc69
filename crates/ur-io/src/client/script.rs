//! Script sender (TCP 30002 secondary / 30003 realtime).

use std::time::Duration;

use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

use super::{ClientError, connect_tcp, timed};

/// A connection to a script port. It stays open after a send (closing at once can lose the
/// program on a real controller, docs/protocols.md §2.1); state pushed by the controller on this
/// port is never read, the controller drops it for a slow reader.
#[derive(Debug)]
pub struct ScriptClient {
    stream: TcpStream,
    peer: String,
    timeout: Duration,
}

impl ScriptClient {
    /// Connects to `host:port`.
    pub async fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, ClientError> {
        let (stream, peer) = connect_tcp(host, port, "script connect", timeout).await?;
        Ok(Self {
            stream,
            peer,
            timeout,
        })
    }

    /// Sends a program (or one line); a trailing newline is added if missing. A new program
    /// replaces the running one.
    pub async fn send(&mut self, script: &str) -> Result<(), ClientError> {
        let mut text = script.to_string();
        if !text.ends_with('\n') {
            text.push('\n');
        }
        let peer = self.peer.clone();
        timed(
            &peer,
            "script write",
            self.timeout,
            self.stream.write_all(text.as_bytes()),
        )
        .await
    }
}
