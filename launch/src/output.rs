//! What a run writes: its folder, files written atomically, and progress
//! bars (the one style the CLI and the benchmarks share).

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::fs;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// UTC timestamp `YYYYmmdd-HHMMSS` for default folder names.
pub fn timestamp() -> String {
    let secs = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (hh, mm, ss) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}-{hh:02}{mm:02}{ss:02}")
}

/// The run folder: `--out DIR` if given, else `runs/<scenario>-<mode>-<timestamp>`.
/// A folder named by `--out` that cannot be made is bad input (exit 2).
pub fn run_dir(out: Option<&Path>, scenario: &str, mode: &str) -> Result<PathBuf, crate::Failure> {
    match out {
        Some(d) => {
            fs::create_dir_all(d).map_err(|e| {
                crate::bad_input(anyhow::anyhow!("--out {}: cannot make the run folder: {e}", d.display()))
            })?;
            Ok(d.to_path_buf())
        }
        None => {
            let dir = PathBuf::from("runs").join(format!("{scenario}-{mode}-{}", timestamp()));
            fs::create_dir_all(&dir).with_context(|| format!("creating run folder {}", dir.display()))?;
            Ok(dir)
        }
    }
}

/// Whether `name` is a file an earlier run of the loop left in its folder and
/// the next run would merge or append to: a process's `<role>-<n>.part` and
/// `<role>-<n>.live`, `detector-events-<n>.csv`, `plant-controls.csv`,
/// `plant.checkpoint`, `loop.hlog` and `<role>.log`; or one of the run's
/// outputs (`report.json`, `events.csv`, `trajectory.csv`, the `.hgrm` files,
/// the figures of [`crate::plots::RUN_PLOTS`] and of a sim sweep).
fn is_earlier_run_file(name: &str) -> bool {
    const ROLES: [&str; 3] = ["plant", "detector", "controller"];
    const FIXED: [&str; 7] = [
        "plant-controls.csv",
        "plant.checkpoint",
        "loop.hlog",
        "report.json",
        "events.csv",
        "trajectory.csv",
        "timer_lateness.hgrm",
    ];
    let numbered = |stem: &str, prefix: &str| {
        stem.strip_prefix(prefix).is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    if FIXED.contains(&name) || (name.starts_with("latency_") && name.ends_with(".hgrm")) {
        return true;
    }
    if let Some((stem, ext)) = name.rsplit_once('.')
        && ["png", "svg"].contains(&ext)
        && (crate::plots::RUN_PLOTS.contains(&stem) || stem == crate::plots::MONTE_CARLO_PLOT)
    {
        return true;
    }
    if let Some(stem) = name.strip_suffix(".csv")
        && numbered(stem, "detector-events-")
    {
        return true;
    }
    ROLES.iter().any(|role| {
        name.strip_suffix(".log") == Some(*role)
            || [".part", ".live"]
                .iter()
                .any(|ext| name.strip_suffix(ext).is_some_and(|stem| numbered(stem, &format!("{role}-"))))
    })
}

/// Removes what an earlier run left in `dir` (see [`is_earlier_run_file`]):
/// the processes append to their records and the launcher merges every part
/// it finds, so a reused `--out` folder would otherwise mix two runs into one
/// report. Other files are left alone. Returns how many files were removed.
pub fn clear_earlier_run(dir: &Path) -> Result<usize> {
    let mut removed = 0;
    for entry in fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.file_type().is_ok_and(|t| t.is_file()) && is_earlier_run_file(&name) {
            fs::remove_file(entry.path()).with_context(|| format!("removing {}", entry.path().display()))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// [`clear_earlier_run`], with a note on stderr when it removed anything.
pub fn clear_earlier_run_noted(dir: &Path) -> Result<()> {
    let cleared = clear_earlier_run(dir)?;
    if cleared > 0 {
        eprintln!("note: {} held an earlier run; removed its {cleared} files", dir.display());
    }
    Ok(())
}

/// Writes a file atomically (temporary file, then rename), so a reader never
/// sees a half-written report even if the process is killed mid-write.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    {
        let mut f = fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes).with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all().ok();
    }
    fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// A progress bar on stderr named `what`, hidden when stderr is not a
/// terminal or when `hidden`; what it is doing now goes in its message
/// (`set_message`). The CLI's sweeps and the benchmarks share it.
pub fn progress(len: u64, what: &str, hidden: bool) -> ProgressBar {
    if hidden || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:40}] {pos}/{len} ({eta}) {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_earlier_runs_files_are_cleared_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("etcosim-clear-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let earlier = [
            "plant-0.part",
            "controller-42.live",
            "detector-3.part",
            "detector-events-7.csv",
            "plant-controls.csv",
            "plant.checkpoint",
            "loop.hlog",
            "plant.log",
            "report.json",
            "events.csv",
            "trajectory.csv",
            "latency_loop.hgrm",
            "timer_lateness.hgrm",
            "l2_gain.svg",
            "latency_histogram.png",
            "monte_carlo_min_intervals.svg",
        ];
        let kept = [
            "figure.png",
            "notes.txt",
            "plant-x.part",
            "detector-events-.csv",
            "my.log",
            "scenario.toml",
            "rss.csv",
        ];
        for f in earlier.iter().chain(&kept) {
            fs::write(dir.join(f), b"x").unwrap();
        }
        fs::create_dir(dir.join("plant-1.part")).ok();
        let removed = clear_earlier_run(&dir).unwrap();
        let left: Vec<String> = fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        let _ = fs::remove_dir_all(&dir);
        assert_eq!(removed, earlier.len());
        for f in kept {
            assert!(left.iter().any(|l| l == f), "{f} was removed");
        }
        assert!(left.iter().any(|l| l == "plant-1.part"), "a directory was removed");
        assert_eq!(left.len(), kept.len() + 1, "{left:?}");
    }

    #[test]
    fn timestamp_has_the_documented_shape() {
        let t = timestamp();
        assert_eq!(t.len(), 15);
        assert_eq!(&t[8..9], "-");
        assert!(t.starts_with("20"));
    }

    #[test]
    fn atomic_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("report.json");
        write_json(&p, &serde_json::json!({"a": 1})).unwrap();
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1);
        assert!(fs::read_to_string(&p).unwrap().contains("\"a\": 1"));
    }
}
