//! Synthetic but realistic inputs for every figure, and [`render_all`] to draw them.
//!
//! The tests render these, and `cargo run -p etcosim-plot --example gallery -- DIR` writes them
//! all so a person can look at each figure after a change. The trajectory and control signal
//! come from a small event-triggered simulation of the paper's Example 2 (a second-order
//! system with a sector-bounded spring, `u = −(x₂ + e)`, an event when `|e| ≥ 0.3 |x|`); the
//! latency data are seeded log-normal samples with a heavy tail, so every run draws the same.

use std::path::{Path, PathBuf};

use crate::{
    ComparisonRow, ControlPlot, Format, IntervalHistogram, L2Curve, L2GainPlot, LogCountHistogram,
    PercentileCurves, PlotError, TableComparison, TrajectoryPlot, render_control, render_interval_histogram,
    render_l2_gain, render_log_count_histogram, render_percentile_curves, render_table_comparison,
    render_trajectory,
};

/// A simulated run: samples every 10 ms, and the control updates.
struct Run {
    t: Vec<f64>,
    x1: Vec<f64>,
    x2: Vec<f64>,
    event_times: Vec<f64>,
    u: Vec<f64>,
}

/// Example 2 of the paper under a relative event rule, RK4 with a 1 ms step.
fn simulate(t_end: f64) -> Run {
    let h = |r: f64| 1.5 * r + 0.5 * r.sin();
    let dt = 1e-3;
    let steps = (t_end / dt).round() as usize;
    let mut x = [0.87f64, 0.5];
    let mut held_x2 = x[1];
    let mut run = Run { t: vec![], x1: vec![], x2: vec![], event_times: vec![0.0], u: vec![-held_x2] };
    let f = |t: f64, x: [f64; 2], u: f64| {
        let norm = x[0].hypot(x[1]);
        let w = 0.15 * norm * (3.0 * t).sin();
        [x[1], -h(x[0]) + u + w]
    };
    for k in 0..=steps {
        let t = k as f64 * dt;
        if k % 10 == 0 {
            run.t.push(t);
            run.x1.push(x[0]);
            run.x2.push(x[1]);
        }
        if (held_x2 - x[1]).abs() >= 0.3 * x[0].hypot(x[1]) && k > 0 {
            held_x2 = x[1];
            run.event_times.push(t);
            run.u.push(-held_x2);
        }
        let u = -held_x2;
        let k1 = f(t, x, u);
        let k2 = f(t + dt / 2.0, [x[0] + dt / 2.0 * k1[0], x[1] + dt / 2.0 * k1[1]], u);
        let k3 = f(t + dt / 2.0, [x[0] + dt / 2.0 * k2[0], x[1] + dt / 2.0 * k2[1]], u);
        let k4 = f(t + dt, [x[0] + dt * k3[0], x[1] + dt * k3[1]], u);
        for i in 0..2 {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    run
}

/// State trajectories of a 10 s run of Example 2, with its events.
pub fn trajectory() -> TrajectoryPlot {
    let run = simulate(10.0);
    TrajectoryPlot {
        title: "Example 2: system's trajectory, x₀ = [0.87, 0.5]ᵀ".into(),
        t: run.t,
        states: vec![("x₁".into(), run.x1), ("x₂".into(), run.x2)],
        event_times: run.event_times,
    }
}

/// The held control input of the same run as [`trajectory`].
pub fn control() -> ControlPlot {
    let run = simulate(10.0);
    ControlPlot {
        title: "Example 2: actuator signal (zero-order hold)".into(),
        event_times: run.event_times,
        inputs: vec![("u = −(x₂ + e)".into(), run.u)],
        t_end: 10.0,
    }
}

/// Inter-event intervals of a 100 s run.
pub fn interval_histogram() -> IntervalHistogram {
    let run = simulate(100.0);
    let intervals_s = run.event_times.windows(2).map(|w| w[1] - w[0]).collect();
    IntervalHistogram { title: "Example 2: inter-event intervals over 100 s".into(), intervals_s, bins: 40 }
}

/// Four scenarios' sides of the gain inequality for Γ = ½ (Example 1), ratios rising to a plateau under
/// bounds that fall towards Γ² as `∫|w|²` grows.
pub fn l2_gain() -> L2GainPlot {
    let t: Vec<f64> = (0..=1000).map(|k| f64::from(k) * 0.01).collect();
    let gamma_sq = 0.25;
    let scenarios = [
        ("continuous time", 0.17, 0.8, 0.9),
        ("Section 3 rule", 0.13, 1.1, 1.2),
        ("Section 4.1 rule", 0.095, 1.4, 1.5),
        ("Section 4.2 rule", 0.07, 1.8, 1.9),
    ];
    let curves = scenarios
        .iter()
        .map(|&(label, plateau, tau, mu)| {
            let w_energy = |t: f64| 0.05 * t + 0.01 * (1.0 - (2.0 * t).cos());
            L2Curve {
                label: label.into(),
                ratio: t
                    .iter()
                    .map(|&t| plateau * (1.0 - (-t / tau).exp()) * (1.0 + 0.04 * (1.5 * t).sin()))
                    .collect(),
                bound: t.iter().map(|&t| gamma_sq + mu / w_energy(t)).collect(),
            }
        })
        .collect();
    L2GainPlot { title: "Example 1: verification of L2-gain, x₀ = 1, Γ = ½".into(), t, curves, gamma_sq }
}

/// A small deterministic generator (SplitMix64) for the latency samples.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// Hops with their median latency (µs), log-normal spread and tail fraction.
const HOPS: [(&str, f64, f64, f64); 3] = [
    ("plant → detector", 9.0, 0.30, 0.001),
    ("detector → controller", 14.0, 0.35, 0.002),
    ("controller → plant", 22.0, 0.40, 0.003),
];

/// Sorted latency samples in µs of one hop: log-normal body, log-uniform tail to 1 ms.
fn latency_samples(seed: u64, median: f64, sigma: f64, tail: f64) -> Vec<f64> {
    let mut rng = SplitMix(seed);
    let mut v: Vec<f64> = (0..200_000)
        .map(|_| {
            if rng.uniform() < tail {
                80.0 * (1000.0f64 / 80.0).powf(rng.uniform())
            } else {
                median * (sigma * rng.normal()).exp()
            }
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Percentile curves of three hops (5–60 µs body, tail to 1 ms), HdrHistogram style.
pub fn percentile_curves() -> PercentileCurves {
    let curves = HOPS
        .iter()
        .enumerate()
        .map(|(i, &(name, median, sigma, tail))| {
            let v = latency_samples(i as u64 + 1, median, sigma, tail);
            let mut points: Vec<(f64, f64)> = (0..=110)
                .map(|j| {
                    let p = 100.0 * (1.0 - 10f64.powf(-f64::from(j) * 0.05));
                    let k = ((p / 100.0 * v.len() as f64) as usize).min(v.len() - 1);
                    (p, v[k])
                })
                .collect();
            points.push((100.0, v[v.len() - 1]));
            (name.to_string(), points)
        })
        .collect();
    PercentileCurves {
        title: "Per-hop latency by percentile (200 000 samples each)".into(),
        unit: "µs".into(),
        curves,
    }
}

/// Histograms of the same samples as [`percentile_curves`], 30 log-spaced buckets a decade.
pub fn log_count_histogram() -> LogCountHistogram {
    let edges: Vec<f64> = (0..=100).map(|k| 10f64.powf(f64::from(k) / 30.0)).collect();
    let series = HOPS
        .iter()
        .enumerate()
        .map(|(i, &(name, median, sigma, tail))| {
            let v = latency_samples(i as u64 + 1, median, sigma, tail);
            let buckets = edges
                .windows(2)
                .map(|w| {
                    let count = v.partition_point(|x| *x < w[1]) - v.partition_point(|x| *x < w[0]);
                    (w[0], w[1], count as u64)
                })
                .collect();
            (name.to_string(), buckets)
        })
        .collect();
    LogCountHistogram { title: "Per-hop latency histogram".into(), unit: "µs".into(), series }
}

/// The paper's Tables 1–4 as `(row label, paper value)`, for samples or minimum intervals.
fn paper_tables(min_interval: bool) -> Vec<(String, f64)> {
    // Per example: for 10, 30, 100 s, the static (§3), continuous (§4.1), discrete (§4.2) rules.
    let samples = [
        ("Ex1", [[40.0, 11.0, 10.0], [120.0, 48.0, 38.0], [400.0, 286.0, 318.0]]),
        ("Ex2", [[47.0, 6.0, 3.0], [139.0, 89.0, 8.0], [466.0, 415.0, 70.0]]),
        ("Ex3", [[420.0, 8.0, 10.0], [1190.0, 23.0, 30.0], [3882.0, 75.0, 100.0]]),
    ];
    let minimum = [
        ("Ex1", [[0.24, 0.66, 1.1], [0.24, 0.46, 0.27], [0.24, 0.25, 0.25]]),
        ("Ex2", [[0.09, 1.21, 4.0], [0.09, 0.1, 4.0], [0.09, 0.09, 0.49]]),
        ("Ex3", [[0.007, 0.61, 1.0], [0.007, 0.57, 1.0], [0.007, 0.53, 1.0]]),
    ];
    let lambda_samples = [[149.0, 152.0, 176.0, 420.0], [8.0; 4], [10.0; 4]];
    let lambda_minimum = [[0.023, 0.022, 0.019, 0.007], [0.670, 0.669, 0.680, 0.610], [0.999; 4]];
    let rules = ["static", "cont", "disc"];
    let mut rows = Vec::new();
    for (example, table) in if min_interval { minimum } else { samples } {
        for (time, values) in ["10 s", "30 s", "100 s"].iter().zip(table) {
            for (rule, value) in rules.iter().zip(values) {
                rows.push((format!("{example} {rule} {time}"), value));
            }
        }
    }
    let lambdas = ["10⁻³", "10⁻²", "10⁻¹", "1"];
    for (rule, values) in rules.iter().zip(if min_interval { lambda_minimum } else { lambda_samples }) {
        for (lambda, value) in lambdas.iter().zip(values) {
            rows.push((format!("Ex3 {rule} λ = {lambda}"), value));
        }
    }
    rows
}

/// `paper` rows with "our" values a few per cent off (deterministically).
fn comparison_rows(min_interval: bool) -> Vec<ComparisonRow> {
    let mut rng = SplitMix(7);
    paper_tables(min_interval)
        .into_iter()
        .map(|(label, paper)| ComparisonRow {
            label,
            ours: paper * (1.0 + 0.12 * (rng.uniform() - 0.5)),
            paper: Some(paper),
        })
        .collect()
}

/// Number of samples, ours against Tables 1–4 (39 rows, log axis).
pub fn samples_comparison() -> TableComparison {
    TableComparison {
        title: "Number of samples: ours vs. paper (Tables 1–4)".into(),
        rows: comparison_rows(false),
        value_label: "number of samples (log scale)".into(),
        log_scale: true,
    }
}

/// Minimum inter-event time, ours against Tables 1–4 (39 rows, log axis).
pub fn min_interval_comparison() -> TableComparison {
    TableComparison {
        title: "Minimum inter-event time: ours vs. paper (Tables 1–4)".into(),
        rows: comparison_rows(true),
        value_label: "minimum inter-event time [s] (log scale)".into(),
        log_scale: true,
    }
}

/// Renders every sample figure into `dir` and returns the paths written.
pub fn render_all(dir: &Path, formats: &[Format]) -> Result<Vec<PathBuf>, PlotError> {
    let mut paths = Vec::new();
    paths.extend(render_trajectory(&trajectory(), dir, "trajectory", formats)?);
    let mut dense = trajectory();
    dense.title = "Example 2: system's trajectory with 4000 events".into();
    dense.event_times = (0..4000).map(|k| f64::from(k) * 2.5e-3).collect();
    paths.extend(render_trajectory(&dense, dir, "trajectory_dense", formats)?);
    paths.extend(render_control(&control(), dir, "control", formats)?);
    paths.extend(render_interval_histogram(&interval_histogram(), dir, "intervals", formats)?);
    paths.extend(render_l2_gain(&l2_gain(), dir, "l2_gain", formats)?);
    paths.extend(render_percentile_curves(&percentile_curves(), dir, "latency_percentiles", formats)?);
    paths.extend(render_log_count_histogram(&log_count_histogram(), dir, "latency_histogram", formats)?);
    paths.extend(render_table_comparison(&samples_comparison(), dir, "compare_samples", formats)?);
    paths.extend(render_table_comparison(&min_interval_comparison(), dir, "compare_min_interval", formats)?);
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    #[test]
    fn simulation_decays_with_a_few_dozen_events() {
        let run = simulate(10.0);
        assert_eq!(run.t.len(), 1001);
        assert!((20..=200).contains(&run.event_times.len()), "{}", run.event_times.len());
        assert!(run.x1.last().unwrap().abs() < 0.1);
    }

    #[test]
    fn comparison_has_39_rows() {
        assert_eq!(samples_comparison().rows.len(), 39);
        assert_eq!(min_interval_comparison().rows.len(), 39);
    }

    #[test]
    fn render_all_writes_every_file() {
        let dir = TempDir::new("gallery");
        let paths = render_all(dir.path(), &Format::ALL).unwrap();
        assert_eq!(paths.len(), 18);
        assert!(paths.iter().all(|p| std::fs::metadata(p).is_ok_and(|m| m.len() > 0)));
    }
}
