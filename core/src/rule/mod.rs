//! Triggering rules: when does the detector send a new sample?
//!
//! A rule is evaluated at each sample with the current time `t`, state `x`
//! and the last event ([`LastEvent`]: `t_i`, `x(t_i)` and its index `i`). The
//! measurement error is `e = x(t_i) − x(t)` (paper eq. (error)).
//!
//! A rule has up to two parts:
//! - a state condition, expressed as a *margin* that is negative while the
//!   rule is quiet and reaches zero when its inequality first holds (so the
//!   adaptive simulator can locate the crossing between steps);
//! - a *deadline*, an absolute time at which it fires whatever the state
//!   (the period `T` of the periodic rule, the maximum interval `Δ` of the
//!   discrete rule, paper eq. (2 time)).
//!
//! A rule never fires at the instant it was reset (`t > t_i` is required, as
//! in the paper's `inf{t > t_i | …}`), and a state condition never fires while
//! the error it looks at is exactly zero: when `x(t) = x(t_i)` there is nothing
//! new to send (this only matters at the origin, where `0 ≥ c·ψ(0) = 0`).

mod baseline;
mod paper;

pub use baseline::{Periodic, Relative};
pub use paper::{PaperDesign, PaperRule, Perturbation, PerturbationForm, discrete_weights};

use crate::State;

/// Two times closer than this (relative to `max(1, |t|)`) count as equal when a
/// deadline is checked, so that `k·h` on the tick grid meets `t_i + Δ`.
pub const TIME_EPS: f64 = 1e-9;

/// The most recent event: `t_i`, `x(t_i)` and its index `i` (`0` at `t_0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LastEvent {
    /// Time of the event, `t_i`.
    pub t: f64,
    /// Sampled state `x(t_i)`.
    pub x: State,
    /// Event index `i` (the initial sample at `t_0` is event 0).
    pub index: u64,
}

/// Componentwise bounds on the state over an interval of time:
/// `|x_j − centre_j| ≤ radius_j` for every entry `j`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateBounds {
    /// The centre of the box.
    pub centre: State,
    /// Its half-widths, `≥ 0`.
    pub radius: State,
}

/// A triggering rule, evaluated at each sample.
pub trait TriggerRule {
    /// The state condition's margin at `(t, x)`: `≥ 0` when the inequality holds.
    /// `None` for rules that have no state condition (periodic).
    fn margin(&self, t: f64, x: &State, last: &LastEvent) -> Option<f64>;

    /// Absolute time at which the rule fires regardless of the state, if any.
    fn deadline(&self, last: &LastEvent) -> Option<f64>;

    /// Whether the rule fires at `(t, x)`.
    #[inline]
    fn fires(&self, t: f64, x: &State, last: &LastEvent) -> bool {
        if t <= last.t {
            return false;
        }
        if let Some(d) = self.deadline(last)
            && deadline_reached(t, d)
        {
            return true;
        }
        matches!(self.margin(t, x, last), Some(m) if m >= 0.0)
    }
}

/// Whether time `t` has reached deadline `d` (within [`TIME_EPS`]).
#[inline]
pub fn deadline_reached(t: f64, d: f64) -> bool {
    t >= d - TIME_EPS * d.abs().max(1.0)
}

/// The built-in rules, dispatched statically.
#[derive(Clone, Debug, PartialEq)]
pub enum RuleModel {
    /// Every `T` seconds.
    Periodic(Periodic),
    /// Tabuada's relative threshold `|e| ≥ σ|x|`.
    Relative(Relative),
    /// One of the paper's rules (Section 3, 4.1 or 4.2).
    Paper(PaperRule),
}

impl RuleModel {
    /// Scenario name of the rule kind.
    pub fn kind(&self) -> &'static str {
        match self {
            RuleModel::Periodic(_) => "periodic",
            RuleModel::Relative(_) => "relative",
            RuleModel::Paper(p) => p.perturbation.kind(),
        }
    }

    /// Whether the paper's L2-gain guarantee applies to this rule.
    pub fn has_l2_guarantee(&self) -> bool {
        matches!(self, RuleModel::Paper(_))
    }
}

impl RuleModel {
    /// Whether the state condition certainly does not hold at any time in
    /// `span` and any state in `bounds` after `last`; `false` when the rule
    /// cannot tell (only the paper's rules bound their margins).
    #[inline(always)]
    pub fn quiet_over(&self, span: (f64, f64), bounds: &StateBounds, last: &LastEvent) -> bool {
        match self {
            RuleModel::Paper(r) => r.quiet_over(span, bounds, last),
            RuleModel::Periodic(_) | RuleModel::Relative(_) => false,
        }
    }

    /// Whether this rule's margin is at least `other`'s at every time, state
    /// and last event, so that where this rule is [quiet](Self::quiet_over)
    /// over a step so is `other` (two of the paper's rules that differ only
    /// in a larger `λ`, see [`PaperRule::margin_dominates`]); `false` when
    /// the rules cannot tell.
    pub fn margin_dominates(&self, other: &RuleModel) -> bool {
        match (self, other) {
            (RuleModel::Paper(a), RuleModel::Paper(b)) => a.margin_dominates(b),
            _ => false,
        }
    }
}

impl TriggerRule for RuleModel {
    #[inline(always)]
    fn margin(&self, t: f64, x: &State, last: &LastEvent) -> Option<f64> {
        match self {
            RuleModel::Periodic(r) => r.margin(t, x, last),
            RuleModel::Relative(r) => r.margin(t, x, last),
            RuleModel::Paper(r) => r.margin(t, x, last),
        }
    }

    #[inline]
    fn deadline(&self, last: &LastEvent) -> Option<f64> {
        match self {
            RuleModel::Periodic(r) => r.deadline(last),
            RuleModel::Relative(r) => r.deadline(last),
            RuleModel::Paper(r) => r.deadline(last),
        }
    }
}
