//! Linear plant `ẋ = A·x + B·u + w`, `z = x` (the paper's last example).

use super::Plant;
use crate::{Dims, Dist, Input, MAX_INPUT, MAX_STATE, Output, State};
use nalgebra::SMatrix;

/// A linear plant with matrices from the scenario (state up to 8, inputs up to 4).
///
/// The disturbance enters every state equation; its admissible bound is
/// `γ3(|x|) = ĉ·|x|` with `ĉ = disturbance_gain`, as in the paper's closed-form
/// inter-event bound for this example.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// State dimension `n`.
    pub n: usize,
    /// Input dimension `m`.
    pub m: usize,
    /// `A`, zero-padded to the maximum size.
    pub a: SMatrix<f64, MAX_STATE, MAX_STATE>,
    /// `B`, zero-padded.
    pub b: SMatrix<f64, MAX_STATE, MAX_INPUT>,
    /// `ĉ` of `γ3(|x|) = ĉ·|x|`.
    pub disturbance_gain: f64,
    /// Unit direction of a scalar disturbance signal.
    pub direction: Dist,
}

impl Plant for Linear {
    fn dims(&self) -> Dims {
        Dims { n: self.n, m: self.m, q: self.n, p: self.n }
    }

    #[inline]
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State {
        self.a * x + self.b * u + w
    }

    #[inline]
    fn h(&self, x: &State, _w: &Dist) -> Output {
        *x
    }

    #[inline]
    fn disturbance_bound(&self, x: &State) -> f64 {
        self.disturbance_gain * x.norm()
    }

    fn disturbance_direction(&self) -> Dist {
        self.direction
    }
}
