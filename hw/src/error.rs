//! Typed errors of the hardware drivers.

use std::io;
use std::time::Duration;

use crate::pad_model::NonFiniteAngle;
use crate::protocol::NackCode;
pub use crate::protocol::ProtocolError;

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

/// A malformed pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// Wrong datagram size.
    #[error("pose datagram of {len} bytes, expected 72")]
    Length {
        /// Bytes received.
        len: usize,
    },
    /// Wrong magic.
    #[error("pose datagram does not start with \"DMPC\"")]
    Magic,
    /// Unknown version.
    #[error("pose datagram version {version}, expected 1")]
    Version {
        /// Version byte.
        version: u8,
    },
    /// A NaN or infinite field.
    #[error("pose contains a non-finite number")]
    NonFinite,
    /// Not a unit quaternion.
    #[error("orientation quaternion has norm {norm}, expected 1")]
    Quaternion {
        /// Its norm.
        norm: f64,
    },
    /// A bad line in a replay log.
    #[error("pose log line {line}: {reason}")]
    Log {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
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
    Pose(#[from] PoseError),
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
