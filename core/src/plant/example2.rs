//! Paper Example 2: `ẋ1 = x2`, `ẋ2 = −h(x1) + u + w`, `z = x2`.

use super::{Plant, norm_2};
use crate::{Dims, Dist, Input, Output, State};

/// The sector nonlinearity `h` of Example 2, chosen as `h(r) = a·r + b·sin(r)`.
///
/// The paper only asks for `h` in the sector `[c1, c2] = [1, 2]`
/// (`c1·r² ≤ r·h(r) ≤ c2·r²`). Because `|sin r| ≤ |r|`, this `h` lies in the
/// sector `[a − |b|, a + |b|]` and its slope `a + b·cos r` stays in the same
/// interval, so it is also globally Lipschitz. The default `a = 1.5`,
/// `b = 0.5` fills the paper's sector `[1, 2]` exactly while being genuinely
/// nonlinear; `b = 0` gives a linear spring.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectorNonlinearity {
    /// Linear part `a`.
    pub a: f64,
    /// Amplitude `b` of the `sin` part.
    pub b: f64,
}

impl Default for SectorNonlinearity {
    fn default() -> Self {
        Self { a: 1.5, b: 0.5 }
    }
}

impl SectorNonlinearity {
    /// `h(r)`.
    #[inline]
    pub fn eval(&self, r: f64) -> f64 {
        self.a * r + self.b * r.sin()
    }
    /// Lower sector bound `c1 = a − |b|`.
    pub fn c1(&self) -> f64 {
        self.a - self.b.abs()
    }
    /// Upper sector bound `c2 = a + |b|`.
    pub fn c2(&self) -> f64 {
        self.a + self.b.abs()
    }
}

/// Example 2 of the paper: a nonlinear oscillator with damping injected by `u = −k·x2`.
///
/// Admissible disturbance bound `γ3(|x|) = sqrt(c̄/2)·|x|` (paper: `c̄ = 0.05`).
#[derive(Clone, Debug, PartialEq)]
pub struct Example2 {
    /// The spring nonlinearity `h`.
    pub h: SectorNonlinearity,
    /// Design constant `c̄` of the disturbance bound.
    pub c_bar: f64,
}

impl Default for Example2 {
    fn default() -> Self {
        Self { h: SectorNonlinearity::default(), c_bar: 0.05 }
    }
}

impl Plant for Example2 {
    fn dims(&self) -> Dims {
        Dims { n: 2, m: 1, q: 1, p: 1 }
    }

    #[inline]
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State {
        let mut dx = State::zeros();
        dx[0] = x[1];
        dx[1] = -self.h.eval(x[0]) + u[0] + w[0];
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
        (self.c_bar / 2.0).sqrt() * norm_2(x)
    }

    fn disturbance_direction(&self) -> Dist {
        let mut d = Dist::zeros();
        d[0] = 1.0;
        d
    }
}
