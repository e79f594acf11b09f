//! `--wait predictive` (issue 15): a realtime loop whose processes poll only
//! where their messages are due on the plant's grid loses nothing, is placed
//! and recorded as documented, and reports what its polls cost.

use crate::util::{Run, assert_success};

#[test]
fn a_predictive_realtime_loop_loses_nothing_and_reports_its_polls() {
    let run = Run::new("predictive");
    let out = run.etcosim(&["run", "example1-static", "--duration", "2s", "--wait", "predictive"]);
    assert_success(&out, "a realtime run with --wait predictive");
    let r = run.report();
    assert_eq!(r["status"], "ok", "{r:#}");
    assert_eq!(r["ticks"], 2000);
    for ch in ["state", "event", "control"] {
        assert_eq!(r["messages"][ch]["lost"], 0, "{ch}: {:#}", r["messages"]);
        assert_eq!(r["sequence_gaps"][ch], 0, "{ch}");
    }
    let events = r["events"]["count"].as_u64().unwrap();
    assert!(events > 0, "the paper's rule fires in 2 s");
    assert_eq!(r["messages"]["control"]["received"].as_u64(), Some(events));
    assert_eq!(r["setup"]["wait"], "predictive:50000");
    // Without --pin: the plant alone on one CPU, detector and controller on another.
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    if cpus >= 2 {
        let pin = r["setup"]["pin"].as_str().unwrap_or_default().to_string();
        assert!(
            pin.starts_with("plant=") && pin.contains(",detector=") && pin.contains(",controller="),
            "{pin}"
        );
    }
    for role in ["plant", "detector", "controller"] {
        let p = &r["processes"][role]["poll"];
        let windows = p["windows"].as_u64().unwrap_or_else(|| panic!("{role}: no poll figures: {p}"));
        let hits = p["hits"].as_u64().unwrap();
        assert!(hits <= windows, "{role}: {p}");
        // Every poll is bounded by its window (lead and window at most a
        // quarter of the 1 ms tick each): half of the 2 s run at most, and
        // a process that polled throughout would reach 2 s.
        let polled = p["polled_s"].as_f64().unwrap();
        assert!((0.0..2.0).contains(&polled), "{role}: polled {polled} s in a 2 s run");
        assert!(p["lead_ns"].as_f64().unwrap() > 0.0, "{role}: {p}");
        // The window is the configured one or one learnt from arrivals, never longer.
        let window = p["window_ns"].as_u64().unwrap();
        assert!((5_000..=50_000).contains(&window), "{role}: {p}");
    }
    // The detector gets a state every tick: once its first is seen, it polls for each.
    let det = &r["processes"]["detector"]["poll"];
    assert!(det["windows"].as_u64().unwrap() > 1000, "the detector polled for most ticks: {det}");
    assert!(det["hits"].as_u64().unwrap() > 0, "{det}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn rehearsals_reach_the_plant_every_quiet_tick_and_count_nowhere() {
    let run = Run::new("rehearse");
    let out = run.etcosim(&[
        "run",
        "example1-static",
        "--duration",
        "2s",
        "--wait",
        "predictive",
        "--rehearse",
        "on",
    ]);
    assert_success(&out, "a realtime run with --rehearse on");
    let r = run.report();
    assert_eq!(r["status"], "ok", "{r:#}");
    assert_eq!(r["setup"]["rehearse"], true);
    // Only the real events are counted, sent, received, timed and applied.
    let events = r["events"]["count"].as_u64().unwrap();
    assert!(events > 0, "the paper's rule fires in 2 s");
    for ch in ["event", "control"] {
        assert_eq!(r["messages"][ch]["sent"].as_u64(), Some(events), "{ch}: {:#}", r["messages"]);
        assert_eq!(r["messages"][ch]["received"].as_u64(), Some(events), "{ch}");
        assert_eq!(r["messages"][ch]["lost"], 0, "{ch}");
        assert_eq!(r["sequence_gaps"][ch], 0, "{ch}");
    }
    assert_eq!(r["latency_ns"]["loop"]["count"].as_u64(), Some(events));
    assert_eq!(r["latency_ns"]["detector_to_controller"]["count"].as_u64(), Some(events));
    let controls = std::fs::read_to_string(run.dir().join("plant-controls.csv")).unwrap();
    assert_eq!(controls.lines().count() as u64, events + 1, "one row per applied update");
    // The rehearsals did flow: the plant's reply windows ended with one on
    // most of the ~2000 quiet ticks, where only the events would end them
    // without (a window a tick from the first state on; a few are missed).
    let plant = &r["processes"]["plant"]["poll"];
    let hits = plant["hits"].as_u64().unwrap();
    assert!(hits > 10 * events && hits > 500, "plant windows ending with a reply: {plant}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

#[test]
fn a_bad_predictive_window_is_refused_naming_the_flag_and_the_range() {
    let run = Run::new("predictive-bad");
    let out = run.etcosim(&["run", "example1-static", "--duration", "1s", "--wait", "predictive:5000000"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--wait") && err.contains("1..=1000000"), "{err}");
    assert!(!run.dir().join("report.json").exists(), "bad input wrote a report");
}
