//! Delay, jitter and loss on purpose: the pure model behind `--impair`.
//!
//! The kernels etcosim runs on may lack `netem`, so etcosim impairs its own
//! channels. An impairment says, per loop channel (`state`, `event`,
//! `control`), a fixed delay, a jitter and a loss rate:
//!
//! ```text
//! --impair control=delay:2ms,jitter:0.5ms,loss:1%
//! --impair "event=loss:5%,seed:7;state=delay:1ms"
//! ```
//!
//! Message `k` on a channel (the `k`-th data message its sender offers,
//! counted from 0 in each incarnation) is dropped when a uniform draw falls
//! under the loss rate, and otherwise delayed by `delay + jitter·(2v − 1)`
//! for a second draw `v` (uniform on ±jitter around the delay; jitter is at
//! most the delay, so no delay is negative). Messages keep their order, as on
//! one link: one never leaves before an earlier one of its channel (a jittered
//! message waits behind a later-drawn one), so a sequence gap stays a real
//! loss and never a reordering. Both draws are a hash of the
//! seed, the channel and `k` ([`crate::rng::splitmix64`]): a decision does not
//! depend on what came before, so a run repeats exactly and the in-process
//! simulator and the three processes draw the same fates.
//!
//! Without a clock (`sim`, `lockstep`) a delay counts in whole ticks,
//! **rounded up** ([`Fate::delay_ticks`]): an update never acts earlier than
//! it would have arrived. A control update raised at tick `k` whose event
//! took `a` ticks and whose update took `b` ticks acts from tick `k + a + b`,
//! or later if an earlier message of either channel is still on its way
//! ([`EventPath`]). On the state channel only loss has a meaning there (the
//! detector's verdict on every sample is what the plant waits for), so a
//! state delay is realtime only ([`Impairment::check_clockless`]).

use crate::rng::{splitmix64, unit_f64};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Longest delay (and jitter) accepted: 10 s.
pub const MAX_DELAY_S: f64 = 10.0;

/// A loop channel that can be impaired.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImpairedChannel {
    /// Plant → detector, every tick.
    State,
    /// Detector → controller, at each event.
    Event,
    /// Controller → plant, at each event.
    Control,
}

impl ImpairedChannel {
    /// All three, in loop order.
    pub const ALL: [ImpairedChannel; 3] =
        [ImpairedChannel::State, ImpairedChannel::Event, ImpairedChannel::Control];

    /// `"state"`, `"event"` or `"control"`.
    pub const fn name(self) -> &'static str {
        match self {
            ImpairedChannel::State => "state",
            ImpairedChannel::Event => "event",
            ImpairedChannel::Control => "control",
        }
    }

    /// The channel named `name`, if it is one of the three.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    const fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for ImpairedChannel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What is done to one channel. Values are kept as given (seconds, percent)
/// so that a spec renders back into text that parses to the same bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelImpairment {
    /// Fixed delay, s (`delay:2ms`).
    pub delay_s: f64,
    /// Jitter, s: the delay varies uniformly within ±jitter (`jitter:0.5ms`, at most the delay).
    pub jitter_s: f64,
    /// Loss rate in percent (`loss:1%`).
    pub loss_percent: f64,
    /// Seed of the draws (`seed:7`; default: the scenario's seed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// What happens to one message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fate {
    /// Dropped on purpose.
    pub dropped: bool,
    /// Delay before it is sent, s (0 when dropped).
    pub delay_s: f64,
}

impl Fate {
    /// A message passed on at once.
    pub const PASS: Fate = Fate { dropped: false, delay_s: 0.0 };

    /// The delay in ticks of length `h`, rounded up (a delay of exactly `n`
    /// ticks, up to float rounding, is `n`).
    pub fn delay_ticks(&self, h: f64) -> u64 {
        if self.delay_s <= 0.0 {
            return 0;
        }
        (self.delay_s / h - 1e-9).ceil().max(0.0) as u64
    }

    /// The delay in nanoseconds.
    pub fn delay_ns(&self) -> u64 {
        (self.delay_s * 1e9).round() as u64
    }
}

impl ChannelImpairment {
    /// Whether it does anything.
    pub fn is_active(&self) -> bool {
        self.delay_s > 0.0 || self.loss_percent > 0.0
    }

    /// The fate of message `k` when the seed is `seed` (this channel's own
    /// seed, if it has one, wins). Pure: the same arguments, the same fate.
    pub fn fate(&self, channel: ImpairedChannel, k: u64, seed: u64) -> Fate {
        let seed = self.seed.unwrap_or(seed);
        let base = splitmix64(seed ^ splitmix64(0x1A3B_0000 + channel.index() as u64));
        let loss_draw = unit_f64(splitmix64(base ^ splitmix64(k.wrapping_mul(2))));
        if self.loss_percent > 0.0 && loss_draw * 100.0 < self.loss_percent {
            return Fate { dropped: true, delay_s: 0.0 };
        }
        let mut delay_s = self.delay_s;
        if self.jitter_s > 0.0 {
            let v = unit_f64(splitmix64(base ^ splitmix64(k.wrapping_mul(2) + 1)));
            delay_s += self.jitter_s * (2.0 * v - 1.0);
        }
        Fate { dropped: false, delay_s: delay_s.max(0.0) }
    }
}

impl fmt::Display for ChannelImpairment {
    /// `delay:0.002s,jitter:0s,loss:1%[,seed:7]`: parses back to the same values.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "delay:{}s,jitter:{}s,loss:{}%", self.delay_s, self.jitter_s, self.loss_percent)?;
        if let Some(s) = self.seed {
            write!(f, ",seed:{s}")?;
        }
        Ok(())
    }
}

/// A `--impair` value could not be parsed: one line naming the field and
/// what is allowed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid impairment {value:?}: {reason}")]
pub struct ImpairParseError {
    /// The rejected text (one channel's part).
    pub value: String,
    /// What is wrong, naming the field and the allowed range.
    pub reason: String,
}

/// Parses a duration: a number followed by `s`, `ms`, `us` (or `µs`) or `ns`.
fn parse_seconds(field: &str, text: &str) -> Result<f64, String> {
    let t = text.trim();
    let (number, scale) = [("ns", 1e9), ("us", 1e6), ("µs", 1e6), ("ms", 1e3), ("s", 1.0)]
        .into_iter()
        .find_map(|(unit, div)| t.strip_suffix(unit).map(|n| (n, div)))
        .ok_or_else(|| format!("{field}: {t:?} needs a unit (s, ms, us or ns), e.g. {field}:2ms"))?;
    let v: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("{field}: {t:?} is not a number with a unit, e.g. {field}:2ms"))?;
    // Divide (not multiply by 1e-3): 3/1000 rounds once, like parsing "0.003".
    let s = v / scale;
    if !(0.0..=MAX_DELAY_S).contains(&s) {
        return Err(format!("{field}: {t} is out of range (0 to {MAX_DELAY_S} s)"));
    }
    Ok(s)
}

/// Parses one channel's part, `delay:2ms,jitter:0.5ms,loss:1%,seed:7` (any
/// subset, any order, each field at most once).
fn parse_channel(text: &str) -> Result<ChannelImpairment, String> {
    let mut c = ChannelImpairment::default();
    let mut seen = Vec::new();
    for field in text.split(',').map(str::trim) {
        let (key, value) = field
            .split_once(':')
            .ok_or_else(|| format!("{field:?} is not key:value (keys: delay, jitter, loss, seed)"))?;
        let key = key.trim();
        if seen.contains(&key) {
            return Err(format!("{key} is given twice"));
        }
        seen.push(key);
        match key {
            "delay" => c.delay_s = parse_seconds("delay", value)?,
            "jitter" => c.jitter_s = parse_seconds("jitter", value)?,
            "loss" => {
                let v = value.trim();
                let number =
                    v.strip_suffix('%').ok_or_else(|| format!("loss: {v:?} needs a %, e.g. loss:1%"))?;
                let p: f64 = number
                    .trim()
                    .parse()
                    .map_err(|_| format!("loss: {v:?} is not a percentage, e.g. loss:1%"))?;
                if !(0.0..=100.0).contains(&p) {
                    return Err(format!("loss: {v} is out of range (0% to 100%)"));
                }
                c.loss_percent = p;
            }
            "seed" => {
                c.seed =
                    Some(value.trim().parse().map_err(|_| {
                        format!("seed: {:?} is not an integer in 0..={}", value.trim(), u64::MAX)
                    })?)
            }
            other => return Err(format!("unknown field {other:?} (expected delay, jitter, loss or seed)")),
        }
    }
    if c.jitter_s > c.delay_s {
        return Err(format!(
            "jitter: {} s is more than the delay ({} s); jitter must be in 0 to delay",
            c.jitter_s, c.delay_s
        ));
    }
    Ok(c)
}

/// One `--impair` occurrence: a channel and what is done to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpairSpec {
    /// The channel.
    pub channel: ImpairedChannel,
    /// What is done to it.
    pub impairment: ChannelImpairment,
}

impl std::str::FromStr for ImpairSpec {
    type Err = ImpairParseError;
    /// Parses `CHANNEL=key:value,…` (one channel; see [`Impairment::parse`] for several).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: String| ImpairParseError { value: s.trim().to_owned(), reason };
        let (channel, rest) = s.split_once('=').ok_or_else(|| {
            err("expected CHANNEL=delay:2ms,jitter:0.5ms,loss:1% (CHANNEL: state, event or control)".into())
        })?;
        let channel = ImpairedChannel::from_name(channel.trim())
            .ok_or_else(|| err(format!("channel {:?} is not state, event or control", channel.trim())))?;
        Ok(ImpairSpec { channel, impairment: parse_channel(rest).map_err(err)? })
    }
}

impl fmt::Display for ImpairSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.channel, self.impairment)
    }
}

/// The impairment of a whole run: at most one [`ChannelImpairment`] per
/// channel, and the seed used where a channel names none.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Impairment {
    channels: [Option<ChannelImpairment>; 3],
    /// The seed of channels without their own (the scenario's).
    pub seed: u64,
}

impl Impairment {
    /// No impairment.
    pub const NONE: Impairment = Impairment { channels: [None; 3], seed: 0 };

    /// Builds one from `--impair` values (each `CHANNEL=…`, or several
    /// separated by `;`); a channel given twice is an error.
    pub fn parse<S: AsRef<str>>(values: &[S], seed: u64) -> Result<Self, ImpairParseError> {
        let mut specs = Vec::new();
        for v in values {
            for part in v.as_ref().split(';').filter(|p| !p.trim().is_empty()) {
                specs.push(part.parse::<ImpairSpec>()?);
            }
        }
        Self::from_specs(&specs, seed)
    }

    /// Builds one from parsed specs; a channel given twice is an error.
    pub fn from_specs(specs: &[ImpairSpec], seed: u64) -> Result<Self, ImpairParseError> {
        let mut imp = Impairment { seed, ..Self::NONE };
        for s in specs {
            let slot = &mut imp.channels[s.channel.index()];
            if slot.is_some() {
                return Err(ImpairParseError {
                    value: s.to_string(),
                    reason: format!("channel {} is impaired twice", s.channel),
                });
            }
            *slot = Some(s.impairment);
        }
        Ok(imp)
    }

    /// What is done to `channel`, if anything.
    pub fn channel(&self, channel: ImpairedChannel) -> Option<&ChannelImpairment> {
        self.channels[channel.index()].as_ref().filter(|c| c.is_active())
    }

    /// Whether any channel is impaired.
    pub fn is_active(&self) -> bool {
        ImpairedChannel::ALL.into_iter().any(|c| self.channel(c).is_some())
    }

    /// The specs, in channel order (what `setup.impair` records).
    pub fn specs(&self) -> Vec<ImpairSpec> {
        ImpairedChannel::ALL
            .into_iter()
            .filter_map(|c| self.channels[c.index()].map(|impairment| ImpairSpec { channel: c, impairment }))
            .collect()
    }

    /// The fate of message `k` on `channel`.
    pub fn fate(&self, channel: ImpairedChannel, k: u64) -> Fate {
        match self.channel(channel) {
            Some(c) => c.fate(channel, k, self.seed),
            None => Fate::PASS,
        }
    }

    /// Refuses what a run without a clock (`sim`, `lockstep`) cannot do: a
    /// delay on the state channel.
    pub fn check_clockless(&self) -> Result<(), ImpairParseError> {
        match self.channel(ImpairedChannel::State) {
            Some(c) if c.delay_s > 0.0 => Err(ImpairParseError {
                value: format!("state={c}"),
                reason:
                    "a state delay needs the realtime mode (in sim and lockstep only loss applies to state)"
                        .into(),
            }),
            _ => Ok(()),
        }
    }
}

/// The path of an event's update through the impaired event and control
/// channels, without a clock: which updates reach the plant and how many
/// ticks after their sample. The simulator and the lockstep plant each keep
/// one and feed it every event in order, so both draw the same fates the
/// detector's and the controller's senders draw.
#[derive(Clone, Debug)]
pub struct EventPath {
    impairment: Impairment,
    h: f64,
    /// Event messages offered so far (the detector's count).
    events: u64,
    /// Control messages offered so far (one per event that reached the controller).
    controls: u64,
    /// The tick the last event and the last update arrived at (messages keep their order).
    event_arrived: u64,
    control_arrived: u64,
    /// Event and control messages dropped on purpose so far.
    events_dropped: u64,
    controls_dropped: u64,
}

impl EventPath {
    /// A path for ticks of length `h`.
    pub fn new(impairment: Impairment, h: f64) -> Self {
        EventPath {
            impairment,
            h,
            events: 0,
            controls: 0,
            event_arrived: 0,
            control_arrived: 0,
            events_dropped: 0,
            controls_dropped: 0,
        }
    }

    /// Event and control messages dropped on purpose so far (what the
    /// detector's and the controller's senders count in lockstep).
    pub fn dropped(&self) -> (u64, u64) {
        (self.events_dropped, self.controls_dropped)
    }

    /// The next event, raised at tick `k`: `None` when its message or its
    /// update is dropped, else the tick from which the update acts.
    pub fn next_event(&mut self, k: u64) -> Option<u64> {
        let event = self.impairment.fate(ImpairedChannel::Event, self.events);
        self.events += 1;
        if event.dropped {
            self.events_dropped += 1;
            return None;
        }
        self.event_arrived = (k + event.delay_ticks(self.h)).max(self.event_arrived);
        let control = self.impairment.fate(ImpairedChannel::Control, self.controls);
        self.controls += 1;
        if control.dropped {
            self.controls_dropped += 1;
            return None;
        }
        self.control_arrived = (self.event_arrived + control.delay_ticks(self.h)).max(self.control_arrived);
        Some(self.control_arrived)
    }

    /// Whether state sample `k` (the `k`-th the plant sends) is dropped.
    pub fn state_dropped(&self, k: u64) -> bool {
        self.impairment.fate(ImpairedChannel::State, k).dropped
    }
}

/// Updates on their way to the plant without a clock: each acts from its
/// due tick, in the order (due tick, event index).
#[derive(Clone, Debug, Default)]
pub struct HeldUpdates<U> {
    queue: Vec<(u64, u64, U)>,
}

impl<U> HeldUpdates<U> {
    /// Holds `update` of event `index` until tick `due`.
    pub fn hold(&mut self, due: u64, index: u64, update: U) {
        self.queue.push((due, index, update));
    }

    /// Takes every update due at or before `tick`, in order.
    pub fn take_due(&mut self, tick: u64, mut f: impl FnMut(U)) {
        if !self.queue.iter().any(|(d, _, _)| *d <= tick) {
            return;
        }
        self.queue.sort_by_key(|(d, i, _)| (*d, *i));
        let n = self.queue.iter().take_while(|(d, _, _)| *d <= tick).count();
        for (_, _, u) in self.queue.drain(..n) {
            f(u);
        }
    }

    /// How many are held.
    pub fn len(&self) -> usize {
        self.queue.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(s: &str) -> Result<Impairment, String> {
        Impairment::parse(&[s], 1).map_err(|e| e.to_string())
    }

    #[test]
    fn specs_parse_and_render_back_to_the_same_bits() {
        let imp = spec("control=delay:2ms,jitter:0.5ms,loss:1%").unwrap();
        let c = imp.channel(ImpairedChannel::Control).unwrap();
        assert_eq!((c.delay_s, c.jitter_s, c.loss_percent, c.seed), (0.002, 0.0005, 1.0, None));
        assert!(imp.channel(ImpairedChannel::State).is_none());
        let two = spec("event=loss:5%,seed:7; state = delay:1ms ").unwrap();
        assert_eq!(two.channel(ImpairedChannel::Event).unwrap().seed, Some(7));
        assert_eq!(two.channel(ImpairedChannel::State).unwrap().delay_s, 0.001);
        for text in [
            "control=delay:0.3ms,jitter:0.1ms",
            "state=loss:33.3%",
            "event=delay:3us,seed:18446744073709551615",
        ] {
            let a = spec(text).unwrap();
            let rendered: Vec<String> = a.specs().iter().map(|s| s.to_string()).collect();
            assert_eq!(Impairment::parse(&rendered, 1).unwrap(), a, "{text} rendered as {rendered:?}");
        }
        assert_eq!(
            "delay:0.003s",
            &spec("control=delay:3ms").unwrap().specs()[0].impairment.to_string()[..12]
        );
    }

    #[test]
    fn bad_specs_are_one_line_naming_the_field_and_the_range() {
        let cases = [
            (
                "control",
                "invalid impairment \"control\": expected CHANNEL=delay:2ms,jitter:0.5ms,loss:1% (CHANNEL: state, event or control)",
            ),
            (
                "verdict=loss:1%",
                "invalid impairment \"verdict=loss:1%\": channel \"verdict\" is not state, event or control",
            ),
            (
                "control=delay:2",
                "invalid impairment \"control=delay:2\": delay: \"2\" needs a unit (s, ms, us or ns), e.g. delay:2ms",
            ),
            (
                "control=delay:xms",
                "invalid impairment \"control=delay:xms\": delay: \"xms\" is not a number with a unit, e.g. delay:2ms",
            ),
            (
                "control=delay:11s",
                "invalid impairment \"control=delay:11s\": delay: 11s is out of range (0 to 10 s)",
            ),
            (
                "control=delay:-1ms",
                "invalid impairment \"control=delay:-1ms\": delay: -1ms is out of range (0 to 10 s)",
            ),
            ("event=loss:1", "invalid impairment \"event=loss:1\": loss: \"1\" needs a %, e.g. loss:1%"),
            (
                "event=loss:101%",
                "invalid impairment \"event=loss:101%\": loss: 101% is out of range (0% to 100%)",
            ),
            (
                "event=loss:NaN%",
                "invalid impairment \"event=loss:NaN%\": loss: NaN% is out of range (0% to 100%)",
            ),
            (
                "event=jitter:1ms",
                "invalid impairment \"event=jitter:1ms\": jitter: 0.001 s is more than the delay (0 s); jitter must be in 0 to delay",
            ),
            (
                "event=seed:-1",
                "invalid impairment \"event=seed:-1\": seed: \"-1\" is not an integer in 0..=18446744073709551615",
            ),
            (
                "event=speed:1",
                "invalid impairment \"event=speed:1\": unknown field \"speed\" (expected delay, jitter, loss or seed)",
            ),
            (
                "event=loss",
                "invalid impairment \"event=loss\": \"loss\" is not key:value (keys: delay, jitter, loss, seed)",
            ),
            ("event=loss:1%,loss:2%", "invalid impairment \"event=loss:1%,loss:2%\": loss is given twice"),
            (
                "event=loss:1%;event=loss:2%",
                "invalid impairment \"event=delay:0s,jitter:0s,loss:2%\": channel event is impaired twice",
            ),
        ];
        for (text, want) in cases {
            let got = spec(text).unwrap_err();
            assert_eq!(got, want, "{text}");
            assert_eq!(got.lines().count(), 1);
        }
        let state_delay = Impairment::parse(&["state=delay:1ms"], 1).unwrap().check_clockless().unwrap_err();
        assert!(state_delay.to_string().contains("a state delay needs the realtime mode"), "{state_delay}");
        assert!(Impairment::parse(&["state=loss:1%"], 1).unwrap().check_clockless().is_ok());
    }

    #[test]
    fn fates_repeat_and_follow_the_rates() {
        let imp = spec("control=delay:2ms,jitter:0.5ms,loss:10%").unwrap();
        let fates: Vec<Fate> = (0..20_000).map(|k| imp.fate(ImpairedChannel::Control, k)).collect();
        let again: Vec<Fate> =
            (0..20_000).rev().map(|k| imp.fate(ImpairedChannel::Control, k)).rev().collect();
        assert_eq!(fates, again, "a fate depends on (seed, channel, k) only, not on the order asked");
        let dropped = fates.iter().filter(|f| f.dropped).count() as f64 / fates.len() as f64;
        assert!((dropped - 0.10).abs() < 0.01, "dropped {dropped}");
        let kept: Vec<f64> = fates.iter().filter(|f| !f.dropped).map(|f| f.delay_s).collect();
        assert!(kept.iter().all(|d| (0.0015..=0.0025).contains(d)));
        let mean = kept.iter().sum::<f64>() / kept.len() as f64;
        assert!((mean - 0.002).abs() < 2e-5, "mean delay {mean}");
        // Another seed, another sequence; another channel, another sequence.
        let other = Impairment::parse(&["control=delay:2ms,jitter:0.5ms,loss:10%"], 2).unwrap();
        assert_ne!(
            fates[..50],
            (0..50).map(|k| other.fate(ImpairedChannel::Control, k)).collect::<Vec<_>>()[..]
        );
        let ev = spec("event=delay:2ms,jitter:0.5ms,loss:10%").unwrap();
        assert_ne!(fates[..50], (0..50).map(|k| ev.fate(ImpairedChannel::Event, k)).collect::<Vec<_>>()[..]);
        // An unimpaired channel passes everything at once.
        assert_eq!(imp.fate(ImpairedChannel::State, 3), Fate::PASS);
    }

    #[test]
    fn delays_round_up_to_ticks() {
        let f = |d: f64| Fate { dropped: false, delay_s: d }.delay_ticks(1e-3);
        assert_eq!((f(0.0), f(1e-9), f(0.001), f(0.002), f(0.0021), f(0.0029)), (0, 1, 1, 2, 3, 3));
        assert_eq!(Fate { dropped: false, delay_s: 0.003 }.delay_ticks(1.0 / 1000.0), 3);
    }

    #[test]
    fn the_event_path_counts_control_messages_only_for_delivered_events() {
        let imp = Impairment::parse(&["event=loss:50%", "control=delay:2ms"], 3).unwrap();
        let mut path = EventPath::new(imp, 1e-3);
        let got: Vec<Option<u64>> =
            (0..200).map(|k| path.next_event(10 * k).map(|due| due - 10 * k)).collect();
        let delivered = got.iter().flatten().count();
        assert_eq!(path.controls as usize, delivered);
        assert!(got.iter().flatten().all(|d| *d == 2));
        for (k, g) in got.iter().enumerate() {
            assert_eq!(g.is_none(), imp.fate(ImpairedChannel::Event, k as u64).dropped);
        }
        assert_eq!(path.dropped(), (200 - delivered as u64, 0), "only events were dropped");
    }

    #[test]
    fn the_event_path_counts_updates_dropped_after_their_event_arrived() {
        let imp = Impairment::parse(&["control=loss:30%"], 5).unwrap();
        let mut path = EventPath::new(imp, 1e-3);
        let lost = (0..300).filter(|k| path.next_event(*k).is_none()).count() as u64;
        let want = (0..300).filter(|k| imp.fate(ImpairedChannel::Control, *k).dropped).count() as u64;
        assert_eq!((lost, path.dropped()), (want, (0, want)));
        assert!(want > 50, "{want}");
    }

    #[test]
    fn a_jittered_update_never_overtakes_an_earlier_one() {
        let imp = Impairment::parse(&["control=delay:5ms,jitter:5ms"], 4).unwrap();
        let mut path = EventPath::new(imp, 1e-3);
        // Events one tick apart: without the order kept, jitter would reorder them.
        let dues: Vec<u64> = (0..300).map(|k| path.next_event(k).unwrap()).collect();
        assert!(dues.windows(2).all(|w| w[0] <= w[1]), "{dues:?}");
        assert!(dues.iter().enumerate().all(|(k, d)| *d >= k as u64), "an update acted before its event");
        let raw: Vec<u64> =
            (0..300).map(|k| k + imp.fate(ImpairedChannel::Control, k).delay_ticks(1e-3)).collect();
        assert!(raw.windows(2).any(|w| w[0] > w[1]), "the test needs jitter that would reorder");
    }

    #[test]
    fn held_updates_come_out_by_due_tick_then_index() {
        let mut h = HeldUpdates::default();
        h.hold(5, 2, "c");
        h.hold(4, 1, "b");
        h.hold(5, 0, "a");
        h.hold(9, 3, "d");
        let mut out = Vec::new();
        h.take_due(3, |u| out.push(u));
        assert!(out.is_empty());
        h.take_due(5, |u| out.push(u));
        assert_eq!(out, ["b", "a", "c"]);
        assert_eq!(h.len(), 1);
    }
}
