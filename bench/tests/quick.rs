//! `bench all --quick` end to end, as CI runs it: the output folder has the
//! documented shape (summary.json keys and allowed values, the CSV header,
//! one parseable `.hgrm` per row, interval logs, plots), and the run left no
//! iceoryx2 files or sockets behind. Timings are not checked: they depend on
//! the machine.
//!
//! Every run id the benchmark uses is fresh (`RunId::unique`) and listed in
//! `summary.json`, which is how the leak check finds them.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use etcosim_ipc::RunId;
use etcosim_ipc::cleanup::{leftover_files, leftover_sockets};
use serde_json::Value;

const CONTRACT_KEYS: [&str; 12] = [
    "part",
    "transport",
    "wait",
    "placement",
    "rate_hz",
    "payload_bytes",
    "p50_ns",
    "p99_ns",
    "p999_ns",
    "max_ns",
    "count",
    "cpu_percent",
];

const CSV_HEADER: &str = "id,part,metric,transport,wait,placement,sched,rule,rate_hz,payload,payload_bytes,\
count,min_ns,p50_ns,p90_ns,p99_ns,p999_ns,max_ns,mean_ns,cpu_percent,\
p50_ratio_uds,p50_ratio_crossbeam,p99_ratio_uds,p99_ratio_crossbeam,error";

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bench")).args(args).output().expect("running the bench binary")
}

/// Checks a `.hgrm` file: the plotter's header, value/percentile/count lines, the footer; returns its total count.
fn check_hgrm(path: &Path) -> u64 {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split_whitespace().collect();
    assert_eq!(header, ["Value", "Percentile", "TotalCount", "1/(1-Percentile)"], "{}", path.display());
    let mut last_count = 0;
    let mut total = None;
    for l in lines {
        let l = l.trim();
        if l.is_empty() {
            continue;
        }
        if let Some(rest) = l.strip_prefix("#[") {
            if let Some(t) = rest.split("Total count    =").nth(1) {
                total = Some(t.trim().trim_end_matches(']').trim().parse::<u64>().expect("total count"));
            }
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        assert!(f.len() == 3 || f.len() == 4, "{}: bad line {l:?}", path.display());
        let value: f64 = f[0].parse().expect("value");
        let p: f64 = f[1].parse().expect("percentile");
        let count: u64 = f[2].parse().expect("count");
        assert!(value >= 0.0 && (0.0..=1.0).contains(&p) && count >= last_count, "{}: {l:?}", path.display());
        last_count = count;
    }
    let total = total.unwrap_or_else(|| panic!("{}: no total count", path.display()));
    assert_eq!(total, last_count, "{}", path.display());
    total
}

#[test]
fn a_quick_run_writes_the_documented_results_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("results");
    let out = bench(&["all", "--quick", "--out", out_dir.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench all --quick failed ({}):\n{stdout}\n{stderr}", out.status);
    for heading in ["== hop:", "== loop:", "== payload:", "== targets =="] {
        assert!(stdout.contains(heading), "no {heading:?} in the output:\n{stdout}");
    }

    // summary.json: the contract.
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    let rows = summary["rows"].as_array().expect("rows");
    assert!(!rows.is_empty());
    let mut seen = BTreeSet::new();
    let mut run_ids = BTreeSet::new();
    let ids: BTreeSet<&str> = rows.iter().filter_map(|r| r["id"].as_str()).collect();
    for r in rows {
        for k in CONTRACT_KEYS {
            assert!(r.get(k).is_some(), "row without {k}: {r}");
        }
        let part = r["part"].as_str().unwrap();
        let transport = r["transport"].as_str().unwrap();
        assert!(["hop", "loop", "payload"].contains(&part), "{r}");
        assert!(["iceoryx2", "uds", "crossbeam", "zenoh"].contains(&transport), "{r}");
        assert!(
            ["block", "spin-then-block", "busy-poll", "predictive"].contains(&r["wait"].as_str().unwrap()),
            "{r}"
        );
        assert!(["same-core", "split-cores", "unpinned"].contains(&r["placement"].as_str().unwrap()), "{r}");
        match part {
            "loop" => assert!(r["rate_hz"].as_u64().is_some_and(|v| v > 0), "{r}"),
            // A hop paced on a tick grid has a rate; back to back it has none.
            "hop" if r["id"].as_str().is_some_and(|id| id.contains("-paced")) => {
                assert!(r["rate_hz"].as_u64().is_some_and(|v| v > 0), "{r}")
            }
            _ => assert!(r["rate_hz"].is_null(), "{r}"),
        }
        assert!(r["payload_bytes"].as_u64().is_some_and(|b| b > 0), "{r}");
        let count = r["count"].as_u64().expect("count");
        if r.get("skipped").is_none() {
            assert!(count > 0, "a row without samples: {r}");
            for k in ["p50_ns", "p99_ns", "p999_ns", "max_ns"] {
                assert!(r[k].as_u64().is_some(), "{k} of {r}");
            }
            assert!(
                r["p50_ns"].as_u64() <= r["p99_ns"].as_u64() && r["p99_ns"].as_u64() <= r["max_ns"].as_u64()
            );
            assert!(r["cpu_percent"].as_f64().is_some_and(|c| c >= 0.0), "{r}");
        }
        // Every iceoryx2 row that has a Unix-socket twin (the loop's
        // wait-strategy rows run over iceoryx2 alone) is compared with it.
        let twin = r["id"].as_str().unwrap_or_default().replace("iceoryx2", "uds");
        if transport == "iceoryx2"
            && count > 0
            && r["metric"] != "timer_lateness"
            && ids.contains(twin.as_str())
        {
            assert!(r["ratio_to"]["uds"]["p50"].is_number(), "iceoryx2 row without a ratio to uds: {r}");
        }
        let hgrm = out_dir.join(r["hgrm"].as_str().expect("hgrm path"));
        assert_eq!(check_hgrm(&hgrm), count, "{}", hgrm.display());
        if let Some(id) = r["run_id"].as_str() {
            run_ids.insert(id.to_string());
        }
        seen.insert((part.to_string(), transport.to_string()));
    }
    for part in ["hop", "loop", "payload"] {
        for t in ["iceoryx2", "uds", "crossbeam", "zenoh"] {
            assert!(seen.contains(&(part.to_string(), t.to_string())), "no {part} row over {t}");
        }
    }
    // The loop under each wait strategy, both rules (issue 15).
    for rule in ["every-tick", "paper"] {
        for wait in ["block", "spin-then-block", "busy-poll", "predictive"] {
            assert!(
                rows.iter().any(|r| r["part"] == "loop"
                    && r["metric"] == "loop"
                    && r["rule"] == rule
                    && r["wait"] == wait
                    && r["count"].as_u64().is_some_and(|c| c > 0)),
                "no loop row measured under {wait}, {rule}"
            );
        }
    }
    let paced = rows
        .iter()
        .filter(|r| r["id"].as_str().is_some_and(|id| id.starts_with("hop-") && id.contains("-paced")));
    assert_eq!(paced.count(), 8, "one-way and round-trip paced hop rows for each of four transports");
    assert!(summary["machine"]["cpu_model"].is_string());
    assert!(summary["targets"].as_array().is_some_and(|t| !t.is_empty()));
    // The bare timer's own CPU share: the floor under the plant's.
    let timers = summary["timer_baseline"].as_array().expect("timer_baseline");
    assert!(!timers.is_empty());
    for t in timers {
        let cpu = t["cpu_percent"].as_f64().unwrap_or_else(|| panic!("timer without cpu_percent: {t}"));
        assert!(cpu > 0.0 && cpu <= 100.0, "{t}");
    }

    // The interval logs of the loop runs: HdrHistogram's column header, one line per second.
    let loop_rows = rows.iter().filter(|r| r["part"] == "loop" && r["metric"] == "loop");
    for r in loop_rows {
        let hlog = out_dir.join(r["hlog"].as_str().unwrap_or_else(|| panic!("loop row without hlog: {r}")));
        let text = std::fs::read_to_string(&hlog).unwrap();
        assert!(
            text.lines().any(|l| l
                == "\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\""),
            "{}",
            hlog.display()
        );
        let data: Vec<&str> = text.lines().filter(|l| !l.starts_with('#') && !l.starts_with('"')).collect();
        assert!(!data.is_empty(), "{}", hlog.display());
        for l in data {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 4, "{l}");
            assert!(
                f[0].parse::<f64>().is_ok() && f[1].parse::<f64>().is_ok() && f[2].parse::<f64>().is_ok()
            );
            assert!(etcosim_runtime::latency::LatencyHistogram::from_hlog_base64(f[3]).is_ok(), "{l}");
        }
    }

    // results.csv: the header and one line per row.
    let csv = std::fs::read_to_string(out_dir.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    assert_eq!(lines.count(), rows.len());

    // Two plots per part, both formats.
    for part in ["hop", "loop", "payload"] {
        for kind in ["histogram", "percentiles"] {
            let png = std::fs::read(out_dir.join(format!("plots/{part}_{kind}.png"))).unwrap();
            assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{part}_{kind}.png");
            let svg = std::fs::read_to_string(out_dir.join(format!("plots/{part}_{kind}.svg"))).unwrap();
            assert!(svg.trim_end().ends_with("</svg>"), "{part}_{kind}.svg");
        }
    }
    assert!(std::fs::read_to_string(out_dir.join("tables.txt")).unwrap().contains("== targets =="));

    // Nothing of any run is left in /dev/shm, /tmp/iceoryx2 or the socket namespace.
    assert!(!run_ids.is_empty());
    for id in &run_ids {
        let run = RunId::new(id).unwrap();
        let files = leftover_files(Some(&run));
        assert!(files.is_empty(), "run {id} left {files:#?}");
        assert!(leftover_sockets(Some(&run)).is_empty(), "run {id} left sockets");
    }
}

#[test]
fn bad_arguments_exit_with_2_and_name_the_problem() {
    for (args, needle) in [
        (vec!["all", "--rates", "0"], "--rates"),
        (vec!["loop", "--loop-duration", "soon"], "--loop-duration"),
        (vec!["hop", "--round-trips=0"], "--round-trips"),
        (vec!["frobnicate"], "frobnicate"),
        (vec![], "Usage"),
    ] {
        let out = bench(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let help = bench(&["all", "--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--quick"));
}

#[test]
fn json_puts_the_summary_on_stdout_and_the_tables_in_their_file() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("results");
    let out = bench(&[
        "payload",
        "--quick",
        "--json",
        "--no-plots",
        "--round-trips",
        "50",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    let printed: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    assert!(printed["rows"].as_array().unwrap().iter().all(|r| r["part"] == "payload"));
    let tables = std::fs::read_to_string(out_dir.join("tables.txt")).unwrap();
    assert!(tables.contains("== payload:"), "{tables}");
}
