//! Delay, jitter and loss on purpose, in realtime: a sender that wraps any
//! transport's sender and applies the fates of [`etcosim_core::impair`].
//!
//! [`ImpairedSender`] sits between the runtime's [`crate::stage::Port`] and
//! the transport's [`Sender`] (iceoryx2, Unix sockets, crossbeam, or any
//! other implementation of the traits), so no transport knows about it:
//! - a message dropped on purpose is never handed to the transport and never
//!   gets a sequence number, so it is counted apart (`dropped_on_purpose`)
//!   and never shows up as a sequence gap (which stays the measure of real
//!   losses);
//! - a delayed message is filled (and stamped) at once, held in a queue
//!   in order (none leaves before an earlier one, as on one link, so
//!   jitter never reorders), and handed to the transport when due by
//!   [`ImpairedSender::pump`]. There is no thread: iceoryx2 ports are not
//!   `Send`, so the thread that owns the sender pumps it, bounding each of
//!   its waits by [`ImpairedSender::next_due`] (a bounded wait, never a
//!   spin). A held message therefore leaves at most one wake-up late;
//! - greetings and end markers bypass it ([`ImpairedSender::inner_mut`]),
//!   and the end marker goes after everything still held
//!   ([`ImpairedSender::flush_all`]), so a run still ends cleanly.
//!
//! Without a clock (lockstep) only losses apply here: delays count in ticks
//! and are applied where the update acts, by the plant (see
//! [`etcosim_core::impair::EventPath`]).
//!
//! Which impairment applies is the process's: the stage runtime sets it for
//! its thread ([`scope`]) before the role opens its ports, so the roles
//! themselves never see it.

use crate::config::{Mode, ProcessConfig};
use etcosim_core::impair::{ChannelImpairment, ImpairedChannel, Impairment};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{AnyBitPattern, Channel, IpcError, Payload, Sender, TransportKind};
use std::cell::Cell;
use std::collections::VecDeque;
use std::time::Duration;

thread_local! {
    /// The impairment of the stage running on this thread, and whether it has no clock.
    static CURRENT: Cell<(Impairment, bool)> = const { Cell::new((Impairment::NONE, false)) };
}

/// Restores the thread's earlier impairment when dropped.
pub struct Scope {
    earlier: (Impairment, bool),
}

impl Drop for Scope {
    fn drop(&mut self) {
        CURRENT.with(|c| c.set(self.earlier));
    }
}

/// Makes `config`'s impairment the one the ports opened on this thread get,
/// until the returned guard is dropped.
pub fn scope(config: &ProcessConfig) -> Scope {
    let now = (config.impair, config.mode == Mode::Lockstep);
    Scope { earlier: CURRENT.with(|c| c.replace(now)) }
}

/// The impaired channel a transport channel is, if any (the verdict channel never is).
pub fn impaired_channel(channel: Channel) -> Option<ImpairedChannel> {
    match channel {
        Channel::State => Some(ImpairedChannel::State),
        Channel::Event => Some(ImpairedChannel::Event),
        Channel::Control => Some(ImpairedChannel::Control),
        Channel::Verdict => None,
    }
}

/// What an [`ImpairedSender`] did on purpose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImpairCounts {
    /// Messages dropped on purpose (never sent, no sequence number).
    pub dropped: u64,
    /// Messages held back and sent later.
    pub delayed: u64,
    /// Held messages that, when due, reached no receiver.
    pub unreceived_when_due: u64,
}

/// A sender that drops and delays messages on purpose (see the module docs).
pub struct ImpairedSender<T: Payload, S: Sender<T>> {
    inner: S,
    rule: Option<(ImpairedChannel, ChannelImpairment)>,
    seed: u64,
    clockless: bool,
    /// Data messages offered so far: `k` of the next fate.
    offered: u64,
    last_dropped: bool,
    counts: ImpairCounts,
    /// Held messages, ordered by due time (CLOCK_MONOTONIC ns).
    held: VecDeque<(u64, T)>,
    /// When the last held message was due: none leaves before an earlier one.
    last_due: u64,
}

impl<T: Payload, S: Sender<T>> ImpairedSender<T, S> {
    /// Wraps `inner`; `channel` is what it carries, `impairment` the run's,
    /// `clockless` true in lockstep (losses only).
    pub fn new(inner: S, channel: Option<ImpairedChannel>, impairment: &Impairment, clockless: bool) -> Self {
        let rule = channel.and_then(|c| impairment.channel(c).map(|i| (c, *i)));
        ImpairedSender {
            inner,
            rule,
            seed: impairment.seed,
            clockless,
            offered: 0,
            last_dropped: false,
            counts: ImpairCounts::default(),
            held: VecDeque::new(),
            last_due: 0,
        }
    }

    /// Wraps `inner` with the impairment [`scope`] set for this thread.
    pub fn for_thread(inner: S, channel: Channel) -> Self {
        let (impairment, clockless) = CURRENT.with(Cell::get);
        Self::new(inner, impaired_channel(channel), &impairment, clockless)
    }

    /// The transport's own sender (for greetings and end markers, which are never impaired).
    pub fn inner_mut(&mut self) -> &mut S {
        &mut self.inner
    }

    /// Whether the last data message offered was dropped on purpose.
    pub fn dropped_last(&self) -> bool {
        self.last_dropped
    }

    /// What it did on purpose so far.
    pub fn counts(&self) -> ImpairCounts {
        self.counts
    }

    /// Whether any message is held.
    pub fn holding(&self) -> usize {
        self.held.len()
    }

    /// When the next held message is due (CLOCK_MONOTONIC ns), if any.
    pub fn next_due(&self) -> Option<u64> {
        self.held.front().map(|(due, _)| *due)
    }

    /// Sends every held message due at `now_ns`; returns when the next is due.
    pub fn pump(&mut self, now_ns: u64) -> Result<Option<u64>, IpcError> {
        while let Some(&(due, m)) = self.held.front() {
            if due > now_ns {
                break;
            }
            self.held.pop_front();
            if self.inner.send(&m)? == 0 {
                self.counts.unreceived_when_due += 1;
            }
        }
        Ok(self.next_due())
    }

    /// Sends everything still held, due or not (before the end marker).
    pub fn flush_all(&mut self) -> Result<(), IpcError> {
        self.pump(u64::MAX).map(|_| ())
    }

    fn hold(&mut self, due: u64, m: T) {
        // After every message due at the same time or earlier: equal dues keep their order.
        let at = self.held.partition_point(|(d, _)| *d <= due);
        self.held.insert(at, (due, m));
    }
}

impl<T: Payload, S: Sender<T>> Sender<T> for ImpairedSender<T, S> {
    fn kind(&self) -> TransportKind {
        self.inner.kind()
    }

    fn endpoint(&self) -> &str {
        self.inner.endpoint()
    }

    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let Some((channel, rule)) = self.rule else {
            return self.inner.send_with(fill);
        };
        let now = now_ns();
        if !self.held.is_empty() {
            self.pump(now)?;
        }
        let fate = rule.fate(channel, self.offered, self.seed);
        self.offered += 1;
        self.last_dropped = fate.dropped;
        if fate.dropped {
            self.counts.dropped += 1;
            return Ok(0);
        }
        let delay = fate.delay_ns();
        if self.clockless || (delay == 0 && self.held.is_empty()) {
            return self.inner.send_with(fill);
        }
        let mut m = T::default();
        fill(&mut m);
        // In order, as on one link: a sequence gap stays a real loss.
        let due = now.saturating_add(delay).max(self.last_due);
        self.last_due = due;
        self.hold(due, m);
        self.counts.delayed += 1;
        // Held, not sent: as many receivers as would get it now.
        self.inner.receiver_count()
    }

    fn send_reusing(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError>
    where
        T: AnyBitPattern,
    {
        match self.rule {
            None => self.inner.send_reusing(fill),
            Some(_) => self.send_with(fill),
        }
    }

    fn receiver_count(&mut self) -> Result<usize, IpcError> {
        self.inner.receiver_count()
    }

    fn warm(&mut self) -> Result<(), IpcError> {
        self.inner.warm()
    }

    fn wait_connected(&mut self, min_receivers: usize, timeout: Duration) -> Result<usize, IpcError> {
        self.inner.wait_connected(min_receivers, timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_ipc::transport::{LocalReceiver, LocalSender};
    use etcosim_ipc::{LocalTransport, Receiver, RunId, Transport};

    fn pair(spec: &str, clockless: bool) -> (ImpairedSender<u64, LocalSender<u64>>, LocalReceiver<u64>) {
        let run = RunId::unique("imp").unwrap();
        let t = LocalTransport::new(&run);
        let rx = t.receiver::<u64>("control").unwrap();
        let tx = t.sender::<u64>("control").unwrap();
        let imp = Impairment::parse(&[spec], 5).unwrap();
        (ImpairedSender::new(tx, Some(ImpairedChannel::Control), &imp, clockless), rx)
    }

    fn drain(rx: &mut LocalReceiver<u64>) -> Vec<u64> {
        std::iter::from_fn(|| rx.try_receive().unwrap()).collect()
    }

    #[test]
    fn drops_follow_the_model_and_are_counted_apart() {
        let (mut tx, mut rx) = pair("control=loss:30%", false);
        let imp = Impairment::parse(&["control=loss:30%"], 5).unwrap();
        let mut want = Vec::new();
        for k in 0..200u64 {
            let n = tx.send(&k).unwrap();
            let dropped = imp.fate(ImpairedChannel::Control, k).dropped;
            assert_eq!(tx.dropped_last(), dropped);
            assert_eq!(n, if dropped { 0 } else { 1 });
            if !dropped {
                want.push(k);
            }
            // Keep the receiver's queue from overflowing.
            if k % 8 == 7 {
                assert_eq!(drain(&mut rx), std::mem::take(&mut want));
            }
        }
        assert_eq!(drain(&mut rx), want);
        let c = tx.counts();
        assert!(c.dropped > 30 && c.dropped < 90, "{c:?}");
        assert_eq!(c.delayed, 0);
    }

    #[test]
    fn delayed_messages_leave_when_due_and_not_before() {
        let (mut tx, mut rx) = pair("control=delay:20ms", false);
        let t0 = now_ns();
        tx.send(&7).unwrap();
        assert_eq!(tx.holding(), 1);
        let due = tx.next_due().unwrap();
        assert!(due >= t0 + 20_000_000 && due <= now_ns() + 20_000_000);
        assert_eq!(tx.pump(due - 1).unwrap(), Some(due));
        assert!(drain(&mut rx).is_empty(), "sent before it was due");
        etcosim_ipc::clock::sleep_until_ns(due).unwrap();
        assert_eq!(tx.pump(now_ns()).unwrap(), None);
        assert_eq!(drain(&mut rx), [7]);
        assert_eq!(tx.counts().delayed, 1);
        // flush_all sends what is held at once (the end of a run).
        tx.send(&8).unwrap();
        tx.flush_all().unwrap();
        assert_eq!(drain(&mut rx), [8]);
    }

    #[test]
    fn without_a_clock_only_losses_apply() {
        let (mut tx, mut rx) = pair("control=delay:20ms,loss:50%", true);
        let sent: u64 = (0..20u64).map(|k| tx.send(&k).unwrap() as u64).sum();
        assert_eq!(tx.holding(), 0);
        assert_eq!(drain(&mut rx).len() as u64, sent);
        assert_eq!(tx.counts().dropped, 20 - sent);
    }
}
