//! Exogenous disturbances `w(t, x)`.
//!
//! The paper's theory covers disturbances bounded by a function of the state,
//! `|w(t)| ≤ γ3(|x(t)|)` (eq. (bound_on_w)). The `bound-*` and `noise` kinds are
//! scaled by the plant's own `γ3`, so `amplitude = 1` puts them exactly at the
//! admissible bound. The `pulse` is a finite-energy (L2) signal that does not
//! depend on the state, for exercising the L2-gain inequality (eq_ex_gamma).
//!
//! Every disturbance is a deterministic function of `(t, x)` so the integrator
//! can evaluate it inside its stages and two runs with the same seed agree.

use crate::plant::Plant;
use crate::rng::{splitmix64, unit_f64};
use crate::{Dist, State};
use serde::{Deserialize, Serialize};

/// A disturbance signal `w(t, x)`: the scenario's `[disturbance]` table as it is
/// written (`kind` names the variant) and the model the integrator evaluates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Disturbance {
    /// `w = 0`.
    Zero,
    /// `w = amplitude · γ3(|x|) · sin(ω t + φ)` along the plant's disturbance direction.
    BoundSin {
        /// Fraction of the admissible bound, in `[0, 1]` for the theory to apply.
        amplitude: f64,
        /// Angular frequency ω in rad/s.
        omega: f64,
        /// Phase φ in rad.
        phase: f64,
    },
    /// `w = amplitude · γ3(|x|) · cos(ω t + φ)`.
    BoundCos {
        /// Fraction of the admissible bound.
        amplitude: f64,
        /// Angular frequency ω in rad/s.
        omega: f64,
        /// Phase φ in rad.
        phase: f64,
    },
    /// Seeded, bounded noise: `w_j = amplitude · γ3(|x|) · n_j(t) / sqrt(q)` for
    /// each of the plant's `q` disturbance components, where `n_j` interpolates
    /// linearly between independent uniform values on `[−1, 1]` placed every
    /// `correlation_time_s` seconds. `|w| ≤ amplitude · γ3(|x|)`.
    Noise {
        /// Fraction of the admissible bound.
        amplitude: f64,
        /// Spacing of the noise knots in seconds.
        correlation_time_s: f64,
        /// Seed of the noise.
        seed: u64,
    },
    /// `w = amplitude · sin(ω t + φ)` along the plant's disturbance direction,
    /// independent of the state. It does not satisfy (bound_on_w) near the
    /// origin, so the paper's guarantees do not apply; it is the persistent
    /// excitation the paper's Example 2 mentions (`|w| ≤ 1`).
    Sin {
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency ω in rad/s.
        omega: f64,
        /// Phase φ in rad.
        phase: f64,
    },
    /// L2 pulse `w = amplitude · sin(π (t − start) / width)` on `[start, start + width]`,
    /// zero elsewhere, along the plant's disturbance direction. Energy `amplitude²·width/2`.
    Pulse {
        /// Peak value.
        amplitude: f64,
        /// Start time in s.
        start_s: f64,
        /// Duration in s.
        width_s: f64,
    },
}

impl Disturbance {
    /// Scenario name of the kind (the `kind` of the scenario file).
    pub fn kind(&self) -> &'static str {
        match self {
            Disturbance::Zero => "zero",
            Disturbance::BoundSin { .. } => "bound-sin",
            Disturbance::BoundCos { .. } => "bound-cos",
            Disturbance::Noise { .. } => "noise",
            Disturbance::Sin { .. } => "sin",
            Disturbance::Pulse { .. } => "pulse",
        }
    }

    /// All kind names.
    pub const KINDS: [&'static str; 6] = ["zero", "bound-sin", "bound-cos", "noise", "sin", "pulse"];

    /// The default of each kind (`bound-*` at the full bound, ω = 1 rad/s): the
    /// value of every field a scenario file omits.
    pub fn default_of(kind: &str) -> Option<Self> {
        Some(match kind {
            "zero" => Disturbance::Zero,
            "bound-sin" => Disturbance::BoundSin { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            "bound-cos" => Disturbance::BoundCos { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            "noise" => Disturbance::Noise { amplitude: 1.0, correlation_time_s: 0.05, seed: 1 },
            "sin" => Disturbance::Sin { amplitude: 0.1, omega: 1.0, phase: 0.0 },
            "pulse" => Disturbance::Pulse { amplitude: 0.5, start_s: 1.0, width_s: 2.0 },
            _ => return None,
        })
    }

    /// Evaluates `w(t, x)` for `plant`.
    #[inline]
    pub fn eval<P: Plant>(&self, plant: &P, t: f64, x: &State) -> Dist {
        match *self {
            Disturbance::Zero => Dist::zeros(),
            Disturbance::BoundSin { amplitude, omega, phase } => {
                plant.disturbance_direction()
                    * (amplitude * plant.disturbance_bound(x) * (omega * t + phase).sin())
            }
            Disturbance::BoundCos { amplitude, omega, phase } => {
                plant.disturbance_direction()
                    * (amplitude * plant.disturbance_bound(x) * (omega * t + phase).cos())
            }
            Disturbance::Noise { amplitude, correlation_time_s, seed } => {
                let components = plant.dims().q;
                let scale = amplitude * plant.disturbance_bound(x) / (components as f64).sqrt();
                let mut w = Dist::zeros();
                if scale == 0.0 {
                    return w;
                }
                let s = t.max(0.0) / correlation_time_s;
                let k = s.floor();
                let frac = s - k;
                let k = k as u64;
                for (j, wj) in w.iter_mut().enumerate().take(components) {
                    let a = knot(seed, j as u64, k);
                    let b = knot(seed, j as u64, k + 1);
                    *wj = scale * (a + (b - a) * frac);
                }
                w
            }
            Disturbance::Sin { amplitude, omega, phase } => {
                plant.disturbance_direction() * (amplitude * (omega * t + phase).sin())
            }
            Disturbance::Pulse { amplitude, start_s: start, width_s: width } => {
                if t < start || t > start + width {
                    Dist::zeros()
                } else {
                    plant.disturbance_direction()
                        * (amplitude * (std::f64::consts::PI * (t - start) / width).sin())
                }
            }
        }
    }
}

/// Noise knot value on `[−1, 1)` for component `j` at knot `k`.
#[inline]
fn knot(seed: u64, j: u64, k: u64) -> f64 {
    let h = splitmix64(seed ^ splitmix64(j.wrapping_mul(0x9E37_79B9) ^ splitmix64(k)));
    2.0 * unit_f64(h) - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Example1, Example3};
    use crate::state_from;

    #[test]
    fn bound_signals_never_exceed_the_admissible_bound() {
        let p = Example3::default();
        let kinds = [
            Disturbance::BoundSin { amplitude: 1.0, omega: 3.0, phase: 0.2 },
            Disturbance::BoundCos { amplitude: 1.0, omega: 3.0, phase: 0.0 },
            Disturbance::Noise { amplitude: 1.0, correlation_time_s: 0.05, seed: 9 },
        ];
        for d in &kinds {
            for i in 0..2000 {
                let t = i as f64 * 0.0137;
                let x = state_from(&[(t * 1.3).sin(), (t * 0.7).cos()]);
                let w = d.eval(&p, t, &x);
                assert!(w.norm() <= p.disturbance_bound(&x) * (1.0 + 1e-12), "{d:?} at t={t}");
            }
        }
    }

    #[test]
    fn sine_is_at_the_bound_at_its_peak() {
        let p = Example1::default();
        let x = state_from(&[0.5]);
        let d = Disturbance::BoundSin { amplitude: 1.0, omega: 1.0, phase: 0.0 };
        let w = d.eval(&p, std::f64::consts::FRAC_PI_2, &x);
        assert!((w[0] - 2.0 * 0.45f64.sqrt() * 0.5).abs() < 1e-12);
    }

    #[test]
    fn noise_is_seeded_and_continuous() {
        let p = Example1::default();
        let x = state_from(&[1.0]);
        let a = Disturbance::Noise { amplitude: 1.0, correlation_time_s: 0.1, seed: 1 };
        let b = Disturbance::Noise { amplitude: 1.0, correlation_time_s: 0.1, seed: 2 };
        assert_eq!(a.eval(&p, 0.33, &x), a.eval(&p, 0.33, &x));
        assert_ne!(a.eval(&p, 0.33, &x), b.eval(&p, 0.33, &x));
        let jump = (a.eval(&p, 0.2 + 1e-9, &x) - a.eval(&p, 0.2 - 1e-9, &x)).norm();
        assert!(jump < 1e-6);
    }

    #[test]
    fn noise_spreads_over_the_plants_disturbance_components() {
        let s = crate::scenario::Scenario::builtin("linear-relative").unwrap();
        let p = s.loop_model().plant;
        let x = state_from(&[1.0, -0.5]);
        let d = Disturbance::Noise { amplitude: 1.0, correlation_time_s: 0.1, seed: 3 };
        for i in 0..200 {
            let w = d.eval(&p, i as f64 * 0.037, &x);
            assert!(w[0] != 0.0 && w[1] != 0.0, "both of q = 2 components: {w:?}");
            assert!(w.iter().skip(2).all(|v| *v == 0.0), "padding stays zero: {w:?}");
            assert!(w.norm() <= p.disturbance_bound(&x) * (1.0 + 1e-12));
        }
    }

    #[test]
    fn pulse_has_the_stated_energy() {
        let p = Example1::default();
        let x = State::zeros();
        let d = Disturbance::Pulse { amplitude: 2.0, start_s: 1.0, width_s: 0.5 };
        let n = 100_000;
        let dt = 3.0 / n as f64;
        let energy: f64 = (0..n).map(|i| d.eval(&p, (i as f64 + 0.5) * dt, &x).norm_squared() * dt).sum();
        assert!((energy - 2.0 * 2.0 * 0.5 / 2.0).abs() < 1e-6);
    }
}
