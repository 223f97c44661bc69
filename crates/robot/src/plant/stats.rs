//! Loop-timing statistics: what the control loop missed ([`LoopStats`]) and how long it took
//! to answer each state package ([`LatencyHistogram`]), kept in fixed memory so a plant that
//! runs for hours does not grow.

use std::time::Duration;

/// Loop-timing figures, for the benchmark and the log.
///
/// Two kinds of miss are kept apart. The control loop's own ([`LoopStats::missed_cycles`]):
/// a state package it never answered, or answered only after the next one was due. The
/// stream's ([`LoopStats::stream_gaps`]): controller cycles that never reached this side,
/// seen as jumps in the RTDE timestamp, which come from the controller, the link or (with
/// the emulator) the host that runs it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoopStats {
    /// Per command: time from the RTDE package's arrival to the command's send.
    pub latency: LatencyHistogram,
    /// RTDE packages never answered because a newer one was already there.
    pub skipped_packages: u64,
    /// Commands sent more than one period after their package arrived.
    pub late_commands: u64,
    /// Controller cycles that never arrived: gaps in the RTDE timestamp beyond one period.
    pub stream_gaps: u64,
    /// Cycles observed.
    pub cycles: u64,
}

impl LoopStats {
    /// Cycles the control loop missed: packages skipped plus commands sent late.
    pub fn missed_cycles(&self) -> u64 {
        self.skipped_packages + self.late_commands
    }
}

/// Latencies in fixed memory (an HDR histogram, 3 significant digits, 1 ns to 1 min), so a
/// plant that runs for hours does not grow: about 200 KiB however many cycles it records.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyHistogram {
    ns: hdrhistogram::Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            ns: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3)
                .expect("invariant: constant bounds with low ≥ 1, high ≥ 2·low, 3 digits"),
        }
    }
}

impl LatencyHistogram {
    /// Records one latency (saturating at 1 min).
    pub fn record(&mut self, latency: Duration) {
        let ns = u64::try_from(latency.as_nanos()).unwrap_or(u64::MAX);
        self.ns.saturating_record(ns.max(1));
    }

    /// How many latencies were recorded.
    pub fn count(&self) -> u64 {
        self.ns.len()
    }

    /// The latency at quantile `q` (0–1), µs; NaN when empty.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.ns.is_empty() {
            return f64::NAN;
        }
        self.ns.value_at_quantile(q) as f64 * 1e-3
    }

    /// The largest latency, µs; NaN when empty.
    pub fn max_us(&self) -> f64 {
        if self.ns.is_empty() {
            return f64::NAN;
        }
        self.ns.max() as f64 * 1e-3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_histogram_quantiles_are_within_its_precision_and_it_saturates() {
        let mut h = LatencyHistogram::default();
        assert!(h.quantile_us(0.5).is_nan() && h.max_us().is_nan(), "empty");
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        assert_eq!(h.count(), 1000);
        // Three significant digits: within 0.1 %.
        assert!(
            (h.quantile_us(0.5) - 500.0).abs() <= 0.5,
            "{}",
            h.quantile_us(0.5)
        );
        assert!(
            (h.quantile_us(0.99) - 990.0).abs() <= 1.0,
            "{}",
            h.quantile_us(0.99)
        );
        assert!((h.max_us() - 1000.0).abs() <= 1.0, "{}", h.max_us());
        // A stall beyond the range is counted at the top, not lost or a panic.
        h.record(Duration::from_secs(3600));
        assert_eq!(h.count(), 1001);
        assert!(h.max_us() >= 59.9e6, "{}", h.max_us());
    }
}
