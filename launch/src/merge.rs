//! Merges the three processes' parts and records into the run folder:
//! `report.json`, `events.csv` (detector events joined with the plant's
//! control records) and one `.hgrm` per latency histogram.
//!
//! Message accounting is done from both ends of each channel: `sent` is what
//! the sender published (over all its incarnations), `received` what the
//! receiver took, and `lost` the difference. Nothing is estimated.

use crate::output;
use crate::supervisor::Gap;
use anyhow::{Context, Result};
use etcosim_core::metrics::interval_stats;
use etcosim_core::report::{
    ActuationDelay, GapRecord, LatencySummary, MessageCounts, PerChannel, PerHop, ProcessSummary, Processes,
    Report,
};
use etcosim_runtime::latency::{LatencyHistogram, SmallCounts};
use etcosim_runtime::live::{Counter, LiveCounters, LiveSnapshot};
use etcosim_runtime::part::{ChannelCounts, ProcessPart, read_parts};
use etcosim_runtime::records::parse_vector;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Hops whose latency is reported (as named in [`etcosim_core::report::HOPS`]),
/// with the role that measures each.
pub const HOPS: [(&str, &str); 4] = [
    ("plant_to_detector", "detector"),
    ("detector_to_controller", "controller"),
    ("controller_to_plant", "plant"),
    ("loop", "plant"),
];

/// The parts of a run, by role.
#[derive(Debug, Default)]
pub struct Parts {
    /// All parts read.
    pub all: Vec<ProcessPart>,
    /// Parts that could not be read.
    pub unreadable: Vec<String>,
}

impl Parts {
    /// Reads every part in `dir`, and for incarnations that were killed
    /// before writing one, the counters they left in their live file.
    pub fn read(dir: &Path) -> Self {
        let (mut all, unreadable) = read_parts(dir);
        let mut recovered = Vec::new();
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(stem) = name.strip_suffix(".live") else { continue };
            let Some((role, inc)) = stem.rsplit_once('-') else { continue };
            let Ok(inc) = inc.parse::<u32>() else { continue };
            if all.iter().any(|p| p.role == role && p.incarnation == inc) {
                continue;
            }
            if let Some(snap) = LiveCounters::read(&entry.path()) {
                recovered.push(part_from_live(role, inc, &snap));
            }
        }
        all.extend(recovered);
        all.sort_by(|a, b| (a.role.as_str(), a.incarnation).cmp(&(b.role.as_str(), b.incarnation)));
        Parts { all, unreadable }
    }

    /// The parts of one role, in incarnation order.
    pub fn of<'a>(&'a self, role: &'a str) -> impl Iterator<Item = &'a ProcessPart> + 'a {
        self.all.iter().filter(move |p| p.role == role)
    }

    /// Sum of a counter over a role's incarnations.
    pub fn counter(&self, role: &str, name: &str) -> u64 {
        self.of(role).map(|p| p.counter(name)).sum()
    }

    /// A role's histogram merged over its incarnations.
    pub fn histogram(&self, role: &str, name: &str) -> LatencyHistogram {
        let mut h = LatencyHistogram::new();
        for p in self.of(role) {
            if let Some(x) = p.histogram(name) {
                h.add(&x);
            }
        }
        h
    }

    /// Messages sent on `channel` by `sender` and received by `receiver`.
    pub fn channel(&self, channel: &str, sender: &str, receiver: &str) -> MessageCounts {
        let sent: u64 = self.of(sender).map(|p| p.channel(channel).sent).sum();
        let received: u64 = self.of(receiver).map(|p| p.channel(channel).received).sum();
        MessageCounts { sent, received, lost: sent.saturating_sub(received) }
    }

    /// The latest plant part (the one that finished the run).
    pub fn plant(&self) -> Option<&ProcessPart> {
        self.of("plant").last()
    }
}

/// A part rebuilt from the live file of an incarnation that died before it
/// could write its own: its counts are exact; its histograms, CPU time and
/// memory are known as of its last once-a-second store, and the counter
/// `histograms_cover_received` says how many received messages those
/// histograms hold (the rest arrived in its last second).
fn part_from_live(role: &str, incarnation: u32, snap: &LiveSnapshot) -> ProcessPart {
    let mut p = ProcessPart::new(role, incarnation);
    p.pid = 0;
    p.status = "killed".into();
    p.error = Some("stopped without writing its part; counts recovered from its live file".into());
    p.started_ns = snap.get(Counter::StartedNs);
    // Usage as of its last once-a-second sample: at most a second short.
    p.stopped_ns = snap.get(Counter::UpdatedNs).max(p.started_ns);
    p.usage.user_s = snap.get(Counter::CpuUserUs) as f64 * 1e-6;
    p.usage.system_s = snap.get(Counter::CpuSystemUs) as f64 * 1e-6;
    p.usage.rss_kib = snap.get(Counter::RssKib);
    p.usage.max_rss_kib = snap.get(Counter::RssKib);
    for (name, h) in snap.histograms() {
        p.put_histogram(name, h);
    }
    p.counters.insert("histograms_cover_received".into(), snap.histograms_cover());
    if snap.get(Counter::HistogramsTooBig) > 0 {
        p.notes.push((
            0,
            "warning: its histograms outgrew the live file; the last store that fit is used".into(),
        ));
    }
    let ch = |sent: u64, received: u64, gaps: u64| ChannelCounts { sent, received, gaps };
    let gaps = snap.get(Counter::SequenceGaps);
    match role {
        "plant" => {
            p.channels.insert("state".into(), ch(snap.get(Counter::StateSent), 0, 0));
            p.channels.insert("control".into(), ch(0, snap.get(Counter::ControlReceived), gaps));
            p.channels.insert("verdict".into(), ch(0, snap.get(Counter::VerdictReceived), 0));
            p.counters.insert("ticks".into(), snap.get(Counter::Ticks));
            p.counters.insert("stale_ticks".into(), snap.get(Counter::StaleTicks));
            p.counters.insert("overruns".into(), snap.get(Counter::Overruns));
        }
        "detector" => {
            p.channels.insert("state".into(), ch(0, snap.get(Counter::StateReceived), gaps));
            p.channels.insert("event".into(), ch(snap.get(Counter::EventSent), 0, 0));
            p.channels.insert("verdict".into(), ch(snap.get(Counter::VerdictSent), 0, 0));
        }
        _ => {
            p.channels.insert("event".into(), ch(0, snap.get(Counter::EventReceived), gaps));
            p.channels.insert("control".into(), ch(snap.get(Counter::ControlSent), 0, 0));
        }
    }
    p
}

/// One joined row of `events.csv`.
#[derive(Clone, Debug)]
pub struct EventRow {
    /// Detector incarnation.
    pub incarnation: u32,
    /// Event index.
    pub index: u64,
    /// Tick.
    pub tick: u64,
    /// Time in s.
    pub t: f64,
    /// `x(t_i)`.
    pub x: Vec<f64>,
    /// Stamps known to the detector: state sent, state received, event sent.
    pub detector_stamps: [u64; 3],
    /// The plant's record of the update, if it arrived.
    pub control: Option<ControlRow>,
}

/// The plant's record of one control update.
#[derive(Clone, Debug)]
pub struct ControlRow {
    /// Tick in which it acted.
    pub applied_tick: u64,
    /// Where in that tick (0..1).
    pub fraction: f64,
    /// All six hop stamps.
    pub stamps: [u64; 6],
    /// `u`.
    pub u: Vec<f64>,
}

/// Reads and joins the detector's event records and the plant's control records.
pub fn read_events(dir: &Path) -> Result<Vec<EventRow>> {
    let mut controls: HashMap<(u32, u64), ControlRow> = HashMap::new();
    if let Ok(text) = std::fs::read_to_string(dir.join("plant-controls.csv")) {
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() < 12 {
                continue;
            }
            let n = |i: usize| f[i].parse::<u64>().unwrap_or(0);
            let key = (f[0].parse().unwrap_or(0), n(1));
            controls.entry(key).or_insert(ControlRow {
                applied_tick: n(3),
                fraction: f[4].parse().unwrap_or(f64::NAN),
                stamps: [n(5), n(6), n(7), n(8), n(9), n(10)],
                u: parse_vector(f[11]).unwrap_or_default(),
            });
        }
    }
    let mut rows = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("detector-events-")))
        .collect();
    files.sort();
    for path in files {
        let incarnation: u32 = path
            .file_stem()
            .and_then(|s| s.to_string_lossy().rsplit('-').next().and_then(|v| v.parse().ok()))
            .unwrap_or(0);
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            if f.len() < 8 {
                continue;
            }
            let n = |i: usize| f[i].parse::<u64>().unwrap_or(0);
            let index = n(0);
            rows.push(EventRow {
                incarnation,
                index,
                tick: n(1),
                t: f[2].parse().unwrap_or(f64::NAN),
                x: parse_vector(f[7]).unwrap_or_default(),
                detector_stamps: [n(4), n(5), n(6)],
                control: controls.remove(&(incarnation, index)),
            });
        }
    }
    rows.sort_by(|a, b| a.t.total_cmp(&b.t).then(a.incarnation.cmp(&b.incarnation)));
    Ok(rows)
}

/// Writes `events.csv`: the same leading columns as `etcosim sim`, then the
/// per-hop latencies (ns) and where the update acted.
pub fn write_events_csv(dir: &Path, rows: &[EventRow], n: usize, m: usize) -> Result<()> {
    use std::io::Write;
    let mut out = Vec::new();
    etcosim_core::report::write_events_header(
        &mut out,
        n,
        m,
        &[
            "plant_to_detector_ns",
            "detector_to_controller_ns",
            "controller_to_plant_ns",
            "loop_ns",
            "applied_tick",
            "fraction",
            "detector_incarnation",
        ],
    )?;
    out.push(b'\n');
    let diff = |a: u64, b: u64| if a != 0 && b >= a { (b - a).to_string() } else { String::new() };
    for r in rows {
        write!(out, "{},{},{:?}", r.index, r.tick, r.t)?;
        for i in 0..n {
            match r.x.get(i) {
                Some(v) => write!(out, ",{v:?}")?,
                None => write!(out, ",")?,
            }
        }
        match &r.control {
            Some(c) => {
                for i in 0..m {
                    match c.u.get(i) {
                        Some(v) => write!(out, ",{v:?}")?,
                        None => write!(out, ",")?,
                    }
                }
                let s = c.stamps;
                writeln!(
                    out,
                    ",{},{},{},{},{},{:?},{}",
                    diff(s[0], s[1]),
                    diff(s[2], s[3]),
                    diff(s[4], s[5]),
                    diff(s[0], s[5]),
                    c.applied_tick,
                    c.fraction,
                    r.incarnation
                )?;
            }
            None => {
                for _ in 0..m {
                    write!(out, ",")?;
                }
                let s = r.detector_stamps;
                writeln!(out, ",{},,,,,,{}", diff(s[0], s[1]), r.incarnation)?;
            }
        }
    }
    output::write_atomic(&dir.join("events.csv"), &out)
}

/// Writes `latency_<hop>.hgrm` (µs) for each hop and `timer_lateness.hgrm`.
pub fn write_hgrms(dir: &Path, parts: &Parts) -> Result<BTreeMap<String, LatencyHistogram>> {
    let mut hists = BTreeMap::new();
    for (hop, role) in HOPS {
        hists.insert(hop.to_string(), parts.histogram(role, hop));
    }
    let lateness = parts.histogram("plant", "timer_lateness");
    for (name, h) in hists.iter().chain(std::iter::once((&"timer_lateness".to_string(), &lateness))) {
        let mut text = Vec::new();
        h.write_hgrm(&mut text, 1000.0)?;
        let file = if name == "timer_lateness" {
            "timer_lateness.hgrm".to_string()
        } else {
            format!("latency_{name}.hgrm")
        };
        output::write_atomic(&dir.join(file), &text)?;
    }
    hists.insert("timer_lateness".into(), lateness);
    Ok(hists)
}

/// Fills the process-run fields of `report`.
pub fn fill_report(
    report: &mut Report,
    parts: &Parts,
    rows: &[EventRow],
    hists: &BTreeMap<String, LatencyHistogram>,
    gaps: &[Gap],
    wall_s: f64,
) {
    let plant = parts.plant();
    // A restarted plant resumes the tick count, so the run's ticks are the largest any incarnation reached.
    report.ticks = parts.of("plant").map(|p| p.counter("ticks")).max().unwrap_or(0);
    report.overruns = parts.counter("plant", "overruns");
    let times: Vec<f64> = rows.iter().map(|r| r.t).collect();
    report.events = interval_stats(&times, f64::MAX).into();
    report.latency_ns =
        Some(PerHop::from_fn(|hop| hists.get(hop).map(LatencyHistogram::summary).unwrap_or_default()));
    let mut delays = SmallCounts::new();
    for p in parts.of("plant") {
        if let Some(b) = p.vectors.get("actuation_delay_ticks") {
            let b: Vec<u64> = b.iter().map(|v| *v as u64).collect();
            delays.add(&SmallCounts::from_buckets(&b));
        }
    }
    report.actuation_delay_ticks = Some(ActuationDelay {
        count: delays.len() as f64,
        p50: delays.quantile(0.5) as f64,
        p99: delays.quantile(0.99) as f64,
        max: delays.max() as f64,
    });
    report.messages = Some(PerChannel {
        state: parts.channel("state", "plant", "detector"),
        event: parts.channel("event", "detector", "controller"),
        control: parts.channel("control", "controller", "plant"),
    });
    if let Some(x) = plant.and_then(|p| p.vectors.get("x_end")) {
        report.x_end = x.clone();
    }
    // Gaps in sequence numbers within one sender's stream: losses that no
    // process death explains (what a dead process missed is not a gap here).
    let seq_gaps =
        |role: &str, channel: &str| -> u64 { parts.of(role).map(|p| p.channel(channel).gaps).sum() };
    report.sequence_gaps = Some(PerChannel {
        state: seq_gaps("detector", "state"),
        event: seq_gaps("controller", "event"),
        control: seq_gaps("plant", "control"),
    });
    report.timer_lateness_ns =
        Some(hists.get("timer_lateness").map(LatencyHistogram::summary).unwrap_or_default());
    report.stale_ticks = Some(parts.counter("plant", "stale_ticks"));
    // Received by a replacement detector while it started, but not evaluated.
    report.states_skipped_on_restart = Some(parts.counter("detector", "states_skipped_on_restart"));
    report.wall_s = Some(wall_s);
    let mut procs = Processes::default();
    for role in ["plant", "detector", "controller"] {
        let ps: Vec<&ProcessPart> = parts.of(role).collect();
        if ps.is_empty() {
            continue;
        }
        let cpu: f64 = ps.iter().map(|p| p.usage.cpu_s()).sum();
        let alive_s: f64 = ps.iter().map(|p| p.stopped_ns.saturating_sub(p.started_ns) as f64 * 1e-9).sum();
        let summary = ProcessSummary {
            pids: ps.iter().map(|p| p.pid).collect(),
            incarnations: ps.len(),
            status: ps.last().map(|p| p.status.clone()),
            error: ps.iter().find_map(|p| p.error.clone()),
            cpu_s: cpu,
            cpu_percent: if wall_s > 0.0 { 100.0 * cpu / wall_s } else { 0.0 },
            loop_s: alive_s,
            max_rss_kib: ps.iter().map(|p| p.usage.max_rss_kib).max().unwrap_or(0),
            rss_kib: ps.last().map(|p| p.usage.rss_kib),
            rss_samples_kib: ps.iter().flat_map(|p| p.rss_samples.iter().copied()).collect(),
            warnings: ps
                .iter()
                .flat_map(|p| p.notes.iter().map(|(_, n)| n))
                .filter(|n| n.starts_with("warning:"))
                .cloned()
                .collect(),
        };
        if let Some(slot) = procs.slot(role) {
            *slot = Some(summary);
        }
    }
    report.processes = Some(procs);
    if !gaps.is_empty() {
        let start = parts.of("plant").map(|p| p.started_ns).filter(|t| *t > 0).min().unwrap_or(0);
        let list = gaps
            .iter()
            .map(|g| {
                // The gap closes when the replacement's loop started (it had
                // reconnected and, for the detector and controller, greeted).
                let back = parts
                    .of(g.role.name())
                    .find(|p| p.incarnation == g.incarnation + 1)
                    .map(|p| p.started_ns)
                    .filter(|t| *t > g.noticed_ns);
                GapRecord {
                    process: g.role.name().to_string(),
                    incarnation: g.incarnation,
                    cause: g.cause.clone(),
                    at_s: g.noticed_ns.saturating_sub(start) as f64 * 1e-9,
                    restarted: g.restarted_ns.is_some(),
                    recovered: back.is_some(),
                    duration_s: back.map(|b| (b - g.noticed_ns) as f64 * 1e-9),
                }
            })
            .collect();
        report.gaps = Some(list);
    }
    if !parts.unreadable.is_empty() {
        report.unreadable_parts = Some(parts.unreadable.clone());
    }
}

/// A latency summary in µs for printing.
pub fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// One summary row.
pub fn summary_row(name: &str, s: &LatencySummary) -> String {
    format!(
        "  {name:<24} {:>8} {:>9} {:>9} {:>9} {:>10}",
        s.count,
        us(s.p50),
        us(s.p99),
        us(s.p999),
        us(s.max)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_incarnation_keeps_its_cpu_time_and_memory() {
        let dir = tempfile::tempdir().unwrap();
        let live = LiveCounters::create(dir.path(), "plant", 3).unwrap();
        live.set(Counter::StartedNs, 1_000_000_000);
        live.set(Counter::Ticks, 4_000);
        live.set(Counter::CpuUserUs, 150_000);
        live.set(Counter::CpuSystemUs, 50_000);
        live.set(Counter::RssKib, 11_500);
        live.set(Counter::UpdatedNs, 5_000_000_000);
        let mut h = LatencyHistogram::new();
        h.record(20_000);
        h.record(30_000);
        live.store_histograms(2, &[("loop", &h), ("controller_to_plant", &h)]);
        drop(live);
        let snap = LiveCounters::read(&dir.path().join("plant-3.live")).unwrap();
        let p = part_from_live("plant", 3, &snap);
        assert_eq!(p.status, "killed");
        assert_eq!(p.counter("ticks"), 4_000);
        assert!((p.usage.cpu_s() - 0.2).abs() < 1e-12, "{:?}", p.usage);
        assert_eq!((p.usage.rss_kib, p.usage.max_rss_kib), (11_500, 11_500));
        assert_eq!(p.stopped_ns - p.started_ns, 4_000_000_000, "alive from start to its last sample");
        assert_eq!(p.histogram("loop").map(|h| h.len()), Some(2), "its histograms as of the last store");
        assert_eq!(p.histogram("controller_to_plant").map(|h| h.summary()), Some(h.summary()));
        assert_eq!(p.counter("histograms_cover_received"), 2);
    }
}
