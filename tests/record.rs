//! Recording (`run --record`), `etcosim log` and `etcosim replay`: every
//! message is in the log, and the decisions replay bit for bit.

use crate::util::{Run, assert_success, etcosim};
use etcosim_runtime::recorder::{Direction, Recorder, Wire, read_run};
use serde_json::Value;
use std::collections::BTreeMap;

/// Rows of `etcosim log --csv`, counted by (role, direction, channel).
fn log_counts(run: &Run) -> BTreeMap<(String, String, String), u64> {
    let out = etcosim().arg("log").arg(run.dir()).arg("--csv").output().unwrap();
    assert_success(&out, "etcosim log --csv");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(etcosim::cmd::log::CSV_HEADER));
    let mut counts = BTreeMap::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), 12, "{l}");
        *counts.entry((f[1].to_string(), f[3].to_string(), f[4].to_string())).or_insert(0) += 1;
    }
    counts
}

fn replay_json(run: &Run, extra: &[&str]) -> (Option<i32>, Value) {
    let out = etcosim().arg("replay").arg(run.dir()).arg("--json").args(extra).output().unwrap();
    let v = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    (out.status.code(), v)
}

fn count(c: &BTreeMap<(String, String, String), u64>, role: &str, dir: &str, ch: &str) -> u64 {
    c.get(&(role.into(), dir.into(), ch.into())).copied().unwrap_or(0)
}

#[test]
fn a_recorded_run_logs_every_message_and_replays_bit_for_bit() {
    let run = Run::new("rec");
    let out = run.etcosim(&["run", "example1-static", "--duration", "3s", "--record"]);
    assert_success(&out, "run --record");
    let r = run.report();
    let c = log_counts(&run);
    let m = |ch: &str, k: &str| r["messages"][ch][k].as_u64().unwrap();
    assert_eq!(count(&c, "plant", "sent", "state"), m("state", "sent"), "{c:?}");
    assert_eq!(count(&c, "detector", "received", "state"), m("state", "received"), "{c:?}");
    assert_eq!(count(&c, "detector", "sent", "event"), m("event", "sent"), "{c:?}");
    assert_eq!(count(&c, "controller", "received", "event"), m("event", "received"), "{c:?}");
    assert_eq!(count(&c, "controller", "sent", "control"), m("control", "sent"), "{c:?}");
    assert_eq!(count(&c, "plant", "received", "control"), m("control", "received"), "{c:?}");
    assert!(m("event", "sent") > 1, "{r}");
    let (code, v) = replay_json(&run, &[]);
    assert_eq!(code, Some(0), "{v:#}");
    assert_eq!(v["agree"], true);
    assert_eq!(v["states"].as_u64(), Some(m("state", "received")), "{v:#}");
    assert_eq!(v["events"].as_u64(), Some(m("event", "sent")), "{v:#}");
    assert_eq!(v["updates"].as_u64(), Some(m("control", "sent")), "{v:#}");
    // A window compares fewer messages and still agrees.
    let (code, w) = replay_json(&run, &["--from", "1", "--to", "2"]);
    assert_eq!((code, &w["agree"]), (Some(0), &Value::Bool(true)), "{w:#}");
    assert!(w["events"].as_u64().unwrap() < v["events"].as_u64().unwrap(), "{w:#}");
    // The JSON lines of one channel carry the messages themselves.
    let out = etcosim().arg("log").arg(run.dir()).args(["--json", "--channel", "event"]).output().unwrap();
    assert_success(&out, "log --json");
    let lines: Vec<Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len() as u64, m("event", "sent") + m("event", "received"));
    assert!(lines.iter().all(|l| l["channel"] == "event" && l["message"]["Event"]["x"].is_array()));
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn a_recorded_lockstep_run_replays_its_verdicts() {
    let run = Run::new("recl");
    let out =
        run.etcosim(&["run", "example2-discrete", "--mode", "lockstep", "--duration", "2s", "--record"]);
    assert_success(&out, "lockstep run --record");
    let (code, v) = replay_json(&run, &[]);
    assert_eq!(code, Some(0), "{v:#}");
    let states = run.report()["messages"]["state"]["received"].as_u64().unwrap();
    assert_eq!(v["verdicts"].as_u64(), Some(states), "one verdict per state: {v:#}");
}

#[test]
fn a_changed_decision_is_the_first_difference_replay_prints() {
    let run = Run::new("recx");
    assert_success(&run.etcosim(&["run", "example1-static", "--duration", "2s", "--record"]), "run");
    // Rewrite the controller's recording with one bit of its second update flipped.
    let files = read_run(&run.dir()).unwrap();
    let ctl = files.iter().find(|f| f.header.role == "controller").unwrap();
    let mut w = Recorder::create(&run.dir(), "controller", 0, &ctl.header.run_id).unwrap();
    let mut updates = 0;
    for rec in &ctl.records {
        let mut m = rec.message;
        if let (Direction::Sent, Wire::Control(c)) = (rec.direction, &mut m) {
            updates += 1;
            if updates == 2 {
                c.u[0] = f64::from_bits(c.u[0].to_bits() ^ 1);
            }
        }
        w.push(rec.direction, rec.at_ns, m);
    }
    w.finish().unwrap();
    let out = etcosim().arg("replay").arg(run.dir()).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("first difference: controller (incarnation 0), control"), "{text}");
    assert!(text.contains("recorded: [") && text.contains("replayed: ["), "{text}");
    // Without a recording: one line naming the folder, exit 2.
    let empty = tempfile::tempdir().unwrap();
    std::fs::write(
        empty.path().join("scenario.toml"),
        etcosim_core::scenario::Scenario::load("example1-static").unwrap().to_toml(),
    )
    .unwrap();
    let out = etcosim().arg("replay").arg(empty.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no recording here (run with --record)"));
}

/// `etcosim replay --at-recorded-speed --json` on a run folder: exit code and verdict.
fn replay_live_json(run: &Run, extra: &[&str]) -> (Option<i32>, Value) {
    replay_json(run, &[&["--at-recorded-speed"], extra].concat())
}

/// The replay's shared memory: nothing of its run id may remain.
fn replay_leftovers(v: &Value) -> Vec<std::path::PathBuf> {
    let id = etcosim_ipc::RunId::new(v["replay_run_id"].as_str().expect("replay_run_id")).unwrap();
    let mut left = etcosim_ipc::cleanup::leftover_files(Some(&id));
    left.extend(etcosim_ipc::cleanup::run_nodes(&id).unwrap().into_iter().map(|n| n.name.into()));
    left
}

#[test]
fn a_realtime_recording_replayed_at_recorded_speed_agrees_and_shows_both_latencies() {
    let run = Run::new("recs");
    assert_success(&run.etcosim(&["run", "example1-static", "--duration", "1500ms", "--record"]), "run");
    let r = run.report();
    let m = |ch: &str, k: &str| r["messages"][ch][k].as_u64().unwrap();
    let (code, v) = replay_live_json(&run, &[]);
    assert_eq!(code, Some(0), "{v:#}");
    assert_eq!(v["agree"], true, "{v:#}");
    assert_eq!(v["states"].as_u64(), Some(m("state", "received")), "{v:#}");
    assert_eq!(v["events"].as_u64(), Some(m("event", "sent")), "{v:#}");
    assert_eq!(v["updates"].as_u64(), Some(m("control", "sent")), "{v:#}");
    assert!(m("event", "sent") > 1, "{r}");
    assert_eq!(v["schedule"]["states"].as_u64(), Some(m("state", "sent")), "{v:#}");
    assert_eq!((v["transport"].as_str(), v["wait"].as_str()), (Some("iceoryx2"), Some("block")), "{v:#}");
    // The recorded side's latency is the run's own (same stamps, same hops);
    // the replay's is measured on what the real processes did this time.
    let hops = v["latency_ns"].as_array().unwrap();
    assert_eq!(hops.len(), 4, "{v:#}");
    for h in hops {
        let name = h["hop"].as_str().unwrap();
        assert_eq!(h["recorded"]["count"], r["latency_ns"][name]["count"], "{name}: {v:#}");
        assert_eq!(h["recorded"]["p50"], r["latency_ns"][name]["p50"], "{name}: {v:#}");
        assert!(h["replayed"]["count"].as_u64().unwrap() > 0, "{name}: {v:#}");
        assert!(h["replayed"]["p50"].as_u64().unwrap() > 0, "{name}: {v:#}");
    }
    let dir = std::path::PathBuf::from(v["replay_dir"].as_str().unwrap());
    assert!(dir.starts_with(run.dir()) && dir.join("replay.json").exists(), "{v:#}");
    assert!(replay_leftovers(&v).is_empty(), "leftovers {:?}", replay_leftovers(&v));
    // Text: a window, the latency table beside the recorded run's, and the verdict.
    let out = etcosim()
        .arg("replay")
        .arg(run.dir())
        .args(["--at-recorded-speed", "--from", "0.2", "--to", "0.7"])
        .output()
        .unwrap();
    assert_success(&out, "replay --at-recorded-speed --from --to");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("replayed at recorded speed into the real detector and controller"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("loop ") && l.split_whitespace().count() == 5), "{text}");
    assert!(text.contains("all agree bit for bit"), "{text}");
    assert!(run.dir().join("replay-2").is_dir(), "each replay gets its own folder");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn a_corrupted_recording_is_refused_at_recorded_speed_as_in_process() {
    let run = Run::new("recc");
    assert_success(&run.etcosim(&["run", "example1-static", "--duration", "1s", "--record"]), "run");
    // One flipped byte in the middle of the detector's recording (a kill
    // only ever tears the last frame)...
    let path = run.dir().join("record/detector-0.rec");
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    // ...and a torn tail behind it, as a kill leaves: the first bad record is still the one named.
    bytes.truncate(bytes.len() - 3);
    std::fs::write(&path, &bytes).unwrap();
    let in_process = etcosim().arg("replay").arg(run.dir()).output().unwrap();
    let live = etcosim().arg("replay").arg(run.dir()).arg("--at-recorded-speed").output().unwrap();
    let err = String::from_utf8_lossy(&in_process.stderr).to_string();
    assert_eq!(in_process.status.code(), Some(2), "{err}");
    assert!(err.contains("detector-0.rec: record ") && err.contains("is corrupt"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!((live.status.code(), String::from_utf8_lossy(&live.stderr).to_string()), (Some(2), err));
    assert!(!run.dir().join("replay-1").exists(), "refused before any process started");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
    // No recording at all: one line, exit 2, as in-process.
    std::fs::remove_dir_all(run.dir().join("record")).unwrap();
    let out = etcosim().arg("replay").arg(run.dir()).arg("--at-recorded-speed").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no recording here (run with --record)") && err.lines().count() == 1, "{err}");
}

#[test]
fn a_process_that_dies_during_a_replay_at_recorded_speed_is_named_and_leaves_nothing() {
    use std::time::{Duration, Instant};
    let run = Run::new("recd");
    assert_success(&run.etcosim(&["run", "example1-static", "--duration", "3s", "--record"]), "run");
    let replay = etcosim()
        .arg("replay")
        .arg(run.dir())
        .arg("--at-recorded-speed")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The replay's detector, once its loop runs (its live counters exist).
    let launcher = replay.id();
    let deadline = Instant::now() + Duration::from_secs(20);
    let detector = loop {
        let children =
            std::fs::read_to_string(format!("/proc/{launcher}/task/{launcher}/children")).unwrap_or_default();
        let found = children.split_whitespace().find(|pid| {
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            cmd.split(|b| *b == 0).collect::<Vec<_>>().windows(2).any(|w| w == [&b"__role"[..], b"detector"])
        });
        if let Some(pid) = found.filter(|_| run.dir().join("replay-1/detector-0.live").exists()) {
            break pid.parse::<i32>().unwrap();
        }
        assert!(Instant::now() < deadline, "no running detector under the replay");
        std::thread::sleep(Duration::from_millis(20));
    };
    // SAFETY: a pid we found among the replay's children.
    unsafe {
        libc::kill(detector, libc::SIGKILL);
    }
    let out = replay.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let line = format!(
        "error: the detector process (pid {detector}) killed by signal 9 (SIGKILL) during the replay"
    );
    assert_eq!(err.trim_end(), line, "{err}");
    let id = etcosim_ipc::RunId::new(&format!("{}-replay-1", run.id)).unwrap();
    assert!(etcosim_ipc::cleanup::leftover_files(Some(&id)).is_empty(), "leftovers of {id}");
    assert!(etcosim_ipc::cleanup::run_nodes(&id).unwrap().is_empty(), "nodes of {id} remain");
}
