//! The paper's Tables 1–4 and the runner that reproduces them.
//!
//! Each table cell is the average, over 100 initial conditions, of the number
//! of samples and of the minimum inter-event time up to 10, 30 and 100 s.
//! We run each (example, rule, λ) for the longest horizon with the adaptive
//! simulator ([`simulate_adaptive`]) and read all horizons off the same runs.
//!
//! **Table 4.** The paper says Table 4 (the λ sweep of Example 3) covers "the
//! first 100 seconds", but its λ = 1 column equals Table 3's *10 s* row in
//! every cell (420, 8, 10 samples; 0.007, 0.61 min) and differs from the
//! 100 s row (3882, 75, 100). We therefore compare Table 4 at 10 s, and also
//! report our 100 s values for it (with no paper numbers next to them).

use crate::closed_loop::{AdaptiveOptions, AdaptiveOutcome, LoopModel, simulate_adaptive_rules};
use crate::disturbance::Disturbance;
use crate::metrics::IntervalStats;
use crate::metrics::interval_stats;
use crate::montecarlo::{HorizonSummary, horizon_summary, par_map_in_order, uniform_ball};
use crate::rule::PerturbationForm;
use crate::rule::RuleModel;
use crate::scenario::{Example, PaperKind, RuleSpec, Scenario};

/// One cell pair of the paper: samples and minimum inter-event time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperCell {
    /// Example 1, 2 or 3.
    pub example: u8,
    /// Which rule.
    pub rule: PaperKind,
    /// λ for Table 4, `None` for Tables 1–3.
    pub lambda: Option<f64>,
    /// Horizon in s.
    pub horizon_s: f64,
    /// Average number of samples.
    pub samples: f64,
    /// Average minimum inter-event time in s.
    pub min_inter_event_s: f64,
}

const fn cell(
    example: u8,
    rule: PaperKind,
    lambda: Option<f64>,
    horizon_s: f64,
    samples: f64,
    min: f64,
) -> PaperCell {
    PaperCell { example, rule, lambda, horizon_s, samples, min_inter_event_s: min }
}

use PaperKind::{Continuous as C, Discrete as D, Static as S};

/// Tables 1–3 (Examples 1–3), as printed.
pub const TABLES_1_TO_3: &[PaperCell] = &[
    cell(1, S, None, 10.0, 40.0, 0.24),
    cell(1, S, None, 30.0, 120.0, 0.24),
    cell(1, S, None, 100.0, 400.0, 0.24),
    cell(1, C, None, 10.0, 11.0, 0.66),
    cell(1, C, None, 30.0, 48.0, 0.46),
    cell(1, C, None, 100.0, 286.0, 0.25),
    cell(1, D, None, 10.0, 10.0, 1.1),
    cell(1, D, None, 30.0, 38.0, 0.27),
    cell(1, D, None, 100.0, 318.0, 0.25),
    cell(2, S, None, 10.0, 47.0, 0.09),
    cell(2, S, None, 30.0, 139.0, 0.09),
    cell(2, S, None, 100.0, 466.0, 0.09),
    cell(2, C, None, 10.0, 6.0, 1.21),
    cell(2, C, None, 30.0, 89.0, 0.1),
    cell(2, C, None, 100.0, 415.0, 0.09),
    cell(2, D, None, 10.0, 3.0, 4.0),
    cell(2, D, None, 30.0, 8.0, 4.0),
    cell(2, D, None, 100.0, 70.0, 0.49),
    cell(3, S, None, 10.0, 420.0, 0.007),
    cell(3, S, None, 30.0, 1190.0, 0.007),
    cell(3, S, None, 100.0, 3882.0, 0.007),
    cell(3, C, None, 10.0, 8.0, 0.61),
    cell(3, C, None, 30.0, 23.0, 0.57),
    cell(3, C, None, 100.0, 75.0, 0.53),
    cell(3, D, None, 10.0, 10.0, 1.0),
    cell(3, D, None, 30.0, 30.0, 1.0),
    cell(3, D, None, 100.0, 100.0, 1.0),
];

/// Table 4 (Example 3, λ sweep), as printed; compared at 10 s (see module docs).
pub const TABLE_4: &[PaperCell] = &[
    cell(3, S, Some(1e-3), 10.0, 149.0, 0.023),
    cell(3, S, Some(1e-2), 10.0, 152.0, 0.022),
    cell(3, S, Some(1e-1), 10.0, 176.0, 0.019),
    cell(3, S, Some(1.0), 10.0, 420.0, 0.007),
    cell(3, C, Some(1e-3), 10.0, 8.0, 0.670),
    cell(3, C, Some(1e-2), 10.0, 8.0, 0.669),
    cell(3, C, Some(1e-1), 10.0, 8.0, 0.680),
    cell(3, C, Some(1.0), 10.0, 8.0, 0.610),
    cell(3, D, Some(1e-3), 10.0, 10.0, 0.999),
    cell(3, D, Some(1e-2), 10.0, 10.0, 0.999),
    cell(3, D, Some(1e-1), 10.0, 10.0, 0.999),
    cell(3, D, Some(1.0), 10.0, 10.0, 0.999),
];

/// The λ values of Table 4.
pub const TABLE_4_LAMBDAS: [f64; 4] = [1e-3, 1e-2, 1e-1, 1.0];

/// The horizons of Tables 1–3.
pub const HORIZONS: [f64; 3] = [10.0, 30.0, 100.0];

/// How to reproduce the tables.
#[derive(Clone, Debug, PartialEq)]
pub struct ReproduceOptions {
    /// Initial conditions per cell (paper: 100).
    pub initial_conditions: usize,
    /// Seed of the initial conditions.
    pub seed: u64,
    /// Relative tolerance of the adaptive integrator.
    pub rtol: f64,
    /// The disturbance (the paper does not say which it used).
    pub disturbance: Disturbance,
    /// Longest horizon in s.
    pub horizon_s: f64,
    /// The readings of the Section 4 rules to run, for all three examples
    /// (one or both; see [`PerturbationForm`]). Rows come in this order.
    pub forms: Vec<PerturbationForm>,
}

/// The reading of the Section 4 rules `reproduce` uses unless told: the one
/// whose cells agree with more of the paper's (see [`Row::cells_agreeing`]
/// and the README, "Reproducing the paper").
pub const DEFAULT_FORM: PerturbationForm = PerturbationForm::Additive;

impl Default for ReproduceOptions {
    fn default() -> Self {
        Self {
            initial_conditions: 100,
            seed: 1,
            rtol: 1e-8,
            disturbance: Disturbance::BoundCos { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            horizon_s: 100.0,
            forms: vec![DEFAULT_FORM],
        }
    }
}

/// One reproduced cell pair, with the paper's numbers where it has them.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Example 1, 2 or 3.
    pub example: u8,
    /// Which rule.
    pub rule: PaperKind,
    /// How the Section 4 perturbation entered the rule. Static rows (no
    /// perturbation) are the same run for both forms, labelled with each.
    pub form: PerturbationForm,
    /// λ (Table 4 rows), or `None`.
    pub lambda: Option<f64>,
    /// Horizon in s.
    pub horizon_s: f64,
    /// Mean number of samples over the initial conditions.
    pub samples: f64,
    /// Standard error of `samples` over the initial conditions.
    pub samples_std_error: Option<f64>,
    /// Mean minimum inter-event time (over runs with at least two events).
    pub min_inter_event_s: Option<f64>,
    /// Standard error of `min_inter_event_s`.
    pub min_inter_event_std_error_s: Option<f64>,
    /// The paper's number of samples.
    pub paper_samples: Option<f64>,
    /// The paper's minimum inter-event time.
    pub paper_min_inter_event_s: Option<f64>,
    /// Runs that had fewer than two events before the horizon.
    pub runs_without_interval: usize,
}

impl Row {
    /// Whether both numbers agree with the paper within 10 % (or half a unit
    /// of the last digit the paper prints), `None` without paper numbers.
    pub fn agrees(&self) -> Option<bool> {
        let ps = self.paper_samples?;
        let pm = self.paper_min_inter_event_s?;
        let ok_samples = close(self.samples, ps, 0.5);
        let ok_min = self.min_inter_event_s.is_some_and(|m| close(m, pm, half_last_digit(pm)));
        Some(ok_samples && ok_min)
    }
}

/// Relative tolerance of [`Row::cells_agreeing`] for the number of samples.
pub const CELL_SAMPLES_TOLERANCE: f64 = 0.10;
/// Relative tolerance of [`Row::cells_agreeing`] for the minimum inter-event time.
pub const CELL_MIN_TOLERANCE: f64 = 0.15;

impl Row {
    /// Which of the row's two cells agree with the paper, as issue 17 counts
    /// them: samples within [`CELL_SAMPLES_TOLERANCE`], the minimum
    /// inter-event time within [`CELL_MIN_TOLERANCE`] (relative, no absolute
    /// floor). `None` without paper numbers.
    pub fn cells_agreeing(&self) -> Option<(bool, bool)> {
        let ps = self.paper_samples?;
        let pm = self.paper_min_inter_event_s?;
        let samples = (self.samples - ps).abs() <= CELL_SAMPLES_TOLERANCE * ps.abs();
        let min = self.min_inter_event_s.is_some_and(|m| (m - pm).abs() <= CELL_MIN_TOLERANCE * pm.abs());
        Some((samples, min))
    }
}

/// Agreeing cells and compared cells of `rows` (two cells per compared row).
pub fn count_agreeing_cells<'a>(rows: impl IntoIterator<Item = &'a Row>) -> (usize, usize) {
    rows.into_iter()
        .filter_map(Row::cells_agreeing)
        .fold((0, 0), |(n, of), (s, m)| (n + usize::from(s) + usize::from(m), of + 2))
}

fn close(ours: f64, paper: f64, abs: f64) -> bool {
    (ours - paper).abs() <= (0.10 * paper.abs()).max(abs)
}

fn half_last_digit(x: f64) -> f64 {
    // 0.24 → 0.005, 0.007 → 0.0005, 1.1 → 0.05, 4 → 0.5
    let s = format!("{x}");
    let decimals = s.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
    0.5 * 10f64.powi(-decimals)
}

/// One batch: an (example, rule, λ) run over all initial conditions.
#[derive(Clone, Debug)]
struct Batch {
    example: Example,
    rule: PaperKind,
    lambda: Option<f64>,
    form: PerturbationForm,
    scenario: Scenario,
}

fn batch_scenario(
    example: Example,
    rule: PaperKind,
    lambda: Option<f64>,
    form: PerturbationForm,
    opts: &ReproduceOptions,
) -> Scenario {
    let name = format!("example{}-{}", example.number(), rule.name());
    let mut s = Scenario::builtin(&name).expect("built-in paper scenario");
    s.disturbance = opts.disturbance.clone();
    if let RuleSpec::Paper { params, .. } = &mut s.rule {
        params.form = form;
        if let Some(l) = lambda {
            params.lambda = l;
        }
    }
    s
}

/// The work one (example, rule, λ, form) batch took: accepted adaptive steps
/// and events, summed over its initial conditions.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchWork {
    /// Example 1, 2 or 3.
    pub example: u8,
    /// Which rule.
    pub rule: PaperKind,
    /// λ (Table 4 batches), or `None`.
    pub lambda: Option<f64>,
    /// The form the batch ran with.
    pub form: PerturbationForm,
    /// Accepted integrator steps.
    pub steps: u64,
    /// Events up to the longest horizon, `t_0` included.
    pub events: u64,
}

/// The result of [`reproduce`].
#[derive(Clone, Debug, PartialEq)]
pub struct Reproduction {
    /// Tables 1–3, then Table 4 at 10 s, then Table 4 at the longest horizon.
    pub rows: Vec<Row>,
    /// Total accepted integrator steps (a measure of the work done).
    pub steps: u64,
    /// Steps and events of each batch, in the order they ran.
    pub batches: Vec<BatchWork>,
    /// Runs in total.
    pub runs: usize,
    /// Runs that did not reach the horizon normally (diverged, Zeno, step limit).
    pub abnormal_runs: usize,
}

/// Number of simulations [`reproduce`] runs for `opts`.
pub fn run_count(opts: &ReproduceOptions) -> usize {
    batch_keys(&opts.forms).len() * opts.initial_conditions
}

/// The batches to run: for each form, 9 for Tables 1–3 and 3 rules × 3 new λ
/// values for Table 4 (λ = 1 is Table 3's batch); the static rule, which has
/// no perturbation, only once, with the first form.
fn batch_keys(forms: &[PerturbationForm]) -> Vec<(Example, PaperKind, Option<f64>, PerturbationForm)> {
    let mut keys = Vec::new();
    for (fi, &form) in forms.iter().enumerate() {
        let rules = PaperKind::ALL.into_iter().filter(|r| fi == 0 || *r != PaperKind::Static);
        for rule in rules {
            for example in [Example::One, Example::Two, Example::Three] {
                keys.push((example, rule, None, form));
            }
            for &lambda in &TABLE_4_LAMBDAS[..3] {
                keys.push((Example::Three, rule, Some(lambda), form));
            }
        }
    }
    keys
}

/// Reproduces Tables 1–4. `progress` is called once per finished simulation.
pub fn reproduce(opts: &ReproduceOptions, progress: &(dyn Fn() + Sync)) -> Reproduction {
    reproduce_tables(&[1, 2, 3, 4], opts, progress)
}

/// Reproduces only the given tables (1–4; Table 4 includes its 100 s rows),
/// running only the batches they need. Rows come in the order of
/// [`reproduce`], restricted to those tables.
pub fn reproduce_tables(
    tables: &[u8],
    opts: &ReproduceOptions,
    progress: &(dyn Fn() + Sync),
) -> Reproduction {
    // Table 4's λ = 1 column is Table 3's batch, so Table 4 needs all of Example 3.
    let wanted = |example: Example, lambda: Option<f64>| {
        let n = example.number();
        (lambda.is_none() && tables.contains(&n)) || (n == 3 && tables.contains(&4))
    };
    let batches: Vec<Batch> = batch_keys(&opts.forms)
        .into_iter()
        .filter(|(example, _, lambda, _)| wanted(*example, *lambda))
        .map(|(example, rule, lambda, form)| Batch {
            example,
            rule,
            lambda,
            form,
            scenario: batch_scenario(example, rule, lambda, form, opts),
        })
        .collect();

    let models: Vec<_> = batches.iter().map(|b| b.scenario.loop_model()).collect();
    let mut jobs = Vec::new();
    // Runs of the same loop from the same initial state, whatever their
    // rules, go into one group: `simulate_adaptive_rules` integrates them
    // together while they coincide (indices into `jobs`).
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let same_loop = |a: &LoopModel, b: &LoopModel| {
        a.plant == b.plant && a.controller == b.controller && a.disturbance == b.disturbance
    };
    for (bi, b) in batches.iter().enumerate() {
        let n = b.scenario.plant.n();
        let x0s = uniform_ball(n, opts.initial_conditions, b.scenario.initial_conditions.radius, opts.seed);
        for x0 in x0s {
            let shared = groups.iter().position(|g| {
                let (gb, gx) = &jobs[g[0]];
                *gx == x0 && same_loop(&models[*gb], &models[bi])
            });
            match shared {
                Some(g) => groups[g].push(jobs.len()),
                None => groups.push(vec![jobs.len()]),
            }
            jobs.push((bi, x0));
        }
    }
    // The tables count events only: the L2 quadratures are not integrated.
    let adaptive = AdaptiveOptions {
        horizon: opts.horizon_s,
        rtol: opts.rtol,
        energies: false,
        ..AdaptiveOptions::default()
    };
    // The horizons the rows read: each run's interval statistics at them are
    // computed on its core, right after the run, rather than all at the end
    // on one.
    let mut horizons: Vec<f64> = HORIZONS.iter().copied().filter(|h| *h <= opts.horizon_s).collect();
    if !horizons.contains(&opts.horizon_s) {
        horizons.push(opts.horizon_s);
    }
    // The largest groups first (Example 3's, twelve rules each), handed out
    // one at a time, so that the last to start on each core are small ones:
    // the cores then run out of work together. The outcomes go back to
    // their jobs by index below, so the order changes nothing else.
    groups.sort_by_key(|g| std::cmp::Reverse(g.len()));
    let grouped = par_map_in_order(&groups, |g| {
        let rules: Vec<RuleModel> = g.iter().map(|&j| models[jobs[j].0].rule.clone()).collect();
        let (bi, x0) = &jobs[g[0]];
        let outs = simulate_adaptive_rules(&models[*bi], &rules, *x0, &adaptive);
        g.iter().for_each(|_| progress());
        outs.into_iter()
            .map(|out| {
                let stats: Vec<IntervalStats> =
                    horizons.iter().map(|&h| interval_stats(&out.event_times, h)).collect();
                (out, stats)
            })
            .collect::<Vec<_>>()
    });
    let mut outcomes = vec![AdaptiveOutcome::default(); jobs.len()];
    let mut stats_at: Vec<Vec<IntervalStats>> = vec![Vec::new(); jobs.len()];
    for (g, outs) in groups.iter().zip(grouped) {
        for (&j, (out, stats)) in g.iter().zip(outs) {
            outcomes[j] = out;
            stats_at[j] = stats;
        }
    }

    let steps = outcomes.iter().map(|o| o.steps).sum();
    let mut work: Vec<BatchWork> = batches
        .iter()
        .map(|b| BatchWork {
            example: b.example.number(),
            rule: b.rule,
            lambda: b.lambda,
            form: b.form,
            steps: 0,
            events: 0,
        })
        .collect();
    for ((bi, _), out) in jobs.iter().zip(&outcomes) {
        work[*bi].steps += out.steps;
        work[*bi].events += out.event_times.len() as u64;
    }
    let abnormal_runs = outcomes.iter().filter(|o| o.diverged || o.zeno || o.step_limit).count();
    let summarise = |bi: usize, horizon: f64| -> HorizonSummary {
        let k = horizons.iter().position(|h| *h == horizon).expect("a row's horizon was computed");
        let at: Vec<_> = jobs
            .iter()
            .zip(&stats_at)
            .filter(|((b, _), _)| *b == bi)
            .map(|((_, x0), stats)| (stats[k], x0))
            .collect();
        horizon_summary(horizon, &at, batches[bi].scenario.plant.n())
    };
    let find_batch = |example: u8, rule: PaperKind, lambda: Option<f64>, form: PerturbationForm| -> usize {
        batches
            .iter()
            .position(|b| {
                b.example.number() == example
                    && b.rule == rule
                    && (b.form == form || rule == PaperKind::Static)
                    && (b.lambda == lambda || (b.lambda.is_none() && lambda == Some(1.0)))
            })
            .expect("batch for every cell")
    };
    let row_for =
        |paper: Option<&PaperCell>, example: u8, rule: PaperKind, lambda: Option<f64>, horizon: f64, form| {
            let bi = find_batch(example, rule, lambda, form);
            let h = summarise(bi, horizon);
            Row {
                example,
                rule,
                form,
                lambda,
                horizon_s: horizon,
                samples: h.samples_mean,
                samples_std_error: h.samples_std_error,
                min_inter_event_s: h.min_interval_mean_s,
                min_inter_event_std_error_s: h.min_interval_std_error_s,
                paper_samples: paper.map(|p| p.samples),
                paper_min_inter_event_s: paper.map(|p| p.min_inter_event_s),
                runs_without_interval: h.runs_without_interval,
            }
        };

    let mut rows = Vec::new();
    for &form in &opts.forms {
        let in_tables = TABLES_1_TO_3.iter().filter(|c| tables.contains(&c.example));
        for c in in_tables.filter(|c| c.horizon_s <= opts.horizon_s) {
            rows.push(row_for(Some(c), c.example, c.rule, None, c.horizon_s, form));
        }
        if !tables.contains(&4) {
            continue;
        }
        for c in TABLE_4.iter().filter(|c| c.horizon_s <= opts.horizon_s) {
            rows.push(row_for(Some(c), 3, c.rule, c.lambda, c.horizon_s, form));
        }
        if opts.horizon_s > 10.0 {
            for c in TABLE_4 {
                rows.push(row_for(None, 3, c.rule, c.lambda, opts.horizon_s, form));
            }
        }
    }
    Reproduction { rows, steps, batches: work, runs: jobs.len(), abnormal_runs }
}

/// Relative change of each row (the larger of its two cells) between two
/// reproductions of the same tables, used to check that halving the
/// tolerance changes nothing.
pub fn relative_changes(a: &[Row], b: &[Row]) -> Vec<f64> {
    let rel = |x: f64, y: f64| if x == y { 0.0 } else { (x - y).abs() / x.abs().max(y.abs()) };
    a.iter()
        .zip(b)
        .map(|(ra, rb)| {
            let s = rel(ra.samples, rb.samples);
            let m = match (ra.min_inter_event_s, rb.min_inter_event_s) {
                (Some(x), Some(y)) => rel(x, y),
                (None, None) => 0.0,
                _ => 1.0,
            };
            s.max(m)
        })
        .collect()
}

/// How far two reproductions of one row lie apart in units of Monte Carlo
/// noise: the larger over its two cells of `|a − b| / √(se_a² + se_b²)`,
/// the standard error of the difference of two *independent* means. `None`
/// without standard errors (fewer than two runs). A chaotic cell, whose runs
/// decorrelate when the tolerance changes, moves by a few of these units
/// however tight the tolerance; a cell whose runs stay correlated moves by
/// far less than one unless it has not converged.
pub fn change_in_std_errors(a: &Row, b: &Row) -> Option<f64> {
    let units = |x: f64, y: f64, sx: Option<f64>, sy: Option<f64>| -> Option<f64> {
        let se = (sx? * sx? + sy? * sy?).sqrt();
        Some(if x == y {
            0.0
        } else if se > 0.0 {
            (x - y).abs() / se
        } else {
            f64::INFINITY
        })
    };
    let s = units(a.samples, b.samples, a.samples_std_error, b.samples_std_error);
    let m = match (a.min_inter_event_s, b.min_inter_event_s) {
        (Some(x), Some(y)) => units(x, y, a.min_inter_event_std_error_s, b.min_inter_event_std_error_s),
        _ => None,
    };
    match (s, m) {
        (Some(s), Some(m)) => Some(s.max(m)),
        (s, m) => s.or(m),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_are_complete() {
        assert_eq!(TABLES_1_TO_3.len(), 27);
        assert_eq!(TABLE_4.len(), 12);
        // Table 4's λ = 1 column is Table 3's 10 s row.
        for c in TABLE_4.iter().filter(|c| c.lambda == Some(1.0)) {
            let t3 = TABLES_1_TO_3
                .iter()
                .find(|t| t.example == 3 && t.rule == c.rule && t.horizon_s == 10.0)
                .unwrap();
            assert_eq!(c.samples, t3.samples);
            assert!((c.min_inter_event_s - t3.min_inter_event_s).abs() <= 0.0011);
        }
    }

    #[test]
    fn agreement_uses_ten_percent_or_the_printed_precision() {
        let mut r = Row {
            example: 1,
            rule: PaperKind::Static,
            form: PerturbationForm::Additive,
            lambda: None,
            horizon_s: 10.0,
            samples: 41.0,
            samples_std_error: Some(0.5),
            min_inter_event_s: Some(0.244),
            min_inter_event_std_error_s: Some(0.003),
            paper_samples: Some(40.0),
            paper_min_inter_event_s: Some(0.24),
            runs_without_interval: 0,
        };
        assert_eq!(r.agrees(), Some(true));
        r.samples = 50.0;
        assert_eq!(r.agrees(), Some(false));
        assert_eq!(half_last_digit(0.007), 0.0005);
        assert_eq!(half_last_digit(4.0), 0.5);
    }

    #[test]
    fn a_change_is_measured_in_standard_errors_of_the_difference() {
        let a = Row {
            example: 1,
            rule: PaperKind::Continuous,
            form: PerturbationForm::Additive,
            lambda: None,
            horizon_s: 100.0,
            samples: 270.0,
            samples_std_error: Some(3.0),
            min_inter_event_s: Some(0.290),
            min_inter_event_std_error_s: Some(0.003),
            paper_samples: None,
            paper_min_inter_event_s: None,
            runs_without_interval: 0,
        };
        // Samples move by 1 of √(3² + 4²) = 5; the minimum by 0.005 of 0.005.
        let b = Row {
            samples: 275.0,
            samples_std_error: Some(4.0),
            min_inter_event_s: Some(0.285),
            min_inter_event_std_error_s: Some(0.004),
            ..a.clone()
        };
        assert!((change_in_std_errors(&a, &b).unwrap() - 1.0).abs() < 1e-9);
        let c = Row { min_inter_event_s: Some(0.270), ..b.clone() };
        assert!((change_in_std_errors(&a, &c).unwrap() - 4.0).abs() < 1e-9);
        assert_eq!(change_in_std_errors(&a, &a), Some(0.0));
        // No spread at all: any change is infinitely many standard errors.
        let flat = Row { samples_std_error: Some(0.0), min_inter_event_std_error_s: Some(0.0), ..a.clone() };
        let moved = Row { samples: 271.0, ..flat.clone() };
        assert_eq!(change_in_std_errors(&flat, &moved), Some(f64::INFINITY));
        let single = Row { samples_std_error: None, min_inter_event_std_error_s: None, ..a.clone() };
        assert_eq!(change_in_std_errors(&single, &b), None);
    }

    #[test]
    fn a_small_reproduction_runs_and_has_every_row() {
        let opts = ReproduceOptions { initial_conditions: 2, horizon_s: 10.0, ..Default::default() };
        let out = reproduce(&opts, &|| {});
        // 9 cells at 10 s of Tables 1–3 and the 12 of Table 4.
        assert_eq!(out.rows.len(), 9 + 12);
        assert_eq!(out.runs, run_count(&opts));
        for r in &out.rows {
            assert!(r.samples >= 1.0, "{r:?}");
        }
    }

    #[test]
    fn cells_count_with_ten_percent_on_samples_and_fifteen_on_the_minimum() {
        let r = Row {
            example: 3,
            rule: PaperKind::Continuous,
            form: PerturbationForm::Additive,
            lambda: None,
            horizon_s: 10.0,
            samples: 8.79,
            samples_std_error: None,
            min_inter_event_s: Some(0.70),
            min_inter_event_std_error_s: None,
            paper_samples: Some(8.0),
            paper_min_inter_event_s: Some(0.61),
            runs_without_interval: 0,
        };
        // 8.79 is within 10 % of 8; 0.70 is 14.8 % above 0.61.
        assert_eq!(r.cells_agreeing(), Some((true, true)));
        let off = Row { samples: 8.9, min_inter_event_s: Some(0.71), ..r.clone() };
        assert_eq!(off.cells_agreeing(), Some((false, false)));
        let none = Row { min_inter_event_s: None, ..r.clone() };
        assert_eq!(count_agreeing_cells([&r, &off, &none]), (3, 6));
        let unpaired = Row { paper_samples: None, ..r };
        assert_eq!(unpaired.cells_agreeing(), None);
    }

    #[test]
    fn both_forms_share_the_static_runs_and_label_every_row() {
        let both = vec![PerturbationForm::Additive, PerturbationForm::Lyapunov];
        let opts =
            ReproduceOptions { initial_conditions: 2, horizon_s: 10.0, forms: both, ..Default::default() };
        // 18 batches for the first form, 12 more (no static) for the second.
        assert_eq!(run_count(&opts), 30 * 2);
        let out = reproduce(&opts, &|| {});
        assert_eq!(out.runs, run_count(&opts));
        assert_eq!(out.rows.len(), 2 * (9 + 12));
        let (add, lya): (Vec<&Row>, Vec<&Row>) =
            out.rows.iter().partition(|r| r.form == PerturbationForm::Additive);
        assert_eq!(add.len(), lya.len());
        for (a, l) in add.iter().zip(&lya) {
            assert_eq!(
                (a.example, a.rule, a.lambda, a.horizon_s),
                (l.example, l.rule, l.lambda, l.horizon_s)
            );
            if a.rule == PaperKind::Static {
                assert_eq!(a.samples, l.samples);
                assert_eq!(a.min_inter_event_s, l.min_inter_event_s);
            }
        }
        // Example 1's continuous rule: the Lyapunov allowance p/|x| keeps the
        // error bound large near the origin, so it samples less.
        let ex1c = |rows: &[&Row]| {
            rows.iter().find(|r| r.example == 1 && r.rule == PaperKind::Continuous).unwrap().samples
        };
        assert!(ex1c(&lya) < ex1c(&add), "{} vs {}", ex1c(&lya), ex1c(&add));
    }

    #[test]
    fn one_table_runs_only_its_batches() {
        let opts = ReproduceOptions { initial_conditions: 2, horizon_s: 10.0, ..Default::default() };
        let t2 = reproduce_tables(&[2], &opts, &|| {});
        assert_eq!(t2.runs, 3 * 2);
        assert_eq!(t2.rows.len(), 3);
        assert!(t2.rows.iter().all(|r| r.example == 2 && r.lambda.is_none()));
        let all = reproduce(&opts, &|| {});
        let same: Vec<&Row> = all.rows.iter().filter(|r| r.example == 2).collect();
        assert_eq!(t2.rows.iter().collect::<Vec<_>>(), same);
    }
}
