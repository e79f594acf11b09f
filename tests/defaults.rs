//! The defaults of `etcosim run` (issue 15, item 4): the fastest wait that
//! needs no privilege, and SCHED_FIFO and idle polling taken where this user
//! may, falling back with one line and the reason under `setup.fallbacks`.

use crate::util::{Run, assert_success, etcosim_with_defaults};
use serde_json::Value;
use std::process::Command;

/// Whether this test process may run SCHED_FIFO at the default base (what
/// the launcher's `auto` probes), and may ask idle CPUs to poll.
fn privileged() -> (bool, bool) {
    let fifo = etcosim_ipc::rt::fifo_permitted(50).is_ok();
    let idle = std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency").is_ok();
    (fifo, idle)
}

/// The checks every realtime run makes: complete, nothing lost.
fn assert_complete(r: &Value, ticks: u64) {
    assert_eq!(r["status"], "ok", "{r:#}");
    assert_eq!(r["ticks"], ticks);
    for ch in ["state", "event", "control"] {
        assert_eq!(r["messages"][ch]["lost"], 0, "{ch}: {:#}", r["messages"]);
    }
}

#[test]
fn a_run_with_no_flags_polls_predictively_and_takes_what_it_may() {
    let run = Run::new("defaults");
    let out = run.etcosim_with_defaults(&["run", "example1-static", "--duration", "1s"]);
    assert_success(&out, "a run with the defaults");
    let r = run.report();
    assert_complete(&r, 1000);
    let s = &r["setup"];
    assert_eq!(s["wait"], "predictive:50000", "{s:#}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("setup: iceoryx2, wait predictive:50000"), "{stdout}");
    // Under the predictive wait quiet ticks are rehearsed down the loop.
    assert_eq!(s["rehearse"], true, "{s:#}");
    assert!(stdout.contains(", rehearsing quiet ticks"), "{stdout}");
    let (fifo, idle) = privileged();
    if fifo {
        assert_eq!(s["rt_priority"], 50, "{s:#}");
        assert!(s["fallbacks"].get("rt_priority").is_none(), "{s:#}");
        assert!(stdout.contains("SCHED_FIFO 50"), "{stdout}");
    } else {
        assert!(s["rt_priority"].is_null(), "{s:#}");
        assert!(s["fallbacks"]["rt_priority"].as_str().is_some_and(|w| !w.is_empty()), "{s:#}");
        assert!(stdout.contains("fallback: --rt-priority auto: not taken:"), "{stdout}");
    }
    assert_eq!(s["idle_poll"], idle, "{s:#}");
    assert_eq!(s["fallbacks"].get("idle_poll").is_some(), !idle, "{s:#}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

/// Above 5000 ticks a second the predictive windows are shorter than the
/// timer's lateness: the default then blocks, all three on one CPU.
#[test]
fn a_fast_run_with_no_flags_blocks_on_one_cpu() {
    let run = Run::new("defaults-fast");
    let out = run.etcosim_with_defaults(&["run", "example1-static", "--duration", "0.5s", "--rate", "10000"]);
    assert_success(&out, "a 10 kHz run with the defaults");
    let r = run.report();
    assert_complete(&r, 5000);
    let s = &r["setup"];
    assert_eq!((&s["wait"], &s["pin"]), (&Value::from("block"), &Value::from("same")), "{s:#}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("setup: iceoryx2, wait block, pin same"), "{stdout}");
    assert_eq!(s["rehearse"], false, "above 5 kHz nothing is rehearsed by default: {s:#}");
    for role in ["plant", "detector", "controller"] {
        let p = &r["processes"][role];
        assert!(p["poll"].is_null(), "{role} polled under a blocking wait: {p:#}");
    }
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn each_privileged_default_is_turned_off_by_its_flag() {
    let run = Run::new("defaults-off");
    let out = run.etcosim_with_defaults(&[
        "run",
        "example1-static",
        "--duration",
        "1s",
        "--rt-priority",
        "off",
        "--idle-poll=off",
        "--wait",
        "block",
    ]);
    assert_success(&out, "a run with the privileged settings off");
    let r = run.report();
    assert_complete(&r, 1000);
    let s = &r["setup"];
    assert!(s["rt_priority"].is_null() && s["idle_poll"] == false && s["wait"] == "block", "{s:#}");
    assert_eq!(s["fallbacks"], serde_json::json!({}), "nothing was asked for, so nothing fell back");
    assert!(s["pin"].is_null(), "block runs unpinned: {s:#}");
}

#[test]
fn lockstep_never_asks_for_sched_fifo() {
    let run = Run::new("defaults-lockstep");
    let out =
        run.etcosim_with_defaults(&["run", "example1-static", "--duration", "1s", "--mode", "lockstep"]);
    assert_success(&out, "a lockstep run with the defaults");
    let s = &run.report()["setup"];
    assert!(s["rt_priority"].is_null() && s["idle_poll"] == false, "{s:#}");
    assert_eq!(s["fallbacks"], serde_json::json!({}), "{s:#}");
}

/// Without CAP_SYS_NICE (dropped from the bounding set by `setpriv`, so
/// root too runs without it) `auto` falls back: the run completes with
/// SCHED_OTHER, says so in one line and gives the reason in report.json.
#[test]
fn without_the_privilege_the_run_falls_back_and_says_why() {
    let setpriv = Command::new("setpriv").arg("--version").output().is_ok_and(|o| o.status.success());
    if !setpriv {
        eprintln!("skipped: setpriv (util-linux) is not installed, so the capability cannot be dropped");
        return;
    }
    let run = Run::new("defaults-unpriv");
    let out = Command::new("setpriv")
        .args(["--inh-caps=-sys_nice", "--bounding-set=-sys_nice", "--"])
        .arg(etcosim_with_defaults().get_program())
        .args([
            "run",
            "example1-static",
            "--duration",
            "1s",
            "--no-plots",
            "--run-id",
            run.id.as_str(),
            "--out",
        ])
        .arg(run.dir())
        .env_remove("ETCOSIM_WAIT")
        .env_remove("ETCOSIM_RT_PRIORITY")
        .env_remove("ETCOSIM_IDLE_POLL")
        .output()
        .expect("setpriv runs");
    if String::from_utf8_lossy(&out.stderr).contains("setpriv:") {
        eprintln!(
            "skipped: setpriv may not drop capabilities here: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return;
    }
    assert_success(&out, "a run without CAP_SYS_NICE");
    let r = run.report();
    assert_complete(&r, 1000);
    let s = &r["setup"];
    assert!(s["rt_priority"].is_null(), "{s:#}");
    let why = s["fallbacks"]["rt_priority"].as_str().unwrap_or_else(|| panic!("no reason: {s:#}"));
    assert!(why.contains("SCHED_FIFO") && why.contains("SCHED_OTHER"), "{why}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with("fallback: --rt-priority auto")).collect();
    assert_eq!(lines.len(), 1, "one line for the fallback: {stdout}");
    assert!(lines[0].contains("--rt-priority off to not try"), "{}", lines[0]);
    for role in ["plant", "detector", "controller"] {
        let warnings = &r["processes"][role]["warnings"];
        assert!(
            !warnings.to_string().contains("SCHED_FIFO"),
            "{role}: the launcher decided; its processes do not warn again: {warnings}"
        );
    }
}
