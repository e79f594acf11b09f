//! One controller process serving a fleet of loops (`etcosim run --loops N`).
//!
//! Loop `k` of a fleet with run id `<run>` is an ordinary loop with run id
//! `<run>-l<k>` and run folder `<out>/loop-<k>`: its channels, live files,
//! parts and leftovers are scoped by that id exactly as a one-loop run's are.
//! The controller process runs one [`crate::Controller`] stage per loop, each
//! on its own thread over its own transport: the stage runtime is reused
//! unchanged, and each thread writes the controller part of its loop.

use crate::Controller;
use etcosim_core::scenario::Scenario;
use etcosim_ipc::RunId;
use etcosim_runtime::config::{ProcessArgs, ProcessConfig};
use etcosim_runtime::exit::{finish, run};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The most loops one fleet may have.
pub const MAX_LOOPS: usize = 64;

/// The run id of loop `k` of the fleet `base`.
pub fn loop_run_id(base: &RunId, k: usize) -> Result<RunId, String> {
    RunId::new(&format!("{}-l{k}", base.as_str())).map_err(|e| format!("--run-id: loop {k}: {e}"))
}

/// The run folder of loop `k` inside the fleet's folder `dir`.
pub fn loop_dir(dir: &Path, k: usize) -> PathBuf {
    dir.join(format!("loop-{k}"))
}

/// The file loop `k`'s scenario is in (written by the launcher before anything starts).
pub fn loop_scenario_file(dir: &Path, k: usize) -> PathBuf {
    loop_dir(dir, k).join("scenario.toml")
}

/// The configuration of loop `k`: the fleet's, with the loop's run id, its
/// folder and its own scenario (a mixed fleet's loops have different plants,
/// so different controller laws).
pub fn loop_config(fleet: &ProcessConfig, k: usize) -> Result<ProcessConfig, String> {
    let file = loop_scenario_file(&fleet.out_dir, k);
    let scenario = Scenario::load(&file.to_string_lossy())
        .and_then(|s| s.validate().map(|()| s))
        .map_err(|e| format!("loop {k}: {}: {e}", file.display()))?;
    Ok(ProcessConfig {
        run_id: loop_run_id(&fleet.run_id, k)?,
        out_dir: loop_dir(&fleet.out_dir, k),
        scenario,
        ..fleet.clone()
    })
}

/// The whole `main` of the fleet's controller process: one controller stage
/// per loop, each on its own thread; exits 0 when every loop ended well,
/// 1 if one failed, 2 on bad arguments.
pub fn serve(args: ProcessArgs, loops: usize) -> ExitCode {
    if !(1..=MAX_LOOPS).contains(&loops) {
        eprintln!("error: --loops: {loops} is out of range 1..={MAX_LOOPS}");
        return ExitCode::from(2);
    }
    let configs = args
        .into_config()
        .map_err(|e| e.to_string())
        .and_then(|fleet| (0..loops).map(|k| loop_config(&fleet, k)).collect::<Result<Vec<_>, _>>());
    let configs = match configs {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let all_ok = std::thread::scope(|s| {
        let threads: Vec<_> = configs
            .iter()
            .enumerate()
            .map(|(k, config)| {
                std::thread::Builder::new().name(format!("controller-l{k}")).spawn_scoped(s, move || {
                    let (part, result) = run::<Controller>(config);
                    let ok = result.is_ok();
                    finish(config, part, result) == ExitCode::SUCCESS && ok
                })
            })
            .collect();
        // A thread that cannot be started fails the process; the others still
        // run to their end markers (or stop with the launcher).
        let ended: Vec<bool> =
            threads.into_iter().map(|t| t.is_ok_and(|h| h.join().unwrap_or(false))).collect();
        ended.into_iter().all(|ok| ok)
    });
    if all_ok { ExitCode::SUCCESS } else { ExitCode::from(1) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loops_get_their_own_run_ids_and_folders() {
        let base = RunId::new("fleet-x").unwrap();
        assert_eq!(loop_run_id(&base, 7).unwrap().as_str(), "fleet-x-l7");
        assert_eq!(loop_dir(Path::new("/r"), 3), Path::new("/r/loop-3"));
        let long = RunId::new(&"a".repeat(62)).unwrap();
        let e = loop_run_id(&long, 12).unwrap_err();
        assert!(e.contains("--run-id") && e.contains("loop 12"), "{e}");
    }
}
