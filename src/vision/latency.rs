//! Capture-to-decision latency of a live source: how long a frame took from the moment it was grabbed
//! to the moment the engine and mission had acted on it.
//!
//! A run may last hours at camera rate, so the samples go into a fixed histogram (0.1 ms bins up to
//! 2 s) rather than a growing list; percentiles are exact to the bin width, and a sample past the last
//! bin is reported as the largest one seen.

use serde::Serialize;

/// Bin width in milliseconds.
const BIN_MS: f64 = 0.1;
/// Bins: 0 to 2000 ms.
const BINS: usize = 20_000;

/// A latency histogram.
#[derive(Debug, Clone)]
pub struct Latency {
    bins: Vec<u32>,
    over: u64,
    n: u64,
    max_ms: f64,
}

/// What [`Latency::summary`] reports, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Frames measured.
    pub frames: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Default for Latency {
    fn default() -> Self {
        Latency {
            bins: vec![0; BINS],
            over: 0,
            n: 0,
            max_ms: 0.0,
        }
    }
}

impl Latency {
    /// One frame's latency in seconds; a negative or non-finite value (a clock step) is ignored.
    pub fn record(&mut self, seconds: f64) {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return;
        }
        let ms = seconds * 1000.0;
        self.n += 1;
        self.max_ms = self.max_ms.max(ms);
        match self.bins.get_mut((ms / BIN_MS) as usize) {
            Some(b) => *b = b.saturating_add(1),
            None => self.over += 1,
        }
    }

    /// The `q`-quantile (0 to 1) in milliseconds: the upper edge of the bin holding it, capped at the
    /// largest sample; None before any sample.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        // The rank of the quantile sample, 1-based (nearest-rank method).
        let rank = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                return Some(((i + 1) as f64 * BIN_MS).min(self.max_ms));
            }
        }
        Some(self.max_ms)
    }

    pub fn summary(&self) -> Option<LatencySummary> {
        Some(LatencySummary {
            frames: self.n,
            p50_ms: self.quantile_ms(0.5)?,
            p99_ms: self.quantile_ms(0.99)?,
            max_ms: self.max_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_exact_to_a_bin() {
        let mut l = Latency::default();
        assert_eq!(l.summary(), None);
        // 1 .. 100 ms: the median is 50 ms, the 99th percentile 99 ms.
        for i in 1..=100 {
            l.record(i as f64 / 1000.0);
        }
        let s = l.summary().expect("samples");
        assert_eq!(s.frames, 100);
        assert!((s.p50_ms - 50.0).abs() <= BIN_MS + 1e-9, "{s:?}");
        assert!((s.p99_ms - 99.0).abs() <= BIN_MS + 1e-9, "{s:?}");
        assert!((s.max_ms - 100.0).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn a_sample_past_the_histogram_is_the_maximum_and_bad_samples_are_ignored() {
        let mut l = Latency::default();
        l.record(0.010);
        l.record(5.0);
        l.record(-1.0);
        l.record(f64::NAN);
        let s = l.summary().expect("samples");
        assert_eq!(s.frames, 2);
        assert!((s.p50_ms - 10.0).abs() <= BIN_MS + 1e-9, "{s:?}");
        assert_eq!(s.p99_ms, 5000.0);
        assert_eq!(s.max_ms, 5000.0);
    }
}
