//! Property tests: arbitrary scenario text and arbitrary states (NaN, ±∞,
//! huge values) never make the parser, the rules, the controllers or the
//! simulators panic.

use etcosim_core::closed_loop::{
    AdaptiveOptions, ControllerStep, GridOptions, simulate_adaptive, simulate_grid,
};
use etcosim_core::rule::{LastEvent, TriggerRule};
use etcosim_core::scenario::{BUILTINS, Scenario};
use etcosim_core::{MAX_STATE, State};
use proptest::prelude::*;

/// Any float, weighted towards the awkward ones.
fn wild_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(1e300),
        -10.0f64..10.0,
        any::<f64>(),
    ]
}

fn wild_state() -> impl Strategy<Value = State> {
    prop::collection::vec(wild_f64(), MAX_STATE).prop_map(|v| State::from_column_slice(&v))
}

/// A TOML value of any type, as text.
fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        wild_f64().prop_map(|f| if f.is_nan() {
            "nan".into()
        } else if f.is_infinite() {
            if f > 0.0 { "inf".into() } else { "-inf".into() }
        } else {
            format!("{f:?}")
        }),
        any::<i64>().prop_map(|i| i.to_string()),
        "[a-z0-9_-]{0,12}".prop_map(|s| format!("{s:?}")),
        any::<bool>().prop_map(|b| b.to_string()),
        prop::collection::vec(-5.0f64..5.0, 0..10).prop_map(|v| format!("{v:?}")),
        prop::collection::vec(prop::collection::vec(-5.0f64..5.0, 0..4), 0..4).prop_map(|v| format!("{v:?}")),
    ]
}

/// Keys the schema knows, and some it does not.
const KEYS: &[(&str, &[&str])] = &[
    (
        "plant",
        &[
            "model",
            "x0",
            "k",
            "c_bar",
            "h_a",
            "h_b",
            "a",
            "b",
            "A",
            "B",
            "K",
            "disturbance_gain",
            "disturbance_direction",
            "bogus",
        ],
    ),
    (
        "rule",
        &[
            "kind",
            "c",
            "lambda",
            "l_f",
            "l_k",
            "form",
            "kappa",
            "zeta",
            "kappa_hat",
            "theta",
            "delta_s",
            "sigma",
            "period_s",
            "bogus",
        ],
    ),
    (
        "disturbance",
        &["kind", "amplitude", "omega", "phase", "seed", "correlation_time_s", "start_s", "width_s"],
    ),
    ("timing", &["rate_hz", "substeps", "duration_s", "realtime_factor"]),
    ("initial_conditions", &["count", "radius", "seed"]),
];

fn model_or_kind() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("\"example1\""),
        Just("\"example2\""),
        Just("\"example3\""),
        Just("\"linear\""),
        Just("\"static\""),
        Just("\"continuous\""),
        Just("\"discrete\""),
        Just("\"relative\""),
        Just("\"periodic\""),
        Just("\"zero\""),
        Just("\"bound-sin\""),
        Just("\"noise\""),
        Just("\"pulse\""),
        Just("\"sin\""),
    ]
    .prop_map(String::from)
}

/// A scenario file built from the schema's sections and keys with random values.
fn scenario_text() -> impl Strategy<Value = String> {
    let entries = prop::collection::vec(
        (0..KEYS.len(), 0usize..14, toml_value(), model_or_kind(), any::<bool>()),
        0..14,
    );
    entries.prop_map(|es| {
        let mut sections: Vec<Vec<String>> = vec![Vec::new(); KEYS.len()];
        for (s, k, v, named, use_named) in es {
            let keys = KEYS[s].1;
            let key = keys[k % keys.len()];
            let value = if (key == "model" || key == "kind") && use_named { named } else { v };
            if !sections[s].iter().any(|l| l.starts_with(&format!("{key} ="))) {
                sections[s].push(format!("{key} = {value}"));
            }
        }
        let mut text = String::new();
        for (i, lines) in sections.iter().enumerate() {
            if !lines.is_empty() {
                text.push_str(&format!("[{}]\n{}\n", KEYS[i].0, lines.join("\n")));
            }
        }
        text
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn arbitrary_text_never_panics_the_parser(text in "\\PC{0,300}") {
        let _ = Scenario::from_toml(&text, "fuzz");
    }

    #[test]
    fn schema_shaped_files_parse_or_fail_cleanly(text in scenario_text()) {
        match Scenario::from_toml(&text, "fuzz") {
            Ok(s) => {
                // Whatever parses is valid and runs.
                prop_assert!(s.validate().is_ok());
                let model = s.loop_model();
                let opts = GridOptions { h: s.timing.h(), substeps: 1, ticks: s.timing.ticks().min(200), localize: false, trajectory_every: 0 };
                let _ = simulate_grid(&model, s.x0_state(), &opts);
                let back = Scenario::from_toml(&s.to_toml(), "again");
                prop_assert_eq!(back.as_ref().ok(), Some(&s), "to_toml round trip of {}", text);
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(!msg.is_empty() && !msg.contains('\n'), "one line: {msg:?}");
            }
        }
    }

    #[test]
    fn rules_and_controllers_survive_wild_states(x in wild_state(), x_last in wild_state(), t in wild_f64(), t_last in wild_f64(), index in any::<u64>()) {
        for (name, _) in BUILTINS {
            let m = Scenario::builtin(name).unwrap().loop_model();
            let last = LastEvent { t: t_last, x: x_last, index };
            let _ = m.rule.fires(t, &x, &last);
            let _ = m.rule.margin(t, &x, &last);
            let _ = m.rule.deadline(&last);
            let _ = ControllerStep::new(m.controller.clone()).on_event(&x);
        }
    }

    #[test]
    fn simulators_survive_wild_initial_states(x0 in wild_state(), which in 0..BUILTINS.len()) {
        let s = Scenario::builtin(BUILTINS[which].0).unwrap();
        let model = s.loop_model();
        let mut x = State::zeros();
        x.as_mut_slice()[..s.plant.n()].copy_from_slice(&x0.as_slice()[..s.plant.n()]);
        let grid = simulate_grid(&model, x, &GridOptions { h: 1e-3, substeps: 2, ticks: 300, localize: true, trajectory_every: 7 });
        if !x.iter().all(|v| v.is_finite()) {
            prop_assert_eq!(grid.diverged_at, Some(0));
        }
        let out = simulate_adaptive(&model, x, &AdaptiveOptions { horizon: 0.5, max_steps: 200_000, ..Default::default() });
        prop_assert!(out.steps <= 200_000);
    }

    #[test]
    fn states_at_the_edge_of_underflow_end_without_looping(tiny in 1e-320f64..1e-150, which in 0..BUILTINS.len()) {
        let s = Scenario::builtin(BUILTINS[which].0).unwrap();
        let mut x = State::zeros();
        x[s.plant.n() - 1] = tiny;
        let out = simulate_adaptive(&s.loop_model(), x, &AdaptiveOptions { horizon: 1.0, ..Default::default() });
        prop_assert!(out.event_times.len() < 1_000_000);
    }
}
