//! Dormand–Prince 5(4) with FSAL, step-size control and dense output.
//!
//! The coefficients are the classical ones (Dormand & Prince 1980; dense output
//! after Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.6). The error is
//! measured relative to the size of the whole state vector
//! (`atol + rtol·max(|y|, |y_new|)`), not per component: the event rules of
//! etcosim are scale invariant near the origin, where states shrink to
//! 1e-30 and below, so an absolute floor would make event times depend on
//! how small the state has become.

use super::rk4::Rate;
use nalgebra::SVector;

const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// The result of one attempted step.
#[derive(Clone, Copy, Debug)]
pub struct Attempt<const N: usize, const Q: usize> {
    /// Fifth-order solution at `t + h`.
    pub y: SVector<f64, N>,
    /// Rate at `t + h` (first stage of the next step: FSAL).
    pub k_end: Rate<N, Q>,
    /// Increments of the quadratures over the step.
    pub dq: [f64; Q],
    /// Scaled error estimate; the step is acceptable when `err ≤ 1`.
    pub err: f64,
    /// Continuous extension over the step.
    pub dense: Dense<N>,
}

/// Fourth-order continuous extension of one step, valid on `[t0, t0 + h]`.
#[derive(Clone, Copy, Debug)]
pub struct Dense<const N: usize> {
    t0: f64,
    h: f64,
    r: [SVector<f64, N>; 5],
}

impl<const N: usize> Dense<N> {
    /// Componentwise bounds of the interpolant over the whole step: its
    /// value at the start and, for each entry, the sum of the magnitudes
    /// of the other coefficients (`θ` and `1 − θ` lie in `[0, 1]`).
    #[inline]
    pub fn bounds(&self) -> (SVector<f64, N>, SVector<f64, N>) {
        let r = &self.r;
        (r[0], r[1].abs() + r[2].abs() + r[3].abs() + r[4].abs())
    }

    /// The interpolated state at time `t` (within the step).
    #[inline]
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        let th = (t - self.t0) / self.h;
        let s1 = 1.0 - th;
        self.r[0] + (self.r[1] + (self.r[2] + (self.r[3] + self.r[4] * s1) * th) * s1) * th
    }
}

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

/// Attempts one step of size `h` from `(t, y)`, given the rate `k1` at `(t, y)`.
#[inline]
pub fn attempt<const N: usize, const Q: usize, F>(
    f: &F,
    t: f64,
    y: &SVector<f64, N>,
    k1: &Rate<N, Q>,
    h: f64,
    tol: &Tolerance,
) -> Attempt<N, Q>
where
    F: Fn(f64, &SVector<f64, N>) -> Rate<N, Q>,
{
    let k2 = f(t + C2 * h, &(y + k1.dx * (A21 * h)));
    let k3 = f(t + C3 * h, &(y + (k1.dx * A31 + k2.dx * A32) * h));
    let k4 = f(t + C4 * h, &(y + (k1.dx * A41 + k2.dx * A42 + k3.dx * A43) * h));
    let k5 = f(t + C5 * h, &(y + (k1.dx * A51 + k2.dx * A52 + k3.dx * A53 + k4.dx * A54) * h));
    let k6 = f(t + h, &(y + (k1.dx * A61 + k2.dx * A62 + k3.dx * A63 + k4.dx * A64 + k5.dx * A65) * h));
    let y_new = y + (k1.dx * A71 + k3.dx * A73 + k4.dx * A74 + k5.dx * A75 + k6.dx * A76) * h;
    let k7 = f(t + h, &y_new);
    let e = (k1.dx * E1 + k3.dx * E3 + k4.dx * E4 + k5.dx * E5 + k6.dx * E6 + k7.dx * E7) * h;
    let scale = tol.atol + tol.rtol * y.norm().max(y_new.norm());
    let err = e.norm() / scale;

    let mut dq = [0.0; Q];
    for (i, q) in dq.iter_mut().enumerate() {
        *q = (k1.dq[i] * A71 + k3.dq[i] * A73 + k4.dq[i] * A74 + k5.dq[i] * A75 + k6.dq[i] * A76) * h;
    }

    let ydiff = y_new - y;
    let bspl = k1.dx * h - ydiff;
    let dense = Dense {
        t0: t,
        h,
        r: [
            *y,
            ydiff,
            bspl,
            ydiff - k7.dx * h - bspl,
            (k1.dx * D1 + k3.dx * D3 + k4.dx * D4 + k5.dx * D5 + k6.dx * D6 + k7.dx * D7) * h,
        ],
    };
    Attempt { y: y_new, k_end: k7, dq, err, dense }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn oscillator(t: f64, x: &Vector2<f64>) -> Rate<2, 1> {
        Rate { dx: Vector2::new(x[1], -x[0] + t.cos()), dq: [1.0] }
    }

    fn exact(t: f64) -> f64 {
        t.cos() + 0.5 * t * t.sin()
    }

    /// Integrates to `t_end` with step control and returns (x1 error, steps).
    fn run(rtol: f64, t_end: f64) -> (f64, usize, f64) {
        let tol = Tolerance { rtol, atol: 1e-300, h_max: 1.0 };
        let (mut t, mut y) = (0.0, Vector2::new(1.0, 0.0));
        let mut k = oscillator(t, &y);
        let mut h: f64 = 0.01;
        let mut steps = 0;
        let mut elapsed = 0.0;
        while t < t_end {
            h = h.min(t_end - t);
            let a = attempt(&oscillator, t, &y, &k, h, &tol);
            if a.err <= 1.0 {
                t += h;
                y = a.y;
                k = a.k_end;
                elapsed += a.dq[0];
                steps += 1;
            }
            h = (h * tol.factor(a.err)).min(tol.h_max);
        }
        ((y[0] - exact(t_end)).abs(), steps, elapsed)
    }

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

    #[test]
    fn meets_the_tolerance_and_tightening_it_helps() {
        let (e_loose, n_loose, _) = run(1e-6, 10.0);
        let (e_tight, n_tight, elapsed) = run(1e-10, 10.0);
        assert!(e_loose < 1e-4, "{e_loose}");
        assert!(e_tight < 1e-8, "{e_tight}");
        assert!(e_tight < e_loose / 100.0);
        assert!(n_tight > n_loose);
        // The quadrature of 1 is the elapsed time.
        assert!((elapsed - 10.0).abs() < 1e-12);
    }

    #[test]
    fn dense_output_is_accurate_inside_a_step() {
        let tol = Tolerance { rtol: 1e-9, atol: 1e-300, h_max: 1.0 };
        let y = Vector2::new(1.0, 0.0);
        let k = oscillator(0.0, &y);
        let h = 0.2;
        let a = attempt(&oscillator, 0.0, &y, &k, h, &tol);
        for i in 0..=10 {
            let t = h * i as f64 / 10.0;
            let err = (a.dense.eval(t)[0] - exact(t)).abs();
            assert!(err < 1e-6, "t={t} err={err}");
        }
        // The extension interpolates both ends exactly.
        assert_eq!(a.dense.eval(0.0), y);
        assert!((a.dense.eval(h) - a.y).norm() < 1e-15);
    }
}
