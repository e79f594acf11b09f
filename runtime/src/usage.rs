//! CPU time and resident memory of the current process (getrusage, /proc).

use serde::{Deserialize, Serialize};

/// Resource usage of one process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Usage {
    /// User CPU time in s.
    pub user_s: f64,
    /// System CPU time in s.
    pub system_s: f64,
    /// Peak resident set size in KiB.
    pub max_rss_kib: u64,
    /// Current resident set size in KiB.
    pub rss_kib: u64,
}

impl Usage {
    /// CPU time (user + system) in s.
    pub fn cpu_s(&self) -> f64 {
        self.user_s + self.system_s
    }
}

/// Reads the current process's usage.
pub fn current() -> Usage {
    let ru = rusage_self();
    let (user_us, system_us) = ru.as_ref().map_or((0, 0), cpu_times_us);
    Usage {
        user_s: user_us as f64 * 1e-6,
        system_s: system_us as f64 * 1e-6,
        // Not ru_maxrss: across fork + exec it keeps the parent's peak.
        max_rss_kib: peak_rss_kib().unwrap_or(ru.map_or(0, |r| r.ru_maxrss.max(0) as u64)),
        rss_kib: rss_kib().unwrap_or(0),
    }
}

/// getrusage(RUSAGE_SELF), or `None` if it failed.
fn rusage_self() -> Option<libc::rusage> {
    // SAFETY: getrusage writes into the zeroed struct we pass; RUSAGE_SELF is valid.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    (unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) } == 0).then_some(ru)
}

/// User and system CPU time of `ru` in µs.
fn cpu_times_us(ru: &libc::rusage) -> (u64, u64) {
    let us = |t: libc::timeval| (t.tv_sec.max(0) as u64) * 1_000_000 + t.tv_usec.max(0) as u64;
    (us(ru.ru_utime), us(ru.ru_stime))
}

/// User and system CPU time of this process in µs (one getrusage call).
pub fn cpu_us() -> (u64, u64) {
    rusage_self().as_ref().map_or((0, 0), cpu_times_us)
}

/// Current resident set size in KiB, from `/proc/self/statm`.
pub fn rss_kib() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/statm").ok()?;
    parse_statm_rss_pages(&text).map(|pages| pages * page_size_kib())
}

/// Peak resident set size in KiB of this process alone (`VmHWM` in `/proc/self/status`).
pub fn peak_rss_kib() -> Option<u64> {
    parse_status_kib(&std::fs::read_to_string("/proc/self/status").ok()?, "VmHWM:")
}

/// A `kB` field of `/proc/<pid>/status`.
pub fn parse_status_kib(text: &str, field: &str) -> Option<u64> {
    text.lines().find_map(|l| l.strip_prefix(field)).and_then(|v| v.split_whitespace().next()?.parse().ok())
}

/// Resident pages (second field) of a `statm` line.
pub fn parse_statm_rss_pages(text: &str) -> Option<u64> {
    text.split_whitespace().nth(1)?.parse().ok()
}

fn page_size_kib() -> u64 {
    // SAFETY: sysconf has no preconditions.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if p > 0 { p as u64 / 1024 } else { 4 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statm_parsing() {
        assert_eq!(parse_statm_rss_pages("1000 250 30 1 0 100 0\n"), Some(250));
        assert_eq!(parse_statm_rss_pages(""), None);
        assert_eq!(parse_status_kib("Name:\tx\nVmHWM:\t  10240 kB\nVmRSS: 9000 kB\n", "VmHWM:"), Some(10240));
        assert_eq!(parse_status_kib("Name: x\n", "VmHWM:"), None);
    }

    #[test]
    fn this_process_uses_some_memory_and_time() {
        let mut x = 0u64;
        for i in 0..2_000_000u64 {
            x = x.wrapping_add(i * i);
        }
        std::hint::black_box(x);
        let u = current();
        assert!(u.rss_kib > 100, "{u:?}");
        assert!(u.max_rss_kib >= u.rss_kib / 2);
        assert!(u.cpu_s() >= 0.0);
    }
}
