//! # controller-proc: the zero-order-hold controller
//!
//! Computes `u = k(x(t_i))` for every [`EventSample`] and publishes it as a
//! [`ControlUpdate`]; the plant holds it until the next one. The law is
//! [`etcosim_core::closed_loop::ControllerStep`], the same code `sim` runs.

use etcosim_core::closed_loop::ControllerStep;
use etcosim_core::wire::{ControlUpdate, EventSample, FLAG_HELLO, FLAG_LAST, pack, run_id_hash};
use etcosim_core::{MAX_STATE, State};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, IpcError, Receiver, Sender, Transport, WaitResult};
use etcosim_runtime::config::{ProcessConfig, Role, prepare};
use etcosim_runtime::exit::{OverTransport, ProcessRun, TransportError, over_transport};
use etcosim_runtime::latency::LatencyHistogram;
use etcosim_runtime::live::{Counter, LiveCounters};
use etcosim_runtime::part::ProcessPart;
use etcosim_runtime::session::{Inbox, Outbox, RssSampler, counts, greet, record_since, send_end, stopping};

/// How long without an event before the controller checks whether it should stop.
const SILENCE_SLICE_NS: u64 = 200_000_000;

/// Why the controller stopped early.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// SIGINT/SIGTERM before the end marker.
    #[error("stopped by a signal")]
    Interrupted,
    /// The run folder could not be written.
    #[error("writing the controller's counters: {0}")]
    Io(#[from] std::io::Error),
    /// No transport could be made.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// The outcome of a controller run: its part of the report and whether it succeeded.
pub type ControllerRun = ProcessRun<ControllerError>;

/// Runs the controller with the transport named in `config`.
pub fn run(config: &ProcessConfig) -> ControllerRun {
    let warnings = prepare(config, Role::Controller);
    struct Job<'a>(&'a ProcessConfig);
    impl OverTransport for Job<'_> {
        type Output = ControllerRun;
        fn run<T: Transport>(self, t: &T) -> ControllerRun {
            run_with(self.0, t)
        }
    }
    over_transport(config, Role::Controller, Job(config))
        .unwrap_or_else(|e| {
            ControllerRun::failed(Role::Controller, config.incarnation, ControllerError::Transport(e))
        })
        .with_warnings(warnings)
}

/// Runs the controller over `transport`.
pub fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ControllerRun {
    ProcessRun::complete(Role::Controller, config.incarnation, |part| control(config, transport, part))
}

fn control<T: Transport>(
    config: &ProcessConfig,
    transport: &T,
    part: &mut ProcessPart,
) -> Result<(), ControllerError> {
    let run_hash = run_id_hash(config.run_id.as_str());
    let controller = ControllerStep::new(config.scenario.loop_model().controller);
    let m = config.scenario.plant.m();
    let mut event_rx = transport.receiver::<EventSample>(Channel::Event.name())?;
    let mut control_tx = transport.sender::<ControlUpdate>(Channel::Control.name())?;
    event_rx.wait_connected(1, config.connect_timeout)?;
    greet(&mut control_tx, run_hash, config.connect_timeout)?;
    tracing::info!(incarnation = config.incarnation, "connected; greeted the plant");
    part.started_ns = now_ns();

    std::fs::create_dir_all(&config.out_dir)?;
    let live = LiveCounters::create(&config.out_dir, Role::Controller.name(), config.incarnation)?;
    live.set(Counter::StartedNs, part.started_ns);
    let (mut event_in, mut control_out) = (Inbox::default(), Outbox::default());
    let mut detector_to_controller = LatencyHistogram::new();
    let mut ended = false;
    let mut rss = RssSampler::new(part.started_ns);
    let incarnation = config.incarnation;
    'run: loop {
        while let Some(e) = event_rx.try_receive()? {
            let recv = now_ns();
            if e.header.run_id != run_hash || e.header.flags & FLAG_HELLO != 0 {
                continue;
            }
            if e.header.flags & FLAG_LAST != 0 {
                ended = true;
                break 'run;
            }
            event_in.accept_from(e.header.incarnation, e.header.seq);
            live.set(Counter::EventReceived, event_in.received());
            live.set(Counter::SequenceGaps, event_in.gaps());
            record_since(&mut detector_to_controller, e.stamps.event_sent_ns, recv);
            let n = (e.n as usize).min(MAX_STATE);
            let mut x = State::zeros();
            x.as_mut_slice()[..n].copy_from_slice(&e.x[..n]);
            let u = controller.on_event(&x);
            let seq = control_out.next_seq();
            let reached = control_tx.send_with(|c: &mut ControlUpdate| {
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
            })?;
            if reached == 0 {
                control_out.missed();
            }
            live.set(Counter::ControlSent, control_out.sent());
        }
        if let Some(rss) = rss.maybe_sample(now_ns(), &mut part.rss_samples) {
            live.record_usage(now_ns(), rss);
            // Updates are sparse: drop a killed plant's connection within a
            // second rather than at the next event (see the detector).
            let _ = control_tx.receiver_count();
        }
        if stopping() {
            break;
        }
        match event_rx.wait(Some(now_ns() + SILENCE_SLICE_NS), config.wait)? {
            WaitResult::Ready | WaitResult::DeadlinePassed => {}
            WaitResult::Shutdown => break,
        }
    }
    // The end marker goes back to the plant: everything before it has been answered.
    let _ = send_end(&mut control_tx, run_hash, 0);
    part.channels.insert(Channel::Event.name().into(), counts(None, Some(&event_in)));
    part.channels.insert(Channel::Control.name().into(), counts(Some(&control_out), None));
    part.counters.insert("control_unreceived".into(), control_out.unreceived());
    part.put_histogram("detector_to_controller", &detector_to_controller);
    if ended { Ok(()) } else { Err(ControllerError::Interrupted) }
}
