//! The plant's own tokio runtime, driven from whatever thread calls the plant.
//!
//! Setup and the script-port `stopl` are async; the plant blocks on them. Tokio refuses to
//! block on a runtime from a thread that is already inside one ("Cannot start a runtime from
//! within a runtime"), and to drop a runtime there, and an embedder may well call
//! [`RobotPlant::connect`](super::RobotPlant::connect), `stop` or `drop` from async code. So
//! on such a thread the work moves to a short-lived helper thread that is in no runtime
//! context; everywhere else it runs in place, as before. `block_in_place` is no way out: it
//! panics on a current-thread runtime.

use std::future::Future;

use tokio::runtime::{Builder, Handle, Runtime};

/// A runtime that can be blocked on and dropped from any thread.
#[derive(Debug)]
pub(super) struct IoRuntime {
    /// `Some` until drop, which may hand it to a helper thread.
    rt: Option<Runtime>,
}

impl IoRuntime {
    /// One worker: after setup it only runs the sensor's reader (if it has a stream).
    pub(super) fn new() -> std::io::Result<Self> {
        let rt = Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .thread_name("robot-io")
            .build()?;
        Ok(Self { rt: Some(rt) })
    }

    /// Runs `future` to completion on this runtime; `Err` only when the helper thread that a
    /// caller inside a runtime needs could not be started.
    pub(super) fn block_on<F>(&self, future: F) -> std::io::Result<F::Output>
    where
        F: Future + Send,
        F::Output: Send,
    {
        let rt = self.runtime();
        if !in_runtime_context() {
            return Ok(rt.block_on(future));
        }
        std::thread::scope(|s| {
            let helper = std::thread::Builder::new()
                .name("robot-io-block".into())
                .spawn_scoped(s, || rt.block_on(future))?;
            // A panic in the future is the caller's panic, as it would be in place.
            Ok(helper
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
        })
    }

    fn runtime(&self) -> &Runtime {
        self.rt
            .as_ref()
            .expect("invariant: the runtime is only taken in drop")
    }
}

/// Whether this thread is inside a tokio runtime, where blocking on (or dropping) another
/// runtime panics.
fn in_runtime_context() -> bool {
    Handle::try_current().is_ok()
}

impl Drop for IoRuntime {
    fn drop(&mut self) {
        let Some(rt) = self.rt.take() else { return };
        if !in_runtime_context() {
            // In place: waits for the sensor reader to end, so its socket is closed on return.
            return drop(rt);
        }
        // A helper thread drops it (and waits). The slot keeps it here if no thread starts:
        // then shut down without waiting, which tokio allows in an async context.
        let mut slot = Some(rt);
        let started = std::thread::scope(|s| {
            std::thread::Builder::new()
                .name("robot-io-drop".into())
                .spawn_scoped(s, || drop(slot.take()))
                .map(|helper| {
                    let _ = helper.join();
                })
        });
        if let (Err(e), Some(rt)) = (started, slot.take()) {
            tracing::warn!(error = %e, "no thread to drop the robot I/O runtime on");
            rt.shutdown_background();
        }
    }
}
