//! Monte Carlo over initial conditions, spread over all cores.
//!
//! Initial conditions are drawn uniformly from the ball `|x0| ≤ ε` (an
//! interval for a scalar plant, a disc for a planar one, as in the paper).
//! Each run is independent and results are returned in input order, so a
//! sweep gives the same numbers whatever the number of threads.
//!
//! [`sweep_grid`] runs a scenario from many initial states on the tick grid
//! (the same [`simulate_grid`] as `etcosim sim` and the lockstep processes),
//! and [`summarise`] reduces the runs to what a table cell shows: the mean
//! number of samples and mean minimum inter-event time (the paper's
//! statistics), the worst case over all runs, and the L2 check per run.

use crate::State;
use crate::closed_loop::{GridOptions, simulate_grid};
use crate::metrics::{IntervalStats, L2Check, interval_stats, l2_certificate};
use crate::rng::Xoshiro256;
use crate::scenario::Scenario;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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

/// Runs `job` on every item on all cores, handing the items out one at a
/// time in their order, and returns the results in that order. With items
/// sorted by decreasing cost (longest first), the last to start are the
/// cheapest, so the cores run out of work together; [`par_map`]'s halving
/// split can leave one core with a long item at the end while the other
/// has nothing left.
pub fn par_map_in_order<T, R, F>(items: &[T], job: F) -> Vec<R>
where
    T: Sync,
    R: Send,
    F: Fn(&T) -> R + Sync + Send,
{
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let workers = rayon::current_num_threads().clamp(1, items.len().max(1));
    let parts: Vec<Vec<(usize, R)>> = (0..workers)
        .into_par_iter()
        .map(|_| {
            let mut mine = Vec::new();
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                mine.push((i, job(item)));
            }
            mine
        })
        .collect();
    let mut out: Vec<Option<R>> = std::iter::repeat_with(|| None).take(items.len()).collect();
    for (i, r) in parts.into_iter().flatten() {
        out[i] = Some(r);
    }
    out.into_iter().map(|r| r.expect("every item ran once")).collect()
}

/// One run of a sweep, reduced to what its summary needs (its events are
/// not kept: a million runs of thousands of events each would not fit).
#[derive(Clone, Debug, PartialEq)]
pub struct GridRun {
    /// Initial state.
    pub x0: State,
    /// Inter-event statistics up to each horizon of the sweep, in its order.
    pub by_horizon: Vec<IntervalStats>,
    /// The paper's L2 check (eq_ex_gamma) over the whole run, where the plant has a certificate.
    pub l2_holds: Option<bool>,
    /// Tick at which the state stopped being finite, if it did.
    pub diverged_at: Option<u64>,
}

impl GridRun {
    /// A run from `x0` whose events came at `event_times`, summarised at `horizons`.
    pub fn new(
        x0: State,
        event_times: &[f64],
        horizons: &[f64],
        l2_holds: Option<bool>,
        diverged_at: Option<u64>,
    ) -> Self {
        let by_horizon = horizons.iter().map(|h| interval_stats(event_times, *h)).collect();
        GridRun { x0, by_horizon, l2_holds, diverged_at }
    }
}

/// Runs `scenario`'s loop on the tick grid from each of `x0s` in parallel
/// (results in input order), each summarised at `horizons`; `done` is called
/// after each run (progress).
pub fn sweep_grid(
    scenario: &Scenario,
    x0s: &[State],
    opts: &GridOptions,
    horizons: &[f64],
    done: impl Fn() + Sync,
) -> Vec<GridRun> {
    let model = scenario.loop_model();
    let opts = GridOptions { trajectory_every: 0, ..*opts };
    par_map(x0s, |x0| {
        let out = simulate_grid(&model, *x0, &opts);
        let l2_holds =
            l2_certificate(scenario, x0).map(|c| L2Check::new(c, out.z_energy, out.w_energy).holds);
        let times: Vec<f64> = out.events.iter().map(|e| e.event.t).collect();
        done();
        GridRun::new(*x0, &times, horizons, l2_holds, out.diverged_at)
    })
}

/// The runs of a sweep up to one horizon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HorizonSummary {
    /// Horizon, s: events at `t < horizon` count.
    pub horizon_s: f64,
    /// Runs summarised (those that did not diverge).
    pub runs: usize,
    /// Mean number of samples (events) per run.
    pub samples_mean: f64,
    /// Fewest samples of any run.
    pub samples_min: usize,
    /// Most samples of any run.
    pub samples_max: usize,
    /// Standard error of `samples_mean` (sample standard deviation over
    /// `√runs`); `None` with fewer than two runs.
    pub samples_std_error: Option<f64>,
    /// Mean over runs of each run's minimum inter-event time (the paper's
    /// statistic); runs with fewer than two events are left out.
    pub min_interval_mean_s: Option<f64>,
    /// Standard error of `min_interval_mean_s`; `None` with fewer than two
    /// runs that have an interval.
    pub min_interval_std_error_s: Option<f64>,
    /// The smallest inter-event time of any run: the worst case a timing budget must meet.
    pub min_interval_min_s: Option<f64>,
    /// The initial state of that run (first `n` entries).
    pub worst_x0: Option<Vec<f64>>,
    /// Mean over runs of each run's mean inter-event time.
    pub mean_interval_mean_s: Option<f64>,
    /// Runs with fewer than two events before the horizon.
    pub runs_without_interval: usize,
}

/// A whole sweep, as `etcosim sim --monte-carlo` reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// Initial conditions run.
    pub initial_conditions: usize,
    /// Radius of the ball they were drawn from.
    pub radius: f64,
    /// Seed of the draw.
    pub seed: u64,
    /// Per horizon, in increasing order.
    pub horizons: Vec<HorizonSummary>,
    /// Runs whose plant has an L2 certificate (the paper's examples).
    pub l2_checked: usize,
    /// Of those, runs in which `∫|z|² ≤ Γ²∫|w|² + μ(x0)` held.
    pub l2_holds: usize,
    /// Runs whose state stopped being finite (left out of the horizons).
    pub diverged: usize,
    /// Initial states of the first few diverged runs (first `n` entries).
    pub diverged_x0: Vec<Vec<f64>>,
}

/// The statistics of many runs at one horizon, each run given by its
/// inter-event statistics there and its initial state (of dimension `n`).
/// `reproduce` reads its table cells from this too.
pub fn horizon_summary(horizon_s: f64, runs: &[(IntervalStats, &State)], n: usize) -> HorizonSummary {
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let counts: Vec<usize> = runs.iter().map(|(s, _)| s.count).collect();
    let counts_f: Vec<f64> = counts.iter().map(|&c| c as f64).collect();
    let mins: Vec<f64> = runs.iter().filter_map(|(s, _)| s.min_interval).collect();
    let means: Vec<f64> = runs.iter().filter_map(|(s, _)| s.mean_interval).collect();
    let worst =
        runs.iter().filter_map(|(s, x0)| s.min_interval.map(|m| (m, *x0))).min_by(|a, b| a.0.total_cmp(&b.0));
    HorizonSummary {
        horizon_s,
        runs: runs.len(),
        samples_mean: counts.iter().sum::<usize>() as f64 / counts.len().max(1) as f64,
        samples_min: counts.iter().copied().min().unwrap_or(0),
        samples_max: counts.iter().copied().max().unwrap_or(0),
        samples_std_error: std_error(&counts_f),
        min_interval_mean_s: mean(&mins),
        min_interval_std_error_s: std_error(&mins),
        min_interval_min_s: worst.map(|w| w.0),
        worst_x0: worst.map(|w| w.1.as_slice()[..n].to_vec()),
        mean_interval_mean_s: mean(&means),
        runs_without_interval: runs.len() - mins.len(),
    }
}

/// Standard error of the mean of `v`: the sample standard deviation (with
/// `n − 1`) over `√n`; `None` for fewer than two values.
pub fn std_error(v: &[f64]) -> Option<f64> {
    let n = v.len();
    if n < 2 {
        return None;
    }
    let m = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
    Some((var / n as f64).sqrt())
}

/// Reduces the runs of a sweep (states of dimension `n`, summarised at
/// `horizons` as [`sweep_grid`] was told) to its summary.
pub fn summarise(runs: &[GridRun], n: usize, radius: f64, seed: u64, horizons: &[f64]) -> SweepSummary {
    let head = |x: &State| x.as_slice()[..n].to_vec();
    let finite: Vec<&GridRun> = runs.iter().filter(|r| r.diverged_at.is_none()).collect();
    let horizons = horizons
        .iter()
        .enumerate()
        .map(|(k, &horizon_s)| {
            let at: Vec<_> = finite.iter().filter_map(|r| r.by_horizon.get(k).map(|s| (*s, &r.x0))).collect();
            horizon_summary(horizon_s, &at, n)
        })
        .collect();
    SweepSummary {
        initial_conditions: runs.len(),
        radius,
        seed,
        horizons,
        l2_checked: runs.iter().filter(|r| r.l2_holds.is_some()).count(),
        l2_holds: runs.iter().filter(|r| r.l2_holds == Some(true)).count(),
        diverged: runs.len() - finite.len(),
        diverged_x0: runs.iter().filter(|r| r.diverged_at.is_some()).take(10).map(|r| head(&r.x0)).collect(),
    }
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

    #[test]
    fn par_map_in_order_runs_each_item_once_and_keeps_the_order() {
        let v: Vec<u64> = (0..1000).collect();
        let runs = std::sync::atomic::AtomicUsize::new(0);
        let out = par_map_in_order(&v, |x| {
            runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            x * 2
        });
        assert_eq!(runs.into_inner(), 1000);
        assert!(out.iter().enumerate().all(|(i, &y)| y == 2 * i as u64));
        assert!(par_map_in_order(&[] as &[u64], |x| *x).is_empty());
    }

    fn run(x0: f64, times: &[f64], l2: Option<bool>, diverged: bool) -> GridRun {
        let mut x = State::zeros();
        x[0] = x0;
        GridRun::new(x, times, &[1.0, 2.0], l2, diverged.then_some(7))
    }

    #[test]
    fn the_summary_gives_means_the_worst_run_and_leaves_diverged_runs_out() {
        let runs = [
            run(0.5, &[0.0, 0.3, 0.6, 1.5], Some(true), false),
            run(-0.2, &[0.0, 0.1, 0.5], Some(false), false),
            run(0.9, &[0.0], Some(true), false),
            run(0.7, &[0.0, 0.001], None, true),
        ];
        let s = summarise(&runs, 1, 1.0, 4, &[1.0, 2.0]);
        assert_eq!((s.initial_conditions, s.diverged, s.l2_checked, s.l2_holds), (4, 1, 3, 2));
        assert_eq!(s.diverged_x0, vec![vec![0.7]]);
        let h1 = &s.horizons[0];
        // Before 1 s: 3, 3 and 1 samples; minima 0.3 and 0.1; the third run has none.
        assert_eq!((h1.runs, h1.samples_min, h1.samples_max), (3, 1, 3));
        assert!((h1.samples_mean - 7.0 / 3.0).abs() < 1e-12);
        assert!((h1.min_interval_mean_s.unwrap() - 0.2).abs() < 1e-12);
        assert!((h1.min_interval_min_s.unwrap() - 0.1).abs() < 1e-12);
        // Sample variances 4/3 (counts) and 0.02 (minima), over √3 and √2.
        assert!((h1.samples_std_error.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!((h1.min_interval_std_error_s.unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(h1.worst_x0, Some(vec![-0.2]));
        assert_eq!(h1.runs_without_interval, 1);
        assert!((h1.mean_interval_mean_s.unwrap() - (0.3 + 0.25) / 2.0).abs() < 1e-12);
        // Before 2 s the first run's 0.9 s interval counts too.
        assert_eq!(s.horizons[1].samples_max, 4);
        assert!((s.horizons[1].mean_interval_mean_s.unwrap() - (0.5 + 0.25) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_standard_error_needs_two_values() {
        assert_eq!(std_error(&[]), None);
        assert_eq!(std_error(&[3.0]), None);
        assert_eq!(std_error(&[2.0, 2.0, 2.0]), Some(0.0));
        assert!((std_error(&[1.0, 3.0]).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_sweep_matches_single_runs_from_the_same_states() {
        let s = Scenario::load("example1-static").unwrap();
        let opts = GridOptions {
            h: s.timing.h(),
            substeps: s.timing.substeps,
            ticks: 3000,
            localize: false,
            trajectory_every: 5,
        };
        let x0s = uniform_ball(1, 6, 1.0, 9);
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let horizons = [1.0, 3.0];
        let runs = sweep_grid(&s, &x0s, &opts, &horizons, || {
            calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        });
        assert_eq!(calls.into_inner(), 6);
        for (r, x0) in runs.iter().zip(&x0s) {
            let single = simulate_grid(&s.loop_model(), *x0, &opts);
            let times: Vec<f64> = single.events.iter().map(|e| e.event.t).collect();
            assert_eq!(r.x0, *x0);
            let want: Vec<IntervalStats> = horizons.iter().map(|h| interval_stats(&times, *h)).collect();
            assert_eq!(r.by_horizon, want);
            assert!(want[1].count > 5 && want[0].count < want[1].count, "{want:?}");
            let cert = l2_certificate(&s, x0).unwrap();
            assert_eq!(r.l2_holds, Some(L2Check::new(cert, single.z_energy, single.w_energy).holds));
        }
    }
}
