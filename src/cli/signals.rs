//! Stop requests from the terminal and from service managers: SIGINT (Ctrl-C), SIGTERM (`kill`,
//! `systemctl stop`, a cluster's or container runtime's stop) and SIGHUP (the terminal closed).
//!
//! Every command that moves the arm calls [`StopSignals::install`] before it connects, and
//! passes [`StopSignals::flag`] to the loop, which polls it every cycle: on a signal the loop
//! stops the arm, the run log is finished, and the command exits 1 like any other abort.
//!
//! The handlers are registered synchronously, inside `install` (signal-hook's `flag` module: the
//! handler only stores to atomics, which is async-signal-safe), so a signal that arrives at any
//! point after it, however early in the run, is a stop request and never the default action that
//! would kill the process with the arm moving and the log unfinished. A second signal is not a
//! harder stop: a closing terminal can deliver SIGHUP twice, and the arm must still be stopped
//! and the log finished; SIGKILL remains the last resort, and then the controller-side watchdog
//! of the uploaded program stops the arm (README, "Running against a real robot").
//!
//! The handlers stay registered until the process exits: restoring the default action after the
//! run would let a late signal kill the process while it writes its report.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use anyhow::Context;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The signals that request a stop.
const STOP_SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// The last stop signal received by this process (0: none); written by the handlers, read by
/// [`received`] for the final error message.
static RECEIVED: std::sync::LazyLock<Arc<AtomicUsize>> =
    std::sync::LazyLock::new(|| Arc::new(AtomicUsize::new(0)));

/// The stop flag a run polls, set by SIGINT, SIGTERM or SIGHUP.
pub struct StopSignals {
    flag: Arc<AtomicBool>,
}

impl StopSignals {
    /// Registers the handlers (before the run starts: from here on these signals only set the
    /// flag) and starts a thread that reports each signal as a `tracing` warning, which the
    /// diagnostics layer also writes to the open run log's `/log` channel.
    pub fn install() -> anyhow::Result<StopSignals> {
        let flag = Arc::new(AtomicBool::new(false));
        for signal in STOP_SIGNALS {
            signal_hook::flag::register(signal, Arc::clone(&flag))
                .with_context(|| format!("installing the {} handler", name(signal)))?;
            signal_hook::flag::register_usize(signal, Arc::clone(&RECEIVED), signal as usize)
                .with_context(|| format!("installing the {} handler", name(signal)))?;
        }
        // The report runs on its own thread: a handler may not format or write. The flag above
        // is set in the handler itself, so the stop never waits for this thread.
        match signal_hook::iterator::Signals::new(STOP_SIGNALS) {
            Ok(mut signals) => {
                let spawned = std::thread::Builder::new()
                    .name("peghole-signals".to_owned())
                    .spawn(move || {
                        for signal in signals.forever() {
                            tracing::warn!(
                                signal = %name(signal),
                                "stop requested: stopping the arm and finishing the run log"
                            );
                        }
                    });
                if let Err(e) = spawned {
                    tracing::debug!(error = %e, "no signal reporter thread; stops still work");
                }
            }
            Err(e) => tracing::debug!(error = %e, "no signal reporter; stops still work"),
        }
        Ok(StopSignals { flag })
    }

    /// The flag for the loop's `interrupt` argument.
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }
}

/// The name of the last stop signal this process received, if any.
pub fn received() -> Option<&'static str> {
    match RECEIVED.load(Ordering::Relaxed) {
        0 => None,
        signal => Some(name(signal as i32)),
    }
}

fn name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigterm_sets_the_flag_and_is_named_instead_of_killing_the_process() {
        let stop = StopSignals::install().expect("handlers install");
        assert!(!stop.flag().load(Ordering::Relaxed));
        // `raise` runs the handler on this thread before it returns: no waiting needed. Without
        // the handler the default action would end the test binary here.
        signal_hook::low_level::raise(SIGTERM).expect("raise");
        assert!(stop.flag().load(Ordering::Relaxed));
        assert_eq!(received(), Some("SIGTERM"));
        assert_eq!(name(SIGHUP), "SIGHUP");
    }
}
