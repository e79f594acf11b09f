//! Step-size control of the adaptive pair ([`super::tsit5`]): the
//! tolerances and the classical controller.
//!
//! The error is measured relative to the size of the whole state vector
//! (`atol + rtol·max(|y|, |y_new|)`), not per component: the event rules of
//! etcosim are scale invariant near the origin, where states shrink to
//! 1e-30 and below, so an absolute floor would make event times depend on
//! how small the state has become.

/// Tolerances and step limits.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute floor (kept tiny, see the module docs).
    pub atol: f64,
    /// Largest step.
    pub h_max: f64,
}

impl Tolerance {
    /// Step-size factor after a step with scaled error `err` (classical
    /// controller with safety factor 0.9, growth limited to `[0.2, 5]`):
    /// `0.9·err^(−1/5)`, with the root from [`inv_fifth_root`] rather than
    /// `powf` (a fraction of the work, and a step-size factor needs no last
    /// bit: it is within 3e-5 of the classical one).
    #[inline]
    pub fn factor(&self, err: f64) -> f64 {
        // Outside (ERR_GROW, ERR_SHRINK) the clamp decides (and a NaN stays NaN).
        if err <= ERR_GROW {
            5.0
        } else if err >= ERR_SHRINK {
            0.2
        } else if err.is_nan() {
            err
        } else {
            (0.9 * inv_fifth_root(err)).clamp(0.2, 5.0)
        }
    }
}

/// Below this scaled error the step grows by the most allowed, 5:
/// `0.9·err^(−1/5) ≥ 5` for `err ≤ (0.9/5)⁵`.
const ERR_GROW: f64 = 0.000_188_956_8;
/// Above this the step shrinks by the most allowed, 0.2: `(0.9/0.2)⁵`.
const ERR_SHRINK: f64 = 1_845.281_25;

/// `x^(−1/5)` for a normal positive `x`, to 3e-5: a first guess from the
/// bits of `x` (its exponent and mantissa divided by −5 as one integer, the
/// constant chosen for the smallest worst error, 3 %), then two Newton steps
/// on `y⁻⁵ = x`, `y ← y·(6 − x·y⁵)/5`, each of which about squares the
/// relative error (3e-3, then 3e-5). A step-size factor needs no more, and
/// the next step waits on it: two more steps, to the last bit, would double
/// the wait.
#[inline]
pub fn inv_fifth_root(x: f64) -> f64 {
    const GUESS: u64 = 0x4cb8_a8b9_9999_9999;
    let mut y = f64::from_bits(GUESS - x.to_bits() / 5);
    for _ in 0..2 {
        let y2 = y * y;
        y *= (6.0 - x * y2 * y2 * y) * 0.2;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fifth_root_is_powf_to_3e_5_and_the_factor_clamps() {
        let tol = Tolerance { rtol: 1e-8, atol: 1e-300, h_max: 1.0 };
        let mut x = 1e-6;
        while x < 1e4 {
            let (ours, libm) = (inv_fifth_root(x), x.powf(-0.2));
            assert!((ours - libm).abs() <= 3e-5 * libm, "x = {x}: {ours} vs {libm}");
            let classical = (0.9 * x.powf(-0.2)).clamp(0.2, 5.0);
            assert!((tol.factor(x) - classical).abs() <= 3e-5 * classical, "x = {x}");
            x *= 1.013;
        }
        assert_eq!(tol.factor(0.0), 5.0);
        assert_eq!(tol.factor(f64::INFINITY), 0.2);
        assert!(tol.factor(f64::NAN).is_nan());
        assert_eq!(tol.factor(ERR_GROW), 5.0);
        assert_eq!(tol.factor(ERR_SHRINK), 0.2);
    }
}
