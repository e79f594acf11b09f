//! # bench: latency benchmarks of etcosim
//!
//! `bench all` measures, on this machine and in one run:
//!
//! 1. **hop** ([`hop`]): a two-process ping-pong of the plant's
//!    `StateSample` over iceoryx2, for each wait strategy (block, bounded
//!    spin-then-block, bounded busy-poll) and placement (same core, split
//!    cores), one way and round trip;
//! 2. **loop** ([`control_loop`]): the real plant/detector/controller
//!    processes at 1, 5, 10 and 20 kHz with a rule that fires every tick and
//!    with the paper's rule: loop and per-hop latency, overruns, timer
//!    lateness, CPU and memory per process;
//! 3. the same ping-pong and the same loop over **Unix domain sockets** and
//!    **crossbeam channels** between threads, so every iceoryx2 figure has a
//!    ratio to each baseline beside it;
//! 4. **payload** ([`payload`]): 1, 2, 8 floats and an opaque 64 KiB payload,
//!    written and read whole in place, and the same 64 KiB handed on with
//!    only its header touched; on one core with blocking waits and on two
//!    with busy polling.
//!
//! It prints one table per configuration (machine, pinning, scheduler and
//! wait strategy above each) and writes `bench-results/` ([`output`]):
//! `summary.json`, `results.csv`, `tables.txt`, one `.hgrm` per row, a
//! `.hlog` interval log per long row, and two plots per part.
//!
//! The binary re-executes itself for the processes it measures: `__role`
//! (the loop's processes, handed to the `etcosim` CLI exactly as `etcosim
//! run` would), `__echo` (the echo side of a ping-pong) and
//! `__crossbeam-loop` (the in-process loop baseline).
//!
//! Exit codes: 0 success; 1 a row failed (all results are still written);
//! 2 bad arguments; 130 interrupted (what was measured is written).

// Doc comments on clap arguments are also their --help text, where `<scenario>`
// and `[:ns]` are placeholders, not HTML or links.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

mod cli;
mod control_loop;
mod hop;
mod machine;
mod output;
mod payload;
mod pingpong;
mod plots;
mod probe;
mod results;
mod tables;
mod targets;

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use serde_json::{Map, json};

use crate::cli::{Cli, Command, EchoArgs, Options, Plan};
use crate::machine::Machine;
use crate::output::OutputDir;
use crate::results::{Part, Row, fill_ratios};

fn main() -> ExitCode {
    // The loop's launcher re-executes this binary as each of its processes.
    if let Some(code) = etcosim_launch::role::main_if_role() {
        return code;
    }
    let cli = Cli::try_parse().unwrap_or_else(|e| e.exit());
    match cli.command {
        Command::Echo(a) => echo_main(a),
        Command::CrossbeamLoop(a) => control_loop::crossbeam_child(a),
        Command::All(o) => bench_main(&o, &[Part::Hop, Part::Loop, Part::Payload]),
        Command::Hop(o) => bench_main(&o, &[Part::Hop]),
        Command::Loop(o) => bench_main(&o, &[Part::Loop]),
        Command::Payload(o) => bench_main(&o, &[Part::Payload]),
    }
}

/// The `__echo` child process.
fn echo_main(a: EchoArgs) -> ExitCode {
    let bad = |what: String| {
        eprintln!("error: __echo: {what}");
        ExitCode::from(2)
    };
    let transport = match etcosim_ipc::TransportKind::parse(&a.transport) {
        Ok(t) => t,
        Err(e) => return bad(e.to_string()),
    };
    let wait = match pingpong::Wait::from_arg(&a.wait) {
        Ok(w) => w,
        Err(e) => return bad(e),
    };
    let run_id = match etcosim_ipc::RunId::new(&a.run_id) {
        Ok(r) => r,
        Err(e) => return bad(format!("--run-id: {e}")),
    };
    etcosim_ipc::init_logging();
    let _ = etcosim_ipc::shutdown::install_shutdown_handlers();
    if let Err(e) = etcosim_ipc::shutdown::die_with_parent(a.parent_pid) {
        eprintln!("error: __echo: {e}");
        return ExitCode::from(1);
    }
    let result = pingpong::place_thread(a.cpu, "echo process")
        .and_then(|()| pingpong::echo_child(transport, a.payload, &run_id, wait, a.zenoh_port));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: __echo: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Runs `parts`, prints their tables and writes the output folder.
fn bench_main(o: &Options, parts: &[Part]) -> ExitCode {
    match run_parts(o, parts) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run_parts(o: &Options, parts: &[Part]) -> Result<ExitCode> {
    let plan = Plan::from_options(o);
    etcosim_ipc::init_logging();
    if let Err(e) = etcosim_ipc::shutdown::install_shutdown_handlers() {
        eprintln!("warning: Ctrl-C will not stop the benchmark cleanly: {e}");
    }
    // Dead nodes of an earlier, killed run would count as receivers.
    let _ = etcosim_ipc::cleanup::cleanup_dead_nodes();
    let machine = Machine::detect();
    let out = match OutputDir::prepare(&o.out) {
        Ok(out) => out,
        Err(e) => {
            // A folder the user named that cannot be made is bad input.
            eprintln!("error: --out {}: {e:#}", o.out.display());
            return Ok(ExitCode::from(2));
        }
    };
    let started = Instant::now();
    let started_at = etcosim_launch::output::timestamp();
    let names: Vec<&str> = parts.iter().map(|p| p.name()).collect();
    let mut text = format!(
        "etcosim bench {}{} — {}\n{}\n",
        names.join(" "),
        if plan.quick { " (--quick)" } else { "" },
        started_at,
        machine.describe()
    );
    // With --json, stdout carries only summary.json; the tables go to tables.txt.
    let say = |section: &str| {
        if !o.json {
            print!("{section}");
        }
    };
    say(&text);
    let mut rows: Vec<Row> = Vec::new();
    let mut timers = Vec::new();
    for &part in parts {
        if etcosim_ipc::shutdown::shutdown_requested() {
            break;
        }
        let part_started = Instant::now();
        let new = match part {
            Part::Hop => hop::run(&plan, &machine),
            Part::Payload => payload::run(&plan, &machine),
            Part::Loop => {
                let (r, t) = control_loop::run(&plan, &machine, &out)?;
                timers = t;
                r
            }
        };
        rows.extend(new);
        fill_ratios(&mut rows);
        let mut section = String::new();
        let part_rows: Vec<Row> = rows.iter().filter(|r| r.part == part).cloned().collect();
        match part {
            Part::Hop => hop::print(&mut section, &part_rows, &machine, &plan),
            Part::Payload => payload::print(&mut section, &part_rows, &machine, &plan),
            Part::Loop => control_loop::print(&mut section, &part_rows, &timers, &machine, &plan),
        }
        section.push_str(&format!("({} took {:.0} s)\n", part.name(), part_started.elapsed().as_secs_f64()));
        say(&section);
        text.push_str(&section);
    }
    let targets: Vec<targets::Target> = targets::evaluate(&rows, |sched| {
        timers.iter().find(|t| t.rate_hz == 1000 && t.sched == sched).map(|t| t.cpu_percent)
    })
    .into_iter()
    // "Not measured" lines only when every part ran; a reference line (no
    // target of its own, but a row) always.
    .filter(|t| t.met.is_some() || t.row.is_some() || parts.len() == 3)
    .chain(timers.iter().filter(|t| t.rate_hz >= 10_000).map(targets::timer_floor))
    .collect();
    let mut section = String::new();
    targets::print(&mut section, &targets);
    let interrupted = etcosim_ipc::shutdown::shutdown_requested();
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| r.error.is_some() && r.extra.get("skipped").is_none())
        .map(|r| format!("{}: {}", r.id(), r.error.as_deref().unwrap_or_default()))
        .collect();
    let wall_s = started.elapsed().as_secs_f64();
    section.push_str(&format!("\ntotal {wall_s:.0} s; results in {}\n", out.root().display()));
    if interrupted {
        section.push_str("INTERRUPTED: the results are incomplete\n");
    }
    for f in &failed {
        section.push_str(&format!("FAILED row {f}\n"));
    }
    say(&section);
    text.push_str(&section);

    for r in &mut rows {
        out.write_row_files(r)?;
    }
    out.write_csv(&rows)?;
    let mut top = Map::new();
    top.insert("bench_version".into(), json!(env!("CARGO_PKG_VERSION")));
    top.insert("command".into(), json!(names));
    top.insert("started_utc".into(), json!(started_at));
    top.insert("wall_s".into(), json!(results::round3(wall_s)));
    top.insert("interrupted".into(), json!(interrupted));
    top.insert("machine".into(), serde_json::to_value(&machine)?);
    top.insert("plan".into(), serde_json::to_value(&plan)?);
    top.insert("targets".into(), serde_json::to_value(&targets)?);
    top.insert("timer_baseline".into(), serde_json::to_value(&timers)?);
    let summary = out.write_summary(&rows, top)?;
    out.write_tables(&text)?;
    if o.json {
        print!("{summary}");
    }
    if plan.plots {
        for &part in parts {
            plots::draw(part, &rows, &out.plots())
                .with_context(|| format!("drawing the {} plots", part.name()))?;
        }
    }
    Ok(if interrupted {
        ExitCode::from(130)
    } else if failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
