//! Tsitouras 5(4) with FSAL, step-size control and dense output.
//!
//! The pair of Ch. Tsitouras, "Runge–Kutta pairs of order 5(4) satisfying
//! only the first column simplifying assumption", *Computers & Mathematics
//! with Applications* 62 (2011) 770–775, with its fourth-order continuous
//! extension. It has the stages of Dormand–Prince 5(4) (seven, the last
//! the first of the next step) and the same interface, but
//! smaller error coefficients: on the linear modes that bound the steps of
//! `reproduce` (Example 3's `−10`), the `z⁵` coefficient of its error
//! estimate is about half of Dormand–Prince's, so steps at one tolerance are
//! about `2^{1/5}` ≈ 1.14 times longer, and the `z⁶` coefficient of its
//! local error is a sixth of Dormand–Prince's, so the solution is more
//! accurate even so. The error is measured as in [`super::step_control`],
//! relative to the size of the whole state vector.
//!
//! The coefficients are the published decimals; the tests check the order
//! conditions of the solution (5), the embedded solution (4) and the
//! continuous extension (4, at several `θ`).

use super::rk4::Rate;
use super::step_control::Tolerance;
use nalgebra::SVector;

const C2: f64 = 0.161;
const C3: f64 = 0.327;
const C4: f64 = 0.9;
const C5: f64 = 0.980_025_540_904_509_7;
const A21: f64 = 0.161;
const A31: f64 = -0.008_480_655_492_356_989;
const A32: f64 = 0.335_480_655_492_357;
const A41: f64 = 2.897_153_057_105_493;
const A42: f64 = -6.359_448_489_975_075;
const A43: f64 = 4.362_295_432_869_581_5;
const A51: f64 = 5.325_864_828_439_257;
const A52: f64 = -11.748_883_564_062_828;
const A53: f64 = 7.495_539_342_889_836_5;
const A54: f64 = -0.092_495_066_361_755_25;
const A61: f64 = 5.861_455_442_946_42;
const A62: f64 = -12.920_969_317_847_11;
const A63: f64 = 8.159_367_898_576_159;
const A64: f64 = -0.071_584_973_281_401;
const A65: f64 = -0.028_269_050_394_068_383;
const A71: f64 = 0.096_460_766_818_065_23;
const A72: f64 = 0.01;
const A73: f64 = 0.479_889_650_414_499_6;
const A74: f64 = 1.379_008_574_103_742;
const A75: f64 = -3.290_069_515_436_081;
const A76: f64 = 2.324_710_524_099_774;
/// `b − b̂`: the fifth-order weights minus the embedded fourth-order ones.
const E1: f64 = -0.001_780_011_052_225_777;
const E2: f64 = -0.000_816_434_459_656_746_9;
const E3: f64 = 0.007_880_878_010_261_995;
const E4: f64 = -0.144_711_007_173_262_9;
const E5: f64 = 0.582_357_165_452_555_2;
const E6: f64 = -0.458_082_105_929_187;
const E7: f64 = 1.0 / 66.0;
/// The continuous extension's weights `b_i(θ) = Σ_k R_ik θ^k`, `k = 2, 3, 4`
/// (only `b_1` has a linear term, `θ`).
const R: [[f64; 3]; 7] = [
    [-2.763_706_197_274_826, 2.913_255_461_821_912_6, -1.053_088_497_729_021_6],
    [0.131_7, -0.223_4, 0.101_7],
    [3.930_296_236_894_751, -5.941_033_872_131_505, 2.490_627_285_651_253],
    [-12.411_077_166_933_676, 30.338_188_630_282_318, -16.548_102_889_244_902],
    [37.509_313_416_511_04, -88.178_904_894_766_4, 47.379_521_962_819_28],
    [-27.896_526_289_197_286, 65.091_894_674_793_68, -34.870_657_861_496_61],
    [1.5, -4.0, 2.5],
];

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

/// Fourth-order continuous extension of one step, valid on `[t0, t0 + h]`:
/// `y(θ) = p_0 + p_1·θ + p_2·θ² + p_3·θ³ + p_4·θ⁴` with `θ = (t − t0)/h`.
#[derive(Clone, Copy, Debug)]
pub struct Dense<const N: usize> {
    t0: f64,
    /// `1/h`: a product in [`Dense::eval`] rather than a division, whose
    /// latency the root finder's chain of evaluations would wait on.
    inv_h: f64,
    p: [SVector<f64, N>; 5],
}

impl<const N: usize> Dense<N> {
    /// Componentwise bounds of the interpolant over the whole step: its
    /// value at the start and, for each entry, the sum of the magnitudes
    /// of the other coefficients (the powers of `θ ∈ [0, 1]` lie in `[0, 1]`).
    #[inline]
    pub fn bounds(&self) -> (SVector<f64, N>, SVector<f64, N>) {
        let p = &self.p;
        (p[0], p[1].abs() + p[2].abs() + p[3].abs() + p[4].abs())
    }

    /// The interpolated state at time `t` (within the step).
    #[inline]
    pub fn eval(&self, t: f64) -> SVector<f64, N> {
        let th = (t - self.t0) * self.inv_h;
        let p = &self.p;
        p[0] + (p[1] + (p[2] + (p[3] + p[4] * th) * th) * th) * th
    }
}

/// Attempts one step of size `h` from `(t, y)`, given the rate `k1` at `(t, y)`.
#[inline(always)]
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
    let y_new = y + (k1.dx * A71 + k2.dx * A72 + k3.dx * A73 + k4.dx * A74 + k5.dx * A75 + k6.dx * A76) * h;
    let k7 = f(t + h, &y_new);
    let e = (k1.dx * E1 + k2.dx * E2 + k3.dx * E3 + k4.dx * E4 + k5.dx * E5 + k6.dx * E6 + k7.dx * E7) * h;
    let scale = tol.atol + tol.rtol * y.norm().max(y_new.norm());
    let err = e.norm() / scale;

    let mut dq = [0.0; Q];
    for (i, q) in dq.iter_mut().enumerate() {
        *q = (k1.dq[i] * A71
            + k2.dq[i] * A72
            + k3.dq[i] * A73
            + k4.dq[i] * A74
            + k5.dq[i] * A75
            + k6.dq[i] * A76)
            * h;
    }

    let power = |j: usize| {
        (k1.dx * R[0][j]
            + k2.dx * R[1][j]
            + k3.dx * R[2][j]
            + k4.dx * R[3][j]
            + k5.dx * R[4][j]
            + k6.dx * R[5][j]
            + k7.dx * R[6][j])
            * h
    };
    let dense = Dense { t0: t, inv_h: 1.0 / h, p: [*y, k1.dx * h, power(0), power(1), power(2)] };
    Attempt { y: y_new, k_end: k7, dq, err, dense }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// The Butcher tableau as arrays: `(c, a, b)`, `b` the fifth-order weights.
    fn tableau() -> ([f64; 7], [[f64; 7]; 7], [f64; 7]) {
        let c = [0.0, C2, C3, C4, C5, 1.0, 1.0];
        let mut a = [[0.0; 7]; 7];
        a[1][..1].copy_from_slice(&[A21]);
        a[2][..2].copy_from_slice(&[A31, A32]);
        a[3][..3].copy_from_slice(&[A41, A42, A43]);
        a[4][..4].copy_from_slice(&[A51, A52, A53, A54]);
        a[5][..5].copy_from_slice(&[A61, A62, A63, A64, A65]);
        a[6][..6].copy_from_slice(&[A71, A72, A73, A74, A75, A76]);
        let b = [A71, A72, A73, A74, A75, A76, 0.0];
        (c, a, b)
    }

    /// A rooted tree as the list of its root's subtrees.
    #[derive(Clone)]
    struct Tree(Vec<Tree>);

    impl Tree {
        fn order(&self) -> usize {
            1 + self.0.iter().map(Tree::order).sum::<usize>()
        }
        fn density(&self) -> f64 {
            self.order() as f64 * self.0.iter().map(Tree::density).product::<f64>()
        }
        /// The stage weights `Φ_i(t)`.
        fn weights(&self, a: &[[f64; 7]; 7]) -> [f64; 7] {
            let mut v = [1.0; 7];
            for child in &self.0 {
                let w = child.weights(a);
                for (i, vi) in v.iter_mut().enumerate() {
                    *vi *= (0..7).map(|j| a[i][j] * w[j]).sum::<f64>();
                }
            }
            v
        }
    }

    /// Every rooted tree of order `n` (with repeats, which do no harm here).
    fn trees(n: usize) -> Vec<Tree> {
        if n == 1 {
            return vec![Tree(vec![])];
        }
        // Forests of total order n − 1, children in nonincreasing order.
        fn forests(m: usize, largest: usize) -> Vec<Vec<Tree>> {
            if m == 0 {
                return vec![vec![]];
            }
            let mut out = Vec::new();
            for s in (1..=largest.min(m)).rev() {
                for t in trees(s) {
                    for mut rest in forests(m - s, s) {
                        rest.insert(0, t.clone());
                        out.push(rest);
                    }
                }
            }
            out
        }
        forests(n - 1, n - 1).into_iter().map(Tree).collect()
    }

    fn residual(weights: &[f64; 7], tree: &Tree, a: &[[f64; 7]; 7], theta: f64) -> f64 {
        let phi = tree.weights(a);
        let sum: f64 = weights.iter().zip(&phi).map(|(b, p)| b * p).sum();
        sum - theta.powi(tree.order() as i32) / tree.density()
    }

    #[test]
    fn the_pair_has_orders_five_and_four() {
        let (c, a, b) = tableau();
        for i in 0..7 {
            assert!((a[i].iter().sum::<f64>() - c[i]).abs() < 1e-14, "row {i}");
        }
        let e = [E1, E2, E3, E4, E5, E6, E7];
        let b_hat: [f64; 7] = std::array::from_fn(|i| b[i] - e[i]);
        for n in 1..=5 {
            for t in trees(n) {
                assert!(residual(&b, &t, &a, 1.0).abs() < 1e-13, "order {n}");
                if n <= 4 {
                    assert!(residual(&b_hat, &t, &a, 1.0).abs() < 1e-13, "embedded, order {n}");
                }
            }
        }
        // The embedded solution is of order four only: some fifth-order condition fails.
        assert!(trees(5).iter().any(|t| residual(&b_hat, t, &a, 1.0).abs() > 1e-5));
    }

    #[test]
    fn the_continuous_extension_has_order_four_and_ends_on_the_solution() {
        let (_, a, b) = tableau();
        let weights = |th: f64| -> [f64; 7] {
            std::array::from_fn(|i| {
                let linear = if i == 0 { th } else { 0.0 };
                linear + R[i][0] * th.powi(2) + R[i][1] * th.powi(3) + R[i][2] * th.powi(4)
            })
        };
        for (i, w) in weights(1.0).iter().enumerate() {
            assert!((w - b[i]).abs() < 1e-13, "b_{i}(1)");
        }
        for th in [0.1, 0.37, 0.5, 0.8, 1.0] {
            for n in 1..=4 {
                for t in trees(n) {
                    assert!(residual(&weights(th), &t, &a, th).abs() < 1e-13, "θ = {th}, order {n}");
                }
            }
        }
    }

    fn oscillator(t: f64, x: &Vector2<f64>) -> Rate<2, 1> {
        Rate { dx: Vector2::new(x[1], -x[0] + t.cos()), dq: [1.0] }
    }

    fn exact(t: f64) -> f64 {
        t.cos() + 0.5 * t * t.sin()
    }

    /// Integrates to `t_end` with step control and returns (x1 error, steps, ∫1).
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
    fn meets_the_tolerance_and_tightening_it_helps() {
        let (e_loose, n_loose, _) = run(1e-6, 10.0);
        let (e_tight, n_tight, elapsed) = run(1e-10, 10.0);
        assert!(e_loose < 1e-4, "{e_loose}");
        assert!(e_tight < 1e-8, "{e_tight}");
        assert!(e_tight < e_loose / 100.0);
        assert!(n_tight > n_loose);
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
        assert_eq!(a.dense.eval(0.0), y);
        assert!((a.dense.eval(h) - a.y).norm() < 1e-14);
        // The bounds hold the interpolant over the whole step.
        let (centre, radius) = a.dense.bounds();
        for i in 0..=50 {
            let x = a.dense.eval(h * i as f64 / 50.0);
            assert!(((x - centre).abs() - radius).max() <= 1e-15);
        }
    }
}
