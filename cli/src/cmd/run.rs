//! `etcosim run`: the loop as three processes over iceoryx2, with a report.

use crate::summary::print_run;
use crate::{CmdResult, Failure};
use anyhow::anyhow;
use etcosim_launch::run::{RunArgs, launch};

/// Runs `etcosim run`.
pub fn run(args: RunArgs) -> CmdResult {
    etcosim_launch::fleet::check_loops(args.loops)?;
    if etcosim_launch::fleet::is_fleet(&args) {
        if args.flags.transport == etcosim_ipc::TransportKind::Zenoh {
            return Err(Failure::BadInput(anyhow!(
                "--transport zenoh runs one loop (--loops 1); a fleet runs over iceoryx2 or uds"
            )));
        }
        let fleet = etcosim_launch::fleet::launch_fleet(&args, &mut |_| {})?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&fleet.report)?);
        } else {
            println!("{}", etcosim_launch::fleet::summary(&fleet.report, &fleet.dir));
        }
        return match &fleet.report.error {
            None => Ok(()),
            Some(e) => Err(Failure::RunFailed(anyhow!("{e}; report in {}", fleet.dir.display()))),
        };
    }
    let outcome = launch(&args, &mut |_| {})?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&outcome.report)?);
    } else {
        print_run(&outcome.report, &outcome.dir);
    }
    match &outcome.report.error {
        None => Ok(()),
        Some(e) => Err(Failure::RunFailed(anyhow!("{e}; report in {}", outcome.dir.display()))),
    }
}
