//! `etcosim sweep`: one scenario run once per value of a swept parameter,
//! with one table and one figure of what moved.
//!
//! Today the parameter is an impairment of one channel (`--delay` or
//! `--loss` on `--channel`), the question of issue 16: how much delay and
//! loss does the rule tolerate before the realised intervals and the L2 check
//! move? Each point is a normal run folder inside the sweep folder
//! (`NN-<channel>-<field>-<value>/`), run as `run` would (realtime by
//! default, `--mode lockstep`, or `--sim` in-process); the sweep folder gets
//! `sweep.csv`, `sweep.json` and `sweep.png`/`.svg`.
//!
//! The shape leaves room for more axes (issue 20's `--loops`, `--rule`): a
//! [`SweepAxis`] turns its values into points, each point changes the run's
//! arguments, and the table and figure only see `(label, x, report)`.

use crate::cmd::sim::SimArgs;
use crate::output;
use crate::{CmdResult, Failure, bad_input};
use anyhow::{Context, anyhow};
use clap::Args;
use etcosim_core::impair::{ChannelImpairment, ImpairSpec, ImpairedChannel};
use etcosim_launch::run::{RunArgs, launch};
use etcosim_launch::supervisor::RestartPolicy;
use etcosim_plot::{Format, SweepPanel, SweepPlot, render_sweep};
use etcosim_runtime::flags::{LoopFlags, ScenarioOverrides};
use serde_json::Value;
use std::path::{Path, PathBuf};

mod loops;

/// Arguments of `etcosim sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Built-in scenario name or TOML file (default: example1-static).
    pub scenario: Option<String>,
    /// The channel whose delay or loss is swept: state, event or control.
    #[arg(long, default_value = "control", value_parser = parse_channel)]
    pub channel: ImpairedChannel,
    /// Delays to sweep, comma-separated, each with a unit (0ms,1ms,2ms,5ms).
    #[arg(
        long,
        value_delimiter = ',',
        conflicts_with_all = ["loss", "loops"],
        required_unless_present_any = ["loss", "loops"]
    )]
    pub delay: Vec<String>,
    /// Loss rates to sweep, comma-separated, each in percent (0%,1%,5%).
    #[arg(long, value_delimiter = ',', conflicts_with = "loops")]
    pub loss: Vec<String>,
    /// Fleet sizes to sweep, comma-separated (1,2,4,8,16,32): `run --loops N` for each N and rule.
    #[arg(long, value_delimiter = ',', conflicts_with = "sim")]
    pub loops: Vec<usize>,
    /// With --loops: the rules to compare, comma-separated (periodic,relative,static):
    /// the scenario's example with each rule (example1-periodic, …).
    #[arg(long, value_delimiter = ',', requires = "loops")]
    pub rule: Vec<String>,
    /// With --loops: the plants' deadline grids aligned, or spread k/N of a tick apart.
    #[arg(long, value_enum, default_value = "aligned")]
    pub phase: etcosim_launch::fleet::Phase,
    /// Run each point in-process on the tick grid (`etcosim sim`) instead of as three processes.
    #[arg(long, conflicts_with = "mode")]
    pub sim: bool,
    /// What to override of the scenario.
    #[command(flatten)]
    pub overrides: ScenarioOverrides,
    /// How the three processes run each point (`--impair` impairs other channels
    /// for every point; on the swept channel its other fields are kept).
    #[command(flatten)]
    pub flags: LoopFlags,
    /// Sweep folder (default runs/<scenario>-sweep-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not write figures (neither the sweep's nor the runs').
    #[arg(long)]
    pub no_plots: bool,
}

fn parse_channel(s: &str) -> Result<ImpairedChannel, String> {
    ImpairedChannel::from_name(s).ok_or_else(|| format!("{s:?} is not state, event or control"))
}

/// What a sweep varies from point to point.
#[derive(Clone, Debug)]
enum SweepAxis {
    /// One field of one channel's impairment.
    Impair {
        /// The channel.
        channel: ImpairedChannel,
        /// `delay` or `loss`.
        field: &'static str,
        /// The channel's impairment at each point, with the value as given.
        points: Vec<(String, ChannelImpairment)>,
    },
}

/// One run of the sweep.
struct Point {
    /// `control delay 2ms`.
    label: String,
    /// Its folder name inside the sweep folder.
    folder: String,
    /// The x coordinate in the table and figure (ms for a delay, % for a loss).
    x: f64,
    /// The `--impair` of the run.
    impair: Vec<ImpairSpec>,
}

impl SweepAxis {
    /// From the arguments: each value parsed as `--impair` parses it, merged
    /// into the swept channel's other fields given by `--impair`.
    fn from_args(args: &SweepArgs) -> Result<Self, Failure> {
        let (field, values) =
            if args.loss.is_empty() { ("delay", &args.delay) } else { ("loss", &args.loss) };
        if values.is_empty() {
            return Err(bad_input(anyhow!("--{field}: give at least one value")));
        }
        let channel = args.channel;
        let base =
            args.flags.impair.iter().find(|s| s.channel == channel).map(|s| s.impairment).unwrap_or_default();
        let mut points = Vec::new();
        for v in values {
            let one: ImpairSpec = format!("{channel}={field}:{}", v.trim())
                .parse()
                .map_err(|e| bad_input(anyhow!("--{field}: {e}")))?;
            let mut imp = base;
            if field == "delay" {
                imp.delay_s = one.impairment.delay_s;
            } else {
                imp.loss_percent = one.impairment.loss_percent;
            }
            // Checked as a whole (the kept jitter must fit under each delay).
            let merged = ImpairSpec { channel, impairment: imp };
            merged.to_string().parse::<ImpairSpec>().map_err(|e| bad_input(anyhow!("--{field} {v}: {e}")))?;
            points.push((v.trim().to_string(), imp));
        }
        Ok(SweepAxis::Impair { channel, field, points })
    }

    /// The x axis description.
    fn x_desc(&self) -> String {
        match self {
            SweepAxis::Impair { channel, field: "delay", .. } => format!("{channel} delay [ms]"),
            SweepAxis::Impair { channel, .. } => format!("{channel} loss [%]"),
        }
    }

    /// The runs, in order; `others` is the `--impair` of the other channels.
    fn points(&self, others: &[ImpairSpec]) -> Vec<Point> {
        match self {
            SweepAxis::Impair { channel, field, points } => points
                .iter()
                .enumerate()
                .map(|(i, (text, imp))| {
                    let x = if *field == "delay" { imp.delay_s * 1e3 } else { imp.loss_percent };
                    let mut impair: Vec<ImpairSpec> =
                        others.iter().filter(|s| s.channel != *channel).copied().collect();
                    impair.push(ImpairSpec { channel: *channel, impairment: *imp });
                    let safe: String = text
                        .chars()
                        .map(|c| if c.is_ascii_alphanumeric() || c == '.' { c } else { '_' })
                        .collect();
                    Point {
                        label: format!("{channel} {field} {text}"),
                        folder: format!("{i:02}-{channel}-{field}-{safe}"),
                        x,
                        impair,
                    }
                })
                .collect(),
        }
    }
}

/// One row of the sweep's table.
#[derive(Clone, Debug, Default)]
pub struct SweepRow {
    /// What the point changed, e.g. `control delay 2ms`.
    pub point: String,
    /// The swept value (ms for a delay, % for a loss).
    pub x: f64,
    /// The run's `status`.
    pub status: String,
    /// `events.count`.
    pub events: Option<u64>,
    /// `events.min_interval_s`.
    pub min_interval_s: Option<f64>,
    /// `l2.ratio` (`∫|z|²/∫|w|²`; the paper's examples only).
    pub l2_ratio: Option<f64>,
    /// `l2.holds`.
    pub l2_holds: Option<bool>,
    /// `latency_ns.loop.p50`, µs (process runs).
    pub loop_p50_us: Option<f64>,
    /// `latency_ns.loop.p99`, µs (process runs).
    pub loop_p99_us: Option<f64>,
    /// `actuation_delay_ticks.p50` (process runs).
    pub actuation_delay_p50_ticks: Option<f64>,
    /// Messages dropped on purpose on the swept channel (`setup.impair.dropped_on_purpose`).
    pub dropped_on_purpose: Option<u64>,
    /// Messages lost on all channels (`messages.*.lost`).
    pub lost: Option<u64>,
    /// The run folder, relative to the sweep folder.
    pub folder: String,
}

impl SweepRow {
    fn of(point: &Point, channel: ImpairedChannel, r: &Value) -> Self {
        let f = |v: &Value| v.as_f64();
        let lost = r["messages"].as_object().map(|m| m.values().filter_map(|c| c["lost"].as_u64()).sum());
        SweepRow {
            point: point.label.clone(),
            x: point.x,
            status: r["status"].as_str().unwrap_or("unknown").to_string(),
            events: r["events"]["count"].as_u64(),
            min_interval_s: f(&r["events"]["min_interval_s"]),
            l2_ratio: f(&r["l2"]["ratio"]),
            l2_holds: r["l2"]["holds"].as_bool(),
            loop_p50_us: f(&r["latency_ns"]["loop"]["p50"]).map(|v| v / 1e3),
            loop_p99_us: f(&r["latency_ns"]["loop"]["p99"]).map(|v| v / 1e3),
            actuation_delay_p50_ticks: f(&r["actuation_delay_ticks"]["p50"]),
            // A process run without an impairment dropped nothing; `sim` does not count.
            dropped_on_purpose: r["setup"]["impair"]["dropped_on_purpose"][channel.name()]
                .as_u64()
                .or(r["messages"].is_object().then_some(0)),
            lost,
            folder: point.folder.clone(),
        }
    }
}

/// Runs `etcosim sweep`.
pub fn run(args: SweepArgs) -> CmdResult {
    if !args.loops.is_empty() {
        return loops::run(&args);
    }
    let axis = SweepAxis::from_args(&args)?;
    let SweepAxis::Impair { channel, .. } = &axis;
    let channel = *channel;
    let scenario = etcosim_launch::report::load_scenario(
        args.scenario.as_deref(),
        args.overrides.duration,
        args.overrides.rate,
    )?;
    let mode = if args.sim { "sim" } else { args.flags.mode.name() };
    let dir = match &args.out {
        Some(d) => output::run_dir(Some(d), &scenario.name, "sweep")?,
        None => output::run_dir(None, &scenario.name, "sweep")?,
    };
    let points = axis.points(&args.flags.impair);
    let mut rows = Vec::new();
    for (i, p) in points.iter().enumerate() {
        eprintln!("sweep point {}/{}: {} ({mode})", i + 1, points.len(), p.label);
        let folder = dir.join(&p.folder);
        let report = run_point(&args, p, &folder).map_err(|e| match e {
            // A mistake shows at the first point: stop there.
            Failure::BadInput(e) => Failure::BadInput(e.context(format!("sweep point {}", p.label))),
            other => other,
        });
        let report = match report {
            Ok(r) => r,
            Err(Failure::RunFailed(e)) => {
                eprintln!("warning: sweep point {}: {e:#}", p.label);
                let r = std::fs::read_to_string(folder.join("report.json")).ok();
                r.and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null)
            }
            Err(e) => return Err(e),
        };
        rows.push(SweepRow::of(p, channel, &report));
    }
    write_table(&dir, &scenario.name, mode, &axis, &rows)?;
    if !args.no_plots {
        let plot = figure(&scenario.name, mode, &axis, &rows);
        render_sweep(&plot, &dir, "sweep", &Format::ALL)?;
    }
    print_table(&axis, &rows);
    println!("wrote {}", dir.display());
    Ok(())
}

/// Runs one point into `folder` and returns its report.json.
fn run_point(args: &SweepArgs, p: &Point, folder: &Path) -> Result<Value, Failure> {
    if args.sim {
        let sim = SimArgs {
            scenario: args.scenario.clone(),
            overrides: args.overrides.clone(),
            localize: false,
            out: Some(folder.to_path_buf()),
            no_plots: args.no_plots,
            horizons: Vec::new(),
            json: false,
            monte_carlo: false,
            initial_conditions: None,
            seed: None,
            impair: p.impair.clone(),
        };
        crate::cmd::sim::run(sim)?;
        let text = std::fs::read_to_string(folder.join("report.json"))
            .with_context(|| format!("reading {}", folder.join("report.json").display()))?;
        return Ok(serde_json::from_str(&text)?);
    }
    let run = RunArgs {
        scenario: args.scenario.clone(),
        overrides: args.overrides.clone(),
        flags: LoopFlags { impair: p.impair.clone(), ..args.flags.clone() },
        out: Some(folder.to_path_buf()),
        run_id: None,
        restart: RestartPolicy::Never,
        no_plots: args.no_plots,
        json: false,
        loops: 1,
        phase: Default::default(),
    };
    let outcome = launch(&run, &mut |_| {})?;
    if let Some(e) = &outcome.report.error {
        eprintln!("warning: sweep point {}: {e}", p.label);
    }
    Ok(serde_json::to_value(&outcome.report)?)
}

fn opt<T: ToString>(v: &Option<T>) -> String {
    v.as_ref().map_or(String::new(), T::to_string)
}

/// Writes `sweep.csv` and `sweep.json`.
fn write_table(
    dir: &Path,
    scenario: &str,
    mode: &str,
    axis: &SweepAxis,
    rows: &[SweepRow],
) -> anyhow::Result<()> {
    let mut csv = String::from(
        "point,x,status,events,min_interval_s,l2_ratio,l2_holds,loop_p50_us,loop_p99_us,actuation_delay_p50_ticks,dropped_on_purpose,lost,folder\n",
    );
    for r in rows {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.point,
            r.x,
            r.status,
            opt(&r.events),
            opt(&r.min_interval_s),
            opt(&r.l2_ratio),
            opt(&r.l2_holds),
            opt(&r.loop_p50_us),
            opt(&r.loop_p99_us),
            opt(&r.actuation_delay_p50_ticks),
            opt(&r.dropped_on_purpose),
            opt(&r.lost),
            r.folder
        ));
    }
    output::write_atomic(&dir.join("sweep.csv"), csv.as_bytes())?;
    let rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "point": r.point,
                "x": r.x,
                "status": r.status,
                "events": r.events,
                "min_interval_s": r.min_interval_s,
                "l2_ratio": r.l2_ratio,
                "l2_holds": r.l2_holds,
                "loop_p50_us": r.loop_p50_us,
                "loop_p99_us": r.loop_p99_us,
                "actuation_delay_p50_ticks": r.actuation_delay_p50_ticks,
                "dropped_on_purpose": r.dropped_on_purpose,
                "lost": r.lost,
                "folder": r.folder,
            })
        })
        .collect();
    let file = serde_json::json!({ "scenario": scenario, "mode": mode, "axis": axis.x_desc(), "rows": rows });
    output::write_json(&dir.join("sweep.json"), &file)
}

/// The figure: events, minimum interval, L2 ratio and loop latency against the swept value.
fn figure(scenario: &str, mode: &str, axis: &SweepAxis, rows: &[SweepRow]) -> SweepPlot {
    let col = |f: &dyn Fn(&SweepRow) -> Option<f64>| {
        rows.iter().map(|r| f(r).unwrap_or(f64::NAN)).collect::<Vec<_>>()
    };
    let panel = |title: &str, y_desc: &str, series: Vec<(String, Vec<f64>)>| SweepPanel {
        title: title.into(),
        y_desc: y_desc.into(),
        series,
    };
    let mut panels = vec![
        panel("events", "count", vec![("events".into(), col(&|r| r.events.map(|e| e as f64)))]),
        panel(
            "minimum inter-event time",
            "ms",
            vec![("min".into(), col(&|r| r.min_interval_s.map(|s| s * 1e3)))],
        ),
        panel("L2 ratio ∫|z|²/∫|w|²", "ratio", vec![("ratio".into(), col(&|r| r.l2_ratio))]),
    ];
    if mode != "sim" {
        panels.push(panel(
            "loop latency",
            "µs",
            vec![("p50".into(), col(&|r| r.loop_p50_us)), ("p99".into(), col(&|r| r.loop_p99_us))],
        ));
    }
    SweepPlot {
        title: format!("{scenario} ({mode}): {}", axis.x_desc()),
        x_desc: axis.x_desc(),
        x: rows.iter().map(|r| r.x).collect(),
        panels,
    }
}

/// Prints the table.
fn print_table(axis: &SweepAxis, rows: &[SweepRow]) {
    let f = |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |v| format!("{v:.digits$}"));
    println!(
        "{:>10} {:>7} {:>12} {:>10} {:>6} {:>11} {:>11} {:>9} {:>8} {:>5}  status",
        axis.x_desc(),
        "events",
        "min interval",
        "L2 ratio",
        "holds",
        "loop p50 µs",
        "loop p99 µs",
        "act. p50",
        "dropped",
        "lost"
    );
    for r in rows {
        println!(
            "{:>10} {:>7} {:>12} {:>10} {:>6} {:>11} {:>11} {:>9} {:>8} {:>5}  {}",
            r.x,
            r.events.map_or("–".into(), |e| e.to_string()),
            r.min_interval_s.map_or("–".into(), |s| format!("{:.1} ms", s * 1e3)),
            f(r.l2_ratio, 5),
            r.l2_holds.map_or("–".into(), |h| if h { "yes" } else { "NO" }.to_string()),
            f(r.loop_p50_us, 1),
            f(r.loop_p99_us, 1),
            f(r.actuation_delay_p50_ticks, 0),
            r.dropped_on_purpose.map_or("–".into(), |d| d.to_string()),
            r.lost.map_or("–".into(), |d| d.to_string()),
            r.status
        );
    }
}
