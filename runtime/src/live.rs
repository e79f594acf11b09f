//! State that must survive a `kill -9`: live counters and the plant's checkpoint.
//!
//! A process that is killed never writes its part of the report, so what it
//! had received would be counted as lost and a restarted plant would not know
//! where the physical plant was. Both are kept in small files mapped into
//! memory (`MAP_SHARED`): updating them is a plain store, no system call, and
//! the kernel keeps the pages (and writes them to the file) when the process
//! dies, however it dies.
//!
//! - [`LiveCounters`] (`<role>-<incarnation>.live`): message and tick counters,
//!   updated as they change, and the process's latency histograms, stored
//!   once a second; the launcher reads them for incarnations that left no
//!   part behind.
//! - [`Checkpoint`] (`plant.checkpoint`): the plant's tick, state, held input and
//!   integrals, written every tick under a sequence lock, so a restarted plant
//!   resumes from the last complete tick.

use crate::latency::LatencyHistogram;
use etcosim_core::{Input, MAX_INPUT, MAX_STATE, State};
use std::cell::Cell;
use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering, fence};

/// A file of `u64` slots mapped into memory.
struct MappedSlots {
    map: memmap2::MmapMut,
    len: usize,
}

impl MappedSlots {
    fn open(path: &Path, len: usize, truncate: bool) -> std::io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(truncate).open(path)?;
        file.set_len((len * 8) as u64)?;
        // SAFETY: a regular file we just sized; other processes change it only
        // through the same atomic slots (a reader of a killed process's file
        // reads it once it is no longer written).
        let map = unsafe { memmap2::MmapOptions::new().len(len * 8).map_mut(&file)? };
        Ok(Self { map, len })
    }

    #[inline]
    fn slot(&self, i: usize) -> &AtomicU64 {
        assert!(i < self.len, "slot {i} beyond {}", self.len);
        // SAFETY: in bounds of a live mapping of `len` u64s, aligned to the
        // page; the slots are accessed through atomics only.
        unsafe { &*self.map.as_ptr().cast::<AtomicU64>().add(i) }
    }
}

/// The counters a process keeps in its live file, by slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum Counter {
    /// State samples sent (plant).
    StateSent = 1,
    /// State samples received (detector).
    StateReceived,
    /// Events sent (detector).
    EventSent,
    /// Events received (controller).
    EventReceived,
    /// Control updates sent (controller).
    ControlSent,
    /// Control updates received (plant).
    ControlReceived,
    /// Verdicts sent (detector).
    VerdictSent,
    /// Verdicts received (plant).
    VerdictReceived,
    /// Ticks run (plant).
    Ticks,
    /// Stale ticks (plant).
    StaleTicks,
    /// Overruns (plant).
    Overruns,
    /// Gaps in received sequence numbers.
    SequenceGaps,
    /// CLOCK_MONOTONIC ns of the start of the loop.
    StartedNs,
    /// CLOCK_MONOTONIC ns of the last update.
    UpdatedNs,
    /// Resident memory in KiB at the last sample.
    RssKib,
    /// User CPU time in µs at the last sample.
    CpuUserUs,
    /// System CPU time in µs at the last sample.
    CpuSystemUs,
    /// Histogram stores skipped because the histograms did not fit
    /// [`HISTOGRAM_BYTES`] (the previous store stays, with its own count).
    HistogramsTooBig,
    /// The writing process's pid (set by [`LiveCounters::create`]).
    Pid,
    /// Events whose times the next four slots describe (detector; see
    /// [`LiveCounters::note_event`]; stored after them).
    EventsTimed,
    /// Simulated time of this incarnation's first event, f64 bits (s).
    FirstEventT,
    /// Simulated time of its last event, f64 bits (s).
    LastEventT,
    /// Its last inter-event interval, f64 bits (s).
    LastIntervalS,
    /// Its shortest inter-event interval, f64 bits (s).
    MinIntervalS,
}

const COUNTER_SLOTS: usize = 32;
const MAGIC: u64 = 0x6574_636f_7369_6d31; // "etcosim1"

/// Room for the serialised histograms of one store (both copies have it).
/// A store that does not fit is skipped and counted
/// ([`Counter::HistogramsTooBig`]); the previous one stays readable, so what
/// is lost is still known exactly from its covered count.
pub const HISTOGRAM_BYTES: usize = 128 * 1024;
/// Slots of one histogram copy: sequence, covered count, byte length, bytes.
const H_SEQ: usize = 0;
const H_COVERED: usize = 1;
const H_LEN: usize = 2;
const H_BYTES: usize = 3;
const H_BLOCK: usize = H_BYTES + HISTOGRAM_BYTES / 8;
const LIVE_SLOTS: usize = COUNTER_SLOTS + 2 * H_BLOCK;

/// Counters in a memory-mapped file that outlives the process.
pub struct LiveCounters {
    map: MappedSlots,
    /// Histogram stores written (which copy is next).
    stored: Cell<u64>,
}

impl LiveCounters {
    /// File name of `role`'s live counters for `incarnation`.
    pub fn file_name(role: &str, incarnation: u32) -> String {
        format!("{role}-{incarnation}.live")
    }

    /// Creates (zeroes) the counters file in `dir`.
    pub fn create(dir: &Path, role: &str, incarnation: u32) -> std::io::Result<Self> {
        let map = MappedSlots::open(&dir.join(Self::file_name(role, incarnation)), LIVE_SLOTS, true)?;
        map.slot(0).store(MAGIC, Ordering::Release);
        map.slot(Counter::Pid as usize).store(std::process::id() as u64, Ordering::Relaxed);
        Ok(Self { map, stored: Cell::new(0) })
    }

    /// Notes an event at simulated time `t` (s): this incarnation's first
    /// and last event times and its last and shortest inter-event interval,
    /// for a live view (`etcosim top`). A few plain stores, no system call.
    #[inline]
    pub fn note_event(&self, t: f64) {
        let get = |c: Counter| self.map.slot(c as usize).load(Ordering::Relaxed);
        let n = get(Counter::EventsTimed);
        if n == 0 {
            self.set(Counter::FirstEventT, t.to_bits());
        } else {
            let dt = t - f64::from_bits(get(Counter::LastEventT));
            let min = if n == 1 { dt } else { dt.min(f64::from_bits(get(Counter::MinIntervalS))) };
            self.set(Counter::LastIntervalS, dt.to_bits());
            self.set(Counter::MinIntervalS, min.to_bits());
        }
        self.set(Counter::LastEventT, t.to_bits());
        self.map.slot(Counter::EventsTimed as usize).store(n + 1, Ordering::Release);
    }

    /// Stores `hists` (name, histogram) with `covered`, the count of received
    /// messages they hold, in the copy not holding the last store. Called
    /// once a second, off the per-message path (it serialises, so it
    /// allocates). Returns `false`, keeping the previous store, if they do
    /// not fit [`HISTOGRAM_BYTES`].
    ///
    /// Each copy is written under its own sequence lock (odd while written):
    /// a kill in the middle tears only that copy, and the other still holds
    /// the store before, with its own covered count.
    pub fn store_histograms(&self, covered: u64, hists: &[(&str, &LatencyHistogram)]) -> bool {
        let mut blob = Vec::with_capacity(4096);
        for (name, h) in hists {
            let bytes = h.to_bytes();
            blob.push(name.len().min(255) as u8);
            blob.extend_from_slice(&name.as_bytes()[..name.len().min(255)]);
            blob.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
            blob.extend_from_slice(&bytes);
            blob.extend_from_slice(&h.saturated().to_le_bytes());
        }
        if blob.len() > HISTOGRAM_BYTES {
            let skipped = self.map.slot(Counter::HistogramsTooBig as usize).load(Ordering::Relaxed);
            self.set(Counter::HistogramsTooBig, skipped + 1);
            return false;
        }
        let n = self.stored.get();
        self.stored.set(n + 1);
        let base = COUNTER_SLOTS + (n % 2) as usize * H_BLOCK;
        let seq = self.map.slot(base + H_SEQ);
        let s = seq.load(Ordering::Relaxed);
        seq.store(s | 1, Ordering::Relaxed);
        fence(Ordering::Release);
        self.map.slot(base + H_COVERED).store(covered, Ordering::Relaxed);
        self.map.slot(base + H_LEN).store(blob.len() as u64, Ordering::Relaxed);
        for (i, chunk) in blob.chunks(8).enumerate() {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.map.slot(base + H_BYTES + i).store(u64::from_ne_bytes(word), Ordering::Relaxed);
        }
        fence(Ordering::Release);
        seq.store((s | 1) + 1, Ordering::Release);
        true
    }

    /// Sets a counter.
    #[inline]
    pub fn set(&self, c: Counter, v: u64) {
        self.map.slot(c as usize).store(v, Ordering::Relaxed);
    }

    /// Records this process's resident memory and CPU time, and the time of
    /// the sample, so that a killed incarnation's usage is known to within
    /// one sampling interval.
    pub fn record_usage(&self, now_ns: u64, rss_kib: u64) {
        self.set(Counter::RssKib, rss_kib);
        self.record_cpu(now_ns);
    }

    /// Records this process's CPU time and the time of the sample.
    pub fn record_cpu(&self, now_ns: u64) {
        let (user_us, system_us) = crate::usage::cpu_us();
        self.set(Counter::CpuUserUs, user_us);
        self.set(Counter::CpuSystemUs, system_us);
        self.set(Counter::UpdatedNs, now_ns);
    }

    /// Reads a counters file left by a (possibly killed) process. Its
    /// histograms are read as of its last complete store; read it once the
    /// writer is gone (a store in progress is told apart only then).
    pub fn read(path: &Path) -> Option<LiveSnapshot> {
        let bytes = std::fs::read(path).ok()?;
        if bytes.len() < COUNTER_SLOTS * 8 {
            return None;
        }
        let slot = |i: usize| u64::from_ne_bytes(bytes[i * 8..i * 8 + 8].try_into().unwrap_or([0; 8]));
        if slot(0) != MAGIC {
            return None;
        }
        let stored = if bytes.len() >= LIVE_SLOTS * 8 {
            [COUNTER_SLOTS, COUNTER_SLOTS + H_BLOCK]
                .into_iter()
                .map(|base| (slot(base + H_SEQ), base))
                .filter(|(seq, _)| *seq != 0 && seq % 2 == 0)
                .max()
                .and_then(|(_, base)| {
                    let len = (slot(base + H_LEN) as usize).min(HISTOGRAM_BYTES);
                    let start = (base + H_BYTES) * 8;
                    parse_histograms(&bytes[start..start + len]).map(|h| (slot(base + H_COVERED), h))
                })
        } else {
            None
        };
        Some(LiveSnapshot { slots: (0..COUNTER_SLOTS).map(slot).collect(), stored })
    }
}

/// Reads back the entries [`LiveCounters::store_histograms`] wrote.
fn parse_histograms(mut b: &[u8]) -> Option<Vec<(String, LatencyHistogram)>> {
    fn take<'b>(b: &mut &'b [u8], n: usize) -> Option<&'b [u8]> {
        let (head, tail) = b.split_at_checked(n)?;
        *b = tail;
        Some(head)
    }
    let mut out = Vec::new();
    while !b.is_empty() {
        let name_len = take(&mut b, 1)?[0] as usize;
        let name = String::from_utf8(take(&mut b, name_len)?.to_vec()).ok()?;
        let len = u32::from_le_bytes(take(&mut b, 4)?.try_into().ok()?) as usize;
        let mut h = LatencyHistogram::from_bytes(take(&mut b, len)?).ok()?;
        h.set_saturated(u64::from_le_bytes(take(&mut b, 8)?.try_into().ok()?));
        out.push((name, h));
    }
    Some(out)
}

/// The counters read back from a live file.
#[derive(Clone, Debug)]
pub struct LiveSnapshot {
    slots: Vec<u64>,
    /// The last complete histogram store: its covered count and histograms.
    stored: Option<(u64, Vec<(String, LatencyHistogram)>)>,
}

impl LiveSnapshot {
    /// One counter.
    pub fn get(&self, c: Counter) -> u64 {
        self.slots.get(c as usize).copied().unwrap_or(0)
    }

    /// A counter that holds the bits of an `f64` (the event times).
    pub fn get_f64(&self, c: Counter) -> f64 {
        f64::from_bits(self.get(c))
    }

    /// The received messages the last complete histogram store covers
    /// (0 if the process never stored its histograms).
    pub fn histograms_cover(&self) -> u64 {
        self.stored.as_ref().map_or(0, |s| s.0)
    }

    /// The histograms of the last complete store, by name.
    pub fn histograms(&self) -> &[(String, LatencyHistogram)] {
        self.stored.as_ref().map_or(&[], |s| &s.1)
    }
}

/// Slots of one checkpoint block: sequence, tick, time, integrals, pacing,
/// then x and u. The file holds two blocks (see [`Checkpoint`]).
const CK_SEQ: usize = 0;
const CK_MAGIC: usize = 1;
const CK_TICK: usize = 2;
const CK_Z: usize = 3;
const CK_W: usize = 4;
const CK_START: usize = 5;
const CK_PERIOD: usize = 6;
const CK_INCARNATION: usize = 7;
const CK_HELD_EVENT: usize = 8;
const CK_X: usize = 9;
const CK_U: usize = CK_X + MAX_STATE;
const CK_BLOCK: usize = CK_U + MAX_INPUT;
const CK_SLOTS: usize = 2 * CK_BLOCK;

/// The plant's state at the end of a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantCheckpoint {
    /// Tick `k` whose state `x(t_k)` this is.
    pub tick: u64,
    /// `x(t_k)`.
    pub x: State,
    /// Input held going into tick `k`.
    pub u: Input,
    /// `∫|z|²` up to `t_k`.
    pub z_energy: f64,
    /// `∫|w|²` up to `t_k`.
    pub w_energy: f64,
    /// CLOCK_MONOTONIC ns of tick 0's deadline.
    pub start_ns: u64,
    /// Wall-clock length of a tick in ns.
    pub period_ns: f64,
    /// Incarnation that wrote it.
    pub incarnation: u32,
    /// Event index of the update being held (`u64::MAX`: none yet).
    pub held_event: u64,
}

/// The plant's checkpoint file, written every tick.
///
/// Two blocks, written in turn, each under its own sequence lock (odd while
/// it is written): a `kill -9` in the middle of a write tears only the block
/// being written, and the other still holds the tick before.
pub struct Checkpoint {
    map: MappedSlots,
    path: PathBuf,
    /// How many checkpoints this writer wrote (which block is next).
    written: Cell<u64>,
}

impl Checkpoint {
    /// Opens `dir/plant.checkpoint` (creating it if needed, keeping its content).
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        let path = dir.join("plant.checkpoint");
        let map = MappedSlots::open(&path, CK_SLOTS, false)?;
        Ok(Self { map, path, written: Cell::new(0) })
    }

    /// Where it lives.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes a checkpoint into the block not holding the last one.
    #[inline]
    pub fn write(&self, c: &PlantCheckpoint) {
        let n = self.written.get();
        self.written.set(n + 1);
        let base = (n % 2) as usize * CK_BLOCK;
        let seq = self.map.slot(base + CK_SEQ);
        let s = seq.load(Ordering::Relaxed);
        seq.store(s | 1, Ordering::Relaxed);
        fence(Ordering::Release);
        let put = |i: usize, v: u64| self.map.slot(base + i).store(v, Ordering::Relaxed);
        put(CK_MAGIC, MAGIC);
        put(CK_TICK, c.tick);
        put(CK_Z, c.z_energy.to_bits());
        put(CK_W, c.w_energy.to_bits());
        put(CK_START, c.start_ns);
        put(CK_PERIOD, c.period_ns.to_bits());
        put(CK_INCARNATION, c.incarnation as u64);
        put(CK_HELD_EVENT, c.held_event);
        for i in 0..MAX_STATE {
            put(CK_X + i, c.x[i].to_bits());
        }
        for i in 0..MAX_INPUT {
            put(CK_U + i, c.u[i].to_bits());
        }
        fence(Ordering::Release);
        seq.store((s | 1) + 1, Ordering::Release);
    }

    /// The latest complete checkpoint, if one was ever written.
    pub fn read(&self) -> Option<PlantCheckpoint> {
        [0, CK_BLOCK].into_iter().filter_map(|base| self.read_block(base)).max_by_key(|c| c.tick)
    }

    /// One block, if it is complete. A block that stays odd was torn by a
    /// writer that died in the middle; a few retries cover a live writer.
    fn read_block(&self, base: usize) -> Option<PlantCheckpoint> {
        let get = |i: usize| self.map.slot(base + i).load(Ordering::Relaxed);
        let seq = self.map.slot(base + CK_SEQ);
        for _ in 0..100 {
            let before = seq.load(Ordering::Acquire);
            if before & 1 == 1 {
                std::hint::spin_loop();
                continue;
            }
            if get(CK_MAGIC) != MAGIC {
                return None;
            }
            let mut x = State::zeros();
            let mut u = Input::zeros();
            for i in 0..MAX_STATE {
                x[i] = f64::from_bits(get(CK_X + i));
            }
            for i in 0..MAX_INPUT {
                u[i] = f64::from_bits(get(CK_U + i));
            }
            let c = PlantCheckpoint {
                tick: get(CK_TICK),
                x,
                u,
                z_energy: f64::from_bits(get(CK_Z)),
                w_energy: f64::from_bits(get(CK_W)),
                start_ns: get(CK_START),
                period_ns: f64::from_bits(get(CK_PERIOD)),
                incarnation: get(CK_INCARNATION) as u32,
                held_event: get(CK_HELD_EVENT),
            };
            fence(Ordering::Acquire);
            if seq.load(Ordering::Acquire) == before {
                return Some(c);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_core::state_from;

    #[test]
    fn counters_survive_the_writer() {
        let dir = tempfile::tempdir().unwrap();
        {
            let c = LiveCounters::create(dir.path(), "detector", 2).unwrap();
            c.set(Counter::StateReceived, 1234);
            c.set(Counter::EventSent, 5);
        }
        let s = LiveCounters::read(&dir.path().join("detector-2.live")).unwrap();
        assert_eq!(s.get(Counter::StateReceived), 1234);
        assert_eq!(s.get(Counter::EventSent), 5);
        assert_eq!(s.get(Counter::ControlSent), 0);
        assert_eq!(s.get(Counter::Pid), std::process::id() as u64);
        std::fs::write(dir.path().join("junk.live"), b"short").unwrap();
        assert!(LiveCounters::read(&dir.path().join("junk.live")).is_none());
    }

    #[test]
    fn noted_events_give_the_last_and_shortest_interval() {
        let dir = tempfile::tempdir().unwrap();
        let c = LiveCounters::create(dir.path(), "detector", 0).unwrap();
        let read = || LiveCounters::read(&dir.path().join("detector-0.live")).unwrap();
        assert_eq!(read().get(Counter::EventsTimed), 0);
        for t in [0.0, 0.25, 0.375, 0.875] {
            c.note_event(t);
        }
        let s = read();
        assert_eq!(s.get(Counter::EventsTimed), 4);
        assert_eq!((s.get_f64(Counter::FirstEventT), s.get_f64(Counter::LastEventT)), (0.0, 0.875));
        assert_eq!((s.get_f64(Counter::LastIntervalS), s.get_f64(Counter::MinIntervalS)), (0.5, 0.125));
    }

    #[test]
    fn stored_histograms_survive_the_writer_and_a_torn_store() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("controller-1.live");
        let c = LiveCounters::create(dir.path(), "controller", 1).unwrap();
        assert!(LiveCounters::read(&path).unwrap().histograms().is_empty(), "nothing stored yet");
        let mut h = LatencyHistogram::new();
        for ns in [5_000, 7_000, 90_000, 70_000_000_000] {
            h.record(ns);
        }
        assert!(c.store_histograms(4, &[("detector_to_controller", &h)]));
        h.record(11_000);
        assert!(c.store_histograms(5, &[("detector_to_controller", &h)]));
        let s = LiveCounters::read(&path).unwrap();
        assert_eq!(s.histograms_cover(), 5);
        let (name, back) = &s.histograms()[0];
        assert_eq!((name.as_str(), back.len(), back.saturated()), ("detector_to_controller", 5, 1));
        assert_eq!(back.summary(), h.summary());
        // The third store goes to the first copy; the writer dies half way.
        let seq = c.map.slot(COUNTER_SLOTS + H_SEQ);
        seq.store(seq.load(Ordering::Relaxed) | 1, Ordering::Relaxed);
        c.map.slot(COUNTER_SLOTS + H_COVERED).store(6, Ordering::Relaxed);
        drop(c);
        let s = LiveCounters::read(&path).unwrap();
        assert_eq!((s.histograms_cover(), s.histograms()[0].1.len()), (5, 5), "the store before");
    }

    #[test]
    fn histograms_that_do_not_fit_keep_the_previous_store() {
        let dir = tempfile::tempdir().unwrap();
        let c = LiveCounters::create(dir.path(), "plant", 0).unwrap();
        let mut h = LatencyHistogram::new();
        h.record(1_000);
        assert!(c.store_histograms(1, &[("loop", &h)]));
        // Every bucket from 1 ns to 60 s holds a value (about a byte each in
        // the V2 encoding); six of them are beyond the room.
        let mut wide = LatencyHistogram::new();
        let mut v = 1u64;
        while v < crate::latency::MAX_NS {
            wide.record(v);
            v += v / 4000 + 1;
        }
        assert!(wide.to_bytes().len() * 6 > HISTOGRAM_BYTES, "{}", wide.to_bytes().len());
        let six: Vec<(&str, &LatencyHistogram)> = (0..6).map(|_| ("loop", &wide)).collect();
        assert!(!c.store_histograms(2, &six));
        let s = LiveCounters::read(&dir.path().join("plant-0.live")).unwrap();
        assert_eq!((s.histograms_cover(), s.get(Counter::HistogramsTooBig)), (1, 1));
        assert_eq!(s.histograms()[0].1.len(), 1);
    }

    #[test]
    fn recorded_usage_is_this_process_cpu_time() {
        let dir = tempfile::tempdir().unwrap();
        let c = LiveCounters::create(dir.path(), "plant", 0).unwrap();
        let total = || {
            let (u, s) = crate::usage::cpu_us();
            u + s
        };
        // Burn 20 ms of CPU (bounded by a wall-clock limit), then sample.
        let (before, limit) = (total(), std::time::Instant::now() + std::time::Duration::from_secs(5));
        let mut x = 0u64;
        while total() < before + 20_000 && std::time::Instant::now() < limit {
            for i in 0..10_000u64 {
                x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(i));
            }
        }
        c.record_usage(77, 1234);
        let s = LiveCounters::read(&dir.path().join("plant-0.live")).unwrap();
        assert!(s.get(Counter::CpuUserUs) + s.get(Counter::CpuSystemUs) >= before + 20_000);
        assert_eq!((s.get(Counter::RssKib), s.get(Counter::UpdatedNs)), (1234, 77));
    }

    #[test]
    fn a_checkpoint_reads_back_and_survives_reopening() {
        let dir = tempfile::tempdir().unwrap();
        let ck = Checkpoint::open(dir.path()).unwrap();
        assert!(ck.read().is_none(), "nothing written yet");
        let mut u = Input::zeros();
        u[0] = -0.25;
        let c = PlantCheckpoint {
            tick: 4321,
            x: state_from(&[0.5, -1.0 / 3.0]),
            u,
            z_energy: 0.125,
            w_energy: 2.5,
            start_ns: 99,
            period_ns: 1e6,
            incarnation: 1,
            held_event: 17,
        };
        ck.write(&c);
        drop(ck);
        let again = Checkpoint::open(dir.path()).unwrap();
        assert_eq!(again.read(), Some(c));
    }

    #[test]
    fn a_write_torn_by_a_kill_leaves_the_tick_before() {
        let dir = tempfile::tempdir().unwrap();
        let ck = Checkpoint::open(dir.path()).unwrap();
        let at = |tick: u64| PlantCheckpoint {
            tick,
            x: state_from(&[tick as f64, 1.0]),
            u: Input::zeros(),
            z_energy: 0.0,
            w_energy: 0.0,
            start_ns: 7,
            period_ns: 1e6,
            incarnation: 0,
            held_event: u64::MAX,
        };
        for k in 0..5 {
            ck.write(&at(k));
            assert_eq!(ck.read().map(|c| c.tick), Some(k), "the latest of the two blocks");
        }
        // Tick 5 goes to block 1; the writer dies with the block half written:
        // its sequence stays odd and its tick is already the new one.
        let seq = ck.map.slot(CK_BLOCK + CK_SEQ);
        seq.store(seq.load(Ordering::Relaxed) | 1, Ordering::Relaxed);
        ck.map.slot(CK_BLOCK + CK_TICK).store(5, Ordering::Relaxed);
        drop(ck);
        let reader = Checkpoint::open(dir.path()).unwrap();
        assert_eq!(reader.read(), Some(at(4)));
    }
}
