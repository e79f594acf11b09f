//! What `top` reads from the system: which folder a run id names, the live
//! files of a run folder, whether their writers are alive (`/proc`), and
//! what the scenario and the report say. Read-only: nothing here writes a
//! file or waits for a process.

use crate::model::{FileReading, Ideal, Liveness, Reading, RunFacts};
use etcosim_core::metrics::interval_stats;
use etcosim_core::scenario::Scenario;
use etcosim_runtime::live::{Counter, LiveCounters};
use std::path::{Path, PathBuf};

/// The ideal is simulated only for scenarios up to this many ticks (an hour
/// at 1 kHz takes seconds of CPU, which a live view should not spend).
const MAX_IDEAL_TICKS: u64 = 1_000_000;

/// The run folder `target` names: the folder itself; `runs/<target>` (where
/// processes started by hand put a run); the `--out` of a running process
/// started with `--run-id <target>` (a launched run's children all are);
/// or a folder under `runs/` whose `report.json` has that `run_id`.
pub fn resolve(target: &str) -> Result<PathBuf, String> {
    let direct = Path::new(target);
    if direct.is_dir() {
        return Ok(direct.to_path_buf());
    }
    let under_runs = Path::new("runs").join(target);
    if under_runs.is_dir() {
        return Ok(under_runs);
    }
    if let Some(dir) = running_out_dir(target) {
        return Ok(dir);
    }
    if let Some(dir) = reported_dir(target) {
        return Ok(dir);
    }
    Err(format!(
        "RUN_DIR|RUN_ID: `{target}` is neither a folder, nor runs/{target}, nor the --run-id of a running \
         process, nor the run_id of a report under runs/"
    ))
}

/// The `--out` folder of a live process whose command line says `--run-id id`.
fn running_out_dir(id: &str) -> Option<PathBuf> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let pid = entry.file_name();
        if !pid.to_string_lossy().bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let args: Vec<&[u8]> = cmd.split(|b| *b == 0).collect();
        let value = |flag: &str| args.windows(2).find(|w| w[0] == flag.as_bytes()).map(|w| w[1]);
        if value("--run-id") != Some(id.as_bytes()) {
            continue;
        }
        let out = match value("--out") {
            Some(o) => PathBuf::from(String::from_utf8_lossy(o).into_owned()),
            None => PathBuf::from("runs").join(id),
        };
        let out = if out.is_relative() {
            std::fs::read_link(entry.path().join("cwd")).map_or(out.clone(), |cwd| cwd.join(&out))
        } else {
            out
        };
        if out.is_dir() {
            return Some(out);
        }
    }
    None
}

/// A folder under `runs/` whose report says `"run_id": id`.
fn reported_dir(id: &str) -> Option<PathBuf> {
    std::fs::read_dir("runs").ok()?.flatten().map(|e| e.path()).find(|dir| {
        std::fs::read_to_string(dir.join("report.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|r| r["run_id"] == id)
    })
}

/// Every `<role>-<n>.live` of `dir`, read now.
pub fn read_run(dir: &Path) -> Reading {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some((role, incarnation)) = parse_live_name(&name) else { continue };
        let Some(snap) = LiveCounters::read(&entry.path()) else { continue };
        let liveness = match snap.get(Counter::Pid) {
            0 => Liveness::Unknown,
            pid if is_alive(pid, role) => Liveness::Alive,
            _ if dir.join(format!("{role}-{incarnation}.part")).exists() => Liveness::Exited,
            _ => Liveness::Killed,
        };
        files.push(FileReading { role: role.to_string(), incarnation, snap, liveness });
    }
    Reading { at_ns: etcosim_ipc::clock::now_ns(), files, report_written: dir.join("report.json").exists() }
}

/// `plant-3.live` → (`plant`, 3).
fn parse_live_name(name: &str) -> Option<(&'static str, u32)> {
    let (role, inc) = name.strip_suffix(".live")?.rsplit_once('-')?;
    let role = crate::model::ROLES.into_iter().find(|r| *r == role)?;
    Some((role, inc.parse().ok()?))
}

/// Whether `pid` is a live (not zombie) process playing `role` (its command
/// line names the role: `etcosim __role detector …` or `detector-proc …`),
/// so a reused pid is not taken for it.
fn is_alive(pid: u64, role: &str) -> bool {
    let proc = PathBuf::from(format!("/proc/{pid}"));
    let running = std::fs::read_to_string(proc.join("stat"))
        .ok()
        .and_then(|s| s.rsplit_once(')').map(|(_, rest)| rest.trim_start().chars().next()))
        .is_some_and(|state| state != Some('Z') && state != Some('X'));
    running
        && std::fs::read(proc.join("cmdline")).is_ok_and(|c| {
            c.split(|b| *b == 0)
                .any(|a| a == role.as_bytes() || a.ends_with(format!("{role}-proc").as_bytes()))
        })
}

/// What the run folder says about the run: its length (scenario.toml) and
/// the zero-latency reference — the report's `ideal.events` once it is
/// written, else `etcosim sim` of the scenario, run here (up to
/// [`MAX_IDEAL_TICKS`]).
pub fn run_facts(dir: &Path) -> RunFacts {
    let scenario = Scenario::load(&dir.join("scenario.toml").to_string_lossy()).ok();
    let total_ticks = scenario.as_ref().map(|s| s.timing.ticks());
    let reported = std::fs::read_to_string(dir.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|r| {
            let e = &r["ideal"]["events"];
            Some(Ideal {
                count: e["count"].as_u64()? as usize,
                min_interval_s: e["min_interval_s"].as_f64(),
                mean_interval_s: e["mean_interval_s"].as_f64(),
            })
        });
    let ideal = reported.or_else(|| {
        let s = scenario.filter(|s| s.timing.ticks() <= MAX_IDEAL_TICKS)?;
        let out = etcosim_launch::report::simulate(&s, false, false);
        let times: Vec<f64> = out.events.iter().map(|e| e.event.t).collect();
        let stats = interval_stats(&times, f64::MAX);
        Some(Ideal {
            count: stats.count,
            min_interval_s: stats.min_interval,
            mean_interval_s: stats.mean_interval,
        })
    });
    RunFacts { total_ticks, ideal }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_file_names() {
        assert_eq!(parse_live_name("plant-0.live"), Some(("plant", 0)));
        assert_eq!(parse_live_name("detector-12.live"), Some(("detector", 12)));
        assert_eq!(parse_live_name("detector-12.part"), None);
        assert_eq!(parse_live_name("recorder-1.live"), None);
        assert_eq!(parse_live_name("plant-x.live"), None);
    }

    #[test]
    fn this_process_is_alive_and_a_made_up_role_is_not() {
        let me = std::process::id() as u64;
        assert!(!is_alive(me, "no-such-role"));
        assert!(!is_alive(u32::MAX as u64, "plant"));
    }

    #[test]
    fn an_unknown_run_is_bad_input_naming_the_rule() {
        let e = resolve("no-such-run-anywhere-42").unwrap_err();
        assert!(e.contains("runs/no-such-run-anywhere-42"), "{e}");
    }

    #[test]
    fn a_dead_writer_without_a_part_was_killed_and_with_one_exited() {
        let dir = tempfile::tempdir().unwrap();
        // Our own pid, in a file of a role this process does not play.
        drop(LiveCounters::create(dir.path(), "detector", 0).unwrap());
        drop(LiveCounters::create(dir.path(), "controller", 0).unwrap());
        std::fs::write(dir.path().join("controller-0.part"), b"").unwrap();
        let r = read_run(dir.path());
        let of = |role: &str| r.files.iter().find(|f| f.role == role).unwrap().liveness;
        assert_eq!((of("detector"), of("controller")), (Liveness::Killed, Liveness::Exited));
        assert!(!r.report_written);
    }
}
