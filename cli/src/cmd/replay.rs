//! `etcosim replay RUN_DIR`: feed a recording's states and events to the
//! detector's and controller's code again and check every decision bit for
//! bit (see [`etcosim_launch::replay`]).

use crate::{CmdResult, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::scenario::Scenario;
use etcosim_launch::Failure;
use etcosim_launch::replay::{Window, replay};
use etcosim_runtime::recorder::read_run;
use std::path::PathBuf;

/// Arguments of `etcosim replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Run folder of a run made with --record.
    pub run_dir: PathBuf,
    /// Compare only messages from this simulated time on, s (the replay still starts at 0).
    #[arg(long)]
    pub from: Option<f64>,
    /// Compare only messages up to this simulated time, s.
    #[arg(long)]
    pub to: Option<f64>,
    /// Print the verdict as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Replays; exit 0 when everything agrees, 1 at the first difference.
pub fn run(args: ReplayArgs) -> CmdResult {
    let scenario_file = args.run_dir.join("scenario.toml");
    let scenario = Scenario::load(&scenario_file.to_string_lossy())
        .map_err(|e| bad_input(anyhow!("{}: {e}", scenario_file.display())))?;
    let files = read_run(&args.run_dir).map_err(bad_input)?;
    let window =
        Window { from: args.from.unwrap_or(f64::NEG_INFINITY), to: args.to.unwrap_or(f64::INFINITY) };
    if window.from > window.to {
        return Err(bad_input(anyhow!("--from ({}) is after --to ({})", window.from, window.to)));
    }
    let v = replay(&scenario, &files, window);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| anyhow!(e))?);
    } else {
        println!(
            "replayed {} states of {} incarnations: {} events, {} verdicts, {} control updates compared",
            v.states, v.incarnations, v.events, v.verdicts, v.updates
        );
        if v.torn_files > 0 {
            println!("{} recording(s) end in a torn record (a process was killed)", v.torn_files);
        }
    }
    match &v.mismatch {
        None => {
            if !args.json {
                println!("all agree bit for bit");
            }
            Ok(())
        }
        Some(m) => {
            if !args.json {
                println!(
                    "first difference: {} (incarnation {}), {} at tick {} (t = {} s), {}:\n  recorded: {}\n  replayed: {}",
                    m.role, m.incarnation, m.channel, m.tick, m.t, m.what, m.recorded, m.replayed
                );
            }
            Err(Failure::RunFailed(anyhow!("the replay differs from the recording")))
        }
    }
}
