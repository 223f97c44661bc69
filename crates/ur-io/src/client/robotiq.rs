//! The Robotiq FT 300 URCap's stream as a [`WristSensor`]: ASCII tuples read from TCP 63351
//! on the UR controller, zeroing over TCP 63350 (codec in [`crate::robotiq`]).

use std::io::Write;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::io::AsyncReadExt;

use super::sensor::{SensorStream, SharedState, StreamState, lock};
use super::{ClientError, connect_tcp};
use crate::robotiq::{self, TupleFramer};
use crate::sensor::{FtReading, SensorError, SensorInfo, StreamCounts, WristSensor};

/// Malformed tuples in a row before the Robotiq stream counts as garbled (30 ms at 100 Hz).
const ROBOTIQ_MAX_MALFORMED_IN_A_ROW: u32 = 3;

/// A Robotiq FT 300 as a [`WristSensor`]: the URCap's ASCII stream (port 63351 on the UR
/// controller), about 100 Hz, N and N·m in the sensor frame; zeroing over the command port
/// (63350).
#[derive(Debug)]
pub struct RobotiqSensor {
    peer: String,
    command: (String, u16),
    timeout: Duration,
    stream: SensorStream,
}

impl RobotiqSensor {
    /// Kind name in errors.
    pub const KIND: &'static str = "robotiq";

    /// Connects to the stream at `host:stream_port`, waits up to `timeout` for the first
    /// tuple and keeps reading on the current tokio runtime. `command_port` is used by
    /// [`bias`](WristSensor::bias) only.
    pub async fn start(
        host: &str,
        stream_port: u16,
        command_port: u16,
        timeout: Duration,
    ) -> Result<Self, ClientError> {
        let (mut stream, peer) = connect_tcp(host, stream_port, "Robotiq stream", timeout).await?;
        let shared = SharedState::default();
        let mut framer = TupleFramer::new();
        let mut buf = [0u8; 4096];
        let mut malformed_in_a_row = 0u32;
        // One read step: Ok(true) when a reading was accepted.
        async fn step(
            stream: &mut tokio::net::TcpStream,
            buf: &mut [u8],
            framer: &mut TupleFramer,
            shared: &Mutex<StreamState>,
            malformed_in_a_row: &mut u32,
            peer: &str,
        ) -> Result<bool, ClientError> {
            let n = stream.read(buf).await.map_err(|source| ClientError::Io {
                peer: peer.to_string(),
                what: "Robotiq stream read",
                source,
            })?;
            if n == 0 {
                return Err(ClientError::Closed {
                    peer: peer.to_string(),
                });
            }
            let received = Instant::now();
            framer.push(&buf[..n]);
            let mut accepted = false;
            let mut s = lock(shared);
            while let Some(r) = framer.next_tuple() {
                match r {
                    Ok(w) => {
                        *malformed_in_a_row = 0;
                        s.accept(w, received);
                        accepted = true;
                    }
                    Err(source) => {
                        s.counts.malformed += 1;
                        *malformed_in_a_row += 1;
                        if *malformed_in_a_row >= ROBOTIQ_MAX_MALFORMED_IN_A_ROW {
                            return Err(ClientError::Decode {
                                peer: peer.to_string(),
                                source,
                            });
                        }
                        tracing::warn!(%peer, error = %source, "dropping a malformed Robotiq tuple");
                    }
                }
            }
            Ok(accepted)
        }
        // The first reading, within the connect timeout.
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let r = tokio::time::timeout_at(
                deadline,
                step(
                    &mut stream,
                    &mut buf,
                    &mut framer,
                    &shared,
                    &mut malformed_in_a_row,
                    &peer,
                ),
            )
            .await;
            match r {
                Ok(Ok(true)) => break,
                Ok(Ok(false)) => {}
                Ok(Err(e)) => return Err(e),
                Err(_) => {
                    return Err(ClientError::Timeout {
                        peer,
                        what: "first Robotiq tuple",
                        timeout_ms: super::ms(timeout),
                    });
                }
            }
        }
        let reader = {
            let shared = shared.clone();
            let peer = peer.clone();
            async move {
                loop {
                    if let Err(e) = step(
                        &mut stream,
                        &mut buf,
                        &mut framer,
                        &shared,
                        &mut malformed_in_a_row,
                        &peer,
                    )
                    .await
                    {
                        return e;
                    }
                }
            }
        };
        Ok(Self {
            peer,
            command: (host.to_string(), command_port),
            timeout,
            stream: SensorStream::spawn(Self::KIND, shared, reader),
        })
    }
}

impl WristSensor for RobotiqSensor {
    fn info(&self) -> SensorInfo {
        SensorInfo {
            kind: Self::KIND,
            peer: self.peer.clone(),
            frame: "the FT 300's sensor frame (Robotiq manual's drawing; z along the tool axis)",
            nominal_rate_hz: robotiq::NOMINAL_RATE_HZ,
        }
    }

    fn latest(&mut self) -> Result<FtReading, SensorError> {
        self.stream.latest()
    }

    /// `SET ZRO` on the command port, over a connection of its own (connect bounded by the
    /// connect timeout). The URCap documents no reply, so none is awaited: the zero shows in
    /// the stream (later readings are relative to the load at the command).
    fn bias(&mut self) -> Result<(), SensorError> {
        let (host, port) = &self.command;
        let peer = format!("{host}:{port}");
        let client = |source: ClientError| SensorError::Client {
            sensor: Self::KIND,
            source: Arc::new(source),
        };
        let io = |what: &'static str| {
            let peer = peer.clone();
            move |source: std::io::Error| {
                client(ClientError::Io {
                    peer: peer.clone(),
                    what,
                    source,
                })
            }
        };
        let addr = (host.as_str(), *port)
            .to_socket_addrs()
            .map_err(io("resolve"))?
            .next()
            .ok_or_else(|| {
                client(ClientError::Protocol {
                    peer: peer.clone(),
                    detail: "host has no address".into(),
                })
            })?;
        let mut stream =
            TcpStream::connect_timeout(&addr, self.timeout).map_err(io("command connect"))?;
        stream
            .set_write_timeout(Some(self.timeout))
            .map_err(io("set write timeout"))?;
        let mut out = Vec::new();
        robotiq::encode_set_zero(&mut out);
        stream.write_all(&out).map_err(io("SET ZRO write"))?;
        stream.flush().map_err(io("SET ZRO write"))?;
        Ok(())
    }

    fn counts(&self) -> StreamCounts {
        self.stream.counts()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncWriteExt;

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime")
    }

    /// The error and its sources, joined as anyhow's `{:#}` prints them: each Display says
    /// only its own part, so what a test looks for may sit anywhere in the chain.
    fn chain(e: &dyn std::error::Error) -> String {
        let mut text = e.to_string();
        let mut cause = e.source();
        while let Some(c) = cause {
            text.push_str(": ");
            text.push_str(&c.to_string());
            cause = c.source();
        }
        text
    }

    /// Polls `f` until it returns `Some`, up to 5 s (a loaded machine stalls for 100s of ms).
    async fn poll<T>(mut f: impl FnMut() -> Option<T>) -> T {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(v) = f() {
                return v;
            }
            assert!(Instant::now() < deadline, "condition not met within 5 s");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    #[test]
    fn robotiq_sensor_streams_zeroes_and_faults_on_a_garbled_stream() {
        runtime().block_on(async {
            let stream = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            let command = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
            let (sp, cp) = (
                stream.local_addr().expect("addr").port(),
                command.local_addr().expect("addr").port(),
            );
            let server = tokio::spawn(async move {
                let (mut s, _) = stream.accept().await.expect("accept");
                // Split mid-tuple, no line ends: the framer reassembles.
                s.write_all(b"(1.00 , 2.00 , 9.").await.expect("write");
                s.write_all(b"81 , 0.1 , 0.2 , 0.3)").await.expect("write");
                s
            });
            let mut sensor = RobotiqSensor::start("127.0.0.1", sp, cp, Duration::from_secs(5))
                .await
                .expect("first tuple");
            let r = sensor.latest().expect("reading");
            assert_eq!(r.wrench_in_sensor, [1.0, 2.0, 9.81, 0.1, 0.2, 0.3]);
            assert_eq!(r.sequence, 1);
            let s = server.await.expect("server");

            // Zeroing: SET ZRO on the command port (no reply is documented, none awaited).
            let cmd = std::thread::spawn(move || {
                let (c, _) = command.accept().expect("accept");
                let mut line = String::new();
                std::io::BufRead::read_line(&mut std::io::BufReader::new(&c), &mut line)
                    .expect("read");
                line
            });
            let (mut sensor, r) = tokio::task::spawn_blocking(move || {
                let r = sensor.bias();
                (sensor, r)
            })
            .await
            .expect("bias task");
            r.expect("zeroed");
            assert_eq!(cmd.join().expect("command server"), "SET ZRO\n");
            sensor.latest().expect("still streaming");

            // A second sensor: three garbage tuples in a row end its stream with an error
            // that names the sensor and the bad field.
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            let port = listener.local_addr().expect("addr").port();
            let started = Arc::new(std::sync::atomic::AtomicBool::new(false));
            let started_rx = started.clone();
            let server = tokio::spawn(async move {
                let (mut s, _) = listener.accept().await.expect("accept");
                s.write_all(b"(0,0,0,0,0,0)\r\n").await.expect("write");
                // The garbage only once the sensor has started on the good tuple.
                poll(|| {
                    started_rx
                        .load(std::sync::atomic::Ordering::SeqCst)
                        .then_some(())
                })
                .await;
                s.write_all(b"(1.0 , zz , 0 , 0 , 0 , 0)\r\n".repeat(3).as_slice())
                    .await
                    .expect("write");
                s
            });
            let mut sensor = RobotiqSensor::start("127.0.0.1", port, 1, Duration::from_secs(5))
                .await
                .expect("first tuple");
            started.store(true, std::sync::atomic::Ordering::SeqCst);
            let _keep_open = server.await.expect("server");
            let e = chain(&poll(|| sensor.latest().err()).await);
            assert!(e.starts_with("robotiq: ") && e.contains("field 1"), "{e}");
            assert_eq!(sensor.counts().malformed, 3);
            drop(s);
        });
    }

    #[test]
    fn robotiq_sensor_names_a_closed_stream() {
        runtime().block_on(async {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            let port = listener.local_addr().expect("addr").port();
            let server = tokio::spawn(async move {
                let (mut s, _) = listener.accept().await.expect("accept");
                s.write_all(b"(0,0,0,0,0,0)").await.expect("write");
                // Dropped: the connection closes.
            });
            let mut sensor = RobotiqSensor::start("127.0.0.1", port, 1, Duration::from_secs(5))
                .await
                .expect("first tuple");
            server.await.expect("server");
            let e = chain(&poll(|| sensor.latest().err()).await);
            assert!(e.contains("robotiq") && e.contains("closed"), "{e}");
        });
    }

    #[test]
    fn robotiq_start_times_out_on_a_silent_stream() {
        runtime().block_on(async {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .expect("bind");
            let port = listener.local_addr().expect("addr").port();
            let _server = tokio::spawn(async move { listener.accept().await });
            let e = RobotiqSensor::start("127.0.0.1", port, 1, Duration::from_millis(200))
                .await
                .expect_err("no tuple");
            assert!(e.to_string().contains("first Robotiq tuple"), "{e}");
        });
    }
}
