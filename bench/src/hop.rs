//! Part 1, `hop`: one hop of the loop, as a two-process ping-pong of the
//! plant's real `StateSample` (288 bytes) over iceoryx2, for every wait
//! strategy and placement, with the same ping-pong over Unix domain sockets
//! (two processes) and crossbeam channels (two threads) beside it.
//!
//! Placements: **same core** pins pinger and echo to the first CPU;
//! **split cores** pins the pinger to the first and the echo to the second.
//! Wait strategies: **block** (ppoll until data), **spin-then-block** (poll
//! `spin_ns`, 50 µs by default, then block), **busy-poll** (poll, bounded by
//! a per-wait deadline, 1 ms by default, then block).
//!
//! Spinning with both sides on the *same* core starves the side that must
//! answer: the spinner holds the only CPU its peer needs (see
//! `iceoryx2-notes.md`). Those rows are legitimate — they show why the loop
//! blocks — but each spin is bounded and the rows are time-capped
//! (`--spin-row-time`, 3 s by default) so the run stays short. See
//! [`crate::pingpong`] for how one way and round trip are stamped.
//!
//! All those rows ping back to back. The **paced** rows at the end ping once
//! per tick of a 1 kHz grid (same core, blocking), so each round trip starts
//! from an idle core with cold caches, as every hop of the loop does; their
//! one way is also split by direction (the ping wakes an idle echo).

use std::fmt::Write;

use etcosim_ipc::RunId;

use crate::cli::Plan;
use crate::machine::Machine;
use crate::output::progress;
use crate::pingpong::{PingPongSpec, Wait, measure_rows};
use crate::probe::PayloadKind;
use crate::results::{BenchTransport, Part, Placement, Row};
use crate::tables;

/// The wait strategies of the hop part, as the plan sets them.
pub fn waits(plan: &Plan) -> [Wait; 3] {
    [
        Wait::Block,
        Wait::SpinThenBlock { spin_ns: plan.spin_ns },
        Wait::BusyPoll { bound_ns: plan.busy_poll_bound_ns },
    ]
}

/// Runs every hop row: placements × waits × transports, two rows (one way, round trip) each.
pub fn run(plan: &Plan, machine: &Machine) -> Vec<Row> {
    let (cpu_a, cpu_b) = machine.cpu_pair();
    let placements = [Placement::SameCore, Placement::SplitCores];
    let total = ((placements.len() * 3 + 1) * plan.transports.len()) as u64;
    let bar = progress(total, "hop");
    let mut rows = Vec::new();
    for placement in placements {
        for wait in waits(plan) {
            for transport in plan.transports.iter().copied() {
                if etcosim_ipc::shutdown::shutdown_requested() {
                    return rows;
                }
                bar.set_message(format!("{} {} {}", transport.name(), wait.slug(), placement.name()));
                let spins = !matches!(wait, Wait::Block);
                let max_s = if spins && placement == Placement::SameCore {
                    plan.spin_row_time_s
                } else {
                    plan.row_time_s
                };
                let Some(cpu_b) = cpu_b.or((placement == Placement::SameCore).then_some(cpu_a)) else {
                    for metric in ["one_way", "round_trip"] {
                        let mut r = Row::new(
                            Part::Hop,
                            metric,
                            transport,
                            wait.name(),
                            placement,
                            "SCHED_OTHER",
                            PayloadKind::State.label(),
                            PayloadKind::State.bytes() as u64,
                        );
                        r.extra.insert("wait_slug".into(), serde_json::json!(wait.slug()));
                        r.error = Some("split cores need two CPUs; this process may use one".into());
                        r.extra.insert("skipped".into(), serde_json::json!(true));
                        rows.push(r);
                    }
                    bar.inc(1);
                    continue;
                };
                let spec = PingPongSpec {
                    transport,
                    payload: PayloadKind::State,
                    wait,
                    placement,
                    cpu_a,
                    cpu_b,
                    round_trips: plan.round_trips,
                    warmup: plan.warmup,
                    max_ns: (max_s * 1e9) as u64,
                    run_id: run_id("hop", transport),
                    pace_hz: None,
                };
                let mut pair = measure_rows(Part::Hop, &spec);
                if spins && placement == Placement::SameCore {
                    pair[1].notes.push(
                        "both sides poll on the one CPU they share: the poller holds the CPU its peer needs \
                         to answer, so each reply waits for a poll bound or a time slice (bounded, time-capped)"
                            .into(),
                    );
                }
                rows.extend(pair);
                bar.inc(1);
            }
        }
    }
    // Paced: one ping per tick of a PACED_HZ grid, same core, blocking, as the
    // loop's hops run. Back to back, every hop finds caches and TLB warm
    // and the CPU awake; paced, each starts after a millisecond of idle.
    for transport in plan.transports.iter().copied() {
        if etcosim_ipc::shutdown::shutdown_requested() {
            return rows;
        }
        bar.set_message(format!("{} block same-core paced {PACED_HZ} Hz", transport.name()));
        let spec = PingPongSpec {
            transport,
            payload: PayloadKind::State,
            wait: Wait::Block,
            placement: Placement::SameCore,
            cpu_a,
            cpu_b: cpu_a,
            round_trips: plan.round_trips,
            warmup: plan.warmup.min(u64::from(PACED_HZ) / 10),
            max_ns: (plan.row_time_s * 1e9) as u64,
            run_id: run_id("hop", transport),
            pace_hz: Some(PACED_HZ),
        };
        rows.extend(measure_rows(Part::Hop, &spec));
        bar.inc(1);
    }
    bar.finish_and_clear();
    rows
}

/// Rate of the paced hop rows, Hz: the loop's default tick rate.
pub const PACED_HZ: u32 = 1000;

/// A fresh run id for one ping-pong row.
pub fn run_id(part: &str, t: BenchTransport) -> RunId {
    RunId::unique(&format!("bench-{part}-{}", t.short()))
        .unwrap_or_else(|_| RunId::new("bench-fallback").expect("a valid literal run id"))
}

/// The hop tables: one per placement × wait strategy.
pub fn print(out: &mut String, rows: &[Row], machine: &Machine, plan: &Plan) {
    let (a, b) = machine.cpu_pair();
    tables::heading(
        out,
        "hop: StateSample (288 B) ping-pong, two processes (crossbeam: two threads of one process)",
        &[
            machine.describe(),
            format!(
                "{} recorded round trips per row after {} unrecorded (time cap {:.1} s; same-core spinning rows {:.1} s); \
                 back to back; values in µs",
                plan.round_trips, plan.warmup, plan.row_time_s, plan.spin_row_time_s
            ),
            "one_way: send stamp (before writing in place) → receive stamp (after reading in place), both \
             directions, CLOCK_MONOTONIC carried in the payload; round_trip: the pinger's t3 − t0"
                .into(),
            "ratios: iceoryx2 / baseline (below 1×: iceoryx2 faster); cpu%: both sides' CPU time / wall time; \
             other%: CPU used by everything else on the machine meanwhile (% of one core)"
                .into(),
            "crossbeam's blocking receive (recv_timeout) spins and yields briefly before it parks, so its \
             \"block\" rows never pay a kernel wake-up when the answer is quick"
                .into(),
        ],
    );
    for placement in [Placement::SameCore, Placement::SplitCores] {
        for wait in waits(plan) {
            let group: Vec<&Row> = rows
                .iter()
                .filter(|r| {
                    r.placement == placement
                        && r.rate_hz.is_none()
                        && r.extra.get("wait_slug").and_then(|v| v.as_str()) == Some(&wait.slug())
                })
                .collect();
            if group.is_empty() {
                continue;
            }
            let pin = match placement {
                Placement::SameCore => format!("same core (pinger and echo pinned to CPU {a})"),
                _ => format!(
                    "split cores (pinger on CPU {a}, echo on CPU {})",
                    b.map_or("–".into(), |c| c.to_string())
                ),
            };
            let _ = writeln!(out);
            let _ = writeln!(out, "-- {} · placement: {pin}", machine.short());
            let _ = writeln!(out, "   scheduler: SCHED_OTHER, timer slack 1 ns · wait: {}", wait.describe());
            let mut sorted = group.clone();
            sorted.sort_by_key(|r| (r.metric.clone(), r.transport));
            tables::latency_table(out, "metric", &sorted, &|r| r.metric.clone());
            tables::notes(out, &sorted, &|r| r.metric.clone());
        }
    }
    let mut paced: Vec<&Row> = rows.iter().filter(|r| r.rate_hz.is_some()).collect();
    if !paced.is_empty() {
        paced.sort_by_key(|r| (r.metric.clone(), r.transport));
        let _ = writeln!(out);
        let _ = writeln!(
            out,
            "-- {} · placement: same core (pinger and echo pinned to CPU {a}) · paced: one ping per tick at {PACED_HZ} Hz",
            machine.short()
        );
        let _ = writeln!(
            out,
            "   scheduler: SCHED_OTHER, timer slack 1 ns · wait: {} · each hop starts from an idle core, as in the loop",
            Wait::Block.describe()
        );
        tables::latency_table(out, "metric", &paced, &|r| r.metric.clone());
        tables::notes(out, &paced, &|r| r.metric.clone());
        let _ = writeln!(
            out,
            "   one_way by direction (ping: the pinger woke from its timer, the echo from ≈1 ms of idle; pong: both just ran)"
        );
        for r in paced.iter().filter(|r| r.metric == "one_way") {
            let p = |k: &str, q: &str| r.extra.get(k).and_then(|v| v[q].as_u64()).unwrap_or(0);
            let _ = writeln!(
                out,
                "   {:<10} ping p50 {:>6} µs  p99 {:>6} µs · pong p50 {:>6} µs  p99 {:>6} µs",
                r.transport.name(),
                tables::us(p("forward_ns", "p50")),
                tables::us(p("forward_ns", "p99")),
                tables::us(p("back_ns", "p50")),
                tables::us(p("back_ns", "p99"))
            );
        }
    }
}
