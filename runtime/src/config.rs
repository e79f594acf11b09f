//! The arguments every process takes, and the real-time set-up they ask for.
//!
//! The plant, detector and controller take the same arguments, so a user can
//! start the three by hand in three terminals with the same scenario and run
//! id (the launcher does exactly that for them).

use crate::flags::{LoopFlags, RtPriority, ScenarioOverrides, Toggle};
use etcosim_core::scenario::{DEFAULT_SCENARIO, Scenario, ScenarioError};
use etcosim_ipc::rt::{self, PinSpec};
use etcosim_ipc::{RunId, TransportKind, WaitStrategy};
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

/// How the three processes run the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Paced by CLOCK_MONOTONIC at the scenario's rate; updates act when they arrive.
    Realtime,
    /// As fast as possible; the plant waits for every verdict and update (computes what `sim` computes).
    Lockstep,
}

impl Mode {
    /// `realtime` or `lockstep`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

/// Command-line arguments shared by `plant-proc`, `detector-proc` and `controller-proc`.
#[derive(clap::Args, Clone, Debug)]
pub struct ProcessArgs {
    /// Built-in scenario name or TOML file; give all three processes the same one.
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Run id shared by the three processes; it names the iceoryx2 services
    /// `etcosim/<run-id>/<channel>` ([A-Za-z0-9_-], at most 64 characters).
    #[arg(long)]
    pub run_id: String,
    /// Folder for this process's part of the report (default runs/<run-id>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// What to override of the scenario.
    #[command(flatten)]
    pub overrides: ScenarioOverrides,
    /// How the loop runs.
    #[command(flatten)]
    pub flags: LoopFlags,
    /// Restart count of this process (set by the launcher).
    #[arg(long, default_value_t = 0, hide = true)]
    pub incarnation: u32,
    /// The launcher's pid: die when it dies (set by the launcher).
    #[arg(long, hide = true)]
    pub parent_pid: Option<u32>,
    /// Plant: put tick 0 on the fleet's shared deadline grid, this fraction
    /// of a tick after it (set by the fleet launcher, `--phase`).
    #[arg(long, hide = true)]
    pub grid_phase: Option<f64>,
}

/// A process's configuration, validated.
#[derive(Clone, Debug)]
pub struct ProcessConfig {
    /// The run.
    pub run_id: RunId,
    /// The scenario, with overrides applied.
    pub scenario: Scenario,
    /// Realtime or lockstep.
    pub mode: Mode,
    /// Where the part of the report goes.
    pub out_dir: PathBuf,
    /// CPUs to pin to.
    pub pin: Option<PinPlan>,
    /// SCHED_FIFO: auto, off or a priority base.
    pub rt_priority: RtPriority,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Hold a 0 µs CPU-latency request for the process's life (auto: where permitted).
    pub idle_poll: Toggle,
    /// Keep the event path warm on quiet ticks (`--keep-warm`).
    pub keep_warm: bool,
    /// Rehearse the event path on quiet ticks (`--rehearse` resolved; see [`ProcessConfig::rehearses`]).
    pub rehearse: bool,
    /// Transport.
    pub transport: TransportKind,
    /// Start-up timeout.
    pub connect_timeout: Duration,
    /// Where a Zenoh session listens and connects (`--transport zenoh`).
    pub zenoh: crate::zenoh_net::ZenohFlags,
    /// Interval of the loop-latency log, if any.
    pub hlog_interval: Option<Duration>,
    /// Record every message received and sent.
    pub record: bool,
    /// Delay, jitter and loss on purpose (`--impair`; none by default).
    pub impair: etcosim_core::impair::Impairment,
    /// Restart count.
    pub incarnation: u32,
    /// The launcher's pid.
    pub parent_pid: Option<u32>,
    /// Offset of the plant's grid on the fleet's shared grid, in ticks (`None`: its own grid).
    pub grid_phase: Option<f64>,
}

impl ProcessConfig {
    /// Whether this process rehearses the event path on quiet ticks:
    /// `--rehearse` resolved ([`LoopFlags::rehearses`]), in realtime, not
    /// over Zenoh (a rehearsal would be network traffic) and not under
    /// `--impair` (rehearsals pass by the impairment, so they would teach
    /// the predictive wait the wrong arrival times).
    pub fn rehearses(&self) -> bool {
        self.rehearse
            && self.mode == Mode::Realtime
            && self.transport != TransportKind::Zenoh
            && !self.impair.is_active()
    }
}

/// A bad argument, naming it.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The scenario is wrong.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Another argument is wrong.
    #[error("{0}")]
    Argument(String),
}

impl ProcessArgs {
    /// Validates the arguments.
    pub fn into_config(self) -> Result<ProcessConfig, ConfigError> {
        let run_id = RunId::new(&self.run_id).map_err(|e| ConfigError::Argument(format!("--run-id: {e}")))?;
        let flags = self.flags;
        let mut scenario = Scenario::load(&self.scenario)?;
        self.overrides.apply(&mut scenario)?;
        if let Some(f) = flags.realtime_factor {
            scenario.set_realtime_factor(f)?;
        }
        scenario.validate()?;
        let impair = flags.impairment(&scenario, flags.mode).map_err(ConfigError::Argument)?;
        flags.zenoh.check(flags.transport).map_err(ConfigError::Argument)?;
        let wall_rate_hz = scenario.timing.wall_rate_hz();
        let pin = flags.effective_pin_at(wall_rate_hz);
        if let (Some(plan), Ok(allowed)) = (&pin, rt::current_affinity()) {
            plan.check_available(&allowed).map_err(ConfigError::Argument)?;
        }
        let out_dir = self.out.unwrap_or_else(|| PathBuf::from("runs").join(run_id.as_str()));
        let rehearse = flags.rehearses(&scenario);
        Ok(ProcessConfig {
            run_id,
            scenario,
            mode: flags.mode,
            out_dir,
            pin,
            rt_priority: flags.rt_priority,
            wait: flags.wait_at(wall_rate_hz),
            idle_poll: flags.idle_poll,
            keep_warm: flags.keep_warm,
            rehearse,
            transport: flags.transport,
            connect_timeout: Duration::from_secs_f64(flags.connect_timeout.0),
            zenoh: flags.zenoh.clone(),
            hlog_interval: flags.hlog_interval.map(|s| Duration::from_secs_f64(s.0)),
            record: flags.record,
            impair,
            incarnation: self.incarnation,
            parent_pid: self.parent_pid,
            grid_phase: self.grid_phase.filter(|f| (0.0..1.0).contains(f)),
        })
    }
}

/// Where each process is pinned.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PinPlan {
    /// The same CPU set (or "same") for all three.
    All(PinSpec),
    /// One CPU set per process; processes not named stay unpinned.
    PerRole(Vec<(Role, PinSpec)>),
}

impl PinPlan {
    /// Parses `--pin`: `same`, `0`, `0,1`, `0-1`, or `plant=0,detector=1,controller=1`.
    pub fn parse(value: &str) -> Result<Self, String> {
        if !value.contains('=') {
            return PinSpec::parse(value).map(PinPlan::All).map_err(|e| e.to_string());
        }
        let mut per = Vec::new();
        for item in value.split(',') {
            let (role, cpus) = item.split_once('=').ok_or_else(|| {
                format!("invalid --pin value {value:?}: {item:?} is not role=CPU (e.g. plant=0,detector=1,controller=1)")
            })?;
            let role = Role::parse(role.trim()).ok_or_else(|| {
                format!(
                    "invalid --pin value {value:?}: unknown process {role:?} (plant, detector or controller)"
                )
            })?;
            if per.iter().any(|(r, _)| *r == role) {
                return Err(format!("invalid --pin value {value:?}: {} is pinned twice", role.name()));
            }
            per.push((role, PinSpec::parse(cpus).map_err(|e| e.to_string())?));
        }
        Ok(PinPlan::PerRole(per))
    }

    /// The placement of `--wait predictive`: the plant on the first CPU of
    /// `allowed`, the detector and controller on the second; `None` with fewer than two.
    pub fn split(allowed: &[usize]) -> Option<PinPlan> {
        let (&a, &b) = (allowed.first()?, allowed.get(1)?);
        Some(PinPlan::PerRole(vec![
            (Role::Plant, PinSpec::Cpus(vec![a])),
            (Role::Detector, PinSpec::Cpus(vec![b])),
            (Role::Controller, PinSpec::Cpus(vec![b])),
        ]))
    }

    /// Checks that every CPU named exists in `allowed` (the affinity the
    /// processes inherit): a CPU the machine lacks is bad input, not a warning.
    pub fn check_available(&self, allowed: &[usize]) -> Result<(), String> {
        let specs: Vec<&PinSpec> = match self {
            PinPlan::All(s) => vec![s],
            PinPlan::PerRole(v) => v.iter().map(|(_, s)| s).collect(),
        };
        for spec in specs {
            spec.resolve(allowed).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    /// The CPU set for `role`, if it is pinned.
    pub fn for_role(&self, role: Role) -> Option<&PinSpec> {
        match self {
            PinPlan::All(s) => Some(s),
            PinPlan::PerRole(v) => v.iter().find(|(r, _)| *r == role).map(|(_, s)| s),
        }
    }
}

impl std::str::FromStr for PinPlan {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s)
    }
}

/// The `--pin` text that parses back to the plan: `same`, `0,1`, or
/// `plant=0,detector=1-2` (a process's CPUs as a range, as `--pin` takes them).
impl fmt::Display for PinPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let per = match self {
            PinPlan::All(spec) => return write!(f, "{spec}"),
            PinPlan::PerRole(per) => per,
        };
        for (i, (role, spec)) in per.iter().enumerate() {
            let sep = if i == 0 { "" } else { "," };
            write!(f, "{sep}{}=", role.name())?;
            match spec {
                PinSpec::Same => f.write_str("same")?,
                // One process's set parses from one item: a CPU or a range.
                PinSpec::Cpus(cpus) => match (cpus.first(), cpus.last()) {
                    (Some(a), Some(b)) if a != b => write!(f, "{a}-{b}")?,
                    (Some(a), _) => write!(f, "{a}")?,
                    (None, _) => {}
                },
            }
        }
        Ok(())
    }
}

/// The processes of the loop, in loop order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The master clock.
    Plant,
    /// The triggering rule.
    Detector,
    /// The control law.
    Controller,
}

impl Role {
    /// All three.
    pub const ALL: [Role; 3] = [Role::Plant, Role::Detector, Role::Controller];

    /// `plant`, `detector`, `controller`.
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Detector => "detector",
            Role::Controller => "controller",
        }
    }

    /// From its name.
    pub fn parse(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == s)
    }

    /// Offset of this role's SCHED_FIFO priority above the base: rising along the
    /// chain makes each notify an immediate hand-off (see iceoryx2-notes.md).
    pub fn priority_offset(self) -> i32 {
        match self {
            Role::Plant => 0,
            Role::Detector => 1,
            Role::Controller => 2,
        }
    }
}

/// Logging through `tracing` to stderr, quiet by default: `RUST_LOG=info`
/// (or `debug`, or `etcosim=info,…`) for more. Only the first call counts.
/// Zenoh's own crates log errors only by default: they warn at every
/// reconnect attempt while a peer is not up yet, which is how a run starts
/// (a peer that never answers is reported by etcosim itself, naming it).
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,zenoh=error"));
    // No colour codes in the <role>.log files the launcher points stderr at.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .try_init();
}

/// The idle-poll request of a process started with `--idle-poll`.
static IDLE_POLL: std::sync::OnceLock<rt::PollIdle> = std::sync::OnceLock::new();

/// Prepares the process: logging, shutdown handlers, dying with the launcher,
/// timer slack, pinning, SCHED_FIFO, locked memory and idle polling as asked. Returns the
/// warnings for what could not be done (the process goes on without it).
pub fn prepare(config: &ProcessConfig, role: Role) -> Vec<String> {
    init_tracing();
    etcosim_ipc::init_logging();
    let mut warnings = Vec::new();
    if let Err(e) = etcosim_ipc::shutdown::install_shutdown_handlers() {
        warnings.push(format!("shutdown handlers: {e}"));
    }
    if config.parent_pid.is_some()
        && let Err(e) = etcosim_ipc::shutdown::die_with_parent(config.parent_pid)
    {
        warnings.push(format!("dying with the launcher: {e}"));
        if matches!(e, etcosim_ipc::shutdown::ShutdownError::ParentGone { .. }) {
            etcosim_ipc::shutdown::request_shutdown();
        }
    }
    if let Err(e) = rt::set_timer_slack_ns(1) {
        warnings.push(format!("timer slack: {e}"));
    }
    if let Some(pin) = config.pin.as_ref().and_then(|p| p.for_role(role)) {
        let allowed = rt::current_affinity().unwrap_or_default();
        match pin
            .resolve(&allowed)
            .map_err(|e| e.to_string())
            .and_then(|cpus| rt::pin_current_thread(&cpus).map(|_| cpus).map_err(|e| e.to_string()))
        {
            Ok(_) => {}
            Err(e) => warnings.push(format!("--pin: {e}; running unpinned")),
        }
    }
    // A process started by the launcher gets `auto` resolved already (the
    // launcher probed once for all three); one started by hand resolves it
    // here, and says in one line when it falls back.
    let auto_rt = (config.mode == Mode::Realtime && config.transport != TransportKind::Zenoh)
        || config.rt_priority != RtPriority::Auto;
    if let Some(base) = config.rt_priority.wanted().filter(|_| auto_rt) {
        // Predictive polls yield between checks, which under SCHED_FIFO
        // reaches only threads of the same priority: a poller above its
        // core's neighbour would hold that core for its whole window.
        let offset = if config.wait.predictive_window_ns().is_some() { 0 } else { role.priority_offset() };
        let prio = base + offset;
        match rt::set_fifo_priority(prio) {
            Ok(()) => {
                if let Err(e) = rt::lock_memory() {
                    warnings.push(format!("mlockall: {e}; memory may be paged"));
                }
            }
            Err(e) => warnings.push(format!(
                "--rt-priority {}: SCHED_FIFO {prio}: {e}; running with SCHED_OTHER",
                config.rt_priority
            )),
        }
    }
    let auto_idle = config.mode == Mode::Realtime || config.idle_poll != Toggle::Auto;
    if config.idle_poll.wanted() && auto_idle {
        match rt::PollIdle::hold() {
            // Held until the process exits; the kernel drops the request then.
            Ok(held) => drop(IDLE_POLL.set(held)),
            Err(e) => {
                warnings.push(format!("--idle-poll={}: {e}; idle CPUs halt as usual", config.idle_poll))
            }
        }
    }
    for w in &warnings {
        tracing::warn!(role = role.name(), "{w}");
        eprintln!("warning: {}: {w}", role.name());
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pin_plans_parse() {
        assert_eq!(PinPlan::parse("same").unwrap(), PinPlan::All(PinSpec::Same));
        // The predictive placement: plant alone, detector and controller together.
        assert_eq!(PinPlan::split(&[2, 5, 7]).unwrap().to_string(), "plant=2,detector=5,controller=5");
        assert_eq!(PinPlan::split(&[0]), None);
        assert!(PinPlan::parse("same").unwrap().check_available(&[0, 1]).is_ok());
        let err = PinPlan::parse("plant=0,detector=7").unwrap().check_available(&[0, 1]).unwrap_err();
        assert!(err.contains("--pin value") && err.contains("CPU 7") && err.contains("[0, 1]"), "{err}");
        assert_eq!(PinPlan::parse("0,1").unwrap(), PinPlan::All(PinSpec::Cpus(vec![0, 1])));
        let p = PinPlan::parse("plant=0,detector=1,controller=1").unwrap();
        assert_eq!(p.for_role(Role::Plant), Some(&PinSpec::Cpus(vec![0])));
        assert_eq!(p.for_role(Role::Controller), Some(&PinSpec::Cpus(vec![1])));
        let p = PinPlan::parse("detector=0-1").unwrap();
        assert_eq!(p.for_role(Role::Plant), None);
        for text in ["same", "0,1", "0-3", "plant=0,detector=1,controller=1", "detector=0-1,plant=same"] {
            let plan = PinPlan::parse(text).unwrap();
            assert_eq!(PinPlan::parse(&plan.to_string()), Ok(plan), "{text}");
        }
        assert_eq!(PinPlan::parse("controller=2-3,plant=0").unwrap().to_string(), "controller=2-3,plant=0");
        assert_eq!(PinPlan::parse("0-2,5").unwrap().to_string(), "0,1,2,5");
        for bad in ["plant=0,plant=1", "pump=0", "plant", "plant=x", "banana"] {
            let e = PinPlan::parse(bad).unwrap_err();
            assert!(e.contains("--pin"), "{bad}: {e}");
        }
    }
}
