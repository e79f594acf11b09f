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
//! - the resident memory of every process that outlived the warm-up grew by
//!   less than the limit (1 MB) between the end of the warm-up (the first
//!   minute) and the end.
//!
//! It writes the run folder of `etcosim run` plus `loop.hlog` (loop latency,
//! one interval per 10 s) and `soak.json` (the verdict and its evidence).

use crate::cmd::run::{RunArgs, launch, print_summary};
use crate::launcher::Supervisor;
use crate::merge::lost_outside_gaps;
use crate::output::{self, progress};
use crate::{CmdResult, Failure, bad_input};
use anyhow::anyhow;
use clap::Args;
use etcosim_core::report::Report;
use etcosim_core::rng::Xoshiro256;
use etcosim_runtime::duration::{Seconds, parse_duration};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `etcosim soak`.
#[derive(Args, Debug, Clone)]
pub struct SoakArgs {
    /// Built-in scenario name or TOML file (default: example1-static).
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
    /// Pin the processes ("same", "0", "0,1", …).
    #[arg(long)]
    pub pin: Option<String>,
    /// SCHED_FIFO priority base.
    #[arg(long)]
    pub rt_priority: Option<i32>,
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

/// Runs `etcosim soak`.
pub fn run(args: SoakArgs) -> CmdResult {
    if let Some(k) = args.kill_every
        && k.0 < 1.0
    {
        return Err(bad_input(anyhow!(
            "--kill-every = {}: expected at least 1s (a restart takes ~10 ms to 1 s)",
            k
        )));
    }
    let scenario =
        args.scenario.clone().unwrap_or_else(|| etcosim_core::scenario::DEFAULT_SCENARIO.to_string());
    let out = match &args.out {
        Some(o) => o.clone(),
        None => output::run_dir(None, &scenario.replace(['/', '.'], "_"), "soak")?,
    };
    let mut run_args = vec![
        scenario.clone(),
        "--duration".into(),
        format!("{}s", args.duration.0),
        "--rate".into(),
        args.rate.to_string(),
        "--restart".into(),
        "on-failure".into(),
        "--hlog-interval".into(),
        "10s".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(p) = &args.pin {
        run_args.extend(["--pin".into(), p.clone()]);
    }
    if let Some(p) = args.rt_priority {
        run_args.extend(["--rt-priority".into(), p.to_string()]);
    }
    if let Some(r) = &args.run_id {
        run_args.extend(["--run-id".into(), r.clone()]);
    }
    if args.no_plots {
        run_args.push("--no-plots".into());
    }
    let run = RunArgs::from_args(run_args).map_err(|e| bad_input(anyhow!("{}", e.to_string().trim())))?;

    let total = args.duration.0;
    let bar = progress(total.ceil() as u64, "soak", args.json);
    let mut rng = Xoshiro256::seed(args.seed);
    let mut kills: Vec<Kill> = Vec::new();
    let start = Instant::now();
    let mut next_kill = args.kill_every.map(|k| k.0 * rng.uniform(0.5, 1.5));
    let mut chaos = |sup: &mut Supervisor| {
        let now = start.elapsed().as_secs_f64();
        bar.set_position(now.min(total) as u64);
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

    let warmup = args.warmup.map_or_else(|| if total >= 180.0 { 60.0 } else { total / 3.0 }, |w| w.0);
    let verdict = judge(&outcome.report, &kills, warmup, args.rss_limit_kib);
    output::write_json(&outcome.dir.join("soak.json"), &verdict)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&verdict)?);
    } else {
        print_summary(&outcome.report, &outcome.dir);
        print_verdict(&verdict);
    }
    if verdict["pass"] == true {
        Ok(())
    } else {
        Err(Failure::RunFailed(anyhow!("soak failed: {}", verdict["reasons"])))
    }
}

/// The verdict and its evidence.
fn judge(r: &Report, kills: &[Kill], warmup_s: f64, rss_limit_kib: u64) -> Value {
    let mut reasons: Vec<String> = Vec::new();
    let gaps: Vec<Value> = r.extra.get("gaps").and_then(|g| g.as_array()).cloned().unwrap_or_default();
    // Every kill is matched by a recovered gap of that process and incarnation.
    let mut unrecovered = Vec::new();
    for k in kills {
        let ok = gaps.iter().any(|g| {
            g["process"] == k.role
                && g["incarnation"].as_u64() == Some(k.incarnation as u64)
                && g["recovered"] == true
        });
        if !ok {
            unrecovered.push(format!("{} (pid {}) killed at {:.1} s", k.role, k.pid, k.at_s));
        }
    }
    if !unrecovered.is_empty() {
        reasons.push(format!("not recovered: {}", unrecovered.join("; ")));
    }
    let lost_total: u64 = r.messages.values().map(|m| m.lost).sum();
    let outside = lost_outside_gaps(r);
    if outside > 0 {
        reasons.push(format!("{outside} messages lost outside any recorded gap"));
    }
    if gaps.is_empty() && lost_total > 0 {
        reasons.push(format!("{lost_total} messages lost with no process down"));
    }
    if r.status != "ok" {
        reasons.push(format!("the run failed: {}", r.error.clone().unwrap_or_default()));
    }
    // Memory: per process, the incarnation that ran to the end, from the end of the warm-up on.
    let mut memory = serde_json::Map::new();
    if let Some(procs) = r.extra.get("processes").and_then(|p| p.as_object()) {
        for (role, p) in procs {
            let samples: Vec<(f64, u64)> = p["rss_samples_kib"]
                .as_array()
                .map(|a| a.iter().filter_map(|s| Some((s[0].as_f64()?, s[1].as_u64()?))).collect())
                .unwrap_or_default();
            // The samples of the last incarnation: times restart at 0 after a restart.
            let last_start = samples.windows(2).rposition(|w| w[1].0 < w[0].0).map_or(0, |i| i + 1);
            let tail = &samples[last_start..];
            let at_warmup = tail.iter().find(|(t, _)| *t >= warmup_s).map(|s| s.1);
            let end = tail.last().map(|s| s.1);
            let growth = match (at_warmup, end) {
                (Some(a), Some(e)) => Some(e as i64 - a as i64),
                _ => None,
            };
            if let Some(g) = growth
                && g >= rss_limit_kib as i64
            {
                reasons.push(format!("{role} grew by {g} KiB after the warm-up (limit {rss_limit_kib} KiB)"));
            }
            memory.insert(
                role.clone(),
                json!({
                    "rss_first_kib": tail.first().map(|s| s.1),
                    "rss_after_warmup_kib": at_warmup,
                    "rss_end_kib": end,
                    "growth_kib": growth,
                    "samples": tail.len(),
                    "checked": growth.is_some(),
                }),
            );
        }
    }
    json!({
        "pass": reasons.is_empty(),
        "reasons": reasons,
        "duration_s": r.duration_s,
        "ticks": r.ticks,
        "overruns": r.overruns,
        "stale_ticks": r.extra.get("stale_ticks"),
        "kills": kills.iter().map(|k| json!({"at_s": k.at_s, "process": k.role, "pid": k.pid, "incarnation": k.incarnation})).collect::<Vec<_>>(),
        "gaps": gaps,
        "messages": r.messages,
        "lost_total": lost_total,
        "lost_outside_gaps": outside,
        "warmup_s": warmup_s,
        "rss_limit_kib": rss_limit_kib,
        "memory": memory,
        "loop_latency_ns": r.latency_ns.get("loop"),
        "hlog": "loop.hlog",
    })
}

fn print_verdict(v: &Value) {
    println!();
    println!(
        "soak: {} kills, {} gaps, {} messages lost ({} outside gaps), {} overruns, {} stale ticks",
        v["kills"].as_array().map_or(0, Vec::len),
        v["gaps"].as_array().map_or(0, Vec::len),
        v["lost_total"],
        v["lost_outside_gaps"],
        v["overruns"],
        v["stale_ticks"]
    );
    if let Some(mem) = v["memory"].as_object() {
        for (role, m) in mem {
            let kib = |v: &Value| v.as_i64().map_or("–".to_string(), |k| format!("{k} KiB"));
            println!(
                "  {role:<10} RSS {} → {} after warm-up → {} at the end (growth {}{})",
                kib(&m["rss_first_kib"]),
                kib(&m["rss_after_warmup_kib"]),
                kib(&m["rss_end_kib"]),
                kib(&m["growth_kib"]),
                if m["checked"] == true { "" } else { ", not checked: restarted after the warm-up" }
            );
        }
    }
    if v["pass"] == true {
        println!("verdict: PASS");
    } else {
        println!("verdict: FAIL");
        for r in v["reasons"].as_array().into_iter().flatten() {
            println!("  - {}", r.as_str().unwrap_or_default());
        }
    }
}
