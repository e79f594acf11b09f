//! The command line: `bench all|hop|loop|payload [OPTIONS]`, and the plan
//! (sample counts, durations, rates) the options resolve to.
//!
//! Defaults are the full run (100k round trips per ping-pong row, 10 s per
//! loop run, four rates, plus SCHED_FIFO and unpinned loop variants);
//! `--quick` is the CI run (2k round trips, 1 s loops at 1 and 10 kHz, no
//! variants), under a minute on the project's 2-vCPU VM. Explicit options
//! override either.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use etcosim_ipc::wait::MAX_SPIN_NS;
use etcosim_runtime::config::ProcessArgs;
use etcosim_runtime::duration::{Seconds, parse_duration};
use serde::Serialize;

use crate::probe::PayloadKind;

/// Latency benchmarks of etcosim: iceoryx2 against Unix sockets and crossbeam channels.
#[derive(Parser, Debug)]
#[command(
    name = "bench",
    version,
    about = "Latency benchmarks of etcosim: iceoryx2 hops, the three-process loop and payload scaling, \
             each against Unix domain sockets and in-process crossbeam channels.",
    arg_required_else_help = true
)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The sub-commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run every part (hop, loop, payload) and write the results folder.
    All(Options),
    /// Two-process ping-pong of a StateSample: each wait strategy × placement × transport, then paced at 1 kHz.
    Hop(Options),
    /// The real plant/detector/controller processes at several rates, two rules, three transports.
    Loop(Options),
    /// Ping-pong of 1, 2, 8 floats and a 64 KiB payload (written whole; header only) over each transport.
    Payload(Options),
    /// Internal: the echo side of a ping-pong (the benchmark re-executes itself with this).
    #[command(name = "__echo", hide = true)]
    Echo(EchoArgs),
    /// Internal: the loop as three threads over crossbeam channels, in a process of its own.
    #[command(name = "__crossbeam-loop", hide = true)]
    CrossbeamLoop(CrossbeamLoopArgs),
}

/// Options of every part.
#[derive(Args, Debug, Clone)]
pub struct Options {
    /// CI mode: fewer samples, rates 1 and 10 kHz only, 1 s loops, no variants (under a minute).
    #[arg(long)]
    pub quick: bool,
    /// Output folder.
    #[arg(long, default_value = "bench-results")]
    pub out: PathBuf,
    /// Print summary.json on stdout instead of the tables (which still go to tables.txt).
    #[arg(long)]
    pub json: bool,
    /// Recorded round trips per ping-pong row [default: 100000; --quick 2000].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
    pub round_trips: Option<u64>,
    /// Time cap per ping-pong row [default: 10s; --quick 0.5s].
    #[arg(long, value_parser = parse_duration)]
    pub row_time: Option<Seconds>,
    /// Time cap of the rows that spin with both sides on one CPU [default: 3s; --quick 0.3s].
    #[arg(long, value_parser = parse_duration)]
    pub spin_row_time: Option<Seconds>,
    /// Length of each headline loop run [default: 10s; --quick 1s].
    #[arg(long, value_parser = parse_duration)]
    pub loop_duration: Option<Seconds>,
    /// Length of each loop variant run (SCHED_FIFO, unpinned) [default: 5s].
    #[arg(long, value_parser = parse_duration)]
    pub variant_duration: Option<Seconds>,
    /// Length of the predictive runs under the paper's rule at 1 kHz, the
    /// rows whose p99 has a target: an event comes every ~250 ms, so a 10 s
    /// run holds 40 and its p99 is its largest, the cold first event
    /// [default: 60s, 240 events; --quick: the loop duration].
    #[arg(long, value_parser = parse_duration)]
    pub paper_duration: Option<Seconds>,
    /// Loop tick rates in Hz, comma-separated [default: 1000,5000,10000,20000; --quick 1000,10000].
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub rates: Option<Vec<u32>>,
    /// Skip the loop variants (SCHED_FIFO via --rt-priority, unpinned, core kept awake); --quick implies it.
    #[arg(long)]
    pub no_variants: bool,
    /// SCHED_FIFO priority base of the loop variant (plant N, detector N+1, controller N+2).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(i32).range(1..=97))]
    pub rt_priority: i32,
    /// Spin time of spin-then-block in ns.
    #[arg(long, default_value_t = etcosim_ipc::wait::DEFAULT_SPIN_NS,
          value_parser = clap::value_parser!(u64).range(1..=MAX_SPIN_NS))]
    pub spin_ns: u64,
    /// Longest poll phase of busy-poll before it blocks (e.g. 1ms).
    #[arg(long, value_parser = parse_duration, default_value = "1ms")]
    pub busy_poll_bound: Seconds,
    /// Do not draw plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Keep the loop runs' folders (trajectories, events, reports) under OUT/runs/.
    #[arg(long)]
    pub keep_runs: bool,
    /// Transports to measure, comma-separated: iceoryx2, uds, crossbeam, zenoh [default: all four].
    #[arg(long, value_delimiter = ',', value_parser = |v: &str| crate::results::BenchTransport::parse(v))]
    pub transport: Option<Vec<crate::results::BenchTransport>>,
}

/// Arguments of the hidden `__echo` child.
#[derive(Args, Debug, Clone)]
pub struct EchoArgs {
    /// iceoryx2, uds or zenoh.
    #[arg(long)]
    pub transport: String,
    /// zenoh: the loopback TCP port to listen on (the pinger connects to it).
    #[arg(long)]
    pub zenoh_port: Option<u16>,
    /// Which payload.
    #[arg(long, value_enum)]
    pub payload: PayloadKind,
    /// The run id naming the channels.
    #[arg(long)]
    pub run_id: String,
    /// block, spin:<ns> or busy:<ns>.
    #[arg(long)]
    pub wait: String,
    /// CPU to pin to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// The benchmark's pid: die with it.
    #[arg(long)]
    pub parent_pid: Option<u32>,
}

/// Arguments of the hidden `__crossbeam-loop` child: a process's arguments
/// (with `--transport in-process`), shared by its three threads.
#[derive(Args, Debug, Clone)]
pub struct CrossbeamLoopArgs {
    /// The arguments every process of the loop takes.
    #[command(flatten)]
    pub process: ProcessArgs,
}

/// What the options resolve to.
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    /// `--quick` was given.
    pub quick: bool,
    /// Recorded round trips per ping-pong row.
    pub round_trips: u64,
    /// Unrecorded round trips before them.
    pub warmup: u64,
    /// Time cap per ping-pong row, s.
    pub row_time_s: f64,
    /// Time cap of same-core spinning rows, s.
    pub spin_row_time_s: f64,
    /// Spin time of spin-then-block, ns.
    pub spin_ns: u64,
    /// Longest busy-poll phase, ns.
    pub busy_poll_bound_ns: u64,
    /// Headline loop runs, s.
    pub loop_duration_s: f64,
    /// Loop variant runs, s.
    pub variant_duration_s: f64,
    /// The predictive runs under the paper's rule at 1 kHz, s.
    pub paper_duration_s: f64,
    /// Loop rates, Hz.
    pub rates: Vec<u32>,
    /// Whether the loop variants run.
    pub variants: bool,
    /// SCHED_FIFO base priority of the variant.
    pub rt_priority: i32,
    /// Bare-timer baseline per rate, s.
    pub timer_duration_s: f64,
    /// Whether to draw plots.
    pub plots: bool,
    /// Whether to keep the loop run folders.
    pub keep_runs: bool,
    /// The CPU of same-core placements (the first this process may use).
    pub first_cpu: usize,
    /// The transports measured, in table order.
    pub transports: Vec<crate::results::BenchTransport>,
}

impl Plan {
    /// Resolves the options (the `--quick` defaults, then explicit values).
    pub fn from_options(o: &Options) -> Self {
        let q = o.quick;
        let round_trips = o.round_trips.unwrap_or(if q { 2_000 } else { 100_000 });
        Plan {
            quick: q,
            round_trips,
            warmup: if q { 200 } else { 1_000 }.min(round_trips.max(10)),
            row_time_s: o.row_time.map_or(if q { 0.5 } else { 10.0 }, |s| s.0),
            spin_row_time_s: o.spin_row_time.map_or(if q { 0.3 } else { 3.0 }, |s| s.0),
            spin_ns: o.spin_ns,
            busy_poll_bound_ns: ((o.busy_poll_bound.0 * 1e9).round() as u64).max(1),
            loop_duration_s: o.loop_duration.map_or(if q { 1.0 } else { 10.0 }, |s| s.0),
            variant_duration_s: o.variant_duration.map_or(if q { 1.0 } else { 5.0 }, |s| s.0),
            paper_duration_s: o
                .paper_duration
                .map_or_else(|| if q { o.loop_duration.map_or(1.0, |s| s.0) } else { 60.0 }, |s| s.0),
            rates: o
                .rates
                .clone()
                .unwrap_or_else(|| if q { vec![1000, 10_000] } else { vec![1000, 5000, 10_000, 20_000] }),
            variants: !q && !o.no_variants,
            rt_priority: o.rt_priority,
            timer_duration_s: if q { 0.3 } else { 2.0 },
            plots: !o.no_plots,
            keep_runs: o.keep_runs,
            first_cpu: etcosim_ipc::rt::current_affinity().ok().and_then(|c| c.first().copied()).unwrap_or(0),
            transports: {
                let picked =
                    o.transport.clone().unwrap_or_else(|| crate::results::BenchTransport::ALL.to_vec());
                crate::results::BenchTransport::ALL.into_iter().filter(|t| picked.contains(t)).collect()
            },
        }
    }

    /// The rates the loop variants run at: 1 kHz and 10 kHz where planned, else the first rate.
    pub fn variant_rates(&self) -> Vec<u32> {
        let v: Vec<u32> = self.rates.iter().copied().filter(|r| *r == 1000 || *r == 10_000).collect();
        if v.is_empty() { self.rates.iter().take(1).copied().collect() } else { v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("bench").chain(args.iter().copied()))
    }

    #[test]
    fn quick_and_explicit_options_resolve() {
        let Command::All(o) = parse(&["all", "--quick"]).unwrap().command else { panic!() };
        let p = Plan::from_options(&o);
        assert!(p.quick && !p.variants);
        assert_eq!(p.rates, vec![1000, 10_000]);
        assert_eq!(p.round_trips, 2000);
        let Command::Loop(o) =
            parse(&["loop", "--rates", "2000,4000", "--loop-duration", "2s"]).unwrap().command
        else {
            panic!()
        };
        let p = Plan::from_options(&o);
        assert_eq!(p.rates, vec![2000, 4000]);
        assert_eq!(p.loop_duration_s, 2.0);
        assert_eq!(p.paper_duration_s, 60.0);
        assert_eq!(p.variant_rates(), vec![2000]);
        assert!(p.variants);
    }

    #[test]
    fn bad_arguments_are_clap_errors() {
        for bad in [
            vec!["all", "--rates", "0"],
            vec!["all", "--rates", "x"],
            vec!["hop", "--round-trips", "0"],
            vec!["loop", "--loop-duration", "-1s"],
            vec!["all", "--spin-ns", "0"],
            vec!["all", "--rt-priority", "99"],
            vec!["nothing"],
        ] {
            let e = parse(&bad).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad:?}: {e}");
        }
    }
}
