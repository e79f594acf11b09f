//! Where a hop's time goes: the stages of a message between two processes,
//! and what the OS did to each process while it handled a message.
//!
//! Each process stamps, with CLOCK_MONOTONIC, four instants of every message
//! it handles: **woken** (its wait returned), **read** (the message is in
//! hand), **computed** (its answer is ready, the publish starts) and
//! **published** (the stamp it writes into the loaned sample, its last act
//! before the send). The sender's read and computed stamps travel in the
//! message ([`StageStamps`]), its published stamp is the message's
//! [`etcosim_core::wire::HopStamps`] entry, and the receiver adds its own
//! woken and read stamps. The hop `X → Y` of the breakdown runs from X's
//! read to Y's read, in four stages that add up to it exactly:
//!
//! | stage     | from                      | to                          | what is in it |
//! |-----------|---------------------------|-----------------------------|---------------|
//! | `compute` | X read                    | X computed                  | X's core step and bookkeeping before its send |
//! | `publish` | X computed                | X published                 | loaning and filling the sample |
//! | `queue`   | X published               | Y woken                     | the send itself (enqueue, notify), the scheduler until Y runs |
//! | `wake`    | Y woken                   | Y read                      | Y's way from its wait to the message in hand |
//!
//! The sender also times its send call alone (from its published stamp,
//! the last field it fills, to the call's return, [`record_send`]): the part of `queue` that is its own
//! work (enqueue, notification) rather than the scheduler's. It is a
//! histogram of its own, not joined per message.
//!
//! "Y woken" is the later of Y's return from its wait and X's published
//! stamp: when the message was already waiting (Y did not block for it), Y's
//! "woken" is the instant it started to look, and never before the message
//! was stamped, so no stage is negative. For the plant, "read" is the start
//! of the tick's work (after its timer). The `queue + wake` part is the hop
//! the run always reported (`latency_ns.<hop>`, from the publish stamp);
//! `compute` and `publish` are the sender's share added in front.

use crate::latency::LatencyHistogram;
use crate::part::{BreakdownFigures, StoredHistogram, UsageFigures, UsageSplit};
use etcosim_core::wire::{ControlUpdate, EventSample, StageStamps, StateSample, Verdict};
use std::cell::{Cell, RefCell};
use std::collections::VecDeque;

/// A message that carries its sender's [`StageStamps`].
pub trait Stamped {
    /// Whether the message is one of the loop's hops (a verdict is not).
    const ON_LOOP: bool;
    /// The sender's stage stamps (zeros if the message carries none).
    fn stage(&self) -> StageStamps;
    /// Where the sender writes them, if the message carries them.
    fn stage_mut(&mut self) -> Option<&mut StageStamps>;
    /// The sender's published stamp (its [`etcosim_core::wire::HopStamps`]
    /// entry for this hop; 0 where the message has none).
    fn published_ns(&self) -> u64;
}

macro_rules! stamped {
    ($($t:ty => $sent:ident),*) => {$(
        impl Stamped for $t {
            const ON_LOOP: bool = true;
            #[inline]
            fn published_ns(&self) -> u64 {
                self.stamps.$sent
            }
            #[inline]
            fn stage(&self) -> StageStamps {
                self.stage
            }
            #[inline]
            fn stage_mut(&mut self) -> Option<&mut StageStamps> {
                Some(&mut self.stage)
            }
        }
    )*};
}
stamped!(StateSample => state_sent_ns, EventSample => event_sent_ns, ControlUpdate => control_sent_ns);

impl Stamped for Verdict {
    const ON_LOOP: bool = false;
    fn stage(&self) -> StageStamps {
        StageStamps::default()
    }
    fn stage_mut(&mut self) -> Option<&mut StageStamps> {
        None
    }
    fn published_ns(&self) -> u64 {
        0
    }
}

thread_local! {
    /// The read stamp of the message this thread's stage is handling (0: none).
    static READ_NS: Cell<u64> = const { Cell::new(0) };
    /// Whether handling it published on the loop (an event tick).
    static PUBLISHED: Cell<bool> = const { Cell::new(false) };
    /// How long this thread's sends on the loop took, published stamp → send returned.
    static SEND: RefCell<LatencyHistogram> = RefCell::new(LatencyHistogram::new());
    /// Send timings not yet in [`SEND`] (the receiver may still be waiting for this thread).
    static SEND_HELD: RefCell<VecDeque<u64>> = RefCell::new(VecDeque::with_capacity(DEFERRED));
}

/// Records how long one send on the loop took (published stamp → returned).
/// Right after a send the receiver may be waiting for this thread to
/// block, so the timing is only stored; [`fold_sends`] puts it in the
/// histogram. With [`DEFERRED`] held, the oldest [`FOLD_CHUNK`] are folded
/// first, so that no single send pays for a thousand.
#[inline]
pub fn record_send(ns: u64) {
    SEND_HELD.with(|held| {
        let mut held = held.borrow_mut();
        if held.len() >= DEFERRED {
            SEND.with(|h| {
                let mut h = h.borrow_mut();
                for ns in held.drain(..FOLD_CHUNK) {
                    h.record(ns);
                }
            });
        }
        held.push_back(ns);
    });
}

/// Folds the send timings held back into this thread's send histogram
/// (where no message waits: the once-a-second slot, or at the end).
pub fn fold_sends() {
    SEND_HELD.with(|held| {
        SEND.with(|h| {
            let mut h = h.borrow_mut();
            for ns in held.borrow_mut().drain(..) {
                h.record(ns);
            }
        });
    });
}

/// This thread's send histogram so far ([`record_send`]), folded first.
pub fn sends() -> LatencyHistogram {
    fold_sends();
    SEND.with(|h| h.borrow().clone())
}

/// Marks the start of the handling of a message read at `read_ns` on this thread.
#[inline]
pub fn begin_handling(read_ns: u64) {
    READ_NS.with(|c| c.set(read_ns));
    PUBLISHED.with(|c| c.set(false));
}

/// The read stamp of the message being handled on this thread (0: none).
#[inline]
pub fn handling_read_ns() -> u64 {
    READ_NS.with(Cell::get)
}

/// Notes that the message being handled caused a publish on the loop.
#[inline]
pub fn note_published() {
    PUBLISHED.with(|c| c.set(true));
}

/// Whether the message being handled caused a publish on the loop.
#[inline]
pub fn published() -> bool {
    PUBLISHED.with(Cell::get)
}

/// The stages of one hop, as the receiver measures them.
#[derive(Clone, Debug)]
pub struct HopBreakdown {
    stages: [LatencyHistogram; 5],
    sums: [u64; 5],
    skipped: u64,
}

impl Default for HopBreakdown {
    fn default() -> Self {
        HopBreakdown { stages: std::array::from_fn(|_| LatencyHistogram::new()), sums: [0; 5], skipped: 0 }
    }
}

impl HopBreakdown {
    /// Records one message: the sender's stamps, its publish stamp, and when
    /// the receiver was woken and read it. A message with a missing stamp or
    /// stamps out of order (another clock, a predecessor's) is only counted.
    #[inline]
    pub fn record(&mut self, sender: StageStamps, published_ns: u64, woken_ns: u64, read_ns: u64) {
        let StageStamps { read_ns: from, computed_ns } = sender;
        if from == 0 || !(from <= computed_ns && computed_ns <= published_ns && published_ns <= read_ns) {
            self.skipped += 1;
            return;
        }
        let woken = woken_ns.clamp(published_ns, read_ns);
        let stages = [
            computed_ns - from,
            published_ns - computed_ns,
            woken - published_ns,
            read_ns - woken,
            read_ns - from,
        ];
        for ((h, sum), v) in self.stages.iter_mut().zip(&mut self.sums).zip(stages) {
            h.record(v);
            *sum += v;
        }
    }

    /// Messages recorded.
    pub fn len(&self) -> u64 {
        self.stages[4].len()
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// As a part carries it.
    pub fn figures(&self) -> BreakdownFigures {
        let [compute, publish, queue, wake, total] = self.stages.each_ref().map(StoredHistogram::of);
        BreakdownFigures { compute, publish, queue, wake, total, sums_ns: self.sums, skipped: self.skipped }
    }
}

/// How many messages a [`HopRecorder`] (and a thread's send timings) hold
/// back at most.
pub const DEFERRED: usize = 1024;

/// How many of the oldest held-back messages a full buffer folds to make
/// room: a handling that finds the buffer full pays for these, not for all
/// [`DEFERRED`] (at 20 kHz with an event on every tick, where no quiet
/// handling comes, one fold of all of them overran ticks).
pub const FOLD_CHUNK: usize = 32;

/// The stamps of one message taken in by a stage, as the receiver saw them.
#[derive(Clone, Copy, Debug)]
struct Arrival {
    sender: StageStamps,
    /// The sender's published stamp, on the receiver's clock.
    published_ns: u64,
    /// When the receiver's wait returned, on the sender's clock.
    woken_ns: u64,
    /// When the receiver had it in hand, on the sender's clock.
    read_ns: u64,
}

/// A stage's hop histogram and its stage breakdown, with the recording of
/// a message that put something on the loop held back until later.
///
/// On one core the receiver of a send runs only once its sender blocks
/// (unless the scheduler preempts the sender), so whatever the sender does
/// after its publish (six histogram records, cold after a quiet stretch
/// under a rare-event rule) is paid by the next hop. A message whose
/// handling published is kept as raw stamps (one store into a buffer)
/// and folded into the histograms where no message waits on this stage:
/// after the next handling that published nothing, in the once-a-second
/// slot, and before the figures are read; a full buffer folds its oldest
/// [`FOLD_CHUNK`].
#[derive(Clone, Debug)]
pub struct HopRecorder {
    hop: LatencyHistogram,
    stages: HopBreakdown,
    held: VecDeque<Arrival>,
}

impl Default for HopRecorder {
    fn default() -> Self {
        HopRecorder {
            hop: LatencyHistogram::new(),
            stages: HopBreakdown::default(),
            held: VecDeque::with_capacity(DEFERRED),
        }
    }
}

impl HopRecorder {
    /// Records one message: its sender's stage stamps and published stamp,
    /// and when this stage was woken and read it (both on the sender's
    /// clock). `defer`: its handling put a message on the loop, so the
    /// histograms wait.
    #[inline]
    pub fn record(
        &mut self,
        sender: StageStamps,
        published_ns: u64,
        woken_ns: u64,
        read_ns: u64,
        defer: bool,
    ) {
        let a = Arrival { sender, published_ns, woken_ns, read_ns };
        if !defer {
            self.fold();
            self.add(a);
            return;
        }
        if self.held.len() >= DEFERRED {
            self.fold_oldest(FOLD_CHUNK);
        }
        self.held.push_back(a);
    }

    /// Folds the messages held back into the histograms.
    pub fn fold(&mut self) {
        self.fold_oldest(self.held.len());
    }

    /// Folds the `n` oldest messages held back (in the order they came).
    fn fold_oldest(&mut self, n: usize) {
        for _ in 0..n {
            let Some(a) = self.held.pop_front() else { break };
            self.add(a);
        }
    }

    fn add(&mut self, a: Arrival) {
        crate::session::record_since(&mut self.hop, a.published_ns, a.read_ns);
        self.stages.record(a.sender, a.published_ns, a.woken_ns, a.read_ns);
    }

    /// Messages held back, not yet in the histograms.
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// The hop histogram (publish stamp → read), folded so far.
    pub fn hop(&self) -> &LatencyHistogram {
        &self.hop
    }

    /// The stage breakdown, folded so far.
    pub fn stages(&self) -> &HopBreakdown {
        &self.stages
    }
}

/// Whether the processes read getrusage(RUSAGE_THREAD) once per handling:
/// only with `ETCOSIM_TICK_USAGE=1` in the environment (inherited by the
/// children of `etcosim run`). Off by default: the call is a system call of
/// about 1 µs on every message of every process, and in `bench loop` it
/// made the in-process loop 4–5 µs slower (the split then reads zeros).
pub fn tick_usage_enabled() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("ETCOSIM_TICK_USAGE").is_some_and(|v| v == "1"))
}

/// The counters of getrusage(RUSAGE_THREAD) the split keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadUsage {
    /// Minor page faults.
    pub minor_faults: u64,
    /// Voluntary context switches.
    pub voluntary_switches: u64,
    /// Involuntary context switches.
    pub involuntary_switches: u64,
}

impl ThreadUsage {
    /// getrusage(RUSAGE_THREAD) of the calling thread if
    /// [`tick_usage_enabled`], zeros otherwise.
    #[inline]
    pub fn now() -> Self {
        if !tick_usage_enabled() {
            return ThreadUsage::default();
        }
        Self::read()
    }

    /// getrusage(RUSAGE_THREAD) of the calling thread, whether or not
    /// [`tick_usage_enabled`] (zeros if the call failed).
    pub fn read() -> Self {
        // SAFETY: getrusage writes into the zeroed struct we pass; RUSAGE_THREAD is valid on Linux.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) } != 0 {
            return ThreadUsage::default();
        }
        ThreadUsage {
            minor_faults: ru.ru_minflt as u64,
            voluntary_switches: ru.ru_nvcsw as u64,
            involuntary_switches: ru.ru_nivcsw as u64,
        }
    }

    /// What happened between `before` and `self`.
    #[inline]
    pub fn since(self, before: ThreadUsage) -> ThreadUsage {
        ThreadUsage {
            minor_faults: self.minor_faults.saturating_sub(before.minor_faults),
            voluntary_switches: self.voluntary_switches.saturating_sub(before.voluntary_switches),
            involuntary_switches: self.involuntary_switches.saturating_sub(before.involuntary_switches),
        }
    }
}

/// What the OS did while a process handled messages (or ticks), split
/// into those that put an event on the loop and the quiet ones.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickUsage {
    event: UsageFigures,
    quiet: UsageFigures,
}

impl TickUsage {
    /// Adds one handling that took `used`; `event`: it put an event on the loop.
    #[inline]
    pub fn add(&mut self, event: bool, used: ThreadUsage) {
        let f = if event { &mut self.event } else { &mut self.quiet };
        f.handled += 1;
        f.minor_faults += used.minor_faults;
        f.voluntary_switches += used.voluntary_switches;
        f.involuntary_switches += used.involuntary_switches;
    }

    /// As a part carries it.
    pub fn figures(&self) -> UsageSplit {
        UsageSplit { event: self.event, quiet: self.quiet }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sender(read_ns: u64, computed_ns: u64) -> StageStamps {
        StageStamps { read_ns, computed_ns }
    }

    #[test]
    fn the_stages_add_up_to_the_hop() {
        let mut b = HopBreakdown::default();
        // woken after the publish: it blocked and was woken.
        b.record(sender(100, 150), 170, 400, 420);
        // woken before the publish: it found the message waiting.
        b.record(sender(1000, 1010), 1030, 900, 1100);
        let f = b.figures();
        // The second message has no queue stage: it was waiting when looked for.
        assert_eq!(f.sums_ns, [50 + 10, 20 + 20, 230, 20 + 70, 320 + 100]);
        assert_eq!(f.sums_ns[..4].iter().sum::<u64>(), f.sums_ns[4]);
        assert_eq!(f.total.read().unwrap().len(), 2);
        assert_eq!(f.skipped, 0);
    }

    #[test]
    fn stamps_out_of_order_or_missing_are_counted_not_recorded() {
        let mut b = HopBreakdown::default();
        b.record(sender(0, 0), 170, 400, 420);
        b.record(sender(200, 150), 170, 400, 420);
        b.record(sender(100, 150), 500, 400, 420);
        assert!(b.is_empty());
        assert_eq!(b.figures().skipped, 3);
    }

    #[test]
    fn a_recorder_folds_what_it_held_back_and_holds_no_more_than_its_bound() {
        let mut r = HopRecorder::default();
        // Two messages whose handling published: held, not yet in the histograms.
        r.record(sender(100, 150), 170, 400, 420, true);
        r.record(sender(1000, 1010), 1030, 900, 1100, true);
        assert_eq!((r.held(), r.hop().len(), r.stages().len()), (2, 0, 0));
        // A quiet one folds them first, then goes in itself.
        r.record(sender(2000, 2010), 2020, 2100, 2130, false);
        assert_eq!((r.held(), r.hop().len(), r.stages().len()), (0, 3, 3));
        // The hop runs publish stamp → read: 250, 70 and 110 ns.
        assert_eq!(r.hop().inner().min(), 70);
        assert_eq!(r.hop().inner().max(), 250);
        assert_eq!(r.stages().figures().sums_ns[4], 320 + 100 + 130);
        // Past the bound, a held-back message folds the oldest chunk, not all.
        for i in 0..DEFERRED as u64 + 5 {
            let t = 10_000 + i * 1000;
            // The i-th one's hop is 20 + i ns.
            r.record(sender(t, t + 10), t + 20, t + 30, t + 40 + i, true);
        }
        assert_eq!(r.held(), DEFERRED + 5 - FOLD_CHUNK);
        assert_eq!(r.hop().len(), 3 + FOLD_CHUNK as u64);
        // The oldest went first: hops 20 ..= 20 + FOLD_CHUNK - 1 ns.
        assert_eq!(r.hop().inner().count_between(20, 20 + FOLD_CHUNK as u64 - 1), FOLD_CHUNK as u64);
        r.fold();
        assert_eq!(r.held(), 0);
        assert_eq!(r.hop().len(), 3 + DEFERRED as u64 + 5);
        assert_eq!(r.stages().len(), r.hop().len());
    }

    #[test]
    fn send_timings_held_back_are_in_the_histogram_when_read() {
        // A thread of its own: the timings are per thread.
        std::thread::spawn(|| {
            for ns in [100, 200, 300] {
                record_send(ns);
            }
            let h = sends();
            assert_eq!((h.len(), h.inner().min(), h.inner().max()), (3, 100, 300));
            // Past the bound the oldest chunk folds by itself; none is lost.
            for _ in 0..DEFERRED + 3 {
                record_send(50);
            }
            assert_eq!(SEND_HELD.with(|h| h.borrow().len()), DEFERRED + 3 - FOLD_CHUNK);
            assert_eq!(sends().len(), 3 + DEFERRED as u64 + 3);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn thread_usage_counts_a_fault_on_fresh_memory() {
        let before = ThreadUsage::read();
        let mut v = vec![0u8; 64 << 20];
        for i in (0..v.len()).step_by(4096) {
            v[i] = 1;
        }
        std::hint::black_box(&v);
        let used = ThreadUsage::read().since(before);
        assert!(used.minor_faults >= 1000, "{used:?}");
        let mut split = TickUsage::default();
        split.add(true, used);
        split.add(false, ThreadUsage::default());
        let f = split.figures();
        assert_eq!((f.event.handled, f.quiet.handled), (1, 1));
        assert_eq!(f.event.minor_faults, used.minor_faults);
    }
}
