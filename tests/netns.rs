//! The loop across a real network link (issue 16 item 6): as root, two
//! network namespaces joined by a veth pair, the plant in one and the
//! detector and the controller in the other, over Zenoh TCP between the
//! addresses this test gives the two ends (10.213.x.y/30, inside the
//! namespaces only). The remote roles send their parts to the plant, whose
//! folder then holds the one report. Skipped, with the reason printed,
//! where the test is not root or `ip netns` is not allowed; the namespaces
//! go with the test even when it fails ([`Link`]'s drop).

use crate::util::Run;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Distinguishes the links of the tests of one test process.
static NEXT_LINK: AtomicU32 = AtomicU32::new(0);

/// How long a run across the link may take before the test gives up on it.
const RUN_TIMEOUT: Duration = Duration::from_secs(90);

/// Runs `ip ARGS`; `Err` holds its stderr.
fn ip(args: &[&str]) -> Result<(), String> {
    command("ip", args)
}

fn command(program: &str, args: &[&str]) -> Result<(), String> {
    let out = Command::new(program).args(args).output().map_err(|e| format!("{program}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("`{program} {}`: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

/// Two network namespaces of this test joined by a veth pair, with an
/// address at each end; deleted on drop (which also deletes the pair).
struct Link {
    /// The plant's namespace and the others'.
    ns: [String; 2],
    /// The veth ends, in `ns[0]` and `ns[1]`.
    dev: [String; 2],
    /// The address of each end.
    addr: [String; 2],
}

impl Link {
    /// Makes the namespaces and the link, or says why it cannot (not root,
    /// no `ip netns`): the caller skips.
    fn new() -> Result<Link, String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("not root (network namespaces need CAP_SYS_ADMIN)".into());
        }
        let n = NEXT_LINK.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let tag = format!("{:x}{n:x}", pid & 0xf_ffff);
        // A /30 of 10.213.0.0/16 per link (unique among this process's
        // links; the namespaces keep the addresses apart from everything else anyway).
        let subnet = (pid.wrapping_mul(8).wrapping_add(n)) % 16_384;
        let (hi, lo) = (subnet / 64, (subnet % 64) * 4);
        let link = Link {
            ns: [format!("etcosim-{tag}-plant"), format!("etcosim-{tag}-loop")],
            dev: [format!("etp{tag}"), format!("etl{tag}")],
            addr: [format!("10.213.{hi}.{}", lo + 1), format!("10.213.{hi}.{}", lo + 2)],
        };
        ip(&["netns", "add", link.ns[0].as_str()])?;
        // From here on the drop removes whatever was made.
        ip(&["netns", "add", link.ns[1].as_str()])?;
        let (ns, dev) = (&link.ns, &link.dev);
        let pair = ["link", "add", dev[0].as_str(), "type", "veth", "peer", "name", dev[1].as_str()];
        ip(&[&["-n", ns[0].as_str()][..], &pair, &["netns", ns[1].as_str()]].concat())?;
        for i in 0..2 {
            let (ns, dev) = (link.ns[i].as_str(), link.dev[i].as_str());
            ip(&["-n", ns, "addr", "add", &format!("{}/30", link.addr[i]), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(link)
    }

    /// `etcosim ARGS` inside namespace `i`, with the test suite's quiet defaults.
    fn etcosim(&self, i: usize, args: &[String]) -> Command {
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", self.ns[i].as_str(), env!("CARGO_BIN_EXE_etcosim")]).args(args);
        cmd.env("ETCOSIM_WAIT", "block").env("ETCOSIM_RT_PRIORITY", "off").env("ETCOSIM_IDLE_POLL", "off");
        cmd
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        for ns in self.ns.iter().filter(|ns| Path::new("/run/netns").join(ns).exists()) {
            if let Err(e) = ip(&["netns", "del", ns.as_str()]) {
                eprintln!("netns: {e}");
            }
        }
    }
}

/// Kills a child that was not waited for (a failing test leaves no process behind).
struct KillOnDrop(Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits for `child` at most until `deadline`; kills it after.
fn wait_until(child: &mut KillOnDrop, deadline: Instant) -> Output {
    let mut c = child.0.take().expect("waited once");
    while Instant::now() < deadline {
        if c.try_wait().ok().flatten().is_some() {
            return c.wait_with_output().unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = c.kill();
    c.wait_with_output().unwrap()
}

/// The two folders of a run across the link: the plant's host and the others'.
struct Folders {
    plant: PathBuf,
    others: PathBuf,
}

/// Runs the loop across `link`: the plant in the first namespace, the
/// detector and the controller in the second, each with `extra` flags;
/// asserts every process succeeded and returns the plant's report.
fn run_across(link: &Link, run: &Run, extra: &[&str]) -> (Value, Folders) {
    let folders = Folders { plant: run.dir().join("plant-host"), others: run.dir().join("loop-host") };
    let plant_ep = format!("tcp/{}:7447", link.addr[0]);
    let detector_ep = format!("tcp/{}:7448", link.addr[1]);
    let common = |role: &str, out: &Path| -> Vec<String> {
        let mut v: Vec<String> = ["__role", role, "--scenario", "example1-static", "--duration", "2s"]
            .into_iter()
            .map(String::from)
            .collect();
        v.extend(["--transport", "zenoh", "--run-id", run.id.as_str(), "--out"].map(String::from));
        v.push(out.display().to_string());
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let spawn = |i: usize, mut args: Vec<String>, flags: &[&str]| {
        args.extend(flags.iter().map(|s| s.to_string()));
        let child = link.etcosim(i, &args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        KillOnDrop(Some(child))
    };
    let mut children = [
        ("plant", spawn(0, common("plant", &folders.plant), &["--zenoh-listen", plant_ep.as_str()])),
        (
            "detector",
            spawn(
                1,
                common("detector", &folders.others),
                &["--zenoh-listen", detector_ep.as_str(), "--zenoh-connect", plant_ep.as_str()],
            ),
        ),
        (
            "controller",
            spawn(
                1,
                common("controller", &folders.others),
                &["--zenoh-connect", plant_ep.as_str(), "--zenoh-connect", detector_ep.as_str()],
            ),
        ),
    ];
    let deadline = Instant::now() + RUN_TIMEOUT;
    for (role, child) in &mut children {
        let out = wait_until(child, deadline);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{role} across the link: {:?}\n{err}", out.status);
        assert!(!err.contains("could not send its report part"), "{role}: {err}");
        assert!(!err.contains("no report part from"), "{role}: {err}");
    }
    let report = crate::util::read_json(&folders.plant.join("report.json"));
    (report, folders)
}

/// Asserts a report across the link lost nothing and is the whole run's.
fn assert_complete(r: &Value, run: &Run) {
    assert_eq!(r["status"], "ok", "{r:#}");
    assert_eq!(r["run_id"], run.id.as_str());
    assert_eq!(r["ticks"], 2000);
    for channel in ["state", "event", "control"] {
        let m = &r["messages"][channel];
        assert_eq!(m["lost"], 0, "{channel} lost messages across the link: {m}");
        assert!(m["sent"].as_u64().unwrap() > 0, "nothing sent on {channel}");
    }
    let events = r["events"]["count"].as_u64().unwrap();
    assert!(events >= 2, "only {events} events");
    assert_eq!(r["latency_ns"]["plant_to_detector"]["count"].as_u64(), Some(2000), "every state arrived");
    assert_eq!(r["latency_ns"]["loop"]["count"].as_u64(), Some(events), "every event answered");
    for role in ["plant", "detector", "controller"] {
        assert!(r["processes"][role]["cpu_s"].is_number(), "no {role} figures: {r:#}");
    }
    // One kernel on both sides of the link: one clock, measured as such.
    assert_eq!(r["clock"], "shared", "{r:#}");
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant"] {
        let c = &r["clock_offsets"][hop];
        let (offset, uncertainty) = (c["offset_ns"].as_i64().unwrap(), c["uncertainty_ns"].as_u64().unwrap());
        assert!(c["same_boot"] == true && c["corrected"] == false, "{hop}: {c}");
        assert!(offset.unsigned_abs() <= uncertainty && uncertainty > 0, "{hop}: {c}");
    }
}

/// Asserts the plant's folder holds the one report and every role's part,
/// and the other host's folder none.
fn assert_one_report(f: &Folders) {
    for part in ["plant-0.part", "detector-0.part", "controller-0.part"] {
        assert!(f.plant.join(part).exists(), "{part} not in the plant's folder");
    }
    assert!(!f.others.join("report.json").exists(), "a report on the other host");
    assert!(!f.others.join("plant-0.part").exists());
}

/// The plant in one namespace, the detector and controller in another, over
/// TCP across a veth pair: the run completes with nothing lost, and the
/// plant's folder holds one complete report.
#[test]
fn the_loop_across_a_veth_link_loses_nothing_and_makes_one_report() {
    let link = match Link::new() {
        Ok(l) => l,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let run = Run::new("nns");
    let (r, folders) = run_across(&link, &run, &[]);
    assert_complete(&r, &run);
    assert_one_report(&folders);
    eprintln!(
        "across the veth link: loop p50 {:.1} µs, p99 {:.1} µs; plant→detector p50 {:.1} µs; clock offsets ±{} ns",
        r["latency_ns"]["loop"]["p50"].as_f64().unwrap() / 1e3,
        r["latency_ns"]["loop"]["p99"].as_f64().unwrap() / 1e3,
        r["latency_ns"]["plant_to_detector"]["p50"].as_f64().unwrap() / 1e3,
        r["clock_offsets"]["plant_to_detector"]["uncertainty_ns"]
    );
}

fn loop_p50_ms(r: &Value) -> f64 {
    r["latency_ns"]["loop"]["p50"].as_f64().unwrap() / 1e6
}

fn actuation_p50(r: &Value) -> f64 {
    r["actuation_delay_ticks"]["p50"].as_f64().unwrap()
}

/// Prints how the realised inter-event intervals of `r` sit against the ideal ones.
fn intervals(what: &str, r: &Value) {
    let (e, i) = (&r["events"], &r["ideal"]["events"]);
    assert!(e["min_interval_s"].is_number() && i["min_interval_s"].is_number(), "{r:#}");
    eprintln!(
        "{what}: {} events (ideal {}), intervals min {} / mean {} s (ideal {} / {} s)",
        e["count"],
        i["count"],
        e["min_interval_s"],
        e["mean_interval_s"],
        i["min_interval_s"],
        i["mean_interval_s"]
    );
}

/// At 1 kHz, 2 ms of delay on purpose on the control channel (`--impair`)
/// across the link makes the loop about 2 ms and the actuation about 2
/// ticks longer than the same run without it (generous bounds: the machine
/// is shared). Where the kernel has `netem`, 2 ms of delay on the link
/// itself does the same; where not, that variant is skipped, saying why.
#[test]
fn delay_across_the_link_lengthens_the_loop_by_about_two_ticks() {
    let link = match Link::new() {
        Ok(l) => l,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let plain = Run::new("nnp");
    let (base, _) = run_across(&link, &plain, &[]);
    assert_complete(&base, &plain);
    intervals("no delay", &base);

    let delayed = Run::new("nnd");
    let (r, folders) = run_across(&link, &delayed, &["--impair", "control=delay:2ms"]);
    assert_complete(&r, &delayed);
    assert_one_report(&folders);
    intervals("control delayed 2 ms", &r);
    let (grew_ms, grew_ticks) =
        (loop_p50_ms(&r) - loop_p50_ms(&base), actuation_p50(&r) - actuation_p50(&base));
    eprintln!(
        "loop p50 {:.3} → {:.3} ms (+{grew_ms:.3}), actuation delay p50 {} → {} ticks",
        loop_p50_ms(&base),
        loop_p50_ms(&r),
        actuation_p50(&base),
        actuation_p50(&r)
    );
    // Generous bounds (the machine is shared: alone it measured +1.9 ms and
    // 0 → 2 ticks, beside the whole suite once 0 → 7 ticks, the plant
    // catching up after overruns; without the delay the loop p50 itself
    // moved from 0.4 to 1.35 ms between sittings). The first and third
    // assertions hold only if every update was held its 2 ms; the growth
    // bounds say "about" as loosely as a loaded machine allows.
    let min_ms = r["latency_ns"]["loop"]["min"].as_f64().unwrap() / 1e6;
    assert!(min_ms >= 2.0, "an update arrived before its 2 ms: loop min {min_ms:.3} ms");
    assert!((0.5..=10.0).contains(&grew_ms), "the loop grew by {grew_ms:.3} ms, not about 2");
    assert!(actuation_p50(&r) >= 2.0, "held 2 ms, an update acts 2 ticks later at least: {r:#}");
    assert!(
        (1.0..=15.0).contains(&grew_ticks),
        "the actuation delay grew by {grew_ticks} ticks, not about 2"
    );

    // The same on the link itself, where the kernel can delay packets.
    let netem = [
        "-n",
        link.ns[0].as_str(),
        "qdisc",
        "add",
        "dev",
        link.dev[0].as_str(),
        "root",
        "netem",
        "delay",
        "2ms",
    ];
    match command("tc", &netem) {
        Err(why) => eprintln!("skipped the netem variant: the kernel has no netem qdisc ({why})"),
        Ok(()) => {
            let on_link = Run::new("nnq");
            let (r, _) = run_across(&link, &on_link, &[]);
            assert_complete(&r, &on_link);
            intervals("netem 2 ms on the link", &r);
            let grew_ms = loop_p50_ms(&r) - loop_p50_ms(&base);
            eprintln!("netem: loop p50 +{grew_ms:.3} ms");
            assert!((0.5..=10.0).contains(&grew_ms), "netem: the loop grew by {grew_ms:.3} ms, not about 2");
        }
    }
}
