//! The in-process baseline: crossbeam channels between threads.
//!
//! A [`LocalTransport`] is a hub of named channels; clone it into each
//! thread (clones share the hub), as the processes would each open the
//! iceoryx2 services. Each receiver owns a bounded crossbeam channel of
//! [`crate::settings::channel_settings`]`(channel).buffer` messages; a
//! sender copies each message into every receiver's channel, and when one
//! is full it evicts that receiver's *oldest* message first (the sender
//! keeps a receiving handle for exactly this), which is iceoryx2's safe
//! overflow. A message sent while no receiver exists is dropped.
//!
//! Waiting uses crossbeam's own blocking receive (thread parking with a
//! nanosecond timeout). It cannot watch the shutdown eventfd, so it blocks
//! in slices of at most [`LOCAL_BLOCK_SLICE_NS`] and checks the flag
//! between them.

use std::any::Any;
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use crossbeam_channel as cb;

use super::{Payload, Receiver, Sender, Transport, TransportKind, describe_type};
use crate::error::IpcError;
use crate::names::{RunId, service_name};
use crate::settings::channel_settings;

const KIND: TransportKind = TransportKind::InProcess;

/// Longest single block of a local receiver (20 ms), so that a shutdown
/// request is noticed within that time.
pub const LOCAL_BLOCK_SLICE_NS: u64 = 20_000_000;

/// Channels of one run, shared by the clones of a [`LocalTransport`].
#[derive(Default)]
struct Hub {
    channels: Mutex<HashMap<String, Arc<dyn Any + Send + Sync>>>,
}

/// One receiver's queue, as the senders see it.
struct Slot<T> {
    id: u64,
    tx: cb::Sender<T>,
    /// Lets a sender evict the oldest message of a full queue.
    evict: cb::Receiver<T>,
}

/// A channel carrying `T`.
struct LocalChannel<T> {
    capacity: usize,
    slots: Mutex<Vec<Slot<T>>>,
    senders: AtomicUsize,
    next_id: AtomicU64,
}

impl<T> LocalChannel<T> {
    fn slots(&self) -> MutexGuard<'_, Vec<Slot<T>>> {
        // A panic while holding the lock leaves the Vec consistent (pushes and removes only).
        self.slots.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// In-process transport: one hub per run, cloned into each thread.
#[derive(Clone)]
pub struct LocalTransport {
    run_id: RunId,
    hub: Arc<Hub>,
}

impl std::fmt::Debug for LocalTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalTransport").field("run_id", &self.run_id).finish_non_exhaustive()
    }
}

impl LocalTransport {
    /// A new, empty hub for `run_id`.
    pub fn new(run_id: &RunId) -> Self {
        Self { run_id: run_id.clone(), hub: Arc::new(Hub::default()) }
    }

    fn channel<T: Payload>(&self, channel: &str) -> Result<(String, Arc<LocalChannel<T>>), IpcError> {
        let endpoint = service_name(&self.run_id, channel)?;
        let mut map = self.hub.channels.lock().unwrap_or_else(|p| p.into_inner());
        let entry = map.entry(endpoint.clone()).or_insert_with(|| {
            Arc::new(LocalChannel::<T> {
                capacity: channel_settings(channel).buffer,
                slots: Mutex::new(Vec::new()),
                senders: AtomicUsize::new(0),
                next_id: AtomicU64::new(0),
            })
        });
        match entry.clone().downcast::<LocalChannel<T>>() {
            Ok(ch) => Ok((endpoint, ch)),
            Err(_) => Err(IpcError::IncompatibleType {
                transport: KIND,
                endpoint,
                expected: describe_type::<T>(),
                found: "another payload type".into(),
            }),
        }
    }
}

impl Transport for LocalTransport {
    type Sender<T: Payload> = LocalSender<T>;
    type Receiver<T: Payload> = LocalReceiver<T>;

    fn kind(&self) -> TransportKind {
        KIND
    }

    fn run_id(&self) -> &RunId {
        &self.run_id
    }

    fn sender<T: Payload>(&self, channel: &str) -> Result<LocalSender<T>, IpcError> {
        let (endpoint, channel) = self.channel::<T>(channel)?;
        channel.senders.fetch_add(1, Ordering::SeqCst);
        Ok(LocalSender { channel, endpoint })
    }

    fn receiver<T: Payload>(&self, channel: &str) -> Result<LocalReceiver<T>, IpcError> {
        let (endpoint, channel) = self.channel::<T>(channel)?;
        let (tx, rx) = cb::bounded(channel.capacity);
        let id = channel.next_id.fetch_add(1, Ordering::Relaxed);
        channel.slots().push(Slot { id, tx, evict: rx.clone() });
        Ok(LocalReceiver { rx, pending: None, id, channel, endpoint })
    }
}

/// Sending end of an in-process channel.
pub struct LocalSender<T: Payload> {
    channel: Arc<LocalChannel<T>>,
    endpoint: String,
}

impl<T: Payload> std::fmt::Debug for LocalSender<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalSender").field("endpoint", &self.endpoint).finish_non_exhaustive()
    }
}

impl<T: Payload> Drop for LocalSender<T> {
    fn drop(&mut self) {
        self.channel.senders.fetch_sub(1, Ordering::SeqCst);
    }
}

impl<T: Payload> Sender<T> for LocalSender<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let mut value = T::default();
        fill(&mut value);
        let slots = self.channel.slots();
        let mut delivered = 0;
        for slot in slots.iter() {
            // Evicting one message makes room; a third attempt covers a
            // receiver that raced us for the evicted slot.
            let mut v = value;
            for _ in 0..3 {
                match slot.tx.try_send(v) {
                    Ok(()) => {
                        delivered += 1;
                        break;
                    }
                    Err(cb::TrySendError::Full(back)) => {
                        v = back;
                        let _ = slot.evict.try_recv();
                    }
                    // Cannot happen: the slot holds a receiving handle itself.
                    Err(cb::TrySendError::Disconnected(_)) => break,
                }
            }
        }
        if delivered > 0 && crate::rt::yield_on_send() {
            crate::rt::yield_cpu();
        }
        Ok(delivered)
    }

    fn receiver_count(&mut self) -> Result<usize, IpcError> {
        Ok(self.channel.slots().len())
    }
}

/// Receiving end of an in-process channel.
pub struct LocalReceiver<T: Payload> {
    rx: cb::Receiver<T>,
    /// A message taken by a blocking receive, handed out next.
    pending: Option<T>,
    id: u64,
    channel: Arc<LocalChannel<T>>,
    endpoint: String,
}

impl<T: Payload> std::fmt::Debug for LocalReceiver<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalReceiver").field("endpoint", &self.endpoint).finish_non_exhaustive()
    }
}

impl<T: Payload> Drop for LocalReceiver<T> {
    fn drop(&mut self) {
        self.channel.slots().retain(|s| s.id != self.id);
    }
}

impl<T: Payload> Receiver<T> for LocalReceiver<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn receive_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        if let Some(v) = self.pending.take() {
            return Ok(Some(f(&v)));
        }
        match self.rx.try_recv() {
            Ok(v) => Ok(Some(f(&v))),
            // Empty; Disconnected cannot happen (the slot keeps a sender alive).
            Err(_) => Ok(None),
        }
    }

    fn try_receive(&mut self) -> Result<Option<T>, IpcError> {
        if let Some(v) = self.pending.take() {
            return Ok(Some(v));
        }
        Ok(self.rx.try_recv().ok())
    }

    fn sender_count(&mut self) -> Result<usize, IpcError> {
        Ok(self.channel.senders.load(Ordering::SeqCst))
    }

    fn poll_ready(&mut self) -> Result<bool, IpcError> {
        Ok(self.pending.is_some() || !self.rx.is_empty())
    }

    fn block_for(&mut self, timeout_ns: u64, _wake_on_shutdown: bool) -> Result<(), IpcError> {
        if self.pending.is_some() {
            return Ok(());
        }
        let slice = Duration::from_nanos(timeout_ns.min(LOCAL_BLOCK_SLICE_NS));
        if let Ok(v) = self.rx.recv_timeout(slice) {
            self.pending = Some(v);
        }
        Ok(())
    }
}
