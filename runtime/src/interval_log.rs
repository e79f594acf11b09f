//! HdrHistogram interval logs (`.hlog`): one latency histogram per interval,
//! in the format of HdrHistogram's `HistogramLogWriter`, so that
//! `HistogramLogProcessor` and the other standard tools read them.
//!
//! Both directions go through `hdrhistogram::serialization::interval_log`;
//! this module adds what the crate leaves to its user: when an interval
//! closes, appending to the log of an earlier incarnation, the header, and
//! a reader that skips a line it cannot parse instead of stopping there.
//!
//! ```text
//! #[Histogram log: loop latency (…), values in ns]
//! #[StartTimestamp: CLOCK_MONOTONIC seconds; Interval_Max in ns]
//! "StartTimestamp","Interval_Length","Interval_Max","Interval_Compressed_Histogram"
//! 5012.344,1.000,412345.000,HISTFAAAAC…
//! ```
//!
//! A log on disk ([`IntervalLog::open`]) stamps its intervals with
//! CLOCK_MONOTONIC seconds, so the intervals of every incarnation that
//! appended to it line up on one clock. A log in memory
//! ([`IntervalLog::in_memory`]) counts seconds from its start and names
//! that start in a `#[StartTime: …]` header, as the Java writer does.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::{Duration, SystemTime};

use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::serialization::interval_log::{
    IntervalLogIterator, IntervalLogWriterBuilder, LogEntry, LogIteratorError,
};

use crate::latency::LatencyHistogram;

/// The column legend HdrHistogram's writer puts above the intervals.
pub const LEGEND: &str =
    "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"";

/// An interval log being written: it closes an interval once it is
/// `every` long, writing the histogram it is handed and resetting it, and
/// keeps the sum of every interval it wrote ([`IntervalLog::total`]).
pub struct IntervalLog<W: Write> {
    out: W,
    serializer: V2DeflateSerializer,
    every_ns: u64,
    /// Timestamps in the log are seconds since this CLOCK_MONOTONIC instant.
    base_ns: u64,
    /// Start of the interval being recorded, CLOCK_MONOTONIC ns.
    last_ns: u64,
    total: LatencyHistogram,
}

impl<W: Write> std::fmt::Debug for IntervalLog<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IntervalLog")
            .field("every_ns", &self.every_ns)
            .field("base_ns", &self.base_ns)
            .field("last_ns", &self.last_ns)
            .field("total", &self.total.len())
            .finish_non_exhaustive()
    }
}

impl IntervalLog<BufWriter<File>> {
    /// Opens the log at `path` for appending (a restarted incarnation
    /// continues its predecessor's log), writing the header only if the
    /// file is new or empty. The first interval starts at `now_ns`
    /// (CLOCK_MONOTONIC); interval start times are CLOCK_MONOTONIC seconds.
    /// `what` describes the values, e.g. `"loop latency"`.
    pub fn open(path: &Path, what: &str, every: Duration, now_ns: u64) -> io::Result<Self> {
        let mut file = OpenOptions::new().create(true).read(true).append(true).open(path)?;
        let len = file.metadata()?.len();
        // A predecessor killed in the middle of a line left it unfinished:
        // end it, so that our first interval starts a line of its own.
        let torn = len > 0 && {
            let mut last = [0u8];
            file.seek(SeekFrom::Start(len - 1))?;
            file.read_exact(&mut last)?;
            last[0] != b'\n'
        };
        let mut log = Self::new(BufWriter::new(file), every, 0, now_ns);
        if len == 0 {
            log.write_header(what, "CLOCK_MONOTONIC seconds", None)?;
        } else if torn {
            log.out.write_all(b"\n")?;
        }
        log.out.flush()?;
        Ok(log)
    }
}

impl IntervalLog<Vec<u8>> {
    /// A log in memory whose time 0 is CLOCK_MONOTONIC `start_ns`, which is
    /// also where its first interval starts. Its `#[StartTime: …]` header
    /// is that instant in seconds since the epoch.
    pub fn in_memory(what: &str, every: Duration, start_ns: u64) -> Self {
        let ago = Duration::from_nanos(etcosim_ipc::clock::now_ns().saturating_sub(start_ns));
        let start_time = SystemTime::now().checked_sub(ago).unwrap_or_else(SystemTime::now);
        let mut log = Self::new(Vec::new(), every, start_ns, start_ns);
        // Writing into a Vec cannot fail.
        let _ = log.write_header(what, "seconds since StartTime", Some(start_time));
        log
    }

    /// The log's text so far.
    pub fn text(&self) -> &str {
        // Only UTF-8 header text and base64 lines are ever written.
        std::str::from_utf8(&self.out).unwrap_or_default()
    }
}

impl<W: Write> IntervalLog<W> {
    fn new(out: W, every: Duration, base_ns: u64, now_ns: u64) -> Self {
        let every_ns = u64::try_from(every.as_nanos()).unwrap_or(u64::MAX).max(1);
        let serializer = V2DeflateSerializer::new();
        Self { out, serializer, every_ns, base_ns, last_ns: now_ns, total: LatencyHistogram::new() }
    }

    fn write_header(&mut self, what: &str, stamps: &str, start_time: Option<SystemTime>) -> io::Result<()> {
        let mut header = IntervalLogWriterBuilder::new();
        header.add_comment(&format!("[Histogram log: {what}, values in ns]"));
        header.add_comment(&format!("[StartTimestamp: {stamps}; Interval_Max in ns]"));
        if let Some(t) = start_time {
            header.with_start_time(t);
        }
        header.begin_log_with(&mut self.out, &mut self.serializer)?;
        writeln!(self.out, "{LEGEND}")
    }

    /// Closes the interval if it is `every` old at `now_ns` (CLOCK_MONOTONIC):
    /// writes `current` as its histogram and resets it. Returns whether it did.
    #[inline]
    pub fn maybe_flush(&mut self, now_ns: u64, current: &mut LatencyHistogram) -> io::Result<bool> {
        if now_ns.saturating_sub(self.last_ns) < self.every_ns {
            return Ok(false);
        }
        self.flush_now(now_ns, current)?;
        Ok(true)
    }

    /// Closes the interval at `now_ns` however long it is (at the end of a
    /// run): writes `current`, adds it to the total and resets it.
    pub fn flush_now(&mut self, now_ns: u64, current: &mut LatencyHistogram) -> io::Result<()> {
        let start = Duration::from_nanos(self.last_ns.saturating_sub(self.base_ns));
        let length = Duration::from_nanos(now_ns.saturating_sub(self.last_ns));
        // A builder with no header writes nothing: a writer for one line.
        IntervalLogWriterBuilder::new()
            .begin_log_with(&mut self.out, &mut self.serializer)?
            .write_histogram(current.inner(), start, length, None)
            .map_err(io::Error::other)?;
        self.out.flush()?;
        self.total.add(current);
        current.reset();
        self.last_ns = now_ns;
        Ok(())
    }

    /// Every interval written so far, summed (not the one being recorded).
    pub fn total(&self) -> &LatencyHistogram {
        &self.total
    }

    /// The writer, for a log in memory its bytes.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// One interval read back from a log.
#[derive(Clone, Debug)]
pub struct Interval {
    /// Start, in seconds, as the log has it (CLOCK_MONOTONIC for
    /// [`IntervalLog::open`], since `StartTime` for [`IntervalLog::in_memory`]).
    pub start_s: f64,
    /// Length, s (the last one of a run is usually short).
    pub length_s: f64,
    /// The values recorded in it.
    pub hist: LatencyHistogram,
}

/// The intervals of the log at `path`; none if it cannot be read.
pub fn read(path: &Path) -> Vec<Interval> {
    std::fs::read(path).map(|bytes| parse(&bytes)).unwrap_or_default()
}

/// The intervals of a log's bytes, in order. A line that does not parse,
/// or whose histogram does not decode, counts as no interval; the lines
/// after it are still read.
pub fn parse(bytes: &[u8]) -> Vec<Interval> {
    let mut intervals = Vec::new();
    let mut rest = bytes;
    while !rest.is_empty() {
        let mut skip_from = None;
        for entry in IntervalLogIterator::new(rest) {
            match entry {
                Ok(LogEntry::Interval(i)) => {
                    if let Ok(hist) = LatencyHistogram::from_hlog_base64(i.encoded_histogram()) {
                        let (start_s, length_s) =
                            (i.start_timestamp().as_secs_f64(), i.duration().as_secs_f64());
                        intervals.push(Interval { start_s, length_s, hist });
                    }
                }
                Ok(LogEntry::StartTime(_) | LogEntry::BaseTime(_)) => {}
                Err(LogIteratorError::ParseError { offset }) => skip_from = Some(offset),
            }
        }
        // The iterator stops at the first line it cannot parse: go on after it.
        let Some(offset) = skip_from else { break };
        rest = match rest[offset..].iter().position(|&b| b == b'\n') {
            Some(nl) => &rest[offset + nl + 1..],
            None => &[],
        };
    }
    intervals
}

#[cfg(test)]
mod tests {
    use super::*;

    const SECOND: u64 = 1_000_000_000;

    fn recorded(values: impl IntoIterator<Item = u64>) -> LatencyHistogram {
        let mut h = LatencyHistogram::new();
        for v in values {
            h.record(v);
        }
        h
    }

    /// Writes `counts[i]` values into interval `i` (one per second from
    /// `t0`), as one incarnation does, and closes the last at the end.
    fn incarnation(path: &Path, t0: u64, counts: &[u64]) -> LatencyHistogram {
        let mut log = IntervalLog::open(path, "test latency", Duration::from_secs(1), t0).unwrap();
        let mut current = LatencyHistogram::new();
        for (i, &n) in counts.iter().enumerate() {
            let start = t0 + i as u64 * SECOND;
            for k in 0..n {
                current.record(10_000 + k);
                // Polled within the interval: nothing closes before a second.
                assert!(!log.maybe_flush(start + SECOND / 2, &mut current).unwrap());
            }
            if i + 1 < counts.len() {
                assert!(log.maybe_flush(start + SECOND, &mut current).unwrap());
                assert!(current.is_empty());
            } else {
                log.flush_now(start + SECOND / 4, &mut current).unwrap();
            }
        }
        log.total().clone()
    }

    #[test]
    fn two_incarnations_append_and_every_interval_reads_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("loop.hlog");
        let first = incarnation(&path, 5_000 * SECOND, &[3, 0, 7]);
        assert_eq!(first.len(), 10);
        // The second incarnation starts 4 s later on the same clock.
        let second = incarnation(&path, 5_004 * SECOND, &[2, 5]);
        assert_eq!(second.len(), 7);

        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches(LEGEND).count(), 1, "one header for both incarnations:\n{text}");
        assert!(text.starts_with("#[Histogram log: test latency, values in ns]\n"), "{text}");
        let read = read(&path);
        let got: Vec<(f64, f64, u64)> = read.iter().map(|i| (i.start_s, i.length_s, i.hist.len())).collect();
        assert_eq!(
            got,
            [(5000.0, 1.0, 3), (5001.0, 1.0, 0), (5002.0, 0.25, 7), (5004.0, 1.0, 2), (5005.0, 0.25, 5)]
        );
        // The values themselves, not just their number.
        assert_eq!(read[2].hist.summary(), recorded(10_000..10_007).summary());
        assert_eq!(read[4].hist.summary(), recorded(10_000..10_005).summary());
    }

    #[test]
    fn a_torn_last_line_costs_only_that_interval() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("loop.hlog");
        incarnation(&path, 100 * SECOND, &[4, 4]);
        // A kill -9 in the middle of the next line.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"102.000,1.0").unwrap();
        drop(f);
        incarnation(&path, 110 * SECOND, &[6]);
        let counts: Vec<u64> = read(&path).iter().map(|i| i.hist.len()).collect();
        assert_eq!(counts, [4, 4, 6]);
    }

    #[test]
    fn lines_that_do_not_parse_are_skipped_and_the_rest_is_read() {
        let h = recorded([20_000, 30_000]);
        let text = format!(
            "#[comment]\n{LEGEND}\n100.0,10.0,0.03,{b}\n110.0,10.0,0.0,not-base64\n120.0,x,0.0,{b}\n\
             130.0,10.0,0.03,{b}\n",
            b = h.to_hlog_base64()
        );
        let got: Vec<(f64, u64)> = parse(text.as_bytes()).iter().map(|i| (i.start_s, i.hist.len())).collect();
        assert_eq!(got, [(100.0, 2), (130.0, 2)]);
        assert!(read(Path::new("/nonexistent/loop.hlog")).is_empty());
    }

    #[test]
    fn logs_in_memory_count_from_their_start_and_name_it() {
        let mut log = IntervalLog::in_memory("round trip", Duration::from_secs(1), 7 * SECOND);
        let mut current = recorded([1_000, 2_000, 3_000]);
        assert!(!log.maybe_flush(7 * SECOND + SECOND / 2, &mut current).unwrap());
        assert!(log.maybe_flush(8 * SECOND, &mut current).unwrap());
        current.record(4_000);
        log.flush_now(8 * SECOND + SECOND / 2, &mut current).unwrap();
        assert_eq!(log.total().len(), 4);
        let text = log.text().to_string();
        assert!(text.contains("#[StartTime: ") && text.contains(LEGEND), "{text}");
        let bytes = log.into_inner();
        // The crate's own reader sees the StartTime and both intervals.
        let entries: Vec<_> = IntervalLogIterator::new(&bytes).collect::<Result<_, _>>().unwrap();
        assert!(matches!(entries[0], LogEntry::StartTime(t) if t.as_secs() > 1_700_000_000));
        let got: Vec<(f64, f64, u64)> =
            parse(&bytes).iter().map(|i| (i.start_s, i.length_s, i.hist.len())).collect();
        assert_eq!(got, [(0.0, 1.0, 3), (1.0, 0.5, 1)]);
        // Interval_Max is the histogram's max in ns.
        let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#') && !l.starts_with('"')).collect();
        assert!(data[0].starts_with("0.000,1.000,3001.000,"), "{}", data[0]);
    }
}
