//! # etcosim-launch
//!
//! A process run of the loop, from its flags to its run folder: the
//! [`supervisor`] starts the plant, detector and controller (the current
//! executable re-executed with `__role`), restarts or stops them; [`merge`]
//! joins their parts and records into `report.json`, `events.csv` and the
//! `.hgrm` files; [`output`] writes every file atomically. [`run::launch`] is
//! the whole of it, used by `etcosim run`/`soak` and by the loop benchmark.
//! [`replay`] checks a recording against the core code in-process, and
//! [`replay_live`] against the real detector and controller processes at
//! recorded speed, with one comparison.

// Doc comments on clap arguments are also their --help text, where `<scenario>`
// and `[:ns]` are placeholders, not HTML or links.
#![allow(rustdoc::invalid_html_tags, rustdoc::broken_intra_doc_links)]

pub mod fleet;
pub mod merge;
pub mod output;
pub mod plots;
pub mod privileges;
pub mod replay;
pub mod replay_live;
pub mod report;
pub mod role;
pub mod run;
pub mod supervisor;

/// How a command failed, which decides the exit code.
#[derive(Debug)]
pub enum Failure {
    /// The user's input was wrong (exit 2).
    BadInput(anyhow::Error),
    /// The run itself failed (exit 1).
    RunFailed(anyhow::Error),
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure::RunFailed(e.into())
    }
}

/// Marks an error as bad input (exit code 2).
pub fn bad_input(e: impl Into<anyhow::Error>) -> Failure {
    Failure::BadInput(e.into())
}
