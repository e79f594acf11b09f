//! The snapshot model: from what the live files held at one reading (and the
//! readings before it) to the figures `top` shows. Pure: no file, clock or
//! terminal here (the caller reads the files, [`crate::read`]), so every
//! figure is testable from made-up counters.

use etcosim_runtime::live::{Counter, LiveSnapshot};
use hdrhistogram::Histogram;
use serde::Serialize;
use std::collections::{BTreeMap, VecDeque};

/// The three roles, in the order the view lists them.
pub const ROLES: [&str; 3] = ["plant", "detector", "controller"];

/// The hops and the plant's timer, in the order the view lists them.
pub const HOPS: [&str; 5] =
    ["plant_to_detector", "detector_to_controller", "controller_to_plant", "loop", "timer_lateness"];

/// How "the last second" of a histogram is measured: against the reading
/// top took at least this long ago (the processes store once a second).
const LAST_SECOND_NS: u64 = 1_000_000_000;

/// Whether a process that wrote a live file is still there, as the reader
/// found it (the pid in the file, `/proc`, and whether it left a part).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Liveness {
    /// Its pid is alive and is that role.
    Alive,
    /// Gone, having written its part of the report (it stopped by itself).
    Exited,
    /// Gone without a part: killed (or crashed).
    Killed,
    /// The file has no pid (written before pids were kept): judged by the
    /// age of its last update instead.
    Unknown,
}

/// One live file as read: whose it is, what it held, and whether its
/// writer is still there.
#[derive(Clone, Debug)]
pub struct FileReading {
    /// `plant`, `detector` or `controller`.
    pub role: String,
    /// Its incarnation (0 first, +1 per restart).
    pub incarnation: u32,
    /// The counters and the last complete histogram store.
    pub snap: LiveSnapshot,
    /// Whether the writer is alive.
    pub liveness: Liveness,
}

/// The run as read at one moment.
#[derive(Clone, Debug)]
pub struct Reading {
    /// CLOCK_MONOTONIC ns when it was read (the processes' clock).
    pub at_ns: u64,
    /// Every `<role>-<n>.live` of the run folder.
    pub files: Vec<FileReading>,
    /// Whether the run's `report.json` is written (the launcher is done).
    pub report_written: bool,
}

/// What `etcosim sim` of the same scenario produced (zero latency), to set
/// the realised intervals against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Ideal {
    /// Events over the whole duration.
    pub count: usize,
    /// Shortest inter-event interval, s.
    pub min_interval_s: Option<f64>,
    /// Mean inter-event interval, s.
    pub mean_interval_s: Option<f64>,
}

/// Percentiles of one histogram, in ns.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>) -> Option<Self> {
        (!h.is_empty()).then(|| Percentiles {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p99: h.value_at_quantile(0.99),
            max: h.max(),
        })
    }
}

/// One hop's latency: over the last second and over the run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HopLatency {
    /// What was stored in the last second (none before top has watched
    /// for a second, or when nothing was received in it).
    pub last_second: Option<Percentiles>,
    /// The whole run, every incarnation, as of each process's last store.
    pub run: Option<Percentiles>,
}

/// One role's latest incarnation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProcessView {
    /// `plant`, `detector` or `controller`.
    pub role: String,
    /// The latest incarnation.
    pub incarnation: u32,
    /// Its pid (0 if its file has none).
    pub pid: u64,
    /// `running`, `exited`, `killed` or, for a file without a pid,
    /// `running` / `silent` by the age of its last update (3 s).
    pub status: String,
    /// CPU time over the incarnation's life so far, % of one core (none in
    /// its first second, when start-up would dominate it).
    pub cpu_percent: Option<f64>,
    /// Resident memory at its last sample, KiB.
    pub rss_kib: u64,
    /// Seconds since it last updated its counters.
    pub updated_s_ago: f64,
    /// How often it was restarted (incarnations − 1).
    pub restarts: u32,
}

/// The plant's ticks.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Ticks {
    /// Ticks run (the latest tick index: a restarted plant resumes on the grid).
    pub done: u64,
    /// Ticks of the whole run, if the scenario is known.
    pub total: Option<u64>,
    /// Ticks whose work started after the next deadline, every incarnation.
    pub overruns: u64,
    /// Ticks the loop was broken and the plant held `u`, every incarnation.
    pub stale: u64,
}

/// The detector's events.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Events {
    /// Events sent, every incarnation.
    pub count: u64,
    /// The latest inter-event interval, s (simulated time).
    pub last_interval_s: Option<f64>,
    /// The shortest so far, s, across restarts as the report counts them.
    pub min_interval_s: Option<f64>,
    /// The same scenario in `etcosim sim`, if known.
    pub ideal: Option<Ideal>,
}

/// One channel's message counts, every incarnation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Messages {
    /// Counted by the sender.
    pub sent: u64,
    /// Counted by the receiver.
    pub received: u64,
    /// `sent − received`: lost, or (while the run goes on) still in flight.
    pub lost: u64,
}

/// Everything `top` shows at one moment (`--once --json` prints it).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Snapshot {
    /// The run folder.
    pub run_dir: String,
    /// `waiting` (no live file yet), `running` (a process is alive),
    /// `finished` (report.json written) or `ended` (no process left, no report).
    pub state: String,
    /// Seconds since the first process started its loop.
    pub elapsed_s: f64,
    /// Per role, its latest incarnation.
    pub processes: Vec<ProcessView>,
    /// The plant's ticks.
    pub ticks: Ticks,
    /// The detector's events and intervals.
    pub events: Events,
    /// Latency per hop (and the plant's timer lateness), ns.
    pub latency_ns: BTreeMap<String, HopLatency>,
    /// `state`, `event`, `control`.
    pub messages: BTreeMap<String, Messages>,
    /// Restarts of all three.
    pub restarts: u32,
    /// Every incarnation of every role, in order, with its status (how the
    /// view tells that a process was killed and replaced).
    pub incarnations: Vec<Incarnation>,
}

/// One incarnation of a role.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Incarnation {
    /// The role.
    pub role: String,
    /// Its incarnation.
    pub incarnation: u32,
    /// Its pid (0 if unknown).
    pub pid: u64,
    /// As [`ProcessView::status`].
    pub status: String,
}

/// What the run is, as far as top knows it (the scenario file, the report).
#[derive(Clone, Copy, Debug, Default)]
pub struct RunFacts {
    /// Ticks of the whole run.
    pub total_ticks: Option<u64>,
    /// The zero-latency reference.
    pub ideal: Option<Ideal>,
}

/// One histogram at top's recent readings: (reading time, histogram), oldest first.
type Seen = VecDeque<(u64, Histogram<u64>)>;

/// Turns readings into snapshots, keeping what "the last second" needs:
/// each histogram as it was at the readings of the last two seconds.
#[derive(Default)]
pub struct Tracker {
    /// (role, incarnation, hop) → (reading time, histogram), oldest first.
    history: BTreeMap<(String, u32, String), Seen>,
}

impl Tracker {
    /// A tracker that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The snapshot of `reading`, remembering its histograms for the next.
    pub fn update(&mut self, run_dir: &str, reading: &Reading, facts: RunFacts) -> Snapshot {
        let now = reading.at_ns;
        let mut files: Vec<&FileReading> = reading.files.iter().collect();
        files.sort_by(|a, b| (&a.role, a.incarnation).cmp(&(&b.role, b.incarnation)));
        let of = |role: &'static str| files.iter().copied().filter(move |f| f.role == role);
        let sum = |role: &'static str, c: Counter| of(role).map(|f| f.snap.get(c)).sum::<u64>();

        let processes: Vec<ProcessView> = ROLES
            .iter()
            .filter_map(|&role| of(role).next_back().map(|f| process_view(f, of(role).count(), now)))
            .collect();
        let restarts = processes.iter().map(|p| p.restarts).sum();
        let alive = processes.iter().any(|p| p.status == "running");
        let state = if reading.report_written {
            "finished"
        } else if files.is_empty() {
            "waiting"
        } else if alive {
            "running"
        } else {
            "ended"
        };
        let started = files.iter().map(|f| f.snap.get(Counter::StartedNs)).filter(|&s| s > 0).min();
        let elapsed_s = started.map_or(0.0, |s| now.saturating_sub(s) as f64 * 1e-9);

        let ticks = Ticks {
            done: of("plant").map(|f| f.snap.get(Counter::Ticks)).max().unwrap_or(0),
            total: facts.total_ticks,
            overruns: sum("plant", Counter::Overruns),
            stale: sum("plant", Counter::StaleTicks),
        };
        let (last_interval_s, min_interval_s) = intervals(of("detector").map(|f| &f.snap));
        let events = Events {
            count: sum("detector", Counter::EventSent),
            last_interval_s,
            min_interval_s,
            ideal: facts.ideal,
        };
        let channel =
            |sent: u64, received: u64| Messages { sent, received, lost: sent.saturating_sub(received) };
        let messages = BTreeMap::from([
            (
                "state".to_string(),
                channel(sum("plant", Counter::StateSent), sum("detector", Counter::StateReceived)),
            ),
            (
                "event".to_string(),
                channel(sum("detector", Counter::EventSent), sum("controller", Counter::EventReceived)),
            ),
            (
                "control".to_string(),
                channel(sum("controller", Counter::ControlSent), sum("plant", Counter::ControlReceived)),
            ),
        ]);
        let latency_ns = self.latency(&files, now);
        let incarnations = ROLES
            .iter()
            .flat_map(|&role| of(role))
            .map(|f| {
                let p = process_view(f, 1, now);
                Incarnation { role: p.role, incarnation: p.incarnation, pid: p.pid, status: p.status }
            })
            .collect();
        Snapshot {
            run_dir: run_dir.to_string(),
            state: state.to_string(),
            elapsed_s,
            processes,
            ticks,
            events,
            latency_ns,
            messages,
            restarts,
            incarnations,
        }
    }

    /// Run and last-second percentiles per hop, over every incarnation.
    fn latency(&mut self, files: &[&FileReading], now: u64) -> BTreeMap<String, HopLatency> {
        let mut run: BTreeMap<&str, Histogram<u64>> = BTreeMap::new();
        let mut last: BTreeMap<&str, Histogram<u64>> = BTreeMap::new();
        for f in files {
            for (name, h) in f.snap.histograms() {
                let Some(hop) = HOPS.iter().copied().find(|h| h == name) else { continue };
                let h = h.inner();
                let _ = run.entry(hop).or_insert_with(|| empty_like(h)).add(h);
                let seen = self.history.entry((f.role.clone(), f.incarnation, name.clone())).or_default();
                // The newest reading at least a second old is the baseline;
                // older ones are no longer needed.
                while seen.len() > 1 && seen[1].0 + LAST_SECOND_NS <= now {
                    seen.pop_front();
                }
                let base = seen.front().filter(|(at, _)| at + LAST_SECOND_NS <= now);
                if let Some((_, before)) = base {
                    let mut diff = h.clone();
                    if diff.subtract(before).is_ok() {
                        let _ = last.entry(hop).or_insert_with(|| empty_like(h)).add(&diff);
                    }
                }
                seen.push_back((now, h.clone()));
                // At 4 Hz a second and a bit is five readings; keep a bound
                // whatever the refresh rate.
                while seen.len() > 16 {
                    seen.pop_front();
                }
            }
        }
        HOPS.iter()
            .filter(|hop| run.contains_key(*hop))
            .map(|hop| {
                let hl = HopLatency {
                    last_second: last.get(hop).and_then(Percentiles::of),
                    run: run.get(hop).and_then(Percentiles::of),
                };
                (hop.to_string(), hl)
            })
            .collect()
    }
}

fn empty_like(h: &Histogram<u64>) -> Histogram<u64> {
    let mut e = h.clone();
    e.reset();
    e
}

fn process_view(f: &FileReading, incarnations: usize, now: u64) -> ProcessView {
    let s = &f.snap;
    let updated = s.get(Counter::UpdatedNs);
    let updated_s_ago = if updated == 0 { f64::NAN } else { now.saturating_sub(updated) as f64 * 1e-9 };
    let status = match f.liveness {
        Liveness::Alive => "running",
        Liveness::Exited => "exited",
        Liveness::Killed => "killed",
        Liveness::Unknown if updated_s_ago < 3.0 => "running",
        Liveness::Unknown => "silent",
    };
    let life_ns = updated.saturating_sub(s.get(Counter::StartedNs));
    let cpu_us = s.get(Counter::CpuUserUs) + s.get(Counter::CpuSystemUs);
    let cpu_percent = (life_ns >= 1_000_000_000).then(|| cpu_us as f64 * 1e3 / life_ns as f64 * 100.0);
    ProcessView {
        role: f.role.clone(),
        incarnation: f.incarnation,
        pid: s.get(Counter::Pid),
        status: status.to_string(),
        cpu_percent,
        rss_kib: s.get(Counter::RssKib),
        updated_s_ago,
        restarts: incarnations.saturating_sub(1) as u32,
    }
}

/// The last and the shortest inter-event interval over the detector's
/// incarnations (in order): each one's own, and the one across each restart
/// (the first event of an incarnation after the last of the one before), as
/// the report's `events.min_interval_s` counts them.
fn intervals<'a>(detectors: impl Iterator<Item = &'a LiveSnapshot>) -> (Option<f64>, Option<f64>) {
    let (mut last, mut min, mut prev_last): (Option<f64>, Option<f64>, Option<f64>) = (None, None, None);
    let keep = |dt: f64, min: &mut Option<f64>| *min = Some(min.map_or(dt, |m: f64| m.min(dt)));
    for s in detectors {
        let n = s.get(Counter::EventsTimed);
        if n == 0 {
            continue;
        }
        if let Some(p) = prev_last {
            let across = s.get_f64(Counter::FirstEventT) - p;
            keep(across, &mut min);
            last = Some(across);
        }
        if n >= 2 {
            keep(s.get_f64(Counter::MinIntervalS), &mut min);
            last = Some(s.get_f64(Counter::LastIntervalS));
        }
        prev_last = Some(s.get_f64(Counter::LastEventT));
    }
    (last, min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_runtime::latency::LatencyHistogram;
    use etcosim_runtime::live::LiveCounters;
    use std::path::Path;

    fn read(dir: &Path, role: &str, inc: u32, liveness: Liveness) -> FileReading {
        let snap = LiveCounters::read(&dir.join(LiveCounters::file_name(role, inc))).unwrap();
        FileReading { role: role.into(), incarnation: inc, snap, liveness }
    }

    fn hist(values: &[u64]) -> LatencyHistogram {
        let mut h = LatencyHistogram::new();
        values.iter().for_each(|&v| h.record(v));
        h
    }

    #[test]
    fn counts_and_intervals_add_up_over_a_restarted_detector() {
        let dir = tempfile::tempdir().unwrap();
        let plant = LiveCounters::create(dir.path(), "plant", 0).unwrap();
        plant.set(Counter::StartedNs, 1_000_000_000);
        plant.set(Counter::UpdatedNs, 3_000_000_000);
        plant.set(Counter::CpuUserUs, 100_000);
        plant.set(Counter::Ticks, 2_000);
        plant.set(Counter::Overruns, 3);
        plant.set(Counter::StateSent, 2_000);
        plant.set(Counter::ControlReceived, 7);
        let d0 = LiveCounters::create(dir.path(), "detector", 0).unwrap();
        d0.set(Counter::StateReceived, 1_200);
        d0.set(Counter::EventSent, 3);
        [0.0, 0.25, 0.5].into_iter().for_each(|t| d0.note_event(t));
        let d1 = LiveCounters::create(dir.path(), "detector", 1).unwrap();
        d1.set(Counter::StateReceived, 790);
        d1.set(Counter::EventSent, 5);
        [0.6, 0.9, 1.25, 1.5, 1.8].into_iter().for_each(|t| d1.note_event(t));
        let c = LiveCounters::create(dir.path(), "controller", 0).unwrap();
        c.set(Counter::EventReceived, 8);
        c.set(Counter::ControlSent, 8);
        let reading = Reading {
            at_ns: 3_500_000_000,
            files: vec![
                read(dir.path(), "detector", 1, Liveness::Alive),
                read(dir.path(), "plant", 0, Liveness::Alive),
                read(dir.path(), "detector", 0, Liveness::Killed),
                read(dir.path(), "controller", 0, Liveness::Alive),
            ],
            report_written: false,
        };
        let s = Tracker::new().update("d", &reading, RunFacts { total_ticks: Some(10_000), ideal: None });
        assert_eq!(s.state, "running");
        assert!((s.elapsed_s - 2.5).abs() < 1e-9, "{}", s.elapsed_s);
        let roles: Vec<(&str, u32, &str, u32)> = s
            .processes
            .iter()
            .map(|p| (p.role.as_str(), p.incarnation, p.status.as_str(), p.restarts))
            .collect();
        assert_eq!(
            roles,
            [("plant", 0, "running", 0), ("detector", 1, "running", 1), ("controller", 0, "running", 0)]
        );
        assert_eq!(s.processes[0].pid, std::process::id() as u64);
        assert!(s.processes[0].cpu_percent.is_some_and(|c| (c - 5.0).abs() < 1e-9), "100 ms in 2 s");
        assert_eq!(s.processes[1].cpu_percent, None, "no life yet");
        assert_eq!(s.restarts, 1);
        let dead: Vec<(&str, u32, &str)> =
            s.incarnations.iter().map(|i| (i.role.as_str(), i.incarnation, i.status.as_str())).collect();
        assert_eq!(dead[1..3], [("detector", 0, "killed"), ("detector", 1, "running")]);
        assert_eq!((s.ticks.done, s.ticks.total, s.ticks.overruns), (2_000, Some(10_000), 3));
        assert_eq!(s.events.count, 8);
        // Intervals: 0.25, 0.25, then 0.1 across the restart, 0.3, 0.35, 0.25, 0.3.
        let close = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-12);
        assert!(close(s.events.min_interval_s, 0.1), "{:?}", s.events);
        assert!(close(s.events.last_interval_s, 0.3), "{:?}", s.events);
        let m = |ch: &str| (s.messages[ch].sent, s.messages[ch].received, s.messages[ch].lost);
        assert_eq!((m("state"), m("event"), m("control")), ((2_000, 1_990, 10), (8, 8, 0), (8, 7, 1)));
    }

    #[test]
    fn a_new_detector_with_one_event_has_the_interval_across_the_restart() {
        let dir = tempfile::tempdir().unwrap();
        let d0 = LiveCounters::create(dir.path(), "detector", 0).unwrap();
        d0.note_event(2.0);
        let d1 = LiveCounters::create(dir.path(), "detector", 1).unwrap();
        let snaps = |dir: &Path| {
            [0, 1].map(|i| LiveCounters::read(&dir.join(LiveCounters::file_name("detector", i))).unwrap())
        };
        assert_eq!(intervals(snaps(dir.path()).iter()), (None, None), "one event: no interval yet");
        d1.note_event(2.75);
        assert_eq!(intervals(snaps(dir.path()).iter()), (Some(0.75), Some(0.75)));
    }

    #[test]
    fn the_last_second_is_the_difference_of_two_stores_a_second_apart() {
        let dir = tempfile::tempdir().unwrap();
        let plant = LiveCounters::create(dir.path(), "plant", 0).unwrap();
        let mut h = hist(&[100_000; 10]);
        plant.store_histograms(10, &[("loop", &h)]);
        let mut t = Tracker::new();
        let at = |ns: u64, liveness| Reading {
            at_ns: ns,
            files: vec![read(dir.path(), "plant", 0, liveness)],
            report_written: false,
        };
        let s = t.update("d", &at(10_000_000_000, Liveness::Alive), RunFacts::default());
        let loop_ = s.latency_ns["loop"];
        assert_eq!(loop_.run.map(|p| p.count), Some(10));
        assert_eq!(loop_.last_second, None, "nothing to compare with yet");
        // A second later the plant has stored 5 more, all slow.
        for _ in 0..5 {
            h.record(5_000_000);
        }
        plant.store_histograms(15, &[("loop", &h)]);
        let s = t.update("d", &at(10_500_000_000, Liveness::Alive), RunFacts::default());
        assert_eq!(s.latency_ns["loop"].last_second, None, "half a second: no baseline yet");
        let s = t.update("d", &at(11_000_000_000, Liveness::Alive), RunFacts::default());
        let last = s.latency_ns["loop"].last_second.unwrap();
        assert_eq!(last.count, 5);
        assert!((4_990_000..=5_010_000).contains(&last.p50), "{last:?}");
        assert_eq!(s.latency_ns["loop"].run.unwrap().count, 15);
        // The run ends: no new store, so the last second is empty.
        drop(plant);
        let mut end = at(13_000_000_000, Liveness::Exited);
        end.report_written = true;
        let s = t.update("d", &end, RunFacts::default());
        assert_eq!(s.latency_ns["loop"].last_second, None, "nothing new since the store two seconds ago");
        let s = t.update("d", &Reading { at_ns: 14_100_000_000, ..end.clone() }, RunFacts::default());
        assert_eq!((s.state.as_str(), s.processes[0].status.as_str()), ("finished", "exited"));
        assert_eq!(s.latency_ns["loop"].last_second, None, "nothing stored in the last second");
        assert_eq!(s.latency_ns["loop"].run.unwrap().count, 15);
    }

    #[test]
    fn a_run_without_live_processes_has_ended_and_a_fresh_one_waits() {
        let dir = tempfile::tempdir().unwrap();
        let empty = Reading { at_ns: 5, files: vec![], report_written: false };
        assert_eq!(Tracker::new().update("d", &empty, RunFacts::default()).state, "waiting");
        let d = LiveCounters::create(dir.path(), "detector", 0).unwrap();
        d.set(Counter::UpdatedNs, 1);
        let gone = Reading {
            at_ns: 5_000_000_000,
            files: vec![read(dir.path(), "detector", 0, Liveness::Unknown)],
            report_written: false,
        };
        let s = Tracker::new().update("d", &gone, RunFacts::default());
        assert_eq!((s.state.as_str(), s.processes[0].status.as_str()), ("ended", "silent"));
    }
}
