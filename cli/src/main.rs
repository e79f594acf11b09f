//! `etcosim`: event-triggered control loops for real (see the library docs).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    etcosim::main_with(etcosim::Cli::parse())
}
