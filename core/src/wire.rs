//! The `#[repr(C)]` messages exchanged by the three processes.
//!
//! Messages are fixed-size and pointer-free (so iceoryx2 can hand them over
//! zero-copy): vectors are arrays of the maximum dimension with a length
//! field. Every message carries the run id (a hash of the run-id string, so a
//! stray process of another run is noticed), a per-channel sequence number
//! (so every loss is visible), the tick and simulated time, and the
//! CLOCK_MONOTONIC stamps of every hop it has passed ([`HopStamps`]), so any
//! process can compute any hop's latency.
//!
//! Direction is in the name: [`StateSample`] plant → detector (every tick),
//! [`EventSample`] detector → controller (each event), [`ControlUpdate`]
//! controller → plant, and in lockstep mode [`Verdict`] detector → plant
//! (every tick, event or not, so the plant knows when to go on).

use crate::{MAX_DIST, MAX_INPUT, MAX_OUTPUT, MAX_STATE};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Header flag: the end-of-run marker, sent after the last data message; the
/// receiver forwards it down the loop and stops. Not counted as data.
pub const FLAG_LAST: u32 = 1;
/// Header flag (on a [`Verdict`]): the detector fired on this tick.
pub const FLAG_EVENT: u32 = 2;
/// Header flag: a greeting sent once a sender sees its receiver connected
/// (the start-up handshake; also sent again by a restarted process). Not a
/// data message: it carries no sequence number and is not counted.
pub const FLAG_HELLO: u32 = 4;
/// Header flag: a rehearsal (`--rehearse`), sent by the detector on a quiet
/// tick and answered by the controller, so that the next real event finds
/// the code and memory of the event path warm in every process. Not a data
/// message: no sequence number, not counted, not recorded, not applied.
pub const FLAG_REHEARSAL: u32 = 8;

/// Fields every message starts with.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
pub struct Header {
    /// Hash of the run id ([`run_id_hash`]).
    pub run_id: u64,
    /// Sequence number on this channel, from 0, no gaps.
    pub seq: u64,
    /// Plant tick the message refers to.
    pub tick: u64,
    /// Simulated time of that tick in s.
    pub t: f64,
    /// [`FLAG_LAST`], [`FLAG_EVENT`], [`FLAG_HELLO`], [`FLAG_REHEARSAL`].
    pub flags: u32,
    /// Restart count of the sending process: sequence numbers start again at
    /// 0 in each incarnation, so a receiver tracks them per incarnation.
    pub incarnation: u32,
}

/// CLOCK_MONOTONIC nanosecond stamps of each hop (0 = not passed yet).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
pub struct HopStamps {
    /// Plant published the state sample.
    pub state_sent_ns: u64,
    /// Detector received it.
    pub state_received_ns: u64,
    /// Detector published the event.
    pub event_sent_ns: u64,
    /// Controller received it.
    pub event_received_ns: u64,
    /// Controller published the control update.
    pub control_sent_ns: u64,
    /// Plant received it.
    pub control_received_ns: u64,
}

/// When the sender of a message had its input in hand and when it had
/// computed its answer (CLOCK_MONOTONIC ns; 0 = not stamped). With the
/// message's publish stamp in [`HopStamps`] and the receiver's own wake and
/// read stamps they split a hop into stages (the run's
/// `latency_breakdown_ns`). For the plant, "read" is the start of the tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
pub struct StageStamps {
    /// The sender had its input (the message it answers, or the tick) in hand.
    pub read_ns: u64,
    /// The sender had computed what it publishes; the publish starts.
    pub computed_ns: u64,
}

/// Plant → detector, every tick: the state and what the plant knows of the tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("etcosim::StateSample/2")]
pub struct StateSample {
    /// Header (`seq` counts state samples).
    pub header: Header,
    /// State dimension `n`.
    pub n: u32,
    /// Input dimension `m`.
    pub m: u32,
    /// Disturbance dimension `q`.
    pub q: u32,
    /// Output dimension `p`.
    pub p: u32,
    /// `x(t_k)`.
    pub x: [f64; MAX_STATE],
    /// `z(t_k)`.
    pub z: [f64; MAX_OUTPUT],
    /// `w(t_k)`.
    pub w: [f64; MAX_DIST],
    /// Input held going into the tick.
    pub u: [f64; MAX_INPUT],
    /// Event index of the control update the plant is holding (`u64::MAX`: none
    /// yet). A restarted detector continues the event count from it.
    pub applied_event: u64,
    /// Hop stamps (only `state_sent_ns` is set).
    pub stamps: HopStamps,
    /// The sender's stage stamps.
    pub stage: StageStamps,
}

/// Detector → controller, at each event `i`: the sampled state `x(t_i)`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("etcosim::EventSample/2")]
pub struct EventSample {
    /// Header (`seq` counts events; `tick`, `t` are the triggering sample's).
    pub header: Header,
    /// Event index `i`.
    pub event_index: u64,
    /// Sequence number of the state sample that triggered it.
    pub state_seq: u64,
    /// State dimension `n`.
    pub n: u32,
    /// Padding.
    pub reserved: u32,
    /// `x(t_i)`.
    pub x: [f64; MAX_STATE],
    /// Hop stamps up to `event_sent_ns`.
    pub stamps: HopStamps,
    /// The sender's stage stamps.
    pub stage: StageStamps,
}

/// Controller → plant: `u = k(x(t_i))` for event `i`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("etcosim::ControlUpdate/2")]
pub struct ControlUpdate {
    /// Header (`seq` counts control updates; `tick`, `t` of the triggering sample).
    pub header: Header,
    /// Event index `i` this update answers.
    pub event_index: u64,
    /// Sequence number of the state sample that triggered it.
    pub state_seq: u64,
    /// Input dimension `m`.
    pub m: u32,
    /// Incarnation of the detector that raised the event (event indices
    /// start again at 0 when a detector is restarted).
    pub detector_incarnation: u32,
    /// `u`.
    pub u: [f64; MAX_INPUT],
    /// Hop stamps up to `control_sent_ns`.
    pub stamps: HopStamps,
    /// The sender's stage stamps.
    pub stage: StageStamps,
}

/// Detector → plant, lockstep only: the verdict on one state sample.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("etcosim::Verdict/1")]
pub struct Verdict {
    /// Header (`seq` counts verdicts; `flags` has [`FLAG_EVENT`] on an event).
    pub header: Header,
    /// Sequence number of the state sample judged.
    pub state_seq: u64,
    /// Event index when it is an event.
    pub event_index: u64,
}

/// Access to the header every message starts with.
pub trait Message {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutably.
    fn header_mut(&mut self) -> &mut Header;
    /// Whether this is a data message (not a hello, a rehearsal or an
    /// end-of-run marker).
    fn is_data(&self) -> bool {
        self.header().flags & (FLAG_HELLO | FLAG_LAST | FLAG_REHEARSAL) == 0
    }
}

macro_rules! impl_message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    )*};
}
impl_message!(StateSample, EventSample, ControlUpdate, Verdict);

/// A stable 64-bit hash (FNV-1a) of a run-id string, carried in every header.
pub fn run_id_hash(run_id: &str) -> u64 {
    fnv1a(run_id.as_bytes())
}

/// The 64-bit FNV-1a hash of `bytes`: stable across builds and processes
/// (run ids here, payload type names in the Unix-socket hello).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3))
}

/// Copies the first `n` entries of `src` into a zeroed array.
pub fn pack<const N: usize>(src: &[f64], n: usize) -> [f64; N] {
    let mut out = [0.0; N];
    let n = n.min(N).min(src.len());
    out[..n].copy_from_slice(&src[..n]);
    out
}

/// The inverse of [`pack`]: the first `n` entries of `src` (at most `N`) as a
/// vector, the rest zero. `n` is the length field of the message.
pub fn unpack<const N: usize>(src: &[f64; N], n: u32) -> nalgebra::SVector<f64, N> {
    let n = (n as usize).min(N);
    let mut out = nalgebra::SVector::<f64, N>::zeros();
    out.as_mut_slice()[..n].copy_from_slice(&src[..n]);
    out
}

fn assert_zero_copy<T: ZeroCopySend>() {}

/// Compile-time proof that every message can be sent zero-copy.
#[allow(dead_code)]
fn messages_are_zero_copy() {
    assert_zero_copy::<StateSample>();
    assert_zero_copy::<EventSample>();
    assert_zero_copy::<ControlUpdate>();
    assert_zero_copy::<Verdict>();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_have_no_implicit_padding() {
        // Sizes are sums of their fields: any implicit padding would change them.
        assert_eq!(std::mem::size_of::<Header>(), 8 * 4 + 4 * 2);
        assert_eq!(std::mem::size_of::<HopStamps>(), 6 * 8);
        assert_eq!(
            std::mem::size_of::<StateSample>(),
            40 + 16 + 8 * (MAX_STATE + MAX_OUTPUT + MAX_DIST + MAX_INPUT) + 8 + 48 + 16
        );
        assert_eq!(std::mem::size_of::<EventSample>(), 40 + 16 + 8 + 8 * MAX_STATE + 48 + 16);
        assert_eq!(std::mem::size_of::<ControlUpdate>(), 40 + 16 + 8 + 8 * MAX_INPUT + 48 + 16);
        assert_eq!(std::mem::size_of::<Verdict>(), 40 + 16);
    }

    #[test]
    fn fnv1a_keeps_the_published_values() {
        // The FNV reference test vectors for 64-bit FNV-1a.
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
        // Headers written before the two hashes became one carry this value.
        assert_eq!(run_id_hash("run-1"), 0x7a18_676a_3393_1f5c);
    }

    #[test]
    fn run_ids_hash_apart() {
        assert_ne!(run_id_hash("a"), run_id_hash("b"));
        assert_eq!(run_id_hash("run-1"), run_id_hash("run-1"));
    }

    #[test]
    fn pack_pads_with_zeros() {
        let a: [f64; 4] = pack(&[1.0, 2.0, 3.0], 2);
        assert_eq!(a, [1.0, 2.0, 0.0, 0.0]);
    }

    #[test]
    fn unpack_reads_back_what_pack_wrote_and_no_more() {
        let a: [f64; 4] = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(unpack(&a, 2).as_slice(), &[1.0, 2.0, 0.0, 0.0]);
        assert_eq!(unpack(&a, 9).as_slice(), &a, "a length beyond the array is clamped");
        let x = crate::State::from_fn(|i, _| i as f64 + 0.5);
        let packed: [f64; crate::MAX_STATE] = pack(x.as_slice(), 3);
        assert_eq!(unpack(&packed, 3).as_slice()[..3], x.as_slice()[..3]);
    }
}
