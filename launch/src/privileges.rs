//! The run's privileged settings, decided once by the launcher for all its
//! processes: SCHED_FIFO (`--rt-priority`) and the idle-poll PM QoS request
//! (`--idle-poll`). Each defaults to `auto`: taken where this user may (root,
//! CAP_SYS_NICE or RLIMIT_RTPRIO; write access to /dev/cpu_dma_latency), and
//! where not, the run goes on without it, says so in one line of the summary
//! and gives the reason under `setup.fallbacks`. A flag turns each off.
//!
//! `auto` applies to realtime runs only: lockstep runs as fast as it can, and
//! three SCHED_FIFO processes computing flat out would starve the machine.
//! Over Zenoh `--rt-priority auto` takes no SCHED_FIFO either (its tokio
//! threads would inherit it), and the wait defaults to `block`.

use etcosim_ipc::rt::{self, PollIdle};
use etcosim_runtime::config::Mode;
use etcosim_runtime::flags::{LoopFlags, RtPriority, Toggle};
use std::collections::BTreeMap;

/// What the launcher decided, and holds for the run.
pub struct Privileges {
    /// The loop flags the children get: no `auto` left, `--idle-poll=off`
    /// (the launcher holds the request itself) and the wait resolved.
    pub flags: LoopFlags,
    /// The idle-poll request, held until this is dropped.
    pub idle: Option<PollIdle>,
    /// Why `--idle-poll` given outright was refused (a warning line).
    pub idle_warning: Option<String>,
    /// Per setting asked for as `auto` and not taken (`rt_priority`,
    /// `idle_poll`): why.
    pub fallbacks: BTreeMap<String, String>,
}

/// Decides the privileged settings of a run of `loops` loops with `flags`
/// whose plants tick `wall_rate_hz` times a wall-clock second (the fastest
/// of them), probing what this process may do and taking the idle-poll
/// request.
pub fn take(flags: &LoopFlags, loops: usize, wall_rate_hz: f64) -> Privileges {
    let mut fallbacks = BTreeMap::new();
    let realtime = flags.mode == Mode::Realtime;
    let (rt_priority, why) =
        decide_rt(flags.rt_priority, flags.auto_fifo(), |p| rt::fifo_permitted(p).map_err(|e| e.to_string()));
    if let Some(why) = why {
        fallbacks.insert("rt_priority".to_string(), why);
    }
    let (mut idle, mut idle_warning) = (None, None);
    match flags.idle_poll {
        Toggle::Off => {}
        Toggle::Auto if !realtime => {}
        asked => match PollIdle::hold() {
            Ok(h) => idle = Some(h),
            Err(e) if asked == Toggle::Auto => {
                fallbacks.insert("idle_poll".to_string(), format!("{e}; idle CPUs halt as usual"));
            }
            Err(e) => {
                let w = format!("warning: --idle-poll: {e}");
                eprintln!("{w}");
                idle_warning = Some(w);
            }
        },
    }
    // One polling loop has the cores to itself; N would share them. Above
    // the predictive wait's rate one loop blocks too, all three on one CPU
    // (the children get that pin, as they get the wait, resolved).
    let wait = flags.wait_flag.unwrap_or(if loops > 1 {
        etcosim_ipc::WaitStrategy::Block
    } else {
        flags.wait_at(wall_rate_hz)
    });
    let pin = if loops == 1 && flags.fast_rate(wall_rate_hz) {
        flags.effective_pin_at(wall_rate_hz)
    } else {
        flags.pin.clone()
    };
    // Rehearsals are a message a quiet tick on two channels per loop: N
    // loops share two cores, so a fleet rehearses only when asked.
    let rehearse = if loops > 1 && flags.rehearse == Toggle::Auto { Toggle::Off } else { flags.rehearse };
    let flags = LoopFlags {
        rt_priority,
        idle_poll: Toggle::Off,
        wait_flag: Some(wait),
        pin,
        rehearse,
        ..flags.clone()
    };
    Privileges { flags, idle, idle_warning, fallbacks }
}

/// `--rt-priority` resolved: `auto` becomes its base where `probe` (may
/// this process run SCHED_FIFO at that priority?) says yes, else `off` with
/// the reason; where `auto` takes no SCHED_FIFO at all (lockstep, Zenoh:
/// [`LoopFlags::auto_fifo`]) `auto` is `off`. An explicit base stays as it
/// is (each process asks for it and warns when refused).
fn decide_rt(
    asked: RtPriority,
    auto_fifo: bool,
    probe: impl FnOnce(i32) -> Result<(), String>,
) -> (RtPriority, Option<String>) {
    match asked {
        RtPriority::Auto if !auto_fifo => (RtPriority::Off, None),
        RtPriority::Auto => match probe(RtPriority::AUTO_BASE) {
            Ok(()) => (RtPriority::Base(RtPriority::AUTO_BASE), None),
            Err(e) => (RtPriority::Off, Some(format!("{e}; running with SCHED_OTHER"))),
        },
        other => (other, None),
    }
}

impl Privileges {
    /// The summary's lines for the settings that fell back, one each.
    pub fn fallback_lines(fallbacks: &BTreeMap<String, String>) -> Vec<String> {
        fallbacks
            .iter()
            .map(|(setting, why)| {
                format!(
                    "--{} auto: not taken: {why} (--{0}{1} to not try)",
                    setting.replace('_', "-"),
                    off_form(setting)
                )
            })
            .collect()
    }
}

/// How the flag named by `setting` is turned off.
fn off_form(setting: &str) -> &'static str {
    if setting == "idle_poll" { "=off" } else { " off" }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fleet_rehearses_only_when_asked() {
        let flags = |extra: &[&str]| {
            let mut args = vec!["example1-static", "--rt-priority", "off", "--idle-poll=off"];
            args.extend_from_slice(extra);
            crate::run::RunArgs::from_args(args).unwrap().flags
        };
        assert_eq!(take(&flags(&[]), 1, 1000.0).flags.rehearse, Toggle::Auto);
        assert_eq!(take(&flags(&[]), 3, 1000.0).flags.rehearse, Toggle::Off);
        assert_eq!(take(&flags(&["--rehearse", "on"]), 3, 1000.0).flags.rehearse, Toggle::On);
    }

    #[test]
    fn auto_takes_fifo_where_permitted_and_says_why_not_where_not() {
        assert_eq!(
            decide_rt(RtPriority::Auto, true, |p| if p == 50 { Ok(()) } else { Err("no".into()) }),
            (RtPriority::Base(50), None)
        );
        let (rt, why) = decide_rt(RtPriority::Auto, true, |_| Err("sched_setscheduler failed: EPERM".into()));
        assert_eq!(rt, RtPriority::Off);
        assert_eq!(why.as_deref(), Some("sched_setscheduler failed: EPERM; running with SCHED_OTHER"));
        // Lockstep never asks; an explicit choice is never probed.
        let never = |_| -> Result<(), String> { panic!("probed") };
        assert_eq!(decide_rt(RtPriority::Auto, false, never), (RtPriority::Off, None));
        assert_eq!(decide_rt(RtPriority::Base(7), true, never), (RtPriority::Base(7), None));
        assert_eq!(decide_rt(RtPriority::Off, true, never), (RtPriority::Off, None));
    }

    #[test]
    fn a_fallback_line_names_the_flag_and_how_to_turn_it_off() {
        let mut f = BTreeMap::new();
        f.insert("idle_poll".to_string(), "open /dev/cpu_dma_latency: denied".to_string());
        f.insert("rt_priority".to_string(), "EPERM".to_string());
        assert_eq!(
            Privileges::fallback_lines(&f),
            [
                "--idle-poll auto: not taken: open /dev/cpu_dma_latency: denied (--idle-poll=off to not try)",
                "--rt-priority auto: not taken: EPERM (--rt-priority off to not try)"
            ]
        );
    }
}
