//! `etcosim reproduce`: the paper's Tables 1–4 next to ours.

use crate::output::{self, progress};
use crate::{CmdResult, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::disturbance::Disturbance;
use etcosim_core::paper::{
    self, ReproduceOptions, Row, change_in_std_errors, count_agreeing_cells, relative_changes,
};
use etcosim_core::rule::PerturbationForm;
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
    /// How the Section 4 perturbation enters the rules of all three examples:
    /// additive (ψ-form), lyapunov (rule multiplied out) or both, side by side
    /// (default: the reading that agrees with more of the paper's cells).
    #[arg(long)]
    pub form: Option<String>,
}

/// The forms `--form` names, or a bad-input error naming the flag.
fn parse_forms(form: Option<&str>) -> Result<Vec<PerturbationForm>, String> {
    match form {
        None => Ok(vec![paper::DEFAULT_FORM]),
        Some("additive") => Ok(vec![PerturbationForm::Additive]),
        Some("lyapunov") => Ok(vec![PerturbationForm::Lyapunov]),
        Some("both") => Ok(vec![PerturbationForm::Additive, PerturbationForm::Lyapunov]),
        Some(other) => Err(format!("--form = {other:?}: expected one of additive, lyapunov, both")),
    }
}

/// Runs the reproduction and prints it.
pub fn run(args: ReproduceArgs) -> CmdResult {
    if !(args.tolerance > 0.0 && args.tolerance <= 1e-3) {
        return Err(bad_input(anyhow!(
            "--tolerance = {}: expected a relative tolerance in (0, 1e-3]",
            args.tolerance
        )));
    }
    let disturbance = Disturbance::default_of(&args.disturbance).ok_or_else(|| {
        bad_input(anyhow!(
            "--disturbance = {:?}: expected one of {}",
            args.disturbance,
            Disturbance::KINDS.join(", ")
        ))
    })?;
    let forms = parse_forms(args.form.as_deref()).map_err(|e| bad_input(anyhow!(e)))?;
    let opts = ReproduceOptions {
        initial_conditions: args.initial_conditions as usize,
        seed: args.seed,
        rtol: args.tolerance,
        disturbance: disturbance.clone(),
        forms,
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
            "forms": opts.forms.iter().map(|f| f.name()).collect::<Vec<_>>(),
            "agreeing_cells": agreement_json(&result.rows, &opts.forms),
            "batches": result.batches.iter().map(|b| json!({
                "example": b.example,
                "rule": b.rule.name(),
                "lambda": b.lambda,
                "form": b.form.name(),
                "integrator_steps": b.steps,
                "events": b.events,
            })).collect::<Vec<_>>(),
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
        print_agreement(&result.rows, &opts.forms);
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
        // The comparison plots show one reading: the first asked for.
        let first: Vec<Row> = result.rows.iter().filter(|r| r.form == opts.forms[0]).cloned().collect();
        crate::cmd::plots::reproduce_plots(&dir, &first)?;
    }
    if !args.json {
        println!("wrote {}", dir.display());
    }
    Ok(())
}

fn describe_disturbance(d: &Disturbance) -> String {
    match d {
        Disturbance::Zero => "w = 0".into(),
        Disturbance::BoundSin { amplitude, omega, .. } => {
            format!("w = {amplitude}·γ3(|x|)·sin({omega}·t), at the admissible bound (eq. bound_on_w)")
        }
        Disturbance::BoundCos { amplitude, omega, .. } => {
            format!("w = {amplitude}·γ3(|x|)·cos({omega}·t), at the admissible bound (eq. bound_on_w)")
        }
        Disturbance::Noise { amplitude, correlation_time_s, seed } => {
            format!("seeded noise |w| ≤ {amplitude}·γ3(|x|), knots every {correlation_time_s} s, seed {seed}")
        }
        Disturbance::Sin { amplitude, omega, .. } => {
            format!("w = {amplitude}·sin({omega}·t), independent of the state (outside bound_on_w)")
        }
        Disturbance::Pulse { amplitude, start_s, width_s } => {
            format!("half-sine pulse of {amplitude} from {start_s} s for {width_s} s")
        }
    }
}

/// Agreeing cells per form, Tables 1–3 and Table 4 apart (issue 17's count).
fn agreement_json(rows: &[Row], forms: &[PerturbationForm]) -> serde_json::Value {
    let per_form: serde_json::Map<String, serde_json::Value> = forms
        .iter()
        .map(|f| {
            let (t13, t13_of) =
                count_agreeing_cells(rows.iter().filter(|r| r.form == *f && r.lambda.is_none()));
            let (t4, t4_of) =
                count_agreeing_cells(rows.iter().filter(|r| r.form == *f && r.lambda.is_some()));
            (f.name().to_string(), json!({"tables_1_to_3": [t13, t13_of], "table_4": [t4, t4_of]}))
        })
        .collect();
    serde_json::Value::Object(per_form)
}

fn print_agreement(rows: &[Row], forms: &[PerturbationForm]) {
    for f in forms {
        let (t13, t13_of) = count_agreeing_cells(rows.iter().filter(|r| r.form == *f && r.lambda.is_none()));
        let (t4, t4_of) = count_agreeing_cells(rows.iter().filter(|r| r.form == *f && r.lambda.is_some()));
        println!(
            "form {}: {t13} of {t13_of} cells of Tables 1–3 and {t4} of {t4_of} of Table 4 agree \
             (samples within {:.0} %, minimum within {:.0} %)",
            f.name(),
            paper::CELL_SAMPLES_TOLERANCE * 100.0,
            paper::CELL_MIN_TOLERANCE * 100.0
        );
    }
}

fn row_json(r: &Row) -> serde_json::Value {
    json!({
        "example": r.example,
        "rule": r.rule.name(),
        "form": r.form.name(),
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
        Some(true) => "ok",
        Some(false) => "differs",
        None => "",
    }
}

/// The rows of the first form, each with the same cell of every form beside it.
fn side_by_side<'a>(
    rows: &'a [Row],
    forms: &[PerturbationForm],
    keep: impl Fn(&Row) -> bool,
) -> Vec<Vec<&'a Row>> {
    rows.iter()
        .filter(|r| r.form == forms[0] && keep(r))
        .map(|first| {
            forms
                .iter()
                .filter_map(|f| {
                    rows.iter().find(|r| {
                        r.form == *f
                            && r.example == first.example
                            && r.rule == first.rule
                            && r.lambda == first.lambda
                            && r.horizon_s == first.horizon_s
                    })
                })
                .collect()
        })
        .collect()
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
    let forms = &opts.forms;
    let names: Vec<&str> = forms.iter().map(|f| f.name()).collect();
    println!("form of the Section 4 rules: {} (see README)", names.join(" | "));
    let fmt_min = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.4}"));
    let fmt_opt = |v: Option<f64>| v.map_or("".to_string(), |x| format!("{x}"));
    // One column per form for samples, minimum and agreement.
    let header = |lead: String| {
        let mut h = lead;
        for n in &names {
            h += &format!(" {:>9}", if names.len() > 1 { &n[..3] } else { "samples" });
        }
        h += &format!(" {:>7}  ", "paper");
        for n in &names {
            h += &format!(" {:>9}", if names.len() > 1 { &n[..3] } else { "min (s)" });
        }
        h += &format!(" {:>7}", "paper");
        if names.len() > 1 {
            h += "   (samples, then min (s), per form)";
        }
        println!("{h}");
    };
    let line = |lead: String, group: &[&Row]| {
        let mut l = lead;
        for r in group {
            l += &format!(" {:>9.1}", r.samples);
        }
        l += &format!(" {:>7}  ", fmt_opt(group[0].paper_samples));
        for r in group {
            l += &format!(" {:>9}", fmt_min(r.min_inter_event_s));
        }
        l += &format!(" {:>7}", fmt_opt(group[0].paper_min_inter_event_s));
        let marks: Vec<&str> = group.iter().map(|r| mark(r)).filter(|m| !m.is_empty()).collect();
        if !marks.is_empty() {
            l += &format!("  {}", marks.join(" "));
        }
        println!("{l}");
    };
    for example in 1..=3u8 {
        println!();
        println!("Table {example} (Example {example})");
        header(format!("  {:<11} {:>6}  ", "rule", "T (s)"));
        for group in side_by_side(rows, forms, |r| r.example == example && r.lambda.is_none()) {
            line(format!("  {:<11} {:>6}  ", group[0].rule.name(), group[0].horizon_s), &group);
        }
    }
    println!();
    println!("Table 4 (Example 3, λ sweep; the paper's numbers match its 10 s horizon, see README)");
    header(format!("  {:<11} {:>6} {:>6}  ", "rule", "λ", "T (s)"));
    for group in side_by_side(rows, forms, |r| r.lambda.is_some()) {
        let r = group[0];
        let lambda = r.lambda.map_or(String::new(), |l| format!("{l}"));
        line(format!("  {:<11} {:>6} {:>6}  ", r.rule.name(), lambda, r.horizon_s), &group);
    }
    println!();
    for f in forms {
        let compared: Vec<bool> = rows.iter().filter(|r| r.form == *f).filter_map(Row::agrees).collect();
        let agree = compared.iter().filter(|a| **a).count();
        println!(
            "form {}: {agree} of {} compared rows agree with the paper within 10 % (\"differs\" marks the others; README explains why)",
            f.name(),
            compared.len()
        );
    }
    println!("{seconds:.2} s wall time, {steps} integrator steps");
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_core::scenario::PaperKind;

    fn row(form: PerturbationForm) -> Row {
        Row {
            example: 2,
            rule: PaperKind::Continuous,
            form,
            lambda: None,
            horizon_s: 10.0,
            samples: 18.0,
            samples_std_error: Some(0.4),
            min_inter_event_s: Some(0.146),
            min_inter_event_std_error_s: Some(0.01),
            paper_samples: Some(6.0),
            paper_min_inter_event_s: Some(1.21),
            runs_without_interval: 0,
        }
    }

    #[test]
    fn a_json_row_keeps_every_key_it_had_and_says_its_form() {
        // The keys of a row before issue 17, which scripts read.
        let before = [
            "example",
            "rule",
            "lambda",
            "horizon_s",
            "samples",
            "samples_std_error",
            "min_inter_event_s",
            "min_inter_event_std_error_s",
            "paper_samples",
            "paper_min_inter_event_s",
            "agrees",
            "runs_without_interval",
        ];
        for form in [PerturbationForm::Additive, PerturbationForm::Lyapunov] {
            let v = row_json(&row(form));
            let obj = v.as_object().unwrap();
            for key in before {
                assert!(obj.contains_key(key), "{key} missing");
            }
            assert_eq!(obj.len(), before.len() + 1, "{obj:?}");
            assert_eq!(obj["form"], form.name());
            assert_eq!(obj["samples"], 18.0);
            assert_eq!(obj["agrees"], false);
        }
    }

    #[test]
    fn form_takes_the_two_readings_or_both_and_refuses_anything_else() {
        assert_eq!(parse_forms(None).unwrap(), vec![paper::DEFAULT_FORM]);
        assert_eq!(parse_forms(Some("additive")).unwrap(), vec![PerturbationForm::Additive]);
        assert_eq!(parse_forms(Some("lyapunov")).unwrap(), vec![PerturbationForm::Lyapunov]);
        assert_eq!(
            parse_forms(Some("both")).unwrap(),
            vec![PerturbationForm::Additive, PerturbationForm::Lyapunov]
        );
        let e = parse_forms(Some("psi")).unwrap_err();
        assert!(e.starts_with("--form = \"psi\"") && e.contains("additive, lyapunov, both"), "{e}");
    }

    #[test]
    fn both_forms_print_side_by_side_one_line_per_cell() {
        let rows = [row(PerturbationForm::Additive), row(PerturbationForm::Lyapunov)];
        let forms = [PerturbationForm::Additive, PerturbationForm::Lyapunov];
        let groups = side_by_side(&rows, &forms, |_| true);
        assert_eq!(groups.len(), 1);
        assert_eq!(groups[0].len(), 2);
        assert_eq!(groups[0][1].form, PerturbationForm::Lyapunov);
    }
}
