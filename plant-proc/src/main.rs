//! `plant-proc`: the plant process (master clock) of an etcosim loop.
//!
//! Start the three processes of a loop by hand, in three terminals, with the
//! same scenario and run id (the plant waits for the other two):
//!
//! ```text
//! controller-proc --scenario example1-static --run-id demo
//! detector-proc   --scenario example1-static --run-id demo
//! plant-proc      --scenario example1-static --run-id demo
//! ```
//! then `etcosim report runs/demo` merges the parts into report.json (the
//! default folder of each process is `runs/<run-id>`).

use clap::Parser;
use etcosim_runtime::config::ProcessArgs;
use etcosim_runtime::exit::{process_main, run};
use std::process::ExitCode;

/// The plant process of an etcosim loop: integrates the plant with the held
/// control, publishes a state sample per tick and applies control updates.
/// Start controller-proc and detector-proc with the same --scenario and
/// --run-id; the plant waits for both, then runs the scenario's duration.
#[derive(Parser, Debug)]
#[command(name = "plant-proc", version, verbatim_doc_comment)]
struct Args {
    #[command(flatten)]
    process: ProcessArgs,
}

fn main() -> ExitCode {
    process_main(Args::parse().process, run::<plant_proc::Plant>)
}
