//! The flags `etcosim run`, `etcosim sim`, the role commands and the three
//! process binaries share, declared once and flattened (`#[command(flatten)]`)
//! into each, so a flag means the same and reads the same everywhere.
//!
//! [`ScenarioOverrides`] is what every command may change of a scenario;
//! [`LoopFlags`] is how the three processes run the loop. Both parse into
//! typed values (a bad `--wait` or `--transport` is one line naming the flag
//! and what is allowed) and render back into the argv the launcher passes to
//! its children ([`LoopFlags::to_args`]), which parses to the same values.

use crate::config::{Mode, PinPlan};
use crate::duration::{Seconds, parse_duration};
use clap::builder::TypedValueParser;
use clap::error::ErrorKind;
use etcosim_core::impair::{ImpairSpec, Impairment};
use etcosim_core::scenario::{Scenario, ScenarioError};
use etcosim_ipc::{TransportKind, WaitStrategy};
use std::ffi::OsStr;
use std::fmt::Display;
use std::marker::PhantomData;
use std::str::FromStr;

/// What `run`, `sim` and the processes may override of the scenario's timing.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct ScenarioOverrides {
    /// Simulated duration, e.g. 10s, 500ms, 2m (default: the scenario's).
    #[arg(long, value_parser = parse_duration)]
    pub duration: Option<Seconds>,
    /// Tick rate in Hz (default: the scenario's, usually 1000).
    #[arg(long)]
    pub rate: Option<f64>,
}

impl ScenarioOverrides {
    /// Applies the overrides given to `scenario` (the caller validates it after).
    pub fn apply(&self, scenario: &mut Scenario) -> Result<(), ScenarioError> {
        if let Some(d) = self.duration {
            scenario.set_duration(d.0)?;
        }
        if let Some(r) = self.rate {
            scenario.set_rate(r)?;
        }
        Ok(())
    }

    /// The flags that parse back into these overrides.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(d) = self.duration {
            v.extend(["--duration".into(), seconds_arg(d)]);
        }
        if let Some(r) = self.rate {
            v.extend(["--rate".into(), r.to_string()]);
        }
        v
    }
}

/// How the three processes run the loop: `etcosim run` takes these and
/// passes them on to its children; each process binary takes them itself.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct LoopFlags {
    /// Real-time factor: simulated seconds per wall-clock second (default: the scenario's, 1).
    #[arg(long)]
    pub realtime_factor: Option<f64>,
    /// realtime (paced by CLOCK_MONOTONIC) or lockstep (as fast as possible, equal to `sim` bit for bit).
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: Mode,
    /// Pin the processes: "same" (all three on the first allowed CPU: fastest
    /// here), a set for all three ("0", "0,1", "0-1"), or one per process
    /// ("plant=0,detector=1,controller=1").
    #[arg(long, value_parser = NamedFlag::<PinPlan>::new())]
    pub pin: Option<PinPlan>,
    /// SCHED_FIFO: auto (the default: priority base 50 where the process
    /// may, as root or with CAP_SYS_NICE or RLIMIT_RTPRIO, else SCHED_OTHER
    /// with one line saying why), off, or a base N in 1..=97 (plant N,
    /// detector N+1, controller N+2; all three N under --wait predictive;
    /// falls back with a warning). Taking it also locks memory (mlockall).
    #[arg(long, env = "ETCOSIM_RT_PRIORITY", default_value = "auto", value_parser = NamedFlag::<RtPriority>::new())]
    pub rt_priority: RtPriority,
    /// How the processes wait: block, spin-then-block[:ns], busy-poll, or
    /// predictive[:ns] (realtime: each process polls only where its message
    /// is due on the plant's deadline grid, for ns after it, default 50 µs,
    /// at most a quarter of the tick;
    /// without --pin it puts the plant on one CPU and the detector and
    /// controller on another, and under --rt-priority gives all three the
    /// same priority so that polls on a shared core yield to each other).
    /// The default is predictive for one realtime loop at up to 5000 ticks
    /// a wall-clock second (the fastest wait that needs no privilege there),
    /// block with all three on one CPU above that rate (the faster wait
    /// there, with fewer overruns at 10 and 20 kHz), and block for
    /// --loops > 1 (N polling loops would share two cores); see
    /// [`LoopFlags::wait_at`].
    #[arg(long = "wait", value_name = "WAIT", env = "ETCOSIM_WAIT", value_parser = NamedFlag::<WaitStrategy>::new())]
    pub wait_flag: Option<WaitStrategy>,
    /// Keep idle CPUs polling instead of halting (a 0 µs PM QoS request on
    /// /dev/cpu_dma_latency, as cyclictest does) for the run, or while a
    /// process started by hand lives (one of the three asking is enough):
    /// wake-ups get cheaper and steadier, idle CPUs spin (a hypervisor sees
    /// busy vCPUs); root only. auto (the default) takes it where it may and
    /// says why not in one line where not; --idle-poll alone is on (a
    /// warning when refused); --idle-poll=off never asks.
    #[arg(
        long,
        env = "ETCOSIM_IDLE_POLL",
        default_value = "auto",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "on",
        value_parser = NamedFlag::<Toggle>::new()
    )]
    pub idle_poll: Toggle,
    /// Keep the event path warm (on|off, default on): on each quiet tick the
    /// detector runs its event send without sending (iceoryx2: loans an event
    /// sample and gives it back), so that an event after a quiet stretch does
    /// not find that code and memory cold. Costs the detector 2–4 µs of CPU
    /// a tick (0.2–0.4 % of a core at 1 kHz here). Under --wait predictive
    /// the controller does the same with its law and control send after each
    /// poll window that passed without an event.
    #[arg(long, default_value = "on", value_parser = clap::builder::BoolishValueParser::new(), action = clap::ArgAction::Set)]
    pub keep_warm: bool,
    /// Rehearse the event path (auto|on|off; auto, the default, is on at up
    /// to 5000 ticks a second under any wait, and under the predictive wait
    /// at any rate, for one loop: a fleet rehearses only with on): on each
    /// quiet tick the detector sends a
    /// rehearsal down the loop, which the controller answers as it would an
    /// event and the plant takes and drops, so that a real event finds the
    /// code and memory of all three processes warm (loop p50 at 1 kHz under
    /// the paper's rule about half, near an event every tick's). Nothing is
    /// applied or counted (events, messages and latencies are the real
    /// ones'); the cost is one message per quiet tick on the event and
    /// control channels (under --wait block at 1 kHz here: 0.3–0.6 % of a
    /// core more for the plant and detector and 1.6 % for the controller,
    /// and the loop p50 of the paper's rule 105 → 54–58 µs, against 48 µs
    /// every tick). Realtime only, and not over Zenoh (where it would be
    /// network traffic) or with --impair.
    #[arg(long, default_value = "auto", value_parser = NamedFlag::<Toggle>::new())]
    pub rehearse: Toggle,
    /// Transport between the processes: iceoryx2 (shared memory), uds (Unix
    /// domain sockets, the copying baseline) or zenoh (TCP or Unix sockets,
    /// across hosts; see --zenoh-listen, --zenoh-connect, --zenoh-config).
    #[arg(long, default_value = "iceoryx2", value_parser = NamedFlag::<TransportKind>::new())]
    pub transport: TransportKind,
    /// Where a Zenoh session listens and connects.
    #[command(flatten)]
    pub zenoh: crate::zenoh_net::ZenohFlags,
    /// How long the processes wait for each other at start-up.
    #[arg(long, value_parser = parse_duration, default_value = "10s")]
    pub connect_timeout: Seconds,
    /// Write a loop-latency interval log (loop.hlog), one interval per this long (the plant writes it).
    #[arg(long, value_parser = parse_duration)]
    pub hlog_interval: Option<Seconds>,
    /// Record every message each process receives and sends (record/ in the
    /// run folder; read it with `etcosim log`, check it with `etcosim replay`).
    #[arg(long)]
    pub record: bool,
    /// Delay, jitter and loss on purpose on one channel (state, event or
    /// control): CHANNEL=delay:2ms,jitter:0.5ms,loss:1%[,seed:N], any subset
    /// of the fields. Repeat the flag, or separate channels with ';'. Seeded
    /// (default: the scenario's initial_conditions seed), so a run repeats.
    /// In lockstep delays count in whole ticks, rounded up, and a state delay
    /// is refused.
    #[arg(long, value_delimiter = ';', value_parser = NamedFlag::<ImpairSpec>::new())]
    pub impair: Vec<ImpairSpec>,
}

impl LoopFlags {
    /// Whether the processes rehearse the event path on quiet ticks:
    /// `--rehearse on`, or `auto` at up to [`Self::REHEARSE_MAX_RATE_HZ`]
    /// (above it a rehearsal a tick is the load of an event every tick,
    /// which at 20 kHz is what overruns first) or where the wait is
    /// predictive; in realtime, not over Zenoh and without `--impair` (see
    /// [`crate::config::ProcessConfig::rehearses`]).
    pub fn rehearses(&self, scenario: &Scenario) -> bool {
        let rate = scenario.timing.wall_rate_hz();
        let asked = match self.rehearse {
            Toggle::On => true,
            Toggle::Off => false,
            Toggle::Auto => {
                rate <= Self::REHEARSE_MAX_RATE_HZ || self.wait_at(rate).predictive_window_ns().is_some()
            }
        };
        asked
            && self.mode == Mode::Realtime
            && self.transport != TransportKind::Zenoh
            && self.impairment(scenario, self.mode).is_ok_and(|i| !i.is_active())
    }

    /// The wait of one loop when `--wait` is not given, at up to
    /// [`Self::PREDICTIVE_MAX_RATE_HZ`].
    pub const DEFAULT_WAIT: WaitStrategy =
        WaitStrategy::Predictive { window_ns: etcosim_ipc::wait::DEFAULT_PREDICTIVE_WINDOW_NS };

    /// The fastest wall-clock tick rate at which a realtime loop waits
    /// predictively by default. Above it the default is `block` with all
    /// three processes on one CPU: the predictive windows are cut to a
    /// quarter of the tick (25 µs at 10 kHz), less than this VM's timer
    /// lateness. Measured with the defaults against `--wait block --pin same
    /// --rt-priority 50 --idle-poll=on` (README, "Where it stops paying"),
    /// loop p50: at 5 kHz 4.9–6.1 against 23.6–23.8 µs every tick and
    /// 67–111 against 67–69 µs under the paper's rule; at 10 kHz 40–55
    /// against 23 µs and 98–100 against 72–74 µs.
    pub const PREDICTIVE_MAX_RATE_HZ: f64 = 5_000.0;

    /// Highest rate at which `--rehearse auto` rehearses under any wait:
    /// 5000 ticks a second. Above it a rehearsal a quiet tick is nearly the
    /// load of an event every tick, and at 20 kHz an event every tick is
    /// what overruns first (1.19 % against 0.75 % under the paper's rule,
    /// `bench all`, 2026-12-25 10:16). Its own constant: it happens to equal
    /// [`Self::PREDICTIVE_MAX_RATE_HZ`], for a different reason.
    pub const REHEARSE_MAX_RATE_HZ: f64 = 5_000.0;

    /// The wait strategy of a loop whose plant ticks `wall_rate_hz` times a
    /// wall-clock second ([`etcosim_core::scenario::Timing::wall_rate_hz`]):
    /// `--wait` as given; else over Zenoh `block` (its own threads, not our
    /// wait, set its latency, so the predictive polls would cost CPU for
    /// nothing); else in realtime above [`Self::PREDICTIVE_MAX_RATE_HZ`]
    /// `block`; else [`Self::DEFAULT_WAIT`].
    pub fn wait_at(&self, wall_rate_hz: f64) -> WaitStrategy {
        self.wait_flag.unwrap_or(if self.transport == TransportKind::Zenoh || self.fast_rate(wall_rate_hz) {
            WaitStrategy::Block
        } else {
            Self::DEFAULT_WAIT
        })
    }

    /// Whether the wait is defaulted to `block` because of the rate (no
    /// `--wait`, realtime, not Zenoh, above [`Self::PREDICTIVE_MAX_RATE_HZ`]).
    pub fn fast_rate(&self, wall_rate_hz: f64) -> bool {
        self.wait_flag.is_none()
            && self.mode == Mode::Realtime
            && self.transport != TransportKind::Zenoh
            && wall_rate_hz > Self::PREDICTIVE_MAX_RATE_HZ
    }

    /// Whether `--rt-priority auto` may take SCHED_FIFO: in realtime mode,
    /// and not over Zenoh, whose tokio threads would inherit it and, at
    /// FIFO priority, shut out everything else on their core.
    pub fn auto_fifo(&self) -> bool {
        self.mode == Mode::Realtime && self.transport != TransportKind::Zenoh
    }

    /// Where the processes of a loop ticking `wall_rate_hz` times a second
    /// are pinned: `--pin` as given; without it, under `--wait predictive`
    /// on two or more CPUs, the plant alone on the first and the detector
    /// and controller on the second (the placement the predictive wait is
    /// built for: each poll has a core to itself or yields it); where the
    /// rate made the default wait `block`, all three on one CPU (`same`: the
    /// fastest blocking placement here); otherwise unpinned.
    pub fn effective_pin_at(&self, wall_rate_hz: f64) -> Option<PinPlan> {
        if self.pin.is_some() {
            return self.pin.clone();
        }
        if self.fast_rate(wall_rate_hz) {
            return Some(PinPlan::All(etcosim_ipc::rt::PinSpec::Same));
        }
        self.wait_at(wall_rate_hz).predictive_window_ns()?;
        let allowed = etcosim_ipc::rt::current_affinity().ok()?;
        PinPlan::split(&allowed)
    }

    /// The flags that parse back into these values: every flag with a
    /// default, and each optional one that is set.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec!["--mode".to_string(), self.mode.name().into()];
        if let Some(f) = self.realtime_factor {
            v.extend(["--realtime-factor".into(), f.to_string()]);
        }
        if let Some(p) = &self.pin {
            v.extend(["--pin".into(), p.to_string()]);
        }
        v.extend(["--rt-priority".into(), self.rt_priority.to_string()]);
        if let Some(w) = self.wait_flag {
            v.extend(["--wait".into(), w.to_string()]);
        }
        v.push(format!("--idle-poll={}", self.idle_poll));
        v.extend(["--keep-warm".into(), if self.keep_warm { "on" } else { "off" }.into()]);
        v.extend(["--rehearse".into(), self.rehearse.to_string()]);
        v.extend(["--transport".into(), self.transport.to_string()]);
        v.extend(self.zenoh.to_args());
        v.extend(["--connect-timeout".into(), seconds_arg(self.connect_timeout)]);
        if let Some(h) = self.hlog_interval {
            v.extend(["--hlog-interval".into(), seconds_arg(h)]);
        }
        if self.record {
            v.push("--record".into());
        }
        for spec in &self.impair {
            v.extend(["--impair".into(), spec.to_string()]);
        }
        v
    }

    /// The run's impairment from `--impair`, seeded by the scenario where a
    /// channel names no seed: one line naming the flag when a channel is
    /// given twice, or when `mode` has no clock and a state delay is asked.
    pub fn impairment(&self, scenario: &Scenario, mode: Mode) -> Result<Impairment, String> {
        let imp = Impairment::from_specs(&self.impair, scenario.initial_conditions.seed)
            .map_err(|e| format!("--impair: {e}"))?;
        if mode == Mode::Lockstep {
            imp.check_clockless().map_err(|e| format!("--impair: {e}"))?;
        }
        Ok(imp)
    }
}

/// `--rt-priority`: whether and at which priority the processes run SCHED_FIFO.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RtPriority {
    /// [`RtPriority::AUTO_BASE`] where the process may, else SCHED_OTHER
    /// (a fallback, with its reason, not a warning).
    #[default]
    Auto,
    /// SCHED_OTHER: never ask.
    Off,
    /// This base priority, asked for explicitly (a warning when refused).
    Base(i32),
}

impl RtPriority {
    /// The base priority `auto` takes: the one `bench loop` measures.
    pub const AUTO_BASE: i32 = 50;

    /// The base priority asked for, if any (`auto` asks for [`Self::AUTO_BASE`]).
    pub fn wanted(self) -> Option<i32> {
        match self {
            RtPriority::Auto => Some(Self::AUTO_BASE),
            RtPriority::Off => None,
            RtPriority::Base(b) => Some(b),
        }
    }
}

impl FromStr for RtPriority {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(RtPriority::Auto),
            "off" => Ok(RtPriority::Off),
            _ => match s.parse::<i32>() {
                Ok(n) if (1..=97).contains(&n) => Ok(RtPriority::Base(n)),
                _ => Err(format!("invalid value \"{s}\": expected auto, off or a priority in 1..=97")),
            },
        }
    }
}

impl Display for RtPriority {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RtPriority::Auto => f.write_str("auto"),
            RtPriority::Off => f.write_str("off"),
            RtPriority::Base(n) => write!(f, "{n}"),
        }
    }
}

/// A privileged setting that is taken where the process may (`auto`),
/// asked for outright (`on`) or left alone (`off`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Toggle {
    /// Taken where permitted; where not, one line says why (a fallback).
    #[default]
    Auto,
    /// Asked for; a warning when refused.
    On,
    /// Never asked for.
    Off,
}

impl Toggle {
    /// Whether the setting is asked for at all.
    pub fn wanted(self) -> bool {
        self != Toggle::Off
    }
}

impl FromStr for Toggle {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Toggle::Auto),
            "on" => Ok(Toggle::On),
            "off" => Ok(Toggle::Off),
            _ => Err(format!("invalid value \"{s}\": expected auto, on or off")),
        }
    }
}

impl Display for Toggle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Toggle::Auto => "auto",
            Toggle::On => "on",
            Toggle::Off => "off",
        })
    }
}

/// `s` as a duration flag value that parses back to the same `f64`
/// (`{}` of an `f64` is the shortest text that round-trips, never exponent notation).
fn seconds_arg(s: Seconds) -> String {
    format!("{}s", s.0)
}

/// A clap value parser for any `FromStr` type whose error, when the value is
/// wrong, is one line naming the flag: `--wait: invalid wait strategy "x": …`
/// (the parse error itself says what is allowed; one that already names the
/// flag, as `invalid --pin value …` does, is left as it is).
pub struct NamedFlag<T>(PhantomData<fn() -> T>);

impl<T> NamedFlag<T> {
    /// The parser (for `#[arg(value_parser = NamedFlag::<T>::new())]`).
    pub fn new() -> Self {
        NamedFlag(PhantomData)
    }
}

impl<T> Default for NamedFlag<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Clone for NamedFlag<T> {
    fn clone(&self) -> Self {
        Self::new()
    }
}

impl<T> TypedValueParser for NamedFlag<T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: Display,
{
    type Value = T;

    fn parse_ref(
        &self,
        _cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<T, clap::Error> {
        let flag = arg.map_or_else(
            || "value".to_string(),
            |a| a.get_long().map_or_else(|| a.get_id().to_string(), |l| format!("--{l}")),
        );
        // A raw message, not formatted with the command: clap prints it as
        // `error: <message>` on one line, without usage or a help hint.
        let fail = |msg: String| {
            let msg = if msg.contains(&flag) { msg } else { format!("{flag}: {msg}") };
            clap::Error::raw(ErrorKind::ValueValidation, format!("{msg}\n"))
        };
        let text = value.to_str().ok_or_else(|| fail(format!("{value:?} is not UTF-8")))?;
        text.parse::<T>().map_err(|e| fail(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser, Debug)]
    struct Probe {
        #[command(flatten)]
        overrides: ScenarioOverrides,
        #[command(flatten)]
        flags: LoopFlags,
    }

    fn parse(args: &[String]) -> Result<Probe, clap::Error> {
        Probe::try_parse_from(std::iter::once("probe".to_string()).chain(args.iter().cloned()))
    }

    fn strings(args: &[&str]) -> Vec<String> {
        args.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_defaults_are_the_documented_ones() {
        let p = parse(&[]).unwrap();
        assert_eq!(p.overrides, ScenarioOverrides::default());
        assert_eq!(p.flags.mode, Mode::Realtime);
        // The fastest settings: predictive, and the privileged ones where permitted.
        assert_eq!(p.flags.wait_at(1000.0), WaitStrategy::Predictive { window_ns: 50_000 });
        assert_eq!(p.flags.wait_flag, None);
        assert_eq!(p.flags.transport, TransportKind::Iceoryx2);
        assert_eq!(p.flags.connect_timeout, Seconds(10.0));
        assert_eq!((p.flags.rt_priority, p.flags.idle_poll), (RtPriority::Auto, Toggle::Auto));
        assert_eq!((p.flags.pin, p.flags.hlog_interval), (None, None));
        assert!(p.flags.impair.is_empty());
    }

    #[test]
    fn zenoh_blocks_and_takes_no_fifo_unless_asked() {
        let flags = |args: &[&str]| parse(&strings(args)).unwrap().flags;
        let z = flags(&["--transport", "zenoh"]);
        assert_eq!(
            (z.wait_at(1000.0), z.auto_fifo(), z.effective_pin_at(1000.0)),
            (WaitStrategy::Block, false, None)
        );
        assert_eq!((z.wait_at(20_000.0), z.effective_pin_at(20_000.0)), (WaitStrategy::Block, None));
        let asked = flags(&["--transport", "zenoh", "--wait", "busy-poll"]);
        assert_eq!(asked.wait_at(1000.0), WaitStrategy::BusyPoll);
        assert!(flags(&[]).auto_fifo() && !flags(&["--mode", "lockstep"]).auto_fifo());
    }

    #[test]
    fn above_5_khz_the_default_blocks_on_one_cpu_and_a_given_flag_still_wins() {
        let flags = |args: &[&str]| parse(&strings(args)).unwrap().flags;
        let same = Some(PinPlan::All(etcosim_ipc::rt::PinSpec::Same));
        let d = flags(&[]);
        // Up to the bound: predictive (pinned split where there are two CPUs).
        let predictive = WaitStrategy::Predictive { window_ns: 50_000 };
        assert_eq!(
            (d.wait_at(1000.0), d.wait_at(LoopFlags::PREDICTIVE_MAX_RATE_HZ)),
            (predictive, predictive)
        );
        assert_ne!(d.effective_pin_at(5000.0), same);
        // Above it: block, all three on one CPU.
        assert_eq!((d.wait_at(5001.0), d.effective_pin_at(5001.0)), (WaitStrategy::Block, same.clone()));
        assert_eq!((d.wait_at(20_000.0), d.effective_pin_at(20_000.0)), (WaitStrategy::Block, same));
        // An explicit wait or pin is kept at any rate.
        let asked = flags(&["--wait", "predictive"]);
        assert_eq!(asked.wait_at(20_000.0), predictive);
        assert_ne!(asked.effective_pin_at(20_000.0), Some(PinPlan::All(etcosim_ipc::rt::PinSpec::Same)));
        let explicit = flags(&["--wait", "block"]);
        assert_eq!(
            (explicit.wait_at(20_000.0), explicit.effective_pin_at(20_000.0)),
            (WaitStrategy::Block, None)
        );
        let pinned = flags(&["--pin", "0"]);
        assert_eq!(pinned.effective_pin_at(20_000.0), Some(PinPlan::parse("0").unwrap()));
        assert_eq!(pinned.wait_at(20_000.0), WaitStrategy::Block);
        // Lockstep has no wall-clock rate: its default is as before.
        let lockstep = flags(&["--mode", "lockstep"]);
        assert_eq!(lockstep.wait_at(20_000.0), predictive);
    }

    #[test]
    fn the_privileged_settings_parse_as_auto_off_or_their_value() {
        let flags = |args: &[&str]| parse(&strings(args)).map(|p| p.flags);
        assert_eq!(flags(&["--rt-priority", "off"]).unwrap().rt_priority, RtPriority::Off);
        assert_eq!(flags(&["--rt-priority", "auto"]).unwrap().rt_priority, RtPriority::Auto);
        assert_eq!(flags(&["--rt-priority", "97"]).unwrap().rt_priority, RtPriority::Base(97));
        assert_eq!(RtPriority::Auto.wanted(), Some(RtPriority::AUTO_BASE));
        assert_eq!((RtPriority::Off.wanted(), RtPriority::Base(3).wanted()), (None, Some(3)));
        // `--idle-poll` alone asks outright, as before; `=off` never asks.
        assert_eq!(flags(&["--idle-poll"]).unwrap().idle_poll, Toggle::On);
        assert_eq!(flags(&["--idle-poll=off"]).unwrap().idle_poll, Toggle::Off);
        assert_eq!(flags(&["--idle-poll=auto"]).unwrap().idle_poll, Toggle::Auto);
        assert!(!Toggle::Off.wanted() && Toggle::Auto.wanted() && Toggle::On.wanted());
        for (args, start) in [
            (
                &["--rt-priority", "0"][..],
                "error: --rt-priority: invalid value \"0\": expected auto, off or a priority in 1..=97\n",
            ),
            (&["--rt-priority", "98"], "error: --rt-priority: invalid value \"98\""),
            (&["--rt-priority", "fast"], "error: --rt-priority: invalid value \"fast\""),
            (
                &["--idle-poll=maybe"],
                "error: --idle-poll: invalid value \"maybe\": expected auto, on or off\n",
            ),
        ] {
            let e = flags(args).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{args:?}");
            assert!(e.to_string().starts_with(start), "{args:?}: {e}");
        }
    }

    #[test]
    fn rehearsals_are_on_by_default_up_to_5_khz_and_only_where_they_stay_local_and_unimpaired() {
        let s = Scenario::load("example1-static").unwrap();
        let flags = |args: &[&str]| parse(&strings(args)).unwrap().flags;
        // auto: on at up to 5 kHz under any wait, and wherever the wait is predictive.
        assert_eq!(flags(&[]).rehearse, Toggle::Auto);
        assert!(flags(&[]).rehearses(&s));
        for wait in ["block", "spin-then-block", "busy-poll", "predictive"] {
            assert!(flags(&["--wait", wait]).rehearses(&s), "{wait} at 1 kHz");
        }
        assert!(flags(&["--rehearse", "on"]).rehearses(&s));
        assert!(flags(&["--rehearse", "on", "--wait", "block"]).rehearses(&s));
        assert!(flags(&["--rehearse", "on", "--transport", "uds"]).rehearses(&s));
        let mut fast = s.clone();
        fast.set_rate(20_000.0).unwrap();
        assert!(!flags(&[]).rehearses(&fast), "above 5 kHz the default blocks: no rehearsals");
        assert!(!flags(&["--wait", "block"]).rehearses(&fast));
        assert!(flags(&["--wait", "predictive"]).rehearses(&fast), "predictive at any rate");
        assert!(flags(&["--rehearse", "on"]).rehearses(&fast));
        let mut five = s.clone();
        five.set_rate(5_000.0).unwrap();
        assert!(flags(&["--wait", "block"]).rehearses(&five), "5 kHz is still rehearsed");
        for args in [
            &["--rehearse", "off"][..],
            &["--rehearse", "on", "--mode", "lockstep"],
            &["--rehearse", "on", "--transport", "zenoh"],
            &["--transport", "zenoh", "--wait", "predictive"],
            &["--rehearse", "on", "--impair", "event=loss:1%"],
        ] {
            assert!(!flags(args).rehearses(&s), "{args:?}");
        }
        // Handed to the children as given.
        for t in [Toggle::Auto, Toggle::On, Toggle::Off] {
            let f = flags(&["--rehearse", &t.to_string()]);
            assert_eq!(parse(&f.to_args()).unwrap().flags.rehearse, t);
        }
        let e = parse(&strings(&["--rehearse", "maybe"])).unwrap_err();
        assert!(e.to_string().contains("--rehearse") && e.to_string().contains("auto, on or off"), "{e}");
    }

    #[test]
    fn the_impairment_is_seeded_by_the_scenario_and_checked_against_the_mode() {
        let s = Scenario::load("example1-static").unwrap();
        let flags = |args: &[&str]| parse(&strings(args)).unwrap().flags;
        let imp = flags(&["--impair", "control=loss:1%"]).impairment(&s, Mode::Realtime).unwrap();
        assert_eq!(imp.seed, s.initial_conditions.seed);
        assert!(imp.is_active());
        let twice = flags(&["--impair", "event=loss:1%", "--impair", "event=delay:1ms"]);
        assert_eq!(
            twice.impairment(&s, Mode::Realtime).unwrap_err(),
            "--impair: invalid impairment \"event=delay:0.001s,jitter:0s,loss:0%\": channel event is impaired twice"
        );
        let state_delay = flags(&["--impair", "state=delay:1ms"]);
        assert!(state_delay.impairment(&s, Mode::Realtime).is_ok());
        let e = state_delay.impairment(&s, Mode::Lockstep).unwrap_err();
        assert!(
            e.starts_with("--impair: invalid impairment") && e.contains("needs the realtime mode"),
            "{e}"
        );
    }

    #[test]
    fn rendered_flags_parse_back_to_the_same_values() {
        let cases: &[&[&str]] = &[
            &[],
            &["--wait", "spin-then-block", "--transport", "uds", "--mode", "lockstep"],
            &["--wait", "spin-then-block:20000", "--transport", "unix", "--idle-poll"],
            &["--wait", "busy-poll", "--transport", "in-process", "--pin", "plant=0,detector=1-2"],
            &["--pin", "0-1,3"],
            &["--pin", "same"],
            &["--transport", "iox2", "--rt-priority", "97", "--realtime-factor", "0.3"],
            &["--rt-priority", "off", "--idle-poll=off", "--wait", "predictive:20000"],
            &["--rt-priority", "auto", "--idle-poll=auto"],
            &[
                "--transport",
                "zenoh",
                "--zenoh-listen",
                "tcp/0.0.0.0:7447",
                "--zenoh-connect",
                "tcp/10.0.0.2:7447",
            ],
            &[
                "--transport",
                "zenoh",
                "--zenoh-connect",
                "tcp/[::1]:7447",
                "--zenoh-connect",
                "unixsock-stream//tmp/z.sock",
                "--zenoh-config",
                "/etc/zenoh.json5",
                "--zenoh-mesh",
                "7001,7002",
            ],
            &[
                "--duration",
                "1.5s",
                "--rate",
                "2500",
                "--connect-timeout",
                "200ms",
                "--hlog-interval",
                "0.1s",
            ],
            &["--duration", "1h", "--rate", "0.1", "--connect-timeout", "250us", "--hlog-interval", "7ms"],
            &["--impair", "control=delay:2ms,jitter:0.5ms,loss:1%"],
            &["--impair", "control=delay:0.3ms;event=loss:33.3%,seed:9", "--impair", "state=loss:0.1%"],
        ];
        for case in cases {
            let first = parse(&strings(case)).unwrap();
            let mut again = first.overrides.to_args();
            again.extend(first.flags.to_args());
            let second = parse(&again).unwrap_or_else(|e| panic!("{case:?} rendered as {again:?}: {e}"));
            assert_eq!(second.overrides, first.overrides, "{case:?} rendered as {again:?}");
            assert_eq!(second.flags, first.flags, "{case:?} rendered as {again:?}");
        }
        // Every strategy and transport renders to a text that parses to itself.
        for wait in [
            WaitStrategy::Block,
            WaitStrategy::BusyPoll,
            WaitStrategy::SpinThenBlock { spin_ns: 1 },
            WaitStrategy::SpinThenBlock { spin_ns: etcosim_ipc::wait::MAX_SPIN_NS },
        ] {
            for transport in TransportKind::ALL {
                let flags = LoopFlags { wait_flag: Some(wait), transport, ..parse(&[]).unwrap().flags };
                assert_eq!(parse(&flags.to_args()).unwrap().flags, flags);
            }
        }
    }

    #[test]
    fn a_bad_value_is_one_line_naming_the_flag_and_what_is_allowed() {
        let cases = [
            (&["--wait", "nope"][..], "error: --wait: invalid wait strategy \"nope\""),
            (&["--wait", "spin-then-block:0"], "error: --wait: invalid wait strategy \"spin-then-block:0\""),
            (&["--transport", "tcp"], "error: --transport: invalid transport \"tcp\""),
            (
                &["--zenoh-connect", "127.0.0.1:7447"],
                "error: --zenoh-connect: invalid Zenoh endpoint \"127.0.0.1:7447\": it has no protocol (expected tcp/<host>:<port> (e.g. tcp/127.0.0.1:7447) or unixsock-stream/<path>)\n",
            ),
            (
                &["--zenoh-listen", "udp/0.0.0.0:7447"],
                "error: --zenoh-listen: invalid Zenoh endpoint \"udp/0.0.0.0:7447\": protocol \"udp\" is not built in",
            ),
            (&["--pin", "banana"], "error: invalid --pin value \"banana\""),
            (&["--pin", "plant=0,pump=1"], "error: invalid --pin value \"plant=0,pump=1\""),
            (
                &["--impair", "control=loss:200%"],
                "error: --impair: invalid impairment \"control=loss:200%\": loss: 200% is out of range (0% to 100%)\n",
            ),
            (
                &["--impair", "control=delay:1ms;pump=loss:1%"],
                "error: --impair: invalid impairment \"pump=loss:1%\": channel \"pump\" is not state, event or control\n",
            ),
        ];
        for (args, start) in cases {
            let e = parse(&strings(args)).unwrap_err();
            let text = e.to_string();
            assert_eq!(e.exit_code(), 2, "{args:?}");
            assert!(text.starts_with(start), "{args:?}: {text}");
            assert!(text.lines().count() == 1 && text.ends_with('\n'), "{args:?}: {text:?}");
        }
        let wait = parse(&strings(&["--wait", "nope"])).unwrap_err().to_string();
        assert!(
            wait.contains(
                "\"block\", \"spin-then-block\", \"spin-then-block:<ns>\", \"busy-poll\", \"predictive\" or \"predictive:<ns>\""
            ),
            "{wait}"
        );
        let transport = parse(&strings(&["--transport", "tcp"])).unwrap_err().to_string();
        assert!(transport.contains("\"iceoryx2\", \"uds\", \"in-process\" or \"zenoh\""), "{transport}");
    }
}
