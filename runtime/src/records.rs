//! Per-event records streamed to CSV while the run goes on.
//!
//! The detector writes one row per event it sent, the plant one row per
//! control update it applied; the launcher joins them by event index into
//! `events.csv`. Rows go through a buffered file, not a growing vector, so
//! a process's memory does not depend on how long it runs.
//!
//! A kill -9 loses what is still in the buffer. [`RecordWriter::flush_due`]
//! writes it out once the last write is [`FLUSH_INTERVAL_NS`] old, and the
//! processes call it on every tick or sample, so at most the rows of the
//! last millisecond and one tick are lost: with rare events that is the
//! last event's row, as when every row was written at once (at 1 kHz with
//! an event every tick, the last two), and at 20 kHz with an event every
//! tick one `write` carries about 20 rows instead of one each (measured:
//! the system call was 3–4 µs of the detector's 4 µs from receive to
//! publish, every tick).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use etcosim_ipc::clock::now_ns;

/// How old the last write of a record file may be before
/// [`RecordWriter::flush_due`] writes the buffered rows: 1 ms.
pub const FLUSH_INTERVAL_NS: u64 = 1_000_000;

/// A CSV file written row by row.
pub struct RecordWriter {
    out: BufWriter<File>,
    /// When the buffered rows were last written to the file.
    flushed_ns: u64,
}

impl RecordWriter {
    /// Creates (or, for a restarted process, appends to) `path`, writing
    /// `header` if the file is new.
    pub fn open(path: &Path, header: &str) -> io::Result<Self> {
        let existed = path.exists() && std::fs::metadata(path).map(|m| m.len() > 0).unwrap_or(false);
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
        let mut out = BufWriter::with_capacity(64 * 1024, file);
        if !existed {
            writeln!(out, "{header}")?;
        }
        Ok(Self { out, flushed_ns: 0 })
    }

    /// The underlying writer (write one row, ending in a newline).
    pub fn row(&mut self) -> &mut impl Write {
        &mut self.out
    }

    /// Writes the buffered rows to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        if !self.out.buffer().is_empty() {
            self.flushed_ns = now_ns();
        }
        self.out.flush()
    }

    /// Writes the buffered rows to the file if the last write is at least
    /// [`FLUSH_INTERVAL_NS`] older than `now_ns`; otherwise leaves them for a
    /// later call (a system call saved on a busy event path).
    #[inline]
    pub fn flush_due(&mut self, now_ns: u64) -> io::Result<()> {
        if self.out.buffer().is_empty() || now_ns.saturating_sub(self.flushed_ns) < FLUSH_INTERVAL_NS {
            return Ok(());
        }
        self.flushed_ns = now_ns;
        self.out.flush()
    }
}

/// Header of the detector's event records.
pub const DETECTOR_EVENTS_HEADER: &str =
    "index,tick,t,state_seq,state_sent_ns,state_received_ns,event_sent_ns,x";

/// Header of the plant's control records.
pub const PLANT_CONTROLS_HEADER: &str = "detector_incarnation,index,state_tick,applied_tick,fraction,state_sent_ns,state_received_ns,event_sent_ns,event_received_ns,control_sent_ns,control_received_ns,u";

/// Writes a vector as `;`-separated shortest round-trip floats (one CSV field).
pub fn write_vector<W: Write>(w: &mut W, v: &[f64]) -> io::Result<()> {
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            write!(w, ";")?;
        }
        write!(w, "{x:?}")?;
    }
    Ok(())
}

/// Parses a vector written by [`write_vector`].
pub fn parse_vector(field: &str) -> Option<Vec<f64>> {
    if field.is_empty() {
        return Some(Vec::new());
    }
    field.split(';').map(|s| s.parse().ok()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vectors_round_trip_bit_for_bit() {
        let v = vec![0.1 + 0.2, -1e-300, 1.0 / 3.0];
        let mut out = Vec::new();
        write_vector(&mut out, &v).unwrap();
        let back = parse_vector(std::str::from_utf8(&out).unwrap()).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn rows_wait_in_the_buffer_until_the_last_write_is_a_millisecond_old() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        let mut w = RecordWriter::open(&p, "a").unwrap();
        let on_disk = || std::fs::read_to_string(&p).unwrap();
        let t0 = 10 * FLUSH_INTERVAL_NS;
        writeln!(w.row(), "1").unwrap();
        w.flush_due(t0).unwrap();
        assert_eq!(on_disk(), "a\n1\n", "the first write is long after the last (none)");
        writeln!(w.row(), "2").unwrap();
        w.flush_due(t0 + FLUSH_INTERVAL_NS - 1).unwrap();
        assert_eq!(on_disk(), "a\n1\n", "too soon: buffered");
        writeln!(w.row(), "3").unwrap();
        w.flush_due(t0 + FLUSH_INTERVAL_NS).unwrap();
        assert_eq!(on_disk(), "a\n1\n2\n3\n", "due: both rows in one write");
        writeln!(w.row(), "4").unwrap();
        w.flush().unwrap();
        assert_eq!(on_disk(), "a\n1\n2\n3\n4\n", "flush writes whatever is buffered");
    }

    #[test]
    fn a_reopened_file_keeps_one_header() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.csv");
        {
            let mut w = RecordWriter::open(&p, "a,b").unwrap();
            writeln!(w.row(), "1,2").unwrap();
        }
        {
            let mut w = RecordWriter::open(&p, "a,b").unwrap();
            writeln!(w.row(), "3,4").unwrap();
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n1,2\n3,4\n");
    }
}
