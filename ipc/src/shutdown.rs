//! Shutdown requests: SIGINT/SIGTERM, a flag, and a wake-up file descriptor.
//!
//! [`install_shutdown_handlers`] makes SIGINT and SIGTERM set a process-wide
//! flag ([`shutdown_requested`]) and write to an eventfd ([`wake_fd`]).
//! Every blocking wait of the transports polls that eventfd next to its data
//! descriptor, so a blocked process wakes up at once on a signal instead of
//! at the end of its timeout; waits that cannot watch a descriptor (the
//! in-process channels) block in slices of at most
//! [`crate::wait::MAX_BLOCK_SLICE_NS`] and check the flag between slices.
//! Waits return `WaitResult::Shutdown` only when no data is ready, so a
//! process can still drain what is in flight.
//!
//! The handler only does async-signal-safe things (an atomic store and a
//! `write(2)`). It is installed with `SA_RESTART`, so unrelated blocking
//! calls (file I/O) are restarted instead of failing with `EINTR`;
//! `ppoll` and `clock_nanosleep` return `EINTR` regardless, and the crate
//! handles it.
//!
//! iceoryx2 would install its own SIGINT/SIGTERM handlers for every node
//! (`SignalHandlingMode::HandleTerminationRequests`, its default); the
//! iceoryx2 transport creates its nodes with `SignalHandlingMode::Disabled`
//! so that this module owns the signals.
//!
//! [`die_with_parent`] asks the kernel to send SIGTERM to the process when
//! its parent (the launcher) dies, so no child outlives a killed launcher.

use std::os::fd::RawFd;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// Copy of the eventfd for the signal handler (which must not touch the OnceLock).
static WAKE_RAW: AtomicI32 = AtomicI32::new(-1);
static WAKE: OnceLock<Option<RawFd>> = OnceLock::new();

/// Shutdown handling could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ShutdownError {
    /// A system call failed.
    #[error("{what} failed: {error}")]
    Os {
        /// What was attempted, e.g. `"sigaction(SIGTERM)"`.
        what: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The parent died before `PR_SET_PDEATHSIG` took effect: the process was
    /// already orphaned and should exit.
    #[error("the parent process {expected} is gone (parent is now {actual}); exiting like the launcher did")]
    ParentGone {
        /// The parent the process was started by.
        expected: u32,
        /// The parent it has now (a reaper).
        actual: u32,
    },
}

extern "C" fn on_signal(sig: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst);
    SIGNAL.store(sig, Ordering::SeqCst);
    poke_wake_fd();
}

/// Makes the eventfd readable (async-signal-safe).
fn poke_wake_fd() {
    let fd = WAKE_RAW.load(Ordering::SeqCst);
    if fd >= 0 {
        let one: u64 = 1;
        // SAFETY: writing 8 bytes from a valid u64 to an eventfd; write(2) is async-signal-safe.
        // A full counter (EAGAIN) still leaves the fd readable, so the result is irrelevant.
        let _ = unsafe { libc::write(fd, (&one as *const u64).cast(), 8) };
    }
}

/// The eventfd that becomes readable (and stays readable) once a shutdown
/// was requested; `None` if it could not be created (waits then rely on
/// bounded slices). Created on first use and kept open for the life of the
/// process.
pub fn wake_fd() -> Option<RawFd> {
    *WAKE.get_or_init(|| {
        // SAFETY: eventfd takes flags only.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return None;
        }
        WAKE_RAW.store(fd, Ordering::SeqCst);
        if REQUESTED.load(Ordering::SeqCst) {
            poke_wake_fd();
        }
        Some(fd)
    })
}

/// Installs SIGINT and SIGTERM handlers that request a shutdown (see the
/// module docs). Idempotent.
pub fn install_shutdown_handlers() -> Result<(), ShutdownError> {
    if wake_fd().is_none() {
        return Err(ShutdownError::Os {
            what: "eventfd(EFD_NONBLOCK | EFD_CLOEXEC)".into(),
            error: std::io::Error::last_os_error(),
        });
    }
    for (sig, name) in [(libc::SIGINT, "SIGINT"), (libc::SIGTERM, "SIGTERM")] {
        // SAFETY: a zeroed sigaction is valid; we fill handler, mask and flags.
        let mut action: libc::sigaction = unsafe { std::mem::zeroed() };
        action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
        action.sa_flags = libc::SA_RESTART;
        // SAFETY: `action.sa_mask` is a valid sigset_t.
        unsafe { libc::sigemptyset(&mut action.sa_mask) };
        // SAFETY: valid signal number and sigaction; the old action is not needed.
        let rc = unsafe { libc::sigaction(sig, &action, std::ptr::null_mut()) };
        if rc != 0 {
            return Err(ShutdownError::Os {
                what: format!("sigaction({name})"),
                error: std::io::Error::last_os_error(),
            });
        }
    }
    Ok(())
}

/// True once SIGINT or SIGTERM arrived (after [`install_shutdown_handlers`])
/// or [`request_shutdown`] was called. Never goes back to false.
pub fn shutdown_requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// The signal that requested the shutdown (`libc::SIGINT`, `libc::SIGTERM`),
/// if one did.
pub fn shutdown_signal() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// Requests a shutdown from code (e.g. a supervising thread): sets the flag
/// and wakes every blocked wait, exactly like a signal. Process-wide and
/// irreversible.
pub fn request_shutdown() {
    REQUESTED.store(true, Ordering::SeqCst);
    wake_fd();
    poke_wake_fd();
}

/// Makes the kernel send SIGTERM to this process when its parent dies
/// (`prctl(PR_SET_PDEATHSIG, SIGTERM)`); install the handlers first so the
/// SIGTERM becomes a clean shutdown.
///
/// `expected_parent` is the launcher's pid if known (e.g. passed in an
/// environment variable): if the current parent differs, the launcher died
/// before the call and [`ShutdownError::ParentGone`] is returned. Without
/// it, only a death between the two system calls here is caught.
///
/// The death signal fires when the *thread* that forked the child exits:
/// the launcher must spawn children from a thread that lives as long as
/// the run (normally its main thread).
pub fn die_with_parent(expected_parent: Option<u32>) -> Result<(), ShutdownError> {
    // SAFETY: getppid cannot fail.
    let before = unsafe { libc::getppid() } as u32;
    // SAFETY: PR_SET_PDEATHSIG takes a signal number and no pointers.
    let rc = unsafe { libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(ShutdownError::Os {
            what: "prctl(PR_SET_PDEATHSIG, SIGTERM)".into(),
            error: std::io::Error::last_os_error(),
        });
    }
    // SAFETY: getppid cannot fail.
    let now = unsafe { libc::getppid() } as u32;
    let expected = expected_parent.unwrap_or(before);
    if now != expected {
        return Err(ShutdownError::ParentGone { expected, actual: now });
    }
    Ok(())
}
