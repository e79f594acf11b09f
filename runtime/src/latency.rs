//! Latency histograms (HdrHistogram, 3 significant digits, 1 ns to 60 s).
//!
//! Histograms are allocated once at start-up with a fixed range, so recording
//! is allocation-free and memory does not grow with the length of a run.
//! Values above the range saturate (and are counted as such) rather than being
//! dropped, so a stall is never hidden.

use base64::Engine;
use etcosim_core::report::LatencySummary;
use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer, V2Serializer};
use std::io::{self, Write};

/// Largest trackable latency: 60 s in ns.
pub const MAX_NS: u64 = 60_000_000_000;

/// A latency histogram in nanoseconds.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    hist: Histogram<u64>,
    saturated: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram covering 1 ns to 60 s at 3 significant digits.
    pub fn new() -> Self {
        let hist = Histogram::new_with_bounds(1, MAX_NS, 3).expect("static histogram bounds are valid");
        Self { hist, saturated: 0 }
    }

    /// Records one latency; values beyond 60 s are clamped and counted.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        if ns > MAX_NS {
            self.saturated += 1;
        }
        self.hist.saturating_record(ns.max(1));
    }

    /// Number of recorded values.
    pub fn len(&self) -> u64 {
        self.hist.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// Values that exceeded the range.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Sets the count of values beyond the range (not part of the V2 bytes).
    pub fn set_saturated(&mut self, n: u64) {
        self.saturated = n;
    }

    /// Adds another histogram's counts.
    pub fn add(&mut self, other: &LatencyHistogram) {
        let _ = self.hist.add(&other.hist);
        self.saturated += other.saturated;
    }

    /// Clears all counts (keeps the allocation).
    pub fn reset(&mut self) {
        self.hist.reset();
        self.saturated = 0;
    }

    /// The underlying HdrHistogram.
    pub fn inner(&self) -> &Histogram<u64> {
        &self.hist
    }

    /// Value at quantile `q` in `[0, 1]`.
    pub fn quantile(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    /// Percentile summary (all zeros when empty).
    pub fn summary(&self) -> LatencySummary {
        if self.hist.is_empty() {
            return LatencySummary::default();
        }
        LatencySummary {
            count: self.hist.len(),
            min: self.hist.min(),
            p50: self.hist.value_at_quantile(0.50),
            p90: self.hist.value_at_quantile(0.90),
            p99: self.hist.value_at_quantile(0.99),
            p999: self.hist.value_at_quantile(0.999),
            max: self.hist.max(),
            mean: self.hist.mean(),
        }
    }

    /// Serialises to the HdrHistogram V2 format.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        V2Serializer::new().serialize(&self.hist, &mut out).expect("serialising into a Vec cannot fail");
        out
    }

    /// Reads a histogram written by [`LatencyHistogram::to_bytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        let hist: Histogram<u64> =
            Deserializer::new().deserialize(&mut &bytes[..]).map_err(|e| format!("bad histogram: {e:?}"))?;
        Ok(Self { hist, saturated: 0 })
    }

    /// Serialises to the compressed V2 format used in `.hlog` interval logs,
    /// base64-encoded.
    pub fn to_hlog_base64(&self) -> String {
        let mut out = Vec::new();
        V2DeflateSerializer::new()
            .serialize(&self.hist, &mut out)
            .expect("serialising into a Vec cannot fail");
        base64::engine::general_purpose::STANDARD.encode(out)
    }

    /// Reads a histogram from an `.hlog` line's last field.
    pub fn from_hlog_base64(text: &str) -> Result<Self, String> {
        let bytes =
            base64::engine::general_purpose::STANDARD.decode(text.trim()).map_err(|e| e.to_string())?;
        Self::from_bytes(&bytes)
    }

    /// Log-spaced buckets `(low, high, count)` in ns (factor 1.25 from 1 µs),
    /// the empty ones left out, for log-count histogram plots.
    pub fn log_buckets(&self) -> Vec<(f64, f64, u64)> {
        if self.hist.is_empty() {
            return Vec::new();
        }
        self.hist
            .iter_log(1000, 1.25)
            .filter(|v| v.count_since_last_iteration() > 0)
            .map(|v| {
                let hi = v.value_iterated_to() as f64;
                (hi / 1.25, hi, v.count_since_last_iteration())
            })
            .collect()
    }

    /// Percentile curve `(percentile in %, value in ns)` for plots, five points
    /// per halving of the distance to 100 %.
    pub fn percentile_curve(&self) -> Vec<(f64, f64)> {
        if self.hist.is_empty() {
            return Vec::new();
        }
        self.hist
            .iter_quantiles(5)
            .map(|v| (v.quantile_iterated_to() * 100.0, v.value_iterated_to() as f64))
            .collect()
    }

    /// Writes the classic `.hgrm` percentile distribution (as HdrHistogram's
    /// `outputPercentileDistribution` does), values divided by `scale`
    /// (1000 for microseconds), readable by the HdrHistogram plotter.
    pub fn write_hgrm<W: Write>(&self, w: &mut W, scale: f64) -> io::Result<()> {
        writeln!(w, "{:>12} {:>14} {:>10} {:>14}", "Value", "Percentile", "TotalCount", "1/(1-Percentile)")?;
        writeln!(w)?;
        if !self.hist.is_empty() {
            let mut total = 0u64;
            for v in self.hist.iter_quantiles(5) {
                total += v.count_since_last_iteration();
                let q = v.quantile_iterated_to();
                let inv = if q < 1.0 { format!("{:>14.2}", 1.0 / (1.0 - q)) } else { String::new() };
                writeln!(
                    w,
                    "{:>12.3} {:>14.12} {:>10} {}",
                    v.value_iterated_to() as f64 / scale,
                    q,
                    total,
                    inv
                )?;
            }
        }
        let (mean, sd, max) = if self.hist.is_empty() {
            (0.0, 0.0, 0.0)
        } else {
            (self.hist.mean() / scale, self.hist.stdev() / scale, self.hist.max() as f64 / scale)
        };
        writeln!(w, "#[Mean    = {mean:>12.3}, StdDeviation   = {sd:>12.3}]")?;
        writeln!(w, "#[Max     = {max:>12.3}, Total count    = {:>12}]", self.hist.len())?;
        writeln!(
            w,
            "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
            self.hist.buckets(),
            self.hist.distinct_values()
        )?;
        Ok(())
    }
}

/// Exact counts of small non-negative integers (such as actuation delays in
/// ticks): `0..BUCKETS-1` exactly, larger values in the last bucket, the
/// largest value kept. Fixed size, allocation-free.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SmallCounts {
    counts: Vec<u64>,
    max: u64,
    total: u64,
}

impl SmallCounts {
    /// Exact buckets.
    pub const BUCKETS: usize = 65;

    /// An empty counter.
    pub fn new() -> Self {
        Self { counts: vec![0; Self::BUCKETS], max: 0, total: 0 }
    }

    /// Counts one value.
    #[inline]
    pub fn record(&mut self, v: u64) {
        let i = (v as usize).min(Self::BUCKETS - 1);
        self.counts[i] += 1;
        self.max = self.max.max(v);
        self.total += 1;
    }

    /// Number of values.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// Whether empty.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Largest value.
    pub fn max(&self) -> u64 {
        self.max
    }

    /// Value at quantile `q` (the last bucket stands for "64 or more").
    pub fn quantile(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return if i == Self::BUCKETS - 1 { self.max } else { i as u64 };
            }
        }
        self.max
    }

    /// Adds another counter.
    pub fn add(&mut self, other: &SmallCounts) {
        if self.counts.is_empty() {
            self.counts = vec![0; Self::BUCKETS];
        }
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.max = self.max.max(other.max);
        self.total += other.total;
    }

    /// The raw buckets (for storing in a report part).
    pub fn buckets(&self) -> Vec<u64> {
        let mut b = self.counts.clone();
        b.push(self.max);
        b
    }

    /// From [`SmallCounts::buckets`].
    pub fn from_buckets(b: &[u64]) -> Self {
        if b.len() != Self::BUCKETS + 1 {
            return Self::new();
        }
        let counts = b[..Self::BUCKETS].to_vec();
        let total = counts.iter().sum();
        Self { counts, max: b[Self::BUCKETS], total }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_counts_give_exact_quantiles() {
        let mut c = SmallCounts::new();
        for v in [0, 0, 0, 1, 1, 2, 200] {
            c.record(v);
        }
        assert_eq!(c.quantile(0.5), 1);
        assert_eq!(c.quantile(0.4), 0);
        assert_eq!(c.quantile(1.0), 200);
        assert_eq!(c.max(), 200);
        let back = SmallCounts::from_buckets(&c.buckets());
        assert_eq!(back, c);
    }

    #[test]
    fn hlog_encoding_round_trips() {
        let mut h = LatencyHistogram::new();
        h.record(12_000);
        h.record(40_000);
        let back = LatencyHistogram::from_hlog_base64(&h.to_hlog_base64()).unwrap();
        assert_eq!(back.summary(), h.summary());
    }

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut h = LatencyHistogram::new();
        for v in 1..=10_000u64 {
            h.record(v * 1000);
        }
        let s = h.summary();
        assert_eq!(s.count, 10_000);
        assert!((s.p50 as f64 - 5.0e6).abs() / 5.0e6 < 0.002, "{}", s.p50);
        assert!((s.p99 as f64 - 9.9e6).abs() / 9.9e6 < 0.002, "{}", s.p99);
        assert!(s.max >= 10_000_000 - 10_000);
    }

    #[test]
    fn saturates_instead_of_dropping() {
        let mut h = LatencyHistogram::new();
        h.record(2 * MAX_NS);
        assert_eq!(h.len(), 1);
        assert_eq!(h.saturated(), 1);
    }

    #[test]
    fn round_trips_through_v2_bytes() {
        let mut h = LatencyHistogram::new();
        for v in [5_000u64, 7_000, 9_000, 1_000_000] {
            h.record(v);
        }
        let back = LatencyHistogram::from_bytes(&h.to_bytes()).unwrap();
        assert_eq!(back.summary(), h.summary());
        assert!(LatencyHistogram::from_bytes(b"garbage").is_err());
    }

    #[test]
    fn hgrm_has_the_plotter_layout() {
        let mut h = LatencyHistogram::new();
        for v in 1..=1000u64 {
            h.record(v * 100);
        }
        let mut out = Vec::new();
        h.write_hgrm(&mut out, 1000.0).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("       Value     Percentile TotalCount 1/(1-Percentile)"));
        assert!(text.contains("#[Mean    ="));
        assert!(text.contains("Total count    =         1000]"));
        let curve = h.percentile_curve();
        assert!(curve.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 <= w[1].1));
        assert_eq!(curve.last().unwrap().0, 100.0);
    }
}
