//! # controller-proc: the zero-order-hold controller
//!
//! Computes `u = k(x(t_i))` for every [`EventSample`] and publishes it as a
//! [`ControlUpdate`]; the plant holds it until the next one. The law is
//! [`etcosim_core::closed_loop::ControllerStep`], the same code `sim` runs;
//! the loop around it is the runtime's ([`etcosim_runtime::stage`]).

use etcosim_core::closed_loop::ControllerStep;
use etcosim_core::wire::{ControlUpdate, EventSample, pack, unpack};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, Transport};
use etcosim_runtime::config::{ProcessConfig, Role};
use etcosim_runtime::exit::{Process, ProcessRun};
use etcosim_runtime::latency::SmallCounts;
use etcosim_runtime::live::Counter;
use etcosim_runtime::part::{ControllerFigures, Histogram, RoleFigures};
use etcosim_runtime::stage::{Input, InputFigures, Port, Reactor, StageContext, StageError, run_reactor};

pub mod fleet;

/// The controller process.
pub struct Controller;

impl Process for Controller {
    const ROLE: Role = Role::Controller;
    type Error = StageError;
    fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ProcessRun<StageError> {
        run_reactor::<T, ControllerStage<T>>(config, transport)
    }
}

/// The controller's own part of the loop: the law and the control port.
struct ControllerStage<T: Transport> {
    controller: ControllerStep,
    m: usize,
    incarnation: u32,
    control: Port<T, ControlUpdate>,
    /// `--keep-warm`: the state of the last event, for the quiet ticks'
    /// warm-up of the law (`None`: not warming).
    warm_x: Option<etcosim_core::State>,
    /// Events taken since the last wait, and how many each drain found.
    drained: u64,
    queue_depth: SmallCounts,
}

/// Writes the answer `u` (of `m` inputs) to event `e`, received at `recv`,
/// into `c`: the real update and the rehearsal's answer are written alike.
/// The send stamp is the last field written.
#[inline]
fn write_answer(
    c: &mut ControlUpdate,
    e: &EventSample,
    u: &etcosim_core::Input,
    m: usize,
    incarnation: u32,
    seq: u64,
    recv: u64,
) {
    c.header = e.header;
    c.header.seq = seq;
    c.header.incarnation = incarnation;
    c.event_index = e.event_index;
    c.detector_incarnation = e.header.incarnation;
    c.state_seq = e.state_seq;
    c.m = m as u32;
    c.u = pack(u.as_slice(), m);
    c.stamps = e.stamps;
    c.stamps.event_received_ns = recv;
    c.stamps.control_sent_ns = now_ns();
}

impl<T: Transport> Reactor<T> for ControllerStage<T> {
    const ROLE: Role = Role::Controller;
    const INPUT: Channel = Channel::Event;
    const RECEIVED: Counter = Counter::EventReceived;
    const HOP: Histogram = Histogram::DetectorToController;
    type In = EventSample;

    fn sent_ns(e: &EventSample) -> u64 {
        e.stamps.event_sent_ns
    }

    fn new(config: &ProcessConfig, transport: &T) -> Result<Self, StageError> {
        Ok(ControllerStage {
            controller: ControllerStep::new(config.scenario.loop_model().controller),
            m: config.scenario.plant.m(),
            incarnation: config.incarnation,
            control: Port::open(transport, Channel::Control, Counter::ControlSent)?,
            warm_x: config.keep_warm.then(etcosim_core::State::zeros),
            drained: 0,
            queue_depth: SmallCounts::new(),
        })
    }

    fn start(&mut self, config: &ProcessConfig, run_hash: u64) -> Result<(), StageError> {
        Ok(self.control.greet(run_hash, config.connect_timeout)?)
    }

    #[inline]
    fn process(
        &mut self,
        e: &EventSample,
        recv: u64,
        _: &mut Input<'_, T, EventSample>,
        ctx: &StageContext<'_>,
    ) -> Result<(), StageError> {
        self.drained += 1;
        let x = unpack(&e.x, e.n);
        let u = self.controller.on_event(&x);
        if let Some(w) = &mut self.warm_x {
            *w = x;
        }
        let (m, incarnation) = (self.m, self.incarnation);
        self.control.publish(&ctx.live, |c: &mut ControlUpdate, seq| {
            write_answer(c, e, &u, m, incarnation, seq, recv);
        })?;
        Ok(())
    }

    fn idle(&mut self) {
        // Updates are sparse: drop a killed plant's connection within a
        // second rather than at the next event (see the detector).
        self.control.refresh_connections();
    }

    fn rehearse(&mut self, e: &EventSample, recv: u64, _: &StageContext<'_>) -> Result<(), StageError> {
        // As `process` does, without touching the state or the counts: the
        // law on the rehearsal's state and its answer, marked a rehearsal.
        let u = self.controller.on_event(&unpack(&e.x, e.n));
        let (m, incarnation) = (self.m, self.incarnation);
        self.control.rehearse(|c: &mut ControlUpdate| {
            write_answer(c, e, &u, m, incarnation, e.header.seq, recv);
        })?;
        Ok(())
    }

    fn quiet(&mut self) -> Result<(), StageError> {
        // Between events (`--wait predictive` calls this once a quiet tick):
        // run the law and the control send unsent, so an event finds them warm.
        if let Some(x) = &self.warm_x {
            std::hint::black_box(self.controller.on_event(std::hint::black_box(x)));
            self.control.warm()?;
        }
        Ok(())
    }

    fn pump(&mut self, now_ns: u64) -> Result<Option<u64>, etcosim_ipc::IpcError> {
        // Called before every wait: what the drain just took is one queue depth.
        if self.drained > 0 {
            self.queue_depth.record(self.drained);
            self.drained = 0;
        }
        self.control.pump(now_ns)
    }

    fn stop(&mut self, ctx: &StageContext<'_>) -> Result<(), StageError> {
        // The end marker goes back to the plant: everything before it has been answered.
        self.control.send_end(ctx.run_hash);
        Ok(())
    }

    fn figures(&self, input: InputFigures) -> RoleFigures {
        RoleFigures::Controller(ControllerFigures {
            event: input.counts,
            control: self.control.counts(),
            control_unreceived: self.control.unreceived(),
            detector_to_controller: input.hop,
            queue_depth: self.queue_depth.buckets(),
        })
    }
}
