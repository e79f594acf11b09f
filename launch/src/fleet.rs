//! Many loops on one machine (`etcosim run --loops N`, N > 1): N plants and
//! N detectors as processes and one controller process serving them all.
//!
//! Loop `k` runs as run id `<run>-l<k>` in `<out>/loop-<k>`, so each loop is
//! an ordinary run to everything that scopes by run id (channels, live files,
//! parts, cleanup) and gets an ordinary `report.json` from [`assemble`]; the
//! fleet's `report.json` at the top holds what they share ([`FleetReport`]).
//! The controller process runs one controller stage per loop, a thread each
//! ([`controller_proc::fleet`]).

use crate::merge::Parts;
use crate::output;
use crate::report::load_scenario;
use crate::run::{Assembly, RunArgs, assemble, child_argv, impair_setup, validate_child_args};
use crate::supervisor::{ChildSpec, Ending, Supervisor};
use crate::{Failure, bad_input};
use anyhow::{Context, anyhow};
use controller_proc::fleet::{MAX_LOOPS, loop_dir, loop_run_id};
use etcosim_core::report::{
    Fleet, FleetCpu, FleetLoop, FleetReport, FleetSetup, LauncherSetup, MessageCounts, PerChannel,
    QueueDepth, Report, Setup,
};
use etcosim_core::scenario::{FleetPhase, Scenario, ScenarioError};
use etcosim_ipc::RunId;
use etcosim_runtime::config::Role;
use etcosim_runtime::latency::{LatencyHistogram, SmallCounts};
use etcosim_runtime::part::Histogram;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where the plants' deadline grids lie relative to each other.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Phase {
    /// Every plant on the same grid: all ticks at once (the worst case for the shared controller).
    #[default]
    Aligned,
    /// Plant `k` of N is k/N of a tick after plant 0.
    Spread,
}

impl Phase {
    /// `aligned` or `spread`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Aligned => "aligned",
            Phase::Spread => "spread",
        }
    }

    /// Offset of loop `k`'s grid, in ticks.
    pub fn offset(self, k: usize, loops: usize) -> f64 {
        match self {
            Phase::Aligned => 0.0,
            Phase::Spread => k as f64 / loops as f64,
        }
    }
}

/// Checks `--loops` (before anything is started).
pub fn check_loops(loops: usize) -> Result<(), Failure> {
    if (1..=MAX_LOOPS).contains(&loops) {
        Ok(())
    } else {
        Err(bad_input(anyhow!("--loops: {loops} is out of range 1..={MAX_LOOPS}")))
    }
}

/// Whether `etcosim run` is to run a fleet: `--loops N` with N > 1, or a
/// scenario file with a `[fleet]` table (also a bad one: [`launch_fleet`] says what is wrong).
pub fn is_fleet(args: &RunArgs) -> bool {
    args.loops > 1 || args.scenario.as_deref().is_some_and(|s| !matches!(Scenario::load_fleet(s), Ok(None)))
}

/// What a finished fleet run left behind.
pub struct FleetOutcome {
    /// The fleet's report as written.
    pub report: FleetReport,
    /// Each loop's report, in loop order.
    pub loops: Vec<Report>,
    /// The fleet's folder.
    pub dir: PathBuf,
}

/// The children of a fleet in start order: the controller (child 0), the
/// detectors (1..=N), the plants (N+1..=2N); which loop child `i` belongs to.
fn loop_of_child(i: usize, loops: usize) -> Option<usize> {
    match i {
        0 => None,
        i if i <= loops => Some(i - 1),
        i => Some(i - loops - 1),
    }
}

/// Launches, supervises and reports a fleet of `args.loops` loops.
pub fn launch_fleet(
    args: &RunArgs,
    on_poll: &mut dyn FnMut(&mut Supervisor),
) -> Result<FleetOutcome, Failure> {
    let plan = plan(args)?;
    let (n, scenarios) = (plan.scenarios.len(), &plan.scenarios);
    // The children get what was decided, no `auto`; the idle-poll request
    // is held until the fleet is over.
    let fastest = scenarios.iter().map(|s| s.timing.wall_rate_hz()).fold(0.0, f64::max);
    let privileges = crate::privileges::take(&args.flags, n, fastest);
    let flags = &privileges.flags.clone();
    let phase = plan.phase;
    let base = match &args.run_id {
        Some(r) => RunId::new(r).map_err(|e| bad_input(anyhow!("--run-id: {e}")))?,
        None => RunId::unique("fleet").map_err(|e| anyhow!("making a run id: {e}"))?,
    };
    let ids: Vec<RunId> =
        (0..n).map(|k| loop_run_id(&base, k)).collect::<Result<_, _>>().map_err(|e| bad_input(anyhow!(e)))?;
    let existed = args.out.as_deref().is_some_and(|d| d.exists());
    let dir = output::run_dir(args.out.as_deref(), &plan.name, flags.mode.name())?;
    let loop_args = |k: usize, scenario_file: &Path| {
        let mut v = child_argv(flags, scenario_file, &ids[k], &loop_dir(&dir, k));
        v.extend(["--grid-phase".to_string(), phase.offset(k, n).to_string()]);
        v
    };
    // Every loop's scenario is checked as its processes will read it before
    // anything of an earlier run is cleared or anything is started.
    let pending: Vec<PathBuf> =
        (0..n).map(|k| dir.join(format!(".loop-{k}.scenario.toml.pending"))).collect();
    let checked = pending.iter().zip(scenarios).enumerate().try_for_each(|(k, (p, s))| {
        output::write_atomic(p, s.to_toml().as_bytes())?;
        validate_child_args(&loop_args(k, p))
    });
    if let Err(e) = checked {
        for p in &pending {
            let _ = std::fs::remove_file(p);
        }
        if !existed {
            let _ = std::fs::remove_dir(&dir);
        }
        return Err(e);
    }
    output::clear_earlier_run_noted(&dir)?;
    clear_loop_dirs(&dir)?;
    let scenario_files: Vec<PathBuf> = (0..n).map(|k| loop_dir(&dir, k).join("scenario.toml")).collect();
    for (p, file) in pending.iter().zip(&scenario_files) {
        let d = file.parent().expect("a loop's scenario is in its folder");
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        std::fs::rename(p, file).with_context(|| format!("writing {}", file.display()))?;
    }
    // The fleet's own record: the fleet file as given, or the one scenario all loops run.
    match &plan.fleet_file {
        Some(path) => {
            let to = dir.join("fleet.toml");
            std::fs::copy(path, &to).with_context(|| format!("writing {}", to.display()))?;
        }
        None => {
            let to = dir.join("scenario.toml");
            output::write_atomic(&to, scenarios[0].to_toml().as_bytes())?;
        }
    }
    let scenario = &scenarios[0];

    let _ = etcosim_ipc::cleanup::cleanup_dead_nodes();
    let _ = etcosim_ipc::shutdown::install_shutdown_handlers();
    let exe = std::env::current_exe().context("locating the etcosim executable")?;
    // The controller reads loop k's scenario for loop k (`controller_proc::fleet::loop_config`).
    let mut controller = child_argv(flags, &scenario_files[0], &base, &dir);
    controller.extend(["--loops".to_string(), n.to_string()]);
    let mut children =
        vec![(Role::Controller, ChildSpec { exe: exe.clone(), common: controller, dir: dir.clone() })];
    for role in [Role::Detector, Role::Plant] {
        for (k, file) in scenario_files.iter().enumerate() {
            let d = loop_dir(&dir, k);
            children.push((role, ChildSpec { exe: exe.clone(), common: loop_args(k, file), dir: d }));
        }
    }
    let started = Instant::now();
    let mut sup = Supervisor::start_children(children, args.restart)?;
    let ending = sup.supervise(etcosim_ipc::shutdown::shutdown_signal, on_poll);
    let wall_s = started.elapsed().as_secs_f64();
    let launcher = LauncherSetup {
        transport: flags.transport.to_string(),
        wait: flags.wait_at(fastest).to_string(),
        idle_poll: privileges.idle.is_some(),
        idle_poll_warning: privileges.idle_warning.clone(),
        fallbacks: privileges.fallbacks.clone(),
        keep_warm: flags.keep_warm,
        rehearse: flags.rehearses(scenario),
        pin: flags.pin.as_ref().map(|p| p.to_string()),
        rt_priority: flags.rt_priority.wanted(),
        restart: format!("{:?}", args.restart).to_lowercase(),
        cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        impair: impair_setup(flags, scenario),
    };
    drop(privileges);

    // A loop ended as the fleet did, unless the process that failed was
    // another loop's (the controller is every loop's).
    let failed_loop = match &ending {
        Ending::ChildFailed { pid, .. } => sup.child_of_pid(*pid).map(|i| loop_of_child(i, n)),
        _ => None,
    };
    let mut reports = Vec::with_capacity(n);
    for (k, id) in ids.iter().enumerate() {
        let ending_k = match (&ending, failed_loop) {
            (Ending::ChildFailed { .. }, Some(Some(j))) if j != k => Ending::Completed,
            _ => ending.clone(),
        };
        let gaps: Vec<_> =
            sup.gaps.iter().filter(|g| loop_of_child(g.child, n).is_none_or(|j| j == k)).cloned().collect();
        let how = Assembly {
            mode: flags.mode.name(),
            plots: !args.no_plots,
            setup: Setup::Launcher(launcher.clone()),
            wall_s,
        };
        reports.push(assemble(&scenarios[k], &how, id, &loop_dir(&dir, k), &ending_k, &gaps)?);
    }
    let parts: Vec<Parts> = (0..n).map(|k| Parts::read(&loop_dir(&dir, k))).collect();
    let _ = etcosim_ipc::cleanup::remove_run(&base);
    let mut leftover: Vec<String> =
        etcosim_ipc::cleanup::leftover_files(Some(&base)).iter().map(|p| p.display().to_string()).collect();
    leftover.extend(reports.iter().flat_map(|r| r.leftover_files.iter().flatten().cloned()));
    let report = FleetReport {
        etcosim_version: env!("CARGO_PKG_VERSION").to_string(),
        mode: flags.mode.name().to_string(),
        status: if reports.iter().all(|r| r.status == "ok") { "ok" } else { "failed" }.to_string(),
        error: reports
            .iter()
            .enumerate()
            .find_map(|(k, r)| r.error.as_ref().map(|e| format!("loop {k}: {e}"))),
        scenario: plan.name.clone(),
        rule: common(reports.iter().map(|r| r.rule.as_str())),
        run_id: base.as_str().to_string(),
        rate_hz: reports.first().map_or(0.0, |r| r.rate_hz),
        duration_s: reports.iter().map(|r| r.duration_s).fold(0.0, f64::max),
        wall_s,
        loops: reports.iter().enumerate().map(|(k, r)| fleet_loop(k, r)).collect(),
        fleet: fleet_totals(&reports, &parts, wall_s),
        setup: FleetSetup {
            loops: n,
            phase: phase.name().to_string(),
            controller: "thread-per-loop".to_string(),
            launcher,
        },
        leftover_files: leftover,
    };
    output::write_json(&dir.join("report.json"), &report)?;
    Ok(FleetOutcome { report, loops: reports, dir })
}

/// What a fleet runs: one scenario per loop, the phase, the fleet's name.
struct Plan {
    /// Loop `k`'s scenario, overrides applied.
    scenarios: Vec<Scenario>,
    phase: Phase,
    /// The fleet file's name, or the scenario's when every loop runs one.
    name: String,
    /// The `[fleet]` file, if the fleet came from one.
    fleet_file: Option<PathBuf>,
}

/// Reads what to run: `--loops N` copies of a scenario, or the loops of a
/// `[fleet]` file. A fleet file names its own loops, so `--loops` with one is
/// refused rather than guessed at (repeat? cut?); its `phase`, when it sets
/// one, is the fleet's, else `--phase` is.
fn plan(args: &RunArgs) -> Result<Plan, Failure> {
    let fleet = match args.scenario.as_deref() {
        Some(s) => Scenario::load_fleet(s).map_err(bad_input)?,
        None => None,
    };
    let Some(fleet) = fleet else {
        check_loops(args.loops)?;
        let mut s = load_scenario(args.scenario.as_deref(), args.overrides.duration, args.overrides.rate)?;
        if let Some(f) = args.flags.realtime_factor {
            s.set_realtime_factor(f).map_err(bad_input)?;
        }
        let name = s.name.clone();
        return Ok(Plan { scenarios: vec![s; args.loops], phase: args.phase, name, fleet_file: None });
    };
    if args.loops != 1 {
        return Err(bad_input(anyhow!(
            "--loops: {} is not allowed with a [fleet] file, which names its own {} loops",
            args.loops,
            fleet.loops.len()
        )));
    }
    let mut scenarios = Vec::with_capacity(fleet.loops.len());
    for (k, m) in fleet.loops.into_iter().enumerate() {
        let mut s = m.scenario;
        let loop_k = |e: ScenarioError| bad_input(anyhow!("fleet.loops[{k}] ({:?}): {e}", m.entry));
        if let Some(d) = args.overrides.duration {
            s.set_duration(d.0).map_err(loop_k)?;
        }
        if let Some(r) = args.overrides.rate {
            s.set_rate(r).map_err(loop_k)?;
        }
        if let Some(f) = args.flags.realtime_factor {
            s.set_realtime_factor(f).map_err(loop_k)?;
        }
        s.validate().map_err(loop_k)?;
        scenarios.push(s);
    }
    let phase = match fleet.phase {
        Some(FleetPhase::Aligned) => Phase::Aligned,
        Some(FleetPhase::Spread) => Phase::Spread,
        None => args.phase,
    };
    Ok(Plan { scenarios, phase, name: fleet.name, fleet_file: args.scenario.as_ref().map(PathBuf::from) })
}

/// The one value every loop has, or `mixed`.
fn common<'a>(mut values: impl Iterator<Item = &'a str>) -> String {
    let first = values.next().unwrap_or_default();
    if values.all(|v| v == first) { first.to_string() } else { "mixed".to_string() }
}

/// Removes the `loop-<k>` folders an earlier fleet left in `dir`: their parts
/// would be read as this run's.
fn clear_loop_dirs(dir: &Path) -> Result<(), Failure> {
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_loop = name
            .strip_prefix("loop-")
            .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()));
        if is_loop && entry.path().is_dir() {
            std::fs::remove_dir_all(entry.path())
                .with_context(|| format!("clearing {}", entry.path().display()))?;
        }
    }
    Ok(())
}

fn lost(r: &Report) -> u64 {
    r.messages.as_ref().map_or(0, |m| m.state.lost + m.event.lost + m.control.lost)
}

/// Whether a loop's events match its ideal run (see [`FleetLoop::met_ideal`]).
fn met_ideal(r: &Report) -> bool {
    let Some(ideal) = &r.ideal else { return false };
    let (got, want) = (r.events.count, ideal.events.count);
    let count_ok = got.abs_diff(want) as f64 <= (0.05 * want as f64).max(1.0);
    let min_ok = match (r.events.min_interval_s, ideal.events.min_interval_s) {
        (Some(a), Some(b)) => a >= 0.95 * b,
        (None, None) => true,
        _ => false,
    };
    r.status == "ok" && count_ok && min_ok
}

fn fleet_loop(k: usize, r: &Report) -> FleetLoop {
    FleetLoop {
        index: k,
        scenario: r.scenario.clone(),
        rule: r.rule.clone(),
        run_id: r.run_id.clone().unwrap_or_default(),
        dir: format!("loop-{k}"),
        status: r.status.clone(),
        ticks: r.ticks,
        overruns: r.overruns,
        events: r.events.count,
        ideal_events: r.ideal.as_ref().map_or(0, |i| i.events.count),
        lost: lost(r),
        met_ideal: met_ideal(r),
        loop_latency_ns: r.latency_ns.as_ref().map(|l| l.loop_.clone()).unwrap_or_default(),
    }
}

/// The fleet's totals: sums over the loops' reports, the loop-latency and
/// queue-depth histograms merged over their parts, and the controller
/// process's CPU (every loop's controller part reads the one process's
/// usage: per incarnation the latest reading counts, once).
fn fleet_totals(reports: &[Report], parts: &[Parts], wall_s: f64) -> Fleet {
    let sum = |f: &dyn Fn(&PerChannel<MessageCounts>) -> &MessageCounts| {
        let mut t = MessageCounts::default();
        for m in reports.iter().filter_map(|r| r.messages.as_ref()).map(f) {
            t.sent += m.sent;
            t.received += m.received;
            t.lost += m.lost;
        }
        t
    };
    let messages =
        PerChannel { state: sum(&|m| &m.state), event: sum(&|m| &m.event), control: sum(&|m| &m.control) };
    let ticking_s = parts
        .iter()
        .flat_map(|p| p.of(Role::Plant))
        .map(|p| p.stopped_ns.saturating_sub(p.started_ns) as f64 * 1e-9)
        .fold(0.0, f64::max);
    let rate = |c: &MessageCounts| if ticking_s > 0.0 { c.sent as f64 / ticking_s } else { 0.0 };
    let messages_per_s = PerChannel {
        state: rate(&messages.state),
        event: rate(&messages.event),
        control: rate(&messages.control),
    };
    let mut latency = LatencyHistogram::new();
    let mut depth = SmallCounts::new();
    let mut controller_cpu = std::collections::BTreeMap::<u32, f64>::new();
    for p in parts {
        latency.add(&p.histogram(Histogram::Loop));
        for c in p.of(Role::Controller) {
            let e = controller_cpu.entry(c.incarnation).or_default();
            *e = e.max(c.usage.cpu_s());
            if let Some(f) = c.figures.controller() {
                depth.add(&SmallCounts::from_buckets(&f.queue_depth));
            }
        }
    }
    let role_cpu =
        |f: &dyn Fn(&etcosim_core::report::Processes) -> Option<&etcosim_core::report::ProcessSummary>| {
            reports.iter().filter_map(|r| r.processes.as_ref()).filter_map(f).map(|s| s.cpu_s).sum::<f64>()
        };
    let (plants_s, detectors_s) = (role_cpu(&|p| p.plant.as_ref()), role_cpu(&|p| p.detector.as_ref()));
    let controller_s: f64 = controller_cpu.values().sum();
    let total_s = plants_s + detectors_s + controller_s;
    let pct = |s: f64| if wall_s > 0.0 { 100.0 * s / wall_s } else { 0.0 };
    Fleet {
        loops: reports.len(),
        messages,
        messages_per_s,
        ticks: reports.iter().map(|r| r.ticks).sum(),
        events: reports.iter().map(|r| r.events.count).sum(),
        overruns: reports.iter().map(|r| r.overruns).sum(),
        overrun_percent_max: reports
            .iter()
            .map(|r| if r.ticks > 0 { 100.0 * r.overruns as f64 / r.ticks as f64 } else { 0.0 })
            .fold(0.0, f64::max),
        lost: reports.iter().map(lost).sum(),
        loops_met_ideal: reports.iter().filter(|r| met_ideal(r)).count(),
        loop_latency_ns: latency.summary(),
        cpu: FleetCpu {
            plants_s,
            detectors_s,
            controller_s,
            total_s,
            plants_percent: pct(plants_s),
            detectors_percent: pct(detectors_s),
            controller_percent: pct(controller_s),
            total_percent: pct(total_s),
        },
        controller_queue_depth: QueueDepth {
            drains: depth.len(),
            p50: depth.quantile(0.5),
            p99: depth.quantile(0.99),
            max: depth.max(),
        },
    }
}

/// The few lines `etcosim run --loops N` prints.
pub fn summary(r: &FleetReport, dir: &Path) -> String {
    let f = &r.fleet;
    let l = &f.loop_latency_ns;
    format!(
        "fleet {} ({} loops, {} phase, {} {}): {}\n\
         events {}   ticks {}   overruns {} (max {:.2} % of a plant's ticks)   lost {}   loops met ideal {}/{}\n\
         messages/s  state {:.0}   event {:.0}   control {:.0}\n\
         loop latency  p50 {:.1} µs   p99 {:.1} µs   max {:.1} µs\n\
         CPU  plants {:.1} %   detectors {:.1} %   controller {:.1} %   total {:.1} %   controller queue depth p99 {} max {}\n\
         report: {}",
        r.run_id,
        f.loops,
        r.setup.phase,
        r.scenario,
        r.mode,
        r.status,
        f.events,
        f.ticks,
        f.overruns,
        f.overrun_percent_max,
        f.lost,
        f.loops_met_ideal,
        f.loops,
        f.messages_per_s.state,
        f.messages_per_s.event,
        f.messages_per_s.control,
        l.p50 as f64 / 1e3,
        l.p99 as f64 / 1e3,
        l.max as f64 / 1e3,
        f.cpu.plants_percent,
        f.cpu.detectors_percent,
        f.cpu.controller_percent,
        f.cpu.total_percent,
        f.controller_queue_depth.p99,
        f.controller_queue_depth.max,
        dir.join("report.json").display(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_map_to_their_loops() {
        let n = 3;
        let loops: Vec<_> = (0..=2 * n).map(|i| loop_of_child(i, n)).collect();
        assert_eq!(loops, [None, Some(0), Some(1), Some(2), Some(0), Some(1), Some(2)]);
    }

    #[test]
    fn loops_out_of_range_name_the_flag() {
        for bad in [0, 65] {
            let Err(Failure::BadInput(e)) = check_loops(bad) else { panic!("{bad} accepted") };
            assert_eq!(e.to_string(), format!("--loops: {bad} is out of range 1..=64"));
        }
        assert!(check_loops(1).is_ok() && check_loops(64).is_ok());
        assert_eq!(Phase::Spread.offset(3, 4), 0.75);
        assert_eq!(Phase::Aligned.offset(3, 4), 0.0);
    }
}
