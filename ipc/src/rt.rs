//! Real-time knobs: timer slack, CPU pinning, SCHED_FIFO, locked memory,
//! yielding the CPU and keeping a CPU awake (a SCHED_IDLE spinner).
//!
//! Each knob is one system call that may be refused: as a normal user,
//! SCHED_FIFO and `mlockall` fail (no `CAP_SYS_NICE`, an 8 MB memlock limit),
//! and a container may restrict the CPUs. Every function returns a
//! `Result`; the caller prints a warning and carries on without the knob
//! ([`RtError::is_not_permitted`] tells a refusal from a real error). None
//! of them aborts.
//!
//! What each buys on the project's 2-vCPU VM (see `iceoryx2-notes.md`):
//! timer slack 1 ns removes ~50 µs of deliberate lateness from every
//! SCHED_OTHER wake-up; pinning the three processes of one loop to the same
//! vCPU avoids the ~23 µs (and millisecond-tail) cost of waking an idle
//! vCPU; SCHED_FIFO helps only when pinned, with priorities rising along the
//! chain; `mlockall` avoids page faults in the loop. A benchmark must say
//! which it used.
//!
//! All functions act on the *calling thread* where Linux makes the
//! distinction (affinity, scheduling policy, timer slack); call them from
//! the thread that runs the loop, before spawning helpers that should not
//! inherit them.

use std::collections::BTreeSet;
use std::fmt;

/// Highest CPU number accepted (the size of the kernel's default `cpu_set_t`, minus one).
pub const MAX_CPU: usize = 1023;

/// A real-time knob could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// The OS refused or failed the call.
    #[error("{what} failed: {error}{hint}", hint = if is_permission(error) { " (not permitted for this user; continuing without it)" } else { "" })]
    Os {
        /// What was attempted, e.g. `"sched_setscheduler(SCHED_FIFO, 80)"`.
        what: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// An argument was out of range before any call was made.
    #[error("{what}: {reason}")]
    InvalidArgument {
        /// What was attempted.
        what: String,
        /// Why the argument is not acceptable.
        reason: String,
    },
}

fn is_permission(e: &std::io::Error) -> bool {
    // EPERM for SCHED_FIFO, ENOMEM/EAGAIN for mlockall over RLIMIT_MEMLOCK.
    matches!(
        e.raw_os_error(),
        Some(libc::EPERM) | Some(libc::EACCES) | Some(libc::ENOMEM) | Some(libc::EAGAIN)
    )
}

impl RtError {
    /// True when the OS refused for lack of privilege or limits (the normal
    /// case for an unprivileged user): warn and continue.
    pub fn is_not_permitted(&self) -> bool {
        match self {
            RtError::Os { error, .. } => is_permission(error),
            RtError::InvalidArgument { .. } => false,
        }
    }
}

fn last_os_error(what: String) -> RtError {
    RtError::Os { what, error: std::io::Error::last_os_error() }
}

/// Sets the calling thread's timer slack to `ns` nanoseconds
/// (`prctl(PR_SET_TIMERSLACK)`). `1` is the smallest (0 would mean "reset
/// to the default of 50 µs", so 0 is rejected). Always permitted.
pub fn set_timer_slack_ns(ns: u64) -> Result<(), RtError> {
    let what = format!("prctl(PR_SET_TIMERSLACK, {ns})");
    if ns == 0 {
        return Err(RtError::InvalidArgument {
            what,
            reason: "0 resets the slack to the default; use 1".into(),
        });
    }
    // SAFETY: PR_SET_TIMERSLACK takes an unsigned long and no pointers.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(last_os_error(what));
    }
    Ok(())
}

/// The calling thread's timer slack in nanoseconds (`prctl(PR_GET_TIMERSLACK)`).
pub fn timer_slack_ns() -> Result<u64, RtError> {
    // SAFETY: PR_GET_TIMERSLACK takes no pointers and returns the slack.
    let rc = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    if rc < 0 {
        return Err(last_os_error("prctl(PR_GET_TIMERSLACK)".into()));
    }
    Ok(rc as u64)
}

/// Pins the calling thread to `cpus` (`sched_setaffinity`). Fails if the list
/// is empty, a CPU number exceeds [`MAX_CPU`], or none of them is allowed.
pub fn pin_current_thread(cpus: &[usize]) -> Result<(), RtError> {
    let what = format!("sched_setaffinity({cpus:?})");
    if cpus.is_empty() {
        return Err(RtError::InvalidArgument { what, reason: "no CPU given".into() });
    }
    if let Some(&c) = cpus.iter().find(|&&c| c > MAX_CPU) {
        return Err(RtError::InvalidArgument { what, reason: format!("CPU {c} exceeds {MAX_CPU}") });
    }
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        // SAFETY: c <= MAX_CPU < CPU_SETSIZE, checked above.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: pid 0 is the calling thread; `set` is a valid cpu_set_t of the given size.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc != 0 {
        return Err(last_os_error(what));
    }
    Ok(())
}

/// The CPUs the calling thread may run on (`sched_getaffinity`), ascending.
pub fn current_affinity() -> Result<Vec<usize>, RtError> {
    // SAFETY: cpu_set_t is plain data; zeroed is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: pid 0 is the calling thread; `set` is a valid out-pointer of the given size.
    let rc = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Err(last_os_error("sched_getaffinity".into()));
    }
    // SAFETY: reading bits of a valid cpu_set_t; c < CPU_SETSIZE.
    Ok((0..=MAX_CPU).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect())
}

/// Switches the calling thread to SCHED_FIFO with priority `prio` (1..=99).
///
/// Needs `CAP_SYS_NICE` (root); as a normal user this returns an error for
/// which [`RtError::is_not_permitted`] is true. Without pinning SCHED_FIFO
/// made latency *worse* on the project's VM; give priorities that rise along
/// the chain (plant < detector < controller) so that each notify hands over
/// the CPU at once.
pub fn set_fifo_priority(prio: i32) -> Result<(), RtError> {
    let what = format!("sched_setscheduler(SCHED_FIFO, {prio})");
    // SAFETY: plain queries without pointers.
    let (lo, hi) = unsafe {
        (libc::sched_get_priority_min(libc::SCHED_FIFO), libc::sched_get_priority_max(libc::SCHED_FIFO))
    };
    if prio < lo || prio > hi {
        return Err(RtError::InvalidArgument { what, reason: format!("priority must be in {lo}..={hi}") });
    }
    let param = libc::sched_param { sched_priority: prio };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(last_os_error(what));
    }
    Ok(())
}

/// Whether this process may run threads SCHED_FIFO at `prio`: asks for it
/// on a short-lived thread of its own, so the caller's policy is untouched.
pub fn fifo_permitted(prio: i32) -> Result<(), RtError> {
    std::thread::Builder::new()
        .name("fifo-probe".into())
        .spawn(move || set_fifo_priority(prio))
        .map_err(|e| RtError::InvalidArgument {
            what: "spawning a probe thread".into(),
            reason: e.to_string(),
        })?
        .join()
        .unwrap_or_else(|_| {
            Err(RtError::InvalidArgument {
                what: "the SCHED_FIFO probe".into(),
                reason: "it panicked".into(),
            })
        })
}

/// Locks all current and future pages of the process in RAM
/// (`mlockall(MCL_CURRENT | MCL_FUTURE)`), so that the loop takes no page
/// faults. Fails as a normal user beyond the memlock limit (8 MB here).
/// Call it after the IPC ports exist, so their shared memory is locked too
/// (MCL_FUTURE covers later mappings either way).
pub fn lock_memory() -> Result<(), RtError> {
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(last_os_error("mlockall(MCL_CURRENT | MCL_FUTURE)".into()));
    }
    Ok(())
}

/// Whether senders yield the CPU as soon as a message is visible to its
/// receivers ([`set_yield_on_send`]).
static YIELD_ON_SEND: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes the senders of this process yield the CPU as soon as a message is
/// visible to its receivers (iceoryx2: between the sample's send and the
/// notifier's system call; Unix sockets and in-process channels: right
/// after the send), for receivers that poll on the sender's core
/// (`--wait predictive`): they take the message before the sender goes on.
pub fn set_yield_on_send(on: bool) {
    YIELD_ON_SEND.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// See [`set_yield_on_send`].
#[inline]
pub fn yield_on_send() -> bool {
    YIELD_ON_SEND.load(std::sync::atomic::Ordering::Relaxed)
}

/// Whether a sender over `kind` gives up the CPU once after a send on the
/// loop that reached a receiver (`sched_yield`), so that on a shared core the
/// receiver it just woke runs before the sender's own bookkeeping and its way
/// back into its wait. Only between processes over iceoryx2 and Unix
/// sockets, where in a `bench loop` A/B (2026-12-24, same build, blocking
/// waits on one core) it made the loop p50 0.71× (iceoryx2) and 0.72× (Unix
/// sockets) every tick, 0.97× and 0.90× under the paper's rule; not between
/// threads (crossbeam's receivers spin and yield in their own back-off, and
/// there it made the loop 1.19× and 1.09× slower), not over Zenoh (its own
/// threads carry the message; not measured), and the caller skips it while
/// [`yield_on_send`] already yields (`--wait predictive`). Under SCHED_FIFO
/// with priorities rising along the chain the receiver preempts anyway and
/// the call returns at once.
/// `ETCOSIM_YIELD_AFTER_SEND=0` in the environment turns it off.
pub fn yield_after_send(kind: crate::TransportKind) -> bool {
    static OFF: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let off = *OFF.get_or_init(|| std::env::var_os("ETCOSIM_YIELD_AFTER_SEND").is_some_and(|v| v == "0"));
    !off && matches!(kind, crate::TransportKind::Iceoryx2 | crate::TransportKind::UnixSocket)
}

/// Gives the CPU to another runnable thread of the same priority
/// (`sched_yield`): what the plant does when it catches up after a stall, so
/// the detector on the same core takes what is queued.
#[inline]
pub fn yield_cpu() {
    // SAFETY: sched_yield has no preconditions.
    unsafe {
        libc::sched_yield();
    }
}

/// Puts the calling thread under SCHED_IDLE: the kernel runs it only when
/// nothing else wants its CPU and preempts it at once when something does.
/// Always permitted.
pub fn set_idle_scheduling() -> Result<(), RtError> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param.
    match unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } {
        0 => Ok(()),
        _ => Err(last_os_error("sched_setscheduler(SCHED_IDLE)".into())),
    }
}

/// A SCHED_IDLE thread spinning on one CPU so that it never idles (a
/// wake-from-idle is what it saves the loop). Bounded: it stops when told or
/// dropped, and on its own after `max`.
#[derive(Debug)]
pub struct AwakeSpinner {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<u64>>,
}

impl AwakeSpinner {
    /// Starts the spinner pinned to `cpu`; fails if it cannot be pinned or
    /// put under SCHED_IDLE (it then never spins).
    pub fn start(cpu: usize, max: std::time::Duration) -> Result<Self, RtError> {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let setup = pin_current_thread(&[cpu]).and_then(|()| set_idle_scheduling());
            let ok = setup.is_ok();
            let _ = ready_tx.send(setup);
            if !ok {
                return 0;
            }
            let cpu0 = thread_cpu_ns();
            let end = crate::clock::now_ns() + max.as_nanos() as u64;
            let mut n = 0u64;
            while !flag.load(Ordering::Relaxed) {
                std::hint::spin_loop();
                n += 1;
                if n.is_multiple_of(4096) && crate::clock::now_ns() > end {
                    break;
                }
            }
            thread_cpu_ns().saturating_sub(cpu0)
        });
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(AwakeSpinner { stop, handle: Some(handle) }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err(RtError::InvalidArgument {
                what: format!("keeping CPU {cpu} awake"),
                reason: "the spinner thread died".into(),
            }),
        }
    }

    /// Stops the spinner; returns its CPU time in ns.
    pub fn stop(mut self) -> u64 {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.handle.take().and_then(|h| h.join().ok()).unwrap_or(0)
    }
}

impl Drop for AwakeSpinner {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// CPU time of the calling thread in ns (CLOCK_THREAD_CPUTIME_ID).
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; the clock always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec.max(0) as u64 * 1_000_000_000 + ts.tv_nsec.max(0) as u64
}

/// Where Linux takes PM QoS CPU-latency requests.
pub const CPU_LATENCY_QOS: &str = "/dev/cpu_dma_latency";

/// A PM QoS CPU-latency request of 0 µs, in force while this value lives
/// (the kernel drops it when the file closes, also when the process is
/// killed). With it the cpuidle governor picks the polling idle state on
/// every CPU of the machine, so a wake-up no longer pays for leaving a halted
/// (virtual) CPU: what cyclictest does unless told `--laptop`. The price is
/// that idle CPUs spin; that time is idle time to this machine and shows in
/// no process's CPU share, but a hypervisor sees busy vCPUs. Root only
/// (the device is mode 600).
#[derive(Debug)]
pub struct PollIdle {
    _request: std::fs::File,
}

impl PollIdle {
    /// Opens [`CPU_LATENCY_QOS`] and asks for 0 µs.
    pub fn hold() -> Result<PollIdle, RtError> {
        use std::io::Write;
        let what = || format!("requesting 0 µs CPU latency through {CPU_LATENCY_QOS}");
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_LATENCY_QOS)
            .map_err(|error| RtError::Os { what: what(), error })?;
        // The kernel takes a binary s32 in µs (or a hex string).
        f.write_all(&0i32.to_ne_bytes()).map_err(|error| RtError::Os { what: what(), error })?;
        Ok(PollIdle { _request: f })
    }
}

/// A `--pin` value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PinSpec {
    /// `"same"`: all processes of the loop on one and the same core (the
    /// fastest placement on the project's VM). [`PinSpec::resolve`] picks the
    /// first CPU the process may use.
    Same,
    /// An explicit CPU set, ascending and without duplicates, from `"0"`,
    /// `"0,1"`, `"0-1"` or a mix such as `"0-2,5"`.
    Cpus(Vec<usize>),
}

/// A `--pin` value could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "invalid --pin value {value:?}: {reason} (expected \"same\", a CPU such as \"0\", a list \"0,1\" or a range \"0-1\")"
)]
pub struct PinParseError {
    /// The rejected value.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl PinSpec {
    /// Parses a `--pin` value: `"same"`, `"0"`, `"0,1"`, `"0-1"`, `"0-2,5"`.
    pub fn parse(value: &str) -> Result<Self, PinParseError> {
        let err = |reason: String| PinParseError { value: value.to_owned(), reason };
        let v = value.trim();
        if v.eq_ignore_ascii_case("same") {
            return Ok(PinSpec::Same);
        }
        if v.is_empty() {
            return Err(err("it is empty".into()));
        }
        let cpu = |s: &str| -> Result<usize, PinParseError> {
            let s = s.trim();
            let c: usize = s.parse().map_err(|_| err(format!("{s:?} is not a CPU number")))?;
            if c > MAX_CPU {
                return Err(err(format!("CPU {c} exceeds {MAX_CPU}")));
            }
            Ok(c)
        };
        let mut set = BTreeSet::new();
        for part in v.split(',') {
            match part.split_once('-') {
                Some((a, b)) => {
                    let (a, b) = (cpu(a)?, cpu(b)?);
                    if a > b {
                        return Err(err(format!("range {a}-{b} is reversed")));
                    }
                    set.extend(a..=b);
                }
                None => {
                    set.insert(cpu(part)?);
                }
            }
        }
        Ok(PinSpec::Cpus(set.into_iter().collect()))
    }

    /// The CPU set to pin to: [`PinSpec::Same`] becomes the first CPU in
    /// `allowed` (the process's affinity, see [`current_affinity`]); an
    /// explicit set is checked against `allowed`.
    pub fn resolve(&self, allowed: &[usize]) -> Result<Vec<usize>, PinParseError> {
        match self {
            PinSpec::Same => allowed.first().map(|&c| vec![c]).ok_or_else(|| PinParseError {
                value: "same".into(),
                reason: "the process may run on no CPU at all".into(),
            }),
            PinSpec::Cpus(cpus) => match cpus.iter().find(|c| !allowed.contains(c)) {
                Some(c) => Err(PinParseError {
                    value: self.to_string(),
                    reason: format!("CPU {c} is not available (allowed: {allowed:?})"),
                }),
                None => Ok(cpus.clone()),
            },
        }
    }
}

impl fmt::Display for PinSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PinSpec::Same => f.write_str("same"),
            PinSpec::Cpus(cpus) => {
                let parts: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
                f.write_str(&parts.join(","))
            }
        }
    }
}

impl std::str::FromStr for PinSpec {
    type Err = PinParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pin_values_parse() {
        assert_eq!(PinSpec::parse("same").unwrap(), PinSpec::Same);
        assert_eq!(PinSpec::parse("0").unwrap(), PinSpec::Cpus(vec![0]));
        assert_eq!(PinSpec::parse("0,1").unwrap(), PinSpec::Cpus(vec![0, 1]));
        assert_eq!(PinSpec::parse("0-1").unwrap(), PinSpec::Cpus(vec![0, 1]));
        assert_eq!(PinSpec::parse("1,0,1").unwrap(), PinSpec::Cpus(vec![0, 1]));
        assert_eq!(PinSpec::parse(" 0-2, 5 ").unwrap(), PinSpec::Cpus(vec![0, 1, 2, 5]));
        assert_eq!(PinSpec::parse("0-2,5").unwrap().to_string(), "0,1,2,5");
        for bad in ["", "x", "-1", "1-", "2-1", "0,,1", "1024", "0;1", "1.5"] {
            let e = PinSpec::parse(bad).unwrap_err();
            assert!(e.to_string().contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn pin_specs_resolve_against_the_allowed_cpus() {
        assert_eq!(PinSpec::Same.resolve(&[2, 3]).unwrap(), vec![2]);
        assert!(PinSpec::Same.resolve(&[]).is_err());
        assert_eq!(PinSpec::Cpus(vec![1]).resolve(&[0, 1]).unwrap(), vec![1]);
        let e = PinSpec::Cpus(vec![7]).resolve(&[0, 1]).unwrap_err();
        assert!(e.reason.contains("CPU 7"), "{e}");
    }

    #[test]
    fn knobs_apply_or_fail_without_aborting() {
        // Timer slack is always permitted.
        let before = timer_slack_ns().unwrap();
        set_timer_slack_ns(1).unwrap();
        assert_eq!(timer_slack_ns().unwrap(), 1);
        set_timer_slack_ns(before.max(1)).unwrap();
        assert!(set_timer_slack_ns(0).is_err());
        // Affinity: pinning to the current set is a no-op that must succeed.
        let cpus = current_affinity().unwrap();
        assert!(!cpus.is_empty());
        pin_current_thread(&cpus).unwrap();
        assert!(pin_current_thread(&[]).is_err());
        assert!(pin_current_thread(&[MAX_CPU + 1]).is_err());
        // Out-of-range priority is rejected before any system call.
        let e = set_fifo_priority(0).unwrap_err();
        assert!(!e.is_not_permitted(), "{e}");
        assert!(set_fifo_priority(100).is_err());
        // A valid priority either applies (root) or is refused; never a panic. A
        // helper thread takes it so the test thread keeps its policy.
        let r = std::thread::spawn(|| set_fifo_priority(10)).join().unwrap();
        if let Err(e) = r {
            assert!(e.is_not_permitted(), "{e}");
        }
    }

    /// How often every CPU has entered its polling idle state, if the cpuidle
    /// driver has one (state0 named POLL).
    fn poll_idle_entries() -> Option<u64> {
        let mut total = None;
        for cpu in current_affinity().ok()? {
            let dir = format!("/sys/devices/system/cpu/cpu{cpu}/cpuidle/state0");
            if std::fs::read_to_string(format!("{dir}/name")).ok()?.trim() != "POLL" {
                return None;
            }
            let n: u64 = std::fs::read_to_string(format!("{dir}/usage")).ok()?.trim().parse().ok()?;
            total = Some(total.unwrap_or(0) + n);
        }
        total
    }

    #[test]
    fn holding_the_poll_idle_request_makes_idle_cpus_poll() {
        let held = match PollIdle::hold() {
            Ok(h) => h,
            Err(e) => {
                // Not root: refused with a message naming the device, and nothing else to check.
                assert!(e.is_not_permitted() && e.to_string().contains(CPU_LATENCY_QOS), "{e}");
                return;
            }
        };
        let Some(before) = poll_idle_entries() else { return };
        // Some CPU idles within two seconds even with other tests running; while
        // the request is held it polls instead of halting.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        let mut after = before;
        while after == before && std::time::Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(20));
            after = poll_idle_entries().unwrap_or(before);
        }
        drop(held);
        assert!(after > before, "no CPU entered the polling idle state while the request was held");
    }
}
