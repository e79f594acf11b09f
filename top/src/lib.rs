//! # etcosim-top
//!
//! `etcosim top`: a live view of a run, from another terminal, read-only.
//! It reads the `<role>-<n>.live` files the processes keep in the run
//! folder (memory-mapped counters and a histogram store once a second), so
//! the loop never waits for it and it goes on when a process is killed or
//! the run ends.
//!
//! - [`model`]: readings → [`model::Snapshot`] (percentiles, intervals,
//!   status); pure, tested with made-up counters.
//! - [`read`]: the run folder a run id names, the live files, `/proc`.
//! - [`view`]: the ratatui screen.
//!
//! A crate of its own so that ratatui and crossterm are dependencies of the
//! live view only, not of the launcher or of the processes.

pub mod model;
pub mod read;
pub mod view;

use anyhow::{Context, anyhow};
use clap::Args;
use etcosim_launch::{Failure, bad_input};
use model::{RunFacts, Tracker};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often the screen is refreshed.
const REFRESH: Duration = Duration::from_millis(250);

/// Arguments of `etcosim top`.
#[derive(Args, Debug)]
pub struct TopArgs {
    /// The run folder, or a run id (runs/<id>, or the --run-id of a running run).
    #[arg(value_name = "RUN_DIR|RUN_ID")]
    pub target: String,
    /// Print one snapshot and exit (two readings a second apart, for the
    /// last-second figures, if a process is running).
    #[arg(long)]
    pub once: bool,
    /// With --once: print the snapshot as one JSON object.
    #[arg(long, requires = "once")]
    pub json: bool,
}

/// Runs `etcosim top`: exit 0 when `q` is pressed (or after `--once`),
/// 2 if the run is not found.
pub fn run(args: TopArgs) -> Result<(), Failure> {
    let dir = read::resolve(&args.target).map_err(|e| bad_input(anyhow!("{e}")))?;
    if args.once { once(&dir, args.json) } else { live(&dir) }
}

fn label(dir: &Path) -> String {
    dir.display().to_string()
}

/// One snapshot, printed.
fn once(dir: &Path, json: bool) -> Result<(), Failure> {
    let facts = read::run_facts(dir);
    let mut tracker = Tracker::new();
    let first = read::read_run(dir);
    let mut snap = tracker.update(&label(dir), &first, facts);
    if snap.state == "running" {
        std::thread::sleep(Duration::from_millis(1050));
        snap = tracker.update(&label(dir), &read::read_run(dir), facts);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&snap).context("writing the snapshot")?);
    } else {
        let backend = ratatui::backend::TestBackend::new(120, 40);
        let mut term = ratatui::Terminal::new(backend).context("drawing")?;
        term.draw(|f| view::draw(f, &snap, None)).context("drawing")?;
        let buffer = term.backend().buffer();
        let width = buffer.area.width as usize;
        let cells: Vec<&str> = buffer.content().iter().map(|c| c.symbol()).collect();
        for row in cells.chunks(width) {
            println!("{}", row.concat().trim_end());
        }
    }
    Ok(())
}

/// The live screen, until `q`, `Esc` or Ctrl-C.
fn live(dir: &Path) -> Result<(), Failure> {
    let dir: PathBuf = dir.to_path_buf();
    // The ideal may take a moment to simulate: the screen comes up at once
    // and shows it when it is there.
    let (tx, rx) = std::sync::mpsc::channel();
    let facts_dir = dir.clone();
    std::thread::spawn(move || {
        let _ = tx.send(read::run_facts(&facts_dir));
    });
    let mut facts = RunFacts::default();
    let mut tracker = Tracker::new();
    let mut terminal = ratatui::try_init().context("setting up the terminal")?;
    let result = (|| -> anyhow::Result<()> {
        let mut next = Instant::now();
        loop {
            if let Ok(f) = rx.try_recv() {
                facts = f;
            }
            if Instant::now() >= next {
                let gone = (!dir.is_dir()).then(|| format!("the run folder {} is gone", dir.display()));
                let snap = tracker.update(&label(&dir), &read::read_run(&dir), facts);
                terminal.draw(|f| view::draw(f, &snap, gone.as_deref()))?;
                next = Instant::now() + REFRESH;
            }
            let wait = next.saturating_duration_since(Instant::now());
            if event::poll(wait)?
                && let Event::Key(k) = event::read()?
            {
                let ctrl_c = k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                if k.kind == KeyEventKind::Press
                    && (ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Esc))
                {
                    return Ok(());
                }
            }
        }
    })();
    ratatui::restore();
    result.map_err(Failure::RunFailed)
}
