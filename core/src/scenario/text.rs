//! Writes a scenario as commented TOML (for `etcosim scenarios show` and the
//! files in `scenarios/`). Every field is written, with a comment saying what
//! it is and what is allowed, so a user can start editing from it.

use super::{DisturbanceSpec, Example, PaperKind, PlantSpec, RuleSpec, Scenario};
use std::fmt::Write;

/// A float in the shortest form that reads back to the same value.
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// A TOML basic string.
fn string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn vec_str(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", items.join(", "))
}

fn matrix_str(m: &[Vec<f64>]) -> String {
    let rows: Vec<String> = m.iter().map(|r| vec_str(r)).collect();
    format!("[{}]", rows.join(", "))
}

pub(crate) fn write(s: &Scenario) -> String {
    let mut o = String::new();
    let w = &mut o;
    let _ = writeln!(w, "# etcosim scenario. Every field is optional unless marked required; omitted");
    let _ = writeln!(
        w,
        "# fields take the paper's value for the chosen example. Check with `etcosim check FILE`."
    );
    let _ = writeln!(w, "name = {}", string(&s.name));
    let _ = writeln!(w, "description = {}", string(&s.description));
    let _ = writeln!(w);

    let _ = writeln!(w, "[plant]");
    let _ = writeln!(w, "# example1 | example2 | example3 | linear");
    let _ = writeln!(w, "model = {:?}", s.plant.model());
    match &s.plant {
        PlantSpec::Example1 { k, c_bar } => {
            let _ = writeln!(w, "# ẋ = −x³ + x·w + u, z = x, u = −k·x (eq_ex1)");
            let _ = writeln!(w, "# controller gain k > 0");
            let _ = writeln!(w, "k = {}", num(*k));
            let _ = writeln!(
                w,
                "# disturbance bound γ3(|x|) = 2·sqrt(c_bar·k)·|x|; c_bar in (0, 1), c + c_bar < 1"
            );
            let _ = writeln!(w, "c_bar = {}", num(*c_bar));
        }
        PlantSpec::Example2 { k, c_bar, h_a, h_b } => {
            let _ = writeln!(w, "# ẋ1 = x2, ẋ2 = −h(x1) + u + w, z = x2, u = −k·x2");
            let _ = writeln!(w, "# controller gain k > 0 (also L_k of the rule)");
            let _ = writeln!(w, "k = {}", num(*k));
            let _ = writeln!(w, "# disturbance bound γ3(|x|) = sqrt(c_bar/2)·|x|; c_bar in (0, 0.2)");
            let _ = writeln!(w, "c_bar = {}", num(*c_bar));
            let _ = writeln!(w, "# h(r) = h_a·r + h_b·sin(r), must lie in the sector [1, 2]:");
            let _ = writeln!(w, "# 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2");
            let _ = writeln!(w, "h_a = {}", num(*h_a));
            let _ = writeln!(w, "h_b = {}", num(*h_b));
        }
        PlantSpec::Example3 { a, b, c_bar } => {
            let _ = writeln!(w, "# ẋ1 = x2 − b·x1, ẋ2 = −a·x1³ + u + w, z = x2, u = −(x1 + x2) (ex2)");
            let _ = writeln!(w, "# cubic stiffness a > 0");
            let _ = writeln!(w, "a = {}", num(*a));
            let _ = writeln!(w, "# damping b > 1/4");
            let _ = writeln!(w, "b = {}", num(*b));
            let _ = writeln!(
                w,
                "# disturbance bound γ3(r) = c_bar·min(b·r + a·b·r³, r/4), r = |x|∞; c + c_bar < 1"
            );
            let _ = writeln!(w, "c_bar = {}", num(*c_bar));
        }
        PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction } => {
            let _ = writeln!(w, "# ẋ = A·x + B·u + w, z = x, u = K·x; n ≤ 8 states, m ≤ 4 inputs");
            let _ = writeln!(w, "# A: n×n (required), rows of numbers");
            let _ = writeln!(w, "A = {}", matrix_str(a));
            let _ = writeln!(w, "# B: n×m (required)");
            let _ = writeln!(w, "B = {}", matrix_str(b));
            let _ = writeln!(w, "# K: m×n (required)");
            let _ = writeln!(w, "K = {}", matrix_str(k));
            let _ = writeln!(w, "# disturbance bound γ3(|x|) = disturbance_gain·|x|, ≥ 0");
            let _ = writeln!(w, "disturbance_gain = {}", num(*disturbance_gain));
            let _ = writeln!(w, "# direction of a scalar disturbance signal (n entries, normalised)");
            let _ = writeln!(w, "disturbance_direction = {}", vec_str(disturbance_direction));
        }
    }
    let _ = writeln!(
        w,
        "# initial state, one entry per state{}",
        if matches!(s.plant, PlantSpec::Linear { .. }) { " (required)" } else { "" }
    );
    let _ = writeln!(w, "x0 = {}", vec_str(&s.x0));
    let _ = writeln!(w);

    let _ = writeln!(w, "[rule]");
    let _ = writeln!(w, "# periodic | relative | static (Section 3) | continuous (4.1) | discrete (4.2)");
    let _ = writeln!(w, "kind = {:?}", s.rule.kind());
    match &s.rule {
        RuleSpec::Periodic { period_s } => {
            let _ = writeln!(w, "# sampling period T > 0, in s");
            let _ = writeln!(w, "period_s = {}", num(*period_s));
        }
        RuleSpec::Relative { sigma } => {
            let _ = writeln!(w, "# fire when |e| ≥ sigma·|x| (Tabuada), sigma > 0");
            let _ = writeln!(w, "sigma = {}", num(*sigma));
        }
        RuleSpec::Paper { kind, params } => {
            let example = s.plant.example();
            let _ = writeln!(w, "# c in (0, 1) with the example's extra condition (see plant.c_bar)");
            let _ = writeln!(w, "c = {}", num(params.c));
            let _ = writeln!(w, "# λ > 0 of W = λV (Table 4 sweeps it for example3)");
            let _ = writeln!(w, "lambda = {}", num(params.lambda));
            let _ = writeln!(w, "# how a Section 4 perturbation p enters (equation (new execution)):");
            match example {
                Some(Example::One) => {
                    let _ = writeln!(
                        w,
                        "# \"additive\": |e| ≥ (c|x| + p)/(1+λ); \"lyapunov\": (1+λ)k|x||e| ≥ c·k·x² + p"
                    );
                }
                Some(Example::Two) => {
                    let _ = writeln!(
                        w,
                        "# \"additive\": √5|e| ≥ [sqrt(c·σ̄ + a²) − a] + p; \"lyapunov\": √5|e| ≥ sqrt(c·σ̄ + p + a²) − a"
                    );
                }
                _ => {
                    let _ = writeln!(
                        w,
                        "# \"additive\": |e| ≥ (c·r·m(r) + p)/(√2·D(r)); \"lyapunov\": √2·r·D(r)·|e| ≥ c·σ̄(r) + p (eq. ex3_tc)"
                    );
                }
            }
            let _ = writeln!(w, "form = {:?}", params.form.name());
            match example {
                Some(Example::One) => {}
                Some(Example::Two) => {
                    let _ = writeln!(w, "# Lipschitz constants L_f (of f in u) and L_k (of k), > 0");
                    let _ = writeln!(w, "l_f = {}", num(params.l_f));
                    let _ = writeln!(w, "l_k = {}", num(params.l_k));
                }
                _ => {
                    let _ = writeln!(w, "# Lipschitz constant L_f of f in u, > 0");
                    let _ = writeln!(w, "l_f = {}", num(params.l_f));
                }
            }
            match kind {
                PaperKind::Static => {}
                PaperKind::Continuous => {
                    let _ = writeln!(w, "# perturbation κ·e^(−ζ t): kappa ≥ 0, zeta > 0 (1/s)");
                    let _ = writeln!(w, "kappa = {}", num(params.kappa));
                    let _ = writeln!(w, "zeta = {}", num(params.zeta));
                }
                PaperKind::Discrete => {
                    let _ =
                        writeln!(w, "# perturbation κ̂·θ^i/i! for the i-th event: kappa_hat ≥ 0, theta > 0");
                    let _ = writeln!(w, "kappa_hat = {}", num(params.kappa_hat));
                    let _ = writeln!(w, "theta = {}", num(params.theta));
                    let _ = writeln!(w, "# maximum inter-event interval Δ > 0, in s (eq. 2 time)");
                    let _ = writeln!(w, "delta_s = {}", num(params.delta_s));
                }
            }
        }
    }
    let _ = writeln!(w);

    let _ = writeln!(w, "[disturbance]");
    let _ = writeln!(w, "# zero | bound-sin | bound-cos | noise | sin | pulse");
    let _ = writeln!(w, "kind = {:?}", s.disturbance.kind());
    match &s.disturbance {
        DisturbanceSpec::Zero => {}
        DisturbanceSpec::BoundSin { amplitude, omega, phase }
        | DisturbanceSpec::BoundCos { amplitude, omega, phase } => {
            let _ = writeln!(
                w,
                "# w = amplitude·γ3(|x|)·sin|cos(omega·t + phase); amplitude in [0, 1] of the bound"
            );
            let _ = writeln!(w, "amplitude = {}", num(*amplitude));
            let _ = writeln!(w, "# rad/s, ≥ 0");
            let _ = writeln!(w, "omega = {}", num(*omega));
            let _ = writeln!(w, "# rad");
            let _ = writeln!(w, "phase = {}", num(*phase));
        }
        DisturbanceSpec::Noise { amplitude, correlation_time_s, seed } => {
            let _ = writeln!(w, "# seeded noise, |w| ≤ amplitude·γ3(|x|); amplitude in [0, 1]");
            let _ = writeln!(w, "amplitude = {}", num(*amplitude));
            let _ = writeln!(w, "# spacing of the random knots (linear in between), s");
            let _ = writeln!(w, "correlation_time_s = {}", num(*correlation_time_s));
            let _ = writeln!(w, "seed = {seed}");
        }
        DisturbanceSpec::Sin { amplitude, omega, phase } => {
            let _ = writeln!(
                w,
                "# w = amplitude·sin(omega·t + phase), independent of x (outside the theory's bound)"
            );
            let _ = writeln!(w, "amplitude = {}", num(*amplitude));
            let _ = writeln!(w, "omega = {}", num(*omega));
            let _ = writeln!(w, "phase = {}", num(*phase));
        }
        DisturbanceSpec::Pulse { amplitude, start_s, width_s } => {
            let _ = writeln!(
                w,
                "# half-sine L2 pulse amplitude·sin(π(t − start)/width) on [start, start + width]"
            );
            let _ = writeln!(w, "amplitude = {}", num(*amplitude));
            let _ = writeln!(w, "start_s = {}", num(*start_s));
            let _ = writeln!(w, "width_s = {}", num(*width_s));
        }
    }
    let _ = writeln!(w);

    let t = &s.timing;
    let _ = writeln!(w, "[timing]");
    let _ = writeln!(w, "# tick rate (communication step h = 1/rate), in (0, 100000] Hz");
    let _ = writeln!(w, "rate_hz = {}", num(t.rate_hz));
    let _ = writeln!(w, "# RK4 substeps per tick, 1..1000");
    let _ = writeln!(w, "substeps = {}", t.substeps);
    let _ = writeln!(w, "# run length in s, (0, 1e6]");
    let _ = writeln!(w, "duration_s = {}", num(t.duration_s));
    let _ = writeln!(w, "# realtime runs: simulated seconds per wall-clock second, (0, 1000]");
    let _ = writeln!(w, "realtime_factor = {}", num(t.realtime_factor));
    let _ = writeln!(w);

    let ic = &s.initial_conditions;
    let _ = writeln!(w, "[initial_conditions]");
    let _ = writeln!(w, "# Monte Carlo sweeps (etcosim sim --monte-carlo; reproduce uses the radius):");
    let _ = writeln!(w, "# count initial states uniform in the ball |x0| ≤ radius, drawn with seed");
    let _ = writeln!(w, "count = {}", ic.count);
    let _ = writeln!(w, "radius = {}", num(ic.radius));
    let _ = writeln!(w, "seed = {}", ic.seed);
    o
}
