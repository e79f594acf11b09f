//! The payloads the ping-pong benchmarks send, and how each is written and read.
//!
//! A [`Probe`] is a `#[repr(C)]` message with room for the four
//! CLOCK_MONOTONIC stamps of one round trip ([`Stamps`]) and a body:
//!
//! - [`StateSample`] (the plant's real 288-byte message, used by the hop benchmark);
//! - [`State1`], [`State2`], [`State8`]: a state of 1, 2 or 8 floats;
//! - [`Blob64K`]: an opaque 64 KiB payload, written and read whole;
//! - [`Blob64KHeaderOnly`]: the same 64 KiB, of which only the header and
//!   one word are written and read.
//!
//! The sender writes the body *in place* (with iceoryx2 that is the shared-memory
//! sample itself, via `send_with`) and the receiver reads all of it in place
//! (via `receive_with`) and checks a checksum. For the 64 KiB blob this means
//! every one of its 8192 words is written and read on every hop, with every
//! transport: a zero-copy transport saves the copies, not the work on the
//! data, so a benchmark that only touched the payload's header would flatter
//! it. Both views are measured, side by side: [`Blob64KHeaderOnly`] is the
//! transfer alone (a large message handed on unread, say a camera frame a
//! relay forwards), sent with `send_reusing` so no transport clears the
//! 64 KiB first; [`Blob64K`] is the transfer plus the work every real
//! consumer of the data does.

use etcosim_core::wire::StateSample;
use etcosim_ipc::{AnyBitPattern, IpcError, Payload, Sender, ZeroCopySend};

/// The stamps of one round trip, CLOCK_MONOTONIC ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stamps {
    /// Round-trip number (warm-up round trips count too).
    pub seq: u64,
    /// [`FLAG_LAST`] and friends.
    pub flags: u64,
    /// The pinger started writing the ping (t0).
    pub ping_sent_ns: u64,
    /// The echo finished reading the ping (t1).
    pub ping_received_ns: u64,
    /// The echo started writing the pong (t2).
    pub pong_sent_ns: u64,
}

/// Flag: the end of the run; the echo stops.
pub const FLAG_LAST: u64 = 1;
/// Flag: the first measured round trip (the warm-up is over): the echo starts its CPU clock.
pub const FLAG_MEASURE: u64 = 2;

/// A payload of the ping-pong: stamps plus a body that is written and read whole.
pub trait Probe: Payload {
    /// Short name for ids and file names, e.g. `"f8"`, `"64k"`.
    const SLUG: &'static str;
    /// What it is, for tables, e.g. `"state of 8 floats"`.
    const LABEL: &'static str;

    /// The stamps it carries.
    fn stamps(&self) -> Stamps;
    /// Sets the stamps.
    fn set_stamps(&mut self, s: Stamps);
    /// Writes the whole body from `seed`, stores its checksum in the message.
    fn write_body(&mut self, seed: u64);
    /// Reads the whole body; true when it matches the checksum written with it.
    fn check_body(&self) -> bool;

    /// Sends one message through `tx`, written in place by `fill`. The
    /// default is [`Sender::send_with`], which resets the slot to
    /// `Self::default()` before `fill` runs (and before `fill` takes the
    /// send stamp, so the reset is outside the one-way time).
    fn send<S: Sender<Self>>(tx: &mut S, fill: impl FnOnce(&mut Self)) -> Result<usize, IpcError> {
        tx.send_with(fill)
    }
}

/// The header of the benchmark's own probes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
pub struct ProbeHeader {
    /// Round-trip number.
    pub seq: u64,
    /// Flags ([`FLAG_LAST`], [`FLAG_MEASURE`]).
    pub flags: u64,
    /// t0: the ping's send stamp.
    pub ping_sent_ns: u64,
    /// t1: the ping's receive stamp.
    pub ping_received_ns: u64,
    /// t2: the pong's send stamp.
    pub pong_sent_ns: u64,
    /// Checksum of the body as written.
    pub checksum: u64,
}

impl ProbeHeader {
    fn stamps(&self) -> Stamps {
        Stamps {
            seq: self.seq,
            flags: self.flags,
            ping_sent_ns: self.ping_sent_ns,
            ping_received_ns: self.ping_received_ns,
            pong_sent_ns: self.pong_sent_ns,
        }
    }

    fn set_stamps(&mut self, s: Stamps) {
        self.seq = s.seq;
        self.flags = s.flags;
        self.ping_sent_ns = s.ping_sent_ns;
        self.ping_received_ns = s.ping_received_ns;
        self.pong_sent_ns = s.pong_sent_ns;
    }
}

/// Writes `seed`-derived words into `words` and returns their checksum.
#[inline]
fn fill_words(words: &mut [u64], seed: u64) -> u64 {
    let mut sum = 0u64;
    for (i, w) in words.iter_mut().enumerate() {
        let v = seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        *w = v;
        sum = sum.wrapping_add(v);
    }
    sum
}

/// The checksum of `words` as [`fill_words`] computes it.
#[inline]
fn sum_words(words: &[u64]) -> u64 {
    words.iter().fold(0u64, |a, &w| a.wrapping_add(w))
}

macro_rules! float_state {
    ($name:ident, $n:literal, $slug:literal, $label:literal, $type_name:literal) => {
        #[doc = concat!("A state of ", stringify!($n), " float(s) with the probe header.")]
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
        #[type_name($type_name)]
        pub struct $name {
            /// Stamps and checksum.
            pub header: ProbeHeader,
            /// The state.
            pub x: [f64; $n],
        }

        impl Probe for $name {
            const SLUG: &'static str = $slug;
            const LABEL: &'static str = $label;
            fn stamps(&self) -> Stamps {
                self.header.stamps()
            }
            fn set_stamps(&mut self, s: Stamps) {
                self.header.set_stamps(s);
            }
            fn write_body(&mut self, seed: u64) {
                let mut sum = 0u64;
                for (i, x) in self.x.iter_mut().enumerate() {
                    *x = (seed.wrapping_add(i as u64) % 1_000_003) as f64 * 0.5;
                    sum = sum.wrapping_add(x.to_bits());
                }
                self.header.checksum = sum;
            }
            fn check_body(&self) -> bool {
                self.x.iter().fold(0u64, |a, x| a.wrapping_add(x.to_bits())) == self.header.checksum
            }
        }
    };
}

float_state!(State1, 1, "f1", "state of 1 float", "etcosim-bench::State1/1");
float_state!(State2, 2, "f2", "state of 2 floats", "etcosim-bench::State2/1");
float_state!(State8, 8, "f8", "state of 8 floats", "etcosim-bench::State8/1");

/// Words in the 64 KiB blob.
pub const BLOB_WORDS: usize = 65536 / 8;

/// An opaque 64 KiB payload with the probe header.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("etcosim-bench::Blob64K/1")]
pub struct Blob64K {
    /// Stamps and checksum.
    pub header: ProbeHeader,
    /// 64 KiB of data, written and read whole on every hop.
    pub words: [u64; BLOB_WORDS],
}

impl Default for Blob64K {
    fn default() -> Self {
        Blob64K { header: ProbeHeader::default(), words: [0; BLOB_WORDS] }
    }
}

impl Probe for Blob64K {
    const SLUG: &'static str = "64k";
    const LABEL: &'static str = "opaque 64 KiB";
    fn stamps(&self) -> Stamps {
        self.header.stamps()
    }
    fn set_stamps(&mut self, s: Stamps) {
        self.header.set_stamps(s);
    }
    fn write_body(&mut self, seed: u64) {
        self.header.checksum = fill_words(&mut self.words, seed);
    }
    fn check_body(&self) -> bool {
        sum_words(&self.words) == self.header.checksum
    }
}

/// The 64 KiB blob of [`Blob64K`], handed on unread: the sender writes the
/// header and the first word, the receiver reads them back, and the other
/// 8191 words are never touched (they keep whatever the slot held). Sent with
/// [`Sender::send_reusing`], so iceoryx2 loans the sample as it is and the
/// Unix socket resends its staging buffer: what remains is each transport's
/// own cost of moving 64 KiB (none for zero copy, two copies through the
/// kernel for a socket, one into and one out of a crossbeam channel).
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("etcosim-bench::Blob64KHeaderOnly/1")]
pub struct Blob64KHeaderOnly {
    /// Stamps and checksum.
    pub header: ProbeHeader,
    /// 64 KiB of data; only the first word is written and read.
    pub words: [u64; BLOB_WORDS],
}

impl Default for Blob64KHeaderOnly {
    fn default() -> Self {
        Blob64KHeaderOnly { header: ProbeHeader::default(), words: [0; BLOB_WORDS] }
    }
}

// SAFETY: integers only; every bit pattern is a valid `Blob64KHeaderOnly`.
unsafe impl AnyBitPattern for Blob64KHeaderOnly {}

/// Odd multiplier that ties the header-only blob's checksum to its first word.
const HEADER_ONLY_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

impl Probe for Blob64KHeaderOnly {
    const SLUG: &'static str = "64k-header";
    const LABEL: &'static str = "opaque 64 KiB, header only";
    fn stamps(&self) -> Stamps {
        self.header.stamps()
    }
    fn set_stamps(&mut self, s: Stamps) {
        self.header.set_stamps(s);
    }
    fn write_body(&mut self, seed: u64) {
        self.words[0] = seed;
        self.header.checksum = seed.wrapping_mul(HEADER_ONLY_MIX);
    }
    fn check_body(&self) -> bool {
        self.words[0].wrapping_mul(HEADER_ONLY_MIX) == self.header.checksum
    }
    fn send<S: Sender<Self>>(tx: &mut S, fill: impl FnOnce(&mut Self)) -> Result<usize, IpcError> {
        tx.send_reusing(fill)
    }
}

/// The loop's real state message: `header.seq`/`flags` and the hop stamps
/// carry the probe stamps (t0 in `state_sent_ns`, t1 in `state_received_ns`,
/// t2 in `control_sent_ns`); the body is `x`, its checksum `applied_event`.
impl Probe for StateSample {
    const SLUG: &'static str = "state";
    const LABEL: &'static str = "StateSample";
    fn stamps(&self) -> Stamps {
        Stamps {
            seq: self.header.seq,
            flags: self.header.flags as u64,
            ping_sent_ns: self.stamps.state_sent_ns,
            ping_received_ns: self.stamps.state_received_ns,
            pong_sent_ns: self.stamps.control_sent_ns,
        }
    }
    fn set_stamps(&mut self, s: Stamps) {
        self.header.seq = s.seq;
        self.header.tick = s.seq;
        self.header.flags = s.flags as u32;
        self.stamps.state_sent_ns = s.ping_sent_ns;
        self.stamps.state_received_ns = s.ping_received_ns;
        self.stamps.control_sent_ns = s.pong_sent_ns;
    }
    fn write_body(&mut self, seed: u64) {
        self.n = self.x.len() as u32;
        let mut sum = 0u64;
        for (i, x) in self.x.iter_mut().enumerate() {
            *x = (seed.wrapping_add(i as u64) % 1_000_003) as f64 * 0.25;
            sum = sum.wrapping_add(x.to_bits());
        }
        self.applied_event = sum;
    }
    fn check_body(&self) -> bool {
        self.x.iter().fold(0u64, |a, x| a.wrapping_add(x.to_bits())) == self.applied_event
    }
}

/// Which payload a ping-pong carries (the `--payload` of the echo child).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
pub enum PayloadKind {
    /// [`StateSample`].
    State,
    /// [`State1`].
    F1,
    /// [`State2`].
    F2,
    /// [`State8`].
    F8,
    /// [`Blob64K`].
    #[value(name = "64k")]
    Blob64K,
    /// [`Blob64KHeaderOnly`].
    #[value(name = "64k-header")]
    Blob64KHeaderOnly,
}

impl PayloadKind {
    /// The payloads of the payload-scaling benchmark, smallest first.
    pub const SCALING: [PayloadKind; 5] = [
        PayloadKind::F1,
        PayloadKind::F2,
        PayloadKind::F8,
        PayloadKind::Blob64K,
        PayloadKind::Blob64KHeaderOnly,
    ];

    /// Short name (the `--payload` value).
    pub fn slug(self) -> &'static str {
        match self {
            PayloadKind::State => StateSample::SLUG,
            PayloadKind::F1 => State1::SLUG,
            PayloadKind::F2 => State2::SLUG,
            PayloadKind::F8 => State8::SLUG,
            PayloadKind::Blob64K => Blob64K::SLUG,
            PayloadKind::Blob64KHeaderOnly => Blob64KHeaderOnly::SLUG,
        }
    }

    /// What it is, for tables.
    pub fn label(self) -> &'static str {
        match self {
            PayloadKind::State => StateSample::LABEL,
            PayloadKind::F1 => State1::LABEL,
            PayloadKind::F2 => State2::LABEL,
            PayloadKind::F8 => State8::LABEL,
            PayloadKind::Blob64K => Blob64K::LABEL,
            PayloadKind::Blob64KHeaderOnly => Blob64KHeaderOnly::LABEL,
        }
    }

    /// Size of the whole message in bytes (stamps included).
    pub fn bytes(self) -> usize {
        match self {
            PayloadKind::State => std::mem::size_of::<StateSample>(),
            PayloadKind::F1 => std::mem::size_of::<State1>(),
            PayloadKind::F2 => std::mem::size_of::<State2>(),
            PayloadKind::F8 => std::mem::size_of::<State8>(),
            PayloadKind::Blob64K => std::mem::size_of::<Blob64K>(),
            PayloadKind::Blob64KHeaderOnly => std::mem::size_of::<Blob64KHeaderOnly>(),
        }
    }
}

/// Calls `$body` with the payload type of `$kind` bound to the type alias `$p`.
#[macro_export]
macro_rules! with_payload {
    ($kind:expr, $p:ident => $body:expr) => {
        match $kind {
            $crate::probe::PayloadKind::State => {
                type $p = etcosim_core::wire::StateSample;
                $body
            }
            $crate::probe::PayloadKind::F1 => {
                type $p = $crate::probe::State1;
                $body
            }
            $crate::probe::PayloadKind::F2 => {
                type $p = $crate::probe::State2;
                $body
            }
            $crate::probe::PayloadKind::F8 => {
                type $p = $crate::probe::State8;
                $body
            }
            $crate::probe::PayloadKind::Blob64K => {
                type $p = $crate::probe::Blob64K;
                $body
            }
            $crate::probe::PayloadKind::Blob64KHeaderOnly => {
                type $p = $crate::probe::Blob64KHeaderOnly;
                $body
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<P: Probe>() {
        let mut p = P::default();
        let s = Stamps { seq: 7, flags: FLAG_MEASURE, ping_sent_ns: 1, ping_received_ns: 2, pong_sent_ns: 3 };
        p.set_stamps(s);
        p.write_body(42);
        assert_eq!(p.stamps(), s, "{}", P::LABEL);
        assert!(p.check_body(), "{}", P::LABEL);
    }

    #[test]
    fn every_probe_keeps_its_stamps_and_checksum() {
        round_trip::<StateSample>();
        round_trip::<State1>();
        round_trip::<State2>();
        round_trip::<State8>();
        round_trip::<Blob64K>();
        round_trip::<Blob64KHeaderOnly>();
    }

    #[test]
    fn a_corrupted_blob_is_noticed() {
        let mut b = Blob64K::default();
        b.write_body(3);
        b.words[BLOB_WORDS - 1] ^= 1;
        assert!(!b.check_body());
    }

    #[test]
    fn a_header_only_blob_checks_its_first_word() {
        let mut b = Blob64KHeaderOnly::default();
        b.write_body(3);
        assert!(b.check_body());
        b.words[0] ^= 1;
        assert!(!b.check_body());
    }

    #[test]
    fn sizes_are_what_the_tables_say() {
        assert_eq!(PayloadKind::Blob64K.bytes(), 65536 + 48);
        assert_eq!(PayloadKind::Blob64KHeaderOnly.bytes(), 65536 + 48);
        assert_eq!(PayloadKind::F1.bytes(), 48 + 8);
        assert_eq!(PayloadKind::F8.bytes(), 48 + 64);
        assert_eq!(PayloadKind::State.bytes(), std::mem::size_of::<StateSample>());
    }
}
