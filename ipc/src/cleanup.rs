//! Removing what dead processes left, and finding what a run left behind.
//!
//! iceoryx2 keeps its state in files: shared memory in `/dev/shm`
//! (`iox2_*`), and service descriptions, node records, port tags and one
//! Unix datagram socket per listener under `/tmp/iceoryx2/`. A process that
//! exits cleanly removes its own; a killed one leaves them until another
//! process cleans up its dead node (iceoryx2 detects death through file
//! locks, ~0.5 s after `kill -9`). iceoryx2 does this by default whenever a
//! node is created or destroyed and a service is opened;
//! [`cleanup_dead_nodes`] does it explicitly (call it at start and at exit),
//! and [`remove_run`] removes everything of one run, including services
//! whose every node is gone.
//!
//! **Attributing files to a run.** File names carry no service or node
//! names: static service configs are named by a hash of the service name
//! (`services/iox2_<sha1>.service`), dynamic configs by a numeric unique
//! service id, data segments, connections and event sockets by numeric
//! port ids (`/dev/shm/iox2_<hash>_<port-id>.data`,
//! `..._<publisher-id>_<subscriber-id>.connection`,
//! `/tmp/iceoryx2/iox2_<listener-id>.event`), node records by the node id.
//! The names are recoverable from the records iceoryx2 keeps, and
//! [`leftover_files`] follows them: a node's `iox2_node.details` holds its
//! name (`etcosim-<run-id>-<role>`), the node's folder holds one tag per
//! port and per service it uses, and a `.service` file holds the service
//! name and unique id. A file whose records are already gone (say, a data
//! segment whose node folder was removed by hand) cannot be attributed;
//! [`leftover_files`]`(None)` lists every iceoryx2 file on the machine for
//! that case (meaningful on a quiet machine).
//!
//! One 16-byte `iox2_*_node.*.global_mgmt` file in `/dev/shm` is
//! machine-wide iceoryx2 state that is meant to stay; it is never listed.
//!
//! The Unix-socket transport binds abstract socket names, which are not
//! files and vanish with the last descriptor; [`leftover_sockets`] lists any
//! still bound, from `/proc/net/unix`.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use iceoryx2::prelude::{
    CallbackProgression, Config, MessagingPattern, Node, NodeBuilder, NodeState, ServiceName, ipc,
};

use crate::names::{NAME_PREFIX, RunId, node_name, parse_node_name, parse_service_name};

/// Where iceoryx2 keeps its shared memory.
pub const SHM_DIR: &str = "/dev/shm";

/// Cleaning up failed.
#[derive(Debug, thiserror::Error)]
pub enum CleanupError {
    /// iceoryx2 could not list its nodes or services.
    #[error("cannot list the iceoryx2 {what}: {reason}")]
    List {
        /// `"nodes"` or `"services"`.
        what: &'static str,
        /// iceoryx2's error.
        reason: String,
    },
    /// A helper node for force-removing services could not be made.
    #[error("cannot create the cleanup node `{node}`: {reason}")]
    Node {
        /// The node name.
        node: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A run id was not valid.
    #[error(transparent)]
    Name(#[from] crate::names::NameError),
}

/// What [`cleanup_dead_nodes`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be cleaned (no permission, or another process is at it).
    pub failed: u64,
}

/// Removes the resources of every dead iceoryx2 node on the machine (of any
/// run), as `Node::list` reports them. Safe while other runs are active:
/// only nodes whose process is gone are touched.
pub fn cleanup_dead_nodes() -> Result<DeadNodeCleanup, CleanupError> {
    crate::init_logging();
    let mut report = DeadNodeCleanup::default();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => report.cleaned += 1,
                Err(e) => {
                    tracing::debug!(error = ?e, "cannot clean up a dead iceoryx2 node");
                    report.failed += 1;
                }
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::List { what: "nodes", reason: e.to_string() })?;
    Ok(report)
}

/// An iceoryx2 node of a run, as `Node::list` reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunNode {
    /// The node name, `etcosim-<run-id>-<role>`.
    pub name: String,
    /// The role part of the name.
    pub role: String,
    /// The owning process.
    pub pid: u32,
    /// False when the process is gone and the node awaits cleanup.
    pub alive: bool,
}

/// The iceoryx2 nodes of `run_id` (alive or dead), via iceoryx2's own listing.
pub fn run_nodes(run_id: &RunId) -> Result<Vec<RunNode>, CleanupError> {
    use iceoryx2::node::NodeView;
    crate::init_logging();
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let (view, alive) = match &state {
            NodeState::Alive(v) => (v.details().clone(), true),
            NodeState::Dead(v) => (v.details().clone(), false),
            _ => (None, false),
        };
        if let Some(d) = view {
            let name = d.name().as_str().to_owned();
            if let Some((run, role)) = parse_node_name(&name)
                && &run == run_id
            {
                let role = role.to_owned();
                nodes.push(RunNode { name, role, pid: d.process_id().value() as u32, alive });
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::List { what: "nodes", reason: e.to_string() })?;
    Ok(nodes)
}

/// A service of a run, via iceoryx2's own listing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunService {
    /// The service name, `etcosim/<run-id>/<channel>`.
    pub name: String,
    /// True for the publish-subscribe service, false for the paired event service.
    pub publish_subscribe: bool,
    /// Nodes registered at the service whose process is alive.
    pub alive_nodes: usize,
    /// Nodes registered at the service whose process is gone.
    pub dead_nodes: usize,
}

/// The services of `run_id` that still exist.
pub fn run_services(run_id: &RunId) -> Result<Vec<RunService>, CleanupError> {
    use iceoryx2::prelude::Service as _;
    use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Static;
    crate::init_logging();
    let mut out = Vec::new();
    ipc::Service::list(Config::global_config(), |details| {
        let name = details.static_details.name().as_str().to_owned();
        if let Some((run, _)) = parse_service_name(&name)
            && &run == run_id
        {
            let publish_subscribe =
                matches!(details.static_details.messaging_pattern(), Static::PublishSubscribe(_));
            let (mut alive_nodes, mut dead_nodes) = (0, 0);
            for n in details.dynamic_details.iter().flat_map(|d| d.nodes.iter()) {
                match n {
                    NodeState::Alive(_) => alive_nodes += 1,
                    _ => dead_nodes += 1,
                }
            }
            out.push(RunService { name, publish_subscribe, alive_nodes, dead_nodes });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| CleanupError::List { what: "services", reason: e.to_string() })?;
    Ok(out)
}

/// What [`remove_run`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunRemoval {
    /// Dead nodes (of any run) cleaned up on the way.
    pub dead_nodes: DeadNodeCleanup,
    /// Services of the run force-removed because no live node used them.
    pub services_removed: Vec<String>,
    /// Services of the run left alone because a live process still uses them.
    pub services_in_use: Vec<String>,
}

/// Removes everything `run_id` left: cleans up dead nodes, then
/// force-removes every service `etcosim/<run-id>/*` that no live node uses.
/// Services still used by a live process are left alone and reported (stop
/// the run's processes first). Abstract Unix sockets need no removal.
pub fn remove_run(run_id: &RunId) -> Result<RunRemoval, CleanupError> {
    let dead_nodes = cleanup_dead_nodes()?;
    let mut report = RunRemoval { dead_nodes, ..RunRemoval::default() };
    let services = run_services(run_id)?;
    let (idle, busy): (Vec<_>, Vec<_>) = services.into_iter().partition(|s| s.alive_nodes == 0);
    report.services_in_use = busy.into_iter().map(|s| s.name).collect();
    if idle.is_empty() {
        return Ok(report);
    }
    let helper = node_name(run_id, "cleanup")?;
    let node = NodeBuilder::new()
        .name(
            &helper
                .as_str()
                .try_into()
                .map_err(|e| CleanupError::Node { node: helper.clone(), reason: format!("{e:?}") })?,
        )
        .signal_handling_mode(iceoryx2::prelude::SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| CleanupError::Node { node: helper.clone(), reason: e.to_string() })?;
    for s in idle {
        let Ok(name) = ServiceName::new(&s.name) else { continue };
        let pattern =
            if s.publish_subscribe { MessagingPattern::PublishSubscribe } else { MessagingPattern::Event };
        // SAFETY: no live node uses the service (checked above), which is
        // force_remove_service's precondition.
        match unsafe { node.force_remove_service(&name, pattern) } {
            Ok(_) => report.services_removed.push(s.name),
            Err(e) => {
                tracing::warn!(service = %s.name, error = ?e, "cannot force-remove an iceoryx2 service")
            }
        }
    }
    report.services_removed.sort();
    report.services_removed.dedup();
    Ok(report)
}

/// The iceoryx2 root folder (`/tmp/iceoryx2/` by default).
fn iox_root() -> PathBuf {
    crate::init_logging();
    PathBuf::from(Config::global_config().global.root_path().to_string())
}

/// Reads `key = "value"` from the top-level table of a TOML record.
fn top_level_string(text: &str, key: &str) -> Option<String> {
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            break;
        }
        if let Some((k, v)) = line.split_once('=')
            && k.trim() == key
        {
            return Some(v.trim().trim_matches('"').to_owned());
        }
    }
    None
}

/// The `<id>` of a file named `iox2_<id>.<suffix>`.
fn single_id(file: &str, prefix: &str, suffix: &str) -> Option<String> {
    Some(file.strip_prefix(prefix)?.strip_suffix(suffix)?.to_owned())
}

/// The numeric ids in a shared-memory file name `iox2_<hash>_<id>[_<id>].<suffix>`.
fn shm_ids(file: &str, prefix: &str) -> Vec<String> {
    let Some(rest) = file.strip_prefix(prefix) else { return Vec::new() };
    let Some((_hash, rest)) = rest.split_once('_') else { return Vec::new() };
    let stem = rest.split('.').next().unwrap_or("");
    stem.split('_')
        .filter(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        .map(str::to_owned)
        .collect()
}

fn is_global_mgmt(file: &str) -> bool {
    file.ends_with(".global_mgmt")
}

fn read_dir_names(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|it| it.filter_map(|e| e.ok()).filter_map(|e| e.file_name().into_string().ok()).collect())
        .unwrap_or_default()
}

fn walk_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for name in read_dir_names(dir) {
        let p = dir.join(name);
        if p.is_dir() {
            let before = out.len();
            walk_files(&p, out);
            if out.len() == before {
                // An empty folder other than the fixed `services/` and `nodes/` is a leftover too.
                if p.parent().is_some_and(|parent| parent.file_name().is_some_and(|n| n == "nodes")) {
                    out.push(p);
                }
            }
        } else {
            out.push(p);
        }
    }
}

/// The iceoryx2 files of a run in `/dev/shm` and `/tmp/iceoryx2/`, or, with
/// `None`, every iceoryx2 file of any run (see the module docs for how
/// files are attributed, and what cannot be). The machine-wide
/// `*.global_mgmt` file is never listed. An empty result after a run's
/// processes exited means the run left nothing behind.
pub fn leftover_files(run_id: Option<&RunId>) -> Vec<PathBuf> {
    let root = iox_root();
    let prefix = Config::global_config().global.prefix.to_string();
    let shm = Path::new(SHM_DIR);
    let mut out = Vec::new();
    let Some(run_id) = run_id else {
        for f in read_dir_names(shm) {
            if f.starts_with(&prefix) && !is_global_mgmt(&f) {
                out.push(shm.join(f));
            }
        }
        walk_files(&root, &mut out);
        out.sort();
        return out;
    };

    // Nodes of the run: their records name them.
    let nodes_dir = root.join(Config::global_config().global.node.directory.to_string());
    let mut node_ids = HashSet::new();
    let mut ids = HashSet::new(); // port ids and unique service ids
    let mut hashes = HashSet::new(); // service-name hashes
    for entry in read_dir_names(&nodes_dir) {
        let dir = nodes_dir.join(&entry);
        if !dir.is_dir() {
            continue;
        }
        let details = std::fs::read_to_string(dir.join(format!("{prefix}node.details"))).unwrap_or_default();
        let Some(name) = top_level_string(&details, "name") else { continue };
        let Some((run, _)) = parse_node_name(&name) else { continue };
        if &run != run_id {
            continue;
        }
        node_ids.insert(entry.clone());
        for f in read_dir_names(&dir) {
            if let Some(id) = single_id(&f, &prefix, ".port_tag") {
                ids.insert(id);
            } else if let Some(h) = single_id(&f, &prefix, ".service_tag") {
                hashes.insert(h);
            }
        }
        walk_files(&dir, &mut out);
        if read_dir_names(&dir).is_empty() {
            out.push(dir);
        }
    }
    for f in read_dir_names(&nodes_dir) {
        if let Some(rest) = f.strip_prefix(&prefix)
            && let Some((id, _)) = rest.split_once('.')
            && node_ids.contains(id)
        {
            out.push(nodes_dir.join(f));
        }
    }

    // Services of the run: their static configs name them.
    let services_dir = root.join(Config::global_config().global.service.directory.to_string());
    for f in read_dir_names(&services_dir) {
        let Some(hash) = single_id(&f, &prefix, ".service") else { continue };
        let text = std::fs::read_to_string(services_dir.join(&f)).unwrap_or_default();
        let belongs = top_level_string(&text, "service_name")
            .and_then(|n| parse_service_name(&n).map(|(run, _)| &run == run_id))
            .unwrap_or(false);
        if belongs || hashes.contains(&hash) {
            out.push(services_dir.join(&f));
            if let Some(id) = unique_service_id(&text) {
                ids.insert(id);
            }
        }
    }

    // Shared memory and listener sockets named by those ids.
    for f in read_dir_names(shm) {
        if f.starts_with(&prefix)
            && !is_global_mgmt(&f)
            && shm_ids(&f, &prefix).iter().any(|id| ids.contains(id))
        {
            out.push(shm.join(f));
        }
    }
    for f in read_dir_names(&root) {
        if let Some(rest) = f.strip_prefix(&prefix)
            && let Some((id, _)) = rest.split_once('.')
            && ids.contains(id)
        {
            out.push(root.join(f));
        }
    }
    out.sort();
    out.dedup();
    out
}

/// The unique service id (as iceoryx2 prints it in file names) from a
/// static service config: `(unique_value << 64) | payload_value`.
fn unique_service_id(text: &str) -> Option<String> {
    let mut in_table = false;
    let (mut payload, mut unique) = (None, None);
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_table = line == "[unique_service_id]";
            continue;
        }
        if !in_table {
            continue;
        }
        if let Some((k, v)) = line.split_once('=') {
            let v: Option<u128> = v.trim().parse().ok();
            match k.trim() {
                "payload_value" => payload = v,
                "unique_value" => unique = v,
                _ => {}
            }
        }
    }
    Some(((unique? << 64) | payload?).to_string())
}

/// Abstract Unix sockets of a run (`@etcosim/<run-id>/...`), or of any
/// etcosim run with `None`, that are still bound, from `/proc/net/unix`.
pub fn leftover_sockets(run_id: Option<&RunId>) -> Vec<String> {
    let text = std::fs::read_to_string("/proc/net/unix").unwrap_or_default();
    sockets_in_proc_net_unix(&text, run_id)
}

fn sockets_in_proc_net_unix(text: &str, run_id: Option<&RunId>) -> Vec<String> {
    let want = match run_id {
        Some(r) => format!("@{}", crate::names::service_prefix(r)),
        None => format!("@{NAME_PREFIX}/"),
    };
    let mut out: Vec<String> = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(7))
        .filter(|p| p.starts_with(&want))
        .map(str::to_owned)
        .collect();
    out.sort();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_parsed() {
        let details = "executable = \"plant\"\nprocess = 12\nname = \"etcosim-r1-plant\"\n\n[config.global]\nname = \"x\"\n";
        assert_eq!(top_level_string(details, "name").unwrap(), "etcosim-r1-plant");
        assert_eq!(top_level_string(details, "missing"), None);
        let service = "service_hash = \"f42e\"\nservice_name = \"etcosim/r1/state\"\n\n[unique_service_id]\npayload_value = 2617600438823815231\nunique_value = 4294990311\n\n[x]\n";
        assert_eq!(top_level_string(service, "service_name").unwrap(), "etcosim/r1/state");
        let id: u128 = (4294990311u128 << 64) | 2617600438823815231u128;
        assert_eq!(unique_service_id(service).unwrap(), id.to_string());
        assert_eq!(unique_service_id("x = 1"), None);
    }

    #[test]
    fn file_names_yield_their_ids() {
        let p = "iox2_";
        assert_eq!(
            shm_ids("iox2_0354a209_237684782915342269223912080935.data", p),
            vec!["237684782915342269223912080935"]
        );
        assert_eq!(shm_ids("iox2_b9fc_2376_3169.connection", p), vec!["2376", "3169"]);
        assert!(shm_ids("iox2_9204dd_node.0_10_0.global_mgmt", p).is_empty());
        assert!(is_global_mgmt("iox2_9204dd_node.0_10_0.global_mgmt"));
        assert_eq!(single_id("iox2_475.port_tag", p, ".port_tag").unwrap(), "475");
        assert_eq!(single_id("iox2_475.event", p, ".port_tag"), None);
    }

    #[test]
    fn abstract_sockets_are_found_by_run() {
        let text = "Num       RefCount Protocol Flags    Type St Inode Path\n\
            0000000000000000: 00000002 00000000 00010000 0005 01 123 @etcosim/r1/state\n\
            0000000000000000: 00000002 00000000 00010000 0005 01 124 @etcosim/r10/state\n\
            0000000000000000: 00000002 00000000 00010000 0005 01 125 /run/other.sock\n\
            0000000000000000: 00000003 00000000 00000000 0001 03 126\n";
        let r1 = RunId::new("r1").unwrap();
        assert_eq!(sockets_in_proc_net_unix(text, Some(&r1)), vec!["@etcosim/r1/state"]);
        assert_eq!(sockets_in_proc_net_unix(text, None).len(), 2);
    }
}
