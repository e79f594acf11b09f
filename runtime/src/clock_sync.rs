//! Clock offsets between hosts (issue 16 item 4), NTP style.
//!
//! A hop's latency is `received − sent`, the two stamps read on two
//! processes' CLOCK_MONOTONIC. On one host that is one clock. Across hosts
//! each kernel's CLOCK_MONOTONIC counts from its own boot, so the receiver
//! of each hop times a few round trips to its sender's clock at start-up
//! ([`etcosim_ipc::Transport::probe_clock`]): a probe leaves at `s`, the
//! peer reads its clock `p`, the answer is back at `r`. If the peer read its
//! clock halfway, its clock is ahead of ours by `p − (s + r)/2`; whatever
//! it really was, the truth lies within `±(r − s)/2` of that. The probe
//! with the shortest round trip gives the estimate and the smallest such
//! bound: `offset = p − (s + r)/2` and `uncertainty = (r − s)/2` of that
//! probe (NTP's choice of the best sample).
//!
//! One clock or two: the peers' clocks count as **shared** when the peer
//! reports the same kernel boot id *and* the measured offset lies within
//! its uncertainty (on one clock it always does: the peer's reading falls
//! between our two). A shared hop is not corrected (an estimate would only
//! add its own noise); any other hop's receiver adds the offset to its own
//! instants before it records the hop and its stages, so the report's
//! per-hop figures are one-way latencies corrected by the estimate, good to
//! its uncertainty. A one-way latency shorter than the estimate's error
//! would come out below zero; it is taken as 0 ([`on_sender_clock`]), so a
//! corrected hop still counts every message. The loop latency needs
//! nothing: it is measured on the plant's clock alone.

use crate::config::Role;
use crate::part::ClockFigures;
use etcosim_ipc::Transport;
use etcosim_ipc::clock::ClockProbe;
use std::time::Duration;

/// Round trips timed per peer.
pub const ROUND_TRIPS: usize = 8;

/// The longest a single probe waits for its answer.
const PROBE_TIMEOUT: Duration = Duration::from_secs(1);

/// The role whose messages arrive at `role` (the sender of the hop that ends there).
pub const fn sender_to(role: Role) -> Role {
    match role {
        Role::Plant => Role::Controller,
        Role::Detector => Role::Plant,
        Role::Controller => Role::Detector,
    }
}

/// Times [`ROUND_TRIPS`] round trips to `peer`'s clock and estimates the
/// offset; `None` when the transport has one host's clock only, or the
/// peer never answered.
pub fn measure<T: Transport>(transport: &T, peer: Role, timeout: Duration) -> Option<ClockFigures> {
    let timeout = timeout.min(PROBE_TIMEOUT);
    let probes: Vec<ClockProbe> =
        (0..ROUND_TRIPS).map_while(|_| transport.probe_clock(peer.name(), timeout)).collect();
    let figures = estimate(peer, &probes, &etcosim_ipc::clock::boot_id());
    if let Some(f) = &figures {
        tracing::info!(
            peer = peer.name(),
            offset_ns = f.offset_ns,
            uncertainty_ns = f.uncertainty_ns,
            corrected = f.corrected,
            "clock offset"
        );
    }
    figures
}

/// The best-round-trip estimate from `probes` (see the module docs); `None` without any.
pub fn estimate(peer: Role, probes: &[ClockProbe], own_boot: &str) -> Option<ClockFigures> {
    let best =
        probes.iter().filter(|p| p.received_ns >= p.sent_ns).min_by_key(|p| p.received_ns - p.sent_ns)?;
    let round_trip = best.received_ns - best.sent_ns;
    let midpoint = best.sent_ns as i128 + round_trip as i128 / 2;
    let offset_ns = (best.peer_ns as i128 - midpoint).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
    let uncertainty_ns = round_trip.div_ceil(2);
    let same_boot = !own_boot.is_empty() && probes.iter().all(|p| p.boot_id == own_boot);
    let shared = same_boot && offset_ns.unsigned_abs() <= uncertainty_ns;
    Some(ClockFigures {
        peer: peer.name().to_string(),
        offset_ns,
        uncertainty_ns,
        best_round_trip_ns: round_trip,
        round_trips: probes.len() as u32,
        same_boot,
        corrected: !shared,
    })
}

/// What the receiver adds to its own instants to put them on the sender's
/// clock: the offset for a corrected hop, 0 for a shared clock or none measured.
pub fn shift_ns(figures: Option<&ClockFigures>) -> i64 {
    figures.filter(|f| f.corrected).map_or(0, |f| f.offset_ns)
}

/// `t` moved by `shift` ns (saturating at the ends of the clock).
#[inline]
pub fn shifted(t: u64, shift: i64) -> u64 {
    if t == 0 { 0 } else { t.saturating_add_signed(shift) }
}

/// The receive instant `recv` of a message sent at `sent` (the sender's
/// clock), put on the sender's clock by `shift`. On a corrected hop a
/// one-way latency shorter than the estimate's error comes out below zero;
/// it is taken as 0 (the instant is at least `sent`), so the hop's figures
/// still count every message, each within the uncertainty of the truth.
/// A shared clock (`shift` 0) is left as read.
#[inline]
pub fn on_sender_clock(recv: u64, sent: u64, shift: i64) -> u64 {
    if shift == 0 { recv } else { shifted(recv, shift).max(sent) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn probe(sent_ns: u64, peer_ns: u64, received_ns: u64, boot: &str) -> ClockProbe {
        ClockProbe { sent_ns, peer_ns, received_ns, boot_id: boot.into() }
    }

    #[test]
    fn the_shortest_round_trip_gives_the_offset_and_half_of_it_the_uncertainty() {
        // The peer's clock is 5 ms ahead; the answers took 40, 10 and 100 µs.
        let ahead = 5_000_000;
        let probes = [
            probe(1_000_000, 1_030_000 + ahead, 1_040_000, "b"),
            probe(2_000_000, 2_004_000 + ahead, 2_010_000, "b"),
            probe(3_000_000, 3_020_000 + ahead, 3_100_000, "b"),
        ];
        let f = estimate(Role::Plant, &probes, "a").unwrap();
        assert_eq!((f.best_round_trip_ns, f.uncertainty_ns, f.round_trips), (10_000, 5_000, 3));
        assert!((f.offset_ns - ahead as i64).unsigned_abs() <= f.uncertainty_ns, "{f:?}");
        assert_eq!(f.offset_ns, ahead as i64 - 1_000, "read 1 µs before the midpoint");
        assert!(!f.same_boot && f.corrected);
        assert_eq!(shift_ns(Some(&f)), f.offset_ns);
        assert_eq!(f.peer, "plant");
    }

    #[test]
    fn one_kernel_with_the_offset_inside_its_uncertainty_is_a_shared_clock() {
        let probes = [probe(1_000, 1_700, 2_000, "k"), probe(5_000, 5_400, 6_000, "k")];
        let f = estimate(Role::Detector, &probes, "k").unwrap();
        assert!(f.same_boot && !f.corrected, "{f:?}");
        assert_eq!(shift_ns(Some(&f)), 0);
        // The same kernel, but a clock shifted far beyond the round trip (a
        // time namespace): corrected.
        let shifted_ns = [probe(1_000, 9_001_700, 2_000, "k")];
        let f = estimate(Role::Detector, &shifted_ns, "k").unwrap();
        assert!(f.same_boot && f.corrected && f.offset_ns > 8_000_000, "{f:?}");
        assert!(estimate(Role::Detector, &[], "k").is_none());
        assert_eq!(shift_ns(None), 0);
        assert!(estimate(Role::Detector, &[probe(1, 1, 1, "")], "").is_some_and(|f| !f.same_boot));
    }

    #[test]
    fn a_corrected_latency_below_zero_counts_as_zero_and_a_shared_one_is_left_alone() {
        // Sent at 1 000 on the sender's clock, read at 5 000 on ours, which is
        // 4 100 ahead as estimated: −100 ns one way, inside the error.
        assert_eq!(on_sender_clock(5_000, 1_000, -4_100), 1_000);
        assert_eq!(on_sender_clock(5_000, 1_000, -3_000), 2_000);
        assert_eq!(on_sender_clock(900, 1_000, 0), 900, "one clock: as read");
    }

    #[test]
    fn shifting_keeps_a_missing_stamp_missing() {
        assert_eq!(shifted(0, 5), 0);
        assert_eq!(shifted(10, -4), 6);
        assert_eq!(shifted(3, -4), 0);
        assert_eq!(sender_to(Role::Plant), Role::Controller);
    }
}
