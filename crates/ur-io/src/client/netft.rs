//! Net F/T client: RDT streaming over UDP, counts per unit over HTTP or TCP 49151.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpStream, UdpSocket};

use super::sensor::{SensorStream, SharedState, lock};
use super::{ClientError, timed};
use crate::netft::{
    CALINFO_REPLY_LEN, CalInfo, ConfigError, CountsPerUnit, FtStatus, MAX_HTTP_REPLY_LEN,
    RdtCommand, RdtRecord, RdtRequest, SequenceEvent, SequenceTracker, encode_readcalinfo,
    parse_http_reply,
};
use crate::sensor::{FtReading, SensorError, SensorInfo, StreamCounts, WristSensor};

/// Malformed datagrams in a row before the stream counts as broken (pynetft uses 10 too).
const MAX_MALFORMED_IN_A_ROW: u32 = 10;

/// One record, converted to SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtSample {
    /// `rdt_sequence` of the record.
    pub rdt_sequence: u32,
    /// `ft_sequence` (internal 7 kHz sample counter).
    pub ft_sequence: u32,
    /// Status word (healthy or the latched-monitor warning; faults are errors).
    pub status: FtStatus,
    /// `[Fx, Fy, Fz]` N, `[Tx, Ty, Tz]` N·m, in the sensor frame, raw (bias included unless a
    /// software bias was set on the box).
    pub wrench_raw_in_sensor: [f64; 6],
}

/// An RDT client on a UDP socket connected to the box (so only its port-49152 replies count).
#[derive(Debug)]
pub struct NetFtClient {
    socket: UdpSocket,
    peer: String,
    target: std::net::SocketAddr,
    counts: CountsPerUnit,
    tracker: SequenceTracker,
    malformed_in_a_row: u32,
    /// Malformed datagrams dropped so far.
    pub malformed: u64,
}

impl NetFtClient {
    /// Binds an ephemeral local port on the matching address family and connects it to
    /// `host:rdt_port` (49152 on a real box).
    pub async fn connect(
        host: &str,
        rdt_port: u16,
        counts: CountsPerUnit,
    ) -> Result<Self, ClientError> {
        let peer = format!("{host}:{rdt_port}");
        let target = tokio::net::lookup_host((host, rdt_port))
            .await
            .map_err(|source| ClientError::Io {
                peer: peer.clone(),
                what: "resolve",
                source,
            })?
            .next()
            .ok_or_else(|| ClientError::Protocol {
                peer: peer.clone(),
                detail: "host has no address".into(),
            })?;
        let local: std::net::SocketAddr = if target.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            ([0u16; 8], 0).into()
        };
        let socket = UdpSocket::bind(local)
            .await
            .map_err(|source| ClientError::Io {
                peer: peer.clone(),
                what: "UDP bind",
                source,
            })?;
        socket
            .connect(target)
            .await
            .map_err(|source| ClientError::Io {
                peer: peer.clone(),
                what: "UDP connect",
                source,
            })?;
        Ok(Self {
            socket,
            peer,
            target,
            counts,
            tracker: SequenceTracker::new(),
            malformed_in_a_row: 0,
            malformed: 0,
        })
    }

    /// The peer address.
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// The box's resolved address (the one the socket is connected to).
    pub fn peer_addr(&self) -> std::net::SocketAddr {
        self.target
    }

    /// Counts per unit in use.
    pub fn counts_per_unit(&self) -> &CountsPerUnit {
        &self.counts
    }

    /// Loss, reorder and receive counts so far.
    pub fn sequence(&self) -> &SequenceTracker {
        &self.tracker
    }

    async fn request(&self, command: RdtCommand, sample_count: u32) -> Result<(), ClientError> {
        let mut out = Vec::with_capacity(8);
        RdtRequest {
            command,
            sample_count,
        }
        .encode(&mut out);
        self.socket
            .send(&out)
            .await
            .map_err(|source| ClientError::Io {
                peer: self.peer.clone(),
                what: "RDT request",
                source,
            })?;
        Ok(())
    }

    /// Starts infinite real-time streaming; `rdt_sequence` restarts at 1.
    pub async fn start_streaming(&mut self) -> Result<(), ClientError> {
        self.tracker.restart();
        self.request(RdtCommand::StartRealtime, 0).await
    }

    /// Stops streaming.
    pub async fn stop_streaming(&mut self) -> Result<(), ClientError> {
        self.request(RdtCommand::Stop, 0).await
    }

    /// Sets the box's software bias (tares the current load).
    pub async fn bias(&mut self) -> Result<(), ClientError> {
        self.request(RdtCommand::SetSoftwareBias, 0).await
    }

    /// The next in-order record, waiting at most `timeout`. Stale (late or duplicated) records
    /// are dropped and counted; malformed datagrams are dropped and counted, and ten in a row
    /// are an error. A fault status (saturation, error bits) is returned as
    /// [`ClientError::SensorFault`].
    pub async fn recv(&mut self, timeout: Duration) -> Result<NetFtSample, ClientError> {
        let deadline = tokio::time::Instant::now() + timeout;
        let mut buf = [0u8; 1500];
        loop {
            let n = match tokio::time::timeout_at(deadline, self.socket.recv(&mut buf)).await {
                Ok(Ok(n)) => n,
                Ok(Err(source)) => {
                    return Err(ClientError::Io {
                        peer: self.peer.clone(),
                        what: "RDT receive",
                        source,
                    });
                }
                Err(_) => {
                    return Err(ClientError::Timeout {
                        peer: self.peer.clone(),
                        what: "RDT record",
                        timeout_ms: super::ms(timeout),
                    });
                }
            };
            let records = match RdtRecord::decode_datagram(&buf[..n]) {
                Ok(r) => {
                    self.malformed_in_a_row = 0;
                    r
                }
                Err(source) => {
                    self.malformed += 1;
                    self.malformed_in_a_row += 1;
                    if self.malformed_in_a_row >= MAX_MALFORMED_IN_A_ROW {
                        return Err(ClientError::Decode {
                            peer: self.peer.clone(),
                            source,
                        });
                    }
                    tracing::warn!(peer = %self.peer, error = %source, "dropping malformed RDT datagram");
                    continue;
                }
            };
            // Buffered mode sends several records per datagram: keep the newest in-order one.
            let mut newest = None;
            for record in records {
                if self.tracker.observe(record.rdt_sequence) != SequenceEvent::Stale {
                    newest = Some(record);
                }
            }
            let Some(record) = newest else { continue };
            if record.status.is_fault() {
                return Err(ClientError::SensorFault {
                    peer: self.peer.clone(),
                    status: record.status,
                });
            }
            return Ok(NetFtSample {
                rdt_sequence: record.rdt_sequence,
                ft_sequence: record.ft_sequence,
                status: record.status,
                wrench_raw_in_sensor: self.counts.to_si(&record.counts),
            });
        }
    }
}

/// Reads counts per unit from the box's `GET /netftapi2.xml` (HTTP/1.0, port 80 on a real box).
pub async fn fetch_counts_http(
    host: &str,
    port: u16,
    timeout: Duration,
) -> Result<CountsPerUnit, ClientError> {
    let peer = format!("{host}:{port}");
    let mut stream = timed(
        &peer,
        "HTTP connect",
        timeout,
        TcpStream::connect((host, port)),
    )
    .await?;
    let request =
        format!("GET /netftapi2.xml HTTP/1.0\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    timed(
        &peer,
        "HTTP write",
        timeout,
        stream.write_all(request.as_bytes()),
    )
    .await?;
    let mut body = Vec::new();
    timed(
        &peer,
        "HTTP reply",
        timeout,
        (&mut stream)
            .take(MAX_HTTP_REPLY_LEN as u64)
            .read_to_end(&mut body),
    )
    .await?;
    parse_http_reply(&body).map_err(|source| match source {
        ConfigError::HttpStatus { status_line } => ClientError::Protocol {
            peer,
            detail: format!("GET /netftapi2.xml: {status_line:?}"),
        },
        source => ClientError::Config { peer, source },
    })
}

/// Reads counts per unit with READCALINFO over the TCP command interface (port 49151).
pub async fn fetch_counts_tcp(
    host: &str,
    port: u16,
    timeout: Duration,
) -> Result<CountsPerUnit, ClientError> {
    let peer = format!("{host}:{port}");
    let mut stream = timed(
        &peer,
        "TCP connect",
        timeout,
        TcpStream::connect((host, port)),
    )
    .await?;
    let mut req = Vec::new();
    encode_readcalinfo(&mut req);
    timed(&peer, "READCALINFO write", timeout, stream.write_all(&req)).await?;
    let mut reply = [0u8; CALINFO_REPLY_LEN];
    timed(
        &peer,
        "READCALINFO reply",
        timeout,
        stream.read_exact(&mut reply),
    )
    .await?;
    let info = CalInfo::decode(&reply).map_err(|source| ClientError::Decode {
        peer: peer.clone(),
        source,
    })?;
    info.counts_per_unit()
        .map_err(|source| ClientError::Config { peer, source })
}

/// An ATI Net F/T box as a [`WristSensor`]: RDT records converted to SI with the box's counts
/// per unit, at the box's configured RDT rate (up to 7 kHz), in the transducer frame.
#[derive(Debug)]
pub struct NetFtSensor {
    peer: String,
    target: SocketAddr,
    rate_hz: f64,
    stream: SensorStream,
}

impl NetFtSensor {
    /// Kind name in errors.
    pub const KIND: &'static str = "netft";

    /// Starts `client`'s stream, waits up to `timeout` for its first record and keeps reading
    /// on the current tokio runtime. `rate_hz` is the box's configured RDT output rate (it is
    /// not on the wire; the emulator and peghole's default setup use 500 Hz).
    pub async fn start(
        mut client: NetFtClient,
        rate_hz: f64,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let peer = client.peer().to_string();
        let target = client.peer_addr();
        client.start_streaming().await?;
        let first = client.recv(timeout).await?;
        let shared = SharedState::default();
        lock(&shared).accept(first.wrench_raw_in_sensor, Instant::now());
        let reader = {
            let shared = shared.clone();
            async move {
                loop {
                    let r = client.recv(Duration::from_secs(1)).await;
                    let mut s = lock(&shared);
                    let seq = client.sequence();
                    s.counts = StreamCounts {
                        lost: seq.lost,
                        reordered: seq.reordered,
                        malformed: client.malformed,
                    };
                    match r {
                        Ok(sample) => s.accept(sample.wrench_raw_in_sensor, Instant::now()),
                        // Silence is judged by the caller from the reading's age.
                        Err(ClientError::Timeout { .. }) => {}
                        Err(e) => return e,
                    }
                }
            }
        };
        Ok(Self {
            peer,
            target,
            rate_hz,
            stream: SensorStream::spawn(Self::KIND, shared, reader),
        })
    }
}

impl WristSensor for NetFtSensor {
    fn info(&self) -> SensorInfo {
        SensorInfo {
            kind: Self::KIND,
            peer: self.peer.clone(),
            frame: "the transducer's tool-side frame (ATI drawing; origin on the tool adapter face)",
            nominal_rate_hz: self.rate_hz,
        }
    }

    fn latest(&mut self) -> Result<FtReading, SensorError> {
        self.stream.latest()
    }

    /// RDT command 0x0042, set software bias, from a socket of its own (the box takes
    /// commands from any port; there is no reply).
    fn bias(&mut self) -> Result<(), SensorError> {
        let fail = |e: std::io::Error, what| SensorError::Client {
            sensor: Self::KIND,
            source: Arc::new(ClientError::Io {
                peer: self.peer.clone(),
                what,
                source: e,
            }),
        };
        let local: SocketAddr = if self.target.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            ([0u16; 8], 0).into()
        };
        let socket = std::net::UdpSocket::bind(local).map_err(|e| fail(e, "UDP bind"))?;
        let mut out = Vec::with_capacity(8);
        RdtRequest {
            command: RdtCommand::SetSoftwareBias,
            sample_count: 0,
        }
        .encode(&mut out);
        socket
            .send_to(&out, self.target)
            .map_err(|e| fail(e, "RDT bias request"))?;
        Ok(())
    }

    fn counts(&self) -> StreamCounts {
        self.stream.counts()
    }
}
