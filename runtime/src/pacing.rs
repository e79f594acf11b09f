//! Pacing a loop on an absolute deadline grid: tick `k` is due at
//! `start + round(k · period)` on CLOCK_MONOTONIC, slept to with
//! `clock_nanosleep(TIMER_ABSTIME)`, so a late tick never shifts the ones
//! after it.
//!
//! The mechanism is the runtime's (any paced loop needs the same: the plant
//! today, a replay at recorded speed tomorrow); what happens inside a tick
//! (the plant splitting its step where an update arrived, or the lockstep
//! branch that has no clock) stays with the role.

use crate::latency::LatencyHistogram;
use etcosim_ipc::clock::{now_ns, sleep_until_ns};

/// A deadline grid: when each tick is due.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// When tick 0 is due (CLOCK_MONOTONIC ns).
    pub start_ns: u64,
    /// The period in ns.
    pub period_ns: f64,
}

impl Grid {
    /// When tick `k` is due.
    #[inline]
    pub fn deadline(&self, k: u64) -> u64 {
        self.start_ns + (k as f64 * self.period_ns).round() as u64
    }

    /// Where `t_ns` falls inside tick `k`, as a fraction of the period in [0, 1].
    #[inline]
    pub fn fraction_of_tick(&self, k: u64, t_ns: u64) -> f64 {
        (t_ns.saturating_sub(self.deadline(k)) as f64 / self.period_ns).clamp(0.0, 1.0)
    }
}

/// The deadline grid of a realtime loop and what keeping to it cost.
#[derive(Clone, Debug)]
pub struct Pacer {
    grid: Grid,
    lateness: LatencyHistogram,
    overruns: u64,
}

impl Pacer {
    /// A grid of `period_ns` starting at `start_ns` (see [`Pacer::start_at`]).
    pub fn new(start_ns: u64, period_ns: f64) -> Self {
        Pacer { grid: Grid { start_ns, period_ns }, lateness: LatencyHistogram::new(), overruns: 0 }
    }

    /// Moves the grid to start at `start_ns` (e.g. a resumed run's grid).
    pub fn start_at(&mut self, start_ns: u64) {
        self.grid.start_ns = start_ns;
    }

    /// The grid.
    #[inline]
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// Sleeps until tick `k` is due (not at all if it already is) and records
    /// how late the wake-up was. A wake-up after tick `k + 1`'s deadline is an
    /// overrun: counted, and the CPU is yielded once so that a peer on the
    /// same core takes what is queued before the loop catches up.
    #[inline]
    pub fn wait_for_tick(&mut self, k: u64) {
        self.wait_until(self.grid.deadline(k), self.grid.deadline(k + 1));
    }

    /// The same for a schedule that is not a grid (a replay at recorded
    /// speed): sleeps until `due_ns`, records the lateness, and counts an
    /// overrun when the wake-up came after `next_due_ns`.
    #[inline]
    pub fn wait_until(&mut self, due_ns: u64, next_due_ns: u64) {
        let mut woke = now_ns();
        if woke < due_ns {
            let _ = sleep_until_ns(due_ns);
            woke = now_ns();
        }
        self.lateness.record(woke.saturating_sub(due_ns).max(1));
        if woke > next_due_ns {
            self.overruns += 1;
            etcosim_ipc::rt::yield_cpu();
        }
    }

    /// Ticks that started after the next one was due.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Wake-up lateness (woke − deadline) of every paced tick, ns.
    pub fn lateness(&self) -> &LatencyHistogram {
        &self.lateness
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadlines_stay_on_the_grid() {
        let p = Grid { start_ns: 1_000, period_ns: 333.4 };
        assert_eq!((p.deadline(0), p.deadline(1), p.deadline(3)), (1_000, 1_333, 2_000));
        assert_eq!(p.fraction_of_tick(1, 1_333 + 167), 167.0 / 333.4);
        assert_eq!(p.fraction_of_tick(1, 900), 0.0, "before the tick: its start");
        assert_eq!(p.fraction_of_tick(1, 9_000), 1.0, "after it: its end");
    }

    #[test]
    fn a_paced_loop_waits_and_a_stalled_one_counts_overruns() {
        let period = 2_000_000.0;
        let mut p = Pacer::new(now_ns() + 1_000_000, period);
        for k in 0..3 {
            p.wait_for_tick(k);
            assert!(now_ns() >= p.grid().deadline(k), "tick {k} ran before it was due");
        }
        assert_eq!(p.lateness().len(), 3);
        // (A loaded machine may already have woken a tick too late.)
        let overruns = p.overruns();
        // Ten periods behind: the next tick runs at once and is an overrun.
        p.start_at(now_ns() - 10 * period as u64);
        p.wait_for_tick(1);
        assert_eq!(p.overruns(), overruns + 1);
        assert_eq!(p.lateness().len(), 4);
        // Its lateness is counted from its own deadline, nine periods back (a
        // wall-clock bound on "did not sleep" would fail on a loaded machine).
        assert!(p.lateness().inner().max() >= 9 * period as u64);
    }
}
