//! Transport tests: every transport round-trips messages between threads,
//! keeps sequence numbers, carries a 64 KiB payload, waits with sub-
//! millisecond deadlines and wakes on data; iceoryx2, Unix sockets and Zenoh
//! also across processes (this test binary re-runs itself as the child, see
//! `child_entry`), including shutdown on SIGTERM and cleanup after `kill -9`.
//!
//! Zenoh joins every test that loops over [`TransportKind::ALL`]: the
//! threads of one test share one Zenoh session per run (as the threads of
//! one process would; Zenoh delivers a session's publications to its own
//! subscribers through the same routing, tokens and callbacks), and the
//! tests named `zenoh_…` join separate sessions over loopback TCP, in one
//! process and across two.
//!
//! Each test uses its own run id and a guard that removes the run's
//! resources even when the test fails, so tests may run in parallel.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use etcosim_core::wire::{EventSample, FLAG_LAST, StateSample};
use etcosim_ipc::cleanup::{leftover_files, leftover_sockets, remove_run, run_nodes};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::transport::zenoh::{ZenohEndpoint, ZenohOptions};
use etcosim_ipc::{
    AnyBitPattern, Iox2Transport, IpcError, LocalTransport, PollWindow, Receiver, RunId, Sender, Transport,
    TransportKind, UdsTransport, WaitResult, WaitStrategy, ZenohTransport, ZeroCopySend,
};

const CONNECT: Duration = Duration::from_secs(10);
const REPLY_NS: u64 = 5_000_000_000;

/// Removes everything of the run when dropped (also when the test panics).
struct RunGuard(RunId);

impl RunGuard {
    fn new(prefix: &str) -> Self {
        RunGuard(RunId::unique(prefix).unwrap())
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        // Close the run's shared Zenoh session, if it had one.
        zenoh_sessions().retain(|(r, _)| *r != self.0);
        if let Err(e) = remove_run(&self.0) {
            eprintln!("cleanup of {} failed: {e}", self.0);
        }
    }
}

/// A 64 KiB opaque payload, as the benchmarks send.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("etcosim-test::Blob")]
struct Blob {
    seq: u64,
    len: u64,
    bytes: [u8; 65536],
}

impl Default for Blob {
    fn default() -> Self {
        Blob { seq: 0, len: 0, bytes: [0; 65536] }
    }
}

/// The shared Zenoh session of each live run of this process.
fn zenoh_sessions() -> std::sync::MutexGuard<'static, Vec<(RunId, ZenohTransport)>> {
    static SESSIONS: std::sync::Mutex<Vec<(RunId, ZenohTransport)>> = std::sync::Mutex::new(Vec::new());
    SESSIONS.lock().unwrap_or_else(|p| p.into_inner())
}

/// Set in a child: the endpoint its Zenoh session listens on (the parent connects).
const ZENOH_LISTEN_ENV: &str = "ETCOSIM_IPC_TEST_ZENOH_LISTEN";

/// The run's Zenoh session in this process (one, shared by its threads).
fn zenoh_for(run: &RunId) -> ZenohTransport {
    let mut sessions = zenoh_sessions();
    if let Some((_, t)) = sessions.iter().find(|(r, _)| r == run) {
        return t.clone();
    }
    let mut options = ZenohOptions::default();
    if let Ok(ep) = std::env::var(ZENOH_LISTEN_ENV) {
        options.listen.push(ep.parse().unwrap());
    }
    let t = ZenohTransport::new(run, &options).unwrap();
    sessions.push((run.clone(), t.clone()));
    t
}

fn make(kind: TransportKind, run: &RunId, role: &str, local: &LocalTransport) -> AnyTransport {
    match kind {
        TransportKind::Iceoryx2 => AnyTransport::Iox(Iox2Transport::new(run, role).unwrap()),
        TransportKind::UnixSocket => AnyTransport::Uds(UdsTransport::new(run)),
        TransportKind::InProcess => AnyTransport::Local(local.clone()),
        TransportKind::Zenoh => AnyTransport::Zenoh(zenoh_for(run)),
    }
}

/// Runtime choice of transport for the tests (the benchmarks do the same).
enum AnyTransport {
    Iox(Iox2Transport),
    Uds(UdsTransport),
    Local(LocalTransport),
    Zenoh(ZenohTransport),
}

/// Calls `$body` with the concrete transport bound to `$t`.
macro_rules! with_transport {
    ($any:expr, $t:ident => $body:expr) => {
        match $any {
            AnyTransport::Iox($t) => $body,
            AnyTransport::Uds($t) => $body,
            AnyTransport::Local($t) => $body,
            AnyTransport::Zenoh($t) => $body,
        }
    };
}

/// Waits for one message, failing after `REPLY_NS`.
fn recv_one<T: etcosim_ipc::Payload>(rx: &mut impl Receiver<T>, strategy: WaitStrategy) -> T {
    let deadline = now_ns() + REPLY_NS;
    loop {
        if let Some(v) = rx.try_receive().unwrap() {
            return v;
        }
        match rx.wait(Some(deadline), strategy).unwrap() {
            WaitResult::Ready => {}
            other => panic!("{}: no message: {other:?}", rx.endpoint()),
        }
    }
}

/// The echo side of a ping-pong: returns ping's state samples on pong until FLAG_LAST.
fn echo<T: Transport>(t: &T, strategy: WaitStrategy, ready: impl FnOnce()) -> u64 {
    let mut rx = t.receiver::<StateSample>("ping").unwrap();
    let mut tx = t.sender::<StateSample>("pong").unwrap();
    ready();
    tx.wait_connected(1, CONNECT).unwrap();
    let mut echoed = 0;
    loop {
        let m = recv_one(&mut rx, strategy);
        let received = now_ns();
        if m.header.flags & FLAG_LAST != 0 {
            return echoed;
        }
        tx.send_with(|r| {
            r.header = m.header;
            r.stamps.state_sent_ns = m.stamps.state_sent_ns;
            r.stamps.state_received_ns = received;
        })
        .unwrap();
        echoed += 1;
    }
}

/// The measuring side: `n` pings; returns one-way latencies (received − sent) of the pings, in ns.
fn ping<T: Transport>(t: &T, n: u64, strategy: WaitStrategy) -> Vec<u64> {
    let mut tx = t.sender::<StateSample>("ping").unwrap();
    let mut rx = t.receiver::<StateSample>("pong").unwrap();
    tx.wait_connected(1, CONNECT).unwrap();
    rx.wait_connected(1, CONNECT).unwrap();
    let mut one_way = Vec::with_capacity(n as usize);
    for seq in 0..n {
        let delivered = tx
            .send_with(|m| {
                m.header.seq = seq;
                m.header.tick = seq;
                m.stamps.state_sent_ns = now_ns();
            })
            .unwrap();
        assert_eq!(delivered, 1, "{}: ping {seq} reached nobody", tx.endpoint());
        let r = recv_one(&mut rx, strategy);
        assert_eq!(r.header.seq, seq, "{}: reply out of order", rx.endpoint());
        assert!(r.stamps.state_received_ns >= r.stamps.state_sent_ns);
        one_way.push(r.stamps.state_received_ns - r.stamps.state_sent_ns);
    }
    tx.send_with(|m| m.header.flags = FLAG_LAST).unwrap();
    one_way
}

fn summary(label: &str, mut v: Vec<u64>) {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    eprintln!(
        "{label}: one-way over {} msgs: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        v.len(),
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

fn ping_pong_between_threads(kind: TransportKind, strategy: WaitStrategy) {
    let guard = RunGuard::new(&format!("pp-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let echoer = std::thread::spawn(move || {
        let t = make(kind, &run2, "echo", &local2);
        with_transport!(&t, t => echo(t, strategy, || {}))
    });
    let t = make(kind, &run, "pinger", &local);
    let one_way = with_transport!(&t, t => ping(t, 2000, strategy));
    assert_eq!(echoer.join().unwrap(), 2000);
    summary(&format!("{kind} threads {strategy}"), one_way);
}

#[test]
fn iceoryx2_round_trips_between_threads() {
    ping_pong_between_threads(TransportKind::Iceoryx2, WaitStrategy::Block);
}

#[test]
fn uds_round_trips_between_threads() {
    ping_pong_between_threads(TransportKind::UnixSocket, WaitStrategy::Block);
}

#[test]
fn in_process_round_trips_between_threads() {
    ping_pong_between_threads(TransportKind::InProcess, WaitStrategy::Block);
}

#[test]
fn spin_then_block_round_trips() {
    for kind in TransportKind::ALL {
        ping_pong_between_threads(kind, WaitStrategy::SpinThenBlock { spin_ns: 20_000 });
    }
}

/// A burst below the buffer size arrives complete and in order.
fn burst_keeps_sequence_numbers(kind: TransportKind) {
    let guard = RunGuard::new(&format!("burst-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let receiver = std::thread::spawn(move || {
        let t = make(kind, &run2, "detector", &local2);
        with_transport!(&t, t => {
            let mut rx = t.receiver::<StateSample>("state").unwrap();
            ready_tx.send(()).unwrap();
            rx.wait_connected(1, CONNECT).unwrap();
            // Let the whole burst queue up first: the buffer must hold it.
            std::thread::sleep(Duration::from_millis(50));
            let mut seqs = Vec::new();
            loop {
                let m = recv_one(&mut rx, WaitStrategy::Block);
                if m.header.flags & FLAG_LAST != 0 {
                    break seqs;
                }
                seqs.push(m.header.seq);
            }
        })
    });
    ready_rx.recv().unwrap();
    let t = make(kind, &run, "plant", &local);
    let seqs = with_transport!(&t, t => {
        let mut tx = t.sender::<StateSample>("state").unwrap();
        tx.wait_connected(1, CONNECT).unwrap();
        for seq in 0..200u64 {
            let n = tx.send_with(|m| m.header.seq = seq).unwrap();
            assert_eq!(n, 1);
        }
        tx.send_with(|m| m.header.flags = FLAG_LAST).unwrap();
        receiver.join().unwrap()
    });
    assert_eq!(seqs, (0..200).collect::<Vec<_>>(), "{kind}: gap or reorder");
}

#[test]
fn bursts_keep_sequence_numbers() {
    for kind in TransportKind::ALL {
        burst_keeps_sequence_numbers(kind);
    }
}

/// `warm` runs the send path and sends nothing: ten thousand warms (far more
/// than any sample pool) leave the receiver empty and the next real send
/// goes through, so a warm gives its slot back.
fn warming_sends_nothing(kind: TransportKind) {
    let guard = RunGuard::new(&format!("warm-{}", kind.name()));
    let local = LocalTransport::new(&guard.0);
    let t = make(kind, &guard.0, "detector", &local);
    with_transport!(&t, t => {
        let mut rx = t.receiver::<EventSample>("event").unwrap();
        let mut tx = t.sender::<EventSample>("event").unwrap();
        tx.wait_connected(1, CONNECT).unwrap();
        for _ in 0..10_000 {
            tx.warm().unwrap();
        }
        assert!(rx.try_receive().unwrap().is_none(), "{kind}: a warm sent a message");
        assert_eq!(tx.send_with(|m| m.header.seq = 7).unwrap(), 1, "{kind}");
        assert_eq!(recv_one(&mut rx, WaitStrategy::Block).header.seq, 7, "{kind}");
        tx.warm().unwrap();
        assert!(rx.try_receive().unwrap().is_none(), "{kind}: a warm after a send sent a message");
    });
}

#[test]
fn warming_a_sender_sends_nothing_and_keeps_its_slots() {
    for kind in TransportKind::ALL {
        warming_sends_nothing(kind);
    }
}

/// A receiver that does not keep up loses messages visibly: the sender never
/// blocks, and the loss is a gap in the sequence numbers (iceoryx2 and the
/// in-process channels overwrite the oldest, Unix sockets drop the newest).
#[test]
fn overflow_shows_up_as_a_sequence_gap() {
    for kind in TransportKind::ALL {
        let guard = RunGuard::new(&format!("overflow-{}", kind.name()));
        let local = LocalTransport::new(&guard.0);
        let t = make(kind, &guard.0, "slow", &local);
        let buffer = etcosim_ipc::channel_settings("state").buffer as u64;
        let sent = buffer + 44;
        with_transport!(&t, t => {
            let mut rx = t.receiver::<StateSample>("state").unwrap();
            let mut tx = t.sender::<StateSample>("state").unwrap();
            tx.wait_connected(1, CONNECT).unwrap();
            rx.wait_connected(1, CONNECT).unwrap();
            let t0 = Instant::now();
            for seq in 0..sent {
                tx.send_with(|m| m.header.seq = seq).unwrap();
            }
            assert!(t0.elapsed() < Duration::from_secs(1), "{kind}: sending blocked");
            let mut seqs = Vec::new();
            while let Some(m) = rx.try_receive().unwrap() {
                seqs.push(m.header.seq);
            }
            assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{kind}: out of order");
            match kind {
                TransportKind::UnixSocket => {
                    // The newest are dropped, if the kernel queue filled up at all.
                    assert_eq!(seqs, (0..seqs.len() as u64).collect::<Vec<_>>(), "{kind}");
                }
                _ => assert_eq!(seqs, (sent - buffer..sent).collect::<Vec<_>>(), "{kind}: oldest not overwritten"),
            }
            eprintln!("{kind}: {} of {sent} received after an overflow", seqs.len());
        });
    }
}

/// Messages in flight when the sender (and its whole transport) goes away
/// are still received, once the receiver has connected.
#[test]
fn messages_survive_the_senders_exit() {
    for kind in TransportKind::ALL {
        let guard = RunGuard::new(&format!("exit-{}", kind.name()));
        let local = LocalTransport::new(&guard.0);
        let rt = make(kind, &guard.0, "detector", &local);
        with_transport!(&rt, rt => {
            let mut rx = rt.receiver::<StateSample>("state").unwrap();
            {
                let st = make(kind, &guard.0, "plant", &local);
                with_transport!(&st, st => {
                    let mut tx = st.sender::<StateSample>("state").unwrap();
                    tx.wait_connected(1, CONNECT).unwrap();
                    // Without this, iceoryx2 loses the samples of a publisher that is
                    // dropped before the subscriber ever connected to it.
                    rx.wait_connected(1, CONNECT).unwrap();
                    for seq in 0..10u64 {
                        assert_eq!(tx.send_with(|m| m.header.seq = seq).unwrap(), 1);
                    }
                    tx.send_with(|m| m.header.flags = FLAG_LAST).unwrap();
                });
            }
            let mut seqs = Vec::new();
            loop {
                let m = recv_one(&mut rx, WaitStrategy::Block);
                if m.header.flags & FLAG_LAST != 0 {
                    break;
                }
                seqs.push(m.header.seq);
            }
            assert_eq!(seqs, (0..10).collect::<Vec<_>>(), "{kind}");
        });
    }
}

/// Sends 8 blobs with distinct contents and checks both read paths.
fn blob_round_trip(kind: TransportKind) {
    let guard = RunGuard::new(&format!("blob-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let receiver = std::thread::spawn(move || {
        let t = make(kind, &run2, "sink", &local2);
        with_transport!(&t, t => {
            let mut rx = t.receiver::<Blob>("blob").unwrap();
            ready_tx.send(()).unwrap();
            rx.wait_connected(1, CONNECT).unwrap();
            let mut got = 0u64;
            let deadline = now_ns() + REPLY_NS;
            while got < 8 {
                // Zero-copy read for even messages, a copy for odd ones.
                let checked = if got.is_multiple_of(2) {
                    rx.receive_with(|b| check_blob(b, got)).unwrap()
                } else {
                    rx.try_receive().unwrap().map(|b| check_blob(&b, got))
                };
                match checked {
                    Some(()) => got += 1,
                    None => assert_eq!(rx.wait(Some(deadline), WaitStrategy::Block).unwrap(), WaitResult::Ready),
                }
            }
            got
        })
    });
    ready_rx.recv().unwrap();
    let t = make(kind, &run, "source", &local);
    with_transport!(&t, t => {
        let mut tx = t.sender::<Blob>("blob").unwrap();
        tx.wait_connected(1, CONNECT).unwrap();
        for seq in 0..8u64 {
            let n = tx
                .send_with(|b| {
                    b.seq = seq;
                    b.len = b.bytes.len() as u64;
                    for (i, x) in b.bytes.iter_mut().enumerate() {
                        *x = (i as u64).wrapping_mul(31).wrapping_add(seq) as u8;
                    }
                })
                .unwrap();
            assert_eq!(n, 1, "{kind}: blob {seq} not delivered");
        }
        assert_eq!(receiver.join().unwrap(), 8);
    });
}

fn check_blob(b: &Blob, seq: u64) {
    assert_eq!(b.seq, seq);
    assert_eq!(b.len, 65536);
    assert!(
        b.bytes.iter().enumerate().all(|(i, &x)| x == (i as u64).wrapping_mul(31).wrapping_add(seq) as u8)
    );
}

#[test]
fn a_64_kib_payload_round_trips() {
    for kind in TransportKind::ALL {
        blob_round_trip(kind);
    }
}

/// A header over an opaque body, for `send_reusing`.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("etcosim-test::Opaque")]
struct Opaque {
    seq: u64,
    body: [u64; 64],
}

impl Default for Opaque {
    fn default() -> Self {
        Opaque { seq: 0, body: [0; 64] }
    }
}

// SAFETY: integers only; every bit pattern is a valid `Opaque`.
unsafe impl AnyBitPattern for Opaque {}

/// The body the first message carries; later ones write only `seq`.
fn opaque_pattern(i: usize) -> u64 {
    0xA5A5_0000_0000_0000 | i as u64
}

/// What a body received after a `send_reusing` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Body {
    /// All zeros: a slot never written (or reset).
    Zeros,
    /// The first message's body: a slot handed out again as it was.
    Reused,
}

fn classify(b: &Opaque) -> Option<Body> {
    if b.body.iter().all(|&w| w == 0) {
        Some(Body::Zeros)
    } else if b.body.iter().enumerate().all(|(i, &w)| w == opaque_pattern(i)) {
        Some(Body::Reused)
    } else {
        None
    }
}

/// `send_reusing` delivers what `fill` wrote, in order, and hands out slots
/// without resetting them: every body is zeros or the first message's, never
/// anything else, and the transports with a reusable slot (iceoryx2's
/// sample pool, the socket's staging buffer) do hand one back as it was.
fn reusing_sends(kind: TransportKind) -> Vec<Body> {
    let guard = RunGuard::new(&format!("reuse-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let (ack_tx, ack_rx) = std::sync::mpsc::channel::<()>();
    const N: u64 = 200;
    let receiver = std::thread::spawn(move || {
        let t = make(kind, &run2, "sink", &local2);
        with_transport!(&t, t => {
            let mut rx = t.receiver::<Opaque>("opaque").unwrap();
            ready_tx.send(()).unwrap();
            rx.wait_connected(1, CONNECT).unwrap();
            let deadline = now_ns() + REPLY_NS;
            let mut bodies = Vec::new();
            while (bodies.len() as u64) < N {
                let expected = bodies.len() as u64;
                match rx.receive_with(|b| (b.seq, classify(b))).unwrap() {
                    Some((seq, body)) => {
                        assert_eq!(seq, expected, "{kind}: out of order");
                        let body = body.unwrap_or_else(|| panic!("{kind}: message {seq} has a foreign body"));
                        bodies.push(body);
                        ack_tx.send(()).unwrap();
                    }
                    None => assert_eq!(rx.wait(Some(deadline), WaitStrategy::Block).unwrap(), WaitResult::Ready),
                }
            }
            bodies
        })
    });
    ready_rx.recv().unwrap();
    let t = make(kind, &run, "source", &local);
    with_transport!(&t, t => {
        let mut tx = t.sender::<Opaque>("opaque").unwrap();
        tx.wait_connected(1, CONNECT).unwrap();
        let n = tx
            .send_with(|b| {
                for (i, w) in b.body.iter_mut().enumerate() {
                    *w = opaque_pattern(i);
                }
            })
            .unwrap();
        assert_eq!(n, 1);
        ack_rx.recv_timeout(CONNECT).unwrap();
        for seq in 1..N {
            assert_eq!(tx.send_reusing(|b| b.seq = seq).unwrap(), 1, "{kind}: message {seq} not delivered");
            ack_rx.recv_timeout(CONNECT).unwrap();
        }
        receiver.join().unwrap()
    })
}

#[test]
fn send_reusing_leaves_the_slot_as_it_was() {
    for kind in TransportKind::ALL {
        let bodies = reusing_sends(kind);
        assert_eq!(bodies[0], Body::Reused, "{kind}: the first message lost its body");
        let reused = bodies[1..].iter().filter(|&&b| b == Body::Reused).count();
        match kind {
            // Its staging buffer keeps the last message: every later one carries the body.
            TransportKind::UnixSocket => assert_eq!(reused, bodies.len() - 1, "{kind}"),
            // The sample pool recycles the first message's slot sooner or later.
            TransportKind::Iceoryx2 => assert!(reused > 0, "{kind}: no slot was handed out again as it was"),
            // Channels and Zenoh move a fresh value: the default, `send_with`.
            TransportKind::InProcess | TransportKind::Zenoh => assert_eq!(reused, 0, "{kind}"),
        }
    }
}

/// A wait with a 2 ms deadline and no data returns after the deadline, never
/// before it. How late it returns is a benchmark matter (`bench loop` reports
/// timer lateness); here the upper bound only catches a wait that hangs, since
/// a loaded CI machine can preempt even a busy-polling thread for tens of ms.
fn deadline_is_kept(kind: TransportKind) {
    let guard = RunGuard::new(&format!("deadline-{}", kind.name()));
    let local = LocalTransport::new(&guard.0);
    let t = make(kind, &guard.0, "idle", &local);
    with_transport!(&t, t => {
        // A sender exists but is silent (for UDS the receiver is then connected).
        let _tx = t.sender::<StateSample>("state").unwrap();
        let mut rx = t.receiver::<StateSample>("state").unwrap();
        let strategies = [
            WaitStrategy::Block,
            WaitStrategy::SpinThenBlock { spin_ns: 100_000 },
            WaitStrategy::BusyPoll,
            WaitStrategy::Predictive { window_ns: 50_000 },
        ];
        for strategy in strategies {
            let mut late = Vec::new();
            for _ in 0..20 {
                let t0 = now_ns();
                let deadline = t0 + 2_000_000;
                assert_eq!(rx.wait(Some(deadline), strategy).unwrap(), WaitResult::DeadlinePassed);
                let woke = now_ns();
                assert!(woke >= deadline, "{kind} {strategy}: returned {} ns before its deadline", deadline - woke);
                assert!(woke - t0 < 1_000_000_000, "{kind} {strategy}: 2 ms wait hung for {} ns", woke - t0);
                late.push(woke - deadline);
            }
            late.sort_unstable();
            eprintln!("{kind} {strategy}: 2 ms deadline, median lateness {:.1} µs", late[10] as f64 / 1e3);
        }
        // A deadline in the past returns at once.
        let t0 = now_ns();
        assert_eq!(rx.wait(Some(t0 - 1), WaitStrategy::Block).unwrap(), WaitResult::DeadlinePassed);
        assert!(now_ns() - t0 < 1_000_000_000, "{kind}: a past deadline blocked");
    });
}

#[test]
fn waits_keep_sub_millisecond_deadlines() {
    for kind in TransportKind::ALL {
        deadline_is_kept(kind);
    }
}

/// A blocked wait wakes when data arrives 10 ms later, long before its deadline.
fn wakes_on_data(kind: TransportKind) {
    let guard = RunGuard::new(&format!("wake-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let sender = std::thread::spawn(move || {
        let t = make(kind, &run2, "late", &local2);
        with_transport!(&t, t => {
            let mut tx = t.sender::<StateSample>("state").unwrap();
            tx.wait_connected(1, CONNECT).unwrap();
            ready_rx.recv().unwrap();
            std::thread::sleep(Duration::from_millis(10));
            let sent = now_ns();
            tx.send_with(|m| m.stamps.state_sent_ns = sent).unwrap();
            // Keep the sender alive until the receiver got it.
            std::thread::sleep(Duration::from_millis(200));
        })
    });
    let t = make(kind, &run, "waiter", &local);
    with_transport!(&t, t => {
        let mut rx = t.receiver::<StateSample>("state").unwrap();
        rx.wait_connected(1, CONNECT).unwrap();
        ready_tx.send(()).unwrap();
        let t0 = now_ns();
        let r = rx.wait(Some(t0 + 2_000_000_000), WaitStrategy::Block).unwrap();
        let woke = now_ns();
        assert_eq!(r, WaitResult::Ready, "{kind}");
        let m = rx.try_receive().unwrap().expect("data after Ready");
        assert!(woke - t0 < 1_000_000_000, "{kind}: woke after {} ms", (woke - t0) / 1_000_000);
        eprintln!("{kind}: blocked receiver woke {:.1} µs after the send", (woke - m.stamps.state_sent_ns) as f64 / 1e3);
        assert!(rx.try_receive().unwrap().is_none());
    });
    sender.join().unwrap();
}

/// A predictive wait: blocks before its window, polls inside it (bounded),
/// blocks after it until the deadline; data sent inside the window is a hit,
/// data waiting before the wait returns at once without polling.
fn polls_only_in_the_window(kind: TransportKind) {
    let guard = RunGuard::new(&format!("window-{}", kind.name()));
    let run = guard.0.clone();
    let local = LocalTransport::new(&run);
    let (run2, local2) = (run.clone(), local.clone());
    let (go_tx, go_rx) = std::sync::mpsc::channel::<u64>();
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let sender = std::thread::spawn(move || {
        let t = make(kind, &run2, "timed", &local2);
        with_transport!(&t, t => {
            let mut tx = t.sender::<StateSample>("state").unwrap();
            tx.wait_connected(1, CONNECT).unwrap();
            // Each instruction: send at (absolute ns), 0 = send now.
            while let Ok(at) = go_rx.recv() {
                while now_ns() < at {
                    std::thread::sleep(Duration::from_micros(20));
                }
                let sent = now_ns();
                tx.send_with(|m| m.stamps.state_sent_ns = sent).unwrap();
            }
            done_rx.recv().ok();
        })
    });
    let t = make(kind, &run, "aimed", &local);
    with_transport!(&t, t => {
        let mut rx = t.receiver::<StateSample>("state").unwrap();
        rx.wait_connected(1, CONNECT).unwrap();
        // 1. Nothing comes: the wait polls its window, no longer, and ends at the deadline.
        let t0 = now_ns();
        let window = PollWindow { from_ns: t0 + 1_000_000, until_ns: t0 + 2_000_000 };
        let (r, o) = rx.wait_in_window(window, Some(t0 + 4_000_000)).unwrap();
        let woke = now_ns();
        assert_eq!(r, WaitResult::DeadlinePassed, "{kind}");
        assert!(woke >= t0 + 4_000_000, "{kind}: returned before the deadline");
        assert!(!o.hit, "{kind}: a hit without data");
        assert!(o.polled_ns <= 1_000_000 + 50_000_000, "{kind}: polled {} ns for a 1 ms window", o.polled_ns);
        // The block before the window ended by its timer, inside the window;
        // on a machine so loaded that the timer woke us after the window's
        // end, there was nothing to poll (and no lateness to judge).
        assert!(
            o.woke_late_ns.is_some() || o.polled_ns == 0,
            "{kind}: the block before the window did not end by its timer: {o:?}"
        );
        // 2. Data sent inside the window is taken while polling (or, on a
        //    machine so loaded that the sender ran late, the window polled to its end).
        let t1 = now_ns();
        let window = PollWindow { from_ns: t1 + 2_000_000, until_ns: t1 + 4_000_000 };
        go_tx.send(t1 + 2_300_000).unwrap();
        let (r, o) = rx.wait_in_window(window, Some(t1 + 1_000_000_000)).unwrap();
        assert_eq!(r, WaitResult::Ready, "{kind}");
        assert!(rx.try_receive().unwrap().is_some(), "{kind}: Ready without data");
        // Not a hit: the window was polled from where the timer woke us to its end.
        let polled_to_end = o.woke_late_ns.map_or(o.polled_ns == 0, |late| late + o.polled_ns >= 1_900_000);
        assert!(o.hit || polled_to_end, "{kind}: neither a hit nor a full window: {o:?}");
        // 3. Data already waiting: ready at once, no poll.
        go_tx.send(0).unwrap();
        let t2 = now_ns();
        while !rx.poll_ready().unwrap() {
            assert!(now_ns() - t2 < 5_000_000_000, "{kind}: the message never came");
            std::thread::sleep(Duration::from_micros(50));
        }
        let now = now_ns();
        let (r, o) = rx.wait_in_window(PollWindow { from_ns: now + 1_000_000, until_ns: now + 2_000_000 }, None).unwrap();
        assert_eq!((r, o.polled_ns, o.hit), (WaitResult::Ready, 0, false), "{kind}");
        assert!(rx.try_receive().unwrap().is_some());
    });
    drop(go_tx);
    done_tx.send(()).ok();
    sender.join().unwrap();
}

#[test]
fn predictive_waits_poll_only_in_their_window() {
    for kind in TransportKind::ALL {
        polls_only_in_the_window(kind);
    }
}

#[test]
fn blocking_waits_wake_on_data() {
    for kind in TransportKind::ALL {
        wakes_on_data(kind);
    }
}

/// A channel carries one payload type; another is refused with an error naming both.
#[test]
fn incompatible_payload_types_are_refused() {
    let guard = RunGuard::new("types");
    let run = guard.0.clone();
    // iceoryx2: refused when opening the service.
    let t = Iox2Transport::new(&run, "types").unwrap();
    let _tx = t.sender::<StateSample>("state").unwrap();
    match t.receiver::<EventSample>("state") {
        Err(IpcError::IncompatibleType { endpoint, expected, .. }) => {
            assert!(endpoint.ends_with("/state") && expected.contains("EventSample"), "{expected}");
        }
        other => panic!("iceoryx2 accepted another type: {:?}", other.map(|_| ())),
    }
    // In-process: refused when opening the channel.
    let local = LocalTransport::new(&run);
    let _ltx = local.sender::<StateSample>("state").unwrap();
    assert!(matches!(local.receiver::<EventSample>("state"), Err(IpcError::IncompatibleType { .. })));
    // Unix sockets: the hello does not match, so receiving fails.
    let uds = UdsTransport::new(&run);
    let mut utx = uds.sender::<StateSample>("state").unwrap();
    let mut urx = uds.receiver::<EventSample>("state").unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    let err = loop {
        let _ = utx.receiver_count();
        match urx.try_receive() {
            Err(e) => break e,
            Ok(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(1)),
            Ok(_) => panic!("uds accepted another type"),
        }
    };
    assert!(matches!(err, IpcError::IncompatibleType { .. }), "{err}");
    // Zenoh: the header does not match, so receiving fails.
    let z = zenoh_for(&run);
    let mut ztx = z.sender::<StateSample>("state").unwrap();
    let mut zrx = z.receiver::<EventSample>("state").unwrap();
    ztx.wait_connected(1, CONNECT).unwrap();
    assert_eq!(ztx.send_with(|m| m.header.seq = 1).unwrap(), 1);
    match zrx.try_receive() {
        Err(IpcError::IncompatibleType { expected, found, .. }) => {
            assert!(
                expected.contains("EventSample") && found.contains("another type"),
                "{expected} / {found}"
            )
        }
        other => panic!("zenoh accepted another type: {other:?}"),
    }
    // Bad channel names are refused with the name in the message.
    let e = t.sender::<StateSample>("No/Such").unwrap_err().to_string();
    assert!(e.contains("No/Such"), "{e}");
}

/// While a run is alive its files are found; after dropping everything, none remain.
#[test]
fn nothing_of_a_run_remains_after_drop() {
    let guard = RunGuard::new("leak");
    let run = guard.0.clone();
    {
        let plant = Iox2Transport::new(&run, "plant").unwrap();
        let detector = Iox2Transport::new(&run, "detector").unwrap();
        let mut tx = plant.sender::<StateSample>("state").unwrap();
        let mut rx = detector.receiver::<StateSample>("state").unwrap();
        tx.wait_connected(1, CONNECT).unwrap();
        tx.send_with(|m| m.header.seq = 7).unwrap();
        assert_eq!(recv_one(&mut rx, WaitStrategy::Block).header.seq, 7);
        let uds = UdsTransport::new(&run);
        let _urx = uds.receiver::<StateSample>("state").unwrap();
        let files = leftover_files(Some(&run));
        eprintln!("files of the live run {run}: {files:#?}");
        let all = leftover_files(None);
        assert!(files.iter().all(|f| all.contains(f)), "attributed files missing from the machine-wide list");
        assert!(!all.iter().any(|f| f.to_string_lossy().ends_with(".global_mgmt")));
        // Two node folders with their records, two services, a data segment, a
        // connection, dynamic configs, a listener socket: the attribution finds them.
        assert!(files.len() >= 8, "only {} files attributed to the live run: {files:#?}", files.len());
        assert!(files.iter().any(|f| f.starts_with("/dev/shm")), "{files:#?}");
        assert!(files.iter().any(|f| f.to_string_lossy().ends_with(".event")), "{files:#?}");
        let nodes = run_nodes(&run).unwrap();
        assert_eq!(nodes.len(), 2, "{nodes:?}");
        assert!(nodes.iter().all(|n| n.alive && n.pid == std::process::id()));
        assert_eq!(leftover_sockets(Some(&run)).len(), 1);
        // Another run's check sees none of them.
        let other = RunId::unique("other").unwrap();
        assert!(leftover_files(Some(&other)).is_empty());
    }
    let files = leftover_files(Some(&run));
    assert!(files.is_empty(), "left behind: {files:#?}");
    assert!(leftover_sockets(Some(&run)).is_empty());
    assert!(run_nodes(&run).unwrap().is_empty());
}

// ---------------------------------------------------------------------------
// Across processes: this binary re-runs itself as the child.

const CHILD_ENV: &str = "ETCOSIM_IPC_TEST_CHILD";
const RUN_ENV: &str = "ETCOSIM_IPC_TEST_RUN";

/// The child's side of the cross-process tests; a no-op in a normal test run.
#[test]
fn child_entry() {
    let Ok(mode) = std::env::var(CHILD_ENV) else { return };
    // A child must never outlive a broken parent test.
    std::thread::spawn(|| {
        std::thread::sleep(Duration::from_secs(30));
        eprintln!("child watchdog: giving up after 30 s");
        std::process::exit(3);
    });
    let run = RunId::new(&std::env::var(RUN_ENV).unwrap()).unwrap();
    let (what, kind) = mode.split_once(':').unwrap();
    let kind = TransportKind::parse(kind).unwrap();
    let local = LocalTransport::new(&run);
    match what {
        "echo" => {
            let t = make(kind, &run, "echo", &local);
            let n = with_transport!(&t, t => echo(t, WaitStrategy::Block, || println!("READY")));
            println!("ECHOED {n}");
        }
        "hold" => {
            // Open ports and wait to be killed.
            let t = make(kind, &run, "victim", &local);
            with_transport!(&t, t => {
                let _tx = t.sender::<StateSample>("state").unwrap();
                let _rx = t.receiver::<StateSample>("control").unwrap();
                println!("READY");
                std::thread::sleep(Duration::from_secs(40));
            });
        }
        "shutdown" => {
            etcosim_ipc::shutdown::install_shutdown_handlers().unwrap();
            etcosim_ipc::shutdown::die_with_parent(None).unwrap();
            if let Err(e) = etcosim_ipc::rt::lock_memory() {
                assert!(e.is_not_permitted(), "{e}");
            }
            let t = make(kind, &run, "sleeper", &local);
            with_transport!(&t, t => {
                let _tx = t.sender::<StateSample>("state").unwrap();
                let mut rx = t.receiver::<StateSample>("state").unwrap();
                println!("READY");
                let r = rx.wait(None, WaitStrategy::Block).unwrap();
                assert_eq!(r, WaitResult::Shutdown);
                assert_eq!(etcosim_ipc::shutdown::shutdown_signal(), Some(libc::SIGTERM));
                // Draining still works after the request, bounded by its deadline.
                let r = rx.wait_ignoring_shutdown(now_ns() + 2_000_000, WaitStrategy::Block).unwrap();
                assert_eq!(r, WaitResult::DeadlinePassed);
            });
            println!("SHUTDOWN");
        }
        other => panic!("unknown child mode {other}"),
    }
}

/// Kills the child on drop unless it was waited for.
struct ChildGuard(Option<Child>);

impl ChildGuard {
    /// Waits for the child to exit.
    fn wait(&mut self) -> std::process::ExitStatus {
        self.0.take().expect("child already waited for").wait().unwrap()
    }

    fn pid(&self) -> libc::pid_t {
        self.0.as_ref().expect("child already waited for").id() as libc::pid_t
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Starts this test binary as a child in `mode`; waits for its READY marker
/// (libtest may print `test child_entry ... ` on the same line first).
fn spawn_child(mode: &str, run: &RunId) -> (ChildGuard, BufReader<std::process::ChildStdout>) {
    spawn_child_with(mode, run, &[])
}

/// [`spawn_child`] with more environment variables.
fn spawn_child_with(
    mode: &str,
    run: &RunId,
    env: &[(&str, String)],
) -> (ChildGuard, BufReader<std::process::ChildStdout>) {
    let mut child = ChildGuard(Some(
        Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "child_entry", "--nocapture", "--test-threads=1"])
            .env(CHILD_ENV, mode)
            .env(RUN_ENV, run.as_str())
            .envs(env.iter().map(|(k, v)| (*k, v)))
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let stdout = child.0.as_mut().unwrap().stdout.take().unwrap();
    let mut out = BufReader::new(stdout);
    let mut line = String::new();
    loop {
        line.clear();
        assert!(out.read_line(&mut line).unwrap() > 0, "child {mode} ended before READY");
        if line.trim_end().ends_with("READY") {
            return (child, out);
        }
    }
}

fn ping_pong_across_processes(kind: TransportKind) {
    let guard = RunGuard::new(&format!("xp-{}", kind.name()));
    let (mut child, mut out) = spawn_child(&format!("echo:{}", kind.name()), &guard.0);
    let local = LocalTransport::new(&guard.0);
    let t = make(kind, &guard.0, "pinger", &local);
    let one_way = with_transport!(&t, t => ping(t, 2000, WaitStrategy::Block));
    let status = child.wait();
    assert!(status.success(), "echo child failed: {status}");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(rest.contains("ECHOED 2000"), "{rest}");
    summary(&format!("{kind} processes block"), one_way);
}

#[test]
fn iceoryx2_round_trips_between_processes() {
    ping_pong_across_processes(TransportKind::Iceoryx2);
}

#[test]
fn uds_round_trips_between_processes() {
    ping_pong_across_processes(TransportKind::UnixSocket);
}

/// A free loopback TCP port.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Zenoh across two processes over loopback TCP: the child listens, this
/// process connects to it.
#[test]
fn zenoh_round_trips_between_processes() {
    let guard = RunGuard::new("xp-zenoh");
    let endpoint = ZenohEndpoint::loopback_tcp(free_port());
    let (mut child, mut out) =
        spawn_child_with("echo:zenoh", &guard.0, &[(ZENOH_LISTEN_ENV, endpoint.to_string())]);
    let options = ZenohOptions { connect: vec![endpoint], ..ZenohOptions::default() };
    let t = ZenohTransport::new(&guard.0, &options).unwrap();
    let one_way = ping(&t, 2000, WaitStrategy::Block);
    let status = child.wait();
    assert!(status.success(), "echo child failed: {status}");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
    assert!(rest.contains("ECHOED 2000"), "{rest}");
    summary("zenoh processes block (tcp loopback)", one_way);
}

/// Two sessions joined over loopback TCP in one process: counts follow the
/// peers' ports, nothing is delivered while no receiver exists, a burst
/// arrives complete and in order, an overflowing receiver loses its oldest
/// messages as a gap, and a receiver that goes away is counted out.
#[test]
fn zenoh_sessions_over_tcp_keep_the_semantics() {
    let guard = RunGuard::new("ztcp");
    let endpoint = ZenohEndpoint::loopback_tcp(free_port());
    let listener = ZenohTransport::new(
        &guard.0,
        &ZenohOptions { listen: vec![endpoint.clone()], ..ZenohOptions::default() },
    )
    .unwrap();
    let connector =
        ZenohTransport::new(&guard.0, &ZenohOptions { connect: vec![endpoint], ..ZenohOptions::default() })
            .unwrap();
    let mut tx = connector.sender::<StateSample>("state").unwrap();
    // No receiver yet: dropped.
    assert_eq!(tx.receiver_count().unwrap(), 0);
    assert_eq!(tx.send_with(|m| m.header.seq = 999).unwrap(), 0);
    let mut rx = listener.receiver::<StateSample>("state").unwrap();
    assert_eq!(tx.wait_connected(1, CONNECT).unwrap(), 1);
    assert_eq!(rx.wait_connected(1, CONNECT).unwrap(), 1);
    for seq in 0..500u64 {
        assert_eq!(tx.send_with(|m| m.header.seq = seq).unwrap(), 1);
    }
    let mut seqs = Vec::new();
    while seqs.len() < 500 {
        let m = recv_one(&mut rx, WaitStrategy::Block);
        seqs.push(m.header.seq);
    }
    assert_eq!(seqs, (0..500).collect::<Vec<_>>(), "gap, reorder, or the message sent before the receiver");
    // Overflow: a receiver that does not read keeps the newest `buffer`.
    let buffer = etcosim_ipc::channel_settings("event").buffer as u64;
    let mut etx = connector.sender::<EventSample>("event").unwrap();
    let mut erx = listener.receiver::<EventSample>("event").unwrap();
    etx.wait_connected(1, CONNECT).unwrap();
    let sent = buffer + 30;
    for seq in 0..sent {
        etx.send_with(|m| m.header.seq = seq).unwrap();
    }
    etx.send_with(|m| m.header.flags = FLAG_LAST).unwrap();
    let deadline = now_ns() + REPLY_NS;
    while erx.overwritten() < 31 {
        assert!(now_ns() < deadline, "only {} overwritten", erx.overwritten());
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut got = Vec::new();
    while let Some(m) = erx.try_receive().unwrap() {
        got.push(m.header.seq);
    }
    let expect: Vec<u64> = (sent - buffer + 1..sent).chain([0]).collect();
    assert_eq!(got, expect, "the oldest were not the ones dropped");
    // A receiver that goes away is counted out.
    drop(erx);
    let deadline = now_ns() + REPLY_NS;
    while etx.receiver_count().unwrap() != 0 {
        assert!(now_ns() < deadline, "the dropped receiver is still counted");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A peer that never answers: one error naming the endpoint, after the timeout.
#[test]
fn zenoh_names_a_peer_that_does_not_answer() {
    let run = RunId::unique("znopeer").unwrap();
    let endpoint = ZenohEndpoint::loopback_tcp(free_port());
    let options = ZenohOptions {
        connect: vec![endpoint.clone()],
        connect_timeout: Duration::from_millis(300),
        ..ZenohOptions::default()
    };
    let t0 = Instant::now();
    let e = ZenohTransport::new(&run, &options).unwrap_err().to_string();
    assert!(t0.elapsed() >= Duration::from_millis(300), "gave up early");
    assert!(e.contains(endpoint.as_str()) && e.contains("no peer answered"), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
}

/// SIGTERM wakes a blocked wait (no deadline) at once, not at a slice end.
#[test]
fn sigterm_ends_a_blocked_wait() {
    for kind in TransportKind::ALL {
        let guard = RunGuard::new(&format!("term-{}", kind.name()));
        let (mut child, mut out) = spawn_child(&format!("shutdown:{}", kind.name()), &guard.0);
        std::thread::sleep(Duration::from_millis(200));
        let pid = child.pid();
        let t0 = Instant::now();
        // SAFETY: signalling our own child.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
        let status = child.wait();
        let took = t0.elapsed();
        assert!(status.success(), "{kind}: child failed: {status}");
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut out, &mut rest).unwrap();
        assert!(rest.contains("SHUTDOWN"), "{rest}");
        eprintln!("{kind}: SIGTERM to exit {:.1} ms", took.as_secs_f64() * 1e3);
        assert!(took < Duration::from_secs(2), "{kind}: took {took:?}");
    }
}

/// After `kill -9`, the run's resources can be attributed, then removed.
#[test]
fn a_killed_process_is_cleaned_up() {
    let guard = RunGuard::new("kill9");
    let run = guard.0.clone();
    let (mut child, _out) = spawn_child("hold:iceoryx2", &run);
    assert!(!leftover_files(Some(&run)).is_empty());
    let (mut uds_child, _uout) = spawn_child("hold:uds", &run);
    assert_eq!(leftover_sockets(Some(&run)).len(), 1);
    for c in [&mut child, &mut uds_child] {
        let mut c = c.0.take().unwrap();
        c.kill().unwrap(); // SIGKILL
        c.wait().unwrap();
    }
    // Abstract sockets vanish with the process.
    assert!(leftover_sockets(Some(&run)).is_empty());
    // iceoryx2 sees the node as dead after a moment; then it can be removed.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let report = remove_run(&run).unwrap();
        let files = leftover_files(Some(&run));
        if files.is_empty() && run_nodes(&run).unwrap().is_empty() {
            eprintln!("kill -9 cleanup: {report:?}");
            break;
        }
        assert!(Instant::now() < deadline, "still left after kill -9: {files:#?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}
