//! The other side of [`crate::supervisor`]: the supervisor re-executes the
//! current executable as `<exe> __role <plant|detector|controller> …`, so
//! every binary that calls [`crate::run::launch`] answers that with
//! [`main_if_role`] before parsing its own command line.
//!
//! [`run_role_with`] is the one place a role name becomes a process's loop:
//! `__role` runs it over the transport the flags name ([`run_role`]), the
//! benchmarks over the in-process one.

use clap::Parser;
use controller_proc::Controller;
use detector_proc::Detector;
use etcosim_ipc::Transport;
use etcosim_runtime::config::{ProcessArgs, ProcessConfig, Role};
use etcosim_runtime::exit::{Outcome, OverTransport, Process, run_over};
use plant_proc::Plant;
use std::process::ExitCode;

/// `__role <role>` and the process flags.
#[derive(Parser, Debug)]
#[command(name = "__role")]
struct RoleCommand {
    /// plant, detector or controller.
    role: String,
    /// Controller: serve this many loops, `<run-id>-l<k>` (set by the fleet launcher).
    #[arg(long, hide = true)]
    loops: Option<usize>,
    #[command(flatten)]
    process: ProcessArgs,
}

/// If this process was started as `<exe> __role …`, runs that process of
/// the loop and returns its exit code; otherwise `None`. Call it first in
/// `main`, before any thread exists.
pub fn main_if_role() -> Option<ExitCode> {
    let mut args = std::env::args_os().skip(1);
    if args.next().is_none_or(|a| a != "__role") {
        return None;
    }
    // As `etcosim` does for every sub-command: die quietly on a closed pipe, log through tracing.
    // SAFETY: called at the start of main, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    etcosim_runtime::config::init_tracing();
    let cmd = RoleCommand::try_parse_from(std::iter::once("__role".into()).chain(args))
        .unwrap_or_else(|e| e.exit());
    let Some(role) = Role::parse(&cmd.role) else {
        eprintln!("error: unknown role {:?} (plant, detector or controller)", cmd.role);
        return Some(ExitCode::from(2));
    };
    if let (Role::Controller, Some(loops)) = (role, cmd.loops) {
        return Some(controller_proc::fleet::serve(cmd.process, loops));
    }
    Some(etcosim_runtime::exit::process_main(cmd.process, |c| run_role(role, c)))
}

/// Runs `role`'s loop over the transport `config` names, with the real-time
/// set-up its flags ask for.
pub fn run_role(role: Role, config: &ProcessConfig) -> Outcome {
    struct Job<'a>(Role, &'a ProcessConfig);
    impl OverTransport for Job<'_> {
        type Output = Outcome;
        fn run<T: Transport>(self, t: &T) -> Outcome {
            run_role_with(self.0, self.1, t)
        }
    }
    run_over(config, role, Job(role, config))
}

/// Runs `role`'s loop over `transport` (no real-time set-up: the caller's).
pub fn run_role_with<T: Transport>(role: Role, config: &ProcessConfig, transport: &T) -> Outcome {
    match role {
        Role::Plant => Plant::run_with(config, transport).into_text(),
        Role::Detector => Detector::run_with(config, transport).into_text(),
        Role::Controller => Controller::run_with(config, transport).into_text(),
    }
}
