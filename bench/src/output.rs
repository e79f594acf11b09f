//! What the benchmark writes into its output folder (`bench-results/` by default):
//!
//! ```text
//! summary.json         {"rows": [...], "machine": {...}, "settings": {...}, "targets": [...], ...}
//! results.csv          one line per row
//! tables.txt           the tables as printed
//! hgrm/<row id>.hgrm   one HdrHistogram percentile distribution per row (µs)
//! hlog/<row id>.hlog   one HdrHistogram interval log per long row (one interval per second)
//! plots/<part>_histogram.{png,svg}, plots/<part>_percentiles.{png,svg}
//! ```
//!
//! `summary.json`'s rows follow a contract users script against: the keys
//! `part`, `transport`, `wait`, `placement`, `rate_hz`, `payload_bytes`,
//! `p50_ns`, `p99_ns`, `p999_ns`, `max_ns`, `count`, `cpu_percent` are always
//! there (see [`crate::results::Row::to_json`]); more keys may be added.
//! Each invocation rewrites the folder's summary, CSV and tables with what
//! it measured, and first removes the `.hgrm`, `.hlog` and plot files an
//! earlier invocation left, so the folder always describes one run.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use etcosim_runtime::interval_log;
use etcosim_runtime::latency::LatencyHistogram;
use indicatif::ProgressBar;
use serde_json::{Value, json};

use crate::results::{BenchTransport, Row};

/// The CSV header of `results.csv`.
pub const CSV_HEADER: &str = "id,part,metric,transport,wait,placement,sched,rule,rate_hz,payload,payload_bytes,\
count,min_ns,p50_ns,p90_ns,p99_ns,p999_ns,max_ns,mean_ns,cpu_percent,\
p50_ratio_uds,p50_ratio_crossbeam,p99_ratio_uds,p99_ratio_crossbeam,error";

/// One interval per this long in the `.hlog` files.
pub const HLOG_INTERVAL_NS: u64 = 1_000_000_000;

/// The `.hlog` interval log of one measurement, built in memory, one
/// interval per [`HLOG_INTERVAL_NS`] (the format is
/// [`etcosim_runtime::interval_log`]'s; times in seconds since the start).
#[derive(Debug)]
pub struct IntervalLog {
    log: interval_log::IntervalLog<Vec<u8>>,
    current: LatencyHistogram,
}

impl IntervalLog {
    /// A log whose time 0 is CLOCK_MONOTONIC `start_ns`, describing `what`.
    pub fn new(start_ns: u64, what: &str) -> Self {
        let every = Duration::from_nanos(HLOG_INTERVAL_NS);
        IntervalLog {
            log: interval_log::IntervalLog::in_memory(what, every, start_ns),
            current: LatencyHistogram::new(),
        }
    }

    /// Records one value (ns) into the current interval.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.current.record(ns);
    }

    /// Closes the current interval if it is a second old at `now` (CLOCK_MONOTONIC ns).
    #[inline]
    pub fn maybe_flush(&mut self, now: u64) {
        // Writing into memory cannot fail.
        let _ = self.log.maybe_flush(now, &mut self.current);
    }

    /// Closes the last interval (if it holds anything) and returns the log's text.
    pub fn finish(mut self, now: u64) -> String {
        if !self.current.is_empty() {
            let _ = self.log.flush_now(now, &mut self.current);
        }
        self.log.text().to_string()
    }
}

/// A progress bar on stderr; hidden when stderr is not a terminal.
pub fn progress(len: u64, what: &str) -> ProgressBar {
    etcosim_launch::output::progress(len, what, false)
}

/// The output folder.
#[derive(Debug, Clone)]
pub struct OutputDir {
    root: PathBuf,
}

impl OutputDir {
    /// Creates `root` and its sub-folders and removes the files an earlier run left there.
    pub fn prepare(root: &Path) -> Result<Self> {
        for sub in ["", "hgrm", "hlog", "plots"] {
            let d = root.join(sub);
            std::fs::create_dir_all(&d)
                .with_context(|| format!("creating the output folder {}", d.display()))?;
        }
        let stale = |dir: &Path, keep: &dyn Fn(&str) -> bool| {
            for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if !keep(&name) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        };
        stale(&root.join("hgrm"), &|n| !n.ends_with(".hgrm"));
        stale(&root.join("hlog"), &|n| !n.ends_with(".hlog"));
        stale(&root.join("plots"), &|n| {
            !((n.contains("_histogram.") || n.contains("_percentiles."))
                && (n.ends_with(".png") || n.ends_with(".svg")))
        });
        for f in ["summary.json", "results.csv", "tables.txt"] {
            let _ = std::fs::remove_file(root.join(f));
        }
        Ok(OutputDir { root: root.to_path_buf() })
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where the plots go.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }

    fn write(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        etcosim_launch::output::write_atomic(&self.root.join(rel), bytes)
            .with_context(|| format!("writing {}", self.root.join(rel).display()))
    }

    /// Writes `hgrm/<id>.hgrm` (values in µs) and, if the row has one,
    /// `hlog/<id>.hlog`; records both paths in the row's extra keys.
    pub fn write_row_files(&self, row: &mut Row) -> Result<()> {
        let id = row.id();
        let mut text = Vec::new();
        row.hist.write_hgrm(&mut text, 1000.0)?;
        let hgrm = format!("hgrm/{id}.hgrm");
        self.write(&hgrm, &text)?;
        row.extra.insert("hgrm".into(), json!(hgrm));
        if let Some(log) = &row.hlog {
            let hlog = format!("hlog/{id}.hlog");
            self.write(&hlog, log.as_bytes())?;
            row.extra.insert("hlog".into(), json!(hlog));
        }
        Ok(())
    }

    /// Writes a histogram that is not a row (the bare-timer baseline) as `hgrm/<name>.hgrm`.
    pub fn write_hgrm(&self, name: &str, hist: &LatencyHistogram) -> Result<String> {
        let mut text = Vec::new();
        hist.write_hgrm(&mut text, 1000.0)?;
        let rel = format!("hgrm/{name}.hgrm");
        self.write(&rel, &text)?;
        Ok(rel)
    }

    /// Writes `results.csv`.
    pub fn write_csv(&self, rows: &[Row]) -> Result<()> {
        let mut out = String::from(CSV_HEADER);
        out.push('\n');
        for r in rows {
            out.push_str(&csv_line(r));
            out.push('\n');
        }
        self.write("results.csv", out.as_bytes())
    }

    /// Writes `summary.json` with the rows and the other top-level sections.
    /// Returns the text written.
    pub fn write_summary(&self, rows: &[Row], mut top: serde_json::Map<String, Value>) -> Result<String> {
        top.insert("rows".into(), Value::Array(rows.iter().map(Row::to_json).collect()));
        let mut text = serde_json::to_string_pretty(&Value::Object(top))?;
        text.push('\n');
        self.write("summary.json", text.as_bytes())?;
        Ok(text)
    }

    /// Writes `tables.txt`.
    pub fn write_tables(&self, text: &str) -> Result<()> {
        self.write("tables.txt", text.as_bytes())
    }
}

/// Quotes a CSV field if it needs it.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

/// One line of `results.csv` (fields as in [`CSV_HEADER`]; empty when unknown).
pub fn csv_line(r: &Row) -> String {
    let s = r.summary();
    let has = s.count > 0;
    let n = |v: u64| if has { v.to_string() } else { String::new() };
    let ratio = |t: BenchTransport, p99: bool| {
        r.ratios.get(&t).map(|x| format!("{}", if p99 { x.p99 } else { x.p50 })).unwrap_or_default()
    };
    let fields = [
        r.id(),
        r.part.name().into(),
        r.metric.clone(),
        r.transport.name().into(),
        r.wait.clone(),
        r.placement.name().into(),
        r.sched.clone(),
        r.rule.clone().unwrap_or_default(),
        r.rate_hz.map(|v| v.to_string()).unwrap_or_default(),
        r.payload.clone(),
        r.payload_bytes.to_string(),
        s.count.to_string(),
        n(s.min),
        n(s.p50),
        n(s.p90),
        n(s.p99),
        n(s.p999),
        n(s.max),
        if has { format!("{:.1}", s.mean) } else { String::new() },
        r.cpu_percent.map(|c| format!("{c:.2}")).unwrap_or_default(),
        ratio(BenchTransport::Uds, false),
        ratio(BenchTransport::Crossbeam, false),
        ratio(BenchTransport::Uds, true),
        ratio(BenchTransport::Crossbeam, true),
        r.error.clone().unwrap_or_default(),
    ];
    fields.iter().map(|f| csv_field(f)).collect::<Vec<_>>().join(",")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::{Part, Placement};

    #[test]
    fn interval_logs_have_one_line_per_second() {
        let mut log = IntervalLog::new(0, "test");
        for i in 0..35u64 {
            log.record(1000 + i);
            log.maybe_flush(i * 100_000_000);
        }
        let text = log.finish(3_500_000_000);
        let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#') && !l.starts_with('"')).collect();
        assert_eq!(data.len(), 4, "{text}");
        assert!(text.contains(
            "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\""
        ));
        // Each value is recorded before the flush at its time, so the value at 1 s is the first interval's.
        let counts: Vec<u64> = interval_log::parse(text.as_bytes()).iter().map(|i| i.hist.len()).collect();
        assert_eq!(counts, [11, 10, 10, 4], "{text}");
    }

    #[test]
    fn csv_lines_match_the_header() {
        let mut r = Row::new(
            Part::Payload,
            "one_way",
            BenchTransport::Uds,
            "block",
            Placement::SameCore,
            "SCHED_OTHER",
            "a, b",
            8,
        );
        r.hist.record(5);
        r.error = Some("x \"y\"".into());
        let line = csv_line(&r);
        assert!(line.contains("\"a, b\"") && line.contains("\"x \"\"y\"\"\""), "{line}");
        let unquoted = line.replace("\"a, b\"", "ab");
        assert_eq!(unquoted.split(',').count(), CSV_HEADER.split(',').count());
    }
}
