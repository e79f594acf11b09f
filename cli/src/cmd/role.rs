//! `etcosim __role <plant|detector|controller> …`: the launcher re-executes
//! itself as each of the three processes, so `cargo run -p etcosim` always
//! builds everything a run needs. The same as running `plant-proc` etc.
//!
//! [`run_role_with`] is the one place a role name becomes a process's loop:
//! `__role` runs it over the transport the flags name, the benchmarks over
//! the in-process one.

use clap::Args;
use controller_proc::Controller;
use detector_proc::Detector;
use etcosim_ipc::Transport;
use etcosim_runtime::config::{ProcessArgs, ProcessConfig, Role};
use etcosim_runtime::exit::{Outcome, OverTransport, Process, process_main, run_over};
use plant_proc::Plant;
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
    struct Job<'a>(Role, &'a ProcessConfig);
    impl OverTransport for Job<'_> {
        type Output = Outcome;
        fn run<T: Transport>(self, t: &T) -> Outcome {
            run_role_with(self.0, self.1, t)
        }
    }
    process_main(args.process, |c| run_over(c, role, Job(role, c)))
}

/// Runs `role`'s loop over `transport` (no real-time set-up: the caller's).
pub fn run_role_with<T: Transport>(role: Role, config: &ProcessConfig, transport: &T) -> Outcome {
    match role {
        Role::Plant => Plant::run_with(config, transport).into_text(),
        Role::Detector => Detector::run_with(config, transport).into_text(),
        Role::Controller => Controller::run_with(config, transport).into_text(),
    }
}
