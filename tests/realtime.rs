//! Realtime: a short run of each example has events, loses nothing and
//! reports latencies that make sense.

use crate::util::{Run, assert_success};
use serde_json::Value;

fn realtime_run(scenario: &str, extra: &[&str]) -> Value {
    let run = Run::new("rt");
    let out = run.etcosim(&[&["run", scenario, "--duration", "2s"][..], extra].concat());
    assert_success(&out, &format!("realtime run of {scenario}"));
    let r = run.report();
    assert_eq!(r["mode"], "realtime");
    assert_eq!(r["status"], "ok", "{scenario}: {r:#}");
    assert_eq!(r["ticks"], 2000, "{scenario}");
    let events = r["events"]["count"].as_u64().unwrap();
    assert!(events >= 2, "{scenario}: only {events} events");
    for channel in ["state", "event", "control"] {
        let m = &r["messages"][channel];
        assert_eq!(m["lost"], 0, "{scenario}: {channel} lost messages: {m}");
        assert!(m["sent"].as_u64().unwrap() > 0, "{scenario}: nothing sent on {channel}");
    }
    assert_eq!(r["messages"]["state"]["sent"], 2000);
    assert_eq!(r["messages"]["event"]["sent"].as_u64(), Some(events));
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant", "loop"] {
        let h = &r["latency_ns"][hop];
        let count = h["count"].as_u64().unwrap();
        let (p50, p99, max) =
            (h["p50"].as_u64().unwrap(), h["p99"].as_u64().unwrap(), h["max"].as_u64().unwrap());
        assert!(count > 0, "{scenario}: no {hop} samples");
        // Plausible: more than 100 ns (a real hop between processes), less
        // than a second, and ordered.
        assert!((100..1_000_000_000).contains(&p50), "{scenario}: {hop} p50 {p50} ns");
        assert!(p50 <= p99 && p99 <= max, "{scenario}: {hop} percentiles out of order: {h}");
    }
    assert_eq!(r["latency_ns"]["loop"]["count"].as_u64(), Some(events), "{scenario}: every event answered");
    assert_eq!(r["latency_ns"]["plant_to_detector"]["count"], 2000);
    // Per-hop files are written next to the report.
    for hop in ["plant_to_detector", "detector_to_controller", "controller_to_plant", "loop"] {
        let text = std::fs::read_to_string(run.dir().join(format!("latency_{hop}.hgrm"))).unwrap();
        assert!(text.contains("Percentile"), "{hop}.hgrm");
    }
    assert!(run.leftovers().is_empty(), "{scenario}: leftovers {:?}", run.leftovers());
    r
}

#[test]
fn example1_runs_in_realtime() {
    let r = realtime_run("example1-static", &[]);
    // The default scenario's rule fires about every 0.25 s.
    let n = r["events"]["count"].as_u64().unwrap();
    assert!((5..=12).contains(&n), "{n} events in 2 s");
}

#[test]
fn example2_runs_in_realtime() {
    realtime_run("example2-static", &[]);
}

#[test]
fn example3_runs_in_realtime() {
    realtime_run("example3-static", &[]);
}

#[test]
fn linear_plant_runs_in_realtime_with_idle_cpus_polling() {
    let r = realtime_run("linear-relative", &["--idle-poll"]);
    // Held (root) or refused with a warning naming the device, never both or neither.
    let setup = &r["setup"];
    let warning = setup["idle_poll_warning"].as_str();
    match setup["idle_poll"].as_bool() {
        Some(true) => assert!(warning.is_none(), "{setup}"),
        Some(false) => assert!(warning.is_some_and(|w| w.contains("/dev/cpu_dma_latency")), "{setup}"),
        None => panic!("no idle_poll in {setup}"),
    }
}

#[test]
fn a_reused_run_folder_holds_only_the_last_run() {
    // The processes append to their records; a second run into the same
    // folder must not merge the first run's events into its report.
    let run = Run::new("reuse");
    let plots = |dir: &std::path::Path| -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".png") || n.ends_with(".svg"))
            .collect()
    };
    // The first run draws its figures, the later ones do not: none may be left.
    let out = crate::util::etcosim()
        .args(["run", "example1-periodic", "--duration", "2s", "--run-id", run.id.as_str(), "--out"])
        .arg(run.dir())
        .output()
        .unwrap();
    assert_success(&out, "the first run, with plots");
    let drawn = plots(&run.dir());
    assert!(drawn.len() >= 10, "{drawn:?}");
    for f in &drawn {
        let stem = f.rsplit_once('.').unwrap().0;
        assert!(etcosim::cmd::plots::RUN_PLOTS.contains(&stem), "{f} is not in RUN_PLOTS");
    }
    for (duration, ticks) in [("2s", 2000), ("1s", 1000)] {
        let out = run.etcosim(&["run", "example1-periodic", "--duration", duration]);
        assert_success(&out, &format!("run of {duration}"));
        assert!(plots(&run.dir()).is_empty(), "figures of an earlier run were left");
        let r = run.report();
        assert_eq!(r["ticks"], ticks);
        assert_eq!(r["messages"]["state"]["sent"], ticks);
        let events = r["events"]["count"].as_u64().unwrap();
        assert_eq!(Some(events), r["ideal"]["events"]["count"].as_u64(), "{duration}: {r:#}");
        let rows = std::fs::read_to_string(run.dir().join("events.csv")).unwrap().lines().count() - 1;
        assert_eq!(rows as u64, events, "{duration}: events.csv rows");
    }
    assert!(run.leftovers().is_empty());
}
