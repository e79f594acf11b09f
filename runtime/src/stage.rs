//! The stage runtime: the loop of a process that answers messages (the
//! detector and the controller), owned here so that a role only says what is
//! its own around the pure core step.
//!
//! The life of a stage follows copper-rs's task lifecycle:
//!
//! | stage        | who     | what                                                         |
//! |--------------|---------|--------------------------------------------------------------|
//! | `new`        | role    | opens its output [`Port`]s and files                         |
//! | connect      | runtime | opens the input, waits until it is connected                 |
//! | `start`      | role    | waits for its receivers and greets the plant                 |
//! | receive      | runtime | drains the input, drops other runs' messages and greetings, stops at the end marker |
//! | `process`    | role    | the core step on one data message; maybe publishes           |
//! | bookkeeping  | runtime | sequence numbers, live counters, the hop histogram and its stages (after `process`; after a publish only raw stamps, folded later: [`HopRecorder`]) |
//! | `idle`       | role    | once a second between messages, after the usage sample and the hop's store in the live file |
//! | wait         | runtime | blocks on the input (with the configured wait strategy)      |
//! | `stop`       | role    | end marker down the loop, flushes                            |
//! | `figures`    | role    | its figures for the part, around the runtime's input counts and hop |
//!
//! The role never sees a socket, a histogram or a log file: it publishes
//! through runtime-owned [`Port`]s and reads its input from `process`.
//!
//! Where later features plug in, each at one place:
//! - a transport ([`crate::exit::over_transport`]) — every stage is generic over it;
//! - recording and replay (issue 19): every data message a stage takes in
//!   passes [`run_reactor`]'s receive step, and every one it sends passes
//!   [`Port::publish`]; the recorder's ring is drained in the `idle` stage;
//! - the per-stage latency breakdown (issue 15, [`crate::breakdown`]): the
//!   runtime stamps when the wait returned (woken) and when a message was
//!   taken (read), [`Port::publish`] stamps the computed instant and writes
//!   the sender's stamps into the message, and getrusage(RUSAGE_THREAD) is
//!   read once after each `process` (the window since the previous one
//!   holds the wait, the wake-up and the handling of this message).

use crate::breakdown::{self, HopRecorder, Stamped, ThreadUsage, TickUsage};
use crate::clock_sync::{self, on_sender_clock, shifted};
use crate::config::{ProcessConfig, Role};
use crate::exit::ProcessRun;
use crate::impair::{self, ImpairedSender};
use crate::live::{Counter, LiveCounters};
use crate::part::{ChannelCounts, Histogram, ProcessPart, RoleFigures, StoredHistogram};
use crate::predict::Poller;
use crate::recorder::{self, Direction, Recordable};
use crate::session::{Inbox, Outbox, RssSampler, counts, greet, send_end, stopping};
use etcosim_core::wire::{FLAG_HELLO, FLAG_LAST, FLAG_REHEARSAL, Message, run_id_hash};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, IpcError, Payload, Receiver, Sender, Transport, WaitResult};
use std::time::Duration;

/// How long without input before a stage checks whether it should stop.
const SILENCE_SLICE_NS: u64 = 200_000_000;

/// Why a stage stopped early.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error("writing the run folder: {0}")]
    Io(#[from] std::io::Error),
    /// SIGINT/SIGTERM before the end marker.
    #[error("stopped by a signal")]
    Interrupted,
    /// SIGINT/SIGTERM during a tick of a clocked stage.
    #[error("stopped by a signal at tick {tick}")]
    InterruptedAt {
        /// The tick.
        tick: u64,
    },
    /// The peers did not show up.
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
}

/// What every stage of one process shares: its configuration, the run's
/// hash and its live counters.
pub struct StageContext<'c> {
    /// The process's configuration.
    pub config: &'c ProcessConfig,
    /// [`run_id_hash`] of the run id.
    pub run_hash: u64,
    /// This process's live counters.
    pub live: LiveCounters,
}

/// A sender owned by the runtime: numbers the data messages, counts those
/// that reached no receiver and keeps the live `sent` counter.
pub struct Port<T: Transport, M: Payload + Message + Recordable + Stamped> {
    /// The transport's sender, behind `--impair` (a pass-through without it).
    tx: ImpairedSender<M, T::Sender<M>>,
    out: Outbox,
    counter: Counter,
    /// Whether a send on the loop that reached a receiver is followed by a
    /// `sched_yield` ([`etcosim_ipc::rt::yield_after_send`]).
    yields: bool,
}

impl<T: Transport, M: Payload + Message + Recordable + Stamped> Port<T, M> {
    /// Opens a sender on `channel`; `counter` is its live `sent` counter.
    pub fn open(transport: &T, channel: Channel, counter: Counter) -> Result<Self, IpcError> {
        let tx = ImpairedSender::for_thread(transport.sender(channel.name())?, channel);
        let yields = M::ON_LOOP && etcosim_ipc::rt::yield_after_send(tx.kind());
        Ok(Port { tx, out: Outbox::default(), counter, yields })
    }

    /// Waits until `n` receivers are connected.
    pub fn wait_connected(&mut self, n: usize, timeout: Duration) -> Result<(), IpcError> {
        self.tx.wait_connected(n, timeout).map(|_| ())
    }

    /// Runs the send path without sending ([`etcosim_ipc::Sender::warm`]):
    /// for a port that is quiet most of the time.
    #[inline]
    pub fn warm(&mut self) -> Result<(), IpcError> {
        self.tx.warm()
    }

    /// Sends a rehearsal (`--rehearse`): `fill` writes the message as for a
    /// real one, the port marks it [`FLAG_REHEARSAL`] and sends it through
    /// the same transport call, with the same yield after it, as
    /// [`Port::publish`]. It gets no sequence number, is not counted, not
    /// recorded and not timed, and passes by `--impair` (which
    /// [`ProcessConfig::rehearses`] excludes).
    #[inline]
    pub fn rehearse(&mut self, fill: impl FnOnce(&mut M)) -> Result<(), IpcError> {
        let reached = self.tx.inner_mut().send_with(|m| {
            fill(m);
            m.header_mut().flags = FLAG_REHEARSAL;
        })?;
        if reached > 0 && self.yields && !etcosim_ipc::rt::yield_on_send() {
            etcosim_ipc::rt::yield_cpu();
        }
        Ok(())
    }

    /// Sends the start-up greeting once a receiver is connected.
    pub fn greet(&mut self, run_hash: u64, timeout: Duration) -> Result<(), IpcError> {
        greet(self.tx.inner_mut(), run_hash, timeout)
    }

    /// Publishes one data message; `fill` gets the message and its sequence
    /// number. Returns how many receivers it reached.
    ///
    /// The call is the stage's "computed" instant; a message of the loop
    /// also gets the read stamp of the message being handled
    /// ([`breakdown::begin_handling`]) and marks the handling an event tick.
    #[inline]
    pub fn publish(
        &mut self,
        live: &LiveCounters,
        fill: impl FnOnce(&mut M, u64),
    ) -> Result<usize, IpcError> {
        let computed_ns = if M::ON_LOOP { now_ns() } else { 0 };
        let out = &mut self.out;
        let mut published_ns = 0;
        // The number is taken inside: a message dropped on purpose gets none.
        let reached = self.tx.send_with(|m| {
            fill(m, out.next_seq());
            if let Some(st) = m.stage_mut() {
                st.read_ns = breakdown::handling_read_ns();
                st.computed_ns = computed_ns;
            }
            recorder::record_sent(m);
            // The stamp `fill` wrote as its last act: no clock read of our own.
            published_ns = m.published_ns();
        })?;
        if M::ON_LOOP && published_ns != 0 {
            breakdown::record_send(now_ns().saturating_sub(published_ns));
            breakdown::note_published();
            // On a shared core the receiver just woken runs before what
            // this process still has to do (etcosim_ipc::rt::yield_after_send).
            if reached > 0 && self.yields && !etcosim_ipc::rt::yield_on_send() {
                etcosim_ipc::rt::yield_cpu();
            }
        }
        if reached == 0 && !self.tx.dropped_last() {
            self.out.missed();
        }
        live.set(self.counter, self.out.sent());
        Ok(reached)
    }

    /// Lets the sender drop the connections of receivers that died (a
    /// publisher updates them only when asked or when it sends).
    pub fn refresh_connections(&mut self) {
        let _ = self.tx.receiver_count();
    }

    /// Sends the end-of-run marker (best effort: the peer may be gone).
    pub fn send_end(&mut self, run_hash: u64) {
        self.send_end_at(run_hash, 0);
    }

    /// Sends the end-of-run marker stamped with the last tick (best effort).
    pub fn send_end_at(&mut self, run_hash: u64, tick: u64) {
        // What `--impair` still holds goes first, so the marker stays last.
        let _ = self.tx.flush_all();
        let _ = send_end(self.tx.inner_mut(), run_hash, tick);
    }

    /// Sends the messages `--impair` held back that are due at `now_ns`;
    /// returns when the next one is due (the owner's waits end by then).
    pub fn pump(&mut self, now_ns: u64) -> Result<Option<u64>, IpcError> {
        self.tx.pump(now_ns)
    }

    /// Whether the last data message was dropped on purpose (`--impair`).
    pub fn dropped_last(&self) -> bool {
        self.tx.dropped_last()
    }

    /// Data messages sent.
    pub fn sent(&self) -> u64 {
        self.out.sent()
    }

    /// Data messages that found no receiver.
    pub fn unreceived(&self) -> u64 {
        self.out.unreceived() + self.tx.counts().unreceived_when_due
    }

    /// The channel counts of the sending end.
    pub fn counts(&self) -> ChannelCounts {
        let on_purpose = self.tx.counts();
        ChannelCounts {
            dropped_on_purpose: on_purpose.dropped,
            delayed_on_purpose: on_purpose.delayed,
            ..counts(Some(&self.out), None)
        }
    }
}

/// The input of a stage, as `process` may look at it.
pub struct Input<'a, T: Transport, M: Payload> {
    rx: &'a mut T::Receiver<M>,
}

impl<T: Transport, M: Payload> Input<'_, T, M> {
    /// Whether more messages are already waiting behind the current one.
    pub fn more_waiting(&mut self) -> Result<bool, IpcError> {
        self.rx.poll_ready()
    }
}

/// A stage that answers messages of one input channel: the role's part of
/// the loop [`run_reactor`] runs.
pub trait Reactor<T: Transport>: Sized {
    /// The role.
    const ROLE: Role;
    /// The input channel.
    const INPUT: Channel;
    /// The live counter of messages received on it.
    const RECEIVED: Counter;
    /// The hop that ends at this stage (the runtime measures it).
    const HOP: Histogram;
    /// The input message.
    type In: Payload + Message + Recordable + Stamped;

    /// The stamp the sender set when it published `m` (the start of the hop).
    fn sent_ns(m: &Self::In) -> u64;

    /// Opens the role's output ports and files (the input is not connected yet).
    fn new(config: &ProcessConfig, transport: &T) -> Result<Self, StageError>;

    /// Called once the input is connected: waits for the receivers of the
    /// outputs and greets the plant.
    fn start(&mut self, config: &ProcessConfig, run_hash: u64) -> Result<(), StageError>;

    /// The core step on one data message received at `recv` (already counted
    /// and measured by the runtime); `input` tells whether more are queued.
    fn process(
        &mut self,
        m: &Self::In,
        recv: u64,
        input: &mut Input<'_, T, Self::In>,
        ctx: &StageContext<'_>,
    ) -> Result<(), StageError>;

    /// Once a second, between messages, after the runtime's usage sample.
    fn idle(&mut self) {}

    /// Under `--wait predictive`, after a poll window passed without a
    /// message: a quiet tick for this stage. A stage with `--keep-warm` runs
    /// its path here without sending, so that the next message finds its
    /// code and memory warm.
    fn quiet(&mut self) -> Result<(), StageError> {
        Ok(())
    }

    /// A rehearsal (`--rehearse`) came in: a stage that passes it on answers
    /// it as it would a real message, through [`Port::rehearse`], changing
    /// none of its state. The runtime neither counts nor records it.
    fn rehearse(&mut self, _m: &Self::In, _recv: u64, _ctx: &StageContext<'_>) -> Result<(), StageError> {
        Ok(())
    }

    /// Sends what its ports hold back on purpose (`--impair`) and is due at
    /// `now_ns` ([`Port::pump`]); returns when the next is due. The runtime
    /// calls it before every wait and ends the wait by then. A role with
    /// ports pumps each of them.
    fn pump(&mut self, _now_ns: u64) -> Result<Option<u64>, IpcError> {
        Ok(None)
    }

    /// After the loop (end marker or stop): passes the end marker on and flushes.
    fn stop(&mut self, ctx: &StageContext<'_>) -> Result<(), StageError>;

    /// The role's figures for its part of the report: its own counts, and
    /// what the runtime measured at its input (`input`). Called after
    /// `stop`, whether or not it succeeded.
    fn figures(&self, input: InputFigures) -> RoleFigures;
}

/// What the runtime measured at a stage's input, for the role's figures.
#[derive(Clone, Debug, Default)]
pub struct InputFigures {
    /// The input channel's counts (received, gaps).
    pub counts: ChannelCounts,
    /// The histogram of [`Reactor::HOP`].
    pub hop: StoredHistogram,
}

/// Runs the stage `R` over `transport` until the plant's end marker (or a
/// stop request) and returns its part of the report.
pub fn run_reactor<T: Transport, R: Reactor<T>>(
    config: &ProcessConfig,
    transport: &T,
) -> ProcessRun<StageError> {
    ProcessRun::complete(R::ROLE, config.incarnation, |part| react::<T, R>(config, transport, part))
}

fn react<T: Transport, R: Reactor<T>>(
    config: &ProcessConfig,
    transport: &T,
    part: &mut ProcessPart,
) -> Result<(), StageError> {
    let run_hash = run_id_hash(config.run_id.as_str());
    let mut rx = transport.receiver::<R::In>(R::INPUT.name())?;
    let _impair = impair::scope(config);
    let mut stage = R::new(config, transport)?;
    rx.wait_connected(1, config.connect_timeout)?;
    // Across hosts: the sender's clock offset, which this hop is corrected by.
    part.clock = clock_sync::measure(transport, clock_sync::sender_to(R::ROLE), config.connect_timeout);
    let shift = clock_sync::shift_ns(part.clock.as_ref());
    stage.start(config, run_hash)?;
    tracing::info!(incarnation = config.incarnation, "connected; greeted the plant");
    part.started_ns = now_ns();
    std::fs::create_dir_all(&config.out_dir)?;
    let live = LiveCounters::create(&config.out_dir, R::ROLE.name(), config.incarnation)?;
    let ctx = StageContext { config, run_hash, live };
    ctx.live.set(Counter::StartedNs, part.started_ns);

    let _recording = recorder::start(config, R::ROLE)?;
    let mut inbox = Inbox::default();
    // The hop and its stages; a message that published waits to be folded.
    let mut hop = HopRecorder::default();
    let mut tick_usage = TickUsage::default();
    let mut rss = RssSampler::new(part.started_ns);
    // `--wait predictive`: poll where the next message is due on the plant's grid.
    let mut poller = Poller::for_config(config);
    let mut ended = false;
    // Woken: when the wait last returned, or the last handling ended.
    let mut woken = now_ns();
    let mut used = ThreadUsage::now();
    'run: loop {
        while let Some(m) = rx.try_receive()? {
            let recv = now_ns();
            let h = m.header();
            if h.run_id != run_hash || h.flags & FLAG_HELLO != 0 {
                continue;
            }
            if h.flags & FLAG_LAST != 0 {
                ended = true;
                break 'run;
            }
            if h.flags & FLAG_REHEARSAL != 0 {
                // Answered, and its arrival taught to the poller (it comes when
                // an event would); nothing else: it is not data. One with
                // messages queued behind it is stale (a backlog after a
                // stall): dropped unanswered, so the backlog drains at once.
                if !rx.poll_ready()? {
                    stage.rehearse(&m, recv, &ctx)?;
                }
                if let Some(p) = &mut poller {
                    p.observe(h.tick, shifted(R::sent_ns(&m), -shift));
                }
                // Its handling stays out of the next message's usage window.
                used = ThreadUsage::now();
                woken = now_ns();
                continue;
            }
            inbox.accept_from(h.incarnation, h.seq);
            breakdown::begin_handling(recv);
            recorder::record(Direction::Received, recv, &m);
            stage.process(&m, recv, &mut Input { rx: &mut rx }, &ctx)?;
            // The bookkeeping of the message comes after its handling: what
            // the stage sends on does not wait for histograms and counters.
            ctx.live.set(R::RECEIVED, inbox.received());
            ctx.live.set(Counter::SequenceGaps, inbox.gaps());
            let (tick, sent) = (m.header().tick, R::sent_ns(&m));
            let read = on_sender_clock(recv, sent, shift);
            if let Some(p) = &mut poller {
                // When it was sent, not when it was taken: a message that
                // woke us from a block was taken late by the wake-up itself.
                p.observe(tick, shifted(sent, -shift));
            }
            let published = breakdown::published();
            hop.record(m.stage(), sent, shifted(woken, shift), read, published);
            let now = ThreadUsage::now();
            tick_usage.add(published, now.since(used));
            used = now;
            woken = now_ns();
        }
        // One clock read for the once-a-second checks, the pump and the
        // deadline: a few ns stale at most, against a 200 ms slice.
        let now = now_ns();
        if let Some(rss) = rss.maybe_sample(now, &mut part.rss_samples) {
            ctx.live.record_usage(now, rss);
            // What a kill cannot take: the hop as of now, with the count it covers.
            hop.fold();
            breakdown::fold_sends();
            ctx.live.store_histograms(inbox.received(), &[(R::HOP.name(), hop.hop())]);
            recorder::hand_off();
            stage.idle();
        }
        if stopping() {
            break;
        }
        let due = stage.pump(now)?.unwrap_or(u64::MAX);
        let deadline = Some((now + SILENCE_SLICE_NS).min(due));
        let (waited, quiet) = match &mut poller {
            Some(p) => p.wait(&mut rx, deadline)?,
            None => (rx.wait(deadline, config.wait)?, false),
        };
        if quiet {
            stage.quiet()?;
        }
        match waited {
            WaitResult::Ready | WaitResult::DeadlinePassed => woken = now_ns(),
            WaitResult::Shutdown => break,
        }
    }
    hop.fold();
    part.breakdown = Some(hop.stages().figures());
    part.sends = Some(StoredHistogram::of(&breakdown::sends()));
    part.tick_usage = Some(tick_usage.figures());
    part.poll = poller.map(|p| p.figures());
    let stopped = stage.stop(&ctx);
    recorder::finish_into(part);
    // Recorded even if `stop` failed: what was measured is not lost with it.
    part.figures = stage
        .figures(InputFigures { counts: counts(None, Some(&inbox)), hop: StoredHistogram::of(hop.hop()) });
    stopped?;
    if ended { Ok(()) } else { Err(StageError::Interrupted) }
}
