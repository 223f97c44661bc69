#![allow(unsafe_code)] // sched_setscheduler(2) through libc: the only unsafe code in peghole.

//! Real-time scheduling for the thread that runs the control loop.
//!
//! At 500 Hz a cycle is 2 ms, and on a stock kernel any busier thread can push the control
//! thread off its core for longer than that. `SCHED_FIFO` puts it ahead of every normal
//! thread (ur_rtde's `rt_priority` does the same; UR and ur_rtde recommend a PREEMPT_RT
//! kernel with it). The priority is opt-in: it needs `CAP_SYS_NICE` or an `rtprio` limit
//! (`/etc/security/limits.conf`), and a spinning FIFO thread can starve the machine.

/// Why the control thread could not be made real-time.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RealtimeError {
    /// The priority is outside 1..=99.
    #[error("real-time priority {priority} is outside 1..=99")]
    Range {
        /// The priority asked for.
        priority: i32,
    },
    /// The kernel refused (usually: no permission).
    #[error(
        "SCHED_FIFO priority {priority} refused (needs CAP_SYS_NICE, root, or an rtprio limit \
         of at least {priority} in /etc/security/limits.conf)"
    )]
    Refused {
        /// The priority asked for.
        priority: i32,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The thread's current policy could not be read (to restore it later).
    #[error("could not read the thread's scheduling policy")]
    Query {
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Not available on this platform.
    #[error("real-time scheduling is implemented for Linux only")]
    Unsupported,
}

/// The scheduling policy a thread had before [`set_current_thread_fifo`], to put back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use = "restore() puts the previous policy back; dropping it keeps SCHED_FIFO"]
pub struct PreviousScheduling {
    policy: i32,
    priority: i32,
}

impl PreviousScheduling {
    /// Gives the calling thread (the one that called [`set_current_thread_fifo`]) its
    /// previous policy back.
    pub fn restore(self) -> Result<(), RealtimeError> {
        set_policy(self.policy, self.priority)
    }
}

/// Gives the calling thread `SCHED_FIFO` at `priority` (1–99; 80 is ur_rtde's usual) and
/// returns what it had before.
pub fn set_current_thread_fifo(priority: i32) -> Result<PreviousScheduling, RealtimeError> {
    if !(1..=99).contains(&priority) {
        return Err(RealtimeError::Range { priority });
    }
    let previous = current()?;
    set_policy(FIFO, priority)?;
    Ok(previous)
}

#[cfg(target_os = "linux")]
const FIFO: i32 = libc::SCHED_FIFO;
#[cfg(not(target_os = "linux"))]
const FIFO: i32 = 1;

#[cfg(target_os = "linux")]
fn current() -> Result<PreviousScheduling, RealtimeError> {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param to write into.
    let (policy, rc) = unsafe {
        (
            libc::sched_getscheduler(0),
            libc::sched_getparam(0, &mut param),
        )
    };
    if policy < 0 || rc != 0 {
        return Err(RealtimeError::Query {
            source: std::io::Error::last_os_error(),
        });
    }
    Ok(PreviousScheduling {
        policy,
        priority: param.sched_priority,
    })
}

#[cfg(target_os = "linux")]
fn set_policy(policy: i32, priority: i32) -> Result<(), RealtimeError> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param for the whole call; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, policy, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RealtimeError::Refused {
            priority,
            source: std::io::Error::last_os_error(),
        })
    }
}

#[cfg(not(target_os = "linux"))]
fn current() -> Result<PreviousScheduling, RealtimeError> {
    Err(RealtimeError::Unsupported)
}

#[cfg(not(target_os = "linux"))]
fn set_policy(_policy: i32, _priority: i32) -> Result<(), RealtimeError> {
    Err(RealtimeError::Unsupported)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priorities_outside_the_fifo_range_are_refused_before_the_kernel() {
        for p in [0, 100, -1] {
            let err = set_current_thread_fifo(p).expect_err("out of range");
            assert!(
                matches!(err, RealtimeError::Range { priority } if priority == p),
                "{err}"
            );
        }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_gets_fifo_or_a_refusal_that_names_the_fix() {
        // Run in a fresh thread: the test harness's threads must keep their policy.
        // SAFETY (both calls below): pid 0 is the calling thread.
        let r = std::thread::spawn(|| {
            let r = set_current_thread_fifo(10);
            let policy = unsafe { libc::sched_getscheduler(0) };
            let restored = r.as_ref().ok().map(|p| {
                p.restore().expect("restore");
                unsafe { libc::sched_getscheduler(0) }
            });
            (r, policy, restored)
        })
        .join()
        .expect("thread");
        match r {
            (Ok(previous), policy, restored) => {
                assert_eq!(policy, libc::SCHED_FIFO);
                assert_eq!(restored, Some(previous.policy), "restore() puts it back");
                assert_ne!(previous.policy, libc::SCHED_FIFO);
            }
            (Err(e), policy, _) => {
                assert_ne!(policy, libc::SCHED_FIFO);
                assert!(e.to_string().contains("CAP_SYS_NICE"), "{e}");
            }
        }
    }
}
