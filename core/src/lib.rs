//! # etcosim-core
//!
//! The pure, deterministic heart of etcosim. Everything here is a function of
//! its inputs: no OS clock, no IPC, no threads inside the model code. Time is a
//! value passed in, never read.
//!
//! The closed loop of Ghodrat and Marquez, *On the local input-output
//! stability of event-triggered control systems*, is split into three step
//! functions ([`closed_loop::PlantStep`], [`closed_loop::DetectorStep`],
//! [`closed_loop::ControllerStep`]). The in-process simulator calls them
//! directly; the three `*-proc` processes call the very same functions between
//! receiving and sending, which is why `lockstep` runs reproduce `sim` bit for
//! bit.
//!
//! Modules:
//! - [`plant`]: the `Plant` trait, the paper's Examples 1–3 and a linear plant;
//! - [`controller`]: the state feedback laws `u = k(x)`;
//! - [`disturbance`]: `w(t, x)`;
//! - [`impair`]: delay, jitter and loss on purpose (`--impair`), seeded;
//! - [`rule`]: triggering rules (periodic, relative, and the paper's rules);
//! - [`ode`]: fixed-step RK4 and an adaptive Dormand–Prince pair with dense output;
//! - [`closed_loop`]: the step functions and the simulators (tick grid and adaptive);
//! - [`metrics`]: inter-event statistics, L2 integrals and bounds;
//! - [`montecarlo`]: initial-condition sweeps on all cores;
//! - [`paper`]: the paper's Tables 1–4 and the `reproduce` runner;
//! - [`scenario`]: the TOML schema, validation and built-in scenarios;
//! - [`report`]: the run report written by `sim` and `run`;
//! - [`wire`]: the `#[repr(C)]` messages exchanged by the processes.

pub mod closed_loop;
pub mod controller;
pub mod disturbance;
pub mod impair;
pub mod metrics;
pub mod montecarlo;
pub mod ode;
pub mod paper;
pub mod plant;
pub mod report;
pub mod rng;
pub mod rule;
pub mod scenario;
pub mod wire;

use nalgebra::SVector;

/// Largest state dimension a scenario may use (the wire messages reserve this many slots).
pub const MAX_STATE: usize = 8;
/// Largest input dimension a scenario may use.
pub const MAX_INPUT: usize = 4;
/// Largest disturbance dimension (a disturbance enters at most every state equation).
pub const MAX_DIST: usize = MAX_STATE;
/// Largest output dimension.
pub const MAX_OUTPUT: usize = MAX_STATE;

/// Plant state, padded with zeros beyond the plant's dimension `n`.
pub type State = SVector<f64, MAX_STATE>;
/// Control input, padded with zeros beyond `m`.
pub type Input = SVector<f64, MAX_INPUT>;
/// Exogenous disturbance `w`, padded with zeros beyond `q`.
pub type Dist = SVector<f64, MAX_DIST>;
/// Performance output `z`, padded with zeros beyond `p`.
pub type Output = SVector<f64, MAX_OUTPUT>;

/// Dimensions of a plant: state `n`, input `m`, disturbance `q`, output `p`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    /// State dimension.
    pub n: usize,
    /// Input dimension.
    pub m: usize,
    /// Disturbance dimension.
    pub q: usize,
    /// Output dimension.
    pub p: usize,
}

/// Builds a padded state vector from a slice (extra slots stay zero).
///
/// # Panics
/// If `values` is longer than [`MAX_STATE`]; scenario validation rules this out.
pub fn state_from(values: &[f64]) -> State {
    let mut x = State::zeros();
    x.as_mut_slice()[..values.len()].copy_from_slice(values);
    x
}
