//! State-feedback laws `u = k(x)` applied to the last sampled state `x(t_i)`.
//!
//! Between events the plant holds `u = k(x(t_i))` (zero-order hold), so with
//! the measurement error `e = x(t_i) − x(t)` the plant sees `k(x + e)`
//! (paper eq. (eq sys-closed)).

use crate::{Input, MAX_INPUT, MAX_STATE, State};
use nalgebra::SMatrix;

/// A static state-feedback law.
pub trait Controller {
    /// The control `u = k(x)` for the sampled state `x`.
    fn control(&self, x: &State) -> Input;
}

/// The built-in control laws (the linear gain is stored inline, see [`crate::plant::PlantModel`]).
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum ControllerModel {
    /// Example 1: `u = −k·x`.
    Example1 {
        /// Gain `k` (paper: 1).
        k: f64,
    },
    /// Example 2: `u = −k·x2` (only `x2` is fed back).
    Example2 {
        /// Gain `k` (paper: 1).
        k: f64,
    },
    /// Example 3: `u = −(x1 + x2)`.
    Example3,
    /// Linear: `u = K·x`.
    Linear {
        /// `K`, zero-padded to the maximum size.
        k: SMatrix<f64, MAX_INPUT, MAX_STATE>,
    },
}

impl Controller for ControllerModel {
    #[inline]
    fn control(&self, x: &State) -> Input {
        let mut u = Input::zeros();
        match self {
            ControllerModel::Example1 { k } => u[0] = -k * x[0],
            ControllerModel::Example2 { k } => u[0] = -k * x[1],
            ControllerModel::Example3 => u[0] = -(x[0] + x[1]),
            ControllerModel::Linear { k } => u = k * x,
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state_from;

    #[test]
    fn example_laws_match_the_paper() {
        let x = state_from(&[0.3, -0.7]);
        assert_eq!(ControllerModel::Example1 { k: 2.0 }.control(&x)[0], -0.6);
        assert_eq!(ControllerModel::Example2 { k: 1.0 }.control(&x)[0], 0.7);
        assert!((ControllerModel::Example3.control(&x)[0] - 0.4).abs() < 1e-15);
    }

    #[test]
    fn linear_law_is_k_times_x() {
        let mut k = SMatrix::<f64, MAX_INPUT, MAX_STATE>::zeros();
        k[(0, 0)] = 1.0;
        k[(0, 1)] = -4.0;
        let u = ControllerModel::Linear { k }.control(&state_from(&[2.0, 0.5]));
        assert_eq!(u[0], 0.0);
        assert_eq!(u[1], 0.0);
    }
}
