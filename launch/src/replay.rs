//! Replay of a recording (`etcosim replay`): the recorded states go through
//! the detector's core code again, the recorded events through the
//! controller's, in-process and as fast as possible, and every event,
//! verdict and control update they produce is compared bit for bit with the
//! one the processes sent.
//!
//! A restarted detector is replayed as the process ran it: a fresh
//! [`DetectorStep`] per incarnation, continuing the event count from the
//! update the plant held (`applied_event`); the states it took while
//! starting up and did not evaluate are the ones before its first event (a
//! replacement's first evaluated sample is always an event).
//!
//! The comparison itself ([`compare`]) takes the replayed decisions from a
//! [`Replayed`]: the core steps here, the real processes in
//! [`crate::replay_live`], so both replays hold the recording to the same rules.

use etcosim_core::Input;
use etcosim_core::closed_loop::{ControllerStep, DetectorStep, Event};
use etcosim_core::rule::RuleModel;
use etcosim_core::scenario::Scenario;
use etcosim_core::wire::{EventSample, FLAG_EVENT, StateSample, unpack};
use etcosim_runtime::recorder::{Direction, RecordedFile, Wire};
use serde::Serialize;

/// Which messages a replay compares: those whose simulated time `t` is in
/// `[from, to]`. The replay itself always starts at the beginning, so the
/// detector's state at the window's start is the recorded run's.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    /// Start, s of simulated time.
    pub from: f64,
    /// End, s of simulated time.
    pub to: f64,
}

impl Window {
    /// The whole run.
    pub const ALL: Window = Window { from: f64::NEG_INFINITY, to: f64::INFINITY };

    /// Whether simulated time `t` is in the window.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.from && t <= self.to
    }
}

/// The first message where replay and recording differ.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Mismatch {
    /// The role whose output differs.
    pub role: String,
    /// Its incarnation.
    pub incarnation: u32,
    /// The channel of the message.
    pub channel: String,
    /// Tick of the message.
    pub tick: u64,
    /// Simulated time of the message.
    pub t: f64,
    /// What differs.
    pub what: String,
    /// The recorded value.
    pub recorded: String,
    /// The replayed value.
    pub replayed: String,
}

/// What a replay found.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReplayVerdict {
    /// Every compared message agreed bit for bit.
    pub agree: bool,
    /// States fed to the detector.
    pub states: u64,
    /// Events compared.
    pub events: u64,
    /// Verdicts compared (lockstep runs).
    pub verdicts: u64,
    /// Control updates compared.
    pub updates: u64,
    /// Detector and controller incarnations replayed.
    pub incarnations: u64,
    /// Recordings that ended in a torn frame (a killed process).
    pub torn_files: u64,
    /// The first difference, if any.
    pub mismatch: Option<Mismatch>,
}

/// What the replayed detector made of one recorded state.
#[derive(Clone, Copy, Debug)]
pub enum Decision {
    /// It did not evaluate the state (a replacement starting up).
    Skipped,
    /// It evaluated the state: maybe an event, and in lockstep its verdict
    /// (`Some(event or not)`, `None` if no verdict came).
    Decided {
        /// The event it raised, if any.
        event: Option<Event>,
        /// Its verdict on the state (lockstep).
        verdict: Option<bool>,
    },
    /// The state never reached the replayed detector.
    Lost,
}

/// How a replayed detector decides on each recorded state, in order.
pub type Decide<'a> = Box<dyn FnMut(&StateSample) -> Decision + 'a>;

/// The update a replayed controller sends for each recorded event (`None`: none).
pub type Answer<'a> = Box<dyn FnMut(&EventSample) -> Option<Input> + 'a>;

/// The side of a replay that decides again on the recorded inputs: the core
/// code in-process ([`replay`]), or the real processes
/// ([`crate::replay_live`]). [`compare`] holds what it decides against the
/// recording, message by message.
pub trait Replayed {
    /// How the replayed detector decides on each recorded state of the
    /// detector recording `f`, in order; `None`: `f` is not compared.
    fn detector<'a>(&'a mut self, f: &RecordedFile) -> Option<Decide<'a>>;
    /// The update the replayed controller sends for each recorded event of
    /// the controller recording `f` (`None`: it sent none).
    fn controller<'a>(&'a mut self, f: &RecordedFile) -> Option<Answer<'a>>;
}

/// Replays `files` (one run's recording) under `scenario`'s rule and controller.
pub fn replay(scenario: &Scenario, files: &[RecordedFile], window: Window) -> ReplayVerdict {
    let model = scenario.loop_model();
    compare(
        files,
        window,
        &mut CoreReplay { rule: model.rule, controller: ControllerStep::new(model.controller) },
    )
}

/// Compares what `replayed` decides on the recorded inputs of `files` with
/// what the recorded processes sent, detectors first (the controller's
/// inputs come from them), and stops at the first difference.
pub fn compare(files: &[RecordedFile], window: Window, replayed: &mut dyn Replayed) -> ReplayVerdict {
    let lockstep = files.iter().any(|f| f.records.iter().any(|r| matches!(r.message, Wire::Verdict(_))));
    let mut v =
        ReplayVerdict { torn_files: files.iter().filter(|f| f.torn).count() as u64, ..Default::default() };
    for role in ["detector", "controller"] {
        for f in files.iter().filter(|f| f.header.role == role) {
            let result = if role == "detector" {
                match replayed.detector(f) {
                    Some(mut decide) => {
                        v.incarnations += 1;
                        replay_detector(&mut *decide, f, lockstep, window, &mut v)
                    }
                    None => Ok(()),
                }
            } else {
                match replayed.controller(f) {
                    Some(mut answer) => {
                        v.incarnations += 1;
                        replay_controller(&mut *answer, f, window, &mut v)
                    }
                    None => Ok(()),
                }
            };
            if let Err(m) = result {
                v.mismatch = Some(*m);
                return v;
            }
        }
    }
    v.agree = true;
    v
}

/// The in-process replay: the core's detector and controller steps.
struct CoreReplay {
    rule: RuleModel,
    controller: ControllerStep,
}

impl Replayed for CoreReplay {
    fn detector<'a>(&'a mut self, f: &RecordedFile) -> Option<Decide<'a>> {
        let rule = &self.rule;
        let first_event = f.records.iter().find_map(|r| match (r.direction, r.message) {
            (Direction::Sent, Wire::Event(e)) => Some(e.header.tick),
            _ => None,
        });
        // A replacement detector evaluates from its first event on (see the module doc).
        let first_tick = match (f.header.incarnation, first_event) {
            (0, _) => 0,
            (_, Some(tick)) => tick,
            (_, None) => u64::MAX,
        };
        let mut det: Option<DetectorStep> =
            (f.header.incarnation == 0).then(|| DetectorStep::new(rule.clone()));
        Some(Box::new(move |s: &StateSample| {
            if s.header.tick < first_tick {
                return Decision::Skipped;
            }
            let det = det.get_or_insert_with(|| {
                if s.applied_event != u64::MAX {
                    DetectorStep::continuing(rule.clone(), s.applied_event + 1)
                } else {
                    DetectorStep::new(rule.clone())
                }
            });
            let event = det.observe(s.header.tick, s.header.t, &unpack(&s.x, s.n));
            Decision::Decided { event, verdict: Some(event.is_some()) }
        }))
    }

    fn controller<'a>(&'a mut self, _: &RecordedFile) -> Option<Answer<'a>> {
        let c = &self.controller;
        Some(Box::new(move |e: &EventSample| Some(c.on_event(&unpack(&e.x, e.n)))))
    }
}

type Check = Result<(), Box<Mismatch>>;

fn mismatch(
    f: &RecordedFile,
    channel: &str,
    tick: u64,
    t: f64,
    what: &str,
    rec: String,
    rep: String,
) -> Check {
    Err(Box::new(Mismatch {
        role: f.header.role.clone(),
        incarnation: f.header.incarnation,
        channel: channel.into(),
        tick,
        t,
        what: what.into(),
        recorded: rec,
        replayed: rep,
    }))
}

/// Bit patterns of a float vector, as printed in a mismatch.
fn bits(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:?} ({:#018x})", x.to_bits())).collect();
    format!("[{}]", parts.join(", "))
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn replay_detector(
    decide: &mut dyn FnMut(&StateSample) -> Decision,
    f: &RecordedFile,
    lockstep: bool,
    window: Window,
    v: &mut ReplayVerdict,
) -> Check {
    let sent = |want: fn(&Wire) -> bool| {
        f.records
            .iter()
            .filter(move |r| r.direction == Direction::Sent && want(&r.message))
            .map(|r| r.message)
    };
    let mut events = sent(|m| matches!(m, Wire::Event(_))).peekable();
    let mut verdicts = sent(|m| matches!(m, Wire::Verdict(_)));
    let states: Vec<_> = f
        .records
        .iter()
        .filter_map(|r| match (r.direction, r.message) {
            (Direction::Received, Wire::State(s)) => Some(s),
            _ => None,
        })
        .collect();
    let last = states.len().saturating_sub(1);
    for (i, s) in states.iter().enumerate() {
        let (tick, t) = (s.header.tick, s.header.t);
        let compare = window.contains(t);
        let (event, verdict) = match decide(s) {
            Decision::Skipped => continue,
            Decision::Decided { event, verdict } => {
                v.states += 1;
                (event, verdict)
            }
            Decision::Lost if compare => {
                let rec = "received".to_string();
                return mismatch(f, "state", tick, t, "the state", rec, "never reached the detector".into());
            }
            // Outside the window: only the recorded messages of this tick are passed over.
            Decision::Lost => (None, None),
        };
        let n = (s.n as usize).min(etcosim_core::MAX_STATE);
        match (event, events.peek().copied()) {
            (Some(e), Some(Wire::Event(r))) if r.header.tick == tick => {
                events.next();
                if compare {
                    v.events += 1;
                    if r.event_index != e.index {
                        let (a, b) = (r.event_index.to_string(), e.index.to_string());
                        return mismatch(f, "event", tick, t, "event index", a, b);
                    }
                    if !same_bits(&r.x[..n], &e.x.as_slice()[..n]) {
                        return mismatch(
                            f,
                            "event",
                            tick,
                            t,
                            "x",
                            bits(&r.x[..n]),
                            bits(&e.x.as_slice()[..n]),
                        );
                    }
                }
            }
            (Some(e), _) => {
                // The recording of a killed detector may end between a state
                // and the event it caused (they can sit in different batches).
                if i == last && events.peek().is_none() {
                    break;
                }
                if compare {
                    let rec = match events.peek() {
                        Some(r) => format!("the next recorded event is at tick {}", r.header().tick),
                        None => "no event".into(),
                    };
                    return mismatch(f, "event", tick, t, "an event", rec, format!("event {}", e.index));
                }
            }
            (None, Some(Wire::Event(r))) if r.header.tick == tick => {
                if compare {
                    let rec = format!("event {}", r.event_index);
                    return mismatch(f, "event", tick, t, "an event", rec, "no event".into());
                }
                events.next();
            }
            (None, _) => {}
        }
        if lockstep {
            let Some(Wire::Verdict(r)) = verdicts.next() else {
                if i == last {
                    break;
                }
                return mismatch(f, "verdict", tick, t, "a verdict", "none".into(), "one".into());
            };
            if compare {
                v.verdicts += 1;
                let rec_event = r.header.flags & FLAG_EVENT != 0;
                if r.header.tick != tick || verdict != Some(rec_event) {
                    let rec = format!("tick {} event {rec_event}", r.header.tick);
                    let rep = match verdict {
                        Some(e) => format!("tick {tick} event {e}"),
                        None => "no verdict".into(),
                    };
                    return mismatch(f, "verdict", tick, t, "verdict", rec, rep);
                }
            }
        }
    }
    if let Some(r) = events.next() {
        let h = r.header();
        return mismatch(
            f,
            "event",
            h.tick,
            h.t,
            "an event",
            "sent".into(),
            "none (its state was not recorded)".into(),
        );
    }
    Ok(())
}

fn replay_controller(
    answer: &mut dyn FnMut(&EventSample) -> Option<Input>,
    f: &RecordedFile,
    window: Window,
    v: &mut ReplayVerdict,
) -> Check {
    let mut updates = f.records.iter().filter_map(|r| match (r.direction, r.message) {
        (Direction::Sent, Wire::Control(u)) => Some(u),
        _ => None,
    });
    let events: Vec<_> = f
        .records
        .iter()
        .filter_map(|r| match (r.direction, r.message) {
            (Direction::Received, Wire::Event(e)) => Some(e),
            _ => None,
        })
        .collect();
    let last = events.len().saturating_sub(1);
    for (i, e) in events.iter().enumerate() {
        let u = answer(e);
        let (tick, t) = (e.header.tick, e.header.t);
        let Some(r) = updates.next() else {
            if i == last {
                break; // killed between the event and its update's record
            }
            return mismatch(
                f,
                "control",
                tick,
                t,
                "an update",
                "none".into(),
                format!("event {}", e.event_index),
            );
        };
        if !window.contains(t) {
            continue;
        }
        v.updates += 1;
        let m = (r.m as usize).min(etcosim_core::MAX_INPUT);
        if r.event_index != e.event_index || r.header.tick != tick {
            let rec = format!("event {} tick {}", r.event_index, r.header.tick);
            return mismatch(
                f,
                "control",
                tick,
                t,
                "answered event",
                rec,
                format!("event {} tick {tick}", e.event_index),
            );
        }
        let Some(u) = u else {
            let rec = format!("event {}", r.event_index);
            return mismatch(f, "control", tick, t, "an update", rec, "none".into());
        };
        if !same_bits(&r.u[..m], &u.as_slice()[..m]) {
            return mismatch(f, "control", tick, t, "u", bits(&r.u[..m]), bits(&u.as_slice()[..m]));
        }
    }
    Ok(())
}
