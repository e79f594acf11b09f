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
    ActuationDelay, ClockOffset, ClockOffsets, GapRecord, HandlingUsage, HopStages, LatencyBreakdown,
    LatencySummary, MessageCounts, PerChannel, PerHop, PollFigures, ProcessSummary, Processes, Report,
    TickUsage,
};
use etcosim_runtime::config::Role;
use etcosim_runtime::latency::{LatencyHistogram, SmallCounts};
use etcosim_runtime::live::{Counter, LiveCounters, LiveSnapshot};
use etcosim_runtime::part::{
    ChannelCounts, ControllerFigures, DetectorFigures, Histogram, PlantFigures, ProcessPart, RoleFigures,
    StoredHistogram, UsageFigures, read_parts, sort_parts,
};
use etcosim_runtime::records::parse_vector;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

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
            let (Some(role), Ok(inc)) = (Role::parse(role), inc.parse::<u32>()) else { continue };
            if all.iter().any(|p| p.role() == role && p.incarnation == inc) {
                continue;
            }
            if let Some(snap) = LiveCounters::read(&entry.path()) {
                recovered.push(part_from_live(role, inc, &snap));
            }
        }
        all.extend(recovered);
        sort_parts(&mut all);
        Parts { all, unreadable }
    }

    /// The parts of one role, in incarnation order.
    pub fn of(&self, role: Role) -> impl Iterator<Item = &ProcessPart> + '_ {
        self.all.iter().filter(move |p| p.role() == role)
    }

    /// The plant's figures, one per incarnation.
    pub fn plants(&self) -> impl Iterator<Item = &PlantFigures> + '_ {
        self.all.iter().filter_map(|p| p.figures.plant())
    }

    /// The detector's figures, one per incarnation.
    pub fn detectors(&self) -> impl Iterator<Item = &DetectorFigures> + '_ {
        self.all.iter().filter_map(|p| p.figures.detector())
    }

    /// The controller's figures, one per incarnation.
    pub fn controllers(&self) -> impl Iterator<Item = &ControllerFigures> + '_ {
        self.all.iter().filter_map(|p| p.figures.controller())
    }

    /// A histogram merged over the incarnations of the role that measures it.
    pub fn histogram(&self, which: Histogram) -> LatencyHistogram {
        let mut h = LatencyHistogram::new();
        for x in self.of(which.role()).filter_map(|p| p.histogram(which)) {
            h.add(&x);
        }
        h
    }

    /// The latest plant part (the one that finished the run).
    pub fn plant(&self) -> Option<&ProcessPart> {
        self.of(Role::Plant).last()
    }
}

/// The stages of the hop that ends at `role`, over its incarnations; the
/// means are the exact sums over the count, so they add up to the total's.
fn hop_stages(parts: &Parts, role: Role) -> Option<HopStages> {
    let sender = match role {
        Role::Detector => Role::Plant,
        Role::Controller => Role::Detector,
        Role::Plant => Role::Controller,
    };
    let mut send = LatencyHistogram::new();
    for h in parts.of(sender).filter_map(|p| p.sends.as_ref()).filter_map(StoredHistogram::read) {
        send.add(&h);
    }
    let mut hists: [LatencyHistogram; 5] = std::array::from_fn(|_| LatencyHistogram::new());
    let mut sums = [0u64; 5];
    let mut skipped = 0;
    let mut any = false;
    for b in parts.of(role).filter_map(|p| p.breakdown.as_ref()) {
        any = true;
        let stored = [&b.compute, &b.publish, &b.queue, &b.wake, &b.total];
        for (h, s) in hists.iter_mut().zip(stored) {
            if let Some(x) = s.read() {
                h.add(&x);
            }
        }
        for (sum, x) in sums.iter_mut().zip(b.sums_ns) {
            *sum += x;
        }
        skipped += b.skipped;
    }
    if !any {
        return None;
    }
    let [compute, publish, queue, wake, total] = std::array::from_fn(|i| {
        let mut s = hists[i].summary();
        if s.count > 0 {
            s.mean = sums[i] as f64 / s.count as f64;
        }
        s
    });
    Some(HopStages { compute, publish, queue, wake, send: send.summary(), total, skipped })
}

/// getrusage around the handlings of `role`, over its incarnations.
/// The clock offset each hop's receiver measured (its last incarnation that
/// did); `None` when no process measured one (one host's transports).
fn clock_offsets(parts: &Parts) -> Option<ClockOffsets> {
    let of = |role: Role| {
        parts.of(role).filter_map(|p| p.clock.as_ref()).last().map(|c| ClockOffset {
            from: c.peer.clone(),
            to: role.name().to_string(),
            offset_ns: c.offset_ns,
            uncertainty_ns: c.uncertainty_ns,
            best_round_trip_ns: c.best_round_trip_ns,
            round_trips: c.round_trips,
            same_boot: c.same_boot,
            corrected: c.corrected,
        })
    };
    let offsets = ClockOffsets {
        plant_to_detector: of(Role::Detector),
        detector_to_controller: of(Role::Controller),
        controller_to_plant: of(Role::Plant),
    };
    let any = offsets.iter().next().is_some();
    any.then_some(offsets)
}

fn tick_usage(ps: &[&ProcessPart]) -> Option<TickUsage> {
    let of = |f: &UsageFigures, into: &mut HandlingUsage| {
        into.handled += f.handled;
        into.minor_faults += f.minor_faults;
        into.voluntary_switches += f.voluntary_switches;
        into.involuntary_switches += f.involuntary_switches;
    };
    let mut out: Option<TickUsage> = None;
    for u in ps.iter().filter_map(|p| p.tick_usage.as_ref()) {
        let t = out.get_or_insert_with(TickUsage::default);
        of(&u.event, &mut t.event);
        of(&u.quiet, &mut t.quiet);
    }
    out
}

/// Messages `sent` by one end of a channel and `received` by the other.
fn message_counts(sent: u64, received: u64) -> MessageCounts {
    MessageCounts { sent, received, lost: sent.saturating_sub(received) }
}

/// A part rebuilt from the live file of an incarnation that died before it
/// could write its own: its counts are exact; its histograms, CPU time and
/// memory are known as of its last once-a-second store, and
/// `histograms_cover_received` says how many received messages those
/// histograms hold (the rest arrived in its last second).
fn part_from_live(role: Role, incarnation: u32, snap: &LiveSnapshot) -> ProcessPart {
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
    p.histograms_cover_received = Some(snap.histograms_cover());
    if snap.get(Counter::HistogramsTooBig) > 0 {
        p.notes.push((
            0,
            "warning: its histograms outgrew the live file; the last store that fit is used".into(),
        ));
    }
    let stored = |which: Histogram| {
        snap.histograms()
            .iter()
            .find(|(name, _)| Histogram::parse(name) == Some(which))
            .map(|(_, h)| StoredHistogram::of(h))
            .unwrap_or_default()
    };
    let sent = |c: Counter| ChannelCounts { sent: snap.get(c), ..ChannelCounts::default() };
    let received = |c: Counter| ChannelCounts {
        received: snap.get(c),
        gaps: snap.get(Counter::SequenceGaps),
        ..ChannelCounts::default()
    };
    p.figures = match role {
        Role::Plant => RoleFigures::Plant(PlantFigures {
            ticks: snap.get(Counter::Ticks),
            overruns: snap.get(Counter::Overruns),
            stale_ticks: snap.get(Counter::StaleTicks),
            state: sent(Counter::StateSent),
            control: received(Counter::ControlReceived),
            // Its one sequence-gap counter is the control channel's, not the verdicts'.
            verdict: ChannelCounts {
                received: snap.get(Counter::VerdictReceived),
                ..ChannelCounts::default()
            },
            loop_latency: stored(Histogram::Loop),
            controller_to_plant: stored(Histogram::ControllerToPlant),
            timer_lateness: stored(Histogram::TimerLateness),
            ..PlantFigures::default()
        }),
        Role::Detector => RoleFigures::Detector(DetectorFigures {
            state: received(Counter::StateReceived),
            event: sent(Counter::EventSent),
            verdict: sent(Counter::VerdictSent),
            plant_to_detector: stored(Histogram::PlantToDetector),
            ..DetectorFigures::default()
        }),
        Role::Controller => RoleFigures::Controller(ControllerFigures {
            event: received(Counter::EventReceived),
            control: sent(Counter::ControlSent),
            detector_to_controller: stored(Histogram::DetectorToController),
            ..ControllerFigures::default()
        }),
    };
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

/// Writes `latency_<hop>.hgrm` (µs) for each hop and `timer_lateness.hgrm`;
/// returns the histograms, merged over incarnations.
pub fn write_hgrms(dir: &Path, parts: &Parts) -> Result<BTreeMap<Histogram, LatencyHistogram>> {
    let mut hists = BTreeMap::new();
    for which in Histogram::ALL {
        let h = parts.histogram(which);
        let mut text = Vec::new();
        h.write_hgrm(&mut text, 1000.0)?;
        let file = match which {
            Histogram::TimerLateness => format!("{}.hgrm", which.name()),
            hop => format!("latency_{}.hgrm", hop.name()),
        };
        output::write_atomic(&dir.join(file), &text)?;
        hists.insert(which, h);
    }
    Ok(hists)
}

/// Fills the process-run fields of `report`.
pub fn fill_report(
    report: &mut Report,
    parts: &Parts,
    rows: &[EventRow],
    hists: &BTreeMap<Histogram, LatencyHistogram>,
    gaps: &[Gap],
    wall_s: f64,
) {
    let summary = |which: Histogram| hists.get(&which).map(LatencyHistogram::summary).unwrap_or_default();
    // A restarted plant resumes the tick count, so the run's ticks are the largest any incarnation reached.
    report.ticks = parts.plants().map(|f| f.ticks).max().unwrap_or(0);
    report.overruns = parts.plants().map(|f| f.overruns).sum();
    let times: Vec<f64> = rows.iter().map(|r| r.t).collect();
    report.events = interval_stats(&times, f64::MAX).into();
    report.latency_ns = Some(PerHop {
        plant_to_detector: summary(Histogram::PlantToDetector),
        detector_to_controller: summary(Histogram::DetectorToController),
        controller_to_plant: summary(Histogram::ControllerToPlant),
        loop_: summary(Histogram::Loop),
    });
    report.latency_breakdown_ns = Some(LatencyBreakdown {
        plant_to_detector: hop_stages(parts, Role::Detector),
        detector_to_controller: hop_stages(parts, Role::Controller),
        controller_to_plant: hop_stages(parts, Role::Plant),
    });
    let mut delays = SmallCounts::new();
    for f in parts.plants() {
        delays.add(&SmallCounts::from_buckets(&f.actuation_delay_ticks));
    }
    report.actuation_delay_ticks = Some(ActuationDelay {
        count: delays.len() as f64,
        p50: delays.quantile(0.5) as f64,
        p99: delays.quantile(0.99) as f64,
        max: delays.max() as f64,
    });
    report.messages = Some(PerChannel {
        state: message_counts(
            parts.plants().map(|f| f.state.sent).sum(),
            parts.detectors().map(|f| f.state.received).sum(),
        ),
        event: message_counts(
            parts.detectors().map(|f| f.event.sent).sum(),
            parts.controllers().map(|f| f.event.received).sum(),
        ),
        control: message_counts(
            parts.controllers().map(|f| f.control.sent).sum(),
            parts.plants().map(|f| f.control.received).sum(),
        ),
    });
    if let Some(end) = parts.plant().and_then(|p| p.figures.plant()).and_then(|f| f.end.as_ref()) {
        report.x_end = end.x.clone();
    }
    // Gaps in sequence numbers within one sender's stream: losses that no
    // process death explains (what a dead process missed is not a gap here).
    report.sequence_gaps = Some(PerChannel {
        state: parts.detectors().map(|f| f.state.gaps).sum(),
        event: parts.controllers().map(|f| f.event.gaps).sum(),
        control: parts.plants().map(|f| f.control.gaps).sum(),
    });
    report.timer_lateness_ns = Some(summary(Histogram::TimerLateness));
    report.stale_ticks = Some(parts.plants().map(|f| f.stale_ticks).sum());
    // Received by a replacement detector while it started, but not evaluated.
    report.states_skipped_on_restart = Some(parts.detectors().map(|f| f.states_skipped_on_restart).sum());
    report.wall_s = Some(wall_s);
    let offsets = clock_offsets(parts);
    let estimated = offsets.iter().flat_map(|o| o.iter()).any(|c| c.corrected);
    report.clock = Some(if estimated { "estimated" } else { "shared" }.into());
    report.clock_offsets = offsets;
    let mut procs = Processes::default();
    for role in Role::ALL {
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
            tick_usage: tick_usage(&ps),
            poll: ps.iter().filter_map(|p| p.poll.as_ref()).fold(None, |acc: Option<PollFigures>, p| {
                let mut a = acc.unwrap_or_default();
                a.add(p);
                a.polled_percent = if wall_s > 0.0 { 100.0 * a.polled_s / wall_s } else { 0.0 };
                Some(a)
            }),
            warnings: ps
                .iter()
                .flat_map(|p| p.notes.iter().map(|(_, n)| n))
                .filter(|n| n.starts_with("warning:"))
                .cloned()
                .collect(),
        };
        *match role {
            Role::Plant => &mut procs.plant,
            Role::Detector => &mut procs.detector,
            Role::Controller => &mut procs.controller,
        } = Some(summary);
    }
    report.processes = Some(procs);
    if !gaps.is_empty() {
        let start = parts.of(Role::Plant).map(|p| p.started_ns).filter(|t| *t > 0).min().unwrap_or(0);
        let list = gaps
            .iter()
            .map(|g| {
                // The gap closes when the replacement's loop started (it had
                // reconnected and, for the detector and controller, greeted).
                let back = parts
                    .of(g.role)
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
        let p = part_from_live(Role::Plant, 3, &snap);
        assert_eq!(p.status, "killed");
        assert_eq!(p.figures.plant().map(|f| f.ticks), Some(4_000));
        assert!((p.usage.cpu_s() - 0.2).abs() < 1e-12, "{:?}", p.usage);
        assert_eq!((p.usage.rss_kib, p.usage.max_rss_kib), (11_500, 11_500));
        assert_eq!(p.stopped_ns - p.started_ns, 4_000_000_000, "alive from start to its last sample");
        assert_eq!(
            p.histogram(Histogram::Loop).map(|h| h.len()),
            Some(2),
            "its histograms as of the last store"
        );
        assert_eq!(p.histogram(Histogram::ControllerToPlant).map(|h| h.summary()), Some(h.summary()));
        assert_eq!(p.histograms_cover_received, Some(2));
    }
}
