//! Fault injection: what a test asks the emulator to break, and when.
//!
//! A [`FaultPlan`] schedules faults in seconds of the run: from the start of the first control
//! program, peghole's or ur_rtde's `rtde_control` script (a one-line `speedl`, or a program the
//! emulator does not interpret, does not start the clock); the controller ticker flips the matching [`FaultSwitches`] as the run's
//! clock passes each time, and the servers read the switches on every package or datagram.
//! A test may also flip the switches itself at a moment of its choosing
//! ([`crate::Emulator::faults`]). Random faults (drops, corrupt records) draw from a
//! SplitMix64 stream seeded by [`crate::EmulatorConfig::seed`], so a run repeats.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use crate::netft_server::SplitMix64;
use crate::ticker::Ticker;

/// Faults to inject. Times are seconds after the first control program (peghole's or
/// ur_rtde's) starts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultPlan {
    /// Probability of dropping each F/T datagram.
    pub ft_drop_probability: f64,
    /// Probability of sending a corrupt (35-byte) datagram instead of a record.
    pub ft_corrupt_probability: f64,
    /// Delay added to every F/T datagram, s.
    pub ft_delay_s: f64,
    /// Stop sending F/T records at this time.
    pub ft_stall_after_s: Option<f64>,
    /// Set the saturation status bit at this time.
    pub ft_saturate_after_s: Option<f64>,
    /// Stop sending RTDE data (connections stay open) at this time: for good, or for
    /// `rtde_stall_s` when that is set.
    pub rtde_stall_after_s: Option<f64>,
    /// Length of each RTDE stall, s; `None` = the stall never ends.
    pub rtde_stall_s: Option<f64>,
    /// Repeat the RTDE stall every this many seconds of the run (the first at
    /// `rtde_stall_after_s`, or at this period when that is unset); needs `rtde_stall_s`.
    pub rtde_stall_every_s: Option<f64>,
    /// Close every RTDE connection at this time.
    pub rtde_close_after_s: Option<f64>,
    /// Raise a protective stop at this time.
    pub protective_stop_after_s: Option<f64>,
}

/// Fault switches, flipped by the [`FaultPlan`] or directly by a test.
#[derive(Debug, Default)]
pub struct FaultSwitches {
    /// No F/T records are sent while set.
    pub ft_stalled: AtomicBool,
    /// Records carry the saturation status bit while set.
    pub ft_saturated: AtomicBool,
    /// No RTDE data packages are sent while set (for the cycles run meanwhile).
    pub rtde_stalled: AtomicBool,
    /// Bumping it closes every open RTDE connection.
    pub rtde_close_generation: AtomicU64,
    /// Set to raise a protective stop in the next cycle.
    pub protective_stop_requested: AtomicBool,
    /// Host hiccups to inject, ms, one per [`Ticker`]: the ticker sleeps that long once
    /// before its next period, as a busy host would stall it (tests of the catch-up).
    hiccup_ms: [AtomicU64; 3],
}

impl FaultSwitches {
    /// Closes every open RTDE connection.
    pub fn close_rtde_connections(&self) {
        self.rtde_close_generation.fetch_add(1, Ordering::SeqCst);
    }
    /// Raises a protective stop.
    pub fn protective_stop(&self) {
        self.protective_stop_requested.store(true, Ordering::SeqCst);
    }
    /// Stalls `ticker` once for `pause` (capped at 10 s), as a busy host would: it then
    /// catches up (crate `pacing`), which is what the pause tests.
    pub fn host_hiccup(&self, ticker: Ticker, pause: Duration) {
        let ms = pause.as_millis().min(10_000) as u64;
        self.hiccup_ms[ticker as usize].store(ms, Ordering::SeqCst);
    }
    /// Takes the pending hiccup of `ticker`, if any.
    pub(crate) fn take_hiccup(&self, ticker: Ticker) -> Option<Duration> {
        let ms = self.hiccup_ms[ticker as usize].swap(0, Ordering::SeqCst);
        (ms > 0).then(|| Duration::from_millis(ms))
    }
}

/// The latest time a scheduled fault may be set to, s (one week): a larger value is a typo,
/// and seconds beyond `Duration`'s range would panic where they are turned into one.
pub const MAX_FAULT_TIME_S: f64 = 7.0 * 24.0 * 3600.0;

/// The largest added F/T datagram delay, s: far beyond any stall limit a client sets.
pub const MAX_FT_DELAY_S: f64 = 10.0;

/// Shortest and longest RTDE stall, s (`faults.rtde_stall_s`): one 2 ms cycle to 10 s, far
/// beyond any client's stall limit.
pub const RTDE_STALL_RANGE_S: (f64, f64) = (0.002, 10.0);

/// Shortest and longest period of repeated RTDE stalls, s (`faults.rtde_stall_every_s`):
/// 0.1 s to a day. It must also exceed the stall itself.
pub const RTDE_STALL_EVERY_RANGE_S: (f64, f64) = (0.1, 86_400.0);

impl FaultPlan {
    /// Whether the scheduled RTDE stall holds at `t` s of the run: from `rtde_stall_after_s`
    /// (or the first period), for `rtde_stall_s` (or for good), repeated every
    /// `rtde_stall_every_s`. `None` when the plan schedules no RTDE stall (then the switch is
    /// left to the test).
    pub fn rtde_stall_at(&self, t: f64) -> Option<bool> {
        let first = self.rtde_stall_after_s.or(self.rtde_stall_every_s)?;
        if t < first {
            return Some(false);
        }
        Some(match (self.rtde_stall_s, self.rtde_stall_every_s) {
            (None, _) => true,
            (Some(d), None) => t < first + d,
            (Some(d), Some(every)) => (t - first) % every < d,
        })
    }
}

/// The UR built-in sensor's faults (contract with `ur-io`): a drop repeats the previous
/// `ft_raw_wrench`, a stall freezes it bit for bit, a corrupt package carries a NaN component.
pub(crate) struct UrSensorFaults {
    rng: SplitMix64,
    last: [f64; 6],
}

impl UrSensorFaults {
    pub(crate) fn new(seed: u64, first: [f64; 6]) -> Self {
        Self {
            rng: SplitMix64(seed ^ 0x7572_5f66_7400_0000),
            last: first,
        }
    }

    /// The `ft_raw_wrench` to serve for the simulated `raw` reading.
    pub(crate) fn serve(&mut self, raw: [f64; 6], stalled: bool, plan: &FaultPlan) -> [f64; 6] {
        if stalled {
            return self.last;
        }
        if plan.ft_drop_probability > 0.0 && self.rng.next_f64() < plan.ft_drop_probability {
            return self.last;
        }
        self.last = raw;
        let mut served = raw;
        if plan.ft_corrupt_probability > 0.0 && self.rng.next_f64() < plan.ft_corrupt_probability {
            let axis = (self.rng.next_f64() * 6.0) as usize;
            served[axis.min(5)] = f64::NAN;
        }
        served
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periodic_rtde_stalls_follow_the_plan() {
        let plan = FaultPlan {
            rtde_stall_after_s: Some(2.0),
            rtde_stall_s: Some(0.3),
            rtde_stall_every_s: Some(10.0),
            ..FaultPlan::default()
        };
        let at = |t| plan.rtde_stall_at(t);
        assert_eq!(at(1.99), Some(false));
        assert_eq!(at(2.0), Some(true));
        assert_eq!(at(2.29), Some(true));
        assert_eq!(at(2.31), Some(false));
        assert_eq!(at(12.1), Some(true));
        assert_eq!(at(12.4), Some(false));
        // Without a first time the first stall comes one period in.
        let every = FaultPlan {
            rtde_stall_after_s: None,
            ..plan
        };
        assert_eq!(every.rtde_stall_at(5.0), Some(false));
        assert_eq!(every.rtde_stall_at(10.1), Some(true));
        // One bounded stall, and the old permanent one.
        let once = FaultPlan {
            rtde_stall_every_s: None,
            ..plan
        };
        assert_eq!(once.rtde_stall_at(2.1), Some(true));
        assert_eq!(once.rtde_stall_at(12.1), Some(false));
        let forever = FaultPlan {
            rtde_stall_after_s: Some(2.0),
            ..FaultPlan::default()
        };
        assert_eq!(forever.rtde_stall_at(1e5), Some(true));
        assert_eq!(FaultPlan::default().rtde_stall_at(3.0), None);
    }

    #[test]
    fn ur_sensor_faults_repeat_freeze_and_corrupt() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [1.5, 2.5, 3.5, 4.5, 5.5, 6.5];
        let clean = FaultPlan::default();
        let mut f = UrSensorFaults::new(0, a);
        assert_eq!(f.serve(b, false, &clean), b);
        assert_eq!(
            f.serve(a, true, &clean),
            b,
            "a stall freezes the last value"
        );
        let drop_all = FaultPlan {
            ft_drop_probability: 1.0,
            ..clean
        };
        assert_eq!(
            f.serve(a, false, &drop_all),
            b,
            "a drop repeats the last value"
        );
        let corrupt_all = FaultPlan {
            ft_corrupt_probability: 1.0,
            ..clean
        };
        let served = f.serve(a, false, &corrupt_all);
        assert_eq!(
            served.iter().filter(|v| v.is_nan()).count(),
            1,
            "{served:?}"
        );
        assert_eq!(f.serve(a, false, &drop_all), a, "the good reading is kept");
    }
}
