//! `etcosim __role <plant|detector|controller> …`: the launcher re-executes
//! itself as each of the three processes, so `cargo run -p etcosim` always
//! builds everything a run needs. The same as running `plant-proc` etc.

use clap::Args;
use etcosim_runtime::config::{ProcessArgs, Role};
use std::process::ExitCode;

/// Arguments of the hidden `__role` sub-command.
#[derive(Args, Debug)]
pub struct RoleArgs {
    /// plant, detector or controller.
    pub role: String,
    #[command(flatten)]
    process: ProcessArgs,
}

/// Runs one process of the loop and returns its exit code.
pub fn run(args: RoleArgs) -> ExitCode {
    let Some(role) = Role::parse(&args.role) else {
        eprintln!("error: unknown role {:?} (plant, detector or controller)", args.role);
        return ExitCode::from(2);
    };
    etcosim_runtime::exit::process_main(args.process, |c| match role {
        Role::Plant => plant_proc::run(c).into_text(),
        Role::Detector => detector_proc::run(c).into_text(),
        Role::Controller => controller_proc::run(c).into_text(),
    })
}
