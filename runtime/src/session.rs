//! Pieces of the processes' loops that are the same for all three: the
//! start-up greeting, sequence-number accounting and the end-of-run marker.

use crate::latency::LatencyHistogram;
use crate::part::ChannelCounts;
use etcosim_core::wire::{FLAG_HELLO, FLAG_LAST, Message};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::shutdown::shutdown_requested;
use etcosim_ipc::{IpcError, Payload, Receiver, Sender, WaitResult, WaitStrategy};
use std::time::Duration;

/// Sender-side accounting of one channel: sequence numbers and counts.
#[derive(Clone, Debug, Default)]
pub struct Outbox {
    next_seq: u64,
    sent: u64,
    unreceived: u64,
}

impl Outbox {
    /// Sequence number for the next data message (and counts it as sent).
    pub fn next_seq(&mut self) -> u64 {
        let s = self.next_seq;
        self.next_seq += 1;
        self.sent += 1;
        s
    }
    /// Notes that a data message reached no receiver (none connected).
    pub fn missed(&mut self) {
        self.unreceived += 1;
    }
    /// Data messages sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }
    /// Messages that found no receiver when sent.
    pub fn unreceived(&self) -> u64 {
        self.unreceived
    }
}

/// Receiver-side accounting of one channel: counts and gaps in sequence numbers.
#[derive(Clone, Debug, Default)]
pub struct Inbox {
    expected: Option<u64>,
    incarnation: u32,
    received: u64,
    gaps: u64,
    stale: u64,
}

impl Inbox {
    /// Accounts for data message `seq` from sender incarnation `incarnation`;
    /// returns the number of messages missing before it. A new incarnation
    /// starts a new sequence (what it missed in between is counted from the
    /// senders' totals, not guessed here).
    pub fn accept_from(&mut self, incarnation: u32, seq: u64) -> u64 {
        if incarnation != self.incarnation {
            self.incarnation = incarnation;
            self.expected = None;
        }
        self.accept(seq)
    }

    /// Accounts for data message `seq`; returns the number of messages missing before it.
    pub fn accept(&mut self, seq: u64) -> u64 {
        self.received += 1;
        let missing = match self.expected {
            Some(e) if seq > e => seq - e,
            Some(e) if seq < e => {
                // An older message than the last one: a reordering or a
                // duplicate; counted, never silently merged.
                self.stale += 1;
                0
            }
            _ => 0,
        };
        self.gaps += missing;
        if self.expected.is_none_or(|e| seq >= e) {
            self.expected = Some(seq + 1);
        }
        missing
    }
    /// Data messages received.
    pub fn received(&self) -> u64 {
        self.received
    }
    /// Messages missing in the sequence so far.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }
}

/// Channel counts for the report from both ends known to this process.
pub fn counts(outbox: Option<&Outbox>, inbox: Option<&Inbox>) -> ChannelCounts {
    ChannelCounts {
        sent: outbox.map_or(0, Outbox::sent),
        received: inbox.map_or(0, Inbox::received),
        gaps: inbox.map_or(0, Inbox::gaps),
        ..ChannelCounts::default()
    }
}

/// Sends the start-up greeting once `tx` has a receiver (waiting up to `timeout`).
pub fn greet<T: Payload + Message, S: Sender<T>>(
    tx: &mut S,
    run_hash: u64,
    timeout: Duration,
) -> Result<(), IpcError> {
    tx.wait_connected(1, timeout)?;
    // A receiver counted as connected may not take samples yet (iceoryx2
    // connects a fresh subscriber lazily, and history is 0): a greeting that
    // reached nobody is lost and the plant would wait out its timeout, so
    // send it again until one receiver has it (bounded by `timeout`).
    let deadline = now_ns() + timeout.as_nanos() as u64;
    loop {
        let reached = tx.send_with(|m| {
            let h = m.header_mut();
            h.run_id = run_hash;
            h.seq = u64::MAX;
            h.flags = FLAG_HELLO;
        })?;
        if reached > 0 || now_ns() >= deadline {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Sends the end-of-run marker.
pub fn send_end<T: Payload + Message, S: Sender<T>>(
    tx: &mut S,
    run_hash: u64,
    tick: u64,
) -> Result<(), IpcError> {
    tx.send_with(|m| {
        let h = m.header_mut();
        h.run_id = run_hash;
        h.seq = u64::MAX;
        h.tick = tick;
        h.flags = FLAG_LAST;
    })?;
    Ok(())
}

/// Waits until a greeting arrives on `rx` (data messages that arrive first are
/// returned to `early` in order). Fails after `timeout` naming what it waited for.
pub fn await_greeting<T: Payload + Message, R: Receiver<T>>(
    rx: &mut R,
    timeout: Duration,
    what: &str,
    wait: WaitStrategy,
    mut early: impl FnMut(T),
) -> Result<(), String> {
    let deadline = now_ns() + timeout.as_nanos() as u64;
    loop {
        while let Some(m) = rx.try_receive().map_err(|e| e.to_string())? {
            if m.header().flags & FLAG_HELLO != 0 {
                return Ok(());
            }
            early(m);
        }
        match rx.wait(Some(deadline), wait).map_err(|e| e.to_string())? {
            WaitResult::Ready => {}
            WaitResult::DeadlinePassed => {
                return Err(format!("no greeting from the {what} within {:.1} s", timeout.as_secs_f64()));
            }
            WaitResult::Shutdown => return Err(format!("shut down while waiting for the {what}")),
        }
    }
}

/// Records `now − stamp` when the stamp is set and not in the future.
#[inline]
pub fn record_since(h: &mut LatencyHistogram, stamp_ns: u64, now: u64) {
    if stamp_ns != 0 && now >= stamp_ns {
        h.record(now - stamp_ns);
    }
}

/// Samples resident memory at most once per `every_ns` into a part's `rss_samples`.
#[derive(Clone, Debug)]
pub struct RssSampler {
    started_ns: u64,
    last_ns: u64,
    every_ns: u64,
}

impl RssSampler {
    /// Samples every second, timed from `started_ns`.
    pub fn new(started_ns: u64) -> Self {
        Self { started_ns, last_ns: 0, every_ns: 1_000_000_000 }
    }

    /// Takes a sample if one is due; returns it.
    pub fn maybe_sample(&mut self, now: u64, samples: &mut Vec<(f64, u64)>) -> Option<u64> {
        if self.last_ns != 0 && now.saturating_sub(self.last_ns) < self.every_ns {
            return None;
        }
        self.last_ns = now;
        let rss = crate::usage::rss_kib().unwrap_or(0);
        samples.push((now.saturating_sub(self.started_ns) as f64 * 1e-9, rss));
        Some(rss)
    }
}

/// Whether a shutdown was requested (SIGINT/SIGTERM, or the launcher died).
pub fn stopping() -> bool {
    shutdown_requested()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inbox_counts_gaps_and_stale_messages() {
        let mut i = Inbox::default();
        assert_eq!(i.accept(0), 0);
        assert_eq!(i.accept(1), 0);
        assert_eq!(i.accept(4), 2);
        assert_eq!(i.accept(3), 0);
        assert_eq!(i.accept(5), 0);
        assert_eq!((i.received(), i.gaps(), i.stale), (5, 2, 1));
    }

    #[test]
    fn a_late_first_message_is_not_a_gap() {
        // A restarted receiver joins in the middle of the stream.
        let mut i = Inbox::default();
        assert_eq!(i.accept(1000), 0);
        assert_eq!(i.accept(1001), 0);
        assert_eq!(i.gaps(), 0);
    }

    #[test]
    fn outbox_numbers_from_zero() {
        let mut o = Outbox::default();
        assert_eq!((o.next_seq(), o.next_seq(), o.sent()), (0, 1, 2));
    }
}
