//! Plant models `ẋ = f(x, u, w)`, `z = h(x, w)` (paper eq. (eq sys)).
//!
//! Each plant also states its admissible disturbance bound `γ3(|x|)`
//! (paper eq. (bound_on_w)): the disturbances of [`crate::disturbance`] that
//! are "at the bound" are scaled by it.

mod example1;
mod example2;
mod example3;
mod linear;

pub use example1::Example1;
pub use example2::{Example2, SectorNonlinearity};
pub use example3::Example3;
pub use linear::Linear;

use crate::{Dims, Dist, Input, Output, State};

/// A continuous-time plant with state `x`, input `u`, disturbance `w` and output `z`.
///
/// Implementations must be allocation-free and must leave the padding slots of
/// the returned vectors (beyond the plant's dimensions) at zero.
pub trait Plant {
    /// The plant's dimensions.
    fn dims(&self) -> Dims;
    /// The vector field `f(x, u, w)`.
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State;
    /// The performance output `z = h(x, w)`.
    fn h(&self, x: &State, w: &Dist) -> Output;
    /// The admissible disturbance bound `γ3(|x|)` of paper eq. (bound_on_w).
    fn disturbance_bound(&self, x: &State) -> f64;
    /// Unit direction in which a scalar disturbance signal enters `w`.
    fn disturbance_direction(&self) -> Dist;
}

/// The built-in plants, dispatched statically (no trait objects in the hot path).
///
/// The linear variant carries its zero-padded matrices inline; boxing them
/// would put a pointer chase into every evaluation of `f`.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum PlantModel {
    /// Paper Example 1 (eq_ex1).
    Example1(Example1),
    /// Paper Example 2.
    Example2(Example2),
    /// Paper Example 3 (ex2).
    Example3(Example3),
    /// Linear plant `ẋ = Ax + Bu + w`, `z = x` (the paper's last example).
    Linear(Linear),
}

macro_rules! dispatch {
    ($self:ident, $p:ident => $e:expr) => {
        match $self {
            PlantModel::Example1($p) => $e,
            PlantModel::Example2($p) => $e,
            PlantModel::Example3($p) => $e,
            PlantModel::Linear($p) => $e,
        }
    };
}

impl Plant for PlantModel {
    #[inline]
    fn dims(&self) -> Dims {
        dispatch!(self, p => p.dims())
    }
    #[inline]
    fn f(&self, x: &State, u: &Input, w: &Dist) -> State {
        dispatch!(self, p => p.f(x, u, w))
    }
    #[inline]
    fn h(&self, x: &State, w: &Dist) -> Output {
        dispatch!(self, p => p.h(x, w))
    }
    #[inline]
    fn disturbance_bound(&self, x: &State) -> f64 {
        dispatch!(self, p => p.disturbance_bound(x))
    }
    #[inline]
    fn disturbance_direction(&self) -> Dist {
        dispatch!(self, p => p.disturbance_direction())
    }
}

/// Infinity norm of the first `n` components.
#[inline]
pub fn norm_inf(x: &State) -> f64 {
    x.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}
