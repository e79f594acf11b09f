//! Replay at recorded speed (`etcosim replay RUN_DIR --at-recorded-speed`):
//! the recorded states go to the *real* detector and controller processes,
//! over the transport the recorded run used, on the schedule the plant
//! published them (its send stamps), so a latency problem seen once can be
//! reproduced; what the processes send back is compared with the recording
//! by the in-process replay's comparison ([`crate::replay::compare`]).
//!
//! The plant is a stand-in on a thread of the `etcosim` process: it does the
//! plant's start-up handshake, sleeps to each state's due instant with the
//! plant's pacing ([`Pacer::wait_until`], an absolute-deadline sleep), takes
//! the verdicts and updates in between, and sends the end marker round the
//! loop. The detector and controller are started by the launcher's
//! [`Supervisor`] as in `etcosim run`, with `--record`, into
//! `RUN_DIR/replay-<n>/` under the run id `<recorded id>-replay-<n>`; the
//! stand-in records what it sent and received there too, so both sides of
//! the comparison, and the latency of both runs, are read from recordings
//! made the same way.
//!
//! **Restarts.** The real detector is one incarnation fed every recorded
//! state, while a restarted detector started afresh (its first sample an
//! event): after the first restart of any process the two runs are not
//! comparable. Only messages up to the last one the first incarnation of
//! the restarted process recorded are compared ([`comparable_until`]), and
//! the verdict says so.

use crate::replay::{Answer, Decide, Decision, ReplayVerdict, Replayed, Window, compare};
use crate::run::{child_argv, validate_child_args};
use crate::supervisor::{ChildSpec, RestartPolicy, Supervisor};
use crate::{Failure, bad_input, output};
use anyhow::{Context, anyhow};
use etcosim_core::MAX_INPUT;
use etcosim_core::closed_loop::Event;
use etcosim_core::report::{LatencySummary, Report, Setup};
use etcosim_core::scenario::Scenario;
use etcosim_core::wire::{
    ControlUpdate, EventSample, FLAG_EVENT, FLAG_HELLO, FLAG_LAST, HopStamps, StateSample, Verdict,
    run_id_hash, unpack,
};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, Receiver, RunId, Sender, Transport, TransportKind, WaitResult, WaitStrategy};
use etcosim_runtime::clocked::{DRAIN_TIMEOUT, LOCKSTEP_PEER_TIMEOUT};
use etcosim_runtime::config::{Mode, PinPlan, ProcessConfig, Role};
use etcosim_runtime::exit::{OverTransport, over_transport};
use etcosim_runtime::flags::{LoopFlags, RtPriority, Toggle};
use etcosim_runtime::latency::LatencyHistogram;
use etcosim_runtime::pacing::Pacer;
use etcosim_runtime::part::Histogram;
use etcosim_runtime::recorder::{self, Direction, RecordedFile, Wire, read_run};
use etcosim_runtime::session::{await_greeting, record_since, send_end, stopping};
use serde::Serialize;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How to set the replay up; what is `None` comes from the recorded run's
/// `setup` in its report.json.
#[derive(Clone, Debug, Default)]
pub struct LiveOptions {
    /// `--transport`.
    pub transport: Option<TransportKind>,
    /// `--wait`.
    pub wait: Option<WaitStrategy>,
    /// `--connect-timeout` (default 10 s).
    pub connect_timeout: Option<Duration>,
}

/// One hop's latency in the recorded run and in the replay.
#[derive(Clone, Debug, Serialize)]
pub struct HopComparison {
    /// `loop`, `plant_to_detector`, `detector_to_controller`, `controller_to_plant`.
    pub hop: String,
    /// The recorded run's, ns.
    pub recorded: LatencySummary,
    /// The replay's, ns.
    pub replayed: LatencySummary,
}

/// How well the stand-in kept the recorded schedule.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Schedule {
    /// States published.
    pub states: u64,
    /// Wake-ups after the next state was already due.
    pub overruns: u64,
    /// Wake-up lateness (woke − due), ns.
    pub lateness_ns: LatencySummary,
    /// The recorded plant's overruns (its report.json), for comparison.
    pub recorded_overruns: Option<u64>,
    /// The recorded plant's wake-up lateness, ns.
    pub recorded_lateness_ns: Option<LatencySummary>,
}

/// What a replay at recorded speed found: the comparison and the latency.
#[derive(Clone, Debug, Serialize)]
pub struct LiveVerdict {
    /// The comparison, as the in-process replay reports it.
    #[serde(flatten)]
    pub verdict: ReplayVerdict,
    /// The replay's run id (`<recorded id>-replay-<n>`).
    pub replay_run_id: String,
    /// Its folder (`RUN_DIR/replay-<n>`), with its recording.
    pub replay_dir: PathBuf,
    /// The transport it used.
    pub transport: String,
    /// The wait strategy it used.
    pub wait: String,
    /// Messages after this simulated time were not compared (restarts), s.
    pub compared_until_s: Option<f64>,
    /// Why not everything was compared.
    pub note: Option<String>,
    /// Per hop: recorded and replayed latency.
    pub latency_ns: Vec<HopComparison>,
    /// The stand-in plant's schedule.
    pub schedule: Schedule,
}

/// Replays the recording `files` of `run_dir` into the real detector and
/// controller processes at recorded speed and compares what they send.
pub fn replay_live(
    run_dir: &Path,
    scenario: &Scenario,
    files: &[RecordedFile],
    window: Window,
    options: &LiveOptions,
) -> Result<LiveVerdict, Failure> {
    let states: Vec<StateSample> = files
        .iter()
        .filter(|f| f.header.role == Role::Plant.name())
        .flat_map(|f| f.records.iter())
        .filter_map(|r| match (r.direction, r.message) {
            (Direction::Sent, Wire::State(s)) if window.to >= s.header.t => Some(s),
            _ => None,
        })
        .collect();
    if states.is_empty() {
        return Err(bad_input(anyhow!(
            "{}: the recording has no states sent by the plant (record/plant-*.rec)",
            run_dir.display()
        )));
    }
    let lockstep = files.iter().any(|f| f.records.iter().any(|r| matches!(r.message, Wire::Verdict(_))));
    let recorded = recorded_report(run_dir);
    let flags = loop_flags(run_dir, recorded.as_ref(), lockstep, options)?;
    let recorded_id = files.first().map_or("run", |f| f.header.run_id.as_str());
    let (run_id, dir) = replay_folder(run_dir, recorded_id)?;
    let scenario_file = run_dir.join("scenario.toml");
    let common = child_argv(&flags, &scenario_file, &run_id, &dir);
    validate_child_args(&common)?;

    let _ = etcosim_ipc::cleanup::cleanup_dead_nodes();
    let _ = etcosim_ipc::shutdown::install_shutdown_handlers();
    // Whatever happens from here on, this run leaves nothing in shared memory.
    let _cleanup = RemoveRun(run_id.clone());
    let config = ProcessConfig {
        run_id: run_id.clone(),
        scenario: scenario.clone(),
        mode: flags.mode,
        out_dir: dir.clone(),
        pin: flags.pin.clone(),
        rt_priority: flags.rt_priority,
        wait: flags.wait_at(scenario.timing.wall_rate_hz()),
        idle_poll: Toggle::Off,
        keep_warm: flags.keep_warm,
        // A recording holds no rehearsals, and a replay sends none.
        rehearse: false,
        transport: flags.transport,
        connect_timeout: Duration::from_secs_f64(flags.connect_timeout.0),
        zenoh: flags.zenoh.clone(),
        hlog_interval: None,
        record: true,
        // The recording already holds what the recorded run's impairment did.
        impair: Default::default(),
        incarnation: 0,
        parent_pid: None,
        grid_phase: None,
    };
    let exe = std::env::current_exe().context("locating the etcosim executable")?;
    let spec = ChildSpec { exe, common, dir: dir.clone() };
    let mut sup = Supervisor::start_roles(spec, RestartPolicy::Never, &[Role::Controller, Role::Detector])?;
    let (stand_in, failure) = std::thread::scope(|scope| {
        let (config, states) = (&config, &states);
        let plant = scope.spawn(move || {
            // The plant's timer slack, pinning and priority, on this thread.
            for w in etcosim_runtime::config::prepare(config, Role::Plant) {
                eprintln!("warning: the stand-in plant: {w}");
            }
            over_transport(config, Role::Plant, StandIn { config, states, lockstep })
        });
        let failure = supervise(&mut sup, || plant.is_finished());
        let stand_in = match plant.join() {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => Err(e.to_string()),
            Err(_) => Err("the stand-in plant panicked".into()),
        };
        (stand_in, failure)
    });
    let failure = failure.or_else(|| wait_for_exit(&mut sup));
    sup.stop_all();
    let schedule = match (failure, stand_in) {
        (Some(e), _) => return Err(Failure::RunFailed(anyhow!("{e} during the replay"))),
        (None, Err(e)) => return Err(Failure::RunFailed(anyhow!("the stand-in plant: {e}"))),
        (None, Ok(s)) => Schedule {
            recorded_overruns: recorded.as_ref().map(|r| r.overruns),
            recorded_lateness_ns: recorded.and_then(|r| r.timer_lateness_ns),
            ..s
        },
    };

    let replayed =
        read_run(&dir).with_context(|| format!("reading the replay's recording in {}", dir.display()))?;
    let cut = comparable_until(files);
    let compared = match &cut {
        Some((t, _)) => Window { to: window.to.min(*t), ..window },
        None => window,
    };
    let verdict = compare(files, compared, &mut LiveSide::new(&replayed, lockstep));
    let (recorded_hops, replayed_hops) = (hop_latencies(files, window), hop_latencies(&replayed, window));
    let latency_ns = recorded_hops
        .into_iter()
        .zip(replayed_hops)
        .map(|((hop, a), (_, b))| HopComparison {
            hop: hop.into(),
            recorded: a.summary(),
            replayed: b.summary(),
        })
        .collect();
    let v = LiveVerdict {
        verdict,
        replay_run_id: run_id.as_str().into(),
        replay_dir: dir.clone(),
        transport: flags.transport.to_string(),
        wait: flags.wait_at(scenario.timing.wall_rate_hz()).to_string(),
        compared_until_s: cut.as_ref().map(|c| c.0),
        note: cut.map(|c| c.1),
        latency_ns,
        schedule,
    };
    output::write_json(&dir.join("replay.json"), &v)?;
    Ok(v)
}

/// Removes a run's shared memory when dropped.
struct RemoveRun(RunId);

impl Drop for RemoveRun {
    fn drop(&mut self) {
        let _ = etcosim_ipc::cleanup::remove_run(&self.0);
    }
}

/// The children's loop flags: the recorded run's transport, wait, pinning and
/// priority (its report.json `setup`) unless given, always `--record`.
fn loop_flags(
    run_dir: &Path,
    recorded: Option<&Report>,
    lockstep: bool,
    options: &LiveOptions,
) -> Result<LoopFlags, Failure> {
    let report_file = run_dir.join("report.json");
    let setup = match recorded.and_then(|r| r.setup.clone()) {
        Some(Setup::Launcher(s)) => Some(s),
        _ => None,
    };
    let field = |what: &str, e: &dyn std::fmt::Display| {
        bad_input(anyhow!("{}: setup.{what}: {e}", report_file.display()))
    };
    let recorded_transport = match setup.as_ref().map(|s| s.transport.parse::<TransportKind>()) {
        Some(Ok(t)) => Some(t),
        Some(Err(e)) => return Err(field("transport", &e)),
        None => None,
    };
    let recorded_wait = match setup.as_ref().map(|s| s.wait.parse::<WaitStrategy>()) {
        Some(Ok(w)) => Some(w),
        Some(Err(e)) => return Err(field("wait", &e)),
        None => None,
    };
    let pin = match setup.as_ref().and_then(|s| s.pin.as_deref()).map(PinPlan::parse) {
        Some(Ok(p)) => Some(p),
        Some(Err(e)) => return Err(field("pin", &e)),
        None => None,
    };
    let transport = options.transport.or(recorded_transport).unwrap_or(TransportKind::Iceoryx2);
    if !transport.crosses_processes() {
        return Err(bad_input(anyhow!(
            "--transport {transport}: the replay needs one that crosses processes"
        )));
    }
    if transport == TransportKind::Zenoh {
        return Err(bad_input(anyhow!(
            "--transport zenoh: the replay at recorded speed runs over iceoryx2 or uds"
        )));
    }
    Ok(LoopFlags {
        realtime_factor: None,
        mode: if lockstep { Mode::Lockstep } else { Mode::Realtime },
        pin,
        // As recorded: a run without SCHED_FIFO replays without it.
        rt_priority: setup.as_ref().and_then(|s| s.rt_priority).map_or(RtPriority::Off, RtPriority::Base),
        wait_flag: Some(options.wait.or(recorded_wait).unwrap_or(WaitStrategy::Block)),
        idle_poll: Toggle::Off,
        keep_warm: setup.as_ref().is_none_or(|s| s.keep_warm),
        rehearse: Toggle::Off,
        transport,
        zenoh: Default::default(),
        connect_timeout: etcosim_runtime::duration::Seconds(
            options.connect_timeout.map_or(10.0, |d| d.as_secs_f64()),
        ),
        hlog_interval: None,
        record: true,
        impair: Vec::new(),
    })
}

/// The recorded run's report.json, if it wrote a readable one (a run whose
/// launcher was killed did not: the replay then uses the default set-up).
fn recorded_report(run_dir: &Path) -> Option<Report> {
    let text = std::fs::read_to_string(run_dir.join("report.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// Makes `run_dir/replay-<n>` (the first free `n`) and the run id
/// `<recorded id>-replay-<n>`, cut at the front to fit a run id (the
/// unique end of the recorded id is kept).
fn replay_folder(run_dir: &Path, recorded_id: &str) -> Result<(RunId, PathBuf), Failure> {
    for n in 1..10_000u32 {
        let dir = run_dir.join(format!("replay-{n}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => {
                let suffix = format!("-replay-{n}");
                let keep = 64usize.saturating_sub(suffix.len());
                let chars: Vec<char> = recorded_id.chars().collect();
                let head: String = chars[chars.len().saturating_sub(keep)..].iter().collect();
                let id = RunId::new(&format!("{}{suffix}", head.trim_start_matches(['-', '_'])))
                    .map_err(|e| bad_input(anyhow!("the recording's run id: {e}")))?;
                return Ok((id, dir));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(anyhow!("creating {}: {e}", dir.display()).into()),
        }
    }
    Err(anyhow!("{}: no free replay-<n> folder", run_dir.display()).into())
}

/// Watches the children while `done()` is false; the first death (or
/// SIGINT/SIGTERM) stops the stand-in and is returned as one line naming it.
fn supervise(sup: &mut Supervisor, done: impl Fn() -> bool) -> Option<String> {
    while !done() {
        if let Some(signal) = etcosim_ipc::shutdown::shutdown_signal() {
            return Some(format!("interrupted by signal {signal}"));
        }
        // They exit successfully only once the end marker reached them
        // (which may be just before the stand-in's thread ends).
        if let Some((role, pid, _, cause)) = sup.exited().into_iter().find(|e| !e.2) {
            etcosim_ipc::shutdown::request_shutdown();
            return Some(format!("the {} process (pid {pid}) {cause}", role.name()));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

/// After the stand-in's end marker: waits (up to 3 s) for the two to exit;
/// one that failed is returned as one line naming it.
fn wait_for_exit(sup: &mut Supervisor) -> Option<String> {
    let deadline = now_ns() + 3_000_000_000;
    loop {
        let exited = sup.exited();
        if let Some((role, pid, _, cause)) = exited.iter().find(|e| !e.2) {
            return Some(format!("the {} process (pid {pid}) {cause}", role.name()));
        }
        if exited.len() == 2 || now_ns() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// When the recording has restarts: the simulated time of the last message
/// the first incarnation of a restarted process recorded (the earliest over
/// the processes), and what that means for the comparison.
pub fn comparable_until(files: &[RecordedFile]) -> Option<(f64, String)> {
    let mut cut: Option<(f64, String)> = None;
    for role in [Role::Plant, Role::Detector, Role::Controller].map(Role::name) {
        let of_role = || files.iter().filter(move |f| f.header.role == role);
        let Some(last) = of_role().map(|f| f.header.incarnation).max().filter(|&i| i > 0) else { continue };
        let t = of_role()
            .filter(|f| f.header.incarnation == 0)
            .flat_map(|f| f.records.iter())
            .map(|r| r.message.header().t)
            .fold(f64::NEG_INFINITY, f64::max);
        if cut.as_ref().is_none_or(|c| t < c.0) {
            let note = format!(
                "the recorded {role} was restarted (incarnations 0 to {last}) and the replayed one runs as one \
                 incarnation: only messages up to t = {t} s (the last its first incarnation recorded) are compared"
            );
            cut = Some((t, note));
        }
    }
    cut
}

/// Per hop, the latency a run's recording shows, measured as the processes
/// measure it (receive stamp − the hop's send stamp), for messages in `window`.
pub fn hop_latencies(files: &[RecordedFile], window: Window) -> Vec<(&'static str, LatencyHistogram)> {
    let mut hops: Vec<(&'static str, LatencyHistogram)> = [
        Histogram::Loop,
        Histogram::PlantToDetector,
        Histogram::DetectorToController,
        Histogram::ControllerToPlant,
    ]
    .map(|h| (h.name(), LatencyHistogram::new()))
    .into();
    for f in files {
        for r in f.records.iter().filter(|r| r.direction == Direction::Received) {
            if !window.contains(r.message.header().t) {
                continue;
            }
            match (f.header.role.as_str(), &r.message) {
                ("plant", Wire::Control(c)) => {
                    record_since(&mut hops[0].1, c.stamps.state_sent_ns, r.at_ns);
                    record_since(&mut hops[3].1, c.stamps.control_sent_ns, r.at_ns);
                }
                ("detector", Wire::State(s)) => record_since(&mut hops[1].1, s.stamps.state_sent_ns, r.at_ns),
                ("controller", Wire::Event(e)) => {
                    record_since(&mut hops[2].1, e.stamps.event_sent_ns, r.at_ns)
                }
                _ => {}
            }
        }
    }
    hops
}

/// The stand-in plant: publishes the recorded states on their recorded
/// schedule and takes what comes back.
struct StandIn<'a> {
    config: &'a ProcessConfig,
    states: &'a [StateSample],
    lockstep: bool,
}

impl OverTransport for StandIn<'_> {
    type Output = Result<Schedule, String>;

    fn run<T: Transport>(self, transport: &T) -> Result<Schedule, String> {
        self.publish(transport).map_err(|e| format!("{e:#}"))
    }
}

impl StandIn<'_> {
    fn publish<T: Transport>(&self, transport: &T) -> anyhow::Result<Schedule> {
        let (cfg, states) = (self.config, self.states);
        let run_hash = run_id_hash(cfg.run_id.as_str());
        let _recording = recorder::start(cfg, Role::Plant)?;
        let mut state_tx = transport.sender::<StateSample>(Channel::State.name())?;
        let mut control_rx = transport.receiver::<ControlUpdate>(Channel::Control.name())?;
        let mut verdict_rx = transport.receiver::<Verdict>(Channel::Verdict.name())?;
        // The plant's handshake: both peers greet before the first state.
        let timeout = cfg.connect_timeout;
        control_rx.wait_connected(1, timeout)?;
        verdict_rx.wait_connected(1, timeout)?;
        state_tx.wait_connected(1, timeout)?;
        await_greeting(&mut verdict_rx, timeout, "detector", cfg.wait, |_| {}).map_err(|e| anyhow!(e))?;
        await_greeting(&mut control_rx, timeout, "controller", cfg.wait, |_| {}).map_err(|e| anyhow!(e))?;

        let start = now_ns() + 2_000_000;
        let first = states[0].stamps.state_sent_ns;
        let due = |i: usize| {
            states.get(i).map_or(u64::MAX, |s| start + s.stamps.state_sent_ns.saturating_sub(first))
        };
        let mut pacer = Pacer::new(start, 1.0);
        for (i, s) in states.iter().enumerate() {
            pacer.wait_until(due(i), due(i + 1));
            if stopping() {
                anyhow::bail!("stopped at tick {}", s.header.tick);
            }
            state_tx.send_with(|m: &mut StateSample| {
                *m = *s;
                m.header.run_id = run_hash;
                m.header.seq = i as u64;
                m.header.flags = 0;
                m.header.incarnation = 0;
                m.stamps = HopStamps { state_sent_ns: now_ns(), ..HopStamps::default() };
                recorder::record_sent(m);
            })?;
            if self.lockstep {
                self.lockstep_reply(&mut verdict_rx, &mut control_rx, run_hash, s.header.tick)?;
            } else {
                // Updates until the next state is due (the last one's come before the end marker).
                let until = due(i + 1).min(now_ns() + 1_000_000_000);
                while i + 1 < states.len() {
                    take_controls(&mut control_rx, run_hash)?;
                    match control_rx.wait(Some(until), cfg.wait)? {
                        WaitResult::Ready => {}
                        WaitResult::DeadlinePassed | WaitResult::Shutdown => break,
                    }
                }
            }
        }
        let last_tick = states.last().map_or(0, |s| s.header.tick);
        send_end(&mut state_tx, run_hash, last_tick + 1)?;
        let deadline = now_ns() + DRAIN_TIMEOUT.as_nanos() as u64;
        while !take_controls(&mut control_rx, run_hash)?.1 {
            match control_rx.wait_ignoring_shutdown(deadline, cfg.wait)? {
                WaitResult::Ready => {}
                _ => anyhow::bail!("the end marker did not come back around the loop"),
            }
        }
        Ok(Schedule {
            states: states.len() as u64,
            overruns: pacer.overruns(),
            lateness_ns: pacer.lateness().summary(),
            ..Schedule::default()
        })
    }

    /// Lockstep: the verdict on `tick` and, on an event, its update.
    fn lockstep_reply(
        &self,
        verdict_rx: &mut impl Receiver<Verdict>,
        control_rx: &mut impl Receiver<ControlUpdate>,
        run_hash: u64,
        tick: u64,
    ) -> anyhow::Result<()> {
        let wait = self.config.wait;
        let deadline = now_ns() + LOCKSTEP_PEER_TIMEOUT.as_nanos() as u64;
        let silent = |what| anyhow!("lockstep: no {what} for tick {tick}");
        let event = loop {
            match verdict_rx.try_receive()? {
                Some(v) if v.header.run_id == run_hash && v.header.flags & (FLAG_HELLO | FLAG_LAST) == 0 => {
                    recorder::record(Direction::Received, now_ns(), &v);
                    if v.header.tick == tick {
                        break v.header.flags & FLAG_EVENT != 0;
                    }
                }
                Some(_) => {}
                None => match verdict_rx.wait(Some(deadline), wait)? {
                    WaitResult::Ready => {}
                    WaitResult::DeadlinePassed => return Err(silent("verdict")),
                    WaitResult::Shutdown => anyhow::bail!("stopped at tick {tick}"),
                },
            }
        };
        while event && take_controls(control_rx, run_hash)?.0 == 0 {
            match control_rx.wait(Some(deadline), wait)? {
                WaitResult::Ready => {}
                WaitResult::DeadlinePassed => return Err(silent("control update")),
                WaitResult::Shutdown => anyhow::bail!("stopped at tick {tick}"),
            }
        }
        Ok(())
    }
}

/// Takes (and records) every waiting control update: how many, and whether
/// the end marker came.
fn take_controls(rx: &mut impl Receiver<ControlUpdate>, run_hash: u64) -> anyhow::Result<(u64, bool)> {
    let mut taken = 0;
    while let Some(c) = rx.try_receive()? {
        let recv = now_ns();
        if c.header.run_id != run_hash || c.header.flags & FLAG_HELLO != 0 {
            continue;
        }
        if c.header.flags & FLAG_LAST != 0 {
            return Ok((taken, true));
        }
        recorder::record(Direction::Received, recv, &c);
        taken += 1;
    }
    Ok((taken, false))
}

/// The replayed side of a replay at recorded speed: what the real
/// processes sent, from the replay's recording, by tick.
struct LiveSide {
    lockstep: bool,
    /// Ticks of the states the replayed detector received.
    states: HashSet<u64>,
    /// Its events, by tick.
    events: HashMap<u64, EventSample>,
    /// Its verdicts as the stand-in received them, by tick (lockstep).
    verdicts: HashMap<u64, bool>,
    /// The controller's updates as the stand-in received them, by the event's tick.
    updates: HashMap<u64, ControlUpdate>,
}

impl LiveSide {
    fn new(replayed: &[RecordedFile], lockstep: bool) -> Self {
        let mut side = LiveSide {
            lockstep,
            states: HashSet::new(),
            events: HashMap::new(),
            verdicts: HashMap::new(),
            updates: HashMap::new(),
        };
        for f in replayed {
            for r in &f.records {
                match (f.header.role.as_str(), r.direction, r.message) {
                    ("detector", Direction::Received, Wire::State(s)) => {
                        side.states.insert(s.header.tick);
                    }
                    ("detector", Direction::Sent, Wire::Event(e)) => {
                        side.events.insert(e.header.tick, e);
                    }
                    ("plant", Direction::Received, Wire::Verdict(v)) => {
                        side.verdicts.insert(v.header.tick, v.header.flags & FLAG_EVENT != 0);
                    }
                    ("plant", Direction::Received, Wire::Control(c)) => {
                        side.updates.insert(c.header.tick, c);
                    }
                    _ => {}
                }
            }
        }
        side
    }
}

impl Replayed for LiveSide {
    fn detector<'a>(&'a mut self, f: &RecordedFile) -> Option<Decide<'a>> {
        // A replacement detector started afresh; the replayed one did not (see the module doc).
        if f.header.incarnation > 0 {
            return None;
        }
        let side = &*self;
        Some(Box::new(move |s: &StateSample| {
            let tick = s.header.tick;
            if !side.states.contains(&tick) {
                return Decision::Lost;
            }
            let event = side.events.get(&tick).map(|e| Event {
                index: e.event_index,
                tick,
                t: e.header.t,
                x: unpack(&e.x, e.n),
            });
            let verdict = if side.lockstep { side.verdicts.get(&tick).copied() } else { None };
            Decision::Decided { event, verdict }
        }))
    }

    fn controller<'a>(&'a mut self, _: &RecordedFile) -> Option<Answer<'a>> {
        let side = &*self;
        Some(Box::new(move |e: &EventSample| {
            side.updates.get(&e.header.tick).map(|c| unpack::<MAX_INPUT>(&c.u, c.m))
        }))
    }
}
