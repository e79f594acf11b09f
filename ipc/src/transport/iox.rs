//! The production transport: iceoryx2 zero-copy shared memory.
//!
//! Each process makes one [`Iox2Transport`], which owns one iceoryx2 `Node`
//! named after the process's role (`etcosim-<run-id>-plant`). A channel is
//! a publish-subscribe service `etcosim/<run-id>/<channel>` paired with an
//! event service of the same name:
//! - the sender loans a sample in shared memory, lets the caller fill it in
//!   place, sends it (a pointer hand-over, no copy) and then notifies the
//!   event service, which wakes the receivers' listeners;
//! - the receiver blocks in `ppoll` on its listener's file descriptor with
//!   a nanosecond timeout, consumes the notifications with `try_wait`, and
//!   drains the subscriber with `receive` until `None` (notifications
//!   coalesce, so one wake-up can mean several samples or none).
//!
//! Every service is opened with [`crate::settings::channel_settings`], with
//! each setting given explicitly, because iceoryx2 checks that openers ask
//! for compatible settings.
//!
//! Nodes are created with `SignalHandlingMode::Disabled`: the process's
//! SIGINT/SIGTERM handling belongs to [`crate::shutdown`]. iceoryx2's own
//! log output is silenced by [`crate::init_logging`], which creating a
//! transport calls.
//!
//! `ipc::Service` ports are single-threaded: a transport and its ports must
//! stay on the thread that created them (they are `!Send`).

use std::os::fd::RawFd;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::NodeName;
use iceoryx2::prelude::{
    FileDescriptorBased, Node, NodeBuilder, PortFactory, ServiceName, SignalHandlingMode, ipc,
};
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as pubsub_factory};

use super::{AnyBitPattern, Payload, Receiver, Sender, Transport, TransportKind, describe_type};
use crate::clock::{now_ns, sleep_ns};
use crate::error::IpcError;
use crate::names::{RunId, node_name, service_name};
use crate::settings::{ChannelSettings, channel_settings};
use crate::sys::poll_fds;

const KIND: TransportKind = TransportKind::Iceoryx2;

/// How long opening a service retries transient failures (a service being
/// created or torn down by another process at the same moment).
const OPEN_RETRY_NS: u64 = 1_000_000_000;

/// One process's (or thread's) iceoryx2 node for one run.
#[derive(Debug)]
pub struct Iox2Transport {
    run_id: RunId,
    node_name: String,
    node: Node<ipc::Service>,
}

impl Iox2Transport {
    /// Creates the node `etcosim-<run-id>-<role>` (`role`: `[a-z0-9_]`, e.g.
    /// `"plant"`). Node creation also removes dead nodes' resources
    /// (iceoryx2's default), so a restarted process starts clean.
    pub fn new(run_id: &RunId, role: &str) -> Result<Self, IpcError> {
        crate::init_logging();
        let name = node_name(run_id, role)?;
        let iox_name =
            NodeName::new(&name).map_err(|e| IpcError::backend(KIND, "name the node", &name, e))?;
        let node = NodeBuilder::new()
            .name(&iox_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::backend(KIND, "create the node", &name, e))?;
        Ok(Self { run_id: run_id.clone(), node_name: name, node })
    }

    /// The node's name, `etcosim-<run-id>-<role>`.
    pub fn node_name(&self) -> &str {
        &self.node_name
    }

    /// The iceoryx2 node, for what this crate does not wrap.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Removes the resources of dead nodes (of any run) and returns how many
    /// were cleaned up. A killed peer stays counted as a receiver until this
    /// (or another process's cleanup) runs; call it periodically, e.g. when
    /// a peer went silent.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    fn service_name(&self, channel: &str) -> Result<(String, ServiceName), IpcError> {
        let name = service_name(&self.run_id, channel)?;
        let iox =
            ServiceName::new(&name).map_err(|e| IpcError::backend(KIND, "name the service", &name, e))?;
        Ok((name, iox))
    }

    fn open_pubsub<T: Payload>(
        &self,
        endpoint: &str,
        name: &ServiceName,
        s: &ChannelSettings,
    ) -> Result<pubsub_factory::PortFactory<ipc::Service, T, ()>, IpcError> {
        use PublishSubscribeOpenOrCreateError as E;
        let open = || {
            self.node
                .service_builder(name)
                .publish_subscribe::<T>()
                .enable_safe_overflow(s.safe_overflow)
                .subscriber_max_buffer_size(s.buffer)
                .history_size(s.history)
                .max_publishers(s.max_publishers)
                .max_subscribers(s.max_subscribers)
                .max_nodes(s.max_nodes)
                .subscriber_max_borrowed_samples(s.max_borrowed)
                .open_or_create()
        };
        let transient = |e: &E| {
            matches!(
                e,
                E::SystemInFlux
                    | E::PublishSubscribeOpenError(PublishSubscribeOpenError::IsMarkedForDestruction)
                    // Many processes opening at once: gone between the create and the open attempts.
                    | E::PublishSubscribeOpenError(PublishSubscribeOpenError::DoesNotExist)
                    | E::PublishSubscribeCreateError(
                        PublishSubscribeCreateError::AlreadyExists
                            | PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                    )
            )
        };
        retry_transient(open, transient).map_err(|e| match e {
            E::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes) => {
                IpcError::IncompatibleType {
                    transport: KIND,
                    endpoint: endpoint.to_owned(),
                    expected: describe_type::<T>(),
                    found: "another payload type".into(),
                }
            }
            e => IpcError::backend(KIND, "open or create the publish-subscribe service", endpoint, e),
        })
    }

    fn open_event(
        &self,
        endpoint: &str,
        name: &ServiceName,
        s: &ChannelSettings,
    ) -> Result<event_factory::PortFactory<ipc::Service>, IpcError> {
        use EventOpenOrCreateError as E;
        let open = || {
            self.node
                .service_builder(name)
                .event()
                .max_notifiers(s.max_notifiers)
                .max_listeners(s.max_listeners)
                .max_nodes(s.event_max_nodes)
                .event_id_max_value(s.event_id_max)
                .disable_deadline()
                .disable_notifier_created_event()
                .disable_notifier_dropped_event()
                .disable_notifier_dead_event()
                .open_or_create()
        };
        let transient = |e: &E| {
            matches!(
                e,
                E::SystemInFlux
                    | E::EventOpenError(EventOpenError::IsMarkedForDestruction)
                    | E::EventOpenError(EventOpenError::DoesNotExist)
                    | E::EventCreateError(
                        EventCreateError::AlreadyExists | EventCreateError::IsBeingCreatedByAnotherInstance
                    )
            )
        };
        retry_transient(open, transient)
            .map_err(|e| IpcError::backend(KIND, "open or create the event service", endpoint, e))
    }
}

/// Calls `f` until it succeeds, fails for good, or [`OPEN_RETRY_NS`] passed.
fn retry_transient<V, E>(
    mut f: impl FnMut() -> Result<V, E>,
    transient: impl Fn(&E) -> bool,
) -> Result<V, E> {
    let deadline = now_ns() + OPEN_RETRY_NS;
    loop {
        match f() {
            Err(e) if transient(&e) && now_ns() < deadline => {
                let _ = sleep_ns(1_000_000);
            }
            r => return r,
        }
    }
}

impl Transport for Iox2Transport {
    type Sender<T: Payload> = Iox2Sender<T>;
    type Receiver<T: Payload> = Iox2Receiver<T>;

    fn kind(&self) -> TransportKind {
        KIND
    }

    fn run_id(&self) -> &RunId {
        &self.run_id
    }

    fn sender<T: Payload>(&self, channel: &str) -> Result<Iox2Sender<T>, IpcError> {
        let (endpoint, name) = self.service_name(channel)?;
        let s = channel_settings(channel);
        let service = self.open_pubsub::<T>(&endpoint, &name, &s)?;
        let events = self.open_event(&endpoint, &name, &s)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(s.max_loaned)
            .create()
            .map_err(|e| IpcError::backend(KIND, "create a publisher for", &endpoint, e))?;
        let notifier = events
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::backend(KIND, "create a notifier for", &endpoint, e))?;
        Ok(Iox2Sender { publisher, notifier, service, _events: events, endpoint })
    }

    fn receiver<T: Payload>(&self, channel: &str) -> Result<Iox2Receiver<T>, IpcError> {
        let (endpoint, name) = self.service_name(channel)?;
        let s = channel_settings(channel);
        let service = self.open_pubsub::<T>(&endpoint, &name, &s)?;
        let events = self.open_event(&endpoint, &name, &s)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(s.buffer)
            .create()
            .map_err(|e| IpcError::backend(KIND, "create a subscriber for", &endpoint, e))?;
        let listener = events
            .listener_builder()
            .create()
            .map_err(|e| IpcError::backend(KIND, "create a listener for", &endpoint, e))?;
        // SAFETY: the descriptor is only used for ppoll while `listener`, which owns it, lives
        // (both are fields of the receiver; it is never closed or read through this copy).
        let listener_fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Iox2Receiver { subscriber, listener, listener_fd, service, _events: events, endpoint })
    }
}

/// Sending end of an iceoryx2 channel: a publisher plus a notifier.
#[derive(Debug)]
pub struct Iox2Sender<T: Payload> {
    // Ports first: fields drop in declaration order, ports before their services.
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    service: pubsub_factory::PortFactory<ipc::Service, T, ()>,
    _events: event_factory::PortFactory<ipc::Service>,
    endpoint: String,
}

impl<T: Payload> Iox2Sender<T> {
    /// Sends a filled sample and wakes the receivers' listeners if it reached
    /// any. With [`crate::rt::yield_on_send`] on, the CPU goes to a
    /// receiver polling on this core between the two: the sample is in
    /// shared memory already, and the notification (a system call of
    /// several µs) only matters to a receiver that blocks.
    fn publish(&self, sample: SampleMut<ipc::Service, T, ()>) -> Result<usize, IpcError> {
        let delivered = sample.send().map_err(|e| IpcError::backend(KIND, "send on", &self.endpoint, e))?;
        if delivered > 0 && crate::rt::yield_on_send() {
            crate::rt::yield_cpu();
        }
        if delivered > 0 {
            self.notifier
                .notify()
                .map_err(|e| IpcError::backend(KIND, "notify the listeners of", &self.endpoint, e))?;
        }
        Ok(delivered)
    }
}

impl<T: Payload> Sender<T> for Iox2Sender<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn send_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::backend(KIND, "loan a sample on", &self.endpoint, e))?;
        sample.payload_mut().write(T::default());
        // SAFETY: the payload was initialised on the line above.
        let mut sample = unsafe { sample.assume_init() };
        fill(sample.payload_mut());
        self.publish(sample)
    }

    fn send_reusing(&mut self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError>
    where
        T: AnyBitPattern,
    {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::backend(KIND, "loan a sample on", &self.endpoint, e))?;
        // SAFETY: the sample lies in the service's data segment, shared memory
        // that the kernel zero-filled when it was created and that since holds
        // only whole `T`s written by this publisher: its bytes are initialised,
        // and as `T: AnyBitPattern` any bytes are a valid `T`.
        let mut sample = unsafe { sample.assume_init() };
        fill(sample.payload_mut());
        self.publish(sample)
    }

    fn warm(&mut self) -> Result<(), IpcError> {
        let mut sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::backend(KIND, "loan a sample on", &self.endpoint, e))?;
        sample.payload_mut().write(T::default());
        // Dropped unsent: the slot goes back to the publisher's pool.
        drop(sample);
        Ok(())
    }

    fn receiver_count(&mut self) -> Result<usize, IpcError> {
        // Connect to subscribers that appeared since the last send, so the
        // count is what the next send reaches. A failure here (a dead
        // subscriber's connection) surfaces on the next send.
        if let Err(e) = self.publisher.update_connections() {
            tracing::debug!(endpoint = %self.endpoint, error = %e, "iceoryx2 update_connections failed");
        }
        Ok(self.service.dynamic_config().number_of_subscribers())
    }
}

/// Receiving end of an iceoryx2 channel: a subscriber plus a listener.
#[derive(Debug)]
pub struct Iox2Receiver<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    listener_fd: RawFd,
    service: pubsub_factory::PortFactory<ipc::Service, T, ()>,
    _events: event_factory::PortFactory<ipc::Service>,
    endpoint: String,
}

impl<T: Payload> Iox2Receiver<T> {
    /// Consumes pending notifications without blocking.
    fn drain_notifications(&mut self) -> Result<(), IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| IpcError::backend(KIND, "consume the notifications of", &self.endpoint, e))?;
        Ok(())
    }
}

impl<T: Payload> Receiver<T> for Iox2Receiver<T> {
    fn kind(&self) -> TransportKind {
        KIND
    }

    fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn receive_with<R>(&mut self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(f(sample.payload()))),
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::backend(KIND, "receive on", &self.endpoint, e)),
        }
    }

    fn sender_count(&mut self) -> Result<usize, IpcError> {
        // Connecting also maps the publishers' data segments. Until that has
        // happened once, samples of a publisher that is dropped are lost to
        // this subscriber (measured: 0 of 10 received); afterwards they stay
        // receivable. `wait_connected` therefore makes the sender's exit safe.
        self.subscriber
            .update_connections()
            .map_err(|e| IpcError::backend(KIND, "connect to the publishers of", &self.endpoint, e))?;
        Ok(self.service.dynamic_config().number_of_publishers())
    }

    fn poll_ready(&mut self) -> Result<bool, IpcError> {
        self.subscriber
            .has_samples()
            .map_err(|e| IpcError::backend(KIND, "check for samples on", &self.endpoint, e))
    }

    fn block_for(&mut self, timeout_ns: u64, wake_on_shutdown: bool) -> Result<(), IpcError> {
        // Consume stale notifications first (of samples already taken by
        // polling), then re-check: a sample that arrived in between has its
        // notification consumed, so it must be seen here, not waited for.
        self.drain_notifications()?;
        if self.poll_ready()? {
            return Ok(());
        }
        let r = poll_fds(&[self.listener_fd], wake_on_shutdown, timeout_ns)
            .map_err(|e| IpcError::os(KIND, "ppoll the listener of", &self.endpoint, e))?;
        // A notification that woke us is left for the next call's drain: the
        // caller takes the sample first, one syscall sooner.
        if !r.data(0) && r.hup(0) {
            return Err(IpcError::backend(KIND, "wait on", &self.endpoint, "the listener's socket hung up"));
        }
        Ok(())
    }
}
