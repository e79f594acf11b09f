//! Paper Example 1: `ẋ = −x³ + x·w + u`, `z = x` (eq. (eq_ex1)).

use super::Plant;
use crate::{Dims, Dist, Input, Output, State};

/// Example 1 of the paper, a scalar plant with a multiplicative disturbance.
///
/// The admissible disturbance bound is `γ3(|x|) = 2·sqrt(c̄·k)·|x|`, with the
/// controller gain `k` and the design constant `c̄` (paper: `k = 1`, `c̄ = 0.45`,
/// so `Q = 1.34` for `|x0| ≤ 1`).
#[derive(Clone, Debug, PartialEq)]
pub struct Example1 {
    /// Controller gain `k` of `u = −k·x` (enters `γ3`).
    pub k: f64,
    /// Design constant `c̄` of the disturbance bound.
    pub c_bar: f64,
}

impl Default for Example1 {
    fn default() -> Self {
        Self { k: 1.0, c_bar: 0.45 }
    }
}

impl Plant for Example1 {
    fn dims(&self) -> Dims {
        Dims { n: 1, m: 1, q: 1, p: 1 }
    }

    #[inline]
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State {
        let x0 = x[0];
        let mut dx = State::zeros();
        dx[0] = -x0 * x0 * x0 + x0 * w[0] + u[0];
        dx
    }

    #[inline]
    fn h(&self, x: &State, _w: &Dist) -> Output {
        let mut z = Output::zeros();
        z[0] = x[0];
        z
    }

    #[inline]
    fn disturbance_bound(&self, x: &State) -> f64 {
        2.0 * (self.c_bar * self.k).sqrt() * x[0].abs()
    }

    fn disturbance_direction(&self) -> Dist {
        let mut d = Dist::zeros();
        d[0] = 1.0;
        d
    }
}
