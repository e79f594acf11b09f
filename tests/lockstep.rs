//! Lockstep: the three processes compute exactly what `etcosim sim` computes.

use crate::util::{Run, assert_success, leading_columns};

/// Runs `scenario` in lockstep and in sim and compares events.csv's leading
/// columns (`index,tick,t,x…,u…`) line by line, as text: both write floats in
/// their shortest round-trip form, so equal text is equal bits.
fn lockstep_equals_sim(scenario: &str, n: usize, m: usize) {
    lockstep_with_wait_equals_sim(scenario, n, m, "block");
}

/// The same with the processes waiting as `wait` says.
fn lockstep_with_wait_equals_sim(scenario: &str, n: usize, m: usize, wait: &str) {
    let run = Run::new("ls");
    let out = run.etcosim(&["run", scenario, "--mode", "lockstep", "--duration", "10s", "--wait", wait]);
    assert_success(&out, &format!("lockstep run of {scenario}"));
    let sim = tempfile::tempdir().unwrap();
    let out = crate::util::etcosim()
        .args(["sim", scenario, "--duration", "10s", "--no-plots", "--out"])
        .arg(sim.path())
        .output()
        .unwrap();
    assert_success(&out, &format!("sim of {scenario}"));
    let cols = 3 + n + m;
    let a = leading_columns(&run.dir().join("events.csv"), cols);
    let b = leading_columns(&sim.path().join("events.csv"), cols);
    assert!(b.len() > 2, "{scenario}: sim produced only {} lines", b.len());
    assert_eq!(a.len(), b.len(), "{scenario}: {} lockstep events vs {} in sim", a.len() - 1, b.len() - 1);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "{scenario}: line {i} of events.csv differs");
    }
    let report = run.report();
    assert_eq!(report["mode"], "lockstep");
    assert_eq!(report["events"]["count"], report["ideal"]["events"]["count"]);
    assert!(run.leftovers().is_empty(), "{scenario}: leftovers {:?}", run.leftovers());
}

/// `--wait predictive` has no grid to aim at in lockstep: it blocks, and
/// the result is still `sim`'s bit for bit.
#[test]
fn lockstep_under_the_predictive_wait_equals_sim() {
    lockstep_with_wait_equals_sim("example1-static", 1, 1, "predictive");
}

#[test]
fn example1_rules_in_lockstep_equal_sim() {
    for rule in ["static", "continuous", "discrete"] {
        lockstep_equals_sim(&format!("example1-{rule}"), 1, 1);
    }
}

#[test]
fn example2_rules_in_lockstep_equal_sim() {
    for rule in ["static", "continuous", "discrete"] {
        lockstep_equals_sim(&format!("example2-{rule}"), 2, 1);
    }
}

#[test]
fn example3_rules_in_lockstep_equal_sim() {
    for rule in ["static", "continuous", "discrete"] {
        lockstep_equals_sim(&format!("example3-{rule}"), 2, 1);
    }
}
