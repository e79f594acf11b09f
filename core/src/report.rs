//! The run report (`report.json`) and the CSV files of a run folder.
//!
//! `etcosim sim` and `etcosim run` write the same folder layout; `sim` leaves
//! out what only real processes have (latency, message accounting, overruns).
//! Key names are a contract that users script against: add, never rename.

use crate::closed_loop::{EventRecord, TrajectoryPoint};
use crate::metrics::{IntervalStats, L2Check};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{self, Write};

/// Inter-event statistics as written in the report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EventsSummary {
    /// Number of events (samples sent to the controller), including `t_0`.
    pub count: u64,
    /// Smallest inter-event interval in s.
    pub min_interval_s: Option<f64>,
    /// Mean inter-event interval in s.
    pub mean_interval_s: Option<f64>,
    /// Largest inter-event interval in s.
    pub max_interval_s: Option<f64>,
}

impl From<IntervalStats> for EventsSummary {
    fn from(s: IntervalStats) -> Self {
        EventsSummary {
            count: s.count as u64,
            min_interval_s: s.min_interval,
            mean_interval_s: s.mean_interval,
            max_interval_s: s.max_interval,
        }
    }
}

/// The ideal (in-process `sim`) reference of a process run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Ideal {
    /// Events of `sim` on the same scenario and duration.
    pub events: EventsSummary,
}

/// The L2-gain check of eq. (eq_ex_gamma) at the end of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct L2Summary {
    /// `∫|z|²`.
    pub z_energy: f64,
    /// `∫|w|²`.
    pub w_energy: f64,
    /// `Γ²` of the example's design.
    pub gamma_sq: f64,
    /// `μ(x0)`.
    pub mu: f64,
    /// `∫|z|² / ∫|w|²`.
    pub ratio: Option<f64>,
    /// `Γ² + μ(x0)/∫|w|²`.
    pub bound: Option<f64>,
    /// Whether `∫|z|² ≤ Γ²∫|w|² + μ(x0)` holds.
    pub holds: bool,
    /// Whether the paper guarantees it for this rule (its own rules only).
    pub guaranteed: bool,
}

impl L2Summary {
    /// From a check; `guaranteed` says whether the rule carries the paper's guarantee.
    pub fn new(c: &L2Check, guaranteed: bool) -> Self {
        L2Summary {
            z_energy: c.z_energy,
            w_energy: c.w_energy,
            gamma_sq: c.gamma_sq,
            mu: c.mu,
            ratio: c.ratio(),
            bound: c.bound(),
            holds: c.holds,
            guaranteed,
        }
    }
}

/// Percentiles of one latency histogram, in ns.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// Samples.
    pub count: u64,
    /// Smallest.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest.
    pub max: u64,
    /// Mean.
    pub mean: f64,
}

/// Message accounting of one channel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MessageCounts {
    /// Published by the sender.
    pub sent: u64,
    /// Taken by the receiver.
    pub received: u64,
    /// Missing at the receiver (gaps in the sequence numbers, or never arrived).
    pub lost: u64,
}

/// Where a run stopped because the state was no longer finite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Divergence {
    /// The tick whose state was NaN or infinite.
    pub tick: u64,
    /// Its time in s.
    pub t: f64,
}

/// `report.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// etcosim version that wrote it.
    pub etcosim_version: String,
    /// `sim`, `lockstep` or `realtime`.
    pub mode: String,
    /// `ok`, or `failed` with `error` set.
    pub status: String,
    /// Why the run failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Scenario name.
    pub scenario: String,
    /// Plant model.
    pub plant: String,
    /// Rule kind.
    pub rule: String,
    /// Disturbance kind.
    pub disturbance: String,
    /// Run id (process runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
    /// Tick rate in Hz.
    pub rate_hz: f64,
    /// Requested duration in s.
    pub duration_s: f64,
    /// Real-time factor (process runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime_factor: Option<f64>,
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks whose work started after their deadline (realtime), 0 otherwise.
    pub overruns: u64,
    /// Event statistics.
    pub events: EventsSummary,
    /// The ideal `sim` reference (process runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ideal: Option<Ideal>,
    /// Initial state.
    pub x0: Vec<f64>,
    /// Final state.
    pub x_end: Vec<f64>,
    /// L2-gain check, for the paper's example plants.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub l2: Option<L2Summary>,
    /// The paper's lower bound on inter-event times (linear plant, relative rule).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau_bound_s: Option<f64>,
    /// Where the state diverged, if it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged: Option<Divergence>,
    /// Latency percentiles per hop (process runs).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub latency_ns: BTreeMap<String, LatencySummary>,
    /// Ticks between a state sample and the application of its control (process runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuation_delay_ticks: Option<BTreeMap<String, f64>>,
    /// Message accounting per channel (process runs).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub messages: BTreeMap<String, MessageCounts>,
    /// Everything else a mode adds (timer lateness, CPU, memory, gaps…).
    #[serde(default, flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// Writes the header of `events.csv`: `index,tick,t,x0,…,x{n-1},u0,…,u{m-1}`
/// followed by `extra` columns.
pub fn write_events_header<W: Write>(w: &mut W, n: usize, m: usize, extra: &[&str]) -> io::Result<()> {
    write!(w, "index,tick,t")?;
    for i in 0..n {
        write!(w, ",x{i}")?;
    }
    for i in 0..m {
        write!(w, ",u{i}")?;
    }
    for e in extra {
        write!(w, ",{e}")?;
    }
    Ok(())
}

/// Writes the leading columns of one `events.csv` row (no newline). Floats are
/// written in their shortest round-trip form, so a row reads back bit for bit.
pub fn write_event_row<W: Write>(w: &mut W, r: &EventRecord, n: usize, m: usize) -> io::Result<()> {
    write!(w, "{},{},{:?}", r.event.index, r.event.tick, r.event.t)?;
    for i in 0..n {
        write!(w, ",{:?}", r.event.x[i])?;
    }
    for i in 0..m {
        write!(w, ",{:?}", r.u[i])?;
    }
    Ok(())
}

/// Writes the header line of `trajectory.csv`:
/// `tick,t,x…,u…,z…,w…,z_energy,w_energy`.
pub fn write_trajectory_header<W: Write>(
    w: &mut W,
    n: usize,
    m: usize,
    p: usize,
    q: usize,
) -> io::Result<()> {
    write!(w, "tick,t")?;
    for (prefix, count) in [("x", n), ("u", m), ("z", p), ("w", q)] {
        for i in 0..count {
            write!(w, ",{prefix}{i}")?;
        }
    }
    write!(w, ",z_energy,w_energy")
}

/// Writes one `trajectory.csv` row (with its newline).
pub fn write_trajectory_row<W: Write>(
    w: &mut W,
    pt: &TrajectoryPoint,
    n: usize,
    m: usize,
    p: usize,
    q: usize,
) -> io::Result<()> {
    write!(w, "{},{:?}", pt.tick, pt.t)?;
    for i in 0..n {
        write!(w, ",{:?}", pt.x[i])?;
    }
    for i in 0..m {
        write!(w, ",{:?}", pt.u[i])?;
    }
    for i in 0..p {
        write!(w, ",{:?}", pt.z[i])?;
    }
    for i in 0..q {
        write!(w, ",{:?}", pt.w[i])?;
    }
    writeln!(w, ",{:?},{:?}", pt.z_energy, pt.w_energy)
}

/// Writes `trajectory.csv`: header and one row per point.
pub fn write_trajectory<W: Write>(
    w: &mut W,
    points: &[TrajectoryPoint],
    n: usize,
    m: usize,
    p: usize,
    q: usize,
) -> io::Result<()> {
    write_trajectory_header(w, n, m, p, q)?;
    writeln!(w)?;
    for pt in points {
        write_trajectory_row(w, pt, n, m, p, q)?;
    }
    Ok(())
}
