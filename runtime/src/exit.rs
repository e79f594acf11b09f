//! How a process starts and ends: the transport it asked for, its part of the
//! report written whatever happened, and the exit code (0 success, 1 the run
//! failed, 2 bad arguments). Shared by the three process binaries and by the
//! launcher's `__role` re-execution.

use crate::config::{ProcessArgs, ProcessConfig, Role};
use crate::part::ProcessPart;
use etcosim_ipc::{Iox2Transport, IpcError, Transport, TransportKind, UdsTransport, ZenohTransport};
use std::process::ExitCode;

/// A process's outcome: its part of the report (always) and whether it succeeded.
#[derive(Debug)]
pub struct ProcessRun<E> {
    /// The part of the report, complete up to where the process stopped.
    pub part: ProcessPart,
    /// `Err` when the process stopped early.
    pub result: Result<(), E>,
}

impl<E: std::fmt::Display> ProcessRun<E> {
    /// A run that failed before it began.
    pub fn failed(role: Role, incarnation: u32, e: E) -> Self {
        let mut part = ProcessPart::new(role, incarnation);
        part.status = "failed".into();
        part.error = Some(e.to_string());
        ProcessRun { part, result: Err(e) }
    }

    /// Runs a process's loop `body`, which fills the part as it goes, and
    /// completes the part whatever the outcome: status, error, CPU and memory
    /// use, stop time.
    pub fn complete(
        role: Role,
        incarnation: u32,
        body: impl FnOnce(&mut ProcessPart) -> Result<(), E>,
    ) -> Self {
        let mut part = ProcessPart::new(role, incarnation);
        let result = body(&mut part);
        if let Err(e) = &result {
            part.status = "failed".into();
            part.error = Some(e.to_string());
        }
        part.usage = crate::usage::current();
        part.stopped_ns = etcosim_ipc::clock::now_ns();
        ProcessRun { part, result }
    }

    /// The result with the error as text.
    pub fn into_text(self) -> Outcome {
        (self.part, self.result.map_err(|e| e.to_string()))
    }
}

/// A process's outcome with its error as text: what is written and printed.
pub type Outcome = (ProcessPart, Result<(), String>);

/// One role's loop, runnable over any transport (what each process crate provides).
pub trait Process {
    /// The role.
    const ROLE: Role;
    /// Why the loop stops early.
    type Error: std::fmt::Display;
    /// Runs the loop over `transport` (the benchmarks pass the in-process one).
    fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ProcessRun<Self::Error>;
}

/// Runs process `P` with the transport named in `config`, after the
/// real-time set-up the config asks for.
pub fn run<P: Process>(config: &ProcessConfig) -> Outcome {
    struct Job<'a, P>(&'a ProcessConfig, std::marker::PhantomData<P>);
    impl<P: Process> OverTransport for Job<'_, P> {
        type Output = Outcome;
        fn run<T: Transport>(self, t: &T) -> Outcome {
            P::run_with(self.0, t).into_text()
        }
    }
    run_over(config, P::ROLE, Job::<P>(config, std::marker::PhantomData))
}

/// Runs `job` as `role` with the transport named in `config`, after the
/// real-time set-up; set-up warnings go into the part's notes.
///
/// Over Zenoh the part is also handed over before the session closes
/// ([`crate::handoff`]): the plant collects the other roles' parts into its
/// run folder, the others send theirs to it.
pub fn run_over<J: OverTransport<Output = Outcome>>(config: &ProcessConfig, role: Role, job: J) -> Outcome {
    let warnings = crate::config::prepare(config, role);
    let complete = |outcome: &mut Outcome| {
        let part = &mut outcome.0;
        for (i, w) in warnings.iter().enumerate() {
            part.notes.push((i as u64, format!("warning: {w}")));
        }
        // Every part names its run, so a merge can refuse parts of another run.
        if part.run_id.is_empty() {
            part.run_id = config.run_id.as_str().to_string();
        }
    };
    let run = match config.transport {
        TransportKind::Zenoh => over_zenoh(config, role, job, &complete),
        _ => over_transport(config, role, job).map(|mut outcome| {
            complete(&mut outcome);
            outcome
        }),
    };
    run.unwrap_or_else(|e| {
        let mut outcome = ProcessRun::failed(role, config.incarnation, e).into_text();
        complete(&mut outcome);
        outcome
    })
}

/// [`run_over`] over Zenoh: the job, then the parts handed over on the same session.
fn over_zenoh<J: OverTransport<Output = Outcome>>(
    config: &ProcessConfig,
    role: Role,
    job: J,
    complete: &dyn Fn(&mut Outcome),
) -> Result<Outcome, TransportError> {
    let options = config.zenoh.options(role, config.connect_timeout);
    let transport = ZenohTransport::new(&config.run_id, &options)?;
    // Before any port: a peer that sees our ports can time our clock.
    let _clock = transport.serve_clock(role.name())?;
    let inbox = match role {
        Role::Plant => Some(crate::handoff::PartInbox::serve(&transport, config)?),
        _ => None,
    };
    let mut outcome = job.run(&transport);
    complete(&mut outcome);
    crate::handoff::hand_over(&transport, inbox, config, &outcome);
    Ok(outcome)
}

/// Something that runs over any transport (a process's loop).
pub trait OverTransport {
    /// What it produces.
    type Output;
    /// Runs over `transport`.
    fn run<T: Transport>(self, transport: &T) -> Self::Output;
}

/// Why no transport could be made.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// Creating it failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The in-process transport links threads of one process.
    #[error("the in-process transport only works between threads of one process (see the benchmarks)")]
    InProcess,
}

/// Makes the transport `config` names for `role` and runs `job` over it.
pub fn over_transport<J: OverTransport>(
    config: &ProcessConfig,
    role: Role,
    job: J,
) -> Result<J::Output, TransportError> {
    match config.transport {
        TransportKind::Iceoryx2 => Ok(job.run(&Iox2Transport::new(&config.run_id, role.name())?)),
        TransportKind::UnixSocket => Ok(job.run(&UdsTransport::new(&config.run_id))),
        TransportKind::InProcess => Err(TransportError::InProcess),
        TransportKind::Zenoh => {
            let options = config.zenoh.options(role, config.connect_timeout);
            Ok(job.run(&ZenohTransport::new(&config.run_id, &options)?))
        }
    }
}

/// Writes `part` into the run folder and turns `result` into an exit code.
pub fn finish(config: &ProcessConfig, mut part: ProcessPart, result: Result<(), String>) -> ExitCode {
    // Every part names its run, so a merge can refuse parts of another run.
    if part.run_id.is_empty() {
        part.run_id = config.run_id.as_str().to_string();
    }
    let role = part.role().name();
    let write = std::fs::create_dir_all(&config.out_dir).and_then(|_| part.write(&config.out_dir));
    tracing::info!(role = %role, incarnation = part.incarnation, status = %part.status, "wrote its part of the report");
    if let Err(e) = &write {
        eprintln!(
            "error: {role}: cannot write its part of the report into {}: {e}",
            config.out_dir.display()
        );
    }
    match result {
        Ok(()) if write.is_ok() => ExitCode::SUCCESS,
        Ok(()) => ExitCode::from(1),
        Err(e) => {
            eprintln!("error: {role}: {e}");
            ExitCode::from(1)
        }
    }
}

/// The whole `main` of a process binary: validate the arguments (exit 2 on a
/// mistake), run, write the part, exit 0 or 1.
pub fn process_main(args: ProcessArgs, run: impl FnOnce(&ProcessConfig) -> Outcome) -> ExitCode {
    let config = match args.into_config() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let (part, result) = run(&config);
    finish(&config, part, result)
}
