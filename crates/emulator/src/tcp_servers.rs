//! The line- and stream-oriented TCP servers: script ports (30001–30003), the dashboard
//! (29999), and the Net F/T HTTP page and TCP 49151 command interface.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use peghole_ur_io::dashboard::{DashboardCommand, GREETING, MAX_LINE_LEN};
use peghole_ur_io::netft::{
    CalInfo, FtStatus, NetFtPage, READCALINFO, TCP_COMMAND_LEN, render_netftapi2,
};
use peghole_ur_io::read_line_capped;
use tokio::io::{AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{TcpListener, TcpStream};

use super::Snapshot;
use super::server::Shared;

/// The longest script the script ports hold, bytes: a program (`def` … `end`) or a line
/// still waiting for its newline. ur_rtde's `rtde_control` script, the longest a client
/// sends, is tens of kB; a client that sends more is disconnected and its text dropped, so a
/// stream without `end` or without a newline costs at most this much memory.
pub const MAX_SCRIPT_LEN: usize = 4 * 1024 * 1024;

/// Shortest and longest wait after a failed `accept()` (EMFILE, ENFILE, ENOMEM, …): retrying
/// at once would spin a core while the condition lasts.
const ACCEPT_BACKOFF_MIN: Duration = Duration::from_millis(10);
const ACCEPT_BACKOFF_MAX: Duration = Duration::from_secs(1);

/// The next connection on `listener`. An `accept()` error is logged and retried after a wait
/// that doubles from [`ACCEPT_BACKOFF_MIN`] to [`ACCEPT_BACKOFF_MAX`] while errors repeat, so
/// running out of file descriptors does not turn the accept loop into a busy loop.
pub(crate) async fn accept_with_backoff(
    listener: &TcpListener,
    what: &'static str,
) -> (TcpStream, std::net::SocketAddr) {
    let mut wait = ACCEPT_BACKOFF_MIN;
    loop {
        match listener.accept().await {
            Ok(accepted) => return accepted,
            Err(e) => {
                tracing::warn!(
                    server = what,
                    error = %e,
                    retry_ms = wait.as_millis() as u64,
                    "accept failed; backing off"
                );
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(ACCEPT_BACKOFF_MAX);
            }
        }
    }
}

/// Bytes of the current e-Series realtime message (4 + 152 doubles, docs/protocols.md §4).
const REALTIME_LEN: usize = 1220;

/// Script ports: programs (`def`/`sec` … `end` in column 1) or single bare lines, each
/// replacing what runs (§2.1). The realtime port (30003) also pushes the 1220-byte state at
/// the controller rate; the primary and secondary ports (30001/30002) push a version message
/// on connect, then the robot state at 10 Hz (§5, what urx reads). Writes are non-blocking and
/// drop frames for a client that does not read (ur_rtde's script client never reads, §4).
pub(crate) async fn serve_script(listener: TcpListener, shared: Arc<Shared>, realtime: bool) {
    loop {
        let (stream, _) = accept_with_backoff(&listener, "script").await;
        let _ = stream.set_nodelay(true);
        tokio::spawn(script_connection(stream, shared.clone(), realtime));
    }
}

async fn script_connection(stream: TcpStream, shared: Arc<Shared>, realtime: bool) {
    let mut snapshots = shared.snapshot_rx.clone();
    let mut text = Vec::<u8>::new();
    let mut program: Option<String> = None;
    let mut chunk = vec![0u8; 16 * 1024];
    // Unsent tail of the last frame pushed (realtime, version or robot state): finished before
    // a new frame starts, and new frames are dropped meanwhile (a partial frame would
    // desynchronise the reader).
    let mut pending: Vec<u8> = Vec::new();
    // 10 Hz on the primary and secondary ports: the first snapshot at or after each due tick
    // (a coalesced snapshot delays a state, it does not drop one).
    let state_every = (shared.base_rate_hz / 10.0).round().max(1.0) as u64;
    let mut state_due = 0u64;
    if !realtime {
        version_message(&shared, &snapshots.borrow().clone()).encode(&mut pending);
    }
    loop {
        tokio::select! {
            r = stream.readable() => {
                if r.is_err() { return; }
                match stream.try_read(&mut chunk) {
                    Ok(0) => return,
                    Ok(n) => text.extend_from_slice(&chunk[..n]),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
                    Err(_) => return,
                }
                while let Some(pos) = text.iter().position(|b| *b == b'\n') {
                    let line: Vec<u8> = text.drain(..=pos).collect();
                    let line = String::from_utf8_lossy(&line).into_owned();
                    feed_line(&shared, &mut program, &line);
                }
                let held = text.len() + program.as_ref().map_or(0, String::len);
                if held > MAX_SCRIPT_LEN {
                    tracing::warn!(
                        held,
                        limit = MAX_SCRIPT_LEN,
                        "script client sent more than the limit without ending its program \
                         or line; disconnecting"
                    );
                    return;
                }
            }
            changed = snapshots.changed() => {
                if changed.is_err() || shared.stop.load(Ordering::Relaxed) { return; }
                let s = snapshots.borrow_and_update().clone();
                if pending.is_empty() {
                    if realtime {
                        pending = realtime_message(&s);
                    } else if s.tick >= state_due {
                        robot_state(&s).encode(&mut pending);
                        state_due = s.tick - s.tick % state_every + state_every;
                    }
                }
            }
            w = stream.writable(), if !pending.is_empty() => {
                if w.is_err() { return; }
            }
        }
        while !pending.is_empty() {
            match stream.try_write(&pending) {
                Ok(n) => {
                    pending.drain(..n);
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => return,
            }
        }
    }
}

fn feed_line(shared: &Shared, program: &mut Option<String>, line: &str) {
    match program {
        Some(p) => {
            p.push_str(line);
            if line.trim_end() == "end" {
                let text = std::mem::take(p);
                *program = None;
                shared.controller().load_script(&text);
            }
        }
        None => {
            if line.starts_with("def ") || line.starts_with("sec ") {
                *program = Some(line.to_string());
            } else if !line.trim().is_empty() {
                shared.controller().load_script(line);
            }
        }
    }
}

/// The primary/secondary version message (§5), sent once per connection.
fn version_message(shared: &Shared, s: &Snapshot) -> peghole_ur_io::primary::VersionMessage {
    let v = shared.version;
    peghole_ur_io::primary::VersionMessage {
        timestamp_ms: (s.timestamp_s * 1e3) as u64,
        source: -2,
        project_name: "URControl".into(),
        major: v.major as u8,
        minor: v.minor as u8,
        bugfix: v.bugfix as i32,
        build: v.build as i32,
        build_date: "peghole emulate".into(),
    }
}

/// The primary/secondary robot state (§5): mode, joints (not modelled: zero angles, running),
/// the TCP pose, a nominal masterboard.
fn robot_state(s: &Snapshot) -> peghole_ur_io::primary::RobotState {
    use peghole_ur_io::primary::{
        JOINT_MODE_RUNNING, JointData, MasterboardData, RobotModeData, RobotState,
    };
    let running = s.runtime_state == peghole_ur_io::rtde::runtime_state::PLAYING;
    RobotState {
        mode: RobotModeData {
            timestamp_us: (s.timestamp_s * 1e6) as u64,
            connected: true,
            real_robot_enabled: true,
            power_on: true,
            emergency_stopped: false,
            protective_stopped: s.safety_mode
                == peghole_ur_io::dashboard::SafetyMode::ProtectiveStop.code(),
            program_running: running,
            program_paused: false,
            robot_mode: s.robot_mode as i8,
            control_mode: 0,
            target_speed_fraction: s.speed_scaling,
            speed_scaling: s.speed_scaling,
            target_speed_fraction_limit: 1.0,
        },
        joints: JointData {
            voltage: [48.0; 6],
            motor_temperature: [30.0; 6],
            micro_temperature: [35.0; 6],
            mode: [JOINT_MODE_RUNNING; 6],
            ..Default::default()
        },
        tcp_pose: s.tcp_pose,
        tcp_offset: [0.0; 6],
        masterboard: MasterboardData {
            robot_voltage: 48.0,
            safety_mode: s.safety_mode as u8,
            ..Default::default()
        },
    }
}

/// The realtime (30003) message: `i32 size` + 152 big-endian doubles at the §4 offsets.
fn realtime_message(s: &Snapshot) -> Vec<u8> {
    let mut d = [0.0f64; 152];
    d[0] = s.timestamp_s;
    d[55..61].copy_from_slice(&s.tcp_pose);
    d[61..67].copy_from_slice(&s.arm.twist_flange_in_base);
    if let Some(peghole_ur_io::rtde::Value::Vector6d(f)) = s.value("actual_TCP_force") {
        d[67..73].copy_from_slice(&f);
    }
    d[73..79].copy_from_slice(&s.target_tcp_pose);
    d[79..85].copy_from_slice(&s.target_tcp_speed);
    d[94] = f64::from(s.robot_mode);
    d[95..101].copy_from_slice(&[253.0; 6]);
    d[101] = f64::from(s.safety_mode);
    d[117] = s.speed_scaling;
    d[131] = if s.runtime_state == peghole_ur_io::rtde::runtime_state::PLAYING {
        1.0
    } else {
        0.0
    };
    d[138] = f64::from(s.safety_status_bits);
    let mut out = Vec::with_capacity(REALTIME_LEN);
    out.extend_from_slice(&(REALTIME_LEN as i32).to_be_bytes());
    for x in d {
        out.extend_from_slice(&x.to_be_bytes());
    }
    out
}

/// Dashboard: greeting, then one reply line per command line (§3).
pub(crate) async fn serve_dashboard(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        let (stream, _) = accept_with_backoff(&listener, "dashboard").await;
        let shared = shared.clone();
        tokio::spawn(async move {
            let (r, mut w) = stream.into_split();
            if w.write_all(format!("{GREETING}\n").as_bytes())
                .await
                .is_err()
            {
                return;
            }
            let mut lines = BufReader::new(r);
            // A line over the limit ends the connection, like any read error.
            while let Ok(Some(line)) = read_line_capped(&mut lines, MAX_LINE_LEN).await {
                let command = DashboardCommand::parse(&line);
                let quit = matches!(&command, DashboardCommand::Other(l) if l == "quit");
                let reply = if quit {
                    "Disconnected".to_string()
                } else {
                    shared.controller().dashboard(&command)
                };
                if w.write_all(format!("{reply}\n").as_bytes()).await.is_err() || quit {
                    return;
                }
            }
        });
    }
}

/// HTTP: `GET /netftapi2.xml` (any query string) → the configuration page; anything else 404.
pub(crate) async fn serve_netft_http(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        let (mut stream, _) = accept_with_backoff(&listener, "Net F/T HTTP").await;
        let shared = shared.clone();
        tokio::spawn(async move {
            let mut req = Vec::new();
            let mut buf = [0u8; 1024];
            let read_head = async {
                while !req.windows(4).any(|w| w == b"\r\n\r\n") && req.len() < 8192 {
                    match stream.read(&mut buf).await {
                        Ok(0) | Err(_) => break,
                        Ok(n) => req.extend_from_slice(&buf[..n]),
                    }
                }
            };
            if tokio::time::timeout(Duration::from_secs(2), read_head)
                .await
                .is_err()
            {
                return;
            }
            let head = String::from_utf8_lossy(&req);
            let path = head.split_whitespace().nth(1).unwrap_or("");
            let path = path.split('?').next().unwrap_or("");
            let response = if head.starts_with("GET ") && path == "/netftapi2.xml" {
                let (status, bias_set) = {
                    let st = shared.netft();
                    let saturated = shared.switches.ft_saturated.load(Ordering::Relaxed);
                    (
                        if saturated {
                            FtStatus(FtStatus::ERROR_SUMMARY | FtStatus::SATURATION)
                        } else {
                            FtStatus(0)
                        },
                        st.bias_si != [0.0; 6],
                    )
                };
                let body = render_netftapi2(&NetFtPage {
                    product_name: "Emulated Net F/T (peghole)".into(),
                    counts_per_force: shared.netft.counts_per_force,
                    counts_per_torque: shared.netft.counts_per_torque,
                    rdt_rate_hz: shared.netft.rate_hz,
                    status,
                    bias_set,
                    ranges: shared.netft.range,
                });
                format!(
                    "HTTP/1.1 200 OK\r\nContent-Type: text/xml\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                    body.len()
                )
            } else {
                "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
                    .to_string()
            };
            let _ = stream.write_all(response.as_bytes()).await;
            let _ = stream.shutdown().await;
        });
    }
}

/// TCP 49151: READCALINFO (20-byte command → 24-byte reply, §7.2). Other commands close the
/// connection (READFT is unverified against any peer).
pub(crate) async fn serve_netft_tcp(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        let (mut stream, _) = accept_with_backoff(&listener, "Net F/T TCP").await;
        let shared = shared.clone();
        tokio::spawn(async move {
            let mut cmd = [0u8; TCP_COMMAND_LEN];
            loop {
                match tokio::time::timeout(Duration::from_secs(5), stream.read_exact(&mut cmd))
                    .await
                {
                    Ok(Ok(_)) if cmd[0] == READCALINFO => {
                        let mut out = Vec::new();
                        CalInfo {
                            force_units: 2,
                            torque_units: 3,
                            counts_per_force: shared.netft.counts_per_force,
                            counts_per_torque: shared.netft.counts_per_torque,
                            scale_factors: [1; 6],
                        }
                        .encode(&mut out);
                        if stream.write_all(&out).await.is_err() {
                            return;
                        }
                    }
                    _ => return,
                }
            }
        });
    }
}
