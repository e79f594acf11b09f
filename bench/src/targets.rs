//! The targets, checked against the rows that were measured.
//!
//! Nothing here tunes anything: each target names the row it reads and
//! says met, missed (by how much) or not measured. Lines marked
//! "reference" are the same target applied to a variant, for context.

use std::fmt::Write;

use serde::Serialize;
use serde_json::Value;

use crate::probe::PayloadKind;
use crate::results::{BenchTransport, Part, Placement, Row};
use crate::tables::us;

/// One target and its verdict.
#[derive(Clone, Debug, Serialize)]
pub struct Target {
    /// What is asked, e.g. "iceoryx2 hop, block, same core: one-way p50 ≤ 5 µs".
    pub target: String,
    /// What was measured, e.g. "3.9 µs".
    pub measured: String,
    /// `Some(true)` met, `Some(false)` missed, `None` not measured.
    pub met: Option<bool>,
    /// The id of the row it was read from.
    pub row: Option<String>,
}

fn find(rows: &[Row], f: impl Fn(&Row) -> bool) -> Option<&Row> {
    rows.iter().find(|r| f(r) && !r.hist.is_empty())
}

fn hop<'a>(rows: &'a [Row], wait: &str, placement: Placement) -> Option<&'a Row> {
    find(rows, |r| {
        r.part == Part::Hop
            && r.transport == BenchTransport::Iceoryx2
            && r.metric == "one_way"
            && r.wait == wait
            && r.placement == placement
            && r.rate_hz.is_none()
    })
}

fn loop_row<'a>(rows: &'a [Row], rule: &str, rate: u32, sched: &str) -> Option<&'a Row> {
    find(rows, |r| {
        r.part == Part::Loop
            && r.transport == BenchTransport::Iceoryx2
            && r.metric == "loop"
            && r.rule.as_deref() == Some(rule)
            && r.rate_hz == Some(rate)
            && r.placement == Placement::SameCore
            && r.wait == "block"
            && r.extra.get("sched_slug").and_then(Value::as_str) == Some(sched)
    })
}

/// An iceoryx2 loop row of any wait strategy and placement.
fn loop_row_of<'a>(
    rows: &'a [Row],
    metric: &str,
    rule: &str,
    rate: u32,
    sched: &str,
    wait: &str,
    placement: Placement,
) -> Option<&'a Row> {
    find(rows, |r| {
        r.part == Part::Loop
            && r.transport == BenchTransport::Iceoryx2
            && r.metric == metric
            && r.rule.as_deref() == Some(rule)
            && r.rate_hz == Some(rate)
            && r.placement == placement
            && r.wait == wait
            && r.extra.get("sched_slug").and_then(Value::as_str) == Some(sched)
    })
}

/// Issue 15's targets: the rare-event ratio, the loop against its hops,
/// and the predictive wait's latency, CPU and high rates.
fn rare_event_targets(rows: &[Row], out: &mut Vec<Target>) {
    for (wait, placement, sched, reference) in [
        ("block", Placement::SameCore, "other", ""),
        ("block", Placement::SplitCores, "other", " (reference: split cores)"),
        ("predictive", Placement::SplitCores, "other", " (predictive, split cores)"),
        ("predictive", Placement::SplitCores, "fifo-poll", " (predictive, SCHED_FIFO, idle CPUs polling)"),
    ] {
        let t = format!("iceoryx2 loop 1 kHz, {wait}: paper's rule p50 / every-tick p50 ≤ 1.2{reference}");
        let get = |rule| loop_row_of(rows, "loop", rule, 1000, sched, wait, placement);
        match (get("paper"), get("every-tick")) {
            (Some(p), Some(e)) => {
                let (pp, ep) = (p.summary().p50, e.summary().p50);
                let ratio = pp as f64 / ep.max(1) as f64;
                out.push(Target {
                    target: t,
                    measured: format!("{} µs / {} µs = {ratio:.2}", us(pp), us(ep)),
                    met: Some(ratio <= 1.2),
                    row: Some(p.id()),
                });
            }
            _ if reference.is_empty() => out.push(not_measured(t)),
            _ => {}
        }
    }
    // What the rehearsals of quiet ticks gain the predictive wait under the
    // paper's rule: the same row with `--rehearse off` (no target of its own).
    for (sched, wait, placement, what) in [
        ("other", "block", Placement::SameCore, "pinned"),
        ("other", "predictive", Placement::SplitCores, "split cores"),
        ("fifo-poll", "predictive", Placement::SplitCores, "SCHED_FIFO, idle CPUs polling"),
    ] {
        let get = |slug: &str| loop_row_of(rows, "loop", "paper", 1000, slug, wait, placement);
        if let (Some(on), Some(off)) = (get(sched), get(&format!("{sched}-unrehearsed"))) {
            let (a, b) = (on.summary().p50, off.summary().p50);
            out.push(Target {
                target: format!(
                    "iceoryx2 loop paper 1 kHz, {wait} ({what}): p50 rehearsed / with --rehearse off (reference)"
                ),
                measured: format!("{} µs / {} µs = {:.2}", us(a), us(b), a as f64 / b.max(1) as f64),
                met: None,
                row: Some(on.id()),
            });
        }
    }
    // The loop against three hops paced at the same rate (one ping per
    // tick, same core, blocking): what the loop would be if each hop cost
    // only its transport.
    let t = "iceoryx2 loop every-tick 1 kHz, pinned, block: p50 ≤ 1.3 × 3 paced one-way hop p50".to_string();
    let paced = find(rows, |r| {
        r.part == Part::Hop
            && r.transport == BenchTransport::Iceoryx2
            && r.metric == "one_way"
            && r.wait == "block"
            && r.placement == Placement::SameCore
            && r.rate_hz == Some(1000)
    });
    out.push(match (loop_row(rows, "every-tick", 1000, "other"), paced) {
        (Some(l), Some(h)) => {
            let (lp, hp) = (l.summary().p50, h.summary().p50);
            let ratio = lp as f64 / (3 * hp).max(1) as f64;
            Target {
                target: t,
                measured: format!("{} µs / (3 × {} µs) = {ratio:.2}", us(lp), us(hp)),
                met: Some(ratio <= 1.3),
                row: Some(l.id()),
            }
        }
        _ => not_measured(t),
    });
    for (sched, reference) in [("other", ""), ("fifo-poll", " (SCHED_FIFO, idle CPUs polling)")] {
        let t = format!(
            "iceoryx2 loop paper 1 kHz, predictive, split cores: p50 ≤ 10 µs, p99 ≤ 60 µs, each process ≤ 10 % of a core{reference}"
        );
        match loop_row_of(rows, "loop", "paper", 1000, sched, "predictive", Placement::SplitCores) {
            Some(r) => {
                let s = r.summary();
                let cpu = |role: &str| {
                    r.extra.get("processes").and_then(|p| p[role]["cpu_percent"].as_f64()).unwrap_or(f64::NAN)
                };
                let cpus = ["plant", "detector", "controller"].map(cpu);
                let worst = cpus.iter().copied().fold(0.0_f64, f64::max);
                out.push(Target {
                    target: t,
                    measured: format!(
                        "p50 {} µs, p99 {} µs ({}), CPU {:.1}/{:.1}/{:.1} %",
                        us(s.p50),
                        us(s.p99),
                        p99_rank(s.count),
                        cpus[0],
                        cpus[1],
                        cpus[2]
                    ),
                    met: Some(s.p50 <= 10_000 && s.p99 <= 60_000 && worst <= 10.0),
                    row: Some(r.id()),
                });
            }
            None if reference.is_empty() => out.push(not_measured(t)),
            None => {}
        }
    }
    // 10 and 20 kHz "with the best setting": the one the defaults pick at
    // that rate (a row of its own, run with no flags), and the predictive
    // wait with the privileged settings for reference.
    for rate in [10_000, 20_000] {
        for rule in ["every-tick", "paper"] {
            let khz = rate / 1000;
            if let Some(r) = defaults_row(rows, rule, rate) {
                let t = format!(
                    "iceoryx2 loop {rule} {khz} kHz, the defaults ({}, {}, {}): overruns ≤ 1 %, nothing lost",
                    r.wait,
                    r.placement.name(),
                    r.sched
                );
                out.push(overrun_target(t, r));
            }
            let t = format!(
                "iceoryx2 loop {rule} {khz} kHz, predictive, SCHED_FIFO, idle CPUs polling: overruns ≤ 1 %, nothing lost (reference)"
            );
            if let Some(r) =
                loop_row_of(rows, "loop", rule, rate, "fifo-poll", "predictive", Placement::SplitCores)
            {
                out.push(overrun_target(t, r));
            }
        }
    }
    defaults_targets(rows, out);
}

/// Overruns ≤ 1 % and nothing lost, read off loop row `r`.
fn overrun_target(target: String, r: &Row) -> Target {
    let pct = r.extra.get("overrun_percent").and_then(Value::as_f64).unwrap_or(f64::NAN);
    let lost = r.extra.get("messages_lost").and_then(Value::as_u64).unwrap_or(u64::MAX);
    Target {
        target,
        measured: format!("{pct:.2} % overruns, {lost} lost"),
        met: Some(pct <= 1.0 && lost == 0),
        row: Some(r.id()),
    }
}

/// A measured iceoryx2 loop-latency row of `rule` at `rate`.
fn is_loop_at(r: &Row, rule: &str, rate: u32) -> bool {
    r.part == Part::Loop
        && r.transport == BenchTransport::Iceoryx2
        && r.metric == "loop"
        && r.rule.as_deref() == Some(rule)
        && r.rate_hz == Some(rate)
        && r.error.is_none()
        && !r.hist.is_empty()
}

fn is_defaults(r: &Row) -> bool {
    r.extra.get("sched_slug").and_then(Value::as_str) == Some("defaults")
}

/// The row of `etcosim run` with no loop flags, `rule` at `rate`.
fn defaults_row<'a>(rows: &'a [Row], rule: &str, rate: u32) -> Option<&'a Row> {
    rows.iter().find(|r| is_loop_at(r, rule, rate) && is_defaults(r))
}

/// Issue 15, item 4: `etcosim run` with no flags against the best flag set,
/// the fastest iceoryx2 row (by loop p50) of the same rate and rule in the
/// same run, whichever wait, placement and priority it has.
fn defaults_targets(rows: &[Row], out: &mut Vec<Target>) {
    for rate in [1000, 10_000, 20_000] {
        for rule in ["every-tick", "paper"] {
            let t = format!(
                "iceoryx2 loop {rule} {} kHz: the defaults' p50 ≤ 1.2 × the best flag set's p50",
                rate / 1000
            );
            let best = rows
                .iter()
                .filter(|r| is_loop_at(r, rule, rate) && !is_defaults(r))
                .min_by_key(|r| r.summary().p50);
            match (defaults_row(rows, rule, rate), best) {
                (Some(d), Some(b)) => {
                    let (dp, bp) = (d.summary().p50, b.summary().p50);
                    let ratio = dp as f64 / bp.max(1) as f64;
                    out.push(Target {
                        target: t,
                        measured: format!("{} µs / {} µs ({}) = {ratio:.2}", us(dp), us(bp), b.id()),
                        met: Some(ratio <= 1.2),
                        row: Some(d.id()),
                    });
                }
                _ if rate == 1000 => out.push(not_measured(t)),
                _ => {}
            }
        }
    }
}

/// The bare timer's overruns at a rate whose loop has an overrun target:
/// what the host alone gives (a reference line, no target of its own).
pub fn timer_floor(t: &crate::control_loop::TimerBaseline) -> Target {
    let pct = if t.ticks > 0 { 100.0 * t.overruns as f64 / t.ticks as f64 } else { 0.0 };
    Target {
        target: format!(
            "bare timer {} kHz, {}, no IPC: overruns (reference: the floor under the loop's ≤ 1 %)",
            t.rate_hz / 1000,
            t.sched
        ),
        measured: format!("{pct:.2} % of {} ticks, lateness p99 {} µs", t.ticks, us(t.lateness_ns.p99)),
        met: None,
        row: None,
    }
}

/// Which sample a p99 of `count` samples is, said for the reader: of 40
/// events it is the largest, so one stall (or the cold first event) sets it.
fn p99_rank(count: u64) -> String {
    // HdrHistogram's rank: the ceiling of q·n, counted from the smallest.
    let rank = count.saturating_sub(((0.99 * count as f64).ceil() as u64).max(1)) + 1;
    match rank {
        _ if count == 0 => "no samples".into(),
        1 => format!("of {count}: the largest"),
        k => format!("of {count}: the {k}{} largest", ordinal_suffix(k)),
    }
}

fn ordinal_suffix(k: u64) -> &'static str {
    match (k % 10, k % 100) {
        (1, r) if r != 11 => "st",
        (2, r) if r != 12 => "nd",
        (3, r) if r != 13 => "rd",
        _ => "th",
    }
}

fn not_measured(target: String) -> Target {
    Target { target, measured: "not measured".into(), met: None, row: None }
}

/// Evaluates every target on `rows`; `bare_timer_cpu_1khz` gives the CPU share
/// of a bare 1 kHz timer loop under a scheduler text such as `SCHED_OTHER` (the
/// floor under the plant's), printed as context.
pub fn evaluate(rows: &[Row], bare_timer_cpu_1khz: impl Fn(&str) -> Option<f64>) -> Vec<Target> {
    let mut out = Vec::new();
    let t = "iceoryx2 hop, block, same core: one-way p50 ≤ 5 µs".to_string();
    out.push(match hop(rows, "block", Placement::SameCore) {
        Some(r) => {
            let p50 = r.summary().p50;
            Target {
                target: t,
                measured: format!("{} µs", us(p50)),
                met: Some(p50 <= 5_000),
                row: Some(r.id()),
            }
        }
        None => not_measured(t),
    });
    for placement in [Placement::SameCore, Placement::SplitCores] {
        let t =
            format!("iceoryx2 hop, {}: spin-then-block p50 within 1.5× of busy-poll p50", placement.name());
        out.push(match (hop(rows, "spin-then-block", placement), hop(rows, "busy-poll", placement)) {
            (Some(s), Some(b)) => {
                let (sp, bp) = (s.summary().p50, b.summary().p50);
                let ratio = sp as f64 / bp.max(1) as f64;
                let block = hop(rows, "block", placement)
                    .map(|r| format!(" (block: {} µs)", us(r.summary().p50)))
                    .unwrap_or_default();
                Target {
                    target: t,
                    measured: format!("{} µs vs {} µs = {ratio:.2}×{block}", us(sp), us(bp)),
                    met: Some(ratio <= 1.5),
                    row: Some(s.id()),
                }
            }
            _ => not_measured(t),
        });
    }
    for (rule, sched, reference) in [
        ("every-tick", "other", ""),
        ("every-tick", "fifo", " (reference: SCHED_FIFO)"),
        ("every-tick", "fifo-awake", " (reference: SCHED_FIFO, core kept awake)"),
        ("every-tick", "other-poll", " (reference: idle CPUs polling)"),
        ("every-tick", "fifo-poll", " (reference: SCHED_FIFO, idle CPUs polling)"),
        ("paper", "other", " (reference: paper's rule)"),
        ("paper", "other-poll", " (reference: paper's rule, idle CPUs polling)"),
    ] {
        let t = format!("iceoryx2 loop {rule} 1 kHz, pinned, block: p50 ≤ 15 µs and p99 ≤ 60 µs{reference}");
        match loop_row(rows, rule, 1000, sched) {
            Some(r) => {
                let s = r.summary();
                out.push(Target {
                    target: t,
                    measured: format!("p50 {} µs, p99 {} µs", us(s.p50), us(s.p99)),
                    met: Some(s.p50 <= 15_000 && s.p99 <= 60_000),
                    row: Some(r.id()),
                });
            }
            None if reference.is_empty() => out.push(not_measured(t)),
            None => {}
        }
    }
    for (rule, sched, reference) in [
        ("paper", "other", ""),
        ("every-tick", "other", " (reference: every tick)"),
        ("paper", "other-poll", " (reference: idle CPUs polling)"),
    ] {
        let t = format!(
            "iceoryx2 loop {rule} 1 kHz, pinned, block: each process < 5 % of a core and < 20 MB resident{reference}"
        );
        match loop_row(rows, rule, 1000, sched) {
            Some(r) => out.push(resources(t, r, bare_timer_cpu_1khz(&r.sched))),
            None if reference.is_empty() => out.push(not_measured(t)),
            None => {}
        }
    }
    for (rule, sched, reference) in [
        ("every-tick", "other", ""),
        ("every-tick", "fifo", " (reference: SCHED_FIFO)"),
        ("every-tick", "other-poll", " (reference: idle CPUs polling)"),
        ("every-tick", "fifo-poll", " (reference: SCHED_FIFO, idle CPUs polling)"),
        ("paper", "other", " (reference: paper's rule)"),
        ("paper", "other-poll", " (reference: paper's rule, idle CPUs polling)"),
    ] {
        let t = format!("iceoryx2 loop {rule} 10 kHz, pinned, block: overruns ≤ 1 %{reference}");
        match loop_row(rows, rule, 10_000, sched) {
            Some(r) => {
                let pct = r.extra.get("overrun_percent").and_then(Value::as_f64).unwrap_or(f64::NAN);
                let n = r.extra.get("overruns").and_then(Value::as_u64).unwrap_or(0);
                let ticks = r.extra.get("ticks").and_then(Value::as_u64).unwrap_or(0);
                // One host stall of d ms alone makes d·rate/1000 ticks overrun.
                let stall = find(rows, |x| {
                    x.metric == "timer_lateness"
                        && x.part == Part::Loop
                        && x.transport == r.transport
                        && x.rule == r.rule
                        && x.rate_hz == r.rate_hz
                        && x.sched == r.sched
                        && x.placement == r.placement
                })
                .map(|x| {
                    let max = x.summary().max;
                    format!(
                        "; the longest timer stall, {:.1} ms, alone accounts for ~{} of them",
                        max as f64 / 1e6,
                        (max / 100_000).min(n)
                    )
                })
                .unwrap_or_default();
                out.push(Target {
                    target: t,
                    measured: format!("{n} of {ticks} ticks = {pct:.2} %{stall}"),
                    met: Some(pct <= 1.0),
                    row: Some(r.id()),
                });
            }
            None if reference.is_empty() => out.push(not_measured(t)),
            None => {}
        }
    }
    rare_event_targets(rows, &mut out);
    // The 64 KiB payload twice: handed on with only its header touched (the
    // transfer alone), and written and read whole on every hop (transfer plus
    // the work on the data, which zero copy cannot remove); each in both
    // configurations of the payload part (same core blocking: a wake-up per
    // hop; split cores busy polling: none). The round trips are references.
    let blobs =
        [(PayloadKind::Blob64KHeaderOnly, "header only"), (PayloadKind::Blob64K, "written and read whole")];
    let configs = [
        (Placement::SameCore, "block", "same core, blocking"),
        (Placement::SplitCores, "busy-poll", "split cores, busy poll"),
    ];
    for (kind, how) in blobs {
        for (placement, wait, where_) in configs {
            for (metric, reference) in [("one_way", ""), ("round_trip", " (reference: round trip)")] {
                let t = format!(
                    "64 KiB ({how}, {where_}) {metric}: iceoryx2 p50 at least 5× lower than Unix sockets{reference}"
                );
                let get = |tr: BenchTransport| {
                    find(rows, |r| {
                        r.part == Part::Payload
                            && r.metric == metric
                            && r.transport == tr
                            && r.placement == placement
                            && r.wait == wait
                            && r.extra.get("payload_slug").and_then(Value::as_str) == Some(kind.slug())
                    })
                };
                match (get(BenchTransport::Iceoryx2), get(BenchTransport::Uds)) {
                    (Some(i), Some(u)) => {
                        let (ip, up) = (i.summary().p50, u.summary().p50);
                        let factor = up as f64 / ip.max(1) as f64;
                        out.push(Target {
                            target: t,
                            measured: format!("uds {} µs / iceoryx2 {} µs = {factor:.2}×", us(up), us(ip)),
                            met: Some(factor >= 5.0),
                            row: Some(i.id()),
                        });
                    }
                    _ if reference.is_empty() && placement == Placement::SameCore => {
                        out.push(not_measured(t))
                    }
                    _ => {}
                }
            }
        }
    }
    out
}

/// The CPU and resident-memory target of one loop row (its `processes` extra).
fn resources(target: String, r: &Row, bare_timer_cpu: Option<f64>) -> Target {
    let procs = r.extra.get("processes");
    let mut parts = Vec::new();
    let mut met = true;
    for role in ["plant", "detector", "controller"] {
        let p = procs.and_then(|p| p.get(role));
        let cpu = p.and_then(|p| p["cpu_percent"].as_f64());
        let rss = p.and_then(|p| p["rss_kib"].as_f64()).map(|k| k / 1024.0);
        match (cpu, rss) {
            (Some(c), Some(m)) => {
                met &= c < 5.0 && m < 20.0;
                parts.push(format!("{role} {c:.1} % {m:.1} MiB"));
            }
            _ => return not_measured(target),
        }
    }
    let floor = bare_timer_cpu
        .map(|c| format!(" (a bare 1 kHz timer loop alone, same idle policy: {c:.1} % of a core)"))
        .unwrap_or_default();
    Target { target, measured: format!("{}{floor}", parts.join(", ")), met: Some(met), row: Some(r.id()) }
}

/// Prints the targets.
pub fn print(out: &mut String, targets: &[Target]) {
    let _ = writeln!(out);
    let _ = writeln!(out, "== targets ==");
    for t in targets {
        let verdict = match t.met {
            Some(true) => "MET   ",
            Some(false) => "MISSED",
            None => "n/a   ",
        };
        let _ = writeln!(out, "{verdict} {}: {}", t.target, t.measured);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_p99_names_the_sample_it_is() {
        assert_eq!(super::p99_rank(40), "of 40: the largest");
        assert_eq!(super::p99_rank(240), "of 240: the 3rd largest");
        assert_eq!(super::p99_rank(1000), "of 1000: the 11th largest");
        assert_eq!(super::p99_rank(0), "no samples");
    }

    use super::*;

    #[test]
    fn targets_without_rows_are_not_measured() {
        let t = evaluate(&[], |_| None);
        assert!(t.iter().all(|t| t.met.is_none()));
        assert!(t.len() >= 5);
        let mut row = Row::new(
            Part::Hop,
            "one_way",
            BenchTransport::Iceoryx2,
            "block",
            Placement::SameCore,
            "SCHED_OTHER",
            "s",
            288,
        );
        row.hist.record(4_000);
        let t = evaluate(&[row], |_| None);
        assert_eq!(t[0].met, Some(true), "{:?}", t[0]);
    }

    fn ping_row(
        part: Part,
        transport: BenchTransport,
        wait: &str,
        placement: Placement,
        slug: &str,
        p50: u64,
    ) -> Row {
        let mut r = Row::new(part, "one_way", transport, wait, placement, "SCHED_OTHER", slug, 65_584);
        r.extra.insert("payload_slug".into(), serde_json::json!(slug));
        r.hist.record(p50);
        r
    }

    #[test]
    fn each_64_kib_view_and_placement_is_judged_on_its_own_rows() {
        use BenchTransport::{Iceoryx2, Uds};
        use Placement::{SameCore, SplitCores};
        let rows = [
            ping_row(Part::Payload, Iceoryx2, "block", SameCore, "64k", 6_000),
            ping_row(Part::Payload, Uds, "block", SameCore, "64k", 10_000),
            ping_row(Part::Payload, Iceoryx2, "block", SameCore, "64k-header", 2_000),
            ping_row(Part::Payload, Uds, "block", SameCore, "64k-header", 12_000),
            ping_row(Part::Payload, Iceoryx2, "busy-poll", SplitCores, "64k-header", 500),
            ping_row(Part::Payload, Uds, "busy-poll", SplitCores, "64k-header", 2_000),
        ];
        let t = evaluate(&rows, |_| None);
        let pick = |how: &str, where_: &str| {
            t.iter()
                .find(|t| t.target.starts_with(&format!("64 KiB ({how}, {where_}) one_way")))
                .unwrap_or_else(|| panic!("no target for {how}, {where_}"))
        };
        let header = pick("header only", "same core, blocking");
        assert_eq!(header.met, Some(true), "{header:?}");
        assert!(header.measured.ends_with("6.00×"), "{}", header.measured);
        let whole = pick("written and read whole", "same core, blocking");
        assert_eq!(whole.met, Some(false), "{whole:?}");
        assert!(whole.measured.ends_with("1.67×"), "{}", whole.measured);
        let split = pick("header only", "split cores, busy poll");
        assert_eq!(split.met, Some(false), "{split:?}");
        assert!(split.measured.ends_with("4.00×"), "{}", split.measured);
        // No split-core rows of the whole view: no line for them.
        assert!(!t.iter().any(|t| t.target.starts_with("64 KiB (written and read whole, split cores")));
    }

    #[test]
    fn the_hop_target_ignores_paced_rows() {
        let mut paced =
            ping_row(Part::Hop, BenchTransport::Iceoryx2, "block", Placement::SameCore, "state", 9_000);
        paced.rate_hz = Some(1000);
        let back_to_back =
            ping_row(Part::Hop, BenchTransport::Iceoryx2, "block", Placement::SameCore, "state", 3_000);
        let t = evaluate(&[paced, back_to_back], |_| None);
        assert_eq!(t[0].met, Some(true), "{:?}", t[0]);
        assert_eq!(t[0].measured, "3.0 µs");
    }

    #[test]
    fn the_resource_target_reads_every_process_and_fails_on_any() {
        let row = |plant_cpu: f64| {
            let mut r = Row::new(
                Part::Loop,
                "loop",
                BenchTransport::Iceoryx2,
                "block",
                Placement::SameCore,
                "SCHED_OTHER",
                "state",
                288,
            );
            r.rule = Some("paper".into());
            r.rate_hz = Some(1000);
            r.extra.insert("sched_slug".into(), serde_json::json!("other"));
            r.hist.record(100_000);
            r.extra.insert(
                "processes".into(),
                serde_json::json!({
                    "plant": {"cpu_percent": plant_cpu, "rss_kib": 11_000},
                    "detector": {"cpu_percent": 1.0, "rss_kib": 9_000},
                    "controller": {"cpu_percent": 0.1, "rss_kib": 8_000},
                }),
            );
            r
        };
        let pick = |t: Vec<Target>| {
            t.into_iter().find(|t| t.target.contains("paper 1 kHz") && t.target.contains("resident")).unwrap()
        };
        let ok = pick(evaluate(&[row(4.9)], |s| (s == "SCHED_OTHER").then_some(3.1)));
        assert_eq!(ok.met, Some(true), "{ok:?}");
        assert!(ok.measured.contains("plant 4.9 %") && ok.measured.contains("3.1 %"), "{}", ok.measured);
        let over = pick(evaluate(&[row(5.3)], |_| None));
        assert_eq!(over.met, Some(false), "{over:?}");
        let mut missing = row(1.0);
        missing.extra.remove("processes");
        assert_eq!(pick(evaluate(&[missing], |_| None)).met, None);
    }

    fn loop_row_with(rule: &str, rate: u32, wait: &str, slug: &str, p50: u64, overruns: f64) -> Row {
        let mut r = Row::new(
            Part::Loop,
            "loop",
            BenchTransport::Iceoryx2,
            wait,
            Placement::SameCore,
            "SCHED_FIFO 50/51/52",
            "state",
            288,
        );
        r.rule = Some(rule.into());
        r.rate_hz = Some(rate);
        r.extra.insert("sched_slug".into(), serde_json::json!(slug));
        r.extra.insert("overrun_percent".into(), serde_json::json!(overruns));
        r.extra.insert("messages_lost".into(), serde_json::json!(0));
        r.hist.record(p50);
        r
    }

    #[test]
    fn the_rehearsals_gain_is_a_reference_line_beside_its_unrehearsed_row() {
        let split = |slug: &str, p50: u64| {
            let mut r = loop_row_with("paper", 1000, "predictive", slug, p50, 0.0);
            r.placement = Placement::SplitCores;
            r
        };
        let t = evaluate(&[split("other", 8_000), split("other-unrehearsed", 16_000)], |_| None);
        let line = t.iter().find(|t| t.target.contains("rehearsed / with --rehearse off")).unwrap();
        assert_eq!(line.met, None, "a reference, not a target: {line:?}");
        assert!(line.target.contains("(split cores)"), "{}", line.target);
        assert!(line.measured.ends_with("= 0.50"), "{}", line.measured);
        // The unrehearsed row is not taken for the target rows of its setting.
        let p50 = t.iter().find(|t| t.target.contains("p50 ≤ 10 µs") && !t.target.contains("FIFO")).unwrap();
        assert!(p50.measured.starts_with("p50 8.0 µs"), "{}", p50.measured);
        // The blocking row on one CPU has its line too.
        let pinned = |slug: &str, p50: u64| loop_row_with("paper", 1000, "block", slug, p50, 0.0);
        let t = evaluate(&[pinned("other", 54_000), pinned("other-unrehearsed", 108_000)], |_| None);
        let line = t.iter().find(|t| t.target.contains("block (pinned): p50 rehearsed")).unwrap();
        assert!(line.measured.ends_with("= 0.50"), "{}", line.measured);
        // Without the unrehearsed row: no line.
        let t = evaluate(&[split("other", 8_000)], |_| None);
        assert!(!t.iter().any(|t| t.target.contains("rehearsed /")));
    }

    #[test]
    fn the_defaults_are_judged_against_the_fastest_row_of_their_rate_and_rule() {
        let rows = [
            loop_row_with("paper", 1000, "predictive", "defaults", 24_000, 0.0),
            loop_row_with("paper", 1000, "block", "other", 100_000, 0.0),
            loop_row_with("paper", 1000, "predictive", "fifo-poll", 22_000, 0.0),
            // Another rule and another rate are not its competitors.
            loop_row_with("every-tick", 1000, "block", "other", 5_000, 0.0),
            loop_row_with("paper", 10_000, "block", "other", 1_000, 0.0),
            loop_row_with("paper", 10_000, "block", "defaults", 2_000, 1.5),
        ];
        let t = evaluate(&rows, |_| None);
        let pick = |prefix: &str| {
            t.iter().find(|t| t.target.starts_with(prefix)).unwrap_or_else(|| panic!("no {prefix}: {t:#?}"))
        };
        let one = pick("iceoryx2 loop paper 1 kHz: the defaults' p50");
        assert_eq!(one.met, Some(true), "{one:?}");
        assert!(one.measured.ends_with("= 1.09"), "{}", one.measured);
        assert!(one.measured.contains("fifo-poll"), "the best row is named: {}", one.measured);
        let ten = pick("iceoryx2 loop paper 10 kHz: the defaults' p50");
        assert_eq!(ten.met, Some(false), "{ten:?}");
        assert!(ten.measured.ends_with("= 2.00"), "{}", ten.measured);
        // No defaults row every tick at 1 kHz: not measured; none at 20 kHz: no line.
        assert_eq!(pick("iceoryx2 loop every-tick 1 kHz: the defaults' p50").met, None);
        assert!(!t.iter().any(|t| t.target.contains("20 kHz: the defaults'")));
        // The overrun target reads the defaults' row at 10 kHz.
        let over = pick("iceoryx2 loop paper 10 kHz, the defaults (block");
        assert_eq!(over.met, Some(false), "{over:?}");
        assert_eq!(over.measured, "1.50 % overruns, 0 lost");
    }
}
