//! The hold thread: the safety layer between the control thread and the controller's own
//! RTDE watchdog.
//!
//! When the control thread has sent nothing for `hold_after_cycles` periods (it is stuck,
//! but the process is alive, so the watchdog keeps being fed by nobody and would only stop
//! the program late), this thread sends the stop package itself, and keeps sending it every
//! period so the controller's watchdog stays fed while the arm holds. It sleeps until the
//! silence would reach the limit, so a healthy loop wakes it once per hold time.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use peghole_ur_io::BlockingRtdeWriter;
use peghole_ur_io::rtde::DataPackage;

/// The running hold thread; dropping it ends the thread and waits for it.
#[derive(Debug)]
pub(super) struct HoldThread {
    handle: Option<JoinHandle<()>>,
    closing: Arc<AtomicBool>,
}

impl HoldThread {
    /// Starts the thread. `last_command_ns` is when the control thread last sent, ns since
    /// `epoch`; `hold_after` the silence that starts a hold; `period` the control period;
    /// `stop` the package to send while holding.
    pub(super) fn spawn(
        writer: Arc<Mutex<BlockingRtdeWriter>>,
        last_command_ns: Arc<AtomicU64>,
        epoch: Instant,
        hold_after: Duration,
        period: Duration,
        stop: DataPackage,
    ) -> std::io::Result<Self> {
        let closing = Arc::new(AtomicBool::new(false));
        let hold_ns = u64::try_from(hold_after.as_nanos()).unwrap_or(u64::MAX);
        let handle = {
            let closing = closing.clone();
            std::thread::Builder::new()
                .name("rtde-hold".into())
                .spawn(move || {
                    while !closing.load(Ordering::Relaxed) {
                        let now_ns = (Instant::now() - epoch).as_nanos() as u64;
                        let silent_ns =
                            now_ns.saturating_sub(last_command_ns.load(Ordering::Relaxed));
                        if silent_ns > hold_ns {
                            let _ = writer
                                .lock()
                                .unwrap_or_else(|p| p.into_inner())
                                .send_data(&stop);
                            std::thread::park_timeout(period);
                        } else {
                            // Drop unparks it, so closing does not wait out a long hold.
                            std::thread::park_timeout(
                                Duration::from_nanos(hold_ns - silent_ns).max(period),
                            );
                        }
                    }
                })?
        };
        Ok(Self {
            handle: Some(handle),
            closing,
        })
    }
}

impl Drop for HoldThread {
    fn drop(&mut self) {
        self.closing.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}
