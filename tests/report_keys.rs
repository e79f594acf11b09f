//! The keys of `report.json` are a contract: every mode writes the same key
//! set as it did before the report was typed. The fixtures in
//! `tests/fixtures/report_keys/` were captured from the string-keyed report
//! (one path per line, `a.b` for a key inside an object, `a.[]` for the
//! elements of an array) and each case here re-runs the command that made one.

use crate::util::{Run, diverging_scenario, etcosim, read_json};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// Every path of `v` below the root, as in the fixtures (jq's `paths`).
fn key_paths(v: &Value, prefix: &str, out: &mut BTreeSet<String>) {
    let join = |k: &str| if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = join(k);
                out.insert(p.clone());
                key_paths(x, &p, out);
            }
        }
        Value::Array(a) => {
            let p = join("[]");
            for x in a {
                out.insert(p.clone());
                key_paths(x, &p, out);
            }
        }
        _ => {}
    }
}

/// The paths that do not depend on how many elements an array of scalars
/// has (an empty `warnings` has no `warnings.[]`): all but those ending in `[]`.
fn comparable(paths: impl IntoIterator<Item = String>) -> BTreeSet<String> {
    paths.into_iter().filter(|p| !p.ends_with("[]")).collect()
}

fn fixture(case: &str) -> BTreeSet<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/report_keys")
        .join(format!("{case}.txt"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    comparable(text.lines().map(str::to_string))
}

/// Compares the key set of the report in `dir` with the fixture of `case`.
fn assert_same_keys(case: &str, dir: &Path) {
    let mut paths = BTreeSet::new();
    key_paths(&read_json(&dir.join("report.json")), "", &mut paths);
    let now = comparable(paths);
    let before = fixture(case);
    let lost: Vec<_> = before.difference(&now).collect();
    let new: Vec<_> = now.difference(&before).collect();
    assert!(
        lost.is_empty() && new.is_empty(),
        "{case}: keys no longer written {lost:?}, keys not written before {new:?}"
    );
}

/// Runs `etcosim sim <args> --no-plots --out DIR` and compares its keys.
fn sim_case(case: &str, args: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = diverging_scenario(tmp.path());
    let args: Vec<&str> =
        args.iter().map(|a| if *a == "DIVERGE" { scenario.to_str().unwrap() } else { a }).collect();
    let dir = tmp.path().join("run");
    let out = etcosim().arg("sim").args(&args).arg("--no-plots").arg("--out").arg(&dir).output().unwrap();
    assert!(out.status.code().is_some_and(|c| c <= 1), "{case}: {}", String::from_utf8_lossy(&out.stderr));
    assert_same_keys(case, &dir);
}

#[test]
fn sim_writes_the_same_keys() {
    sim_case("sim", &["example1-static", "--duration", "2s"]);
}

#[test]
fn sim_localize_writes_the_same_keys() {
    sim_case("sim-localize", &["example1-static", "--duration", "2s", "--localize"]);
}

#[test]
fn sim_monte_carlo_writes_the_same_keys() {
    sim_case(
        "sim-mc",
        &["example1-static", "--duration", "2s", "--monte-carlo", "--initial-conditions", "4"],
    );
}

#[test]
fn a_diverging_sim_writes_the_same_keys() {
    sim_case("sim-diverge", &["DIVERGE"]);
}

#[test]
fn a_realtime_run_writes_the_same_keys() {
    let run = Run::new("kr");
    let out = run.etcosim(&["run", "example1-static", "--duration", "1s"]);
    crate::util::assert_success(&out, "realtime run");
    assert_same_keys("realtime", &run.dir());
    // iceoryx2 joins processes of one host: one clock, nothing to measure.
    assert_eq!(run.report()["clock"], "shared");
}

#[test]
fn a_lockstep_run_writes_the_same_keys() {
    let run = Run::new("kl");
    let out = run.etcosim(&["run", "example1-static", "--duration", "1s", "--mode", "lockstep"]);
    crate::util::assert_success(&out, "lockstep run");
    assert_same_keys("lockstep", &run.dir());
}

#[test]
fn a_diverging_run_writes_the_same_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = diverging_scenario(tmp.path());
    let run = Run::new("kd");
    let out = run.etcosim(&["run", scenario.to_str().unwrap(), "--mode", "lockstep"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    assert_same_keys("run-diverge", &run.dir());
}

#[test]
fn a_soak_with_kills_writes_the_same_keys() {
    // Seed 1 kills the detector twice in 8 s: the report has `gaps`.
    let run = Run::new("ks");
    let out = run.etcosim(&["soak", "--duration", "8s", "--kill-every", "2s", "--seed", "1"]);
    assert!(out.status.code().is_some_and(|c| c <= 1), "{}", String::from_utf8_lossy(&out.stderr));
    assert_same_keys("soak", &run.dir());
}
