//! Part 2, `loop`: the real plant → detector → controller → plant loop.
//!
//! - **iceoryx2** and **Unix sockets**: the three processes exactly as
//!   `etcosim run` starts them ([`etcosim_launch::run::launch`]; this binary
//!   answers the launcher's `__role` re-execution), with `--transport
//!   iceoryx2|uds`;
//! - **crossbeam**: the same three process libraries
//!   (`etcosim_launch::role::run_role_with`) as three threads over one
//!   [`LocalTransport`], in a child process of their own
//!   (`bench __crossbeam-loop`), so their CPU time and memory are theirs
//!   alone. Threads are pinned and prioritised exactly as the processes
//!   are (`etcosim_runtime::config::prepare`).
//!
//! Rules: **every tick** — Example 1 with a periodic rule whose period is
//! half a tick, so every state sample triggers an event, an update and a
//! control message (the worst case); **paper** — the built-in
//! `example1-static` (the paper's Section 3 rule, an event every ~250 ms:
//! the typical case, whose few events find the detector's and
//! controller's paths cold).
//!
//! Per run: loop latency (state published → update received at the
//! plant), the three hop latencies, timer lateness (actual minus scheduled
//! wake-up of the plant's absolute-deadline sleep, like cyclictest),
//! overruns, CPU time per process (% of one core over the run's wall time)
//! and peak resident memory. The headline configuration is all three
//! pinned to one core (`--pin same`) with blocking waits under
//! SCHED_OTHER; variants add SCHED_FIFO (`--rt-priority`, rising along the
//! chain) and unpinned runs. A bare timer loop (no IPC at all) at each
//! rate gives the floor that overruns and lateness should be read against:
//! on this VM the host stalls the guest for milliseconds now and then.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use etcosim_core::report::{LatencySummary, Processes, Setup};
use etcosim_core::wire::StateSample;
use etcosim_ipc::clock::{now_ns, sleep_until_ns};
use etcosim_ipc::rt::PinSpec;
use etcosim_ipc::rt::{AwakeSpinner, thread_cpu_ns};
use etcosim_ipc::wait::DEFAULT_PREDICTIVE_WINDOW_NS;
use etcosim_ipc::{LocalTransport, RunId, TransportKind, WaitStrategy};
use etcosim_launch::role::run_role_with;
use etcosim_launch::run::{RunArgs, launch};
use etcosim_runtime::config::{PinPlan, Role, prepare};
use etcosim_runtime::flags::{LoopFlags, RtPriority};
use etcosim_runtime::latency::LatencyHistogram;
use etcosim_runtime::part::{Histogram, ProcessPart, read_parts};
use serde::Serialize;
use serde_json::{Map, Value, json};

use crate::cli::{CrossbeamLoopArgs, Plan};
use crate::machine::Machine;
use crate::output::{OutputDir, progress};
use crate::results::{BenchTransport, Part, Placement, Row};
use crate::tables::{self, us};

/// The metrics of a loop run, in table order (each named by [`Histogram::name`]).
pub const METRICS: [Histogram; 5] = [
    Histogram::Loop,
    Histogram::PlantToDetector,
    Histogram::DetectorToController,
    Histogram::ControllerToPlant,
    Histogram::TimerLateness,
];

/// Which triggering rule the loop runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Rule {
    /// An event on every tick (periodic rule, period half a tick): the worst case.
    EveryTick,
    /// The paper's Section 3 rule (`example1-static`): the typical case.
    Paper,
}

impl Rule {
    /// `"every-tick"` or `"paper"`.
    pub fn name(self) -> &'static str {
        match self {
            Rule::EveryTick => "every-tick",
            Rule::Paper => "paper",
        }
    }

    /// For table headers.
    pub fn describe(self) -> &'static str {
        match self {
            Rule::EveryTick => {
                "every tick (Example 1, periodic rule with period h/2: an event per state sample)"
            }
            Rule::Paper => {
                "the paper's (example1-static, Section 3 rule |e| ≥ |x|/3: an event every ~250 ms)"
            }
        }
    }
}

/// One loop run to measure.
#[derive(Clone, Debug)]
pub struct LoopSpec {
    /// Transport.
    pub transport: BenchTransport,
    /// Rule.
    pub rule: Rule,
    /// Tick rate, Hz.
    pub rate_hz: u32,
    /// Run length, s.
    pub duration_s: f64,
    /// Same core (`--pin same`) or unpinned.
    pub placement: Placement,
    /// SCHED_FIFO base priority, or SCHED_OTHER.
    pub rt_priority: Option<i32>,
    /// Keep this CPU from idling during the run with a SCHED_IDLE spinner
    /// (it yields at once to any other task): shows what the vCPU's
    /// wake-from-idle costs the loop.
    pub awake_cpu: Option<usize>,
    /// Hold a 0 µs PM QoS CPU-latency request during the run (what
    /// `etcosim run --idle-poll` does): idle CPUs poll instead of halting.
    pub idle_poll: bool,
    /// How the processes wait (`--wait`).
    pub wait: WaitStrategy,
    /// Launched with no loop flags at all, as `etcosim run` is by a new
    /// user: the other fields say what the defaults resolve to on this
    /// machine ([`defaults_spec`]), and the run's report confirms it.
    pub defaults: bool,
    /// `--rehearse off`: the predictive wait without its rehearsals of
    /// quiet ticks (a reference row: the default rehearses).
    pub rehearse_off: bool,
}

impl LoopSpec {
    /// `SCHED_OTHER` or `SCHED_FIFO 50/51/52` (`50/50/50` under the
    /// predictive wait, which gives all three one priority), plus `, core
    /// kept awake` with the spinner and `, not rehearsed` under `--rehearse off`.
    pub fn sched(&self) -> String {
        let step = if self.wait.predictive_window_ns().is_some() { 0 } else { 1 };
        let mut base = match self.rt_priority {
            None => "SCHED_OTHER".to_string(),
            Some(p) => format!("SCHED_FIFO {}/{}/{}", p, p + step, p + 2 * step),
        };
        if self.defaults {
            base = format!("defaults: {base}");
        }
        let base = if self.awake_cpu.is_some() {
            format!("{base}, core kept awake")
        } else if self.idle_poll {
            format!("{base}, idle poll")
        } else {
            base
        };
        if self.rehearse_off { format!("{base}, not rehearsed") } else { base }
    }

    /// Short form for ids: `other`, `fifo`, `fifo-awake`, `other-poll`,
    /// `fifo-poll` (each with `-unrehearsed` under `--rehearse off`), or
    /// `defaults` for a run with no loop flags.
    pub fn sched_slug(&self) -> String {
        if self.defaults {
            return "defaults".to_string();
        }
        let base = if self.rt_priority.is_some() { "fifo" } else { "other" };
        let slug = if self.awake_cpu.is_some() {
            format!("{base}-awake")
        } else if self.idle_poll {
            format!("{base}-poll")
        } else {
            base.to_string()
        };
        if self.rehearse_off { format!("{slug}-unrehearsed") } else { slug }
    }
}

/// The bare-timer baseline at one rate: an absolute-deadline
/// `clock_nanosleep` loop with no IPC, pinned to the first CPU.
#[derive(Clone, Debug, Serialize)]
pub struct TimerBaseline {
    /// Rate, Hz.
    pub rate_hz: u32,
    /// Scheduler policy.
    pub sched: String,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that woke after the next deadline.
    pub overruns: u64,
    /// Lateness percentiles, ns.
    pub lateness_ns: LatencySummary,
    /// CPU time of the timer thread / wall time of its loop (100 = one core): what
    /// waking at this rate costs on this machine before any work is done.
    pub cpu_percent: f64,
    /// The `.hgrm` file.
    pub hgrm: String,
}

/// How long a row runs: `otherwise`, except for the predictive wait under
/// the paper's rule at 1 kHz, whose p99 has a target and needs events for it.
fn paper_predictive_duration(
    plan: &Plan,
    rule: Rule,
    rate_hz: u32,
    wait: WaitStrategy,
    otherwise: f64,
) -> f64 {
    let predictive = wait.predictive_window_ns().is_some();
    if rule == Rule::Paper && rate_hz == 1000 && predictive { plan.paper_duration_s } else { otherwise }
}

/// The loop runs the plan asks for: headline first, then variants.
pub fn specs(plan: &Plan) -> Vec<LoopSpec> {
    let mut v = Vec::new();
    for rule in [Rule::EveryTick, Rule::Paper] {
        for &rate_hz in &plan.rates {
            for transport in plan.transports.iter().copied() {
                v.push(LoopSpec {
                    transport,
                    rule,
                    rate_hz,
                    duration_s: plan.loop_duration_s,
                    placement: Placement::SameCore,
                    rt_priority: None,
                    awake_cpu: None,
                    idle_poll: false,
                    wait: WaitStrategy::Block,
                    defaults: false,
                    rehearse_off: false,
                });
            }
        }
    }
    // The blocking headline row of the paper's rule over iceoryx2 at 1 kHz
    // once more without its rehearsals (on by default at up to 5 kHz).
    if let Some(paper) = v
        .iter()
        .find(|x| x.rule == Rule::Paper && x.rate_hz == 1000 && x.transport == BenchTransport::Iceoryx2)
    {
        v.push(LoopSpec { rehearse_off: true, ..paper.clone() });
    }
    // Each wait strategy on both rules, over iceoryx2 at the first rate:
    // blocking and predictive on split cores (plant alone on one, detector
    // and controller on the other: the placement `--wait predictive` is
    // built for), spin-then-block on one core, busy-poll on split cores.
    if let Some(&rate_hz) = plan.rates.first() {
        let waits = [
            (WaitStrategy::Block, Placement::SplitCores),
            (WaitStrategy::SpinThenBlock { spin_ns: plan.spin_ns }, Placement::SameCore),
            (WaitStrategy::BusyPoll, Placement::SplitCores),
            (WaitStrategy::Predictive { window_ns: DEFAULT_PREDICTIVE_WINDOW_NS }, Placement::SplitCores),
        ];
        for rule in [Rule::EveryTick, Rule::Paper] {
            for (wait, placement) in waits {
                v.push(LoopSpec {
                    transport: BenchTransport::Iceoryx2,
                    rule,
                    rate_hz,
                    duration_s: paper_predictive_duration(plan, rule, rate_hz, wait, plan.loop_duration_s),
                    placement,
                    rt_priority: None,
                    awake_cpu: None,
                    idle_poll: false,
                    wait,
                    defaults: false,
                    rehearse_off: false,
                });
            }
        }
        // The predictive wait under the paper's rule without its rehearsals:
        // what they gain (an event every tick has no quiet tick to rehearse).
        if let Some(predictive) = v.last().cloned() {
            v.push(LoopSpec { rehearse_off: true, ..predictive });
        }
    }
    if plan.variants {
        // The predictive wait with the privileged settings, at every variant
        // rate and at 20 kHz.
        let best_rates: Vec<u32> =
            plan.rates.iter().copied().filter(|r| plan.variant_rates().contains(r) || *r == 20_000).collect();
        for rate_hz in best_rates {
            for rule in [Rule::EveryTick, Rule::Paper] {
                let wait = WaitStrategy::Predictive { window_ns: DEFAULT_PREDICTIVE_WINDOW_NS };
                v.push(LoopSpec {
                    transport: BenchTransport::Iceoryx2,
                    rule,
                    rate_hz,
                    duration_s: paper_predictive_duration(plan, rule, rate_hz, wait, plan.variant_duration_s),
                    placement: Placement::SplitCores,
                    rt_priority: Some(plan.rt_priority),
                    awake_cpu: None,
                    idle_poll: true,
                    wait: WaitStrategy::Predictive { window_ns: DEFAULT_PREDICTIVE_WINDOW_NS },
                    defaults: false,
                    rehearse_off: false,
                });
            }
            if rate_hz == 1000
                && let Some(paper) = v.last().cloned()
            {
                v.push(LoopSpec { rehearse_off: true, ..paper });
            }
        }
        // `etcosim run` with no flags, at the same rates: what a new user gets.
        for rate_hz in plan.rates.iter().copied().filter(|r| plan.variant_rates().contains(r) || *r == 20_000)
        {
            // The paper's rule as long as the headline rows: 40 events, not 20.
            v.push(defaults_spec(Rule::EveryTick, rate_hz, plan.variant_duration_s));
            let mut paper = defaults_spec(Rule::Paper, rate_hz, plan.loop_duration_s);
            paper.duration_s =
                paper_predictive_duration(plan, paper.rule, rate_hz, paper.wait, paper.duration_s);
            v.push(paper);
        }
        for (placement, rt) in [(Placement::SameCore, Some(plan.rt_priority)), (Placement::Unpinned, None)] {
            for rate_hz in plan.variant_rates() {
                for transport in plan.transports.iter().copied() {
                    v.push(LoopSpec {
                        transport,
                        rule: Rule::EveryTick,
                        rate_hz,
                        duration_s: plan.variant_duration_s,
                        placement,
                        rt_priority: rt,
                        awake_cpu: None,
                        idle_poll: false,
                        wait: WaitStrategy::Block,
                        defaults: false,
                        rehearse_off: false,
                    });
                }
            }
        }
        // The best case: SCHED_FIFO with the core kept from idling, at the first variant rate.
        for rate_hz in plan.variant_rates().into_iter().take(1) {
            for transport in plan.transports.iter().copied() {
                v.push(LoopSpec {
                    transport,
                    rule: Rule::EveryTick,
                    rate_hz,
                    duration_s: plan.variant_duration_s,
                    placement: Placement::SameCore,
                    rt_priority: Some(plan.rt_priority),
                    awake_cpu: Some(plan.first_cpu),
                    idle_poll: false,
                    wait: WaitStrategy::Block,
                    defaults: false,
                    rehearse_off: false,
                });
            }
        }
        // Idle CPUs polling instead of halting (`etcosim run --idle-poll`), at
        // 1 and 10 kHz: a halted vCPU's wake-up is much of a tick at 10 kHz.
        for rate_hz in plan.variant_rates() {
            for (rule, rt_priority, duration_s) in [
                (Rule::EveryTick, None, plan.variant_duration_s),
                (Rule::EveryTick, Some(plan.rt_priority), plan.variant_duration_s),
                (Rule::Paper, None, plan.loop_duration_s),
            ] {
                for transport in plan.transports.iter().copied() {
                    v.push(LoopSpec {
                        transport,
                        rule,
                        rate_hz,
                        duration_s,
                        placement: Placement::SameCore,
                        rt_priority,
                        awake_cpu: None,
                        idle_poll: true,
                        wait: WaitStrategy::Block,
                        defaults: false,
                        rehearse_off: false,
                    });
                }
            }
        }
    }
    // `--transport` leaves out the rows of the transports not asked for.
    v.retain(|s| plan.transports.contains(&s.transport));
    v
}

/// The loop `etcosim run` starts with no loop flags over iceoryx2 at
/// `rate_hz`: the wait and placement of [`LoopFlags::wait_at`] and
/// [`LoopFlags::effective_pin_at`], SCHED_FIFO at the `auto` base and idle
/// polling where this process may take them (what the launcher's `auto`
/// probes). The run itself gets none of these as flags.
pub fn defaults_spec(rule: Rule, rate_hz: u32, duration_s: f64) -> LoopSpec {
    let flags = RunArgs::from_args(["example1-static"]).map(|a| a.flags).ok();
    let rate = rate_hz as f64;
    let wait = flags.as_ref().map_or(LoopFlags::DEFAULT_WAIT, |f| f.wait_at(rate));
    let pin = flags.as_ref().and_then(|f| f.effective_pin_at(rate));
    let placement = match pin {
        Some(PinPlan::All(PinSpec::Same)) => Placement::SameCore,
        Some(_) => Placement::SplitCores,
        None => Placement::Unpinned,
    };
    let fifo = etcosim_ipc::rt::fifo_permitted(RtPriority::AUTO_BASE).is_ok();
    let idle_poll = std::fs::OpenOptions::new().write(true).open(etcosim_ipc::rt::CPU_LATENCY_QOS).is_ok();
    LoopSpec {
        transport: BenchTransport::Iceoryx2,
        rule,
        rate_hz,
        duration_s,
        placement,
        rt_priority: fifo.then_some(RtPriority::AUTO_BASE),
        awake_cpu: None,
        idle_poll,
        wait,
        defaults: true,
        rehearse_off: false,
    }
}

/// Where a run with the defaults did not do what its row names (`None`: it did).
fn defaults_mismatch(spec: &LoopSpec, setup: Option<&Setup>) -> Option<String> {
    let Some(Setup::Launcher(s)) = setup else {
        return Some("the run reported no launcher setup".into());
    };
    let pin = match spec.placement {
        Placement::SameCore => Some("same".to_string()),
        Placement::SplitCores => {
            etcosim_ipc::rt::current_affinity().ok().and_then(|a| PinPlan::split(&a)).map(|p| p.to_string())
        }
        Placement::Unpinned => None,
    };
    let named = (spec.wait.to_string(), pin, spec.rt_priority, spec.idle_poll);
    let did = (s.wait.clone(), s.pin.clone(), s.rt_priority, s.idle_poll);
    (named != did).then(|| format!("the defaults ran as {did:?}, not as the row names them ({named:?})"))
}

/// Runs every loop row and the bare-timer baselines.
pub fn run(plan: &Plan, machine: &Machine, out: &OutputDir) -> Result<(Vec<Row>, Vec<TimerBaseline>)> {
    let specs = specs(plan);
    let tmp;
    let scratch: PathBuf = if plan.keep_runs {
        out.root().join("runs")
    } else {
        tmp = tempfile::Builder::new()
            .prefix("etcosim-bench-loop-")
            .tempdir()
            .context("creating a scratch folder")?;
        tmp.path().to_path_buf()
    };
    std::fs::create_dir_all(&scratch).with_context(|| format!("creating {}", scratch.display()))?;
    let bar = progress(specs.len() as u64 + plan.rates.len() as u64, "loop");
    let mut rows = Vec::new();
    for spec in &specs {
        if etcosim_ipc::shutdown::shutdown_requested() {
            break;
        }
        bar.set_message(format!(
            "{} {} {} Hz {} {}",
            spec.transport.name(),
            spec.rule.name(),
            spec.rate_hz,
            spec.placement.name(),
            spec.sched()
        ));
        rows.extend(measure(spec, &scratch));
        bar.inc(1);
    }
    let mut timers = Vec::new();
    let (cpu, _) = machine.cpu_pair();
    for &rate in &plan.rates {
        if etcosim_ipc::shutdown::shutdown_requested() {
            break;
        }
        bar.set_message(format!("bare timer {rate} Hz"));
        // (SCHED_FIFO priority, idle CPUs polling)
        let mut polices = vec![(None, false)];
        if plan.variants && plan.variant_rates().contains(&rate) {
            polices.push((Some(plan.rt_priority), false));
        }
        if plan.variants && plan.variant_rates().contains(&rate) {
            polices.push((None, true));
        }
        // The best setting's floor where its overruns have a target.
        if plan.variants && rate >= 10_000 {
            polices.push((Some(plan.rt_priority), true));
        }
        for (fifo, idle_poll) in polices {
            let held = idle_poll.then(etcosim_ipc::rt::PollIdle::hold).transpose();
            let result = match held {
                Ok(_held) => bare_timer(rate, plan.timer_duration_s, fifo, cpu),
                Err(e) => Err(anyhow!("--idle-poll: {e}")),
            };
            match result {
                Ok(BareTimer { hist, ticks, overruns, cpu_percent }) => {
                    let mut sched = fifo.map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}"));
                    let mut slug = if fifo.is_some() { "fifo" } else { "other" }.to_string();
                    if idle_poll {
                        sched.push_str(", idle poll");
                        slug.push_str("-poll");
                    }
                    let hgrm = out.write_hgrm(&format!("timer-bare-{rate}hz-{slug}"), &hist)?;
                    timers.push(TimerBaseline {
                        rate_hz: rate,
                        sched,
                        ticks,
                        overruns,
                        lateness_ns: hist.summary(),
                        cpu_percent,
                        hgrm,
                    });
                }
                Err(e) => eprintln!("warning: bare timer at {rate} Hz: {e:#}"),
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((rows, timers))
}

/// The scenario file of the every-tick rule at `rate` (written into `dir`).
fn every_tick_scenario(dir: &Path, rate: u32, duration_s: f64) -> Result<PathBuf> {
    let path = dir.join(format!("every-tick-{rate}hz.toml"));
    let text = format!(
        "name = \"every-tick-{rate}hz\"\n\
         description = \"Example 1 with an event on every tick (periodic rule, period half a tick): the loop's worst case\"\n\
         [plant]\nmodel = \"example1\"\n\
         [rule]\nkind = \"periodic\"\nperiod_s = {period:e}\n\
         [timing]\nrate_hz = {rate}\nduration_s = {duration_s}\n",
        period = 0.5 / rate as f64
    );
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// What one loop run produced, whichever transport.
#[derive(Debug, Default)]
struct LoopOutcome {
    hists: BTreeMap<Histogram, LatencyHistogram>,
    hlog: Option<String>,
    ticks: u64,
    overruns: u64,
    events: u64,
    lost: u64,
    /// role → {cpu_percent, cpu_s, max_rss_kib}
    processes: Map<String, Value>,
    cpu_percent: f64,
    wall_s: f64,
    /// The run's own error, if it reported one.
    failed: Option<String>,
    warnings: Vec<String>,
}

/// The histograms of the parts in `dir`, each merged over its role's incarnations.
fn histograms(parts: &[ProcessPart]) -> BTreeMap<Histogram, LatencyHistogram> {
    let mut out = BTreeMap::new();
    for metric in METRICS {
        let mut h = LatencyHistogram::new();
        for x in parts.iter().filter_map(|p| p.histogram(metric)) {
            h.add(&x);
        }
        out.insert(metric, h);
    }
    out
}

/// Runs `spec` and returns its five rows (or five rows naming the failure).
pub fn measure(spec: &LoopSpec, scratch: &Path) -> Vec<Row> {
    let load = crate::machine::loadavg_1m();
    let run_id = RunId::unique(&format!("bench-loop-{}", spec.transport.short()))
        .unwrap_or_else(|_| RunId::new("bench-loop").expect("a valid literal run id"));
    let dir = scratch.join(format!(
        "{}-{}hz-{}-{}-{}-{}",
        spec.rule.name(),
        spec.rate_hz,
        spec.placement.slug(),
        spec.sched_slug(),
        spec.wait.name(),
        spec.transport.name()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let (before, procs, t0) = (crate::machine::CpuTimes::now(), crate::machine::processes(), now_ns());
    let spinner = spec
        .awake_cpu
        .map(|cpu| {
            AwakeSpinner::start(cpu, Duration::from_secs_f64(spec.duration_s + 60.0))
                .map_err(|e| anyhow!("keeping CPU {cpu} awake: {e}"))
        })
        .transpose();
    // Held by this process for the run, so it covers the crossbeam loop too.
    // A run with the defaults takes the request itself (its launcher's `auto`).
    let idle = (spec.idle_poll && !spec.defaults).then(etcosim_ipc::rt::PollIdle::hold).transpose();
    let refused = idle.as_ref().err().map(|e| format!("--idle-poll: {e}"));
    let (outcome, spinner_ns) = match spinner {
        _ if refused.is_some() => (Err(anyhow!("{}", refused.clone().unwrap_or_default())), 0),
        Ok(spinner) => {
            let outcome = match spec.transport {
                BenchTransport::Crossbeam => run_crossbeam(spec, &run_id, scratch, &dir),
                _ => run_processes(spec, &run_id, scratch, &dir),
            };
            (outcome, spinner.map_or(0, AwakeSpinner::stop))
        }
        Err(e) => (Err(e), 0),
    };
    drop(idle);
    let busy = crate::machine::CpuTimes::now().since(&before, crate::pingpong::cpus());
    let competition = crate::machine::competition(
        &procs,
        &crate::machine::processes(),
        now_ns().saturating_sub(t0) as f64 * 1e-9,
    );
    let _ = etcosim_ipc::cleanup::remove_run(&run_id);
    let leftovers = etcosim_ipc::cleanup::leftover_files(Some(&run_id)).len();
    let mut rows: Vec<Row> = METRICS
        .iter()
        .map(|metric| {
            let mut r = Row::new(
                Part::Loop,
                metric.name(),
                spec.transport,
                spec.wait.name(),
                spec.placement,
                &spec.sched(),
                "StateSample → EventSample → ControlUpdate",
                std::mem::size_of::<StateSample>() as u64,
            );
            r.rule = Some(spec.rule.name().into());
            r.rate_hz = Some(spec.rate_hz);
            r.extra.insert("run_id".into(), json!(run_id.as_str()));
            r.extra.insert("duration_s".into(), json!(spec.duration_s));
            r.extra.insert("loadavg_1m".into(), json!(load));
            r.extra.insert("leftover_files".into(), json!(leftovers));
            r.extra.insert("sched_slug".into(), json!(spec.sched_slug()));
            r
        })
        .collect();
    match outcome {
        Err(e) => {
            for r in &mut rows {
                r.error = Some(format!("{e:#}"));
                if refused.is_some() {
                    // Not permitted (not root): a variant this machine cannot run, not a failure.
                    r.extra.insert("skipped".into(), json!(true));
                }
            }
        }
        Ok(mut o) => {
            let overrun_pct = if o.ticks > 0 { 100.0 * o.overruns as f64 / o.ticks as f64 } else { 0.0 };
            for (r, metric) in rows.iter_mut().zip(METRICS) {
                r.hist = o.hists.remove(&metric).unwrap_or_default();
                r.cpu_percent = Some(o.cpu_percent);
                r.extra.insert("ticks".into(), json!(o.ticks));
                r.extra.insert("overruns".into(), json!(o.overruns));
                r.extra.insert("overrun_percent".into(), json!(crate::results::round3(overrun_pct)));
                r.extra.insert("events".into(), json!(o.events));
                r.extra.insert("messages_lost".into(), json!(o.lost));
                r.extra.insert("processes".into(), Value::Object(o.processes.clone()));
                r.extra.insert("wall_s".into(), json!(o.wall_s));
                if r.hist.is_empty() && r.error.is_none() {
                    r.error = Some(o.failed.clone().unwrap_or_else(|| "no samples".into()));
                }
            }
            let main = &mut rows[0];
            main.hlog = o.hlog.take();
            if let Some(e) = &o.failed {
                main.notes.push(format!("the run reported: {e}"));
            }
            if spec.rule == Rule::EveryTick && o.events < o.ticks {
                main.notes.push(format!("events on {} of {} ticks (expected every tick)", o.events, o.ticks));
            }
            if o.lost > 0 {
                main.notes.push(format!("{} messages lost", o.lost));
            }
            for w in &o.warnings {
                main.notes.push(w.clone());
            }
            if leftovers > 0 {
                main.notes.push(format!("{leftovers} iceoryx2 file(s) of the run were left behind"));
            }
        }
    }
    let elapsed_s = now_ns().saturating_sub(t0) as f64 * 1e-9;
    let spinner_percent = if elapsed_s > 0.0 { 100.0 * spinner_ns as f64 * 1e-9 / elapsed_s } else { 0.0 };
    if spec.awake_cpu.is_some() {
        rows[0]
            .extra
            .insert("awake_spinner_cpu_percent".into(), json!(crate::results::round3(spinner_percent)));
    }
    // The spinner is ours: what it burned is not "other" load.
    let busy = crate::machine::Busy { busy_percent: (busy.busy_percent - spinner_percent).max(0.0), ..busy };
    for r in rows.iter_mut().take(1) {
        r.record_machine_load(busy, &competition);
    }
    // The other metrics of the run get the numbers, not the notes again.
    let (first, rest) = rows.split_at_mut(1);
    for r in rest {
        for k in [
            "machine_busy_percent",
            "steal_percent",
            "other_busy_percent",
            "competitors",
            "foreign_realtime_tasks",
            "awake_spinner_cpu_percent",
        ] {
            if let Some(v) = first[0].extra.get(k) {
                r.extra.insert(k.into(), v.clone());
            }
        }
    }
    rows
}

/// Unwraps the launcher's failure into an error.
fn failure(f: etcosim_launch::Failure) -> anyhow::Error {
    match f {
        etcosim_launch::Failure::BadInput(e) => e.context("the launcher rejected the arguments"),
        etcosim_launch::Failure::RunFailed(e) => e,
    }
}

/// The scenario argument of `spec`.
fn scenario_arg(spec: &LoopSpec, scratch: &Path) -> Result<String> {
    Ok(match spec.rule {
        Rule::EveryTick => every_tick_scenario(scratch, spec.rate_hz, spec.duration_s)?.display().to_string(),
        Rule::Paper => "example1-static".to_string(),
    })
}

/// The arguments every loop run gets (scenario, duration, rate, wait, out, hlog, pinning, priority).
fn common_args(spec: &LoopSpec, scenario: String, dir: &Path) -> Vec<String> {
    let mut a = vec![
        scenario,
        "--duration".to_string(),
        format!("{}s", spec.duration_s),
        "--rate".into(),
        spec.rate_hz.to_string(),
        "--out".into(),
        dir.display().to_string(),
        "--hlog-interval".into(),
        "1s".into(),
    ];
    if spec.defaults {
        // No wait, pin, priority or idle-poll flag: what `auto` decides.
        return a;
    }
    a.extend(["--wait".into(), spec.wait.to_string()]);
    match spec.placement {
        Placement::SameCore => a.extend(["--pin".into(), "same".into()]),
        Placement::SplitCores => {
            // Plant on the first allowed CPU, detector and controller on the second.
            let allowed = etcosim_ipc::rt::current_affinity().unwrap_or_default();
            if let Some(plan) = etcosim_runtime::config::PinPlan::split(&allowed) {
                a.extend(["--pin".into(), plan.to_string()]);
            }
        }
        Placement::Unpinned => {}
    }
    // Every setting explicit: a row measures what it names, not `auto`'s
    // choice (the bench holds the idle-poll request itself, see `run_loop`).
    let rt = spec.rt_priority.map_or_else(|| "off".to_string(), |p| p.to_string());
    a.extend(["--rt-priority".into(), rt, "--idle-poll=off".into()]);
    if spec.rehearse_off {
        a.extend(["--rehearse".into(), "off".into()]);
    }
    a
}

/// iceoryx2 or Unix sockets: three processes through the CLI's launcher.
fn run_processes(spec: &LoopSpec, run_id: &RunId, scratch: &Path, dir: &Path) -> Result<LoopOutcome> {
    let mut args = common_args(spec, scenario_arg(spec, scratch)?, dir);
    args.extend([
        "--transport".into(),
        spec.transport.kind().name().into(),
        "--run-id".into(),
        run_id.as_str().into(),
        "--no-plots".into(),
    ]);
    let run_args = RunArgs::from_args(&args).map_err(|e| anyhow!("bad loop arguments {args:?}: {e}"))?;
    let outcome = launch(&run_args, &mut |_| {}).map_err(failure).context("launching the loop")?;
    let (parts, _) = read_parts(&outcome.dir);
    let r = &outcome.report;
    let mut o = LoopOutcome {
        hists: histograms(&parts),
        hlog: std::fs::read_to_string(outcome.dir.join("loop.hlog")).ok(),
        ticks: r.ticks,
        overruns: r.overruns,
        events: r.events.count as u64,
        lost: r.lost_total(),
        failed: r.error.clone(),
        wall_s: r.wall_s.unwrap_or(0.0),
        ..LoopOutcome::default()
    };
    if spec.defaults {
        // The row names what the defaults resolve to here; the run says what they did.
        if let Some(note) = defaults_mismatch(spec, r.setup.as_ref()) {
            o.warnings.push(note);
        }
    }
    for (role, p) in r.processes.iter().flat_map(Processes::iter) {
        o.cpu_percent += p.cpu_percent;
        // Peak of the sampled resident set: the report's max_rss_kib is
        // getrusage's ru_maxrss, which a child inherits from the process
        // that forked it (here this benchmark) until its exec.
        let sampled = p.rss_samples_kib.iter().map(|s| s.1).chain(p.rss_kib).max();
        o.processes.insert(
            role.to_string(),
            json!({
                "cpu_percent": crate::results::round3(p.cpu_percent),
                "cpu_s": p.cpu_s,
                "rss_kib": sampled,
                "ru_maxrss_kib": p.max_rss_kib,
                "poll_percent": p.poll.as_ref().map(|q| crate::results::round3(q.polled_percent)),
                "poll_hits": p.poll.as_ref().map(|q| q.hits),
                "poll_windows": p.poll.as_ref().map(|q| q.windows),
            }),
        );
        for w in &p.warnings {
            o.warnings.push(format!("{role}: {w}"));
        }
    }
    Ok(o)
}

/// What `__crossbeam-loop` writes next to the parts: `threads.json`.
const THREADS_FILE: &str = "threads.json";

/// Crossbeam: three threads in a `bench __crossbeam-loop` child process.
fn run_crossbeam(spec: &LoopSpec, run_id: &RunId, scratch: &Path, dir: &Path) -> Result<LoopOutcome> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let scenario = scenario_arg(spec, scratch)?;
    let mut args = vec!["__crossbeam-loop".to_string(), "--scenario".into()];
    let mut rest = common_args(spec, scenario, dir);
    args.push(rest.remove(0));
    args.extend(rest);
    args.extend([
        "--transport".into(),
        "in-process".into(),
        "--run-id".into(),
        run_id.as_str().into(),
        "--mode".into(),
        "realtime".into(),
        "--parent-pid".into(),
        std::process::id().to_string(),
    ]);
    let exe = std::env::current_exe().context("locating the bench executable")?;
    let log = std::fs::File::create(dir.join("crossbeam.log")).context("creating crossbeam.log")?;
    let mut child = Command::new(exe)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(log.try_clone()?))
        .stderr(Stdio::from(log))
        .spawn()
        .context("starting the crossbeam loop process")?;
    let limit = Instant::now() + Duration::from_secs_f64(spec.duration_s + 60.0);
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        if Instant::now() > limit {
            let _ = child.kill();
            let _ = child.wait();
            bail!("the crossbeam loop did not finish within {:.0} s", spec.duration_s + 60.0);
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let log_text = std::fs::read_to_string(dir.join("crossbeam.log")).unwrap_or_default();
    let threads: Value = std::fs::read_to_string(dir.join(THREADS_FILE))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| {
            anyhow!("the crossbeam loop ({status}) wrote no {THREADS_FILE}: {}", log_text.trim())
        })?;
    let (parts, _) = read_parts(dir);
    // One incarnation of each role (nothing restarts a thread).
    let plant = parts.iter().find_map(|p| p.figures.plant()).cloned().unwrap_or_default();
    let detector = parts.iter().find_map(|p| p.figures.detector()).cloned().unwrap_or_default();
    let controller = parts.iter().find_map(|p| p.figures.controller()).cloned().unwrap_or_default();
    let wall_s = threads["wall_s"].as_f64().unwrap_or(0.0);
    let mut o = LoopOutcome {
        hists: histograms(&parts),
        hlog: std::fs::read_to_string(dir.join("loop.hlog")).ok(),
        ticks: plant.ticks,
        overruns: plant.overruns,
        events: detector.event.sent,
        wall_s,
        ..LoopOutcome::default()
    };
    o.lost = plant.state.sent.saturating_sub(detector.state.received)
        + detector.event.sent.saturating_sub(controller.event.received)
        + controller.control.sent.saturating_sub(plant.control.received);
    for role in Role::ALL {
        let t = &threads["threads"][role.name()];
        let cpu_s = t["cpu_s"].as_f64().unwrap_or(0.0);
        let pct = if wall_s > 0.0 { 100.0 * cpu_s / wall_s } else { 0.0 };
        o.cpu_percent += pct;
        o.processes.insert(
            role.name().into(),
            json!({
                "cpu_percent": crate::results::round3(pct),
                "cpu_s": cpu_s,
                // One process holds all three threads: its peak RSS is shared.
                "rss_kib": threads["vm_hwm_kib"],
            }),
        );
        if let Some(e) = t["error"].as_str() {
            o.failed.get_or_insert_with(|| format!("{}: {e}", role.name()));
        }
        for w in t["warnings"].as_array().into_iter().flatten() {
            o.warnings.push(format!("{}: {}", role.name(), w.as_str().unwrap_or_default()));
        }
    }
    if !status.success() && o.failed.is_none() {
        o.failed = Some(format!("the crossbeam loop process ended with {status}: {}", log_text.trim()));
    }
    Ok(o)
}

/// What one thread of the crossbeam loop returns: role, part, result, CPU ns, set-up warnings.
type ThreadRun = (Role, ProcessPart, Result<(), String>, u64, Vec<String>);

/// The `bench __crossbeam-loop` child: the loop as three threads over
/// crossbeam channels; writes the parts and `threads.json` into `--out`.
/// Returns the process exit code.
pub fn crossbeam_child(args: CrossbeamLoopArgs) -> std::process::ExitCode {
    use std::process::ExitCode;
    let config = match args.process.into_config() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if config.transport != TransportKind::InProcess {
        eprintln!("error: --transport must be in-process, not {}", config.transport);
        return ExitCode::from(2);
    }
    let local = LocalTransport::new(&config.run_id);
    let t0 = now_ns();
    let results: Vec<ThreadRun> = std::thread::scope(|s| {
        let handles: Vec<_> = Role::ALL
            .into_iter()
            .map(|role| {
                let (config, local) = (&config, local.clone());
                s.spawn(move || {
                    let warnings = prepare(config, role);
                    let cpu0 = thread_cpu_ns();
                    let (part, result) = run_role_with(role, config, &local);
                    (role, part, result, thread_cpu_ns().saturating_sub(cpu0), warnings)
                })
            })
            .collect();
        handles
            .into_iter()
            .zip(Role::ALL)
            .map(|(h, role)| {
                h.join().unwrap_or_else(|_| {
                    (role, ProcessPart::new(role, 0), Err("the thread panicked".into()), 0, Vec::new())
                })
            })
            .collect()
    });
    let wall_s = now_ns().saturating_sub(t0) as f64 * 1e-9;
    let mut ok = true;
    let mut threads = Map::new();
    for (role, part, result, cpu_ns, warnings) in &results {
        if let Err(e) = part.write(&config.out_dir) {
            eprintln!("error: writing the {} part into {}: {e}", role.name(), config.out_dir.display());
            ok = false;
        }
        if let Err(e) = result {
            eprintln!("error: {}: {e}", role.name());
            ok = false;
        }
        threads.insert(
            role.name().into(),
            json!({
                "cpu_s": *cpu_ns as f64 * 1e-9,
                "error": result.as_ref().err(),
                "warnings": warnings,
            }),
        );
    }
    let summary =
        json!({ "wall_s": wall_s, "vm_hwm_kib": etcosim_runtime::usage::peak_rss_kib(), "threads": threads });
    if let Err(e) = std::fs::write(config.out_dir.join(THREADS_FILE), summary.to_string()) {
        eprintln!("error: writing {THREADS_FILE}: {e}");
        ok = false;
    }
    if ok { ExitCode::SUCCESS } else { ExitCode::from(1) }
}

/// What one bare-timer run measured.
pub struct BareTimer {
    /// Wake-up lateness (actual − scheduled), ns.
    pub hist: LatencyHistogram,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that woke after the next deadline.
    pub overruns: u64,
    /// CPU time of the timer thread / wall time of its loop, percent of one core.
    pub cpu_percent: f64,
}

/// A bare absolute-deadline timer loop at `rate` for `duration_s`, pinned to `cpu`,
/// SCHED_FIFO `fifo` if given.
pub fn bare_timer(rate: u32, duration_s: f64, fifo: Option<i32>, cpu: usize) -> Result<BareTimer> {
    std::thread::spawn(move || -> Result<BareTimer> {
        let _ = etcosim_ipc::rt::set_timer_slack_ns(1);
        etcosim_ipc::rt::pin_current_thread(&[cpu]).with_context(|| format!("pinning to CPU {cpu}"))?;
        if let Some(p) = fifo {
            etcosim_ipc::rt::set_fifo_priority(p)?;
        }
        let period = 1e9 / rate as f64;
        let ticks = ((duration_s * rate as f64).round() as u64).max(1);
        let start = now_ns() + 2_000_000;
        let deadline = |k: u64| start + (k as f64 * period).round() as u64;
        let mut hist = LatencyHistogram::new();
        let mut overruns = 0;
        sleep_until_ns(start)?;
        let (wall0, cpu0) = (now_ns(), thread_cpu_ns());
        for k in 1..=ticks {
            let dk = deadline(k);
            sleep_until_ns(dk)?;
            let woke = now_ns();
            hist.record(woke.saturating_sub(dk).max(1));
            if woke > deadline(k + 1) {
                overruns += 1;
            }
        }
        let (wall, cpu_ns) = (now_ns().saturating_sub(wall0), thread_cpu_ns().saturating_sub(cpu0));
        let cpu_percent = if wall > 0 { 100.0 * cpu_ns as f64 / wall as f64 } else { 0.0 };
        Ok(BareTimer { hist, ticks, overruns, cpu_percent })
    })
    .join()
    .map_err(|_| anyhow!("the timer thread panicked"))?
}

/// The row of the same configuration with another metric.
fn sibling<'a>(rows: &'a [Row], of: &Row, metric: &str) -> Option<&'a Row> {
    rows.iter().find(|r| {
        r.metric == metric
            && r.transport == of.transport
            && r.placement == of.placement
            && r.sched == of.sched
            && r.wait == of.wait
            && r.rule == of.rule
            && r.rate_hz == of.rate_hz
    })
}

/// The loop tables: per rule × placement × scheduler, loop latency, then the
/// per-hop, timer and resource details; then the bare-timer baseline.
pub fn print(out: &mut String, rows: &[Row], timers: &[TimerBaseline], machine: &Machine, plan: &Plan) {
    let (a, b) = machine.cpu_pair();
    tables::heading(
        out,
        "loop: plant → detector → controller → plant, three processes (crossbeam: three threads of one process)",
        &[
            machine.describe(),
            format!(
                "headline runs {:.0} s each{}; loop latency = state published → control update received at the plant; \
                 values in µs",
                plan.loop_duration_s,
                if plan.variants { format!(", variants {:.0} s", plan.variant_duration_s) } else { String::new() }
            ),
            "timer lateness = actual − scheduled wake-up of the plant's clock_nanosleep(TIMER_ABSTIME); overrun = a \
             tick whose work starts after the next deadline; cpu% = CPU time / wall time per process (100 = one core)"
                .into(),
            "ratios: iceoryx2 / baseline (below 1×: iceoryx2 faster); other%: CPU used by everything else \
             meanwhile; RSS: peak of each process's once-a-second samples (crossbeam: VmHWM of its one process)"
                .into(),
            "the launcher (this process, unpinned) polls its children every 10 ms".into(),
        ],
    );
    let mut groups: Vec<(Option<String>, Placement, String, String)> = Vec::new();
    for r in rows.iter().filter(|r| r.metric == "loop") {
        let key = (r.rule.clone(), r.placement, r.sched.clone(), r.wait.clone());
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    for (rule, placement, sched, wait) in groups {
        let mut group: Vec<&Row> = rows
            .iter()
            .filter(|r| {
                r.metric == "loop"
                    && r.rule == rule
                    && r.placement == placement
                    && r.sched == sched
                    && r.wait == wait
            })
            .collect();
        group.sort_by_key(|r| (r.rate_hz, r.transport));
        let rule_text = match rule.as_deref() {
            Some("paper") => Rule::Paper.describe(),
            _ => Rule::EveryTick.describe(),
        };
        let pin = match placement {
            Placement::SameCore => format!("all three pinned to CPU {a} (--pin same)"),
            Placement::SplitCores => match b {
                Some(b) => format!("plant on CPU {a}, detector and controller on CPU {b}"),
                None => "split (one CPU only: unpinned)".to_string(),
            },
            Placement::Unpinned => "unpinned".to_string(),
        };
        // `, not rehearsed` (`--rehearse off`) ends the scheduler text: it is said with the wait.
        let unrehearsed = sched.ends_with(", not rehearsed");
        let sched = sched.trim_end_matches(", not rehearsed");
        let rehearsed = match (unrehearsed, wait.as_str()) {
            (true, _) => "quiet ticks not rehearsed, --rehearse off",
            (false, "predictive") => "quiet ticks rehearsed down the loop, --rehearse auto",
            (false, _) => "quiet ticks rehearsed down the loop at up to 5 kHz, --rehearse auto",
        };
        let wait_text = match wait.as_str() {
            "block" => format!("block (ppoll until data; {rehearsed})"),
            "spin-then-block" => {
                format!("spin-then-block ({} µs spin, then ppoll; {rehearsed})", plan.spin_ns / 1000)
            }
            "busy-poll" => {
                format!("busy-poll (spin until data or the deadline; 100 ms cap without one; {rehearsed})")
            }
            "predictive" => format!(
                "predictive (ppoll until just before the message is due on the plant's grid, then poll \
                 with sched_yield for up to {} µs after it; the plant polls up to {} µs after each \
                 publish; shorter windows learnt from recent arrivals where most pass empty; {})",
                DEFAULT_PREDICTIVE_WINDOW_NS / 1000,
                DEFAULT_PREDICTIVE_WINDOW_NS / 1000,
                rehearsed
            ),
            other => other.to_string(),
        };
        let awake = if sched.ends_with("core kept awake") {
            format!(
                "; CPU {a} kept from idling by a SCHED_IDLE spinner (its CPU time is in neither cpu% nor other%)"
            )
        } else if sched.ends_with("idle poll") {
            "; idle CPUs poll instead of halting (a 0 µs PM QoS request on /dev/cpu_dma_latency, as \
             etcosim run --idle-poll holds)"
                .to_string()
        } else {
            String::new()
        };
        let sched = sched.trim_end_matches(", core kept awake").trim_end_matches(", idle poll").to_string();
        let sched_text = if sched.starts_with("SCHED_FIFO") {
            format!(
                "{sched} (plant/detector/controller, --rt-priority {}), mlockall (every mapped page resident: larger RSS)",
                plan.rt_priority
            )
        } else {
            format!("{sched}, timer slack 1 ns")
        };
        let _ = writeln!(out);
        let _ = writeln!(out, "-- {} · rule: {rule_text}", machine.short());
        let _ = writeln!(out, "   placement: {pin} · scheduler: {sched_text}{awake} · wait: {wait_text}");
        let label = |r: &Row| format!("{} Hz", r.rate_hz.unwrap_or(0));
        tables::latency_table(out, "loop", &group, &label);
        let _ = writeln!(
            out,
            "{:<9} {:<9} {:>15} {:>15} {:>15} {:>26} {:>16} {:>17} {:>17}",
            "rate",
            "transport",
            "p→d p50/p99",
            "d→c p50/p99",
            "c→p p50/p99",
            "timer p50/p99/max",
            "overruns",
            "cpu% p/d/c",
            "RSS MiB p/d/c"
        );
        for r in &group {
            if r.hist.is_empty() {
                continue;
            }
            let hop = |m: &str| {
                sibling(rows, r, m)
                    .map(|s| {
                        let s = s.summary();
                        format!("{}/{}", us(s.p50), us(s.p99))
                    })
                    .unwrap_or_default()
            };
            let timer = sibling(rows, r, "timer_lateness")
                .map(|s| {
                    let s = s.summary();
                    format!("{}/{}/{}", us(s.p50), us(s.p99), us(s.max))
                })
                .unwrap_or_default();
            let overruns = format!(
                "{} ({:.2}%)",
                r.extra.get("overruns").and_then(Value::as_u64).unwrap_or(0),
                r.extra.get("overrun_percent").and_then(Value::as_f64).unwrap_or(0.0)
            );
            let procs = r.extra.get("processes").cloned().unwrap_or(Value::Null);
            let per = |k: &str, scale: f64, dec: usize| {
                ["plant", "detector", "controller"]
                    .iter()
                    .map(|role| format!("{:.dec$}", procs[role][k].as_f64().unwrap_or(0.0) / scale))
                    .collect::<Vec<_>>()
                    .join("/")
            };
            let rss = if r.transport == BenchTransport::Crossbeam {
                format!("{:.1} (shared)", procs["plant"]["rss_kib"].as_f64().unwrap_or(0.0) / 1024.0)
            } else {
                per("rss_kib", 1024.0, 1)
            };
            let _ = writeln!(
                out,
                "{:<9} {:<9} {:>15} {:>15} {:>15} {:>26} {:>16} {:>17} {:>17}",
                label(r),
                r.transport.name(),
                hop("plant_to_detector"),
                hop("detector_to_controller"),
                hop("controller_to_plant"),
                timer,
                overruns,
                per("cpu_percent", 1.0, 1),
                rss
            );
        }
        tables::notes(out, &group, &label);
    }
    if !timers.is_empty() {
        let _ = writeln!(out);
        let _ = writeln!(
            out,
            "-- bare timer baseline: clock_nanosleep(TIMER_ABSTIME) loop, no IPC, pinned to CPU {a}, timer slack 1 ns, \
             {:.1} s per rate",
            plan.timer_duration_s
        );
        let _ = writeln!(
            out,
            "{:<9} {:<25} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>16} {:>6}",
            "rate", "scheduler", "min", "p50", "p99", "p99.9", "max", "ticks", "overruns", "cpu%"
        );
        for t in timers {
            let s = &t.lateness_ns;
            let _ = writeln!(
                out,
                "{:<9} {:<25} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>16} {:>6.1}",
                format!("{} Hz", t.rate_hz),
                t.sched,
                us(s.min),
                us(s.p50),
                us(s.p99),
                us(s.p999),
                us(s.max),
                t.ticks,
                format!(
                    "{} ({:.2}%)",
                    t.overruns,
                    if t.ticks > 0 { 100.0 * t.overruns as f64 / t.ticks as f64 } else { 0.0 }
                ),
                t.cpu_percent
            );
        }
        let _ = writeln!(
            out,
            "   cpu% of the bare timer: what waking at that rate costs before any work; the plant's cpu% in the \
             loop tables above includes it"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::{Cli, Command};
    use clap::Parser;

    #[test]
    fn the_plan_gives_headline_runs_then_variants() {
        let Command::All(o) = Cli::try_parse_from(["bench", "all"]).unwrap().command else { panic!() };
        let plan = Plan::from_options(&o);
        let s = specs(&plan);
        // Headline, each wait strategy on both rules at 1 kHz, the predictive
        // wait's best settings on both rules at 1, 10 and 20 kHz, then the variants.
        // Every transport (iceoryx2, uds, crossbeam, zenoh) where the plan loops over them.
        let t = BenchTransport::ALL.len();
        // The defaults (no loop flags) on both rules at 1, 10 and 20 kHz, over iceoryx2.
        // The predictive paper's-rule rows at 1 kHz once more with --rehearse off.
        // And the blocking iceoryx2 headline row of the paper's rule at 1 kHz.
        assert_eq!(s.len(), 2 * 4 * t + 1 + 2 * 4 + 1 + 2 * 3 + 1 + 2 * 3 + 2 * 2 * t + t + 2 * 3 * t);
        let unrehearsed: Vec<_> = s.iter().filter(|x| x.rehearse_off).collect();
        assert_eq!(unrehearsed.len(), 3);
        assert_eq!(unrehearsed.iter().filter(|x| x.wait.predictive_window_ns().is_some()).count(), 2);
        // Every predictive row of the paper's rule at 1 kHz runs for a p99.
        let long: Vec<_> = s.iter().filter(|x| x.duration_s == plan.paper_duration_s).collect();
        assert_eq!(long.len(), 5);
        assert!(
            long.iter().all(|x| x.rule == Rule::Paper && x.rate_hz == 1000 && x.wait.name() == "predictive")
        );
        assert!(unrehearsed.iter().all(|x| x.rule == Rule::Paper
            && x.rate_hz == 1000
            && x.transport == BenchTransport::Iceoryx2
            && x.sched_slug().ends_with("-unrehearsed")));
        for rate in [1000, 10_000, 20_000] {
            let d: Vec<_> = s.iter().filter(|x| x.defaults && x.rate_hz == rate).collect();
            assert_eq!(d.len(), 2, "{rate} Hz");
            assert!(
                d.iter().all(|x| x.transport == BenchTransport::Iceoryx2 && x.sched_slug() == "defaults")
            );
            // What they resolve to: predictive up to 5 kHz, block on one CPU above.
            let blocks = rate > 5000;
            assert!(d.iter().all(|x| (x.wait == WaitStrategy::Block) == blocks), "{rate} Hz");
            assert!(d.iter().all(|x| !blocks || x.placement == Placement::SameCore), "{rate} Hz");
        }
        let dir = tempfile::tempdir().unwrap();
        let args = common_args(
            &s.iter().find(|x| x.defaults).unwrap().clone(),
            "example1-static".into(),
            dir.path(),
        );
        for flag in ["--wait", "--pin", "--rt-priority", "--idle-poll"] {
            assert!(!args.iter().any(|a| a.starts_with(flag)), "a defaults run gets no {flag}: {args:?}");
        }
        for rule in [Rule::EveryTick, Rule::Paper] {
            for wait in ["block", "spin-then-block", "busy-poll", "predictive"] {
                assert!(
                    s.iter().any(|x| x.rule == rule && x.rate_hz == 1000 && x.wait.name() == wait),
                    "{wait} {rule:?}"
                );
            }
            for rate in [1000, 10_000, 20_000] {
                assert!(s.iter().any(|x| x.rule == rule
                    && x.rate_hz == rate
                    && x.wait.name() == "predictive"
                    && x.sched_slug() == "fifo-poll"
                    && x.placement == Placement::SplitCores));
            }
        }
        for rate in [1000, 10_000] {
            let poll = |rule: Rule, slug: &str| {
                s.iter().any(|x| x.idle_poll && x.rate_hz == rate && x.rule == rule && x.sched_slug() == slug)
            };
            assert!(poll(Rule::Paper, "other-poll") && poll(Rule::EveryTick, "fifo-poll"), "{rate} Hz");
        }
        assert!(s.iter().any(|x| x.awake_cpu.is_some() && x.sched_slug() == "fifo-awake"));
        assert!(s[..2 * 4 * t].iter().all(|x| x.placement == Placement::SameCore && x.rt_priority.is_none()));
        assert!(s.iter().any(|x| x.rt_priority == Some(50) && x.rate_hz == 10_000));
        assert!(s.iter().any(|x| x.placement == Placement::Unpinned));
    }

    #[test]
    fn every_tick_scenarios_are_valid() {
        let dir = tempfile::tempdir().unwrap();
        for rate in [1000, 20_000] {
            let p = every_tick_scenario(dir.path(), rate, 1.0).unwrap();
            let s = etcosim_core::scenario::Scenario::load(p.to_str().unwrap()).unwrap();
            assert_eq!(s.timing.rate_hz, rate as f64);
        }
    }

    #[test]
    fn a_bare_timer_runs_on_the_grid() {
        let t = bare_timer(1000, 0.05, None, 0).unwrap();
        assert_eq!(t.ticks, 50);
        assert_eq!(t.hist.len(), 50);
        assert!(t.cpu_percent > 0.0 && t.cpu_percent <= 100.0, "cpu {}%", t.cpu_percent);
    }
}
