//! A process run from start to report: check the arguments, start and
//! supervise the three processes, merge their parts into the run folder.
//! `etcosim run`, `etcosim soak` and the loop benchmark all go through [`launch`].

use crate::merge::{self, Parts};
use crate::output;
use crate::plots::{self, LatencySeries};
use crate::privileges::{self, Privileges};
use crate::report::{add_l2, base_report, load_scenario, simulate};
use crate::supervisor::{ChildSpec, Ending, Gap, RestartPolicy, Supervisor};
use crate::{Failure, bad_input};
use anyhow::{Context, anyhow};
use clap::Args;
use etcosim_core::metrics::interval_stats;
use etcosim_core::report::{Ideal, ImpairSetup, LauncherSetup, PerChannel, Report, Setup};
use etcosim_core::scenario::Scenario;
use etcosim_ipc::RunId;
use etcosim_runtime::config::ProcessArgs;
use etcosim_runtime::flags::{LoopFlags, ScenarioOverrides, Toggle};
use etcosim_runtime::part::Histogram;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `etcosim run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Built-in scenario name or TOML file (default: example1-static).
    pub scenario: Option<String>,
    /// What to override of the scenario.
    #[command(flatten)]
    pub overrides: ScenarioOverrides,
    /// How the three processes run the loop (passed on to them).
    #[command(flatten)]
    pub flags: LoopFlags,
    /// Run folder (default runs/<scenario>-<mode>-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id (default: a fresh unique one); names the services etcosim/<run-id>/<channel>.
    #[arg(long)]
    pub run_id: Option<String>,
    /// What to do when a process dies: never (stop and report) or on-failure (restart it).
    #[arg(long, value_enum, default_value = "never")]
    pub restart: RestartPolicy,
    /// Do not write plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print report.json to stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Loops to run, 1 to 64: N plants and N detectors, one controller process serving them all.
    #[arg(long, default_value_t = 1)]
    pub loops: usize,
    /// With --loops: the plants' deadline grids aligned, or spread k/N of a tick apart.
    #[arg(long, value_enum, default_value = "aligned")]
    pub phase: crate::fleet::Phase,
}

impl RunArgs {
    /// Parses `etcosim run` arguments from a list (without the `run` itself),
    /// e.g. `["example1-static", "--duration", "2s", "--pin", "same"]`.
    pub fn from_args<I, S>(args: I) -> Result<RunArgs, clap::Error>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Wrapper {
            #[command(flatten)]
            run: RunArgs,
        }
        let argv = std::iter::once("run".to_string()).chain(args.into_iter().map(Into::into));
        Ok(Wrapper::try_parse_from(argv)?.run)
    }
}

/// What a finished run left behind.
pub struct RunOutcome {
    /// The report as written.
    pub report: Report,
    /// The run folder.
    pub dir: PathBuf,
}

/// Launches, supervises and reports a run. `on_poll` is called with the
/// supervisor at every poll while the run goes on (the soak test kills
/// processes from there).
pub fn launch(args: &RunArgs, on_poll: &mut dyn FnMut(&mut Supervisor)) -> Result<RunOutcome, Failure> {
    let args = &with_zenoh_mesh(args)?;
    let asked = &args.flags;
    let mut scenario = load_scenario(args.scenario.as_deref(), args.overrides.duration, args.overrides.rate)?;
    if let Some(f) = asked.realtime_factor {
        scenario.set_realtime_factor(f).map_err(bad_input)?;
    }
    let run_id = match &args.run_id {
        Some(r) => RunId::new(r).map_err(|e| bad_input(anyhow!("--run-id: {e}")))?,
        None => RunId::unique("run").map_err(|e| anyhow!("making a run id: {e}"))?,
    };
    let existed = args.out.as_deref().is_some_and(|d| d.exists());
    let dir = output::run_dir(args.out.as_deref(), &scenario.name, asked.mode.name())?;
    // Check every argument the children will get before starting any of them,
    // and before touching what an earlier run left in the folder.
    let pending = dir.join(".scenario.toml.pending");
    output::write_atomic(&pending, scenario.to_toml().as_bytes())?;
    if let Err(e) = validate_child_args(&child_args(args, &pending, &run_id, &dir)) {
        // Bad input leaves no half-made run folder behind (a folder the user
        // made beforehand stays, even if empty).
        let _ = std::fs::remove_file(&pending);
        if !existed {
            let _ = std::fs::remove_dir(&dir);
        }
        return Err(e);
    }
    output::clear_earlier_run_noted(&dir)?;
    let scenario_file = dir.join("scenario.toml");
    std::fs::rename(&pending, &scenario_file)
        .with_context(|| format!("writing {}", scenario_file.display()))?;
    // Held until the run is over (the idle-poll request: the kernel drops it
    // if the launcher dies); the children get what was decided, no `auto`.
    let privileges = privileges::take(asked, 1, scenario.timing.wall_rate_hz());
    let flags = &privileges.flags.clone();
    let common = child_argv(flags, &scenario_file, &run_id, &dir);

    // A crashed launcher may have left dead nodes behind: clean them up first.
    let _ = etcosim_ipc::cleanup::cleanup_dead_nodes();
    let _ = etcosim_ipc::shutdown::install_shutdown_handlers();

    let exe = std::env::current_exe().context("locating the etcosim executable")?;
    let started = Instant::now();
    let mut sup = Supervisor::start(ChildSpec { exe, common, dir: dir.clone() }, args.restart)?;
    let ending = sup.supervise(etcosim_ipc::shutdown::shutdown_signal, on_poll);
    let wall_s = started.elapsed().as_secs_f64();
    let idle_poll = privileges.idle.is_some();
    // The idle-poll request ends with the run.
    let Privileges { idle, idle_warning, fallbacks, .. } = privileges;
    drop(idle);

    let setup = Setup::Launcher(LauncherSetup {
        transport: flags.transport.to_string(),
        wait: flags.wait_at(scenario.timing.wall_rate_hz()).to_string(),
        idle_poll,
        idle_poll_warning: idle_warning,
        fallbacks,
        keep_warm: flags.keep_warm,
        rehearse: flags.rehearses(&scenario),
        pin: flags.effective_pin_at(scenario.timing.wall_rate_hz()).as_ref().map(|p| p.to_string()),
        rt_priority: flags.rt_priority.wanted(),
        restart: format!("{:?}", args.restart).to_lowercase(),
        cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        impair: impair_setup(flags, &scenario),
    });
    let how = Assembly { mode: flags.mode.name(), plots: !args.no_plots, setup, wall_s };
    let report = assemble(&scenario, &how, &run_id, &dir, &ending, &sup.gaps)?;
    Ok(RunOutcome { report, dir })
}

/// Over Zenoh, the launcher joins its three processes itself, over loopback
/// TCP ([`etcosim_runtime::zenoh_net::ZenohMesh`]); endpoints of one's own
/// are for the role commands, one process per host.
fn with_zenoh_mesh(args: &RunArgs) -> Result<RunArgs, Failure> {
    let mut args = args.clone();
    let zenoh = &mut args.flags.zenoh;
    if args.flags.transport != etcosim_ipc::TransportKind::Zenoh || zenoh.mesh.is_some() {
        return Ok(args);
    }
    if !zenoh.listen.is_empty() || !zenoh.connect.is_empty() {
        let flag = if zenoh.listen.is_empty() { "--zenoh-connect" } else { "--zenoh-listen" };
        return Err(bad_input(anyhow!(
            "{flag}: `etcosim run` joins its three processes over loopback itself; to put the roles on \
             hosts of their own, start each with its role command (plant-proc, detector-proc, controller-proc) \
             and give it the endpoints"
        )));
    }
    zenoh.mesh = Some(
        etcosim_runtime::zenoh_net::ZenohMesh::pick()
            .context("picking two loopback ports for the Zenoh mesh")?,
    );
    Ok(args)
}

/// The argv every child gets: the scenario file (which carries the
/// overrides and the real-time factor), the run, and the loop flags rendered
/// back from their typed values. `--idle-poll` stays with the launcher, which
/// holds the request for the whole run itself.
fn child_args(args: &RunArgs, scenario_file: &Path, run_id: &RunId, dir: &Path) -> Vec<String> {
    child_argv(&args.flags, scenario_file, run_id, dir)
}

/// [`child_args`] from the loop flags alone (a replay at recorded speed starts children too).
pub(crate) fn child_argv(flags: &LoopFlags, scenario_file: &Path, run_id: &RunId, dir: &Path) -> Vec<String> {
    let mut v = vec![
        "--scenario".to_string(),
        scenario_file.display().to_string(),
        "--run-id".into(),
        run_id.as_str().to_string(),
        "--out".into(),
        dir.display().to_string(),
    ];
    v.extend(LoopFlags { realtime_factor: None, idle_poll: Toggle::Off, ..flags.clone() }.to_args());
    v
}

/// `setup.impair` as given (counts filled in by [`count_impaired`]); `None` without `--impair`.
pub(crate) fn impair_setup(flags: &LoopFlags, scenario: &Scenario) -> Option<ImpairSetup> {
    let imp = flags.impairment(scenario, flags.mode).ok().filter(|i| i.is_active())?;
    Some(ImpairSetup {
        spec: imp.specs().iter().map(|s| s.to_string()).collect(),
        seed: imp.seed,
        ..ImpairSetup::default()
    })
}

/// What the senders dropped and delayed on purpose, summed over incarnations.
fn count_impaired(imp: &mut ImpairSetup, parts: &Parts) {
    let sum = |counts: Vec<&etcosim_runtime::part::ChannelCounts>| {
        (counts.iter().map(|c| c.dropped_on_purpose).sum(), counts.iter().map(|c| c.delayed_on_purpose).sum())
    };
    let (s, e, c) = (
        sum(parts.plants().map(|p| &p.state).collect()),
        sum(parts.detectors().map(|d| &d.event).collect()),
        sum(parts.controllers().map(|c| &c.control).collect()),
    );
    imp.dropped_on_purpose = PerChannel { state: s.0, event: e.0, control: c.0 };
    imp.delayed_on_purpose = PerChannel { state: s.1, event: e.1, control: c.1 };
}

pub(crate) fn validate_child_args(common: &[String]) -> Result<(), Failure> {
    use clap::Parser;
    #[derive(clap::Parser)]
    struct Probe {
        #[command(flatten)]
        p: ProcessArgs,
    }
    let argv = std::iter::once("etcosim".to_string()).chain(common.iter().cloned());
    let probe = Probe::try_parse_from(argv).map_err(|e| {
        let msg = e.to_string();
        bad_input(anyhow!("{}", msg.trim().trim_start_matches("error: ")))
    })?;
    probe.p.into_config().map_err(bad_input)?;
    Ok(())
}

/// How to assemble a report.
pub struct Assembly<'a> {
    /// `realtime` or `lockstep`.
    pub mode: &'a str,
    /// Whether to write plots.
    pub plots: bool,
    /// The run's set-up (transport, wait, pinning…), as given.
    pub setup: Setup,
    /// Wall-clock length of the run in s.
    pub wall_s: f64,
}

/// Merges a run folder's parts and records into report.json, events.csv,
/// the .hgrm files and the plots, and removes what the run left in shared memory.
pub fn assemble(
    scenario: &Scenario,
    how: &Assembly,
    run_id: &RunId,
    dir: &Path,
    ending: &Ending,
    gaps: &[Gap],
) -> Result<Report, Failure> {
    let parts = Parts::read(dir);
    let rows = merge::read_events(dir)?;
    let (n, m) = (scenario.plant.n(), scenario.plant.m());
    merge::write_events_csv(dir, &rows, n, m)?;
    let hists = merge::write_hgrms(dir, &parts)?;

    let times: Vec<f64> = rows.iter().map(|r| r.t).collect();
    let mut report = base_report(scenario, how.mode, &times, 0);
    report.run_id = Some(run_id.as_str().to_string());
    report.realtime_factor = Some(scenario.timing.realtime_factor);
    merge::fill_report(&mut report, &parts, &rows, &hists, gaps, how.wall_s);
    if let Some(plant) = parts.plant().and_then(|p| p.figures.plant()) {
        if let Some(end) = &plant.end {
            add_l2(&mut report, scenario, end.z_energy, end.w_energy);
        }
        if let Some(d) = &plant.diverged {
            report.diverged = Some(d.clone());
        }
    }
    let ideal = simulate(scenario, false, false);
    let ideal_times: Vec<f64> = ideal.events.iter().map(|e| e.event.t).collect();
    report.ideal = Some(Ideal { events: interval_stats(&ideal_times, f64::MAX).into() });
    report.setup = Some(how.setup.clone());
    if let Some(Setup::Launcher(LauncherSetup { impair: Some(imp), .. })) = &mut report.setup {
        count_impaired(imp, &parts);
    }

    let error = match ending {
        Ending::Completed => parts.plant().filter(|p| p.status != "ok").and_then(|p| p.error.clone()),
        Ending::ChildFailed { role, pid, cause } => {
            // The plant's own error (divergence…) if it wrote one before exiting.
            let own = parts.of(*role).last().filter(|p| p.status != "killed").and_then(|p| p.error.clone());
            Some(match own {
                Some(e) if *role == etcosim_runtime::config::Role::Plant => e,
                _ => format!("the {} process (pid {pid}) {cause}", role.name()),
            })
        }
        Ending::Interrupted { signal } => Some(format!("interrupted by signal {signal}")),
    };
    if parts.plant().is_none() {
        report.missing_parts = Some("the plant wrote no part of the report".into());
    }
    if let Some(e) = &error {
        report.status = "failed".into();
        report.error = Some(e.clone());
    }

    // Everything of this run must be gone from /dev/shm and /tmp/iceoryx2.
    let _ = etcosim_ipc::cleanup::remove_run(run_id);
    let left: Vec<String> =
        etcosim_ipc::cleanup::leftover_files(Some(run_id)).iter().map(|p| p.display().to_string()).collect();
    report.leftover_files = Some(left);

    output::write_json(&dir.join("report.json"), &report)?;
    if how.plots {
        let series = plots::read_series(dir, n, m)?;
        let latency: Vec<LatencySeries> = Histogram::HOPS
            .iter()
            .filter_map(|hop| hists.get(hop).filter(|h| !h.is_empty()).map(|h| (hop, h)))
            .map(|(hop, h)| (hop.name().to_string(), h.percentile_curve(), h.log_buckets()))
            .collect();
        plots::run_plots(dir, scenario, &series, &latency)?;
        if let Some(b) = &report.latency_breakdown_ns {
            plots::breakdown_plot(dir, &scenario.name, b)?;
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The children parse what the launcher renders into the flags it was given
    /// (less the real-time factor, which the scenario file carries, and
    /// `--idle-poll`, which the launcher holds).
    #[test]
    fn the_children_get_the_flags_the_run_was_given() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Child {
            #[command(flatten)]
            p: ProcessArgs,
        }
        let cases: &[&[&str]] = &[
            &[],
            &["--wait", "spin-then-block", "--transport", "unix", "--mode", "lockstep", "--idle-poll"],
            &[
                "--wait",
                "busy-poll",
                "--transport",
                "uds",
                "--pin",
                "plant=0,detector=1",
                "--rt-priority",
                "5",
            ],
            &["--connect-timeout", "250ms", "--hlog-interval", "0.5s", "--realtime-factor", "0.5"],
        ];
        let run_id = RunId::new("child-args-test").unwrap();
        for case in cases {
            let run = RunArgs::from_args(case.iter().copied()).unwrap();
            let argv = child_args(&run, Path::new("/tmp/s.toml"), &run_id, Path::new("/tmp/out"));
            let child =
                Child::try_parse_from(std::iter::once("child".to_string()).chain(argv.iter().cloned()))
                    .unwrap_or_else(|e| panic!("{case:?} rendered as {argv:?}: {e}"))
                    .p;
            let want = LoopFlags { realtime_factor: None, idle_poll: Toggle::Off, ..run.flags.clone() };
            assert_eq!(child.flags, want, "{case:?} rendered as {argv:?}");
            assert_eq!(child.overrides, ScenarioOverrides::default(), "the scenario file carries them");
            assert_eq!((child.scenario.as_str(), child.run_id.as_str()), ("/tmp/s.toml", "child-args-test"));
            assert_eq!(child.out.as_deref(), Some(Path::new("/tmp/out")));
        }
    }
}
