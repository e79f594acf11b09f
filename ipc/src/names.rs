//! Run ids, channel names, roles and the service and node names built from them.
//!
//! Every run of the loop gets its own run id, and every name the IPC layer
//! creates is derived from it: the iceoryx2 services are `etcosim/<run-id>/<channel>`,
//! the iceoryx2 nodes `etcosim-<run-id>-<role>`, the abstract Unix socket of a
//! channel has the service name as its address. Two runs (or two parallel
//! tests) with different run ids therefore never meet, and what a run left
//! behind can be attributed to it (see [`crate::cleanup`]).
//!
//! The character sets are deliberately small (`[A-Za-z0-9_-]` for run ids,
//! `[a-z0-9_-]` for channels, `[a-z0-9_]` for roles): the names end up in file
//! names, socket addresses and CLI arguments, and a role never contains `-`,
//! so a node name splits back into run id and role unambiguously at its last
//! `-`.

use std::fmt;

/// Longest accepted run id, in characters.
pub const MAX_RUN_ID_LEN: usize = 64;
/// Longest accepted channel name, in characters.
pub const MAX_CHANNEL_LEN: usize = 32;
/// Longest accepted role name, in characters.
pub const MAX_ROLE_LEN: usize = 32;

/// Prefix of every service name and node name the crate creates.
pub const NAME_PREFIX: &str = "etcosim";

/// A name given to the IPC layer was not acceptable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// The run id is empty, too long, or has a character outside `[A-Za-z0-9_-]`.
    #[error(
        "invalid run id {value:?}: {reason} (a run id is 1 to {MAX_RUN_ID_LEN} characters of [A-Za-z0-9_-])"
    )]
    RunId {
        /// The rejected value.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The channel name is empty, too long, or has a character outside `[a-z0-9_-]`.
    #[error(
        "invalid channel name {value:?}: {reason} (a channel is 1 to {MAX_CHANNEL_LEN} characters of [a-z0-9_-])"
    )]
    Channel {
        /// The rejected value.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The role name is empty, too long, or has a character outside `[a-z0-9_]`.
    #[error("invalid role {value:?}: {reason} (a role is 1 to {MAX_ROLE_LEN} characters of [a-z0-9_])")]
    Role {
        /// The rejected value.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Checks `value` against a length limit and an allowed character set; `Err` says why not.
fn check(value: &str, max: usize, allowed: impl Fn(char) -> bool) -> Result<(), String> {
    if value.is_empty() {
        return Err("it is empty".into());
    }
    let len = value.chars().count();
    if len > max {
        return Err(format!("it has {len} characters, more than {max}"));
    }
    if let Some(c) = value.chars().find(|&c| !allowed(c)) {
        return Err(format!("character {c:?} is not allowed"));
    }
    Ok(())
}

/// A validated run id: 1 to 64 characters of `[A-Za-z0-9_-]`.
///
/// ```
/// use etcosim_ipc::RunId;
/// assert!(RunId::new("run-42_a").is_ok());
/// assert!(RunId::new("run/42").is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId(String);

impl RunId {
    /// Validates `value`; the error names the value and what is wrong with it.
    pub fn new(value: &str) -> Result<Self, NameError> {
        check(value, MAX_RUN_ID_LEN, |c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            .map_err(|reason| NameError::RunId { value: value.to_owned(), reason })?;
        Ok(Self(value.to_owned()))
    }

    /// A run id that is unique on this machine for practical purposes:
    /// `<prefix>-<pid>-<counter>-<nanoseconds>` (the prefix is cut so that the
    /// result stays within 64 characters). Tests use it so they can run in
    /// parallel.
    pub fn unique(prefix: &str) -> Result<Self, NameError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = crate::clock::now_ns() % 1_000_000_000_000;
        let suffix = format!("-{}-{n}-{nanos}", std::process::id());
        let keep = MAX_RUN_ID_LEN.saturating_sub(suffix.len());
        let prefix: String = prefix.chars().take(keep).collect();
        Self::new(&format!("{prefix}{suffix}"))
    }

    /// The run id as a string.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for RunId {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl AsRef<str> for RunId {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// The channels of the loop, named by what they carry; the direction is fixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Plant → detector, every tick: `StateSample`.
    State,
    /// Detector → controller, at each event: `EventSample`.
    Event,
    /// Controller → plant: `ControlUpdate`.
    Control,
    /// Detector → plant, lockstep only, every tick: `Verdict`.
    Verdict,
}

impl Channel {
    /// All channels, in loop order.
    pub const ALL: [Channel; 4] = [Channel::State, Channel::Event, Channel::Control, Channel::Verdict];

    /// The channel's name as used in service names: `"state"`, `"event"`, `"control"`, `"verdict"`.
    pub const fn name(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Event => "event",
            Channel::Control => "control",
            Channel::Verdict => "verdict",
        }
    }

    /// `etcosim/<run-id>/<channel>` (see [`service_name`]).
    pub fn service_name(self, run_id: &RunId) -> String {
        format!("{NAME_PREFIX}/{run_id}/{}", self.name())
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl AsRef<str> for Channel {
    fn as_ref(&self) -> &str {
        self.name()
    }
}

/// Checks a channel name: 1 to 32 characters of `[a-z0-9_-]`.
///
/// The four loop channels ([`Channel::name`]) are valid; benchmarks may use
/// their own names (e.g. `"ping"`).
pub fn validate_channel(channel: &str) -> Result<(), NameError> {
    check(channel, MAX_CHANNEL_LEN, |c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-')
        .map_err(|reason| NameError::Channel { value: channel.to_owned(), reason })
}

/// Checks a role name: 1 to 32 characters of `[a-z0-9_]` (no `-`, see the module docs).
pub fn validate_role(role: &str) -> Result<(), NameError> {
    check(role, MAX_ROLE_LEN, |c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        .map_err(|reason| NameError::Role { value: role.to_owned(), reason })
}

/// The service name of a channel in a run: `etcosim/<run-id>/<channel>`.
///
/// The same name is used for the publish-subscribe service, its paired event
/// service, the abstract Unix socket and the in-process channel.
///
/// ```
/// use etcosim_ipc::{service_name, Channel, RunId};
/// let run = RunId::new("r1").unwrap();
/// assert_eq!(service_name(&run, Channel::State.name()).unwrap(), "etcosim/r1/state");
/// ```
pub fn service_name(run_id: &RunId, channel: &str) -> Result<String, NameError> {
    validate_channel(channel)?;
    Ok(format!("{NAME_PREFIX}/{run_id}/{channel}"))
}

/// The prefix every service name of `run_id` starts with: `etcosim/<run-id>/`.
pub fn service_prefix(run_id: &RunId) -> String {
    format!("{NAME_PREFIX}/{run_id}/")
}

/// The iceoryx2 node name of a process: `etcosim-<run-id>-<role>`, e.g. `etcosim-r1-plant`.
pub fn node_name(run_id: &RunId, role: &str) -> Result<String, NameError> {
    validate_role(role)?;
    Ok(format!("{NAME_PREFIX}-{run_id}-{role}"))
}

/// Splits a node name made by [`node_name`] back into run id and role; `None`
/// for a node that is not etcosim's.
pub fn parse_node_name(name: &str) -> Option<(RunId, &str)> {
    let rest = name.strip_prefix(NAME_PREFIX)?.strip_prefix('-')?;
    let (run, role) = rest.rsplit_once('-')?;
    validate_role(role).ok()?;
    Some((RunId::new(run).ok()?, role))
}

/// Splits a service name made by [`service_name`] into run id and channel;
/// `None` for a service that is not etcosim's.
pub fn parse_service_name(name: &str) -> Option<(RunId, &str)> {
    let rest = name.strip_prefix(NAME_PREFIX)?.strip_prefix('/')?;
    let (run, channel) = rest.split_once('/')?;
    validate_channel(channel).ok()?;
    Some((RunId::new(run).ok()?, channel))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_validated_and_errors_name_the_value() {
        assert!(RunId::new("a").is_ok());
        assert!(RunId::new(&"x".repeat(64)).is_ok());
        let long = "x".repeat(65);
        let e = RunId::new(&long).unwrap_err().to_string();
        assert!(e.contains(&long) && e.contains("65 characters"), "{e}");
        let e = RunId::new("").unwrap_err().to_string();
        assert!(e.contains("empty"), "{e}");
        let e = RunId::new("a/b").unwrap_err().to_string();
        assert!(e.contains("\"a/b\"") && e.contains("'/'"), "{e}");
        assert!(RunId::new("a b").is_err());
        assert!(RunId::new("ä").is_err());
    }

    #[test]
    fn unique_run_ids_differ_and_are_valid() {
        let a = RunId::unique("test").unwrap();
        let b = RunId::unique("test").unwrap();
        assert_ne!(a, b);
        let long = RunId::unique(&"p".repeat(100)).unwrap();
        assert!(long.as_str().len() <= MAX_RUN_ID_LEN);
    }

    #[test]
    fn names_are_built_and_parsed_back() {
        let run = RunId::new("run-1_x").unwrap();
        assert_eq!(Channel::State.service_name(&run), "etcosim/run-1_x/state");
        assert_eq!(service_name(&run, "ping").unwrap(), "etcosim/run-1_x/ping");
        assert!(service_name(&run, "Ping").is_err());
        assert!(service_name(&run, "").is_err());
        let node = node_name(&run, "plant").unwrap();
        assert_eq!(node, "etcosim-run-1_x-plant");
        let (r, role) = parse_node_name(&node).unwrap();
        assert_eq!((r.as_str(), role), ("run-1_x", "plant"));
        assert!(node_name(&run, "bad-role").is_err());
        assert!(parse_node_name("other-node").is_none());
        let (r, ch) = parse_service_name("etcosim/run-1_x/control").unwrap();
        assert_eq!((r.as_str(), ch), ("run-1_x", "control"));
        assert!(parse_service_name("etcosim/run/x/y").is_none());
        assert!(parse_service_name("My/Funk/Service").is_none());
        for c in Channel::ALL {
            validate_channel(c.name()).unwrap();
        }
    }
}
