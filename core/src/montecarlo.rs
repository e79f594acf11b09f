//! Monte Carlo over initial conditions, spread over all cores.
//!
//! Initial conditions are drawn uniformly from the ball `|x0| ≤ ε` (an
//! interval for a scalar plant, a disc for a planar one, as in the paper).
//! Each run is independent and results are returned in input order, so a
//! sweep gives the same numbers whatever the number of threads.

use crate::State;
use crate::rng::Xoshiro256;
use rayon::prelude::*;

/// `count` initial states uniform in the `n`-ball of radius `radius`, seeded.
pub fn uniform_ball(n: usize, count: usize, radius: f64, seed: u64) -> Vec<State> {
    let mut rng = Xoshiro256::seed(seed);
    (0..count)
        .map(|_| {
            let mut x = State::zeros();
            if n == 1 {
                x[0] = rng.uniform(-radius, radius);
                return x;
            }
            // Direction from Gaussians (Box–Muller), radius from U^{1/n}.
            loop {
                for i in 0..n {
                    let u1 = rng.next_f64().max(f64::MIN_POSITIVE);
                    let u2 = rng.next_f64();
                    x[i] = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                }
                let norm = x.norm();
                if norm > 0.0 {
                    let r = radius * rng.next_f64().powf(1.0 / n as f64);
                    x *= r / norm;
                    return x;
                }
            }
        })
        .collect()
}

/// Runs `job` on every item in parallel and returns the results in order.
pub fn par_map<T, R, F>(items: &[T], job: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> R + Sync + Send,
{
    items.par_iter().map(job).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_stay_in_the_ball_and_fill_it() {
        let xs = uniform_ball(2, 4000, 1.0, 3);
        assert!(xs.iter().all(|x| x.norm() <= 1.0));
        // Uniform in the disc: P(|x| ≤ 1/2) = 1/4.
        let inner = xs.iter().filter(|x| x.norm() <= 0.5).count() as f64 / 4000.0;
        assert!((inner - 0.25).abs() < 0.03, "{inner}");
        let xs = uniform_ball(1, 4000, 1.0, 3);
        let neg = xs.iter().filter(|x| x[0] < 0.0).count() as f64 / 4000.0;
        assert!((neg - 0.5).abs() < 0.03);
        assert!(xs.iter().all(|x| x[0].abs() <= 1.0 && x[1] == 0.0));
    }

    #[test]
    fn par_map_keeps_the_order() {
        let v: Vec<u64> = (0..1000).collect();
        let out = par_map(&v, |x| x * 2);
        assert!(out.iter().enumerate().all(|(i, &y)| y == 2 * i as u64));
    }
}
