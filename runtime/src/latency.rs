//! Latency histograms (HdrHistogram, 3 significant digits, 1 ns to 60 s).
//!
//! Histograms are allocated once at start-up with a fixed range, so recording
//! is allocation-free and memory does not grow with the length of a run.
//! Values above the range saturate (and are counted as such) rather than being
//! dropped, so a stall is never hidden.

use etcosim_core::report::LatencySummary;
use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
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

#[cfg(test)]
mod tests {
    use super::*;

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
