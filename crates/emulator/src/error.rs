//! Why the emulator could not start.

use std::net::{IpAddr, SocketAddr};

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// The address is not loopback and non-loopback was not allowed.
    #[error(
        "refusing to serve on non-loopback address {host} (pass --allow-non-loopback to override)"
    )]
    NotLoopback {
        /// The address.
        host: IpAddr,
    },
    /// A port could not be bound.
    #[error("cannot bind {service} on {addr}: {source}")]
    Bind {
        /// Which service.
        service: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A numeric setting outside its documented range.
    #[error("emulator setting {key} = {value} is outside {range}")]
    OutOfRange {
        /// The setting (`netft.rate_hz`, `faults.ft_delay_s`, …).
        key: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range, as text.
        range: &'static str,
    },
}
