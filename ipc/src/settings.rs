//! Every service setting, in one place.
//!
//! iceoryx2 requires that all processes opening a service ask for compatible
//! settings: what the creator chose is fixed, and what an opener asks for is
//! checked as a minimum (buffer size, number of ports, nodes) or for equality
//! (overflow behaviour, event ids). A mismatch fails with an error such as
//! `DoesNotSupportRequestedMinBufferSize`. So every process takes its
//! settings from [`channel_settings`] and nowhere else; the iceoryx2 transport
//! applies *every* field (also those equal to iceoryx2's defaults) so that a
//! changed default in a future iceoryx2 or a config file cannot make two
//! processes disagree.
//!
//! The baselines use the same numbers: the Unix-socket and in-process
//! transports size their queues with [`ChannelSettings::buffer`] and drop the
//! oldest message when a queue is full, as iceoryx2 does with safe overflow.
//!
//! Buffer sizes: a receiver that is late by a few milliseconds must lose
//! nothing. At 1 kHz, 256 slots are 256 ms of state samples (25.6 ms at
//! 10 kHz). Should a receiver fall further behind, safe overflow replaces the
//! oldest sample, and the loss shows up as a gap in the messages' sequence
//! numbers, which the receiving process counts and reports; nothing here
//! hides it.

use crate::names::Channel;

/// The settings of one channel (a publish-subscribe service and its paired event service).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSettings {
    /// Messages a receiver can hold before the oldest is overwritten, e.g. `256`.
    pub buffer: usize,
    /// Messages a late-joining subscriber gets on connecting, e.g. `0` (none: the
    /// start-up handshake waits for every receiver before the first tick).
    pub history: usize,
    /// When a receiver's buffer is full, overwrite its oldest message (`true`)
    /// instead of blocking or failing the sender. Must be `true` for a
    /// real-time sender: the plant never waits on a slow detector.
    pub safe_overflow: bool,
    /// Publishers of one service, e.g. `2` (one, plus a restarted one while the
    /// dead predecessor has not yet been cleaned up).
    pub max_publishers: usize,
    /// Subscribers of one service, e.g. `4` (the loop needs one; spare ones for
    /// monitors and restarts).
    pub max_subscribers: usize,
    /// Nodes that may open the service, e.g. `8`.
    pub max_nodes: usize,
    /// Samples a subscriber may hold at once, e.g. `2` (the transport holds one at a time).
    pub max_borrowed: usize,
    /// Samples a publisher may have loaned at once, e.g. `2`.
    pub max_loaned: usize,
    /// Notifiers of the paired event service, e.g. `2` (one per publisher).
    pub max_notifiers: usize,
    /// Listeners of the paired event service, e.g. `4` (one per subscriber).
    pub max_listeners: usize,
    /// Nodes that may open the event service, e.g. `8`.
    pub event_max_nodes: usize,
    /// Largest event id of the event service, e.g. `16` (only id 0 is used: "data sent").
    pub event_id_max: usize,
}

/// Settings shared by the loop channels; only the buffer differs for other channels.
const LOOP_CHANNEL: ChannelSettings = ChannelSettings {
    buffer: 256,
    history: 0,
    safe_overflow: true,
    max_publishers: 2,
    max_subscribers: 4,
    max_nodes: 8,
    max_borrowed: 2,
    max_loaned: 2,
    max_notifiers: 2,
    max_listeners: 4,
    event_max_nodes: 8,
    event_id_max: 16,
};

/// Buffer of channels other than the four loop channels (benchmarks): their
/// payloads can be large (64 KiB), and a ping-pong has one message in flight.
pub const OTHER_CHANNEL_BUFFER: usize = 16;

/// THE function that holds every service setting; all processes and all
/// transports take their settings from here.
///
/// The loop channels ([`Channel`]) get 256-message buffers, except the
/// state channel, which gets [`STATE_CHANNEL_BUFFER`]; any other channel
/// name (benchmarks) gets [`OTHER_CHANNEL_BUFFER`].
pub fn channel_settings(channel: &str) -> ChannelSettings {
    if channel == Channel::State.name() {
        ChannelSettings { buffer: STATE_CHANNEL_BUFFER, ..LOOP_CHANNEL }
    } else if Channel::ALL.iter().any(|c| c.name() == channel) {
        LOOP_CHANNEL
    } else {
        ChannelSettings { buffer: OTHER_CHANNEL_BUFFER, ..LOOP_CHANNEL }
    }
}

/// Buffer of the state channel: after a host stall the plant catches up with
/// back-to-back ticks, and on a shared core the detector may not run until
/// the burst is over. 4096 samples hold a 200 ms stall at 20 kHz (measured:
/// a 99 ms stall at 20 kHz overflowed 256 slots by 3582 samples); 1.2 MB of
/// shared memory per subscriber.
pub const STATE_CHANNEL_BUFFER: usize = 4096;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_channels_buffer_a_quarter_second_at_1khz() {
        for c in Channel::ALL {
            let s = channel_settings(c.name());
            assert!(s.buffer >= 256, "{c}: {s:?}");
            assert!(s.safe_overflow);
            assert!(s.max_notifiers >= s.max_publishers && s.max_listeners >= s.max_subscribers);
        }
        assert_eq!(channel_settings("ping").buffer, OTHER_CHANNEL_BUFFER);
        assert_eq!(channel_settings("state").buffer, STATE_CHANNEL_BUFFER);
    }
}
