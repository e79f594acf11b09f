//! `etcosim soak`: hours at a fixed rate, processes killed and restarted,
//! and a verdict on whether anything was lost or leaked.
//!
//! The loop runs in real time with `--restart on-failure`. With `--kill-every
//! T`, a seeded chaos schedule sends SIGKILL to a random live process (plant,
//! detector or controller) at random instants, on average every `T`. The run
//! passes when
//! - nothing was lost outside the recorded gaps (no sequence gaps inside any
//!   live stream, and no losses at all if nothing was killed),
//! - every kill was recovered (the replacement started its loop),
//! - the resident memory of each role (every incarnation of it) and of the
//!   launcher grew by less than the limit (1 MB) after the warm-up (the
//!   first minute): the launcher samples `/proc/<pid>/status` of every live
//!   process every 2 s, so killed incarnations are measured too. What is
//!   judged is the anonymous and shared memory (`RssAnon` + `RssShmem`):
//!   the file-backed rest of `VmRSS` is code and mapped files paged in as
//!   they are first used (the launcher's first restart pages in 1.2 MB of
//!   its binary), which is no leak. `VmRSS` is reported beside it,
//! - the run's iceoryx2 files did not pile up over the restarts,
//! - the loop kept carrying updates after the warm-up (a soak of a loop that
//!   went quiet tests nothing; the default scenario keeps events coming).
//!
//! It writes the run folder of `etcosim run` plus `loop.hlog` (loop latency,
//! one interval per 10 s, across every plant incarnation), `rss.csv` (the
//! memory samples) and `soak.json` (the verdict and its evidence).

use crate::output::{self, progress};
use crate::summary::print_run;
use crate::{CmdResult, Failure, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::report::Report;
use etcosim_core::rng::Xoshiro256;
use etcosim_ipc::names::RunId;
use etcosim_launch::run::{RunArgs, launch};
use etcosim_launch::supervisor::RestartPolicy;
use etcosim_launch::supervisor::Supervisor;
use etcosim_runtime::config::Mode;
use etcosim_runtime::duration::{Seconds, parse_duration};
use etcosim_runtime::flags::{LoopFlags, ScenarioOverrides};
use etcosim_runtime::interval_log::{self, Interval};
use etcosim_runtime::latency::LatencyHistogram;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `etcosim soak`.
#[derive(Args, Debug, Clone)]
pub struct SoakArgs {
    /// Built-in scenario name or TOML file (default: example2-persistent, whose
    /// events never stop; the paper's disturbances let the state decay until
    /// the rules stop firing).
    pub scenario: Option<String>,
    /// How long to run, e.g. 1h, 60s.
    #[arg(long, value_parser = parse_duration, default_value = "1h")]
    pub duration: Seconds,
    /// Kill a random process about this often (uniform in [T/2, 3T/2]); no kills if absent.
    #[arg(long, value_parser = parse_duration)]
    pub kill_every: Option<Seconds>,
    /// Seed of the chaos schedule.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Tick rate in Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Memory growth allowed after the warm-up, in KiB (1 MB).
    #[arg(long, default_value_t = 1024)]
    pub rss_limit_kib: u64,
    /// Warm-up excluded from the memory check (default: the first minute, or a
    /// third of the run if it is shorter than three minutes).
    #[arg(long, value_parser = parse_duration)]
    pub warmup: Option<Seconds>,
    /// How the processes run the loop, as for `etcosim run` (the soak is
    /// always realtime, and writes its own loop.hlog every 10 s).
    #[command(flatten)]
    pub flags: LoopFlags,
    /// Run folder (default runs/<scenario>-soak-<timestamp>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id (default: a fresh unique one).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Do not write plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Print soak.json to stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// One kill of the chaos schedule.
#[derive(Clone, Debug)]
struct Kill {
    at_s: f64,
    role: &'static str,
    pid: u32,
    incarnation: u32,
}

/// One resident-memory sample, taken by the launcher.
#[derive(Clone, Debug)]
struct RssSample {
    /// Seconds since the soak started.
    t_s: f64,
    /// `launcher`, `plant`, `detector` or `controller`.
    process: &'static str,
    incarnation: u32,
    pid: u32,
    /// Seconds since this incarnation was first seen alive.
    age_s: f64,
    /// `VmRSS`.
    kib: u64,
    /// `RssAnon` + `RssShmem`: what the memory verdict judges.
    judged_kib: u64,
}

/// How often the launcher samples memory and the run's iceoryx2 files.
const SAMPLE_EVERY_S: f64 = 2.0;
/// Samples younger than this (a process mapping its ports) are not judged.
const SETTLE_S: f64 = 3.0;

/// The processes whose memory is judged, in report order.
const PROCESSES: [&str; 4] = ["launcher", "plant", "detector", "controller"];

/// What the memory verdict needs from one process's samples, kept as they
/// arrive (the samples themselves go to `rss.csv`), so the launcher's own
/// memory does not grow with the length of the soak.
#[derive(Clone, Debug, Default)]
struct MemoryTrack {
    samples: usize,
    incarnations: usize,
    last_incarnation: Option<u32>,
    /// `VmRSS`, reported.
    rss: Levels,
    /// `RssAnon` + `RssShmem`, judged.
    judged: Levels,
}

/// One measure of a process's memory over the soak.
#[derive(Clone, Copy, Debug, Default)]
struct Levels {
    /// Highest settled value in the warm-up.
    warmup_max: Option<u64>,
    /// First and highest settled value after the warm-up, and how many.
    after_first: Option<u64>,
    after_max: Option<u64>,
    after_count: usize,
    end: Option<u64>,
}

impl Levels {
    fn add(&mut self, kib: u64, settled: bool, in_warmup: bool) {
        self.end = Some(kib);
        if !settled {
            return;
        }
        if in_warmup {
            self.warmup_max = self.warmup_max.max(Some(kib));
        } else {
            self.after_first.get_or_insert(kib);
            self.after_max = self.after_max.max(Some(kib));
            self.after_count += 1;
        }
    }

    /// The baseline (the warm-up's most, else the first value after it).
    fn baseline(&self) -> Option<u64> {
        self.warmup_max.or(self.after_first)
    }

    /// The peak after the warm-up less the baseline, given two values after it.
    fn growth(&self) -> Option<i64> {
        match (self.baseline(), self.after_max) {
            (Some(b), Some(p)) if self.after_count >= 2 => Some(p as i64 - b as i64),
            _ => None,
        }
    }
}

impl MemoryTrack {
    fn add(&mut self, s: &RssSample, warmup_s: f64) {
        self.samples += 1;
        if self.last_incarnation != Some(s.incarnation) {
            self.incarnations += 1;
            self.last_incarnation = Some(s.incarnation);
        }
        let (settled, in_warmup) = (s.age_s >= SETTLE_S, s.t_s <= warmup_s);
        self.rss.add(s.kib, settled, in_warmup);
        self.judged.add(s.judged_kib, settled, in_warmup);
    }
}

/// `VmRSS` and `RssAnon` + `RssShmem` of `pid` (`None`: `self`) in KiB.
fn memory_of(pid: Option<u32>) -> Option<(u64, u64)> {
    let path = pid.map_or_else(|| "/proc/self/status".to_string(), |p| format!("/proc/{p}/status"));
    let text = std::fs::read_to_string(path).ok()?;
    let field = |f| etcosim_runtime::usage::parse_status_kib(&text, f);
    Some((field("VmRSS:")?, field("RssAnon:")? + field("RssShmem:")?))
}

/// Runs `etcosim soak`.
pub fn run(args: SoakArgs) -> CmdResult {
    if args.flags.mode != Mode::Realtime {
        return Err(bad_input(anyhow!("--mode = {}: a soak runs in realtime only", args.flags.mode.name())));
    }
    if args.flags.hlog_interval.is_some() {
        return Err(bad_input(anyhow!(
            "--hlog-interval: a soak writes its own loop.hlog, one interval per 10s"
        )));
    }
    if let Some(k) = args.kill_every
        && k.0 < 1.0
    {
        return Err(bad_input(anyhow!(
            "--kill-every = {}: expected at least 1s (a restart takes ~10 ms to 1 s)",
            k
        )));
    }
    let scenario = args.scenario.clone().unwrap_or_else(|| etcosim_core::scenario::SOAK_SCENARIO.to_string());
    let total = args.duration.0;
    let warmup = args.warmup.map_or_else(|| if total >= 180.0 { 60.0 } else { total / 3.0 }, |w| w.0);
    // The soak needs the run id up front to watch the run's iceoryx2 files.
    let run_id = match &args.run_id {
        Some(r) => RunId::new(r).map_err(|e| bad_input(anyhow!("--run-id: {e}")))?,
        None => RunId::unique("soak").map_err(|e| anyhow!("making a run id: {e}"))?,
    };
    let out = output::run_dir(args.out.as_deref(), &scenario.replace(['/', '.'], "_"), "soak")?;
    let rss_path = out.join("rss.csv");
    let mut rss_csv = std::io::BufWriter::new(
        std::fs::File::create(&rss_path).map_err(|e| anyhow!("creating {}: {e}", rss_path.display()))?,
    );
    writeln!(rss_csv, "t_s,process,incarnation,pid,age_s,rss_kib,anon_shmem_kib")?;
    let run = RunArgs {
        scenario: Some(scenario.clone()),
        overrides: ScenarioOverrides { duration: Some(args.duration), rate: Some(args.rate) },
        flags: LoopFlags { hlog_interval: Some(Seconds(HLOG_INTERVAL_S)), ..args.flags.clone() },
        out: Some(out.clone()),
        run_id: Some(run_id.as_str().to_string()),
        restart: RestartPolicy::OnFailure,
        no_plots: args.no_plots,
        json: false,
        loops: 1,
        phase: Default::default(),
    };

    let bar = progress(total.ceil() as u64, "soak", args.json);
    let mut rng = Xoshiro256::seed(args.seed);
    let mut kills: Vec<Kill> = Vec::new();
    let start = Instant::now();
    let mut next_kill = args.kill_every.map(|k| k.0 * rng.uniform(0.5, 1.5));
    let mut memory: [MemoryTrack; 4] = Default::default();
    let mut csv_failed = false;
    let mut record = |s: RssSample| {
        if let Some(i) = PROCESSES.iter().position(|p| *p == s.process) {
            memory[i].add(&s, warmup);
        }
        // A failed write loses evidence, not the run (the verdict is kept in
        // memory); the summary says so at the end.
        csv_failed |= writeln!(
            rss_csv,
            "{:.3},{},{},{},{:.3},{},{}",
            s.t_s, s.process, s.incarnation, s.pid, s.age_s, s.kib, s.judged_kib
        )
        .is_err();
    };
    let mut shm_files: Vec<(f64, usize)> = Vec::new();
    let mut first_seen: HashMap<(&'static str, u32), f64> = HashMap::new();
    let mut next_sample = 0.0;
    let mut chaos = |sup: &mut Supervisor| {
        let now = start.elapsed().as_secs_f64();
        bar.set_position(now.min(total) as u64);
        let live = sup.live_children();
        for (role, _, inc) in &live {
            first_seen.entry((role.name(), *inc)).or_insert(now);
        }
        if now >= next_sample {
            next_sample = now + SAMPLE_EVERY_S;
            let me = std::process::id();
            if let Some((kib, judged_kib)) = memory_of(None) {
                let s = RssSample {
                    t_s: now,
                    process: "launcher",
                    incarnation: 0,
                    pid: me,
                    age_s: now,
                    kib,
                    judged_kib,
                };
                record(s);
            }
            for (role, pid, inc) in &live {
                if let Some((kib, judged_kib)) = memory_of(Some(*pid)) {
                    let age_s = now - first_seen[&(role.name(), *inc)];
                    record(RssSample {
                        t_s: now,
                        process: role.name(),
                        incarnation: *inc,
                        pid: *pid,
                        age_s,
                        kib,
                        judged_kib,
                    });
                }
            }
            shm_files.push((now, etcosim_ipc::cleanup::leftover_files(Some(&run_id)).len()));
        }
        let (Some(every), Some(at)) = (args.kill_every, next_kill) else { return };
        // Leave the last two seconds alone so the last kill can recover.
        if now < at || now > total - 2.0 {
            return;
        }
        // Only processes that are running their loop (not one still starting up).
        let ready: Vec<(etcosim_runtime::config::Role, u32, u32)> = sup
            .live_children()
            .into_iter()
            .filter(|(r, _, inc)| sup.dir().join(format!("{}-{inc}.live", r.name())).exists())
            .collect();
        if ready.len() < 3 {
            return;
        }
        let (role, pid, incarnation) = ready[(rng.next_u64() % ready.len() as u64) as usize];
        sup.kill_child(pid);
        kills.push(Kill { at_s: now, role: role.name(), pid, incarnation });
        next_kill = Some(now + every.0 * rng.uniform(0.5, 1.5));
    };
    let outcome = launch(&run, &mut chaos)?;
    bar.finish_and_clear();

    if csv_failed || rss_csv.flush().is_err() {
        eprintln!("warning: {} is incomplete (a write failed)", rss_path.display());
    }
    drop(rss_csv);
    let hlog = interval_log::read(&outcome.dir.join("loop.hlog"));
    let verdict = judge(&outcome.report, &kills, warmup, args.rss_limit_kib, &memory, &shm_files, &hlog);
    output::write_json(&outcome.dir.join("soak.json"), &verdict)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&verdict)?);
    } else {
        print_run(&outcome.report, &outcome.dir);
        print_verdict(&verdict);
    }
    if verdict["pass"] == true {
        Ok(())
    } else {
        Err(Failure::RunFailed(anyhow!("soak failed: {}", verdict["reasons"])))
    }
}

/// Per process (the launcher and each role over all its incarnations): the
/// highest settled anonymous and shared memory in the warm-up against the
/// highest after it. A leak inside an incarnation and a leak across
/// restarts both raise the second. `VmRSS` is reported beside it.
fn judge_memory(tracks: &[MemoryTrack; 4], limit_kib: u64, reasons: &mut Vec<String>) -> Value {
    let mut memory = serde_json::Map::new();
    for (process, m) in PROCESSES.iter().zip(tracks) {
        let growth = m.judged.growth();
        if let Some(g) = growth
            && g >= limit_kib as i64
        {
            reasons.push(format!(
                "{process} grew by {g} KiB of anonymous and shared memory after the warm-up (limit {limit_kib} KiB)"
            ));
        }
        memory.insert(
            process.to_string(),
            json!({
                "judged_on": "RssAnon+RssShmem",
                "anon_shmem_baseline_kib": m.judged.baseline(),
                "anon_shmem_peak_after_warmup_kib": m.judged.after_max,
                "anon_shmem_end_kib": m.judged.end,
                "rss_baseline_kib": m.rss.baseline(),
                "rss_peak_after_warmup_kib": m.rss.after_max,
                "rss_end_kib": m.rss.end,
                "rss_growth_kib": m.rss.growth(),
                "growth_kib": growth,
                "samples": m.samples,
                "incarnations": m.incarnations,
                "checked": growth.is_some(),
            }),
        );
    }
    Value::Object(memory)
}

/// The run's iceoryx2 files over time. A restart briefly adds the new
/// incarnation's files before the dead one's are cleaned up, so a pile-up is
/// judged on the quietest of the last samples, against the warm-up's most.
fn judge_shm_files(samples: &[(f64, usize)], warmup_s: f64, reasons: &mut Vec<String>) -> Value {
    let warm = samples.iter().filter(|(t, _)| *t <= warmup_s).map(|s| s.1).max();
    let after: Vec<usize> = samples.iter().filter(|(t, _)| *t > warmup_s).map(|s| s.1).collect();
    let tail = &after[after.len() - after.len().div_ceil(4)..];
    let end = tail.iter().copied().min();
    if let (Some(w), Some(e)) = (warm, end)
        && e > w
    {
        reasons.push(format!("the run's iceoryx2 files grew from {w} to {e} over the restarts"));
    }
    json!({
        "max_in_warmup": warm,
        "max_after_warmup": after.iter().copied().max(),
        "min_at_the_end": end,
        "samples": samples.len(),
        "checked": warm.is_some() && end.is_some(),
    })
}

/// Length of one `loop.hlog` interval, s.
const HLOG_INTERVAL_S: f64 = 10.0;

/// The loop over the whole soak, every plant incarnation, from loop.hlog: all
/// latencies, the updates after the warm-up, and the full intervals after the
/// warm-up that carried none.
fn loop_over_soak(hlog: &[Interval], warmup_s: f64) -> (LatencyHistogram, u64, usize) {
    let mut whole = LatencyHistogram::new();
    let (mut after_warmup, mut silent) = (0, 0);
    let t0 = hlog.first().map_or(0.0, |i| i.start_s);
    for i in hlog {
        whole.add(&i.hist);
        if i.start_s - t0 >= warmup_s {
            after_warmup += i.hist.len();
            // The short interval a run ends with says nothing about silence.
            silent += usize::from(i.hist.is_empty() && i.length_s >= 0.5 * HLOG_INTERVAL_S);
        }
    }
    (whole, after_warmup, silent)
}

/// The verdict and its evidence.
fn judge(
    r: &Report,
    kills: &[Kill],
    warmup_s: f64,
    rss_limit_kib: u64,
    memory: &[MemoryTrack; 4],
    shm_files: &[(f64, usize)],
    hlog: &[Interval],
) -> Value {
    let mut reasons: Vec<String> = Vec::new();
    let gaps = r.gaps.as_deref().unwrap_or_default();
    // Every kill is matched by a recovered gap of that process and incarnation.
    let mut unrecovered = Vec::new();
    for k in kills {
        let ok = gaps.iter().any(|g| g.process == k.role && g.incarnation == k.incarnation && g.recovered);
        if !ok {
            unrecovered.push(format!("{} (pid {}) killed at {:.1} s", k.role, k.pid, k.at_s));
        }
    }
    if !unrecovered.is_empty() {
        reasons.push(format!("not recovered: {}", unrecovered.join("; ")));
    }
    let lost_total = r.lost_total();
    let outside = r.lost_outside_gaps();
    if outside > 0 {
        reasons.push(format!("{outside} messages lost outside any recorded gap"));
    }
    if gaps.is_empty() && lost_total > 0 {
        reasons.push(format!("{lost_total} messages lost with no process down"));
    }
    if r.status != "ok" {
        reasons.push(format!("the run failed: {}", r.error.clone().unwrap_or_default()));
    }
    let memory = judge_memory(memory, rss_limit_kib, &mut reasons);
    let shm = judge_shm_files(shm_files, warmup_s, &mut reasons);
    let (whole, after_warmup, silent_intervals) = loop_over_soak(hlog, warmup_s);
    if r.duration_s > warmup_s && after_warmup == 0 {
        reasons.push("the loop carried no control update after the warm-up: nothing was soaked".to_string());
    }
    json!({
        "pass": reasons.is_empty(),
        "reasons": reasons,
        "duration_s": r.duration_s,
        "ticks": r.ticks,
        "overruns": r.overruns,
        "stale_ticks": r.stale_ticks,
        "states_skipped_on_restart": r.states_skipped_on_restart,
        "kills": kills.iter().map(|k| json!({"at_s": k.at_s, "process": k.role, "pid": k.pid, "incarnation": k.incarnation})).collect::<Vec<_>>(),
        "gaps": gaps,
        "messages": r.messages,
        "lost_total": lost_total,
        "lost_outside_gaps": outside,
        "warmup_s": warmup_s,
        "rss_limit_kib": rss_limit_kib,
        "memory": memory,
        "rss_csv": "rss.csv",
        "iceoryx2_files": shm,
        "loop_latency_ns": whole.summary(),
        "loop_updates_after_warmup": after_warmup,
        "hlog": "loop.hlog",
        "hlog_intervals": hlog.len(),
        "silent_hlog_intervals_after_warmup": silent_intervals,
    })
}

fn print_verdict(v: &Value) {
    println!();
    println!(
        "soak: {} kills, {} gaps, {} messages lost ({} outside gaps), {} overruns, {} stale ticks, \
         {} states skipped by replacement detectors",
        v["kills"].as_array().map_or(0, Vec::len),
        v["gaps"].as_array().map_or(0, Vec::len),
        v["lost_total"],
        v["lost_outside_gaps"],
        v["overruns"],
        v["stale_ticks"],
        v["states_skipped_on_restart"]
    );
    if let Some(mem) = v["memory"].as_object() {
        for (role, m) in mem {
            let kib = |v: &Value| v.as_i64().map_or("–".to_string(), |k| format!("{k} KiB"));
            println!(
                "  {role:<10} anonymous + shared {} in the warm-up, at most {} after it, {} in the last sample: growth {} (RSS {} → {}, growth {}; {} incarnation{}, {} samples{})",
                kib(&m["anon_shmem_baseline_kib"]),
                kib(&m["anon_shmem_peak_after_warmup_kib"]),
                kib(&m["anon_shmem_end_kib"]),
                kib(&m["growth_kib"]),
                kib(&m["rss_baseline_kib"]),
                kib(&m["rss_peak_after_warmup_kib"]),
                kib(&m["rss_growth_kib"]),
                m["incarnations"],
                if m["incarnations"] == 1 { "" } else { "s" },
                m["samples"],
                if m["checked"] == true { "" } else { ", not checked: too few samples" }
            );
        }
    }
    let f = &v["iceoryx2_files"];
    println!(
        "  iceoryx2 files of the run: at most {} in the warm-up, {} at the end",
        f["max_in_warmup"], f["min_at_the_end"]
    );
    let l = &v["loop_latency_ns"];
    let us = |x: &Value| x.as_f64().map_or("–".to_string(), |n| format!("{:.1} µs", n / 1e3));
    println!(
        "  loop over the whole soak: {} updates, p50 {}, p99 {}, p99.9 {}, max {}; {} of {} 10-s intervals after the warm-up silent",
        l["count"],
        us(&l["p50"]),
        us(&l["p99"]),
        us(&l["p999"]),
        us(&l["max"]),
        v["silent_hlog_intervals_after_warmup"],
        v["hlog_intervals"]
    );
    if v["pass"] == true {
        println!("verdict: PASS");
    } else {
        println!("verdict: FAIL");
        for r in v["reasons"].as_array().into_iter().flatten() {
            println!("  - {}", r.as_str().unwrap_or_default());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tracks(rss: &[RssSample], warmup_s: f64) -> [MemoryTrack; 4] {
        let mut t: [MemoryTrack; 4] = Default::default();
        for s in rss {
            t[PROCESSES.iter().position(|p| *p == s.process).unwrap()].add(s, warmup_s);
        }
        t
    }

    fn sample(t_s: f64, process: &'static str, incarnation: u32, age_s: f64, kib: u64) -> RssSample {
        RssSample { t_s, process, incarnation, pid: 1, age_s, kib, judged_kib: kib }
    }

    #[test]
    fn code_paged_in_after_the_warm_up_passes_and_a_heap_that_grows_fails() {
        // The launcher's first restart at 7 s pages in 1.3 MB of its binary
        // (VmRSS up, anonymous and shared memory flat)...
        let paged: Vec<RssSample> = (0..10)
            .map(|k| {
                let t = 2.0 * k as f64 + 4.0;
                let kib = if t < 8.0 { 9000 } else { 10_300 };
                RssSample { judged_kib: 2000, ..sample(t, "launcher", 0, t, kib) }
            })
            .collect();
        let mut reasons = Vec::new();
        let m = judge_memory(&tracks(&paged, 6.0), 1024, &mut reasons);
        assert!(reasons.is_empty(), "{reasons:?}");
        assert_eq!(
            (m["launcher"]["growth_kib"].as_i64(), m["launcher"]["rss_growth_kib"].as_i64()),
            (Some(0), Some(1300))
        );
        // ...while a heap that grows by the same fails.
        let leak: Vec<RssSample> =
            paged.iter().map(|s| RssSample { judged_kib: s.kib - 7000, ..s.clone() }).collect();
        let m = judge_memory(&tracks(&leak, 6.0), 1024, &mut reasons);
        assert_eq!(m["launcher"]["growth_kib"].as_i64(), Some(1300));
        assert!(
            reasons.len() == 1 && reasons[0].starts_with("launcher grew by 1300 KiB of anonymous"),
            "{reasons:?}"
        );
    }

    #[test]
    fn memory_growth_across_restarts_is_caught() {
        // Every incarnation lives 20 s and starts 600 KiB bigger than the last.
        let rss: Vec<RssSample> = (0..10)
            .flat_map(|inc| {
                (0..10).map(move |k| {
                    sample(
                        inc as f64 * 20.0 + 2.0 * k as f64,
                        "plant",
                        inc,
                        2.0 * k as f64,
                        9000 + 600 * inc as u64,
                    )
                })
            })
            .collect();
        let mut reasons = Vec::new();
        let m = judge_memory(&tracks(&rss, 60.0), 1024, &mut reasons);
        assert_eq!(m["plant"]["checked"], true);
        assert_eq!(m["plant"]["incarnations"], 10);
        // Baseline: incarnation 2 (the last one settled in the first minute); peak: incarnation 9.
        assert_eq!(m["plant"]["growth_kib"], 7 * 600);
        assert!(
            reasons.len() == 1 && reasons[0].starts_with("plant grew by 4200 KiB of anonymous"),
            "{reasons:?}"
        );
        assert_eq!(m["detector"]["checked"], false, "no samples, nothing judged");
    }

    #[test]
    fn start_up_growth_and_flat_memory_pass() {
        // Each incarnation maps its ports in the first seconds (unsettled), then stays flat.
        let rss: Vec<RssSample> = (0..4)
            .flat_map(|inc| {
                (0..30).map(move |k| {
                    let age = k as f64;
                    sample(inc as f64 * 30.0 + age, "detector", inc, age, if age < 2.0 { 4000 } else { 9300 })
                })
            })
            .collect();
        let mut reasons = Vec::new();
        let m = judge_memory(&tracks(&rss, 60.0), 1024, &mut reasons);
        assert_eq!(m["detector"]["growth_kib"], 0);
        assert!(reasons.is_empty(), "{reasons:?}");
    }

    #[test]
    fn piling_iceoryx2_files_fail_and_restart_spikes_do_not() {
        let spiky: Vec<(f64, usize)> =
            (0..40).map(|k| (k as f64 * 2.0, if k % 7 == 3 { 84 } else { 76 })).collect();
        let mut reasons = Vec::new();
        judge_shm_files(&spiky, 20.0, &mut reasons);
        assert!(reasons.is_empty(), "{reasons:?}");
        let piling: Vec<(f64, usize)> = (0..40).map(|k| (k as f64 * 2.0, 76 + k / 5)).collect();
        judge_shm_files(&piling, 20.0, &mut reasons);
        assert_eq!(
            reasons,
            vec!["the run's iceoryx2 files grew from 78 to 82 over the restarts".to_string()]
        );
    }

    #[test]
    fn only_full_empty_intervals_after_the_warm_up_count_as_silent() {
        let with = |n: u64| {
            let mut h = LatencyHistogram::new();
            for _ in 0..n {
                h.record(100_000);
            }
            h
        };
        let at = |start_s: f64, length_s: f64, n: u64| Interval { start_s, length_s, hist: with(n) };
        let hlog =
            [at(0.0, 10.0, 0), at(10.0, 10.0, 3), at(20.0, 10.0, 0), at(30.0, 10.0, 2), at(40.0, 0.01, 0)];
        let (whole, after, silent) = loop_over_soak(&hlog, 10.0);
        assert_eq!((whole.len(), after, silent), (5, 5, 1));
        // A long trailing interval without updates is silence too.
        let hlog = [at(0.0, 10.0, 1), at(10.0, 6.0, 0)];
        assert_eq!(loop_over_soak(&hlog, 5.0).2, 1);
    }
}
