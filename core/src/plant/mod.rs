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
    /// A continuous function of the state whose sign changes where
    /// [`Plant::disturbance_bound`] has a kink (a norm switching between
    /// components, an absolute value through zero), or `None` where the bound
    /// is smooth away from the origin. The adaptive integrator ends a step on
    /// such a kink instead of straddling it: across one, a disturbance at the
    /// bound has a jump in its derivative, and the step control would shrink
    /// the step to nothing around it.
    #[inline]
    fn disturbance_bound_switch(&self, _x: &State) -> Option<f64> {
        None
    }
    /// Whether [`Plant::disturbance_bound_switch`] certainly keeps one sign
    /// over every state in the box `|x_j − centre_j| ≤ radius_j`, with room
    /// to spare for rounding (`false`: it may change sign, or the plant
    /// cannot tell). The adaptive integrator looks for no kink in a step
    /// whose dense output stays in such a box.
    #[inline]
    fn disturbance_bound_switch_steady(&self, _centre: &State, _radius: &State) -> bool {
        false
    }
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
    #[inline]
    fn disturbance_bound_switch(&self, x: &State) -> Option<f64> {
        dispatch!(self, p => p.disturbance_bound_switch(x))
    }

    #[inline]
    fn disturbance_bound_switch_steady(&self, centre: &State, radius: &State) -> bool {
        dispatch!(self, p => p.disturbance_bound_switch_steady(centre, radius))
    }
}

/// Infinity norm of a 2-state plant's state (Examples 2 and 3, whose padding
/// stays zero). Folding over all `MAX_STATE` components gives the same value
/// through a chain of six more NaN-aware comparisons, and made the fold the
/// hottest function of `reproduce`.
#[inline]
pub fn norm_inf_2(x: &State) -> f64 {
    x[0].abs().max(x[1].abs())
}

/// Euclidean norm of a 2-state plant's state: bit for bit `x.norm()` when the
/// padding is zero (`0 + x0² + x1² + 0 + …` adds exact zeros), at a quarter
/// of the work.
#[inline]
pub fn norm_2(x: &State) -> f64 {
    (x[0] * x[0] + x[1] * x[1]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MAX_INPUT, MAX_STATE, state_from};
    use nalgebra::SMatrix;

    fn u(v: f64) -> Input {
        let mut u = Input::zeros();
        u[0] = v;
        u
    }
    fn w(v: f64) -> Dist {
        let mut w = Dist::zeros();
        w[0] = v;
        w
    }

    #[test]
    fn two_state_norms_equal_the_full_ones_bit_for_bit() {
        let mut rng = crate::rng::Xoshiro256::seed(11);
        for _ in 0..10_000 {
            // Magnitudes from 1e-150 to 1e150, either sign, padding zero.
            let v = |r: &mut crate::rng::Xoshiro256| {
                (2.0 * r.next_f64() - 1.0) * 10f64.powf(300.0 * r.next_f64() - 150.0)
            };
            let x = state_from(&[v(&mut rng), v(&mut rng)]);
            assert_eq!(norm_2(&x).to_bits(), x.norm().to_bits(), "{x:?}");
            let full = x.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
            assert_eq!(norm_inf_2(&x).to_bits(), full.to_bits(), "{x:?}");
        }
        assert_eq!(norm_inf_2(&state_from(&[-3.0, 2.0])), 3.0);
        assert_eq!(norm_2(&state_from(&[3.0, -4.0])), 5.0);
    }

    #[test]
    fn example1_vector_field_by_hand() {
        let p = Example1::default();
        // −x³ + x·w + u at x = 2, w = 0.5, u = −1: −8 + 1 − 1 = −8
        assert_eq!(p.f(&state_from(&[2.0]), &u(-1.0), &w(0.5))[0], -8.0);
        assert_eq!(p.h(&state_from(&[2.0]), &w(0.5))[0], 2.0);
        // γ3 = 2·sqrt(0.45)·|x|
        assert!((p.disturbance_bound(&state_from(&[-2.0])) - 4.0 * 0.45f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn example2_vector_field_by_hand() {
        let p = Example2::default();
        let x = state_from(&[std::f64::consts::FRAC_PI_2, 3.0]);
        let dx = p.f(&x, &u(0.5), &w(0.25));
        // ẋ1 = x2 = 3; ẋ2 = −(1.5·π/2 + 0.5·sin(π/2)) + 0.5 + 0.25
        assert_eq!(dx[0], 3.0);
        assert!((dx[1] - (-(1.5 * std::f64::consts::FRAC_PI_2 + 0.5) + 0.75)).abs() < 1e-15);
        assert_eq!(p.h(&x, &w(0.0))[0], 3.0);
        assert_eq!((p.h.c1(), p.h.c2()), (1.0, 2.0));
        // h stays in the sector [1, 2]
        for i in -200..=200 {
            let r = i as f64 * 0.05;
            let rh = r * p.h.eval(r);
            assert!(rh >= r * r - 1e-12 && rh <= 2.0 * r * r + 1e-12, "r = {r}");
        }
    }

    #[test]
    fn example3_vector_field_by_hand() {
        let p = Example3::default();
        let x = state_from(&[0.5, -1.0]);
        let dx = p.f(&x, &u(0.2), &w(-0.1));
        // ẋ1 = x2 − b x1 = −1 − 5 = −6; ẋ2 = −a x1³ + u + w = −0.125 + 0.1
        assert_eq!(dx[0], -6.0);
        assert!((dx[1] - (-0.125 + 0.1)).abs() < 1e-15);
        // γ3(r) = c̄·min(b r + a b r³, r/4), r = |x|∞ = 1: 0.45·min(20, 0.25)
        assert!((p.disturbance_bound(&x) - 0.45 * 0.25).abs() < 1e-15);
    }

    #[test]
    fn linear_vector_field_is_ax_plus_bu_plus_w() {
        let mut a = SMatrix::<f64, MAX_STATE, MAX_STATE>::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -2.0;
        a[(1, 1)] = 3.0;
        let mut b = SMatrix::<f64, MAX_STATE, MAX_INPUT>::zeros();
        b[(1, 0)] = 1.0;
        let p = Linear { n: 2, m: 1, a, b, disturbance_gain: 0.1, direction: Dist::zeros() };
        let dx = p.f(&state_from(&[1.0, 2.0]), &u(4.0), &w(0.5));
        assert_eq!(dx[0], 2.0 + 0.5);
        assert_eq!(dx[1], -2.0 + 6.0 + 4.0);
        assert!(dx.iter().skip(2).all(|v| *v == 0.0), "padding stays zero");
    }
}
