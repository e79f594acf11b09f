//! Soak: a run with processes killed at random and restarted must lose
//! nothing outside the recorded gaps, recover from every kill and not leak.
//! The one-minute version runs in CI; the hour runs on demand:
//! `cargo test --release -p etcosim --test tests soak::one_hour -- --ignored`.

use crate::util::{Run, read_json};
use std::process::Stdio;

/// Runs `etcosim soak ARGS --no-plots --json` with a fresh run id; asserts it
/// exited 0 and returns its run and `soak.json`.
fn soak(tag: &str, args: &[&str]) -> (Run, serde_json::Value) {
    let run = Run::new(tag);
    let out = crate::util::etcosim()
        .arg("soak")
        .args(args)
        .args(["--no-plots", "--json", "--run-id", run.id.as_str(), "--out"])
        .arg(run.dir())
        .stderr(Stdio::piped())
        .output()
        .expect("etcosim soak runs");
    let verdict = read_json(&run.dir().join("soak.json"));
    assert!(
        out.status.success(),
        "soak {args:?} failed ({:?}): {verdict:#}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    (run, verdict)
}

#[test]
fn a_one_minute_soak_with_a_kill_every_10_s_passes() {
    // Seed 10 kills each of the three processes at least once in a minute.
    let (run, v) = soak("sk", &["--duration", "60s", "--kill-every", "10s", "--seed", "10"]);
    assert_eq!(v["pass"], true, "{v:#}");
    let kills = v["kills"].as_array().unwrap();
    assert!(kills.len() >= 4, "{kills:?}");
    for role in ["plant", "detector", "controller"] {
        assert!(kills.iter().any(|k| k["process"] == role), "{role} was never killed: {kills:?}");
    }
    let gaps = v["gaps"].as_array().unwrap();
    assert_eq!(gaps.len(), kills.len());
    assert!(gaps.iter().all(|g| g["recovered"] == true), "{gaps:?}");
    assert_eq!(v["lost_outside_gaps"], 0);
    assert_eq!(v["ticks"], 60_000);
    assert!(v["states_skipped_on_restart"].as_u64().is_some(), "{v:#}");
    // The launcher samples every incarnation, so every process's memory is judged.
    for p in ["launcher", "plant", "detector", "controller"] {
        assert_eq!(v["memory"][p]["checked"], true, "{p}: {v:#}");
    }
    assert!(v["memory"]["plant"]["incarnations"].as_u64().unwrap() >= 2, "{v:#}");
    let rss = std::fs::read_to_string(run.dir().join("rss.csv")).unwrap();
    assert!(
        rss.starts_with("t_s,process,incarnation,pid,age_s,rss_kib,anon_shmem_kib\n")
            && rss.lines().count() > 20
    );
    // Every sample has both measures, the judged one no larger than VmRSS.
    for line in rss.lines().skip(1) {
        let f: Vec<u64> = line.split(',').skip(5).map(|v| v.parse().unwrap()).collect();
        assert!(f.len() == 2 && f[1] > 0 && f[1] <= f[0], "{line}");
    }
    assert_eq!(v["iceoryx2_files"]["checked"], true, "{v:#}");
    // The loop kept working after the restarts, and loop.hlog holds all of it:
    // one interval per 10 s, restarted plants appending to the same log.
    assert!(v["loop_updates_after_warmup"].as_u64().unwrap() > 20, "{v:#}");
    let intervals = v["hlog_intervals"].as_u64().unwrap();
    assert!(intervals >= 5, "{intervals} intervals in loop.hlog");
    assert!(
        v["loop_latency_ns"]["count"].as_u64().unwrap() >= v["loop_updates_after_warmup"].as_u64().unwrap()
    );
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn a_soak_takes_the_loop_flags_of_run_and_refuses_the_ones_it_sets_itself() {
    // The soak shares `run`'s loop flags: a short soak over Unix sockets,
    // with nothing killed, loses nothing and says which transport it used
    // (22 s: the verdict wants loop.hlog intervals, 10 s each, after the warm-up).
    let (run, verdict) = soak("skf", &["--duration", "22s", "--transport", "uds"]);
    assert_eq!(verdict["pass"], true, "{verdict:#}");
    assert_eq!(verdict["lost_outside_gaps"], 0);
    let report = read_json(&run.dir().join("report.json"));
    assert_eq!(report["setup"]["transport"], "uds", "{:#}", report["setup"]);
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());

    // A soak is realtime and writes its own interval log: one line, exit 2, no folder.
    for (flags, names) in [(["--mode", "lockstep"], "--mode"), (["--hlog-interval", "1s"], "--hlog-interval")]
    {
        let bad = Run::new("skb");
        let out = crate::util::etcosim()
            .args(["soak", "--duration", "2s"])
            .args(flags)
            .arg("--out")
            .arg(bad.dir())
            .output()
            .expect("etcosim soak runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {err}");
        assert!(err.contains(names) && err.lines().count() == 1, "{flags:?}: {err}");
        assert!(!bad.dir().exists(), "{flags:?} left a run folder");
    }
}

#[test]
#[ignore = "one hour; run on demand"]
fn one_hour_soak_with_a_kill_every_30_s() {
    let (run, v) = soak("sk", &["--duration", "1h", "--kill-every", "30s", "--seed", "1"]);
    assert_eq!(v["pass"], true, "{v:#}");
    assert!(run.leftovers().is_empty());
}
