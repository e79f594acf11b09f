//! The scenario file as serde types: what may be written where, and of which
//! type. Every section denies unknown fields; values are typed (a finite
//! number, an integer in a range, a vector, a matrix of rows) and a mistake in
//! a type becomes one [`ScenarioError`] line naming the dotted field, the value
//! as written and what is allowed. Ranges, defaults and which fields apply to
//! which kind are the business of [`super::validate`], which reads the values
//! themselves into the scenario's types (so most fields here only declare a type).

use super::ScenarioError;
use serde::Deserialize;
use serde::de::{Deserializer, Error as _, SeqAccess, Visitor};
use std::fmt;
use toml::{Table, Value};

/// The whole file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct File {
    pub name: Option<Text>,
    pub description: Option<Text>,
    #[serde(default)]
    pub plant: PlantFile,
    #[serde(default)]
    pub rule: RuleFile,
    #[serde(default)]
    pub disturbance: DisturbanceFile,
    #[serde(default)]
    pub timing: TimingFile,
    #[serde(default)]
    pub initial_conditions: IcFile,
}

/// The sections of a file, in the order they are checked.
pub(crate) const SECTIONS: [&str; 5] = ["plant", "rule", "disturbance", "timing", "initial_conditions"];

/// `[plant]`: the fields of every model (which apply depends on `model`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([section])")]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct PlantFile {
    pub model: Option<Text>,
    pub x0: Option<Vector>,
    pub k: Option<Num>,
    pub c_bar: Option<Num>,
    pub h_a: Option<Num>,
    pub h_b: Option<Num>,
    pub a: Option<Num>,
    pub b: Option<Num>,
    #[serde(rename = "A")]
    pub a_matrix: Option<Matrix>,
    #[serde(rename = "B")]
    pub b_matrix: Option<Matrix>,
    #[serde(rename = "K")]
    pub k_matrix: Option<Matrix>,
    pub disturbance_gain: Option<Num>,
    pub disturbance_direction: Option<Vector>,
}

/// `[rule]`: the fields of every rule kind (which apply depends on `kind` and the plant).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([section])")]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct RuleFile {
    pub kind: Option<Text>,
    pub period_s: Option<Num>,
    pub sigma: Option<Num>,
    pub c: Option<Num>,
    pub lambda: Option<Num>,
    pub form: Option<Text>,
    pub l_f: Option<Num>,
    pub l_k: Option<Num>,
    pub kappa: Option<Num>,
    pub zeta: Option<Num>,
    pub kappa_hat: Option<Num>,
    pub theta: Option<Num>,
    pub delta_s: Option<Num>,
}

/// `[disturbance]`: the fields of every disturbance kind.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([section])")]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct DisturbanceFile {
    pub kind: Option<Text>,
    pub amplitude: Option<Num>,
    pub omega: Option<Num>,
    pub phase: Option<Num>,
    pub correlation_time_s: Option<Num>,
    pub seed: Option<Int<0, { i64::MAX }>>,
    pub start_s: Option<Num>,
    pub width_s: Option<Num>,
}

/// `[timing]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([section])")]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct TimingFile {
    pub rate_hz: Option<Num>,
    pub substeps: Option<Int<1, { super::limits::MAX_SUBSTEPS }>>,
    pub duration_s: Option<Num>,
    pub realtime_factor: Option<Num>,
}

/// `[initial_conditions]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([section])")]
#[allow(dead_code, reason = "a field that only declares its type")]
pub(crate) struct IcFile {
    pub count: Option<Int<1, 1_000_000>>,
    pub radius: Option<Num>,
    pub seed: Option<Int<0, { i64::MAX }>>,
}

/// A fleet file: a name, a description and `[fleet]`, nothing else (each
/// loop's scenario sets its own plant, rule and timing).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FleetFile {
    pub name: Option<Text>,
    pub description: Option<Text>,
    pub fleet: FleetTable,
}

/// `[fleet]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table ([fleet])")]
pub(crate) struct FleetTable {
    pub loops: Option<Vec<Text>>,
    pub phase: Option<Text>,
}

/// A string.
#[derive(Debug)]
pub(crate) struct Text(pub String);

/// A finite number (integers are accepted as numbers).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Num(pub f64);

/// An integer in `[MIN, MAX]`.
#[derive(Clone, Copy, Debug)]
#[allow(dead_code, reason = "only declares a type")]
pub(crate) struct Int<const MIN: i64, const MAX: i64>(pub i64);

/// An array of finite numbers.
#[derive(Debug)]
pub(crate) struct Vector(pub Vec<f64>);

/// A matrix: an array of rows of finite numbers.
#[derive(Debug)]
pub(crate) struct Matrix(pub Vec<Vec<f64>>);

/// A row of a [`Matrix`].
struct Row(Vec<f64>);

impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::String(s) => Ok(Text(s)),
            _ => Err(D::Error::custom("a string")),
        }
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::Float(x) if x.is_finite() => Ok(Num(x)),
            Value::Float(_) => Err(D::Error::custom("a finite number")),
            Value::Integer(i) => Ok(Num(i as f64)),
            _ => Err(D::Error::custom("a number")),
        }
    }
}

impl<'de, const MIN: i64, const MAX: i64> Deserialize<'de> for Int<MIN, MAX> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        match Value::deserialize(d)? {
            Value::Integer(i) if (MIN..=MAX).contains(&i) => Ok(Int(i)),
            _ => Err(D::Error::custom(format!("an integer in [{MIN}, {MAX}]"))),
        }
    }
}

/// Reads a sequence of `T` (path-tracked per element), mapping each with `f`.
struct SeqVisitor<T, F> {
    expecting: &'static str,
    f: F,
    _t: std::marker::PhantomData<T>,
}
impl<'de, T: Deserialize<'de>, U, F: Fn(T) -> U> Visitor<'de> for SeqVisitor<T, F> {
    type Value = Vec<U>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.expecting)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<U>, A::Error> {
        let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        while let Some(item) = seq.next_element::<T>()? {
            out.push((self.f)(item));
        }
        Ok(out)
    }
}
fn seq<'de, D: Deserializer<'de>, T: Deserialize<'de>, U>(
    d: D,
    expecting: &'static str,
    f: impl Fn(T) -> U,
) -> Result<Vec<U>, D::Error> {
    d.deserialize_seq(SeqVisitor { expecting, f, _t: std::marker::PhantomData })
}
impl<'de> Deserialize<'de> for Vector {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        seq(d, "an array of numbers, e.g. [1.0, 0.0]", |n: Num| n.0).map(Vector)
    }
}
impl<'de> Deserialize<'de> for Row {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        seq(d, "a row: an array of numbers", |n: Num| n.0).map(Row)
    }
}
impl<'de> Deserialize<'de> for Matrix {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        seq(d, "an array of rows, e.g. [[0.0, 1.0], [-2.0, 3.0]]", |r: Row| r.0).map(Matrix)
    }
}

/// A value of the file that does not fit its type.
pub(crate) struct ReadError {
    /// The keys leading to it: the section (or top-level field), then the field.
    pub keys: Vec<String>,
    /// True when the field is not a field of its section at all.
    pub unknown: bool,
    /// The line for the user: field, value as written, the type's `expecting`.
    pub error: ScenarioError,
}

/// Reads the parsed document into [`File`] (or [`FleetFile`]).
pub(crate) fn read<T: serde::de::DeserializeOwned>(root: &Table) -> Result<T, ReadError> {
    serde_path_to_error::deserialize(root.clone()).map_err(|e| {
        use serde_path_to_error::Segment;
        let mut keys = Vec::new();
        let mut value = Some(root);
        let mut at: Option<&Value> = None;
        for segment in e.path().iter() {
            at = match (segment, at) {
                (Segment::Map { key }, None) => value.take().and_then(|t| t.get(key)),
                (Segment::Map { key }, Some(Value::Table(t))) => t.get(key),
                (Segment::Seq { index }, Some(Value::Array(a))) => a.get(*index),
                _ => None,
            };
            if let Segment::Map { key } = segment {
                keys.push(key.clone());
            }
        }
        let field = e.path().to_string();
        let value = at.map_or_else(|| "(missing)".to_string(), show);
        let message = e.into_inner().message().to_string();
        // `invalid type: string "a", expected X`: X is the `expecting` of our type.
        let allowed = match message.strip_prefix("invalid type: ").and_then(|m| m.rsplit_once(", expected "))
        {
            Some((_, expected)) => expected.to_string(),
            None => message.clone(),
        };
        ReadError {
            keys,
            unknown: message.starts_with("unknown field"),
            error: ScenarioError::new(field, value, allowed),
        }
    })
}

/// A value as the user wrote it (strings quoted, long values cut at 60 characters).
pub(crate) fn show(v: &Value) -> String {
    match v {
        Value::String(s) => format!("{s:?}"),
        other => {
            let s = other.to_string();
            match s.char_indices().nth(60) {
                Some((cut, _)) => format!("{}…", &s[..cut]),
                None => s,
            }
        }
    }
}

/// Formats a number the way a user would type it.
pub(crate) fn fmt_num(x: f64) -> String {
    if x == x.trunc() && x.abs() < 1e15 { format!("{x:.1}") } else { format!("{x}") }
}
