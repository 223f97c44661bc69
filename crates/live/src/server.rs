//! The live server: a thread with its own single-threaded tokio runtime, fed by
//! [`LiveHandle`]s through a bounded queue, serving every channel to any number of WebSocket
//! clients.
//!
//! The control thread only `try_send`s a fixed-size event into the queue ([`QUEUE_CAPACITY`]);
//! when it is full the event is dropped and counted. The server thread polls the queue every
//! [`POLL_INTERVAL`] (like the logger, so a send never wakes a parked thread), encodes each
//! event with [`MessageEncoder`] — the bytes of the MCAP log — keeps the latest messages of each
//! channel (the *latched* state a client gets when it subscribes mid-run), and offers every
//! message to each subscribed client's own bounded queue ([`CLIENT_QUEUE_CAPACITY`]). A client
//! that reads too slowly finds its queue full and loses messages; they are counted, and once a
//! second the losses are reported on `/log` and in the log (a warning). A client that sends
//! something that is not a protocol op is dropped, logged, and counted; the run goes on.

use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener as StdListener};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender};
use futures_util::{SinkExt, StreamExt};
use peghole_log::{CalibSample, CycleRecord, Event, Level, MessageEncoder, RunMeta, Topic};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::protocol::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{Bytes, Message};

use crate::error::LiveError;
use crate::protocol::{
    self, AdvertisedChannel, ClientOp, ClientOpError, SUBPROTOCOL_SDK_V1, SUBPROTOCOL_WEBSOCKET_V1,
    StatusLevel,
};

/// The address `--live` serves on when none is given: loopback, Foxglove's usual port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Capacity of the queue from the control thread, in events: 8 s of cycles at 1 kHz, as the
/// logger's.
pub const QUEUE_CAPACITY: usize = 8192;

/// Capacity of each client's queue, in messages: ≈ 1 s of a 500 Hz run (3 messages a cycle,
/// plus `/tf` and `/scene` at 30 Hz). A client further behind than that loses messages.
pub const CLIENT_QUEUE_CAPACITY: usize = 2048;

/// How long the server thread sleeps when the queue is empty.
pub const POLL_INTERVAL: Duration = Duration::from_millis(5);

/// [`LiveServer::wait_for_client`] returns once a client has subscribed and then sent no new
/// subscription for this long: a viewer subscribes to its panels' channels in one burst.
pub const SUBSCRIBE_SETTLE: Duration = Duration::from_millis(300);

/// At [`LiveServer::finish`], how long the clients get to take what is queued for them before
/// their connections are cut.
pub const FLUSH_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a client may take to complete its WebSocket handshake.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// Where to serve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveConfig {
    /// The address to listen on (port 0: any free port, see [`LiveServer::local_addr`]).
    pub addr: SocketAddr,
    /// Serve on an address that is not loopback (the live view has no authentication).
    pub allow_non_loopback: bool,
}

#[derive(Default)]
struct QueueCounters {
    dropped: AtomicU64,
}

/// The control thread's handle to the live server: cheap to clone, `Send`, never blocks.
/// The same calls as `peghole_log::LogHandle`.
#[derive(Clone)]
pub struct LiveHandle {
    tx: Sender<Event>,
    counters: Arc<QueueCounters>,
}

impl LiveHandle {
    fn send(&self, event: Event) {
        if self.tx.try_send(event).is_err() {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Queues one control cycle (a copy of `rec`, no allocation); dropped and counted if the
    /// queue is full or the server has finished.
    #[inline]
    pub fn push(&self, rec: &CycleRecord) {
        self.send(Event::Cycle(*rec));
    }

    /// Marks the start of `phase` at `cycle` (a `/log` line).
    pub fn phase_changed(&self, cycle: u64, phase: u8) {
        self.send(Event::PhaseChanged { cycle, phase });
    }

    /// Queues a program log line for `/log`. Formats and allocates: for events, not cycles.
    pub fn log(&self, level: Level, msg: impl Into<String>) {
        self.send(Event::Log {
            level,
            message: msg.into(),
        });
    }

    /// Queues a static calibration sample for `/calib/sample`.
    pub fn calib_sample(&self, base_from_flange: [f64; 7], wrench_raw_in_sensor: [f64; 6]) {
        self.send(Event::CalibSample(CalibSample {
            base_from_flange,
            wrench_raw_in_sensor,
        }));
    }

    /// Events the queue has dropped so far.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }
}

/// What a live server reports at [`LiveServer::finish`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveSummary {
    /// The address it served on.
    pub addr: SocketAddr,
    /// WebSocket connections it accepted (handshakes completed).
    pub clients: u64,
    /// Messages lost: the queue's drops plus every client's ([`Self::dropped_queue`] +
    /// [`Self::dropped_clients`]).
    pub dropped: u64,
    /// Events the queue from the control thread dropped (the server thread fell behind).
    pub dropped_queue: u64,
    /// Messages lost to clients that read too slowly, summed over clients.
    pub dropped_clients: u64,
    /// Clients dropped for sending something that is not a protocol op (or a failed
    /// handshake).
    pub garbage_clients: u64,
}

/// The latest messages of one channel: those with the latest log time (the four transforms
/// of the latest `/tf` tick, the latest scene, the latest log line).
#[derive(Default)]
struct Latch {
    t_ns: u64,
    payloads: Vec<Bytes>,
}

struct Client {
    peer: SocketAddr,
    tx: mpsc::Sender<Message>,
    /// Subscription id → channel id.
    subs: HashMap<u32, u32>,
    dropped: u64,
    reported: u64,
}

struct Hub {
    server_info: String,
    advertise: String,
    latched: Vec<Latch>,
    clients: HashMap<u64, Client>,
    next_id: u64,
    accepted: u64,
    dropped_clients: u64,
    garbage_clients: u64,
    /// Queue drops already reported on `/log`.
    reported_queue: u64,
    last_subscribe: Option<Instant>,
}

impl Hub {
    /// Offers one message to its channel's latch and to every subscriber.
    fn publish(&mut self, topic: Topic, t_ns: u64, payload: &[u8]) {
        let channel = topic.index();
        let payload = Bytes::copy_from_slice(payload);
        let latch = &mut self.latched[channel];
        if latch.t_ns != t_ns {
            latch.t_ns = t_ns;
            latch.payloads.clear();
        }
        latch.payloads.push(payload.clone());
        for client in self.clients.values_mut() {
            for (&sub, &ch) in &client.subs {
                if ch as usize != channel {
                    continue;
                }
                let frame = protocol::message_data(sub, t_ns, &payload);
                if let Err(mpsc::error::TrySendError::Full(_)) =
                    client.tx.try_send(Message::binary(frame))
                {
                    client.dropped += 1;
                    self.dropped_clients += 1;
                }
            }
        }
    }
}

struct Shared {
    hub: Mutex<Hub>,
    finishing: AtomicBool,
    connections: AtomicUsize,
}

impl Shared {
    fn hub(&self) -> MutexGuard<'_, Hub> {
        // A panic while holding the lock leaves counters only; the state stays usable.
        self.hub.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A live view of a run: bound at [`start`](Self::start), fed through
/// [`handle`](Self::handle)s, closed by [`finish`](Self::finish) (or on drop).
pub struct LiveServer {
    handle: LiveHandle,
    shared: Arc<Shared>,
    addr: SocketAddr,
    thread: Option<JoinHandle<()>>,
}

fn refuse_non_loopback(config: &LiveConfig) -> Result<(), LiveError> {
    if config.allow_non_loopback || config.addr.ip().is_loopback() {
        Ok(())
    } else {
        Err(LiveError::NotLoopback { addr: config.addr })
    }
}

impl LiveServer {
    /// Checks the address, binds it, and starts the server thread. Every error comes from here,
    /// before anything moves: an address that is not loopback (without
    /// [`LiveConfig::allow_non_loopback`]), one in use, one that cannot be bound.
    pub fn start(config: &LiveConfig, meta: &RunMeta) -> Result<LiveServer, LiveError> {
        refuse_non_loopback(config)?;
        let listener = StdListener::bind(config.addr).map_err(|source| LiveError::Bind {
            addr: config.addr,
            source,
        })?;
        let addr = listener.local_addr().map_err(|source| LiveError::Bind {
            addr: config.addr,
            source,
        })?;
        listener
            .set_nonblocking(true)
            .map_err(|source| LiveError::Bind { addr, source })?;
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(|source| LiveError::Runtime { source })?;

        let mut channels = Vec::with_capacity(Topic::ALL.len());
        for topic in Topic::ALL {
            channels.push(AdvertisedChannel {
                id: topic.index() as u32,
                topic: topic.name(),
                schema: topic.schema()?,
            });
        }
        let mut metadata = vec![
            ("command", meta.command.clone()),
            ("version", meta.version.clone()),
            ("phase_names", serde_json::to_string(&meta.phase_names)?),
        ];
        if let Some(seed) = meta.seed {
            metadata.push(("seed", seed.to_string()));
        }
        let session = format!("{}-{}", std::process::id(), addr.port());
        let hub = Hub {
            server_info: protocol::server_info("peghole", &session, &metadata),
            advertise: protocol::advertise(&channels),
            latched: (0..Topic::ALL.len()).map(|_| Latch::default()).collect(),
            clients: HashMap::new(),
            next_id: 0,
            accepted: 0,
            dropped_clients: 0,
            garbage_clients: 0,
            reported_queue: 0,
            last_subscribe: None,
        };
        let shared = Arc::new(Shared {
            hub: Mutex::new(hub),
            finishing: AtomicBool::new(false),
            connections: AtomicUsize::new(0),
        });
        let (tx, rx) = crossbeam_channel::bounded(QUEUE_CAPACITY);
        let counters = Arc::new(QueueCounters::default());
        let encoder = MessageEncoder::new(meta);
        let thread_shared = Arc::clone(&shared);
        let thread_counters = Arc::clone(&counters);
        let thread = std::thread::Builder::new()
            .name("peghole-live".to_owned())
            .spawn(move || {
                runtime.block_on(serve(listener, rx, encoder, thread_shared, thread_counters));
            })
            .map_err(|source| LiveError::Spawn { source })?;
        Ok(LiveServer {
            handle: LiveHandle { tx, counters },
            shared,
            addr,
            thread: Some(thread),
        })
    }

    /// The address served on (with the port chosen when the configured port was 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// `ws://` URL of the live view.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// A handle for the control loop (or any thread).
    pub fn handle(&self) -> LiveHandle {
        self.handle.clone()
    }

    /// WebSocket clients connected now.
    pub fn client_count(&self) -> usize {
        self.shared.hub().clients.len()
    }

    /// Blocks until a client has subscribed and then sent no new subscription for
    /// [`SUBSCRIBE_SETTLE`], checking `stop` every 10 ms; `stop()` returning true gives
    /// [`LiveError::WaitInterrupted`]. For `--live-wait`: nothing moves until a viewer sees it.
    pub fn wait_for_client(&self, stop: &mut dyn FnMut() -> bool) -> Result<(), LiveError> {
        loop {
            if let Some(t) = self.shared.hub().last_subscribe
                && t.elapsed() >= SUBSCRIBE_SETTLE
            {
                return Ok(());
            }
            if stop() {
                return Err(LiveError::WaitInterrupted);
            }
            if self.thread.as_ref().is_none_or(|t| t.is_finished()) {
                return Err(LiveError::ServerStopped);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Sends everything queued so far, gives the clients [`FLUSH_TIMEOUT`] to take it, closes
    /// their connections, and reports. Events pushed after this are dropped and counted.
    pub fn finish(mut self) -> Result<LiveSummary, LiveError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<LiveSummary, LiveError> {
        let thread = self.thread.take().ok_or(LiveError::ServerStopped)?;
        self.shared.finishing.store(true, Ordering::Release);
        thread.join().map_err(|_| LiveError::ServerPanicked)?;
        let hub = self.shared.hub();
        let dropped_queue = self.handle.dropped();
        Ok(LiveSummary {
            addr: self.addr,
            clients: hub.accepted,
            dropped: dropped_queue + hub.dropped_clients,
            dropped_queue,
            dropped_clients: hub.dropped_clients,
            garbage_clients: hub.garbage_clients,
        })
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if self.thread.is_some()
            && let Err(e) = self.finish_inner()
        {
            tracing::error!("live view: closing failed: {e}");
        }
    }
}

/// The server thread: accepts clients, pumps the queue, and at the end flushes and closes.
async fn serve(
    listener: StdListener,
    rx: Receiver<Event>,
    mut encoder: MessageEncoder,
    shared: Arc<Shared>,
    counters: Arc<QueueCounters>,
) {
    let listener = match TcpListener::from_std(listener) {
        Ok(l) => l,
        Err(e) => {
            tracing::error!("live view: cannot listen: {e}");
            return;
        }
    };
    let accept = tokio::spawn(accept_loop(listener, Arc::clone(&shared)));
    let mut last_report = Instant::now();
    loop {
        let finishing = shared.finishing.load(Ordering::Acquire);
        // Empty or disconnected (every handle dropped): nothing more for now.
        while let Ok(event) = rx.try_recv() {
            let dropped = counters.dropped.load(Ordering::Relaxed);
            publish(&mut encoder, &shared, &event, dropped);
        }
        if last_report.elapsed() >= Duration::from_secs(1) || finishing {
            last_report = Instant::now();
            report_drops(&mut encoder, &shared, &counters);
        }
        if finishing {
            break;
        }
        tokio::time::sleep(POLL_INTERVAL).await;
    }
    accept.abort();
    // Close every connection after what is queued for it: dropping the senders ends each
    // writer once its queue is empty, and it then sends a close frame.
    shared.hub().clients.clear();
    let deadline = Instant::now() + FLUSH_TIMEOUT;
    while shared.connections.load(Ordering::Acquire) > 0 && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

fn publish(encoder: &mut MessageEncoder, shared: &Shared, event: &Event, dropped: u64) {
    let mut hub = shared.hub();
    let result = encoder.encode(event, dropped, &mut |topic, t_ns, payload| {
        hub.publish(topic, t_ns, payload);
        Ok(())
    });
    if let Err(e) = result {
        tracing::warn!("live view: an event could not be encoded: {e}");
    }
}

/// Reports new losses (per slow client, and of the queue) on `/log` and as a warning.
fn report_drops(encoder: &mut MessageEncoder, shared: &Shared, counters: &QueueCounters) {
    let mut lines = Vec::new();
    for client in shared.hub().clients.values_mut() {
        if client.dropped > client.reported {
            lines.push(format!(
                "live view: client {} reads too slowly and lost {} messages ({} in all)",
                client.peer,
                client.dropped - client.reported,
                client.dropped
            ));
            client.reported = client.dropped;
        }
    }
    let queue = counters.dropped.load(Ordering::Relaxed);
    {
        let mut hub = shared.hub();
        if queue > hub.reported_queue {
            lines.push(format!(
                "live view: the server fell behind the run and lost {} events ({queue} in all)",
                queue - hub.reported_queue
            ));
            hub.reported_queue = queue;
        }
    }
    for line in lines {
        tracing::warn!("{line}");
        let event = Event::Log {
            level: Level::Warning,
            message: line,
        };
        publish(encoder, shared, &event, queue);
    }
}

async fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    loop {
        match listener.accept().await {
            Ok((stream, peer)) => {
                shared.connections.fetch_add(1, Ordering::AcqRel);
                let shared = Arc::clone(&shared);
                tokio::spawn(async move {
                    serve_client(stream, peer, &shared).await;
                    shared.connections.fetch_sub(1, Ordering::AcqRel);
                });
            }
            Err(e) => {
                // EMFILE and the like: wait instead of spinning; the run goes on.
                tracing::warn!("live view: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

/// Why a client's connection ended.
enum Ending {
    Garbage(String),
    Closed,
}

async fn serve_client(stream: TcpStream, peer: SocketAddr, shared: &Shared) {
    let _ = stream.set_nodelay(true);
    let mut chosen = None;
    let callback = |req: &Request, mut response: Response| {
        let offered = req
            .headers()
            .get_all("sec-websocket-protocol")
            .iter()
            .filter_map(|h| h.to_str().ok());
        match protocol::select_subprotocol(offered) {
            Some(p) => {
                chosen = Some(p);
                response
                    .headers_mut()
                    .insert("sec-websocket-protocol", HeaderValue::from_static(p));
                Ok(response)
            }
            None => {
                let mut refusal = ErrorResponse::new(Some(format!(
                    "offer the subprotocol {SUBPROTOCOL_WEBSOCKET_V1} or {SUBPROTOCOL_SDK_V1}"
                )));
                *refusal.status_mut() = StatusCode::BAD_REQUEST;
                Err(refusal)
            }
        }
    };
    let ws = match tokio::time::timeout(
        HANDSHAKE_TIMEOUT,
        tokio_tungstenite::accept_hdr_async(stream, callback),
    )
    .await
    {
        Ok(Ok(ws)) => ws,
        Ok(Err(e)) => {
            shared.hub().garbage_clients += 1;
            tracing::warn!("live view: dropped {peer}: WebSocket handshake failed: {e}");
            return;
        }
        Err(_) => {
            shared.hub().garbage_clients += 1;
            tracing::warn!(
                "live view: dropped {peer}: no WebSocket handshake within {HANDSHAKE_TIMEOUT:?}"
            );
            return;
        }
    };
    let subprotocol = chosen.unwrap_or(SUBPROTOCOL_WEBSOCKET_V1);
    let (mut sink, mut source) = ws.split();
    let (tx, mut rx) = mpsc::channel::<Message>(CLIENT_QUEUE_CAPACITY);
    let id = {
        let mut hub = shared.hub();
        // Both fit: the queue is empty.
        let _ = tx.try_send(Message::text(hub.server_info.clone()));
        let _ = tx.try_send(Message::text(hub.advertise.clone()));
        let id = hub.next_id;
        hub.next_id += 1;
        hub.accepted += 1;
        hub.clients.insert(
            id,
            Client {
                peer,
                tx,
                subs: HashMap::new(),
                dropped: 0,
                reported: 0,
            },
        );
        id
    };
    tracing::info!("live view: {peer} connected ({subprotocol})");
    let writer = tokio::spawn(async move {
        while let Some(message) = rx.recv().await {
            let closing = matches!(message, Message::Close(_));
            if sink.send(message).await.is_err() {
                return;
            }
            if closing {
                let _ = sink.close().await;
                return;
            }
        }
        // The queue's sender is gone: the run ended (or the client left).
        let end = Message::Close(Some(CloseFrame {
            code: CloseCode::Normal,
            reason: "the run ended".into(),
        }));
        let _ = sink.send(end).await;
        let _ = sink.close().await;
    });

    let why = loop {
        let Some(message) = source.next().await else {
            break Ending::Closed;
        };
        match message {
            Ok(Message::Text(text)) => {
                if let Err(reason) = handle_op(shared, id, text.as_str()) {
                    break Ending::Garbage(reason.to_string());
                }
            }
            Ok(Message::Binary(data)) => {
                break Ending::Garbage(format!(
                    "a binary message of {} bytes (this server takes no client publishing or service calls)",
                    data.len()
                ));
            }
            Ok(Message::Close(_)) => break Ending::Closed,
            Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_)) => {}
            Err(e) => break Ending::Garbage(format!("a broken WebSocket stream ({e})")),
        }
    };
    // Removing the client drops its queue's only sender: the writer sends what is queued,
    // then closes.
    let client = shared.hub().clients.remove(&id);
    if let Ending::Garbage(reason) = &why {
        shared.hub().garbage_clients += 1;
        tracing::warn!("live view: dropped {peer}: it sent {reason}");
        if let Some(client) = &client {
            let close = Message::Close(Some(CloseFrame {
                code: CloseCode::Policy,
                reason: "not a Foxglove WebSocket op".into(),
            }));
            let _ = tokio::time::timeout(Duration::from_secs(1), client.tx.send(close)).await;
        }
    } else {
        tracing::info!("live view: {peer} disconnected");
    }
    drop(client);
    if tokio::time::timeout(FLUSH_TIMEOUT, writer).await.is_err() {
        tracing::warn!("live view: {peer} stopped reading; connection cut");
    }
}

/// Acts on one text message from client `id`; an error drops the client.
fn handle_op(shared: &Shared, id: u64, text: &str) -> Result<(), ClientOpError> {
    let op = protocol::parse_client_op(text)?;
    let mut hub = shared.hub();
    let hub = &mut *hub;
    let Some(client) = hub.clients.get_mut(&id) else {
        return Ok(());
    };
    // A status that does not fit the queue is dropped like any message.
    let status = |tx: &mpsc::Sender<Message>, level, message: String| {
        let _ = tx.try_send(Message::text(protocol::status(level, &message)));
    };
    match op {
        ClientOp::Subscribe(subs) => {
            for sub in subs {
                let Some(latch) = hub.latched.get(sub.channel_id as usize) else {
                    status(
                        &client.tx,
                        StatusLevel::Warning,
                        format!("no channel {} to subscribe to", sub.channel_id),
                    );
                    continue;
                };
                // The current state first, then the live messages (the lock keeps them apart).
                for payload in &latch.payloads {
                    let frame = protocol::message_data(sub.id, latch.t_ns, payload);
                    if client.tx.try_send(Message::binary(frame)).is_err() {
                        client.dropped += 1;
                        hub.dropped_clients += 1;
                    }
                }
                client.subs.insert(sub.id, sub.channel_id);
            }
            hub.last_subscribe = Some(Instant::now());
        }
        ClientOp::Unsubscribe(ids) => {
            for sub in ids {
                client.subs.remove(&sub);
            }
        }
        ClientOp::Unsupported(op) => status(
            &client.tx,
            StatusLevel::Warning,
            format!("`{op}` needs a capability this server does not offer"),
        ),
    }
    Ok(())
}
