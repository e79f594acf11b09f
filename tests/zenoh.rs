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

/// How a role started by hand is wrapped: `None` runs the binary itself,
/// `Some(prefix)` runs `prefix… etcosim …` (as `unshare` does).
type Wrap = fn(&str) -> Option<Vec<String>>;

/// The folder of `role`'s host in a run by hand: the run's own for the
/// plant, a sibling in the run's temporary folder for the others.
fn host_dir(run: &Run, role: &str) -> std::path::PathBuf {
    if role == "plant" { run.dir() } else { run.dir().parent().unwrap().join(format!("{role}-host")) }
}

/// The endpoints of a run by hand: where the plant and the detector listen.
struct Endpoints {
    plant: String,
    detector: String,
}

impl Endpoints {
    /// Two free loopback ports.
    fn new() -> Self {
        Endpoints {
            plant: format!("tcp/127.0.0.1:{}", free_port()),
            detector: format!("tcp/127.0.0.1:{}", free_port()),
        }
    }

    /// `role`'s own flags: the plant listens, the detector listens and
    /// connects to the plant, the controller connects to both.
    fn flags(&self, role: &str) -> Vec<&str> {
        match role {
            "plant" => vec!["--zenoh-listen", &self.plant],
            "detector" => vec!["--zenoh-listen", &self.detector, "--zenoh-connect", &self.plant],
            _ => vec!["--zenoh-connect", &self.plant, "--zenoh-connect", &self.detector],
        }
    }
}

/// One role of a run by hand, as on its own host: its endpoints, its own
/// folder, wrapped by `wrap`, with `extra` flags.
fn by_hand(run: &Run, role: &str, seconds: u32, at: &Endpoints, wrap: Wrap, extra: &[&str]) -> KillOnDrop {
    let mut cmd = match wrap(role) {
        None => etcosim(),
        Some(prefix) => {
            let mut c = std::process::Command::new(&prefix[0]);
            c.args(&prefix[1..]).arg(env!("CARGO_BIN_EXE_etcosim"));
            c.env("ETCOSIM_WAIT", "block").env("ETCOSIM_RT_PRIORITY", "off").env("ETCOSIM_IDLE_POLL", "off");
            c
        }
    };
    let child = cmd
        .args(["__role", role, "--scenario", "example1-static", "--duration", &format!("{seconds}s")])
        .args(["--transport", "zenoh", "--run-id", run.id.as_str(), "--out"])
        .arg(host_dir(run, role))
        .args(at.flags(role))
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    KillOnDrop(Some(child))
}

/// Starts the three roles by hand ([`by_hand`]); the children come back in
/// the order controller, detector, plant.
fn start_by_hand(run: &Run, seconds: u32, wrap: Wrap, extra: &[&str]) -> Vec<(&'static str, KillOnDrop)> {
    start_at(run, seconds, &Endpoints::new(), wrap, extra)
}

/// [`start_by_hand`] at the endpoints `at`.
fn start_at(
    run: &Run,
    seconds: u32,
    at: &Endpoints,
    wrap: Wrap,
    extra: &[&str],
) -> Vec<(&'static str, KillOnDrop)> {
    ["controller", "detector", "plant"]
        .map(|role| (role, by_hand(run, role, seconds, at, wrap, extra)))
        .into()
}

/// [`start_by_hand`], then waits for each role, asserts each succeeded and
/// handed its part over, and returns the plant's report.
fn run_by_hand(run: &Run, seconds: u32, wrap: Wrap) -> serde_json::Value {
    let mut children = start_by_hand(run, seconds, wrap, &[]);
    for (role, c) in &mut children {
        let out = c.0.take().unwrap().wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{role}: {err}");
        assert!(!err.contains("report part"), "{role} did not hand its part over: {err}");
    }
    // The plant's folder has every part and the report, without `etcosim report`.
    for part in ["plant-0.part", "detector-0.part", "controller-0.part"] {
        assert!(run.dir().join(part).exists(), "{part} is not in the plant's folder");
    }
    let r = run.report();
    assert_eq!(r["run_id"], run.id.as_str());
    assert_nothing_lost(&r, u64::from(seconds) * 1000);
    for role in ["detector", "controller"] {
        assert!(r["processes"][role]["cpu_s"].as_f64().is_some(), "no {role} in the report: {r:#}");
        // Each role kept its own copy too.
        assert!(host_dir(run, role).join(format!("{role}-0.part")).exists());
        assert!(!host_dir(run, role).join("report.json").exists());
    }
    r
}

/// Each role started by hand with its own endpoints and its own folder, as
/// on three hosts: the detector and the controller send their parts to the
/// plant, which writes the one report; one host's clock is found shared.
#[test]
fn roles_started_by_hand_with_their_endpoints_make_one_report() {
    let run = Run::new("zbh");
    let r = run_by_hand(&run, 1, |_| None);
    // One host: each hop timed its sender's clock and found it to be its own.
    assert_eq!(r["clock"], "shared");
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant"] {
        let c = &r["clock_offsets"][hop];
        let (offset, uncertainty) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_u64().unwrap());
        assert!(offset.unsigned_abs() <= uncertainty && c["corrected"] == false, "{hop}: {c}");
        assert!(c["round_trips"].as_u64() == Some(8) && c["same_boot"] == true, "{hop}: {c}");
    }
    // Merging again by hand gives the same report (the command still works).
    let out = etcosim().args(["report", "--no-plots"]).arg(run.dir()).output().unwrap();
    assert_success(&out, "report");
    assert_eq!(run.report()["messages"], r["messages"]);
}

/// Waits until `role`'s first incarnation is in its loop (its live file
/// exists), at most 60 s.
fn wait_in_loop(run: &Run, role: &str) {
    let live = host_dir(run, role).join(format!("{role}-0.live"));
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !live.exists() {
        assert!(std::time::Instant::now() < deadline, "the {role} never started its loop");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
}

/// Sends SIGTERM to `child` and collects its output (killed after 30 s).
fn terminate(child: &mut KillOnDrop) -> std::process::Output {
    let pid = child.0.as_ref().expect("not waited for yet").id();
    // SAFETY: kill has no memory preconditions; the pid is our own child's, not yet reaped.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) };
    wait_until(child, std::time::Instant::now() + std::time::Duration::from_secs(30))
}

/// The plant's host gone before the end (killed): the detector and the
/// controller, stopped, cannot hand their parts over, and each says so in
/// one line naming the files it keeps, which are in its own folder.
#[test]
fn a_role_that_cannot_send_its_part_keeps_it_and_says_so() {
    let run = Run::new("zns");
    let mut children = start_by_hand(&run, 60, |_| None, &["--connect-timeout", "3s"]);
    wait_in_loop(&run, "controller");
    let plant = &mut children[2].1;
    let mut p = plant.0.take().unwrap();
    p.kill().unwrap();
    p.wait().unwrap();
    for (role, child) in &mut children[..2] {
        let out = terminate(child);
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("could not send its report part")).collect();
        assert_eq!(lines.len(), 1, "{role}: {err}");
        let part = format!("{role}-0.part");
        assert!(
            lines[0].starts_with(&format!("warning: {role}: could not send its report part to the plant ("))
        );
        assert!(
            lines[0].contains(&format!("it stays in {}", host_dir(&run, role).display())),
            "{}",
            lines[0]
        );
        assert!(lines[0].contains(&part), "the line names the part: {}", lines[0]);
        let bytes = std::fs::metadata(host_dir(&run, role).join(&part)).map(|m| m.len());
        assert!(bytes.as_ref().is_ok_and(|n| *n > 0), "{role}: its part is not on its disk: {bytes:?}");
    }
    assert!(!run.dir().join("report.json").exists(), "a report from a killed plant");
}

/// The controller killed mid-run: the plant ends its run, waits for the
/// parts its peers hand over, and names in one line the one that did not
/// come and how to add it by hand; the detector's part did arrive.
#[test]
fn a_part_that_never_comes_is_named_by_the_plant() {
    let run = Run::new("znm");
    let mut children = start_by_hand(&run, 3, |_| None, &["--connect-timeout", "3s"]);
    wait_in_loop(&run, "controller");
    let mut c = children[0].1.0.take().unwrap();
    c.kill().unwrap();
    c.wait().unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let plant = wait_until(&mut children[2].1, deadline);
    let err = String::from_utf8_lossy(&plant.stderr);
    let missing: Vec<&str> = err.lines().filter(|l| l.contains("no report part from")).collect();
    let dir = run.dir().display().to_string();
    assert_eq!(missing.len(), 1, "{err}");
    assert!(
        missing[0].starts_with("warning: plant: no report part from the controller within 3.0 s: copy its controller-<n>.part into ")
            && missing[0].ends_with(&format!("and run `etcosim report {dir}`")),
        "{}",
        missing[0]
    );
    assert!(run.dir().join("detector-0.part").exists(), "the detector's part did not arrive: {err}");
    assert!(!run.dir().join("controller-0.part").exists());
    let detector = wait_until(&mut children[1].1, deadline);
    let err = String::from_utf8_lossy(&detector.stderr);
    assert!(!err.contains("could not send its report part"), "{err}");
}

/// Waits for `child` at most until `deadline`, then kills it; its output either way.
fn wait_until(child: &mut KillOnDrop, deadline: std::time::Instant) -> std::process::Output {
    let mut c = child.0.take().expect("waited once");
    while std::time::Instant::now() < deadline {
        if c.try_wait().ok().flatten().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = c.kill();
    c.wait_with_output().unwrap()
}

/// Seconds each role's CLOCK_MONOTONIC is moved by in the test of three
/// clocks: the plant keeps the host's, the others run in time namespaces.
fn clock_ahead_s(role: &str) -> i64 {
    match role {
        "detector" => 1000,
        "controller" => 3000,
        _ => 0,
    }
}

/// Whether this test may make time namespaces (root and `unshare --time`), or why not.
fn time_namespaces() -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("not root (a time namespace needs CAP_SYS_ADMIN)".into());
    }
    let probe =
        std::process::Command::new("unshare").args(["--time", "--fork", "--monotonic", "1", "true"]).output();
    match probe {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("`unshare --time` failed: {}", String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("no `unshare`: {e}")),
    }
}

/// Runs `role` in a time namespace of its own, [`clock_ahead_s`] ahead (the plant in none).
fn in_time_namespace(role: &str) -> Option<Vec<String>> {
    let ahead = clock_ahead_s(role);
    (ahead != 0).then(|| {
        ["unshare", "--time", "--fork", "--monotonic", &ahead.to_string()].map(String::from).to_vec()
    })
}

/// Three clocks, for real: the detector and the controller run in Linux
/// time namespaces (`unshare --time --monotonic`, root only; skipped
/// saying why elsewhere) whose CLOCK_MONOTONIC is 1000 s and 3000 s ahead of
/// the plant's, as on three hosts booted at different times. Each hop's
/// receiver finds its sender's offset within the uncertainty it claims, the
/// report says `clock: "estimated"`, and the corrected one-way figures are
/// latencies of a loopback hop, not the thousands of seconds between the
/// clocks. The loop latency (the plant's clock alone) needs nothing.
#[test]
fn three_clocks_in_time_namespaces_are_measured_and_corrected() {
    if let Err(why) = time_namespaces() {
        eprintln!("skipped: {why}");
        return;
    }
    let run = Run::new("ztns");
    let r = run_by_hand(&run, 2, in_time_namespace);
    assert_eq!(r["clock"], "estimated", "{r:#}");
    for (hop, from, to) in [
        ("plant_to_detector", "plant", "detector"),
        ("detector_to_controller", "detector", "controller"),
        ("controller_to_plant", "controller", "plant"),
    ] {
        let c = &r["clock_offsets"][hop];
        assert_eq!((c["from"].as_str(), c["to"].as_str()), (Some(from), Some(to)), "{c}");
        // The offset is the sender's clock less the receiver's.
        let truth = (clock_ahead_s(from) - clock_ahead_s(to)) as i128 * 1_000_000_000;
        let (offset, uncertainty) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_u64().unwrap());
        let error = (i128::from(offset) - truth).unsigned_abs();
        assert!(
            error <= u128::from(uncertainty),
            "{hop}: off by {error} ns, more than its ±{uncertainty}: {c}"
        );
        assert!(uncertainty < 50_000_000, "{hop}: a loopback round trip of over 100 ms: {c}");
        assert!(c["same_boot"] == true && c["corrected"] == true, "{hop}: {c}");
        // Corrected: a loopback hop's one-way latency, positive and short.
        let l = &r["latency_ns"][hop];
        let (min, p50) = (l["min"].as_u64().unwrap(), l["p50"].as_u64().unwrap());
        assert!(p50 < 100_000_000, "{hop}: p50 {p50} ns after the correction: {l}");
        assert!(min < 50_000_000, "{hop}: min {min} ns: {l}");
    }
    let p50 = r["latency_ns"]["loop"]["p50"].as_u64().unwrap();
    assert!((1_000..100_000_000).contains(&p50), "loop p50 {p50} ns");
    eprintln!(
        "three clocks: offsets {} / {} / {} ns ±{} / {} / {}; hop p50 {} / {} / {} ns, loop p50 {p50} ns",
        r["clock_offsets"]["plant_to_detector"]["offset_ns"],
        r["clock_offsets"]["detector_to_controller"]["offset_ns"],
        r["clock_offsets"]["controller_to_plant"]["offset_ns"],
        r["clock_offsets"]["plant_to_detector"]["uncertainty_ns"],
        r["clock_offsets"]["detector_to_controller"]["uncertainty_ns"],
        r["clock_offsets"]["controller_to_plant"]["uncertainty_ns"],
        r["latency_ns"]["plant_to_detector"]["p50"],
        r["latency_ns"]["detector_to_controller"]["p50"],
        r["latency_ns"]["controller_to_plant"]["p50"],
    );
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

/// A plant restarted by hand across clocks: killed mid-run and started again
/// (incarnation 1, same endpoints and folder) while the detector and the
/// controller run on their own clocks (time namespaces, as
/// [`three_clocks_in_time_namespaces_are_measured_and_corrected`]). The new
/// plant times the controller's clock again, so its controller → plant
/// figures are a loopback hop's, not the 3000 s between the clocks, and the
/// report's offset is the one it measured.
#[test]
fn a_plant_restarted_across_clocks_times_the_controller_again() {
    if let Err(why) = time_namespaces() {
        eprintln!("skipped: {why}");
        return;
    }
    let run = Run::new("ztnr");
    let at = Endpoints::new();
    let mut children = start_at(&run, 5, &at, in_time_namespace, &[]);
    wait_in_loop(&run, "controller");
    std::thread::sleep(std::time::Duration::from_millis(700));
    let mut first = children[2].1.0.take().unwrap();
    first.kill().unwrap();
    first.wait().unwrap();
    children[2].1 = by_hand(&run, "plant", 5, &at, in_time_namespace, &["--incarnation", "1"]);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    for (role, child) in children.iter_mut().rev() {
        let out = wait_until(child, deadline);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{role}: {:?}\n{err}", out.status);
    }
    let part = run.dir().join("plant-1.part");
    assert!(part.exists(), "the restarted plant left no part");
    let r = run.report();
    assert_eq!(r["clock"], "estimated", "{r:#}");
    let c = &r["clock_offsets"]["controller_to_plant"];
    let error = (i128::from(c["offset_ns"].as_i64().unwrap()) - 3_000_000_000_000).unsigned_abs();
    assert!(error <= u128::from(c["uncertainty_ns"].as_u64().unwrap()), "{c}");
    let hop = &r["latency_ns"]["controller_to_plant"];
    let (count, max) = (hop["count"].as_u64().unwrap(), hop["max"].as_u64().unwrap());
    // What the killed plant received after its last once-a-second store of
    // its histograms went with it; the live file says how many that was.
    let dead = etcosim_runtime::live::LiveCounters::read(&run.dir().join("plant-0.live")).unwrap();
    let (dead_received, covered) =
        (dead.get(etcosim_runtime::live::Counter::ControlReceived), dead.histograms_cover());
    assert!(covered <= dead_received, "covered {covered} of {dead_received}");
    // Every other update counted: a plant that had not corrected would have
    // seen each of its updates arrive 3000 s before it was sent, and dropped it.
    let received = r["messages"]["control"]["received"].as_u64().unwrap();
    assert!(received > dead_received, "the restarted plant received no update: {}", r["messages"]);
    assert_eq!(count, received - (dead_received - covered), "{hop} {}", r["messages"]);
    // Both plants' samples: had either not corrected, its would be ~3000 s.
    assert!(max < 1_000_000_000, "a controller → plant sample of {max} ns: {hop}");
    eprintln!(
        "restarted plant: controller → plant offset {} ± {} ns, hop p50 {} ns over {count} updates, max {max} ns",
        c["offset_ns"], c["uncertainty_ns"], hop["p50"]
    );
}
