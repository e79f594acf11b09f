//! `detector-proc`: the detector process of an etcosim loop (see `plant-proc --help`).

use clap::Parser;
use etcosim_runtime::config::ProcessArgs;
use etcosim_runtime::exit::{process_main, run};
use std::process::ExitCode;

/// The detector process of an etcosim loop. Start it with the same --scenario and
/// --run-id as plant-proc and the other process; it runs until the plant's
/// end-of-run marker reaches it (or SIGINT/SIGTERM).
#[derive(Parser, Debug)]
#[command(name = "detector-proc", version, verbatim_doc_comment)]
struct Args {
    #[command(flatten)]
    process: ProcessArgs,
}

fn main() -> ExitCode {
    process_main(Args::parse().process, run::<detector_proc::Detector>)
}
