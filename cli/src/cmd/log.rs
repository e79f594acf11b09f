//! `etcosim log RUN_DIR`: the recording of a run (`run --record`) as text,
//! CSV or JSON lines, so it can be read without our code.

use crate::{CmdResult, bad_input};
use anyhow::Context;
use clap::Args;
use etcosim_runtime::recorder::{Record, RecordedFile, Wire, read_run};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `etcosim log`.
#[derive(Args, Debug)]
pub struct LogArgs {
    /// Run folder of a run made with --record.
    pub run_dir: PathBuf,
    /// Print CSV (one row per message, values as `;`-separated floats).
    #[arg(long, conflicts_with = "json")]
    pub csv: bool,
    /// Print JSON lines (one object per message, every field of it).
    #[arg(long)]
    pub json: bool,
    /// Only these channels: state, event, control, verdict (repeatable or comma-separated).
    #[arg(long, value_delimiter = ',', value_parser = ["state", "event", "control", "verdict"])]
    pub channel: Vec<String>,
    /// Only messages of this process: plant, detector or controller.
    #[arg(long, value_parser = ["plant", "detector", "controller"])]
    pub role: Option<String>,
    /// Only messages from this simulated time on, s.
    #[arg(long)]
    pub from: Option<f64>,
    /// Only messages up to this simulated time, s.
    #[arg(long)]
    pub to: Option<f64>,
}

/// CSV header of `etcosim log --csv`.
pub const CSV_HEADER: &str =
    "at_ns,role,incarnation,direction,channel,seq,tick,t,sender_incarnation,flags,event_index,values";

/// Prints the recording, ordered by the instant each process took or sent a message.
pub fn run(args: LogArgs) -> CmdResult {
    let files = read_run(&args.run_dir).map_err(bad_input)?;
    let mut rows: Vec<(&RecordedFile, &Record)> = files
        .iter()
        .filter(|f| args.role.as_ref().is_none_or(|r| *r == f.header.role))
        .flat_map(|f| f.records.iter().map(move |r| (f, r)))
        .filter(|(_, r)| args.channel.is_empty() || args.channel.iter().any(|c| c == r.message.channel()))
        .filter(|(_, r)| {
            let t = r.message.header().t;
            args.from.is_none_or(|f| t >= f) && args.to.is_none_or(|to| t <= to)
        })
        .collect();
    rows.sort_by_key(|(_, r)| r.at_ns);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    if args.csv {
        writeln!(out, "{CSV_HEADER}")?;
    }
    for (f, r) in &rows {
        if args.json {
            let line = serde_json::json!({
                "at_ns": r.at_ns,
                "role": f.header.role,
                "incarnation": f.header.incarnation,
                "direction": r.direction.name(),
                "channel": r.message.channel(),
                "message": r.message,
            });
            writeln!(out, "{line}")?;
        } else {
            let h = r.message.header();
            let (index, values) = summary(&r.message);
            let sep = if args.csv { "," } else { " " };
            let fields = [
                r.at_ns.to_string(),
                f.header.role.clone(),
                f.header.incarnation.to_string(),
                r.direction.name().into(),
                r.message.channel().into(),
                h.seq.to_string(),
                h.tick.to_string(),
                format!("{:?}", h.t),
                h.incarnation.to_string(),
                h.flags.to_string(),
                index.map_or(String::new(), |i| i.to_string()),
                values,
            ];
            writeln!(out, "{}", fields.join(sep))?;
        }
    }
    out.flush().context("writing the log")?;
    for f in files.iter().filter(|f| f.torn) {
        eprintln!("note: {} ends in a torn record (its process was killed while writing)", f.path.display());
    }
    Ok(())
}

/// The event index a message carries and its values (`x`, or `u`) as `;`-separated floats.
fn summary(m: &Wire) -> (Option<u64>, String) {
    let join = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(";");
    match m {
        Wire::State(s) => (None, join(&s.x[..(s.n as usize).min(s.x.len())])),
        Wire::Event(e) => (Some(e.event_index), join(&e.x[..(e.n as usize).min(e.x.len())])),
        Wire::Control(c) => (Some(c.event_index), join(&c.u[..(c.m as usize).min(c.u.len())])),
        Wire::Verdict(v) => ((v.event_index != u64::MAX).then_some(v.event_index), String::new()),
    }
}
