//! The end of a run over Zenoh, where the roles may sit on other hosts
//! (issue 16 item 3): each remote role sends its report part to the plant,
//! so the plant's host holds every part of the run in one folder.
//!
//! - The plant serves `etcosim/<run-id>/part/*` from the moment its session
//!   opens ([`etcosim_ipc::ZenohTransport::serve_parts`]): a part that
//!   arrives is checked (a file name a role hands over; a part is postcard,
//!   of this run, not a plant's) and written into the plant's run folder
//!   before the sender hears `ok`. After its loop the
//!   plant waits, at most `--connect-timeout` (2 s when its own run failed),
//!   until it holds a part of the detector and of the controller, and says
//!   in one line which one it did not get.
//! - The detector and the controller, once their part is complete, send the
//!   files of theirs a report is made of (the detector's
//!   `detector-events-<n>.csv`, a role's `--record` file `<role>-<n>.rec`),
//!   then the part last, each waiting for its `ok` (at most
//!   `--connect-timeout`); the plant counts a role as in once its part is.
//!   They still keep all of it in their own folder as on one host (on one
//!   host that is the same file, written atomically by both); one that could
//!   not send says so in one line naming what to copy.
//!
//! A query with an answer, not a plain publication, because the sender has
//! to know whether its part arrived.

use crate::config::{ProcessConfig, Role};
use crate::exit::Outcome;
use crate::part::ProcessPart;
use etcosim_ipc::ZenohTransport;
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::shutdown::shutdown_requested;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How long a plant whose own run failed waits for the others' parts.
const PARTS_WAIT_AFTER_FAILURE: Duration = Duration::from_secs(2);

/// The roles whose parts the plant collects.
const REMOTE_ROLES: [Role; 2] = [Role::Detector, Role::Controller];

/// The plant's collection of the other roles' parts, served while it lives.
pub struct PartInbox {
    got: Arc<Mutex<Vec<Role>>>,
    _server: etcosim_ipc::transport::zenoh::ExchangeServer,
}

impl PartInbox {
    /// Starts serving the parts of `config`'s run into its run folder.
    pub fn serve(transport: &ZenohTransport, config: &ProcessConfig) -> Result<Self, etcosim_ipc::IpcError> {
        let got = Arc::new(Mutex::new(Vec::new()));
        let (seen, dir, run_id) = (got.clone(), config.out_dir.clone(), config.run_id.as_str().to_string());
        let server = transport.serve_parts(move |name, bytes| {
            if let Some(role) = accept(name, bytes, &run_id, &dir)? {
                seen.lock().unwrap_or_else(|p| p.into_inner()).push(role);
            }
            tracing::info!(file = name, "received over zenoh");
            Ok(())
        })?;
        Ok(PartInbox { got, _server: server })
    }

    /// Whether a part of `role` arrived, or is in `dir` already.
    fn has(&self, role: Role, dir: &Path) -> bool {
        self.got.lock().unwrap_or_else(|p| p.into_inner()).contains(&role) || part_on_disk(role, dir)
    }

    /// Waits until the detector's and the controller's parts are here, at
    /// most `timeout`; returns the roles still missing.
    pub fn wait(&self, dir: &Path, timeout: Duration) -> Vec<Role> {
        let deadline = now_ns().saturating_add(timeout.as_nanos() as u64);
        loop {
            let missing: Vec<Role> = REMOTE_ROLES.into_iter().filter(|r| !self.has(*r, dir)).collect();
            if missing.is_empty() || now_ns() >= deadline || shutdown_requested() {
                return missing;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// What a file a role hands over is, by its name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Handed {
    /// `<role>-<n>.part`.
    Part,
    /// `detector-events-<n>.csv` or `<role>-<n>.rec`.
    File,
}

/// The kind of the file `name`, if it is one the detector or the controller
/// hands over (nothing else is ever written: no path, no other name).
fn handed(name: &str) -> Option<Handed> {
    let number = |s: &str| !s.is_empty() && s.len() <= 10 && s.bytes().all(|b| b.is_ascii_digit());
    let rest = REMOTE_ROLES.iter().find_map(|r| name.strip_prefix(r.name())?.strip_prefix('-'))?;
    if rest.strip_suffix(".part").is_some_and(number) {
        Some(Handed::Part)
    } else if rest.strip_suffix(".rec").is_some_and(number)
        || (name.starts_with("detector-")
            && rest.strip_prefix("events-").and_then(|r| r.strip_suffix(".csv")).is_some_and(number))
    {
        Some(Handed::File)
    } else {
        None
    }
}

/// The files of its own that `part`'s role hands over with it, as they
/// exist in `dir`, the part itself last.
fn files_to_hand(part: &ProcessPart, dir: &Path) -> Vec<String> {
    let (role, n) = (part.role().name(), part.incarnation);
    let mut names: Vec<String> = [format!("{role}-events-{n}.csv"), format!("{role}-{n}.rec")]
        .into_iter()
        .filter(|f| dir.join(f).exists())
        .collect();
    names.push(part.file_name());
    names
}

/// Checks a file that arrived and writes it into `dir`; a part's role is returned.
fn accept(name: &str, bytes: &[u8], run_id: &str, dir: &Path) -> Result<Option<Role>, String> {
    let write = |bytes: &[u8]| {
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        std::fs::create_dir_all(dir)
            .and_then(|_| std::fs::write(&tmp, bytes))
            .and_then(|_| std::fs::rename(&tmp, dir.join(name)))
            .map_err(|e| format!("{name}: cannot write it into {}: {e}", dir.display()))
    };
    match handed(name) {
        None => Err(format!("{name}: not a file the detector or the controller hands over")),
        Some(Handed::File) => write(bytes).map(|_| None),
        Some(Handed::Part) => {
            let part =
                ProcessPart::from_bytes(bytes).map_err(|e| format!("{name}: not a report part: {e}"))?;
            if part.run_id != run_id {
                return Err(format!("{name}: a part of run {:?}, not of {run_id:?}", part.run_id));
            }
            if part.file_name() != name {
                return Err(format!(
                    "{name}: a part of the {} (incarnation {})",
                    part.role().name(),
                    part.incarnation
                ));
            }
            write(bytes)?;
            Ok(Some(part.role()))
        }
    }
}

/// Whether `dir` holds a part file of `role` (any incarnation).
fn part_on_disk(role: Role, dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            handed(&name) == Some(Handed::Part) && name.starts_with(&format!("{}-", role.name()))
        })
    })
}

/// After the loop, with the part complete: the plant collects the others'
/// parts, another role sends its own.
pub fn hand_over(
    transport: &ZenohTransport,
    inbox: Option<PartInbox>,
    config: &ProcessConfig,
    outcome: &Outcome,
) {
    let (part, result) = outcome;
    let dir = config.out_dir.display();
    match inbox {
        Some(inbox) => {
            let timeout = if result.is_ok() {
                config.connect_timeout
            } else {
                config.connect_timeout.min(PARTS_WAIT_AFTER_FAILURE)
            };
            for role in inbox.wait(&config.out_dir, timeout) {
                eprintln!(
                    "warning: plant: no report part from the {} within {:.1} s: copy its {}-<n>.part into {dir} and run `etcosim report {dir}`",
                    role.name(),
                    timeout.as_secs_f64(),
                    role.name()
                );
            }
        }
        None => {
            let names = files_to_hand(part, &config.out_dir);
            let sent = names.iter().try_for_each(|name| {
                let bytes = if *name == part.file_name() {
                    part.to_bytes()
                } else {
                    std::fs::read(config.out_dir.join(name)).map_err(|e| format!("reading {name}: {e}"))?
                };
                transport.send_part(name, bytes, config.connect_timeout)
            });
            match sent {
                Ok(()) => tracing::info!(files = ?names, "sent its report part to the plant"),
                Err(e) => eprintln!(
                    "warning: {}: could not send its report part to the plant ({e}); it stays in {dir} ({})",
                    part.role().name(),
                    names.join(", ")
                ),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_part_is_taken_only_for_this_run_and_under_its_own_name() {
        let dir = tempfile::tempdir().unwrap();
        let mut p = ProcessPart::new(Role::Detector, 0);
        p.run_id = "r1".into();
        let bytes = p.to_bytes();
        assert!(accept("detector-0.part", &bytes, "r2", dir.path()).unwrap_err().contains("run \"r1\""));
        assert!(accept("controller-0.part", &bytes, "r1", dir.path()).unwrap_err().contains("detector"));
        assert!(accept("detector-1.part", &bytes, "r1", dir.path()).unwrap_err().contains("incarnation 0"));
        assert!(
            accept("detector-0.part", b"\xff", "r1", dir.path()).unwrap_err().contains("not a report part")
        );
        let mut plant = ProcessPart::new(Role::Plant, 0);
        plant.run_id = "r1".into();
        assert!(
            accept("plant-0.part", &plant.to_bytes(), "r1", dir.path()).is_err(),
            "the plant's own is not taken"
        );
        assert!(!part_on_disk(Role::Detector, dir.path()));
        assert_eq!(accept("detector-0.part", &bytes, "r1", dir.path()).unwrap(), Some(Role::Detector));
        assert!(part_on_disk(Role::Detector, dir.path()));
        assert!(!part_on_disk(Role::Controller, dir.path()));
        assert_eq!(std::fs::read(dir.path().join("detector-0.part")).unwrap(), bytes);
    }

    #[test]
    fn only_the_files_a_role_hands_over_are_written() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(accept("detector-events-0.csv", b"index\n", "r1", dir.path()).unwrap(), None);
        assert_eq!(std::fs::read(dir.path().join("detector-events-0.csv")).unwrap(), b"index\n");
        assert_eq!(accept("controller-2.rec", b"x", "r1", dir.path()).unwrap(), None);
        for bad in [
            "..",
            "../detector-0.part",
            "plant-controls.csv",
            "controller-events-0.csv",
            "detector-events-.csv",
            "detector-x.rec",
            "report.json",
            "plant-0.rec",
            "detector-0.live",
        ] {
            assert!(accept(bad, b"x", "r1", dir.path()).unwrap_err().contains("not a file"), "{bad}");
        }
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        // The detector hands over its events before its part; files it does not have are left out.
        let mut p = ProcessPart::new(Role::Detector, 0);
        p.run_id = "r1".into();
        assert_eq!(files_to_hand(&p, dir.path()), ["detector-events-0.csv", "detector-0.part"]);
        let c = ProcessPart::new(Role::Controller, 2);
        assert_eq!(files_to_hand(&c, dir.path()), ["controller-2.rec", "controller-2.part"]);
    }
}
