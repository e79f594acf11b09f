//! The recording of a run: every message a process received and sent, with
//! its CLOCK_MONOTONIC stamp, in `record/<role>-<incarnation>.rec` in the run
//! folder (`etcosim run --record`), for `etcosim log` and `etcosim replay`.
//!
//! **Format.** A file is a sequence of frames `[len: u32 LE][check: u32 LE]
//! [postcard bytes]`, `check` being the low 32 bits of FNV-1a over the bytes.
//! The first frame is a [`FileHeader`], every further one a [`Record`].
//! A process killed in the middle of a write leaves a torn last frame: the
//! reader stops there and says so ([`RecordedFile::torn`]).
//!
//! **Off the hot path.** The loop only copies a message into a batch in
//! memory ([`record`]); a full batch, and the batch of each second (the
//! stage's idle step), is handed to a writer thread that runs under
//! `SCHED_IDLE`, frames and writes it. The hand-off never blocks: when the
//! writer falls behind by more than [`MAX_PENDING_BATCHES`] batches, the loop
//! keeps filling its batch up to [`MAX_BATCH`] records and then drops
//! (counted in [`RecordStats::dropped`], reported, never silent). A `kill -9`
//! loses the records not yet handed off: at most the last second.
//!
//! The recorder of a process is installed per thread ([`install`]), so the
//! runtime's receive step and [`crate::stage::Port::publish`] reach it
//! without a handle threaded through every role, and the benchmark's three
//! roles on three threads of one process each have their own.

use etcosim_core::wire::{ControlUpdate, EventSample, Header, StateSample, Verdict, fnv1a};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

/// Records per batch before it is handed to the writer.
pub const BATCH: usize = 1024;
/// Batches handed off and not yet written before the loop stops handing off.
pub const MAX_PENDING_BATCHES: usize = 8;
/// Records a batch may grow to while the writer is behind; beyond, records are dropped.
pub const MAX_BATCH: usize = 64 * BATCH;

/// Name of the folder of the recording in the run folder.
pub const RECORD_DIR: &str = "record";

/// A message as it went over the wire.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Wire {
    /// Plant → detector.
    State(StateSample),
    /// Detector → controller.
    Event(EventSample),
    /// Controller → plant.
    Control(ControlUpdate),
    /// Detector → plant (lockstep).
    Verdict(Verdict),
}

impl Wire {
    /// The message's header.
    pub fn header(&self) -> &Header {
        match self {
            Wire::State(m) => &m.header,
            Wire::Event(m) => &m.header,
            Wire::Control(m) => &m.header,
            Wire::Verdict(m) => &m.header,
        }
    }

    /// The channel's name (`state`, `event`, `control`, `verdict`).
    pub fn channel(&self) -> &'static str {
        match self {
            Wire::State(_) => "state",
            Wire::Event(_) => "event",
            Wire::Control(_) => "control",
            Wire::Verdict(_) => "verdict",
        }
    }
}

/// A message type that can be recorded.
pub trait Recordable: Copy {
    /// The message as a [`Wire`] value.
    fn wire(&self) -> Wire;
}

macro_rules! recordable {
    ($($t:ty => $v:ident),*) => {$(
        impl Recordable for $t {
            #[inline]
            fn wire(&self) -> Wire {
                Wire::$v(*self)
            }
        }
    )*};
}
recordable!(StateSample => State, EventSample => Event, ControlUpdate => Control, Verdict => Verdict);

/// Whether the process received or sent a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// Taken from the channel.
    Received,
    /// Published on the channel.
    Sent,
}

impl Direction {
    /// `received` or `sent`.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Received => "received",
            Direction::Sent => "sent",
        }
    }
}

/// One recorded message.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Received or sent.
    pub direction: Direction,
    /// CLOCK_MONOTONIC ns when it was received, or when it was filled for sending.
    pub at_ns: u64,
    /// The message, bit for bit.
    pub message: Wire,
}

/// The first frame of a recording file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FileHeader {
    /// Format tag, [`FORMAT`].
    pub format: String,
    /// `plant`, `detector` or `controller`.
    pub role: String,
    /// The recording process's incarnation.
    pub incarnation: u32,
    /// The run id.
    pub run_id: String,
}

/// The format tag written into every file header.
pub const FORMAT: &str = "etcosim-record/1";

/// What a recorder did, for the part of the report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecordStats {
    /// Records handed to the writer.
    pub recorded: u64,
    /// Records dropped because the writer fell behind.
    pub dropped: u64,
}

/// A process's recorder: the batch the loop fills and the writer thread.
pub struct Recorder {
    batch: Vec<Record>,
    to_writer: Option<SyncSender<Vec<Record>>>,
    spare: Receiver<Vec<Record>>,
    writer: Option<JoinHandle<io::Result<()>>>,
    stats: RecordStats,
    path: PathBuf,
}

impl Recorder {
    /// Creates `record/<role>-<incarnation>.rec` in `run_dir` and starts its writer.
    pub fn create(run_dir: &Path, role: &str, incarnation: u32, run_id: &str) -> io::Result<Recorder> {
        let dir = run_dir.join(RECORD_DIR);
        std::fs::create_dir_all(&dir)?;
        let path = dir.join(format!("{role}-{incarnation}.rec"));
        let mut out = BufWriter::with_capacity(256 * 1024, std::fs::File::create(&path)?);
        let header =
            FileHeader { format: FORMAT.into(), role: role.into(), incarnation, run_id: run_id.into() };
        write_frame(&mut out, &postcard::to_stdvec(&header).map_err(io::Error::other)?)?;
        out.flush()?;
        let (to_writer, batches) = sync_channel::<Vec<Record>>(MAX_PENDING_BATCHES);
        let (give_back, spare) = sync_channel::<Vec<Record>>(MAX_PENDING_BATCHES + 1);
        let writer = std::thread::Builder::new().name(format!("{role}-recorder")).spawn(move || {
            // Below every loop thread: it runs in the time they leave.
            let _ = etcosim_ipc::rt::set_idle_scheduling();
            for mut batch in batches {
                for r in &batch {
                    write_frame(&mut out, &postcard::to_stdvec(r).map_err(io::Error::other)?)?;
                }
                out.flush()?;
                batch.clear();
                let _ = give_back.try_send(batch);
            }
            out.flush()
        })?;
        Ok(Recorder {
            batch: Vec::with_capacity(BATCH),
            to_writer: Some(to_writer),
            spare,
            writer: Some(writer),
            stats: RecordStats::default(),
            path,
        })
    }

    /// The file it writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Adds one record to the batch (a copy; no allocation below [`BATCH`]).
    #[inline]
    pub fn push(&mut self, direction: Direction, at_ns: u64, message: Wire) {
        if self.batch.len() >= MAX_BATCH {
            self.stats.dropped += 1;
            return;
        }
        self.batch.push(Record { direction, at_ns, message });
        if self.batch.len() >= BATCH && self.batch.len().is_multiple_of(BATCH) {
            self.hand_off();
        }
    }

    /// Hands the batch to the writer if it has room (never blocks).
    pub fn hand_off(&mut self) {
        let Some(tx) = &self.to_writer else { return };
        if self.batch.is_empty() {
            return;
        }
        let next = self.spare.try_recv().unwrap_or_else(|_| Vec::with_capacity(BATCH));
        let full = std::mem::replace(&mut self.batch, next);
        let n = full.len() as u64;
        match tx.try_send(full) {
            Ok(()) => self.stats.recorded += n,
            Err(TrySendError::Full(back) | TrySendError::Disconnected(back)) => {
                // The writer is behind: keep the records and try again later.
                let fresh = std::mem::replace(&mut self.batch, back);
                drop(fresh);
            }
        }
    }

    /// Hands off what is left, waits for the writer and returns what was recorded.
    pub fn finish(mut self) -> io::Result<RecordStats> {
        if let Some(tx) = self.to_writer.take() {
            let rest = std::mem::take(&mut self.batch);
            self.stats.recorded += rest.len() as u64;
            // The loop is over: waiting for the writer is fine now.
            let _ = tx.send(rest);
        }
        if let Some(w) = self.writer.take() {
            w.join().map_err(|_| io::Error::other("the recorder's writer panicked"))??;
        }
        Ok(self.stats)
    }
}

fn write_frame(out: &mut impl Write, bytes: &[u8]) -> io::Result<()> {
    let len = u32::try_from(bytes.len()).map_err(io::Error::other)?;
    out.write_all(&len.to_le_bytes())?;
    out.write_all(&(fnv1a(bytes) as u32).to_le_bytes())?;
    out.write_all(bytes)
}

thread_local! {
    static RECORDER: RefCell<Option<Recorder>> = const { RefCell::new(None) };
}

/// Installs `r` as this thread's recorder. Keep the guard for the life of
/// the loop: dropped (also on an early return), it finishes the recorder, so
/// a stage that stops on an error still writes what it recorded.
pub fn install(r: Recorder) -> Installed {
    RECORDER.with(|c| *c.borrow_mut() = Some(r));
    Installed
}

/// Installs a recorder for `role` on this thread if `config` asks for one
/// (`--record`); keep the guard for the life of the loop.
pub fn start(
    config: &crate::config::ProcessConfig,
    role: crate::config::Role,
) -> io::Result<Option<Installed>> {
    if !config.record {
        return Ok(None);
    }
    let r = Recorder::create(&config.out_dir, role.name(), config.incarnation, config.run_id.as_str())?;
    Ok(Some(install(r)))
}

/// Finishes this thread's recorder, if still installed, when dropped.
#[must_use = "the recorder is finished when this guard is dropped"]
pub struct Installed;

impl Drop for Installed {
    fn drop(&mut self) {
        let _ = finish();
    }
}

/// Records `m` if this thread has a recorder (a few ns when it has none).
#[inline]
pub fn record<M: Recordable>(direction: Direction, at_ns: u64, m: &M) {
    RECORDER.with(|c| {
        if let Ok(mut r) = c.try_borrow_mut()
            && let Some(r) = r.as_mut()
        {
            r.push(direction, at_ns, m.wire());
        }
    });
}

/// Records a message being sent, stamped now (the clock is read only when recording).
#[inline]
pub fn record_sent<M: Recordable>(m: &M) {
    RECORDER.with(|c| {
        if let Ok(mut r) = c.try_borrow_mut()
            && let Some(r) = r.as_mut()
        {
            r.push(Direction::Sent, etcosim_ipc::clock::now_ns(), m.wire());
        }
    });
}

/// Finishes this thread's recorder, if any, and notes in `part` what it
/// recorded (or why the recording is incomplete).
pub fn finish_into(part: &mut crate::part::ProcessPart) {
    let now = etcosim_ipc::clock::now_ns();
    match finish() {
        None => {}
        Some(Ok(s)) => {
            part.recording = Some(crate::part::RecordingFigures { recorded: s.recorded, dropped: s.dropped });
            if s.dropped > 0 {
                part.notes.push((now, format!("the recorder fell behind and dropped {} records", s.dropped)));
            }
        }
        Some(Err(e)) => part.notes.push((now, format!("the recording is incomplete: {e}"))),
    }
}

/// Hands this thread's batch to its writer (the stage's once-a-second step).
pub fn hand_off() {
    RECORDER.with(|c| {
        if let Ok(mut r) = c.try_borrow_mut()
            && let Some(r) = r.as_mut()
        {
            r.hand_off();
        }
    });
}

/// Removes this thread's recorder, finishing it; `None` if it had none.
pub fn finish() -> Option<io::Result<RecordStats>> {
    RECORDER.with(|c| c.borrow_mut().take()).map(Recorder::finish)
}

/// One recording file, read back.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedFile {
    /// The file.
    pub path: PathBuf,
    /// Its header.
    pub header: FileHeader,
    /// Every whole record, in the order written.
    pub records: Vec<Record>,
    /// Whether the file ended in a torn frame (a process killed mid-write).
    pub torn: bool,
    /// A whole frame that fails its check (or does not decode) with more of
    /// the file after it: damage, not a kill (which only tears the last
    /// frame). Says which record and where; the records after it are not read.
    pub corrupt: Option<String>,
}

/// Reads one recording file; stops cleanly at a torn tail.
pub fn read_file(path: &Path) -> io::Result<RecordedFile> {
    let bytes = std::fs::read(path)?;
    let mut frames = Frames { rest: &bytes, torn: false, bad_whole_frame: false };
    let bad = |what: &str| io::Error::new(io::ErrorKind::InvalidData, format!("{}: {what}", path.display()));
    let first = frames.next().ok_or_else(|| bad("no header frame (not a recording)"))?;
    let header: FileHeader = postcard::from_bytes(first).map_err(|_| bad("unreadable header frame"))?;
    if header.format != FORMAT {
        return Err(bad(&format!("format {:?}, this etcosim reads {FORMAT:?}", header.format)));
    }
    let mut records = Vec::new();
    let mut unreadable = false;
    for f in frames.by_ref() {
        match postcard::from_bytes::<Record>(f) {
            Ok(r) => records.push(r),
            Err(_) => {
                unreadable = true;
                break;
            }
        }
    }
    let torn = frames.torn || unreadable;
    let at = bytes.len() - frames.rest.len();
    let corrupt = (frames.bad_whole_frame || unreadable && !frames.rest.is_empty()).then(|| {
        format!("record {} (byte {at}) is corrupt and the file goes on after it", records.len() + 1)
    });
    Ok(RecordedFile { path: path.to_path_buf(), header, records, torn, corrupt })
}

/// Reads every recording file of a run folder, sorted by role and incarnation.
pub fn read_run(run_dir: &Path) -> io::Result<Vec<RecordedFile>> {
    let dir = run_dir.join(RECORD_DIR);
    let entries = std::fs::read_dir(&dir).map_err(|e| {
        io::Error::new(e.kind(), format!("{}: no recording here (run with --record): {e}", dir.display()))
    })?;
    let mut files = Vec::new();
    for e in entries {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "rec") {
            files.push(read_file(&p)?);
        }
    }
    files.sort_by(|a, b| {
        (a.header.role.as_str(), a.header.incarnation).cmp(&(b.header.role.as_str(), b.header.incarnation))
    });
    Ok(files)
}

/// Iterates over whole frames; marks `torn` on a short or corrupt one.
struct Frames<'a> {
    rest: &'a [u8],
    torn: bool,
    /// The frame it stopped at was whole, failed its check, and more follows.
    bad_whole_frame: bool,
}

impl<'a> Iterator for Frames<'a> {
    type Item = &'a [u8];
    fn next(&mut self) -> Option<&'a [u8]> {
        if self.torn || self.rest.is_empty() {
            return None;
        }
        if self.rest.len() < 8 {
            self.torn = true;
            return None;
        }
        let len = u32::from_le_bytes(self.rest[..4].try_into().ok()?) as usize;
        let check = u32::from_le_bytes(self.rest[4..8].try_into().ok()?);
        let Some(body) = self.rest.get(8..8 + len) else {
            self.torn = true;
            return None;
        };
        if fnv1a(body) as u32 != check {
            self.torn = true;
            self.bad_whole_frame = self.rest.len() > 8 + len;
            return None;
        }
        self.rest = &self.rest[8 + len..];
        Some(body)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64) -> StateSample {
        let mut s = StateSample::default();
        s.header.seq = seq;
        s.header.tick = seq;
        s.header.t = seq as f64 * 1e-3;
        s.n = 2;
        s.x[0] = 0.1 + seq as f64;
        s.x[1] = -1e-300;
        s.stamps.state_sent_ns = 1_000 + seq;
        s
    }

    #[test]
    fn records_round_trip_bit_for_bit_across_batches() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), "detector", 0, "t").unwrap();
        let n = 3 * BATCH as u64 + 7;
        for i in 0..n {
            r.push(Direction::Received, 10 + i, state(i).wire());
        }
        let stats = r.finish().unwrap();
        assert_eq!(stats, RecordStats { recorded: n, dropped: 0 });
        let files = read_run(dir.path()).unwrap();
        assert_eq!(files.len(), 1);
        let f = &files[0];
        assert_eq!((f.header.role.as_str(), f.header.incarnation, f.torn), ("detector", 0, false));
        assert_eq!(f.records.len() as u64, n);
        for (i, rec) in f.records.iter().enumerate() {
            assert_eq!(rec.message, Wire::State(state(i as u64)), "record {i}");
            assert_eq!(rec.at_ns, 10 + i as u64);
        }
    }

    #[test]
    fn a_torn_tail_is_cut_cleanly_at_every_length() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), "plant", 1, "t").unwrap();
        for i in 0..3 {
            r.push(Direction::Sent, i, state(i).wire());
        }
        let path = r.path().to_path_buf();
        r.finish().unwrap();
        let whole = std::fs::read(&path).unwrap();
        let full = read_file(&path).unwrap();
        assert_eq!((full.records.len(), full.torn), (3, false));
        // Cut the file at every byte of its last record: two whole records
        // and a torn flag, never an error or a garbled third.
        let last_len = postcard::to_stdvec(&full.records[2]).unwrap().len() + 8;
        for cut in 1..last_len {
            std::fs::write(&path, &whole[..whole.len() - cut]).unwrap();
            let f = read_file(&path).unwrap();
            assert_eq!((f.records.len(), f.torn), (2, true), "cut {cut}");
            assert_eq!(f.records[..], full.records[..2]);
        }
        // A flipped byte in the last record is a torn tail too, not a wrong record.
        let mut flipped = whole.clone();
        let at = whole.len() - 3;
        flipped[at] ^= 0x40;
        std::fs::write(&path, &flipped).unwrap();
        let f = read_file(&path).unwrap();
        assert_eq!((f.records.len(), f.torn), (2, true));
        assert_eq!(f.corrupt, None, "the last frame: a torn tail");
    }

    #[test]
    fn a_damaged_record_inside_the_file_is_corrupt_not_torn() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::create(dir.path(), "plant", 0, "t").unwrap();
        for i in 0..3 {
            r.push(Direction::Sent, i, state(i).wire());
        }
        let path = r.path().to_path_buf();
        r.finish().unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // The second record's last byte: whole frames follow it.
        let third = postcard::to_stdvec(&read_file(&path).unwrap().records[2]).unwrap().len() + 8;
        let at = bytes.len() - third - 1;
        bytes[at] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let f = read_file(&path).unwrap();
        assert_eq!(f.records.len(), 1);
        let why = f.corrupt.expect("a damaged record in the middle is corrupt");
        assert!(why.starts_with("record 2 (byte "), "{why}");
    }

    #[test]
    fn the_thread_recorder_records_only_once_installed() {
        let dir = tempfile::tempdir().unwrap();
        record(Direction::Sent, 1, &state(0));
        assert!(finish().is_none(), "nothing installed, nothing recorded");
        let _installed = install(Recorder::create(dir.path(), "controller", 0, "t").unwrap());
        record(Direction::Sent, 2, &state(1));
        hand_off();
        record(Direction::Received, 3, &Verdict::default());
        assert_eq!(finish().unwrap().unwrap(), RecordStats { recorded: 2, dropped: 0 });
        let f = &read_run(dir.path()).unwrap()[0];
        assert_eq!(f.records.iter().map(|r| r.at_ns).collect::<Vec<_>>(), [2, 3]);
        assert_eq!(f.records[1].message.channel(), "verdict");
    }
}
