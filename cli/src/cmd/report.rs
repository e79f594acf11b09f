//! `etcosim report DIR`: merge the parts of a run whose processes were started
//! by hand (plant-proc, detector-proc and controller-proc with the same run
//! id and `--out DIR`) into the same report `etcosim run` writes.

use crate::summary::print_run;
use crate::{CmdResult, Failure, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::report::Setup;
use etcosim_core::scenario::Scenario;
use etcosim_ipc::RunId;
use etcosim_launch::merge::Parts;
use etcosim_launch::run::{Assembly, assemble};
use etcosim_launch::supervisor::Ending;
use etcosim_runtime::config::Role;
use std::path::PathBuf;

/// Arguments of `etcosim report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The run folder the three processes wrote their parts into.
    pub dir: PathBuf,
    /// Do not write plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print report.json to stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs `etcosim report`.
pub fn run(args: ReportArgs) -> CmdResult {
    let scenario_file = args.dir.join("scenario.toml");
    let scenario = Scenario::load(&scenario_file.display().to_string()).map_err(|e| {
        bad_input(anyhow!("{}: {e} (is {} a run folder?)", scenario_file.display(), args.dir.display()))
    })?;
    let parts = Parts::read(&args.dir);
    let plant = parts.plant().ok_or_else(|| {
        bad_input(anyhow!("{}: no plant part (plant-0.part) in this folder", args.dir.display()))
    })?;
    let run_id = RunId::new(&plant.run_id).map_err(|e| anyhow!("the plant part's run id: {e}"))?;
    // Parts of another run in the same folder would be merged into this one.
    if let Some(other) = parts.all.iter().find(|p| !p.run_id.is_empty() && p.run_id != plant.run_id) {
        return Err(bad_input(anyhow!(
            "{}: {}-{}.part is from run {:?}, the plant's from run {:?}: start each by-hand run with its own --out folder",
            args.dir.display(),
            other.role().name(),
            other.incarnation,
            other.run_id,
            plant.run_id
        )));
    }
    let mode = if plant.mode.is_empty() { "realtime".to_string() } else { plant.mode.clone() };
    let wall_s = plant.stopped_ns.saturating_sub(plant.started_ns) as f64 * 1e-9;
    // The last incarnation of each process tells how the run ended.
    let ending = Role::ALL
        .iter()
        .find_map(|role| {
            let p = parts.of(*role).last()?;
            (p.status != "ok").then(|| Ending::ChildFailed {
                role: *role,
                pid: p.pid,
                cause: p.error.clone().unwrap_or_else(|| p.status.clone()),
            })
        })
        .unwrap_or(Ending::Completed);
    let how = Assembly {
        mode: &mode,
        plots: !args.no_plots,
        setup: Setup::ByHand { launched: "by hand".into() },
        wall_s,
    };
    let report = assemble(&scenario, &how, &run_id, &args.dir, &ending, &[])?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_run(&report, &args.dir);
    }
    match &report.error {
        None => Ok(()),
        Some(e) => Err(Failure::RunFailed(anyhow!("{e}"))),
    }
}
