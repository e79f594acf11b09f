//! Scenarios: what to simulate, as a TOML file or a built-in name.
//!
//! A scenario names a plant (one of the paper's examples or a linear plant),
//! its initial state, a triggering rule, a disturbance and the timing of the
//! tick grid. Every parameter of the paper's examples and rules defaults to
//! the paper's value for that example and can be overridden. Files are read
//! strictly: an unknown field, a wrong type, a dimension that does not match
//! or a value out of range is reported as one line that names the field, the
//! value and what is allowed ([`ScenarioError`]).
//!
//! ```toml
//! [plant]
//! model = "example1"
//! x0 = [1.0]
//!
//! [rule]
//! kind = "continuous"
//! kappa = 15.0
//!
//! [timing]
//! rate_hz = 1000.0
//! duration_s = 10.0
//! ```

mod build;
mod builtin;
mod fleet;
mod schema;
mod text;
mod validate;

pub use build::paper_design;
pub use builtin::{BUILTINS, DEFAULT_SCENARIO, SOAK_SCENARIO};
pub use fleet::{FleetMember, FleetPhase, FleetSpec, MAX_FLEET_LOOPS};

use builtin::Preset;

use crate::disturbance::Disturbance;
use crate::rule::PerturbationForm;
use crate::{State, state_from};
use serde::{Deserialize, Serialize};

/// A mistake in a scenario: one line naming the field, the value and what is allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The text is not valid TOML.
    #[error("scenario is not valid TOML (line {line}, column {column}): {message}")]
    Syntax {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said.
        message: String,
    },
    /// A field has a bad value, is unknown, or does not fit the others.
    #[error("{field} = {value}: expected {allowed}")]
    Field {
        /// Dotted path of the field, e.g. `rule.c`.
        field: String,
        /// The value found, as written.
        value: String,
        /// What would be accepted.
        allowed: String,
    },
    /// No built-in scenario of that name and no such file.
    #[error("unknown scenario {0:?}: not a built-in (see `etcosim scenarios`) and no such file")]
    Unknown(String),
    /// The file exists but cannot be read as text.
    #[error("scenario file {path:?} cannot be read: {reason}")]
    Unreadable {
        /// The path given.
        path: String,
        /// Why (permission, a directory, not UTF-8…).
        reason: String,
    },
}

impl ScenarioError {
    /// A field error.
    pub fn new(field: impl Into<String>, value: impl Into<String>, allowed: impl Into<String>) -> Self {
        ScenarioError::Field { field: field.into(), value: value.into(), allowed: allowed.into() }
    }
}

/// Which of the paper's examples a plant is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Example {
    /// Example 1.
    One,
    /// Example 2.
    Two,
    /// Example 3.
    Three,
}

impl Example {
    /// 1, 2 or 3.
    pub fn number(self) -> u8 {
        match self {
            Example::One => 1,
            Example::Two => 2,
            Example::Three => 3,
        }
    }
}

/// The plant of a scenario: the `[plant]` table as it is written (`model`
/// names the variant; its `x0` is the scenario's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase", deny_unknown_fields)]
pub enum PlantSpec {
    /// Example 1 with gain `k` and bound constant `c̄`.
    Example1 {
        /// Gain of `u = −k x`.
        k: f64,
        /// `c̄` of `γ3`.
        c_bar: f64,
    },
    /// Example 2 with gain `k`, `c̄` and `h(r) = h_a·r + h_b·sin r`.
    Example2 {
        /// Gain of `u = −k x2`.
        k: f64,
        /// `c̄` of `γ3`.
        c_bar: f64,
        /// Linear part of `h`.
        h_a: f64,
        /// Sine part of `h`.
        h_b: f64,
    },
    /// Example 3 with parameters `a`, `b` and `c̄`.
    Example3 {
        /// Cubic stiffness.
        a: f64,
        /// Damping of `x1`.
        b: f64,
        /// `c̄` of `γ3`.
        c_bar: f64,
    },
    /// Linear plant `ẋ = A x + B u + w`, `u = K x`.
    Linear {
        /// `A`, `n × n`.
        #[serde(rename = "A")]
        a: Vec<Vec<f64>>,
        /// `B`, `n × m`.
        #[serde(rename = "B")]
        b: Vec<Vec<f64>>,
        /// `K`, `m × n`.
        #[serde(rename = "K")]
        k: Vec<Vec<f64>>,
        /// `ĉ` of `γ3(|x|) = ĉ|x|`.
        disturbance_gain: f64,
        /// Direction of a scalar disturbance signal (normalised when used).
        disturbance_direction: Vec<f64>,
    },
}

impl PlantSpec {
    /// The paper's initial state for this plant (`None`: a linear plant must give one).
    pub fn default_x0(&self) -> Option<Vec<f64>> {
        self.example().map(|_| Preset::of(self).x0)
    }
    /// The defaults of the paper's rules on this plant: [`PaperParams::paper`]
    /// with `L_k` the gain `k` for Example 2 (`None`: not an example plant).
    pub fn paper_params(&self) -> Option<PaperParams> {
        let mut p = Preset::of(self).params?;
        if let PlantSpec::Example2 { k, .. } = self {
            p.l_k = *k;
        }
        Some(p)
    }
    /// Scenario name of the model.
    pub fn model(&self) -> &'static str {
        match self {
            PlantSpec::Example1 { .. } => "example1",
            PlantSpec::Example2 { .. } => "example2",
            PlantSpec::Example3 { .. } => "example3",
            PlantSpec::Linear { .. } => "linear",
        }
    }
    /// Which paper example, if any.
    pub fn example(&self) -> Option<Example> {
        match self {
            PlantSpec::Example1 { .. } => Some(Example::One),
            PlantSpec::Example2 { .. } => Some(Example::Two),
            PlantSpec::Example3 { .. } => Some(Example::Three),
            PlantSpec::Linear { .. } => None,
        }
    }
    /// State dimension.
    pub fn n(&self) -> usize {
        match self {
            PlantSpec::Example1 { .. } => 1,
            PlantSpec::Example2 { .. } | PlantSpec::Example3 { .. } => 2,
            PlantSpec::Linear { a, .. } => a.len(),
        }
    }
    /// Input dimension.
    pub fn m(&self) -> usize {
        match self {
            PlantSpec::Linear { b, .. } => b.first().map_or(0, Vec::len),
            _ => 1,
        }
    }
}

/// Which of the paper's rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PaperKind {
    /// Section 3, rule (execution rule).
    Static,
    /// Section 4.1, rule (new execution).
    Continuous,
    /// Section 4.2, rule (discrete execution) with Δ (2 time).
    Discrete,
}

impl PaperKind {
    /// Scenario name.
    pub fn name(self) -> &'static str {
        match self {
            PaperKind::Static => "static",
            PaperKind::Continuous => "continuous",
            PaperKind::Discrete => "discrete",
        }
    }
    /// All three, in the paper's order.
    pub const ALL: [PaperKind; 3] = [PaperKind::Static, PaperKind::Continuous, PaperKind::Discrete];
}

/// Parameters of the paper's rules (those that do not apply to the chosen
/// example or rule are ignored and not written out).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PaperParams {
    /// `c ∈ (0, 1)`.
    pub c: f64,
    /// `λ` of `W = λV`.
    pub lambda: f64,
    /// `L_f` (Examples 2, 3).
    pub l_f: f64,
    /// `L_k` (Example 2).
    pub l_k: f64,
    /// How the Section 4 perturbation enters the rule (see [`PerturbationForm`]).
    pub form: PerturbationForm,
    /// κ of Section 4.1.
    pub kappa: f64,
    /// ζ of Section 4.1.
    pub zeta: f64,
    /// κ̂ of Section 4.2.
    pub kappa_hat: f64,
    /// θ of Section 4.2.
    pub theta: f64,
    /// Δ of Section 4.2, in s.
    pub delta_s: f64,
}

impl PaperParams {
    /// The paper's values for `example` (Section 5).
    pub fn paper(example: Example) -> Self {
        let preset = Preset::all().into_iter().find(|p| p.plant.example() == Some(example));
        preset.and_then(|p| p.params).expect("every example has the paper's parameters")
    }
}

/// The triggering rule of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub enum RuleSpec {
    /// Every `period_s` seconds.
    Periodic {
        /// Period in s.
        period_s: f64,
    },
    /// `|e| ≥ σ|x|`.
    Relative {
        /// σ.
        sigma: f64,
    },
    /// One of the paper's rules.
    Paper {
        /// Which one.
        kind: PaperKind,
        /// Its parameters.
        params: PaperParams,
    },
}

impl RuleSpec {
    /// Scenario name of the rule kind.
    pub fn kind(&self) -> &'static str {
        match self {
            RuleSpec::Periodic { .. } => "periodic",
            RuleSpec::Relative { .. } => "relative",
            RuleSpec::Paper { kind, .. } => kind.name(),
        }
    }
}

/// Timing of the tick grid (and of realtime runs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Tick rate in Hz (`h = 1/rate_hz`).
    pub rate_hz: f64,
    /// RK4 substeps per tick.
    pub substeps: u32,
    /// Duration in s.
    pub duration_s: f64,
    /// Real-time factor: simulated seconds per wall-clock second (realtime mode).
    pub realtime_factor: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self { rate_hz: 1000.0, substeps: 10, duration_s: 10.0, realtime_factor: 1.0 }
    }
}

impl Timing {
    /// Ticks per wall-clock second in realtime mode: the rate times the
    /// real-time factor.
    pub fn wall_rate_hz(&self) -> f64 {
        self.rate_hz * self.realtime_factor
    }

    /// Tick length `h` in s.
    pub fn h(&self) -> f64 {
        1.0 / self.rate_hz
    }
    /// Number of ticks in the run (`duration · rate`, rounded).
    pub fn ticks(&self) -> u64 {
        (self.duration_s * self.rate_hz).round() as u64
    }
}

/// Initial conditions of a Monte Carlo sweep: uniform in the ball `|x0| ≤ radius`
/// (an interval for Example 1, a disc for Examples 2–3, as in the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IcSpec {
    /// Number of initial conditions.
    pub count: usize,
    /// Radius ε of the ball.
    pub radius: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for IcSpec {
    fn default() -> Self {
        Self { count: 100, radius: 1.0, seed: 1 }
    }
}

/// A complete, validated scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name (the built-in's name or the file's `name`).
    pub name: String,
    /// One-line description.
    pub description: String,
    /// The plant.
    pub plant: PlantSpec,
    /// Initial state.
    pub x0: Vec<f64>,
    /// The triggering rule.
    pub rule: RuleSpec,
    /// The disturbance.
    pub disturbance: Disturbance,
    /// The tick grid.
    pub timing: Timing,
    /// Monte Carlo initial conditions.
    pub initial_conditions: IcSpec,
}

/// Limits on timing values (also used by command-line overrides).
pub mod limits {
    /// Largest tick rate.
    pub const MAX_RATE_HZ: f64 = 100_000.0;
    /// Largest duration (about 11.5 days).
    pub const MAX_DURATION_S: f64 = 1.0e6;
    /// Largest number of RK4 substeps per tick.
    pub const MAX_SUBSTEPS: i64 = 1000;
    /// Largest real-time factor.
    pub const MAX_REALTIME_FACTOR: f64 = 1000.0;
}

impl Scenario {
    /// Looks up a built-in by name.
    pub fn builtin(name: &str) -> Option<Scenario> {
        builtin::lookup(name)
    }

    /// A built-in by name, or else a TOML file at that path.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some(s) = Scenario::builtin(name_or_path) {
            return Ok(s);
        }
        match std::fs::read_to_string(name_or_path) {
            Ok(text) => {
                let stem = std::path::Path::new(name_or_path)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                Scenario::from_toml(&text, &stem)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                Err(ScenarioError::Unknown(name_or_path.to_string()))
            }
            Err(e) => {
                let reason = match e.kind() {
                    std::io::ErrorKind::InvalidData => "it is not UTF-8 text".to_string(),
                    _ => e.to_string(),
                };
                Err(ScenarioError::Unreadable { path: name_or_path.to_string(), reason })
            }
        }
    }

    /// The fleet a file describes, if `name_or_path` is a file with a
    /// `[fleet]` table (`None`: a built-in, a plain scenario file, or a file
    /// that [`Scenario::load`] will report on).
    pub fn load_fleet(name_or_path: &str) -> Result<Option<FleetSpec>, ScenarioError> {
        if Scenario::builtin(name_or_path).is_some() {
            return Ok(None);
        }
        let Ok(text) = std::fs::read_to_string(name_or_path) else { return Ok(None) };
        let path = std::path::Path::new(name_or_path);
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let folder = path.parent().unwrap_or(std::path::Path::new(""));
        Scenario::fleet_from_toml(&text, folder, &stem)
    }

    /// Parses and validates a fleet file from TOML text (`None`: it has no
    /// `[fleet]` table, or is not TOML). Relative loop entries are files in `folder`.
    pub fn fleet_from_toml(
        text: &str,
        folder: &std::path::Path,
        fallback_name: &str,
    ) -> Result<Option<FleetSpec>, ScenarioError> {
        match text.parse::<toml::Table>() {
            Ok(root) if fleet::is_fleet(&root) => fleet::fleet(&root, folder, fallback_name).map(Some),
            _ => Ok(None),
        }
    }

    /// Parses and validates a scenario from TOML text. `fallback_name` is used
    /// when the file has no `name`.
    pub fn from_toml(text: &str, fallback_name: &str) -> Result<Scenario, ScenarioError> {
        let root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((1, 1));
            ScenarioError::Syntax { line, column, message: e.message().trim().to_string() }
        })?;
        validate::scenario(&root, fallback_name)
    }

    /// The scenario as commented TOML that parses back to the same scenario.
    pub fn to_toml(&self) -> String {
        text::write(self)
    }

    /// Checks the cross-field constraints (also after command-line overrides).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        validate::check(self)
    }

    /// Sets the duration (from `--duration`), checking its range.
    pub fn set_duration(&mut self, seconds: f64) -> Result<(), ScenarioError> {
        validate::duration("--duration", seconds)?;
        self.timing.duration_s = seconds;
        Ok(())
    }

    /// Sets the tick rate (from `--rate`), checking its range.
    pub fn set_rate(&mut self, hz: f64) -> Result<(), ScenarioError> {
        validate::rate("--rate", hz)?;
        self.timing.rate_hz = hz;
        Ok(())
    }

    /// Sets the real-time factor (from `--realtime-factor`), checking its range.
    pub fn set_realtime_factor(&mut self, factor: f64) -> Result<(), ScenarioError> {
        validate::realtime_factor("--realtime-factor", factor)?;
        self.timing.realtime_factor = factor;
        Ok(())
    }

    /// The initial state as a padded vector.
    pub fn x0_state(&self) -> State {
        state_from(&self.x0)
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(before.len(), |i| before.len() - i - 1) + 1;
    (line, column)
}

#[cfg(test)]
mod tests;
