//! A process's share of the run report.
//!
//! Each process writes one part when it stops (`<role>-<incarnation>.part`,
//! postcard-encoded, written atomically), whatever the reason it stopped; the
//! launcher reads all parts of a run and merges them into `report.json`.
//! A restarted process writes a part per incarnation.

use crate::latency::LatencyHistogram;
use crate::usage::Usage;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Counts of one channel as seen by one process.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelCounts {
    /// Messages this process published on the channel.
    pub sent: u64,
    /// Messages this process received from the channel.
    pub received: u64,
    /// Gaps in the sequence numbers this process saw.
    pub gaps: u64,
}

/// One process incarnation's contribution to the report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessPart {
    /// `plant`, `detector` or `controller`.
    pub role: String,
    /// 0 for the first start, then 1, 2, … after restarts.
    pub incarnation: u32,
    /// OS process id.
    pub pid: u32,
    /// Run id.
    pub run_id: String,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// `ok`, or `failed` with `error` set.
    pub status: String,
    /// What went wrong.
    pub error: Option<String>,
    /// CLOCK_MONOTONIC ns when the process started its loop.
    pub started_ns: u64,
    /// CLOCK_MONOTONIC ns when it stopped.
    pub stopped_ns: u64,
    /// Channel name → counts.
    pub channels: BTreeMap<String, ChannelCounts>,
    /// Histogram name → HdrHistogram V2 bytes.
    pub histograms: BTreeMap<String, Vec<u8>>,
    /// Named counters (ticks, overruns, stale ticks, events…).
    pub counters: BTreeMap<String, u64>,
    /// Named values (final state, integrals…).
    pub values: BTreeMap<String, f64>,
    /// Vectors (final state…).
    pub vectors: BTreeMap<String, Vec<f64>>,
    /// CPU time and memory at exit.
    pub usage: Usage,
    /// Resident memory over time: (s since start, KiB).
    pub rss_samples: Vec<(f64, u64)>,
    /// Notable moments: (CLOCK_MONOTONIC ns, description), e.g. a peer reattached.
    pub notes: Vec<(u64, String)>,
}

impl ProcessPart {
    /// An empty part for `role`.
    pub fn new(role: &str, incarnation: u32) -> Self {
        ProcessPart {
            role: role.to_string(),
            incarnation,
            pid: std::process::id(),
            status: "ok".to_string(),
            ..Default::default()
        }
    }

    /// Stores a histogram under `name`.
    pub fn put_histogram(&mut self, name: &str, h: &LatencyHistogram) {
        self.histograms.insert(name.to_string(), h.to_bytes());
    }

    /// Reads back the histogram `name`, if present and valid.
    pub fn histogram(&self, name: &str) -> Option<LatencyHistogram> {
        self.histograms.get(name).and_then(|b| LatencyHistogram::from_bytes(b).ok())
    }

    /// A counter, 0 if absent.
    pub fn counter(&self, name: &str) -> u64 {
        self.counters.get(name).copied().unwrap_or(0)
    }

    /// Channel counts, default if absent.
    pub fn channel(&self, name: &str) -> ChannelCounts {
        self.channels.get(name).cloned().unwrap_or_default()
    }

    /// Encodes with postcard.
    pub fn to_bytes(&self) -> Vec<u8> {
        postcard::to_stdvec(self).expect("encoding a part into a Vec cannot fail")
    }

    /// Decodes a part.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, postcard::Error> {
        postcard::from_bytes(bytes)
    }

    /// File name of this part in the run folder.
    pub fn file_name(&self) -> String {
        format!("{}-{}.part", self.role, self.incarnation)
    }

    /// Writes the part atomically into `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<PathBuf> {
        let path = dir.join(self.file_name());
        let tmp = dir.join(format!(".{}.tmp", self.file_name()));
        std::fs::write(&tmp, self.to_bytes())?;
        std::fs::rename(&tmp, &path)?;
        Ok(path)
    }
}

/// Reads every `*.part` file in `dir`, sorted by role and incarnation.
/// Unreadable parts are returned as errors next to the good ones.
pub fn read_parts(dir: &Path) -> (Vec<ProcessPart>, Vec<String>) {
    let mut parts = Vec::new();
    let mut errors = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return (parts, vec![format!("cannot read {}", dir.display())]);
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "part") {
            match std::fs::read(&p)
                .map_err(|e| e.to_string())
                .and_then(|b| ProcessPart::from_bytes(&b).map_err(|e| e.to_string()))
            {
                Ok(part) => parts.push(part),
                Err(e) => errors.push(format!("{}: {e}", p.display())),
            }
        }
    }
    parts.sort_by(|a, b| (a.role.as_str(), a.incarnation).cmp(&(b.role.as_str(), b.incarnation)));
    (parts, errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_round_trip_through_a_folder() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = ProcessPart::new("plant", 0);
        p.counters.insert("ticks".into(), 1000);
        p.channels.insert("state".into(), ChannelCounts { sent: 1000, received: 0, gaps: 0 });
        let mut h = LatencyHistogram::new();
        h.record(12_345);
        p.put_histogram("loop", &h);
        p.write(dir.path()).unwrap();
        let mut q = ProcessPart::new("detector", 1);
        q.status = "failed".into();
        q.write(dir.path()).unwrap();
        std::fs::write(dir.path().join("junk.part"), b"\xff\xff").unwrap();
        let (parts, errors) = read_parts(dir.path());
        assert_eq!(parts.len(), 2);
        assert_eq!(errors.len(), 1);
        assert_eq!(parts[0].role, "detector");
        assert_eq!(parts[1].counter("ticks"), 1000);
        assert_eq!(parts[1].histogram("loop").unwrap().len(), 1);
    }
}
