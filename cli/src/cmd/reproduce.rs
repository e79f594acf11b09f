//! `etcosim reproduce`: the paper's Tables 1–4 next to ours.

use crate::output::{self, progress};
use crate::{CmdResult, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::paper::{self, ReproduceOptions, Row, change_in_std_errors, relative_changes};
use etcosim_core::scenario::DisturbanceSpec;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `etcosim reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Print the result as one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Initial conditions per table cell (the paper used 100).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub initial_conditions: u32,
    /// Seed of the initial conditions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Relative tolerance of the adaptive integrator.
    #[arg(long, default_value_t = 1e-8)]
    pub tolerance: f64,
    /// Disturbance: zero, bound-sin, bound-cos, noise, sin or pulse (the paper does not say which it used).
    #[arg(long, default_value = "bound-cos")]
    pub disturbance: String,
    /// Also run with half the tolerance and report the largest change of any cell.
    #[arg(long)]
    pub check_convergence: bool,
    /// Folder for reproduce.json and the plots (default runs/reproduce-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not write plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// Runs the reproduction and prints it.
pub fn run(args: ReproduceArgs) -> CmdResult {
    if !(args.tolerance > 0.0 && args.tolerance <= 1e-3) {
        return Err(bad_input(anyhow!(
            "--tolerance = {}: expected a relative tolerance in (0, 1e-3]",
            args.tolerance
        )));
    }
    let disturbance = DisturbanceSpec::default_of(&args.disturbance).ok_or_else(|| {
        bad_input(anyhow!(
            "--disturbance = {:?}: expected one of {}",
            args.disturbance,
            DisturbanceSpec::KINDS.join(", ")
        ))
    })?;
    let opts = ReproduceOptions {
        initial_conditions: args.initial_conditions as usize,
        seed: args.seed,
        rtol: args.tolerance,
        disturbance: disturbance.clone(),
        ..ReproduceOptions::default()
    };
    // The folder first: a bad --out fails before the computing, not after.
    let dir = output::run_dir(args.out.as_deref(), "reproduce", "paper")?;
    let bar = progress(paper::run_count(&opts) as u64, "reproduce", args.json);
    let started = Instant::now();
    let result = paper::reproduce(&opts, &|| bar.inc(1));
    let seconds = started.elapsed().as_secs_f64();
    bar.finish_and_clear();

    // Rows whose cells move by more than 1 % when the tolerance is halved.
    let convergence = if args.check_convergence {
        let half = ReproduceOptions { rtol: args.tolerance / 2.0, ..opts.clone() };
        let bar = progress(paper::run_count(&half) as u64, "tol/2", args.json);
        let again = paper::reproduce(&half, &|| bar.inc(1));
        bar.finish_and_clear();
        let changes = relative_changes(&result.rows, &again.rows);
        let max = changes.iter().copied().fold(0.0, f64::max);
        let moved: Vec<(f64, Row, Row)> = changes
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0.01)
            .map(|(i, c)| (*c, result.rows[i].clone(), again.rows[i].clone()))
            .collect();
        Some((max, moved))
    } else {
        None
    };

    let described = describe_disturbance(&disturbance);
    if args.json {
        let rows: Vec<_> = result.rows.iter().map(row_json).collect();
        let mut v = json!({
            "rows": rows,
            "disturbance": disturbance.kind(),
            "disturbance_detail": described,
            "initial_conditions": opts.initial_conditions,
            "seed": opts.seed,
            "tolerance": opts.rtol,
            "seconds": seconds,
            "integrator_steps": result.steps,
            "abnormal_runs": result.abnormal_runs,
        });
        if let Some((max, moved)) = &convergence {
            let moved: Vec<_> = moved
                .iter()
                .map(|(c, a, b)| {
                    json!({
                        "change": c,
                        "std_errors": change_in_std_errors(a, b),
                        "row": row_json(a),
                        "at_half_tolerance": row_json(b),
                    })
                })
                .collect();
            v["convergence"] = json!({
                "half_tolerance": opts.rtol / 2.0,
                "max_relative_change": max,
                "rows_over_1_percent": moved,
            });
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_tables(&result.rows, &opts, &described, seconds, result.steps);
        if result.abnormal_runs > 0 {
            println!(
                "warning: {} of {} runs stopped early (diverged, Zeno or step limit); their events up to there are counted",
                result.abnormal_runs, result.runs
            );
        }
        if let Some((max, moved)) = &convergence {
            println!(
                "convergence: halving the tolerance to {:e} changes no cell by more than {:.2} %",
                opts.rtol / 2.0,
                max * 100.0
            );
            for (c, a, b) in moved {
                let units = change_in_std_errors(a, b)
                    .map_or(String::new(), |u| format!(" ({u:.1} standard errors of the difference)"));
                println!(
                    "  {:.2} %: example {} {}{} at {} s: samples {:.2} → {:.2}, min {} → {}{units}",
                    c * 100.0,
                    a.example,
                    a.rule.name(),
                    a.lambda.map_or(String::new(), |l| format!(" λ={l}")),
                    a.horizon_s,
                    a.samples,
                    b.samples,
                    a.min_inter_event_s.map_or("–".into(), |m| format!("{m:.4}")),
                    b.min_inter_event_s.map_or("–".into(), |m| format!("{m:.4}")),
                );
            }
            if !moved.is_empty() {
                println!(
                    "  (a standard error is that of a mean over {} runs: a cell whose runs decorrelate when the \
                     tolerance changes moves by about one of them however small the tolerance; see README)",
                    opts.initial_conditions
                );
            }
        }
    }
    let rows: Vec<_> = result.rows.iter().map(row_json).collect();
    output::write_json(
        &dir.join("reproduce.json"),
        &json!({"rows": rows, "disturbance": disturbance.kind(), "initial_conditions": opts.initial_conditions, "seconds": seconds}),
    )?;
    if !args.no_plots {
        crate::cmd::plots::reproduce_plots(&dir, &result.rows)?;
    }
    if !args.json {
        println!("wrote {}", dir.display());
    }
    Ok(())
}

fn describe_disturbance(d: &DisturbanceSpec) -> String {
    match d {
        DisturbanceSpec::Zero => "w = 0".into(),
        DisturbanceSpec::BoundSin { amplitude, omega, .. } => {
            format!("w = {amplitude}·γ3(|x|)·sin({omega}·t), at the admissible bound (eq. bound_on_w)")
        }
        DisturbanceSpec::BoundCos { amplitude, omega, .. } => {
            format!("w = {amplitude}·γ3(|x|)·cos({omega}·t), at the admissible bound (eq. bound_on_w)")
        }
        DisturbanceSpec::Noise { amplitude, correlation_time_s, seed } => {
            format!("seeded noise |w| ≤ {amplitude}·γ3(|x|), knots every {correlation_time_s} s, seed {seed}")
        }
        DisturbanceSpec::Sin { amplitude, omega, .. } => {
            format!("w = {amplitude}·sin({omega}·t), independent of the state (outside bound_on_w)")
        }
        DisturbanceSpec::Pulse { amplitude, start_s, width_s } => {
            format!("half-sine pulse of {amplitude} from {start_s} s for {width_s} s")
        }
    }
}

fn row_json(r: &Row) -> serde_json::Value {
    json!({
        "example": r.example,
        "rule": r.rule.name(),
        "lambda": r.lambda,
        "horizon_s": r.horizon_s,
        "samples": r.samples,
        "samples_std_error": r.samples_std_error,
        "min_inter_event_s": r.min_inter_event_s,
        "min_inter_event_std_error_s": r.min_inter_event_std_error_s,
        "paper_samples": r.paper_samples,
        "paper_min_inter_event_s": r.paper_min_inter_event_s,
        "agrees": r.agrees(),
        "runs_without_interval": r.runs_without_interval,
    })
}

fn mark(r: &Row) -> &'static str {
    match r.agrees() {
        Some(true) => "  ok",
        Some(false) => "  differs",
        None => "",
    }
}

fn print_tables(rows: &[Row], opts: &ReproduceOptions, disturbance: &str, seconds: f64, steps: u64) {
    println!(
        "Reproducing Ghodrat & Marquez, Tables 1–4: mean over {} initial conditions (seed {}), adaptive RK45 rtol {:e}",
        opts.initial_conditions, opts.seed, opts.rtol
    );
    println!("disturbance: {disturbance}");
    println!(
        "(the paper does not say which disturbance its tables used; see README, \"Reproducing the paper\")"
    );
    let fmt_min = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.4}"));
    let fmt_opt = |v: Option<f64>| v.map_or("".to_string(), |x| format!("{x}"));
    for example in 1..=3u8 {
        println!();
        println!("Table {example} (Example {example})");
        println!(
            "  {:<11} {:>6}   {:>9} {:>7}   {:>9} {:>7}",
            "rule", "T (s)", "samples", "paper", "min (s)", "paper"
        );
        for r in rows.iter().filter(|r| r.example == example && r.lambda.is_none()) {
            println!(
                "  {:<11} {:>6}   {:>9.1} {:>7}   {:>9} {:>7}{}",
                r.rule.name(),
                r.horizon_s,
                r.samples,
                fmt_opt(r.paper_samples),
                fmt_min(r.min_inter_event_s),
                fmt_opt(r.paper_min_inter_event_s),
                mark(r)
            );
        }
    }
    println!();
    println!("Table 4 (Example 3, λ sweep; the paper's numbers match its 10 s horizon, see README)");
    println!(
        "  {:<11} {:>6} {:>6}   {:>9} {:>7}   {:>9} {:>7}",
        "rule", "λ", "T (s)", "samples", "paper", "min (s)", "paper"
    );
    for r in rows.iter().filter(|r| r.lambda.is_some()) {
        println!(
            "  {:<11} {:>6} {:>6}   {:>9.1} {:>7}   {:>9} {:>7}{}",
            r.rule.name(),
            r.lambda.map_or(String::new(), |l| format!("{l}")),
            r.horizon_s,
            r.samples,
            fmt_opt(r.paper_samples),
            fmt_min(r.min_inter_event_s),
            fmt_opt(r.paper_min_inter_event_s),
            mark(r)
        );
    }
    let compared: Vec<_> = rows.iter().filter_map(|r| r.agrees().map(|a| (a, r))).collect();
    let agree = compared.iter().filter(|(a, _)| *a).count();
    println!();
    println!(
        "{agree} of {} compared rows agree with the paper within 10 % (\"differs\" marks the others; README explains why)",
        compared.len()
    );
    println!("{seconds:.2} s wall time, {steps} integrator steps");
}
