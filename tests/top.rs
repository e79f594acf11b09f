//! `etcosim top`: `--once --json` on a running run, and the live screen in a
//! real terminal (tmux): the event count grows, a killed detector shows as
//! killed and restarted, `q` quits and leaves the terminal as it was.

use crate::util::{Run, etcosim};
use serde_json::Value;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The launcher of a run in the background, killed if the test fails.
struct Launcher(Child);

impl Launcher {
    fn start(run: &Run, extra: &[&str]) -> Self {
        let child = etcosim()
            .args(["run", "example1-static", "--no-plots", "--run-id", run.id.as_str(), "--out"])
            .arg(run.dir())
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("etcosim run starts");
        Launcher(child)
    }

    fn wait(&mut self, limit: Duration) -> std::process::ExitStatus {
        let deadline = Instant::now() + limit;
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(Instant::now() < deadline, "the run is still going after {limit:?}");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            // SIGINT: the launcher stops its children and cleans up.
            // SAFETY: a signal to our own child.
            unsafe {
                libc::kill(self.0.id() as libc::pid_t, libc::SIGINT);
            }
            let _ = self.0.wait();
        }
    }
}

/// `etcosim top TARGET --once --json`, parsed.
fn snapshot(target: &str) -> Value {
    let out = etcosim().args(["top", target, "--once", "--json"]).output().unwrap();
    assert!(out.status.success(), "top --once failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)))
}

/// Polls `what` until it holds (or panics after `limit`, naming `why`).
fn wait_until(limit: Duration, why: &str, mut what: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !what() {
        assert!(Instant::now() < deadline, "{why} (waited {limit:?})");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The latency figures top shows, by key.
const HOPS: [&str; 5] =
    ["plant_to_detector", "detector_to_controller", "controller_to_plant", "loop", "timer_lateness"];

fn events(s: &Value) -> u64 {
    s["events"]["count"].as_u64().unwrap()
}

#[test]
fn once_json_has_every_key_and_the_events_grow_while_the_run_goes_on() {
    let run = Run::new("top1");
    let mut launcher = Launcher::start(&run, &["--duration", "6s"]);
    let dir = run.dir().display().to_string();
    wait_until(Duration::from_secs(20), "the loop did not start", || run.dir().join("plant-0.live").exists());
    // By run id this time: found through the running processes' --run-id.
    // Histograms are stored once a second, so under load the first event
    // can come before a store of every hop, or of two seconds in a row.
    let mut a = Value::Null;
    wait_until(Duration::from_secs(20), "no event, or no stored histogram of every hop", || {
        a = snapshot(run.id.as_str());
        events(&a) > 0
            && HOPS.iter().all(|hop| a["latency_ns"][hop]["run"]["count"].as_u64() > Some(0))
            && a["latency_ns"]["plant_to_detector"]["last_second"]["count"].is_u64()
    });
    assert_eq!(a["run_dir"], dir, "{a:#}");
    assert_eq!(a["state"], "running", "{a:#}");
    let roles: Vec<&str> =
        a["processes"].as_array().unwrap().iter().map(|p| p["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["plant", "detector", "controller"]);
    for p in a["processes"].as_array().unwrap() {
        assert_eq!((p["status"].as_str(), p["incarnation"].as_u64()), (Some("running"), Some(0)), "{p}");
        assert!(p["pid"].as_u64().unwrap() > 0 && p["rss_kib"].as_u64().unwrap() > 0, "{p}");
        assert!(p.get("cpu_percent").is_some(), "{p}");
        for key in ["updated_s_ago", "restarts"] {
            assert!(p[key].is_number(), "processes[].{key}: {p}");
        }
    }
    assert!(a["ticks"]["done"].as_u64().unwrap() > 0, "{a:#}");
    assert_eq!(a["ticks"]["total"], 6000);
    assert!(a["ticks"]["overruns"].is_u64() && a["ticks"]["stale"].is_u64());
    // The ideal of example1-static's Section 3 rule: 231 ms apart at least.
    let ideal_min = a["events"]["ideal"]["min_interval_s"].as_f64().unwrap();
    assert!((0.2..0.3).contains(&ideal_min), "{a:#}");
    for key in ["last_interval_s", "min_interval_s"] {
        assert!(a["events"].get(key).is_some(), "events.{key}: {a:#}");
    }
    for hop in HOPS {
        let h = &a["latency_ns"][hop];
        assert!(h["run"]["count"].as_u64().unwrap() > 0, "{hop}: {a:#}");
        assert!(h["run"]["p99"].as_u64().unwrap() >= h["run"]["p50"].as_u64().unwrap(), "{hop}");
        assert!(h.get("last_second").is_some(), "{hop}");
    }
    // Two readings a second apart: the 1 kHz states of the last second are there.
    let states = a["latency_ns"]["plant_to_detector"]["last_second"]["count"].as_u64().unwrap();
    assert!((200..=2000).contains(&states), "{states} states in the last second");
    for ch in ["state", "event", "control"] {
        let m = &a["messages"][ch];
        // A live reading: the sender sets its counter right after its send
        // returns, so a receiver on the other CPU may have counted that one
        // message already (seen in CI: state sent 1142, received 1143).
        assert!(m["sent"].as_u64().unwrap() + 1 >= m["received"].as_u64().unwrap(), "{ch}: {m}");
        assert!(m["lost"].is_u64(), "{ch}");
    }
    assert_eq!(a["restarts"], 0);
    assert_eq!(a["incarnations"].as_array().unwrap().len(), 3);

    let first = events(&a);
    wait_until(Duration::from_secs(10), "the event count did not grow", || events(&snapshot(&dir)) > first);

    assert!(launcher.wait(Duration::from_secs(30)).success());
    let end = snapshot(&dir);
    assert_eq!(end["state"], "finished", "{end:#}");
    let report = run.report();
    assert_eq!(end["events"]["count"], report["events"]["count"], "{end:#}");
    assert_eq!(end["messages"]["state"]["sent"], report["messages"]["state"]["sent"]);
    // Without --json: the screen as text.
    let text = etcosim().args(["top", &dir, "--once"]).output().unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert_eq!(events_on(&text), end["events"]["count"].as_u64(), "{text}");
    assert!(text.contains("the run has finished"), "{text}");
    for p in end["processes"].as_array().unwrap() {
        assert_eq!(p["status"], "exited", "{p}");
        let cpu = p["cpu_percent"].as_f64().unwrap();
        assert!(cpu > 0.0 && cpu < 200.0, "{p}");
    }
}

#[test]
fn an_unknown_run_is_one_error_line_and_exit_2() {
    let out = etcosim().args(["top", "no-such-run-h11-top", "--once", "--json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no-such-run-h11-top"), "{err}");
}

/// A tmux server of its own (`-L`), killed with everything in it on drop.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux").arg("-L").arg(&self.socket).args(args).output().expect("tmux runs")
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "top"]).stdout).into_owned()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

/// The number after `events ` on the screen.
fn events_on(screen: &str) -> Option<u64> {
    let rest = &screen[screen.find("events ")? + "events ".len()..];
    rest.split_whitespace().next()?.parse().ok()
}

#[test]
fn top_in_a_real_terminal_follows_the_run_through_a_detector_restart_and_quits_on_q() {
    if !Command::new("tmux").arg("-V").output().is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: tmux is not installed (the live screen needs a real terminal)");
        return;
    }
    let run = Run::new("top2");
    let _launcher = Launcher::start(&run, &["--duration", "20s", "--restart", "on-failure"]);
    let dir = run.dir().display().to_string();
    wait_until(Duration::from_secs(20), "the loop did not start", || run.dir().join("plant-0.live").exists());
    let tmux = Tmux { socket: format!("etcosim-{}", run.id.as_str()) };
    // top runs under a shell that writes its exit status to a file: tmux
    // 3.3 shows no `pane_dead_status` for a process ended by a signal, and
    // marks a pane dead before it has reaped it, so the file is the one
    // reading that says both whether top has exited and how.
    let status_file = run.dir().join("top.exit-status");
    let top = format!(
        "sh -c '\"$0\" top \"$1\"; echo $? > \"$2\"' {} {dir} {}",
        env!("CARGO_BIN_EXE_etcosim"),
        status_file.display()
    );
    let started = tmux.cmd(&["new-session", "-d", "-s", "top", "-x", "120", "-y", "40", &top]);
    assert!(started.status.success(), "tmux: {}", String::from_utf8_lossy(&started.stderr));
    // Keep the pane after top exits, to read how it exited and what it left.
    tmux.cmd(&["set-option", "-t", "top", "remain-on-exit", "on"]);

    let mut first = 0;
    wait_until(Duration::from_secs(15), "no event on the screen", || {
        first = events_on(&tmux.screen()).unwrap_or(0);
        first > 0
    });
    wait_until(Duration::from_secs(10), "the event count on the screen did not grow", || {
        events_on(&tmux.screen()).is_some_and(|n| n > first)
    });
    let screen = tmux.screen();
    for want in ["processes", "detector", "running", "loop", "latency", "messages"] {
        assert!(screen.contains(want), "{want} not on the screen:\n{screen}");
    }
    // The ideal is simulated in the background, then shown.
    wait_until(Duration::from_secs(20), "the ideal never came up", || tmux.screen().contains("ideal (sim)"));

    let s = snapshot(&dir);
    let detector = s["processes"].as_array().unwrap().iter().find(|p| p["role"] == "detector").unwrap();
    let pid = detector["pid"].as_u64().unwrap();
    // SAFETY: a signal to the detector of our own run, by the pid its live file holds.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
    let killed = format!("detector 0 (pid {pid}) killed, restarted");
    let mut screen = String::new();
    wait_until(Duration::from_secs(15), "the restart is not on the screen", || {
        screen = tmux.screen();
        screen.contains(&killed) && screen.contains("restarts 1")
    });
    let after = events_on(&screen).unwrap();
    wait_until(Duration::from_secs(10), "no event after the restart", || {
        events_on(&tmux.screen()).is_some_and(|n| n > after)
    });

    tmux.cmd(&["send-keys", "-t", "top", "q"]);
    let mut status = String::new();
    let waited = Instant::now();
    while status.is_empty() && waited.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(100));
        status = std::fs::read_to_string(&status_file).unwrap_or_default().trim().to_string();
    }
    assert!(
        !status.is_empty(),
        "top did not exit within 15 s of q; tmux says {:?}; the screen:\n{}",
        String::from_utf8_lossy(
            &tmux.cmd(&["display-message", "-p", "-t", "top", "#{pane_dead} #{pane_dead_status}"]).stdout
        )
        .trim(),
        tmux.screen()
    );
    // 128 + N would be signal N.
    assert_eq!(status, "0", "top's exit status");
    // Out of the alternate screen: what top drew is gone.
    let left = tmux.screen();
    assert!(!left.contains("messages") && !left.contains("latency"), "the screen was not restored:\n{left}");
}
