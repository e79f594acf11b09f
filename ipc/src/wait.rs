//! How a receiver waits for data: block, spin then block, busy-poll, or a
//! poll aimed at the instant the data is due (predictive).
//!
//! Three processes share two vCPUs, so the default is to block: the
//! receiver sleeps in `ppoll` on its wake-up descriptor (the iceoryx2
//! listener's socket, the Unix socket) and on the shutdown eventfd, with a
//! nanosecond timeout. iceoryx2's own `Listener::timed_wait` is not used:
//! it sets a socket receive timeout, which the kernel rounds to 4 ms ticks
//! on this machine (and a timeout under 1 µs means "forever"); the WaitSet
//! rounds to whole milliseconds.
//!
//! Spinning trades a CPU for the wake-up cost (3.7 µs on the same vCPU,
//! ~23 µs with a millisecond tail across vCPUs on the project's VM):
//! [`WaitStrategy::SpinThenBlock`] polls for a bounded time first, then
//! blocks; [`WaitStrategy::BusyPoll`] polls until data or the deadline. A
//! spinner starves whatever shares its vCPU — with three processes on two
//! vCPUs that may be the very producer it waits for — so busy polling is
//! only for a process that has a core to itself. Every spin is bounded:
//! by `spin_ns`, by the deadline, and without a deadline by
//! [`BUSY_POLL_MAX_NS`], after which it blocks.
//!
//! [`WaitStrategy::Predictive`] polls only where the data is due: the
//! caller, which knows the loop's schedule (the plant's deadline grid),
//! passes a [`PollWindow`] to [`wait_window`], which blocks until the window
//! opens, polls to its end, yielding the CPU between checks (so that a
//! process sharing the core still runs), and blocks again after it. Without
//! a window a predictive wait blocks. A poll that is aimed costs a few per
//! cent of a core where an unaimed spin costs all of it.
//!
//! [`wait_on`] holds the strategy logic once for every transport; a
//! transport supplies two primitives through the
//! [`Receiver`] trait: a non-blocking
//! readiness check and a bounded block.

use std::fmt;

use crate::clock::now_ns;
use crate::error::IpcError;
use crate::shutdown::shutdown_requested;
use crate::transport::{Payload, Receiver};

/// Spin time of `"spin-then-block"` without an explicit value: 50 µs (about
/// the reply time of a same-core hop, see `iceoryx2-notes.md`).
pub const DEFAULT_SPIN_NS: u64 = 50_000;
/// Longest accepted `spin_ns`: 10 ms. Longer spins starve the other
/// processes; use `busy-poll` with a deadline instead.
pub const MAX_SPIN_NS: u64 = 10_000_000;
/// Poll window of `"predictive"` without an explicit value: 50 µs after the
/// instant the data is due (see [`PollWindow`]).
pub const DEFAULT_PREDICTIVE_WINDOW_NS: u64 = 50_000;
/// Longest accepted predictive window: 1 ms (a window that long is a spin).
pub const MAX_PREDICTIVE_WINDOW_NS: u64 = 1_000_000;
/// How long `busy-poll` spins when the wait has no deadline (100 ms); it then blocks.
pub const BUSY_POLL_MAX_NS: u64 = 100_000_000;
/// Longest single block (100 ms): waits re-check the shutdown flag at least
/// this often even where no descriptor can signal it.
pub const MAX_BLOCK_SLICE_NS: u64 = 100_000_000;

/// How a receiver waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WaitStrategy {
    /// Sleep in `ppoll` until data, deadline or shutdown (`"block"`). The default.
    #[default]
    Block,
    /// Poll for data for at most `spin_ns` (and never past the deadline), then
    /// block (`"spin-then-block"`, `"spin-then-block:20000"`).
    SpinThenBlock {
        /// Longest spin in nanoseconds (at most [`MAX_SPIN_NS`]).
        spin_ns: u64,
    },
    /// Poll until data or the deadline (`"busy-poll"`); without a deadline,
    /// poll at most [`BUSY_POLL_MAX_NS`], then block. Only for a process that
    /// has a core to itself.
    BusyPoll,
    /// Block, except in the poll window the caller aims at the instant its
    /// data is due ([`wait_window`]): it polls from just before that instant
    /// to `window_ns` after it, then blocks (`"predictive"`,
    /// `"predictive:30000"`). Every poll is bounded by the window.
    Predictive {
        /// How long after the due instant the poll goes on, ns (at most
        /// [`MAX_PREDICTIVE_WINDOW_NS`]).
        window_ns: u64,
    },
}

/// A wait-strategy string could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "invalid wait strategy {value:?}: {reason} (expected \"block\", \"spin-then-block\", \"spin-then-block:<ns>\", \"busy-poll\", \"predictive\" or \"predictive:<ns>\")"
)]
pub struct WaitStrategyParseError {
    /// The rejected value.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl WaitStrategy {
    /// Parses `"block"`, `"spin-then-block"` (spins [`DEFAULT_SPIN_NS`]),
    /// `"spin-then-block:<ns>"` (1 ..= [`MAX_SPIN_NS`]), `"busy-poll"`,
    /// `"predictive"` (window [`DEFAULT_PREDICTIVE_WINDOW_NS`]) or
    /// `"predictive:<ns>"` (1 ..= [`MAX_PREDICTIVE_WINDOW_NS`]).
    pub fn parse(value: &str) -> Result<Self, WaitStrategyParseError> {
        let err = |reason: String| WaitStrategyParseError { value: value.to_owned(), reason };
        let v = value.trim();
        match v {
            "block" => return Ok(WaitStrategy::Block),
            "busy-poll" => return Ok(WaitStrategy::BusyPoll),
            "spin-then-block" => return Ok(WaitStrategy::SpinThenBlock { spin_ns: DEFAULT_SPIN_NS }),
            "predictive" => return Ok(WaitStrategy::Predictive { window_ns: DEFAULT_PREDICTIVE_WINDOW_NS }),
            _ => {}
        }
        if let Some(ns) = v.strip_prefix("predictive:") {
            let window_ns: u64 =
                ns.trim().parse().map_err(|_| err(format!("{ns:?} is not a number of nanoseconds")))?;
            if window_ns == 0 || window_ns > MAX_PREDICTIVE_WINDOW_NS {
                return Err(err(format!(
                    "poll window {window_ns} ns is outside 1..={MAX_PREDICTIVE_WINDOW_NS}"
                )));
            }
            return Ok(WaitStrategy::Predictive { window_ns });
        }
        let Some(ns) = v.strip_prefix("spin-then-block:") else {
            return Err(err("unknown strategy".into()));
        };
        let spin_ns: u64 =
            ns.trim().parse().map_err(|_| err(format!("{ns:?} is not a number of nanoseconds")))?;
        if spin_ns == 0 || spin_ns > MAX_SPIN_NS {
            return Err(err(format!("spin time {spin_ns} ns is outside 1..={MAX_SPIN_NS}")));
        }
        Ok(WaitStrategy::SpinThenBlock { spin_ns })
    }

    /// Whether a wait with this strategy has a spin phase
    /// ([`WaitStrategy::spin_end`]); the blocking ones skip its clock read.
    #[inline]
    pub fn spins(self) -> bool {
        matches!(self, WaitStrategy::SpinThenBlock { .. } | WaitStrategy::BusyPoll)
    }

    /// When the spin phase of a wait starting at `now` ends (absolute ns);
    /// `None` for no spin. Never after `deadline`.
    pub fn spin_end(self, now: u64, deadline: Option<u64>) -> Option<u64> {
        let end = match self {
            WaitStrategy::Block | WaitStrategy::Predictive { .. } => return None,
            WaitStrategy::SpinThenBlock { spin_ns } => now.saturating_add(spin_ns.min(MAX_SPIN_NS)),
            WaitStrategy::BusyPoll => match deadline {
                Some(d) => d,
                None => now.saturating_add(BUSY_POLL_MAX_NS),
            },
        };
        Some(match deadline {
            Some(d) => end.min(d),
            None => end,
        })
    }
}

impl fmt::Display for WaitStrategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitStrategy::Block => f.write_str("block"),
            WaitStrategy::SpinThenBlock { spin_ns } => write!(f, "spin-then-block:{spin_ns}"),
            WaitStrategy::BusyPoll => f.write_str("busy-poll"),
            WaitStrategy::Predictive { window_ns } => write!(f, "predictive:{window_ns}"),
        }
    }
}

impl std::str::FromStr for WaitStrategy {
    type Err = WaitStrategyParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl WaitStrategy {
    /// The strategy's name without its parameter: `block`,
    /// `spin-then-block`, `busy-poll` or `predictive`.
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Block => "block",
            WaitStrategy::SpinThenBlock { .. } => "spin-then-block",
            WaitStrategy::BusyPoll => "busy-poll",
            WaitStrategy::Predictive { .. } => "predictive",
        }
    }

    /// The poll window after the due instant, for [`WaitStrategy::Predictive`].
    pub fn predictive_window_ns(self) -> Option<u64> {
        match self {
            WaitStrategy::Predictive { window_ns } => Some(window_ns.min(MAX_PREDICTIVE_WINDOW_NS)),
            _ => None,
        }
    }
}

/// Where a predictive wait polls: from `from_ns` to `until_ns` (absolute
/// CLOCK_MONOTONIC ns); before and after it, it blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PollWindow {
    /// When polling starts (the block before it ends here).
    pub from_ns: u64,
    /// When polling ends (at most [`MAX_PREDICTIVE_WINDOW_NS`] plus the lead
    /// after `from_ns`; longer windows are cut there).
    pub until_ns: u64,
}

/// What a windowed wait did, besides its result: for the caller's estimate
/// of how late its own timer wakes and for the CPU the polls cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WindowOutcome {
    /// How late after `from_ns` the poll started when the block before the
    /// window ended by its timeout (`None`: data came first, or the window
    /// had opened already).
    pub woke_late_ns: Option<u64>,
    /// Time spent polling, ns.
    pub polled_ns: u64,
    /// Whether the data came while polling (a hit of the window).
    pub hit: bool,
}

/// Longest span a window may poll: the window plus as much lead again.
const MAX_POLL_SPAN_NS: u64 = 2 * MAX_PREDICTIVE_WINDOW_NS;

/// The predictive wait (see the module docs): blocks until `window.from_ns`,
/// polls until `window.until_ns` with `sched_yield` between checks, then
/// blocks until the deadline. Data takes precedence as in [`wait_on`]. The
/// poll is bounded by the window, the window by [`MAX_POLL_SPAN_NS`], and
/// both by the deadline.
pub fn wait_window<T: Payload, R: Receiver<T> + ?Sized>(
    rx: &mut R,
    window: PollWindow,
    deadline_ns: Option<u64>,
    honour_shutdown: bool,
) -> Result<(WaitResult, WindowOutcome), IpcError> {
    let mut outcome = WindowOutcome::default();
    let cap = |t: u64| deadline_ns.map_or(t, |d| t.min(d));
    let from = cap(window.from_ns);
    let until = cap(window.until_ns.min(window.from_ns.saturating_add(MAX_POLL_SPAN_NS)));
    // Before the window: block, as `block` does.
    let mut blocked = false;
    loop {
        if rx.poll_ready()? {
            return Ok((WaitResult::Ready, outcome));
        }
        if honour_shutdown && shutdown_requested() {
            return Ok((WaitResult::Shutdown, outcome));
        }
        let now = now_ns();
        if now >= from {
            // Judged only when a timer brought us here, not when the window
            // had opened before the wait began.
            if blocked && now < until {
                outcome.woke_late_ns = Some(now - from);
            }
            break;
        }
        rx.block_for((from - now).min(MAX_BLOCK_SLICE_NS), honour_shutdown)?;
        blocked = true;
    }
    // The window: poll, giving the core to whoever else wants it between checks.
    let start = now_ns();
    let mut now = start;
    while now < until {
        if rx.poll_ready()? {
            outcome.polled_ns = now_ns().saturating_sub(start);
            outcome.hit = true;
            return Ok((WaitResult::Ready, outcome));
        }
        if honour_shutdown && shutdown_requested() {
            outcome.polled_ns = now_ns().saturating_sub(start);
            return Ok((WaitResult::Shutdown, outcome));
        }
        crate::rt::yield_cpu();
        now = now_ns();
    }
    outcome.polled_ns = now.saturating_sub(start);
    // After the window: block until the deadline.
    Ok((block_until(rx, deadline_ns, honour_shutdown)?, outcome))
}

/// The blocking part of every wait: data, the deadline or a shutdown
/// request, whichever comes first (data first when several hold).
fn block_until<T: Payload, R: Receiver<T> + ?Sized>(
    rx: &mut R,
    deadline_ns: Option<u64>,
    honour_shutdown: bool,
) -> Result<WaitResult, IpcError> {
    loop {
        if rx.poll_ready()? {
            return Ok(WaitResult::Ready);
        }
        if honour_shutdown && shutdown_requested() {
            return Ok(WaitResult::Shutdown);
        }
        match block_slice(now_ns(), deadline_ns) {
            None => return Ok(WaitResult::DeadlinePassed),
            Some(slice) => rx.block_for(slice, honour_shutdown)?,
        }
    }
}

/// Why a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitResult {
    /// Data is ready: drain with `try_receive` until it returns `None`.
    Ready,
    /// The deadline passed and nothing arrived.
    DeadlinePassed,
    /// A shutdown was requested and nothing is ready.
    Shutdown,
}

/// How long the next block may last: until the deadline, at most
/// [`MAX_BLOCK_SLICE_NS`]; `None` when the deadline has passed.
pub fn block_slice(now: u64, deadline: Option<u64>) -> Option<u64> {
    match deadline {
        Some(d) if now >= d => None,
        Some(d) => Some((d - now).min(MAX_BLOCK_SLICE_NS)),
        None => Some(MAX_BLOCK_SLICE_NS),
    }
}

/// The wait loop shared by all transports (see the module docs). Data
/// takes precedence: `Ready` is returned whenever data is there, even after
/// the deadline or a shutdown request, so nothing in flight is left behind.
pub fn wait_on<T: Payload, R: Receiver<T> + ?Sized>(
    rx: &mut R,
    deadline_ns: Option<u64>,
    strategy: WaitStrategy,
    honour_shutdown: bool,
) -> Result<WaitResult, IpcError> {
    if rx.poll_ready()? {
        return Ok(WaitResult::Ready);
    }
    // A blocking strategy goes straight to the block: no clock read for a
    // spin phase it does not have (this wait runs once per message).
    let spin_end = if strategy.spins() { strategy.spin_end(now_ns(), deadline_ns) } else { None };
    if let Some(spin_end) = spin_end {
        loop {
            if rx.poll_ready()? {
                return Ok(WaitResult::Ready);
            }
            if honour_shutdown && shutdown_requested() {
                return Ok(WaitResult::Shutdown);
            }
            if now_ns() >= spin_end {
                break;
            }
            std::hint::spin_loop();
        }
    }
    block_until(rx, deadline_ns, honour_shutdown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strategies_parse_and_print() {
        assert_eq!(WaitStrategy::parse("block").unwrap(), WaitStrategy::Block);
        assert_eq!(WaitStrategy::parse("busy-poll").unwrap(), WaitStrategy::BusyPoll);
        assert_eq!(
            WaitStrategy::parse("spin-then-block").unwrap(),
            WaitStrategy::SpinThenBlock { spin_ns: DEFAULT_SPIN_NS }
        );
        let s = WaitStrategy::parse("spin-then-block:20000").unwrap();
        assert_eq!(s, WaitStrategy::SpinThenBlock { spin_ns: 20_000 });
        assert_eq!(s.to_string().parse::<WaitStrategy>().unwrap(), s);
        assert_eq!(
            WaitStrategy::parse("predictive").unwrap(),
            WaitStrategy::Predictive { window_ns: DEFAULT_PREDICTIVE_WINDOW_NS }
        );
        let p = WaitStrategy::parse("predictive:30000").unwrap();
        assert_eq!(p, WaitStrategy::Predictive { window_ns: 30_000 });
        assert_eq!(p.to_string().parse::<WaitStrategy>().unwrap(), p);
        assert_eq!(p.predictive_window_ns(), Some(30_000));
        assert_eq!(WaitStrategy::Block.predictive_window_ns(), None);
        // Without a window, a predictive wait does not spin.
        assert_eq!(p.spin_end(5, Some(100)), None);
        for bad in [
            "predictive:",
            "predictive:0",
            "predictive:2000000",
            "predictive:-5",
            "",
            "spin",
            "spin-then-block:",
            "spin-then-block:x",
            "spin-then-block:0",
            "spin-then-block:20000000",
        ] {
            let e = WaitStrategy::parse(bad).unwrap_err();
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn spins_are_bounded_by_spin_time_deadline_and_cap() {
        let now = 1_000;
        assert_eq!(WaitStrategy::Block.spin_end(now, Some(5_000)), None);
        assert!(!WaitStrategy::Block.spins() && !WaitStrategy::Predictive { window_ns: 1 }.spins());
        let s = WaitStrategy::SpinThenBlock { spin_ns: 100 };
        assert!(WaitStrategy::BusyPoll.spins() && s.spins());
        assert_eq!(s.spin_end(now, None), Some(1_100));
        assert_eq!(s.spin_end(now, Some(1_050)), Some(1_050));
        assert_eq!(WaitStrategy::BusyPoll.spin_end(now, Some(9_000)), Some(9_000));
        assert_eq!(WaitStrategy::BusyPoll.spin_end(now, None), Some(now + BUSY_POLL_MAX_NS));
        // Even a hand-built spin is capped.
        let huge = WaitStrategy::SpinThenBlock { spin_ns: u64::MAX };
        assert_eq!(huge.spin_end(now, None), Some(now + MAX_SPIN_NS));
    }

    #[test]
    fn block_slices_end_at_the_deadline() {
        assert_eq!(block_slice(10, Some(5)), None);
        assert_eq!(block_slice(10, Some(10)), None);
        assert_eq!(block_slice(10, Some(15)), Some(5));
        assert_eq!(block_slice(0, Some(u64::MAX)), Some(MAX_BLOCK_SLICE_NS));
        assert_eq!(block_slice(0, None), Some(MAX_BLOCK_SLICE_NS));
    }
}
