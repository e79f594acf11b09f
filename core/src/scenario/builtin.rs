//! The built-in scenarios: the paper's Examples 1–3 with each rule, the
//! classic baselines, and a linear plant; and the [`Preset`] of each plant
//! model, whose values are also a file's defaults.

use super::{IcSpec, PaperKind, PaperParams, PlantSpec, RuleSpec, Scenario, Timing};
use crate::disturbance::Disturbance;
use crate::rule::PerturbationForm;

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

/// One plant model as the scenario knows it: the table that adding a model extends.
pub(crate) struct Preset {
    /// The paper's example with the paper's values (the default of every
    /// omitted field), or Tabuada's linear plant (whose matrices a file must give).
    pub plant: PlantSpec,
    /// The initial state of its built-ins (and of a file that omits it, but for a linear plant).
    pub x0: Vec<f64>,
    /// The paper's parameters of its rules, Section 5 (`None`: the paper's rules do not apply).
    pub params: Option<PaperParams>,
    /// Period of the periodic baseline, s.
    pub period_s: f64,
    /// σ of the relative baseline: Tabuada's `β1(|e|) ≤ c·σ̄(|x|)` with the
    /// example's `c` (Remark 3.3: the paper's rule is the more conservative one).
    pub sigma: f64,
}

impl Preset {
    /// Every model, in listing order.
    pub fn all() -> [Preset; 4] {
        let paper = |c, lambda, l_k, kappa, zeta, kappa_hat, theta, delta_s| {
            let form = PerturbationForm::Additive;
            Some(PaperParams { c, lambda, l_f: 1.0, l_k, form, kappa, zeta, kappa_hat, theta, delta_s })
        };
        [
            // k = 1, ε = 1, c = 0.5, c̄ = 0.45, λ = 0.5, κ = 15, ζ = 1.6, κ̂ = 1.5, θ = 1, Δ = 1.1;
            // σ: |x||e| ≤ c x²
            Preset {
                plant: PlantSpec::Example1 { k: 1.0, c_bar: 0.45 },
                x0: vec![1.0],
                params: paper(0.5, 0.5, 1.0, 15.0, 1.6, 1.5, 1.0, 1.1),
                period_s: 0.25,
                sigma: 0.5,
            },
            // ε = 1, λ = 1e-3, c = 0.7, c̄ = 0.05, κ = κ̂ = 50, ζ = θ = 1, Δ = 4;
            // σ: 5e² ≤ c r²/2 with c = 0.7
            Preset {
                plant: PlantSpec::Example2 { k: 1.0, c_bar: 0.05, h_a: 1.5, h_b: 0.5 },
                x0: vec![0.87, 0.5],
                params: paper(0.7, 1e-3, 1.0, 50.0, 1.0, 50.0, 1.0, 4.0),
                period_s: 0.1,
                sigma: 0.26,
            },
            // a = 1, b = 10, c = 0.5, c̄ = 0.45, κ = 10, κ̂ = 10, ζ = 1, θ = 5, Δ = 1, λ = 1;
            // σ: √2 |x| |e| ≤ c |x|²/4 with c = 0.5
            Preset {
                plant: PlantSpec::Example3 { a: 1.0, b: 10.0, c_bar: 0.45 },
                x0: vec![0.87, 0.5],
                params: paper(0.5, 1.0, std::f64::consts::SQRT_2, 10.0, 1.0, 10.0, 5.0, 1.0),
                period_s: 0.01,
                sigma: 0.088,
            },
            Preset {
                plant: PlantSpec::Linear {
                    a: vec![vec![0.0, 1.0], vec![-2.0, 3.0]],
                    b: vec![vec![0.0], vec![1.0]],
                    k: vec![vec![1.0, -4.0]],
                    disturbance_gain: 0.05,
                    disturbance_direction: vec![1.0, 1.0],
                },
                x0: vec![1.0, 0.0],
                params: None,
                period_s: 0.05,
                sigma: 0.1,
            },
        ]
    }

    /// The preset of model `model`.
    pub fn named(model: &str) -> Option<Preset> {
        Preset::all().into_iter().find(|p| p.plant.model() == model)
    }

    /// The preset of a checked plant's model.
    pub fn of(plant: &PlantSpec) -> Preset {
        Preset::named(plant.model()).expect("every model has a preset")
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
    let Preset { plant, x0, params, period_s, sigma } = Preset::named(plant_name)?;
    let rule = match rule_name {
        "periodic" => RuleSpec::Periodic { period_s },
        "relative" => RuleSpec::Relative { sigma },
        other => {
            RuleSpec::Paper { kind: PaperKind::ALL.into_iter().find(|k| k.name() == other)?, params: params? }
        }
    };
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
