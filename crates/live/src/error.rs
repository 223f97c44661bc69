//! What can go wrong starting or finishing a live view.

use std::net::SocketAddr;

/// An error of the live server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// The address is not a loopback address, and serving beyond this machine was not allowed
    /// (the live view has no authentication).
    #[error(
        "the live view's address {addr} is not loopback (127.0.0.0/8 or ::1); pass --allow-non-loopback to serve it beyond this machine"
    )]
    NotLoopback {
        /// The refused address.
        addr: SocketAddr,
    },
    /// The address could not be bound (in use, not on this machine, no permission).
    #[error("cannot serve the live view on {addr}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The operating system's error (`AddrInUse` for an address in use).
        #[source]
        source: std::io::Error,
    },
    /// The server's runtime could not be built.
    #[error("cannot start the live view's runtime")]
    Runtime {
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The server thread could not be spawned.
    #[error("cannot spawn the live view's thread")]
    Spawn {
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A channel's schema could not be built.
    #[error("cannot describe the live view's channels")]
    Schema {
        /// The log crate's error.
        #[source]
        source: peghole_log::LogError,
    },
    /// The run's metadata could not be encoded for `serverInfo`.
    #[error("cannot encode the live view's server info")]
    Json {
        /// serde_json's error.
        #[source]
        source: serde_json::Error,
    },
    /// [`LiveServer::wait_for_client`](crate::LiveServer::wait_for_client) was interrupted
    /// (a stop signal) before a client subscribed.
    #[error("stopped while waiting for a live-view client")]
    WaitInterrupted,
    /// The server thread has stopped (or was already finished).
    #[error("the live view's server thread has stopped")]
    ServerStopped,
    /// The server thread panicked.
    #[error("the live view's server thread panicked")]
    ServerPanicked,
}

impl From<peghole_log::LogError> for LiveError {
    fn from(source: peghole_log::LogError) -> Self {
        LiveError::Schema { source }
    }
}

impl From<serde_json::Error> for LiveError {
    fn from(source: serde_json::Error) -> Self {
        LiveError::Json { source }
    }
}
