//! A small reader over a parsed TOML table that knows the path of every value,
//! so that each mistake is reported as one line naming the field, the value
//! found and what is allowed.

use super::ScenarioError;
use toml::{Table, Value};

/// Reads one TOML table (a scenario section), remembering which keys were used.
pub(crate) struct Section<'a> {
    path: String,
    table: Option<&'a Table>,
    used: Vec<&'static str>,
}

fn show(v: &Value) -> String {
    match v {
        Value::String(s) => format!("{s:?}"),
        other => {
            let s = other.to_string();
            if s.len() > 60 { format!("{}…", &s[..60]) } else { s }
        }
    }
}

impl<'a> Section<'a> {
    /// The section `name` of `root` (absent sections read as empty).
    pub(crate) fn of(root: &'a Table, name: &str) -> Result<Self, ScenarioError> {
        let table = match root.get(name) {
            None => None,
            Some(Value::Table(t)) => Some(t),
            Some(v) => return Err(ScenarioError::new(name, show(v), "a table ([section])")),
        };
        Ok(Self { path: name.to_string(), table, used: Vec::new() })
    }

    /// The top level of the document.
    pub(crate) fn root(root: &'a Table) -> Self {
        Self { path: String::new(), table: Some(root), used: Vec::new() }
    }

    fn field(&self, key: &str) -> String {
        if self.path.is_empty() { key.to_string() } else { format!("{}.{key}", self.path) }
    }

    fn get(&mut self, key: &'static str) -> Option<&'a Value> {
        self.used.push(key);
        self.table.and_then(|t| t.get(key))
    }

    /// Marks keys as known without reading them (for sub-tables read elsewhere).
    pub(crate) fn allow(&mut self, key: &'static str) {
        self.used.push(key);
    }

    /// An error about `key` with value `value`.
    pub(crate) fn err(
        &self,
        key: &str,
        value: impl Into<String>,
        allowed: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::new(self.field(key), value, allowed)
    }

    /// An optional string.
    pub(crate) fn string(&mut self, key: &'static str) -> Result<Option<String>, ScenarioError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.clone())),
            Some(v) => Err(self.err(key, show(v), "a string")),
        }
    }

    /// An optional finite number (integers are accepted as numbers).
    pub(crate) fn number(&mut self, key: &'static str) -> Result<Option<f64>, ScenarioError> {
        let v = match self.get(key) {
            None => return Ok(None),
            Some(v) => v,
        };
        let x = match v {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            _ => return Err(self.err(key, show(v), "a number")),
        };
        if !x.is_finite() {
            return Err(self.err(key, show(v), "a finite number"));
        }
        Ok(Some(x))
    }

    /// An optional number checked against `ok`, with `allowed` describing the range.
    pub(crate) fn number_in(
        &mut self,
        key: &'static str,
        ok: impl Fn(f64) -> bool,
        allowed: &str,
    ) -> Result<Option<f64>, ScenarioError> {
        match self.number(key)? {
            Some(x) if !ok(x) => Err(self.err(key, fmt_num(x), allowed)),
            other => Ok(other),
        }
    }

    /// An optional non-negative integer no larger than `max`.
    pub(crate) fn integer(
        &mut self,
        key: &'static str,
        min: i64,
        max: i64,
    ) -> Result<Option<i64>, ScenarioError> {
        match self.get(key) {
            None => Ok(None),
            Some(Value::Integer(i)) if (min..=max).contains(i) => Ok(Some(*i)),
            Some(v @ Value::Integer(_)) => {
                Err(self.err(key, show(v), format!("an integer in [{min}, {max}]")))
            }
            Some(v) => Err(self.err(key, show(v), format!("an integer in [{min}, {max}]"))),
        }
    }

    /// An optional vector of finite numbers.
    pub(crate) fn vector(&mut self, key: &'static str) -> Result<Option<Vec<f64>>, ScenarioError> {
        let v = match self.get(key) {
            None => return Ok(None),
            Some(v) => v,
        };
        let Value::Array(items) = v else {
            return Err(self.err(key, show(v), "an array of numbers, e.g. [1.0, 0.0]"));
        };
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let x = match item {
                Value::Float(f) => *f,
                Value::Integer(n) => *n as f64,
                other => return Err(self.err(&format!("{key}[{i}]"), show(other), "a number")),
            };
            if !x.is_finite() {
                return Err(self.err(&format!("{key}[{i}]"), show(item), "a finite number"));
            }
            out.push(x);
        }
        Ok(Some(out))
    }

    /// An optional matrix given as an array of rows.
    pub(crate) fn matrix(&mut self, key: &'static str) -> Result<Option<Vec<Vec<f64>>>, ScenarioError> {
        let v = match self.get(key) {
            None => return Ok(None),
            Some(v) => v,
        };
        let shape = "an array of rows, e.g. [[0.0, 1.0], [-2.0, 3.0]]";
        let Value::Array(rows) = v else {
            return Err(self.err(key, show(v), shape));
        };
        let mut out = Vec::with_capacity(rows.len());
        for (i, row) in rows.iter().enumerate() {
            let Value::Array(items) = row else {
                return Err(self.err(&format!("{key}[{i}]"), show(row), "a row: an array of numbers"));
            };
            let mut r = Vec::with_capacity(items.len());
            for (j, item) in items.iter().enumerate() {
                let x = match item {
                    Value::Float(f) => *f,
                    Value::Integer(n) => *n as f64,
                    other => {
                        return Err(self.err(&format!("{key}[{i}][{j}]"), show(other), "a number"));
                    }
                };
                if !x.is_finite() {
                    return Err(self.err(&format!("{key}[{i}][{j}]"), show(item), "a finite number"));
                }
                r.push(x);
            }
            out.push(r);
        }
        Ok(Some(out))
    }

    /// Fails on the first key that was neither read nor allowed.
    pub(crate) fn finish(self, context: &str) -> Result<(), ScenarioError> {
        let Some(t) = self.table else { return Ok(()) };
        for (key, value) in t {
            if !self.used.iter().any(|u| u == key) {
                let mut known: Vec<&str> = self.used.clone();
                known.sort_unstable();
                known.dedup();
                return Err(ScenarioError::new(
                    self.field(key),
                    show(value),
                    format!("nothing: unknown field{context}; known fields: {}", known.join(", ")),
                ));
            }
        }
        Ok(())
    }
}

/// Formats a number the way a user would type it.
pub(crate) fn fmt_num(x: f64) -> String {
    if x == x.trunc() && x.abs() < 1e15 { format!("{x:.1}") } else { format!("{x}") }
}
