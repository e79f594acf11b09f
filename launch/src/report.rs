//! The report fields a run shares with `sim`: loading the scenario, the tick
//! grid (what `sim` runs, and the ideal a process run is compared with), and
//! the typed report's common part.

use crate::{Failure, bad_input};
use etcosim_core::closed_loop::{GridOptions, SimOutcome, simulate_grid};
use etcosim_core::metrics::{L2Check, interval_stats, l2_certificate, tau_bound};
use etcosim_core::report::{L2Summary, Report};
use etcosim_core::scenario::{DEFAULT_SCENARIO, Scenario};
use etcosim_runtime::duration::Seconds;

/// Loads a scenario by name or path and applies `--duration` / `--rate`.
pub fn load_scenario(
    name: Option<&str>,
    duration: Option<Seconds>,
    rate: Option<f64>,
) -> Result<Scenario, Failure> {
    let mut s = Scenario::load(name.unwrap_or(DEFAULT_SCENARIO)).map_err(bad_input)?;
    if let Some(d) = duration {
        s.set_duration(d.0).map_err(bad_input)?;
    }
    if let Some(r) = rate {
        s.set_rate(r).map_err(bad_input)?;
    }
    s.validate().map_err(bad_input)?;
    Ok(s)
}

/// The tick grid of a scenario (what `sim` runs, and the ideal of `run`).
pub fn grid_options(s: &Scenario, localize: bool, trajectory: bool) -> GridOptions {
    let ticks = s.timing.ticks();
    GridOptions {
        h: s.timing.h(),
        substeps: s.timing.substeps,
        ticks,
        localize,
        trajectory_every: if trajectory { (ticks / 20_000).max(1) } else { 0 },
    }
}

/// Runs the scenario on the tick grid (what `sim` does, and the ideal of `run`).
pub fn simulate(s: &Scenario, localize: bool, trajectory: bool) -> SimOutcome {
    simulate_grid(&s.loop_model(), s.x0_state(), &grid_options(s, localize, trajectory))
}

/// The report fields every mode shares, from a scenario and the events it produced.
pub fn base_report(s: &Scenario, mode: &str, event_times: &[f64], ticks: u64) -> Report {
    Report {
        etcosim_version: env!("CARGO_PKG_VERSION").to_string(),
        mode: mode.to_string(),
        status: "ok".to_string(),
        scenario: s.name.clone(),
        plant: s.plant.model().to_string(),
        rule: s.rule.kind().to_string(),
        disturbance: s.disturbance.kind().to_string(),
        rate_hz: s.timing.rate_hz,
        duration_s: s.timing.duration_s,
        ticks,
        events: interval_stats(event_times, f64::MAX).into(),
        x0: s.x0.clone(),
        tau_bound_s: tau_bound(s),
        ..Report::default()
    }
}

/// Adds the L2 check to a report, for the paper's example plants.
pub fn add_l2(report: &mut Report, s: &Scenario, z_energy: f64, w_energy: f64) {
    if let Some(cert) = l2_certificate(s, &s.x0_state()) {
        let guaranteed = s.loop_model().rule.has_l2_guarantee();
        report.l2 = Some(L2Summary::new(&L2Check::new(cert, z_energy, w_energy), guaranteed));
    }
}
