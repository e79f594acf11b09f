//! Glue between run data and `etcosim-plot` (being written).

use etcosim_core::closed_loop::{EventRecord, TrajectoryPoint};
use etcosim_core::paper::Row;
use etcosim_core::scenario::Scenario;
use std::path::Path;

/// Plots of one run.
pub fn run_plots(
    _dir: &Path,
    _s: &Scenario,
    _events: &[EventRecord],
    _trajectory: &[TrajectoryPoint],
    _latency: &[(String, Vec<(f64, f64)>)],
) -> anyhow::Result<()> {
    Ok(())
}

/// Plots of `reproduce`.
pub fn reproduce_plots(_dir: &Path, _rows: &[Row]) -> anyhow::Result<()> {
    Ok(())
}
