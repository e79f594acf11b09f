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

mod builtin;
mod reader;
mod text;

pub use builtin::{BUILTINS, DEFAULT_SCENARIO, SOAK_SCENARIO};

use crate::closed_loop::LoopModel;
use crate::controller::ControllerModel;
use crate::disturbance::Disturbance;
use crate::plant::{Example1, Example2, Example3, Linear, PlantModel, SectorNonlinearity};
use crate::rule::{PaperDesign, PaperRule, Periodic, Perturbation, PerturbationForm, Relative, RuleModel};
use crate::{Dist, MAX_INPUT, MAX_STATE, State, state_from};
use nalgebra::SMatrix;
use reader::{Section, fmt_num};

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
    /// From 1, 2 or 3.
    pub fn from_number(n: u8) -> Option<Self> {
        match n {
            1 => Some(Example::One),
            2 => Some(Example::Two),
            3 => Some(Example::Three),
            _ => None,
        }
    }
}

/// The plant of a scenario.
#[derive(Clone, Debug, PartialEq)]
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
        a: Vec<Vec<f64>>,
        /// `B`, `n × m`.
        b: Vec<Vec<f64>>,
        /// `K`, `m × n`.
        k: Vec<Vec<f64>>,
        /// `ĉ` of `γ3(|x|) = ĉ|x|`.
        disturbance_gain: f64,
        /// Direction of a scalar disturbance signal (normalised when used).
        disturbance_direction: Vec<f64>,
    },
}

impl PlantSpec {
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
#[derive(Clone, Debug, PartialEq)]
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
        match example {
            // k = 1, ε = 1, c = 0.5, c̄ = 0.45, λ = 0.5, κ = 15, ζ = 1.6, κ̂ = 1.5, θ = 1, Δ = 1.1
            Example::One => PaperParams {
                c: 0.5,
                lambda: 0.5,
                l_f: 1.0,
                l_k: 1.0,
                form: PerturbationForm::Additive,
                kappa: 15.0,
                zeta: 1.6,
                kappa_hat: 1.5,
                theta: 1.0,
                delta_s: 1.1,
            },
            // ε = 1, λ = 1e-3, c = 0.7, c̄ = 0.05, κ = κ̂ = 50, ζ = θ = 1, Δ = 4
            Example::Two => PaperParams {
                c: 0.7,
                lambda: 1e-3,
                l_f: 1.0,
                l_k: 1.0,
                form: PerturbationForm::Additive,
                kappa: 50.0,
                zeta: 1.0,
                kappa_hat: 50.0,
                theta: 1.0,
                delta_s: 4.0,
            },
            // a = 1, b = 10, c = 0.5, c̄ = 0.45, κ = 10, κ̂ = 10, ζ = 1, θ = 5, Δ = 1, λ = 1
            Example::Three => PaperParams {
                c: 0.5,
                lambda: 1.0,
                l_f: 1.0,
                l_k: std::f64::consts::SQRT_2,
                form: PerturbationForm::Additive,
                kappa: 10.0,
                zeta: 1.0,
                kappa_hat: 10.0,
                theta: 5.0,
                delta_s: 1.0,
            },
        }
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

/// The disturbance of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub enum DisturbanceSpec {
    /// `w = 0`.
    Zero,
    /// `amplitude·γ3(|x|)·sin(ω t + φ)`.
    BoundSin {
        /// Fraction of the bound, in [0, 1].
        amplitude: f64,
        /// ω in rad/s.
        omega: f64,
        /// φ in rad.
        phase: f64,
    },
    /// `amplitude·γ3(|x|)·cos(ω t + φ)`.
    BoundCos {
        /// Fraction of the bound, in [0, 1].
        amplitude: f64,
        /// ω in rad/s.
        omega: f64,
        /// φ in rad.
        phase: f64,
    },
    /// Seeded bounded noise.
    Noise {
        /// Fraction of the bound, in [0, 1].
        amplitude: f64,
        /// Knot spacing in s.
        correlation_time_s: f64,
        /// Seed.
        seed: u64,
    },
    /// `amplitude·sin(ω t + φ)`, not scaled by the state (outside the theory).
    Sin {
        /// Amplitude.
        amplitude: f64,
        /// ω in rad/s.
        omega: f64,
        /// φ in rad.
        phase: f64,
    },
    /// Finite-energy half-sine pulse.
    Pulse {
        /// Peak value.
        amplitude: f64,
        /// Start in s.
        start_s: f64,
        /// Duration in s.
        width_s: f64,
    },
}

impl DisturbanceSpec {
    /// Scenario name of the kind.
    pub fn kind(&self) -> &'static str {
        match self {
            DisturbanceSpec::Zero => "zero",
            DisturbanceSpec::BoundSin { .. } => "bound-sin",
            DisturbanceSpec::BoundCos { .. } => "bound-cos",
            DisturbanceSpec::Noise { .. } => "noise",
            DisturbanceSpec::Sin { .. } => "sin",
            DisturbanceSpec::Pulse { .. } => "pulse",
        }
    }

    /// The default of each kind (`bound-*` at the full bound, ω = 1 rad/s).
    pub fn default_of(kind: &str) -> Option<Self> {
        Some(match kind {
            "zero" => DisturbanceSpec::Zero,
            "bound-sin" => DisturbanceSpec::BoundSin { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            "bound-cos" => DisturbanceSpec::BoundCos { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            "noise" => DisturbanceSpec::Noise { amplitude: 1.0, correlation_time_s: 0.05, seed: 1 },
            "sin" => DisturbanceSpec::Sin { amplitude: 0.1, omega: 1.0, phase: 0.0 },
            "pulse" => DisturbanceSpec::Pulse { amplitude: 0.5, start_s: 1.0, width_s: 2.0 },
            _ => return None,
        })
    }

    /// All kind names.
    pub const KINDS: [&'static str; 6] = ["zero", "bound-sin", "bound-cos", "noise", "sin", "pulse"];
}

/// Timing of the tick grid (and of realtime runs).
#[derive(Clone, Debug, PartialEq)]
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
#[derive(Clone, Debug, PartialEq)]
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
    pub disturbance: DisturbanceSpec,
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

    /// Parses and validates a scenario from TOML text. `fallback_name` is used
    /// when the file has no `name`.
    pub fn from_toml(text: &str, fallback_name: &str) -> Result<Scenario, ScenarioError> {
        let root: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((1, 1));
            ScenarioError::Syntax { line, column, message: e.message().trim().to_string() }
        })?;
        parse_root(&root, fallback_name)
    }

    /// The scenario as commented TOML that parses back to the same scenario.
    pub fn to_toml(&self) -> String {
        text::write(self)
    }

    /// Checks the cross-field constraints (also after command-line overrides).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        validate_timing(&self.timing)?;
        validate_rule(&self.plant, &self.rule)?;
        if self.x0.len() != self.plant.n() {
            return Err(ScenarioError::new(
                "plant.x0",
                format!("{:?}", self.x0),
                format!("{} entries (the plant's state dimension)", self.plant.n()),
            ));
        }
        Ok(())
    }

    /// Sets the duration (from `--duration`), checking its range.
    pub fn set_duration(&mut self, seconds: f64) -> Result<(), ScenarioError> {
        check_duration("--duration", seconds)?;
        self.timing.duration_s = seconds;
        Ok(())
    }

    /// Sets the tick rate (from `--rate`), checking its range.
    pub fn set_rate(&mut self, hz: f64) -> Result<(), ScenarioError> {
        check_rate("--rate", hz)?;
        self.timing.rate_hz = hz;
        Ok(())
    }

    /// Sets the real-time factor (from `--realtime-factor`), checking its range.
    pub fn set_realtime_factor(&mut self, factor: f64) -> Result<(), ScenarioError> {
        if !(factor.is_finite() && factor > 0.0 && factor <= limits::MAX_REALTIME_FACTOR) {
            return Err(ScenarioError::new(
                "--realtime-factor",
                fmt_num(factor),
                format!("a factor in (0, {}]", limits::MAX_REALTIME_FACTOR),
            ));
        }
        self.timing.realtime_factor = factor;
        Ok(())
    }

    /// The initial state as a padded vector.
    pub fn x0_state(&self) -> State {
        state_from(&self.x0)
    }

    /// Builds the executable loop (plant, controller, rule, disturbance).
    pub fn loop_model(&self) -> LoopModel {
        let (plant, controller) = match &self.plant {
            PlantSpec::Example1 { k, c_bar } => {
                (PlantModel::Example1(Example1 { k: *k, c_bar: *c_bar }), ControllerModel::Example1 { k: *k })
            }
            PlantSpec::Example2 { k, c_bar, h_a, h_b } => (
                PlantModel::Example2(Example2 { h: SectorNonlinearity { a: *h_a, b: *h_b }, c_bar: *c_bar }),
                ControllerModel::Example2 { k: *k },
            ),
            PlantSpec::Example3 { a, b, c_bar } => {
                (PlantModel::Example3(Example3 { a: *a, b: *b, c_bar: *c_bar }), ControllerModel::Example3)
            }
            PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction } => {
                let n = a.len();
                let m = b.first().map_or(0, Vec::len);
                let mut am = SMatrix::<f64, MAX_STATE, MAX_STATE>::zeros();
                let mut bm = SMatrix::<f64, MAX_STATE, MAX_INPUT>::zeros();
                let mut km = SMatrix::<f64, MAX_INPUT, MAX_STATE>::zeros();
                for i in 0..n {
                    for j in 0..n {
                        am[(i, j)] = a[i][j];
                    }
                    for j in 0..m {
                        bm[(i, j)] = b[i][j];
                        km[(j, i)] = k[j][i];
                    }
                }
                let mut d = Dist::zeros();
                d.as_mut_slice()[..n].copy_from_slice(disturbance_direction);
                let norm = d.norm();
                if norm > 0.0 {
                    d /= norm;
                }
                (
                    PlantModel::Linear(Linear {
                        n,
                        m,
                        a: am,
                        b: bm,
                        disturbance_gain: *disturbance_gain,
                        direction: d,
                    }),
                    ControllerModel::Linear { k: km },
                )
            }
        };
        let rule = match &self.rule {
            RuleSpec::Periodic { period_s } => RuleModel::Periodic(Periodic { period: *period_s }),
            RuleSpec::Relative { sigma } => RuleModel::Relative(Relative { sigma: *sigma }),
            RuleSpec::Paper { kind, params } => RuleModel::Paper(PaperRule {
                design: paper_design(&self.plant, params),
                perturbation: match kind {
                    PaperKind::Static => Perturbation::Static,
                    PaperKind::Continuous => {
                        Perturbation::Continuous { kappa: params.kappa, zeta: params.zeta }
                    }
                    PaperKind::Discrete => {
                        Perturbation::discrete(params.kappa_hat, params.theta, params.delta_s)
                    }
                },
            }),
        };
        let q = self.plant.n().max(1);
        let disturbance = match &self.disturbance {
            DisturbanceSpec::Zero => Disturbance::Zero,
            DisturbanceSpec::BoundSin { amplitude, omega, phase } => {
                Disturbance::BoundSin { amplitude: *amplitude, omega: *omega, phase: *phase }
            }
            DisturbanceSpec::BoundCos { amplitude, omega, phase } => {
                Disturbance::BoundCos { amplitude: *amplitude, omega: *omega, phase: *phase }
            }
            DisturbanceSpec::Noise { amplitude, correlation_time_s, seed } => Disturbance::Noise {
                amplitude: *amplitude,
                correlation_time: *correlation_time_s,
                seed: *seed,
                components: if matches!(self.plant, PlantSpec::Linear { .. }) { q } else { 1 },
            },
            DisturbanceSpec::Sin { amplitude, omega, phase } => {
                Disturbance::Sin { amplitude: *amplitude, omega: *omega, phase: *phase }
            }
            DisturbanceSpec::Pulse { amplitude, start_s, width_s } => {
                Disturbance::Pulse { amplitude: *amplitude, start: *start_s, width: *width_s }
            }
        };
        LoopModel { plant, controller, rule, disturbance }
    }
}

/// The paper's design for `plant` with `params` (only for example plants).
pub fn paper_design(plant: &PlantSpec, params: &PaperParams) -> PaperDesign {
    match plant {
        PlantSpec::Example1 { k, .. } => {
            PaperDesign::Example1 { c: params.c, lambda: params.lambda, k: *k, form: params.form }
        }
        PlantSpec::Example2 { h_a, h_b, .. } => PaperDesign::Example2 {
            c: params.c,
            lambda: params.lambda,
            l_f: params.l_f,
            l_k: params.l_k,
            c2: SectorNonlinearity { a: *h_a, b: *h_b }.c2(),
            form: params.form,
        },
        PlantSpec::Example3 { a, b, .. } => PaperDesign::Example3 {
            c: params.c,
            lambda: params.lambda,
            l_f: params.l_f,
            a: *a,
            b: *b,
            form: params.form,
        },
        PlantSpec::Linear { .. } => unreachable!("validation rejects paper rules on linear plants"),
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(before.len(), |i| before.len() - i - 1) + 1;
    (line, column)
}

fn check_rate(field: &str, hz: f64) -> Result<(), ScenarioError> {
    if hz.is_finite() && hz > 0.0 && hz <= limits::MAX_RATE_HZ {
        Ok(())
    } else {
        Err(ScenarioError::new(field, fmt_num(hz), format!("a rate in (0, {}] Hz", limits::MAX_RATE_HZ)))
    }
}

fn check_duration(field: &str, s: f64) -> Result<(), ScenarioError> {
    if s.is_finite() && s > 0.0 && s <= limits::MAX_DURATION_S {
        Ok(())
    } else {
        Err(ScenarioError::new(field, fmt_num(s), format!("a duration in (0, {}] s", limits::MAX_DURATION_S)))
    }
}

fn validate_timing(t: &Timing) -> Result<(), ScenarioError> {
    check_rate("timing.rate_hz", t.rate_hz)?;
    check_duration("timing.duration_s", t.duration_s)?;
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
    if !(t.realtime_factor.is_finite()
        && t.realtime_factor > 0.0
        && t.realtime_factor <= limits::MAX_REALTIME_FACTOR)
    {
        return Err(ScenarioError::new(
            "timing.realtime_factor",
            fmt_num(t.realtime_factor),
            format!("a factor in (0, {}]", limits::MAX_REALTIME_FACTOR),
        ));
    }
    Ok(())
}

fn validate_rule(plant: &PlantSpec, rule: &RuleSpec) -> Result<(), ScenarioError> {
    match rule {
        RuleSpec::Periodic { period_s } => {
            if !(*period_s > 0.0) {
                return Err(ScenarioError::new("rule.period_s", fmt_num(*period_s), "a period > 0 s"));
            }
        }
        RuleSpec::Relative { sigma } => {
            if !(*sigma > 0.0) {
                return Err(ScenarioError::new("rule.sigma", fmt_num(*sigma), "σ > 0"));
            }
        }
        RuleSpec::Paper { kind, params } => {
            let p = params;
            let c_ok = |hi: f64, why: &str| -> Result<(), ScenarioError> {
                if p.c > 0.0 && p.c < hi {
                    Ok(())
                } else {
                    Err(ScenarioError::new(
                        "rule.c",
                        fmt_num(p.c),
                        format!("c in (0, {}){why}", fmt_num_short(hi)),
                    ))
                }
            };
            match plant {
                PlantSpec::Example1 { c_bar, .. } => {
                    c_ok(1.0 - c_bar, " (c + c_bar < 1 for example1)")?;
                }
                PlantSpec::Example2 { c_bar, .. } => {
                    c_ok(1.0 - 5.0 * c_bar, " (c < 1 − c0 with c0 = 5·c_bar for example2)")?;
                }
                PlantSpec::Example3 { c_bar, .. } => {
                    c_ok(1.0 - c_bar, " (c < 1 − c_bar for example3)")?;
                }
                PlantSpec::Linear { .. } => {
                    return Err(ScenarioError::new(
                        "rule.kind",
                        format!("{:?}", kind.name()),
                        "periodic or relative for a linear plant (the paper's rules are instantiated for examples 1–3)",
                    ));
                }
            }
            if !(p.lambda > 0.0) {
                return Err(ScenarioError::new("rule.lambda", fmt_num(p.lambda), "λ > 0"));
            }
            if !(p.l_f > 0.0) {
                return Err(ScenarioError::new("rule.l_f", fmt_num(p.l_f), "L_f > 0"));
            }
            if !(p.l_k > 0.0) {
                return Err(ScenarioError::new("rule.l_k", fmt_num(p.l_k), "L_k > 0"));
            }
            match kind {
                PaperKind::Static => {}
                PaperKind::Continuous => {
                    if !(p.kappa >= 0.0) {
                        return Err(ScenarioError::new("rule.kappa", fmt_num(p.kappa), "κ ≥ 0"));
                    }
                    if !(p.zeta > 0.0) {
                        return Err(ScenarioError::new("rule.zeta", fmt_num(p.zeta), "ζ > 0 (1/s)"));
                    }
                }
                PaperKind::Discrete => {
                    if !(p.kappa_hat >= 0.0) {
                        return Err(ScenarioError::new("rule.kappa_hat", fmt_num(p.kappa_hat), "κ̂ ≥ 0"));
                    }
                    if !(p.theta > 0.0) {
                        return Err(ScenarioError::new("rule.theta", fmt_num(p.theta), "θ > 0"));
                    }
                    if !(p.delta_s > 0.0) {
                        return Err(ScenarioError::new("rule.delta_s", fmt_num(p.delta_s), "Δ > 0 s"));
                    }
                }
            }
        }
    }
    Ok(())
}

fn fmt_num_short(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

fn parse_root(root: &toml::Table, fallback_name: &str) -> Result<Scenario, ScenarioError> {
    let mut top = Section::root(root);
    let name = top.string("name")?.unwrap_or_else(|| fallback_name.to_string());
    let description = top.string("description")?.unwrap_or_default();
    for s in ["plant", "rule", "disturbance", "timing", "initial_conditions"] {
        top.allow(s);
    }
    top.finish(" at the top level")?;

    let (plant, x0) = parse_plant(root)?;
    let rule = parse_rule(root, &plant)?;
    let disturbance = parse_disturbance(root)?;
    let timing = parse_timing(root)?;
    let initial_conditions = parse_ics(root)?;
    let scenario = Scenario { name, description, plant, x0, rule, disturbance, timing, initial_conditions };
    scenario.validate()?;
    Ok(scenario)
}

fn positive(x: f64) -> bool {
    x > 0.0
}

fn parse_plant(root: &toml::Table) -> Result<(PlantSpec, Vec<f64>), ScenarioError> {
    let mut s = Section::of(root, "plant")?;
    let model = s.string("model")?.unwrap_or_else(|| "example1".to_string());
    let plant = match model.as_str() {
        "example1" => PlantSpec::Example1 {
            k: s.number_in("k", positive, "a gain k > 0")?.unwrap_or(1.0),
            c_bar: s.number_in("c_bar", |v| v > 0.0 && v < 1.0, "c_bar in (0, 1)")?.unwrap_or(0.45),
        },
        "example2" => {
            let k = s.number_in("k", positive, "a gain k > 0")?.unwrap_or(1.0);
            let c_bar = s
                .number_in("c_bar", |v| v > 0.0 && v < 0.2, "c_bar in (0, 0.2) (c0 = 5·c_bar < 1)")?
                .unwrap_or(0.05);
            let h_a = s.number("h_a")?.unwrap_or(1.5);
            let h_b = s.number("h_b")?.unwrap_or(0.5);
            let h = SectorNonlinearity { a: h_a, b: h_b };
            if h.c1() < 1.0 - 1e-12 || h.c2() > 2.0 + 1e-12 {
                return Err(s.err(
                    "h_b",
                    fmt_num(h_b),
                    format!(
                        "h(r) = h_a·r + h_b·sin r in the paper's sector [1, 2], i.e. 1 ≤ h_a − |h_b| and h_a + |h_b| ≤ 2 (h_a = {})",
                        fmt_num(h_a)
                    ),
                ));
            }
            PlantSpec::Example2 { k, c_bar, h_a, h_b }
        }
        "example3" => PlantSpec::Example3 {
            a: s.number_in("a", positive, "a > 0")?.unwrap_or(1.0),
            b: s.number_in("b", |v| v > 0.25, "b > 1/4 (the paper's condition for Q)")?.unwrap_or(10.0),
            c_bar: s.number_in("c_bar", |v| v > 0.0 && v < 1.0, "c_bar in (0, 1)")?.unwrap_or(0.45),
        },
        "linear" => parse_linear(&mut s)?,
        other => {
            return Err(s.err(
                "model",
                format!("{other:?}"),
                "one of \"example1\", \"example2\", \"example3\", \"linear\"",
            ));
        }
    };
    let n = plant.n();
    let x0 = match s.vector("x0")? {
        Some(v) => {
            if v.len() != n {
                return Err(s.err(
                    "x0",
                    format!("{v:?}"),
                    format!("{n} entries (the state dimension of {})", plant.model()),
                ));
            }
            v
        }
        None => match plant {
            PlantSpec::Example1 { .. } => vec![1.0],
            PlantSpec::Example2 { .. } | PlantSpec::Example3 { .. } => vec![0.87, 0.5],
            PlantSpec::Linear { .. } => {
                return Err(s.err("x0", "(missing)", format!("{n} entries for a linear plant")));
            }
        },
    };
    s.finish(&format!(" for plant model {model:?}"))?;
    Ok((plant, x0))
}

fn parse_linear(s: &mut Section) -> Result<PlantSpec, ScenarioError> {
    let a = s.matrix("A")?.ok_or_else(|| s.err("A", "(missing)", "the n×n matrix A of a linear plant"))?;
    let n = a.len();
    if n == 0 || n > MAX_STATE {
        return Err(s.err("A", format!("{n} rows"), format!("between 1 and {MAX_STATE} rows")));
    }
    for (i, row) in a.iter().enumerate() {
        if row.len() != n {
            return Err(s.err(
                &format!("A[{i}]"),
                format!("{} entries", row.len()),
                format!("{n} entries (A must be square)"),
            ));
        }
    }
    let b = s.matrix("B")?.ok_or_else(|| s.err("B", "(missing)", "the n×m matrix B of a linear plant"))?;
    if b.len() != n {
        return Err(s.err("B", format!("{} rows", b.len()), format!("{n} rows (A is {n}×{n})")));
    }
    let m = b[0].len();
    if m == 0 || m > MAX_INPUT {
        return Err(s.err("B[0]", format!("{m} entries"), format!("between 1 and {MAX_INPUT} inputs")));
    }
    for (i, row) in b.iter().enumerate() {
        if row.len() != m {
            return Err(s.err(
                &format!("B[{i}]"),
                format!("{} entries", row.len()),
                format!("{m} entries (as B[0])"),
            ));
        }
    }
    let k = s.matrix("K")?.ok_or_else(|| s.err("K", "(missing)", "the m×n gain K of u = K·x"))?;
    if k.len() != m {
        return Err(s.err("K", format!("{} rows", k.len()), format!("{m} rows (B has {m} columns)")));
    }
    for (i, row) in k.iter().enumerate() {
        if row.len() != n {
            return Err(s.err(
                &format!("K[{i}]"),
                format!("{} entries", row.len()),
                format!("{n} entries (A is {n}×{n})"),
            ));
        }
    }
    let disturbance_gain = s.number_in("disturbance_gain", |v| v >= 0.0, "ĉ ≥ 0")?.unwrap_or(0.0);
    let disturbance_direction = match s.vector("disturbance_direction")? {
        Some(d) => {
            if d.len() != n {
                return Err(s.err("disturbance_direction", format!("{d:?}"), format!("{n} entries")));
            }
            if d.iter().all(|v| *v == 0.0) {
                return Err(s.err("disturbance_direction", format!("{d:?}"), "a non-zero vector"));
            }
            d
        }
        None => vec![1.0; n],
    };
    Ok(PlantSpec::Linear { a, b, k, disturbance_gain, disturbance_direction })
}

fn parse_rule(root: &toml::Table, plant: &PlantSpec) -> Result<RuleSpec, ScenarioError> {
    let mut s = Section::of(root, "rule")?;
    let default_kind = if plant.example().is_some() { "static" } else { "relative" };
    let kind = s.string("kind")?.unwrap_or_else(|| default_kind.to_string());
    let rule = match kind.as_str() {
        "periodic" => RuleSpec::Periodic {
            period_s: s
                .number_in("period_s", positive, "a period > 0 s")?
                .unwrap_or(builtin::default_period(plant)),
        },
        "relative" => RuleSpec::Relative {
            sigma: s.number_in("sigma", positive, "σ > 0")?.unwrap_or(builtin::default_sigma(plant)),
        },
        "static" | "continuous" | "discrete" => {
            let Some(example) = plant.example() else {
                return Err(s.err(
                    "kind",
                    format!("{kind:?}"),
                    "\"periodic\" or \"relative\" for a linear plant (the paper's rules are instantiated for examples 1–3)",
                ));
            };
            let kind = match kind.as_str() {
                "static" => PaperKind::Static,
                "continuous" => PaperKind::Continuous,
                _ => PaperKind::Discrete,
            };
            let mut p = PaperParams::paper(example);
            if let PlantSpec::Example2 { k, .. } = plant {
                p.l_k = *k;
            }
            if let Some(v) = s.number("c")? {
                p.c = v;
            }
            if let Some(v) = s.number_in("lambda", positive, "λ > 0")? {
                p.lambda = v;
            }
            if let Some(f) = s.string("form")? {
                p.form = match f.as_str() {
                    "additive" => PerturbationForm::Additive,
                    "lyapunov" => PerturbationForm::Lyapunov,
                    other => {
                        return Err(s.err("form", format!("{other:?}"), "\"additive\" or \"lyapunov\""));
                    }
                };
            }
            if example != Example::One
                && let Some(v) = s.number_in("l_f", positive, "L_f > 0")?
            {
                p.l_f = v;
            }
            if example == Example::Two
                && let Some(v) = s.number_in("l_k", positive, "L_k > 0")?
            {
                p.l_k = v;
            }
            match kind {
                PaperKind::Static => {}
                PaperKind::Continuous => {
                    if let Some(v) = s.number_in("kappa", |v| v >= 0.0, "κ ≥ 0")? {
                        p.kappa = v;
                    }
                    if let Some(v) = s.number_in("zeta", positive, "ζ > 0 (1/s)")? {
                        p.zeta = v;
                    }
                }
                PaperKind::Discrete => {
                    if let Some(v) = s.number_in("kappa_hat", |v| v >= 0.0, "κ̂ ≥ 0")? {
                        p.kappa_hat = v;
                    }
                    if let Some(v) = s.number_in("theta", positive, "θ > 0")? {
                        p.theta = v;
                    }
                    if let Some(v) = s.number_in("delta_s", positive, "Δ > 0 s")? {
                        p.delta_s = v;
                    }
                }
            }
            RuleSpec::Paper { kind, params: p }
        }
        other => {
            return Err(s.err(
                "kind",
                format!("{other:?}"),
                "one of \"periodic\", \"relative\", \"static\", \"continuous\", \"discrete\"",
            ));
        }
    };
    s.finish(&format!(" for rule kind {kind:?} on {}", plant.model()))?;
    Ok(rule)
}

fn parse_disturbance(root: &toml::Table) -> Result<DisturbanceSpec, ScenarioError> {
    let mut s = Section::of(root, "disturbance")?;
    let kind = s.string("kind")?.unwrap_or_else(|| "bound-cos".to_string());
    let Some(default) = DisturbanceSpec::default_of(&kind) else {
        return Err(s.err(
            "kind",
            format!("{kind:?}"),
            "one of \"zero\", \"bound-sin\", \"bound-cos\", \"noise\", \"sin\", \"pulse\"",
        ));
    };
    let fraction = "a fraction of the admissible bound γ3 in [0, 1]";
    let d = match default {
        DisturbanceSpec::Zero => DisturbanceSpec::Zero,
        DisturbanceSpec::BoundSin { amplitude, omega, phase }
        | DisturbanceSpec::BoundCos { amplitude, omega, phase } => {
            let amplitude =
                s.number_in("amplitude", |v| (0.0..=1.0).contains(&v), fraction)?.unwrap_or(amplitude);
            let omega = s.number_in("omega", |v| v >= 0.0, "ω ≥ 0 rad/s")?.unwrap_or(omega);
            let phase = s.number("phase")?.unwrap_or(phase);
            if kind == "bound-sin" {
                DisturbanceSpec::BoundSin { amplitude, omega, phase }
            } else {
                DisturbanceSpec::BoundCos { amplitude, omega, phase }
            }
        }
        DisturbanceSpec::Noise { amplitude, correlation_time_s, seed } => DisturbanceSpec::Noise {
            amplitude: s.number_in("amplitude", |v| (0.0..=1.0).contains(&v), fraction)?.unwrap_or(amplitude),
            correlation_time_s: s
                .number_in("correlation_time_s", |v| v >= 1e-6, "a knot spacing ≥ 1e-6 s")?
                .unwrap_or(correlation_time_s),
            seed: s.integer("seed", 0, i64::MAX)?.map_or(seed, |v| v as u64),
        },
        DisturbanceSpec::Sin { amplitude, omega, phase } => DisturbanceSpec::Sin {
            amplitude: s
                .number_in("amplitude", |v| v.abs() <= 1e6, "|amplitude| ≤ 1e6")?
                .unwrap_or(amplitude),
            omega: s.number_in("omega", |v| v >= 0.0, "ω ≥ 0 rad/s")?.unwrap_or(omega),
            phase: s.number("phase")?.unwrap_or(phase),
        },
        DisturbanceSpec::Pulse { amplitude, start_s, width_s } => DisturbanceSpec::Pulse {
            amplitude: s
                .number_in("amplitude", |v| v.abs() <= 1e6, "|amplitude| ≤ 1e6")?
                .unwrap_or(amplitude),
            start_s: s.number_in("start_s", |v| v >= 0.0, "a start time ≥ 0 s")?.unwrap_or(start_s),
            width_s: s.number_in("width_s", positive, "a width > 0 s")?.unwrap_or(width_s),
        },
    };
    s.finish(&format!(" for disturbance kind {kind:?}"))?;
    Ok(d)
}

fn parse_timing(root: &toml::Table) -> Result<Timing, ScenarioError> {
    let mut s = Section::of(root, "timing")?;
    let d = Timing::default();
    let rate_hz = s
        .number_in(
            "rate_hz",
            |v| v > 0.0 && v <= limits::MAX_RATE_HZ,
            &format!("a rate in (0, {}] Hz", limits::MAX_RATE_HZ),
        )?
        .unwrap_or(d.rate_hz);
    let substeps = s.integer("substeps", 1, limits::MAX_SUBSTEPS)?.map_or(d.substeps, |v| v as u32);
    let duration_s = s
        .number_in(
            "duration_s",
            |v| v > 0.0 && v <= limits::MAX_DURATION_S,
            &format!("a duration in (0, {}] s", limits::MAX_DURATION_S),
        )?
        .unwrap_or(d.duration_s);
    let realtime_factor = s
        .number_in(
            "realtime_factor",
            |v| v > 0.0 && v <= limits::MAX_REALTIME_FACTOR,
            &format!("a factor in (0, {}]", limits::MAX_REALTIME_FACTOR),
        )?
        .unwrap_or(d.realtime_factor);
    s.finish("")?;
    Ok(Timing { rate_hz, substeps, duration_s, realtime_factor })
}

fn parse_ics(root: &toml::Table) -> Result<IcSpec, ScenarioError> {
    let mut s = Section::of(root, "initial_conditions")?;
    let d = IcSpec::default();
    let count = s.integer("count", 1, 1_000_000)?.map_or(d.count, |v| v as usize);
    let radius = s.number_in("radius", positive, "a radius ε > 0")?.unwrap_or(d.radius);
    let seed = s.integer("seed", 0, i64::MAX)?.map_or(d.seed, |v| v as u64);
    s.finish("")?;
    Ok(IcSpec { count, radius, seed })
}

#[cfg(test)]
mod tests;
