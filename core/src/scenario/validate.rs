//! From the file's serde types to a checked [`Scenario`]: which fields apply
//! to which kind, the defaults of omitted fields, and every range, each
//! mistake one [`ScenarioError`] line naming the field, the value and what is
//! allowed. [`check`] holds the cross-field constraints that command-line
//! overrides must also meet.

use super::builtin::Preset;
use super::schema::{self, File, Num, PlantFile, RuleFile, SECTIONS};
use super::schema::{fmt_num, show};
use super::{Example, IcSpec, PaperKind, PlantSpec, RuleSpec, Scenario, ScenarioError, Timing, limits};
use crate::disturbance::Disturbance;
use crate::plant::SectorNonlinearity;
use crate::{MAX_INPUT, MAX_STATE};
use serde::{Serialize, de::DeserializeOwned};
use toml::{Table, Value};

type Result<T> = std::result::Result<T, ScenarioError>;

/// Fields of the top level.
const TOP: [&str; 7] =
    ["name", "description", "plant", "rule", "disturbance", "timing", "initial_conditions"];

/// The fields `value` is written with: those of its type, or of its kind.
fn fields_of(value: &impl Serialize) -> Vec<String> {
    Table::try_from(value).map(|t| t.keys().cloned().collect()).unwrap_or_default()
}

/// `default` with the fields the file's `section` sets (but `skip`) replaced:
/// read once the schema has typed them and [`only_known`] admitted them.
fn filled<T: Serialize + DeserializeOwned>(
    root: &Table,
    section: &str,
    default: &T,
    skip: &str,
) -> Result<T> {
    let error = |e: &dyn std::fmt::Display| ScenarioError::new(section, "(its fields)", e.to_string());
    let mut table = Table::try_from(default).map_err(|e| error(&e))?;
    if let Some(given) = root.get(section).and_then(Value::as_table) {
        table.extend(given.iter().filter(|(k, _)| k.as_str() != skip).map(|(k, v)| (k.clone(), v.clone())));
    }
    table.try_into().map_err(|e: toml::de::Error| error(&e))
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

/// A string field as written, if it is one.
fn raw_str<'a>(root: &'a Table, section: &str, key: &str) -> Option<&'a str> {
    root.get(section)?.as_table()?.get(key)?.as_str()
}

fn example_of(model: &str) -> Option<Example> {
    Preset::named(model)?.plant.example()
}

/// The default rule kind for plant `model`.
fn default_rule_kind(model: &str) -> &'static str {
    if example_of(model).is_some() { "static" } else { "relative" }
}

/// The known fields of `section` as the file sets its kinds, with the context
/// that names those kinds in an unknown-field message (`None`: a kind is itself wrong).
fn known(root: &Table, section: &str) -> Option<(Vec<String>, String)> {
    let model = raw_str(root, "plant", "model").unwrap_or("example1");
    let names = |f: &[&str]| f.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    Some(match section {
        "" => (names(&TOP), " at the top level".to_string()),
        "plant" => {
            let fields = fields_of(&Preset::named(model)?.plant);
            (names(&["x0"]).into_iter().chain(fields).collect(), format!(" for plant model {model:?}"))
        }
        "rule" => {
            let kind = raw_str(root, "rule", "kind").unwrap_or(default_rule_kind(model));
            Preset::named(model)?;
            (names(&rule_fields(kind, example_of(model))?), format!(" for rule kind {kind:?} on {model}"))
        }
        "disturbance" => {
            let kind = raw_str(root, "disturbance", "kind").unwrap_or("bound-cos");
            (fields_of(&Disturbance::default_of(kind)?), format!(" for disturbance kind {kind:?}"))
        }
        "timing" => (fields_of(&Timing::default()), String::new()),
        "initial_conditions" => (fields_of(&IcSpec::default()), String::new()),
        _ => return None,
    })
}

/// Fails on the first field of `section` (`""`: the top level) that is not known there.
fn only_known(root: &Table, section: &str) -> Result<()> {
    let table = if section.is_empty() { Some(root) } else { root.get(section).and_then(Value::as_table) };
    let (Some(table), Some((mut fields, context))) = (table, known(root, section)) else { return Ok(()) };
    for (key, value) in table {
        if !fields.contains(key) {
            fields.sort_unstable();
            let field = if section.is_empty() { key.clone() } else { format!("{section}.{key}") };
            return fail(
                field,
                show(value),
                format!("nothing: unknown field{context}; known fields: {}", fields.join(", ")),
            );
        }
    }
    Ok(())
}

/// Reads and checks the parsed document `root`.
pub(crate) fn scenario(root: &Table, fallback_name: &str) -> Result<Scenario> {
    // A section written as an array would otherwise be read as a struct's fields in order.
    if let Some(v) = root.get("fleet") {
        return Err(ScenarioError::new(
            "fleet",
            show(v),
            "no [fleet] table in a loop's scenario (fleets do not nest; `etcosim run FILE` runs a fleet file)",
        ));
    }
    for s in SECTIONS {
        if let Some(v) = root.get(s).filter(|v| !v.is_table()) {
            return Err(ScenarioError::new(s, show(v), "a table ([section])"));
        }
    }
    let file = schema::read(root).map_err(|e| {
        // A field that is not one of its section's kind reads as unknown, whatever its type.
        let section = match e.keys.as_slice() {
            [_] => Some(""),
            [s, k, ..] => known(root, s).filter(|(f, _)| e.unknown || !f.contains(k)).map(|_| s.as_str()),
            _ => None,
        };
        match section.map(|s| only_known(root, s)) {
            Some(Err(unknown)) => unknown,
            _ => e.error,
        }
    })?;
    only_known(root, "")?;
    let File { name, description, plant, rule, disturbance, .. } = file;
    let (plant, x0) = plant_spec(root, plant)?;
    let rule = rule_spec(root, rule, &plant)?;
    let kind = disturbance.kind.map_or_else(|| "bound-cos".to_string(), |t| t.0);
    let Some(default) = Disturbance::default_of(&kind) else {
        return Err(kind_error("disturbance.kind", &kind, &one_of(Disturbance::KINDS)));
    };
    only_known(root, "disturbance")?;
    in_range(root, "disturbance", &kind)?;
    let disturbance = filled(root, "disturbance", &default, "kind")?;
    // Timing's ranges are checked in `check`, as flags can change them.
    let timing = filled(root, "timing", &Timing::default(), "")?;
    in_range(root, "initial_conditions", "")?;
    let initial_conditions = filled(root, "initial_conditions", &IcSpec::default(), "")?;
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

/// What a number may be: a test, and what it allows in words.
struct Range {
    ok: fn(f64) -> bool,
    allowed: &'static str,
}

/// The range of number `key` in `section` of kind `kind`: a test and what it allows.
/// Rule numbers are checked on the whole scenario by [`check`] (`rule.c`'s range
/// depends on the plant), and so are timing numbers, as flags can change them.
fn range(section: &str, kind: &str, key: &str) -> Option<Range> {
    let r = |ok: fn(f64) -> bool, allowed| Some(Range { ok, allowed });
    match (section, kind, key) {
        ("plant", _, "k") => r(|v| v > 0.0, "a gain k > 0"),
        ("plant", "example2", "c_bar") => r(|v| v > 0.0 && v < 0.2, "c_bar in (0, 0.2) (c0 = 5·c_bar < 1)"),
        ("plant", _, "c_bar") => r(|v| v > 0.0 && v < 1.0, "c_bar in (0, 1)"),
        ("plant", _, "a") => r(|v| v > 0.0, "a > 0"),
        ("plant", _, "b") => r(|v| v > 0.25, "b > 1/4 (the paper's condition for Q)"),
        ("plant", _, "disturbance_gain") => r(|v| v >= 0.0, "ĉ ≥ 0"),
        ("disturbance", "sin" | "pulse", "amplitude") => r(|v| v.abs() <= 1e6, "|amplitude| ≤ 1e6"),
        ("disturbance", _, "amplitude") => {
            r(|v| (0.0..=1.0).contains(&v), "a fraction of the admissible bound γ3 in [0, 1]")
        }
        ("disturbance", _, "omega") => r(|v| v >= 0.0, "ω ≥ 0 rad/s"),
        ("disturbance", _, "correlation_time_s") => r(|v| v >= 1e-6, "a knot spacing ≥ 1e-6 s"),
        ("disturbance", _, "start_s") => r(|v| v >= 0.0, "a start time ≥ 0 s"),
        ("disturbance", _, "width_s") => r(|v| v > 0.0, "a width > 0 s"),
        ("rule", _, "period_s") => r(|v| v > 0.0, "a period > 0 s"),
        ("rule", _, "sigma") => r(|v| v > 0.0, "σ > 0"),
        ("rule", _, "lambda") => r(|v| v > 0.0, "λ > 0"),
        ("rule", _, "l_f") => r(|v| v > 0.0, "L_f > 0"),
        ("rule", _, "l_k") => r(|v| v > 0.0, "L_k > 0"),
        ("rule", _, "kappa") => r(|v| v >= 0.0, "κ ≥ 0"),
        ("rule", _, "zeta") => r(|v| v > 0.0, "ζ > 0 (1/s)"),
        ("rule", _, "kappa_hat") => r(|v| v >= 0.0, "κ̂ ≥ 0"),
        ("rule", _, "theta") => r(|v| v > 0.0, "θ > 0"),
        ("rule", _, "delta_s") => r(|v| v > 0.0, "Δ > 0 s"),
        ("initial_conditions", _, "radius") => r(|v| v > 0.0, "a radius ε > 0"),
        _ => None,
    }
}

/// Checks `section.key = x` against its [`range`], if it has one.
fn within(section: &str, kind: &str, key: &str, x: f64) -> Result<()> {
    match range(section, kind, key) {
        Some(Range { ok, allowed }) if !ok(x) => fail(format!("{section}.{key}"), fmt_num(x), allowed),
        _ => Ok(()),
    }
}

/// Checks every number of `section` that has a [`range`].
fn in_range(root: &Table, section: &str, kind: &str) -> Result<()> {
    let Some(table) = root.get(section).and_then(Value::as_table) else { return Ok(()) };
    for (key, value) in table {
        if let Some(x) = value.as_float().or(value.as_integer().map(|i| i as f64)) {
            within(section, kind, key, x)?;
        }
    }
    Ok(())
}

/// The value given, or the default.
fn or(v: Option<Num>, default: f64) -> f64 {
    v.map_or(default, |n| n.0)
}

fn fail<T>(field: impl Into<String>, value: impl Into<String>, allowed: impl Into<String>) -> Result<T> {
    Err(ScenarioError::new(field, value, allowed))
}

/// `one of "a", "b"`.
fn one_of<'a>(names: impl IntoIterator<Item = &'a str>) -> String {
    let quoted: Vec<String> = names.into_iter().map(|n| format!("{n:?}")).collect();
    format!("one of {}", quoted.join(", "))
}

fn kind_error(field: &str, kind: &str, allowed: &str) -> ScenarioError {
    ScenarioError::new(field, format!("{kind:?}"), allowed)
}

fn plant_spec(root: &Table, mut p: PlantFile) -> Result<(PlantSpec, Vec<f64>)> {
    let model = p.model.take().map_or_else(|| "example1".to_string(), |t| t.0);
    let Some(Preset { plant: default, .. }) = Preset::named(&model) else {
        return Err(kind_error("plant.model", &model, &one_of(Preset::all().map(|p| p.plant.model()))));
    };
    only_known(root, "plant")?;
    in_range(root, "plant", &model)?;
    let plant = match default {
        PlantSpec::Linear { .. } => linear(&mut p)?,
        paper => filled(root, "plant", &paper, "x0")?,
    };
    if let PlantSpec::Example2 { h_a, h_b, .. } = plant
        && let h = (SectorNonlinearity { a: h_a, b: h_b })
        && (h.c1() < 1.0 - 1e-12 || h.c2() > 2.0 + 1e-12)
    {
        let sector =
            "h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2], i.e. 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2";
        return fail("plant.h_b", fmt_num(h_b), format!("{sector} (h_a = {})", fmt_num(h_a)));
    }
    let n = plant.n();
    let x0 = match p.x0 {
        Some(schema::Vector(v)) if v.len() != n => {
            let allowed = format!("{n} entries (the state dimension of {})", plant.model());
            return Err(ScenarioError::new("plant.x0", format!("{v:?}"), allowed));
        }
        Some(schema::Vector(v)) => v,
        None => plant.default_x0().ok_or_else(|| {
            ScenarioError::new("plant.x0", "(missing)", format!("{n} entries for a linear plant"))
        })?,
    };
    Ok((plant, x0))
}

/// The dimensions of a linear plant: `A` n×n, `B` n×m, `K` m×n, a direction of n entries.
fn linear(p: &mut PlantFile) -> Result<PlantSpec> {
    let rows = |m: &[Vec<f64>], name: &str, want: usize, allowed: String| match m
        .iter()
        .position(|row| row.len() != want)
    {
        Some(i) => fail(format!("plant.{name}[{i}]"), format!("{} entries", m[i].len()), allowed),
        None => Ok(()),
    };
    let given = |m: Option<schema::Matrix>, name: &str, what: &str| match m {
        Some(m) => Ok(m.0),
        None => fail(format!("plant.{name}"), "(missing)", what),
    };
    let a = given(p.a_matrix.take(), "A", "the n×n matrix A of a linear plant")?;
    let n = a.len();
    if n == 0 || n > MAX_STATE {
        return fail("plant.A", format!("{n} rows"), format!("between 1 and {MAX_STATE} rows"));
    }
    rows(&a, "A", n, format!("{n} entries (A must be square)"))?;
    let b = given(p.b_matrix.take(), "B", "the n×m matrix B of a linear plant")?;
    if b.len() != n {
        return fail("plant.B", format!("{} rows", b.len()), format!("{n} rows (A is {n}×{n})"));
    }
    let m = b[0].len();
    if m == 0 || m > MAX_INPUT {
        return fail("plant.B[0]", format!("{m} entries"), format!("between 1 and {MAX_INPUT} inputs"));
    }
    rows(&b, "B", m, format!("{m} entries (as B[0])"))?;
    let k = given(p.k_matrix.take(), "K", "the m×n gain K of u = K·x")?;
    if k.len() != m {
        return fail("plant.K", format!("{} rows", k.len()), format!("{m} rows (B has {m} columns)"));
    }
    rows(&k, "K", n, format!("{n} entries (A is {n}×{n})"))?;
    let disturbance_direction = match &p.disturbance_direction {
        Some(schema::Vector(d)) if d.len() != n => {
            return fail("plant.disturbance_direction", format!("{d:?}"), format!("{n} entries"));
        }
        Some(schema::Vector(d)) if d.iter().all(|v| *v == 0.0) => {
            return fail("plant.disturbance_direction", format!("{d:?}"), "a non-zero vector");
        }
        Some(schema::Vector(d)) => d.clone(),
        None => vec![1.0; n],
    };
    Ok(PlantSpec::Linear { a, b, k, disturbance_gain: or(p.disturbance_gain, 0.0), disturbance_direction })
}

fn rule_spec(root: &Table, r: RuleFile, plant: &PlantSpec) -> Result<RuleSpec> {
    let kind = r.kind.map_or_else(|| default_rule_kind(plant.model()).to_string(), |t| t.0);
    if rule_fields(&kind, Some(Example::One)).is_none() {
        let kinds = ["periodic", "relative"].into_iter().chain(PaperKind::ALL.map(PaperKind::name));
        return Err(kind_error("rule.kind", &kind, &one_of(kinds)));
    }
    if rule_fields(&kind, plant.example()).is_none() {
        let allowed = "\"periodic\" or \"relative\" for a linear plant (the paper's rules are instantiated for examples 1–3)";
        return Err(kind_error("rule.kind", &kind, allowed));
    }
    only_known(root, "rule")?;
    // The ranges of the rule's numbers are checked in `check`.
    Ok(match kind.as_str() {
        "periodic" => RuleSpec::Periodic { period_s: or(r.period_s, Preset::of(plant).period_s) },
        "relative" => RuleSpec::Relative { sigma: or(r.sigma, Preset::of(plant).sigma) },
        paper => {
            if let Some(form) = r.form.filter(|f| !["additive", "lyapunov"].contains(&f.0.as_str())) {
                return Err(kind_error("rule.form", &form.0, "\"additive\" or \"lyapunov\""));
            }
            let kind = PaperKind::ALL.into_iter().find(|k| k.name() == paper).expect("a kind of rule_fields");
            let defaults = plant.paper_params().expect("rule_fields admits paper rules on examples only");
            RuleSpec::Paper { kind, params: filled(root, "rule", &defaults, "kind")? }
        }
    })
}

/// Checks `field = x` is in `(0, max]`: `what in (0, max]unit` is allowed.
fn up_to(field: &str, x: f64, max: f64, what: &str, unit: &str) -> Result<()> {
    if x.is_finite() && x > 0.0 && x <= max {
        Ok(())
    } else {
        fail(field, fmt_num(x), format!("{what} in (0, {max}]{unit}"))
    }
}

/// Checks a tick rate given as `field` (a command-line flag or a file field).
pub(crate) fn rate(field: &str, hz: f64) -> Result<()> {
    up_to(field, hz, limits::MAX_RATE_HZ, "a rate", " Hz")
}

/// Checks a duration given as `field`.
pub(crate) fn duration(field: &str, s: f64) -> Result<()> {
    up_to(field, s, limits::MAX_DURATION_S, "a duration", " s")
}

/// Checks a real-time factor given as `field`.
pub(crate) fn realtime_factor(field: &str, f: f64) -> Result<()> {
    up_to(field, f, limits::MAX_REALTIME_FACTOR, "a factor", "")
}

/// The cross-field constraints of a whole scenario (also after command-line overrides).
pub(crate) fn check(s: &Scenario) -> Result<()> {
    let t = &s.timing;
    rate("timing.rate_hz", t.rate_hz)?;
    duration("timing.duration_s", t.duration_s)?;
    if t.duration_s * t.rate_hz < 1.0 {
        return fail(
            "timing.duration_s",
            fmt_num(t.duration_s),
            format!("at least one tick (≥ {} s at {} Hz)", 1.0 / t.rate_hz, fmt_num(t.rate_hz)),
        );
    }
    if t.duration_s * t.rate_hz > 1e10 {
        return fail("timing.duration_s", fmt_num(t.duration_s), "at most 1e10 ticks (duration × rate)");
    }
    realtime_factor("timing.realtime_factor", t.realtime_factor)?;
    check_rule(&s.plant, &s.rule)?;
    if s.x0.len() != s.plant.n() {
        return fail(
            "plant.x0",
            format!("{:?}", s.x0),
            format!("{} entries (the plant's state dimension)", s.plant.n()),
        );
    }
    Ok(())
}

fn check_rule(plant: &PlantSpec, rule: &RuleSpec) -> Result<()> {
    let (kind, p) = match rule {
        RuleSpec::Periodic { period_s } => return within("rule", "", "period_s", *period_s),
        RuleSpec::Relative { sigma } => return within("rule", "", "sigma", *sigma),
        RuleSpec::Paper { kind, params } => (kind, params),
    };
    let (hi, why) = match plant {
        PlantSpec::Example1 { c_bar, .. } => (1.0 - c_bar, " (c + c_bar < 1 for example1)"),
        PlantSpec::Example2 { c_bar, .. } => {
            (1.0 - 5.0 * c_bar, " (c < 1 − c0 with c0 = 5·c_bar for example2)")
        }
        PlantSpec::Example3 { c_bar, .. } => (1.0 - c_bar, " (c < 1 − c_bar for example3)"),
        PlantSpec::Linear { .. } => {
            return fail(
                "rule.kind",
                format!("{:?}", kind.name()),
                "periodic or relative for a linear plant (the paper's rules are instantiated for examples 1–3)",
            );
        }
    };
    if !(p.c > 0.0 && p.c < hi) {
        return fail("rule.c", fmt_num(p.c), format!("c in (0, {}){why}", fmt_num_short(hi)));
    }
    // The fields of the kind on the example that has them all: every parameter
    // is checked, whichever plant uses it, in the order a file lists them.
    let values = Table::try_from(p).map_err(|e| ScenarioError::new("rule", "(its fields)", e.to_string()))?;
    for key in rule_fields(kind.name(), Some(Example::Two)).unwrap_or_default() {
        if let Some(x) = values.get(key).and_then(Value::as_float) {
            within("rule", "", key, x)?;
        }
    }
    Ok(())
}

fn fmt_num_short(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}
