//! The clocked stage: the loop of the process that keeps the loop's clock
//! (the plant), owned here so that the role only says what is its own: a
//! model that advances one tick and fills a state sample.
//!
//! - **realtime**: tick `k` starts at the absolute CLOCK_MONOTONIC deadline
//!   `t0 + k·h/rtf` (see [`crate::pacing`]). Between two deadlines the stage
//!   waits for control updates; one that arrives at wall time `τ` in tick `k`
//!   acts from `t_k + (τ − deadline_k)·rtf` on (the model splits the step
//!   there), so the real actuation delay acts on the plant as it would on
//!   hardware. A tick whose work starts after the next deadline is an
//!   overrun: counted, and the next tick runs at once to catch up.
//! - **lockstep**: no clock; after each sample the stage waits for the
//!   detector's verdict and, on an event, for the update, which then acts
//!   from that very tick. This is exactly what `etcosim sim` computes.
//!
//! | stage        | who     | what                                                          |
//! |--------------|---------|---------------------------------------------------------------|
//! | `new`        | role    | builds the model, opens its records                           |
//! | connect      | runtime | opens the state port and both inputs, awaits the greetings    |
//! | resume       | runtime → `resume` | after a restart: the checkpoint's tick and grid, the model brought up to the tick due now |
//! | tick         | runtime → `advance` | waits for the deadline, integrates with the updates of the last tick |
//! | bookkeeping  | runtime | divergence, checkpoint (`save`), usage, live counters and histograms, interval log |
//! | `record`     | role    | the role's records of the tick, before the state goes out     |
//! | publish      | runtime → `fill` | the state sample, stamped                            |
//! | updates      | runtime | until the next deadline (realtime) or the verdict (lockstep): filter, sequence, loop and hop latency, `plant-controls.csv` |
//! | `stop`       | runtime, role | end marker round the loop, drain, the part              |
//!
//! The latency breakdown ([`crate::breakdown`]): a tick is the plant's
//! "read" (stamped when its work starts, after the timer), the state's
//! publish is its "computed"; an update is "woken" when the wait for it
//! returned (or the tick's publish or the previous update ended) and "read"
//! when taken. getrusage(RUSAGE_THREAD) is read once a tick, after the
//! state's publish: the window since the previous one holds the wait for
//! updates, their handling, the timer and this tick's work; a tick whose
//! window took an update (and whose work applied it) is an event tick.
//!
//! Where later features plug in: the state goes out through a [`Port`]
//! (recording: issue 19), every update passes [`Clock::drain_controls`],
//! and the transport is a type parameter.

use crate::breakdown::{self, HopBreakdown, Stamped, ThreadUsage, TickUsage};
use crate::clock_sync::{self, on_sender_clock, shifted};
use crate::config::{Mode, ProcessConfig, Role};
use crate::exit::ProcessRun;
use crate::impair;
use crate::interval_log::IntervalLog;
use crate::latency::{LatencyHistogram, SmallCounts};
use crate::live::{Checkpoint, Counter, LiveCounters, PlantCheckpoint};
use crate::pacing::Pacer;
use crate::part::{Histogram, PlantFigures, ProcessPart, RoleFigures, StoredHistogram};
use crate::predict::Poller;
use crate::recorder::{self, Direction};
use crate::records::{PLANT_CONTROLS_HEADER, RecordWriter, write_vector};
use crate::session::{Inbox, await_greeting, counts, record_since, stopping};
use crate::stage::{Port, StageError};
use crate::usage;
use etcosim_core::impair::{EventPath, HeldUpdates};
use etcosim_core::report::Divergence;
use etcosim_core::wire::{
    ControlUpdate, FLAG_EVENT, FLAG_HELLO, FLAG_LAST, FLAG_REHEARSAL, Message, StateSample, Verdict,
};
use etcosim_core::{Input, MAX_INPUT};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, IpcError, PollWindow, Receiver, Transport, WaitResult};
use std::io::Write;
use std::time::Duration;

/// How long the plant waits, in lockstep, for a verdict or an update before
/// it declares the peer silent.
pub const LOCKSTEP_PEER_TIMEOUT: Duration = Duration::from_secs(5);

/// How long the plant waits for the end-of-run marker to come back around the loop.
pub const DRAIN_TIMEOUT: Duration = Duration::from_secs(2);

/// The model a clocked stage advances: the role's part of [`run_clocked`].
pub trait Clocked: Sized {
    /// Builds the model and opens the role's records (the run folder exists).
    fn new(config: &ProcessConfig) -> Result<Self, StageError>;
    /// The tick the model is at.
    fn tick(&self) -> u64;
    /// The model's simulated time.
    fn time(&self) -> f64;
    /// Whether the state is still finite.
    fn finite(&self) -> bool;
    /// Integrates one tick; the input switches at each `(fraction of the tick, u)`.
    fn advance(&mut self, switches: &[(f64, Input)]);
    /// Continues from a predecessor's checkpoint and integrates with the
    /// held input up to tick `due` (those ticks are stale).
    fn resume(&mut self, ck: &PlantCheckpoint, due: u64);
    /// Writes the model's share of the checkpoint: tick, state, input, energies.
    fn save(&self, ck: &mut PlantCheckpoint);
    /// Fills the payload of the state sample (the runtime sets header and stamps).
    fn fill(&self, m: &mut StateSample);
    /// The role's records of tick `k`, written before its state goes out.
    fn record(&mut self, k: u64) -> std::io::Result<()>;
    /// The records of the end of the run (after the last tick's interval).
    fn record_end(&mut self) -> std::io::Result<()>;
    /// Once a second, before the state goes out.
    fn idle(&mut self) {}
    /// After the loop: flushes the records and fills in where the model
    /// ended (`end`, `inputs`) in the figures the runtime measured.
    fn stop(&mut self, figures: &mut PlantFigures);
}

/// Runs the clocked stage `C` over `transport` for the scenario's duration
/// and returns its part of the report.
pub fn run_clocked<T: Transport, C: Clocked>(
    config: &ProcessConfig,
    transport: &T,
) -> ProcessRun<StageError> {
    ProcessRun::complete(Role::Plant, config.incarnation, |part| {
        part.run_id = config.run_id.as_str().to_string();
        part.mode = config.mode.name().to_string();
        let _impair = impair::scope(config);
        let mut clock = Clock::<T, C>::new(config, transport, part)?;
        let _recording = recorder::start(config, Role::Plant)?;
        let result = clock.run();
        clock.finish(&result);
        recorder::finish_into(clock.part);
        result
    })
}

/// Everything the clocked stage holds.
struct Clock<'c, 'p, T: Transport, C> {
    config: &'c ProcessConfig,
    transport: &'c T,
    /// What the plant adds to its own instants to put them on the
    /// controller's clock ([`clock_sync::shift_ns`]; 0 on one clock).
    clock_shift: i64,
    part: &'p mut ProcessPart,
    run_hash: u64,
    model: C,
    state: Port<T, StateSample>,
    control_rx: T::Receiver<ControlUpdate>,
    verdict_rx: T::Receiver<Verdict>,
    control_in: Inbox,
    verdict_in: Inbox,
    loop_latency: LatencyHistogram,
    controller_to_plant: LatencyHistogram,
    /// The realtime deadline grid (unused in lockstep, which has no clock).
    pacer: Pacer,
    actuation_delay: SmallCounts,
    controls: RecordWriter,
    hlog: Option<IntervalLog<std::io::BufWriter<std::fs::File>>>,
    /// Input switches of the current tick: (fraction of the tick, u).
    switches: Vec<(f64, Input)>,
    stale_ticks: u64,
    /// Event index of the update being held (`u64::MAX`: none yet).
    held_event: u64,
    live: LiveCounters,
    checkpoint: Checkpoint,
    /// CLOCK_MONOTONIC ns of tick 0's deadline.
    start_ns: u64,
    /// Lockstep with `--impair`: which updates come and in how many ticks,
    /// and those on their way.
    path: Option<EventPath>,
    held: HeldUpdates<Input>,
    /// The stages of the controller → plant hop.
    stages: HopBreakdown,
    /// getrusage of the ticks, event and quiet.
    tick_usage: TickUsage,
    /// getrusage after the last tick's publish, and the updates taken since.
    tick_used: ThreadUsage,
    tick_updates: u64,
    /// When the wait for updates last returned (or the last handling ended).
    woken: u64,
    /// `--wait predictive`: the poll for a reply right after each publish.
    poller: Option<Poller>,
}

impl<'c, 'p, T: Transport, C: Clocked> Clock<'c, 'p, T, C> {
    fn new(
        config: &'c ProcessConfig,
        transport: &'c T,
        part: &'p mut ProcessPart,
    ) -> Result<Self, StageError> {
        let s = &config.scenario;
        std::fs::create_dir_all(&config.out_dir)?;
        // Started by hand, the processes have no launcher to record the
        // scenario: the plant does, so `etcosim report DIR` can merge the run.
        let scenario_file = config.out_dir.join("scenario.toml");
        if !scenario_file.exists() {
            std::fs::write(&scenario_file, s.to_toml())?;
        }
        let hlog = match config.hlog_interval {
            Some(every) => Some(IntervalLog::open(
                &config.out_dir.join("loop.hlog"),
                "loop latency (state published → update applied at the plant)",
                every,
                now_ns(),
            )?),
            None => None,
        };
        Ok(Self {
            config,
            transport,
            clock_shift: 0,
            part,
            run_hash: etcosim_core::wire::run_id_hash(config.run_id.as_str()),
            model: C::new(config)?,
            state: Port::open(transport, Channel::State, Counter::StateSent)?,
            control_rx: transport.receiver(Channel::Control.name())?,
            verdict_rx: transport.receiver(Channel::Verdict.name())?,
            control_in: Inbox::default(),
            verdict_in: Inbox::default(),
            loop_latency: LatencyHistogram::new(),
            controller_to_plant: LatencyHistogram::new(),
            pacer: Pacer::new(0, s.timing.h() * 1e9 / s.timing.realtime_factor),
            actuation_delay: SmallCounts::new(),
            controls: RecordWriter::open(&config.out_dir.join("plant-controls.csv"), PLANT_CONTROLS_HEADER)?,
            hlog,
            switches: Vec::with_capacity(16),
            stale_ticks: 0,
            held_event: u64::MAX,
            live: LiveCounters::create(&config.out_dir, Role::Plant.name(), config.incarnation)?,
            checkpoint: Checkpoint::open(&config.out_dir)?,
            start_ns: 0,
            path: (config.mode == Mode::Lockstep && config.impair.is_active())
                .then(|| EventPath::new(config.impair, s.timing.h())),
            held: HeldUpdates::default(),
            stages: HopBreakdown::default(),
            tick_usage: TickUsage::default(),
            tick_used: ThreadUsage::default(),
            tick_updates: 0,
            woken: 0,
            poller: Poller::for_config(config),
        })
    }

    /// Start-up handshake: the detector greets on the verdict channel once it
    /// reaches the controller, the controller greets on the control channel
    /// once it reaches us; and our state sender must reach the detector.
    fn handshake(&mut self) -> Result<(), StageError> {
        let timeout = self.config.connect_timeout;
        let wait = self.config.wait;
        let startup = |e: IpcError| StageError::Startup(e.to_string());
        // Receivers connect to their senders in `wait_connected` (iceoryx2
        // drops what a sender published before the receiver connected).
        self.control_rx.wait_connected(1, timeout).map_err(startup)?;
        self.time_controller_clock();
        self.verdict_rx.wait_connected(1, timeout).map_err(startup)?;
        self.state.wait_connected(1, timeout).map_err(startup)?;
        await_greeting(&mut self.verdict_rx, timeout, "detector", wait, |_| {})
            .map_err(StageError::Startup)?;
        await_greeting(&mut self.control_rx, timeout, "controller", wait, |_| {})
            .map_err(StageError::Startup)?;
        tracing::info!("detector and controller greeted; the ticks start in 2 ms");
        Ok(())
    }

    fn run(&mut self) -> Result<(), StageError> {
        let ticks = self.config.scenario.timing.ticks();
        let period = self.pacer.grid().period_ns;
        let realtime = self.config.mode == Mode::Realtime;
        // A restarted plant resumes where its predecessor's checkpoint left off,
        // on the same deadline grid; a first start greets its peers.
        let resumed = if self.config.incarnation > 0 && realtime { self.checkpoint.read() } else { None };
        let first_tick = match resumed {
            Some(ck) => {
                self.reconnect()?;
                self.start_ns = ck.start_ns;
                self.resume_from(&ck, period, ticks)
            }
            None => {
                self.handshake()?;
                self.start_ns = now_ns() + 2_000_000;
                if let Some(phase) = self.config.grid_phase {
                    // A fleet's plants share one grid: multiples of the period, offset by the phase.
                    let base = (self.start_ns as f64 / period).ceil() * period;
                    self.start_ns = (base + phase * period) as u64;
                }
                0
            }
        };
        let start = self.start_ns;
        self.pacer.start_at(start);
        let per_second = ((1.0e9 / period).round() as u64).max(1);
        let rss_every = (ticks / 600).max(per_second);
        self.part.started_ns = now_ns().max(start);
        self.live.set(Counter::StartedNs, self.part.started_ns);

        self.tick_used = ThreadUsage::now();
        for k in first_tick..ticks {
            if realtime {
                // Usually the wait for updates already ran up to this deadline;
                // only sleep for what is left. Catching up after a stall, the
                // pacer lets the detector (same core, possibly the same
                // priority) take what is queued.
                self.pacer.wait_for_tick(k);
            }
            if stopping() {
                return Err(StageError::InterruptedAt { tick: k });
            }
            let tick_start = now_ns();
            breakdown::begin_handling(tick_start);
            // The control rows a burst left buffered wait at most a tick more.
            self.controls.flush_due(tick_start)?;
            if k > first_tick {
                self.model.advance(&self.switches);
                self.switches.clear();
            }
            if !self.model.finite() {
                return Err(StageError::Diverged { tick: k, t: self.model.time() });
            }
            self.save_checkpoint(start, period);
            // Everything else of the tick is done before the state goes out: with
            // the three on one core, work after the send delays the detector.
            let controller_gone = realtime && self.control_rx.sender_count().unwrap_or(0) == 0;
            self.model.record(k)?;
            if k % rss_every == 0 {
                let t = (now_ns().saturating_sub(start)) as f64 * 1e-9;
                let rss = usage::rss_kib().unwrap_or(0);
                self.part.rss_samples.push((t, rss));
                self.live.record_usage(now_ns(), rss);
            } else if k % per_second == 0 {
                // CPU time once a second even when memory is sampled less
                // often: what a kill -9 leaves of this incarnation's usage.
                self.live.record_cpu(now_ns());
            }
            if let Some(log) = &mut self.hlog {
                let _ = log.maybe_flush(tick_start, &mut self.loop_latency)?;
            }
            if k % per_second == 0 {
                breakdown::fold_sends();
                self.store_live_histograms();
                recorder::hand_off();
                self.model.idle();
            }
            self.publish_counters(k);
            let reached = self.publish_state(k)?;
            let used = ThreadUsage::now();
            self.tick_usage.add(self.tick_updates > 0, used.since(self.tick_used));
            self.tick_used = used;
            self.tick_updates = 0;
            self.woken = now_ns();
            // The loop is broken while the detector or the controller is down:
            // the plant holds u and counts the tick as stale.
            if (reached == 0 && !self.state.dropped_last()) || controller_gone {
                self.stale_ticks += 1;
            }
            if realtime {
                self.collect_updates(k)?;
                self.note_greetings()?;
            } else {
                self.lockstep_reply(k)?;
            }
        }
        // The last tick's interval, so the run ends at t = duration.
        self.model.advance(&self.switches);
        self.switches.clear();
        self.model.record_end()?;
        Ok(())
    }

    /// After a restart: the detector and controller are still there; just connect.
    fn reconnect(&mut self) -> Result<(), StageError> {
        let startup = |e: IpcError| StageError::Startup(e.to_string());
        let t = self.config.connect_timeout;
        self.control_rx.wait_connected(1, t).map_err(startup)?;
        self.time_controller_clock();
        self.state.wait_connected(1, t).map_err(startup)?;
        Ok(())
    }

    /// Estimates the controller's clock offset (across hosts; nothing on one
    /// host's transports), which the controller → plant hop is corrected by.
    fn time_controller_clock(&mut self) {
        self.part.clock = clock_sync::measure(self.transport, Role::Controller, self.config.connect_timeout);
        self.clock_shift = clock_sync::shift_ns(self.part.clock.as_ref());
    }

    /// Continues from a checkpoint: the physical plant kept moving with the
    /// held input while the process was down, so the model is brought up to
    /// the tick that is due now (those ticks are stale), which is returned.
    fn resume_from(&mut self, ck: &PlantCheckpoint, period: f64, ticks: u64) -> u64 {
        let due = ((now_ns().saturating_sub(ck.start_ns)) as f64 / period).ceil() as u64 + 1;
        let due = due.clamp(ck.tick, ticks);
        self.model.resume(ck, due);
        self.stale_ticks += due - ck.tick;
        self.held_event = ck.held_event;
        self.part.notes.push((
            now_ns(),
            format!(
                "plant (incarnation {}) resumed at tick {due} from the checkpoint of tick {}",
                self.config.incarnation, ck.tick
            ),
        ));
        due
    }

    fn save_checkpoint(&self, start_ns: u64, period_ns: f64) {
        let mut ck = PlantCheckpoint {
            tick: 0,
            x: etcosim_core::State::zeros(),
            u: Input::zeros(),
            z_energy: 0.0,
            w_energy: 0.0,
            start_ns,
            period_ns,
            incarnation: self.config.incarnation,
            held_event: self.held_event,
        };
        self.model.save(&mut ck);
        self.checkpoint.write(&ck);
    }

    fn publish_counters(&self, ticks: u64) {
        let l = &self.live;
        l.set(Counter::Ticks, ticks);
        l.set(Counter::UpdatedNs, now_ns());
        l.set(Counter::StateSent, self.state.sent());
        l.set(Counter::ControlReceived, self.control_in.received());
        l.set(Counter::VerdictReceived, self.verdict_in.received());
        l.set(Counter::StaleTicks, self.stale_ticks);
        l.set(Counter::Overruns, self.pacer.overruns());
        l.set(Counter::SequenceGaps, self.control_in.gaps());
    }

    /// Realtime: a restarted detector greets on the verdict channel; note when.
    fn note_greetings(&mut self) -> Result<(), StageError> {
        while let Some(v) = self.verdict_rx.try_receive()? {
            if v.header.run_id == self.run_hash && v.header.flags & FLAG_HELLO != 0 {
                self.part
                    .notes
                    .push((now_ns(), format!("detector (incarnation {}) greeted", v.header.incarnation)));
            }
        }
        Ok(())
    }

    /// Publishes `x(t_k)`; returns how many receivers it reached.
    #[inline]
    fn publish_state(&mut self, k: u64) -> Result<usize, StageError> {
        let (run_hash, t, incarnation) = (self.run_hash, self.model.time(), self.config.incarnation);
        let applied = self.held_event;
        let model = &self.model;
        Ok(self.state.publish(&self.live, |m: &mut StateSample, seq| {
            m.header.run_id = run_hash;
            m.header.seq = seq;
            m.header.tick = k;
            m.header.t = t;
            m.header.incarnation = incarnation;
            model.fill(m);
            m.applied_event = applied;
            m.stamps.state_sent_ns = now_ns();
        })?)
    }

    /// Realtime: takes control updates, each acting from the instant it
    /// arrived inside tick `k`, until tick `k + 1` is due.
    fn collect_updates(&mut self, k: u64) -> Result<(), StageError> {
        let grid = self.pacer.grid();
        let until = grid.deadline(k + 1);
        // `--wait predictive`: a reply, if the state makes an event, comes
        // within a few hops of the publish that just happened: poll for it there.
        let mut aimed = self.poller.as_ref().map(|p| {
            let published = now_ns();
            PollWindow { from_ns: published, until_ns: published + p.window_ns() }
        });
        loop {
            self.drain_controls(k, |recv| grid.fraction_of_tick(k, recv))?;
            // States held back by `--impair` leave when due: the wait ends then.
            // `woken` is the latest clock read (the publish, or the last wait's
            // return): close enough for the pump, and one read fewer a tick.
            let wake = self.state.pump(self.woken)?.map_or(until, |due| due.min(until));
            let waited = match (aimed.take(), &mut self.poller) {
                (Some(w), Some(p)) => p.wait_in(&mut self.control_rx, w, Some(wake))?,
                _ => self.control_rx.wait(Some(wake), self.config.wait)?,
            };
            self.woken = now_ns();
            match waited {
                WaitResult::Ready => continue,
                WaitResult::DeadlinePassed if wake < until => continue,
                WaitResult::DeadlinePassed | WaitResult::Shutdown => return Ok(()),
            }
        }
    }

    /// Lockstep: waits for the verdict on tick `k` and, on an event, for its update.
    fn lockstep_reply(&mut self, k: u64) -> Result<(), StageError> {
        let timeout = LOCKSTEP_PEER_TIMEOUT;
        let deadline = now_ns() + timeout.as_nanos() as u64;
        let silent = |what| StageError::PeerSilent { what, tick: k, secs: timeout.as_secs() };
        if self.path.is_some() {
            // `--impair`: updates due now act from this tick, older events first;
            // a state dropped on purpose gets no verdict.
            let switches = &mut self.switches;
            self.held.take_due(k, |u| switches.push((0.0, u)));
            if self.state.dropped_last() {
                return Ok(());
            }
        }
        let event = loop {
            match self.verdict_rx.try_receive()? {
                Some(v) if v.header.run_id == self.run_hash && v.is_data() => {
                    recorder::record(Direction::Received, now_ns(), &v);
                    self.verdict_in.accept_from(v.header.incarnation, v.header.seq);
                    if v.header.tick == k {
                        break v.header.flags & FLAG_EVENT != 0;
                    }
                }
                Some(_) => {}
                None => match self.verdict_rx.wait(Some(deadline), self.config.wait)? {
                    WaitResult::Ready => {}
                    WaitResult::DeadlinePassed => return Err(silent("verdict")),
                    WaitResult::Shutdown => return Err(StageError::InterruptedAt { tick: k }),
                },
            }
        };
        if !event {
            return Ok(());
        }
        // `--impair`: no update comes when its event or itself was dropped; else it acts `ticks` on.
        let ticks = match self.path.as_mut().map(|p| p.next_event(k)) {
            Some(None) => return Ok(()),
            Some(Some(due)) => due - k,
            None => 0,
        };
        let before = self.control_in.received();
        let pending = self.switches.len();
        loop {
            self.drain_controls(k, |_| 0.0)?;
            if self.control_in.received() > before {
                if ticks > 0 {
                    for (_, u) in self.switches.drain(pending..) {
                        self.held.hold(k + ticks, self.held_event, u);
                    }
                }
                return Ok(());
            }
            let waited = self.control_rx.wait(Some(deadline), self.config.wait)?;
            self.woken = now_ns();
            match waited {
                WaitResult::Ready => {}
                WaitResult::DeadlinePassed => return Err(silent("control update")),
                WaitResult::Shutdown => return Err(StageError::InterruptedAt { tick: k }),
            }
        }
    }

    /// Takes every waiting control update; `fraction(recv_ns)` says where in
    /// tick `k` each one acts.
    fn drain_controls(&mut self, k: u64, fraction: impl Fn(u64) -> f64) -> Result<(), StageError> {
        while let Some(c) = self.control_rx.try_receive()? {
            let recv = now_ns();
            if c.header.run_id != self.run_hash {
                continue;
            }
            if c.header.flags & FLAG_HELLO != 0 {
                self.part
                    .notes
                    .push((recv, format!("controller (incarnation {}) greeted", c.header.incarnation)));
                continue;
            }
            if c.header.flags & FLAG_LAST != 0 {
                continue;
            }
            let shift = self.clock_shift;
            if let Some(p) = &mut self.poller {
                // How long after the state's publish its reply (or a
                // rehearsal's answer, which comes when a reply would) was
                // sent: the reply window's length is learnt from it.
                p.observe_reply(c.stamps.state_sent_ns, shifted(c.stamps.control_sent_ns, -shift));
            }
            if c.header.flags & FLAG_REHEARSAL != 0 {
                // `--rehearse`: the answer to a quiet tick, taken (so that the
                // path of a real one stays warm) and dropped.
                self.woken = now_ns();
                continue;
            }
            let read = on_sender_clock(recv, c.stamps.control_sent_ns, shift);
            self.stages.record(c.stage(), c.stamps.control_sent_ns, shifted(self.woken, shift), read);
            self.control_in.accept_from(c.header.incarnation, c.header.seq);
            recorder::record(Direction::Received, recv, &c);
            self.held_event = c.event_index;
            let f = fraction(recv);
            let mut u = Input::zeros();
            let m = (c.m as usize).min(MAX_INPUT);
            u.as_mut_slice()[..m].copy_from_slice(&c.u[..m]);
            self.switches.push((f, u));
            record_since(&mut self.loop_latency, c.stamps.state_sent_ns, recv);
            record_since(&mut self.controller_to_plant, c.stamps.control_sent_ns, read);
            self.actuation_delay.record(k.saturating_sub(c.header.tick));
            self.write_control_row(&c, k, f, recv)?;
            self.tick_updates += 1;
            self.woken = now_ns();
        }
        Ok(())
    }

    fn write_control_row(&mut self, c: &ControlUpdate, k: u64, f: f64, recv: u64) -> std::io::Result<()> {
        let s = &c.stamps;
        let w = self.controls.row();
        write!(
            w,
            "{},{},{},{},{:?},{},{},{},{},{},{},",
            c.detector_incarnation,
            c.event_index,
            c.header.tick,
            k,
            f,
            s.state_sent_ns,
            s.state_received_ns,
            s.event_sent_ns,
            s.event_received_ns,
            s.control_sent_ns,
            recv
        )?;
        write_vector(w, &c.u[..(c.m as usize).min(MAX_INPUT)])?;
        writeln!(w)?;
        // Written out at once after a quiet stretch; a burst (an event every
        // tick at 20 kHz) shares one write a millisecond. A kill -9 loses
        // at most the rows of about the last millisecond.
        self.controls.flush_due(recv)
    }

    /// Sends the end marker round the loop, drains what is still in flight,
    /// and fills in the part.
    fn finish(&mut self, result: &Result<(), StageError>) {
        let k = self.model.tick();
        self.state.send_end_at(self.run_hash, k);
        // On SIGINT/SIGTERM everything must be down within a second: drain briefly.
        let drain = if stopping() { Duration::from_millis(250) } else { DRAIN_TIMEOUT };
        let deadline = now_ns() + drain.as_nanos() as u64;
        'drain: loop {
            while let Ok(Some(c)) = self.control_rx.try_receive() {
                if c.header.run_id == self.run_hash && c.header.flags & FLAG_LAST != 0 {
                    break 'drain;
                }
                if c.header.run_id == self.run_hash && c.is_data() {
                    let recv = now_ns();
                    self.control_in.accept_from(c.header.incarnation, c.header.seq);
                    recorder::record(Direction::Received, recv, &c);
                    record_since(&mut self.loop_latency, c.stamps.state_sent_ns, recv);
                    let on_their_clock = on_sender_clock(recv, c.stamps.control_sent_ns, self.clock_shift);
                    record_since(&mut self.controller_to_plant, c.stamps.control_sent_ns, on_their_clock);
                    let _ = self.write_control_row(&c, k, 1.0, recv);
                }
            }
            match self.control_rx.wait_ignoring_shutdown(deadline, self.config.wait) {
                Ok(WaitResult::Ready) => {}
                _ => {
                    self.part
                        .notes
                        .push((now_ns(), "the end marker did not come back around the loop".into()));
                    break;
                }
            }
        }
        let _ = self.controls.flush();
        self.publish_counters(k);
        if let Some(log) = &mut self.hlog {
            let _ = log.flush_now(now_ns(), &mut self.loop_latency);
        }
        let diverged = match result {
            Err(StageError::Diverged { tick, t }) => Some(Divergence { tick: *tick, t: *t }),
            _ => None,
        };
        let mut figures = PlantFigures {
            ticks: k,
            overruns: self.pacer.overruns(),
            stale_ticks: self.stale_ticks,
            state: self.state.counts(),
            control: counts(None, Some(&self.control_in)),
            verdict: counts(None, Some(&self.verdict_in)),
            state_unreceived: self.state.unreceived(),
            loop_latency: StoredHistogram::of(&self.loop_latency_total()),
            controller_to_plant: StoredHistogram::of(&self.controller_to_plant),
            timer_lateness: StoredHistogram::of(self.pacer.lateness()),
            actuation_delay_ticks: self.actuation_delay.buckets(),
            diverged,
            end: None,
            inputs: 0,
        };
        self.model.stop(&mut figures);
        self.part.figures = RoleFigures::Plant(figures);
        self.part.breakdown = Some(self.stages.figures());
        self.part.sends = Some(StoredHistogram::of(&breakdown::sends()));
        self.part.tick_usage = Some(self.tick_usage.figures());
        self.part.poll = self.poller.as_ref().map(|p| p.figures());
    }

    /// Stores the histograms in the live file, where a kill cannot take
    /// them, with the control updates they cover (once a second).
    fn store_live_histograms(&self) {
        let loop_total = self.loop_latency_total();
        self.live.store_histograms(
            self.control_in.received(),
            &[
                (Histogram::Loop.name(), &loop_total),
                (Histogram::ControllerToPlant.name(), &self.controller_to_plant),
                (Histogram::TimerLateness.name(), self.pacer.lateness()),
            ],
        );
    }

    /// The loop histogram of the whole run (the interval log resets its own copy).
    fn loop_latency_total(&self) -> LatencyHistogram {
        match &self.hlog {
            Some(log) => {
                let mut total = log.total().clone();
                total.add(&self.loop_latency);
                total
            }
            None => self.loop_latency.clone(),
        }
    }
}
