//! `etcosim sim`: the loop in-process on the tick grid, same run folder as `run`.

use crate::output::{self, fmt_s, progress};
use crate::{CmdResult, Failure, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::closed_loop::{SimOutcome, simulate_grid_impaired};
use etcosim_core::impair::{ImpairSpec, Impairment};
use etcosim_core::metrics::interval_stats;
use etcosim_core::montecarlo::{SweepSummary, summarise, sweep_grid, uniform_ball};
use etcosim_core::report::{Divergence, HorizonEvents, ImpairSetup, PerChannel, Report, Setup};
use etcosim_core::scenario::Scenario;
use etcosim_launch::plots;
use etcosim_launch::report::{add_l2, base_report, grid_options, load_scenario, simulate};
use etcosim_runtime::flags::{NamedFlag, ScenarioOverrides};
use std::path::{Path, PathBuf};

/// Arguments of `etcosim sim`.
#[derive(Args, Debug)]
pub struct SimArgs {
    /// Built-in scenario name or TOML file (default: example1-static).
    pub scenario: Option<String>,
    /// What to override of the scenario.
    #[command(flatten)]
    pub overrides: ScenarioOverrides,
    /// Localise each event inside its tick by bisection, so results converge as h shrinks.
    #[arg(long)]
    pub localize: bool,
    /// Run folder (default runs/<scenario>-sim-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not write plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Horizons (s) at which to report samples and minimum inter-event time,
    /// comma-separated (default: 10, 30, 100 where they fit, and the duration).
    #[arg(long, value_delimiter = ',')]
    pub horizons: Vec<f64>,
    /// Print report.json to stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Also run the scenario from many initial states drawn uniformly from the
    /// ball of its [initial_conditions] (count, radius, seed), in parallel on
    /// the same tick grid, and report per horizon the mean and worst-case
    /// samples and inter-event times and how many runs passed the L2 check
    /// (report.json key `monte_carlo`).
    #[arg(long)]
    pub monte_carlo: bool,
    /// Number of initial states for --monte-carlo, 1..=1000000 (default: the
    /// scenario's initial_conditions.count, 100 for the built-ins).
    #[arg(long, requires = "monte_carlo", value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub initial_conditions: Option<u64>,
    /// Seed of the --monte-carlo draw (default: the scenario's initial_conditions.seed).
    #[arg(long, requires = "monte_carlo")]
    pub seed: Option<u64>,
    /// Delay and loss on purpose, as `run --impair` takes it
    /// (CHANNEL=delay:2ms,jitter:0.5ms,loss:1%), counted in whole ticks
    /// (rounded up) exactly as a lockstep run counts them; only loss applies
    /// to the state channel.
    #[arg(long, value_delimiter = ';', value_parser = NamedFlag::<ImpairSpec>::new())]
    pub impair: Vec<ImpairSpec>,
}

/// `--monte-carlo`: the scenario from `count` initial states of its ball, on all
/// cores; the summary, and each finite run's minimum inter-event time before the
/// last horizon (for the figure).
fn monte_carlo(s: &Scenario, args: &SimArgs, horizons: &[f64]) -> (SweepSummary, Vec<f64>) {
    let ic = &s.initial_conditions;
    let count = args.initial_conditions.map_or(ic.count, |c| c as usize);
    let seed = args.seed.unwrap_or(ic.seed);
    let n = s.plant.n();
    let x0s = uniform_ball(n, count, ic.radius, seed);
    let bar = progress(count as u64, "monte carlo", args.json);
    let runs = sweep_grid(s, &x0s, &grid_options(s, args.localize, false), horizons, || bar.inc(1));
    bar.finish_and_clear();
    let last = horizons.len().saturating_sub(1);
    let mins = runs
        .iter()
        .filter(|r| r.diverged_at.is_none())
        .filter_map(|r| r.by_horizon.get(last).and_then(|st| st.min_interval))
        .collect();
    (summarise(&runs, n, ic.radius, seed, horizons), mins)
}

/// Runs `etcosim sim`.
pub fn run(args: SimArgs) -> CmdResult {
    let s = load_scenario(args.scenario.as_deref(), args.overrides.duration, args.overrides.rate)?;
    let impair = Impairment::from_specs(&args.impair, s.initial_conditions.seed)
        .and_then(|i| i.check_clockless().map(|()| i))
        .map_err(|e| bad_input(anyhow!("--impair: {e}")))?;
    let out = if impair.is_active() {
        if args.localize {
            return Err(bad_input(anyhow!(
                "--impair: not with --localize (a late update has no instant inside its event's tick)"
            )));
        }
        if args.monte_carlo {
            return Err(bad_input(anyhow!(
                "--impair: not with --monte-carlo (the sweep runs without impairment)"
            )));
        }
        simulate_grid_impaired(&s.loop_model(), s.x0_state(), &grid_options(&s, false, true), &impair)
    } else {
        simulate(&s, args.localize, true)
    };
    let times: Vec<f64> = out.events.iter().map(|e| e.event.t).collect();
    let ticks = out.diverged_at.unwrap_or(s.timing.ticks());
    let mut report = base_report(&s, "sim", &times, ticks);
    if impair.is_active() {
        let [state, event, control] = out.dropped_on_purpose;
        report.setup = Some(Setup::Sim {
            impair: ImpairSetup {
                spec: impair.specs().iter().map(|s| s.to_string()).collect(),
                seed: impair.seed,
                dropped_on_purpose: PerChannel { state, event, control },
                // Without a clock nothing is held back: a delay is a number of ticks.
                delayed_on_purpose: PerChannel::default(),
            },
        });
    }
    let n = s.plant.n();
    report.x_end = out.x_end.as_slice()[..n].to_vec();
    add_l2(&mut report, &s, out.z_energy, out.w_energy);
    let mut horizons: Vec<f64> = if args.horizons.is_empty() {
        [10.0, 30.0, 100.0]
            .into_iter()
            .filter(|h| *h < s.timing.duration_s)
            .chain([s.timing.duration_s])
            .collect()
    } else {
        args.horizons.clone()
    };
    if let Some(h) = horizons.iter().find(|h| !(**h > 0.0 && **h <= s.timing.duration_s)) {
        return Err(bad_input(anyhow!(
            "--horizons: {h} is not in (0, {}] s (the duration)",
            s.timing.duration_s
        )));
    }
    horizons.sort_by(f64::total_cmp);
    let by_horizon: Vec<_> = horizons
        .iter()
        .map(|h| {
            let st = interval_stats(&times, *h + 1e-9 * h.max(1.0));
            HorizonEvents {
                horizon_s: *h,
                samples: st.count as u64,
                min_interval_s: st.min_interval,
                mean_interval_s: st.mean_interval,
            }
        })
        .collect();
    report.events_by_horizon = Some(by_horizon);
    report.localized = args.localize;
    // The folder first: a bad --out is reported before a long sweep, not after it.
    let dir = output::run_dir(args.out.as_deref(), &s.name, "sim")?;
    // What an earlier run left here (figures this one may not draw, parts of
    // a process run) would no longer match the new report.json.
    output::clear_earlier_run_noted(&dir)?;
    let (sweep, sweep_minima) = match args.monte_carlo.then(|| monte_carlo(&s, &args, &horizons)) {
        Some((m, mins)) => (Some(m), mins),
        None => (None, Vec::new()),
    };
    report.monte_carlo = sweep;
    if let Some(tick) = out.diverged_at {
        let t = tick as f64 * s.timing.h();
        report.status = "failed".into();
        report.error = Some(format!("the plant state stopped being finite at tick {tick} (t = {t} s)"));
        report.diverged = Some(Divergence { tick, t });
    }
    write_run_folder(&dir, &s, &out, &report, !args.no_plots)?;
    if let (Some(m), false) = (&report.monte_carlo, args.no_plots) {
        let horizon = m.horizons.last().map_or(s.timing.duration_s, |h| h.horizon_s);
        plots::monte_carlo_plot(&dir, &s, &sweep_minima, horizon)?;
    }

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_summary(&report);
        if let Some(m) = &report.monte_carlo {
            print_sweep(m, report.l2.as_ref().is_some_and(|l| l.guaranteed), report.tau_bound_s);
        }
        println!("wrote {}", dir.display());
    }
    if let Some(e) = &report.error {
        return Err(Failure::RunFailed(anyhow!("{e}; report up to that tick in {}", dir.display())));
    }
    Ok(())
}

/// Writes report.json, events.csv, trajectory.csv and the plots of a sim run.
pub fn write_run_folder(
    dir: &Path,
    s: &Scenario,
    out: &SimOutcome,
    report: &Report,
    plots: bool,
) -> anyhow::Result<()> {
    let (n, m) = (s.plant.n(), s.plant.m());
    let dims = s.loop_model().plant;
    let d = etcosim_core::plant::Plant::dims(&dims);
    let mut events = Vec::new();
    etcosim_core::report::write_events_header(&mut events, n, m, &[])?;
    events.push(b'\n');
    for e in &out.events {
        etcosim_core::report::write_event_row(&mut events, e, n, m)?;
        events.push(b'\n');
    }
    output::write_atomic(&dir.join("events.csv"), &events)?;
    let mut traj = Vec::new();
    etcosim_core::report::write_trajectory(&mut traj, &out.trajectory, n, m, d.p, d.q)?;
    output::write_atomic(&dir.join("trajectory.csv"), &traj)?;
    output::write_json(&dir.join("report.json"), report)?;
    if plots {
        let series = plots::read_series(dir, n, m)?;
        plots::run_plots(dir, s, &series, &[])?;
    }
    Ok(())
}

fn print_summary(r: &Report) {
    println!(
        "{} ({} rule, {} disturbance), mode {}: {} ticks at {} Hz",
        r.scenario, r.rule, r.disturbance, r.mode, r.ticks, r.rate_hz
    );
    println!(
        "events: {}   inter-event min {}  mean {}  max {}",
        r.events.count,
        fmt_s(r.events.min_interval_s),
        fmt_s(r.events.mean_interval_s),
        fmt_s(r.events.max_interval_s)
    );
    if let Some(tau) = r.tau_bound_s {
        println!("paper's lower bound on inter-event times τ = {}", fmt_s(Some(tau)));
    }
    if let Some(l2) = &r.l2 {
        println!(
            "L2 check: ∫|z|² = {:.4e} ≤ Γ²∫|w|² + μ(x0) = {:.4e}: {}{}",
            l2.z_energy,
            l2.gamma_sq * l2.w_energy + l2.mu,
            if l2.holds { "holds" } else { "VIOLATED" },
            if l2.guaranteed { "" } else { " (not guaranteed by the paper for this rule)" }
        );
    }
}

fn print_sweep(m: &SweepSummary, guaranteed: bool, tau: Option<f64>) {
    println!(
        "monte carlo: {} initial states uniform in |x0| ≤ {} (seed {}), tick grid",
        m.initial_conditions, m.radius, m.seed
    );
    println!(
        "  {:>9} {:>5} {:>9} {:>7} {:>11} {:>13} {:>11} {:>13} {:>13}   (inter-event times)",
        "horizon", "runs", "samples", "± se", "min..max", "min (mean)", "± se", "min (worst)", "mean"
    );
    for h in &m.horizons {
        println!(
            "  {:>9} {:>5} {:>9.1} {:>7} {:>11} {:>13} {:>11} {:>13} {:>13}",
            format!("{} s", h.horizon_s),
            h.runs,
            h.samples_mean,
            h.samples_std_error.map_or("–".into(), |e| format!("{e:.1}")),
            format!("{}..{}", h.samples_min, h.samples_max),
            fmt_s(h.min_interval_mean_s),
            fmt_s(h.min_interval_std_error_s),
            fmt_s(h.min_interval_min_s),
            fmt_s(h.mean_interval_mean_s)
        );
    }
    if let Some(h) = m.horizons.last()
        && let Some(x0) = &h.worst_x0
    {
        println!("  worst inter-event time from x0 = {x0:?}");
        if let (Some(tau), Some(worst)) = (tau, h.min_interval_min_s) {
            let verdict = if worst >= tau { "respects" } else { "VIOLATES" };
            println!(
                "  worst {} {verdict} the paper's lower bound τ = {}",
                fmt_s(Some(worst)),
                fmt_s(Some(tau))
            );
        }
    }
    if m.l2_checked > 0 {
        println!(
            "  L2 check held in {} of {} runs{}",
            m.l2_holds,
            m.l2_checked,
            if guaranteed { "" } else { " (not guaranteed by the paper for this rule)" }
        );
    }
    if m.diverged > 0 {
        println!("  {} runs diverged (left out above), e.g. from x0 = {:?}", m.diverged, m.diverged_x0[0]);
    }
}
