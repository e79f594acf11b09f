//! Where a process's Zenoh session listens and connects (`--transport zenoh`).
//!
//! A process started by hand gets its endpoints from the user
//! (`--zenoh-listen`, `--zenoh-connect`, `--zenoh-config`). `etcosim run`
//! starts all three on one host and joins them itself, over loopback TCP
//! ([`ZenohMesh`]): the plant listens on one port, the detector on another
//! and connects to the plant, the controller connects to both, so every pair
//! has its own link and nothing depends on discovery. The launcher picks the
//! two ports and passes them to every child in a hidden `--zenoh-mesh`; each
//! child takes its own role's part ([`ZenohMesh::endpoints`]).

use crate::config::Role;
use etcosim_ipc::transport::zenoh::{ZenohEndpoint, ZenohOptions};
use std::fmt;
use std::path::PathBuf;
use std::time::Duration;

/// The Zenoh flags of the loop's processes.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct ZenohFlags {
    /// With --transport zenoh: listen on this endpoint, tcp/<host>:<port> or
    /// unixsock-stream/<path> (repeatable; default: nowhere).
    #[arg(long = "zenoh-listen", value_name = "ENDPOINT", value_parser = crate::flags::NamedFlag::<ZenohEndpoint>::new())]
    pub listen: Vec<ZenohEndpoint>,
    /// With --transport zenoh: connect to a peer at this endpoint, e.g.
    /// tcp/127.0.0.1:7447 (repeatable); a peer that does not answer within
    /// --connect-timeout is an error naming it.
    #[arg(long = "zenoh-connect", value_name = "ENDPOINT", value_parser = crate::flags::NamedFlag::<ZenohEndpoint>::new())]
    pub connect: Vec<ZenohEndpoint>,
    /// With --transport zenoh: a Zenoh JSON5 config file to start from
    /// (--zenoh-listen/--zenoh-connect override its endpoints; multicast
    /// scouting stays off unless the file mentions it).
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The loopback ports of the launcher's one-host mesh (set by `etcosim run`).
    #[arg(long = "zenoh-mesh", hide = true, value_parser = crate::flags::NamedFlag::<ZenohMesh>::new())]
    pub mesh: Option<ZenohMesh>,
}

impl ZenohFlags {
    /// True when any Zenoh flag is given.
    pub fn any(&self) -> bool {
        !self.listen.is_empty() || !self.connect.is_empty() || self.config.is_some() || self.mesh.is_some()
    }

    /// The flags that parse back into these values.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        for e in &self.listen {
            v.extend(["--zenoh-listen".into(), e.to_string()]);
        }
        for e in &self.connect {
            v.extend(["--zenoh-connect".into(), e.to_string()]);
        }
        if let Some(c) = &self.config {
            v.extend(["--zenoh-config".into(), c.display().to_string()]);
        }
        if let Some(m) = &self.mesh {
            v.extend(["--zenoh-mesh".into(), m.to_string()]);
        }
        v
    }

    /// Checks the flags against the transport: one line naming the flag.
    pub fn check(&self, transport: etcosim_ipc::TransportKind) -> Result<(), String> {
        if transport != etcosim_ipc::TransportKind::Zenoh && self.any() {
            let flag = if !self.listen.is_empty() {
                "--zenoh-listen"
            } else if !self.connect.is_empty() {
                "--zenoh-connect"
            } else if self.config.is_some() {
                "--zenoh-config"
            } else {
                "--zenoh-mesh"
            };
            return Err(format!("{flag} needs --transport zenoh (the transport is {transport})"));
        }
        if let Some(path) = &self.config {
            etcosim_ipc::transport::zenoh::check_config_file(path)
                .map_err(|e| format!("--zenoh-config: {e}"))?;
        }
        Ok(())
    }

    /// The session options of `role`: the user's endpoints, then the mesh's.
    pub fn options(&self, role: Role, connect_timeout: Duration) -> ZenohOptions {
        let mut listen = self.listen.clone();
        let mut connect = self.connect.clone();
        if let Some(mesh) = &self.mesh {
            let (l, c) = mesh.endpoints(role);
            listen.extend(l);
            connect.extend(c);
        }
        ZenohOptions { listen, connect, config_file: self.config.clone(), connect_timeout }
    }
}

/// The launcher's one-host mesh: the loopback ports the plant and the
/// detector listen on (`--zenoh-mesh 40123,40124`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ZenohMesh {
    /// The plant's port.
    pub plant: u16,
    /// The detector's port.
    pub detector: u16,
}

impl ZenohMesh {
    /// Two free loopback ports (bound and released at once: another
    /// process may take one before the children bind it, which then fails
    /// the run with the port in its error, never silently).
    pub fn pick() -> std::io::Result<Self> {
        let a = std::net::TcpListener::bind("127.0.0.1:0")?;
        let b = std::net::TcpListener::bind("127.0.0.1:0")?;
        Ok(ZenohMesh { plant: a.local_addr()?.port(), detector: b.local_addr()?.port() })
    }

    /// What `role` listens on and connects to: the plant listens; the
    /// detector listens and connects to the plant; the controller connects
    /// to both.
    pub fn endpoints(&self, role: Role) -> (Vec<ZenohEndpoint>, Vec<ZenohEndpoint>) {
        let plant = ZenohEndpoint::loopback_tcp(self.plant);
        let detector = ZenohEndpoint::loopback_tcp(self.detector);
        match role {
            Role::Plant => (vec![plant], vec![]),
            Role::Detector => (vec![detector], vec![plant]),
            Role::Controller => (vec![], vec![plant, detector]),
        }
    }
}

impl fmt::Display for ZenohMesh {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{}", self.plant, self.detector)
    }
}

impl std::str::FromStr for ZenohMesh {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("invalid --zenoh-mesh value {s:?} (expected <plant port>,<detector port>)");
        let (p, d) = s.split_once(',').ok_or_else(bad)?;
        let port = |v: &str| v.trim().parse::<u16>().ok().filter(|&p| p != 0).ok_or_else(bad);
        Ok(ZenohMesh { plant: port(p)?, detector: port(d)? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_ipc::TransportKind;

    #[test]
    fn the_mesh_joins_every_pair_once() {
        let mesh: ZenohMesh = "7001,7002".parse().unwrap();
        assert_eq!(mesh.to_string().parse::<ZenohMesh>().unwrap(), mesh);
        let ep = |p| ZenohEndpoint::loopback_tcp(p);
        assert_eq!(mesh.endpoints(Role::Plant), (vec![ep(7001)], vec![]));
        assert_eq!(mesh.endpoints(Role::Detector), (vec![ep(7002)], vec![ep(7001)]));
        assert_eq!(mesh.endpoints(Role::Controller), (vec![], vec![ep(7001), ep(7002)]));
        for bad in ["7001", "0,7002", "a,b", "7001,70000"] {
            assert!(bad.parse::<ZenohMesh>().unwrap_err().contains(&format!("{bad:?}")), "{bad}");
        }
        let picked = ZenohMesh::pick().unwrap();
        assert_ne!(picked.plant, picked.detector);
    }

    #[test]
    fn user_endpoints_come_first_and_need_the_zenoh_transport() {
        let flags = ZenohFlags {
            connect: vec!["tcp/10.0.0.1:7447".parse().unwrap()],
            mesh: Some(ZenohMesh { plant: 7001, detector: 7002 }),
            ..ZenohFlags::default()
        };
        let o = flags.options(Role::Detector, Duration::from_secs(3));
        assert_eq!(
            o.connect.iter().map(|e| e.as_str()).collect::<Vec<_>>(),
            ["tcp/10.0.0.1:7447", "tcp/127.0.0.1:7001"]
        );
        assert_eq!(o.listen, vec![ZenohEndpoint::loopback_tcp(7002)]);
        assert_eq!(o.connect_timeout, Duration::from_secs(3));
        assert!(flags.check(TransportKind::Zenoh).is_ok());
        let e = flags.check(TransportKind::Iceoryx2).unwrap_err();
        assert_eq!(e, "--zenoh-connect needs --transport zenoh (the transport is iceoryx2)");
        assert!(ZenohFlags::default().check(TransportKind::UnixSocket).is_ok());
        let missing = ZenohFlags { config: Some("/nonexistent/zenoh.json5".into()), ..ZenohFlags::default() };
        let e = missing.check(TransportKind::Zenoh).unwrap_err();
        assert!(e.starts_with("--zenoh-config: /nonexistent/zenoh.json5"), "{e}");
    }
}
