//! Small wrappers over system calls shared by the transports.

use std::os::fd::RawFd;

use crate::clock::timespec_from_ns;

/// Most descriptors one [`poll_fds`] call watches (plus the shutdown eventfd).
pub(crate) const MAX_POLL_FDS: usize = 8;

/// What a [`poll_fds`] call saw.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Readiness {
    /// Bit `i`: descriptor `i` is readable.
    pub readable: u32,
    /// Bit `i`: descriptor `i` reported hang-up or error.
    pub hangup: u32,
    /// The shutdown eventfd is readable.
    pub shutdown: bool,
}

impl Readiness {
    /// Descriptor `i` is readable.
    pub fn data(&self, i: usize) -> bool {
        self.readable & (1 << i) != 0
    }

    /// Descriptor `i` hung up (or failed).
    pub fn hup(&self, i: usize) -> bool {
        self.hangup & (1 << i) != 0
    }
}

/// Blocks in `ppoll` until one of `fds` (at most [`MAX_POLL_FDS`]) is
/// readable, the shutdown eventfd is readable (when `watch_shutdown`), or
/// `timeout_ns` passed. The timeout has nanosecond resolution (an hrtimer;
/// late by the timer slack). `EINTR` is reported as nothing ready; the
/// caller's loop re-checks.
pub(crate) fn poll_fds(fds: &[RawFd], watch_shutdown: bool, timeout_ns: u64) -> std::io::Result<Readiness> {
    let mut set = [libc::pollfd { fd: -1, events: libc::POLLIN, revents: 0 }; MAX_POLL_FDS + 1];
    let n = fds.len().min(MAX_POLL_FDS);
    for (slot, &fd) in set.iter_mut().zip(&fds[..n]) {
        slot.fd = fd;
    }
    let mut total = n;
    let mut wake_idx = None;
    if watch_shutdown && let Some(fd) = crate::shutdown::wake_fd() {
        set[total].fd = fd;
        wake_idx = Some(total);
        total += 1;
    }
    let ts = timespec_from_ns(timeout_ns);
    // SAFETY: `set[..total]` are valid pollfds, `ts` a valid timespec, no signal mask change.
    let rc = unsafe { libc::ppoll(set.as_mut_ptr(), total as libc::nfds_t, &ts, std::ptr::null()) };
    if rc < 0 {
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::EINTR) {
            return Ok(Readiness::default());
        }
        return Err(e);
    }
    let mut r = Readiness::default();
    for (i, p) in set[..n].iter().enumerate() {
        if p.revents & libc::POLLIN != 0 {
            r.readable |= 1 << i;
        }
        if p.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
            r.hangup |= 1 << i;
        }
    }
    if let Some(i) = wake_idx {
        r.shutdown = set[i].revents & libc::POLLIN != 0;
    }
    Ok(r)
}

/// A non-blocking eventfd: any thread makes it readable ([`EventFd::notify`]),
/// the owner clears it ([`EventFd::drain`]) and blocks on it with [`poll_fds`].
#[derive(Debug)]
pub(crate) struct EventFd(std::os::fd::OwnedFd);

impl EventFd {
    /// A new eventfd (`EFD_NONBLOCK | EFD_CLOEXEC`).
    pub fn new() -> std::io::Result<Self> {
        // SAFETY: eventfd takes flags only.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a fresh descriptor that nothing else owns.
        Ok(EventFd(unsafe { std::os::fd::FromRawFd::from_raw_fd(fd) }))
    }

    /// Makes it readable. A full counter (EAGAIN) still leaves it readable.
    pub fn notify(&self) {
        let one: u64 = 1;
        // SAFETY: writing 8 bytes from a valid u64 to an eventfd.
        let _ = unsafe { libc::write(self.raw(), (&one as *const u64).cast(), 8) };
    }

    /// Clears it (reads the counter; nothing to read is fine).
    pub fn drain(&self) {
        let mut v: u64 = 0;
        // SAFETY: reading 8 bytes into a valid u64 from a non-blocking eventfd.
        let _ = unsafe { libc::read(self.raw(), (&mut v as *mut u64).cast(), 8) };
    }

    /// The descriptor, for [`poll_fds`].
    pub fn raw(&self) -> RawFd {
        std::os::fd::AsRawFd::as_raw_fd(&self.0)
    }
}
