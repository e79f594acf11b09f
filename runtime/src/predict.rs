//! When the next message of the loop is due, for `--wait predictive`:
//! [`ArrivalPredictor`] is pure bookkeeping with no clock of its own (the
//! caller passes instants in); [`Poller`] puts it to work on a receiver.
//!
//! The plant's ticks sit on a deadline grid of a known period, and every
//! message of the loop carries the tick it belongs to and when its sender
//! published it. A message of tick `k` published at `sent` has the offset
//! `sent − k·period` (the send stamp, not the receive time: a message that
//! woke a blocked receiver was taken late by the wake-up, and a floor
//! learnt from that would keep the window after the message for ever); the
//! earliest offset seen is when messages of this channel can first arrive
//! after their tick's deadline (the plant's timer and its work before the
//! publish, the hops before this one). [`ArrivalPredictor`] keeps that
//! floor, creeping up slowly so that it follows a grid that moved (a
//! restarted plant resumes on its predecessor's grid, so in practice it
//! does not), and aims a [`PollWindow`] at the next tick: from the floor
//! minus the lead to the floor plus the window. The lead follows the 90th
//! percentile of this process's own timer lateness, measured at every
//! window it opened; lead and window are at most a quarter of the tick.
//!
//! A window that ends with its message costs only the wait for it; one that
//! passes empty costs its whole length. Where messages are rare (events, and
//! the plant's replies to them) most windows pass empty, so there the window
//! is learnt: [`Reach`] keeps how far past its earliest instant each recent
//! message came, and the window ends a margin after the upper quartile of
//! the last [`REACH_SAMPLES`] (within the configured length). The quartile,
//! not a high percentile: under SCHED_OTHER one reply in ten or more comes
//! later than 50 µs (a wake-up or preemption on its way), past any window
//! short enough to be cheap; waiting for those by polling would cost every
//! quiet tick the longest window.

use crate::config::{Mode, ProcessConfig};
use etcosim_core::report::PollFigures;
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{IpcError, Payload, PollWindow, Receiver, WaitResult, WaitStrategy, WindowOutcome};

/// How much the floor rises per message when nothing earlier comes, as a
/// fraction of the period (10⁻⁴: 100 ns a tick at 1 kHz; a grid shift of a
/// whole period is followed in 10 000 ticks).
const CREEP: f64 = 1e-4;
/// The lead before the first measurement: 30 µs (SCHED_OTHER wake-ups with
/// a 1 ns timer slack on the project's VM, `iceoryx2-notes.md`).
pub const INITIAL_LEAD_NS: f64 = 30_000.0;
/// The lead never drops below 2 µs: the poll starts a little before the
/// earliest arrival even on a timer that wakes on time.
pub const MIN_LEAD_NS: f64 = 2_000.0;
/// Nor rises above 200 µs: a timer that late (a stalled vCPU) is not planned for.
pub const MAX_LEAD_NS: f64 = 200_000.0;
/// The lead tracks this quantile of the measured lateness: a window opened
/// a little late still catches a message that comes after its earliest.
const LEAD_QUANTILE: f64 = 0.9;
/// Step of the quantile estimate per measurement, ns.
const LEAD_STEP_NS: f64 = 500.0;
/// The share of wall-clock time a process may spend polling, over the run:
/// 10 % of a core (issue 15's bound for a whole process). An idle machine
/// needs 2–5 %; on a busy one timer lateness widens the leads, so without a
/// budget three pollers would take a large share of the cores they share
/// with the load that made them late.
pub const POLL_SHARE: f64 = 0.10;
/// The most credit the budget saves up, ns of polling (100 ms of wall time at
/// [`POLL_SHARE`]): a quiet stretch does not buy a long burst of polls.
const MAX_CREDIT_NS: f64 = 10_000_000.0;

/// How many recent messages a learnt window is read from.
pub const REACH_SAMPLES: usize = 32;
/// Messages seen before a window is learnt (until then: the configured length).
pub const MIN_REACH_SAMPLES: usize = 8;
/// Windows polled before the share of empty ones is judged.
const MIN_JUDGED_WINDOWS: u64 = 20;
/// A learnt window is never shorter than 5 µs.
pub const MIN_LEARNT_WINDOW_NS: u64 = 5_000;
/// Nor closer than 2 µs to the reach it covers.
pub const REACH_MARGIN_NS: u64 = 2_000;

/// How far past their earliest instant the last [`REACH_SAMPLES`] messages
/// of a channel came (ns; from the sender's stamp, so a message caught late
/// by a block counts with its true reach, and a window that was too short
/// grows again). Pure bookkeeping: the caller passes the reaches in.
#[derive(Clone, Debug, Default)]
pub struct Reach {
    recent: [u32; REACH_SAMPLES],
    len: usize,
    next: usize,
}

impl Reach {
    /// One message came `reach_ns` after its earliest instant.
    #[inline]
    pub fn observe(&mut self, reach_ns: f64) {
        self.recent[self.next] = reach_ns.clamp(0.0, f64::from(u32::MAX)) as u32;
        self.next = (self.next + 1) % REACH_SAMPLES;
        self.len = (self.len + 1).min(REACH_SAMPLES);
    }

    /// The upper quartile of the recent reaches (three in four recent
    /// messages came within it), once [`MIN_REACH_SAMPLES`] were seen.
    pub fn upper_quartile_ns(&self) -> Option<u64> {
        if self.len < MIN_REACH_SAMPLES {
            return None;
        }
        let mut recent = self.recent;
        let recent = &mut recent[..self.len];
        let rank = (self.len * 3).div_ceil(4) - 1;
        Some(u64::from(*recent.select_nth_unstable(rank).1))
    }

    /// The window that covers it: a quarter more plus [`REACH_MARGIN_NS`],
    /// within [[`MIN_LEARNT_WINDOW_NS`], `longest_ns`].
    pub fn window_ns(&self, longest_ns: u64) -> Option<u64> {
        let high = self.upper_quartile_ns()?;
        Some((high + high / 4 + REACH_MARGIN_NS).clamp(MIN_LEARNT_WINDOW_NS.min(longest_ns), longest_ns))
    }
}

/// A token bucket for polling time: it earns [`POLL_SHARE`] of the wall time
/// that passes and pays what each window polled; a window is opened only
/// while it has credit for one. Pure bookkeeping: the caller passes instants.
#[derive(Clone, Debug)]
pub struct PollBudget {
    credit_ns: f64,
    last_ns: Option<u64>,
}

impl Default for PollBudget {
    fn default() -> Self {
        PollBudget { credit_ns: MAX_CREDIT_NS, last_ns: None }
    }
}

impl PollBudget {
    /// Whether a window of up to `window_ns` may be polled at `now_ns`.
    pub fn allows(&mut self, now_ns: u64, window_ns: f64) -> bool {
        if let Some(last) = self.last_ns {
            self.credit_ns =
                (self.credit_ns + POLL_SHARE * now_ns.saturating_sub(last) as f64).min(MAX_CREDIT_NS);
        }
        self.last_ns = Some(now_ns);
        self.credit_ns >= window_ns
    }

    /// A window polled for `polled_ns`.
    pub fn spend(&mut self, polled_ns: u64) {
        self.credit_ns -= polled_ns as f64;
    }
}

/// The floor of a channel's arrival offsets on the plant's grid, and the
/// lateness of this process's timer: where to poll for the next message.
#[derive(Clone, Debug)]
pub struct ArrivalPredictor {
    period_ns: f64,
    /// The earliest arrival offset after a tick's deadline (ns), if seen.
    floor_ns: Option<f64>,
    /// An estimate of the [`LEAD_QUANTILE`] of the measured wake-up lateness (ns).
    late_ns: f64,
    /// Ticks of the last message seen.
    last_tick: Option<u64>,
}

impl ArrivalPredictor {
    /// A predictor for a grid of `period_ns` (the plant's tick, in wall ns).
    pub fn new(period_ns: f64) -> Self {
        ArrivalPredictor { period_ns, floor_ns: None, late_ns: INITIAL_LEAD_NS, last_tick: None }
    }

    /// A message of tick `tick` was sent at `sent_ns`; returns how far past
    /// the floor (after this message moved it) it came.
    pub fn observe(&mut self, tick: u64, sent_ns: u64) -> f64 {
        let offset = sent_ns as f64 - tick as f64 * self.period_ns;
        let floor = match self.floor_ns {
            Some(f) => (f + CREEP * self.period_ns).min(offset),
            None => offset,
        };
        self.floor_ns = Some(floor);
        self.last_tick = Some(self.last_tick.map_or(tick, |t| t.max(tick)));
        offset - floor
    }

    /// The block before a window ended by its timer `late_ns` after the
    /// window was due to open. (A stochastic quantile estimate: up by nine
    /// steps when later than the estimate, down by one otherwise.)
    pub fn woke_late(&mut self, late_ns: u64) {
        if late_ns as f64 > self.late_ns {
            self.late_ns += LEAD_STEP_NS * LEAD_QUANTILE / (1.0 - LEAD_QUANTILE);
        } else {
            self.late_ns -= LEAD_STEP_NS;
        }
        self.late_ns = self.late_ns.clamp(MIN_LEAD_NS, MAX_LEAD_NS);
    }

    /// How long before the earliest arrival a window opens now (at most a
    /// quarter of the period: at high rates a window must leave the
    /// process most of the tick).
    pub fn lead_ns(&self) -> f64 {
        self.late_ns.clamp(MIN_LEAD_NS, MAX_LEAD_NS).min(self.period_ns / 4.0)
    }

    /// The earliest arrival offset after a tick's deadline, once a message was seen.
    pub fn floor_ns(&self) -> Option<f64> {
        self.floor_ns
    }

    /// The window for the first tick after the last one seen whose window
    /// has not closed at `now_ns`: from its earliest arrival minus the lead
    /// to `window_ns` after that arrival. `None` until a message was seen.
    pub fn next_window(&self, now_ns: u64, window_ns: u64) -> Option<PollWindow> {
        let floor = self.floor_ns?;
        let next = self.last_tick? + 1;
        let due = |k: u64| floor + k as f64 * self.period_ns;
        // The first tick whose window is still open (the caller may be late).
        let closes = |k: u64| due(k) + window_ns as f64;
        let mut k = next;
        if closes(k) <= now_ns as f64 {
            k = (((now_ns as f64 - window_ns as f64 - floor) / self.period_ns).floor() as u64 + 1).max(next);
            while closes(k) <= now_ns as f64 {
                k += 1;
            }
        }
        let at = due(k);
        let from = (at - self.lead_ns()).max(0.0) as u64;
        Some(PollWindow { from_ns: from, until_ns: (at + window_ns as f64) as u64 })
    }
}

/// Whether this process waits predictively (set by [`Poller::for_config`]).
static ACTIVE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether this process runs `--wait predictive` in realtime. Its senders
/// then yield the CPU as soon as a message is visible
/// ([`etcosim_ipc::rt::set_yield_on_send`]), so that a receiver polling on
/// the same core takes it before the sender goes on with its records.
#[inline]
pub fn active() -> bool {
    ACTIVE.load(std::sync::atomic::Ordering::Relaxed)
}

/// The predictive wait of one input of a process: the predictor, the
/// window length and what the windows cost.
#[derive(Clone, Debug)]
pub struct Poller {
    predictor: ArrivalPredictor,
    /// The configured window (cut to a quarter of the period): the longest.
    window_ns: u64,
    reach: Reach,
    windows: u64,
    hits: u64,
    polled_ns: u64,
    budget: PollBudget,
    over_budget: u64,
}

impl Poller {
    /// A poller when the process runs `--wait predictive` in realtime (in
    /// lockstep there is no grid to aim at: it blocks).
    pub fn for_config(config: &ProcessConfig) -> Option<Poller> {
        let window_ns = config.wait.predictive_window_ns()?;
        if config.mode != Mode::Realtime {
            return None;
        }
        let t = &config.scenario.timing;
        ACTIVE.store(true, std::sync::atomic::Ordering::Relaxed);
        etcosim_ipc::rt::set_yield_on_send(true);
        Some(Poller::new(t.h() * 1e9 / t.realtime_factor, window_ns))
    }

    /// A poller on a grid of `period_ns` with windows `window_ns` long after
    /// the due instant, cut to a quarter of the period (at 20 kHz a 50 µs
    /// window would be the whole tick: the plant would never sleep, and
    /// under SCHED_FIFO the kernel's throttling would stall it for tens of ms).
    pub fn new(period_ns: f64, window_ns: u64) -> Self {
        let window_ns = window_ns.min((period_ns / 4.0) as u64).max(1);
        Poller {
            predictor: ArrivalPredictor::new(period_ns),
            window_ns,
            reach: Reach::default(),
            windows: 0,
            hits: 0,
            polled_ns: 0,
            budget: PollBudget::default(),
            over_budget: 0,
        }
    }

    /// A message of tick `tick` was sent at `sent_ns`.
    #[inline]
    pub fn observe(&mut self, tick: u64, sent_ns: u64) {
        let reach = self.predictor.observe(tick, sent_ns);
        self.reach.observe(reach);
    }

    /// A reply to a message this process published at `published_ns` was
    /// sent at `sent_ns` (the plant's windows open at its own publish).
    #[inline]
    pub fn observe_reply(&mut self, published_ns: u64, sent_ns: u64) {
        self.reach.observe(sent_ns.saturating_sub(published_ns) as f64);
    }

    /// The window's length after the due instant, ns: the configured one
    /// while most windows end with their message, the learnt one (see the
    /// module docs) once most pass empty.
    pub fn window_ns(&self) -> u64 {
        let mostly_empty = self.windows >= MIN_JUDGED_WINDOWS && self.hits * 2 < self.windows;
        // The quartile costs a copy and a selection: only where it is used.
        if !mostly_empty {
            return self.window_ns;
        }
        self.reach.window_ns(self.window_ns).unwrap_or(self.window_ns)
    }

    /// Waits for the next message until `deadline_ns`, or until the end of
    /// the window aimed at the next tick once a message was seen (blocking
    /// before it). Returns the result and whether a window passed empty
    /// (a quiet tick: the caller waits again for the next one).
    pub fn wait<M: Payload, R: Receiver<M>>(
        &mut self,
        rx: &mut R,
        deadline_ns: Option<u64>,
    ) -> Result<(WaitResult, bool), IpcError> {
        let Some(w) = self.predictor.next_window(now_ns(), self.window_ns()) else {
            return Ok((rx.wait(deadline_ns, WaitStrategy::Block)?, false));
        };
        if deadline_ns.is_some_and(|d| d <= w.from_ns) {
            return Ok((rx.wait(deadline_ns, WaitStrategy::Block)?, false));
        }
        let until = deadline_ns.map_or(w.until_ns, |d| d.min(w.until_ns));
        let result = self.wait_in(rx, w, Some(until))?;
        let empty = result == WaitResult::DeadlinePassed && until == w.until_ns;
        Ok((result, empty))
    }

    /// Waits polling in `window` (a window the caller aimed itself, e.g. the
    /// plant's right after its publish), counting what it cost.
    pub fn wait_in<M: Payload, R: Receiver<M>>(
        &mut self,
        rx: &mut R,
        window: PollWindow,
        deadline_ns: Option<u64>,
    ) -> Result<WaitResult, IpcError> {
        // Out of budget (a busy machine): block through this window.
        let longest = window.until_ns.saturating_sub(window.from_ns) as f64;
        if !self.budget.allows(now_ns(), longest) {
            self.over_budget += 1;
            return rx.wait(deadline_ns, WaitStrategy::Block);
        }
        let (result, outcome): (WaitResult, WindowOutcome) = rx.wait_in_window(window, deadline_ns)?;
        if let Some(late) = outcome.woke_late_ns {
            self.predictor.woke_late(late);
        }
        if outcome.polled_ns > 0 || outcome.hit {
            self.windows += 1;
            self.hits += u64::from(outcome.hit);
            self.polled_ns += outcome.polled_ns;
        }
        self.budget.spend(outcome.polled_ns);
        Ok(result)
    }

    /// What the windows cost (the merge sets the percentage of the run's wall time).
    pub fn figures(&self) -> PollFigures {
        PollFigures {
            windows: self.windows,
            hits: self.hits,
            polled_s: self.polled_ns as f64 * 1e-9,
            polled_percent: 0.0,
            lead_ns: self.predictor.lead_ns(),
            over_budget: self.over_budget,
            window_ns: self.window_ns(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: f64 = 1_000_000.0;

    #[test]
    fn windows_and_leads_leave_three_quarters_of_a_tick() {
        // 20 kHz: a 50 µs period.
        let p = Poller::new(50_000.0, 50_000);
        assert_eq!(p.window_ns(), 12_500);
        let mut a = ArrivalPredictor::new(50_000.0);
        a.woke_late(100_000);
        assert_eq!(a.lead_ns(), 12_500.0);
        // 1 kHz: the window as asked.
        assert_eq!(Poller::new(P, 50_000).window_ns(), 50_000);
    }

    #[test]
    fn the_reach_is_the_upper_quartile_of_the_recent_messages() {
        let mut r = Reach::default();
        for _ in 0..MIN_REACH_SAMPLES - 1 {
            r.observe(10_000.0);
        }
        assert_eq!(r.upper_quartile_ns(), None, "too few messages to learn from");
        r.observe(300_000.0);
        // One late message in eight does not move it.
        assert_eq!(r.upper_quartile_ns(), Some(10_000));
        assert_eq!(r.window_ns(50_000), Some(10_000 + 2_500 + REACH_MARGIN_NS));
        // Late ones beyond a quarter of the recent ones do: the window
        // grows, up to the configured length.
        for _ in 0..3 {
            r.observe(200_000.0);
        }
        assert_eq!(r.upper_quartile_ns(), Some(200_000));
        assert_eq!(r.window_ns(50_000), Some(50_000));
        // Only the last 32 count: once the late ones are older, it shrinks again.
        for _ in 0..REACH_SAMPLES {
            r.observe(1_000.0);
        }
        assert_eq!(r.upper_quartile_ns(), Some(1_000));
        assert_eq!(r.window_ns(50_000), Some(MIN_LEARNT_WINDOW_NS));
        // 32 spread evenly over 1..=32 µs: the 24th smallest.
        for i in 1..=32 {
            r.observe(f64::from(i) * 1_000.0);
        }
        assert_eq!(r.upper_quartile_ns(), Some(24_000));
        // Negative reaches (a clock shift) count as none.
        r.observe(-5_000.0);
        assert_eq!(r.recent[(r.next + REACH_SAMPLES - 1) % REACH_SAMPLES], 0);
    }

    #[test]
    fn a_window_is_learnt_only_where_most_windows_pass_empty() {
        let mut p = Poller::new(P, 50_000);
        // Replies sent 9–16 µs after the publish, with a slow one.
        for i in 0..40u64 {
            p.observe_reply(1_000_000 * i, 1_000_000 * i + 9_000 + (i % 8) * 1_000);
        }
        p.observe_reply(50_000_000, 50_000_000 + 400_000);
        // The last 32: 9–16 µs four times each less one 16, and the slow one;
        // the 24th smallest is 15 µs.
        // Too few windows to judge, then most ending with their message:
        // an empty window is rare, so its length costs little; keep it.
        assert_eq!(p.window_ns(), 50_000);
        (p.windows, p.hits) = (100, 95);
        assert_eq!(p.window_ns(), 50_000);
        // Most pass empty (an event every 250 ticks): the learnt window.
        (p.windows, p.hits) = (1000, 4);
        assert_eq!(p.window_ns(), 15_000 + 3_750 + REACH_MARGIN_NS);
        assert_eq!(p.figures().window_ns, p.window_ns());
        // The grid's windows learn from the floor: arrivals 100–130 µs
        // after their tick's deadline reach 0–30 µs past it, and three in
        // four within 20 µs. (The floor creeps up 100 ns a tick between the
        // earliest ones.)
        let mut g = Poller::new(P, 50_000);
        for k in 0..40u64 {
            g.observe(k, k * 1_000_000 + 100_000 + (k % 4) * 10_000);
        }
        (g.windows, g.hits) = (1000, 40);
        let w = g.window_ns();
        assert!((19_500 + 4_875 + REACH_MARGIN_NS..=20_000 + 5_000 + REACH_MARGIN_NS).contains(&w), "{w}");
    }

    #[test]
    fn the_budget_allows_a_tenth_of_the_wall_time_in_the_long_run() {
        let mut b = PollBudget::default();
        // A poller that would poll 300 µs of every 1 ms tick for 10 s.
        let (mut polled, mut refused) = (0u64, 0u64);
        for k in 0..10_000u64 {
            if b.allows(k * 1_000_000, 300_000.0) {
                b.spend(300_000);
                polled += 300_000;
            } else {
                refused += 1;
            }
        }
        let share = polled as f64 / 10e9;
        // The saved-up credit (10 ms) on top of a tenth of the time.
        assert!((0.099..=0.102).contains(&share), "polled {share} of the time");
        assert!(refused > 6_000, "{refused}");
        // An idle machine's 30 µs windows are never refused.
        let mut b = PollBudget::default();
        assert!((0..10_000u64).all(|k| {
            let ok = b.allows(k * 1_000_000, 80_000.0);
            b.spend(30_000);
            ok
        }));
    }

    #[test]
    fn no_window_before_the_first_message() {
        let p = ArrivalPredictor::new(P);
        assert_eq!(p.next_window(0, 50_000), None);
        assert_eq!(p.floor_ns(), None);
    }

    #[test]
    fn the_window_opens_a_lead_before_the_earliest_arrival_of_the_next_tick() {
        let mut p = ArrivalPredictor::new(P);
        // Tick k arrives 120 µs after its deadline (grid origin 10 ms), then one 100 µs after.
        p.observe(3, 10_000_000 + 3 * 1_000_000 + 120_000);
        p.observe(4, 10_000_000 + 4 * 1_000_000 + 100_000);
        let floor = p.floor_ns().unwrap();
        assert!((floor - (10_000_000.0 + 100_000.0)).abs() < 1.0, "{floor}");
        let w = p.next_window(14_200_000, 50_000).unwrap();
        let due = 10_000_000 + 5 * 1_000_000 + 100_000;
        assert_eq!(w.from_ns, due - INITIAL_LEAD_NS as u64);
        assert_eq!(w.until_ns, due + 50_000);
    }

    #[test]
    fn the_floor_creeps_up_when_arrivals_come_later() {
        let mut p = ArrivalPredictor::new(P);
        p.observe(0, 100_000);
        for k in 1..=100 {
            p.observe(k, k * 1_000_000 + 300_000);
        }
        let floor = p.floor_ns().unwrap();
        // 100 messages × 100 ns of creep, never above the later arrivals.
        assert!((floor - (100_000.0 + 100.0 * 100.0)).abs() < 1.0, "{floor}");
        for k in 101..=10_000 {
            p.observe(k, k * 1_000_000 + 300_000);
        }
        assert!((p.floor_ns().unwrap() - 300_000.0).abs() < 1.0);
    }

    #[test]
    fn a_late_caller_gets_the_next_window_still_open() {
        let mut p = ArrivalPredictor::new(P);
        p.observe(0, 100_000);
        // Tick 1's window is [1.07 ms, 1.15 ms]; at 1.12 ms it is still open.
        let w = p.next_window(1_120_000, 50_000).unwrap();
        assert_eq!(w.until_ns, 1_150_000);
        // At 1.2 ms it has closed: tick 2's.
        let w = p.next_window(1_200_000, 50_000).unwrap();
        assert_eq!(w.until_ns, 2_150_000);
        // Far behind (a stall of 5 ticks): the first window after now.
        let w = p.next_window(6_500_000, 50_000).unwrap();
        assert_eq!(w.until_ns, 7_150_000);
        assert!(w.from_ns > 6_500_000);
    }

    #[test]
    fn the_lead_follows_the_90th_percentile_of_the_timer_and_is_bounded() {
        let mut p = ArrivalPredictor::new(P);
        assert_eq!(p.lead_ns(), INITIAL_LEAD_NS);
        // Lateness 10 µs 19 times in 20, 100 µs once: the 90th percentile is
        // 10 µs, and the estimate stays within a few steps of it.
        for i in 0..20_000 {
            p.woke_late(if i % 20 == 0 { 100_000 } else { 10_000 });
        }
        let lead = p.lead_ns();
        assert!((5_000.0..=20_000.0).contains(&lead), "{lead}");
        // Always 80 µs late: it climbs there.
        for _ in 0..2_000 {
            p.woke_late(80_000);
        }
        assert!((75_000.0..=85_000.0).contains(&p.lead_ns()), "{}", p.lead_ns());
        for _ in 0..20_000 {
            p.woke_late(10_000_000);
        }
        assert_eq!(p.lead_ns(), MAX_LEAD_NS);
        for _ in 0..20_000 {
            p.woke_late(0);
        }
        assert_eq!(p.lead_ns(), MIN_LEAD_NS);
    }
}
