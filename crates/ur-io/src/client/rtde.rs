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

    /// The next whole package, if buffered.
    fn next_frame(&mut self, peer: &str) -> Result<Option<Vec<u8>>, ClientError> {
        let pending = &self.buf[self.start..];
        let len = frame_len(pending).map_err(|source| ClientError::Decode {
            peer: peer.to_string(),
            source,
        })?;
        match len {
            Some(n) if pending.len() >= n => {
                let frame = pending[..n].to_vec();
                self.start += n;
                if self.start == self.buf.len() {
                    self.buf.clear();
                    self.start = 0;
                }
                Ok(Some(frame))
            }
            _ => Ok(None),
        }
    }

    async fn fill(
        &mut self,
        stream: &mut (impl AsyncReadExt + Unpin),
        peer: &str,
    ) -> Result<(), ClientError> {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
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
            if let Some(frame) = self.frames.next_frame(&self.peer)? {
                return Reply::decode(&frame, self.version).map_err(|source| ClientError::Decode {
                    peer: self.peer.clone(),
                    source,
                });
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
            if let Some(frame) = self.frames.next_frame(&self.peer)? {
                return Reply::decode(&frame, self.version).map_err(|source| ClientError::Decode {
                    peer: self.peer.clone(),
                    source,
                });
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
        matches!(frame_len(&self.frames.buf[self.frames.start..]), Ok(Some(n)) if self.frames.buf.len() - self.frames.start >= n)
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
        self.buf.clear();
        // Encode without cloning the payload: header, recipe id, values.
        let size = u16::try_from(3 + usize::from(data.recipe_id.is_some()) + data.payload.len())
            .unwrap_or(u16::MAX);
        self.buf.extend_from_slice(&size.to_be_bytes());
        self.buf.push(crate::rtde::package_type::DATA_PACKAGE);
        if let Some(id) = data.recipe_id {
            self.buf.push(id);
        }
        self.buf.extend_from_slice(&data.payload);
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
