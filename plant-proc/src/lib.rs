//! # plant-proc: the master clock
//!
//! The plant integrates `ẋ = f(x, u, w)` one tick at a time with the held
//! control (zero-order hold), publishes a [`StateSample`] per tick and takes in
//! the controller's [`ControlUpdate`]s.
//!
//! - **realtime**: tick `k` starts at the absolute CLOCK_MONOTONIC deadline
//!   `t0 + k·h/rtf` (`clock_nanosleep` with `TIMER_ABSTIME`: no drift). Between
//!   two deadlines the plant waits for control updates; one that arrives at
//!   wall time `τ` in tick `k` acts from `t_k + (τ − deadline_k)·rtf` on (the
//!   plant splits the step there), so the real actuation delay acts on the
//!   plant as it would on hardware. A tick whose work starts after the next
//!   deadline is an overrun: counted, and the next tick runs at once to catch
//!   up (the deadlines stay on the grid).
//! - **lockstep**: no clock; after each sample the plant waits for the
//!   detector's verdict and, on an event, for the update, which then acts from
//!   that very tick. This is exactly what `etcosim sim` computes, bit for bit.
//!
//! The integration itself is [`etcosim_core::closed_loop::PlantStep`], the same
//! code `sim` runs.

use etcosim_core::closed_loop::PlantStep;
use etcosim_core::plant::Plant as _;
use etcosim_core::report::write_trajectory_row;
use etcosim_core::wire::{
    ControlUpdate, FLAG_EVENT, FLAG_HELLO, FLAG_LAST, Message, StateSample, Verdict, pack, run_id_hash,
};
use etcosim_core::{Input, MAX_INPUT};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, IpcError, Receiver, Sender, Transport, WaitResult};
use etcosim_runtime::config::{Mode, ProcessConfig, Role};
use etcosim_runtime::exit::{Process, ProcessRun};
use etcosim_runtime::latency::{LatencyHistogram, SmallCounts};
use etcosim_runtime::live::{Checkpoint, Counter, LiveCounters, PlantCheckpoint};
use etcosim_runtime::pacing::Pacer;
use etcosim_runtime::part::ProcessPart;
use etcosim_runtime::records::{PLANT_CONTROLS_HEADER, RecordWriter, write_vector};
use etcosim_runtime::session::{Inbox, Outbox, await_greeting, counts, record_since, send_end, stopping};
use etcosim_runtime::usage;
use std::io::Write;
use std::time::Duration;

/// How long the plant waits, in lockstep, for a verdict or an update before
/// it declares the peer silent.
pub const LOCKSTEP_PEER_TIMEOUT: Duration = Duration::from_secs(5);

/// How long the plant waits for the end-of-run marker to come back around the loop.
pub const DRAIN_TIMEOUT: Duration = Duration::from_secs(2);

/// Why the plant stopped early.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error("writing the plant's records: {0}")]
    Io(#[from] std::io::Error),
    /// The other processes did not show up.
    #[error("start-up: {0}")]
    Startup(String),
    /// The state stopped being finite.
    #[error("the plant state stopped being finite at tick {tick} (t = {t} s)")]
    Diverged {
        /// The tick.
        tick: u64,
        /// Its time.
        t: f64,
    },
    /// A peer went silent in lockstep.
    #[error("lockstep: no {what} for tick {tick} within {secs} s")]
    PeerSilent {
        /// What was awaited.
        what: &'static str,
        /// The tick.
        tick: u64,
        /// The timeout.
        secs: u64,
    },
    /// SIGINT/SIGTERM.
    #[error("stopped by a signal at tick {tick}")]
    Interrupted {
        /// The tick.
        tick: u64,
    },
}

/// The plant process.
pub struct Plant;

impl Process for Plant {
    const ROLE: Role = Role::Plant;
    type Error = PlantError;
    fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ProcessRun<PlantError> {
        match PlantLoop::new(config, transport) {
            Ok(mut l) => {
                let result = l.run();
                let part = l.finish(&result);
                ProcessRun { part, result }
            }
            Err(e) => ProcessRun::failed(Role::Plant, config.incarnation, e),
        }
    }
}

/// Everything the plant's loop holds.
struct PlantLoop<'c, T: Transport> {
    config: &'c ProcessConfig,
    run_hash: u64,
    plant: PlantStep,
    m: usize,
    state_tx: T::Sender<StateSample>,
    control_rx: T::Receiver<ControlUpdate>,
    verdict_rx: T::Receiver<Verdict>,
    state_out: Outbox,
    control_in: Inbox,
    verdict_in: Inbox,
    loop_latency: LatencyHistogram,
    controller_to_plant: LatencyHistogram,
    /// The realtime deadline grid (unused in lockstep, which has no clock).
    pacer: Pacer,
    actuation_delay: SmallCounts,
    controls: RecordWriter,
    trajectory: RecordWriter,
    hlog: Option<IntervalLog>,
    /// Input switches of the current tick: (fraction of the tick, u).
    switches: Vec<(f64, Input)>,
    stale_ticks: u64,
    /// Event index of the update being held (`u64::MAX`: none yet).
    held_event: u64,
    live: LiveCounters,
    checkpoint: Checkpoint,
    part: ProcessPart,
}

impl<'c, T: Transport> PlantLoop<'c, T> {
    fn new(config: &'c ProcessConfig, transport: &T) -> Result<Self, PlantError> {
        let s = &config.scenario;
        let model = s.loop_model();
        let plant =
            PlantStep::new(model.plant, model.disturbance, s.x0_state(), s.timing.h(), s.timing.substeps);
        std::fs::create_dir_all(&config.out_dir)?;
        // Started by hand, the processes have no launcher to record the
        // scenario: the plant does, so `etcosim report DIR` can merge the run.
        let scenario_file = config.out_dir.join("scenario.toml");
        if !scenario_file.exists() {
            std::fs::write(&scenario_file, s.to_toml())?;
        }
        let d = plant.plant().dims();
        let mut traj_header = Vec::new();
        write_trajectory_header(&mut traj_header, d.n, d.m, d.p, d.q);
        // Incarnations after a restart append to the same trajectory.
        let traj_name = "trajectory.csv";
        let hlog = match config.hlog_interval {
            Some(every) => Some(IntervalLog::open(&config.out_dir.join("loop.hlog"), every)?),
            None => None,
        };
        Ok(Self {
            config,
            run_hash: run_id_hash(config.run_id.as_str()),
            m: d.m,
            state_tx: transport.sender(Channel::State.name())?,
            control_rx: transport.receiver(Channel::Control.name())?,
            verdict_rx: transport.receiver(Channel::Verdict.name())?,
            plant,
            state_out: Outbox::default(),
            control_in: Inbox::default(),
            verdict_in: Inbox::default(),
            loop_latency: LatencyHistogram::new(),
            controller_to_plant: LatencyHistogram::new(),
            pacer: Pacer::new(0, s.timing.h() * 1e9 / s.timing.realtime_factor),
            actuation_delay: SmallCounts::new(),
            controls: RecordWriter::open(&config.out_dir.join("plant-controls.csv"), PLANT_CONTROLS_HEADER)?,
            trajectory: RecordWriter::open(
                &config.out_dir.join(traj_name),
                std::str::from_utf8(&traj_header).unwrap_or_default(),
            )?,
            hlog,
            switches: Vec::with_capacity(16),
            stale_ticks: 0,
            held_event: u64::MAX,
            live: LiveCounters::create(&config.out_dir, Role::Plant.name(), config.incarnation)?,
            checkpoint: Checkpoint::open(&config.out_dir)?,
            part: ProcessPart {
                run_id: config.run_id.as_str().to_string(),
                mode: config.mode.name().to_string(),
                ..ProcessPart::new(Role::Plant, config.incarnation)
            },
        })
    }

    /// Start-up handshake: the detector greets on the verdict channel once it
    /// reaches the controller, the controller greets on the control channel
    /// once it reaches us; and our state sender must reach the detector.
    fn handshake(&mut self) -> Result<(), PlantError> {
        let timeout = self.config.connect_timeout;
        let wait = self.config.wait;
        let startup = |e: IpcError| PlantError::Startup(e.to_string());
        // Receivers connect to their senders in `wait_connected` (iceoryx2
        // drops what a sender published before the receiver connected).
        self.control_rx.wait_connected(1, timeout).map_err(startup)?;
        self.verdict_rx.wait_connected(1, timeout).map_err(startup)?;
        self.state_tx.wait_connected(1, timeout).map_err(startup)?;
        await_greeting(&mut self.verdict_rx, timeout, "detector", wait, |_| {})
            .map_err(PlantError::Startup)?;
        await_greeting(&mut self.control_rx, timeout, "controller", wait, |_| {})
            .map_err(PlantError::Startup)?;
        tracing::info!("detector and controller greeted; the ticks start in 2 ms");
        Ok(())
    }

    fn run(&mut self) -> Result<(), PlantError> {
        let timing = self.config.scenario.timing.clone();
        let ticks = timing.ticks();
        let period = self.pacer.grid().period_ns;
        let traj_every = (ticks / 20_000).max(1);
        let realtime = self.config.mode == Mode::Realtime;
        // A restarted plant resumes where its predecessor's checkpoint left off,
        // on the same deadline grid; a first start greets its peers.
        let resumed = if self.config.incarnation > 0 && realtime { self.checkpoint.read() } else { None };
        let (start, first_tick) = match resumed {
            Some(ck) => {
                self.reconnect()?;
                (ck.start_ns, self.resume_from(&ck, period, ticks))
            }
            None => {
                self.handshake()?;
                (now_ns() + 2_000_000, 0)
            }
        };
        self.pacer.start_at(start);
        let per_second = ((1.0e9 / period).round() as u64).max(1);
        let rss_every = (ticks / 600).max(per_second);
        self.part.started_ns = now_ns().max(start);
        self.live.set(Counter::StartedNs, self.part.started_ns);

        for k in first_tick..ticks {
            if realtime {
                // Usually the wait for updates already ran up to this deadline;
                // only sleep for what is left. Catching up after a stall, the
                // pacer lets the detector (same core, possibly the same
                // priority) take what is queued.
                self.pacer.wait_for_tick(k);
            }
            if stopping() {
                return Err(PlantError::Interrupted { tick: k });
            }
            if k > first_tick {
                self.plant.advance_with_switches(&self.switches);
                self.switches.clear();
            }
            if !self.plant.state().iter().all(|v| v.is_finite()) {
                return Err(PlantError::Diverged { tick: k, t: self.plant.time() });
            }
            self.save_checkpoint(start, period);
            // Everything else of the tick is done before the state goes out: with
            // the three on one core, work after the send delays the detector.
            let controller_gone = realtime && self.control_rx.sender_count().unwrap_or(0) == 0;
            if k % traj_every == 0 {
                self.write_trajectory_row()?;
                if (k / traj_every).is_multiple_of(100) {
                    // Whole rows every 100 samples, so a kill -9 loses little.
                    self.trajectory.flush()?;
                }
            }
            if k % rss_every == 0 {
                let t = (now_ns().saturating_sub(start)) as f64 * 1e-9;
                let rss = usage::rss_kib().unwrap_or(0);
                self.part.rss_samples.push((t, rss));
                self.live.record_usage(now_ns(), rss);
                let _ = self.trajectory.flush();
            } else if k % per_second == 0 {
                // CPU time once a second even when memory is sampled less
                // often: what a kill -9 leaves of this incarnation's usage.
                self.live.record_cpu(now_ns());
            }
            if let Some(log) = &mut self.hlog {
                log.maybe_flush(now_ns(), &mut self.loop_latency)?;
            }
            if k % per_second == 0 {
                self.store_live_histograms();
            }
            self.publish_counters(k);
            let reached = self.publish_state(k)?;
            // The loop is broken while the detector or the controller is down:
            // the plant holds u and counts the tick as stale.
            if reached == 0 || controller_gone {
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
        self.plant.advance_with_switches(&self.switches);
        self.switches.clear();
        self.write_trajectory_row()?;
        Ok(())
    }

    /// After a restart: the detector and controller are still there; just connect.
    fn reconnect(&mut self) -> Result<(), PlantError> {
        let startup = |e: IpcError| PlantError::Startup(e.to_string());
        let t = self.config.connect_timeout;
        self.control_rx.wait_connected(1, t).map_err(startup)?;
        self.state_tx.wait_connected(1, t).map_err(startup)?;
        Ok(())
    }

    /// Continues the plant from a checkpoint: the physical plant kept moving
    /// with the held input while the process was down, so integrate up to the
    /// tick that is due now (those ticks are stale) and return it.
    fn resume_from(&mut self, ck: &PlantCheckpoint, period: f64, ticks: u64) -> u64 {
        let s = &self.config.scenario;
        let model = s.loop_model();
        let (h, substeps) = (s.timing.h(), s.timing.substeps);
        self.plant = PlantStep::resume(
            model.plant,
            model.disturbance,
            ck.tick,
            ck.x,
            ck.u,
            (ck.z_energy, ck.w_energy),
            h,
            substeps,
        );
        let due = ((now_ns().saturating_sub(ck.start_ns)) as f64 / period).ceil() as u64 + 1;
        let due = due.clamp(ck.tick, ticks);
        while self.plant.tick() < due {
            self.plant.advance();
        }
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
        let (z_energy, w_energy) = self.plant.energies();
        self.checkpoint.write(&PlantCheckpoint {
            tick: self.plant.tick(),
            x: *self.plant.state(),
            u: *self.plant.input(),
            z_energy,
            w_energy,
            start_ns,
            period_ns,
            incarnation: self.config.incarnation,
            held_event: self.held_event,
        });
    }

    fn publish_counters(&self, ticks: u64) {
        let l = &self.live;
        l.set(Counter::Ticks, ticks);
        l.set(Counter::UpdatedNs, now_ns());
        l.set(Counter::StateSent, self.state_out.sent());
        l.set(Counter::ControlReceived, self.control_in.received());
        l.set(Counter::VerdictReceived, self.verdict_in.received());
        l.set(Counter::StaleTicks, self.stale_ticks);
        l.set(Counter::Overruns, self.pacer.overruns());
        l.set(Counter::SequenceGaps, self.control_in.gaps());
    }

    /// Realtime: a restarted detector greets on the verdict channel; note when.
    fn note_greetings(&mut self) -> Result<(), PlantError> {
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
    fn publish_state(&mut self, k: u64) -> Result<usize, PlantError> {
        let d = self.plant.plant().dims();
        let seq = self.state_out.next_seq();
        let (x, z, w, u) =
            (*self.plant.state(), self.plant.output_now(), self.plant.disturbance_now(), *self.plant.input());
        let (run_hash, t, incarnation) = (self.run_hash, self.plant.time(), self.config.incarnation);
        let applied = self.held_event;
        let reached = self.state_tx.send_with(|m: &mut StateSample| {
            m.header.run_id = run_hash;
            m.header.seq = seq;
            m.header.tick = k;
            m.header.t = t;
            m.header.incarnation = incarnation;
            m.n = d.n as u32;
            m.m = d.m as u32;
            m.q = d.q as u32;
            m.p = d.p as u32;
            m.x = pack(x.as_slice(), d.n);
            m.z = pack(z.as_slice(), d.p);
            m.w = pack(w.as_slice(), d.q);
            m.u = pack(u.as_slice(), d.m);
            m.applied_event = applied;
            m.stamps.state_sent_ns = now_ns();
        })?;
        if reached == 0 {
            self.state_out.missed();
        }
        Ok(reached)
    }

    /// Realtime: takes control updates until `until`, each acting from the
    /// instant it arrived inside tick `k`, until tick `k + 1` is due.
    fn collect_updates(&mut self, k: u64) -> Result<(), PlantError> {
        let grid = self.pacer.grid();
        let until = grid.deadline(k + 1);
        loop {
            self.drain_controls(k, |recv| grid.fraction_of_tick(k, recv))?;
            match self.control_rx.wait(Some(until), self.config.wait)? {
                WaitResult::Ready => continue,
                WaitResult::DeadlinePassed | WaitResult::Shutdown => return Ok(()),
            }
        }
    }

    /// Lockstep: waits for the verdict on tick `k` and, on an event, for its update.
    fn lockstep_reply(&mut self, k: u64) -> Result<(), PlantError> {
        let timeout = LOCKSTEP_PEER_TIMEOUT;
        let deadline = now_ns() + timeout.as_nanos() as u64;
        let event = loop {
            match self.verdict_rx.try_receive()? {
                Some(v) if v.header.run_id == self.run_hash && v.is_data() => {
                    self.verdict_in.accept_from(v.header.incarnation, v.header.seq);
                    if v.header.tick == k {
                        break v.header.flags & FLAG_EVENT != 0;
                    }
                }
                Some(_) => {}
                None => match self.verdict_rx.wait(Some(deadline), self.config.wait)? {
                    WaitResult::Ready => {}
                    WaitResult::DeadlinePassed => {
                        return Err(PlantError::PeerSilent {
                            what: "verdict",
                            tick: k,
                            secs: timeout.as_secs(),
                        });
                    }
                    WaitResult::Shutdown => return Err(PlantError::Interrupted { tick: k }),
                },
            }
        };
        if !event {
            return Ok(());
        }
        let before = self.control_in.received();
        while self.control_in.received() == before {
            self.drain_controls(k, |_| 0.0)?;
            if self.control_in.received() > before {
                break;
            }
            match self.control_rx.wait(Some(deadline), self.config.wait)? {
                WaitResult::Ready => {}
                WaitResult::DeadlinePassed => {
                    return Err(PlantError::PeerSilent {
                        what: "control update",
                        tick: k,
                        secs: timeout.as_secs(),
                    });
                }
                WaitResult::Shutdown => return Err(PlantError::Interrupted { tick: k }),
            }
        }
        Ok(())
    }

    /// Takes every waiting control update; `fraction(recv_ns)` says where in
    /// tick `k` each one acts.
    fn drain_controls(&mut self, k: u64, fraction: impl Fn(u64) -> f64) -> Result<(), PlantError> {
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
            self.control_in.accept_from(c.header.incarnation, c.header.seq);
            self.held_event = c.event_index;
            let f = fraction(recv);
            let mut u = Input::zeros();
            let m = (c.m as usize).min(MAX_INPUT);
            u.as_mut_slice()[..m].copy_from_slice(&c.u[..m]);
            self.switches.push((f, u));
            record_since(&mut self.loop_latency, c.stamps.state_sent_ns, recv);
            record_since(&mut self.controller_to_plant, c.stamps.control_sent_ns, recv);
            self.actuation_delay.record(k.saturating_sub(c.header.tick));
            self.write_control_row(&c, k, f, recv)?;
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
        // Events are rare: flush each one so a kill -9 loses none.
        self.controls.flush()
    }

    fn write_trajectory_row(&mut self) -> std::io::Result<()> {
        let d = self.plant.plant().dims();
        let (z_energy, w_energy) = self.plant.energies();
        let point = etcosim_core::closed_loop::TrajectoryPoint {
            tick: self.plant.tick(),
            t: self.plant.time(),
            x: *self.plant.state(),
            u: *self.plant.input(),
            z: self.plant.output_now(),
            w: self.plant.disturbance_now(),
            z_energy,
            w_energy,
        };
        write_trajectory_row(self.trajectory.row(), &point, d.n, d.m, d.p, d.q)
    }

    /// Sends the end marker round the loop, drains what is still in flight,
    /// and fills in the part.
    fn finish(&mut self, result: &Result<(), PlantError>) -> ProcessPart {
        let _ = send_end(&mut self.state_tx, self.run_hash, self.plant.tick());
        // On SIGINT/SIGTERM everything must be down within a second: drain briefly.
        let drain = if stopping() { Duration::from_millis(250) } else { DRAIN_TIMEOUT };
        let deadline = now_ns() + drain.as_nanos() as u64;
        let k = self.plant.tick();
        'drain: loop {
            while let Ok(Some(c)) = self.control_rx.try_receive() {
                if c.header.run_id == self.run_hash && c.header.flags & FLAG_LAST != 0 {
                    break 'drain;
                }
                if c.header.run_id == self.run_hash && c.is_data() {
                    let recv = now_ns();
                    self.control_in.accept_from(c.header.incarnation, c.header.seq);
                    record_since(&mut self.loop_latency, c.stamps.state_sent_ns, recv);
                    record_since(&mut self.controller_to_plant, c.stamps.control_sent_ns, recv);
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
        let _ = self.trajectory.flush();
        self.publish_counters(self.plant.tick());
        if let Some(log) = &mut self.hlog {
            let _ = log.flush_now(now_ns(), &mut self.loop_latency);
        }
        let loop_total = self.loop_latency_total();
        use etcosim_runtime::part::{PlantEnd, PlantFigures, RoleFigures, StoredHistogram};
        let p = &mut self.part;
        p.stopped_ns = now_ns();
        let mut diverged = None;
        if let Err(e) = result {
            p.status = "failed".into();
            p.error = Some(e.to_string());
            if let PlantError::Diverged { tick, t } = e {
                diverged = Some(etcosim_core::report::Divergence { tick: *tick, t: *t });
            }
        }
        let n = self.plant.plant().dims().n;
        let (z_energy, w_energy) = self.plant.energies();
        p.figures = RoleFigures::Plant(PlantFigures {
            ticks: self.plant.tick(),
            overruns: self.pacer.overruns(),
            stale_ticks: self.stale_ticks,
            state: counts(Some(&self.state_out), None),
            control: counts(None, Some(&self.control_in)),
            verdict: counts(None, Some(&self.verdict_in)),
            state_unreceived: self.state_out.unreceived(),
            loop_latency: StoredHistogram::of(&loop_total),
            controller_to_plant: StoredHistogram::of(&self.controller_to_plant),
            timer_lateness: StoredHistogram::of(self.pacer.lateness()),
            actuation_delay_ticks: self.actuation_delay.buckets(),
            diverged,
            end: Some(PlantEnd {
                t: self.plant.time(),
                x: self.plant.state().as_slice()[..n].to_vec(),
                z_energy,
                w_energy,
            }),
            inputs: self.m as u32,
        });
        p.usage = usage::current();
        std::mem::replace(&mut self.part, ProcessPart::new(Role::Plant, self.config.incarnation))
    }

    /// Stores the histograms in the live file, where a kill cannot take
    /// them, with the control updates they cover (once a second).
    fn store_live_histograms(&self) {
        use etcosim_runtime::part::Histogram;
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
                let mut total = log.total.clone();
                total.add(&self.loop_latency);
                total
            }
            None => self.loop_latency.clone(),
        }
    }
}

fn write_trajectory_header(out: &mut Vec<u8>, n: usize, m: usize, p: usize, q: usize) {
    let _ = etcosim_core::report::write_trajectory_header(out, n, m, p, q);
}

/// A loop-latency interval log (HdrHistogram `.hlog`), one interval per `every`.
struct IntervalLog {
    file: std::io::BufWriter<std::fs::File>,
    every_ns: u64,
    last_ns: u64,
    total: LatencyHistogram,
}

impl IntervalLog {
    /// Opens the log, appending after a restart. Interval start times are
    /// CLOCK_MONOTONIC seconds, so the intervals of every incarnation line up.
    fn open(path: &std::path::Path, every: Duration) -> std::io::Result<Self> {
        let fresh = !path.exists();
        let mut file =
            std::io::BufWriter::new(std::fs::OpenOptions::new().create(true).append(true).open(path)?);
        if fresh {
            writeln!(
                file,
                "#[Histogram log: loop latency (state published → update applied at the plant), values in ns]"
            )?;
            writeln!(
                file,
                "#[StartTimestamp: CLOCK_MONOTONIC seconds; Interval_Max in ms (MaxValueDivisor 1e6)]"
            )?;
            writeln!(
                file,
                "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\""
            )?;
        }
        let now = now_ns();
        Ok(Self { file, every_ns: every.as_nanos() as u64, last_ns: now, total: LatencyHistogram::new() })
    }

    fn maybe_flush(&mut self, now: u64, current: &mut LatencyHistogram) -> std::io::Result<()> {
        if now.saturating_sub(self.last_ns) >= self.every_ns { self.flush_now(now, current) } else { Ok(()) }
    }

    fn flush_now(&mut self, now: u64, current: &mut LatencyHistogram) -> std::io::Result<()> {
        let start = self.last_ns as f64 * 1e-9;
        let length = (now - self.last_ns) as f64 * 1e-9;
        // Interval_Max in ms, HdrHistogram's default unit for this column.
        let max = if current.is_empty() { 0.0 } else { current.inner().max() as f64 / 1e6 };
        writeln!(self.file, "{start:.3},{length:.3},{max:.3},{}", current.to_hlog_base64())?;
        self.file.flush()?;
        self.total.add(current);
        current.reset();
        self.last_ns = now;
        Ok(())
    }
}
