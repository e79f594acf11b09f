//! Property: for the relative rule `|e| ≥ σ|x|` on a scalar linear plant with
//! `w = 0`, the closed loop is homogeneous of degree one in the state, so
//! every inter-event interval is the same (Tabuada's scale invariance).

use etcosim_core::closed_loop::{AdaptiveOptions, simulate_adaptive};
use etcosim_core::scenario::Scenario;
use proptest::prelude::*;

fn scenario(a: f64, b: f64, k: f64, sigma: f64, x0: f64) -> Scenario {
    let text = format!(
        "[plant]\nmodel = \"linear\"\nA = [[{a:?}]]\nB = [[{b:?}]]\nK = [[{k:?}]]\nx0 = [{x0:?}]\n\
         [rule]\nkind = \"relative\"\nsigma = {sigma:?}\n[disturbance]\nkind = \"zero\"\n"
    );
    Scenario::from_toml(&text, "prop").expect("valid generated scenario")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn inter_event_times_are_constant(
        a in -2.0f64..2.0,
        b in 0.5f64..2.0,
        closed in -3.0f64..-0.5,
        sigma in 0.05f64..0.9,
        x0 in prop_oneof![0.01f64..10.0, -10.0f64..-0.01],
    ) {
        let k = (closed - a) / b; // a + b·k = closed
        let s = scenario(a, b, k, sigma, x0);
        let out = simulate_adaptive(&s.loop_model(), s.x0_state(), &AdaptiveOptions { horizon: 30.0, ..Default::default() });
        let t = &out.event_times;
        prop_assume!(t.len() >= 5);
        let first = t[1] - t[0];
        for w in t.windows(2).take(20) {
            let d = w[1] - w[0];
            prop_assert!((d - first).abs() <= 1e-6 * first, "interval {} vs first {} (events {:?})", d, first, &t[..t.len().min(6)]);
        }
    }
}
