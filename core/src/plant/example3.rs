//! Paper Example 3: `ẋ1 = x2 − b·x1`, `ẋ2 = −a·x1³ + u + w`, `z = x2` (eq. (ex2)).

use super::{Plant, norm_inf_2};
use crate::{Dims, Dist, Input, Output, State};

/// Example 3 of the paper, analysed in the infinity norm.
///
/// Admissible disturbance bound `γ3(r) = c̄·min{b·r + a·b·r³, r/4}` with
/// `r = |x|∞` (paper: `a = 1`, `b = 10`, `c̄ = 0.45`).
#[derive(Clone, Debug, PartialEq)]
pub struct Example3 {
    /// Cubic stiffness `a`.
    pub a: f64,
    /// Damping `b` of `x1`.
    pub b: f64,
    /// Design constant `c̄` of the disturbance bound.
    pub c_bar: f64,
}

impl Default for Example3 {
    fn default() -> Self {
        Self { a: 1.0, b: 10.0, c_bar: 0.45 }
    }
}

impl Plant for Example3 {
    fn dims(&self) -> Dims {
        Dims { n: 2, m: 1, q: 1, p: 1 }
    }

    #[inline]
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State {
        let mut dx = State::zeros();
        dx[0] = x[1] - self.b * x[0];
        dx[1] = -self.a * x[0] * x[0] * x[0] + u[0] + w[0];
        dx
    }

    #[inline]
    fn h(&self, x: &State, _w: &Dist) -> Output {
        let mut z = Output::zeros();
        z[0] = x[1];
        z
    }

    #[inline]
    fn disturbance_bound(&self, x: &State) -> f64 {
        let r = norm_inf_2(x);
        // With `b ≥ 1/4` and `a ≥ 0` (the paper's b = 10, a = 1) the first
        // term is never below `r/4` (`b·r ≥ r/4` in floating point too), so
        // the `min` is `r/4`, the same bits without the cubic: that shortens
        // the chain of every integrator stage.
        if self.b >= 0.25 && self.a >= 0.0 {
            return self.c_bar * (r / 4.0);
        }
        self.c_bar * (self.b * r + self.a * self.b * r * r * r).min(r / 4.0)
    }

    /// `|x1| − |x2|`: `r = |x|∞` switches component there. (The `min` never
    /// switches: scenarios keep `b > 1/4`, where `b·r ≥ r/4`.)
    #[inline]
    fn disturbance_bound_switch(&self, x: &State) -> Option<f64> {
        Some(x[0].abs() - x[1].abs())
    }

    /// `|x0| − |x1|` keeps its sign over the box where the smallest `|x0|`
    /// it allows exceeds the largest `|x1|`, or the other way round, by more
    /// than 1e-12 of their size (the rounding of an interpolated state is
    /// some 1e-16 of it).
    #[inline]
    fn disturbance_bound_switch_steady(&self, centre: &State, radius: &State) -> bool {
        let (lo0, hi0) = ((centre[0].abs() - radius[0]).max(0.0), centre[0].abs() + radius[0]);
        let (lo1, hi1) = ((centre[1].abs() - radius[1]).max(0.0), centre[1].abs() + radius[1]);
        let slack = 1e-12 * (hi0 + hi1);
        lo0 - hi1 > slack || lo1 - hi0 > slack
    }

    fn disturbance_direction(&self) -> Dist {
        let mut d = Dist::zeros();
        d[0] = 1.0;
        d
    }
}
