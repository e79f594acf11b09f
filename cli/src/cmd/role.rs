//! `etcosim __role <plant|detector|controller> …`: the launcher re-executes
//! itself as each of the three processes, so `cargo run -p etcosim` always
//! builds everything a run needs. The same as running `plant-proc` etc.
//! The dispatch itself is [`etcosim_launch::role::run_role`]. A plant
//! started by hand over Zenoh collects the other roles' parts
//! ([`etcosim_runtime::handoff`]) and then writes `report.json` itself.

use clap::Args;
use etcosim_ipc::TransportKind;
use etcosim_runtime::config::{ProcessArgs, Role};
use etcosim_runtime::exit::process_main;
use std::path::PathBuf;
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
    let merge_into = by_hand_zenoh_plant(role, &args.process);
    let code = process_main(args.process, |c| etcosim_launch::role::run_role(role, c));
    let Some(dir) = merge_into else { return code };
    // The parts of the roles on other hosts came over Zenoh: this host has
    // the whole run, so it writes the report as `etcosim report` would.
    let (parts, _) = etcosim_runtime::part::read_parts(&dir);
    if !Role::ALL.iter().all(|r| parts.iter().any(|p| p.role() == *r)) {
        return code;
    }
    let report = crate::cmd::report::ReportArgs { dir, no_plots: true, json: false };
    match crate::cmd::report::run(report) {
        Ok(()) => code,
        Err(etcosim_launch::Failure::BadInput(e) | etcosim_launch::Failure::RunFailed(e)) => {
            eprintln!("error: plant: merging the parts into report.json: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// The run folder of a plant started by hand over Zenoh (not by the
/// launcher, which merges itself), where it writes the report at the end.
fn by_hand_zenoh_plant(role: Role, args: &ProcessArgs) -> Option<PathBuf> {
    let by_hand = role == Role::Plant && args.parent_pid.is_none() && args.flags.zenoh.mesh.is_none();
    (by_hand && args.flags.transport == TransportKind::Zenoh)
        .then(|| args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&args.run_id)))
}
