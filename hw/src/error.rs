//! Typed errors of the hardware drivers.

use std::io;
use std::time::Duration;

use crate::pad_model::NonFiniteAngle;
use crate::protocol::NackCode;

/// An error and its sources, `outer: inner: …` (what `anyhow`'s `{:#}` prints), for the
/// places that keep an error as text (faults, reports). Messages do not repeat their
/// source, so this is where the OS's words (`… (os error 2)`) appear, once.
#[must_use]
pub fn display_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(x) = next {
        text.push_str(": ");
        text.push_str(&x.to_string());
        next = x.source();
    }
    text
}

/// A malformed frame or message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The frame does not start with `0xAA 0x55`.
    #[error("frame does not start with the preamble 0xAA 0x55")]
    Preamble,
    /// Fewer bytes than the header announces (or than a header).
    #[error("frame of {len} bytes does not match its header")]
    Truncated {
        /// Bytes available.
        len: usize,
    },
    /// The payload exceeds [`MAX_PAYLOAD`](crate::protocol::MAX_PAYLOAD).
    #[error("payload of {len} bytes exceeds the protocol's maximum of 8")]
    PayloadTooLong {
        /// Announced or given length.
        len: usize,
    },
    /// CRC mismatch.
    #[error("checksum mismatch: computed {expected:#06x}, frame carries {got:#06x}")]
    Checksum {
        /// CRC computed over the received bytes.
        expected: u16,
        /// CRC the frame carries.
        got: u16,
    },
    /// A type byte that is not a reply (on the host) or a request (on the pad).
    #[error("unexpected message type {kind:#04x}")]
    UnexpectedType {
        /// The type byte.
        kind: u8,
    },
    /// A payload whose length does not fit its type.
    #[error("message type {kind:#04x} needs a {expected}-byte payload, got {got}")]
    PayloadLength {
        /// The type byte.
        kind: u8,
        /// Length the type requires.
        expected: usize,
        /// Length received.
        got: usize,
    },
}

/// Errors of the pad driver and the other hardware links.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// An I/O error on an open link.
    #[error("I/O error on the pad link")]
    Io(#[from] io::Error),
    /// The serial port could not be opened (missing device, permissions, busy).
    #[error("cannot open serial port {path}")]
    Open {
        /// Device path.
        path: String,
        /// What the OS said.
        #[source]
        source: serialport::Error,
    },
    /// No matching reply within the timeout, on every attempt.
    #[error("no reply from the pad after {attempts} attempts of {timeout:?} each")]
    Timeout {
        /// Attempts made (1 + retries).
        attempts: u32,
        /// Per-attempt timeout.
        timeout: Duration,
    },
    /// The link went down and could not be re-established within the attempts.
    #[error("pad link down after {attempts} attempts")]
    Disconnected {
        /// Attempts made.
        attempts: u32,
        /// The last error seen.
        #[source]
        source: io::Error,
    },
    /// The pad rejected the request (a rejection a retry would not change).
    #[error("the pad rejected the request: {code}")]
    Nack {
        /// The pad's error code.
        code: NackCode,
    },
    /// The pad answered NACK for damaged frames on every attempt.
    #[error("the pad received damaged frames on all {attempts} attempts (last: {code})")]
    Corrupted {
        /// Attempts made.
        attempts: u32,
        /// The last NACK code.
        code: NackCode,
    },
    /// A command argument (angle, thrust, velocity) is NaN or infinite; nothing was sent.
    #[error("{name} must be a finite number, got {value}")]
    NonFinite {
        /// Which argument.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An ACK reporting an applied angle outside the pad's ±60° range: the pad (or what
    /// answers on its port) is not the firmware this driver knows, so its report is not
    /// taken as fact.
    #[error(
        "the pad acknowledged {axis} {cdeg} cdeg ({}°), outside its ±60° range: not a reply this driver trusts",
        f64::from(*cdeg) / 100.0
    )]
    AckOutOfRange {
        /// `pitch` or `roll`.
        axis: &'static str,
        /// The angle the ACK carried, centidegrees.
        cdeg: i16,
    },
    /// The pad speaks another protocol version.
    #[error("the pad speaks protocol version {got}, this driver speaks {expected}")]
    ProtocolVersion {
        /// Version this driver implements.
        expected: u8,
        /// Version the pad reported.
        got: u8,
    },
    /// A malformed frame or message.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// A malformed motion-capture sample.
    #[error(transparent)]
    Pose(#[from] crate::pose::PoseError),
    /// A vehicle command while the vehicle is not armed.
    #[error("the vehicle is not armed (call arm first)")]
    NotArmed,
    /// A command after an emergency stop (latched until reset).
    #[error("emergency stop is latched; reset it before arming again")]
    EmergencyStopped,
    /// An error of an external link library (crazyflie-lib).
    #[error("link error: {0}")]
    Link(String),
    /// An invalid driver setting.
    #[error("invalid setting {name}: {reason}")]
    Config {
        /// The setting.
        name: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl From<NonFiniteAngle> for HwError {
    fn from(e: NonFiniteAngle) -> Self {
        Self::NonFinite {
            name: e.name,
            value: e.value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chain_names_each_cause_once() {
        let os = || io::Error::from_raw_os_error(2);
        assert_eq!(
            display_chain(&HwError::Io(os())),
            "I/O error on the pad link: No such file or directory (os error 2)"
        );
        let e = HwError::Disconnected {
            attempts: 3,
            source: os(),
        };
        assert_eq!(
            display_chain(&e),
            "pad link down after 3 attempts: No such file or directory (os error 2)"
        );
        assert_eq!(
            display_chain(&HwError::Link("gone".into())),
            "link error: gone"
        );
    }
}
