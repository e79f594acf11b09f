//! # detector-proc: the event detector
//!
//! Evaluates the scenario's triggering rule on every [`StateSample`] and, at
//! each event, publishes an [`EventSample`] carrying `x(t_i)`. In lockstep mode
//! it also answers every sample with a [`Verdict`] so the plant knows when to
//! go on. The rule is [`etcosim_core::closed_loop::DetectorStep`], the same
//! code `sim` runs.

use etcosim_core::closed_loop::{DetectorStep, Event};
use etcosim_core::wire::{
    EventSample, FLAG_EVENT, FLAG_HELLO, FLAG_LAST, HopStamps, StateSample, Verdict, pack, run_id_hash,
};
use etcosim_core::{MAX_STATE, State};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, IpcError, Receiver, Sender, Transport, WaitResult};
use etcosim_runtime::config::{Mode, ProcessConfig, Role, prepare};
use etcosim_runtime::exit::{OverTransport, ProcessRun, TransportError, over_transport};
use etcosim_runtime::latency::LatencyHistogram;
use etcosim_runtime::live::{Counter, LiveCounters};
use etcosim_runtime::part::ProcessPart;
use etcosim_runtime::records::{DETECTOR_EVENTS_HEADER, RecordWriter, write_vector};
use etcosim_runtime::session::{Inbox, Outbox, RssSampler, counts, greet, record_since, send_end, stopping};
use std::io::Write;

/// How long without a state sample before the detector checks whether it should stop.
const SILENCE_SLICE_NS: u64 = 200_000_000;

/// Why the detector stopped early.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The run folder could not be written.
    #[error("writing the detector's records: {0}")]
    Io(#[from] std::io::Error),
    /// SIGINT/SIGTERM before the end marker.
    #[error("stopped by a signal")]
    Interrupted,
    /// No transport could be made.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// The outcome of a detector run: its part of the report and whether it succeeded.
pub type DetectorRun = ProcessRun<DetectorError>;

/// Runs the detector with the transport named in `config`.
pub fn run(config: &ProcessConfig) -> DetectorRun {
    let warnings = prepare(config, Role::Detector);
    struct Job<'a>(&'a ProcessConfig);
    impl OverTransport for Job<'_> {
        type Output = DetectorRun;
        fn run<T: Transport>(self, t: &T) -> DetectorRun {
            run_with(self.0, t)
        }
    }
    over_transport(config, Role::Detector, Job(config))
        .unwrap_or_else(|e| {
            DetectorRun::failed(Role::Detector, config.incarnation, DetectorError::Transport(e))
        })
        .with_warnings(warnings)
}

/// Runs the detector over `transport`.
pub fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> DetectorRun {
    ProcessRun::complete(Role::Detector, config.incarnation, |part| detect(config, transport, part))
}

fn detect<T: Transport>(
    config: &ProcessConfig,
    transport: &T,
    part: &mut ProcessPart,
) -> Result<(), DetectorError> {
    let run_hash = run_id_hash(config.run_id.as_str());
    let lockstep = config.mode == Mode::Lockstep;
    let mut detector = DetectorStep::new(config.scenario.loop_model().rule);
    let mut state_rx = transport.receiver::<StateSample>(Channel::State.name())?;
    let mut event_tx = transport.sender::<EventSample>(Channel::Event.name())?;
    let mut verdict_tx = transport.sender::<Verdict>(Channel::Verdict.name())?;
    std::fs::create_dir_all(&config.out_dir)?;
    let mut records = RecordWriter::open(
        &config.out_dir.join(format!("detector-events-{}.csv", config.incarnation)),
        DETECTOR_EVENTS_HEADER,
    )?;

    // Greet the plant only once the controller listens to our events and we
    // are connected to the plant's state sender.
    state_rx.wait_connected(1, config.connect_timeout)?;
    event_tx.wait_connected(1, config.connect_timeout)?;
    greet(&mut verdict_tx, run_hash, config.connect_timeout)?;
    tracing::info!(incarnation = config.incarnation, "connected; greeted the plant");
    part.started_ns = now_ns();

    let live = LiveCounters::create(&config.out_dir, Role::Detector.name(), config.incarnation)?;
    live.set(Counter::StartedNs, part.started_ns);
    let (mut state_in, mut event_out, mut verdict_out) =
        (Inbox::default(), Outbox::default(), Outbox::default());
    let mut plant_to_detector = LatencyHistogram::new();
    let mut ended = false;
    let mut pending: Option<(Event, u64, HopStamps, usize)> = None;
    let mut rss = RssSampler::new(part.started_ns);
    let incarnation = config.incarnation;
    let mut skipped_on_restart = 0u64;
    'run: loop {
        while let Some(s) = state_rx.try_receive()? {
            let recv = now_ns();
            if s.header.run_id != run_hash || s.header.flags & FLAG_HELLO != 0 {
                continue;
            }
            if s.header.flags & FLAG_LAST != 0 {
                ended = true;
                break 'run;
            }
            if let Some((e, seq, st, n)) = pending.take() {
                write_event_record(&mut records, &e, seq, &st, n)?;
            }
            state_in.accept_from(s.header.incarnation, s.header.seq);
            live.set(Counter::StateReceived, state_in.received());
            live.set(Counter::SequenceGaps, state_in.gaps());
            record_since(&mut plant_to_detector, s.stamps.state_sent_ns, recv);
            if incarnation > 0 && detector.last().is_none() {
                // A replacement detector's first sample is an event (it has no
                // x(t_i)). States queued while it started up are taken (and
                // counted as received) but not evaluated: the event after the
                // gap carries the freshest state, not one from milliseconds ago.
                if !lockstep && state_rx.poll_ready()? {
                    skipped_on_restart += 1;
                    continue;
                }
                if s.applied_event != u64::MAX {
                    // Numbered on from the update the plant is holding.
                    detector =
                        DetectorStep::continuing(config.scenario.loop_model().rule, s.applied_event + 1);
                }
            }
            let n = (s.n as usize).min(MAX_STATE);
            let mut x = State::zeros();
            x.as_mut_slice()[..n].copy_from_slice(&s.x[..n]);
            let event = detector.observe(s.header.tick, s.header.t, &x);
            if let Some(e) = &event {
                let seq = event_out.next_seq();
                let mut stamps = s.stamps;
                stamps.state_received_ns = recv;
                let reached = event_tx.send_with(|m: &mut EventSample| {
                    m.header = s.header;
                    m.header.seq = seq;
                    m.header.flags = 0;
                    m.header.incarnation = incarnation;
                    m.event_index = e.index;
                    m.state_seq = s.header.seq;
                    m.n = n as u32;
                    m.x = pack(e.x.as_slice(), n);
                    m.stamps = stamps;
                    m.stamps.event_sent_ns = now_ns();
                    stamps = m.stamps;
                })?;
                if reached == 0 {
                    event_out.missed();
                }
                // Written with the next sample, not now: with the three on one
                // core, work done here delays the controller's wake-up.
                pending = Some((*e, s.header.seq, stamps, n));
                live.set(Counter::EventSent, event_out.sent());
            }
            if lockstep {
                let seq = verdict_out.next_seq();
                verdict_tx.send_with(|v: &mut Verdict| {
                    v.header = s.header;
                    v.header.seq = seq;
                    v.header.incarnation = incarnation;
                    v.header.flags = if event.is_some() { FLAG_EVENT } else { 0 };
                    v.state_seq = s.header.seq;
                    v.event_index = event.map_or(u64::MAX, |e| e.index);
                })?;
                live.set(Counter::VerdictSent, verdict_out.sent());
            }
        }
        if let Some(rss) = rss.maybe_sample(now_ns(), &mut part.rss_samples) {
            live.record_usage(now_ns(), rss);
            // A publisher drops a dead subscriber's connection (a file in
            // /dev/shm) only when it updates its connections. In realtime the
            // verdict channel carries only the greeting and events may be
            // sparse: update once a second, or a killed peer's connection
            // stays until the next send or until we die.
            if !lockstep {
                let _ = verdict_tx.receiver_count();
            }
            let _ = event_tx.receiver_count();
        }
        if stopping() {
            break;
        }
        match state_rx.wait(Some(now_ns() + SILENCE_SLICE_NS), config.wait)? {
            WaitResult::Ready | WaitResult::DeadlinePassed => {}
            WaitResult::Shutdown => break,
        }
    }
    if let Some((e, seq, st, n)) = pending.take() {
        write_event_record(&mut records, &e, seq, &st, n)?;
    }
    // Pass the end marker on so the controller drains and stops too.
    let _ = send_end(&mut event_tx, run_hash, 0);
    records.flush()?;
    part.channels.insert(Channel::State.name().into(), counts(None, Some(&state_in)));
    part.channels.insert(Channel::Event.name().into(), counts(Some(&event_out), None));
    part.channels.insert(Channel::Verdict.name().into(), counts(Some(&verdict_out), None));
    part.counters.insert("events".into(), event_out.sent());
    part.counters.insert("event_unreceived".into(), event_out.unreceived());
    part.counters.insert("states_skipped_on_restart".into(), skipped_on_restart);
    part.put_histogram("plant_to_detector", &plant_to_detector);
    if ended { Ok(()) } else { Err(DetectorError::Interrupted) }
}

/// One row of `detector-events-<incarnation>.csv`, flushed at once (a kill -9
/// loses no event that was written).
fn write_event_record(
    records: &mut RecordWriter,
    e: &Event,
    state_seq: u64,
    st: &HopStamps,
    n: usize,
) -> std::io::Result<()> {
    let w = records.row();
    write!(
        w,
        "{},{},{:?},{},{},{},{},",
        e.index, e.tick, e.t, state_seq, st.state_sent_ns, st.state_received_ns, st.event_sent_ns
    )?;
    write_vector(w, &e.x.as_slice()[..n])?;
    writeln!(w)?;
    records.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_core::scenario::Scenario;
    use etcosim_ipc::{LocalTransport, RunId, TransportKind, WaitStrategy};
    use std::time::Duration;

    fn config(run_id: &RunId, out_dir: &std::path::Path, incarnation: u32) -> ProcessConfig {
        ProcessConfig {
            run_id: run_id.clone(),
            scenario: Scenario::load("example1-static").unwrap(),
            mode: Mode::Realtime,
            out_dir: out_dir.to_path_buf(),
            pin: None,
            rt_priority: None,
            wait: WaitStrategy::Block,
            idle_poll: false,
            transport: TransportKind::InProcess,
            connect_timeout: Duration::from_secs(10),
            hlog_interval: None,
            incarnation,
            parent_pid: None,
        }
    }

    fn state(run_hash: u64, seq: u64, tick: u64, flags: u32) -> impl FnOnce(&mut StateSample) {
        move |m: &mut StateSample| {
            m.header.run_id = run_hash;
            m.header.seq = seq;
            m.header.tick = tick;
            m.header.t = tick as f64 * 1e-3;
            m.header.flags = flags;
            m.n = 1;
            m.x[0] = 0.5 + tick as f64 * 1e-3;
            m.applied_event = 7;
            m.stamps.state_sent_ns = now_ns();
        }
    }

    #[test]
    fn a_replacement_detector_starts_from_the_freshest_queued_state() {
        let dir = tempfile::tempdir().unwrap();
        let run_id = RunId::new("replacement-detector").unwrap();
        let run_hash = run_id_hash(run_id.as_str());
        let transport = LocalTransport::new(&run_id);
        let mut state_tx = transport.sender::<StateSample>(Channel::State.name()).unwrap();
        let mut event_rx = transport.receiver::<EventSample>(Channel::Event.name()).unwrap();
        let cfg = config(&run_id, dir.path(), 1);
        let detector = {
            let (cfg, transport) = (cfg.clone(), transport.clone());
            std::thread::spawn(move || run_with(&cfg, &transport))
        };
        // The detector is subscribed but cannot greet yet (no verdict receiver):
        // five states queue up before its loop starts, as during a restart.
        state_tx.wait_connected(1, Duration::from_secs(10)).unwrap();
        for (seq, tick) in (0..5).zip(100..) {
            assert_eq!(state_tx.send_with(state(run_hash, seq, tick, 0)).unwrap(), 1);
        }
        let _verdict_rx = transport.receiver::<Verdict>(Channel::Verdict.name()).unwrap();
        let deadline = now_ns() + 10_000_000_000;
        let first = loop {
            match event_rx.try_receive().unwrap() {
                Some(e) => break e,
                None => {
                    assert_eq!(
                        event_rx.wait(Some(deadline), WaitStrategy::Block).unwrap(),
                        WaitResult::Ready
                    );
                }
            }
        };
        assert_eq!(first.header.tick, 104, "the first event carries the newest queued state");
        assert_eq!(first.x[0], 0.5 + 104e-3);
        assert_eq!(first.event_index, 8, "numbered on from the update the plant holds");
        state_tx.send_with(state(run_hash, 5, 105, FLAG_LAST)).unwrap();
        let run = detector.join().unwrap();
        assert!(run.result.is_ok(), "{:?}", run.result);
        assert_eq!(run.part.counter("states_skipped_on_restart"), 4);
        assert_eq!(run.part.channel("state").received, 5, "skipped states are received, not lost");
    }
}
