//! tokio clients around the codecs. Every wait is bounded by a timeout.

mod dashboard;
mod netft;
mod robotiq;
mod rtde;
mod script;
mod sensor;

pub use dashboard::DashboardClient;
pub use netft::{NetFtClient, NetFtSample, NetFtSensor, fetch_counts_http, fetch_counts_tcp};
pub use robotiq::RobotiqSensor;
pub use rtde::{BlockingRtdeReader, BlockingRtdeWriter, RtdeClient, RtdeReader, RtdeWriter};
pub use script::ScriptClient;

use std::time::Duration;

use tokio::io::{AsyncBufRead, AsyncBufReadExt, AsyncReadExt};

use crate::error::DecodeError;
use crate::netft::{ConfigError, FtStatus};
use crate::rtde::RecipeError;

/// Why a client call failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// A socket operation failed.
    #[error("{peer}: {what}")]
    Io {
        /// The peer address.
        peer: String,
        /// The operation ("UDP bind", "RTDE write").
        what: &'static str,
        /// What the operating system reported.
        #[source]
        source: std::io::Error,
    },
    /// The peer sent nothing in time.
    #[error("{peer}: no {what} within {timeout_ms:.1} ms")]
    Timeout {
        /// The peer address.
        peer: String,
        /// What was awaited.
        what: &'static str,
        /// The limit, ms.
        timeout_ms: f64,
    },
    /// The peer closed the connection.
    #[error("{peer}: connection closed by the peer")]
    Closed {
        /// The peer address.
        peer: String,
    },
    /// The peer sent bytes that do not decode.
    #[error("{peer}: malformed message")]
    Decode {
        /// The peer address.
        peer: String,
        /// What is wrong with the bytes, naming the message.
        #[source]
        source: DecodeError,
    },
    /// A recipe was refused (the source names the variable).
    #[error("{peer}: RTDE recipe refused")]
    Recipe {
        /// The peer address.
        peer: String,
        /// Why, naming the variable.
        #[source]
        source: RecipeError,
    },
    /// The peer answered, but not as the protocol requires.
    #[error("{peer}: {detail}")]
    Protocol {
        /// The peer address.
        peer: String,
        /// What was wrong.
        detail: String,
    },
    /// The sensor's configuration gives no usable counts per unit.
    #[error("{peer}: no usable counts per unit")]
    Config {
        /// The peer address.
        peer: String,
        /// What in the configuration is unusable.
        #[source]
        source: ConfigError,
    },
    /// The sensor reported a fault in its status word (saturation, errors).
    #[error("{peer}: sensor fault, {}", status.describe())]
    SensorFault {
        /// The peer address.
        peer: String,
        /// The status word.
        status: FtStatus,
    },
}

/// Reads one `\n`-terminated line of at most `max_len` bytes (the newline and a `\r` before
/// it are stripped; invalid UTF-8 is replaced). `Ok(None)` at a clean end of stream; an
/// `InvalidData` error when `max_len` bytes arrive without a newline, so a peer that never
/// ends its line costs `max_len` bytes, not all it sends.
pub async fn read_line_capped<R: AsyncBufRead + Unpin>(
    reader: &mut R,
    max_len: usize,
) -> std::io::Result<Option<String>> {
    let mut line = Vec::new();
    let limit = u64::try_from(max_len).unwrap_or(u64::MAX).saturating_add(1);
    let n = (&mut *reader)
        .take(limit)
        .read_until(b'\n', &mut line)
        .await?;
    if n == 0 {
        return Ok(None);
    }
    if line.last() != Some(&b'\n') && line.len() > max_len {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("line longer than {max_len} bytes without a newline"),
        ));
    }
    while matches!(line.last(), Some(b'\n' | b'\r')) {
        line.pop();
    }
    Ok(Some(String::from_utf8_lossy(&line).into_owned()))
}

pub(crate) fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Connects to `host:port` within `timeout`, with Nagle off (every UR/ATI message is one small
/// write that Nagle would hold back by up to 40 ms). Returns the stream and the `host:port`
/// name errors use.
pub(crate) async fn connect_tcp(
    host: &str,
    port: u16,
    what: &'static str,
    timeout: Duration,
) -> Result<(tokio::net::TcpStream, String), ClientError> {
    let peer = format!("{host}:{port}");
    let stream = timed(
        &peer,
        what,
        timeout,
        tokio::net::TcpStream::connect((host, port)),
    )
    .await?;
    stream.set_nodelay(true).map_err(|source| ClientError::Io {
        peer: peer.clone(),
        what: "set TCP_NODELAY",
        source,
    })?;
    Ok((stream, peer))
}

/// Runs `fut` with a timeout, mapping both failure modes to [`ClientError`].
pub(crate) async fn timed<T>(
    peer: &str,
    what: &'static str,
    timeout: Duration,
    fut: impl std::future::Future<Output = std::io::Result<T>>,
) -> Result<T, ClientError> {
    match tokio::time::timeout(timeout, fut).await {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(source)) => Err(ClientError::Io {
            peer: peer.to_string(),
            what,
            source,
        }),
        Err(_) => Err(ClientError::Timeout {
            peer: peer.to_string(),
            what,
            timeout_ms: ms(timeout),
        }),
    }
}
