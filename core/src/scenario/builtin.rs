//! The built-in scenarios: the paper's Examples 1–3 with each rule, the
//! classic baselines, and a linear plant.

use super::{Example, IcSpec, PaperKind, PaperParams, PlantSpec, RuleSpec, Scenario, Timing};
use crate::disturbance::Disturbance;

/// The scenario `etcosim run` and `etcosim sim` use when none is given.
pub const DEFAULT_SCENARIO: &str = "example1-static";

/// The scenario `etcosim soak` uses when none is given: the loop must keep
/// working for hours, and the paper's disturbances (bounded by `γ3(|x|)`) let
/// the state decay until it underflows and the rules stop firing.
pub const SOAK_SCENARIO: &str = "example2-persistent";

/// Every built-in scenario with its one-line description, in listing order.
pub const BUILTINS: &[(&str, &str)] = &[
    (
        "example1-static",
        "Example 1 (ẋ = −x³ + xw + u), Section 3 rule |e| ≥ |x|/3, w = γ3(|x|)·cos t at the admissible bound",
    ),
    ("example1-continuous", "Example 1, Section 4.1 time-decaying rule (κ = 15, ζ = 1.6)"),
    ("example1-discrete", "Example 1, Section 4.2 event-count-decaying rule (κ̂ = 1.5, θ = 1, Δ = 1.1 s)"),
    ("example1-relative", "Example 1, baseline: Tabuada's relative rule |e| ≥ 0.5|x| (no L2 guarantee)"),
    ("example1-periodic", "Example 1, baseline: periodic sampling every 0.25 s"),
    ("example2-static", "Example 2 (nonlinear oscillator, h in sector [1, 2]), Section 3 rule"),
    ("example2-continuous", "Example 2, Section 4.1 time-decaying rule (κ = 50, ζ = 1)"),
    ("example2-discrete", "Example 2, Section 4.2 event-count-decaying rule (κ̂ = 50, θ = 1, Δ = 4 s)"),
    ("example2-relative", "Example 2, baseline: relative rule |e| ≥ 0.26|x|"),
    ("example2-periodic", "Example 2, baseline: periodic sampling every 0.1 s"),
    (
        "example2-persistent",
        "Example 2, Section 3 rule, persistent w = 0.1·sin t (outside the theory's bound): events never stop; the soak's default",
    ),
    ("example3-static", "Example 3 (infinity-norm design), Section 3 rule (ex3_tc), λ = 1"),
    ("example3-continuous", "Example 3, Section 4.1 time-decaying rule (κ = 10, ζ = 1)"),
    ("example3-discrete", "Example 3, Section 4.2 event-count-decaying rule (κ̂ = 10, θ = 5, Δ = 1 s)"),
    ("example3-relative", "Example 3, baseline: relative rule |e| ≥ 0.088|x|"),
    ("example3-periodic", "Example 3, baseline: periodic sampling every 0.01 s"),
    ("linear-relative", "Linear plant (Tabuada's example), relative rule |e| ≥ 0.1|x|, w ≤ 0.05|x|"),
    ("linear-periodic", "Linear plant (Tabuada's example), periodic sampling every 0.05 s"),
];

/// Default period of the periodic baseline for a plant.
pub(crate) fn default_period(plant: &PlantSpec) -> f64 {
    match plant.example() {
        Some(Example::One) => 0.25,
        Some(Example::Two) => 0.1,
        Some(Example::Three) => 0.01,
        None => 0.05,
    }
}

/// Default σ of the relative baseline: Tabuada's `β1(|e|) ≤ c·σ̄(|x|)` with the
/// example's `c` (Remark 3.3: the paper's rule is the more conservative one).
pub(crate) fn default_sigma(plant: &PlantSpec) -> f64 {
    match plant.example() {
        // |x||e| ≤ c x²
        Some(Example::One) => 0.5,
        // 5e² ≤ c r²/2 with c = 0.7
        Some(Example::Two) => 0.26,
        // √2 |x| |e| ≤ c |x|²/4 with c = 0.5
        Some(Example::Three) => 0.088,
        None => 0.1,
    }
}

/// Builds the built-in scenario `name`.
pub(crate) fn lookup(name: &str) -> Option<Scenario> {
    let description = BUILTINS.iter().find(|(n, _)| *n == name)?.1.to_string();
    if name == SOAK_SCENARIO {
        let mut s = lookup("example2-static")?;
        s.name = name.to_string();
        s.description = description;
        s.disturbance = Disturbance::Sin { amplitude: 0.1, omega: 1.0, phase: 0.0 };
        return Some(s);
    }
    let (plant_name, rule_name) = name.split_once('-')?;
    let plant = PlantSpec::of(plant_name)?;
    let rule = match rule_name {
        "periodic" => RuleSpec::Periodic { period_s: default_period(&plant) },
        "relative" => RuleSpec::Relative { sigma: default_sigma(&plant) },
        other => {
            let kind = PaperKind::ALL.into_iter().find(|k| k.name() == other)?;
            RuleSpec::Paper { kind, params: PaperParams::paper(plant.example()?) }
        }
    };
    let x0 = plant.default_x0().unwrap_or_else(|| vec![1.0, 0.0]);
    Some(Scenario {
        name: name.to_string(),
        description,
        plant,
        x0,
        rule,
        disturbance: Disturbance::BoundCos { amplitude: 1.0, omega: 1.0, phase: 0.0 },
        timing: Timing::default(),
        initial_conditions: IcSpec::default(),
    })
}
