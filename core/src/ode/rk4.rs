//! Fixed-step classical RK4 on `SVector`, with co-integrated scalar quadratures.

use nalgebra::SVector;

/// A derivative: the state rate plus `Q` scalar integrands integrated alongside.
#[derive(Clone, Copy, Debug)]
pub struct Rate<const N: usize, const Q: usize> {
    /// `dx/dt`.
    pub dx: SVector<f64, N>,
    /// Integrands of the quadratures (for example `|z|²` and `|w|²`).
    pub dq: [f64; Q],
}

/// One RK4 step of length `dt` from `(t, x)`. Returns the new state and the
/// increments of the quadratures over the step.
#[inline]
pub fn step<const N: usize, const Q: usize, F>(
    f: &F,
    t: f64,
    x: &SVector<f64, N>,
    dt: f64,
) -> (SVector<f64, N>, [f64; Q])
where
    F: Fn(f64, &SVector<f64, N>) -> Rate<N, Q>,
{
    let half = 0.5 * dt;
    let k1 = f(t, x);
    let k2 = f(t + half, &(x + k1.dx * half));
    let k3 = f(t + half, &(x + k2.dx * half));
    let k4 = f(t + dt, &(x + k3.dx * dt));
    let sixth = dt / 6.0;
    let x_new = x + (k1.dx + (k2.dx + k3.dx) * 2.0 + k4.dx) * sixth;
    let mut dq = [0.0; Q];
    for (i, q) in dq.iter_mut().enumerate() {
        *q = (k1.dq[i] + 2.0 * (k2.dq[i] + k3.dq[i]) + k4.dq[i]) * sixth;
    }
    (x_new, dq)
}

/// Integrates over `[t0, t0 + span]` with `substeps` equal RK4 steps.
///
/// Substep `j` starts at `t0 + j·(span/substeps)`, computed from `t0` each time
/// rather than accumulated, so the stage times do not drift.
#[inline]
pub fn integrate<const N: usize, const Q: usize, F>(
    f: &F,
    t0: f64,
    x0: &SVector<f64, N>,
    span: f64,
    substeps: u32,
) -> (SVector<f64, N>, [f64; Q])
where
    F: Fn(f64, &SVector<f64, N>) -> Rate<N, Q>,
{
    let dt = span / substeps as f64;
    let mut x = *x0;
    let mut acc = [0.0; Q];
    for j in 0..substeps {
        let (xn, dq) = step(f, t0 + j as f64 * dt, &x, dt);
        x = xn;
        for (a, d) in acc.iter_mut().zip(dq) {
            *a += d;
        }
    }
    (x, acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// `ẋ1 = x2, ẋ2 = −x1 + cos(t)` has, from `x(0) = (1, 0)`, the exact solution
    /// `x1 = cos t + t sin t / 2`, and `∫ x1² dt` is integrated alongside.
    fn forced_oscillator(t: f64, x: &Vector2<f64>) -> Rate<2, 1> {
        Rate { dx: Vector2::new(x[1], -x[0] + t.cos()), dq: [x[0] * x[0]] }
    }

    fn exact(t: f64) -> Vector2<f64> {
        Vector2::new(t.cos() + 0.5 * t * t.sin(), -0.5 * t.sin() + 0.5 * t * t.cos())
    }

    #[test]
    fn global_error_shrinks_sixteenfold_when_the_step_halves() {
        let x0 = Vector2::new(1.0, 0.0);
        let span = 3.0;
        let errors: Vec<f64> = [10u32, 20, 40, 80]
            .iter()
            .map(|&n| {
                let (x, _) = integrate(&forced_oscillator, 0.0, &x0, span, n);
                (x - exact(span)).norm()
            })
            .collect();
        for pair in errors.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!((3.8..4.3).contains(&order), "observed order {order}, errors {errors:?}");
        }
    }

    #[test]
    fn quadrature_is_fourth_order_too() {
        // ∫0^T x1² dt against a very fine reference.
        let x0 = Vector2::new(1.0, 0.0);
        let (_, reference) = integrate(&forced_oscillator, 0.0, &x0, 2.0, 4000);
        let e1 = (integrate(&forced_oscillator, 0.0, &x0, 2.0, 20).1[0] - reference[0]).abs();
        let e2 = (integrate(&forced_oscillator, 0.0, &x0, 2.0, 40).1[0] - reference[0]).abs();
        let order = (e1 / e2).log2();
        assert!((3.7..4.4).contains(&order), "observed order {order}");
    }
}
