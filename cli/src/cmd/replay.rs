//! `etcosim replay RUN_DIR`: feed a recording's states and events to the
//! detector's and controller's code again and check every decision bit for
//! bit (see [`etcosim_launch::replay`]); with `--at-recorded-speed`, to the
//! real processes on the recorded schedule, with the latency of both runs
//! (see [`etcosim_launch::replay_live`]).

use crate::{CmdResult, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::scenario::Scenario;
use etcosim_launch::Failure;
use etcosim_launch::replay::{ReplayVerdict, Window, replay};
use etcosim_launch::replay_live::{LiveOptions, LiveVerdict, replay_live};
use etcosim_runtime::flags::NamedFlag;
use etcosim_runtime::recorder::read_run;
use std::path::PathBuf;

/// Arguments of `etcosim replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// Run folder of a run made with --record.
    pub run_dir: PathBuf,
    /// Compare only messages from this simulated time on, s (the replay still starts at 0).
    #[arg(long)]
    pub from: Option<f64>,
    /// Compare only messages up to this simulated time, s.
    #[arg(long)]
    pub to: Option<f64>,
    /// Print the verdict as JSON.
    #[arg(long)]
    pub json: bool,
    /// Replay into the real detector and controller processes over the
    /// transport, with the states' recorded inter-arrival times, and compare
    /// the latency with the recorded run's.
    #[arg(long)]
    pub at_recorded_speed: bool,
    /// With --at-recorded-speed: the transport (default: the recorded run's).
    #[arg(long, requires = "at_recorded_speed", value_parser = NamedFlag::<etcosim_ipc::TransportKind>::new())]
    pub transport: Option<etcosim_ipc::TransportKind>,
    /// With --at-recorded-speed: how the processes wait (default: the recorded run's).
    #[arg(long, requires = "at_recorded_speed", value_parser = NamedFlag::<etcosim_ipc::WaitStrategy>::new())]
    pub wait: Option<etcosim_ipc::WaitStrategy>,
}

/// Replays; exit 0 when everything agrees, 1 at the first difference.
pub fn run(args: ReplayArgs) -> CmdResult {
    let scenario_file = args.run_dir.join("scenario.toml");
    let scenario = Scenario::load(&scenario_file.to_string_lossy())
        .map_err(|e| bad_input(anyhow!("{}: {e}", scenario_file.display())))?;
    let files = read_run(&args.run_dir).map_err(bad_input)?;
    // A kill tears only the last frame; damage inside a file is refused.
    if let Some(f) = files.iter().find(|f| f.corrupt.is_some()) {
        let why = f.corrupt.as_deref().unwrap_or_default();
        return Err(bad_input(anyhow!("{}: {why}; not replayed", f.path.display())));
    }
    let window =
        Window { from: args.from.unwrap_or(f64::NEG_INFINITY), to: args.to.unwrap_or(f64::INFINITY) };
    if window.from > window.to {
        return Err(bad_input(anyhow!("--from ({}) is after --to ({})", window.from, window.to)));
    }
    if args.at_recorded_speed {
        let options = LiveOptions { transport: args.transport, wait: args.wait, connect_timeout: None };
        let live = replay_live(&args.run_dir, &scenario, &files, window, &options)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&live).map_err(|e| anyhow!(e))?);
        } else {
            print_live(&live);
        }
        return verdict(&live.verdict, args.json);
    }
    let v = replay(&scenario, &files, window);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| anyhow!(e))?);
    } else {
        print_counts(&v);
    }
    verdict(&v, args.json)
}

fn print_counts(v: &ReplayVerdict) {
    println!(
        "replayed {} states of {} incarnations: {} events, {} verdicts, {} control updates compared",
        v.states, v.incarnations, v.events, v.verdicts, v.updates
    );
    if v.torn_files > 0 {
        println!("{} recording(s) end in a torn record (a process was killed)", v.torn_files);
    }
}

fn print_live(live: &LiveVerdict) {
    println!(
        "replayed at recorded speed into the real detector and controller ({}, wait {}), run {} in {}",
        live.transport,
        live.wait,
        live.replay_run_id,
        live.replay_dir.display()
    );
    print_counts(&live.verdict);
    if let Some(note) = &live.note {
        println!("{note}");
    }
    let us = |ns: u64| ns as f64 / 1e3;
    let head = ["recorded p50", "p99", "replay p50", "p99"];
    println!("{:<24} {:>12} {:>9}   {:>10} {:>9}", "latency (µs)", head[0], head[1], head[2], head[3]);
    for h in &live.latency_ns {
        println!(
            "{:<24} {:>12.1} {:>9.1}   {:>10.1} {:>9.1}",
            h.hop,
            us(h.recorded.p50),
            us(h.recorded.p99),
            us(h.replayed.p50),
            us(h.replayed.p99)
        );
    }
    let s = &live.schedule;
    println!(
        "schedule: {} states, wake-up lateness p50 {:.1} µs, p99 {:.1} µs, {} overruns",
        s.states,
        us(s.lateness_ns.p50),
        us(s.lateness_ns.p99),
        s.overruns
    );
    if let (Some(l), Some(o)) = (&s.recorded_lateness_ns, s.recorded_overruns) {
        println!(
            "  (the recorded plant: wake-up lateness p50 {:.1} µs, p99 {:.1} µs, {o} overruns)",
            us(l.p50),
            us(l.p99)
        );
    }
}

/// Exit 0 when everything agrees; the first difference otherwise (exit 1).
fn verdict(v: &ReplayVerdict, json: bool) -> CmdResult {
    match &v.mismatch {
        None => {
            if !json {
                println!("all agree bit for bit");
            }
            Ok(())
        }
        Some(m) => {
            if !json {
                println!(
                    "first difference: {} (incarnation {}), {} at tick {} (t = {} s), {}:\n  recorded: {}\n  replayed: {}",
                    m.role, m.incarnation, m.channel, m.tick, m.t, m.what, m.recorded, m.replayed
                );
            }
            Err(Failure::RunFailed(anyhow!("the replay differs from the recording")))
        }
    }
}
