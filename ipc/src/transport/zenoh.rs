//! The transport across hosts: Zenoh publish-subscribe (the `zenoh` crate,
//! built with its TCP and Unix-socket links only).
//!
//! A [`ZenohTransport`] is one Zenoh session of a process, in peer mode,
//! with the endpoints it was given and nothing else: it listens only where
//! `--zenoh-listen` says (never on every interface, Zenoh's default), it
//! connects where `--zenoh-connect` says, and multicast scouting is off
//! unless a `--zenoh-config` file mentions it, so two runs on one network
//! never find each other by accident. A channel's key expression is its
//! service name, `etcosim/<run-id>/<channel>`, so the run id is in every key.
//!
//! The semantics are those of the other transports (see [`super`]):
//! - **Drop while no receiver, and a receiver count.** Every receiver
//!   declares a liveliness token `etcosim/<run-id>/<channel>/rx/<id>`,
//!   every sender one under `…/tx/<id>`; each side watches the other's
//!   tokens (a liveliness subscriber with history), so `receiver_count` and
//!   `sender_count` are real counts, kept up to date by Zenoh (a process
//!   that dies loses its tokens when its session's link goes). A receiver
//!   declares its subscriber before its token, and declarations travel in
//!   order on a link, so a sender that sees the token reaches the
//!   subscriber. A send while no receiver token is known is dropped and
//!   returns 0.
//! - **Per-receiver queue depth, oldest overwritten.** A receiver's Zenoh
//!   callback copies each message into the receiver's own queue of
//!   [`crate::settings::channel_settings`]`(channel).buffer` messages and
//!   drops the oldest when it is full (iceoryx2's safe overflow); the loss is
//!   a gap in the messages' sequence numbers. The callback never blocks, so
//!   the link is always read.
//! - **Nothing lost on the way.** Publishers use `CongestionControl::Block`:
//!   when the link's transmission queue is full, `put` waits for room
//!   instead of dropping (`Drop` gives up after `wait_before_drop`, 1 ms by
//!   default, which a loaded 2-core machine exceeds: an earlier attempt lost
//!   15 of 2000 states that way with other tests beside it). Over TCP every
//!   message that entered the queue then arrives, in order; the only loss
//!   left is the receiver's own queue overflowing, which is visible. The
//!   queue of the data priority is set to its maximum (16 batches) so a
//!   burst rarely blocks at all. Messages are `express` (not held back for
//!   batching): each is one hop's latency. Closing a session flushes its
//!   queue. The price: a peer that stops reading altogether (a stopped
//!   process, a dead link not yet noticed) makes a send wait for room, at
//!   most Zenoh's `wait_before_close` (5 s), after which that link is
//!   closed; a peer that runs at all keeps its link drained, since its
//!   callback never blocks.
//! - **Waiting.** The callback also makes an eventfd readable; the receiver
//!   blocks in `ppoll` on it and on the shutdown eventfd with a nanosecond
//!   timeout, so every [`crate::WaitStrategy`] works as with the other
//!   transports.
//! - **Types.** Each message starts with the payload type name's FNV-1a
//!   hash; a receiver of another type (or size) fails with
//!   [`IpcError::IncompatibleType`] on its next receive.
//!
//! Start-up: before opening the session, each `--zenoh-connect` endpoint
//! is tried until it accepts a connection or the start-up timeout passes;
//! a peer that never answers is [`IpcError::PeerUnreachable`], naming the
//! endpoint. Zenoh itself keeps reconnecting afterwards (every 50 ms at
//! first), so a restarted peer is found again.

use std::collections::{HashSet, VecDeque};
use std::fmt;
use std::mem::MaybeUninit;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use zenoh::Wait;
use zenoh::bytes::ZBytes;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use super::{Payload, Receiver, Sender, Transport, TransportKind, describe_type, payload_type_name};
use crate::clock::{ClockProbe, now_ns};
use crate::error::IpcError;
use crate::names::{RunId, service_name};
use crate::settings::channel_settings;
use crate::sys::{EventFd, poll_fds};
use etcosim_core::wire::fnv1a;

const KIND: TransportKind = TransportKind::Zenoh;

/// Bytes before the payload in every message: the type name's hash.
const HEADER: usize = 8;

/// The endpoint forms this build understands, as error messages print them.
pub const ENDPOINT_FORMS: &str = "tcp/<host>:<port> (e.g. tcp/127.0.0.1:7447) or unixsock-stream/<path>";

/// Longest path of a Unix socket (`sun_path` holds 108 bytes with the NUL).
const MAX_UNIX_PATH: usize = 107;

/// A Zenoh endpoint of a link this build has: `tcp/<host>:<port>` or
/// `unixsock-stream/<path>`.
///
/// ```
/// use etcosim_ipc::transport::zenoh::ZenohEndpoint;
/// assert!(ZenohEndpoint::parse("tcp/127.0.0.1:7447").is_ok());
/// assert!(ZenohEndpoint::parse("udp/127.0.0.1:7447").is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ZenohEndpoint {
    text: String,
    kind: EndpointKind,
}

/// What a [`ZenohEndpoint`] points at.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum EndpointKind {
    /// `tcp/<host>:<port>`: a host name, an IPv4 address or a bracketed IPv6 address, and a port.
    Tcp {
        /// The host as written (IPv6 with its brackets).
        host: String,
        /// The port (0: any free port, for listening).
        port: u16,
    },
    /// `unixsock-stream/<path>`: a Unix stream socket at a file path.
    UnixSocket {
        /// The socket's path.
        path: String,
    },
}

/// A `--zenoh-listen` or `--zenoh-connect` value could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid Zenoh endpoint {value:?}: {reason} (expected {ENDPOINT_FORMS})")]
pub struct EndpointParseError {
    /// The rejected value.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ZenohEndpoint {
    /// Parses `tcp/<host>:<port>` or `unixsock-stream/<path>`; the error
    /// names the value, what is wrong, and the allowed forms.
    pub fn parse(value: &str) -> Result<Self, EndpointParseError> {
        let err = |reason: String| EndpointParseError { value: value.to_owned(), reason };
        let v = value.trim();
        if v.contains(['?', '#']) {
            return Err(err("endpoint options (after ? or #) are not taken here; use --zenoh-config".into()));
        }
        let Some((proto, addr)) = v.split_once('/') else {
            return Err(err("it has no protocol".into()));
        };
        let kind = match proto {
            "tcp" => {
                let Some((host, port)) = addr.rsplit_once(':') else {
                    return Err(err("it has no :<port>".into()));
                };
                let port: u16 = port.parse().map_err(|_| err(format!("port {port:?} is not 0 to 65535")))?;
                let bracketed = host.starts_with('[') && host.ends_with(']') && host.len() > 2;
                if host.is_empty() || (!bracketed && host.contains([':', '[', ']', '/', ' '])) {
                    return Err(err(format!("host {host:?} is not a name or an address")));
                }
                EndpointKind::Tcp { host: host.to_owned(), port }
            }
            "unixsock-stream" => {
                if addr.is_empty() {
                    return Err(err("it has no socket path".into()));
                }
                if addr.len() > MAX_UNIX_PATH {
                    return Err(err(format!("the socket path is longer than {MAX_UNIX_PATH} bytes")));
                }
                EndpointKind::UnixSocket { path: addr.to_owned() }
            }
            other => {
                return Err(err(format!(
                    "protocol {other:?} is not built in (this build has tcp and unixsock-stream)"
                )));
            }
        };
        Ok(ZenohEndpoint { text: v.to_owned(), kind })
    }

    /// The endpoint as Zenoh takes it, e.g. `tcp/127.0.0.1:7447`.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// What it points at.
    pub fn kind(&self) -> &EndpointKind {
        &self.kind
    }

    /// A TCP endpoint on the loopback address.
    pub fn loopback_tcp(port: u16) -> Self {
        ZenohEndpoint {
            text: format!("tcp/127.0.0.1:{port}"),
            kind: EndpointKind::Tcp { host: "127.0.0.1".into(), port },
        }
    }
}

impl fmt::Display for ZenohEndpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl std::str::FromStr for ZenohEndpoint {
    type Err = EndpointParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

/// How a process's Zenoh session is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct ZenohOptions {
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (none: listen nowhere).
    pub listen: Vec<ZenohEndpoint>,
    /// Endpoints of peers to connect to, e.g. `tcp/10.0.0.2:7447`.
    pub connect: Vec<ZenohEndpoint>,
    /// A Zenoh JSON5 config file to start from (the endpoints above override its own).
    pub config_file: Option<PathBuf>,
    /// How long a `connect` endpoint may take to answer at start-up, e.g. 10 s.
    pub connect_timeout: Duration,
}

impl Default for ZenohOptions {
    fn default() -> Self {
        ZenohOptions {
            listen: Vec::new(),
            connect: Vec::new(),
            config_file: None,
            connect_timeout: Duration::from_secs(10),
        }
    }
}

/// Checks that `path` is a Zenoh config file Zenoh accepts; the error says why not, on one line.
pub fn check_config_file(path: &std::path::Path) -> Result<(), String> {
    zenoh::Config::from_file(path).map(|_| ()).map_err(|e| format!("{}: {}", path.display(), one_line(&e)))
}

/// A backend error on one line (Zenoh's may span several).
fn one_line(e: &dyn fmt::Display) -> String {
    e.to_string().split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The session's config: the file (or Zenoh's defaults), peer mode, the
/// endpoints given, multicast scouting off unless the file mentions it,
/// fast reconnects, the deepest transmission queue.
fn session_config(options: &ZenohOptions, label: &str) -> Result<zenoh::Config, IpcError> {
    let fail = |what: String| IpcError::backend(KIND, "configure the session of", label, one_line(&what));
    let (mut config, file_text) = match &options.config_file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
            let config =
                zenoh::Config::from_file(path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
            (config, Some(text))
        }
        None => (zenoh::Config::default(), None),
    };
    let list = |eps: &[ZenohEndpoint]| {
        let quoted: Vec<String> = eps.iter().map(|e| format!("{:?}", e.as_str())).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut set = |key: &str, value: String| {
        config.insert_json5(key, &value).map_err(|e| fail(format!("setting {key} to {value}: {e}")))
    };
    if file_text.is_none() {
        set("mode", "\"peer\"".into())?;
    }
    if !file_text.as_deref().is_some_and(|t| t.contains("multicast")) {
        set("scouting/multicast/enabled", "false".into())?;
    }
    if !options.listen.is_empty() || file_text.is_none() {
        set("listen/endpoints", list(&options.listen))?;
    }
    if !options.connect.is_empty() {
        set("connect/endpoints", list(&options.connect))?;
    }
    // Reconnect in the background, soon: the peers of one run start in any order.
    set("connect/timeout_ms", "-1".into())?;
    set("connect/exit_on_failure", "false".into())?;
    set("connect/retry", "{period_init_ms: 50, period_max_ms: 1000, period_increase_factor: 2}".into())?;
    set("transport/link/tx/queue/size/data", "16".into())?;
    Ok(config)
}

/// True when something accepts a connection at `endpoint` now.
fn answers(endpoint: &ZenohEndpoint) -> bool {
    match endpoint.kind() {
        EndpointKind::Tcp { host, port } => {
            let host = host.trim_start_matches('[').trim_end_matches(']');
            let Ok(mut addrs) = std::net::ToSocketAddrs::to_socket_addrs(&(host, *port)) else {
                return false;
            };
            addrs.any(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_millis(200)).is_ok())
        }
        EndpointKind::UnixSocket { path } => std::os::unix::net::UnixStream::connect(path).is_ok(),
    }
}

/// Waits until `endpoint` answers, `timeout` passes, or a shutdown is requested.
fn wait_for_endpoint(endpoint: &ZenohEndpoint, timeout: Duration) -> Result<(), IpcError> {
    let start = now_ns();
    let deadline = start.saturating_add(timeout.as_nanos().min(u64::MAX as u128) as u64);
    loop {
        if answers(endpoint) {
            return Ok(());
        }
        if crate::shutdown::shutdown_requested() {
            return Err(IpcError::ShutdownRequested {
                transport: KIND,
                endpoint: endpoint.to_string(),
                action: "waiting for the peer to answer",
            });
        }
        let now = now_ns();
        if now >= deadline {
            return Err(IpcError::PeerUnreachable {
                transport: KIND,
                endpoint: endpoint.to_string(),
                waited_ms: (now - start) / 1_000_000,
            });
        }
        let _ = crate::clock::sleep_until_ns(now.saturating_add(20_000_000).min(deadline));
    }
}

/// Closes the session when the last clone of its transport goes (flushing
/// what is queued for sending).
struct SessionGuard(zenoh::Session);

impl Drop for SessionGuard {
    fn drop(&mut self) {
        let _ = self.0.close().wait();
    }
}

/// Zenoh transport of one run: one session, shared by its clones. Make one
/// per process ([`ZenohTransport::new`]); threads of one process may share
/// it (a message published in a session reaches that session's own
/// subscribers too).
#[derive(Clone)]
pub struct ZenohTransport {
    run_id: RunId,
    session: Arc<SessionGuard>,
}

impl fmt::Debug for ZenohTransport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ZenohTransport")
            .field("run_id", &self.run_id)
            .field("zid", &self.session.0.zid().to_string())
            .finish()
    }
}

/// Distinguishes the liveliness tokens of one session's ports.
static NEXT_PORT: AtomicU64 = AtomicU64::new(0);

impl ZenohTransport {
    /// Opens a session for `run_id` as `options` say: waits for every
    /// connect endpoint to answer (at most `options.connect_timeout` each),
    /// then opens the session, listening where asked.
    pub fn new(run_id: &RunId, options: &ZenohOptions) -> Result<Self, IpcError> {
        let label = format!("{}/{run_id}", crate::names::NAME_PREFIX);
        for endpoint in &options.connect {
            wait_for_endpoint(endpoint, options.connect_timeout)?;
        }
        let config = session_config(options, &label)?;
        let session = zenoh::open(config).wait().map_err(|e| {
            let listen: Vec<&str> = options.listen.iter().map(|e| e.as_str()).collect();
            let e = one_line(&e);
            let reason = if listen.is_empty() { e } else { format!("{e} (listening on {listen:?})") };
            IpcError::backend(KIND, "open a session for", &label, reason)
        })?;
        Ok(ZenohTransport { run_id: run_id.clone(), session: Arc::new(SessionGuard(session)) })
    }

    fn session(&self) -> &zenoh::Session {
        &self.session.0
    }

    /// A liveliness token `<endpoint>/<side>/<id>` announcing a port.
    fn token(&self, endpoint: &str, side: &str) -> Result<LivelinessToken, IpcError> {
        let id = format!("{}-{}", self.session().zid(), NEXT_PORT.fetch_add(1, Ordering::Relaxed));
        self.session()
            .liveliness()
            .declare_token(format!("{endpoint}/{side}/{id}"))
            .wait()
            .map_err(|e| IpcError::backend(KIND, "announce a port of", endpoint, e))
    }
}

fn check_payload<T: Payload>(endpoint: &str) -> Result<(), IpcError> {
    super::check_not_empty::<T>(KIND, endpoint, "an empty message carries nothing")
}

fn type_hash<T: Payload>() -> [u8; HEADER] {
    fnv1a(payload_type_name::<T>().as_bytes()).to_le_bytes()
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // The guarded data stays consistent across a panic (plain pushes and pops).
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The live ports on the other side of a channel, by liveliness token.
#[derive(Default)]
struct Peers {
    live: Mutex<HashSet<String>>,
}

impl Peers {
    /// Watches the tokens under `<endpoint>/<side>/*` (those alive now included).
    fn watch(
        session: &zenoh::Session,
        endpoint: &str,
        side: &str,
    ) -> Result<(Arc<Peers>, Subscriber<()>), IpcError> {
        let peers = Arc::new(Peers::default());
        let seen = peers.clone();
        let subscriber = session
            .liveliness()
            .declare_subscriber(format!("{endpoint}/{side}/*"))
            .history(true)
            .callback(move |sample: Sample| {
                let key = sample.key_expr().as_str().to_owned();
                let mut live = lock(&seen.live);
                match sample.kind() {
                    SampleKind::Put => live.insert(key),
                    SampleKind::Delete => live.remove(&key),
                };
            })
            .wait()
            .map_err(|e| IpcError::backend(KIND, "watch the peers of", endpoint, e))?;
        Ok((peers, subscriber))
    }

    fn count(&self) -> usize {
        lock(&self.live).len()
    }
}

impl Transport for ZenohTransport {
    type Sender<T: Payload> = ZenohSender<T>;
    type Receiver<T: Payload> = ZenohReceiver<T>;

    fn kind(&self) -> TransportKind {
        KIND
    }

    fn run_id(&self) -> &RunId {
        &self.run_id
    }

    fn sender<T: Payload>(&self, channel: &str) -> Result<ZenohSender<T>, IpcError> {
        let endpoint = service_name(&self.run_id, channel)?;
        check_payload::<T>(&endpoint)?;
        let publisher = self
            .session()
            .declare_publisher(endpoint.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|e| IpcError::backend(KIND, "declare a publisher for", &endpoint, e))?;
        let (receivers, watch) = Peers::watch(self.session(), &endpoint, "rx")?;
        let token = self.token(&endpoint, "tx")?;
        let mut buf = Vec::with_capacity(HEADER + std::mem::size_of::<T>());
        buf.extend_from_slice(&type_hash::<T>());
        Ok(ZenohSender {
            publisher,
            receivers,
            _watch: watch,
            _token: token,
            scratch: Box::default(),
            buf,
            endpoint,
        })
    }

    fn probe_clock(&self, peer: &str, timeout: Duration) -> Option<ClockProbe> {
        self.probe_clock_of(peer, timeout)
    }

    fn receiver<T: Payload>(&self, channel: &str) -> Result<ZenohReceiver<T>, IpcError> {
        let endpoint = service_name(&self.run_id, channel)?;
        check_payload::<T>(&endpoint)?;
        let wake =
            EventFd::new().map_err(|e| IpcError::os(KIND, "make the wake-up eventfd of", &endpoint, e))?;
        let inbox = Arc::new(Inbox::<T> {
            queue: Mutex::new(VecDeque::new()),
            capacity: channel_settings(channel).buffer.max(1),
            overwritten: AtomicU64::new(0),
            mismatch: Mutex::new(None),
            wake,
        });
        let deliver = inbox.clone();
        // The subscriber first, then the token (see the module docs).
        let subscriber = self
            .session()
            .declare_subscriber(endpoint.clone())
            .callback(move |sample: Sample| deliver.deliver(sample.payload()))
            .wait()
            .map_err(|e| IpcError::backend(KIND, "declare a subscriber for", &endpoint, e))?;
        let token = self.token(&endpoint, "rx")?;
        let (senders, watch) = Peers::watch(self.session(), &endpoint, "tx")?;
        Ok(ZenohReceiver { inbox, _subscriber: subscriber, _token: token, senders, _watch: watch, endpoint })
    }
}

/// Sending end of a Zenoh channel: a publisher and the receivers' tokens.
pub struct ZenohSender<T: Payload> {
    publisher: Publisher<'static>,
    receivers: Arc<Peers>,
    _watch: Subscriber<()>,
    _token: LivelinessToken,
    scratch: Box<T>,
    /// The header, then the payload's bytes.
    buf: Vec<u8>,
    endpoint: String,
}

impl<T: Payload> fmt::Debug for ZenohSender<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ZenohSender").field("endpoint", &self.endpoint).finish_non_exhaustive()
    }
}

impl<T: Payload> Sender<T> for ZenohSender<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let receivers = self.receivers.count();
        if receivers == 0 {
            return Ok(0);
        }
        *self.scratch = T::default();
        fill(&mut self.scratch);
        // SAFETY: T is plain `ZeroCopySend` data; its bytes are sent and read back into a T of
        // the same type (checked by the header). Padding bytes, if any, are only copied.
        let bytes = unsafe {
            std::slice::from_raw_parts((&*self.scratch as *const T).cast::<u8>(), std::mem::size_of::<T>())
        };
        self.buf.truncate(HEADER);
        self.buf.extend_from_slice(bytes);
        self.publisher
            .put(ZBytes::from(self.buf.as_slice()))
            .wait()
            .map_err(|e| IpcError::backend(KIND, "publish on", &self.endpoint, e))?;
        if crate::rt::yield_on_send() {
            crate::rt::yield_cpu();
        }
        Ok(receivers)
    }

    fn receiver_count(&mut self) -> Result<usize, IpcError> {
        Ok(self.receivers.count())
    }
}

/// A receiver's queue, filled by its Zenoh callback.
struct Inbox<T> {
    queue: Mutex<VecDeque<T>>,
    capacity: usize,
    /// Messages dropped because the queue was full.
    overwritten: AtomicU64,
    /// What arrived instead of a `T`, if anything did.
    mismatch: Mutex<Option<String>>,
    wake: EventFd,
}

impl<T: Payload> Inbox<T> {
    /// Zenoh's callback: copies the message into the queue (dropping the oldest if full) and wakes the receiver.
    fn deliver(&self, payload: &ZBytes) {
        let bytes = payload.to_bytes();
        let size = std::mem::size_of::<T>();
        if bytes.len() != HEADER + size || bytes[..HEADER] != type_hash::<T>() {
            *lock(&self.mismatch) = Some(format!(
                "a message of {} bytes with another type name",
                bytes.len().saturating_sub(HEADER)
            ));
            self.wake.notify();
            return;
        }
        let mut value = MaybeUninit::<T>::uninit();
        // SAFETY: `bytes[HEADER..]` holds exactly size_of::<T>() bytes of a T sent by a sender
        // of the same type (its header matched); T is plain data, valid for those bytes.
        let value = unsafe {
            std::ptr::copy_nonoverlapping(bytes[HEADER..].as_ptr(), value.as_mut_ptr().cast::<u8>(), size);
            value.assume_init()
        };
        {
            let mut queue = lock(&self.queue);
            if queue.len() >= self.capacity {
                queue.pop_front();
                self.overwritten.fetch_add(1, Ordering::Relaxed);
            }
            queue.push_back(value);
        }
        self.wake.notify();
    }
}

/// Receiving end of a Zenoh channel: a subscriber feeding its own queue.
pub struct ZenohReceiver<T: Payload> {
    inbox: Arc<Inbox<T>>,
    _subscriber: Subscriber<()>,
    _token: LivelinessToken,
    senders: Arc<Peers>,
    _watch: Subscriber<()>,
    endpoint: String,
}

impl<T: Payload> fmt::Debug for ZenohReceiver<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ZenohReceiver").field("endpoint", &self.endpoint).finish_non_exhaustive()
    }
}

impl<T: Payload> ZenohReceiver<T> {
    /// Messages dropped so far because this receiver's queue was full (each
    /// also a sequence gap).
    pub fn overwritten(&self) -> u64 {
        self.inbox.overwritten.load(Ordering::Relaxed)
    }

    fn check_type(&self) -> Result<(), IpcError> {
        match lock(&self.inbox.mismatch).as_ref() {
            None => Ok(()),
            Some(found) => Err(IpcError::IncompatibleType {
                transport: KIND,
                endpoint: self.endpoint.clone(),
                expected: describe_type::<T>(),
                found: found.clone(),
            }),
        }
    }

    fn ready(&self) -> bool {
        !lock(&self.inbox.queue).is_empty()
    }
}

impl<T: Payload> Receiver<T> for ZenohReceiver<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn receive_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        self.check_type()?;
        let value = lock(&self.inbox.queue).pop_front();
        Ok(value.map(|v| f(&v)))
    }

    fn sender_count(&mut self) -> Result<usize, IpcError> {
        Ok(self.senders.count())
    }

    fn poll_ready(&mut self) -> Result<bool, IpcError> {
        self.check_type()?;
        Ok(self.ready())
    }

    fn block_for(&mut self, timeout_ns: u64, wake_on_shutdown: bool) -> Result<(), IpcError> {
        if self.ready() {
            return Ok(());
        }
        // Clear, then look again: a message delivered after the look makes the fd readable.
        self.inbox.wake.drain();
        if self.ready() {
            return Ok(());
        }
        poll_fds(&[self.inbox.wake.raw()], wake_on_shutdown, timeout_ns)
            .map_err(|e| IpcError::os(KIND, "ppoll the wake-up eventfd of", &self.endpoint, e))?;
        Ok(())
    }
}

/// How a remote process's report part and clock reach the plant: Zenoh
/// queries, answered, so that the sender knows whether it arrived.
///
/// - **Parts** (issue 16 item 3): at the end of a run a role asks
///   `etcosim/<run-id>/part/<name>` with its postcard part as the query's
///   payload; the plant's queryable on `etcosim/<run-id>/part/*` stores it
///   and answers `ok` only once it is on disk, or an error saying why not.
/// - **Clocks** (item 4): every process answers `etcosim/<run-id>/clock/<role>`
///   with its CLOCK_MONOTONIC reading and its kernel's boot id; a peer that
///   times a few such round trips estimates the offset between the two
///   clocks (see `etcosim_runtime::clock_sync`).
///
/// Both are ordinary Zenoh queries over the links the session already has,
/// with the run id in the key.
impl ZenohTransport {
    fn exchange_key(&self, kind: &str, name: &str) -> String {
        format!("{}/{}/{kind}/{name}", crate::names::NAME_PREFIX, self.run_id)
    }

    /// Serves the parts of the other roles of this run: `take(name, bytes)`
    /// stores one (e.g. `detector-0` and its postcard bytes) and says whether
    /// it did; the sender gets `ok` or the error. Runs on Zenoh's threads
    /// until the returned handle is dropped.
    pub fn serve_parts(
        &self,
        take: impl Fn(&str, &[u8]) -> Result<(), String> + Send + Sync + 'static,
    ) -> Result<ExchangeServer, IpcError> {
        let key = self.exchange_key("part", "*");
        let prefix = self.exchange_key("part", "");
        let queryable = self
            .session()
            .declare_queryable(key.clone())
            .callback(move |query: zenoh::query::Query| {
                let name = query.key_expr().as_str().strip_prefix(prefix.as_str()).unwrap_or("").to_owned();
                let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let answer = match take(&name, &bytes) {
                    Ok(()) => query.reply(query.key_expr().clone(), "ok").wait(),
                    Err(e) => query.reply_err(e).wait(),
                };
                if let Err(e) = answer {
                    tracing::warn!("zenoh: could not answer the part {name}: {e}");
                }
            })
            .wait()
            .map_err(|e| IpcError::backend(KIND, "serve the report parts on", &key, e))?;
        Ok(ExchangeServer { _queryable: queryable })
    }

    /// Sends report part `name` (e.g. `detector-0`) to the plant and waits up
    /// to `timeout` for its answer; `Err` says why it did not arrive (no
    /// plant answered, the plant refused it, the link failed).
    pub fn send_part(&self, name: &str, bytes: Vec<u8>, timeout: Duration) -> Result<(), String> {
        let key = self.exchange_key("part", name);
        let replies = self
            .session()
            .get(key.clone())
            .payload(bytes)
            .timeout(timeout)
            .wait()
            .map_err(|e| one_line(&e))?;
        match replies.recv() {
            Ok(reply) => match reply.result() {
                Ok(_) => Ok(()),
                Err(e) => {
                    Err(format!("the plant refused it: {}", e.payload().try_to_string().unwrap_or_default()))
                }
            },
            Err(_) => Err(format!("no plant answered on {key} within {} ms", timeout.as_millis())),
        }
    }

    /// Answers clock probes to `role` (`etcosim/<run-id>/clock/<role>`) with
    /// this process's CLOCK_MONOTONIC reading and boot id, until the handle
    /// is dropped.
    pub fn serve_clock(&self, role: &str) -> Result<ExchangeServer, IpcError> {
        let key = self.exchange_key("clock", role);
        let boot = crate::clock::boot_id();
        let queryable = self
            .session()
            .declare_queryable(key.clone())
            .callback(move |query: zenoh::query::Query| {
                let mut answer = now_ns().to_le_bytes().to_vec();
                answer.extend_from_slice(boot.as_bytes());
                let _ = query.reply(query.key_expr().clone(), answer).wait();
            })
            .wait()
            .map_err(|e| IpcError::backend(KIND, "serve the clock on", &key, e))?;
        Ok(ExchangeServer { _queryable: queryable })
    }

    /// One timed round trip to `role`'s clock; `None` when it did not answer within `timeout`.
    fn probe_clock_of(&self, role: &str, timeout: Duration) -> Option<ClockProbe> {
        let key = self.exchange_key("clock", role);
        let sent_ns = now_ns();
        let replies = self.session().get(key).timeout(timeout).wait().ok()?;
        let reply = replies.recv().ok()?;
        let received_ns = now_ns();
        let bytes = reply.result().ok()?.payload().to_bytes();
        let peer_ns = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
        let boot_id = String::from_utf8_lossy(&bytes[8..]).into_owned();
        Some(ClockProbe { sent_ns, peer_ns, received_ns, boot_id })
    }
}

/// Keeps a [`ZenohTransport::serve_parts`] or [`ZenohTransport::serve_clock`] answering while it lives.
pub struct ExchangeServer {
    _queryable: zenoh::query::Queryable<()>,
}

impl fmt::Debug for ExchangeServer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ExchangeServer").finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_part_is_answered_only_once_stored_and_a_missing_plant_is_an_error() {
        let run = RunId::unique("tzpart").unwrap();
        let t = ZenohTransport::new(&run, &ZenohOptions::default()).unwrap();
        let timeout = Duration::from_millis(500);
        let e = t.send_part("detector-0", vec![1, 2, 3], timeout).unwrap_err();
        assert!(e.contains("no plant answered") && e.contains("/part/detector-0"), "{e}");
        let got = Arc::new(Mutex::new(Vec::new()));
        let seen = got.clone();
        let _server = t
            .serve_parts(move |name, bytes| {
                if bytes.is_empty() {
                    return Err(format!("{name}: empty"));
                }
                lock(&seen).push((name.to_owned(), bytes.to_vec()));
                Ok(())
            })
            .unwrap();
        t.send_part("detector-0", vec![1, 2, 3], timeout).unwrap();
        assert_eq!(*lock(&got), vec![("detector-0".to_owned(), vec![1, 2, 3])]);
        let e = t.send_part("controller-0", Vec::new(), timeout).unwrap_err();
        assert!(e.contains("the plant refused it: controller-0: empty"), "{e}");

        // The clock answers with this process's clock and boot id.
        assert!(t.probe_clock("plant", timeout).is_none(), "nothing serves it yet");
        let _clock = t.serve_clock("plant").unwrap();
        let p = t.probe_clock("plant", timeout).unwrap();
        assert!(p.sent_ns <= p.peer_ns && p.peer_ns <= p.received_ns, "{p:?}");
        assert_eq!(p.boot_id, crate::clock::boot_id());
    }

    #[test]
    fn endpoints_parse_or_say_what_is_allowed() {
        let e = ZenohEndpoint::parse("tcp/127.0.0.1:7447").unwrap();
        assert_eq!(e.kind(), &EndpointKind::Tcp { host: "127.0.0.1".into(), port: 7447 });
        assert_eq!(e.to_string(), "tcp/127.0.0.1:7447");
        assert_eq!(ZenohEndpoint::loopback_tcp(7447), e);
        assert!(matches!(
            ZenohEndpoint::parse("tcp/[::1]:0").unwrap().kind(),
            EndpointKind::Tcp { port: 0, .. }
        ));
        assert!(ZenohEndpoint::parse("tcp/plant.local:7447").is_ok());
        let u = ZenohEndpoint::parse("unixsock-stream//tmp/etcosim.sock").unwrap();
        assert_eq!(u.kind(), &EndpointKind::UnixSocket { path: "/tmp/etcosim.sock".into() });
        for (bad, why) in [
            ("127.0.0.1:7447", "no protocol"),
            ("tcp/127.0.0.1", "no :<port>"),
            ("tcp/127.0.0.1:99999", "port \"99999\""),
            ("tcp/:7447", "host \"\""),
            ("tcp/::1:7447", "host \"::1\""),
            ("udp/127.0.0.1:7447", "protocol \"udp\" is not built in"),
            ("tcp/127.0.0.1:7447#iface=lo", "options"),
            ("unixsock-stream/", "no socket path"),
        ] {
            let e = ZenohEndpoint::parse(bad).unwrap_err().to_string();
            assert!(
                e.contains(&format!("{bad:?}")) && e.contains(why) && e.contains(ENDPOINT_FORMS),
                "{bad}: {e}"
            );
        }
    }
}
