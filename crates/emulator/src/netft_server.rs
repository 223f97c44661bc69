//! The emulated Net F/T box: RDT over UDP (docs/protocols.md §6). One receiver thread handles
//! requests; one sender thread streams records at the RDT rate, from the same socket (bound
//! to 49152), so clients that `connect()` their socket accept them (§6.3). A late wake-up of
//! the sender sends the owed records back to back with contiguous `rdt_sequence` and
//! `ft_sequence` advanced by 7000/rate per record, as the box would have (`pacing`); their
//! values are the newest simulated wrench.

use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_ur_io::netft::{
    CountsPerUnit, FtStatus, INTERNAL_RATE_HZ, RECORD_LEN, RdtCommand, RdtRecord, RdtRequest,
};

use super::pacing::{LagLog, Pacer, max_burst, warn_lag};
use super::server::{Shared, spawn_thread};
use super::{EmulatorError, LAG_REPORT_INTERVAL, LAG_WARN_LATE, Ticker};

/// Live state of the box.
#[derive(Debug, Clone, Default)]
pub(crate) struct NetFtState {
    /// Latest simulated raw wrench in {S}, N and N·m.
    pub(crate) wrench_si: [f64; 6],
    /// Software bias subtracted from every record (0x0042 tares the current load).
    pub(crate) bias_si: [f64; 6],
    /// Where records go.
    client: Option<SocketAddr>,
    /// Records left in this request; `None` = until a stop.
    remaining: Option<u32>,
    /// `rdt_sequence` of the last record sent in this request.
    rdt_sequence: u32,
    /// Internal 7 kHz sample counter (never reset).
    pub(crate) ft_sequence: u32,
    /// Datagrams sent.
    pub(crate) sent: u64,
}

/// A small deterministic generator for fault injection (SplitMix64; no dependency needed for
/// drop/corrupt coin flips).
pub(crate) struct SplitMix64(pub(crate) u64);

impl SplitMix64 {
    pub(crate) fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

pub(crate) fn start(
    socket: UdpSocket,
    shared: Arc<Shared>,
) -> Result<Vec<JoinHandle<()>>, EmulatorError> {
    let addr = socket
        .local_addr()
        .unwrap_or_else(|_| SocketAddr::from(([127, 0, 0, 1], 0)));
    let bind_err = |source| EmulatorError::Bind {
        service: "Net F/T RDT",
        addr,
        source,
    };
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .map_err(bind_err)?;
    let sender = socket.try_clone().map_err(bind_err)?;
    let s1 = shared.clone();
    let receiver = spawn_thread("emulate-netft-rx", move || receive_loop(socket, s1))?;
    let streamer = spawn_thread("emulate-netft-tx", move || send_loop(sender, shared))?;
    Ok(vec![receiver, streamer])
}

fn receive_loop(socket: UdpSocket, shared: Arc<Shared>) {
    let mut buf = [0u8; 64];
    while !shared.stop.load(Ordering::Relaxed) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(r) => r,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(e) => {
                tracing::warn!(error = %e, "Net F/T: receive failed");
                continue;
            }
        };
        let request = match RdtRequest::decode(&buf[..n]) {
            Ok(r) => r,
            Err(e) => {
                tracing::warn!(%from, error = %e, "Net F/T: bad request ignored");
                continue;
            }
        };
        let mut st = shared.netft();
        match request.command {
            c if c.starts_stream() => {
                // A new start replaces the running stream and restarts rdt_sequence (§6.1).
                // Buffered and multi-unit requests get the real-time layout: buffer size 1.
                st.client = Some(from);
                st.rdt_sequence = 0;
                st.remaining = (request.sample_count > 0).then_some(request.sample_count);
            }
            RdtCommand::Stop => {
                st.client = None;
            }
            RdtCommand::SetSoftwareBias => {
                st.bias_si = st.wrench_si;
            }
            _ => {} // ResetLatch: nothing latched in the emulator.
        }
    }
}

fn send_loop(socket: UdpSocket, shared: Arc<Shared>) {
    let rate = shared.netft.rate_hz;
    let period = Duration::from_secs_f64(1.0 / f64::from(rate));
    let ft_step = (INTERNAL_RATE_HZ / rate).max(1);
    let counts = CountsPerUnit::si(
        f64::from(shared.netft.counts_per_force),
        f64::from(shared.netft.counts_per_torque),
    );
    let range = shared.netft.range;
    let plan = shared.faults;
    let delay = Duration::from_secs_f64(plan.ft_delay_s.max(0.0));
    let mut rng = SplitMix64(shared.seed ^ 0x6E65_7466_7400_0000);
    let mut delayed: VecDeque<(Instant, SocketAddr, Vec<u8>)> = VecDeque::new();
    let mut pacer = Pacer::new(Instant::now(), period, max_burst(period));
    let mut lag_log = LagLog::new(LAG_REPORT_INTERVAL, LAG_WARN_LATE);
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        let wake = match delayed.front() {
            Some((due, _, _)) => pacer.next_due().min(*due),
            None => pacer.next_due(),
        };
        if wake > now {
            std::thread::sleep(wake - now);
        }
        if let Some(pause) = shared.switches.take_hiccup(Ticker::NetFt) {
            std::thread::sleep(pause);
        }
        while delayed
            .front()
            .is_some_and(|(due, _, _)| *due <= Instant::now())
        {
            if let Some((_, to, bytes)) = delayed.pop_front() {
                let _ = socket.send_to(&bytes, to);
            }
        }
        let woke = Instant::now();
        let due = pacer.due(woke);
        if due.send == 0 {
            continue;
        }
        shared.lag_counters(Ticker::NetFt).add(&due);
        if let Some(summary) = lag_log.note(woke, &due) {
            warn_lag("Net F/T RDT", period, &summary);
        }
        // Periods older than the catch-up bound: the box's clock and the request's sequence
        // move on, so the client sees them as lost records.
        if due.skipped > 0 {
            let mut st = shared.netft();
            let skipped = u32::try_from(due.skipped).unwrap_or(u32::MAX);
            st.ft_sequence = st.ft_sequence.wrapping_add(ft_step.wrapping_mul(skipped));
            if st.client.is_some() && !shared.switches.ft_stalled.load(Ordering::Relaxed) {
                let n = match st.remaining {
                    Some(r) => skipped.min(r),
                    None => skipped,
                };
                st.rdt_sequence = st.rdt_sequence.wrapping_add(n);
                if let Some(r) = &mut st.remaining {
                    *r -= n;
                }
            }
        }
        for _ in 0..due.send {
            let Some((to, record)) = next_record(&shared, ft_step, &counts, range) else {
                continue;
            };
            if plan.ft_drop_probability > 0.0 && rng.next_f64() < plan.ft_drop_probability {
                continue;
            }
            let mut bytes = Vec::with_capacity(RECORD_LEN);
            record.encode(&mut bytes);
            if plan.ft_corrupt_probability > 0.0 && rng.next_f64() < plan.ft_corrupt_probability {
                bytes.truncate(RECORD_LEN - 1);
            }
            if delay.is_zero() {
                let _ = socket.send_to(&bytes, to);
            } else {
                delayed.push_back((Instant::now() + delay, to, bytes));
            }
        }
    }
}

/// The box's next internal period: advances `ft_sequence`, and returns the record to send
/// and where, if a stream is on and not stalled.
fn next_record(
    shared: &Shared,
    ft_step: u32,
    counts: &CountsPerUnit,
    range: [f64; 6],
) -> Option<(SocketAddr, RdtRecord)> {
    let mut st = shared.netft();
    st.ft_sequence = st.ft_sequence.wrapping_add(ft_step);
    let to = st.client?;
    if st.remaining == Some(0) {
        st.client = None;
        return None;
    }
    if shared.switches.ft_stalled.load(Ordering::Relaxed) {
        return None;
    }
    st.rdt_sequence = st.rdt_sequence.wrapping_add(1);
    if let Some(r) = &mut st.remaining {
        *r -= 1;
    }
    let tared: [f64; 6] = std::array::from_fn(|i| st.wrench_si[i] - st.bias_si[i]);
    let saturated = st.wrench_si.iter().zip(range).any(|(w, r)| w.abs() > r)
        || shared.switches.ft_saturated.load(Ordering::Relaxed);
    let status = if saturated {
        FtStatus(FtStatus::ERROR_SUMMARY | FtStatus::SATURATION)
    } else {
        FtStatus(0)
    };
    st.sent += 1;
    Some((
        to,
        RdtRecord {
            rdt_sequence: st.rdt_sequence,
            ft_sequence: st.ft_sequence,
            status,
            counts: counts.from_si(&tared),
        },
    ))
}
