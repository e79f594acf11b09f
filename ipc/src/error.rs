//! The error of the transport operations.

use crate::names::NameError;
use crate::transport::TransportKind;

/// A transport operation failed. Every message names the transport, the
/// endpoint (service name) and what was attempted.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A run id, channel or role name was rejected.
    #[error(transparent)]
    Name(#[from] NameError),
    /// The backend (iceoryx2, crossbeam) refused an operation.
    #[error("{transport}: cannot {action} `{endpoint}`: {reason}")]
    Backend {
        /// Which transport.
        transport: TransportKind,
        /// What was attempted, e.g. `"create a publisher for"`.
        action: &'static str,
        /// The service name.
        endpoint: String,
        /// The backend's error, e.g. `PublisherCreateError::ExceedsMaxSupportedPublishers`.
        reason: String,
    },
    /// A system call failed.
    #[error("{transport}: cannot {action} `{endpoint}`: {error}")]
    Os {
        /// Which transport.
        transport: TransportKind,
        /// What was attempted, e.g. `"bind the socket of"`.
        action: &'static str,
        /// The service name.
        endpoint: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The endpoint already carries another payload type.
    #[error("{transport}: `{endpoint}` carries {found}, but {expected} was asked for")]
    IncompatibleType {
        /// Which transport.
        transport: TransportKind,
        /// The service name.
        endpoint: String,
        /// The payload type asked for (name and size).
        expected: String,
        /// The payload type the endpoint carries.
        found: String,
    },
    /// The payload type cannot be carried by this transport.
    #[error("{transport}: `{endpoint}` cannot carry `{type_name}` ({size} bytes): {reason}")]
    UnsupportedPayload {
        /// Which transport.
        transport: TransportKind,
        /// The service name.
        endpoint: String,
        /// The payload's type name.
        type_name: String,
        /// Its size in bytes.
        size: usize,
        /// Why not.
        reason: String,
    },
    /// Not enough peers connected before the timeout.
    #[error("{transport}: `{endpoint}` has {have} {peers} after {waited_ms} ms, {want} wanted")]
    NotConnected {
        /// Which transport.
        transport: TransportKind,
        /// The service name.
        endpoint: String,
        /// `"receiver(s)"` or `"sender(s)"`.
        peers: &'static str,
        /// Peers connected at the end.
        have: usize,
        /// Peers wanted.
        want: usize,
        /// How long it waited.
        waited_ms: u64,
    },
    /// A peer endpoint (`--zenoh-connect`) did not answer within the start-up timeout.
    #[error(
        "{transport}: no peer answered at {endpoint} within {waited_ms} ms (is its process started and listening there?)"
    )]
    PeerUnreachable {
        /// Which transport.
        transport: TransportKind,
        /// The endpoint, e.g. `tcp/127.0.0.1:7447`.
        endpoint: String,
        /// How long it waited.
        waited_ms: u64,
    },
    /// A shutdown was requested during a blocking operation that cannot report it otherwise.
    #[error("{transport}: `{endpoint}`: shutdown requested while {action}")]
    ShutdownRequested {
        /// Which transport.
        transport: TransportKind,
        /// The service name.
        endpoint: String,
        /// What was going on, e.g. `"waiting for receivers"`.
        action: &'static str,
    },
}

impl IpcError {
    /// A [`IpcError::Backend`] from any displayable backend error.
    pub(crate) fn backend(
        transport: TransportKind,
        action: &'static str,
        endpoint: &str,
        reason: impl std::fmt::Display,
    ) -> Self {
        IpcError::Backend { transport, action, endpoint: endpoint.to_owned(), reason: reason.to_string() }
    }

    /// A [`IpcError::Os`] from an `io::Error`.
    pub(crate) fn os(
        transport: TransportKind,
        action: &'static str,
        endpoint: &str,
        error: std::io::Error,
    ) -> Self {
        IpcError::Os { transport, action, endpoint: endpoint.to_owned(), error }
    }
}
