//! Builds the figures of a run folder or a reproduction from their data and
//! hands them to `etcosim-plot` (PNG and SVG side by side).

use anyhow::{Context, Result};
use etcosim_core::metrics::l2_certificate;
use etcosim_core::paper::Row;
use etcosim_core::report::LatencyBreakdown;
use etcosim_core::scenario::Scenario;
use etcosim_plot::{
    ComparisonRow, ControlPlot, Format, HopBar, IntervalHistogram, L2Curve, L2GainPlot, LogCountHistogram,
    PercentileCurves, StageBreakdown, TableComparison, TrajectoryPlot, render_control,
    render_interval_histogram, render_l2_gain, render_log_count_histogram, render_percentile_curves,
    render_stage_breakdown, render_table_comparison, render_trajectory,
};
use std::path::Path;

/// What the run figures are drawn from: the trajectory samples and the events
/// (as written to `trajectory.csv` and `events.csv`).
#[derive(Clone, Debug, Default)]
pub struct RunSeries {
    /// Sample times.
    pub t: Vec<f64>,
    /// One vector per state component.
    pub x: Vec<Vec<f64>>,
    /// `∫|z|²` at each sample.
    pub z_energy: Vec<f64>,
    /// `∫|w|²` at each sample.
    pub w_energy: Vec<f64>,
    /// Event times.
    pub event_times: Vec<f64>,
    /// Control after each event, one vector per input.
    pub event_u: Vec<Vec<f64>>,
    /// Final time.
    pub t_end: f64,
}

/// A latency histogram for the figures: name, percentile curve (%, ns) and
/// buckets (low ns, high ns, count).
pub type LatencySeries = (String, Vec<(f64, f64)>, Vec<(f64, f64, u64)>);

/// The file stems [`run_plots`] and [`breakdown_plot`] write (each as `.png` and `.svg`).
pub const RUN_PLOTS: [&str; 7] = [
    "trajectory",
    "control",
    "intervals",
    "l2_gain",
    "latency_percentiles",
    "latency_histogram",
    "latency_breakdown",
];

/// Writes `latency_breakdown`: a bar per hop stacked from the means of its
/// stages (`report.json`'s `latency_breakdown_ns`), the total's p50 and p99 beside it.
pub fn breakdown_plot(dir: &Path, scenario: &str, b: &LatencyBreakdown) -> Result<()> {
    let us = |ns: f64| ns / 1e3;
    let hops = b
        .iter()
        .into_iter()
        .filter_map(|(name, h)| h.filter(|h| h.total.count > 0).map(|h| (name, h)))
        .map(|(name, h)| HopBar {
            label: name.replace("_to_", " → "),
            stages: [h.compute.mean, h.publish.mean, h.queue.mean, h.wake.mean].map(us),
            total_p50_p99: Some((us(h.total.p50 as f64), us(h.total.p99 as f64))),
        })
        .collect();
    let plot = StageBreakdown {
        title: format!("{scenario}: where each hop's time goes (sender's read → receiver's read)"),
        unit: "µs".into(),
        hops,
    };
    render_stage_breakdown(&plot, dir, "latency_breakdown", &Format::ALL[..])
        .context("plotting the latency breakdown")?;
    Ok(())
}

/// The file stem of the figure `sim --monte-carlo` adds (`.png` and `.svg`).
pub const MONTE_CARLO_PLOT: &str = "monte_carlo_min_intervals";

/// Writes the histogram, over the initial states of a sweep, of each run's
/// minimum inter-event time before `horizon_s` (the worst case, the median and
/// the mean marked).
pub fn monte_carlo_plot(dir: &Path, s: &Scenario, min_intervals_s: &[f64], horizon_s: f64) -> Result<()> {
    render_interval_histogram(
        &IntervalHistogram {
            title: format!(
                "{}: each run's minimum inter-event time, {} initial states, t < {horizon_s} s",
                s.name,
                min_intervals_s.len()
            ),
            intervals_s: min_intervals_s.to_vec(),
            bins: 30,
        },
        dir,
        MONTE_CARLO_PLOT,
        &Format::ALL[..],
    )
    .context("plotting the Monte Carlo minima")?;
    Ok(())
}

/// Writes the figures of one run into `dir`: trajectory with events, the held
/// control, the inter-event histogram, the L2-gain check (example plants) and,
/// for process runs, the latency percentile curves and histogram.
pub fn run_plots(dir: &Path, s: &Scenario, data: &RunSeries, latency: &[LatencySeries]) -> Result<()> {
    let formats = &Format::ALL[..];
    let name = &s.name;
    let states = data.x.iter().enumerate().map(|(i, v)| (format!("x{}", sub(i)), v.clone())).collect();
    render_trajectory(
        &TrajectoryPlot {
            title: format!("{name}: state trajectory, {} events marked", data.event_times.len()),
            t: data.t.clone(),
            states,
            event_times: data.event_times.clone(),
        },
        dir,
        "trajectory",
        formats,
    )
    .context("plotting the trajectory")?;
    let inputs = data.event_u.iter().enumerate().map(|(i, v)| (format!("u{}", sub(i)), v.clone())).collect();
    render_control(
        &ControlPlot {
            title: format!("{name}: actuator signal (zero-order hold)"),
            event_times: data.event_times.clone(),
            inputs,
            t_end: data.t_end,
        },
        dir,
        "control",
        formats,
    )
    .context("plotting the control signal")?;
    let intervals: Vec<f64> = data.event_times.windows(2).map(|w| w[1] - w[0]).collect();
    render_interval_histogram(
        &IntervalHistogram {
            title: format!("{name}: inter-event intervals"),
            intervals_s: intervals,
            bins: 40,
        },
        dir,
        "intervals",
        formats,
    )
    .context("plotting the inter-event histogram")?;
    if let Some(cert) = l2_certificate(s, &s.x0_state()) {
        let ratio = data
            .z_energy
            .iter()
            .zip(&data.w_energy)
            .map(|(z, w)| if *w > 0.0 { z / w } else { f64::NAN })
            .collect();
        let bound = data
            .w_energy
            .iter()
            .map(|w| if *w > 0.0 { cert.gamma_sq + cert.mu / w } else { f64::NAN })
            .collect();
        render_l2_gain(
            &L2GainPlot {
                title: format!("{name}: verification of the L2 gain (eq. eq_ex_gamma)"),
                t: data.t.clone(),
                curves: vec![L2Curve { label: s.rule.kind().to_string(), ratio, bound }],
                gamma_sq: cert.gamma_sq,
            },
            dir,
            "l2_gain",
            formats,
        )
        .context("plotting the L2-gain check")?;
    }
    if !latency.is_empty() {
        let curves = latency
            .iter()
            .map(|(n, c, _)| (n.clone(), c.iter().map(|(p, v)| (*p, v / 1000.0)).collect()))
            .collect();
        render_percentile_curves(
            &PercentileCurves { title: format!("{name}: latency percentiles"), unit: "µs".into(), curves },
            dir,
            "latency_percentiles",
            formats,
        )
        .context("plotting the latency percentiles")?;
        let series = latency
            .iter()
            .map(|(n, _, b)| {
                (n.clone(), b.iter().map(|(lo, hi, c)| (lo / 1000.0, hi / 1000.0, *c)).collect())
            })
            .collect();
        render_log_count_histogram(
            &LogCountHistogram { title: format!("{name}: latency histogram"), unit: "µs".into(), series },
            dir,
            "latency_histogram",
            formats,
        )
        .context("plotting the latency histogram")?;
    }
    Ok(())
}

/// Figures of `reproduce`: ours next to the paper's, per quantity. The two
/// are drawn at the same time, one on another thread: they are what
/// `reproduce` does after its runs, on one core while the other idled.
pub fn reproduce_plots(dir: &Path, rows: &[Row]) -> Result<()> {
    let label = |r: &Row| {
        let lambda = r.lambda.map_or(String::new(), |l| format!(" λ={l}"));
        format!("Ex{} {}{} {} s", r.example, r.rule.name(), lambda, r.horizon_s)
    };
    let compared: Vec<&Row> = rows.iter().filter(|r| r.paper_samples.is_some()).collect();
    let samples = TableComparison {
        title: "Number of samples: ours vs. the paper (Tables 1–4)".into(),
        rows: compared
            .iter()
            .map(|r| ComparisonRow { label: label(r), ours: r.samples, paper: r.paper_samples })
            .collect(),
        value_label: "mean number of samples".into(),
        log_scale: true,
    };
    let mins = TableComparison {
        title: "Minimum inter-event time: ours vs. the paper (Tables 1–4)".into(),
        rows: compared
            .iter()
            .map(|r| ComparisonRow {
                label: label(r),
                ours: r.min_inter_event_s.unwrap_or(f64::NAN),
                paper: r.paper_min_inter_event_s,
            })
            .collect(),
        value_label: "mean minimum inter-event time (s)".into(),
        log_scale: true,
    };
    let (drawn_samples, drawn_mins) = std::thread::scope(|scope| {
        let other =
            scope.spawn(|| render_table_comparison(&mins, dir, "reproduce_min_inter_event", &Format::ALL));
        let here = render_table_comparison(&samples, dir, "reproduce_samples", &Format::ALL);
        (here, other.join())
    });
    drawn_samples.context("plotting the sample counts")?;
    drawn_mins
        .map_err(|_| anyhow::anyhow!("plotting the minimum inter-event times panicked"))?
        .context("plotting the minimum inter-event times")?;
    Ok(())
}

/// Subscript digits for labels (x₀, u₁).
fn sub(i: usize) -> String {
    i.to_string().chars().map(|c| char::from_u32(0x2080 + c.to_digit(10).unwrap_or(0)).unwrap_or(c)).collect()
}

/// Reads `trajectory.csv` and the event columns of `events.csv` back into series.
pub fn read_series(dir: &Path, n: usize, m: usize) -> Result<RunSeries> {
    let mut out = RunSeries { x: vec![Vec::new(); n], ..RunSeries::default() };
    let traj = std::fs::read_to_string(dir.join("trajectory.csv")).context("reading trajectory.csv")?;
    let mut lines = traj.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (zc, wc) = (col("z_energy"), col("w_energy"));
    for line in lines {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect();
        if f.len() < 2 + n {
            continue;
        }
        out.t.push(f[1]);
        for i in 0..n {
            out.x[i].push(f[2 + i]);
        }
        out.z_energy.push(zc.and_then(|c| f.get(c).copied()).unwrap_or(f64::NAN));
        out.w_energy.push(wc.and_then(|c| f.get(c).copied()).unwrap_or(f64::NAN));
    }
    out.t_end = out.t.last().copied().unwrap_or(0.0);
    out.event_u = vec![Vec::new(); m];
    let events = std::fs::read_to_string(dir.join("events.csv")).context("reading events.csv")?;
    for line in events.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 3 + n + m {
            continue;
        }
        out.event_times.push(f[2].parse().unwrap_or(f64::NAN));
        for i in 0..m {
            out.event_u[i].push(f[3 + n + i].parse().unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}
