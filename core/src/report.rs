//! The run report (`report.json`) and the CSV files of a run folder.
//!
//! `etcosim sim` and `etcosim run` write the same folder layout; `sim` leaves
//! out what only real processes have (latency, message accounting, overruns).
//! Key names are a contract that users script against: add, never rename.

use crate::closed_loop::{EventRecord, TrajectoryPoint};
use crate::metrics::{IntervalStats, L2Check};
use crate::montecarlo::SweepSummary;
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

/// One value per channel of the loop (`state`, `event`, `control`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerChannel<T> {
    /// Controller → plant.
    pub control: T,
    /// Detector → controller.
    pub event: T,
    /// Plant → detector.
    pub state: T,
}

impl<T> PerChannel<T> {
    /// The channels by name, in the loop's order.
    pub fn iter(&self) -> [(&'static str, &T); 3] {
        [("state", &self.state), ("event", &self.event), ("control", &self.control)]
    }
}

/// One value per latency hop of the loop.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerHop<T> {
    /// Controller publishes → plant takes the update.
    pub controller_to_plant: T,
    /// Detector publishes → controller takes the event.
    pub detector_to_controller: T,
    /// Plant publishes a state → plant takes the control it caused.
    #[serde(rename = "loop")]
    pub loop_: T,
    /// Plant publishes → detector takes the state.
    pub plant_to_detector: T,
}

/// The names of the latency hops, in the loop's order (as [`PerHop::iter`] yields them).
pub const HOPS: [&str; 4] = ["plant_to_detector", "detector_to_controller", "controller_to_plant", "loop"];

impl<T> PerHop<T> {
    /// The hops by name, in the loop's order.
    pub fn iter(&self) -> [(&'static str, &T); 4] {
        [
            (HOPS[0], &self.plant_to_detector),
            (HOPS[1], &self.detector_to_controller),
            (HOPS[2], &self.controller_to_plant),
            (HOPS[3], &self.loop_),
        ]
    }

    /// Builds one from a function of the hop's name.
    pub fn from_fn(mut f: impl FnMut(&'static str) -> T) -> Self {
        PerHop {
            plant_to_detector: f(HOPS[0]),
            detector_to_controller: f(HOPS[1]),
            controller_to_plant: f(HOPS[2]),
            loop_: f(HOPS[3]),
        }
    }
}

/// The stages of one hop (`latency_breakdown_ns.<hop>`), in ns: from the
/// sender's read of its input to the receiver's read of the message.
/// Per message `compute + publish + queue + wake = total` exactly; the
/// means add up too (percentiles do not).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HopStages {
    /// Sender's read → its answer computed (core step, bookkeeping before the send).
    pub compute: LatencySummary,
    /// Computed → the sender's publish stamp (loan and fill of the sample).
    pub publish: LatencySummary,
    /// Publish stamp → receiver woken (the send, the notification, the scheduler).
    pub queue: LatencySummary,
    /// Receiver woken → message in hand.
    pub wake: LatencySummary,
    /// The sender's send call alone (sample filled → call returned), timed
    /// by the sender: the sender's own share of `queue`, not joined per message.
    pub send: LatencySummary,
    /// Sender's read → receiver's read.
    pub total: LatencySummary,
    /// Messages whose stamps were missing or out of order, not in the figures.
    pub skipped: u64,
}

/// `latency_breakdown_ns`: the stages of each hop of the loop.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencyBreakdown {
    /// Controller → plant (measured by the plant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_to_plant: Option<HopStages>,
    /// Detector → controller (measured by the controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detector_to_controller: Option<HopStages>,
    /// Plant → detector (measured by the detector).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_to_detector: Option<HopStages>,
}

impl LatencyBreakdown {
    /// The hops by name, in the loop's order.
    pub fn iter(&self) -> [(&'static str, Option<&HopStages>); 3] {
        [
            (HOPS[0], self.plant_to_detector.as_ref()),
            (HOPS[1], self.detector_to_controller.as_ref()),
            (HOPS[2], self.controller_to_plant.as_ref()),
        ]
    }
}

/// What getrusage(RUSAGE_THREAD) counted over a process's handlings of one kind.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HandlingUsage {
    /// Handlings (messages; for the plant, ticks).
    pub handled: u64,
    /// Minor page faults.
    pub minor_faults: u64,
    /// Voluntary context switches.
    pub voluntary_switches: u64,
    /// Involuntary context switches.
    pub involuntary_switches: u64,
}

/// `processes.<role>.tick_usage`: getrusage around each handling of a
/// message, split into event ticks and quiet ticks.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TickUsage {
    /// Handlings that put an event on the loop (the plant: ticks that took an update).
    pub event: HandlingUsage,
    /// The others.
    pub quiet: HandlingUsage,
}

/// `processes.<role>.poll`: what `--wait predictive` cost and gained (the
/// windows it polled, aimed at the instants its messages were due).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PollFigures {
    /// Windows polled.
    pub windows: u64,
    /// Windows in which the message came (the rest ended by blocking).
    pub hits: u64,
    /// Time spent polling, s.
    pub polled_s: f64,
    /// That time as % of the run's wall-clock time (of one core).
    pub polled_percent: f64,
    /// Lead of the last window: how long before the earliest arrival it opened, ns.
    pub lead_ns: f64,
    /// Windows not polled because the process had spent its polling budget
    /// (10 % of the wall time; it blocked through them instead).
    #[serde(default)]
    pub over_budget: u64,
    /// Length of the last window after the due instant, ns: the configured
    /// one, or the one learnt from recent arrivals where most windows
    /// passed empty (rare events, and the plant's replies to them).
    #[serde(default)]
    pub window_ns: u64,
}

impl PollFigures {
    /// Adds another incarnation's windows (the lead and window are the last one's).
    pub fn add(&mut self, other: &PollFigures) {
        self.windows += other.windows;
        self.hits += other.hits;
        self.polled_s += other.polled_s;
        self.lead_ns = other.lead_ns;
        self.over_budget += other.over_budget;
        self.window_ns = other.window_ns;
    }
}

/// Ticks between a state sample and the application of its control.
/// (Written as floats, as they always were.)
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ActuationDelay {
    /// Updates applied.
    pub count: f64,
    /// Largest delay.
    pub max: f64,
    /// Median delay.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// Samples and inter-event times of `sim` up to one horizon.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HorizonEvents {
    /// The horizon in s.
    pub horizon_s: f64,
    /// Mean inter-event interval before it, in s.
    pub mean_interval_s: Option<f64>,
    /// Smallest inter-event interval before it, in s.
    pub min_interval_s: Option<f64>,
    /// Events before it, including `t_0`.
    pub samples: u64,
}

/// A time a process was out of the loop (dead, then maybe restarted).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GapRecord {
    /// When the launcher noticed the death, s after the plant started.
    pub at_s: f64,
    /// How it died.
    pub cause: String,
    /// Until its replacement's loop started, s (if it did).
    pub duration_s: Option<f64>,
    /// The incarnation that died.
    pub incarnation: u32,
    /// `plant`, `detector` or `controller`.
    pub process: String,
    /// Whether a replacement came back into the loop.
    pub recovered: bool,
    /// Whether a replacement was started.
    pub restarted: bool,
}

/// One process of a run over all its incarnations.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    /// CPU time as % of the run's wall-clock time.
    pub cpu_percent: f64,
    /// CPU time (user + system), s.
    pub cpu_s: f64,
    /// The first error any incarnation reported.
    pub error: Option<String>,
    /// Incarnations (1 + restarts).
    pub incarnations: usize,
    /// Time the incarnations were alive, s.
    pub loop_s: f64,
    /// Largest peak resident set of an incarnation, KiB.
    pub max_rss_kib: u64,
    /// Pid of each incarnation (0: recovered from its live file).
    pub pids: Vec<u32>,
    /// Resident set of the last incarnation at its end, KiB.
    pub rss_kib: Option<u64>,
    /// `(s since start, KiB)` samples of the resident set.
    pub rss_samples_kib: Vec<(f64, u64)>,
    /// Status of the last incarnation.
    pub status: Option<String>,
    /// getrusage around each handling, event and quiet ticks, over all incarnations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tick_usage: Option<TickUsage>,
    /// `--wait predictive`: the poll windows, over all incarnations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poll: Option<PollFigures>,
    /// Warnings the incarnations noted (`warning: …`).
    pub warnings: Vec<String>,
}

/// The processes of a run, those that wrote (or left) a part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Processes {
    /// The controller.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ProcessSummary>,
    /// The detector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<ProcessSummary>,
    /// The plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<ProcessSummary>,
}

impl Processes {
    /// The slot of a role by name (`plant`, `detector`, `controller`).
    pub fn slot(&mut self, role: &str) -> Option<&mut Option<ProcessSummary>> {
        match role {
            "controller" => Some(&mut self.controller),
            "detector" => Some(&mut self.detector),
            "plant" => Some(&mut self.plant),
            _ => None,
        }
    }

    /// The processes present, by role name, in alphabetical order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &ProcessSummary)> {
        [("controller", &self.controller), ("detector", &self.detector), ("plant", &self.plant)]
            .into_iter()
            .filter_map(|(r, p)| p.as_ref().map(|p| (r, p)))
    }
}

/// How the launcher set a process run up (as given on its command line).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LauncherSetup {
    /// CPUs available to the launcher.
    pub cpus: usize,
    /// Whether idle CPUs were kept polling (`--idle-poll` granted).
    pub idle_poll: bool,
    /// Why `--idle-poll` was not granted.
    pub idle_poll_warning: Option<String>,
    /// Per privileged setting asked for as `auto` and not taken
    /// (`rt_priority`, `idle_poll`): why; empty when all were taken or off.
    #[serde(default)]
    pub fallbacks: BTreeMap<String, String>,
    /// `--keep-warm`: the detector ran its event send on quiet ticks.
    #[serde(default)]
    pub keep_warm: bool,
    /// `--rehearse`, where it applies (realtime, not Zenoh, no `--impair`):
    /// the detector sent a rehearsal down the loop on quiet ticks.
    #[serde(default)]
    pub rehearse: bool,
    /// `--pin`.
    pub pin: Option<String>,
    /// `--restart`: `never` or `onfailure`.
    pub restart: String,
    /// `--rt-priority`.
    pub rt_priority: Option<i32>,
    /// `--transport`.
    pub transport: String,
    /// `--wait`.
    pub wait: String,
    /// `--impair`, with what was dropped and delayed on purpose (runs with an impairment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impair: Option<ImpairSetup>,
}

/// `setup.impair`: delay and loss on purpose, as given and as done. What was
/// dropped on purpose is not lost: `messages.*.lost` and `sequence_gaps`
/// count only real losses.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ImpairSetup {
    /// The `--impair` values, one per channel, rendered back (`control=delay:0.002s,jitter:0s,loss:1%`).
    pub spec: Vec<String>,
    /// The seed of the channels that name none (the scenario's).
    pub seed: u64,
    /// Per channel: messages the sender dropped on purpose (never sent).
    pub dropped_on_purpose: PerChannel<u64>,
    /// Per channel: messages the sender held back before sending them (realtime).
    pub delayed_on_purpose: PerChannel<u64>,
}

/// How a process run was set up.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Setup {
    /// By `etcosim run` (or `soak`).
    Launcher(LauncherSetup),
    /// By hand, merged by `etcosim report`.
    ByHand {
        /// `by hand`.
        launched: String,
    },
    /// By `etcosim sim --impair` (a sim without an impairment has no setup).
    Sim {
        /// The impairment, with what it dropped on purpose.
        impair: ImpairSetup,
    },
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// The top `report.json` of a fleet (`etcosim run --loops N`, N > 1): what
/// the loops share and their totals. Each loop's own report, with every key
/// of a one-loop run, is `loop-<k>/report.json` beside it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FleetReport {
    /// Version of the etcosim that wrote it.
    pub etcosim_version: String,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// `ok` when every loop's report is `ok`, else `failed`.
    pub status: String,
    /// The first loop's error, naming the loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Scenario name (every loop runs it), or the `[fleet]` file's name (each loop's is in `loops`).
    pub scenario: String,
    /// Triggering rule, or `mixed` when the loops' differ.
    pub rule: String,
    /// The fleet's run id; loop `k` runs as `<run_id>-l<k>`.
    pub run_id: String,
    /// Tick rate in Hz.
    pub rate_hz: f64,
    /// Scenario duration in s (the longest loop's).
    pub duration_s: f64,
    /// Wall-clock length of the whole fleet run in s.
    pub wall_s: f64,
    /// One entry per loop, in loop order.
    pub loops: Vec<FleetLoop>,
    /// The fleet's totals and shared figures.
    pub fleet: Fleet,
    /// How the fleet was set up.
    pub setup: FleetSetup,
    /// Shared-memory files of any of the fleet's runs left after it (none expected).
    pub leftover_files: Vec<String>,
}

/// How a fleet was set up.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FleetSetup {
    /// Number of loops.
    pub loops: usize,
    /// `aligned` (every plant on one deadline grid) or `spread` (plant `k` k/N of a tick later).
    pub phase: String,
    /// How the controller serves the loops: `thread-per-loop`.
    pub controller: String,
    /// What every loop's processes were started with.
    pub launcher: LauncherSetup,
}

/// One loop of a fleet, as its own report says.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FleetLoop {
    /// Loop index.
    pub index: usize,
    /// The scenario it ran (its name).
    pub scenario: String,
    /// Its triggering rule.
    pub rule: String,
    /// Its run id.
    pub run_id: String,
    /// Its folder, relative to the fleet's (`loop-<k>`).
    pub dir: String,
    /// Its report's status.
    pub status: String,
    /// Ticks.
    pub ticks: u64,
    /// Overruns of its plant.
    pub overruns: u64,
    /// Events.
    pub events: u64,
    /// Events of the ideal (`sim`) run.
    pub ideal_events: u64,
    /// Messages lost, all channels.
    pub lost: u64,
    /// Whether it met its ideal intervals: event count within 5 % (at least
    /// 1) of the ideal's, and shortest inter-event time at least 95 % of the ideal's.
    pub met_ideal: bool,
    /// Its loop latency.
    pub loop_latency_ns: LatencySummary,
}

/// A fleet's totals and what its loops share.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Fleet {
    /// Number of loops.
    pub loops: usize,
    /// Messages per channel, summed over the loops.
    pub messages: PerChannel<MessageCounts>,
    /// Messages sent per second per channel over the fleet (sent over the
    /// longest time a plant was ticking).
    pub messages_per_s: PerChannel<f64>,
    /// Ticks, summed.
    pub ticks: u64,
    /// Events, summed.
    pub events: u64,
    /// Plant overruns, summed.
    pub overruns: u64,
    /// The most overruns of one plant, in % of its ticks.
    pub overrun_percent_max: f64,
    /// Messages lost, summed over loops and channels.
    pub lost: u64,
    /// Loops that met their ideal intervals (see [`FleetLoop::met_ideal`]).
    pub loops_met_ideal: usize,
    /// Loop latency over all loops (their histograms merged).
    pub loop_latency_ns: LatencySummary,
    /// CPU time per kind of process and in total.
    pub cpu: FleetCpu,
    /// Events found waiting each time a controller input was drained, over every loop.
    pub controller_queue_depth: QueueDepth,
}

/// CPU time of a fleet's processes, in s and in % of one CPU over the wall time.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FleetCpu {
    /// All plants.
    pub plants_s: f64,
    /// All detectors.
    pub detectors_s: f64,
    /// The one controller process (every incarnation).
    pub controller_s: f64,
    /// Everything.
    pub total_s: f64,
    /// Plants, % of one CPU.
    pub plants_percent: f64,
    /// Detectors, % of one CPU.
    pub detectors_percent: f64,
    /// Controller, % of one CPU.
    pub controller_percent: f64,
    /// Everything, % of one CPU.
    pub total_percent: f64,
}

/// How many inputs a server found waiting when it drained them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct QueueDepth {
    /// Drains counted.
    pub drains: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest.
    pub max: u64,
}

/// The clock offset of one hop's sender against its receiver, as the
/// receiver estimated it at start-up from timed round trips (NTP style).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClockOffset {
    /// The sender, whose clock was timed, e.g. `plant`.
    pub from: String,
    /// The receiver, which timed it, e.g. `detector`.
    pub to: String,
    /// The sender's clock minus the receiver's, ns (best-round-trip estimate).
    pub offset_ns: i64,
    /// Half the best round trip, ns: the true offset lies within ± this.
    pub uncertainty_ns: u64,
    /// The best round trip, ns.
    pub best_round_trip_ns: u64,
    /// Round trips timed.
    pub round_trips: u32,
    /// Whether both run on one kernel (the same boot id).
    pub same_boot: bool,
    /// Whether the hop's figures in `latency_ns` and `latency_breakdown_ns`
    /// were corrected by `offset_ns` (false: one clock, nothing to correct).
    pub corrected: bool,
}

/// [`ClockOffset`] per hop that crosses processes (`None`: not measured).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClockOffsets {
    /// The controller's clock against the plant's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_to_plant: Option<ClockOffset>,
    /// The detector's clock against the controller's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detector_to_controller: Option<ClockOffset>,
    /// The plant's clock against the detector's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_to_detector: Option<ClockOffset>,
}

impl ClockOffsets {
    /// The offsets measured, in the loop's order.
    pub fn iter(&self) -> impl Iterator<Item = &ClockOffset> {
        [&self.plant_to_detector, &self.detector_to_controller, &self.controller_to_plant]
            .into_iter()
            .flatten()
    }
}

/// `report.json`: every key any mode writes. A key a mode does not have is
/// left out, so the fields of process runs and of `sim` are `Option`s.
/// Fields are in the order the keys have always been written in.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Report {
    /// etcosim version that wrote it.
    pub etcosim_version: String,
    /// `sim`, `lockstep` or `realtime`.
    pub mode: String,
    /// `ok`, or `failed` with `error` set.
    pub status: String,
    /// Why the run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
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
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
    /// Tick rate in Hz.
    pub rate_hz: f64,
    /// Requested duration in s.
    pub duration_s: f64,
    /// Real-time factor (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime_factor: Option<f64>,
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks whose work started after their deadline (realtime), 0 otherwise.
    pub overruns: u64,
    /// Event statistics.
    pub events: EventsSummary,
    /// The ideal `sim` reference (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ideal: Option<Ideal>,
    /// Initial state.
    pub x0: Vec<f64>,
    /// Final state.
    pub x_end: Vec<f64>,
    /// L2-gain check, for the paper's example plants.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub l2: Option<L2Summary>,
    /// The paper's lower bound on inter-event times (linear plant, relative rule).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tau_bound_s: Option<f64>,
    /// Where the state diverged, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diverged: Option<Divergence>,
    /// Latency percentiles per hop (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ns: Option<PerHop<LatencySummary>>,
    /// The stages of each hop (process runs; see [`HopStages`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_breakdown_ns: Option<LatencyBreakdown>,
    /// Ticks between a state sample and the application of its control (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actuation_delay_ticks: Option<ActuationDelay>,
    /// Message accounting per channel (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<PerChannel<MessageCounts>>,
    /// Samples and inter-event times per horizon (`sim`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events_by_horizon: Option<Vec<HorizonEvents>>,
    /// The times a process was out of the loop (process runs that had any).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gaps: Option<Vec<GapRecord>>,
    /// Files of the run left in /dev/shm or /tmp/iceoryx2 after clean-up (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leftover_files: Option<Vec<String>>,
    /// Whether events were localised inside their tick (`sim --localize`).
    #[serde(skip_serializing_if = "is_false")]
    pub localized: bool,
    /// Why the report lacks the plant's part.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub missing_parts: Option<String>,
    /// The Monte Carlo sweep (`sim --monte-carlo`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub monte_carlo: Option<SweepSummary>,
    /// CPU, memory and status per process (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub processes: Option<Processes>,
    /// Sequence-number gaps per channel: messages lost while no process was down (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sequence_gaps: Option<PerChannel<u64>>,
    /// How the run was set up (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub setup: Option<Setup>,
    /// Ticks the plant computed with a control older than it should be (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stale_ticks: Option<u64>,
    /// States a replacement detector received while it started, not evaluated (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub states_skipped_on_restart: Option<u64>,
    /// How late the plant's timer woke it, ns (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timer_lateness_ns: Option<LatencySummary>,
    /// Part files that could not be read (process runs that had any).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unreadable_parts: Option<Vec<String>>,
    /// Wall-clock length of the run, s (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    /// `shared` when every hop's two ends read one clock (one host: iceoryx2,
    /// Unix sockets, or Zenoh between processes of one kernel whose measured
    /// offsets are within their uncertainty), `estimated` when a hop's
    /// figures were corrected by an estimated offset (process runs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock: Option<String>,
    /// The measured offset per hop (process runs over a transport that can
    /// cross hosts, i.e. Zenoh).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_offsets: Option<ClockOffsets>,
}

impl Report {
    /// Whether every channel's accounting shows zero losses.
    pub fn lossless(&self) -> bool {
        self.messages.iter().flat_map(PerChannel::iter).all(|(_, m)| m.lost == 0)
    }

    /// Messages lost over all channels.
    pub fn lost_total(&self) -> u64 {
        self.messages.iter().flat_map(PerChannel::iter).map(|(_, m)| m.lost).sum()
    }

    /// Messages missing from the middle of a live stream (sequence gaps),
    /// that is, lost while no process was down.
    pub fn lost_outside_gaps(&self) -> u64 {
        self.sequence_gaps.iter().flat_map(PerChannel::iter).map(|(_, n)| *n).sum()
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(r: &Report) -> Vec<String> {
        let v = serde_json::to_value(r).unwrap();
        v.as_object().unwrap().keys().cloned().collect()
    }

    #[test]
    fn absent_fields_write_no_key_and_present_ones_their_contract_name() {
        let sim = Report::default();
        let k = keys(&sim);
        for absent in ["error", "run_id", "latency_ns", "messages", "gaps", "localized", "setup", "wall_s"] {
            assert!(!k.contains(&absent.to_string()), "{absent} written by a default report: {k:?}");
        }
        let r = Report {
            localized: true,
            missing_parts: Some("the plant wrote no part of the report".into()),
            unreadable_parts: Some(vec!["plant-0.part".into()]),
            setup: Some(Setup::ByHand { launched: "by hand".into() }),
            latency_ns: Some(PerHop::default()),
            ..Report::default()
        };
        let v = serde_json::to_value(&r).unwrap();
        assert_eq!(v["localized"], true);
        assert_eq!(v["missing_parts"], "the plant wrote no part of the report");
        assert_eq!(v["unreadable_parts"][0], "plant-0.part");
        assert_eq!(v["setup"]["launched"], "by hand");
        let hops: Vec<&String> = v["latency_ns"].as_object().unwrap().keys().collect();
        assert_eq!(hops, ["controller_to_plant", "detector_to_controller", "loop", "plant_to_detector"]);
    }

    #[test]
    fn a_report_reads_back_as_written() {
        let r = Report {
            mode: "realtime".into(),
            messages: Some(PerChannel {
                state: MessageCounts { sent: 5, received: 4, lost: 1 },
                ..PerChannel::default()
            }),
            sequence_gaps: Some(PerChannel { event: 2, ..PerChannel::default() }),
            setup: Some(Setup::Launcher(LauncherSetup {
                cpus: 2,
                wait: "block".into(),
                ..Default::default()
            })),
            gaps: Some(vec![GapRecord { process: "detector".into(), recovered: true, ..Default::default() }]),
            processes: Some(Processes { plant: Some(ProcessSummary::default()), ..Processes::default() }),
            ..Report::default()
        };
        let text = serde_json::to_string(&r).unwrap();
        let back: Report = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        assert!(!r.lossless());
        assert_eq!((r.lost_total(), r.lost_outside_gaps()), (1, 2));
    }
}
