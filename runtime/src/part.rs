//! A process's share of the run report.
//!
//! Each process writes one part when it stops (`<role>-<incarnation>.part`,
//! postcard-encoded, written atomically), whatever the reason it stopped; the
//! launcher reads all parts of a run and merges them into `report.json`.
//! A restarted process writes a part per incarnation.
//!
//! A part is typed: the fields every process has (run, status, times,
//! usage) and the figures of its role ([`RoleFigures`]), whose variant is
//! the role. Nothing is looked up by name; the one place a histogram has a
//! name is [`Histogram::name`], for the live file and the `.hgrm` files.

use crate::config::Role;
use crate::latency::LatencyHistogram;
use crate::usage::Usage;
use etcosim_core::report::Divergence;
use serde::{Deserialize, Serialize};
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
    /// Messages this process dropped on purpose (`--impair`; not in `sent`, never a gap).
    pub dropped_on_purpose: u64,
    /// Messages this process held back on purpose before sending them (`--impair`).
    pub delayed_on_purpose: u64,
}

/// The latency histograms of a run, each measured by one role.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Histogram {
    /// Plant publishes a state → detector takes it (the detector's).
    PlantToDetector,
    /// Detector publishes an event → controller takes it (the controller's).
    DetectorToController,
    /// Controller publishes an update → plant takes it (the plant's).
    ControllerToPlant,
    /// Plant publishes a state → plant takes the update it caused (the plant's).
    Loop,
    /// How late the plant's tick timer fired (the plant's).
    TimerLateness,
}

impl Histogram {
    /// All of them, the hops in loop order first.
    pub const ALL: [Histogram; 5] = [
        Histogram::PlantToDetector,
        Histogram::DetectorToController,
        Histogram::ControllerToPlant,
        Histogram::Loop,
        Histogram::TimerLateness,
    ];

    /// The hops whose latency the report gives (`latency_ns`), in loop order.
    pub const HOPS: [Histogram; 4] = [
        Histogram::PlantToDetector,
        Histogram::DetectorToController,
        Histogram::ControllerToPlant,
        Histogram::Loop,
    ];

    /// Its name in the live file, the report and the `.hgrm` file names:
    /// `plant_to_detector`, …, `loop`, `timer_lateness`.
    pub const fn name(self) -> &'static str {
        match self {
            Histogram::PlantToDetector => "plant_to_detector",
            Histogram::DetectorToController => "detector_to_controller",
            Histogram::ControllerToPlant => "controller_to_plant",
            Histogram::Loop => "loop",
            Histogram::TimerLateness => "timer_lateness",
        }
    }

    /// From its name.
    pub fn parse(name: &str) -> Option<Histogram> {
        Histogram::ALL.into_iter().find(|h| h.name() == name)
    }

    /// The hop that ends at `role` (the one its breakdown splits).
    pub const fn ending_at(role: Role) -> Histogram {
        match role {
            Role::Plant => Histogram::ControllerToPlant,
            Role::Detector => Histogram::PlantToDetector,
            Role::Controller => Histogram::DetectorToController,
        }
    }

    /// The role that measures it.
    pub const fn role(self) -> Role {
        match self {
            Histogram::PlantToDetector => Role::Detector,
            Histogram::DetectorToController => Role::Controller,
            Histogram::ControllerToPlant | Histogram::Loop | Histogram::TimerLateness => Role::Plant,
        }
    }
}

/// A latency histogram as a part carries it: HdrHistogram V2 bytes, or
/// nothing if the process kept none (a killed one that never stored it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StoredHistogram(Vec<u8>);

impl StoredHistogram {
    /// Encodes `h`.
    pub fn of(h: &LatencyHistogram) -> Self {
        StoredHistogram(h.to_bytes())
    }

    /// Decodes it; `None` if none was kept or the bytes are not a histogram.
    pub fn read(&self) -> Option<LatencyHistogram> {
        if self.0.is_empty() {
            return None;
        }
        LatencyHistogram::from_bytes(&self.0).ok()
    }
}

/// Where the plant stopped: known when it wrote its own part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantEnd {
    /// Time in s.
    pub t: f64,
    /// The state `x` (its `n` components).
    pub x: Vec<f64>,
    /// `∫|z|²` over the run.
    pub z_energy: f64,
    /// `∫|w|²` over the run.
    pub w_energy: f64,
}

/// The plant's figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantFigures {
    /// Ticks reached (a restarted plant counts on from its checkpoint).
    pub ticks: u64,
    /// Ticks that started after their deadline had passed.
    pub overruns: u64,
    /// Ticks that went on without the verdict or update they waited for.
    pub stale_ticks: u64,
    /// States sent.
    pub state: ChannelCounts,
    /// Control updates received.
    pub control: ChannelCounts,
    /// Verdicts received (lockstep).
    pub verdict: ChannelCounts,
    /// States that reached no receiver.
    pub state_unreceived: u64,
    /// [`Histogram::Loop`].
    pub loop_latency: StoredHistogram,
    /// [`Histogram::ControllerToPlant`].
    pub controller_to_plant: StoredHistogram,
    /// [`Histogram::TimerLateness`].
    pub timer_lateness: StoredHistogram,
    /// Ticks between a state and the update it caused, as
    /// [`crate::latency::SmallCounts::buckets`].
    pub actuation_delay_ticks: Vec<u64>,
    /// Where the state stopped being finite, if it did.
    pub diverged: Option<Divergence>,
    /// Where the plant stopped (`None` for a killed incarnation).
    pub end: Option<PlantEnd>,
    /// The plant's inputs (`m`).
    pub inputs: u32,
}

/// The detector's figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectorFigures {
    /// States received (with the gaps in their numbers).
    pub state: ChannelCounts,
    /// Events sent.
    pub event: ChannelCounts,
    /// Verdicts sent (lockstep).
    pub verdict: ChannelCounts,
    /// Events that reached no receiver.
    pub event_unreceived: u64,
    /// States a replacement detector took while starting, but did not evaluate.
    pub states_skipped_on_restart: u64,
    /// [`Histogram::PlantToDetector`].
    pub plant_to_detector: StoredHistogram,
}

/// The controller's figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ControllerFigures {
    /// Events received (with the gaps in their numbers).
    pub event: ChannelCounts,
    /// Control updates sent.
    pub control: ChannelCounts,
    /// Control updates that reached no receiver.
    pub control_unreceived: u64,
    /// [`Histogram::DetectorToController`].
    pub detector_to_controller: StoredHistogram,
    /// Events found waiting each time the input was drained after a wait, as
    /// [`crate::latency::SmallCounts::buckets`] (its queue depth; empty if none).
    pub queue_depth: Vec<u64>,
}

/// What a process's recorder did (`--record`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordingFigures {
    /// Messages written into its recording file.
    pub recorded: u64,
    /// Messages dropped because the writer fell behind (never silently: also a note).
    pub dropped: u64,
}

/// The stages of the hop that ends at a process (see [`crate::breakdown`]):
/// one histogram per stage and the hop's total, with the exact sums.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BreakdownFigures {
    /// Sender's read → sender's computed.
    pub compute: StoredHistogram,
    /// Sender's computed → sender's publish stamp.
    pub publish: StoredHistogram,
    /// Publish stamp → receiver woken.
    pub queue: StoredHistogram,
    /// Receiver woken → receiver read.
    pub wake: StoredHistogram,
    /// Sender's read → receiver's read (the sum of the four).
    pub total: StoredHistogram,
    /// The exact sums of compute, publish, queue, wake and total, ns.
    pub sums_ns: [u64; 5],
    /// Messages whose stamps were missing or out of order (not recorded).
    pub skipped: u64,
}

/// What getrusage(RUSAGE_THREAD) counted over some handlings of messages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UsageFigures {
    /// Handlings (messages, or the plant's ticks).
    pub handled: u64,
    /// Minor page faults.
    pub minor_faults: u64,
    /// Voluntary context switches.
    pub voluntary_switches: u64,
    /// Involuntary context switches.
    pub involuntary_switches: u64,
}

/// [`UsageFigures`] of the handlings that put an event on the loop and of the quiet ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct UsageSplit {
    /// Event ticks: the detector published an event, the controller an
    /// update, the plant took an update in the tick.
    pub event: UsageFigures,
    /// The other ticks.
    pub quiet: UsageFigures,
}

/// The offset between the clock of the process that sends a hop and the
/// clock of the one that receives it, estimated by the receiver at start-up
/// (see [`crate::clock_sync`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockFigures {
    /// The sender, whose clock was timed (`plant`, `detector` or `controller`).
    pub peer: String,
    /// The sender's clock minus the receiver's, ns (best-round-trip estimate).
    pub offset_ns: i64,
    /// Half the best round trip, ns: the true offset lies within ± this.
    pub uncertainty_ns: u64,
    /// The best (shortest) round trip, ns.
    pub best_round_trip_ns: u64,
    /// Round trips that were answered.
    pub round_trips: u32,
    /// Whether the sender runs on the same kernel (the same boot id).
    pub same_boot: bool,
    /// Whether the hop's figures were corrected by `offset_ns` (false: one clock, shared).
    pub corrected: bool,
}

/// What a process measured of its own role; the variant is the role.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RoleFigures {
    /// The plant's.
    Plant(PlantFigures),
    /// The detector's.
    Detector(DetectorFigures),
    /// The controller's.
    Controller(ControllerFigures),
}

impl RoleFigures {
    /// Nothing measured yet, for `role`.
    pub fn empty(role: Role) -> Self {
        match role {
            Role::Plant => RoleFigures::Plant(PlantFigures::default()),
            Role::Detector => RoleFigures::Detector(DetectorFigures::default()),
            Role::Controller => RoleFigures::Controller(ControllerFigures::default()),
        }
    }

    /// The role they are of.
    pub fn role(&self) -> Role {
        match self {
            RoleFigures::Plant(_) => Role::Plant,
            RoleFigures::Detector(_) => Role::Detector,
            RoleFigures::Controller(_) => Role::Controller,
        }
    }

    /// The plant's figures, if these are.
    pub fn plant(&self) -> Option<&PlantFigures> {
        match self {
            RoleFigures::Plant(f) => Some(f),
            _ => None,
        }
    }

    /// The detector's figures, if these are.
    pub fn detector(&self) -> Option<&DetectorFigures> {
        match self {
            RoleFigures::Detector(f) => Some(f),
            _ => None,
        }
    }

    /// The controller's figures, if these are.
    pub fn controller(&self) -> Option<&ControllerFigures> {
        match self {
            RoleFigures::Controller(f) => Some(f),
            _ => None,
        }
    }

    /// The histogram `which`, if this role measures it.
    pub fn stored(&self, which: Histogram) -> Option<&StoredHistogram> {
        match (self, which) {
            (RoleFigures::Plant(f), Histogram::Loop) => Some(&f.loop_latency),
            (RoleFigures::Plant(f), Histogram::ControllerToPlant) => Some(&f.controller_to_plant),
            (RoleFigures::Plant(f), Histogram::TimerLateness) => Some(&f.timer_lateness),
            (RoleFigures::Detector(f), Histogram::PlantToDetector) => Some(&f.plant_to_detector),
            (RoleFigures::Controller(f), Histogram::DetectorToController) => Some(&f.detector_to_controller),
            _ => None,
        }
    }
}

/// One process incarnation's contribution to the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProcessPart {
    /// 0 for the first start, then 1, 2, … after restarts.
    pub incarnation: u32,
    /// OS process id.
    pub pid: u32,
    /// Run id.
    pub run_id: String,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// `ok`, `killed`, or `failed` with `error` set.
    pub status: String,
    /// What went wrong.
    pub error: Option<String>,
    /// CLOCK_MONOTONIC ns when the process started its loop.
    pub started_ns: u64,
    /// CLOCK_MONOTONIC ns when it stopped.
    pub stopped_ns: u64,
    /// What it measured of its role (the variant is the role).
    pub figures: RoleFigures,
    /// For a part rebuilt from a killed incarnation's live file: how many
    /// received messages its histograms hold (the rest arrived in its last
    /// second). `None`: the process wrote its part itself and they hold all.
    pub histograms_cover_received: Option<u64>,
    /// What its recorder wrote (`--record`), `None` when it did not record.
    pub recording: Option<RecordingFigures>,
    /// The stages of the hop that ends here (`None`: none measured).
    pub breakdown: Option<BreakdownFigures>,
    /// getrusage around each handling, split by event and quiet ticks.
    pub tick_usage: Option<UsageSplit>,
    /// How long its sends on the loop took, published stamp → returned (the hop
    /// that starts here; see [`crate::breakdown`]).
    pub sends: Option<StoredHistogram>,
    /// `--wait predictive`: its poll windows (`None`: it did not poll).
    pub poll: Option<etcosim_core::report::PollFigures>,
    /// The clock offset to the sender of the hop that ends here (`None`: not
    /// measured, the transport joins one host only).
    pub clock: Option<ClockFigures>,
    /// CPU time and memory at exit.
    pub usage: Usage,
    /// Resident memory over time: (s since start, KiB).
    pub rss_samples: Vec<(f64, u64)>,
    /// Notable moments: (CLOCK_MONOTONIC ns, description), e.g. a peer reattached.
    pub notes: Vec<(u64, String)>,
}

impl ProcessPart {
    /// An empty part for `role`, of this process.
    pub fn new(role: Role, incarnation: u32) -> Self {
        ProcessPart {
            incarnation,
            pid: std::process::id(),
            run_id: String::new(),
            mode: String::new(),
            status: "ok".to_string(),
            error: None,
            started_ns: 0,
            stopped_ns: 0,
            figures: RoleFigures::empty(role),
            histograms_cover_received: None,
            recording: None,
            breakdown: None,
            tick_usage: None,
            sends: None,
            poll: None,
            clock: None,
            usage: Usage::default(),
            rss_samples: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// The role of the process.
    pub fn role(&self) -> Role {
        self.figures.role()
    }

    /// The histogram `which`, if this part's role measures it and kept it.
    pub fn histogram(&self, which: Histogram) -> Option<LatencyHistogram> {
        self.figures.stored(which).and_then(StoredHistogram::read)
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
        format!("{}-{}.part", self.role().name(), self.incarnation)
    }

    /// Writes the part atomically into `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<PathBuf> {
        let path = dir.join(self.file_name());
        // Per process: over Zenoh on one host the plant and the role itself
        // both write a role's part into the same folder (the same bytes).
        let tmp = dir.join(format!(".{}.{}.tmp", self.file_name(), std::process::id()));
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
    sort_parts(&mut parts);
    (parts, errors)
}

/// Sorts parts by role name, then incarnation (the order of their files).
pub fn sort_parts(parts: &mut [ProcessPart]) {
    parts.sort_by_key(|p| (p.role().name(), p.incarnation));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_round_trip_through_a_folder() {
        let dir = tempfile::tempdir().unwrap();
        let mut h = LatencyHistogram::new();
        h.record(12_345);
        let mut p = ProcessPart::new(Role::Plant, 0);
        p.figures = RoleFigures::Plant(PlantFigures {
            ticks: 1000,
            state: ChannelCounts { sent: 1000, ..ChannelCounts::default() },
            loop_latency: StoredHistogram::of(&h),
            ..PlantFigures::default()
        });
        p.write(dir.path()).unwrap();
        let mut q = ProcessPart::new(Role::Detector, 1);
        q.status = "failed".into();
        q.write(dir.path()).unwrap();
        std::fs::write(dir.path().join("junk.part"), b"\xff\xff").unwrap();
        let (parts, errors) = read_parts(dir.path());
        assert_eq!(parts.len(), 2);
        assert_eq!(errors.len(), 1);
        assert_eq!(parts[0].role(), Role::Detector);
        assert_eq!(parts[1].figures.plant().map(|f| f.ticks), Some(1000));
        assert_eq!(parts[1].histogram(Histogram::Loop).unwrap().len(), 1);
        assert!(parts[1].histogram(Histogram::PlantToDetector).is_none(), "not the plant's");
        assert!(parts[0].histogram(Histogram::PlantToDetector).is_none(), "none kept");
    }

    #[test]
    fn each_histogram_has_one_name_and_one_home() {
        for which in Histogram::ALL {
            assert_eq!(Histogram::parse(which.name()), Some(which));
            let figures = RoleFigures::empty(which.role());
            assert!(
                figures.stored(which).is_some(),
                "{which:?} has a field in the {:?} figures",
                which.role()
            );
            for other in Role::ALL.into_iter().filter(|r| *r != which.role()) {
                assert!(RoleFigures::empty(other).stored(which).is_none(), "{which:?} in {other:?}");
            }
        }
        assert_eq!(Histogram::parse("latency"), None);
        assert_eq!(Histogram::HOPS.map(Histogram::name), etcosim_core::report::HOPS, "the report's hops");
    }
}
