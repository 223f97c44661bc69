//! RTDE client: v2 negotiation, controller version, recipes, start/pause, streaming decode.

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};

use super::{ClientError, connect_tcp, timed};
use crate::rtde::{
    ControllerVersion, DataPackage, ProtocolVersion, Recipe, Reply, Request, frame_len,
};

/// Reads whole RTDE packages off a byte stream.
#[derive(Debug)]
struct FrameReader {
    buf: Vec<u8>,
    start: usize,
}

impl FrameReader {
    fn new() -> Self {
        Self {
            buf: Vec::with_capacity(8192),
            start: 0,
        }
    }

    /// The next whole package, decoded in place, if buffered.
    fn next_reply(
        &mut self,
        peer: &str,
        version: ProtocolVersion,
    ) -> Result<Option<Reply>, ClientError> {
        let decode = |source| ClientError::Decode {
            peer: peer.to_string(),
            source,
        };
        let pending = &self.buf[self.start..];
        match frame_len(pending).map_err(decode)? {
            Some(n) if pending.len() >= n => {
                // Consumed whether or not it decodes: a bad package is not read twice.
                let reply = Reply::decode(&pending[..n], version);
                self.start += n;
                if self.start == self.buf.len() {
                    self.buf.clear();
                    self.start = 0;
                }
                reply.map(Some).map_err(decode)
            }
            _ => Ok(None),
        }
    }

    /// Whether a whole package is buffered.
    fn has_frame(&self) -> bool {
        let pending = &self.buf[self.start..];
        matches!(frame_len(pending), Ok(Some(n)) if pending.len() >= n)
    }

    fn compact(&mut self) {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
    }

    /// One blocking read: everything the socket holds, up to 8 KiB, so a caller that fell
    /// behind gets its whole backlog at once.
    fn fill_blocking(
        &mut self,
        stream: &mut std::net::TcpStream,
        peer: &str,
    ) -> Result<(), ClientError> {
        self.compact();
        let mut chunk = [0u8; 8192];
        let n = loop {
            match std::io::Read::read(stream, &mut chunk) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(ClientError::Io {
                        peer: peer.to_string(),
                        what: "RTDE read",
                        source,
                    });
                }
            }
        };
        if n == 0 {
            return Err(ClientError::Closed {
                peer: peer.to_string(),
            });
        }
        self.buf.extend_from_slice(&chunk[..n]);
        Ok(())
    }

    async fn fill(
        &mut self,
        stream: &mut (impl AsyncReadExt + Unpin),
        peer: &str,
    ) -> Result<(), ClientError> {
        self.compact();
        let mut chunk = [0u8; 4096];
        let n = stream
            .read(&mut chunk)
            .await
            .map_err(|source| ClientError::Io {
                peer: peer.to_string(),
                what: "RTDE read",
                source,
            })?;
        if n == 0 {
            return Err(ClientError::Closed {
                peer: peer.to_string(),
            });
        }
        self.buf.extend_from_slice(&chunk[..n]);
        Ok(())
    }
}

/// An RTDE connection during setup (before it is split for streaming).
#[derive(Debug)]
pub struct RtdeClient {
    stream: TcpStream,
    frames: FrameReader,
    peer: String,
    version: ProtocolVersion,
    timeout: Duration,
}

impl RtdeClient {
    /// Connects to `host:port` (30004 on a controller). `timeout` bounds every later wait for
    /// a reply.
    pub async fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, ClientError> {
        let (stream, peer) = connect_tcp(host, port, "RTDE connect", timeout).await?;
        Ok(Self {
            stream,
            frames: FrameReader::new(),
            peer,
            version: ProtocolVersion::V1,
            timeout,
        })
    }

    /// The peer address, for messages.
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// Sends one request.
    pub async fn send(&mut self, request: &Request) -> Result<(), ClientError> {
        let mut out = Vec::new();
        request.encode(&mut out);
        let peer = self.peer.clone();
        timed(
            &peer,
            "RTDE write",
            self.timeout,
            self.stream.write_all(&out),
        )
        .await
    }

    /// The next package from the controller.
    pub async fn recv(&mut self) -> Result<Reply, ClientError> {
        let deadline = tokio::time::Instant::now() + self.timeout;
        loop {
            if let Some(reply) = self.frames.next_reply(&self.peer, self.version)? {
                return Ok(reply);
            }
            let peer = self.peer.clone();
            match tokio::time::timeout_at(deadline, self.frames.fill(&mut self.stream, &peer)).await
            {
                Ok(r) => r?,
                Err(_) => {
                    return Err(ClientError::Timeout {
                        peer,
                        what: "RTDE package",
                        timeout_ms: super::ms(self.timeout),
                    });
                }
            }
        }
    }

    /// Sends `request` and waits for the reply of the same type, skipping text messages and
    /// data packages in between (as `rtde.py` does, `rtde.py:305-369`).
    async fn request(
        &mut self,
        request: Request,
        matches: fn(&Reply) -> bool,
    ) -> Result<Reply, ClientError> {
        self.send(&request).await?;
        loop {
            let reply = self.recv().await?;
            if matches(&reply) {
                return Ok(reply);
            }
            if let Reply::Text(t) = &reply {
                tracing::info!(peer = %self.peer, message = %t.message, "RTDE text message during setup");
            }
        }
    }

    /// Asks for protocol version 2 (needed for output frequency and recipe ids).
    pub async fn negotiate_v2(&mut self) -> Result<(), ClientError> {
        let r = self
            .request(Request::RequestProtocolVersion { version: 2 }, |r| {
                matches!(r, Reply::ProtocolVersion { .. })
            })
            .await?;
        if r != (Reply::ProtocolVersion { accepted: true }) {
            return Err(ClientError::Protocol {
                peer: self.peer.clone(),
                detail: "controller refused RTDE protocol version 2".into(),
            });
        }
        self.version = ProtocolVersion::V2;
        Ok(())
    }

    /// The controller software version.
    pub async fn controller_version(&mut self) -> Result<ControllerVersion, ClientError> {
        match self
            .request(Request::GetUrcontrolVersion, |r| {
                matches!(r, Reply::UrcontrolVersion(_))
            })
            .await?
        {
            Reply::UrcontrolVersion(v) => Ok(v),
            other => Err(self.unexpected("v", &other)),
        }
    }

    fn unexpected(&self, what: &str, reply: &Reply) -> ClientError {
        ClientError::Protocol {
            peer: self.peer.clone(),
            detail: format!("expected a {what} reply, got {reply:?}"),
        }
    }

    /// Sets up the output recipe at `frequency_hz`; a refused variable is an error naming it.
    pub async fn setup_outputs(
        &mut self,
        frequency_hz: f64,
        variables: &[&str],
    ) -> Result<Recipe, ClientError> {
        let variables: Vec<String> = variables.iter().map(|s| s.to_string()).collect();
        let frequency_hz = (self.version == ProtocolVersion::V2).then_some(frequency_hz);
        let reply = self
            .request(
                Request::SetupOutputs {
                    frequency_hz,
                    variables: variables.clone(),
                },
                |r| matches!(r, Reply::SetupOutputs { .. }),
            )
            .await?;
        let Reply::SetupOutputs { recipe_id, types } = reply else {
            return Err(self.unexpected("O", &reply));
        };
        Recipe::from_reply(recipe_id.unwrap_or(1), &variables, &types).map_err(|source| {
            ClientError::Recipe {
                peer: self.peer.clone(),
                source,
            }
        })
    }

    /// Sets up an input recipe; `IN_USE`/`NOT_FOUND` are errors naming the variable.
    pub async fn setup_inputs(&mut self, variables: &[&str]) -> Result<Recipe, ClientError> {
        let variables: Vec<String> = variables.iter().map(|s| s.to_string()).collect();
        let reply = self
            .request(
                Request::SetupInputs {
                    variables: variables.clone(),
                },
                |r| matches!(r, Reply::SetupInputs { .. }),
            )
            .await?;
        let Reply::SetupInputs { recipe_id, types } = reply else {
            return Err(self.unexpected("I", &reply));
        };
        Recipe::from_reply(recipe_id, &variables, &types).map_err(|source| ClientError::Recipe {
            peer: self.peer.clone(),
            source,
        })
    }

    /// Starts the output stream.
    pub async fn start(&mut self) -> Result<(), ClientError> {
        match self
            .request(Request::Start, |r| matches!(r, Reply::Start { .. }))
            .await?
        {
            Reply::Start { accepted: true } => Ok(()),
            _ => Err(ClientError::Protocol {
                peer: self.peer.clone(),
                detail: "controller refused RTDE start".into(),
            }),
        }
    }

    /// Pauses the output stream.
    pub async fn pause(&mut self) -> Result<(), ClientError> {
        match self
            .request(Request::Pause, |r| matches!(r, Reply::Pause { .. }))
            .await?
        {
            Reply::Pause { accepted: true } => Ok(()),
            _ => Err(ClientError::Protocol {
                peer: self.peer.clone(),
                detail: "controller refused RTDE pause".into(),
            }),
        }
    }

    /// Sends an input data package.
    pub async fn send_data(&mut self, data: DataPackage) -> Result<(), ClientError> {
        self.send(&Request::Data(data)).await
    }

    /// The next output data package (text messages are logged and skipped).
    pub async fn recv_data(&mut self) -> Result<DataPackage, ClientError> {
        loop {
            match self.recv().await? {
                Reply::Data(d) => return Ok(d),
                Reply::Text(t) => {
                    tracing::info!(peer = %self.peer, message = %t.message, "RTDE text message")
                }
                other => return Err(self.unexpected("U", &other)),
            }
        }
    }

    /// Hands the started connection to a dedicated control thread as blocking `std` sockets.
    ///
    /// At 500 Hz every hop between threads costs a wake-up, and on a loaded or virtual machine
    /// a wake-up is the largest term in the latency from a state package's arrival to the
    /// command that answers it. With these halves the package wakes the thread that answers
    /// it, straight from the kernel. Bytes already buffered during setup are kept. Call it from
    /// inside the runtime that made the connection. The writer is a separate handle on the
    /// same socket, so a supervising thread can send a stop while the control thread waits.
    pub fn into_blocking(self) -> Result<(BlockingRtdeReader, BlockingRtdeWriter), ClientError> {
        let peer = self.peer;
        let io = |what: &'static str| {
            let peer = peer.clone();
            move |source| ClientError::Io { peer, what, source }
        };
        let stream = self.stream.into_std().map_err(io("RTDE into_std"))?;
        stream
            .set_nonblocking(false)
            .map_err(io("RTDE set blocking"))?;
        let write = stream.try_clone().map_err(io("RTDE clone socket"))?;
        write
            .set_write_timeout(Some(self.timeout))
            .map_err(io("RTDE set write timeout"))?;
        Ok((
            BlockingRtdeReader {
                stream,
                frames: self.frames,
                peer: peer.clone(),
                version: self.version,
                read_timeout: None,
                last_read: std::time::Instant::now(),
            },
            BlockingRtdeWriter {
                stream: write,
                peer,
                buf: Vec::with_capacity(128),
                timeout: self.timeout,
            },
        ))
    }

    /// Splits the connection for streaming: one task reads outputs, another sends inputs.
    pub fn into_split(self) -> (RtdeReader, RtdeWriter) {
        let (r, w) = self.stream.into_split();
        (
            RtdeReader {
                stream: r,
                frames: self.frames,
                peer: self.peer.clone(),
                version: self.version,
            },
            RtdeWriter {
                stream: w,
                peer: self.peer,
                buf: Vec::with_capacity(128),
            },
        )
    }
}

/// The reading half of a streaming RTDE connection.
#[derive(Debug)]
pub struct RtdeReader {
    stream: OwnedReadHalf,
    frames: FrameReader,
    peer: String,
    version: ProtocolVersion,
}

impl RtdeReader {
    /// The next package, waiting at most `timeout` (the caller's stall limit).
    pub async fn recv(&mut self, timeout: Duration) -> Result<Reply, ClientError> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            if let Some(reply) = self.frames.next_reply(&self.peer, self.version)? {
                return Ok(reply);
            }
            let peer = self.peer.clone();
            match tokio::time::timeout_at(deadline, self.frames.fill(&mut self.stream, &peer)).await
            {
                Ok(r) => r?,
                Err(_) => {
                    return Err(ClientError::Timeout {
                        peer,
                        what: "RTDE package",
                        timeout_ms: super::ms(timeout),
                    });
                }
            }
        }
    }

    /// Whether another whole package is already buffered (a reader that wants the newest
    /// sample drains these first).
    pub fn has_buffered_frame(&self) -> bool {
        self.frames.has_frame()
    }
}

/// The writing half of a streaming RTDE connection.
#[derive(Debug)]
pub struct RtdeWriter {
    stream: OwnedWriteHalf,
    peer: String,
    buf: Vec<u8>,
}

impl RtdeWriter {
    /// Sends an input data package.
    pub async fn send_data(
        &mut self,
        data: &DataPackage,
        timeout: Duration,
    ) -> Result<(), ClientError> {
        encode_data(&mut self.buf, data);
        let peer = self.peer.clone();
        timed(
            &peer,
            "RTDE write",
            timeout,
            self.stream.write_all(&self.buf),
        )
        .await
    }
}

/// The reading half of a streaming RTDE connection, blocking, for a control thread
/// ([`RtdeClient::into_blocking`]).
#[derive(Debug)]
pub struct BlockingRtdeReader {
    stream: std::net::TcpStream,
    frames: FrameReader,
    peer: String,
    version: ProtocolVersion,
    /// The socket's read timeout as last set (a syscall saved when it is unchanged).
    read_timeout: Option<Duration>,
    /// When the last read returned bytes.
    last_read: std::time::Instant,
}

impl BlockingRtdeReader {
    /// The next package and when the read that completed it returned, waiting at most
    /// `timeout` (the caller's stall limit). A buffered package returns at once; otherwise at
    /// least one read is made, so a caller that comes late (a zero timeout) still gets what
    /// the socket already holds, waiting at most 1 ms more.
    pub fn recv(&mut self, timeout: Duration) -> Result<(Reply, std::time::Instant), ClientError> {
        let deadline = std::time::Instant::now() + timeout;
        let mut read_once = false;
        loop {
            if let Some(reply) = self.frames.next_reply(&self.peer, self.version)? {
                return Ok((reply, self.last_read));
            }
            let remaining = deadline.saturating_duration_since(std::time::Instant::now());
            if read_once && remaining.is_zero() {
                return Err(self.timeout_error(timeout));
            }
            // Whole milliseconds, rounded up, at least one: the wait is a stall limit, an
            // unchanged value costs no syscall, and a zero would mean "block forever".
            let limit = Duration::from_millis(remaining.as_micros().div_ceil(1000).max(1) as u64);
            if self.read_timeout != Some(limit) {
                self.stream
                    .set_read_timeout(Some(limit))
                    .map_err(|source| ClientError::Io {
                        peer: self.peer.clone(),
                        what: "RTDE set read timeout",
                        source,
                    })?;
                self.read_timeout = Some(limit);
            }
            read_once = true;
            match self.frames.fill_blocking(&mut self.stream, &self.peer) {
                Ok(()) => self.last_read = std::time::Instant::now(),
                Err(ClientError::Io { source, .. })
                    if matches!(
                        source.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e),
            }
        }
    }

    fn timeout_error(&self, timeout: Duration) -> ClientError {
        ClientError::Timeout {
            peer: self.peer.clone(),
            what: "RTDE package",
            timeout_ms: super::ms(timeout),
        }
    }

    /// Whether another whole package is already buffered (a reader that wants the newest
    /// sample drains these first).
    pub fn has_buffered_frame(&self) -> bool {
        self.frames.has_frame()
    }
}

/// The writing half of a streaming RTDE connection, blocking ([`RtdeClient::into_blocking`]).
#[derive(Debug)]
pub struct BlockingRtdeWriter {
    stream: std::net::TcpStream,
    peer: String,
    buf: Vec<u8>,
    timeout: Duration,
}

impl BlockingRtdeWriter {
    /// Sends an input data package: one `write`, bounded by the connection's timeout.
    pub fn send_data(&mut self, data: &DataPackage) -> Result<(), ClientError> {
        encode_data(&mut self.buf, data);
        std::io::Write::write_all(&mut self.stream, &self.buf).map_err(|source| {
            if matches!(
                source.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) {
                ClientError::Timeout {
                    peer: self.peer.clone(),
                    what: "RTDE write",
                    timeout_ms: super::ms(self.timeout),
                }
            } else {
                ClientError::Io {
                    peer: self.peer.clone(),
                    what: "RTDE write",
                    source,
                }
            }
        })
    }
}

/// An input data package's bytes, without cloning the payload: header, recipe id, values.
fn encode_data(buf: &mut Vec<u8>, data: &DataPackage) {
    buf.clear();
    let size = u16::try_from(3 + usize::from(data.recipe_id.is_some()) + data.payload.len())
        .unwrap_or(u16::MAX);
    buf.extend_from_slice(&size.to_be_bytes());
    buf.push(crate::rtde::package_type::DATA_PACKAGE);
    if let Some(id) = data.recipe_id {
        buf.push(id);
    }
    buf.extend_from_slice(&data.payload);
}

#[cfg(test)]
mod tests {
    use std::io::{Read, Write};
    use std::net::TcpListener;

    use super::*;

    fn data(payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        Reply::Data(DataPackage {
            recipe_id: None,
            payload: payload.to_vec(),
        })
        .encode(&mut out);
        out
    }

    /// A started connection handed to blocking halves, with the peer's end of the socket.
    fn blocking_pair() -> (BlockingRtdeReader, BlockingRtdeWriter, std::net::TcpStream) {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let (reader, writer) = rt.block_on(async {
            RtdeClient::connect("127.0.0.1", port, Duration::from_millis(500))
                .await
                .expect("connects")
                .into_blocking()
                .expect("into_blocking")
        });
        let (peer, _) = listener.accept().expect("accept");
        (reader, writer, peer)
    }

    #[test]
    fn blocking_reader_returns_each_package_and_reports_the_backlog() {
        let (mut reader, _writer, mut peer) = blocking_pair();
        let mut bytes = data(&[1, 2, 3]);
        bytes.extend(data(&[4, 5]));
        peer.write_all(&bytes).expect("write");
        let (first, at) = reader.recv(Duration::from_secs(1)).expect("first");
        assert!(matches!(first, Reply::Data(d) if d.payload == [1, 2, 3]));
        assert!(
            reader.has_buffered_frame(),
            "the second package came in the same read"
        );
        let (second, at2) = reader.recv(Duration::ZERO).expect("buffered, no wait");
        assert!(matches!(second, Reply::Data(d) if d.payload == [4, 5]));
        assert_eq!(at, at2, "both were completed by one read");
        assert!(!reader.has_buffered_frame());
    }

    #[test]
    fn blocking_reader_times_out_then_reports_the_close() {
        let (mut reader, _writer, peer) = blocking_pair();
        let begin = std::time::Instant::now();
        let err = reader.recv(Duration::from_millis(30)).expect_err("silence");
        assert!(matches!(err, ClientError::Timeout { .. }), "{err}");
        let waited = begin.elapsed();
        assert!(waited >= Duration::from_millis(30), "{waited:?}");
        drop(peer);
        let err = reader.recv(Duration::from_secs(1)).expect_err("closed");
        assert!(matches!(err, ClientError::Closed { .. }), "{err}");
    }

    #[test]
    fn blocking_reader_refuses_a_bad_header() {
        let (mut reader, _writer, mut peer) = blocking_pair();
        // A size field below the 3-byte header is impossible.
        peer.write_all(&[0x00, 0x01, b'U']).expect("write");
        let err = reader.recv(Duration::from_secs(1)).expect_err("bad header");
        assert!(matches!(err, ClientError::Decode { .. }), "{err}");
    }

    #[test]
    fn blocking_writer_sends_the_package_bytes() {
        let (_reader, mut writer, mut peer) = blocking_pair();
        let package = DataPackage {
            recipe_id: Some(7),
            payload: vec![0xAA, 0xBB],
        };
        writer.send_data(&package).expect("send");
        let mut got = [0u8; 6];
        peer.read_exact(&mut got).expect("read");
        assert_eq!(got, [0x00, 0x06, b'U', 7, 0xAA, 0xBB]);
    }
}
