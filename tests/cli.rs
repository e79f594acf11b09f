//! The command line: listing and showing scenarios, help, exit codes.

use crate::util::{Run, etcosim};

#[test]
fn scenarios_lists_one_per_line_name_first() {
    let out = etcosim().arg("scenarios").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let names: Vec<&str> = text.lines().map(|l| l.split_whitespace().next().unwrap()).collect();
    assert_eq!(names.len(), etcosim_core::scenario::BUILTINS.len());
    for want in [
        "example1-static",
        "example2-continuous",
        "example3-discrete",
        "example1-relative",
        "example1-periodic",
    ] {
        assert!(names.contains(&want), "{want} missing from:\n{text}");
    }
    assert!(text.lines().next().unwrap().contains("(default)"), "the default comes first and says so");
    let json = etcosim().args(["scenarios", "--json"]).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(v.as_array().unwrap().len(), names.len());
}

#[test]
fn scenarios_show_prints_the_file_in_scenarios() {
    let out = etcosim().args(["scenarios", "show", "example3-continuous"]).output().unwrap();
    assert!(out.status.success());
    let file = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/example3-continuous.toml"
    ))
    .unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), file);
    let out = etcosim().args(["scenarios", "show", "nope"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn every_subcommand_has_help() {
    for cmd in ["run", "sim", "reproduce", "check", "scenarios", "soak"] {
        let out = etcosim().args([cmd, "--help"]).output().unwrap();
        assert!(out.status.success(), "{cmd} --help");
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"), "{cmd}");
    }
    // The thin binaries plant-proc, detector-proc and controller-proc take the
    // same ProcessArgs as the launcher's re-executed roles.
    let out = etcosim().args(["__role", "plant", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--scenario", "--run-id", "--mode", "--pin", "--rt-priority", "--wait", "--transport"] {
        assert!(help.contains(flag), "process help lacks {flag}");
    }
}

#[test]
fn usage_errors_exit_2() {
    let out = etcosim().args(["run", "--mode", "fast"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out =
        etcosim().args(["reproduce", "--disturbance", "gale", "--out", "/nonexistent/x"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    // An --out folder that cannot be made is bad input, found before any work.
    for cmd in [&["run", "--duration", "1s"][..], &["sim"], &["reproduce"], &["soak", "--duration", "5s"]] {
        let out = etcosim().args(cmd).args(["--out", "/proc/etcosim-cannot-be-here"]).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{cmd:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("--out /proc/etcosim-cannot-be-here"),
            "{cmd:?}"
        );
    }
    let out = etcosim().args(["sim", "no-such-scenario"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scenario \"no-such-scenario\""));
}

#[test]
fn a_cpu_the_machine_lacks_is_bad_input_and_leaves_no_run_folder() {
    let run = Run::new("badpin");
    let out = run.etcosim(&["run", "--duration", "1s", "--pin", "plant=0,detector=1000"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--pin") && err.contains("CPU 1000 is not available"), "{err}");
    assert!(!err.contains("error: error:"), "{err}");
    assert!(!run.dir().exists(), "a run folder was left behind");
    // A folder the user made beforehand is theirs: it stays, empty as it was.
    std::fs::create_dir_all(run.dir()).unwrap();
    let out = run.etcosim(&["run", "--duration", "1s", "--pin", "plant=0,detector=1000"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(run.dir().is_dir(), "the user's folder was removed");
    assert_eq!(std::fs::read_dir(run.dir()).unwrap().count(), 0, "bad input left files");
    assert!(run.leftovers().is_empty());
}

#[test]
fn reproduce_json_has_the_documented_shape() {
    let tmp = tempfile::tempdir().unwrap();
    let out = etcosim()
        .args([
            "reproduce",
            "--json",
            "--no-plots",
            "--check-convergence",
            "--initial-conditions",
            "3",
            "--out",
        ])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["initial_conditions"].as_u64(), Some(3));
    assert_eq!(v["disturbance"].as_str(), Some("bound-cos"));
    assert!(v["seconds"].as_f64().is_some_and(|s| s > 0.0), "{}", v["seconds"]);
    let rows = v["rows"].as_array().unwrap();
    // Tables 1–3 (27 cells), Table 4 at 10 s (12) and again at 100 s (12).
    assert_eq!(rows.len(), 27 + 12 + 12);
    for r in rows {
        assert!(matches!(r["example"].as_u64(), Some(1..=3)), "{r}");
        assert!(["static", "continuous", "discrete"].contains(&r["rule"].as_str().unwrap()), "{r}");
        assert!(r["lambda"].is_null() || r["lambda"].is_f64(), "{r}");
        assert!([10.0, 30.0, 100.0].contains(&r["horizon_s"].as_f64().unwrap()), "{r}");
        assert!(r["samples"].as_f64().is_some_and(|s| s >= 1.0), "{r}");
        assert!(r["samples_std_error"].as_f64().is_some_and(|s| s >= 0.0), "{r}");
        for key in ["min_inter_event_s", "paper_samples", "paper_min_inter_event_s"] {
            assert!(r[key].is_null() || r[key].is_f64(), "{key}: {r}");
        }
    }
    // Tables 1–3 rows carry the paper's numbers; Table 1's static row at 10 s is 40 samples, 0.24 s.
    let t1 = rows
        .iter()
        .find(|r| {
            r["example"] == 1 && r["rule"] == "static" && r["horizon_s"] == 10.0 && r["lambda"].is_null()
        })
        .unwrap();
    assert_eq!(
        (t1["paper_samples"].as_f64(), t1["paper_min_inter_event_s"].as_f64()),
        (Some(40.0), Some(0.24))
    );
    let c = &v["convergence"];
    assert_eq!(c["half_tolerance"].as_f64(), Some(v["tolerance"].as_f64().unwrap() / 2.0));
    assert!(c["max_relative_change"].as_f64().is_some_and(|m| m >= 0.0), "{c}");
    for moved in c["rows_over_1_percent"].as_array().unwrap() {
        assert!(moved["change"].as_f64().unwrap() > 0.01, "{moved}");
        assert!(moved["std_errors"].is_null() || moved["std_errors"].as_f64().is_some(), "{moved}");
    }
    assert!(tmp.path().join("reproduce.json").is_file());
}

#[test]
fn sim_monte_carlo_sweeps_the_ball_of_initial_states_on_the_tick_grid() {
    let tmp = tempfile::tempdir().unwrap();
    let out = etcosim()
        .args(["sim", "example1-static", "--duration", "10s", "--no-plots", "--json"])
        .args(["--monte-carlo", "--initial-conditions", "16", "--seed", "3", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &r["monte_carlo"];
    assert_eq!(
        (m["initial_conditions"].as_u64(), m["seed"].as_u64(), m["diverged"].as_u64()),
        (Some(16), Some(3), Some(0))
    );
    // The Section 3 rule guarantees the L2 check from every initial state.
    assert_eq!((m["l2_checked"].as_u64(), m["l2_holds"].as_u64()), (Some(16), Some(16)));
    let h = &m["horizons"][0];
    assert_eq!((h["horizon_s"].as_f64(), h["runs"].as_u64()), (Some(10.0), Some(16)));
    // Table 1 of the paper: 40 samples in 10 s, minimum inter-event time 0.24 s.
    let samples = h["samples_mean"].as_f64().unwrap();
    assert!((38.0..=42.0).contains(&samples), "{h}");
    let (mean_min, worst) =
        (h["min_interval_mean_s"].as_f64().unwrap(), h["min_interval_min_s"].as_f64().unwrap());
    assert!(worst <= mean_min && (0.2..0.28).contains(&mean_min), "{h}");
    assert_eq!(h["worst_x0"].as_array().map(Vec::len), Some(1));
    // The same file on disk.
    let disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(disk["monte_carlo"], *m);
    // With plots, the histogram of the runs' minima; a later sim in the same
    // folder without a sweep takes the figure away with it.
    let plotted = tmp.path().join("plotted");
    let sim = |extra: &[&str]| {
        let out = etcosim()
            .args(["sim", "example1-static", "--duration", "2s", "--out"])
            .arg(&plotted)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    sim(&["--monte-carlo", "--initial-conditions", "4"]);
    let figure = plotted.join("monte_carlo_min_intervals.png");
    assert!(figure.metadata().is_ok_and(|m| m.len() > 0));
    sim(&[]);
    assert!(!figure.exists() && !plotted.join("monte_carlo_min_intervals.svg").exists());
    // Its options are bad input without --monte-carlo or out of range.
    for bad in [&["--seed", "3"][..], &["--monte-carlo", "--initial-conditions", "0"]] {
        let out = etcosim()
            .args(["sim", "--no-plots", "--out"])
            .arg(tmp.path().join("bad"))
            .args(bad)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(bad[bad.len() - 2]), "{bad:?}");
        assert!(!tmp.path().join("bad").exists());
    }
}

#[test]
fn sim_writes_the_run_folder_with_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = etcosim()
        .args(["sim", "example2-discrete", "--duration", "3s", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "report.json",
        "events.csv",
        "trajectory.csv",
        "trajectory.png",
        "trajectory.svg",
        "control.png",
        "intervals.png",
        "l2_gain.png",
        "l2_gain.svg",
    ] {
        let p = tmp.path().join(f);
        assert!(p.metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} missing or empty");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(r["mode"], "sim");
    let header = std::fs::read_to_string(tmp.path().join("events.csv")).unwrap();
    assert!(header.starts_with("index,tick,t,x0,x1,u0\n"), "{}", &header[..40]);
    // Δ = 4 s: events at 0 and 4 s at least.
    assert!(r["events"]["count"].as_u64().unwrap() >= 1);
    let out =
        etcosim().args(["sim", "--json", "--no-plots", "--out"]).arg(tmp.path().join("j")).output().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["scenario"], "example1-static");
}

#[test]
fn three_processes_started_by_hand_merge_into_a_report() {
    let run = crate::util::Run::new("bh");
    let dir = run.dir();
    // What plant-proc, detector-proc and controller-proc do, through the same
    // entry point; the plant also keeps idle CPUs polling, as `run --idle-poll` does.
    let start = |role: &str| {
        etcosim()
            .args([
                "__role",
                role,
                "--scenario",
                "example1-static",
                "--duration",
                "1s",
                "--run-id",
                run.id.as_str(),
                "--out",
            ])
            .arg(&dir)
            .args(if role == "plant" { &["--idle-poll"][..] } else { &[] })
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut children = vec![start("plant"), start("controller"), start("detector")];
    for c in &mut children {
        assert!(c.wait().unwrap().success());
    }
    let out = etcosim().args(["report", "--no-plots"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = run.report();
    assert_eq!(r["run_id"], run.id.as_str());
    assert_eq!(r["ticks"], 1000);
    assert_eq!(r["messages"]["state"]["lost"], 0);
    // Realtime: a late update may move an event across the horizon, so allow one either way.
    let (got, ideal) =
        (r["events"]["count"].as_i64().unwrap(), r["ideal"]["events"]["count"].as_i64().unwrap());
    assert!(ideal >= 2 && (got - ideal).abs() <= 1, "{got} events, ideal {ideal}");
    // Root may open /dev/cpu_dma_latency; anyone else gets a warning naming the flag.
    let warnings = r["processes"]["plant"]["warnings"].as_array().unwrap();
    let idle_warnings = warnings.iter().filter(|w| w.as_str().unwrap().contains("--idle-poll")).count();
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    assert_eq!(idle_warnings, usize::from(!root), "plant warnings: {warnings:?}");
    assert!(r["processes"]["detector"]["warnings"].as_array().unwrap().is_empty());
    assert!(run.leftovers().is_empty());
    // A process of another run writing into the same folder is refused, not merged.
    let other = crate::util::Run::new("bh2");
    let stray = etcosim()
        .args(["__role", "controller", "--scenario", "example1-static", "--incarnation", "5"])
        .args(["--connect-timeout", "200ms", "--run-id", other.id.as_str(), "--out"])
        .arg(&dir)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!stray.success(), "a controller with no peers timed out");
    let out = etcosim().args(["report", "--no-plots"]).arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("controller-5.part is from run") && err.contains("own --out folder"), "{err}");
    assert!(other.leftovers().is_empty());
    let out = etcosim().args(["report", "/nonexistent-run-folder"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}
