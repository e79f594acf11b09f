//! Two figures per part, drawn with `etcosim-plot` as PNG and SVG:
//! `plots/<part>_histogram` (log-count latency histogram) and
//! `plots/<part>_percentiles` (latency against percentile on a `1/(1−p)`
//! axis).
//!
//! Eight series at most per figure, so the legend stays readable:
//! - hop: one-way latency of every iceoryx2 configuration (3 waits × 2
//!   placements), plus Unix sockets and crossbeam blocking on one core;
//! - loop: loop latency of iceoryx2 (every tick) at each rate, the
//!   baselines at the first rate, then the paper's rule and the SCHED_FIFO
//!   variant at the first rate, as far as there is room;
//! - payload: one-way latency over iceoryx2 and Unix sockets of the
//!   1-float state and both 64 KiB views on one core, and of the header-only
//!   64 KiB on split cores with busy polling.
//!
//! Every row's full distribution is in its `.hgrm` file regardless.

use std::path::Path;

use anyhow::{Context, Result};
use etcosim_plot::{
    Format, LogCountHistogram, PercentileCurves, render_log_count_histogram, render_percentile_curves,
};
use etcosim_runtime::latency::LatencyHistogram;

use crate::results::{BenchTransport, Part, Placement, Row};

/// Most series in one figure (the plot palette has eight colours).
pub const MAX_SERIES: usize = 8;

/// Log-spaced buckets `(lo, hi, count)` of a histogram, in µs.
fn buckets(h: &LatencyHistogram) -> Vec<(f64, f64, u64)> {
    h.log_buckets().into_iter().map(|(lo, hi, c)| (lo / 1000.0, hi / 1000.0, c)).collect()
}

/// The rows a part's figures show, with their legend labels.
pub fn series(part: Part, rows: &[Row]) -> Vec<(String, &Row)> {
    let usable = |r: &&Row| r.part == part && !r.hist.is_empty();
    let mut out: Vec<(String, &Row)> = Vec::new();
    match part {
        Part::Hop => {
            for r in rows.iter().filter(usable).filter(|r| r.metric == "one_way" && r.rate_hz.is_none()) {
                let baseline_ok = r.wait == "block" && r.placement == Placement::SameCore;
                if r.transport == BenchTransport::Iceoryx2 || baseline_ok {
                    out.push((format!("{} {} {}", r.transport.name(), r.wait, r.placement.name()), r));
                }
            }
            // iceoryx2 first, then the baselines.
            out.sort_by_key(|(_, r)| r.transport);
        }
        Part::Loop => {
            let main: Vec<&Row> = rows.iter().filter(usable).filter(|r| r.metric == "loop").collect();
            let first_rate = main.iter().filter_map(|r| r.rate_hz).min();
            let headline = |r: &&&Row| {
                r.rule.as_deref() == Some("every-tick")
                    && r.placement == Placement::SameCore
                    && r.sched == "SCHED_OTHER"
            };
            for r in main.iter().filter(headline).filter(|r| r.transport == BenchTransport::Iceoryx2) {
                out.push((format!("iceoryx2 every tick {} Hz", r.rate_hz.unwrap_or(0)), r));
            }
            for r in main.iter().filter(headline).filter(|r| r.transport != BenchTransport::Iceoryx2) {
                if r.rate_hz == first_rate {
                    out.push((format!("{} every tick {} Hz", r.transport.name(), r.rate_hz.unwrap_or(0)), r));
                }
            }
            for r in
                main.iter().filter(|r| r.transport == BenchTransport::Iceoryx2 && r.rate_hz == first_rate)
            {
                if r.rule.as_deref() == Some("paper")
                    && r.sched == "SCHED_OTHER"
                    && r.placement == Placement::SameCore
                {
                    out.push((format!("iceoryx2 paper rule {} Hz", r.rate_hz.unwrap_or(0)), r));
                }
                if r.sched.starts_with("SCHED_FIFO") && r.placement == Placement::SameCore {
                    let awake = if r.sched.ends_with("core kept awake") { ", awake" } else { "" };
                    out.push((format!("iceoryx2 every tick {} Hz FIFO{awake}", r.rate_hz.unwrap_or(0)), r));
                }
            }
        }
        Part::Payload => {
            // Same core: the smallest state and both 64 KiB views; split cores: the 64 KiB transfer alone.
            let shown = |r: &Row| {
                let slug = r.extra.get("payload_slug").and_then(serde_json::Value::as_str).unwrap_or("");
                match r.placement {
                    Placement::SameCore => ["f1", "64k", "64k-header"].contains(&slug),
                    _ => slug == "64k-header",
                }
            };
            for r in rows.iter().filter(usable).filter(|r| r.metric == "one_way" && shown(r)) {
                if r.transport != BenchTransport::Crossbeam {
                    let at = if r.placement == Placement::SameCore { "" } else { ", split cores" };
                    out.push((format!("{} {}{at}", r.transport.name(), r.payload), r));
                }
            }
        }
    }
    out.truncate(MAX_SERIES);
    out
}

/// Draws the two figures of `part` into `dir`; returns the files written.
pub fn draw(part: Part, rows: &[Row], dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let chosen = series(part, rows);
    let what = match part {
        Part::Hop => "hop: one-way latency",
        Part::Loop => "loop latency",
        Part::Payload => "payload: one-way latency",
    };
    let name = part.name();
    let curves = PercentileCurves {
        title: format!("{what} percentiles"),
        unit: "µs".into(),
        curves: chosen
            .iter()
            .map(|(l, r)| {
                (l.clone(), r.hist.percentile_curve().into_iter().map(|(p, v)| (p, v / 1000.0)).collect())
            })
            .collect(),
    };
    let mut files = render_percentile_curves(&curves, dir, &format!("{name}_percentiles"), &Format::ALL)
        .with_context(|| format!("plotting the {name} percentiles"))?;
    let hist = LogCountHistogram {
        title: format!("{what} histogram"),
        unit: "µs".into(),
        series: chosen.iter().map(|(l, r)| (l.clone(), buckets(&r.hist))).collect(),
    };
    files.extend(
        render_log_count_histogram(&hist, dir, &format!("{name}_histogram"), &Format::ALL)
            .with_context(|| format!("plotting the {name} histogram"))?,
    );
    Ok(files)
}
