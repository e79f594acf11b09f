//! The other side of [`crate::supervisor`]: the supervisor re-executes the
//! current executable as `<exe> __role <plant|detector|controller> …`, so
//! every binary that calls [`crate::run::launch`] answers that with
//! [`main_if_role`] before parsing its own command line.

use clap::Parser;
use etcosim_runtime::config::{ProcessArgs, Role};
use std::process::ExitCode;

/// `__role <role>` and the process flags.
#[derive(Parser, Debug)]
#[command(name = "__role")]
struct RoleCommand {
    /// plant, detector or controller.
    role: String,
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
    Some(etcosim_runtime::exit::process_main(cmd.process, |c| match role {
        Role::Plant => plant_proc::run(c).into_text(),
        Role::Detector => detector_proc::run(c).into_text(),
        Role::Controller => controller_proc::run(c).into_text(),
    }))
}
