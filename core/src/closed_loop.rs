//! The closed loop `plant → detector → controller → plant` as three step
//! functions, and the in-process simulators built from them.
//!
//! - [`PlantStep`] integrates the plant over one tick with the held input
//!   (zero-order hold), RK4 with substeps, `w(t, x)` evaluated inside the
//!   stages, `∫|z|²` and `∫|w|²` integrated alongside.
//! - [`DetectorStep`] evaluates the triggering rule on each sample and emits
//!   an [`Event`] when it fires (always at the first sample, `t_0`).
//! - [`ControllerStep`] turns an event's `x(t_i)` into `u = k(x(t_i))`.
//!
//! [`simulate_grid`] runs them one tick at a time exactly as the three
//! processes do in `lockstep` mode (so the two agree bit for bit), optionally
//! localising each event inside its tick by bisection. [`simulate_adaptive`]
//! integrates from event to event with an adaptive Tsitouras 5(4) step and
//! locates crossings on the dense output: it is what `reproduce` uses.

use crate::controller::{Controller, ControllerModel};
use crate::disturbance::Disturbance;
use crate::impair::{EventPath, HeldUpdates, Impairment};
use crate::ode::rk4::{self, Rate};
use crate::ode::step_control::Tolerance;
use crate::ode::tsit5 as pair;
use crate::plant::{Plant, PlantModel};
use crate::rule::{LastEvent, RuleModel, StateBounds, TriggerRule, deadline_reached};
use crate::{Dist, Input, Output, State};
use nalgebra::SVector;

/// Everything that defines a closed loop, independent of how it is run.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopModel {
    /// The plant.
    pub plant: PlantModel,
    /// The control law.
    pub controller: ControllerModel,
    /// The triggering rule.
    pub rule: RuleModel,
    /// The disturbance.
    pub disturbance: Disturbance,
}

/// The closed-loop right-hand side with the input held at `u`:
/// `ẋ = f(x, u, w(t, x))`, with `|z|²` and `|w|²` as quadrature integrands.
#[inline]
pub fn held_rate<'a>(
    plant: &'a PlantModel,
    disturbance: &'a Disturbance,
    u: Input,
) -> impl Fn(f64, &State) -> Rate<{ crate::MAX_STATE }, 2> + 'a {
    move |t, x| {
        let w = disturbance.eval(plant, t, x);
        let z = plant.h(x, &w);
        Rate { dx: plant.f(x, &u, &w), dq: [z.norm_squared(), w.norm_squared()] }
    }
}

/// Plant side of the loop: state, held input and the master clock (ticks).
#[derive(Clone, Debug)]
pub struct PlantStep {
    plant: PlantModel,
    disturbance: Disturbance,
    h: f64,
    substeps: u32,
    tick: u64,
    x: State,
    u: Input,
    z_energy: f64,
    w_energy: f64,
}

impl PlantStep {
    /// A plant at tick 0 in state `x0` with `u = 0`, tick length `h`, RK4 `substeps` per tick.
    pub fn new(plant: PlantModel, disturbance: Disturbance, x0: State, h: f64, substeps: u32) -> Self {
        Self {
            plant,
            disturbance,
            h,
            substeps,
            tick: 0,
            x: x0,
            u: Input::zeros(),
            z_energy: 0.0,
            w_energy: 0.0,
        }
    }

    /// A plant resumed at tick `tick` in state `x` holding `u`, with the
    /// integrals so far (a restarted plant process continues from its checkpoint).
    #[allow(clippy::too_many_arguments)]
    pub fn resume(
        plant: PlantModel,
        disturbance: Disturbance,
        tick: u64,
        x: State,
        u: Input,
        (z_energy, w_energy): (f64, f64),
        h: f64,
        substeps: u32,
    ) -> Self {
        Self { plant, disturbance, h, substeps, tick, x, u, z_energy, w_energy }
    }

    /// Current tick `k`.
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// Simulated time of tick `k`, `k·h` (computed, never accumulated).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.h
    }
    /// Tick length `h` in s.
    pub fn h(&self) -> f64 {
        self.h
    }
    /// Current state `x(t_k)`.
    pub fn state(&self) -> &State {
        &self.x
    }
    /// Input currently held.
    pub fn input(&self) -> &Input {
        &self.u
    }
    /// Disturbance `w(t_k, x(t_k))` at the current tick.
    pub fn disturbance_now(&self) -> Dist {
        self.disturbance.eval(&self.plant, self.time(), &self.x)
    }
    /// Output `z(t_k)` at the current tick.
    pub fn output_now(&self) -> Output {
        self.plant.h(&self.x, &self.disturbance_now())
    }
    /// `∫|z|²` and `∫|w|²` from 0 to the current tick.
    pub fn energies(&self) -> (f64, f64) {
        (self.z_energy, self.w_energy)
    }
    /// The plant model.
    pub fn plant(&self) -> &PlantModel {
        &self.plant
    }

    /// Replaces the held input from the current instant on (ZOH).
    pub fn apply(&mut self, u: Input) {
        self.u = u;
    }

    /// Integrates `[t_k, t_{k+1}]` with the held input and moves to tick `k + 1`.
    #[inline]
    pub fn advance(&mut self) {
        let t = self.time();
        let (x, dq) =
            integrate_span(&self.plant, &self.disturbance, &self.u, t, &self.x, self.h, self.substeps);
        self.finish_tick(x, dq);
    }

    /// Integrates `[t_k, t_{k+1}]` switching the held input at the given
    /// instants: `(fraction, u)` means `u` is held from `t_k + fraction·h` on
    /// (fractions in `[0, 1]`, in order). Moves to tick `k + 1` holding the last `u`.
    ///
    /// This is how control updates that reached the plant in the middle of a
    /// tick act on it (realtime mode: exact zero-order hold with the measured
    /// actuation delay). Each piece gets a share of the substeps proportional
    /// to its length, at least one. With no switches this is [`PlantStep::advance`].
    pub fn advance_with_switches(&mut self, switches: &[(f64, Input)]) {
        if switches.is_empty() {
            return self.advance();
        }
        let t = self.time();
        let (h, n) = (self.h, self.substeps as f64);
        let mut x = self.x;
        let mut dq = [0.0; 2];
        let mut from = 0.0_f64;
        let mut u = self.u;
        let mut piece = |x: &mut State, u: &Input, a: f64, b: f64| {
            let steps = ((n * (b - a)).round() as u32).max(1);
            let (xn, q) = integrate_span(&self.plant, &self.disturbance, u, t + a * h, x, (b - a) * h, steps);
            *x = xn;
            dq[0] += q[0];
            dq[1] += q[1];
        };
        for (fraction, u_new) in switches {
            let f = fraction.clamp(from, 1.0);
            if f > from {
                piece(&mut x, &u, from, f);
            }
            u = *u_new;
            from = f;
        }
        if from < 1.0 {
            piece(&mut x, &u, from, 1.0);
        }
        self.u = u;
        self.finish_tick(x, dq);
    }

    fn finish_tick(&mut self, x: State, dq: [f64; 2]) {
        self.x = x;
        self.z_energy += dq[0];
        self.w_energy += dq[1];
        self.tick += 1;
    }

    /// Overwrites the state and the integrals at the current tick (used by
    /// event localisation in [`simulate_grid`]).
    fn restore(&mut self, x: State, z_energy: f64, w_energy: f64) {
        self.x = x;
        self.z_energy = z_energy;
        self.w_energy = w_energy;
    }
}

/// Integrates the held-input loop over `[t0, t0 + span]` with `substeps` RK4 steps.
#[inline]
pub fn integrate_span(
    plant: &PlantModel,
    disturbance: &Disturbance,
    u: &Input,
    t0: f64,
    x0: &State,
    span: f64,
    substeps: u32,
) -> (State, [f64; 2]) {
    let f = held_rate(plant, disturbance, *u);
    rk4::integrate(&f, t0, x0, span, substeps.max(1))
}

/// An event: the detector decided to send `x(t_i)` to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// Event index `i` (0 at `t_0`).
    pub index: u64,
    /// Tick at which it was detected.
    pub tick: u64,
    /// Event time `t_i` (the tick's time, or the localised instant).
    pub t: f64,
    /// Sampled state `x(t_i)`.
    pub x: State,
}

/// Detector side: the triggering rule and the last event.
#[derive(Clone, Debug)]
pub struct DetectorStep {
    rule: RuleModel,
    last: Option<LastEvent>,
    /// Index of the first event this detector records (0 unless it continues
    /// the count of a detector it replaces).
    first_index: u64,
}

impl DetectorStep {
    /// A detector that has not seen a sample yet.
    pub fn new(rule: RuleModel) -> Self {
        Self { rule, last: None, first_index: 0 }
    }

    /// A detector replacing one that died after `events` events: its first
    /// sample is still an event (it holds no `x(t_i)`), numbered `events`, so a
    /// rule that decays with the event count (Section 4.2) goes on decaying
    /// instead of starting over.
    pub fn continuing(rule: RuleModel, events: u64) -> Self {
        Self { rule, last: None, first_index: events }
    }

    /// The rule.
    pub fn rule(&self) -> &RuleModel {
        &self.rule
    }

    /// The last event, if any.
    pub fn last(&self) -> Option<&LastEvent> {
        self.last.as_ref()
    }

    /// Evaluates the rule on the sample `(tick, t, x)`. The first sample is
    /// always an event (the paper's `t_0`).
    #[inline]
    pub fn observe(&mut self, tick: u64, t: f64, x: &State) -> Option<Event> {
        let fire = match &self.last {
            None => true,
            Some(last) => self.rule.fires(t, x, last),
        };
        fire.then(|| self.record(tick, t, *x))
    }

    /// Whether the rule fires at `(t, x)` without changing the detector.
    pub fn would_fire(&self, t: f64, x: &State) -> bool {
        match &self.last {
            None => true,
            Some(last) => self.rule.fires(t, x, last),
        }
    }

    /// Records an event at `(t, x)` detected at `tick` (used after localisation).
    pub fn record(&mut self, tick: u64, t: f64, x: State) -> Event {
        let index = self.last.map_or(self.first_index, |l| l.index + 1);
        self.last = Some(LastEvent { t, x, index });
        Event { index, tick, t, x }
    }
}

/// Controller side: the control law.
#[derive(Clone, Debug)]
pub struct ControllerStep {
    controller: ControllerModel,
}

impl ControllerStep {
    /// Wraps a control law.
    pub fn new(controller: ControllerModel) -> Self {
        Self { controller }
    }

    /// `u = k(x(t_i))` for an event's sampled state.
    #[inline]
    pub fn on_event(&self, x_sampled: &State) -> Input {
        self.controller.control(x_sampled)
    }
}

/// How to run the tick-grid simulator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridOptions {
    /// Tick length `h` in s.
    pub h: f64,
    /// RK4 substeps per tick.
    pub substeps: u32,
    /// Number of ticks (samples at `k·h`, `k = 0..ticks`).
    pub ticks: u64,
    /// Localise each event inside its tick by bisection.
    pub localize: bool,
    /// Keep every `trajectory_every`-th tick in the trajectory (0: none).
    pub trajectory_every: u64,
}

/// One recorded event with the control it produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventRecord {
    /// The event.
    pub event: Event,
    /// The control `u = k(x(t_i))` sent to the plant.
    pub u: Input,
}

/// One trajectory sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryPoint {
    /// Tick.
    pub tick: u64,
    /// Time in s.
    pub t: f64,
    /// State.
    pub x: State,
    /// Held input during the tick.
    pub u: Input,
    /// Output `z`.
    pub z: Output,
    /// Disturbance `w`.
    pub w: Dist,
    /// `∫|z|²` up to `t`.
    pub z_energy: f64,
    /// `∫|w|²` up to `t`.
    pub w_energy: f64,
}

/// What a simulation produced.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimOutcome {
    /// Events in order.
    pub events: Vec<EventRecord>,
    /// Trajectory samples.
    pub trajectory: Vec<TrajectoryPoint>,
    /// `∫|z|²` over the whole run.
    pub z_energy: f64,
    /// `∫|w|²` over the whole run.
    pub w_energy: f64,
    /// Final time.
    pub t_end: f64,
    /// Final state.
    pub x_end: State,
    /// Tick at which the state stopped being finite, if it did.
    pub diverged_at: Option<u64>,
    /// Messages `--impair` dropped on purpose: state samples, events,
    /// updates (as the lockstep processes' senders count them; zeros
    /// without an impairment).
    pub dropped_on_purpose: [u64; 3],
}

/// Runs the loop on the tick grid, one tick at a time, exactly as the processes
/// do in lockstep: sample `x(t_k)`, detector, on an event the controller and
/// the new `u` held from `t_k` on, then integrate to `t_{k+1}`.
///
/// With `localize`, an event detected at tick `k` is moved back to the instant
/// in `(t_{k−1}, t_k]` where the rule first holds (bisection to 1e-12 of a
/// tick, re-integrating from `t_{k−1}`), and the new `u` is applied from there.
pub fn simulate_grid(model: &LoopModel, x0: State, opts: &GridOptions) -> SimOutcome {
    simulate_grid_impaired(model, x0, opts, &Impairment::NONE)
}

/// [`simulate_grid`] with delay and loss on purpose, counted in ticks as the
/// lockstep processes count them ([`crate::impair`]): a dropped state sample
/// is not seen by the detector; an event's update acts from its due tick, or
/// never when its event or its update is dropped. Events are still recorded
/// as the detector raised them. Localisation applies only without an
/// active impairment (a late update has no instant inside the event's tick).
pub fn simulate_grid_impaired(
    model: &LoopModel,
    x0: State,
    opts: &GridOptions,
    impairment: &Impairment,
) -> SimOutcome {
    let impaired = impairment.is_active();
    let opts = &GridOptions { localize: opts.localize && !impaired, ..*opts };
    let mut path = EventPath::new(*impairment, opts.h);
    let mut held = HeldUpdates::default();
    let mut plant = PlantStep::new(model.plant.clone(), model.disturbance.clone(), x0, opts.h, opts.substeps);
    let mut detector = DetectorStep::new(model.rule.clone());
    let controller = ControllerStep::new(model.controller.clone());
    let mut out = SimOutcome::default();
    // State at the previous tick, for localisation.
    let mut prev: Option<(State, Input, f64, f64)> = None;

    for k in 0..opts.ticks {
        let t = plant.time();
        let x = *plant.state();
        if !x.iter().all(|v| v.is_finite()) {
            out.diverged_at = Some(k);
            break;
        }
        let state_dropped = impaired && path.state_dropped(k);
        if impaired {
            held.take_due(k, |u| plant.apply(u));
            out.dropped_on_purpose[0] += state_dropped as u64;
        }
        if !state_dropped && detector.would_fire(t, &x) {
            let event = match (opts.localize, prev, detector.last().copied()) {
                (true, Some((x_prev, u_prev, ze, we)), Some(last)) => {
                    // Move the event back to where the rule first held inside the
                    // tick, and redo the rest of the tick with the new input.
                    let t_prev = t - opts.h;
                    let (t_star, x_star, dq) = localize_in_tick(model, &last, t_prev, &x_prev, &u_prev, opts);
                    let event = detector.record(k, t_star, x_star);
                    let u = controller.on_event(&event.x);
                    let (x_k, dq2) = integrate_span(
                        &model.plant,
                        &model.disturbance,
                        &u,
                        t_star,
                        &x_star,
                        t - t_star,
                        opts.substeps,
                    );
                    plant.restore(x_k, ze + dq[0] + dq2[0], we + dq[1] + dq2[1]);
                    event
                }
                _ => detector.record(k, t, x),
            };
            let u = controller.on_event(&event.x);
            match if impaired { path.next_event(k) } else { Some(k) } {
                Some(due) if due == k => plant.apply(u),
                Some(due) => held.hold(due, event.index, u),
                None => {}
            }
            out.events.push(EventRecord { event, u });
        }
        if opts.trajectory_every > 0 && k % opts.trajectory_every == 0 {
            out.trajectory.push(trajectory_point(&plant));
        }
        let (ze, we) = plant.energies();
        prev = Some((*plant.state(), *plant.input(), ze, we));
        plant.advance();
    }
    let (z, w) = plant.energies();
    (out.dropped_on_purpose[1], out.dropped_on_purpose[2]) = path.dropped();
    out.z_energy = z;
    out.w_energy = w;
    out.t_end = plant.time();
    out.x_end = *plant.state();
    if out.diverged_at.is_none() && !out.x_end.iter().all(|v| v.is_finite()) {
        out.diverged_at = Some(plant.tick());
    }
    out
}

fn trajectory_point(plant: &PlantStep) -> TrajectoryPoint {
    let (z_energy, w_energy) = plant.energies();
    TrajectoryPoint {
        tick: plant.tick(),
        t: plant.time(),
        x: *plant.state(),
        u: *plant.input(),
        z: plant.output_now(),
        w: plant.disturbance_now(),
        z_energy,
        w_energy,
    }
}

/// Bisection for the first instant in `(t_prev, t_prev + h]` where the rule fires.
/// Returns the instant, the state there and the quadrature increments from `t_prev`.
fn localize_in_tick(
    model: &LoopModel,
    last: &LastEvent,
    t_prev: f64,
    x_prev: &State,
    u_prev: &Input,
    opts: &GridOptions,
) -> (f64, State, [f64; 2]) {
    let fires_at = |s: f64| -> (bool, State, [f64; 2]) {
        let (x, dq) =
            integrate_span(&model.plant, &model.disturbance, u_prev, t_prev, x_prev, s, opts.substeps);
        (model.rule.fires(t_prev + s, &x, last), x, dq)
    };
    let (mut lo, mut hi) = (0.0, opts.h);
    let (_, mut x_hi, mut dq_hi) = fires_at(hi);
    while hi - lo > 1e-12 * opts.h {
        let mid = 0.5 * (lo + hi);
        let (f, x, dq) = fires_at(mid);
        if f {
            hi = mid;
            x_hi = x;
            dq_hi = dq;
        } else {
            lo = mid;
        }
    }
    (t_prev + hi, x_hi, dq_hi)
}

/// Options of the adaptive simulator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveOptions {
    /// Final time in s.
    pub horizon: f64,
    /// Relative tolerance of the adaptive step.
    pub rtol: f64,
    /// Largest step in s.
    pub h_max: f64,
    /// Event times are located to this absolute accuracy in s.
    pub time_tol: f64,
    /// Largest number of accepted steps before the run gives up (a state so
    /// large or stiff that the step collapses).
    pub max_steps: u64,
    /// Whether to integrate `∫|z|²` and `∫|w|²`. Without them the outcome's
    /// energies are zero; the event times are the same bits either way (the
    /// quadratures do not enter the step control).
    pub energies: bool,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        Self {
            horizon: 100.0,
            rtol: 1e-9,
            h_max: 0.2,
            time_tol: 1e-10,
            max_steps: 20_000_000,
            energies: true,
        }
    }
}

/// Result of an adaptive run: event times and the L2 integrals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AdaptiveOutcome {
    /// Event times `t_0 = 0, t_1, …` within the horizon.
    pub event_times: Vec<f64>,
    /// `∫|z|²` over the horizon.
    pub z_energy: f64,
    /// `∫|w|²` over the horizon.
    pub w_energy: f64,
    /// Accepted steps.
    pub steps: u64,
    /// Whether the state stopped being finite.
    pub diverged: bool,
    /// Whether the run stopped at `max_steps` accepted steps.
    pub step_limit: bool,
    /// Whether events accumulated (two events closer than
    /// [`MIN_EVENT_SEPARATION_S`]): the run stops there instead of looping.
    pub zeno: bool,
}

/// Two events closer than this (1 ns) mean Zeno behaviour: the adaptive
/// simulator stops and says so. It happens only outside the paper's theory,
/// e.g. at states so small that `|x|²` underflows and a threshold becomes 0.
pub const MIN_EVENT_SEPARATION_S: f64 = 1e-9;

/// Integrates the loop from event to event with an adaptive Tsitouras 5(4)
/// step, locating each crossing of the rule's margin on the dense output and
/// landing exactly on deadlines (periodic `T`, discrete `Δ`).
///
/// Events are exact up to `time_tol` rather than rounded to a tick, so the
/// results do not depend on a communication step.
///
/// The integrator works on the plant's own `n` states rather than the
/// zero-padded [`State`] (`MAX_STATE` entries) the models take, embedding
/// each stage into a `State` only to evaluate the plant and the rule. The
/// padding entries would stay exactly zero, and adding zeros to a sum or a
/// norm changes no bit, so the results are the same as on the padded
/// vector: only the arithmetic on the zeros is gone.
pub fn simulate_adaptive(model: &LoopModel, x0: State, opts: &AdaptiveOptions) -> AdaptiveOutcome {
    let mut outs = simulate_adaptive_rules(model, std::slice::from_ref(&model.rule), x0, opts);
    outs.pop().expect("one outcome per rule")
}

/// [`simulate_adaptive`] of `model` with each of `rules` in place of
/// `model.rule`, all from `x0`: one outcome per rule, in order, each the
/// same bits as its own [`simulate_adaptive`] run.
///
/// The runs share their integration for as long as they coincide: until
/// the rules' deadlines differ, or one rule's state condition holds in a
/// step where another's does not. From then on each goes on alone from
/// the state it had. Rules that differ only where they never decide (the
/// discrete rule of Table 4's λ sweep, whose state condition does not fire
/// and whose `Δ` does not depend on λ) thus cost one run between them.
pub fn simulate_adaptive_rules(
    model: &LoopModel,
    rules: &[RuleModel],
    x0: State,
    opts: &AdaptiveOptions,
) -> Vec<AdaptiveOutcome> {
    if rules.is_empty() {
        return Vec::new();
    }
    // One copy of the simulator per paper plant, so that its right-hand side
    // is inlined into the stages (the same arithmetic, without the dispatch
    // and the padded entries); other plants go through `PlantModel`.
    let n = model.plant.dims().n;
    match &model.plant {
        PlantModel::Example1(p) if n == 1 => adaptive_in::<1, _>(p, model, rules, x0, opts),
        PlantModel::Example2(p) if n == 2 => adaptive_in::<2, _>(p, model, rules, x0, opts),
        PlantModel::Example3(p) if n == 2 => adaptive_in::<2, _>(p, model, rules, x0, opts),
        plant => match n {
            1 => adaptive_in::<1, _>(plant, model, rules, x0, opts),
            2 => adaptive_in::<2, _>(plant, model, rules, x0, opts),
            3 => adaptive_in::<3, _>(plant, model, rules, x0, opts),
            4 => adaptive_in::<4, _>(plant, model, rules, x0, opts),
            _ => adaptive_in::<{ crate::MAX_STATE }, _>(plant, model, rules, x0, opts),
        },
    }
}

/// The first `N` entries of a padded state.
#[inline]
fn head<const N: usize>(x: &State) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|i, _| x[i])
}

/// `y` padded with zeros to a [`State`].
#[inline]
fn padded<const N: usize>(y: &SVector<f64, N>) -> State {
    let mut x = State::zeros();
    x.fixed_rows_mut::<N>(0).copy_from(y);
    x
}

/// `w(t, x)` in the stages of [`adaptive_in`]: a [`MixedDisturbance`] for any
/// disturbance, or, for the paper's plants at the bound, a
/// [`WaveDisturbance`], the same arithmetic without the branch on the kind.
/// The wave's own type keeps `w` out of memory: with the library's
/// [`Disturbance::eval`] in the other arm of the same closure, the compiler
/// kept `w` on the stack and stored all its entries in every stage, where
/// the plant reads only the first.
trait StageDisturbance: Clone {
    /// `w(t, x)` for `plant`.
    fn eval<P: Plant>(&self, plant: &P, t: f64, x: &State) -> Dist;
}

/// `w = amplitude·γ3(|x|)·cos(ωt + φ)` along the plant's direction, the
/// `cos` from a [`Wave`]: [`MixedDisturbance`]'s first arm on its own.
#[derive(Clone)]
struct WaveDisturbance {
    amplitude: f64,
    wave: Wave,
    direction: Dist,
}

impl WaveDisturbance {
    /// The wave of a `bound-cos` or `bound-sin` disturbance, `None` for the other kinds.
    fn new<P: Plant>(plant: &P, disturbance: &Disturbance) -> Option<Self> {
        let direction = plant.disturbance_direction();
        MixedDisturbance::new(plant, disturbance).wave.map(|(amplitude, wave)| Self {
            amplitude,
            wave,
            direction,
        })
    }
}

impl StageDisturbance for WaveDisturbance {
    #[inline(always)]
    fn eval<P: Plant>(&self, plant: &P, t: f64, x: &State) -> Dist {
        self.direction * (self.amplitude * plant.disturbance_bound(x) * self.wave.cos(t))
    }
}

/// `w(t, x)` as the adaptive simulator evaluates it: [`Disturbance::eval`],
/// except for the two kinds at the bound driven by a sinusoid,
/// `w = amplitude·γ3(|x|)·cos(ωt + φ)` (`bound-sin`: `sin`), whose `cos` it
/// takes from a [`Wave`] instead of calling the library's `cos` in every stage.
/// The two agree to a few units in the last place (see the tests).
#[derive(Clone)]
struct MixedDisturbance<'a> {
    disturbance: &'a Disturbance,
    wave: Option<(f64, Wave)>,
    direction: Dist,
}

impl<'a> MixedDisturbance<'a> {
    fn new<P: Plant>(plant: &P, disturbance: &'a Disturbance) -> Self {
        let wave = match *disturbance {
            Disturbance::BoundCos { amplitude, omega, phase } => Some((amplitude, Wave::new(omega, phase))),
            Disturbance::BoundSin { amplitude, omega, phase } => {
                Some((amplitude, Wave::new(omega, phase - std::f64::consts::FRAC_PI_2)))
            }
            _ => None,
        };
        Self { disturbance, wave, direction: plant.disturbance_direction() }
    }
}

impl StageDisturbance for MixedDisturbance<'_> {
    #[inline(always)]
    fn eval<P: Plant>(&self, plant: &P, t: f64, x: &State) -> Dist {
        match &self.wave {
            Some((amplitude, wave)) => {
                self.direction * (amplitude * plant.disturbance_bound(x) * wave.cos(t))
            }
            None => self.disturbance.eval(plant, t, x),
        }
    }
}

/// `cos(ωt + φ)` at the stage times of a run, which advance in small steps:
/// one `sin_cos` at an anchor time `t_a`, then the angle-addition formula
/// with Taylor polynomials of `cos δ` and `sin δ` for `δ = ω(t − t_a)`,
/// re-anchoring once `|δ|` exceeds [`Wave::MAX_OFFSET`]. There the first
/// terms left out (`δ¹⁴/14!`, `δ¹⁵/15!`) are below 1e-18.
#[derive(Clone)]
struct Wave {
    omega: f64,
    phase: f64,
    /// `(t_a, cos(ωt_a + φ), sin(ωt_a + φ))`.
    anchor: std::cell::Cell<(f64, f64, f64)>,
    /// The last `(t, cos(ωt + φ))` served, served again for the same `t`
    /// (the same bits as computing it again): the pair's last two stages
    /// are at the same time, and so is the first stage after a landing on a
    /// deadline.
    last: std::cell::Cell<(f64, f64)>,
}

/// The Taylor coefficients of [`Wave`] in `z = δ²`, highest first: pairs
/// `[cos δ, sin δ / δ]`, `(−1)^k/(2k)!` and `(−1)^k/(2k + 1)!` for `k = 6, …, 0`.
const TAYLOR: [[f64; 2]; 7] = [
    [1.0 / 479_001_600.0, 1.0 / 6_227_020_800.0],
    [-1.0 / 3_628_800.0, -1.0 / 39_916_800.0],
    [1.0 / 40_320.0, 1.0 / 362_880.0],
    [-1.0 / 720.0, -1.0 / 5040.0],
    [1.0 / 24.0, 1.0 / 120.0],
    [-1.0 / 2.0, -1.0 / 6.0],
    [1.0, 1.0],
];

/// `(cos δ, sin δ / δ)` from [`TAYLOR`] at `z = δ²`: the two Horner chains
/// side by side as one chain on pairs, which the compiler turns into one
/// packed multiply and one packed add per step (as two scalar chains it left
/// them, twice the instructions). Each entry does the operations of its
/// scalar chain in the same order, so the results are the same bits.
#[inline(always)]
fn taylor_pair(z: f64) -> (f64, f64) {
    let mut p = nalgebra::Vector2::from(TAYLOR[0]);
    for c in &TAYLOR[1..] {
        p = nalgebra::Vector2::from(*c) + p * z;
    }
    (p[0], p[1])
}

impl Wave {
    /// Largest `|δ|` served from an anchor, rad.
    const MAX_OFFSET: f64 = 0.3;

    fn new(omega: f64, phase: f64) -> Self {
        let (s, c) = phase.sin_cos();
        Self { omega, phase, anchor: std::cell::Cell::new((0.0, c, s)), last: std::cell::Cell::new((0.0, c)) }
    }

    #[inline]
    fn cos(&self, t: f64) -> f64 {
        let (t_last, cos_last) = self.last.get();
        if t == t_last {
            return cos_last;
        }
        let c = self.cos_from_anchor(t);
        self.last.set((t, c));
        c
    }

    #[inline]
    fn cos_from_anchor(&self, t: f64) -> f64 {
        let (ta, ca, sa) = self.anchor.get();
        let d = self.omega * (t - ta);
        if !(d.abs() <= Self::MAX_OFFSET) {
            let (s, c) = (self.omega * t + self.phase).sin_cos();
            self.anchor.set((t, c, s));
            return c;
        }
        let (cos_d, sin_d_over_d) = taylor_pair(d * d);
        let sin_d = d * sin_d_over_d;
        ca * cos_d - sa * sin_d
    }
}

/// [`held_rate`] on the first `N` states, with `w` from a [`StageDisturbance`];
/// without `energies` the quadrature integrands are left at zero (and `z` is
/// not evaluated).
#[inline]
fn held_rate_in<'a, const N: usize, P: Plant, W: StageDisturbance>(
    plant: &'a P,
    disturbance: &'a W,
    u: Input,
    energies: bool,
) -> impl Fn(f64, &SVector<f64, N>) -> Rate<N, 2> + 'a {
    #[inline(always)]
    move |t, y| {
        let x = padded(y);
        let w = disturbance.eval(plant, t, &x);
        let dq = if energies { [plant.h(&x, &w).norm_squared(), w.norm_squared()] } else { [0.0; 2] };
        Rate { dx: head(&plant.f(&x, &u, &w)), dq }
    }
}

/// One trajectory of [`adaptive_in`], shared by the rules (`members`,
/// indices into its `rules`) whose runs have coincided so far: the same
/// events at the same instants, so the same steps bit for bit.
struct Lane<const N: usize, W> {
    members: Vec<usize>,
    t: f64,
    x: SVector<f64, N>,
    h: f64,
    last: LastEvent,
    u: Input,
    /// The lane's own copy: its [`Wave`] anchor moves with the stage times
    /// the lane has evaluated, and a run alone would have evaluated those.
    disturbance: W,
}

/// What every lane of one [`adaptive_in`] call shares.
struct LaneContext<'m, const N: usize, P> {
    plant: &'m P,
    rules: &'m [RuleModel],
    controller: ControllerStep,
    tol: Tolerance,
    opts: &'m AdaptiveOptions,
    kinks: bool,
    /// For each rule, another rule whose margin is never below its own
    /// ([`RuleModel::margin_dominates`]; of several, the one with the
    /// largest `λ`): in a lane with both, where that one is quiet over a
    /// step so is this one, and its bound is not computed.
    dominator: Vec<Option<usize>>,
}

/// A member whose state condition holds in a step: the sub-interval
/// `(lo, hi]` the scan found it in, and its margin at both ends (`None` at
/// `lo` where the scan did not evaluate it).
#[derive(Clone, Copy, Debug)]
struct Crossing {
    member: usize,
    lo: f64,
    hi: f64,
    margin_lo: Option<f64>,
    margin_hi: f64,
}

/// Buffers the steps of one [`adaptive_in`] call reuse, so that a step
/// allocates nothing.
#[derive(Default)]
struct Scratch {
    /// Members still being scanned in a step, with their margin at the
    /// left end of the current sub-interval.
    pending: Vec<(usize, Option<f64>)>,
    /// Members whose state condition holds in the step.
    crossing: Vec<Crossing>,
    /// Per rule, whether its own bound says it is quiet over the step
    /// (`None`: not computed yet in this step).
    quiet: Vec<Option<bool>>,
}

/// [`adaptive_with`] with the stage disturbance that fits: the paper's
/// plants at the bound get a [`WaveDisturbance`] of their own (a copy of
/// the simulator, which the other plants, rare in `reproduce`, are spared).
fn adaptive_in<const N: usize, P: Plant>(
    plant: &P,
    model: &LoopModel,
    rules: &[RuleModel],
    x0: State,
    opts: &AdaptiveOptions,
) -> Vec<AdaptiveOutcome> {
    let paper =
        matches!(model.plant, PlantModel::Example1(_) | PlantModel::Example2(_) | PlantModel::Example3(_));
    match WaveDisturbance::new(plant, &model.disturbance) {
        #[cfg(target_arch = "x86_64")]
        Some(wave) if paper && std::arch::is_x86_feature_detected!("avx") => {
            // SAFETY: the processor has AVX, the one feature the function enables.
            unsafe { adaptive_wave_avx::<N, P>(plant, model, rules, x0, opts, wave) }
        }
        Some(wave) if paper => adaptive_with::<N, P, _>(plant, model, rules, x0, opts, wave),
        _ => {
            let mixed = MixedDisturbance::new(plant, &model.disturbance);
            adaptive_with::<N, P, _>(plant, model, rules, x0, opts, mixed)
        }
    }
}

/// [`adaptive_with`] of a paper plant at the bound (`reproduce`'s runs),
/// compiled for processors with AVX: the same operations (Rust fuses no
/// multiply and add unless told), so the same bits, in the three-operand
/// VEX encoding, which needs none of the register copies that SSE2's
/// two-operand form spends a quarter of the step's instructions on. Every
/// function of the step is `#[inline(always)]` so that it is compiled into
/// this one with the feature.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn adaptive_wave_avx<const N: usize, P: Plant>(
    plant: &P,
    model: &LoopModel,
    rules: &[RuleModel],
    x0: State,
    opts: &AdaptiveOptions,
    wave: WaveDisturbance,
) -> Vec<AdaptiveOutcome> {
    adaptive_with::<N, P, _>(plant, model, rules, x0, opts, wave)
}

#[inline(always)]
fn adaptive_with<const N: usize, P: Plant, W: StageDisturbance>(
    plant: &P,
    model: &LoopModel,
    rules: &[RuleModel],
    x0: State,
    opts: &AdaptiveOptions,
    disturbance: W,
) -> Vec<AdaptiveOutcome> {
    let cx = LaneContext::<N, P> {
        plant,
        rules,
        controller: ControllerStep::new(model.controller.clone()),
        tol: Tolerance { rtol: opts.rtol, atol: 1e-300, h_max: opts.h_max },
        opts,
        kinks: scales_with_bound(&model.disturbance) && plant.disturbance_bound_switch(&x0).is_some(),
        dominator: dominators(rules),
    };
    let mut outs: Vec<AdaptiveOutcome> =
        rules.iter().map(|_| AdaptiveOutcome { event_times: vec![0.0], ..Default::default() }).collect();
    let mut lanes = vec![Lane {
        members: (0..rules.len()).collect(),
        t: 0.0,
        x: head::<N>(&x0),
        h: opts.h_max.min(1e-3),
        last: LastEvent { t: 0.0, x: x0, index: 0 },
        u: cx.controller.on_event(&x0),
        disturbance,
    }];
    let mut scratch = Scratch::default();
    while let Some(lane) = lanes.pop() {
        run_lane(&cx, lane, &mut lanes, &mut outs, &mut scratch);
    }
    outs
}

/// For each of `rules`, the one among the others that dominates its margin
/// ([`RuleModel::margin_dominates`]) with the largest `λ`, if any.
fn dominators(rules: &[RuleModel]) -> Vec<Option<usize>> {
    let lambda = |r: &RuleModel| match r {
        RuleModel::Paper(p) => p.design.lambda(),
        _ => f64::NEG_INFINITY,
    };
    (0..rules.len())
        .map(|m| {
            (0..rules.len())
                .filter(|&d| d != m && rules[d].margin_dominates(&rules[m]))
                .max_by(|&a, &b| lambda(&rules[a]).total_cmp(&lambda(&rules[b])))
        })
        .collect()
}

/// Runs one lane until its members' runs end, or until they part: rules
/// that have different deadlines or find a crossing in a step the others do
/// not go on in lanes of their own, pushed onto `lanes`. A lane of one rule
/// goes on from its own crossings in place.
#[inline(always)]
fn run_lane<const N: usize, P: Plant, W: StageDisturbance>(
    cx: &LaneContext<'_, N, P>,
    lane: Lane<N, W>,
    lanes: &mut Vec<Lane<N, W>>,
    outs: &mut [AdaptiveOutcome],
    scratch: &mut Scratch,
) {
    let (opts, tol) = (cx.opts, &cx.tol);
    let Lane { mut members, mut t, mut x, mut h, mut last, mut u, disturbance } = lane;
    'events: while t < opts.horizon {
        let deadline_of =
            |m: usize| cx.rules[m].deadline(&last).unwrap_or(f64::INFINITY).min(opts.horizon).to_bits();
        let first = deadline_of(members[0]);
        if members.iter().any(|&m| deadline_of(m) != first) {
            // Different deadlines, different landings: one lane per deadline.
            let mut rest = members;
            while let Some(&m0) = rest.first() {
                let d = deadline_of(m0);
                let (same, other): (Vec<usize>, Vec<usize>) =
                    rest.into_iter().partition(|&m| deadline_of(m) == d);
                lanes.push(Lane { members: same, t, x, h, last, u, disturbance: disturbance.clone() });
                rest = other;
            }
            return;
        }
        let deadline = f64::from_bits(first);
        let f = held_rate_in::<N, P, W>(cx.plant, &disturbance, u, opts.energies);
        let mut k = f(t, &x);
        loop {
            let to_deadline = deadline - t;
            let mut landing = h >= to_deadline * (1.0 - 1e-12);
            let mut step = if landing { to_deadline } else { h };
            let mut at_kink = false;
            // A kink of the disturbance bound inside the step: end the step on
            // it (the first attempt's dense output places it) rather than let
            // the step control shrink the step around it. (One call site of
            // the step, so that it is inlined once.)
            let a = loop {
                let a = pair::attempt(&f, t, &x, &k, step, tol);
                if cx.kinks
                    && !at_kink
                    && let Some(t_kink) = find_kink(cx.plant, &x, &a.dense, t, t + step)
                {
                    landing = false;
                    at_kink = true;
                    step = t_kink - t;
                    continue;
                }
                break a;
            };
            if !(a.err <= 1.0) {
                if step < 1e-14 * t.abs().max(1.0) {
                    members.iter().for_each(|&m| outs[m].diverged = true);
                    return;
                }
                h = if a.err.is_finite() { step * tol.factor(a.err).min(1.0) } else { step * 0.2 };
                continue;
            }
            // Members share their whole history, so their counts are equal.
            let mut limit = false;
            for &m in &members {
                outs[m].steps += 1;
                if outs[m].steps >= opts.max_steps {
                    outs[m].step_limit = true;
                    limit = true;
                }
            }
            if limit {
                return;
            }
            let t_new = if landing { deadline } else { t + step };
            // A crossing of the state condition inside this step? The margin is
            // scanned at interior points of the dense output too: thresholds
            // like |x|/3 dip to zero when a component passes through zero, and
            // a crossing that opens and closes within one step must not be missed.
            scan_for_crossings(cx.rules, &cx.dominator, &members, &last, &a.dense, (t, t_new), scratch);
            if !scratch.crossing.is_empty() {
                let alone = members.len() == 1;
                for c in &scratch.crossing {
                    let m = c.member;
                    // Each crossing rule goes on alone from its event, with the
                    // disturbance as it stands after this step: a lane of one
                    // rule in place, any other in a lane of its own.
                    let own = (!alone).then(|| disturbance.clone());
                    let (t_star, x_star, dq) = {
                        let at = (t, &x, &k);
                        let locate = |fm: &dyn Fn(f64, &SVector<f64, N>) -> Rate<N, 2>| {
                            locate_crossing(
                                fm,
                                &cx.rules[m],
                                &last,
                                at,
                                &a,
                                c,
                                tol,
                                opts.time_tol,
                                opts.energies,
                            )
                        };
                        match &own {
                            None => locate(&f),
                            Some(own) => locate(&held_rate_in::<N, P, W>(cx.plant, own, u, opts.energies)),
                        }
                    };
                    let out = &mut outs[m];
                    out.z_energy += dq[0];
                    out.w_energy += dq[1];
                    if t_star - last.t < MIN_EVENT_SEPARATION_S {
                        out.zeno = true;
                        continue;
                    }
                    if t_star >= opts.horizon {
                        continue;
                    }
                    let xp = padded(&x_star);
                    out.event_times.push(t_star);
                    let next_last = LastEvent { t: t_star, x: xp, index: last.index + 1 };
                    let next_u = cx.controller.on_event(&xp);
                    match own {
                        None => {
                            (t, x, h, last, u) = (t_star, x_star, h.max(1e-6), next_last, next_u);
                            continue 'events;
                        }
                        Some(own) => lanes.push(Lane {
                            members: vec![m],
                            t: t_star,
                            x: x_star,
                            h: h.max(1e-6),
                            last: next_last,
                            u: next_u,
                            disturbance: own,
                        }),
                    }
                }
                let crossing = &scratch.crossing;
                members.retain(|m| crossing.iter().all(|c| c.member != *m));
                if members.is_empty() {
                    return;
                }
            }
            for &m in &members {
                outs[m].z_energy += a.dq[0];
                outs[m].w_energy += a.dq[1];
            }
            t = t_new;
            x = a.y;
            k = a.k_end;
            // After a step cut short at a kink, go on with the step that was
            // tried: the kink, not the solution, was what it ran into.
            let tried = if at_kink { h } else { 0.0 };
            h = (step * tol.factor(a.err)).min(opts.h_max).max(tried);
            if !x.iter().all(|v| v.is_finite()) {
                members.iter().for_each(|&m| outs[m].diverged = true);
                return;
            }
            if landing {
                if deadline >= opts.horizon && t >= opts.horizon {
                    return;
                }
                if deadline_reached(t, deadline) {
                    let xp = padded(&x);
                    last = LastEvent { t, x: xp, index: last.index + 1 };
                    members.iter().for_each(|&m| outs[m].event_times.push(t));
                    u = cx.controller.on_event(&xp);
                    continue 'events;
                }
            }
        }
    }
}

/// Whether `w` is scaled by the plant's disturbance bound (and so inherits its kinks).
fn scales_with_bound(d: &Disturbance) -> bool {
    matches!(d, Disturbance::BoundSin { .. } | Disturbance::BoundCos { .. } | Disturbance::Noise { .. })
}

/// The first instant in `(t0, t1)` at which the plant's
/// [`Plant::disturbance_bound_switch`] changes sign on the dense output of a
/// step, located to 1e-12 of the step (on the far side of the kink), or
/// `None` if it keeps its sign at the scan points. A step whose dense output
/// stays in a box where the plant says the switch keeps its sign
/// ([`Plant::disturbance_bound_switch_steady`]) is not scanned: the scan
/// would find nothing there. A kink within 1e-6 of the step from either end
/// is left to the step control: straddling it costs next to nothing, and
/// stopping there would only add tiny steps.
#[inline(always)]
fn find_kink<const N: usize, P: Plant>(
    plant: &P,
    x0: &SVector<f64, N>,
    dense: &pair::Dense<N>,
    t0: f64,
    t1: f64,
) -> Option<f64> {
    let switch = |y: &SVector<f64, N>| plant.disturbance_bound_switch(&padded(y));
    let s0 = switch(x0)?;
    let (centre, radius) = dense.bounds();
    if plant.disturbance_bound_switch_steady(&padded(&centre), &padded(&radius)) {
        return None;
    }
    let start = s0 > 0.0;
    let span = t1 - t0;
    let (mut lo, mut s_lo) = (t0, s0);
    let mut hi = None;
    for j in 1..=SCAN_POINTS {
        let tj = t0 + span * (j as f64 / SCAN_POINTS as f64);
        let s = switch(&dense.eval(tj))?;
        if (s > 0.0) != start {
            hi = Some((tj, s));
            break;
        }
        (lo, s_lo) = (tj, s);
    }
    let (mut hi, mut s_hi) = hi?;
    // Illinois false position on the switch (a few evaluations where
    // halving took forty), bisection where it leaves the bracket; at most
    // 60 evaluations, fewer where the times run out of bits.
    let mut kept = 0i8;
    for _ in 0..60 {
        if hi - lo <= 1e-12 * span {
            break;
        }
        let mut mid = hi - s_hi * (hi - lo) / (s_hi - s_lo);
        if !(mid > lo && mid < hi) {
            mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
        }
        let s = switch(&dense.eval(mid))?;
        if (s > 0.0) != start {
            (hi, s_hi) = (mid, s);
            if kept == 1 {
                s_lo *= 0.5;
            }
            kept = 1;
        } else {
            (lo, s_lo) = (mid, s);
            if kept == -1 {
                s_hi *= 0.5;
            }
            kept = -1;
        }
    }
    (hi - t0 > 1e-6 * span && t1 - hi > 1e-6 * span).then_some(hi)
}

/// Points per step at which the margin is checked on the dense output.
const SCAN_POINTS: u32 = 4;

/// For each of `members`, the first sub-interval `(lo, hi]` of the step
/// `[t0, t1]` at whose right end its rule's state condition holds, if any,
/// into `scratch.crossing` (a rule without a state condition never
/// crosses). The state at a scan point is interpolated once for all members.
/// A member whose `dominator` shares the lane and is quiet over the step is
/// quiet too.
#[inline(always)]
fn scan_for_crossings<const N: usize>(
    rules: &[RuleModel],
    dominator: &[Option<usize>],
    members: &[usize],
    last: &LastEvent,
    dense: &pair::Dense<N>,
    (t0, t1): (f64, f64),
    scratch: &mut Scratch,
) {
    let Scratch { pending, crossing, quiet: quiet_own } = scratch;
    crossing.clear();
    let point = |j: u32| if j == SCAN_POINTS { t1 } else { t0 + (t1 - t0) * (j as f64 / SCAN_POINTS as f64) };
    // A rule whose margin is bounded below zero over the whole step would
    // find nothing at the scan points: it is not scanned.
    let (centre, radius) = dense.bounds();
    let bounds = StateBounds { centre: padded(&centre), radius: padded(&radius) };
    // Inlined where it is called (so into the AVX copy too), not a function of its own.
    let quiet = {
        #[inline(always)]
        |m: usize| rules[m].quiet_over((t0, t1), &bounds, last)
    };
    if let [m] = *members {
        // One rule (most lanes): the same scan without the bookkeeping.
        if quiet(m) {
            return;
        }
        let (rule, mut lo, mut at_lo) = (&rules[m], t0, None);
        for j in 1..=SCAN_POINTS {
            let tj = point(j);
            if tj > last.t {
                match rule.margin(tj, &padded(&dense.eval(tj)), last) {
                    None => return,
                    Some(v) if v >= 0.0 => {
                        crossing.push(Crossing { member: m, lo, hi: tj, margin_lo: at_lo, margin_hi: v });
                        return;
                    }
                    Some(v) => at_lo = Some(v),
                }
            }
            lo = tj;
        }
        return;
    }
    pending.clear();
    quiet_own.clear();
    quiet_own.resize(rules.len(), None);
    let mut own = |m: usize| *quiet_own[m].get_or_insert_with(|| quiet(m));
    for &m in members {
        let by_dominator = matches!(dominator[m], Some(d) if members.contains(&d) && own(d));
        if !(by_dominator || own(m)) {
            pending.push((m, None));
        }
    }
    let mut lo = t0;
    for j in 1..=SCAN_POINTS {
        if pending.is_empty() {
            return;
        }
        let tj = point(j);
        if tj > last.t {
            let x = padded(&dense.eval(tj));
            pending.retain_mut(|(m, at_lo)| match rules[*m].margin(tj, &x, last) {
                None => false,
                Some(v) if v >= 0.0 => {
                    crossing.push(Crossing { member: *m, lo, hi: tj, margin_lo: *at_lo, margin_hi: v });
                    false
                }
                Some(v) => {
                    *at_lo = Some(v);
                    true
                }
            });
        }
        lo = tj;
    }
}

/// Finds the first instant in the bracket `(lo, hi]` of the step from
/// `(t0, x0)` where the margin reaches zero, on the dense output, and the
/// state there (with the quadrature increments from `t0` if `energies`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn locate_crossing<const N: usize>(
    f: &dyn Fn(f64, &SVector<f64, N>) -> Rate<N, 2>,
    rule: &RuleModel,
    last: &LastEvent,
    (t0, x0, k0): (f64, &SVector<f64, N>, &Rate<N, 2>),
    step: &pair::Attempt<N, 2>,
    bracket: &Crossing,
    tol: &Tolerance,
    time_tol: f64,
    energies: bool,
) -> (f64, SVector<f64, N>, [f64; 2]) {
    // Inlined where it is called (as the step is), not a function of its own.
    let margin = {
        #[inline(always)]
        |t: f64| -> f64 {
            let x = padded(&step.dense.eval(t));
            rule.margin(t, &x, last).unwrap_or(-1.0)
        }
    };
    let (mut a, mut b) = (bracket.lo, bracket.hi);
    let mut fb = bracket.margin_hi;
    // The margin is non-negative at the start of the step only right after a
    // reset at the origin; there, and where the bracket starts at the last
    // event (where the error is zero), false position starts from −1.
    let mut fa = if a <= last.t {
        -1.0
    } else {
        match bracket.margin_lo.unwrap_or_else(|| margin(a)) {
            v if v >= 0.0 => -1.0,
            v => v,
        }
    };
    // Each estimate is evaluated at two points a little under the tolerance
    // either side of it: the two evaluations are independent (the processor
    // overlaps them, where the chain of single evaluations waits on each),
    // once the estimate is within that distance of the crossing they close
    // the bracket in the same round instead of the next, and their
    // difference gives the margin's slope there. The next estimate is
    // Newton's from that slope (near the crossing the error about squares
    // each round), or where that leaves the bracket Illinois false position
    // (which, keeping one end, shrinks the error by a factor per round), with
    // bisection as a safeguard.
    let mut side = 0i8;
    let straddle = 0.45 * time_tol;
    let mut newton = f64::NAN;
    for _ in 0..200 {
        if b - a <= time_tol {
            break;
        }
        // At least half the tolerance inside either end: where the crossing
        // lies next to one end (its margin tiny), the estimate rounds onto
        // that end, and halving from the other took twenty and more
        // evaluations (most of Example 1's events) where one just past the
        // end closes the bracket.
        let inset = 0.5 * time_tol;
        let (a_in, b_in) = (a + inset, b - inset);
        let mut c = if newton > a_in && newton < b_in {
            newton
        } else {
            (b - fb * (b - a) / (fb - fa)).clamp(a_in, b_in)
        };
        if !(c > a && c < b && c.is_finite()) {
            c = 0.5 * (a + b);
        }
        let (lo, hi) = (c - straddle, c + straddle);
        let (lo, hi) = (if lo > a { lo } else { c }, if hi < b { hi } else { c });
        let (f_lo, f_hi) = (margin(lo), margin(hi));
        // The secant through the pair (NaN or infinite, and so not used,
        // where the two points coincide or their margins are equal).
        newton = lo - f_lo * (hi - lo) / (f_hi - f_lo);
        if f_lo >= 0.0 {
            b = lo;
            fb = f_lo;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        } else if f_hi >= 0.0 {
            (a, fa, b, fb) = (lo, f_lo, hi, f_hi);
        } else {
            a = hi;
            fa = f_hi;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        }
    }
    // The state there is the dense output's, accurate to the step's
    // tolerance like the step itself; the quadratures, which the dense output
    // does not carry, come from a fresh step to the instant when they are wanted.
    let t_star = b;
    let dq = if energies { pair::attempt(&f, t0, x0, k0, t_star - t0, tol).dq } else { [0.0; 2] };
    (t_star, step.dense.eval(t_star), dq)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    fn plant(name: &str) -> (PlantStep, LoopModel) {
        let s = Scenario::builtin(name).unwrap();
        let m = s.loop_model();
        (PlantStep::new(m.plant.clone(), m.disturbance.clone(), s.x0_state(), 1e-3, 10), m)
    }

    #[test]
    fn a_switch_at_zero_is_apply_then_advance_bit_for_bit() {
        let (mut a, _) = plant("example2-static");
        let (mut b, _) = plant("example2-static");
        let mut u = Input::zeros();
        u[0] = -0.4;
        a.apply(u);
        a.advance();
        b.advance_with_switches(&[(0.0, u)]);
        assert_eq!(a.state(), b.state());
        assert_eq!(a.energies(), b.energies());
        assert_eq!(b.input(), &u);
    }

    #[test]
    fn a_switch_mid_tick_splits_the_integration() {
        let (mut p, m) = plant("example3-static");
        let x0 = *p.state();
        let mut u = Input::zeros();
        u[0] = 0.7;
        p.advance_with_switches(&[(0.3, u)]);
        let (xm, q1) = integrate_span(&m.plant, &m.disturbance, &Input::zeros(), 0.0, &x0, 0.3e-3, 3);
        let (x1, q2) = integrate_span(&m.plant, &m.disturbance, &u, 0.3e-3, &xm, 0.7e-3, 7);
        assert_eq!(p.state(), &x1);
        assert_eq!(p.energies(), (q1[0] + q2[0], q1[1] + q2[1]));
        assert_eq!(p.tick(), 1);
        // A switch moves the state: the update acted inside the tick.
        let (mut q, _) = plant("example3-static");
        q.advance();
        assert_ne!(q.state(), p.state());
    }

    #[test]
    fn time_is_computed_not_accumulated() {
        let (mut p, _) = plant("example1-static");
        for _ in 0..1000 {
            p.advance();
        }
        assert_eq!(p.time(), 1000.0 * 1e-3);
    }

    #[test]
    fn detector_fires_first_at_t0_and_counts_events() {
        let s = Scenario::builtin("example1-periodic").unwrap();
        let mut d = DetectorStep::new(s.loop_model().rule);
        let x = s.x0_state();
        let e0 = d.observe(0, 0.0, &x).unwrap();
        assert_eq!((e0.index, e0.tick), (0, 0));
        assert!(d.observe(1, 0.001, &x).is_none());
        let e1 = d.observe(250, 0.25, &x).unwrap();
        assert_eq!(e1.index, 1);
    }

    #[test]
    fn a_continuing_detector_numbers_on_and_keeps_the_decayed_allowance() {
        let s = Scenario::builtin("example1-discrete").unwrap();
        let rule = s.loop_model().rule;
        let first_fire = |d: &mut DetectorStep| {
            let x0 = s.x0_state();
            let e0 = d.observe(0, 0.0, &x0).unwrap();
            let later = (1..5000u64).find_map(|k| {
                let x = x0 * (1.0 - 1e-3 * k as f64);
                d.observe(k, k as f64 * 1e-3, &x)
            });
            (e0, later.expect("the error grows until the rule fires"))
        };
        let (f0, f1) = first_fire(&mut DetectorStep::new(rule.clone()));
        let (c0, c1) = first_fire(&mut DetectorStep::continuing(rule, 5));
        assert_eq!((f0.index, f1.index), (0, 1));
        assert_eq!((c0.index, c1.index), (5, 6));
        // κ̂θ^i/i! has decayed by event 5: the continuing detector fires sooner.
        assert!(c1.tick < f1.tick, "continuing fired at {}, fresh at {}", c1.tick, f1.tick);
    }

    #[test]
    fn grid_and_adaptive_simulators_agree_as_the_step_shrinks() {
        let s = Scenario::builtin("example2-static").unwrap();
        let m = s.loop_model();
        let adaptive =
            simulate_adaptive(&m, s.x0_state(), &AdaptiveOptions { horizon: 10.0, ..Default::default() });
        let grid = |h: f64, localize: bool| {
            let opts = GridOptions {
                h,
                substeps: 4,
                ticks: (10.0 / h).round() as u64,
                localize,
                trajectory_every: 0,
            };
            simulate_grid(&m, s.x0_state(), &opts)
        };
        let coarse = grid(1e-3, true);
        let fine = grid(1e-4, true);
        let first = |o: &SimOutcome, i: usize| o.events[i].event.t;
        for i in 1..6 {
            let a = adaptive.event_times[i];
            assert!((first(&fine, i) - a).abs() < (first(&coarse, i) - a).abs() + 1e-6, "event {i}");
            assert!((first(&fine, i) - a).abs() < 1e-5, "event {i}: {} vs {a}", first(&fine, i));
        }
        // Without localisation the first event lands on the grid at most one
        // tick late (later events then start from a slightly different state).
        let plain = grid(1e-3, false);
        let d = first(&plain, 1) - adaptive.event_times[1];
        assert!((-1e-9..1.0e-3 + 1e-9).contains(&d), "{d}");
        assert!(plain.events.iter().all(|e| (e.event.t - e.event.tick as f64 * 1e-3).abs() < 1e-12));
    }

    #[test]
    fn the_avx_copy_gives_the_same_bits_as_the_sse2_one() {
        // `simulate_adaptive_rules` takes the AVX copy where the processor
        // has AVX; `adaptive_with` called here is the SSE2 build.
        for name in ["example3-static", "example3-continuous", "example2-discrete"] {
            let m = Scenario::builtin(name).unwrap().loop_model();
            let rules = vec![m.rule.clone()];
            let opts = AdaptiveOptions { horizon: 10.0, rtol: 1e-8, ..AdaptiveOptions::default() };
            let x0 = crate::state_from(&[0.6, -0.3]);
            let sse2 = match &m.plant {
                PlantModel::Example2(p) => {
                    let wave = WaveDisturbance::new(p, &m.disturbance).unwrap();
                    adaptive_with::<2, _, _>(p, &m, &rules, x0, &opts, wave)
                }
                PlantModel::Example3(p) => {
                    let wave = WaveDisturbance::new(p, &m.disturbance).unwrap();
                    adaptive_with::<2, _, _>(p, &m, &rules, x0, &opts, wave)
                }
                _ => unreachable!(),
            };
            let dispatched = simulate_adaptive_rules(&m, &rules, x0, &opts);
            let bits = |o: &AdaptiveOutcome| {
                let times: Vec<u64> = o.event_times.iter().map(|t| t.to_bits()).collect();
                (times, o.z_energy.to_bits(), o.w_energy.to_bits(), o.steps)
            };
            assert_eq!(bits(&sse2[0]), bits(&dispatched[0]), "{name}");
            assert!(sse2[0].event_times.len() > 2, "{name}");
        }
    }

    #[test]
    fn the_stage_disturbance_is_the_disturbance() {
        let plant = Scenario::builtin("example3-static").unwrap().loop_model().plant;
        let kinds = [
            Disturbance::BoundCos { amplitude: 0.8, omega: 1.0, phase: 0.0 },
            Disturbance::BoundSin { amplitude: 1.0, omega: 2.5, phase: 0.4 },
            Disturbance::Sin { amplitude: 1.0, omega: 1.0, phase: 0.0 },
            Disturbance::Zero,
        ];
        for d in &kinds {
            let stage = MixedDisturbance::new(&plant, d);
            let wave = WaveDisturbance::new(&plant, d);
            // Forward in small and large strides, and back (a rejected step).
            let mut t = 0.0;
            for i in 0..5000 {
                t += [0.003, 0.04, 0.2, -0.05, 1.7][i % 5];
                let x = crate::state_from(&[(0.37 * i as f64).sin(), -0.6 + 1e-3 * i as f64]);
                let (a, b) = (stage.eval(&plant, t, &x)[0], d.eval(&plant, t, &x)[0]);
                if let Some(wave) = &wave {
                    assert_eq!(wave.eval(&plant, t, &x)[0].to_bits(), a.to_bits(), "{d:?} t={t}");
                }
                // Both round the angle ωt + φ, to a few ulp of it.
                let ulps = 4.0 * f64::EPSILON * (1.0 + 2.5 * t.abs());
                assert!((a - b).abs() <= ulps * plant.disturbance_bound(&x), "{d:?} t={t}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn a_step_ends_on_a_kink_of_the_bound_not_across_it() {
        // Example 3 from x0 = (0.6, −0.3): |x1| − |x2| changes sign within 0.1 s.
        let m = Scenario::builtin("example3-static").unwrap().loop_model();
        let stage = MixedDisturbance::new(&m.plant, &m.disturbance);
        let x0 = nalgebra::Vector2::new(0.6, -0.3);
        let u = ControllerStep::new(m.controller.clone()).on_event(&padded(&x0));
        let f = held_rate_in::<2, _, _>(&m.plant, &stage, u, false);
        let tol = Tolerance { rtol: 1e-8, atol: 1e-300, h_max: 0.2 };
        let a = pair::attempt(&f, 0.0, &x0, &f(0.0, &x0), 0.1, &tol);
        let switch = |t: f64| m.plant.disturbance_bound_switch(&padded(&a.dense.eval(t))).unwrap();
        assert!(switch(0.0) > 0.0 && switch(0.1) < 0.0);
        let t_kink = find_kink(&m.plant, &x0, &a.dense, 0.0, 0.1).expect("a kink inside the step");
        assert!(switch(t_kink) <= 0.0 && switch(t_kink - 1e-12) > 0.0, "{t_kink}");
        // No kink: no cut.
        assert_eq!(find_kink(&m.plant, &x0, &a.dense, 0.0, 0.5 * t_kink), None);
    }

    #[test]
    fn through_kinks_the_adaptive_run_converges() {
        // Example 3, discrete rule: its state condition never fires, so the
        // runs differ only in how they integrate (through kinks of |x|∞).
        let s = Scenario::builtin("example3-continuous").unwrap();
        let m = s.loop_model();
        let x0 = crate::state_from(&[0.6, -0.3]);
        let run = |rtol: f64| {
            simulate_adaptive(
                &m,
                x0,
                &AdaptiveOptions { horizon: 10.0, rtol, energies: false, ..Default::default() },
            )
        };
        let (a, b) = (run(1e-8), run(1e-12));
        assert!(a.event_times.len() > 3, "{:?}", a.event_times);
        assert_eq!(a.event_times.len(), b.event_times.len());
        for (x, y) in a.event_times.iter().zip(&b.event_times) {
            assert!((x - y).abs() < 1e-6, "{x} vs {y}");
        }
    }

    #[test]
    fn rules_run_together_give_each_rule_its_own_run_bit_for_bit() {
        // Example 3's three rules at two λ from one initial state: the static
        // and continuous runs part at their first events, the discrete ones
        // (same Δ, a state condition that does not fire) stay together.
        let x0 = crate::state_from(&[0.6, -0.3]);
        let mut models = Vec::new();
        for name in ["example3-static", "example3-continuous", "example3-discrete"] {
            for lambda in [1e-3, 1.0] {
                let mut s = Scenario::builtin(name).unwrap();
                if let crate::scenario::RuleSpec::Paper { params, .. } = &mut s.rule {
                    params.lambda = lambda;
                }
                models.push(s.loop_model());
            }
        }
        let rules: Vec<RuleModel> = models.iter().map(|m| m.rule.clone()).collect();
        for energies in [false, true] {
            let opts = AdaptiveOptions { horizon: 10.0, rtol: 1e-8, energies, ..Default::default() };
            let together = simulate_adaptive_rules(&models[0], &rules, x0, &opts);
            assert_eq!(together.len(), rules.len());
            for (m, out) in models.iter().zip(&together) {
                let alone = simulate_adaptive(m, x0, &opts);
                assert!(alone.event_times.len() > 5, "{:?}", alone.event_times);
                assert_eq!(out, &alone, "{:?} energies {energies}", m.rule.kind());
            }
            // The discrete runs at the two λ are the same run.
            assert_eq!(together[4], together[5]);
            assert_ne!(together[0].event_times, together[1].event_times);
        }
        assert!(simulate_adaptive_rules(&models[0], &[], x0, &AdaptiveOptions::default()).is_empty());
    }
}
