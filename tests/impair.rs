//! Delay and loss on purpose (`--impair`, issue 16 item 5): lockstep still
//! equals `sim` bit for bit, a control delay shows up in the loop latency
//! and the actuation delay, drops are counted apart from losses, bad values
//! are one line, and `sweep` writes its table and figure.

use crate::util::{Run, assert_success, leading_columns, read_json};
use etcosim_core::impair::{ImpairedChannel, Impairment};
use serde_json::Value;

/// Every channel impaired, in a way lockstep can do (no state delay).
const LOCKSTEP_IMPAIR: &str = "event=delay:1ms,jitter:1ms,loss:10%;control=delay:2ms,loss:5%;state=loss:2%";

fn sim(args: &[&str]) -> (tempfile::TempDir, Value) {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::util::etcosim()
        .arg("sim")
        .args(args)
        .args(["--no-plots", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_success(&out, &format!("sim {args:?}"));
    let report = read_json(&dir.path().join("report.json"));
    (dir, report)
}

#[test]
fn lockstep_with_impairment_equals_sim_bit_for_bit() {
    let scenario = "example2-static";
    let run = Run::new("imls");
    let out = run.etcosim(&[
        "run",
        scenario,
        "--mode",
        "lockstep",
        "--duration",
        "5s",
        "--impair",
        LOCKSTEP_IMPAIR,
    ]);
    assert_success(&out, "impaired lockstep run");
    let (sim_dir, sim_report) = sim(&[scenario, "--duration", "5s", "--impair", LOCKSTEP_IMPAIR]);
    let (plain_dir, plain_report) = sim(&[scenario, "--duration", "5s"]);
    // index,tick,t,x0,x1: x(t_i) depends on every update that acted before it.
    let a = leading_columns(&run.dir().join("events.csv"), 5);
    let b = leading_columns(&sim_dir.path().join("events.csv"), 5);
    let plain = leading_columns(&plain_dir.path().join("events.csv"), 5);
    assert!(b.len() > 10, "sim produced only {} lines", b.len());
    assert_eq!(a.len(), b.len(), "{} lockstep events vs {} in sim", a.len() - 1, b.len() - 1);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "line {i} of events.csv differs");
    }
    assert_ne!(b, plain, "the impairment changed nothing");
    let r = run.report();
    assert_eq!(r["l2"]["z_energy"], sim_report["l2"]["z_energy"], "∫|z|² differs");
    assert_eq!(r["x_end"], sim_report["x_end"], "the final state differs");
    // The senders dropped exactly what the model says, and nothing was lost.
    let imp = Impairment::parse(&[LOCKSTEP_IMPAIR], 1).unwrap();
    let dropped = &r["setup"]["impair"]["dropped_on_purpose"];
    let want_state = (0..5000).filter(|k| imp.fate(ImpairedChannel::State, *k).dropped).count() as u64;
    assert_eq!(dropped["state"].as_u64(), Some(want_state), "{dropped}");
    let events = (b.len() - 1) as u64;
    let want_event = (0..events).filter(|k| imp.fate(ImpairedChannel::Event, *k).dropped).count() as u64;
    assert_eq!(dropped["event"].as_u64(), Some(want_event), "{dropped}");
    assert!(want_state > 0 && want_event > 0, "the test should drop something");
    // sim records the same impairment and counts the same drops (nothing is held back without a clock).
    assert_eq!(sim_report["setup"]["impair"], r["setup"]["impair"], "setup.impair: sim vs lockstep");
    assert_eq!(r["setup"]["impair"]["delayed_on_purpose"]["control"], 0);
    assert!(plain_report.get("setup").is_none(), "a sim without --impair has no setup");
    for channel in ["state", "event", "control"] {
        assert_eq!(r["messages"][channel]["lost"], 0, "{channel}: {}", r["messages"]);
        assert_eq!(r["sequence_gaps"][channel], 0, "{channel}");
    }
    assert_eq!(r["messages"]["state"]["sent"].as_u64(), Some(5000 - want_state));
    assert_eq!(r["messages"]["event"]["sent"].as_u64(), Some(events - want_event));
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
}

/// A realtime run of a scenario with an event every 10 ms; returns the report.
fn realtime(extra: &[&str]) -> Value {
    let run = Run::new("imrt");
    let args = [&["run", "example3-periodic", "--duration", "1.5s", "--pin", "same"][..], extra].concat();
    let out = run.etcosim(&args);
    assert_success(&out, &format!("realtime run {extra:?}"));
    let r = run.report();
    assert_eq!(r["status"], "ok", "{r:#}");
    assert!(run.leftovers().is_empty(), "leftovers {:?}", run.leftovers());
    r
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| v.as_f64().map(|f| f as u64).unwrap_or_else(|| panic!("not a number: {v}")))
}

#[test]
fn a_control_delay_of_2ms_shows_in_the_loop_latency_and_the_actuation_delay() {
    let plain = realtime(&[]);
    let late = realtime(&["--impair", "control=delay:2ms"]);
    let (l0, l1) = (&plain["latency_ns"]["loop"], &late["latency_ns"]["loop"]);
    let (p0, p1) = (u(&l0["p50"]), u(&l1["p50"]));
    eprintln!("loop p50 {p0} ns without, {p1} ns with control=delay:2ms");
    // About 2 ms more; only what cannot flake is asserted.
    assert!(p1 >= p0 + 1_500_000, "loop p50 {p0} → {p1} ns");
    assert!(u(&l1["min"]) >= 2_000_000, "an update arrived before its delay: {l1}");
    let (a0, a1) = (&plain["actuation_delay_ticks"], &late["actuation_delay_ticks"]);
    eprintln!("actuation delay p50 {} → {} ticks", a0["p50"], a1["p50"]);
    assert!(u(&a1["p50"]) > u(&a0["p50"]), "actuation delay {a0} → {a1}");
    assert!(u(&a1["p50"]) >= 2, "{a1}");
    let imp = &late["setup"]["impair"];
    assert_eq!(imp["spec"][0], "control=delay:0.002s,jitter:0s,loss:0%");
    assert_eq!(imp["delayed_on_purpose"]["control"], late["messages"]["control"]["sent"]);
    assert_eq!(imp["dropped_on_purpose"]["control"], 0);
    assert_eq!(late["messages"]["control"]["lost"], 0);
    assert!(plain["setup"]["impair"].is_null(), "no impairment, no setup.impair");
}

#[test]
fn drops_on_purpose_are_counted_apart_from_sequence_gaps() {
    // The state jitter would reorder messages if the order were not kept: a reordering is no gap either.
    let state = "state=delay:1ms,jitter:1ms,loss:5%";
    let r = realtime(&["--impair", state, "--impair", "event=loss:20%,seed:3"]);
    let imp = Impairment::parse(&[state, "event=loss:20%,seed:3"], 1).unwrap();
    let ticks = u(&r["ticks"]);
    let want = (0..ticks).filter(|k| imp.fate(ImpairedChannel::State, *k).dropped).count() as u64;
    let dropped = &r["setup"]["impair"]["dropped_on_purpose"];
    assert_eq!(u(&dropped["state"]), want, "{dropped}");
    assert!(want > 20, "only {want} drops");
    assert!(u(&dropped["event"]) > 0, "{dropped}");
    assert_eq!(u(&r["messages"]["state"]["sent"]) + want, ticks, "a dropped state is not sent");
    for channel in ["state", "event", "control"] {
        assert_eq!(r["messages"][channel]["lost"], 0, "{channel}: a drop on purpose is not a loss");
        assert_eq!(r["sequence_gaps"][channel], 0, "{channel}: a drop on purpose is not a gap");
    }
    // Every event the controller got was answered: as many updates as events received.
    assert_eq!(r["messages"]["control"]["sent"], r["messages"]["event"]["received"]);
}

#[test]
fn bad_impairments_are_one_line_and_exit_2() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["run", "--impair", "control=loss:200%"],
            "error: --impair: invalid impairment \"control=loss:200%\": loss: 200% is out of range (0% to 100%)\n",
        ),
        (
            &["sim", "--impair", "control=delay:2"],
            "error: --impair: invalid impairment \"control=delay:2\": delay: \"2\" needs a unit (s, ms, us or ns), e.g. delay:2ms\n",
        ),
        (
            &["sim", "--impair", "state=delay:1ms"],
            "error: --impair: invalid impairment \"state=delay:0.001s,jitter:0s,loss:0%\": a state delay needs the realtime mode (in sim and lockstep only loss applies to state)\n",
        ),
        (
            &["run", "--mode", "lockstep", "--impair", "state=delay:1ms"],
            "error: --impair: invalid impairment \"state=delay:0.001s,jitter:0s,loss:0%\": a state delay needs the realtime mode (in sim and lockstep only loss applies to state)\n",
        ),
        (
            &["run", "--impair", "event=loss:1%", "--impair", "event=delay:1ms"],
            "error: --impair: invalid impairment \"event=delay:0.001s,jitter:0s,loss:0%\": channel event is impaired twice\n",
        ),
    ];
    for (args, want) in cases {
        let dir = tempfile::tempdir().unwrap();
        let out = crate::util::etcosim().args(*args).arg("--out").arg(dir.path().join("x")).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err, *want, "{args:?}");
        assert!(!dir.path().join("x").exists(), "{args:?} left a run folder");
    }
}

#[test]
fn a_two_point_sweep_writes_its_table_its_figure_and_a_run_folder_per_point() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("sweep");
    let out = crate::util::etcosim()
        .args([
            "sweep",
            "example3-periodic",
            "--duration",
            "1s",
            "--pin",
            "same",
            "--delay",
            "0ms,3ms",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_success(&out, "sweep");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("control delay [ms]") && stdout.contains("loop p50"), "{stdout}");
    let csv = std::fs::read_to_string(out_dir.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(lines[0].starts_with("point,x,status,events,min_interval_s,l2_ratio"), "{csv}");
    let table = read_json(&out_dir.join("sweep.json"));
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0]["x"].as_f64(), rows[1]["x"].as_f64()), (Some(0.0), Some(3.0)));
    for row in rows {
        assert_eq!(row["status"], "ok", "{row}");
        assert!(u(&row["events"]) > 50, "{row}");
        assert!(row["l2_ratio"].as_f64().is_some(), "{row}");
        assert_eq!(row["lost"], 0, "{row}");
        // Each point is a normal run folder.
        let report = read_json(&out_dir.join(row["folder"].as_str().unwrap()).join("report.json"));
        assert_eq!(report["mode"], "realtime");
        assert_eq!(report["events"]["count"], row["events"]);
    }
    let (p0, p1) = (rows[0]["loop_p50_us"].as_f64().unwrap(), rows[1]["loop_p50_us"].as_f64().unwrap());
    assert!(p1 >= p0 + 2500.0, "a 3 ms control delay moved the loop p50 from {p0} to {p1} µs");
    for ext in ["png", "svg"] {
        let len = std::fs::metadata(out_dir.join(format!("sweep.{ext}"))).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "sweep.{ext} is {len} bytes");
    }
    let svg = std::fs::read_to_string(out_dir.join("sweep.svg")).unwrap();
    assert!(svg.contains("loop latency") && svg.contains("L2 ratio"), "the figure lacks a panel");
}

#[test]
fn a_bad_sweep_value_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::util::etcosim()
        .args(["sweep", "--sim", "--loss", "1%,150%", "--out"])
        .arg(dir.path().join("s"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(
        err,
        "error: --loss: invalid impairment \"control=loss:150%\": loss: 150% is out of range (0% to 100%)\n"
    );
}
