//! Writes a scenario as commented TOML (for `etcosim scenarios show` and the
//! files in `scenarios/`). Every field is written, with a comment saying what
//! it is and what is allowed, so a user can start editing from it.

use super::{Example, PaperKind, PlantSpec, RuleSpec, Scenario};
use crate::disturbance::Disturbance;
use std::fmt::Display;

/// A float in the shortest form that reads back to the same value.
fn num(x: f64) -> String {
    format!("{x:?}")
}

fn vec_str(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", items.join(", "))
}

fn matrix_str(m: &[Vec<f64>]) -> String {
    let rows: Vec<String> = m.iter().map(|r| vec_str(r)).collect();
    format!("[{}]", rows.join(", "))
}

/// The document being written.
struct Doc(String);

impl Doc {
    /// A comment line.
    fn note(&mut self, text: &str) {
        self.line(&format!("# {text}"));
    }
    /// `key = value`, after a comment unless it is empty.
    fn set(&mut self, comment: &str, key: &str, value: impl Display) {
        if !comment.is_empty() {
            self.note(comment);
        }
        self.line(&format!("{key} = {value}"));
    }
    fn line(&mut self, text: &str) {
        self.0.push_str(text);
        self.0.push('\n');
    }
}

pub(crate) fn write(s: &Scenario) -> String {
    let mut d = Doc(String::new());
    d.note("etcosim scenario. Every field is optional unless marked required; omitted");
    d.note("fields take the paper's value for the chosen example. Check with `etcosim check FILE`.");
    let string = |s: &str| toml::Value::String(s.to_string()).to_string();
    d.set("", "name", string(&s.name));
    d.set("", "description", string(&s.description));
    d.line("");

    d.line("[plant]");
    d.set("example1 | example2 | example3 | linear", "model", format!("{:?}", s.plant.model()));
    match &s.plant {
        PlantSpec::Example1 { k, c_bar } => {
            d.note("ẋ = −x³ + x·w + u, z = x, u = −k·x (eq_ex1)");
            d.set("controller gain k > 0", "k", num(*k));
            let bound = "disturbance bound γ3(|x|) = 2·sqrt(c_bar·k)·|x|; c_bar in (0, 1), c + c_bar < 1";
            d.set(bound, "c_bar", num(*c_bar));
        }
        PlantSpec::Example2 { k, c_bar, h_a, h_b } => {
            d.note("ẋ1 = x2, ẋ2 = −h(x1) + u + w, z = x2, u = −k·x2");
            d.set("controller gain k > 0 (also L_k of the rule)", "k", num(*k));
            d.set("disturbance bound γ3(|x|) = sqrt(c_bar/2)·|x|; c_bar in (0, 0.2)", "c_bar", num(*c_bar));
            d.note("h(r) = h_a·r + h_b·sin(r), must lie in the sector [1, 2]:");
            d.set("1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2", "h_a", num(*h_a));
            d.set("", "h_b", num(*h_b));
        }
        PlantSpec::Example3 { a, b, c_bar } => {
            d.note("ẋ1 = x2 − b·x1, ẋ2 = −a·x1³ + u + w, z = x2, u = −(x1 + x2) (ex2)");
            d.set("cubic stiffness a > 0", "a", num(*a));
            d.set("damping b > 1/4", "b", num(*b));
            let bound = "disturbance bound γ3(r) = c_bar·min(b·r + a·b·r³, r/4), r = |x|∞; c + c_bar < 1";
            d.set(bound, "c_bar", num(*c_bar));
        }
        PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction } => {
            d.note("ẋ = A·x + B·u + w, z = x, u = K·x; n ≤ 8 states, m ≤ 4 inputs");
            d.set("A: n×n (required), rows of numbers", "A", matrix_str(a));
            d.set("B: n×m (required)", "B", matrix_str(b));
            d.set("K: m×n (required)", "K", matrix_str(k));
            let gain = "disturbance bound γ3(|x|) = disturbance_gain·|x|, ≥ 0";
            d.set(gain, "disturbance_gain", num(*disturbance_gain));
            let direction = "direction of a scalar disturbance signal (n entries, normalised)";
            d.set(direction, "disturbance_direction", vec_str(disturbance_direction));
        }
    }
    let required = if matches!(s.plant, PlantSpec::Linear { .. }) { " (required)" } else { "" };
    d.set(&format!("initial state, one entry per state{required}"), "x0", vec_str(&s.x0));
    d.line("");

    d.line("[rule]");
    let kinds = "periodic | relative | static (Section 3) | continuous (4.1) | discrete (4.2)";
    d.set(kinds, "kind", format!("{:?}", s.rule.kind()));
    match &s.rule {
        RuleSpec::Periodic { period_s } => d.set("sampling period T > 0, in s", "period_s", num(*period_s)),
        RuleSpec::Relative { sigma } => {
            d.set("fire when |e| ≥ sigma·|x| (Tabuada), sigma > 0", "sigma", num(*sigma))
        }
        RuleSpec::Paper { kind, params } => {
            let example = s.plant.example();
            d.set("c in (0, 1) with the example's extra condition (see plant.c_bar)", "c", num(params.c));
            d.set("λ > 0 of W = λV (Table 4 sweeps it for example3)", "lambda", num(params.lambda));
            d.note("how a Section 4 perturbation p enters (equation (new execution)):");
            let forms = match example {
                Some(Example::One) => {
                    "\"additive\": |e| ≥ (c|x| + p)/(1+λ); \"lyapunov\": (1+λ)k|x||e| ≥ c·k·x² + p"
                }
                Some(Example::Two) => {
                    "\"additive\": √5|e| ≥ [sqrt(c·σ̄ + a²) − a] + p; \"lyapunov\": √5|e| ≥ sqrt(c·σ̄ + p + a²) − a"
                }
                _ => {
                    "\"additive\": |e| ≥ (c·r·m(r) + p)/(√2·D(r)); \"lyapunov\": √2·r·D(r)·|e| ≥ c·σ̄(r) + p (eq. ex3_tc)"
                }
            };
            d.set(forms, "form", format!("{:?}", params.form.name()));
            match example {
                Some(Example::One) => {}
                Some(Example::Two) => {
                    d.set("Lipschitz constants L_f (of f in u) and L_k (of k), > 0", "l_f", num(params.l_f));
                    d.set("", "l_k", num(params.l_k));
                }
                _ => d.set("Lipschitz constant L_f of f in u, > 0", "l_f", num(params.l_f)),
            }
            match kind {
                PaperKind::Static => {}
                PaperKind::Continuous => {
                    d.set("perturbation κ·e^(−ζ t): kappa ≥ 0, zeta > 0 (1/s)", "kappa", num(params.kappa));
                    d.set("", "zeta", num(params.zeta));
                }
                PaperKind::Discrete => {
                    let p = "perturbation κ̂·θ^i/i! for the i-th event: kappa_hat ≥ 0, theta > 0";
                    d.set(p, "kappa_hat", num(params.kappa_hat));
                    d.set("", "theta", num(params.theta));
                    let delta = "maximum inter-event interval Δ > 0, in s (eq. 2 time)";
                    d.set(delta, "delta_s", num(params.delta_s));
                }
            }
        }
    }
    d.line("");

    d.line("[disturbance]");
    d.set(
        "zero | bound-sin | bound-cos | noise | sin | pulse",
        "kind",
        format!("{:?}", s.disturbance.kind()),
    );
    match &s.disturbance {
        Disturbance::Zero => {}
        Disturbance::BoundSin { amplitude, omega, phase }
        | Disturbance::BoundCos { amplitude, omega, phase } => {
            let w = "w = amplitude·γ3(|x|)·sin|cos(omega·t + phase); amplitude in [0, 1] of the bound";
            d.set(w, "amplitude", num(*amplitude));
            d.set("rad/s, ≥ 0", "omega", num(*omega));
            d.set("rad", "phase", num(*phase));
        }
        Disturbance::Noise { amplitude, correlation_time_s, seed } => {
            d.set("seeded noise, |w| ≤ amplitude·γ3(|x|); amplitude in [0, 1]", "amplitude", num(*amplitude));
            let knots = "spacing of the random knots (linear in between), s";
            d.set(knots, "correlation_time_s", num(*correlation_time_s));
            d.set("", "seed", seed);
        }
        Disturbance::Sin { amplitude, omega, phase } => {
            let w = "w = amplitude·sin(omega·t + phase), independent of x (outside the theory's bound)";
            d.set(w, "amplitude", num(*amplitude));
            d.set("", "omega", num(*omega));
            d.set("", "phase", num(*phase));
        }
        Disturbance::Pulse { amplitude, start_s, width_s } => {
            let w = "half-sine L2 pulse amplitude·sin(π(t − start)/width) on [start, start + width]";
            d.set(w, "amplitude", num(*amplitude));
            d.set("", "start_s", num(*start_s));
            d.set("", "width_s", num(*width_s));
        }
    }
    d.line("");

    let t = &s.timing;
    d.line("[timing]");
    d.set("tick rate (communication step h = 1/rate), in (0, 100000] Hz", "rate_hz", num(t.rate_hz));
    d.set("RK4 substeps per tick, 1..1000", "substeps", t.substeps);
    d.set("run length in s, (0, 1e6]", "duration_s", num(t.duration_s));
    let factor = "realtime runs: simulated seconds per wall-clock second, (0, 1000]";
    d.set(factor, "realtime_factor", num(t.realtime_factor));
    d.line("");

    let ic = &s.initial_conditions;
    d.line("[initial_conditions]");
    d.note("Monte Carlo sweeps (etcosim sim --monte-carlo; reproduce uses the radius):");
    d.set("count initial states uniform in the ball |x0| ≤ radius, drawn with seed", "count", ic.count);
    d.set("", "radius", num(ic.radius));
    d.set("", "seed", ic.seed);
    d.0
}
