//! RTDE server (30004), one task per connection. Behaviours follow docs/protocols.md §1.7: trailing
//! commas tolerated, exact type strings, per-connection recipe ids from 1, `S` reply before
//! data, `P` stops data before its reply, no `M` during setup, newest sample only, several
//! clients at once, inputs accepted without `S`. Every controller cycle since the last package
//! is sent (from `Shared::recent`), so a burst of cycles after a late ticker wake-up reaches
//! the client whole, each stamped with its due time (issue #15 item 5); a client that does not
//! read still gets newest-only.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use peghole_ur_io::rtde::{
    DataPackage, DataType, FieldType, ProtocolVersion, Recipe, Reply, Request, frame_len,
};
use tokio::net::{TcpListener, TcpStream};

use super::server::Shared;

pub(crate) async fn serve(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        let (stream, peer) = super::tcp_servers::accept_with_backoff(&listener, "RTDE").await;
        if shared.stop.load(Ordering::Relaxed) {
            return;
        }
        let _ = stream.set_nodelay(true);
        let id = shared.next_connection_id.fetch_add(1, Ordering::Relaxed);
        tracing::debug!(%peer, id, "RTDE connection");
        let s = shared.clone();
        tokio::spawn(async move {
            let mut conn = Connection::new(id, s.clone());
            if let Err(e) = conn.run(stream).await {
                tracing::debug!(%peer, error = %e, "RTDE connection ended");
            }
            // Release this connection's inputs (guide: ownership ends with the connection).
            if let Ok(mut owners) = s.input_owners.lock() {
                owners.retain(|_, owner| *owner != id);
            }
        });
    }
}

struct OutputRecipe {
    recipe: Recipe,
    /// Send every `divider`-th controller cycle (CB3: every floor(125/f)-th, guide).
    divider: u64,
}

struct Connection {
    id: u64,
    shared: Arc<Shared>,
    version: ProtocolVersion,
    output: Option<OutputRecipe>,
    inputs: HashMap<u8, Recipe>,
    next_input_id: u8,
    next_output_id: u8,
    streaming: bool,
    /// The controller cycle of the last package considered (sent, or skipped by a stall or a
    /// client that does not read).
    last_tick: u64,
    rx_buf: Vec<u8>,
    tx_buf: Vec<u8>,
    tx_pos: usize,
    /// Data packages skipped because the client had not read the previous one.
    dropped: u64,
}

impl Connection {
    fn new(id: u64, shared: Arc<Shared>) -> Self {
        Self {
            id,
            shared,
            version: ProtocolVersion::V1,
            output: None,
            inputs: HashMap::new(),
            next_input_id: 1,
            next_output_id: 1,
            streaming: false,
            last_tick: 0,
            rx_buf: Vec::with_capacity(4096),
            tx_buf: Vec::with_capacity(4096),
            tx_pos: 0,
            dropped: 0,
        }
    }

    async fn run(&mut self, stream: TcpStream) -> std::io::Result<()> {
        let mut snapshots = self.shared.snapshot_rx.clone();
        let close_generation = self
            .shared
            .switches
            .rtde_close_generation
            .load(Ordering::SeqCst);
        let mut chunk = vec![0u8; 8192];
        loop {
            let pending = self.tx_pos < self.tx_buf.len();
            tokio::select! {
                r = stream.readable() => {
                    r?;
                    match stream.try_read(&mut chunk) {
                        Ok(0) => return Ok(()),
                        Ok(n) => {
                            self.rx_buf.extend_from_slice(&chunk[..n]);
                            self.handle_frames()?;
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                        Err(e) => return Err(e),
                    }
                }
                changed = snapshots.changed() => {
                    if changed.is_err() || self.shared.stop.load(Ordering::Relaxed) {
                        return Ok(());
                    }
                    if self.shared.switches.rtde_close_generation.load(Ordering::SeqCst) != close_generation {
                        tracing::info!(id = self.id, "RTDE connection closed by fault injection");
                        return Ok(());
                    }
                    let snapshot = snapshots.borrow_and_update().clone();
                    self.maybe_send_data(&snapshot);
                }
                w = stream.writable(), if pending => { w?; }
            }
            self.flush(&stream)?;
        }
    }

    fn flush(&mut self, stream: &TcpStream) -> std::io::Result<()> {
        while self.tx_pos < self.tx_buf.len() {
            match stream.try_write(&self.tx_buf[self.tx_pos..]) {
                Ok(n) => self.tx_pos += n,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e),
            }
        }
        self.tx_buf.clear();
        self.tx_pos = 0;
        Ok(())
    }

    fn maybe_send_data(&mut self, newest: &super::Snapshot) {
        let after = std::mem::replace(&mut self.last_tick, newest.tick);
        if !self.streaming {
            return;
        }
        let Some(out) = &self.output else { return };
        if self.tx_pos < self.tx_buf.len() {
            // The client has not taken the previous packages: newest sample wins, skip these.
            self.dropped += 1;
            return;
        }
        // Up to the newest this task was told of: later ones come with the next notification.
        for snapshot in self.shared.snapshots_between(after, newest.tick) {
            if snapshot.rtde_stalled || !snapshot.tick.is_multiple_of(out.divider) {
                continue;
            }
            let values: Vec<_> = out
                .recipe
                .fields
                .iter()
                .map(|(name, t)| snapshot.value(name).unwrap_or_else(|| t.zero()))
                .collect();
            match out.recipe.encode(&values) {
                Ok(mut data) => {
                    if self.version == ProtocolVersion::V1 {
                        data.recipe_id = None;
                    }
                    Reply::Data(data).encode(&mut self.tx_buf);
                }
                Err(e) => {
                    tracing::error!(error = %e, "emulator built a data package that does not fit its recipe");
                    return;
                }
            }
        }
    }

    fn handle_frames(&mut self) -> std::io::Result<()> {
        loop {
            let len = match frame_len(&self.rx_buf) {
                Ok(Some(n)) if self.rx_buf.len() >= n => n,
                Ok(_) => return Ok(()),
                Err(e) => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        e.to_string(),
                    ));
                }
            };
            let frame: Vec<u8> = self.rx_buf.drain(..len).collect();
            match Request::decode(&frame, self.version) {
                Ok(request) => self.handle(request),
                // A bad package is logged and skipped: its size field was valid, so the stream
                // stays in sync.
                Err(e) => {
                    tracing::warn!(id = self.id, error = %e, "RTDE: undecodable package skipped")
                }
            }
        }
    }

    fn reply(&mut self, reply: Reply) {
        reply.encode(&mut self.tx_buf);
    }

    fn handle(&mut self, request: Request) {
        match request {
            Request::RequestProtocolVersion { version } => {
                let accepted = matches!(version, 1 | 2);
                if accepted {
                    self.version = if version == 2 {
                        ProtocolVersion::V2
                    } else {
                        ProtocolVersion::V1
                    };
                }
                self.reply(Reply::ProtocolVersion { accepted });
            }
            Request::GetUrcontrolVersion => {
                self.reply(Reply::UrcontrolVersion(self.shared.version))
            }
            Request::SetupOutputs {
                frequency_hz,
                variables,
            } => {
                let version = self.shared.version;
                let types: Vec<FieldType> = variables
                    .iter()
                    .map(|n| {
                        peghole_ur_io::output_type(n)
                            .filter(|_| super::controller::output_available(version, n))
                            .map_or(FieldType::NotFound, FieldType::Known)
                    })
                    .collect();
                let max = self.shared.base_rate_hz;
                let f = frequency_hz.unwrap_or(max);
                let ok = types.iter().all(|t| matches!(t, FieldType::Known(_)))
                    && f.is_finite()
                    && f > 0.0;
                let recipe_id = if ok {
                    let id = self.next_output_id;
                    self.next_output_id = self.next_output_id.saturating_add(1);
                    let fields = variables
                        .iter()
                        .zip(&types)
                        .map(|(n, t)| {
                            (
                                n.clone(),
                                if let FieldType::Known(d) = t {
                                    *d
                                } else {
                                    DataType::Bool
                                },
                            )
                        })
                        .collect();
                    // Stream at the requested rate, capped at the controller's (§1.7 rule 7).
                    let divider = (max / f.min(max)).floor().max(1.0) as u64;
                    self.output = Some(OutputRecipe {
                        recipe: Recipe { id, fields },
                        divider,
                    });
                    id
                } else {
                    self.output = None;
                    0
                };
                let recipe_id = (self.version == ProtocolVersion::V2).then_some(recipe_id);
                self.reply(Reply::SetupOutputs { recipe_id, types });
            }
            Request::SetupInputs { variables } => {
                let mut owners = self
                    .shared
                    .input_owners
                    .lock()
                    .unwrap_or_else(|p| p.into_inner());
                let types: Vec<FieldType> = variables
                    .iter()
                    .map(|n| match peghole_ur_io::input_type(n) {
                        None => FieldType::NotFound,
                        Some(_) if owners.get(n).is_some_and(|o| *o != self.id) => FieldType::InUse,
                        Some(t) => FieldType::Known(t),
                    })
                    .collect();
                let ok = types.iter().all(|t| matches!(t, FieldType::Known(_)));
                let recipe_id = if ok {
                    for n in &variables {
                        owners.insert(n.clone(), self.id);
                    }
                    let id = self.next_input_id;
                    self.next_input_id = self.next_input_id.saturating_add(1);
                    let fields = variables
                        .iter()
                        .zip(&types)
                        .map(|(n, t)| {
                            (
                                n.clone(),
                                if let FieldType::Known(d) = t {
                                    *d
                                } else {
                                    DataType::Bool
                                },
                            )
                        })
                        .collect();
                    self.inputs.insert(id, Recipe { id, fields });
                    id
                } else {
                    0
                };
                drop(owners);
                self.reply(Reply::SetupInputs { recipe_id, types });
            }
            Request::Start => {
                // §1.7 rule 13 (unverified): refuse only when there is nothing to stream and
                // nothing to receive.
                let accepted = self.output.is_some() || !self.inputs.is_empty();
                self.reply(Reply::Start { accepted });
                self.streaming = accepted;
                // Stream from the next cycle on, not the kept history.
                self.last_tick = self.shared.snapshot_rx.borrow().tick;
            }
            Request::Pause => {
                self.streaming = false;
                self.reply(Reply::Pause { accepted: true });
            }
            Request::Data(DataPackage { recipe_id, payload }) => {
                let recipe = match recipe_id {
                    Some(id) => self.inputs.get(&id),
                    None => self.inputs.values().next(),
                };
                let Some(recipe) = recipe else {
                    tracing::warn!(
                        id = self.id,
                        ?recipe_id,
                        "RTDE: data for an unknown input recipe ignored"
                    );
                    return;
                };
                match recipe.decode(&payload) {
                    Ok(values) => {
                        let fields: Vec<(String, peghole_ur_io::rtde::Value)> = recipe
                            .fields
                            .iter()
                            .map(|(n, _)| n.clone())
                            .zip(values)
                            .collect();
                        let arrival_s = self.shared.controller_time_at(std::time::Instant::now());
                        self.shared.controller().write_inputs_at(&fields, arrival_s);
                    }
                    Err(e) => {
                        tracing::warn!(id = self.id, error = %e, "RTDE: input data package ignored")
                    }
                }
            }
            Request::Text(t) => {
                tracing::info!(id = self.id, message = %t.message, "RTDE text from client")
            }
        }
    }
}
