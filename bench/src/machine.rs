//! What the numbers were measured on: CPU model, cores, kernel, clock
//! source, load, and whether real-time scheduling is available.
//!
//! Latency figures mean little without the machine: on the project's
//! 2-vCPU Firecracker VM a wake-up across vCPUs costs ~23 µs and the host
//! stalls the guest for milliseconds now and then (see
//! `iceoryx2-notes.md`). Every table is printed under [`Machine::describe`],
//! and the load average is sampled again before each row, because other
//! processes on two cores change the tail.

use serde::Serialize;

/// The machine the benchmark ran on.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// `model name` from `/proc/cpuinfo`, e.g. `"Intel(R) Xeon(R) Processor"`.
    pub cpu_model: String,
    /// Online logical CPUs (`available_parallelism`).
    pub cpus: usize,
    /// CPUs this process may run on (`sched_getaffinity`), ascending.
    pub allowed_cpus: Vec<usize>,
    /// `uname -sr`, e.g. `"Linux 6.18.44-fc-v1607"`.
    pub kernel: String,
    /// `uname -n`.
    pub hostname: String,
    /// The kernel's clock source, e.g. `"tsc"`.
    pub clocksource: String,
    /// True when running as root (SCHED_FIFO and `mlockall` are permitted).
    pub root: bool,
    /// `/proc/loadavg`'s 1-minute load when the benchmark started.
    pub loadavg_1m: f64,
}

impl Machine {
    /// Reads everything from `/proc`, `/sys` and `uname`; unknown fields become `"unknown"`.
    pub fn detect() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu_model = cpuinfo
            .lines()
            .find_map(|l| {
                let (k, v) = l.split_once(':')?;
                (k.trim() == "model name").then(|| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let (sysname, release, hostname) = uname();
        Machine {
            cpu_model,
            cpus: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            allowed_cpus: etcosim_ipc::rt::current_affinity().unwrap_or_default(),
            kernel: format!("{sysname} {release}"),
            hostname,
            clocksource: std::fs::read_to_string(
                "/sys/devices/system/clocksource/clocksource0/current_clocksource",
            )
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|_| "unknown".into()),
            // SAFETY: geteuid has no preconditions.
            root: unsafe { libc::geteuid() } == 0,
            loadavg_1m: loadavg_1m(),
        }
    }

    /// One line for the top of every table.
    pub fn describe(&self) -> String {
        format!(
            "machine: {} · {} CPUs (allowed {:?}) · {} · clocksource {} · {} · load {:.2} at start",
            self.cpu_model,
            self.cpus,
            self.allowed_cpus,
            self.kernel,
            self.clocksource,
            if self.root { "root (SCHED_FIFO available)" } else { "not root (no SCHED_FIFO)" },
            self.loadavg_1m
        )
    }

    /// A short form for the line above each table: `Intel(R) Xeon(R) Processor, 2 CPUs, Linux 6.18.44`.
    pub fn short(&self) -> String {
        format!("{}, {} CPUs, {}", self.cpu_model, self.cpus, self.kernel)
    }

    /// The two CPUs of the placements: `same-core` uses the first,
    /// `split-cores` the first and the second (`None` on a one-CPU machine).
    pub fn cpu_pair(&self) -> (usize, Option<usize>) {
        let first = self.allowed_cpus.first().copied().unwrap_or(0);
        (first, self.allowed_cpus.get(1).copied())
    }
}

/// The 1-minute load average now (0 when `/proc/loadavg` cannot be read).
pub fn loadavg_1m() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0.0)
}

/// `(sysname, release, nodename)` from `uname(2)`.
fn uname() -> (String, String, String) {
    // SAFETY: utsname is plain data; zeroed is valid, and uname fills it.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    // SAFETY: `u` is a valid out-pointer.
    if unsafe { libc::uname(&mut u) } != 0 {
        return ("unknown".into(), "unknown".into(), "unknown".into());
    }
    let field = |f: &[libc::c_char]| {
        let bytes: Vec<u8> = f.iter().take_while(|&&c| c != 0).map(|&c| c as u8).collect();
        String::from_utf8_lossy(&bytes).into_owned()
    };
    (field(&u.sysname), field(&u.release), field(&u.nodename))
}

/// The machine-wide CPU time counters of `/proc/stat` (all CPUs, in clock ticks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CpuTimes {
    /// user + nice + system + irq + softirq.
    pub busy: u64,
    /// Everything, idle, iowait and steal included.
    pub total: u64,
    /// Time the host ran something else while a vCPU wanted to run.
    pub steal: u64,
}

/// How busy the machine was between two [`CpuTimes`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Busy {
    /// All processes' CPU use, % of one core (up to 100 × CPUs).
    pub busy_percent: f64,
    /// Steal time, % of one core.
    pub steal_percent: f64,
}

impl CpuTimes {
    /// Reads the `cpu` line of `/proc/stat` (zeros if it cannot be read).
    pub fn now() -> Self {
        let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
        parse_proc_stat(&text).unwrap_or_default()
    }

    /// The machine's busy and steal time from `earlier` to `self`, with `cpus` CPUs.
    pub fn since(&self, earlier: &CpuTimes, cpus: usize) -> Busy {
        let total = self.total.saturating_sub(earlier.total);
        if total == 0 {
            return Busy::default();
        }
        let scale = 100.0 * cpus as f64 / total as f64;
        Busy {
            busy_percent: self.busy.saturating_sub(earlier.busy) as f64 * scale,
            steal_percent: self.steal.saturating_sub(earlier.steal) as f64 * scale,
        }
    }
}

/// The aggregate `cpu` line of a `/proc/stat` text.
pub fn parse_proc_stat(text: &str) -> Option<CpuTimes> {
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line.split_whitespace().skip(1).take(8).filter_map(|x| x.parse().ok()).collect();
    if v.len() < 8 {
        return None;
    }
    Some(CpuTimes { busy: v[0] + v[1] + v[2] + v[5] + v[6], total: v.iter().sum(), steal: v[7] })
}

/// One process as `/proc/<pid>/stat` describes it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProcStat {
    /// Process id.
    pub pid: u32,
    /// Parent's pid (2 for kernel threads).
    pub ppid: u32,
    /// Command name.
    pub comm: String,
    /// User + system CPU time in clock ticks.
    pub cpu_ticks: u64,
    /// Scheduling policy (0 SCHED_OTHER, 1 SCHED_FIFO, 2 SCHED_RR, …).
    pub policy: u32,
}

/// Parses one `/proc/<pid>/stat` line.
pub fn parse_pid_stat(text: &str) -> Option<ProcStat> {
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let pid = text[..open].trim().parse().ok()?;
    let comm = text[open + 1..close].to_string();
    // Fields from the 3rd (state) on.
    let rest: Vec<&str> = text[close + 1..].split_whitespace().collect();
    let num = |i: usize| rest.get(i).and_then(|v| v.parse::<u64>().ok());
    Some(ProcStat {
        pid,
        ppid: num(1)? as u32,
        comm,
        cpu_ticks: num(11)? + num(12)?,
        policy: num(38).unwrap_or(0) as u32,
    })
}

/// Every process of the machine now (those that vanish while being read are skipped).
pub fn processes() -> Vec<ProcStat> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let name = e.file_name();
        let Some(name) = name.to_str() else { continue };
        if !name.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        if let Some(p) =
            std::fs::read_to_string(e.path().join("stat")).ok().as_deref().and_then(parse_pid_stat)
        {
            out.push(p);
        }
    }
    out
}

/// What else ran on the machine while a row was measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Competition {
    /// Foreign processes alive throughout, by CPU use (% of one core), largest first, above 2 %.
    pub top: Vec<(String, f64)>,
    /// Foreign user-space processes with a real-time policy at the end.
    pub realtime: Vec<String>,
}

/// Compares two [`processes`] snapshots `elapsed_s` apart; this process is not foreign.
pub fn competition(before: &[ProcStat], after: &[ProcStat], elapsed_s: f64) -> Competition {
    let me = std::process::id();
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let mut top: Vec<(String, f64)> = after
        .iter()
        .filter(|p| p.pid != me)
        .filter_map(|p| {
            let b = before.iter().find(|b| b.pid == p.pid && b.comm == p.comm)?;
            let pct = p.cpu_ticks.saturating_sub(b.cpu_ticks) as f64 / hz / elapsed_s.max(1e-3) * 100.0;
            (pct > 2.0).then(|| (format!("{} ({})", p.comm, p.pid), (pct * 10.0).round() / 10.0))
        })
        .collect();
    top.sort_by(|a, b| b.1.total_cmp(&a.1));
    top.truncate(5);
    let realtime = after
        .iter()
        .filter(|p| {
            p.pid != me && p.ppid != me && p.ppid != 2 && p.pid != 2 && (p.policy == 1 || p.policy == 2)
        })
        .map(|p| format!("{} ({})", p.comm, p.pid))
        .collect();
    Competition { top, realtime }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_stat_lines_are_parsed() {
        let line = "1234 (my (odd) name) S 1 1234 1234 0 -1 4194560 100 0 0 0 250 50 0 0 20 0 1 0 100 1000 10 \
                    18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 0 17 1 50 1 0 0 0";
        let p = parse_pid_stat(line).unwrap();
        assert_eq!(
            (p.pid, p.ppid, p.comm.as_str(), p.cpu_ticks, p.policy),
            (1234, 1, "my (odd) name", 300, 1)
        );
        assert!(processes().iter().any(|p| p.pid == std::process::id()));
        let later = ProcStat { cpu_ticks: 400, ..p.clone() };
        let c = competition(std::slice::from_ref(&p), std::slice::from_ref(&later), 1.0);
        assert_eq!(c.realtime.len(), 1);
        assert_eq!(c.top.len(), 1, "{c:?}");
    }

    #[test]
    fn proc_stat_is_parsed() {
        let a = parse_proc_stat("cpu  100 0 50 800 10 0 5 20 0 0\ncpu0 1 2 3\n").unwrap();
        assert_eq!(a, CpuTimes { busy: 155, total: 985, steal: 20 });
        let b = CpuTimes { busy: 255, total: 1185, steal: 20 };
        let busy = b.since(&a, 2);
        assert!((busy.busy_percent - 100.0).abs() < 1e-9, "{busy:?}");
        assert!(parse_proc_stat("nonsense").is_none());
    }

    #[test]
    fn the_machine_is_described() {
        let m = Machine::detect();
        assert!(m.cpus >= 1);
        assert!(m.kernel.starts_with("Linux"), "{}", m.kernel);
        let line = m.describe();
        assert!(line.contains(&m.cpu_model) && line.contains("CPUs"), "{line}");
    }
}
