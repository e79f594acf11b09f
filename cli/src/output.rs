//! What the CLI prints: logging and summaries. The run folder, its files and
//! the progress bars are the launch library's ([`etcosim_launch::output`]).

pub use etcosim_launch::output::{
    clear_earlier_run, clear_earlier_run_noted, progress, run_dir, timestamp, write_atomic, write_json,
};

/// Logging through `tracing`, quiet by default (`RUST_LOG=info` or `debug` for more).
pub fn init_logging() {
    etcosim_runtime::config::init_tracing();
}

/// Formats an optional number of seconds for the summary.
pub fn fmt_s(v: Option<f64>) -> String {
    match v {
        Some(x) if x >= 1.0 => format!("{x:.3} s"),
        Some(x) => format!("{:.2} ms", x * 1e3),
        None => "–".to_string(),
    }
}
