//! # etcosim-runtime
//!
//! The parts of a process that are the same for the plant, the detector and
//! the controller, kept out of the three process crates so that each of them
//! reads as its main loop and nothing else:
//!
//! - [`config`]: the command-line arguments every process takes, and the
//!   real-time set-up they ask for (pinning, SCHED_FIFO, timer slack);
//! - [`flags`]: the loop flags `run`, `sim`, the role commands and the
//!   process binaries share, declared once;
//! - [`duration`]: durations as users type them (`10s`, `500ms`);
//! - [`latency`]: HdrHistogram wrappers, percentile summaries and `.hgrm` files;
//! - [`interval_log`]: HdrHistogram interval logs (`.hlog`), written per
//!   interval and appended to across restarts, and read back;
//! - [`live`]: counters and the plant's checkpoint in memory-mapped files
//!   that survive a `kill -9`;
//! - [`pacing`]: the absolute deadline grid a realtime loop keeps to;
//! - [`part`]: the per-process share of the run report, written at exit
//!   (postcard) and merged by the launcher;
//! - [`exit`]: how a process starts and ends (transport, part, exit code);
//! - [`clock_sync`]: clock offsets between hosts, estimated in the handshake;
//! - [`handoff`]: over Zenoh, the remote roles' parts sent to the plant at the end;
//! - [`stage`]: the loop of the detector and the controller (the stage
//!   runtime), around each role's core step;
//! - [`breakdown`]: the stages of each hop (compute, publish, queue, wake)
//!   and getrusage around each handling, split by event and quiet ticks;
//! - [`clocked`]: the loop of the plant, the stage that keeps the clock,
//!   around its model's tick;
//! - [`usage`]: CPU time and resident memory of the current process;
//! - [`recorder`]: the recording of every message (`--record`) and its reader;
//! - [`records`]: per-event records streamed to CSV during the run, so memory
//!   stays flat however long a soak runs.

// Doc comments on clap arguments are also their --help text, where `<scenario>`
// and `[:ns]` are placeholders, not HTML or links.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

pub mod breakdown;
pub mod clock_sync;
pub mod clocked;
pub mod config;
pub mod duration;
pub mod exit;
pub mod flags;
pub mod handoff;
pub mod impair;
pub mod interval_log;
pub mod latency;
pub mod live;
pub mod pacing;
pub mod part;
pub mod predict;
pub mod recorder;
pub mod records;
pub mod session;
pub mod stage;
pub mod usage;
pub mod zenoh_net;
