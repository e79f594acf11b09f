//! Integrators.
//!
//! - [`rk4`]: classical fixed-step Runge–Kutta 4 with substeps. It is what the
//!   tick grid uses (in `sim`, `lockstep` and `realtime` alike), so every mode
//!   computes the same numbers. Extra scalar integrands (`∫|z|²`, `∫|w|²`) are
//!   integrated in the same stages, so the L2 integrals are fourth-order too.
//! - [`tsit5`]: the Tsitouras 5(4) pair with step-size control and a
//!   fourth-order continuous extension, used by `reproduce` to integrate from
//!   event to event and to locate events between steps. Its steps are about
//!   1.1–1.2 times as long as Dormand–Prince's at one tolerance, and more
//!   accurate even so (see the module). It replaced Dormand–Prince 5(4)
//!   on 2026-12-22.
//! - [`step_control`]: its tolerances and step-size controller.
//!
//! Both are allocation-free and work on fixed-size nalgebra vectors.

pub mod rk4;
pub mod step_control;
pub mod tsit5;
