//! Many loops on one machine (`etcosim run --loops N`): every loop its own
//! run and report, one controller process serving them, totals that add up.

use crate::util::{Run, assert_success, etcosim, leading_columns, read_json};
use etcosim_ipc::RunId;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

/// A fleet run: the [`Run`] of the fleet, and the loops' shared memory removed on drop.
struct Fleet {
    run: Run,
    loops: usize,
}

impl Fleet {
    fn new(tag: &str, loops: usize) -> Self {
        Fleet { run: Run::new(tag), loops }
    }

    fn loop_id(&self, k: usize) -> RunId {
        RunId::new(&format!("{}-l{k}", self.run.id.as_str())).unwrap()
    }

    fn loop_dir(&self, k: usize) -> PathBuf {
        self.run.dir().join(format!("loop-{k}"))
    }

    fn loop_report(&self, k: usize) -> Value {
        read_json(&self.loop_dir(k).join("report.json"))
    }

    /// Shared-memory files of any loop (or of the fleet's own id) still there.
    fn leftovers(&self) -> Vec<PathBuf> {
        let mut v = self.run.leftovers();
        for k in 0..self.loops {
            v.extend(etcosim_ipc::cleanup::leftover_files(Some(&self.loop_id(k))));
        }
        v
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        for k in 0..self.loops {
            let _ = etcosim_ipc::cleanup::remove_run(&self.loop_id(k));
        }
    }
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

#[test]
fn a_realtime_fleet_of_three_has_events_in_every_loop_and_totals_that_add_up() {
    let f = Fleet::new("fl3", 3);
    let out = f.run.etcosim(&["run", "example1-static", "--loops", "3", "--duration", "2s"]);
    assert_success(&out, "fleet of 3");
    let top = f.run.report();
    assert_eq!(top["status"], "ok", "{top:#}");
    assert_eq!(top["setup"]["loops"], 3);
    assert_eq!(top["setup"]["phase"], "aligned");
    let loops = top["loops"].as_array().unwrap();
    assert_eq!(loops.len(), 3, "three loop parts");
    let reports: Vec<Value> = (0..3).map(|k| f.loop_report(k)).collect();
    let mut sums = [0u64; 9];
    let (mut ticks, mut events, mut overruns) = (0, 0, 0);
    for (k, r) in reports.iter().enumerate() {
        assert_eq!(r["status"], "ok", "loop {k}: {r:#}");
        assert_eq!(r["run_id"].as_str().unwrap(), f.loop_id(k).as_str());
        assert!(u(&r["events"]["count"]) > 0, "loop {k} has no events");
        for (i, ch) in ["state", "event", "control"].into_iter().enumerate() {
            let m = &r["messages"][ch];
            assert_eq!(u(&m["lost"]), 0, "loop {k} lost {ch} messages: {m}");
            sums[3 * i] += u(&m["sent"]);
            sums[3 * i + 1] += u(&m["received"]);
            sums[3 * i + 2] += u(&m["lost"]);
        }
        assert_eq!(r["sequence_gaps"], serde_json::json!({"state": 0, "event": 0, "control": 0}), "loop {k}");
        ticks += u(&r["ticks"]);
        events += u(&r["events"]["count"]);
        overruns += u(&r["overruns"]);
        assert_eq!(loops[k]["events"], r["events"]["count"]);
        // One controller process served all three: the same pid in every loop.
        assert_eq!(r["processes"]["controller"]["pids"], reports[0]["processes"]["controller"]["pids"]);
        assert_ne!(r["processes"]["plant"]["pids"], reports[(k + 1) % 3]["processes"]["plant"]["pids"]);
    }
    let fleet = &top["fleet"];
    for (i, ch) in ["state", "event", "control"].into_iter().enumerate() {
        let m = &fleet["messages"][ch];
        assert_eq!([u(&m["sent"]), u(&m["received"]), u(&m["lost"])], sums[3 * i..3 * i + 3], "{ch}");
        assert!(fleet["messages_per_s"][ch].as_f64().unwrap() > 0.0, "{ch}");
    }
    assert_eq!(u(&fleet["ticks"]), ticks);
    assert_eq!(ticks, 3 * 2000, "every plant ticked its 2 s at 1 kHz");
    assert_eq!(u(&fleet["events"]), events);
    assert_eq!(u(&fleet["overruns"]), overruns);
    assert_eq!(u(&fleet["lost"]), 0);
    // The merged loop latency counts every loop's samples.
    let loop_samples: u64 = reports.iter().map(|r| u(&r["latency_ns"]["loop"]["count"])).sum();
    assert_eq!(u(&fleet["loop_latency_ns"]["count"]), loop_samples);
    assert!(loop_samples > 0);
    // Every event the controller took was counted in a drain.
    let q = &fleet["controller_queue_depth"];
    assert!(u(&q["drains"]) > 0 && u(&q["drains"]) <= events && u(&q["max"]) >= 1, "{q}");
    assert!(fleet["cpu"]["controller_s"].as_f64().unwrap() > 0.0, "{fleet}");
    assert!(u(&fleet["loops_met_ideal"]) <= 3);
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}

/// Every loop of a lockstep fleet computes exactly what `etcosim sim` computes.
#[test]
fn a_lockstep_fleet_equals_independent_sim_runs_bit_for_bit() {
    let f = Fleet::new("fls", 3);
    let out =
        f.run.etcosim(&["run", "example1-static", "--loops", "3", "--mode", "lockstep", "--duration", "10s"]);
    assert_success(&out, "lockstep fleet");
    let sim = tempfile::tempdir().unwrap();
    let out = etcosim()
        .args(["sim", "example1-static", "--duration", "10s", "--no-plots", "--out"])
        .arg(sim.path())
        .output()
        .unwrap();
    assert_success(&out, "sim");
    let cols = 3 + 1 + 1;
    let want = leading_columns(&sim.path().join("events.csv"), cols);
    assert!(want.len() > 2, "sim produced only {} lines", want.len());
    for k in 0..3 {
        let got = leading_columns(&f.loop_dir(k).join("events.csv"), cols);
        assert_eq!(got, want, "loop {k}'s events.csv differs from sim's");
        let r = f.loop_report(k);
        assert_eq!(r["mode"], "lockstep");
        assert_eq!(r["events"]["count"], r["ideal"]["events"]["count"], "loop {k}");
    }
    let top = f.run.report();
    assert_eq!(u(&top["fleet"]["loops_met_ideal"]), 3, "{top:#}");
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}

/// The pid of the plant of loop `k`, once it ticks.
fn plant_pid(launcher: u32, f: &Fleet, k: usize) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(20);
    let id = f.loop_id(k);
    loop {
        for (pid, args) in crate::util::launcher_children(launcher) {
            let plant = args.windows(2).any(|w| w[0] == "__role" && w[1] == "plant");
            let ours = args.windows(2).any(|w| w[0] == "--run-id" && w[1] == id.as_str());
            let ticks = etcosim_runtime::live::LiveCounters::read(&f.loop_dir(k).join("plant-0.live"))
                .map_or(0, |s| s.get(etcosim_runtime::live::Counter::Ticks));
            if plant && ours && ticks > 100 {
                return pid.parse().unwrap();
            }
        }
        assert!(Instant::now() < deadline, "no ticking plant of loop {k} under launcher {launcher}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_plant_of_a_fleet_is_restarted_alone_and_nothing_leaks() {
    let f = Fleet::new("flk", 3);
    let mut launcher = etcosim()
        .args(["run", "example1-static", "--loops", "3", "--duration", "5s", "--restart", "on-failure"])
        .args(["--no-plots", "--run-id", f.run.id.as_str(), "--out"])
        .arg(f.run.dir())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("etcosim run starts");
    // Kill the launcher whatever happens below.
    struct Reap<'a>(&'a mut std::process::Child);
    impl Drop for Reap<'_> {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let reap = Reap(&mut launcher);
    let pid = plant_pid(reap.0.id(), &f, 1);
    // SAFETY: sending SIGKILL to a pid we found among our launcher's children.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGKILL);
    }
    let deadline = Instant::now() + Duration::from_secs(10);
    while !f.loop_dir(1).join("plant-1.live").exists() {
        assert!(Instant::now() < deadline, "the plant of loop 1 was not restarted");
        std::thread::sleep(Duration::from_millis(20));
    }
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = reap.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "fleet still running after 30 s");
        std::thread::sleep(Duration::from_millis(20));
    };
    let top = f.run.report();
    assert!(status.success(), "{status:?} {top:#}");
    assert_eq!(top["status"], "ok", "{top:#}");
    for k in 0..3 {
        let r = f.loop_report(k);
        assert_eq!(r["status"], "ok", "loop {k}: {r:#}");
        assert_eq!(u(&r["ticks"]), 5000, "loop {k}");
        let incarnations = |role: &str| u(&r["processes"][role]["incarnations"]);
        if k == 1 {
            let gaps = r["gaps"].as_array().unwrap();
            assert_eq!(gaps.len(), 1, "{gaps:?}");
            assert_eq!(gaps[0]["process"], "plant");
            assert_eq!(gaps[0]["recovered"], true, "{gaps:?}");
            assert_eq!(incarnations("plant"), 2);
        } else {
            assert!(r["gaps"].is_null(), "loop {k} had a gap: {}", r["gaps"]);
            assert_eq!(incarnations("plant"), 1, "loop {k}");
        }
        assert_eq!(incarnations("detector"), 1, "loop {k}: only the killed plant restarts");
        assert_eq!(incarnations("controller"), 1, "loop {k}: only the killed plant restarts");
    }
    assert!(top["leftover_files"].as_array().unwrap().is_empty(), "{}", top["leftover_files"]);
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}

#[test]
fn loops_out_of_range_is_one_line_naming_the_flag_and_starts_nothing() {
    for bad in ["0", "65"] {
        let f = Fleet::new("flb", 0);
        let out = f.run.etcosim(&["run", "--loops", bad]);
        assert_eq!(out.status.code(), Some(2), "--loops {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("--loops") && err.contains("1..=64"), "{err}");
        assert!(!f.run.dir().join("report.json").exists());
    }
}

/// A `[fleet]` file in a folder of its own (beside the scenario files it names).
fn fleet_file(text: &str, others: &[(&str, &str)]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for (name, body) in others {
        std::fs::write(dir.path().join(name), body).unwrap();
    }
    let path = dir.path().join("fleet.toml");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Each loop of a lockstep mixed fleet computes what `etcosim sim` computes for its own scenario.
#[test]
fn a_lockstep_mixed_fleet_equals_each_scenarios_sim_bit_for_bit() {
    let names = ["example1-static", "example2-static", "example3-static"];
    let (_keep, file) = fleet_file(
        "name = \"mixed\"\n[fleet]\nloops = [\"example1-static\", \"example2-static\", \"example3-static\"]\n",
        &[],
    );
    let f = Fleet::new("flm", 3);
    let out = f.run.etcosim(&["run", file.to_str().unwrap(), "--mode", "lockstep", "--duration", "5s"]);
    assert_success(&out, "lockstep mixed fleet");
    let top = f.run.report();
    assert_eq!(top["scenario"], "mixed", "{top:#}");
    assert_eq!(top["setup"]["loops"], 3);
    assert!(f.run.dir().join("fleet.toml").exists());
    let cols = 3 + 1 + 1;
    let mut counts = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let sim = tempfile::tempdir().unwrap();
        let out = etcosim()
            .args(["sim", name, "--duration", "5s", "--no-plots", "--out"])
            .arg(sim.path())
            .output()
            .unwrap();
        assert_success(&out, name);
        let want = leading_columns(&sim.path().join("events.csv"), cols);
        assert!(want.len() > 2, "{name}: sim produced only {} lines", want.len());
        let got = leading_columns(&f.loop_dir(k).join("events.csv"), cols);
        assert_eq!(got, want, "loop {k}'s events.csv differs from sim {name}'s");
        assert_eq!(top["loops"][k]["scenario"], *name, "loop {k}");
        assert_eq!(f.loop_report(k)["scenario"], *name, "loop {k}");
        counts.push(got.len());
    }
    // The three plants really differ (else the test could not tell loops apart).
    assert!(counts[0] != counts[2] || counts[1] != counts[2], "{counts:?}");
    assert_eq!(u(&top["fleet"]["loops_met_ideal"]), 3, "{top:#}");
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}

#[test]
fn a_realtime_mixed_fleet_runs_each_loop_its_scenario_and_loses_nothing() {
    let (_keep, file) = fleet_file(
        "[fleet]\nloops = [\"example1-static\", \"example2-relative\"]\nphase = \"spread\"\n",
        &[],
    );
    let f = Fleet::new("flr", 2);
    let out = f.run.etcosim(&["run", file.to_str().unwrap(), "--duration", "2s"]);
    assert_success(&out, "realtime mixed fleet");
    let top = f.run.report();
    assert_eq!(top["status"], "ok", "{top:#}");
    assert_eq!(top["scenario"], "fleet", "the file's stem names the fleet: {top:#}");
    assert_eq!(top["rule"], "mixed");
    assert_eq!(top["setup"]["phase"], "spread", "the file's phase");
    for (k, (name, rule)) in
        [("example1-static", "static"), ("example2-relative", "relative")].iter().enumerate()
    {
        let r = f.loop_report(k);
        assert_eq!(r["status"], "ok", "loop {k}: {r:#}");
        assert_eq!((r["scenario"].as_str(), r["rule"].as_str()), (Some(*name), Some(*rule)), "loop {k}");
        assert_eq!((&top["loops"][k]["scenario"], &top["loops"][k]["rule"]), (&r["scenario"], &r["rule"]));
        assert_eq!(u(&r["ticks"]), 2000, "loop {k}");
        assert!(u(&r["events"]["count"]) > 0, "loop {k} has no events");
        for ch in ["state", "event", "control"] {
            assert_eq!(u(&r["messages"][ch]["lost"]), 0, "loop {k} lost {ch} messages");
        }
    }
    assert_eq!(u(&top["fleet"]["lost"]), 0);
    assert!(top["leftover_files"].as_array().unwrap().is_empty(), "{}", top["leftover_files"]);
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}

#[test]
fn bad_fleet_files_are_one_line_exit_2_and_start_nothing() {
    let cases: [(&str, &[&str], &str); 6] = [
        ("[fleet]\nloops = []\n", &[], "fleet.loops = []: expected 1 to 64 scenarios"),
        (
            "[fleet]\nloops = [\"example1-static\", \"nope\"]\n",
            &[],
            "fleet.loops[1] = \"nope\": expected a built-in",
        ),
        ("[fleet]\nloops = [\"example1-static\", \"inner.toml\"]\n", &[], "fleets do not nest"),
        ("[fleet]\nloops = [\"example1-static\", \"slow.toml\"]\n", &[], "like fleet.loops[0], not 500.0 Hz"),
        ("[fleet]\nloops = [\"example1-static\"]\nphase = \"x\"\n", &[], "fleet.phase = \"x\""),
        (
            "[fleet]\nloops = [\"example1-static\"]\n",
            &["--loops", "3"],
            "--loops: 3 is not allowed with a [fleet] file",
        ),
    ];
    let others = [
        ("inner.toml", "[fleet]\nloops = [\"example1-static\"]\n"),
        ("slow.toml", "[timing]\nrate_hz = 500\n"),
    ];
    for (text, extra, want) in cases {
        let (_keep, file) = fleet_file(text, &others);
        let f = Fleet::new("flx", 3);
        let mut args = vec!["run", file.to_str().unwrap()];
        args.extend(extra);
        let out = f.run.etcosim(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{text}: {err}");
        assert!(err.contains(want), "{text}: {err}");
        assert!(!f.run.dir().exists(), "{text}: the run folder was made");
        assert!(f.leftovers().is_empty(), "{text}: leftovers {:?}", f.leftovers());
    }
}

/// A fleet blocks by default: N loops polling would share the two cores
/// (one loop alone polls, `tests/defaults.rs`); a fleet's SCHED_FIFO is
/// `auto` as for one loop, and blocking processes cannot starve the machine.
#[test]
fn a_fleet_with_the_defaults_blocks() {
    let f = Fleet::new("fdef", 2);
    let out = f.run.etcosim_with_defaults(&["run", "example1-static", "--loops", "2", "--duration", "1s"]);
    assert_success(&out, "a fleet with the defaults");
    let top = f.run.report();
    assert_eq!(top["setup"]["launcher"]["wait"], "block", "{:#}", top["setup"]);
    for k in 0..2 {
        let r = f.loop_report(k);
        assert_eq!(r["status"], "ok", "loop {k}: {r:#}");
        assert_eq!(r["setup"]["wait"], "block", "loop {k}");
        assert!(r["processes"]["detector"].get("poll").is_none(), "loop {k} polled");
    }
    assert!(f.leftovers().is_empty(), "leftovers {:?}", f.leftovers());
}
