//! `etcosim __role <plant|detector|controller> …`: the launcher re-executes
//! itself as each of the three processes, so `cargo run -p etcosim` always
//! builds everything a run needs. The same as running `plant-proc` etc.
//! The dispatch itself is [`etcosim_launch::role::run_role`].

use clap::Args;
use etcosim_runtime::config::{ProcessArgs, Role};
use etcosim_runtime::exit::process_main;
use std::process::ExitCode;

/// Arguments of the hidden `__role` sub-command.
#[derive(Args, Debug)]
pub struct RoleArgs {
    /// plant, detector or controller.
    pub role: String,
    /// Controller: serve this many loops, `<run-id>-l<k>` (set by the fleet launcher).
    #[arg(long, hide = true)]
    loops: Option<usize>,
    #[command(flatten)]
    process: ProcessArgs,
}

/// Runs one process of the loop and returns its exit code.
pub fn run(args: RoleArgs) -> ExitCode {
    let Some(role) = Role::parse(&args.role) else {
        eprintln!("error: unknown role {:?} (plant, detector or controller)", args.role);
        return ExitCode::from(2);
    };
    if let (Role::Controller, Some(loops)) = (role, args.loops) {
        return controller_proc::fleet::serve(args.process, loops);
    }
    process_main(args.process, |c| etcosim_launch::role::run_role(role, c))
}
