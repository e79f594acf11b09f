//! The paper's closed-form lower bound τ on inter-event times (its last
//! example) holds for a linear plant under the relative rule with a
//! disturbance at the admissible bound `|w| ≤ ĉ|x|`.

use etcosim_core::closed_loop::{AdaptiveOptions, simulate_adaptive};
use etcosim_core::disturbance::Disturbance;
use etcosim_core::metrics::{interval_stats, tau_bound};
use etcosim_core::montecarlo::uniform_ball;
use etcosim_core::scenario::Scenario;

#[test]
fn measured_inter_event_times_respect_tau() {
    for kind in ["bound-sin", "bound-cos", "noise", "zero"] {
        let mut s = Scenario::builtin("linear-relative").unwrap();
        s.disturbance = Disturbance::default_of(kind).unwrap();
        let model = s.loop_model();
        let tau = tau_bound(&s).expect("linear plant with the relative rule");
        assert!(tau > 0.0);
        for x0 in uniform_ball(2, 20, 1.0, 5) {
            let out = simulate_adaptive(&model, x0, &AdaptiveOptions { horizon: 20.0, ..Default::default() });
            let st = interval_stats(&out.event_times, 20.0);
            let min = st.min_interval.unwrap();
            assert!(min >= tau, "{kind}: measured {min} < τ = {tau}");
        }
    }
}

#[test]
fn tau_applies_only_to_linear_plants_with_the_relative_rule() {
    let s = Scenario::builtin("linear-periodic").unwrap();
    assert!(tau_bound(&s).is_none());
    let s = Scenario::builtin("example1-static").unwrap();
    assert!(tau_bound(&s).is_none());
}
