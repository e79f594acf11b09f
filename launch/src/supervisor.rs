//! The launcher: starts the plant, detector and controller as child
//! processes (the `etcosim` binary re-executed with a hidden `__role`
//! sub-command), watches them, and stops them all when one of them fails or
//! the user interrupts.
//!
//! Children die with the launcher (`PR_SET_PDEATHSIG`), notice its death at
//! their next wait (at most 200 ms), and each writes its part of the report
//! whatever made it stop.

use anyhow::{Context, Result};
use etcosim_ipc::clock::now_ns;
use etcosim_runtime::config::Role;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How often the launcher looks at its children.
const POLL: Duration = Duration::from_millis(10);
/// How long stopped children get to write their parts before SIGKILL.
const GRACE: Duration = Duration::from_millis(900);

/// What to do when a child dies during the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RestartPolicy {
    /// Stop the run and report which process died.
    Never,
    /// Start the dead process again; it reattaches to the same services.
    OnFailure,
}

/// Everything needed to start one child.
#[derive(Clone, Debug)]
pub struct ChildSpec {
    /// The executable (the running `etcosim` binary).
    pub exe: PathBuf,
    /// Arguments common to all three roles (scenario file, run id, mode, …).
    pub common: Vec<String>,
    /// The run folder (children's stderr goes to `<role>.log` there).
    pub dir: PathBuf,
}

/// A period during which one process was down.
#[derive(Clone, Debug, PartialEq)]
pub struct Gap {
    /// The process.
    pub role: Role,
    /// CLOCK_MONOTONIC ns when the launcher noticed the death.
    pub noticed_ns: u64,
    /// CLOCK_MONOTONIC ns when the replacement was started.
    pub restarted_ns: Option<u64>,
    /// The incarnation that died.
    pub incarnation: u32,
    /// How it died.
    pub cause: String,
    /// Which child it was, in start order (a fleet maps it to its loop).
    pub child: usize,
}

/// How the run ended, as seen by the launcher.
#[derive(Clone, Debug, PartialEq)]
pub enum Ending {
    /// The plant finished its ticks and the others drained.
    Completed,
    /// A process died (and was not restarted): which, and how.
    ChildFailed {
        /// The process.
        role: Role,
        /// Its pid.
        pid: u32,
        /// Exit status or signal.
        cause: String,
    },
    /// SIGINT/SIGTERM to the launcher.
    Interrupted {
        /// The signal number.
        signal: i32,
    },
}

/// The three children and what happened to them.
pub struct Supervisor {
    spec: ChildSpec,
    children: Vec<(Role, Child, u32)>,
    /// Each child's spec, by child (a fleet's loops have their own).
    specs: Vec<ChildSpec>,
    /// Every pid started, with its child.
    pid_children: Vec<(u32, usize)>,
    /// Down periods (restarts).
    pub gaps: Vec<Gap>,
    /// Pids per role and incarnation, in start order.
    pub pids: Vec<(Role, u32, u32)>,
    restart: RestartPolicy,
}

impl Supervisor {
    /// Starts controller, detector and plant (in that order: the plant waits for the others).
    pub fn start(spec: ChildSpec, restart: RestartPolicy) -> Result<Self> {
        Self::start_roles(spec, restart, &[Role::Controller, Role::Detector, Role::Plant])
    }

    /// Starts only `roles`, in that order (a replay at recorded speed starts
    /// the detector and the controller and stands in for the plant itself).
    pub fn start_roles(spec: ChildSpec, restart: RestartPolicy, roles: &[Role]) -> Result<Self> {
        Self::start_children(roles.iter().map(|&r| (r, spec.clone())).collect(), restart)
    }

    /// Starts each child with its own spec, in that order (a fleet's plants
    /// and detectors have their loop's run id and folder). If one cannot be
    /// started, the ones already started are stopped.
    pub fn start_children(children: Vec<(Role, ChildSpec)>, restart: RestartPolicy) -> Result<Self> {
        let spec = children.first().map(|(_, s)| s.clone()).context("no process to start")?;
        let mut s = Supervisor {
            spec,
            children: Vec::new(),
            specs: Vec::new(),
            pid_children: Vec::new(),
            gaps: Vec::new(),
            pids: Vec::new(),
            restart,
        };
        for (i, (role, spec)) in children.into_iter().enumerate() {
            s.specs.push(spec);
            match s.spawn(role, 0, i) {
                Ok(child) => s.children.push((role, child, 0)),
                Err(e) => {
                    s.stop_all();
                    return Err(e);
                }
            }
        }
        Ok(s)
    }

    fn spawn(&mut self, role: Role, incarnation: u32, i: usize) -> Result<Child> {
        let spec = &self.specs[i];
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(spec.dir.join(format!("{}.log", role.name())))
            .with_context(|| format!("creating {}.log", role.name()))?;
        let child = Command::new(&spec.exe)
            .arg("__role")
            .arg(role.name())
            .args(&spec.common)
            .arg("--incarnation")
            .arg(incarnation.to_string())
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log))
            .spawn()
            .with_context(|| format!("starting the {} process ({})", role.name(), spec.exe.display()))?;
        self.pids.push((role, incarnation, child.id()));
        self.pid_children.push((child.id(), i));
        tracing::info!(role = role.name(), incarnation, pid = child.id(), "started");
        Ok(child)
    }

    /// Watches the children until the run ends; `interrupted()` is polled for
    /// SIGINT/SIGTERM to the launcher, and `on_poll` is called at every poll
    /// (the soak test's chaos schedule kills processes from there).
    pub fn supervise(
        &mut self,
        interrupted: impl Fn() -> Option<i32>,
        on_poll: &mut dyn FnMut(&mut Supervisor),
    ) -> Ending {
        loop {
            on_poll(self);
            if let Some(signal) = interrupted() {
                tracing::info!(signal, "interrupted; stopping the processes");
                self.stop_all();
                return Ending::Interrupted { signal };
            }
            // The plant ending successfully ends the run: the end marker
            // travels round the loop and the others stop after it. A detector
            // or controller exits successfully only once that marker reached
            // it; any other exit is a death.
            let mut dead = None;
            let mut plants_done = 0;
            for (i, (role, child, _)) in self.children.iter_mut().enumerate() {
                let Ok(Some(status)) = child.try_wait() else { continue };
                if *role == Role::Plant && status.success() {
                    plants_done += 1;
                    continue;
                }
                if !status.success() {
                    dead = Some((i, status));
                    break;
                }
            }
            let plants = self.children.iter().filter(|(r, _, _)| *r == Role::Plant).count();
            if dead.is_none() && plants_done == plants && plants > 0 {
                tracing::info!("the plants finished their ticks; draining the others");
                self.wait_for_drain();
                return Ending::Completed;
            }
            if let Some((i, status)) = dead {
                let (role, pid, incarnation) =
                    (self.children[i].0, self.children[i].1.id(), self.children[i].2);
                let cause = describe(status);
                let noticed_ns = now_ns();
                tracing::info!(role = role.name(), incarnation, pid, %cause, "process died");
                // Let the survivors notice at once that the dead node's ports are gone.
                let _ = etcosim_ipc::cleanup::cleanup_dead_nodes();
                // A restarted plant resumes from its checkpoint (realtime only).
                let can_restart = self.restart == RestartPolicy::OnFailure;
                if can_restart {
                    match self.spawn(role, incarnation + 1, i) {
                        Ok(child) => {
                            self.children[i] = (role, child, incarnation + 1);
                            self.gaps.push(Gap {
                                role,
                                noticed_ns,
                                restarted_ns: Some(now_ns()),
                                incarnation,
                                cause,
                                child: i,
                            });
                            continue;
                        }
                        Err(e) => {
                            self.stop_all();
                            return Ending::ChildFailed {
                                role,
                                pid,
                                cause: format!("{cause}; restart failed: {e:#}"),
                            };
                        }
                    }
                }
                self.gaps.push(Gap {
                    role,
                    noticed_ns,
                    restarted_ns: None,
                    incarnation,
                    cause: cause.clone(),
                    child: i,
                });
                self.stop_all();
                return Ending::ChildFailed { role, pid, cause };
            }
            std::thread::sleep(POLL);
        }
    }

    /// The plant has finished: the end marker is travelling round the loop and
    /// the detector and controller stop when it reaches them.
    fn wait_for_drain(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if self.children.iter_mut().all(|(_, c, _)| matches!(c.try_wait(), Ok(Some(_)))) {
                return;
            }
            std::thread::sleep(POLL);
        }
        self.stop_all();
    }

    /// SIGTERM to every live child, SIGKILL to what is left after the grace period.
    pub fn stop_all(&mut self) {
        for (_, c, _) in &mut self.children {
            if matches!(c.try_wait(), Ok(None)) {
                // SAFETY: kill with a valid pid of our own child and a valid signal.
                unsafe {
                    libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
                }
            }
        }
        let deadline = Instant::now() + GRACE;
        while Instant::now() < deadline {
            if self.children.iter_mut().all(|(_, c, _)| matches!(c.try_wait(), Ok(Some(_)))) {
                return;
            }
            std::thread::sleep(POLL);
        }
        for (_, c, _) in &mut self.children {
            if matches!(c.try_wait(), Ok(None)) {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

impl Supervisor {
    /// The children that are alive: role, pid, incarnation.
    pub fn live_children(&mut self) -> Vec<(Role, u32, u32)> {
        self.children
            .iter_mut()
            .filter_map(|(r, c, inc)| matches!(c.try_wait(), Ok(None)).then(|| (*r, c.id(), *inc)))
            .collect()
    }

    /// The children that have exited: role, pid, whether successfully, and how.
    pub fn exited(&mut self) -> Vec<(Role, u32, bool, String)> {
        self.children
            .iter_mut()
            .filter_map(|(r, c, _)| match c.try_wait() {
                Ok(Some(status)) => Some((*r, c.id(), status.success(), describe(status))),
                _ => None,
            })
            .collect()
    }

    /// Sends SIGKILL to the child `pid` (one of ours).
    pub fn kill_child(&mut self, pid: u32) {
        if let Some((_, c, _)) = self.children.iter_mut().find(|(_, c, _)| c.id() == pid) {
            let _ = c.kill();
        }
    }

    /// Which child (in start order) the process `pid` was, whatever incarnation.
    pub fn child_of_pid(&self, pid: u32) -> Option<usize> {
        self.pid_children.iter().find(|(p, _)| *p == pid).map(|(_, i)| *i)
    }

    /// The run folder (of the first child).
    pub fn dir(&self) -> &std::path::Path {
        &self.spec.dir
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with status {c}"),
        (None, Some(s)) => format!("killed by signal {s} ({})", signal_name(s)),
        _ => "ended".to_string(),
    }
}

fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        _ => "signal",
    }
}
