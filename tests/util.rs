//! The harness: unique run ids, temporary run folders, running the binary,
//! reading reports, and a guard that removes a run's shared memory on drop.

use etcosim_ipc::RunId;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `etcosim` binary under test, with the settings every test was
/// written against unless its own flags say otherwise: blocking waits and no
/// SCHED_FIFO or idle polling (`ETCOSIM_WAIT=block`, `ETCOSIM_RT_PRIORITY=off`,
/// `ETCOSIM_IDLE_POLL=off`). The tests run two at a time beside each other
/// on two cores, where the pollers of several loops at once slow every loop
/// (a loop's polls aim at its own idle machine). The tests of the defaults
/// themselves use [`etcosim_with_defaults`]; `tests/predictive.rs` asks for
/// the predictive wait by its flag.
pub fn etcosim() -> Command {
    let mut cmd = etcosim_with_defaults();
    cmd.env("ETCOSIM_WAIT", "block").env("ETCOSIM_RT_PRIORITY", "off").env("ETCOSIM_IDLE_POLL", "off");
    cmd
}

/// The `etcosim` binary under test with the defaults a user gets.
pub fn etcosim_with_defaults() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_etcosim"));
    cmd.env_remove("ETCOSIM_WAIT").env_remove("ETCOSIM_RT_PRIORITY").env_remove("ETCOSIM_IDLE_POLL");
    cmd
}

/// A run of the loop: its id and folder, cleaned up when dropped.
pub struct Run {
    /// The unique run id.
    pub id: RunId,
    /// Keeps the folder alive until the run is dropped.
    tmp: tempfile::TempDir,
}

impl Run {
    /// A fresh run id (pid, counter and time: unique across parallel tests) and folder.
    pub fn new(tag: &str) -> Self {
        let id = RunId::unique(&format!("t{tag}")).expect("valid run id prefix");
        let tmp = tempfile::Builder::new().prefix(&format!("etcosim-{tag}-")).tempdir().expect("temp dir");
        Run { id, tmp }
    }

    /// The run folder.
    pub fn dir(&self) -> PathBuf {
        self.tmp.path().join("run")
    }

    /// Runs `etcosim <args> --run-id ID --out DIR --no-plots` and returns its output.
    pub fn etcosim(&self, args: &[&str]) -> Output {
        self.output(etcosim(), args)
    }

    /// [`Run::etcosim`] with the defaults a user gets ([`etcosim_with_defaults`]).
    pub fn etcosim_with_defaults(&self, args: &[&str]) -> Output {
        self.output(etcosim_with_defaults(), args)
    }

    fn output(&self, mut cmd: Command, args: &[&str]) -> Output {
        cmd.args(args).args(["--run-id", self.id.as_str(), "--out"]).arg(self.dir()).arg("--no-plots");
        cmd.output().expect("etcosim runs")
    }

    /// The report the run wrote.
    pub fn report(&self) -> Value {
        read_json(&self.dir().join("report.json"))
    }

    /// Files of this run still in /dev/shm or /tmp/iceoryx2.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        etcosim_ipc::cleanup::leftover_files(Some(&self.id))
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // Whatever happened in the test, do not leave this run's shared memory behind.
        let _ = etcosim_ipc::cleanup::remove_run(&self.id);
    }
}

/// Parses a JSON file, with the file name in the panic message.
pub fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {}: {e}", path.display()))
}

/// Panics with the command's stderr unless it succeeded.
pub fn assert_success(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed ({:?}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The first `cols` comma-separated fields of every line of a CSV file.
pub fn leading_columns(path: &Path, cols: usize) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
        .lines()
        .map(|l| l.split(',').take(cols).collect::<Vec<_>>().join(","))
        .collect()
}

/// Writes a scenario whose linear plant diverges (A = 500, no feedback) to `dir`.
pub fn diverging_scenario(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("diverge.toml");
    std::fs::write(
        &path,
        "name = \"diverge\"\n[plant]\nmodel = \"linear\"\nA = [[500.0]]\nB = [[1.0]]\nK = [[0.0]]\nx0 = [1.0]\n\
         [rule]\nkind = \"relative\"\nsigma = 0.1\n[disturbance]\nkind = \"zero\"\n[timing]\nduration_s = 3.0\n",
    )
    .unwrap();
    path
}

/// The launcher's children as (pid, argv): what the process tests search for a role.
pub fn launcher_children(launcher: u32) -> Vec<(String, Vec<String>)> {
    let children =
        std::fs::read_to_string(format!("/proc/{launcher}/task/{launcher}/children")).unwrap_or_default();
    children
        .split_whitespace()
        .map(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args = cmd.split(|b| *b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
            (pid.to_string(), args)
        })
        .collect()
}
