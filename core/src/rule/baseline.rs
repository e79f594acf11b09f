//! The classic baselines: periodic sampling and Tabuada's relative threshold.

use super::{LastEvent, TriggerRule};
use crate::State;

/// Time-triggered sampling: an event every `period` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct Periodic {
    /// Sampling period `T` in s.
    pub period: f64,
}

impl TriggerRule for Periodic {
    fn margin(&self, _t: f64, _x: &State, _last: &LastEvent) -> Option<f64> {
        None
    }
    fn deadline(&self, last: &LastEvent) -> Option<f64> {
        Some(last.t + self.period)
    }
}

/// Tabuada's relative threshold (paper eq. (trig old) with linear class-K
/// functions): fire when `|e| ≥ σ·|x|`, Euclidean norms over the whole state.
#[derive(Clone, Debug, PartialEq)]
pub struct Relative {
    /// Relative threshold σ > 0.
    pub sigma: f64,
}

impl TriggerRule for Relative {
    #[inline]
    fn margin(&self, _t: f64, x: &State, last: &LastEvent) -> Option<f64> {
        let e = (last.x - x).norm();
        if e == 0.0 {
            return Some(-1.0);
        }
        Some(e - self.sigma * x.norm())
    }
    fn deadline(&self, _last: &LastEvent) -> Option<f64> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state_from;

    fn last(t: f64, x: &[f64]) -> LastEvent {
        LastEvent { t, x: state_from(x), index: 0 }
    }

    #[test]
    fn periodic_fires_exactly_at_the_period() {
        let r = Periodic { period: 0.25 };
        let l = last(1.0, &[1.0]);
        let x = state_from(&[1.0]);
        assert!(!r.fires(1.0, &x, &l), "never on the reset instant");
        assert!(!r.fires(1.249, &x, &l));
        assert!(r.fires(1.25, &x, &l));
        // On a 1 ms tick grid, 1250·0.001 is not exactly 1.25 in binary.
        assert!(r.fires(1250.0 * 0.001, &x, &l));
    }

    #[test]
    fn relative_fires_when_the_error_reaches_sigma_x() {
        let r = Relative { sigma: 0.5 };
        let l = last(0.0, &[1.0, 0.0]);
        // |e| = 0.3, σ|x| = 0.35: quiet.
        assert!(!r.fires(0.1, &state_from(&[0.7, 0.0]), &l));
        // |e| = 1/3, σ|x| = 1/3: the inequality holds with equality.
        assert!(r.fires(0.1, &state_from(&[2.0 / 3.0, 0.0]), &l));
        assert!(r.fires(0.1, &state_from(&[0.6, 0.0]), &l));
    }

    #[test]
    fn relative_never_fires_on_the_reset_tick_or_with_zero_error() {
        let r = Relative { sigma: 0.5 };
        let l = last(2.0, &[0.0, 0.0]);
        assert!(!r.fires(2.0, &state_from(&[0.0, 0.0]), &l));
        assert!(!r.fires(2.1, &state_from(&[0.0, 0.0]), &l), "x stays at x(t_i) = 0");
        let l = last(2.0, &[0.4, 0.1]);
        assert!(!r.fires(2.0, &state_from(&[0.0, 0.0]), &l), "t = t_i");
    }
}
