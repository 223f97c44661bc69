//! The part every streamed wrist sensor shares ([`NetFtSensor`](super::NetFtSensor),
//! [`RobotiqSensor`](super::RobotiqSensor)): a reader task on the tokio runtime the sensor was
//! started on, which leaves the newest reading, the stream's counters and, once the stream
//! fails, its error in a mutex that the control loop's non-blocking
//! [`WristSensor::latest`](crate::sensor::WristSensor::latest) reads. The task is aborted when
//! the sensor is dropped, so a sensor never outlives its owner's interest in it.
//!
//! A silent stream is not an error here: the caller judges silence from the reading's age
//! (`received`), because only it knows its control period.

use std::future::Future;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use super::ClientError;
use crate::sensor::{FtReading, SensorError, StreamCounts};

/// What the reader task leaves for the control loop.
#[derive(Debug, Default)]
pub(super) struct StreamState {
    latest: Option<FtReading>,
    fault: Option<SensorError>,
    /// Lost, reordered and malformed messages so far, as the reader counts them.
    pub(super) counts: StreamCounts,
}

impl StreamState {
    /// Keeps `wrench_in_sensor` (N, N·m) as the newest reading, numbered one past the last.
    pub(super) fn accept(&mut self, wrench_in_sensor: [f64; 6], received: Instant) {
        let sequence = self.latest.map_or(1, |r| r.sequence + 1);
        self.latest = Some(FtReading {
            wrench_in_sensor,
            received,
            sequence,
        });
    }
}

/// The state shared between a sensor and its reader task.
pub(super) type SharedState = Arc<Mutex<StreamState>>;

/// Locks the state; a reader that panicked while holding the lock leaves at worst a stale
/// reading, which the caller's age check catches, so poisoning is ignored.
pub(super) fn lock(shared: &Mutex<StreamState>) -> MutexGuard<'_, StreamState> {
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// A running reader task and the state it feeds; dropping it aborts the task.
#[derive(Debug)]
pub(super) struct SensorStream {
    kind: &'static str,
    shared: SharedState,
    task: tokio::task::AbortHandle,
}

impl SensorStream {
    /// Spawns `reader` on the current tokio runtime. `reader` feeds `shared` until the stream
    /// fails and returns why; that error becomes the fault every later
    /// [`latest`](Self::latest) returns, named by the sensor `kind`.
    pub(super) fn spawn(
        kind: &'static str,
        shared: SharedState,
        reader: impl Future<Output = ClientError> + Send + 'static,
    ) -> Self {
        let task = {
            let shared = shared.clone();
            tokio::spawn(async move {
                let e = reader.await;
                lock(&shared).fault = Some(SensorError::Client {
                    sensor: kind,
                    source: Arc::new(e),
                });
            })
            .abort_handle()
        };
        Self { kind, shared, task }
    }

    /// The newest reading, the stream's fault once it has one, or
    /// [`SensorError::NoReading`] before the first reading.
    pub(super) fn latest(&self) -> Result<FtReading, SensorError> {
        let s = lock(&self.shared);
        if let Some(f) = &s.fault {
            return Err(f.clone());
        }
        s.latest.ok_or(SensorError::NoReading { sensor: self.kind })
    }

    /// The stream's counters so far.
    pub(super) fn counts(&self) -> StreamCounts {
        lock(&self.shared).counts
    }
}

impl Drop for SensorStream {
    fn drop(&mut self) {
        self.task.abort();
    }
}
