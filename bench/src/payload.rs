//! Part 4, `payload`: how latency scales with the payload, over iceoryx2,
//! Unix domain sockets and crossbeam channels.
//!
//! The same ping-pong as the hop part (blocking waits, both sides pinned to
//! the first CPU) with a state of 1, 2 and 8 floats and an opaque 64 KiB
//! payload, the latter twice ([`crate::probe`]):
//!
//! - `64k`: every hop writes the whole body in place and reads all of it in
//!   place with a checksum: with iceoryx2 the sender fills the shared-memory
//!   sample via `send_with` and the receiver reads it via `receive_with`;
//! - `64k-header`: every hop writes and reads only the header and one word,
//!   and sends with `send_reusing` (the slot is not cleared first): the
//!   transfer alone, where zero copy should stay flat while the copying
//!   transports grow with the size (two copies through the kernel for Unix
//!   sockets, one into and one out of the channel for crossbeam).
//!
//! `send_with` clears the slot to `T::default()` before the sender fills
//! it (for 64 KiB a memset); the send stamp is taken inside the fill, so
//! that clearing is part of the round trip but not of the one-way time.
//!
//! Beside the rows, the **work floor** of each payload is measured in one
//! thread with no transport at all: write the body, read and check it —
//! what every one-way sample contains whatever the transport. A zero-copy
//! transport can remove the copies, never this.

use std::fmt::Write;

use etcosim_ipc::clock::now_ns;
use etcosim_runtime::latency::LatencyHistogram;
use serde_json::json;

use crate::cli::Plan;
use crate::hop::run_id;
use crate::machine::Machine;
use crate::output::progress;
use crate::pingpong::{PingPongSpec, Wait, measure_rows, place_thread};
use crate::probe::{PayloadKind, Probe};
use crate::results::{BenchTransport, Part, Placement, Row};
use crate::tables;

/// Where and how the two sides of a payload ping-pong run.
#[derive(Clone, Copy, Debug)]
pub struct Configuration {
    /// Same core or split cores.
    pub placement: Placement,
    /// How both sides wait.
    pub wait: Wait,
    /// The pinger's and the echo's CPU; `None` when this process cannot run
    /// it (split cores with one allowed CPU).
    pub cpus: Option<(usize, usize)>,
}

/// The two configurations of the payload part: same core with blocking
/// waits (every hop pays a wake-up and a context switch, as in the loop),
/// and split cores with busy polling (no wake-up: what remains is the
/// transport's own cost, where a copy shows most).
pub fn configurations(plan: &Plan, machine: &Machine) -> [Configuration; 2] {
    let (cpu_a, cpu_b) = machine.cpu_pair();
    [
        Configuration { placement: Placement::SameCore, wait: Wait::Block, cpus: Some((cpu_a, cpu_a)) },
        Configuration {
            placement: Placement::SplitCores,
            wait: Wait::BusyPoll { bound_ns: plan.busy_poll_bound_ns },
            cpus: cpu_b.map(|b| (cpu_a, b)),
        },
    ]
}

/// Runs every payload row: configurations × sizes × transports, two rows
/// (one way, round trip) each.
pub fn run(plan: &Plan, machine: &Machine) -> Vec<Row> {
    let configs = configurations(plan, machine);
    let runnable = configs.iter().filter(|c| c.cpus.is_some()).count();
    let bar = progress((runnable * PayloadKind::SCALING.len() * plan.transports.len()) as u64, "payload");
    let mut rows = Vec::new();
    for Configuration { placement, wait, cpus } in configs {
        let Some((cpu_a, cpu_b)) = cpus else { continue };
        for payload in PayloadKind::SCALING {
            // Measured just before the rows it is compared with, on the pinger's
            // CPU, so it sees the same host: this VM's memory bandwidth drifts.
            let floor = pinned_work_floor(payload, plan.round_trips.min(20_000), cpu_a);
            for transport in plan.transports.iter().copied() {
                if etcosim_ipc::shutdown::shutdown_requested() {
                    return rows;
                }
                bar.set_message(format!("{} {} {}", transport.name(), payload.label(), placement.name()));
                let spec = PingPongSpec {
                    transport,
                    payload,
                    wait,
                    placement,
                    cpu_a,
                    cpu_b,
                    round_trips: plan.round_trips,
                    warmup: plan.warmup,
                    max_ns: (plan.row_time_s * 1e9) as u64,
                    run_id: run_id("payload", transport),
                    pace_hz: None,
                };
                for mut r in measure_rows(Part::Payload, &spec) {
                    r.extra.insert("work_floor_ns".into(), json!(floor.summary()));
                    rows.push(r);
                }
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    rows
}

/// [`work_floor`] of `payload` in a thread pinned to `cpu`.
fn pinned_work_floor(payload: PayloadKind, n: u64, cpu: usize) -> LatencyHistogram {
    std::thread::scope(|s| {
        s.spawn(|| {
            if let Err(e) = place_thread(Some(cpu), "work-floor thread") {
                eprintln!("warning: measuring the work floor unpinned: {e:#}");
            }
            crate::with_payload!(payload, P => work_floor::<P>(n))
        })
        .join()
        .unwrap_or_else(|_| LatencyHistogram::new())
    })
}

/// The work floor of payload `P`: `n` times write the body, read and check
/// it, in this thread, no transport; ns per time. Like a one-way sample it
/// starts after the slot was cleared (and leaves the clearing out).
pub fn work_floor<P: Probe>(n: u64) -> LatencyHistogram {
    let mut hist = LatencyHistogram::new();
    let mut slot: Box<P> = Box::default();
    for i in 0..n.max(1) {
        let t0 = now_ns();
        slot.write_body(i);
        let ok = std::hint::black_box(&*slot).check_body();
        let t1 = now_ns();
        std::hint::black_box(ok);
        hist.record(t1 - t0);
    }
    hist
}

/// The payload tables: per configuration, size × transport, one way then round trip.
pub fn print(out: &mut String, rows: &[Row], machine: &Machine, plan: &Plan) {
    tables::heading(
        out,
        "payload: ping-pong of growing payloads, written and read whole in place on every hop \
         (64k-header: only its header and one word)",
        &[
            machine.describe(),
            "placements: same core with blocking waits (ppoll until data; crossbeam: its recv_timeout), \
             and split cores with busy polling (no wake-up, the transport alone) · scheduler: SCHED_OTHER, \
             timer slack 1 ns"
                .to_string(),
            format!(
                "{} recorded round trips per row after {} unrecorded (time cap {:.1} s); values in µs; \
                 one_way includes writing and checksumming the body (not clearing the slot)",
                plan.round_trips, plan.warmup, plan.row_time_s
            ),
        ],
    );
    for Configuration { placement, wait, cpus } in configurations(plan, machine) {
        let where_ = match cpus {
            Some((a, b)) if a == b => format!("same core (CPU {a})"),
            Some((a, b)) => format!("split cores (CPUs {a} and {b})"),
            None => placement.name().to_string(),
        };
        for metric in ["one_way", "round_trip"] {
            let mut group: Vec<&Row> = rows
                .iter()
                .filter(|r| r.metric == metric && r.placement == placement && r.wait == wait.name())
                .collect();
            group.sort_by(|x, y| {
                (x.payload_bytes, &x.payload, x.transport).cmp(&(y.payload_bytes, &y.payload, y.transport))
            });
            if group.is_empty() {
                continue;
            }
            let _ = writeln!(out);
            let _ = writeln!(
                out,
                "-- {metric} · {} · {where_} · SCHED_OTHER · wait: {}",
                machine.short(),
                wait.describe()
            );
            let label = |r: &Row| format!("{} ({} B)", r.payload, r.payload_bytes);
            tables::latency_table(out, "payload", &group, &label);
            tables::notes(out, &group, &label);
        }
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "-- work floor per one-way sample: write + read/check the body in one thread, no transport"
    );
    for Configuration { placement, wait, .. } in configurations(plan, machine) {
        let mut seen = Vec::new();
        for r in
            rows.iter().filter(|r| r.metric == "one_way" && r.placement == placement && r.wait == wait.name())
        {
            if seen.contains(&&r.payload) {
                continue;
            }
            seen.push(&r.payload);
            let Some(f) = r.extra.get("work_floor_ns") else { continue };
            let g = |k: &str| f[k].as_u64().unwrap_or(0);
            // One-way p50 above the floor, per transport: what the transport itself costs.
            let above: Vec<String> = BenchTransport::ALL
                .iter()
                .filter_map(|t| {
                    let x = rows.iter().find(|x| {
                        x.metric == r.metric
                            && x.transport == *t
                            && x.payload == r.payload
                            && x.placement == placement
                            && x.wait == r.wait
                    })?;
                    let p50 = x.summary().p50;
                    (p50 > 0).then(|| format!("{} {}", t.name(), tables::us(p50.saturating_sub(g("p50")))))
                })
                .collect();
            let _ = writeln!(
                out,
                "{:<12} {:<38} p50 {:>6} µs  p99 {:>6} µs  max {:>7} µs · one-way p50 above it: {} µs",
                placement.name(),
                format!("{} ({} B)", r.payload, r.payload_bytes),
                tables::us(g("p50")),
                tables::us(g("p99")),
                tables::us(g("max")),
                above.join(", ")
            );
        }
    }
}
