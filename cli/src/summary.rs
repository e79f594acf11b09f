//! The human summary of a process run (`run`, `soak`, `report`).

use crate::output::fmt_s;
use etcosim_core::report::{LauncherSetup, PerChannel, PerHop, Report, Setup};
use etcosim_launch::merge;
use etcosim_launch::privileges::Privileges;
use std::path::Path;

/// Prints the human summary of a process run.
pub fn print_run(r: &Report, dir: &Path) {
    println!(
        "{} ({} rule, {} disturbance), {} mode: {} ticks at {} Hz, run {}",
        r.scenario,
        r.rule,
        r.disturbance,
        r.mode,
        r.ticks,
        r.rate_hz,
        r.run_id.as_deref().unwrap_or("?")
    );
    if let Some(Setup::Launcher(s)) = &r.setup {
        print_setup(s);
    }
    let ideal = r.ideal.as_ref().map(|i| &i.events);
    println!(
        "events: {} (ideal sim {})   inter-event min {} (ideal {})   mean {} (ideal {})",
        r.events.count,
        ideal.map_or("–".into(), |e| e.count.to_string()),
        fmt_s(r.events.min_interval_s),
        fmt_s(ideal.and_then(|e| e.min_interval_s)),
        fmt_s(r.events.mean_interval_s),
        fmt_s(ideal.and_then(|e| e.mean_interval_s)),
    );
    println!(
        "  {:<24} {:>8} {:>9} {:>9} {:>9} {:>10}",
        "latency (µs)", "count", "p50", "p99", "p99.9", "max"
    );
    for (hop, s) in r.latency_ns.iter().flat_map(PerHop::iter) {
        println!("{}", merge::summary_row(hop, s));
    }
    if let Some(s) = &r.timer_lateness_ns
        && s.count > 0
    {
        println!("{}", merge::summary_row("timer lateness", s));
    }
    if let Some(a) = &r.actuation_delay_ticks {
        println!("actuation delay: p50 {} ticks, max {} ticks", a.p50, a.max);
    }
    if let Some(offsets) = &r.clock_offsets {
        // Across hosts (Zenoh): what the one-way hops above were corrected by.
        let each: Vec<String> = offsets
            .iter()
            .map(|c| {
                let how = if c.corrected { "corrected" } else { "one clock" };
                format!(
                    "{}→{} {:+.1} ± {:.1} µs ({how})",
                    c.from,
                    c.to,
                    c.offset_ns as f64 / 1e3,
                    c.uncertainty_ns as f64 / 1e3
                )
            })
            .collect();
        println!("clock {}: {}", r.clock.as_deref().unwrap_or("?"), each.join(", "));
    }
    let pct = if r.ticks > 0 { 100.0 * r.overruns as f64 / r.ticks as f64 } else { 0.0 };
    println!("overruns: {} of {} ticks ({pct:.2} %)", r.overruns, r.ticks);
    let msgs: Vec<String> = r
        .messages
        .iter()
        .flat_map(PerChannel::iter)
        .map(|(c, m)| format!("{c} {}/{} ({} lost)", m.received, m.sent, m.lost))
        .collect();
    let note = if r.lossless() {
        ""
    } else if r.lost_outside_gaps() == 0 && r.gaps.is_some() {
        "  (all within the recorded gaps below)"
    } else {
        "  ← LOSSES"
    };
    println!("messages received/sent: {}{note}", msgs.join(", "));
    if let Some(procs) = &r.processes {
        let line: Vec<String> = procs
            .iter()
            .map(|(role, p)| {
                // `--wait predictive`: how much of that CPU its polls were.
                let polls = p
                    .poll
                    .as_ref()
                    .map(|q| match q.over_budget {
                        0 => format!(" ({:.1} % polling)", q.polled_percent),
                        n => format!(" ({:.1} % polling, {n} windows over budget)", q.polled_percent),
                    })
                    .unwrap_or_default();
                format!("{role} {:.1} % CPU{polls}, {:.1} MB", p.cpu_percent, p.max_rss_kib as f64 / 1024.0)
            })
            .collect();
        println!("processes: {}", line.join("; "));
        for (role, p) in procs.iter() {
            for w in &p.warnings {
                println!("{role}: {w}");
            }
        }
    }
    for g in r.gaps.iter().flatten() {
        // A process that was not restarted has no end to its gap.
        let after = match (g.restarted, g.duration_s) {
            (true, Some(d)) => format!("down {d:.3} s, restarted"),
            (true, None) => "restarted, not back in the loop before the end".to_string(),
            _ => "not restarted".to_string(),
        };
        println!("gap: {} {} at {:.2} s, {after}", g.process, g.cause, g.at_s);
    }
    if let Some(left) = &r.leftover_files
        && !left.is_empty()
    {
        println!("leftover iceoryx2 files: {}", left.len());
    }
    if let Some(e) = &r.error {
        println!("FAILED: {e}");
    }
    println!("wrote {}", dir.display());
}

/// The `setup:` line (how the processes ran: what `auto` chose, or the flags)
/// and one `fallback:` line per privileged setting `auto` could not take.
fn print_setup(s: &LauncherSetup) {
    let mut parts = vec![s.transport.clone(), format!("wait {}", s.wait)];
    parts.push(s.pin.as_ref().map_or("unpinned".to_string(), |p| format!("pin {p}")));
    parts.push(s.rt_priority.map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}")));
    if s.idle_poll {
        parts.push("idle CPUs polling".into());
    }
    if s.rehearse {
        parts.push("rehearsing quiet ticks".into());
    }
    println!("setup: {}", parts.join(", "));
    for line in Privileges::fallback_lines(&s.fallbacks) {
        println!("fallback: {line}");
    }
}
