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
    #[error("cannot bind {service} on {addr}")]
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

#[cfg(test)]
mod tests {
    use std::error::Error as _;

    use super::*;

    #[test]
    fn bind_names_the_service_and_leaves_the_cause_to_its_source() {
        let e = EmulatorError::Bind {
            service: "RTDE",
            addr: SocketAddr::from(([127, 0, 0, 1], 30004)),
            source: std::io::Error::new(std::io::ErrorKind::AddrInUse, "address in use"),
        };
        // anyhow's `{:#}` appends the source: the message must not say it a second time.
        assert_eq!(e.to_string(), "cannot bind RTDE on 127.0.0.1:30004");
        let source = e.source().map(ToString::to_string);
        assert_eq!(source.as_deref(), Some("address in use"));
    }
}
