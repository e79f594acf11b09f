//! CLOCK_MONOTONIC: reading it and sleeping to absolute deadlines.
//!
//! All stamps in the wire messages are CLOCK_MONOTONIC nanoseconds, which
//! every process on the machine shares, so a hop's latency is a subtraction.
//! Fixed-rate loops sleep to *absolute* deadlines with
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`: a late wake-up does
//! not shift the next deadline, so the loop never drifts. (iceoryx2's
//! `Node::wait` sleeps relative durations and drifts; its WaitSet rounds to
//! milliseconds — neither is a period clock.)
//!
//! The wake-up is late by the timer slack (50 µs by default for SCHED_OTHER;
//! see [`crate::rt::set_timer_slack_ns`]) plus scheduling latency; on this
//! VM the host adds millisecond stalls now and then. Callers count overruns;
//! this module does not hide them.

/// Reading or sleeping on CLOCK_MONOTONIC failed.
#[derive(Debug, thiserror::Error)]
pub enum ClockError {
    /// `clock_nanosleep` returned an error other than `EINTR`.
    #[error("clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) to {deadline_ns} ns failed: {error}")]
    Sleep {
        /// The absolute deadline asked for.
        deadline_ns: u64,
        /// The OS error.
        error: std::io::Error,
    },
}

/// Nanoseconds per second.
pub const NS_PER_SEC: u64 = 1_000_000_000;

/// CLOCK_MONOTONIC now, in nanoseconds (a vDSO call: no system call, ~20 ns).
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * NS_PER_SEC + ts.tv_nsec as u64
}

/// A nanosecond count as a `timespec`.
pub(crate) fn timespec_from_ns(ns: u64) -> libc::timespec {
    libc::timespec { tv_sec: (ns / NS_PER_SEC) as libc::time_t, tv_nsec: (ns % NS_PER_SEC) as libc::c_long }
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute), with
/// `clock_nanosleep(TIMER_ABSTIME)`; returns at once if it has passed.
///
/// A signal (`EINTR`) does not end the sleep early: the call sleeps again to
/// the same absolute deadline. Shutdown requests are deliberately *not*
/// honoured here: a period is at most a few milliseconds, the loop checks
/// [`crate::shutdown::shutdown_requested`] once per tick anyway, and a sleep
/// that may end early would make every caller re-check whether the deadline
/// really passed. For long waits that must end on shutdown, use a
/// receiver's `wait` with a deadline.
pub fn sleep_until_ns(deadline_ns: u64) -> Result<(), ClockError> {
    let ts = timespec_from_ns(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut())
        };
        match rc {
            0 => return Ok(()),
            libc::EINTR => continue,
            err => {
                return Err(ClockError::Sleep { deadline_ns, error: std::io::Error::from_raw_os_error(err) });
            }
        }
    }
}

/// Sleeps for `ns` nanoseconds from now (a convenience over [`sleep_until_ns`];
/// not for periodic loops, which must keep absolute deadlines).
pub fn sleep_ns(ns: u64) -> Result<(), ClockError> {
    sleep_until_ns(now_ns().saturating_add(ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_is_monotonic_and_sleep_reaches_the_deadline() {
        let a = now_ns();
        let b = now_ns();
        assert!(b >= a);
        let deadline = now_ns() + 2_000_000;
        sleep_until_ns(deadline).unwrap();
        let late = now_ns() - deadline;
        assert!(now_ns() >= deadline);
        // Only a hang fails here; wake-up lateness is measured by `bench loop`.
        assert!(late < 1_000_000_000, "woke {late} ns late");
        // A deadline in the past returns at once.
        let t0 = now_ns();
        sleep_until_ns(t0 - 1_000_000).unwrap();
        assert!(now_ns() - t0 < 1_000_000_000);
    }

    #[test]
    fn timespec_conversion_splits_seconds() {
        let ts = timespec_from_ns(3 * NS_PER_SEC + 7);
        assert_eq!((ts.tv_sec, ts.tv_nsec), (3, 7));
    }
}

/// This kernel's boot id (`/proc/sys/kernel/random/boot_id`), or an empty
/// string where it cannot be read. Two processes with the same boot id run
/// on one kernel and so read one CLOCK_MONOTONIC (unless a time namespace
/// shifts it, which a measured offset still shows).
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// One timed round trip to a peer's clock (all in ns of CLOCK_MONOTONIC),
/// see [`crate::Transport::probe_clock`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClockProbe {
    /// This process's clock when the probe left.
    pub sent_ns: u64,
    /// The peer's clock when it answered.
    pub peer_ns: u64,
    /// This process's clock when the answer came back.
    pub received_ns: u64,
    /// The peer's kernel boot id (the same on one host: one CLOCK_MONOTONIC).
    pub boot_id: String,
}
