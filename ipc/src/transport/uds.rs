//! The copying baseline across processes: Unix domain sockets.
//!
//! Choices, and why:
//! - **`SOCK_SEQPACKET`**: connection-oriented (each side sees the other
//!   leave) and message-preserving (one `send` is one message, no framing).
//!   Its connected pairs are exempt from the 10-datagram queue limit
//!   (`net.unix.max_dgram_qlen`) that a bound `SOCK_DGRAM` receiver has;
//!   what limits a queue is the sending socket's send buffer, which also
//!   caps one message at `SO_SNDBUF - 32` bytes. The sender sizes its
//!   sockets' `SO_SNDBUF` for `buffer` messages of the payload
//!   (`SO_SNDBUFFORCE` as root, else `SO_SNDBUF` up to
//!   `net.core.wmem_max`), so a 64 KiB payload works; a payload too large
//!   for the buffer is refused when the sender is made. The kernel counts
//!   bytes, not messages, so a queue holds *at least* `buffer` messages
//!   (as root, 300 state samples fitted where iceoryx2 keeps 256).
//! - **The abstract namespace**: a receiver's address is
//!   `\0etcosim/<run-id>/<channel>/<k>`, `k` its slot (0 up to the
//!   channel's `max_subscribers`). It is not a file, so there is nothing to
//!   clean up: the kernel frees the name when the last descriptor closes,
//!   even after `kill -9`. [`crate::cleanup::leftover_sockets`] lists any
//!   that are still bound (from `/proc/net/unix`).
//! - **Receivers listen, senders connect.** A receiver's existence is
//!   passive, as an iceoryx2 subscriber's is: it binds and listens, and a
//!   sender's messages queue up on the connection even before the receiver
//!   accepts it (the receiver accepts lazily, when it reads). A sender
//!   connects to every bound slot when it is made, on every send while it
//!   has no receiver, and in `receiver_count`. A send that has a receiver
//!   never looks for more: a look is three system calls per free slot, and
//!   on a sender that sends rarely (an event every 250 ms) it used to land
//!   on every send, between the event and its update. Since a sender made
//!   before its receiver needs to act once more, every `wait_connected`
//!   (and `sender_count`) of *any* endpoint of a [`UdsTransport`] lets all
//!   senders of that transport connect, those that have no receiver at
//!   once, the others at most every [`PROBE_EVERY_NS`]: three processes
//!   that each wait for their peers at start-up cannot deadlock, and a
//!   second receiver is found by the sender's next `receiver_count` (the
//!   stage runtime asks once a second) or its process's next such wait.
//! - **A hello first**: on connecting, the sender sends the payload's type
//!   name hash, size and alignment; a receiver of another type fails with
//!   [`IpcError::IncompatibleType`].
//! - **Never blocking the sender**: sends are `MSG_DONTWAIT`. When a
//!   receiver's queue is full the *newest* message is dropped for that
//!   receiver (a kernel queue cannot be trimmed from the sending side;
//!   iceoryx2 drops the oldest instead). Either way the loss is a gap in
//!   the sequence numbers; [`UdsSender::dropped_full`] counts them.
//!
//!
//! Costs: two copies (user → kernel → user) and two system calls per hop;
//! the receiver waits in `ppoll` on its listening socket, its connections
//! and the shutdown eventfd.
//!
//! The sockets are [`socket2::Socket`]s: creating, binding, listening,
//! connecting, accepting, socket pairs, abstract addresses, `send`/`recv`
//! with flags and `SO_SNDBUF` all go through it (each a single system call,
//! as before). Two things stay raw `libc`, as socket2 has no call for them:
//! `SO_SNDBUFFORCE` (root's way past `net.core.wmem_max`), and polling
//! (`poll` for a hang-up, `ppoll` with the shutdown eventfd in
//! [`crate::sys`]).

use std::mem::MaybeUninit;
use std::os::fd::AsRawFd;
use std::os::unix::ffi::OsStrExt;

use socket2::{Domain, SockAddr, Socket, Type};
use std::sync::{Arc, Mutex, MutexGuard, Weak};

use super::{
    AnyBitPattern, Payload, Receiver, Sender, Transport, TransportKind, describe_type, payload_type_name,
};
use crate::clock::now_ns;
use crate::error::IpcError;
use crate::names::{RunId, service_name};
use crate::settings::channel_settings;
use crate::sys::{MAX_POLL_FDS, poll_fds};
use etcosim_core::wire::fnv1a;

const KIND: TransportKind = TransportKind::UnixSocket;

/// How often another endpoint's wait lets a sender that has receivers look for new ones (100 ms).
pub const PROBE_EVERY_NS: u64 = 100_000_000;
/// How often a receiver that has senders accepts new ones outside of its
/// blocking waits (100 ms).
pub const ACCEPT_EVERY_NS: u64 = 100_000_000;
/// Kernel bookkeeping per queued message assumed when sizing the send buffer.
const PER_MESSAGE_OVERHEAD: usize = 1024;
/// Largest send buffer asked for (64 MiB).
const MAX_SNDBUF: usize = 64 << 20;
/// Connections one receiver serves (its listening socket takes one more poll slot).
const MAX_RECEIVER_CONNS: usize = MAX_POLL_FDS - 1;
const HELLO_MAGIC: [u8; 8] = *b"etcouds1";

/// First message on every connection: what the channel carries.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Hello {
    magic: [u8; 8],
    size: u64,
    align: u64,
    type_hash: u64,
}

impl Hello {
    fn of<T: Payload>() -> Self {
        Hello {
            magic: HELLO_MAGIC,
            size: std::mem::size_of::<T>() as u64,
            align: std::mem::align_of::<T>() as u64,
            type_hash: fnv1a(payload_type_name::<T>().as_bytes()),
        }
    }
}

/// The abstract socket address of an endpoint (`\0` + the service name).
fn abstract_addr(endpoint: &str) -> Result<SockAddr, IpcError> {
    let mut path = Vec::with_capacity(1 + endpoint.len());
    path.push(0);
    path.extend_from_slice(endpoint.as_bytes());
    SockAddr::unix(std::ffi::OsStr::from_bytes(&path)).map_err(|_| {
        IpcError::backend(KIND, "address", endpoint, "the name is too long for a socket address")
    })
}

fn new_socket(endpoint: &str) -> Result<Socket, IpcError> {
    // Close-on-exec is socket2's default.
    Socket::new(Domain::UNIX, Type::SEQPACKET.nonblocking(), None)
        .map_err(|e| IpcError::os(KIND, "create a socket for", endpoint, e))
}

/// The send buffer a connection of this channel asks for.
fn wanted_sndbuf(buffer: usize, size: usize) -> usize {
    buffer.saturating_mul(size + PER_MESSAGE_OVERHEAD).max(size + PER_MESSAGE_OVERHEAD).min(MAX_SNDBUF)
}

/// Sets `SO_SNDBUF` (forced as root) and returns what the kernel granted.
fn set_sndbuf(socket: &Socket, bytes: usize) -> usize {
    let v = bytes.min(i32::MAX as usize / 2) as libc::c_int;
    let len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // socket2 has no SO_SNDBUFFORCE. SAFETY: valid fd and option value; failure is fine.
    let forced = unsafe {
        let p = (&v as *const libc::c_int).cast();
        libc::setsockopt(socket.as_raw_fd(), libc::SOL_SOCKET, libc::SO_SNDBUFFORCE, p, len) == 0
    };
    if !forced {
        // Not root: capped at `net.core.wmem_max`; we read back what we got.
        let _ = socket.set_send_buffer_size(v as usize);
    }
    socket.send_buffer_size().unwrap_or(0)
}

/// Sends one message without blocking; `Ok(false)` when the queue is full.
fn send_message(socket: &Socket, bytes: &[u8]) -> std::io::Result<bool> {
    loop {
        match socket.send_with_flags(bytes, libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL) {
            Ok(_) => return Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(false),
            Err(e) => return Err(e),
        }
    }
}

/// Receives one message without blocking into `buf`; returns its real
/// length (`MSG_TRUNC`), `Ok(None)` when nothing is queued, `Ok(Some(0))` at
/// end of stream.
fn recv_message(socket: &Socket, buf: &mut [MaybeUninit<u8>]) -> std::io::Result<Option<usize>> {
    loop {
        match socket.recv_with_flags(buf, libc::MSG_DONTWAIT | libc::MSG_TRUNC) {
            Ok(n) => return Ok(Some(n)),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
            Err(e) => return Err(e),
        }
    }
}

/// The bytes of a `MaybeUninit<T>`, to receive a `T` into.
fn uninit_bytes<T>(v: &mut MaybeUninit<T>) -> &mut [MaybeUninit<u8>] {
    // SAFETY: any memory is a valid `[MaybeUninit<u8>]`; same length and lifetime as `v`.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast(), std::mem::size_of::<T>()) }
}

fn is_disconnect(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::EPIPE) | Some(libc::ECONNRESET) | Some(libc::ENOTCONN))
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // The guarded data stays consistent across a panic (plain slot updates).
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The address of receiver slot `k` of an endpoint.
fn slot_name(endpoint: &str, k: usize) -> String {
    format!("{endpoint}/{k}")
}

/// The connections of one sender, one per receiver slot; shared with the
/// transport's [`Registry`] so that other endpoints' waits can connect it.
#[derive(Debug)]
struct SenderConns {
    endpoint: String,
    conns: Vec<Option<Socket>>,
    hello: Hello,
    sndbuf: usize,
    last_probe_ns: u64,
}

impl SenderConns {
    /// Whether to look for new receivers now: always while there is none,
    /// otherwise at most every [`PROBE_EVERY_NS`] (a look costs three
    /// system calls per free slot).
    fn probe_due(&self) -> bool {
        self.count() == 0 || now_ns().saturating_sub(self.last_probe_ns) >= PROBE_EVERY_NS
    }

    /// Connects to every bound receiver slot not connected yet.
    fn probe(&mut self) -> Result<(), IpcError> {
        self.last_probe_ns = now_ns();
        for k in 0..self.conns.len() {
            if self.conns[k].is_some() {
                continue;
            }
            let socket = new_socket(&self.endpoint)?;
            if let Err(e) = socket.connect(&abstract_addr(&slot_name(&self.endpoint, k))?) {
                match e.raw_os_error() {
                    // Nobody at this slot (or its backlog is full): next time.
                    Some(libc::ECONNREFUSED)
                    | Some(libc::ENOENT)
                    | Some(libc::EAGAIN)
                    | Some(libc::EINTR) => continue,
                    _ => return Err(IpcError::os(KIND, "connect to a receiver of", &self.endpoint, e)),
                }
            }
            set_sndbuf(&socket, self.sndbuf);
            // SAFETY: Hello is plain repr(C) integers without padding; viewing it as bytes is sound.
            let bytes = unsafe {
                std::slice::from_raw_parts(
                    (&self.hello as *const Hello).cast::<u8>(),
                    std::mem::size_of::<Hello>(),
                )
            };
            // A receiver that left at once is skipped.
            if let Ok(true) = send_message(&socket, bytes) {
                self.conns[k] = Some(socket);
            }
        }
        Ok(())
    }

    /// Forgets connections whose receiver hung up.
    fn prune(&mut self) {
        for slot in &mut self.conns {
            if let Some(socket) = slot
                && hung_up(socket)
            {
                *slot = None;
            }
        }
    }

    fn count(&self) -> usize {
        self.conns.iter().filter(|c| c.is_some()).count()
    }
}

/// True when the peer of a connected socket has gone (and, for a
/// receiving socket, `POLLIN` may still report queued data).
fn hung_up(socket: &Socket) -> bool {
    let mut p = libc::pollfd { fd: socket.as_raw_fd(), events: 0, revents: 0 };
    // SAFETY: one valid pollfd, zero timeout.
    let rc = unsafe { libc::poll(&mut p, 1, 0) };
    rc > 0 && p.revents & (libc::POLLHUP | libc::POLLERR) != 0
}

/// The senders of one transport, so that any endpoint's `wait_connected`
/// can let them connect to receivers that appeared later.
#[derive(Debug, Default)]
struct Registry {
    senders: Mutex<Vec<Weak<Mutex<SenderConns>>>>,
}

impl Registry {
    fn register(&self, s: &Arc<Mutex<SenderConns>>) {
        let mut list = lock(&self.senders);
        list.retain(|w| w.strong_count() > 0);
        list.push(Arc::downgrade(s));
    }

    /// Lets every live sender of the transport connect to new receivers
    /// (those that have one at most every [`PROBE_EVERY_NS`]: the plant
    /// asks for its control sender count every tick, and looking up every
    /// free slot of its state channel each time cost nine system calls a
    /// tick).
    fn service(&self) -> Result<(), IpcError> {
        let live: Vec<_> = lock(&self.senders).iter().filter_map(Weak::upgrade).collect();
        for s in live {
            let mut conns = lock(&s);
            if conns.probe_due() {
                conns.probe()?;
            }
        }
        Ok(())
    }
}

/// Unix-domain-socket transport of one run. Clones share their senders'
/// registry (see the module docs); make one per process.
#[derive(Debug, Clone)]
pub struct UdsTransport {
    run_id: RunId,
    registry: Arc<Registry>,
}

impl UdsTransport {
    /// A transport for `run_id` (no sockets until senders or receivers are made).
    pub fn new(run_id: &RunId) -> Self {
        Self { run_id: run_id.clone(), registry: Arc::default() }
    }
}

fn check_payload<T: Payload>(endpoint: &str) -> Result<(), IpcError> {
    super::check_not_empty::<T>(KIND, endpoint, "an empty message would read as end of stream")
}

impl Transport for UdsTransport {
    type Sender<T: Payload> = UdsSender<T>;
    type Receiver<T: Payload> = UdsReceiver<T>;

    fn kind(&self) -> TransportKind {
        KIND
    }

    fn run_id(&self) -> &RunId {
        &self.run_id
    }

    fn sender<T: Payload>(&self, channel: &str) -> Result<UdsSender<T>, IpcError> {
        let endpoint = service_name(&self.run_id, channel)?;
        check_payload::<T>(&endpoint)?;
        let settings = channel_settings(channel);
        let size = std::mem::size_of::<T>();
        let sndbuf = wanted_sndbuf(settings.buffer, size);
        // Find out now, not on the first send, whether one message fits.
        let granted = probe_sndbuf(&endpoint, sndbuf)?;
        if granted < size + 64 {
            return Err(IpcError::UnsupportedPayload {
                transport: KIND,
                endpoint,
                type_name: payload_type_name::<T>().to_owned(),
                size,
                reason: format!(
                    "a message must fit in the socket send buffer, which is {granted} bytes (raise net.core.wmem_max)"
                ),
            });
        }
        let mut conns = SenderConns {
            endpoint: endpoint.clone(),
            conns: (0..settings.max_subscribers).map(|_| None).collect(),
            hello: Hello::of::<T>(),
            sndbuf,
            last_probe_ns: 0,
        };
        conns.probe()?;
        let shared = Arc::new(Mutex::new(conns));
        self.registry.register(&shared);
        Ok(UdsSender {
            shared,
            registry: self.registry.clone(),
            scratch: Box::default(),
            dropped_full: 0,
            endpoint,
        })
    }

    fn receiver<T: Payload>(&self, channel: &str) -> Result<UdsReceiver<T>, IpcError> {
        let endpoint = service_name(&self.run_id, channel)?;
        check_payload::<T>(&endpoint)?;
        let slots = channel_settings(channel).max_subscribers;
        for k in 0..slots {
            let listener = new_socket(&endpoint)?;
            if let Err(e) = listener.bind(&abstract_addr(&slot_name(&endpoint, k))?) {
                if e.raw_os_error() == Some(libc::EADDRINUSE) {
                    continue;
                }
                return Err(IpcError::os(KIND, "bind a receiver of", &endpoint, e));
            }
            listener.listen(16).map_err(|e| IpcError::os(KIND, "listen on", &endpoint, e))?;
            return Ok(UdsReceiver {
                registry: self.registry.clone(),
                listener,
                conns: Vec::new(),
                next: 0,
                last_accept_ns: 0,
                buf: Box::new(MaybeUninit::uninit()),
                pending: false,
                endpoint,
            });
        }
        Err(IpcError::backend(
            KIND,
            "add a receiver to",
            &endpoint,
            format!("all {slots} receiver slots are taken"),
        ))
    }
}

/// What `SO_SNDBUF` a connection would get (on a throw-away socket pair):
/// the largest message it can send.
fn probe_sndbuf(endpoint: &str, wanted: usize) -> Result<usize, IpcError> {
    let (a, _b) = Socket::pair(Domain::UNIX, Type::SEQPACKET, None)
        .map_err(|e| IpcError::os(KIND, "probe the send buffer for", endpoint, e))?;
    // A message may be up to `SO_SNDBUF - 32` bytes.
    Ok(set_sndbuf(&a, wanted).saturating_sub(32))
}

/// Sending end of a Unix-socket channel: one connection per receiver.
#[derive(Debug)]
pub struct UdsSender<T: Payload> {
    shared: Arc<Mutex<SenderConns>>,
    registry: Arc<Registry>,
    scratch: Box<T>,
    dropped_full: u64,
    endpoint: String,
}

impl<T: Payload> UdsSender<T> {
    /// Messages dropped so far because a receiver's queue was full (each
    /// also shows up as a sequence gap at that receiver).
    pub fn dropped_full(&self) -> u64 {
        self.dropped_full
    }

    /// Lets `stage` write the staging buffer, then sends its bytes to every receiver.
    fn send_staged(&mut self, stage: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let mut conns = lock(&self.shared);
        // Only while nobody listens: looking for more is off the send path.
        if conns.count() == 0 {
            conns.probe()?;
        }
        stage(&mut self.scratch);
        // SAFETY: T is plain `ZeroCopySend` data; its bytes are sent and read back into a T of
        // the same type (checked by the hello). Padding bytes, if any, are only copied.
        let bytes = unsafe {
            std::slice::from_raw_parts((&*self.scratch as *const T).cast::<u8>(), std::mem::size_of::<T>())
        };
        let mut delivered = 0;
        for slot in &mut conns.conns {
            let Some(socket) = slot else { continue };
            match send_message(socket, bytes) {
                Ok(true) => delivered += 1,
                Ok(false) => self.dropped_full += 1,
                Err(e) if is_disconnect(&e) => *slot = None,
                Err(e) => return Err(IpcError::os(KIND, "send on", &self.endpoint, e)),
            }
        }
        drop(conns);
        if delivered > 0 && crate::rt::yield_on_send() {
            crate::rt::yield_cpu();
        }
        Ok(delivered)
    }
}

impl<T: Payload> Sender<T> for UdsSender<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        self.send_staged(|slot| {
            *slot = T::default();
            fill(slot);
        })
    }

    fn send_reusing(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError>
    where
        T: AnyBitPattern,
    {
        // The staging buffer holds the previous message (or the initial default).
        self.send_staged(fill)
    }

    fn receiver_count(&mut self) -> Result<usize, IpcError> {
        self.registry.service()?;
        let mut conns = lock(&self.shared);
        conns.prune();
        conns.probe()?;
        Ok(conns.count())
    }
}

/// One accepted connection of a receiver.
#[derive(Debug)]
struct RecvConn {
    socket: Socket,
    /// The sender's hello was read and matched.
    greeted: bool,
}

/// Receiving end of a Unix-socket channel: a listening socket and the
/// senders' connections.
#[derive(Debug)]
pub struct UdsReceiver<T: Payload> {
    registry: Arc<Registry>,
    listener: Socket,
    conns: Vec<RecvConn>,
    /// Connection to read first next time (round robin).
    next: usize,
    last_accept_ns: u64,
    buf: Box<MaybeUninit<T>>,
    /// `buf` holds a message not yet handed out.
    pending: bool,
    endpoint: String,
}

/// What reading from one connection gave.
enum Read {
    Nothing,
    Message,
    Closed,
}

impl<T: Payload> UdsReceiver<T> {
    /// Accepts every pending connection.
    fn accept_pending(&mut self) -> Result<(), IpcError> {
        self.last_accept_ns = now_ns();
        loop {
            let socket = match self.listener.accept() {
                Ok((socket, _peer)) => socket,
                Err(e) => match e.raw_os_error() {
                    Some(libc::EAGAIN) => return Ok(()),
                    Some(libc::EINTR) | Some(libc::ECONNABORTED) => continue,
                    _ => return Err(IpcError::os(KIND, "accept a sender on", &self.endpoint, e)),
                },
            };
            // One call more per connection (not per message): socket2's accept sets only close-on-exec.
            socket
                .set_nonblocking(true)
                .map_err(|e| IpcError::os(KIND, "accept a sender on", &self.endpoint, e))?;
            if self.conns.len() >= MAX_RECEIVER_CONNS {
                tracing::warn!(endpoint = %self.endpoint, "more than {MAX_RECEIVER_CONNS} senders; closing one");
                continue;
            }
            self.conns.push(RecvConn { socket, greeted: false });
        }
    }

    /// Reads the hello (if not yet) or one message from connection `i`.
    fn read_conn(&mut self, i: usize) -> Result<Read, IpcError> {
        if !self.conns[i].greeted {
            let mut hello = MaybeUninit::<Hello>::zeroed();
            let n = match recv_message(&self.conns[i].socket, uninit_bytes(&mut hello)) {
                Ok(None) => return Ok(Read::Nothing),
                Ok(Some(0)) => return Ok(Read::Closed),
                Ok(Some(n)) => n,
                Err(e) if is_disconnect(&e) => return Ok(Read::Closed),
                Err(e) => return Err(IpcError::os(KIND, "read the hello of", &self.endpoint, e)),
            };
            // SAFETY: zero-initialised above; any bytes are a valid Hello (integers only).
            let hello = unsafe { hello.assume_init() };
            if n != std::mem::size_of::<Hello>() || hello != Hello::of::<T>() {
                let found = if n == std::mem::size_of::<Hello>() && hello.magic == HELLO_MAGIC {
                    format!(
                        "a payload of {} bytes (alignment {}, another type name)",
                        hello.size, hello.align
                    )
                } else {
                    "something that is not an etcosim channel".into()
                };
                self.conns.swap_remove(i);
                return Err(IpcError::IncompatibleType {
                    transport: KIND,
                    endpoint: self.endpoint.clone(),
                    expected: describe_type::<T>(),
                    found,
                });
            }
            self.conns[i].greeted = true;
        }
        let size = std::mem::size_of::<T>();
        match recv_message(&self.conns[i].socket, uninit_bytes(&mut *self.buf)) {
            Ok(None) => Ok(Read::Nothing),
            Ok(Some(0)) => Ok(Read::Closed),
            Ok(Some(n)) if n == size => {
                self.pending = true;
                Ok(Read::Message)
            }
            Ok(Some(n)) => Err(IpcError::backend(
                KIND,
                "receive on",
                &self.endpoint,
                format!("a message of {n} bytes arrived where {} expects {size}", describe_type::<T>()),
            )),
            Err(e) if is_disconnect(&e) => Ok(Read::Closed),
            Err(e) => Err(IpcError::os(KIND, "receive on", &self.endpoint, e)),
        }
    }

    /// Moves one message from the kernel into `buf` if one is queued.
    fn fetch(&mut self) -> Result<(), IpcError> {
        if self.pending {
            return Ok(());
        }
        if self.conns.is_empty() || now_ns().saturating_sub(self.last_accept_ns) >= ACCEPT_EVERY_NS {
            self.accept_pending()?;
        }
        let n = self.conns.len();
        for step in 0..n {
            let i = (self.next + step) % n;
            match self.read_conn(i)? {
                Read::Nothing => {}
                Read::Message => {
                    self.next = (i + 1) % n;
                    return Ok(());
                }
                Read::Closed => {
                    // End of stream: that sender is gone (after its last message).
                    self.conns.swap_remove(i);
                    self.next = 0;
                    return self.fetch();
                }
            }
        }
        Ok(())
    }
}

impl<T: Payload> Receiver<T> for UdsReceiver<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn receive_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        self.fetch()?;
        if !self.pending {
            return Ok(None);
        }
        self.pending = false;
        // SAFETY: `pending` means `buf` holds all size_of::<T>() bytes of a T sent by a
        // sender of the same type (its hello matched).
        Ok(Some(f(unsafe { self.buf.assume_init_ref() })))
    }

    fn sender_count(&mut self) -> Result<usize, IpcError> {
        // Let this transport's own senders connect too (see the module docs).
        self.registry.service()?;
        self.accept_pending()?;
        let mut live = 0;
        let mut i = 0;
        while i < self.conns.len() {
            if !self.conns[i].greeted {
                // Reads the hello only when no message is pending (it may read one message).
                if self.pending {
                    i += 1;
                    continue;
                }
                if let Read::Closed = self.read_conn(i)? {
                    self.conns.swap_remove(i);
                    continue;
                }
            }
            if self.conns[i].greeted && !hung_up(&self.conns[i].socket) {
                live += 1;
            }
            i += 1;
        }
        Ok(live)
    }

    fn poll_ready(&mut self) -> Result<bool, IpcError> {
        self.fetch()?;
        Ok(self.pending)
    }

    fn block_for(&mut self, timeout_ns: u64, wake_on_shutdown: bool) -> Result<(), IpcError> {
        if self.pending {
            return Ok(());
        }
        let mut fds = [-1; MAX_POLL_FDS];
        fds[0] = self.listener.as_raw_fd();
        let n = 1 + self.conns.len().min(MAX_RECEIVER_CONNS);
        for (slot, c) in fds[1..n].iter_mut().zip(&self.conns) {
            *slot = c.socket.as_raw_fd();
        }
        let r = poll_fds(&fds[..n], wake_on_shutdown, timeout_ns)
            .map_err(|e| IpcError::os(KIND, "ppoll the sockets of", &self.endpoint, e))?;
        // Drop connections that ended with nothing left to read (else ppoll
        // would report them again at once).
        for i in (1..n).rev() {
            if r.hup(i) && !r.data(i) {
                self.conns.swap_remove(i - 1);
            }
        }
        if r.data(0) {
            self.accept_pending()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn send_buffers_are_sized_for_the_queue_and_capped() {
        assert_eq!(wanted_sndbuf(256, 100), 256 * (100 + PER_MESSAGE_OVERHEAD));
        assert_eq!(wanted_sndbuf(16, 1 << 30), MAX_SNDBUF);
        assert!(wanted_sndbuf(0, 10) >= 10);
    }

    #[test]
    fn a_sender_that_has_its_receiver_is_not_probed_whenever_another_endpoint_asks() {
        use crate::names::Channel;
        use etcosim_core::wire::Verdict;
        let run = RunId::unique("udsprobe").unwrap();
        let t = UdsTransport::new(&run);
        let _rx = t.receiver::<Verdict>(Channel::Verdict.name()).unwrap();
        let connected = t.sender::<Verdict>(Channel::Verdict.name()).unwrap();
        let lonely = t.sender::<Verdict>(Channel::Event.name()).unwrap();
        let stamp = |s: &UdsSender<Verdict>| lock(&s.shared).last_probe_ns;
        assert_eq!(lock(&connected.shared).count(), 1, "connected when made");
        let (before_connected, before_lonely) = (stamp(&connected), stamp(&lonely));
        // What a receiver's `sender_count` does on every tick of the plant.
        t.registry.service().unwrap();
        assert_eq!(stamp(&connected), before_connected, "probed again within PROBE_EVERY_NS");
        assert!(stamp(&lonely) > before_lonely, "a sender with no receiver looks at every ask");
    }

    #[test]
    fn abstract_addresses_start_with_nul() {
        let addr = abstract_addr("etcosim/r/state").unwrap();
        assert_eq!(addr.as_abstract_namespace(), Some(&b"etcosim/r/state"[..]));
        assert_eq!(addr.len() as usize, std::mem::offset_of!(libc::sockaddr_un, sun_path) + 1 + 15);
        assert!(abstract_addr(&"x".repeat(200)).is_err());
    }
}
