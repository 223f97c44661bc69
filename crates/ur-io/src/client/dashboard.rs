//! Dashboard client (TCP 29999).

use std::time::Duration;

use tokio::io::{AsyncWriteExt, BufReader};
use tokio::net::TcpStream;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};

use super::{ClientError, read_line_capped, timed};
use crate::dashboard::{DashboardCommand, MAX_LINE_LEN, RobotMode, SafetyMode, reply_is_true};

/// A dashboard connection: one command line, one reply line.
#[derive(Debug)]
pub struct DashboardClient {
    reader: BufReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
    peer: String,
    timeout: Duration,
    greeting: String,
}

impl DashboardClient {
    /// Connects and reads the greeting line.
    pub async fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, ClientError> {
        let peer = format!("{host}:{port}");
        let stream = timed(
            &peer,
            "dashboard connect",
            timeout,
            TcpStream::connect((host, port)),
        )
        .await?;
        let (r, w) = stream.into_split();
        let mut c = Self {
            reader: BufReader::new(r),
            writer: w,
            peer,
            timeout,
            greeting: String::new(),
        };
        c.greeting = c.read_line().await?;
        Ok(c)
    }

    /// The greeting the server sent.
    pub fn greeting(&self) -> &str {
        &self.greeting
    }

    async fn read_line(&mut self) -> Result<String, ClientError> {
        let peer = self.peer.clone();
        let line = timed(
            &peer,
            "dashboard reply",
            self.timeout,
            read_line_capped(&mut self.reader, MAX_LINE_LEN),
        )
        .await?;
        line.ok_or(ClientError::Closed { peer })
    }

    /// Sends one command and returns the reply line (without the newline).
    pub async fn command(&mut self, command: &DashboardCommand) -> Result<String, ClientError> {
        let line = format!("{}\n", command.line());
        let peer = self.peer.clone();
        timed(
            &peer,
            "dashboard write",
            self.timeout,
            self.writer.write_all(line.as_bytes()),
        )
        .await?;
        self.read_line().await
    }

    /// Whether the arm accepts programs from the network (e-Series Remote Control mode).
    pub async fn is_in_remote_control(&mut self) -> Result<bool, ClientError> {
        Ok(reply_is_true(
            &self.command(&DashboardCommand::IsInRemoteControl).await?,
        ))
    }

    /// `play`; errors unless the reply is `Starting program`.
    pub async fn play(&mut self) -> Result<(), ClientError> {
        self.expect(&DashboardCommand::Play, "Starting program")
            .await
    }

    /// `stop`; errors unless the reply is `Stopped`.
    pub async fn stop(&mut self) -> Result<(), ClientError> {
        self.expect(&DashboardCommand::Stop, "Stopped").await
    }

    async fn expect(&mut self, command: &DashboardCommand, reply: &str) -> Result<(), ClientError> {
        let got = self.command(command).await?;
        if got.trim() == reply {
            Ok(())
        } else {
            Err(ClientError::Protocol {
                peer: self.peer.clone(),
                detail: format!("`{}` answered {got:?}, expected {reply:?}", command.line()),
            })
        }
    }

    /// The robot mode.
    pub async fn robot_mode(&mut self) -> Result<RobotMode, ClientError> {
        let line = self.command(&DashboardCommand::RobotMode).await?;
        RobotMode::parse_reply(&line).map_err(|source| ClientError::Decode {
            peer: self.peer.clone(),
            source,
        })
    }

    /// The safety mode.
    pub async fn safety_mode(&mut self) -> Result<SafetyMode, ClientError> {
        let line = self.command(&DashboardCommand::SafetyMode).await?;
        SafetyMode::parse_reply(&line).map_err(|source| ClientError::Decode {
            peer: self.peer.clone(),
            source,
        })
    }

    /// The PolyScope version line (`URSoftware 5.12.2.1101534 (Jun 16 2022)`).
    pub async fn polyscope_version(&mut self) -> Result<String, ClientError> {
        self.command(&DashboardCommand::PolyscopeVersion).await
    }
}
