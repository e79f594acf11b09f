//! The loop over Zenoh on loopback: `etcosim run --transport zenoh` loses
//! nothing in realtime and equals `sim` bit for bit in lockstep; the role
//! commands started by hand with their own endpoints make one report; a
//! peer that does not answer, and bad endpoint flags, are one-line errors.

use crate::util::{Run, assert_success, etcosim, leading_columns};

/// A free loopback TCP port (bound and released; the kernel does not hand it out again at once).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// Asserts that every channel of a report lost nothing and the loop closed on every event.
fn assert_nothing_lost(r: &serde_json::Value, ticks: u64) {
    assert_eq!(r["status"], "ok", "{r:#}");
    assert_eq!(r["ticks"], ticks);
    for channel in ["state", "event", "control"] {
        let m = &r["messages"][channel];
        assert_eq!(m["lost"], 0, "{channel} lost messages over zenoh: {m}");
        assert!(m["sent"].as_u64().unwrap() > 0, "nothing sent on {channel}");
    }
    assert_eq!(r["messages"]["state"]["sent"], ticks);
    let events = r["events"]["count"].as_u64().unwrap();
    assert!(events >= 2, "only {events} events");
    assert_eq!(r["latency_ns"]["plant_to_detector"]["count"].as_u64(), Some(ticks), "every state arrived");
    assert_eq!(r["latency_ns"]["loop"]["count"].as_u64(), Some(events), "every event answered");
}

/// Realtime at 1 kHz over loopback TCP: nothing lost, with the whole suite
/// running beside it (publishers block on a full link queue rather than
/// drop, see `etcosim_ipc::transport::zenoh`).
#[test]
fn a_realtime_run_over_zenoh_loses_nothing() {
    let run = Run::new("zrt");
    let out = run.etcosim(&["run", "example1-static", "--duration", "3s", "--transport", "zenoh"]);
    assert_success(&out, "realtime run over zenoh");
    let r = run.report();
    assert_eq!(r["setup"]["transport"], "zenoh");
    assert_nothing_lost(&r, 3000);
    assert_eq!(r["clock"], "shared", "three processes of one kernel");
    assert!(r["clock_offsets"]["plant_to_detector"]["uncertainty_ns"].as_u64().unwrap() > 0);
    let p50 = r["latency_ns"]["loop"]["p50"].as_u64().unwrap();
    assert!((1_000..1_000_000_000).contains(&p50), "loop p50 {p50} ns");
    eprintln!(
        "zenoh loop p50 {:.1} µs, p99 {:.1} µs",
        p50 as f64 / 1e3,
        r["latency_ns"]["loop"]["p99"].as_f64().unwrap() / 1e3
    );
}

/// Lockstep over Zenoh computes what `sim` computes, bit for bit (the
/// processes are the same code over another transport).
#[test]
fn lockstep_over_zenoh_equals_sim() {
    let scenario = "example2-static";
    let run = Run::new("zls");
    let out =
        run.etcosim(&["run", scenario, "--mode", "lockstep", "--duration", "5s", "--transport", "zenoh"]);
    assert_success(&out, "lockstep run over zenoh");
    let sim = tempfile::tempdir().unwrap();
    let out = etcosim()
        .args(["sim", scenario, "--duration", "5s", "--no-plots", "--out"])
        .arg(sim.path())
        .output()
        .unwrap();
    assert_success(&out, "sim");
    let cols = 3 + 2 + 1;
    let a = leading_columns(&run.dir().join("events.csv"), cols);
    let b = leading_columns(&sim.path().join("events.csv"), cols);
    assert!(b.len() > 2, "sim produced only {} lines", b.len());
    assert_eq!(a, b, "lockstep over zenoh differs from sim");
    assert_eq!(run.report()["setup"]["transport"], "zenoh");
}

/// Each role started by hand with its own endpoints and its own folder, as
/// on three hosts: the plant listens, the detector listens and connects to
/// the plant, the controller connects to both; the detector and the
/// controller send their parts to the plant, which writes the one report.
#[test]
fn roles_started_by_hand_with_their_endpoints_make_one_report() {
    let run = Run::new("zbh");
    let dir = run.dir();
    let elsewhere = |role: &str| dir.parent().unwrap().join(format!("{role}-host"));
    let (plant, detector) =
        (format!("tcp/127.0.0.1:{}", free_port()), format!("tcp/127.0.0.1:{}", free_port()));
    let endpoints: [(&str, Vec<&str>); 3] = [
        ("controller", vec!["--zenoh-connect", &plant, "--zenoh-connect", &detector]),
        ("detector", vec!["--zenoh-listen", &detector, "--zenoh-connect", &plant]),
        ("plant", vec!["--zenoh-listen", &plant]),
    ];
    let mut children: Vec<_> = endpoints
        .iter()
        .map(|(role, flags)| {
            let out = if *role == "plant" { dir.clone() } else { elsewhere(role) };
            let child = etcosim()
                .args(["__role", role, "--scenario", "example1-static", "--duration", "1s"])
                .args(["--transport", "zenoh", "--run-id", run.id.as_str(), "--out"])
                .arg(&out)
                .args(flags)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            (role, KillOnDrop(Some(child)))
        })
        .collect();
    for (role, c) in &mut children {
        let out = c.0.take().unwrap().wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{role}: {err}");
        assert!(!err.contains("report part"), "{role} did not hand its part over: {err}");
    }
    // The plant's folder has every part and the report, without `etcosim report`.
    for part in ["plant-0.part", "detector-0.part", "controller-0.part"] {
        assert!(dir.join(part).exists(), "{part} is not in the plant's folder");
    }
    let r = run.report();
    assert_eq!(r["run_id"], run.id.as_str());
    assert_nothing_lost(&r, 1000);
    for role in ["detector", "controller"] {
        assert!(r["processes"][role]["cpu_s"].as_f64().is_some(), "no {role} in the report: {r:#}");
        // Each role kept its own copy too.
        assert!(elsewhere(role).join(format!("{role}-0.part")).exists());
        assert!(!elsewhere(role).join("report.json").exists());
    }
    // One host: each hop timed its sender's clock and found it to be its own.
    assert_eq!(r["clock"], "shared");
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant"] {
        let c = &r["clock_offsets"][hop];
        let (offset, uncertainty) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_u64().unwrap());
        assert!(offset.unsigned_abs() <= uncertainty && c["corrected"] == false, "{hop}: {c}");
        assert!(c["round_trips"].as_u64() == Some(8) && c["same_boot"] == true, "{hop}: {c}");
    }
    // Merging again by hand gives the same report (the command still works).
    let out = etcosim().args(["report", "--no-plots"]).arg(&dir).output().unwrap();
    assert_success(&out, "report");
    assert_eq!(run.report()["messages"], r["messages"]);
}

/// Kills a child that was not waited for (a failing test leaves no process behind).
struct KillOnDrop(Option<std::process::Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A role whose peer never answers ends with one line naming the endpoint, exit 1.
#[test]
fn a_peer_that_does_not_answer_is_one_line_naming_it() {
    let run = Run::new("znp");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = etcosim()
        .args(["__role", "detector", "--transport", "zenoh", "--zenoh-connect", &endpoint])
        .args(["--connect-timeout", "400ms", "--run-id", run.id.as_str(), "--out"])
        .arg(run.dir())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains(&format!("no peer answered at {endpoint} within")), "{err}");
}

/// Bad Zenoh flags: exit 2, one line naming the flag and what is allowed, nothing started.
#[test]
fn bad_zenoh_flags_are_one_line_naming_the_flag() {
    let run = Run::new("zbad");
    let cases: [(&[&str], &str); 5] = [
        (
            &["--transport", "zenoh", "--zenoh-connect", "127.0.0.1:7447"],
            "--zenoh-connect: invalid Zenoh endpoint \"127.0.0.1:7447\": it has no protocol (expected tcp/<host>:<port>",
        ),
        (
            &["--transport", "zenoh", "--zenoh-listen", "tcp/127.0.0.1:x"],
            "--zenoh-listen: invalid Zenoh endpoint",
        ),
        (
            &["--transport", "uds", "--zenoh-connect", "tcp/127.0.0.1:7447"],
            "--zenoh-connect needs --transport zenoh",
        ),
        (
            &["--transport", "zenoh", "--zenoh-config", "/nonexistent.json5"],
            "--zenoh-config: /nonexistent.json5",
        ),
        (
            &["--transport", "zenoh", "--zenoh-listen", "tcp/127.0.0.1:7447"],
            "--zenoh-listen: `etcosim run` joins its three processes over loopback itself",
        ),
    ];
    for (flags, want) in cases {
        let out = run.etcosim(&[&["run", "--duration", "1s"][..], flags].concat());
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{flags:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{flags:?}: {err}");
    }
    assert!(!run.dir().join("report.json").exists());
}
