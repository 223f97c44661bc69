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
    #[error("real-time priority {0} is outside 1..=99")]
    Range(i32),
    /// The kernel refused (usually: no permission).
    #[error(
        "SCHED_FIFO priority {priority} refused: {source} (needs CAP_SYS_NICE, root, or an \
         rtprio limit of at least {priority} in /etc/security/limits.conf)"
    )]
    Refused {
        /// The priority asked for.
        priority: i32,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Not available on this platform.
    #[error("real-time scheduling is implemented for Linux only")]
    Unsupported,
}

/// Gives the calling thread `SCHED_FIFO` at `priority` (1–99; 80 is ur_rtde's usual).
pub fn set_current_thread_fifo(priority: i32) -> Result<(), RealtimeError> {
    if !(1..=99).contains(&priority) {
        return Err(RealtimeError::Range(priority));
    }
    fifo(priority)
}

#[cfg(target_os = "linux")]
fn fifo(priority: i32) -> Result<(), RealtimeError> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param for the whole call; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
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
fn fifo(_priority: i32) -> Result<(), RealtimeError> {
    Err(RealtimeError::Unsupported)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priorities_outside_the_fifo_range_are_refused_before_the_kernel() {
        for p in [0, 100, -1] {
            let err = set_current_thread_fifo(p).expect_err("out of range");
            assert!(matches!(err, RealtimeError::Range(q) if q == p), "{err}");
        }
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_gets_fifo_or_a_refusal_that_names_the_fix() {
        // Run in a fresh thread: the test harness's threads must keep their policy.
        let r = std::thread::spawn(|| {
            let r = set_current_thread_fifo(10);
            // SAFETY: pid 0 is the calling thread.
            let policy = unsafe { libc::sched_getscheduler(0) };
            (r, policy)
        })
        .join()
        .expect("thread");
        match r {
            (Ok(()), policy) => assert_eq!(policy, libc::SCHED_FIFO),
            (Err(e), policy) => {
                assert_ne!(policy, libc::SCHED_FIFO);
                assert!(e.to_string().contains("CAP_SYS_NICE"), "{e}");
            }
        }
    }
}
