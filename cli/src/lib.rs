//! # etcosim (library)
//!
//! The `etcosim` command: its sub-commands parse their flags and print; a
//! process run itself (supervisor, merging, the run folder) is
//! [`etcosim_launch`]'s, which the benchmarks use too. [`cmd::role::run`] is
//! what each re-executed child runs.
//!
//! Exit codes: 0 success, 1 the run failed, 2 bad input.

// Doc comments on clap arguments are also their --help text, where `<scenario>`
// and `[:ns]` are placeholders, not HTML or links.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

pub mod cmd;
pub mod output;
pub mod summary;

pub use etcosim_launch::{Failure, bad_input};

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Command-line interface of etcosim.
#[derive(Parser, Debug)]
#[command(name = "etcosim", version, about = "Event-triggered control loops: three processes over iceoryx2, an in-process simulator, and the paper's tables.", long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}
#[derive(Subcommand, Debug)]
enum Command {
    /// Run the loop as three processes (plant, detector, controller) over iceoryx2 and write a report.
    Run(etcosim_launch::run::RunArgs),
    /// Run a scenario in-process on the tick grid and write a run folder.
    Sim(cmd::sim::SimArgs),
    /// Run a scenario once per delay (or loss rate) of one channel; one table and one figure.
    Sweep(cmd::sweep::SweepArgs),
    /// Reproduce the paper's Tables 1–4 (Monte Carlo over initial conditions, all cores).
    Reproduce(cmd::reproduce::ReproduceArgs),
    /// Merge the parts of a run started by hand (plant-proc, detector-proc, controller-proc) into a report.
    Report(cmd::report::ReportArgs),
    /// Soak test: hours in real time, processes killed and restarted, and a verdict.
    Soak(cmd::soak::SoakArgs),
    /// Print or export the recording of a run made with --record (text, --csv, --json).
    Log(cmd::log::LogArgs),
    /// Replay a recording through the detector and controller code and check every decision bit for bit.
    Replay(cmd::replay::ReplayArgs),
    /// Watch a running (or finished) run live, read-only: `q` quits; `--once --json` prints one snapshot.
    Top(cmd::top::TopArgs),
    /// Validate a scenario file and exit (0 valid, 2 invalid).
    Check(cmd::check::CheckArgs),
    /// List the built-in scenarios, or print one as TOML (`scenarios show NAME`).
    Scenarios(cmd::scenarios::ScenariosArgs),
    /// Internal: run as one of the three processes (the launcher re-executes itself with this).
    #[command(name = "__role", hide = true)]
    Role(cmd::role::RoleArgs),
}

/// Result of a command.
pub type CmdResult = Result<(), Failure>;

/// Runs the command line `cli` and returns the process exit code.
pub fn main_with(cli: Cli) -> ExitCode {
    // Like any Unix tool, die quietly when the reader of our output goes away
    // (`etcosim scenarios | head`) instead of panicking on a broken pipe.
    // SAFETY: called at the start of main, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    output::init_logging();
    let result = match cli.command {
        Command::Role(a) => return cmd::role::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Sim(a) => cmd::sim::run(a),
        Command::Sweep(a) => cmd::sweep::run(a),
        Command::Reproduce(a) => cmd::reproduce::run(a),
        Command::Check(a) => cmd::check::run(a),
        Command::Log(a) => cmd::log::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Top(a) => cmd::top::run(a),
        Command::Soak(a) => cmd::soak::run(a),
        Command::Report(a) => cmd::report::run(a),
        Command::Scenarios(a) => cmd::scenarios::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::BadInput(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::RunFailed(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
