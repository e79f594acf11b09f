//! `etcosim check FILE`: validate a scenario and nothing else.

use crate::{CmdResult, bad_input};
use clap::Args;
use etcosim_core::scenario::Scenario;

/// Arguments of `etcosim check`.
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Scenario file (TOML) or built-in name.
    pub file: String,
}

/// Parses and validates; prints one line either way.
pub fn run(args: CheckArgs) -> CmdResult {
    let s = Scenario::load(&args.file).map_err(bad_input)?;
    println!(
        "{}: ok ({} with the {} rule, {} disturbance, {} Hz for {} s)",
        args.file,
        s.plant.model(),
        s.rule.kind(),
        s.disturbance.kind(),
        s.timing.rate_hz,
        s.timing.duration_s
    );
    Ok(())
}
