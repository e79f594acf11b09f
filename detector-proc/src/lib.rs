//! # detector-proc: the event detector
//!
//! Evaluates the scenario's triggering rule on every [`StateSample`] and, at
//! each event, publishes an [`EventSample`] carrying `x(t_i)`. In lockstep mode
//! it also answers every sample with a [`Verdict`] so the plant knows when to
//! go on. The rule is [`etcosim_core::closed_loop::DetectorStep`], the same
//! code `sim` runs; the loop around it is the runtime's
//! ([`etcosim_runtime::stage`]).

use etcosim_core::closed_loop::{DetectorStep, Event};
use etcosim_core::wire::{EventSample, FLAG_EVENT, HopStamps, StateSample, Verdict, pack, unpack};
use etcosim_ipc::clock::now_ns;
use etcosim_ipc::{Channel, Transport};
use etcosim_runtime::config::{Mode, ProcessConfig, Role};
use etcosim_runtime::exit::{Process, ProcessRun};
use etcosim_runtime::live::Counter;
use etcosim_runtime::part::{DetectorFigures, Histogram, RoleFigures};
use etcosim_runtime::records::{DETECTOR_EVENTS_HEADER, RecordWriter, write_vector};
use etcosim_runtime::stage::{Input, InputFigures, Port, Reactor, StageContext, StageError, run_reactor};
use std::io::Write;

/// The detector process.
pub struct Detector;

impl Process for Detector {
    const ROLE: Role = Role::Detector;
    type Error = StageError;
    fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ProcessRun<StageError> {
        run_reactor::<T, DetectorStage<T>>(config, transport)
    }
}

/// The detector's own part of the loop: the rule, its ports and its records.
struct DetectorStage<T: Transport> {
    detector: DetectorStep,
    config: ProcessConfig,
    lockstep: bool,
    /// `--keep-warm` in realtime: quiet ticks run the event send unsent.
    keep_warm: bool,
    /// `--rehearse` ([`ProcessConfig::rehearses`]): quiet ticks send a rehearsal instead.
    rehearse: bool,
    event: Port<T, EventSample>,
    verdict: Port<T, Verdict>,
    records: RecordWriter,
    /// The last event's record, written with the next sample, not at once:
    /// with the three on one core, work done after the send delays the
    /// controller's wake-up.
    pending: Option<(Event, u64, HopStamps, usize)>,
    skipped_on_restart: u64,
}

impl<T: Transport> Reactor<T> for DetectorStage<T> {
    const ROLE: Role = Role::Detector;
    const INPUT: Channel = Channel::State;
    const RECEIVED: Counter = Counter::StateReceived;
    const HOP: Histogram = Histogram::PlantToDetector;
    type In = StateSample;

    fn sent_ns(s: &StateSample) -> u64 {
        s.stamps.state_sent_ns
    }

    fn new(config: &ProcessConfig, transport: &T) -> Result<Self, StageError> {
        let event = Port::open(transport, Channel::Event, Counter::EventSent)?;
        let verdict = Port::open(transport, Channel::Verdict, Counter::VerdictSent)?;
        std::fs::create_dir_all(&config.out_dir)?;
        let records = RecordWriter::open(
            &config.out_dir.join(format!("detector-events-{}.csv", config.incarnation)),
            DETECTOR_EVENTS_HEADER,
        )?;
        Ok(DetectorStage {
            detector: DetectorStep::new(config.scenario.loop_model().rule),
            config: config.clone(),
            lockstep: config.mode == Mode::Lockstep,
            keep_warm: config.keep_warm && config.mode == Mode::Realtime,
            rehearse: config.rehearses(),
            event,
            verdict,
            records,
            pending: None,
            skipped_on_restart: 0,
        })
    }

    fn start(&mut self, config: &ProcessConfig, run_hash: u64) -> Result<(), StageError> {
        // Greet the plant only once the controller listens to our events (and
        // the runtime has connected us to the plant's state sender).
        self.event.wait_connected(1, config.connect_timeout)?;
        Ok(self.verdict.greet(run_hash, config.connect_timeout)?)
    }

    #[inline]
    fn process(
        &mut self,
        s: &StateSample,
        recv: u64,
        input: &mut Input<'_, T, StateSample>,
        ctx: &StageContext<'_>,
    ) -> Result<(), StageError> {
        if let Some((e, seq, st, n)) = self.pending.take() {
            write_event_record(&mut self.records, &e, seq, &st, n)?;
        }
        // Every sample, so a row waits at most about a millisecond.
        self.records.flush_due(recv)?;
        let incarnation = self.config.incarnation;
        if incarnation > 0 && self.detector.last().is_none() {
            // A replacement detector's first sample is an event (it has no
            // x(t_i)). States queued while it started up are taken (and
            // counted as received) but not evaluated: the event after the
            // gap carries the freshest state, not one from milliseconds ago.
            if !self.lockstep && input.more_waiting()? {
                self.skipped_on_restart += 1;
                return Ok(());
            }
            if s.applied_event != u64::MAX {
                // Numbered on from the update the plant is holding.
                self.detector =
                    DetectorStep::continuing(self.config.scenario.loop_model().rule, s.applied_event + 1);
            }
        }
        let n = (s.n as usize).min(etcosim_core::MAX_STATE);
        let event = self.detector.observe(s.header.tick, s.header.t, &unpack(&s.x, s.n));
        if let Some(e) = &event {
            let mut stamps = s.stamps;
            stamps.state_received_ns = recv;
            self.event.publish(&ctx.live, |m: &mut EventSample, seq| {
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
            ctx.live.note_event(e.t);
            if etcosim_runtime::predict::active() {
                // The publish yielded to the controller polling on this core,
                // which has the event by now: the record costs nobody a wait.
                write_event_record(&mut self.records, e, s.header.seq, &stamps, n)?;
                self.records.flush_due(now_ns())?;
            } else {
                // Written at the next sample: on one core, work after the send
                // delays the controller the send just woke.
                self.pending = Some((*e, s.header.seq, stamps, n));
            }
        } else if self.rehearse && !input.more_waiting()? {
            // The event this state would make, marked a rehearsal: the
            // controller answers it and the plant drops the answer. (Not
            // for a state with more behind it: a backlog rehearses nothing.)
            self.event.rehearse(|m: &mut EventSample| {
                m.header = s.header;
                m.header.incarnation = incarnation;
                m.event_index = u64::MAX;
                m.state_seq = s.header.seq;
                m.n = n as u32;
                m.x = s.x;
                m.stamps = s.stamps;
                m.stamps.state_received_ns = recv;
                m.stamps.event_sent_ns = now_ns();
            })?;
        } else if self.keep_warm {
            self.event.warm()?;
        }
        if self.lockstep {
            self.verdict.publish(&ctx.live, |v: &mut Verdict, seq| {
                v.header = s.header;
                v.header.seq = seq;
                v.header.incarnation = incarnation;
                v.header.flags = if event.is_some() { FLAG_EVENT } else { 0 };
                v.state_seq = s.header.seq;
                v.event_index = event.map_or(u64::MAX, |e| e.index);
            })?;
        }
        Ok(())
    }

    fn idle(&mut self) {
        // A publisher drops a dead subscriber's connection (a file in
        // /dev/shm) only when it updates its connections. In realtime the
        // verdict channel carries only the greeting and events may be
        // sparse: update once a second, or a killed peer's connection
        // stays until the next send or until we die.
        if !self.lockstep {
            self.verdict.refresh_connections();
        }
        self.event.refresh_connections();
        let _ = self.records.flush();
    }

    fn pump(&mut self, now_ns: u64) -> Result<Option<u64>, etcosim_ipc::IpcError> {
        self.event.pump(now_ns)
    }

    fn stop(&mut self, ctx: &StageContext<'_>) -> Result<(), StageError> {
        if let Some((e, seq, st, n)) = self.pending.take() {
            write_event_record(&mut self.records, &e, seq, &st, n)?;
        }
        // Pass the end marker on so the controller drains and stops too.
        self.event.send_end(ctx.run_hash);
        Ok(self.records.flush()?)
    }

    fn figures(&self, input: InputFigures) -> RoleFigures {
        RoleFigures::Detector(DetectorFigures {
            state: input.counts,
            event: self.event.counts(),
            verdict: self.verdict.counts(),
            event_unreceived: self.event.unreceived(),
            states_skipped_on_restart: self.skipped_on_restart,
            plant_to_detector: input.hop,
        })
    }
}

/// One row of `detector-events-<incarnation>.csv`, into the buffer that
/// [`RecordWriter::flush_due`] writes out within about a millisecond.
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
    writeln!(w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use etcosim_core::scenario::Scenario;
    use etcosim_core::wire::{FLAG_LAST, run_id_hash};
    use etcosim_ipc::{LocalTransport, Receiver, RunId, Sender, TransportKind, WaitResult, WaitStrategy};
    use std::time::Duration;

    fn config(run_id: &RunId, out_dir: &std::path::Path, incarnation: u32) -> ProcessConfig {
        ProcessConfig {
            run_id: run_id.clone(),
            scenario: Scenario::load("example1-static").unwrap(),
            mode: Mode::Realtime,
            out_dir: out_dir.to_path_buf(),
            pin: None,
            rt_priority: etcosim_runtime::flags::RtPriority::Off,
            wait: WaitStrategy::Block,
            idle_poll: etcosim_runtime::flags::Toggle::Off,
            keep_warm: true,
            rehearse: false,
            transport: TransportKind::InProcess,
            connect_timeout: Duration::from_secs(10),
            zenoh: Default::default(),
            hlog_interval: None,
            record: false,
            impair: etcosim_core::impair::Impairment::NONE,
            incarnation,
            parent_pid: None,
            grid_phase: None,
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
            std::thread::spawn(move || Detector::run_with(&cfg, &transport))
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
        let figures = run.part.figures.detector().expect("a detector's figures");
        assert_eq!(figures.states_skipped_on_restart, 4);
        assert_eq!(figures.state.received, 5, "skipped states are received, not lost");
    }
}
