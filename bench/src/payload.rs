//! Part 4, `payload`: how latency scales with the payload, over iceoryx2,
//! Unix domain sockets and crossbeam channels.
//!
//! The same ping-pong as the hop part (blocking waits, both sides pinned to
//! the first CPU) with a state of 1, 2 and 8 floats and an opaque 64 KiB
//! payload. Every hop writes the whole body in place and reads all of it in
//! place with a checksum ([`crate::probe`]): with iceoryx2 the sender fills
//! the shared-memory sample via `send_with` and the receiver reads it via
//! `receive_with`, so zero copy should stay nearly flat where the copying
//! transports grow with the size (two copies through the kernel for Unix
//! sockets, one into and one out of the channel for crossbeam).
//!
//! One cost is common to all three transports and included: the IPC layer
//! initialises each outgoing message to `T::default()` before the caller
//! fills it (for 64 KiB, an extra memset per send).
//!
//! Beside the rows, the **work floor** of each payload is measured in one
//! thread with no transport at all: default-initialise, write the body,
//! read and checksum it — what every one-way sample contains whatever the
//! transport. A zero-copy transport can remove the copies, never this.

use std::fmt::Write;

use etcosim_ipc::clock::now_ns;
use etcosim_runtime::latency::LatencyHistogram;
use serde_json::json;

use crate::cli::Plan;
use crate::hop::run_id;
use crate::machine::Machine;
use crate::output::progress;
use crate::pingpong::{PingPongSpec, Wait, measure_rows};
use crate::probe::{PayloadKind, Probe};
use crate::results::{BenchTransport, Part, Placement, Row};
use crate::tables;

/// Runs every payload row: sizes × transports, two rows (one way, round trip) each.
pub fn run(plan: &Plan, machine: &Machine) -> Vec<Row> {
    let (cpu_a, _) = machine.cpu_pair();
    let bar = progress((PayloadKind::SCALING.len() * BenchTransport::ALL.len()) as u64, "payload");
    let mut rows = Vec::new();
    for payload in PayloadKind::SCALING {
        let floor = crate::with_payload!(payload, P => work_floor::<P>(plan.round_trips.min(20_000)));
        for transport in BenchTransport::ALL {
            if etcosim_ipc::shutdown::shutdown_requested() {
                return rows;
            }
            bar.set_message(format!("{} {}", transport.name(), payload.label()));
            let spec = PingPongSpec {
                transport,
                payload,
                wait: Wait::Block,
                placement: Placement::SameCore,
                cpu_a,
                cpu_b: cpu_a,
                round_trips: plan.round_trips,
                warmup: plan.warmup,
                max_ns: (plan.row_time_s * 1e9) as u64,
                run_id: run_id("payload", transport),
            };
            for mut r in measure_rows(Part::Payload, &spec) {
                r.extra.insert("work_floor_ns".into(), json!(floor.summary()));
                rows.push(r);
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    rows
}

/// The work floor of payload `P`: `n` times default-initialise, write the
/// body, read and check it, in this thread, no transport; ns per time.
pub fn work_floor<P: Probe>(n: u64) -> LatencyHistogram {
    let mut hist = LatencyHistogram::new();
    let mut slot: Box<P> = Box::default();
    for i in 0..n.max(1) {
        let t0 = now_ns();
        *slot = P::default();
        slot.write_body(i);
        let ok = std::hint::black_box(&*slot).check_body();
        let t1 = now_ns();
        std::hint::black_box(ok);
        hist.record(t1 - t0);
    }
    hist
}

/// The payload table: size × transport, one way then round trip.
pub fn print(out: &mut String, rows: &[Row], machine: &Machine, plan: &Plan) {
    let (a, _) = machine.cpu_pair();
    tables::heading(
        out,
        "payload: ping-pong of growing payloads, written and read whole in place on every hop",
        &[
            machine.describe(),
            format!(
                "placement: same core (both sides pinned to CPU {a}) · scheduler: SCHED_OTHER, timer slack 1 ns · \
                 wait: block (ppoll until data; crossbeam: its recv_timeout)"
            ),
            format!(
                "{} recorded round trips per row after {} unrecorded (time cap {:.1} s); values in µs; \
                 one_way includes writing and checksumming the whole body",
                plan.round_trips, plan.warmup, plan.row_time_s
            ),
        ],
    );
    for metric in ["one_way", "round_trip"] {
        let mut group: Vec<&Row> = rows.iter().filter(|r| r.metric == metric).collect();
        group.sort_by_key(|r| (r.payload_bytes, r.transport));
        if group.is_empty() {
            continue;
        }
        let _ = writeln!(out);
        let _ = writeln!(
            out,
            "-- {metric} · {} · same core (CPU {a}) · SCHED_OTHER · wait: block",
            machine.short()
        );
        let label = |r: &Row| format!("{} ({} B)", r.payload, r.payload_bytes);
        tables::latency_table(out, "payload", &group, &label);
        tables::notes(out, &group, &label);
    }
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "-- work floor per one-way sample: default-initialise + write + read/checksum the message in one thread, no transport"
    );
    let mut seen = Vec::new();
    for r in rows.iter().filter(|r| r.metric == "one_way") {
        if seen.contains(&r.payload_bytes) {
            continue;
        }
        seen.push(r.payload_bytes);
        if let Some(f) = r.extra.get("work_floor_ns") {
            let g = |k: &str| f[k].as_u64().unwrap_or(0);
            // One-way p50 above the floor, per transport: what the transport itself costs.
            let above: Vec<String> = BenchTransport::ALL
                .iter()
                .filter_map(|t| {
                    let x = rows.iter().find(|x| {
                        x.metric == "one_way" && x.transport == *t && x.payload_bytes == r.payload_bytes
                    })?;
                    let p50 = x.summary().p50;
                    (p50 > 0).then(|| format!("{} {}", t.name(), tables::us(p50.saturating_sub(g("p50")))))
                })
                .collect();
            let _ = writeln!(
                out,
                "{:<26} p50 {:>6} µs  p99 {:>6} µs  max {:>7} µs · one-way p50 above it: {} µs",
                format!("{} ({} B)", r.payload, r.payload_bytes),
                tables::us(g("p50")),
                tables::us(g("p99")),
                tables::us(g("max")),
                above.join(", ")
            );
        }
    }
}
