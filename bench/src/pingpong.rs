//! The ping-pong both the hop and the payload benchmarks run.
//!
//! A *pinger* sends a ping on channel `ping`; an *echo* answers each ping on
//! channel `pong` with a message of the same type. With iceoryx2 and Unix
//! sockets the echo is a separate process (this binary re-executed as
//! `bench __echo …`, as the transport tests do); with crossbeam channels it
//! is a second thread of this process. Each side is pinned as the
//! [`Placement`] says and waits as the [`Wait`] says.
//!
//! Four CLOCK_MONOTONIC stamps travel in the payload ([`Stamps`]):
//!
//! ```text
//! pinger: t0 ─ write ping ─ send ──▶ echo: wake ─ read ping ─ t1
//!                                     echo: t2 ─ write pong ─ send ──▶ pinger: wake ─ read pong ─ t3
//! ```
//!
//! - **one way** = `t1 − t0` and `t3 − t2`: both directions of every round
//!   trip, so 2 samples per round trip. It includes writing the body in place,
//!   sending, the wake-up, and reading (checksumming) the body in place;
//! - **round trip** = `t3 − t0`, on the pinger's clock alone.
//!
//! Round trips run back to back (the next ping leaves as soon as the pong is
//! read), after a warm-up that is not recorded. A row ends after its number
//! of round trips or its time cap, whichever comes first; the row's count
//! says which. Busy polling is bounded: each poll phase lasts at most
//! `bound_ns`, then the receiver blocks (and the row counts a "spin
//! timeout"); spin-then-block spins `spin_ns` then blocks.

use std::io::{BufRead, BufReader, Read, Seek};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::rt::thread_cpu_ns;
use etcosim_ipc::transport::zenoh::{ZenohEndpoint, ZenohOptions};
use etcosim_ipc::{
    Iox2Transport, LocalTransport, Receiver, RunId, Sender, Transport, TransportKind, UdsTransport,
    WaitResult, WaitStrategy, ZenohTransport,
};
use etcosim_runtime::latency::LatencyHistogram;

use crate::output::IntervalLog;
use crate::probe::{FLAG_LAST, FLAG_MEASURE, PayloadKind, Probe, Stamps};
use crate::results::{BenchTransport, Part, Placement, Row};
use serde_json::json;

/// How long each side waits for the other to connect.
pub const CONNECT: Duration = Duration::from_secs(10);
/// How long the pinger waits for one pong before it gives up on the row.
pub const REPLY_TIMEOUT_NS: u64 = 5_000_000_000;
/// How long the echo waits for the next ping before it gives up.
pub const ECHO_IDLE_TIMEOUT_NS: u64 = 30_000_000_000;

/// How a receiver of the ping-pong waits for the next message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Block in `ppoll` until the message arrives.
    Block,
    /// Spin (poll) for at most `spin_ns`, then block.
    SpinThenBlock {
        /// Longest spin, ns.
        spin_ns: u64,
    },
    /// Poll until the message arrives, at most `bound_ns` per wait; then block.
    BusyPoll {
        /// Longest poll phase, ns.
        bound_ns: u64,
    },
}

impl Wait {
    /// The summary's `wait` value: `"block"`, `"spin-then-block"` or `"busy-poll"`.
    pub fn name(self) -> &'static str {
        match self {
            Wait::Block => "block",
            Wait::SpinThenBlock { .. } => "spin-then-block",
            Wait::BusyPoll { .. } => "busy-poll",
        }
    }

    /// Short form for row ids: `block`, `spin50us`, `busypoll`.
    pub fn slug(self) -> String {
        match self {
            Wait::Block => "block".into(),
            Wait::SpinThenBlock { spin_ns } => format!("spin{}us", spin_ns / 1000),
            Wait::BusyPoll { .. } => "busypoll".into(),
        }
    }

    /// A description with the bound, for table headers.
    pub fn describe(self) -> String {
        match self {
            Wait::Block => "block (ppoll until data)".into(),
            Wait::SpinThenBlock { spin_ns } => {
                format!("spin-then-block (poll ≤ {} µs, then ppoll)", spin_ns as f64 / 1e3)
            }
            Wait::BusyPoll { bound_ns } => {
                format!("busy-poll (poll ≤ {} ms per wait, then ppoll)", bound_ns as f64 / 1e6)
            }
        }
    }

    /// The argument form for the echo child: `block`, `spin:<ns>`, `busy:<ns>`.
    pub fn to_arg(self) -> String {
        match self {
            Wait::Block => "block".into(),
            Wait::SpinThenBlock { spin_ns } => format!("spin:{spin_ns}"),
            Wait::BusyPoll { bound_ns } => format!("busy:{bound_ns}"),
        }
    }

    /// Parses [`Wait::to_arg`]'s form.
    pub fn from_arg(s: &str) -> Result<Self, String> {
        let num = |v: &str| v.parse::<u64>().ok().filter(|&n| n > 0).ok_or_else(|| format!("bad wait {s:?}"));
        match s.split_once(':') {
            None if s == "block" => Ok(Wait::Block),
            Some(("spin", v)) => {
                Ok(Wait::SpinThenBlock { spin_ns: num(v)?.min(etcosim_ipc::wait::MAX_SPIN_NS) })
            }
            Some(("busy", v)) => Ok(Wait::BusyPoll { bound_ns: num(v)? }),
            _ => Err(format!("bad wait {s:?} (block, spin:<ns> or busy:<ns>)")),
        }
    }
}

/// One ping-pong to measure.
#[derive(Clone, Debug)]
pub struct PingPongSpec {
    /// Which transport.
    pub transport: BenchTransport,
    /// Which payload.
    pub payload: PayloadKind,
    /// How both sides wait.
    pub wait: Wait,
    /// Where both sides run.
    pub placement: Placement,
    /// CPU of the pinger (and of the echo for the same-core placement).
    pub cpu_a: usize,
    /// CPU of the echo for the split placement.
    pub cpu_b: usize,
    /// Recorded round trips (at most).
    pub round_trips: u64,
    /// Round trips before recording starts.
    pub warmup: u64,
    /// Time cap of the recorded part, ns.
    pub max_ns: u64,
    /// The run id naming the channels.
    pub run_id: RunId,
    /// Pings at this rate on an absolute CLOCK_MONOTONIC grid instead of
    /// back to back (`None`): each one then finds both sides idle, as a
    /// control loop's hops do between ticks.
    pub pace_hz: Option<u32>,
}

impl PingPongSpec {
    /// The CPU of the echo.
    pub fn echo_cpu(&self) -> Option<usize> {
        match self.placement {
            Placement::SameCore => Some(self.cpu_a),
            Placement::SplitCores => Some(self.cpu_b),
            Placement::Unpinned => None,
        }
    }

    /// The CPU of the pinger.
    pub fn pinger_cpu(&self) -> Option<usize> {
        match self.placement {
            Placement::Unpinned => None,
            _ => Some(self.cpu_a),
        }
    }
}

/// What one ping-pong measured.
#[derive(Debug)]
pub struct PingPongResult {
    /// One-way latencies, both directions.
    pub one_way: LatencyHistogram,
    /// One-way latencies of the pings alone (pinger → echo).
    pub forward: LatencyHistogram,
    /// One-way latencies of the pongs alone (echo → pinger).
    pub back: LatencyHistogram,
    /// Round-trip latencies.
    pub round_trip: LatencyHistogram,
    /// Interval log of the one-way latencies (one interval per second).
    pub one_way_hlog: String,
    /// Interval log of the round trips.
    pub round_trip_hlog: String,
    /// CPU time of the pinger's thread during the recorded part, ns.
    pub pinger_cpu_ns: u64,
    /// CPU time of the echo's thread during the recorded part, ns.
    pub echo_cpu_ns: u64,
    /// Wall time of the recorded part, ns.
    pub wall_ns: u64,
    /// Poll phases that ended without data (busy-poll only): pinger + echo.
    pub spin_timeouts: u64,
    /// Messages whose body did not match its checksum (must be 0).
    pub bad_checksums: u64,
    /// True when the time cap, not the count, ended the row.
    pub capped: bool,
}

impl PingPongResult {
    /// CPU time of both sides over wall time, in % of one core.
    pub fn cpu_percent(&self) -> f64 {
        if self.wall_ns == 0 {
            return 0.0;
        }
        100.0 * (self.pinger_cpu_ns + self.echo_cpu_ns) as f64 / self.wall_ns as f64
    }
}

/// Waits for the next message and reads it in place with `read`; returns
/// `read`'s result and how many poll phases timed out on the way.
fn receive_next<P: Probe, R: Receiver<P>, X>(
    rx: &mut R,
    wait: Wait,
    timeout_ns: u64,
    mut read: impl FnMut(&P) -> X,
) -> Result<(X, u64)> {
    let deadline = now_ns().saturating_add(timeout_ns);
    let mut spun_out = 0;
    loop {
        if let Some(x) = rx.receive_with(&mut read)? {
            return Ok((x, spun_out));
        }
        let result = match wait {
            Wait::Block => rx.wait(Some(deadline), WaitStrategy::Block)?,
            Wait::SpinThenBlock { spin_ns } => {
                rx.wait(Some(deadline), WaitStrategy::SpinThenBlock { spin_ns })?
            }
            Wait::BusyPoll { bound_ns } if spun_out == 0 => {
                let now = now_ns();
                let spin_end = now.saturating_add(bound_ns).min(deadline);
                match rx.wait(Some(spin_end), WaitStrategy::BusyPoll)? {
                    WaitResult::DeadlinePassed if spin_end < deadline => {
                        spun_out += 1;
                        continue;
                    }
                    r => r,
                }
            }
            Wait::BusyPoll { .. } => rx.wait(Some(deadline), WaitStrategy::Block)?,
        };
        match result {
            WaitResult::Ready => {}
            WaitResult::DeadlinePassed => {
                bail!("no message on {} within {:.1} s", rx.endpoint(), timeout_ns as f64 / 1e9)
            }
            WaitResult::Shutdown => bail!("interrupted while waiting on {}", rx.endpoint()),
        }
    }
}

/// The pinger's side: warm-up, then the recorded round trips, then the end marker.
fn ping<P: Probe, T: Transport>(t: &T, spec: &PingPongSpec) -> Result<PingPongResult> {
    let mut tx = t.sender::<P>("ping")?;
    let mut rx = t.receiver::<P>("pong")?;
    tx.wait_connected(1, CONNECT).context("waiting for the echo to subscribe to the pings")?;
    rx.wait_connected(1, CONNECT).context("waiting for the echo's pong sender")?;
    // Whatever happens, tell the echo to stop, so a crossbeam echo thread does not idle out.
    let result = ping_loop::<P, _, _>(&mut tx, &mut rx, spec);
    let last = result.as_ref().map_or(u64::MAX, |(_, seq)| seq + 1);
    let _ = tx.send_with(|m| m.set_stamps(Stamps { seq: last, flags: FLAG_LAST, ..Stamps::default() }));
    result.map(|(r, _)| r)
}

/// The round trips of [`ping`]; returns the result and the last sequence number.
fn ping_loop<P: Probe, S: Sender<P>, R: Receiver<P>>(
    tx: &mut S,
    rx: &mut R,
    spec: &PingPongSpec,
) -> Result<(PingPongResult, u64)> {
    let mut one_way = LatencyHistogram::new();
    let (mut forward_hist, mut back_hist) = (LatencyHistogram::new(), LatencyHistogram::new());
    let mut round_trip = LatencyHistogram::new();
    let mut ow_log = IntervalLog::new(now_ns(), "one-way latency (both directions)");
    let mut rt_log = IntervalLog::new(now_ns(), "round trip");
    let (mut cpu0, mut wall0, mut recorded) = (thread_cpu_ns(), now_ns(), 0u64);
    let (mut spin_timeouts, mut bad_checksums, mut capped) = (0u64, 0u64, false);
    let mut seq = 0u64;
    let period_ns = spec.pace_hz.map(|hz| 1e9 / f64::from(hz.max(1)));
    let grid0 = now_ns();
    loop {
        if let Some(period) = period_ns {
            // Absolute deadlines: a late round trip does not shift the grid.
            let _ = etcosim_ipc::clock::sleep_until_ns(grid0 + (seq as f64 * period).round() as u64);
        }
        let measuring = seq >= spec.warmup;
        let flags = if seq == spec.warmup { FLAG_MEASURE } else { 0 };
        if seq == spec.warmup {
            cpu0 = thread_cpu_ns();
            wall0 = now_ns();
            ow_log = IntervalLog::new(wall0, "one-way latency (both directions)");
            rt_log = IntervalLog::new(wall0, "round trip");
        }
        let delivered = P::send(tx, |m| {
            let t0 = now_ns();
            m.set_stamps(Stamps { seq, flags, ping_sent_ns: t0, ..Stamps::default() });
            m.write_body(seq);
        })?;
        if delivered == 0 {
            bail!("ping {seq} on {} reached no echo (did it exit?)", tx.endpoint());
        }
        let ((s, ok, t3), spun) = receive_next(rx, spec.wait, REPLY_TIMEOUT_NS, |m: &P| {
            let ok = m.check_body();
            (m.stamps(), ok, now_ns())
        })
        .with_context(|| format!("waiting for the pong of round trip {seq}"))?;
        if s.seq != seq {
            bail!("pong {} arrived for ping {seq} on {}: out of order", s.seq, rx.endpoint());
        }
        if measuring {
            spin_timeouts += spun;
            bad_checksums += u64::from(!ok);
            let forward = s.ping_received_ns.saturating_sub(s.ping_sent_ns);
            let back = t3.saturating_sub(s.pong_sent_ns);
            let rt = t3.saturating_sub(s.ping_sent_ns);
            for v in [forward, back] {
                one_way.record(v);
                ow_log.record(v);
            }
            forward_hist.record(forward);
            back_hist.record(back);
            round_trip.record(rt);
            rt_log.record(rt);
            ow_log.maybe_flush(t3);
            rt_log.maybe_flush(t3);
            recorded += 1;
            if recorded >= spec.round_trips {
                break;
            }
            if t3.saturating_sub(wall0) >= spec.max_ns {
                capped = true;
                break;
            }
        }
        if etcosim_ipc::shutdown::shutdown_requested() {
            bail!("interrupted");
        }
        seq += 1;
    }
    let end = now_ns();
    let pinger_cpu_ns = thread_cpu_ns().saturating_sub(cpu0);
    let result = PingPongResult {
        one_way,
        forward: forward_hist,
        back: back_hist,
        round_trip,
        one_way_hlog: ow_log.finish(end),
        round_trip_hlog: rt_log.finish(end),
        pinger_cpu_ns,
        echo_cpu_ns: 0,
        wall_ns: end.saturating_sub(wall0),
        spin_timeouts,
        bad_checksums,
        capped,
    };
    Ok((result, seq))
}

/// What the echo reports when it is done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EchoStats {
    /// Pings answered (warm-up included).
    pub echoed: u64,
    /// CPU time of the echo's thread from the first recorded ping to the end, ns.
    pub cpu_ns: u64,
    /// Poll phases that ended without data, during the recorded part.
    pub spin_timeouts: u64,
    /// Pings whose body did not match its checksum.
    pub bad_checksums: u64,
}

impl EchoStats {
    /// The child's last line on stdout.
    pub fn to_line(self) -> String {
        format!(
            "DONE echoed={} cpu_ns={} spin_timeouts={} bad_checksums={}",
            self.echoed, self.cpu_ns, self.spin_timeouts, self.bad_checksums
        )
    }

    /// Parses [`EchoStats::to_line`].
    pub fn from_line(line: &str) -> Option<Self> {
        let rest = line.trim().strip_prefix("DONE ")?;
        let mut s = EchoStats::default();
        for kv in rest.split_whitespace() {
            let (k, v) = kv.split_once('=')?;
            let v: u64 = v.parse().ok()?;
            match k {
                "echoed" => s.echoed = v,
                "cpu_ns" => s.cpu_ns = v,
                "spin_timeouts" => s.spin_timeouts = v,
                "bad_checksums" => s.bad_checksums = v,
                _ => return None,
            }
        }
        Some(s)
    }
}

/// The echo's side: answers every ping until the end marker. `ready` is
/// called once its ports exist.
pub fn echo<P: Probe, T: Transport>(t: &T, wait: Wait, ready: impl FnOnce()) -> Result<EchoStats> {
    let mut rx = t.receiver::<P>("ping")?;
    let mut tx = t.sender::<P>("pong")?;
    ready();
    rx.wait_connected(1, CONNECT).context("waiting for the pinger's ping sender")?;
    tx.wait_connected(1, CONNECT).context("waiting for the pinger to subscribe to the pongs")?;
    let mut stats = EchoStats::default();
    let mut cpu0 = thread_cpu_ns();
    loop {
        let ((s, ok), spun) = receive_next(&mut rx, wait, ECHO_IDLE_TIMEOUT_NS, |m: &P| {
            let ok = m.check_body();
            (Stamps { ping_received_ns: now_ns(), ..m.stamps() }, ok)
        })?;
        if s.flags & FLAG_LAST != 0 {
            break;
        }
        if s.flags & FLAG_MEASURE != 0 {
            cpu0 = thread_cpu_ns();
            stats.spin_timeouts = 0;
            stats.bad_checksums = 0;
        }
        stats.spin_timeouts += spun;
        stats.bad_checksums += u64::from(!ok);
        P::send(&mut tx, |m| {
            let t2 = now_ns();
            m.set_stamps(Stamps { pong_sent_ns: t2, ..s });
            m.write_body(s.seq ^ 0x5EED);
        })?;
        stats.echoed += 1;
    }
    stats.cpu_ns = thread_cpu_ns().saturating_sub(cpu0);
    Ok(stats)
}

/// Pins the calling thread to `cpu` (if any) and lowers its timer slack to 1 ns.
pub fn place_thread(cpu: Option<usize>, who: &str) -> Result<()> {
    let _ = etcosim_ipc::rt::set_timer_slack_ns(1);
    if let Some(c) = cpu {
        etcosim_ipc::rt::pin_current_thread(&[c]).with_context(|| format!("pinning the {who} to CPU {c}"))?;
    }
    Ok(())
}

/// The Zenoh session of one side of a ping-pong over loopback TCP: the echo
/// listens on `port`, the pinger connects to it.
fn zenoh_side(run_id: &RunId, port: u16, listen: bool) -> Result<ZenohTransport> {
    let endpoint = ZenohEndpoint::loopback_tcp(port);
    let options = if listen {
        ZenohOptions { listen: vec![endpoint], ..ZenohOptions::default() }
    } else {
        ZenohOptions { connect: vec![endpoint], connect_timeout: CONNECT, ..ZenohOptions::default() }
    };
    Ok(ZenohTransport::new(run_id, &options)?)
}

/// The `bench __echo` child: makes its transport, prints `READY`, echoes,
/// prints [`EchoStats::to_line`]. Over Zenoh it listens on `zenoh_port`.
pub fn echo_child(
    transport: TransportKind,
    payload: PayloadKind,
    run_id: &RunId,
    wait: Wait,
    zenoh_port: Option<u16>,
) -> Result<()> {
    use std::io::Write;
    let ready = || {
        println!("READY");
        let _ = std::io::stdout().flush();
    };
    let stats = crate::with_payload!(payload, P => match transport {
        TransportKind::Iceoryx2 => echo::<P, _>(&Iox2Transport::new(run_id, "echo")?, wait, ready)?,
        TransportKind::UnixSocket => echo::<P, _>(&UdsTransport::new(run_id), wait, ready)?,
        TransportKind::InProcess => bail!("the in-process transport cannot cross processes"),
        TransportKind::Zenoh => {
            let port = zenoh_port.context("--transport zenoh needs --zenoh-port")?;
            echo::<P, _>(&zenoh_side(run_id, port, true)?, wait, ready)?
        }
    });
    println!("{}", stats.to_line());
    let _ = std::io::stdout().flush();
    Ok(())
}

/// Kills the child on drop unless it was waited for.
struct ChildGuard(Option<Child>);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Reads the whole (anonymous) stderr file of a child, for error messages.
fn read_log(mut f: &std::fs::File) -> String {
    let mut s = String::new();
    let _ = f.rewind();
    let _ = f.read_to_string(&mut s);
    let s = s.trim();
    if s.is_empty() { String::new() } else { format!("; its stderr: {s}") }
}

/// Runs one ping-pong as `spec` says and returns what it measured.
pub fn run(spec: &PingPongSpec) -> Result<PingPongResult> {
    match spec.transport {
        BenchTransport::Crossbeam => run_threads(spec),
        BenchTransport::Iceoryx2 | BenchTransport::Uds | BenchTransport::Zenoh => run_processes(spec),
    }
}

/// The crossbeam baseline: pinger and echo are two threads of this process.
fn run_threads(spec: &PingPongSpec) -> Result<PingPongResult> {
    let local = LocalTransport::new(&spec.run_id);
    std::thread::scope(|s| {
        let echo_local = local.clone();
        let echo_thread = s.spawn(move || -> Result<EchoStats> {
            place_thread(spec.echo_cpu(), "echo thread")?;
            crate::with_payload!(spec.payload, P => echo::<P, _>(&echo_local, spec.wait, || {}))
        });
        let pinger = s.spawn(move || -> Result<PingPongResult> {
            place_thread(spec.pinger_cpu(), "pinger thread")?;
            crate::with_payload!(spec.payload, P => ping::<P, _>(&local, spec))
        });
        let ping_result = pinger.join().map_err(|_| anyhow!("the pinger thread panicked"))?;
        let echo_result = echo_thread.join().map_err(|_| anyhow!("the echo thread panicked"))?;
        let mut r = ping_result?;
        let e = echo_result.context("echo thread")?;
        r.echo_cpu_ns = e.cpu_ns;
        r.spin_timeouts += e.spin_timeouts;
        r.bad_checksums += e.bad_checksums;
        Ok(r)
    })
}

/// iceoryx2 or Unix sockets: the echo is a child process (this binary, `__echo`).
fn run_processes(spec: &PingPongSpec) -> Result<PingPongResult> {
    let exe = std::env::current_exe().context("locating the bench executable for the echo child")?;
    let log = tempfile::tempfile().context("creating a file for the echo child's stderr")?;
    let mut cmd = Command::new(exe);
    cmd.arg("__echo")
        .args(["--transport", spec.transport.kind().name()])
        .args(["--payload", spec.payload.slug()])
        .args(["--run-id", spec.run_id.as_str()])
        .args(["--wait", &spec.wait.to_arg()])
        .args(["--parent-pid", &std::process::id().to_string()]);
    if let Some(c) = spec.echo_cpu() {
        cmd.args(["--cpu", &c.to_string()]);
    }
    let zenoh_port = match spec.transport {
        BenchTransport::Zenoh => {
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .context("picking a loopback port for Zenoh")?
                .port();
            cmd.args(["--zenoh-port", &port.to_string()]);
            port
        }
        _ => 0,
    };
    // Spawned from the long-lived main thread: the child's death signal is tied to it.
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log.try_clone()?))
        .spawn()
        .context("starting the echo child process")?;
    let mut guard = ChildGuard(Some(child));
    let stdout = guard.0.as_mut().and_then(|c| c.stdout.take()).ok_or_else(|| anyhow!("no child stdout"))?;
    let mut out = BufReader::new(stdout);
    let mut line = String::new();
    loop {
        line.clear();
        if out.read_line(&mut line)? == 0 {
            bail!("the echo child ended before it was ready{}", read_log(&log));
        }
        if line.trim() == "READY" {
            break;
        }
    }
    let kind = spec.transport.kind();
    let ping_result = std::thread::scope(|s| {
        s.spawn(|| -> Result<PingPongResult> {
            place_thread(spec.pinger_cpu(), "pinger thread")?;
            crate::with_payload!(spec.payload, P => match kind {
                TransportKind::Iceoryx2 => ping::<P, _>(&Iox2Transport::new(&spec.run_id, "pinger")?, spec),
                TransportKind::Zenoh => ping::<P, _>(&zenoh_side(&spec.run_id, zenoh_port, false)?, spec),
                _ => ping::<P, _>(&UdsTransport::new(&spec.run_id), spec),
            })
        })
        .join()
        .map_err(|_| anyhow!("the pinger thread panicked"))?
    });
    let mut r = match ping_result {
        Ok(r) => r,
        Err(e) => return Err(e.context(format!("ping-pong failed{}", read_log(&log)))),
    };
    let mut rest = String::new();
    out.read_to_string(&mut rest)?;
    let mut child = guard.0.take().ok_or_else(|| anyhow!("child already reaped"))?;
    let status = child.wait()?;
    let stats = rest.lines().find_map(EchoStats::from_line);
    match stats {
        Some(e) if status.success() => {
            r.echo_cpu_ns = e.cpu_ns;
            r.spin_timeouts += e.spin_timeouts;
            r.bad_checksums += e.bad_checksums;
            Ok(r)
        }
        _ => bail!("the echo child failed ({status}){}", read_log(&log)),
    }
}

/// Online CPUs.
pub fn cpus() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// Runs `spec`, removes the run's iceoryx2 resources, and turns the result
/// into two rows (`one_way`, `round_trip`) of `part`; a failure becomes two
/// rows with the error and no data.
pub fn measure_rows(part: Part, spec: &PingPongSpec) -> [Row; 2] {
    let load = crate::machine::loadavg_1m();
    let (before, procs, t0) = (crate::machine::CpuTimes::now(), crate::machine::processes(), now_ns());
    let result = run(spec);
    let busy = crate::machine::CpuTimes::now().since(&before, cpus());
    let competition = crate::machine::competition(
        &procs,
        &crate::machine::processes(),
        now_ns().saturating_sub(t0) as f64 * 1e-9,
    );
    let _ = etcosim_ipc::cleanup::remove_run(&spec.run_id);
    let leftovers = etcosim_ipc::cleanup::leftover_files(Some(&spec.run_id));
    let make = |metric: &str| {
        let mut r = Row::new(
            part,
            metric,
            spec.transport,
            spec.wait.name(),
            spec.placement,
            "SCHED_OTHER",
            spec.payload.label(),
            spec.payload.bytes() as u64,
        );
        r.extra.insert("wait_slug".into(), json!(spec.wait.slug()));
        r.extra.insert("payload_slug".into(), json!(spec.payload.slug()));
        r.rate_hz = spec.pace_hz;
        r.extra.insert("run_id".into(), json!(spec.run_id.as_str()));
        r.extra.insert("loadavg_1m".into(), json!(load));
        r.extra.insert("cpus".into(), json!({ "pinger": spec.pinger_cpu(), "echo": spec.echo_cpu() }));
        match spec.wait {
            Wait::SpinThenBlock { spin_ns } => {
                r.extra.insert("spin_ns".into(), json!(spin_ns));
            }
            Wait::BusyPoll { bound_ns } => {
                r.extra.insert("busy_poll_bound_ns".into(), json!(bound_ns));
            }
            Wait::Block => {}
        }
        r.extra.insert("leftover_files".into(), json!(leftovers.len()));
        if !leftovers.is_empty() {
            r.notes.push(format!("{} iceoryx2 file(s) of the run were left behind", leftovers.len()));
        }
        r
    };
    let (mut ow, mut rt) = (make("one_way"), make("round_trip"));
    match result {
        Ok(res) => {
            let cpu = res.cpu_percent();
            let recorded = res.round_trip.len();
            // Each direction on its own: with pacing, the ping starts from an idle echo.
            ow.extra.insert("forward_ns".into(), json!(res.forward.summary()));
            ow.extra.insert("back_ns".into(), json!(res.back.summary()));
            for (row, hist, hlog) in
                [(&mut ow, res.one_way, res.one_way_hlog), (&mut rt, res.round_trip, res.round_trip_hlog)]
            {
                row.hist = hist;
                row.hlog = Some(hlog);
                row.cpu_percent = Some(cpu);
                row.extra.insert("round_trips".into(), json!(recorded));
                row.extra.insert("warmup_round_trips".into(), json!(spec.warmup));
                row.extra.insert("wall_s".into(), json!(res.wall_ns as f64 * 1e-9));
                row.extra.insert("capped".into(), json!(res.capped));
                row.extra.insert("spin_timeouts".into(), json!(res.spin_timeouts));
                row.extra.insert("bad_checksums".into(), json!(res.bad_checksums));
            }
            if res.capped {
                rt.notes.push(format!(
                    "time cap of {:.1} s reached after {recorded} of {} round trips",
                    spec.max_ns as f64 * 1e-9,
                    spec.round_trips
                ));
            }
            if res.spin_timeouts > 0 {
                rt.notes.push(format!(
                    "{} poll phases ended without data and fell back to blocking",
                    res.spin_timeouts
                ));
            }
            if res.bad_checksums > 0 {
                rt.notes.push(format!("{} bodies failed their checksum", res.bad_checksums));
            }
        }
        Err(e) => {
            let msg = format!("{e:#}");
            ow.error = Some(msg.clone());
            rt.error = Some(msg);
        }
    }
    ow.record_machine_load(busy, &competition);
    rt.record_machine_load(busy, &competition);
    [ow, rt]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wait_arguments_round_trip() {
        for w in
            [Wait::Block, Wait::SpinThenBlock { spin_ns: 50_000 }, Wait::BusyPoll { bound_ns: 1_000_000 }]
        {
            assert_eq!(Wait::from_arg(&w.to_arg()).unwrap(), w);
        }
        assert!(Wait::from_arg("spin:0").is_err());
        assert!(Wait::from_arg("fast").is_err());
        assert_eq!(Wait::SpinThenBlock { spin_ns: 50_000 }.slug(), "spin50us");
    }

    #[test]
    fn echo_stats_round_trip_through_their_line() {
        let s = EchoStats { echoed: 5, cpu_ns: 7, spin_timeouts: 1, bad_checksums: 0 };
        assert_eq!(EchoStats::from_line(&s.to_line()), Some(s));
        assert_eq!(EchoStats::from_line("READY"), None);
    }

    #[test]
    fn a_short_ping_pong_between_threads_measures_both_metrics() {
        let spec = PingPongSpec {
            transport: BenchTransport::Crossbeam,
            payload: PayloadKind::Blob64K,
            wait: Wait::Block,
            placement: Placement::Unpinned,
            cpu_a: 0,
            cpu_b: 0,
            round_trips: 50,
            warmup: 5,
            max_ns: 5_000_000_000,
            run_id: RunId::unique("bench-unit").unwrap(),
            pace_hz: None,
        };
        let r = run(&spec).unwrap();
        assert_eq!(r.round_trip.len(), 50);
        assert_eq!(r.one_way.len(), 100);
        assert_eq!(r.bad_checksums, 0);
        assert!(r.round_trip.quantile(0.5) >= r.one_way.quantile(0.0));
        assert!(r.round_trip_hlog.contains("\"StartTimestamp\""));
    }
}
