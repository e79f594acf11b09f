//! `etcosim sweep --loops 1,2,4,… --rule periodic,relative,static`: one
//! fleet (`run --loops N`) per fleet size and rule, and what it cost: loop
//! latency, CPU per kind of process and in total, messages per second.
//!
//! A rule names the scenario's example with that rule (`static` on
//! `example1-static` is `example1-static`, the paper's Section 3 rule;
//! `periodic` is `example1-periodic`). Every point runs as a fleet, also
//! N = 1, so that each point's figures come from the same fleet section.
//! Each point's folder is `<rule>-n<NN>/` inside the sweep folder.

use super::SweepArgs;
use crate::output;
use crate::{CmdResult, Failure, bad_input};
use anyhow::anyhow;
use etcosim_core::report::FleetReport;
use etcosim_launch::fleet::{check_loops, launch_fleet};
use etcosim_launch::run::RunArgs;
use etcosim_launch::supervisor::RestartPolicy;
use etcosim_plot::{Format, SweepPanel, SweepPlot, render_sweep};
use std::path::Path;

/// One point of the sweep: a rule's scenario and a fleet size.
struct Point {
    rule: String,
    scenario: String,
    loops: usize,
    folder: String,
}

/// The points, rule by rule, each rule over every fleet size.
fn points(args: &SweepArgs) -> Result<Vec<Point>, Failure> {
    for &n in &args.loops {
        check_loops(n)?;
    }
    let base = args.scenario.as_deref().unwrap_or(etcosim_core::scenario::DEFAULT_SCENARIO);
    let rules: Vec<String> = if args.rule.is_empty() {
        vec![base.rsplit_once('-').map_or(base, |(_, r)| r).to_string()]
    } else {
        args.rule.iter().map(|r| r.trim().to_string()).collect()
    };
    let example = base.split_once('-').map_or(base, |(e, _)| e);
    let mut out = Vec::new();
    for rule in &rules {
        let scenario = format!("{example}-{rule}");
        etcosim_launch::report::load_scenario(Some(&scenario), None, None).map_err(|_| {
            bad_input(anyhow!("--rule {rule}: no built-in scenario {scenario} (see etcosim scenarios)"))
        })?;
        for &loops in &args.loops {
            out.push(Point {
                rule: rule.clone(),
                scenario: scenario.clone(),
                loops,
                folder: format!("{rule}-n{loops:02}"),
            });
        }
    }
    Ok(out)
}

/// Runs the sweep.
pub fn run(args: &SweepArgs) -> CmdResult {
    let points = points(args)?;
    let dir = output::run_dir(args.out.as_deref(), "fleet", "sweep")?;
    let mut rows: Vec<(Point, Option<FleetReport>)> = Vec::new();
    for (i, p) in points.into_iter().enumerate() {
        eprintln!("sweep point {}: {} with {} loops", i + 1, p.scenario, p.loops);
        let run = RunArgs {
            scenario: Some(p.scenario.clone()),
            overrides: args.overrides.clone(),
            flags: args.flags.clone(),
            out: Some(dir.join(&p.folder)),
            run_id: None,
            restart: RestartPolicy::Never,
            no_plots: true,
            json: false,
            loops: p.loops,
            phase: args.phase,
        };
        let report = match launch_fleet(&run, &mut |_| {}) {
            Ok(f) => {
                if let Some(e) = &f.report.error {
                    eprintln!("warning: sweep point {} n={}: {e}", p.rule, p.loops);
                }
                Some(f.report)
            }
            Err(Failure::RunFailed(e)) => {
                eprintln!("warning: sweep point {} n={}: {e:#}", p.rule, p.loops);
                None
            }
            Err(e) => return Err(e),
        };
        rows.push((p, report));
    }
    write_table(&dir, &rows)?;
    if !args.no_plots {
        render_sweep(&figure(&args.loops, &rows), &dir, "sweep", &Format::ALL)?;
    }
    for (p, r) in &rows {
        println!("{}", row_text(p, r.as_ref()));
    }
    println!("wrote {}", dir.display());
    Ok(())
}

/// The columns of `sweep.csv`, in order, with each row's value.
fn columns(p: &Point, r: Option<&FleetReport>) -> Vec<(&'static str, String)> {
    let num = |f: &dyn Fn(&FleetReport) -> f64| r.map_or(String::new(), |r| format!("{:.3}", f(r)));
    let int = |f: &dyn Fn(&FleetReport) -> u64| r.map_or(String::new(), |r| f(r).to_string());
    vec![
        ("rule", p.rule.clone()),
        ("scenario", p.scenario.clone()),
        ("loops", p.loops.to_string()),
        ("status", r.map_or("failed".to_string(), |r| r.status.clone())),
        ("loop_p50_us", num(&|r| r.fleet.loop_latency_ns.p50 as f64 / 1e3)),
        ("loop_p99_us", num(&|r| r.fleet.loop_latency_ns.p99 as f64 / 1e3)),
        ("cpu_plants_percent", num(&|r| r.fleet.cpu.plants_percent)),
        ("cpu_detectors_percent", num(&|r| r.fleet.cpu.detectors_percent)),
        ("cpu_controller_percent", num(&|r| r.fleet.cpu.controller_percent)),
        ("cpu_total_percent", num(&|r| r.fleet.cpu.total_percent)),
        ("state_per_s", num(&|r| r.fleet.messages_per_s.state)),
        ("event_per_s", num(&|r| r.fleet.messages_per_s.event)),
        ("control_per_s", num(&|r| r.fleet.messages_per_s.control)),
        ("overruns", int(&|r| r.fleet.overruns)),
        ("overrun_percent_max", num(&|r| r.fleet.overrun_percent_max)),
        ("lost", int(&|r| r.fleet.lost)),
        ("loops_met_ideal", int(&|r| r.fleet.loops_met_ideal as u64)),
        ("queue_depth_p99", int(&|r| r.fleet.controller_queue_depth.p99)),
        ("folder", p.folder.clone()),
    ]
}

fn row_text(p: &Point, r: Option<&FleetReport>) -> String {
    columns(p, r).iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
}

/// Writes `sweep.csv` and `sweep.json` (the latter with each point's whole fleet section).
fn write_table(dir: &Path, rows: &[(Point, Option<FleetReport>)]) -> anyhow::Result<()> {
    let mut csv = String::new();
    if let Some((p, r)) = rows.first() {
        csv.push_str(&columns(p, r.as_ref()).iter().map(|(k, _)| *k).collect::<Vec<_>>().join(","));
        csv.push('\n');
    }
    let mut json = Vec::new();
    for (p, r) in rows {
        let cols = columns(p, r.as_ref());
        csv.push_str(&cols.iter().map(|(_, v)| v.as_str()).collect::<Vec<_>>().join(","));
        csv.push('\n');
        let mut obj: serde_json::Map<String, serde_json::Value> =
            cols.into_iter().map(|(k, v)| (k.to_string(), serde_json::Value::String(v))).collect();
        obj.insert(
            "fleet".into(),
            r.as_ref().map_or(serde_json::Value::Null, |r| serde_json::json!(r.fleet)),
        );
        json.push(serde_json::Value::Object(obj));
    }
    output::write_atomic(&dir.join("sweep.csv"), csv.as_bytes())?;
    output::write_json(&dir.join("sweep.json"), &serde_json::json!({ "axis": "loops", "rows": json }))
}

/// Latency, CPU and messages per second against N, one series per rule.
fn figure(loops: &[usize], rows: &[(Point, Option<FleetReport>)]) -> SweepPlot {
    let mut rules: Vec<&str> = Vec::new();
    for (p, _) in rows {
        if !rules.contains(&p.rule.as_str()) {
            rules.push(&p.rule);
        }
    }
    let series = |f: &dyn Fn(&FleetReport) -> f64| -> Vec<(String, Vec<f64>)> {
        rules
            .iter()
            .map(|rule| {
                let v = loops
                    .iter()
                    .map(|n| {
                        rows.iter()
                            .find(|(p, _)| p.rule == *rule && p.loops == *n)
                            .and_then(|(_, r)| r.as_ref())
                            // A failed fleet's rates cover part of a run: left out, not drawn as a fall.
                            .filter(|r| r.status == "ok")
                            .map_or(f64::NAN, f)
                    })
                    .collect();
                (rule.to_string(), v)
            })
            .collect()
    };
    let panel = |title: &str, y: &str, f: &dyn Fn(&FleetReport) -> f64| SweepPanel {
        title: title.to_string(),
        y_desc: y.to_string(),
        series: series(f),
    };
    SweepPlot {
        title: "a fleet of loops on one machine, per rule".to_string(),
        x_desc: "loops N".to_string(),
        x: loops.iter().map(|n| *n as f64).collect(),
        panels: vec![
            panel("loop latency p50", "µs", &|r| r.fleet.loop_latency_ns.p50 as f64 / 1e3),
            panel("loop latency p99", "µs", &|r| r.fleet.loop_latency_ns.p99 as f64 / 1e3),
            panel("CPU, all processes", "% of one CPU", &|r| r.fleet.cpu.total_percent),
            panel("CPU, the controller process", "% of one CPU", &|r| r.fleet.cpu.controller_percent),
            panel("CPU, plants", "% of one CPU", &|r| r.fleet.cpu.plants_percent),
            panel("CPU, detectors", "% of one CPU", &|r| r.fleet.cpu.detectors_percent),
            panel("state messages", "per s", &|r| r.fleet.messages_per_s.state),
            panel("event (= control) messages", "per s", &|r| r.fleet.messages_per_s.event),
        ],
    }
}
