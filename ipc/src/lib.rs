//! # etcosim-ipc
//!
//! The IPC layer of etcosim: everything that touches shared memory, sockets,
//! clocks, schedulers and signals, so that `etcosim-core` stays pure and the
//! process binaries stay thin.
//!
//! - [`names`]: run ids, channels and the names derived from them
//!   (`etcosim/<run-id>/<channel>` services, `etcosim-<run-id>-<role>` nodes);
//! - [`settings`]: every service setting, in one function
//!   ([`channel_settings`]), because iceoryx2 requires all processes to ask
//!   for compatible settings;
//! - [`transport`]: the [`Sender`]/[`Receiver`]/[`Transport`] interface and
//!   its four implementations: iceoryx2 (production, zero-copy), Unix
//!   domain sockets and in-process crossbeam channels (baselines that run
//!   the very same loop), and Zenoh (across hosts);
//! - [`wait`]: how a receiver waits ([`WaitStrategy`]: block, bounded spin
//!   then block, busy-poll);
//! - [`clock`]: CLOCK_MONOTONIC and absolute-deadline sleeps;
//! - [`rt`]: timer slack, pinning, SCHED_FIFO, `mlockall`, the `--pin` parser;
//! - [`shutdown`]: SIGINT/SIGTERM handling and dying with the launcher;
//! - [`cleanup`]: removing dead nodes' resources and checking that a run
//!   left nothing behind.
//!
//! A process starts with [`init_logging`] (which silences iceoryx2's
//! start-up chatter), [`shutdown::install_shutdown_handlers`], and
//! [`cleanup::cleanup_dead_nodes`]; then it makes its transport, e.g.
//! [`Iox2Transport::new`]`(&run_id, "plant")`.
//!
//! The facts behind the choices here (wake-up costs, timer resolution,
//! crash behaviour of iceoryx2 0.10 on the project's 2-vCPU VM) are in
//! `iceoryx2-notes.md`.

pub mod cleanup;
pub mod clock;
mod error;
pub mod names;
pub mod rt;
pub mod settings;
pub mod shutdown;
mod sys;
pub mod transport;
pub mod wait;

pub use error::IpcError;
pub use names::{Channel, NameError, RunId, node_name, service_name};
pub use settings::{ChannelSettings, channel_settings};
pub use transport::{
    AnyBitPattern, Iox2Transport, LocalTransport, Payload, Receiver, Sender, Transport, TransportKind,
    UdsTransport, ZenohTransport,
};
pub use wait::{PollWindow, WaitResult, WaitStrategy, WindowOutcome};

/// The `ZeroCopySend` trait and its derive macro, for payload types of
/// one's own (`#[derive(etcosim_ipc::ZeroCopySend)]` with
/// `use etcosim_ipc::ZeroCopySend;` in scope, and `#[repr(C)]`).
pub use iceoryx2::prelude::ZeroCopySend;

/// iceoryx2's log levels, for [`init_logging_with`].
pub use iceoryx2::prelude::LogLevel;

/// Sets up iceoryx2's logging: the level from `IOX2_LOG_LEVEL` if set,
/// otherwise [`LogLevel::Warn`]. Idempotent; creating a transport or
/// calling a cleanup function calls it too.
///
/// iceoryx2 warns "No config file was loaded" whenever no config file
/// exists (the normal case here), at level Warn, so a plain Warn level does
/// not silence it: this loads the default config once with logging at
/// Error, then sets the real level. With `IOX2_LOG_LEVEL` set, nothing is
/// suppressed.
pub fn init_logging() {
    init_logging_with(LogLevel::Warn);
}

/// Like [`init_logging`] with another default level. Only the first call
/// of either function has an effect.
pub fn init_logging_with(default: LogLevel) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("IOX2_LOG_LEVEL").is_none() {
            iceoryx2::prelude::set_log_level(LogLevel::Error);
            let _ = iceoryx2::prelude::Config::global_config();
        }
        iceoryx2::prelude::set_log_level_from_env_or(default);
    });
}
