//! The send/wait/receive interface the processes and benchmarks program against.
//!
//! A [`Transport`] makes [`Sender`]s and [`Receiver`]s for named channels of
//! one run. Three implementations run the very same loop code:
//!
//! | transport | where | copies | waiting |
//! |---|---|---|---|
//! | [`Iox2Transport`] (production) | processes on one machine | none: loan, fill in place, send | `ppoll` on the iceoryx2 listener's socket |
//! | [`UdsTransport`] (baseline) | processes on one machine | two (into and out of the kernel) | `ppoll` on the socket |
//! | [`LocalTransport`] (baseline) | threads of one process | one into, one out of the channel | crossbeam's parking, in slices |
//! | [`ZenohTransport`] (across hosts) | processes anywhere a TCP or Unix-socket link reaches | into the session, over the link, into the receiver's queue | `ppoll` on an eventfd the Zenoh callback writes |
//!
//! Semantics common to all four, so a baseline measures the transport and
//! nothing else:
//! - a message sent while no receiver is connected is dropped; `send`
//!   returns how many receivers got it (0 then). Start-up therefore waits
//!   with [`Sender::wait_connected`] before the first message;
//! - each receiver has a queue of [`crate::settings::channel_settings`]`(channel).buffer`
//!   messages; when it is full the *oldest* is overwritten (the UDS
//!   baseline instead drops the *newest*, see [`uds`]) and the loss shows up
//!   as a gap in the messages' sequence numbers;
//! - one wake-up may stand for several messages or none: after
//!   [`Receiver::wait`] returns [`WaitResult::Ready`], drain with
//!   [`Receiver::try_receive`] until it returns `None`;
//! - payloads are plain `#[repr(C)]` data ([`Payload`]); a channel carries one
//!   type, and opening it with another fails with
//!   [`IpcError::IncompatibleType`].
//!
//! iceoryx2 ports are single-threaded: an [`Iox2Transport`] and its ports
//! stay on the thread that made them (each thread or process makes its own
//! transport, i.e. its own node). When the processes outgrow one machine,
//! [`ZenohTransport`] carries the same loop across hosts.

pub mod iox;
pub mod local;
pub mod uds;
pub mod zenoh;

use std::fmt;
use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;

pub use self::zenoh::{ZenohEndpoint, ZenohOptions, ZenohReceiver, ZenohSender, ZenohTransport};
pub use iox::{Iox2Receiver, Iox2Sender, Iox2Transport};
pub use local::{LocalReceiver, LocalSender, LocalTransport};
pub use uds::{UdsReceiver, UdsSender, UdsTransport};

use crate::clock::now_ns;
use crate::error::IpcError;
use crate::names::RunId;
use crate::shutdown::shutdown_requested;
use crate::wait::{PollWindow, WaitResult, WaitStrategy, WindowOutcome, wait_on, wait_window};

/// A message type every transport can carry: plain, fixed-size, pointer-free
/// `#[repr(C)]` data with a `Default` (the zero-copy send starts from it)
/// and `#[derive(ZeroCopySend)]` (use [`crate::ZeroCopySend`]). Give it a
/// `#[type_name("...")]` so processes built separately agree on its name.
/// Zero-sized types are rejected by the socket transport.
pub trait Payload: Copy + Send + Default + Debug + ZeroCopySend + 'static {}

impl<T: Copy + Send + Default + Debug + ZeroCopySend + 'static> Payload for T {}

/// A [`Payload`] for which every byte pattern of its size is a valid value
/// (integers, floats and arrays of them; no `bool`, `char`, enum or
/// `NonZero`), so a slot may be handed out with whatever bytes it holds.
/// [`Sender::send_reusing`] needs it.
///
/// # Safety
/// Implement it only for such types: `send_reusing` hands out slots that
/// were never reset, and reading one as a `T` is undefined behaviour if
/// some byte pattern is not a valid `T`.
pub unsafe trait AnyBitPattern: Payload {}

/// The name and size of a payload type, as printed in errors: `` `etcosim::StateSample/1` (312 bytes) ``.
pub(crate) fn describe_type<T: Payload>() -> String {
    format!("`{}` ({} bytes)", payload_type_name::<T>(), std::mem::size_of::<T>())
}

/// Refuses a zero-sized payload on a transport that sends its bytes (`reason` says why there).
pub(crate) fn check_not_empty<T: Payload>(
    transport: TransportKind,
    endpoint: &str,
    reason: &str,
) -> Result<(), IpcError> {
    if std::mem::size_of::<T>() == 0 {
        return Err(IpcError::UnsupportedPayload {
            transport,
            endpoint: endpoint.to_owned(),
            type_name: payload_type_name::<T>().to_owned(),
            size: 0,
            reason: reason.into(),
        });
    }
    Ok(())
}

/// The payload's type name (its `#[type_name]`, else the Rust path).
pub(crate) fn payload_type_name<T: Payload>() -> &'static str {
    // SAFETY: type_name is unsafe only because implementors promise a layout;
    // reading it has no precondition.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// Which transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TransportKind {
    /// iceoryx2 zero-copy shared memory (`"iceoryx2"`).
    Iceoryx2,
    /// Unix domain sockets (`"uds"`).
    UnixSocket,
    /// crossbeam channels between threads (`"in-process"`).
    InProcess,
    /// Zenoh publish-subscribe over TCP or Unix sockets, across hosts (`"zenoh"`).
    Zenoh,
}

impl TransportKind {
    /// All transports.
    pub const ALL: [TransportKind; 4] =
        [TransportKind::Iceoryx2, TransportKind::UnixSocket, TransportKind::InProcess, TransportKind::Zenoh];

    /// `"iceoryx2"`, `"uds"`, `"in-process"` or `"zenoh"`.
    pub const fn name(self) -> &'static str {
        match self {
            TransportKind::Iceoryx2 => "iceoryx2",
            TransportKind::UnixSocket => "uds",
            TransportKind::InProcess => "in-process",
            TransportKind::Zenoh => "zenoh",
        }
    }

    /// Parses a transport name: `"iceoryx2"` (or `"iox2"`), `"uds"` (or
    /// `"unix"`), `"in-process"` (or `"local"`, `"crossbeam"`), `"zenoh"`.
    pub fn parse(value: &str) -> Result<Self, TransportParseError> {
        match value.trim() {
            "iceoryx2" | "iox2" => Ok(TransportKind::Iceoryx2),
            "uds" | "unix" => Ok(TransportKind::UnixSocket),
            "in-process" | "local" | "crossbeam" => Ok(TransportKind::InProcess),
            "zenoh" => Ok(TransportKind::Zenoh),
            _ => Err(TransportParseError { value: value.to_owned() }),
        }
    }

    /// True when the transport connects separate processes.
    pub const fn crosses_processes(self) -> bool {
        !matches!(self, TransportKind::InProcess)
    }
}

/// A transport name could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid transport {value:?} (expected \"iceoryx2\", \"uds\", \"in-process\" or \"zenoh\")")]
pub struct TransportParseError {
    /// The rejected value.
    pub value: String,
}

impl fmt::Display for TransportKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TransportKind {
    type Err = TransportParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

/// How often `wait_connected` re-checks the peer count.
const CONNECT_POLL_NS: u64 = 1_000_000;

/// Polls `count` every millisecond until it reaches `want`, `timeout`
/// passes, or a shutdown is requested.
fn wait_for_peers(
    transport: TransportKind,
    endpoint: &str,
    peers: &'static str,
    want: usize,
    timeout: Duration,
    mut count: impl FnMut() -> Result<usize, IpcError>,
) -> Result<usize, IpcError> {
    let start = now_ns();
    let deadline = start.saturating_add(timeout.as_nanos().min(u64::MAX as u128) as u64);
    loop {
        let have = count()?;
        if have >= want {
            return Ok(have);
        }
        if shutdown_requested() {
            return Err(IpcError::ShutdownRequested {
                transport,
                endpoint: endpoint.to_owned(),
                action: if peers.starts_with('r') { "waiting for receivers" } else { "waiting for senders" },
            });
        }
        let now = now_ns();
        if now >= deadline {
            return Err(IpcError::NotConnected {
                transport,
                endpoint: endpoint.to_owned(),
                peers,
                have,
                want,
                waited_ms: (now - start) / 1_000_000,
            });
        }
        // A sleep cannot fail except with a bad deadline, which now + 1 ms is not.
        let _ = crate::clock::sleep_until_ns(now.saturating_add(CONNECT_POLL_NS).min(deadline));
    }
}

/// The sending end of a channel.
pub trait Sender<T: Payload> {
    /// The transport it belongs to.
    fn kind(&self) -> TransportKind;

    /// The channel's service name, `etcosim/<run-id>/<channel>`.
    fn endpoint(&self) -> &str;

    /// Sends one message written in place by `fill`, which gets a
    /// `T::default()` to modify. With iceoryx2 the slot is the shared-memory
    /// sample itself (zero-copy: loan, fill, send, then notify the
    /// receivers' listeners). Returns how many receivers got the message
    /// (0 when none is connected: the message is dropped).
    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError>;

    /// Like [`Sender::send_with`], but `fill` gets the slot as it is, not
    /// reset to `T::default()`: for a large message whose sender rewrites
    /// only part of it (a header over an opaque body), so no send pays for
    /// clearing bytes it does not touch. What the untouched bytes hold is
    /// unspecified (zeros or an earlier message of this sender): `fill`
    /// must write every field the receivers read. With iceoryx2 the slot is
    /// a loaned shared-memory sample used as is; with Unix sockets the
    /// sender's staging buffer. The default, for transports that copy the
    /// message by value anyway, is [`Sender::send_with`].
    fn send_reusing(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError>
    where
        T: AnyBitPattern,
    {
        self.send_with(fill)
    }

    /// Sends a copy of `value` (see [`Sender::send_with`]).
    fn send(&mut self, value: &T) -> Result<usize, IpcError> {
        self.send_with(|slot| *slot = *value)
    }

    /// How many receivers are connected now (a message sent now reaches that many).
    fn receiver_count(&mut self) -> Result<usize, IpcError>;

    /// Runs the sender's side of a send without sending: with iceoryx2 a
    /// slot is loaned, written and given back, so that a message after a
    /// long quiet stretch finds the loan path and the slot in cache. Sends
    /// nothing and counts nothing. The default, for transports whose send
    /// is a system call on a copy, does nothing.
    fn warm(&mut self) -> Result<(), IpcError> {
        Ok(())
    }

    /// Waits until at least `min_receivers` receivers are connected; returns
    /// their number, or [`IpcError::NotConnected`] after `timeout`, or
    /// [`IpcError::ShutdownRequested`]. Polls every millisecond (a start-up
    /// step, not a hot path).
    fn wait_connected(&mut self, min_receivers: usize, timeout: Duration) -> Result<usize, IpcError> {
        let (kind, endpoint) = (self.kind(), self.endpoint().to_owned());
        wait_for_peers(kind, &endpoint, "receiver(s)", min_receivers, timeout, || self.receiver_count())
    }
}

/// The receiving end of a channel.
pub trait Receiver<T: Payload> {
    /// The transport it belongs to.
    fn kind(&self) -> TransportKind;

    /// The channel's service name, `etcosim/<run-id>/<channel>`.
    fn endpoint(&self) -> &str;

    /// Reads the message in place, without copying it out (zero-copy with
    /// iceoryx2: `f` sees the shared-memory sample): returns `f`'s result, or
    /// `None` when no message is waiting. Never blocks.
    fn receive_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError>;

    /// Takes the oldest waiting message, or `None`. Never blocks.
    fn try_receive(&mut self) -> Result<Option<T>, IpcError> {
        self.receive_with(|v| *v)
    }

    /// How many senders are connected now.
    fn sender_count(&mut self) -> Result<usize, IpcError>;

    /// Waits until at least `min_senders` senders are connected (see
    /// [`Sender::wait_connected`]).
    fn wait_connected(&mut self, min_senders: usize, timeout: Duration) -> Result<usize, IpcError> {
        let (kind, endpoint) = (self.kind(), self.endpoint().to_owned());
        wait_for_peers(kind, &endpoint, "sender(s)", min_senders, timeout, || self.sender_count())
    }

    /// Building block of [`Receiver::wait`]: true when a message is waiting.
    /// Never blocks; may move a message from the kernel into the receiver.
    fn poll_ready(&mut self) -> Result<bool, IpcError>;

    /// Building block of [`Receiver::wait`]: blocks for at most `timeout_ns`
    /// or until a wake-up (data, or a shutdown request when
    /// `wake_on_shutdown`). May return early for no reason; must not return
    /// early again and again for the same reason (that would be a spin).
    fn block_for(&mut self, timeout_ns: u64, wake_on_shutdown: bool) -> Result<(), IpcError>;

    /// Waits until data is ready, the absolute CLOCK_MONOTONIC deadline
    /// `deadline_ns` has passed (`None`: no deadline), or a shutdown was
    /// requested, waiting as `strategy` says. Data takes precedence: if a
    /// message is waiting the result is [`WaitResult::Ready`]. A peer's death
    /// does not wake the wait: use a deadline to notice silence.
    fn wait(&mut self, deadline_ns: Option<u64>, strategy: WaitStrategy) -> Result<WaitResult, IpcError> {
        wait_on(self, deadline_ns, strategy, true)
    }

    /// Like [`Receiver::wait`] but ignores shutdown requests, for draining
    /// in-flight messages after a shutdown; the deadline is mandatory so the
    /// drain ends.
    fn wait_ignoring_shutdown(
        &mut self,
        deadline_ns: u64,
        strategy: WaitStrategy,
    ) -> Result<WaitResult, IpcError> {
        wait_on(self, Some(deadline_ns), strategy, false)
    }

    /// Waits as [`Receiver::wait`], polling only inside `window` (the
    /// predictive wait, [`crate::wait::wait_window`]); also says how late the
    /// window opened and how long it polled.
    fn wait_in_window(
        &mut self,
        window: PollWindow,
        deadline_ns: Option<u64>,
    ) -> Result<(WaitResult, WindowOutcome), IpcError> {
        wait_window(self, window, deadline_ns, true)
    }
}

/// Makes the senders and receivers of one run.
pub trait Transport {
    /// The sender type for payload `T`.
    type Sender<T: Payload>: Sender<T>;
    /// The receiver type for payload `T`.
    type Receiver<T: Payload>: Receiver<T>;

    /// Which transport this is.
    fn kind(&self) -> TransportKind;

    /// The run whose channels it makes.
    fn run_id(&self) -> &RunId;

    /// A sender on `channel` (a [`crate::Channel::name`] or a benchmark's own
    /// name, `[a-z0-9_-]`) carrying `T`.
    fn sender<T: Payload>(&self, channel: &str) -> Result<Self::Sender<T>, IpcError>;

    /// A receiver on `channel` carrying `T`.
    fn receiver<T: Payload>(&self, channel: &str) -> Result<Self::Receiver<T>, IpcError>;

    /// One timed round trip to the clock of process `peer` (a role name),
    /// for estimating the offset between two hosts' clocks. `None` where the
    /// transport joins processes of one host only (iceoryx2, Unix sockets,
    /// in-process: one CLOCK_MONOTONIC by construction), or the peer did not
    /// answer within `timeout`.
    fn probe_clock(&self, _peer: &str, _timeout: std::time::Duration) -> Option<crate::clock::ClockProbe> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transport_kinds_parse_and_print() {
        for k in TransportKind::ALL {
            assert_eq!(TransportKind::parse(k.name()).unwrap(), k);
        }
        assert_eq!("iox2".parse::<TransportKind>().unwrap(), TransportKind::Iceoryx2);
        assert_eq!("local".parse::<TransportKind>().unwrap(), TransportKind::InProcess);
        assert_eq!("zenoh".parse::<TransportKind>().unwrap(), TransportKind::Zenoh);
        let e = TransportKind::parse("zenoh2").unwrap_err();
        assert!(e.to_string().contains("\"zenoh2\"") && e.to_string().contains("\"zenoh\""));
    }
}
