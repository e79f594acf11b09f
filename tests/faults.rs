//! Faults: a killed process, an interrupted launcher, concurrent runs, a
//! stale run left by a crashed launcher, a diverging plant, bad input.

use crate::util::{Run, assert_success, diverging_scenario, etcosim, read_json};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Starts `etcosim run` for `run` in the background.
fn spawn_run(run: &Run, extra: &[&str]) -> Child {
    etcosim()
        .args(["run", "example1-static", "--no-plots", "--run-id", run.id.as_str(), "--out"])
        .arg(run.dir())
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("etcosim run starts")
}

/// The pid of the launcher's child that plays `role`, once it is running its loop.
fn child_pid(launcher: u32, role: &str, run: &Run) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        for (pid, args) in crate::util::launcher_children(launcher) {
            let is_role = args.windows(2).any(|w| w[0] == "__role" && w[1] == role);
            // Running its loop: its live counters exist (written after start-up).
            let inc = args.windows(2).find(|w| w[0] == "--incarnation").map_or("0".into(), |w| w[1].clone());
            if is_role && run.dir().join(format!("{role}-{inc}.live")).exists() {
                return pid.parse().unwrap();
            }
        }
        assert!(Instant::now() < deadline, "no running {role} under launcher {launcher}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn kill(pid: u32, signal: i32) {
    // SAFETY: sending a signal to a pid we found among our children.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

fn wait_with_timeout(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("launcher still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn killed_process_stops_the_run(role: &str) {
    let run = Run::new("k9");
    let mut launcher = spawn_run(&run, &["--duration", "60s"]);
    let pid = child_pid(launcher.id(), role, &run);
    std::thread::sleep(Duration::from_millis(300));
    kill(pid, libc::SIGKILL);
    let killed = Instant::now();
    let status = wait_with_timeout(&mut launcher, Duration::from_secs(20));
    let took = killed.elapsed();
    assert_eq!(status.code(), Some(1), "{role}: the run failed, so exit 1");
    // Noticed within 1 s, the others stopped within 1 s, then the report.
    assert!(took < Duration::from_secs(5), "{role}: launcher took {took:?} to stop after the kill");
    let r = run.report();
    assert_eq!(r["status"], "failed");
    let error = r["error"].as_str().unwrap();
    assert!(error.contains(&format!("the {role} process (pid {pid})")), "{role}: {error}");
    assert!(error.contains("SIGKILL"), "{error}");
    assert!(r["ticks"].as_u64().unwrap() > 100, "what was collected is reported: {r}");
    assert!(run.leftovers().is_empty(), "{role}: leftovers {:?}", run.leftovers());
}

#[test]
fn kill_9_of_the_plant_stops_the_run_and_names_it() {
    killed_process_stops_the_run("plant");
}

#[test]
fn kill_9_of_the_detector_stops_the_run_and_names_it() {
    killed_process_stops_the_run("detector");
}

#[test]
fn kill_9_of_the_controller_stops_the_run_and_names_it() {
    killed_process_stops_the_run("controller");
}

#[test]
fn restart_on_failure_recovers_every_process_and_accounts_exactly() {
    let run = Run::new("rs");
    let mut launcher = spawn_run(&run, &["--duration", "8s", "--restart", "on-failure"]);
    // The files of a loop in full swing: every connection made, ticks running.
    let _ = child_pid(launcher.id(), "plant", &run);
    let ticking = Instant::now() + Duration::from_secs(10);
    let ticks = || {
        etcosim_runtime::live::LiveCounters::read(&run.dir().join("plant-0.live"))
            .map_or(0, |s| s.get(etcosim_runtime::live::Counter::Ticks))
    };
    while ticks() < 100 {
        assert!(Instant::now() < ticking, "the plant does not tick");
        std::thread::sleep(Duration::from_millis(10));
    }
    let files_before = run.leftovers();
    for (role, inc) in [("controller", 0), ("detector", 0), ("plant", 0)] {
        let pid = child_pid(launcher.id(), role, &run);
        std::thread::sleep(Duration::from_millis(700));
        kill(pid, libc::SIGKILL);
        // Wait for the replacement before the next kill.
        let deadline = Instant::now() + Duration::from_secs(10);
        while !run.dir().join(format!("{role}-{}.live", inc + 1)).exists() {
            assert!(Instant::now() < deadline, "{role} was not restarted");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    // Within a second or two of the last restart the run holds as many
    // iceoryx2 files as before the first kill: nothing of a dead incarnation stays.
    let deadline = Instant::now() + Duration::from_secs(3);
    let mut files_now = run.leftovers();
    while files_now.len() != files_before.len() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
        files_now = run.leftovers();
    }
    // Per kind (.connection, .data, .port_tag…): which kind piled up.
    let kinds = |v: &[std::path::PathBuf]| -> std::collections::BTreeMap<String, usize> {
        let mut m = std::collections::BTreeMap::new();
        for p in v {
            let ext = p.extension().map_or(String::new(), |e| e.to_string_lossy().into_owned());
            *m.entry(ext).or_insert(0) += 1;
        }
        m
    };
    assert_eq!(kinds(&files_now), kinds(&files_before), "files of dead incarnations stayed");
    let status = wait_with_timeout(&mut launcher, Duration::from_secs(30));
    let r = run.report();
    assert!(status.success(), "recovered run: {status:?} {r:#}");
    assert_eq!(r["status"], "ok");
    assert_eq!(r["ticks"], 8000, "the restarted plant resumed the tick count");
    let gaps = r["gaps"].as_array().unwrap();
    assert_eq!(gaps.len(), 3, "{gaps:?}");
    for g in gaps {
        assert_eq!(g["recovered"], true, "{g}");
        assert!(g["duration_s"].as_f64().unwrap() < 5.0, "{g}");
    }
    // Exact accounting: nothing missing from inside a live stream...
    assert_eq!(r["sequence_gaps"], serde_json::json!({"state": 0, "event": 0, "control": 0}));
    // ...and what was lost fits the gaps: states while the detector was down,
    // and the plant did not send while it was down (stale ticks instead).
    let state = &r["messages"]["state"];
    let (sent, received, lost) = (
        state["sent"].as_u64().unwrap(),
        state["received"].as_u64().unwrap(),
        state["lost"].as_u64().unwrap(),
    );
    assert_eq!(sent - received, lost);
    assert!(sent < 8000 && sent > 7000, "the dead plant sent nothing: {state}");
    assert!(lost < 1000, "{state}");
    assert!(r["stale_ticks"].as_u64().unwrap() >= 8000 - sent, "{r}");
    assert!(r["states_skipped_on_restart"].as_u64().is_some(), "{r}");
    // Every hop's count is what its channel received, less only what each
    // killed incarnation received after its last once-a-second histogram store.
    let uncovered = |role: &str, received: etcosim_runtime::live::Counter| {
        let s = etcosim_runtime::live::LiveCounters::read(&run.dir().join(format!("{role}-0.live"))).unwrap();
        let (received, covered) = (s.get(received), s.histograms_cover());
        assert!(covered <= received && received - covered <= 1200, "{role}: {covered} of {received}");
        received - covered
    };
    use etcosim_runtime::live::Counter::{ControlReceived, EventReceived, StateReceived};
    let count = |hop: &str| r["latency_ns"][hop]["count"].as_u64().unwrap();
    let got = |channel: &str| r["messages"][channel]["received"].as_u64().unwrap();
    assert_eq!(count("plant_to_detector"), got("state") - uncovered("detector", StateReceived));
    assert_eq!(count("detector_to_controller"), got("event") - uncovered("controller", EventReceived));
    let control = got("control") - uncovered("plant", ControlReceived);
    assert_eq!((count("controller_to_plant"), count("loop")), (control, control), "{r:#}");
    // The replacement detector numbers its events on from the update the
    // plant held (one fewer if the dead one's last event was lost in flight).
    let text = std::fs::read_to_string(run.dir().join("events.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let inc_col = header.iter().position(|c| *c == "detector_incarnation").unwrap();
    let rows: Vec<(u64, u64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[inc_col].parse().unwrap())
        })
        .collect();
    let last0 = rows.iter().filter(|r| r.1 == 0).map(|r| r.0).max().unwrap();
    let first1 = rows.iter().filter(|r| r.1 == 1).map(|r| r.0).min().unwrap();
    assert!(
        first1 == last0 + 1 || first1 == last0,
        "detector 0 ended at event {last0}, detector 1 began at {first1}"
    );
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

/// Runs with `--restart on-failure`, kills the first detector once
/// `before_kill` returns, and returns the report of the recovered run.
fn kill_the_detector_once(run: &Run, extra: &[&str], before_kill: impl FnOnce()) -> serde_json::Value {
    let mut args = vec!["--restart", "on-failure"];
    args.extend_from_slice(extra);
    let mut launcher = spawn_run(run, &args);
    let pid = child_pid(launcher.id(), "detector", run);
    before_kill();
    kill(pid, libc::SIGKILL);
    let status = wait_with_timeout(&mut launcher, Duration::from_secs(30));
    let r = run.report();
    assert!(status.success(), "recovered run: {status:?} {r:#}");
    assert_eq!(r["processes"]["detector"]["incarnations"], 2, "{r}");
    r
}

#[test]
fn a_killed_detector_keeps_its_histograms_up_to_its_last_store() {
    use etcosim_runtime::live::{Counter, LiveCounters};
    let run = Run::new("kh");
    let live0 = run.dir().join("detector-0.live");
    let r = kill_the_detector_once(&run, &["--duration", "6s"], || {
        // Kill it once it has stored its histograms at least twice.
        let stored = Instant::now() + Duration::from_secs(10);
        while LiveCounters::read(&live0).map_or(0, |s| s.histograms_cover()) == 0 {
            assert!(Instant::now() < stored, "the detector never stored its histograms");
            std::thread::sleep(Duration::from_millis(20));
        }
        std::thread::sleep(Duration::from_millis(1500));
    });
    // What the dead detector received after its last store is all that is
    // missing from the hop it measured; every other hop holds every message.
    let dead = LiveCounters::read(&live0).unwrap();
    let (received, covered) = (dead.get(Counter::StateReceived), dead.histograms_cover());
    assert!(covered > 0 && covered <= received, "covered {covered} of {received}");
    let stored_hop = dead.histograms().iter().find(|(n, _)| n == "plant_to_detector").map(|(_, h)| h.len());
    assert_eq!(stored_hop, Some(covered), "the stored hop holds exactly what it says it covers");
    // The last unflushed second: at most a second of states (1000 ticks/s) and a margin.
    assert!(received - covered <= 1200, "{} states after the last store", received - covered);
    let count = |hop: &str| r["latency_ns"][hop]["count"].as_u64().unwrap();
    let got = |channel: &str| r["messages"][channel]["received"].as_u64().unwrap();
    assert_eq!(count("plant_to_detector"), got("state") - (received - covered), "{r:#}");
    assert_eq!(count("detector_to_controller"), got("event"), "{r:#}");
    assert_eq!(count("controller_to_plant"), got("control"), "{r:#}");
    assert_eq!(count("loop"), got("control"), "{r:#}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn a_recorded_run_with_a_killed_detector_replays_bit_for_bit() {
    let run = Run::new("krec");
    kill_the_detector_once(&run, &["--duration", "5s", "--record"], || {
        std::thread::sleep(Duration::from_millis(1500))
    });
    let out = etcosim().arg("replay").arg(run.dir()).arg("--json").output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(0), "{v:#}");
    assert_eq!(v["incarnations"], 3, "two detectors and one controller: {v:#}");
    assert!(v["events"].as_u64().unwrap() > 2, "{v:#}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn sigint_to_the_launcher_stops_all_three_within_a_second() {
    let run = Run::new("si");
    let mut launcher = spawn_run(&run, &["--duration", "60s"]);
    for role in ["plant", "detector", "controller"] {
        child_pid(launcher.id(), role, &run);
    }
    std::thread::sleep(Duration::from_millis(300));
    kill(launcher.id(), libc::SIGINT);
    let sent = Instant::now();
    let status = wait_with_timeout(&mut launcher, Duration::from_secs(20));
    assert!(sent.elapsed() < Duration::from_secs(3), "took {:?}", sent.elapsed());
    assert_eq!(status.code(), Some(1));
    let r = run.report();
    assert!(r["error"].as_str().unwrap().contains("interrupted"), "{r}");
    // Reports complete: every process wrote its part.
    for role in ["plant", "detector", "controller"] {
        assert!(run.dir().join(format!("{role}-0.part")).exists(), "{role} wrote no part");
    }
    assert!(r["latency_ns"]["plant_to_detector"]["count"].as_u64().unwrap() > 100);
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn two_runs_at_the_same_time_do_not_interfere() {
    let a = Run::new("c1");
    let b = Run::new("c2");
    let mut pa = spawn_run(&a, &["--duration", "3s"]);
    let mut pb = etcosim()
        .args([
            "run",
            "example2-static",
            "--duration",
            "3s",
            "--no-plots",
            "--run-id",
            b.id.as_str(),
            "--out",
        ])
        .arg(b.dir())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let (sa, sb) = (
        wait_with_timeout(&mut pa, Duration::from_secs(60)),
        wait_with_timeout(&mut pb, Duration::from_secs(60)),
    );
    assert!(sa.success() && sb.success());
    for (run, scenario) in [(&a, "example1-static"), (&b, "example2-static")] {
        let r = run.report();
        assert_eq!(r["scenario"], scenario);
        assert_eq!(r["ticks"], 3000);
        for c in ["state", "event", "control"] {
            assert_eq!(r["messages"][c]["lost"], 0, "{scenario} {c}");
        }
        assert_eq!(r["messages"]["state"]["received"], 3000, "{scenario} got only its own states");
        assert!(run.leftovers().is_empty());
    }
}

#[test]
fn a_stale_run_left_by_a_crashed_launcher_is_cleaned_up_by_the_next_start() {
    let stale = Run::new("st");
    let mut launcher = spawn_run(&stale, &["--duration", "60s"]);
    let pids: Vec<u32> =
        ["plant", "detector", "controller"].iter().map(|r| child_pid(launcher.id(), r, &stale)).collect();
    // A crash of everything at once: no one gets to clean up.
    kill(launcher.id(), libc::SIGKILL);
    for p in &pids {
        kill(*p, libc::SIGKILL);
    }
    let _ = launcher.wait();
    // iceoryx2 sees a killed node as dead only ~0.5 s later, so nobody (not
    // even another test's launcher) can have cleaned these files up yet.
    assert!(!stale.leftovers().is_empty(), "the crash should have left files behind");
    std::thread::sleep(Duration::from_millis(800));
    let next = Run::new("nx");
    let out = next.etcosim(&["run", "example1-static", "--duration", "300ms"]);
    assert_success(&out, "the next run");
    let left = stale.leftovers();
    assert!(left.is_empty(), "the next start left the stale run's files: {left:?}");
}

#[test]
fn a_diverging_plant_stops_sim_with_a_report_up_to_that_tick() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = diverging_scenario(tmp.path());
    let out = etcosim()
        .arg("sim")
        .arg(&scenario)
        .args(["--no-plots", "--out"])
        .arg(tmp.path().join("sim"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("stopped being finite at tick"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let r = read_json(&tmp.path().join("sim/report.json"));
    assert_eq!(r["status"], "failed");
    let tick = r["diverged"]["tick"].as_u64().unwrap();
    // e^{500 t} overflows a double near t = 1.42 s.
    assert!((1300..1500).contains(&tick), "{tick}");
    assert_eq!(r["ticks"].as_u64(), Some(tick));
}

#[test]
fn a_diverging_plant_stops_a_process_run_with_a_report() {
    let run = Run::new("dv");
    std::fs::create_dir_all(run.dir()).unwrap();
    let scenario = diverging_scenario(run.dir().parent().unwrap());
    let out = run.etcosim(&["run", scenario.to_str().unwrap(), "--mode", "lockstep"]);
    assert_eq!(out.status.code(), Some(1));
    let r = run.report();
    assert_eq!(r["status"], "failed");
    assert!(r["error"].as_str().unwrap().contains("stopped being finite at tick"), "{r}");
    assert!(r["diverged"]["tick"].as_u64().unwrap() > 1000);
    assert!(run.leftovers().is_empty());
}

#[test]
fn bad_input_exits_2_with_one_line_and_starts_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("[plant]\nspeed = 3\n", "plant.speed = 3: expected nothing: unknown field"),
        ("[plant]\nk = \"fast\"\n", "plant.k = \"fast\": expected a number"),
        ("[rule]\nc = 1.5\n", "rule.c = 1.5: expected c in (0, 0.55)"),
        ("[timing]\nrate_hz = 0\n", "timing.rate_hz = 0.0: expected a rate in (0, 100000] Hz"),
        ("[rule]\nkind = \"discrete\"\ndelta_s = -1\n", "rule.delta_s = -1.0: expected Δ > 0 s"),
        ("[timing]\nduration_s = -5\n", "timing.duration_s = -5.0"),
        ("[rule]\nlambda = nan\n", "rule.lambda = nan: expected a finite number"),
        (
            "[plant]\nmodel = \"linear\"\nA = [[0, 1], [-2, 3]]\nB = [[0], [1]]\nK = [[1, -4]]\nx0 = [1, 0, 0]\n",
            "plant.x0 = [1.0, 0.0, 0.0]: expected 2 entries",
        ),
        ("[plant\n", "not valid TOML (line 1"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        for cmd in ["check", "sim", "run"] {
            let out_dir = tmp.path().join(format!("out{i}-{cmd}"));
            let mut c = etcosim();
            c.arg(cmd).arg(&path);
            if cmd != "check" {
                c.arg("--out").arg(&out_dir);
            }
            let out = c.output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {text:?}: {stderr}");
            assert_eq!(stderr.lines().count(), 1, "{cmd}: one line, got {stderr:?}");
            assert!(stderr.contains(expected), "{cmd} {text:?}: {stderr}");
            assert!(!out_dir.exists(), "{cmd}: nothing is started for bad input");
        }
    }
    let out = etcosim().args(["run", "--duration", "-3s"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = etcosim().args(["run", "--pin", "banana", "--out"]).arg(tmp.path().join("p")).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pin"));
}

#[test]
fn the_plant_binary_explains_how_to_start_the_three_by_hand() {
    let out = Command::new(env!("CARGO_BIN_EXE_etcosim")).args(["run", "--help"]).output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--duration", "--rate", "--mode", "--out", "--pin", "--rt-priority", "--wait", "--restart"] {
        assert!(help.contains(flag), "run --help lacks {flag}");
    }
}
