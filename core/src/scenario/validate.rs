//! From the file's serde types to a checked [`Scenario`]: which fields apply
//! to which kind, the defaults of omitted fields, and every range, each
//! mistake one [`ScenarioError`] line naming the field, the value and what is
//! allowed. [`check`] holds the cross-field constraints that command-line
//! overrides must also meet.

use super::schema::{
    self, DisturbanceFile, File, IcFile, Num, PlantFile, RuleFile, SECTIONS, Step, TimingFile,
};
use super::schema::{fmt_num, show};
use super::{
    DisturbanceSpec, Example, IcSpec, PaperKind, PaperParams, PlantSpec, RuleSpec, Scenario, ScenarioError,
    Timing, builtin, limits,
};
use crate::plant::SectorNonlinearity;
use crate::rule::PerturbationForm;
use crate::{MAX_INPUT, MAX_STATE};
use toml::{Table, Value};

type Result<T> = std::result::Result<T, ScenarioError>;

/// Fields of the top level.
const TOP: [&str; 7] =
    ["name", "description", "plant", "rule", "disturbance", "timing", "initial_conditions"];

/// The fields of plant `model`, or `None` for a model that does not exist.
fn plant_fields(model: &str) -> Option<&'static [&'static str]> {
    Some(match model {
        "example1" => &["model", "x0", "k", "c_bar"],
        "example2" => &["model", "x0", "k", "c_bar", "h_a", "h_b"],
        "example3" => &["model", "x0", "a", "b", "c_bar"],
        "linear" => &["model", "x0", "A", "B", "K", "disturbance_gain", "disturbance_direction"],
        _ => return None,
    })
}

/// The fields of rule `kind` on `example` (`None`: a linear plant), or `None`
/// for a kind that does not exist or does not apply.
fn rule_fields(kind: &str, example: Option<Example>) -> Option<Vec<&'static str>> {
    let mut f = vec!["kind"];
    match kind {
        "periodic" => f.push("period_s"),
        "relative" => f.push("sigma"),
        "static" | "continuous" | "discrete" => {
            let example = example?;
            f.extend(["c", "lambda", "form"]);
            if example != Example::One {
                f.push("l_f");
            }
            if example == Example::Two {
                f.push("l_k");
            }
            match kind {
                "continuous" => f.extend(["kappa", "zeta"]),
                "discrete" => f.extend(["kappa_hat", "theta", "delta_s"]),
                _ => {}
            }
        }
        _ => return None,
    }
    Some(f)
}

/// The fields of disturbance `kind`.
fn disturbance_fields(kind: &str) -> Option<&'static [&'static str]> {
    Some(match kind {
        "zero" => &["kind"],
        "bound-sin" | "bound-cos" | "sin" => &["kind", "amplitude", "omega", "phase"],
        "noise" => &["kind", "amplitude", "correlation_time_s", "seed"],
        "pulse" => &["kind", "amplitude", "start_s", "width_s"],
        _ => return None,
    })
}

/// A string field as written, if it is one.
fn raw_str<'a>(root: &'a Table, section: &str, key: &str) -> Option<&'a str> {
    root.get(section)?.as_table()?.get(key)?.as_str()
}

fn example_of(model: &str) -> Option<Example> {
    Some(match model {
        "example1" => Example::One,
        "example2" => Example::Two,
        "example3" => Example::Three,
        _ => return None,
    })
}

/// The default rule kind for plant `model`.
fn default_rule_kind(model: &str) -> &'static str {
    if example_of(model).is_some() { "static" } else { "relative" }
}

/// The known fields of `section` as the file sets its kinds, with the context
/// that names those kinds in an unknown-field message (`None`: a kind is itself wrong).
fn known(root: &Table, section: &str) -> Option<(Vec<&'static str>, String)> {
    let model = raw_str(root, "plant", "model").unwrap_or("example1");
    Some(match section {
        "" => (TOP.to_vec(), " at the top level".to_string()),
        "plant" => (plant_fields(model)?.to_vec(), format!(" for plant model {model:?}")),
        "rule" => {
            let kind = raw_str(root, "rule", "kind").unwrap_or(default_rule_kind(model));
            plant_fields(model)?;
            (rule_fields(kind, example_of(model))?, format!(" for rule kind {kind:?} on {model}"))
        }
        "disturbance" => {
            let kind = raw_str(root, "disturbance", "kind").unwrap_or("bound-cos");
            (disturbance_fields(kind)?.to_vec(), format!(" for disturbance kind {kind:?}"))
        }
        "timing" => (vec!["rate_hz", "substeps", "duration_s", "realtime_factor"], String::new()),
        "initial_conditions" => (vec!["count", "radius", "seed"], String::new()),
        _ => return None,
    })
}

/// Fails on the first field of `section` (`""`: the top level) that is not known there.
fn only_known(root: &Table, section: &str) -> Result<()> {
    let table = if section.is_empty() { Some(root) } else { root.get(section).and_then(Value::as_table) };
    let (Some(table), Some((mut fields, context))) = (table, known(root, section)) else { return Ok(()) };
    for (key, value) in table {
        if !fields.contains(&key.as_str()) {
            fields.sort_unstable();
            let field = if section.is_empty() { key.clone() } else { format!("{section}.{key}") };
            return Err(ScenarioError::new(
                field,
                show(value),
                format!("nothing: unknown field{context}; known fields: {}", fields.join(", ")),
            ));
        }
    }
    Ok(())
}

/// Reads and checks the parsed document `root`.
pub(crate) fn scenario(root: &Table, fallback_name: &str) -> Result<Scenario> {
    // A section written as an array would otherwise be read as a struct's fields in order.
    for s in SECTIONS {
        if let Some(v) = root.get(s).filter(|v| !v.is_table()) {
            return Err(ScenarioError::new(s, show(v), "a table ([section])"));
        }
    }
    let file = schema::read(root).map_err(|e| {
        // A field that is not one of its section's kind reads as unknown, whatever its type.
        let section = match e.path.as_slice() {
            [Step::Key(_)] => Some(""),
            [Step::Key(s), Step::Key(k), ..] => known(root, s)
                .filter(|(fields, _)| e.unknown || !fields.contains(&k.as_str()))
                .map(|_| s.as_str()),
            _ => None,
        };
        match section.map(|s| only_known(root, s)) {
            Some(Err(unknown)) => unknown,
            _ => ScenarioError::from((root, e)),
        }
    })?;
    only_known(root, "")?;
    let File { name, description, plant, rule, disturbance, timing, initial_conditions } = file;
    let (plant, x0) = plant_spec(root, plant)?;
    let rule = rule_spec(root, rule, &plant)?;
    let disturbance = disturbance_spec(root, disturbance)?;
    let timing = timing_spec(timing)?;
    let initial_conditions = ic_spec(initial_conditions)?;
    let scenario = Scenario {
        name: name.map_or_else(|| fallback_name.to_string(), |t| t.0),
        description: description.map(|t| t.0).unwrap_or_default(),
        plant,
        x0,
        rule,
        disturbance,
        timing,
        initial_conditions,
    };
    check(&scenario)?;
    Ok(scenario)
}

/// `field = value` checked against `ok`, or the default `or`.
fn num(field: &str, v: Option<Num>, or: f64, ok: impl Fn(f64) -> bool, allowed: &str) -> Result<f64> {
    match v {
        Some(Num(x)) if !ok(x) => Err(ScenarioError::new(field, fmt_num(x), allowed)),
        Some(Num(x)) => Ok(x),
        None => Ok(or),
    }
}

fn any(_: f64) -> bool {
    true
}

fn positive(x: f64) -> bool {
    x > 0.0
}

fn kind_error(field: &str, kind: &str, allowed: &str) -> ScenarioError {
    ScenarioError::new(field, format!("{kind:?}"), allowed)
}

fn plant_spec(root: &Table, p: PlantFile) -> Result<(PlantSpec, Vec<f64>)> {
    let model = p.model.map_or_else(|| "example1".to_string(), |t| t.0);
    if plant_fields(&model).is_none() {
        return Err(kind_error(
            "plant.model",
            &model,
            "one of \"example1\", \"example2\", \"example3\", \"linear\"",
        ));
    }
    only_known(root, "plant")?;
    let plant = match example_of(&model).map(PlantSpec::paper) {
        Some(PlantSpec::Example1 { k, c_bar }) => PlantSpec::Example1 {
            k: num("plant.k", p.k, k, positive, "a gain k > 0")?,
            c_bar: num("plant.c_bar", p.c_bar, c_bar, |v| v > 0.0 && v < 1.0, "c_bar in (0, 1)")?,
        },
        Some(PlantSpec::Example2 { k, c_bar, h_a, h_b }) => {
            let k = num("plant.k", p.k, k, positive, "a gain k > 0")?;
            let c_bar = num(
                "plant.c_bar",
                p.c_bar,
                c_bar,
                |v| v > 0.0 && v < 0.2,
                "c_bar in (0, 0.2) (c0 = 5·c_bar < 1)",
            )?;
            let h_a = num("plant.h_a", p.h_a, h_a, any, "")?;
            let h_b = num("plant.h_b", p.h_b, h_b, any, "")?;
            let h = SectorNonlinearity { a: h_a, b: h_b };
            if h.c1() < 1.0 - 1e-12 || h.c2() > 2.0 + 1e-12 {
                return Err(ScenarioError::new(
                    "plant.h_b",
                    fmt_num(h_b),
                    format!(
                        "h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2], i.e. 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2 (h_a = {})",
                        fmt_num(h_a)
                    ),
                ));
            }
            PlantSpec::Example2 { k, c_bar, h_a, h_b }
        }
        Some(PlantSpec::Example3 { a, b, c_bar }) => PlantSpec::Example3 {
            a: num("plant.a", p.a, a, positive, "a > 0")?,
            b: num("plant.b", p.b, b, |v| v > 0.25, "b > 1/4 (the paper's condition for Q)")?,
            c_bar: num("plant.c_bar", p.c_bar, c_bar, |v| v > 0.0 && v < 1.0, "c_bar in (0, 1)")?,
        },
        _ => linear(p.a_matrix, p.b_matrix, p.k_matrix, p.disturbance_gain, p.disturbance_direction)?,
    };
    let n = plant.n();
    let x0 = match p.x0 {
        Some(schema::Vector(v)) if v.len() != n => {
            return Err(ScenarioError::new(
                "plant.x0",
                format!("{v:?}"),
                format!("{n} entries (the state dimension of {})", plant.model()),
            ));
        }
        Some(schema::Vector(v)) => v,
        None => plant.default_x0().ok_or_else(|| {
            ScenarioError::new("plant.x0", "(missing)", format!("{n} entries for a linear plant"))
        })?,
    };
    Ok((plant, x0))
}

fn linear(
    a: Option<schema::Matrix>,
    b: Option<schema::Matrix>,
    k: Option<schema::Matrix>,
    gain: Option<Num>,
    direction: Option<schema::Vector>,
) -> Result<PlantSpec> {
    let rows = |m: &[Vec<f64>], name: &str, want: usize, allowed: &dyn Fn(usize) -> String| -> Result<()> {
        for (i, row) in m.iter().enumerate() {
            if row.len() != want {
                return Err(ScenarioError::new(
                    format!("plant.{name}[{i}]"),
                    format!("{} entries", row.len()),
                    allowed(want),
                ));
            }
        }
        Ok(())
    };
    let missing = |name: &str, what: &str| ScenarioError::new(format!("plant.{name}"), "(missing)", what);
    let a = a.ok_or_else(|| missing("A", "the n×n matrix A of a linear plant"))?.0;
    let n = a.len();
    if n == 0 || n > MAX_STATE {
        return Err(ScenarioError::new(
            "plant.A",
            format!("{n} rows"),
            format!("between 1 and {MAX_STATE} rows"),
        ));
    }
    rows(&a, "A", n, &|n| format!("{n} entries (A must be square)"))?;
    let b = b.ok_or_else(|| missing("B", "the n×m matrix B of a linear plant"))?.0;
    if b.len() != n {
        return Err(ScenarioError::new(
            "plant.B",
            format!("{} rows", b.len()),
            format!("{n} rows (A is {n}×{n})"),
        ));
    }
    let m = b[0].len();
    if m == 0 || m > MAX_INPUT {
        return Err(ScenarioError::new(
            "plant.B[0]",
            format!("{m} entries"),
            format!("between 1 and {MAX_INPUT} inputs"),
        ));
    }
    rows(&b, "B", m, &|m| format!("{m} entries (as B[0])"))?;
    let k = k.ok_or_else(|| missing("K", "the m×n gain K of u = K·x"))?.0;
    if k.len() != m {
        return Err(ScenarioError::new(
            "plant.K",
            format!("{} rows", k.len()),
            format!("{m} rows (B has {m} columns)"),
        ));
    }
    rows(&k, "K", n, &|n| format!("{n} entries (A is {n}×{n})"))?;
    let disturbance_gain = num("plant.disturbance_gain", gain, 0.0, |v| v >= 0.0, "ĉ ≥ 0")?;
    let disturbance_direction = match direction {
        Some(schema::Vector(d)) => {
            if d.len() != n {
                return Err(ScenarioError::new(
                    "plant.disturbance_direction",
                    format!("{d:?}"),
                    format!("{n} entries"),
                ));
            }
            if d.iter().all(|v| *v == 0.0) {
                return Err(ScenarioError::new(
                    "plant.disturbance_direction",
                    format!("{d:?}"),
                    "a non-zero vector",
                ));
            }
            d
        }
        None => vec![1.0; n],
    };
    Ok(PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction })
}

fn rule_spec(root: &Table, r: RuleFile, plant: &PlantSpec) -> Result<RuleSpec> {
    let kind = r.kind.map_or_else(|| default_rule_kind(plant.model()).to_string(), |t| t.0);
    let example = plant.example();
    if rule_fields(&kind, Some(Example::One)).is_none() {
        return Err(kind_error(
            "rule.kind",
            &kind,
            "one of \"periodic\", \"relative\", \"static\", \"continuous\", \"discrete\"",
        ));
    }
    if rule_fields(&kind, example).is_none() {
        return Err(kind_error(
            "rule.kind",
            &kind,
            "\"periodic\" or \"relative\" for a linear plant (the paper's rules are instantiated for examples 1–3)",
        ));
    }
    only_known(root, "rule")?;
    Ok(match kind.as_str() {
        "periodic" => RuleSpec::Periodic {
            period_s: num(
                "rule.period_s",
                r.period_s,
                builtin::default_period(plant),
                positive,
                "a period > 0 s",
            )?,
        },
        "relative" => RuleSpec::Relative {
            sigma: num("rule.sigma", r.sigma, builtin::default_sigma(plant), positive, "σ > 0")?,
        },
        paper => {
            let kind = PaperKind::ALL.into_iter().find(|k| k.name() == paper).expect("a kind of rule_fields");
            let d = plant.paper_params().expect("rule_fields admits paper rules on examples only");
            let form = match r.form.as_ref().map(|t| t.0.as_str()) {
                None => d.form,
                Some("additive") => PerturbationForm::Additive,
                Some("lyapunov") => PerturbationForm::Lyapunov,
                Some(other) => return Err(kind_error("rule.form", other, "\"additive\" or \"lyapunov\"")),
            };
            // `c` is checked against the plant's `c_bar` in `check`.
            let params = PaperParams {
                c: num("rule.c", r.c, d.c, any, "")?,
                lambda: num("rule.lambda", r.lambda, d.lambda, positive, "λ > 0")?,
                form,
                l_f: num("rule.l_f", r.l_f, d.l_f, positive, "L_f > 0")?,
                l_k: num("rule.l_k", r.l_k, d.l_k, positive, "L_k > 0")?,
                kappa: num("rule.kappa", r.kappa, d.kappa, |v| v >= 0.0, "κ ≥ 0")?,
                zeta: num("rule.zeta", r.zeta, d.zeta, positive, "ζ > 0 (1/s)")?,
                kappa_hat: num("rule.kappa_hat", r.kappa_hat, d.kappa_hat, |v| v >= 0.0, "κ̂ ≥ 0")?,
                theta: num("rule.theta", r.theta, d.theta, positive, "θ > 0")?,
                delta_s: num("rule.delta_s", r.delta_s, d.delta_s, positive, "Δ > 0 s")?,
            };
            RuleSpec::Paper { kind, params }
        }
    })
}

fn disturbance_spec(root: &Table, d: DisturbanceFile) -> Result<DisturbanceSpec> {
    let kind = d.kind.map_or_else(|| "bound-cos".to_string(), |t| t.0);
    let Some(default) = DisturbanceSpec::default_of(&kind) else {
        return Err(kind_error(
            "disturbance.kind",
            &kind,
            "one of \"zero\", \"bound-sin\", \"bound-cos\", \"noise\", \"sin\", \"pulse\"",
        ));
    };
    only_known(root, "disturbance")?;
    let fraction = |or| {
        num(
            "disturbance.amplitude",
            d.amplitude,
            or,
            |v| (0.0..=1.0).contains(&v),
            "a fraction of the admissible bound γ3 in [0, 1]",
        )
    };
    let amplitude =
        |or| num("disturbance.amplitude", d.amplitude, or, |v: f64| v.abs() <= 1e6, "|amplitude| ≤ 1e6");
    let omega = |or| num("disturbance.omega", d.omega, or, |v| v >= 0.0, "ω ≥ 0 rad/s");
    let phase = |or| num("disturbance.phase", d.phase, or, any, "");
    Ok(match default {
        DisturbanceSpec::Zero => DisturbanceSpec::Zero,
        DisturbanceSpec::BoundSin { amplitude: a, omega: w, phase: p } => {
            DisturbanceSpec::BoundSin { amplitude: fraction(a)?, omega: omega(w)?, phase: phase(p)? }
        }
        DisturbanceSpec::BoundCos { amplitude: a, omega: w, phase: p } => {
            DisturbanceSpec::BoundCos { amplitude: fraction(a)?, omega: omega(w)?, phase: phase(p)? }
        }
        DisturbanceSpec::Noise { amplitude: a, correlation_time_s, seed } => DisturbanceSpec::Noise {
            amplitude: fraction(a)?,
            correlation_time_s: num(
                "disturbance.correlation_time_s",
                d.correlation_time_s,
                correlation_time_s,
                |v| v >= 1e-6,
                "a knot spacing ≥ 1e-6 s",
            )?,
            seed: d.seed.map_or(seed, |s| s.0 as u64),
        },
        DisturbanceSpec::Sin { amplitude: a, omega: w, phase: p } => {
            DisturbanceSpec::Sin { amplitude: amplitude(a)?, omega: omega(w)?, phase: phase(p)? }
        }
        DisturbanceSpec::Pulse { amplitude: a, start_s, width_s } => DisturbanceSpec::Pulse {
            amplitude: amplitude(a)?,
            start_s: num("disturbance.start_s", d.start_s, start_s, |v| v >= 0.0, "a start time ≥ 0 s")?,
            width_s: num("disturbance.width_s", d.width_s, width_s, positive, "a width > 0 s")?,
        },
    })
}

fn timing_spec(t: TimingFile) -> Result<Timing> {
    let d = Timing::default();
    Ok(Timing {
        rate_hz: num("timing.rate_hz", t.rate_hz, d.rate_hz, rate_ok, &rate_allowed())?,
        substeps: t.substeps.map_or(d.substeps, |s| s.0 as u32),
        duration_s: num("timing.duration_s", t.duration_s, d.duration_s, duration_ok, &duration_allowed())?,
        realtime_factor: num(
            "timing.realtime_factor",
            t.realtime_factor,
            d.realtime_factor,
            factor_ok,
            &factor_allowed(),
        )?,
    })
}

fn ic_spec(ic: IcFile) -> Result<IcSpec> {
    let d = IcSpec::default();
    Ok(IcSpec {
        count: ic.count.map_or(d.count, |c| c.0 as usize),
        radius: num("initial_conditions.radius", ic.radius, d.radius, positive, "a radius ε > 0")?,
        seed: ic.seed.map_or(d.seed, |s| s.0 as u64),
    })
}

fn rate_ok(hz: f64) -> bool {
    hz.is_finite() && hz > 0.0 && hz <= limits::MAX_RATE_HZ
}
fn rate_allowed() -> String {
    format!("a rate in (0, {}] Hz", limits::MAX_RATE_HZ)
}
fn duration_ok(s: f64) -> bool {
    s.is_finite() && s > 0.0 && s <= limits::MAX_DURATION_S
}
fn duration_allowed() -> String {
    format!("a duration in (0, {}] s", limits::MAX_DURATION_S)
}
fn factor_ok(f: f64) -> bool {
    f.is_finite() && f > 0.0 && f <= limits::MAX_REALTIME_FACTOR
}
fn factor_allowed() -> String {
    format!("a factor in (0, {}]", limits::MAX_REALTIME_FACTOR)
}

/// Checks a tick rate given as `field` (a command-line flag or a file field).
pub(crate) fn rate(field: &str, hz: f64) -> Result<()> {
    if rate_ok(hz) { Ok(()) } else { Err(ScenarioError::new(field, fmt_num(hz), rate_allowed())) }
}

/// Checks a duration given as `field`.
pub(crate) fn duration(field: &str, s: f64) -> Result<()> {
    if duration_ok(s) { Ok(()) } else { Err(ScenarioError::new(field, fmt_num(s), duration_allowed())) }
}

/// Checks a real-time factor given as `field`.
pub(crate) fn realtime_factor(field: &str, f: f64) -> Result<()> {
    if factor_ok(f) { Ok(()) } else { Err(ScenarioError::new(field, fmt_num(f), factor_allowed())) }
}

/// The cross-field constraints of a whole scenario (also after command-line overrides).
pub(crate) fn check(s: &Scenario) -> Result<()> {
    let t = &s.timing;
    rate("timing.rate_hz", t.rate_hz)?;
    duration("timing.duration_s", t.duration_s)?;
    if t.duration_s * t.rate_hz < 1.0 {
        return Err(ScenarioError::new(
            "timing.duration_s",
            fmt_num(t.duration_s),
            format!("at least one tick (≥ {} s at {} Hz)", 1.0 / t.rate_hz, fmt_num(t.rate_hz)),
        ));
    }
    if t.duration_s * t.rate_hz > 1e10 {
        return Err(ScenarioError::new(
            "timing.duration_s",
            fmt_num(t.duration_s),
            "at most 1e10 ticks (duration × rate)",
        ));
    }
    realtime_factor("timing.realtime_factor", t.realtime_factor)?;
    check_rule(&s.plant, &s.rule)?;
    if s.x0.len() != s.plant.n() {
        return Err(ScenarioError::new(
            "plant.x0",
            format!("{:?}", s.x0),
            format!("{} entries (the plant's state dimension)", s.plant.n()),
        ));
    }
    Ok(())
}

fn check_rule(plant: &PlantSpec, rule: &RuleSpec) -> Result<()> {
    let above = |field: &str, v: f64, ok: bool, allowed: &str| {
        if ok { Ok(()) } else { Err(ScenarioError::new(field, fmt_num(v), allowed)) }
    };
    let (kind, p) = match rule {
        RuleSpec::Periodic { period_s } => {
            return above("rule.period_s", *period_s, *period_s > 0.0, "a period > 0 s");
        }
        RuleSpec::Relative { sigma } => return above("rule.sigma", *sigma, *sigma > 0.0, "σ > 0"),
        RuleSpec::Paper { kind, params } => (kind, params),
    };
    let (hi, why) = match plant {
        PlantSpec::Example1 { c_bar, .. } => (1.0 - c_bar, " (c + c_bar < 1 for example1)"),
        PlantSpec::Example2 { c_bar, .. } => {
            (1.0 - 5.0 * c_bar, " (c < 1 − c0 with c0 = 5·c_bar for example2)")
        }
        PlantSpec::Example3 { c_bar, .. } => (1.0 - c_bar, " (c < 1 − c_bar for example3)"),
        PlantSpec::Linear { .. } => {
            return Err(ScenarioError::new(
                "rule.kind",
                format!("{:?}", kind.name()),
                "periodic or relative for a linear plant (the paper's rules are instantiated for examples 1–3)",
            ));
        }
    };
    above("rule.c", p.c, p.c > 0.0 && p.c < hi, &format!("c in (0, {}){why}", fmt_num_short(hi)))?;
    above("rule.lambda", p.lambda, p.lambda > 0.0, "λ > 0")?;
    above("rule.l_f", p.l_f, p.l_f > 0.0, "L_f > 0")?;
    above("rule.l_k", p.l_k, p.l_k > 0.0, "L_k > 0")?;
    match kind {
        PaperKind::Static => Ok(()),
        PaperKind::Continuous => {
            above("rule.kappa", p.kappa, p.kappa >= 0.0, "κ ≥ 0")?;
            above("rule.zeta", p.zeta, p.zeta > 0.0, "ζ > 0 (1/s)")
        }
        PaperKind::Discrete => {
            above("rule.kappa_hat", p.kappa_hat, p.kappa_hat >= 0.0, "κ̂ ≥ 0")?;
            above("rule.theta", p.theta, p.theta > 0.0, "θ > 0")?;
            above("rule.delta_s", p.delta_s, p.delta_s > 0.0, "Δ > 0 s")
        }
    }
}

fn fmt_num_short(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}
