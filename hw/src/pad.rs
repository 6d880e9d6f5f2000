//! The host's pad driver: typed requests over any [`Transport`], with a per-request
//! timeout, retries, sequence matching and reconnection.
//!
//! Each attempt takes a fresh seq (so a late reply to an earlier attempt cannot be
//! mistaken for the current one), writes the frame and reads until a reply with that seq
//! arrives or the timeout passes. Replies with another seq, frames with a bad CRC and
//! garbage are skipped. A NACK for a damaged frame (bad CRC or length) is retried at
//! once; a NACK the pad would repeat (unknown type, out of range) is an error. A link
//! error marks the link down, and the next attempt reconnects first (after
//! [`PadConfig::reconnect_backoff`]).
//!
//! Angles are clamped to ±60° and quantised to 0.5° here already
//! ([`command_cdeg`](crate::pad_model::command_cdeg)), so no command outside the pad's
//! limits ever leaves the host, whatever the input; NaN or ±∞ is an error and sends
//! nothing.

use std::time::Duration;

use crate::error::{HwError, ProtocolError};
use crate::pad_model::{LIMIT_CDEG, cdeg_to_rad, command_cdeg};
use crate::protocol::{DecodeEvent, Decoder, NackCode, PROTOCOL_VERSION, Reply, Request};
use crate::transport::{SerialTransport, Transport};

/// Driver settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PadConfig {
    /// How long one attempt waits for its reply. A request and its reply take about 2 ms
    /// on the wire at 115200 baud; USB adds a few.
    pub timeout: Duration,
    /// Attempts after the first one.
    pub retries: u32,
    /// Pause before an attempt that must reconnect first.
    pub reconnect_backoff: Duration,
}

impl Default for PadConfig {
    fn default() -> Self {
        Self {
            timeout: Duration::from_millis(100),
            retries: 3,
            reconnect_backoff: Duration::from_millis(100),
        }
    }
}

impl PadConfig {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`HwError::Config`] for a zero timeout.
    pub fn validate(&self) -> Result<(), HwError> {
        if self.timeout.is_zero() {
            return Err(HwError::Config {
                name: "timeout",
                reason: "must be positive",
            });
        }
        Ok(())
    }
}

/// What PONG reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PongInfo {
    /// Protocol version.
    pub protocol: u8,
    /// Firmware version, major in the high byte.
    pub firmware: u16,
}

/// The target the pad acknowledged, where it is moving at up to 135°/s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AppliedTilt {
    /// Pitch α, centidegrees.
    pub pitch_cdeg: i16,
    /// Roll β, centidegrees.
    pub roll_cdeg: i16,
}

impl AppliedTilt {
    /// Pitch α, radians.
    #[must_use]
    pub fn pitch_rad(&self) -> f64 {
        cdeg_to_rad(self.pitch_cdeg)
    }

    /// Roll β, radians.
    #[must_use]
    pub fn roll_rad(&self) -> f64 {
        cdeg_to_rad(self.roll_cdeg)
    }
}

/// Link counters, for logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Requests made through the typed API.
    pub requests: u64,
    /// Frames written (attempts).
    pub attempts: u64,
    /// Attempts that ended without a matching reply.
    pub timeouts: u64,
    /// Well-formed frames skipped: another seq, or not a reply to this request.
    pub stale_replies: u64,
    /// Damaged frames and bad headers seen in the byte stream.
    pub damaged_frames: u64,
    /// NACKs for damaged requests (retried).
    pub nacks_retried: u64,
    /// Successful reconnections.
    pub reconnects: u64,
}

/// The tilting pad, over a transport.
///
/// ```no_run
/// let mut pad = dmpc_hw::Pad::open("/dev/ttyACM0")?;
/// println!("{:?}", pad.ping()?);
/// let applied = pad.set_tilt(0.2, -0.1)?; // radians; the pad reports 11.5°, -5.5°
/// assert_eq!((applied.pitch_cdeg, applied.roll_cdeg), (1150, -550));
/// pad.neutral()?;
/// # Ok::<(), dmpc_hw::HwError>(())
/// ```
#[derive(Debug)]
pub struct Pad<T: Transport> {
    transport: T,
    config: PadConfig,
    decoder: Decoder,
    seq: u8,
    link_down: bool,
    stats: LinkStats,
}

/// How long [`Pad::open`] waits for the first PONG. Opening an Uno's port resets the board
/// (DTR), and its bootloader runs for up to about 1.5 s before the firmware starts.
pub const BOOT_TIMEOUT: Duration = Duration::from_millis(2500);

impl Pad<SerialTransport> {
    /// Opens the pad's serial port with the default settings and waits until the pad
    /// answers PING (at most [`BOOT_TIMEOUT`]).
    ///
    /// # Errors
    /// [`HwError::Open`] if the port cannot be opened; the errors of
    /// [`wait_ready`](Self::wait_ready).
    pub fn open(path: &str) -> Result<Self, HwError> {
        Self::open_with(path, PadConfig::default())
    }

    /// [`open`](Self::open) with the given settings.
    ///
    /// # Errors
    /// As [`open`](Self::open), and [`HwError::Config`] for invalid settings.
    pub fn open_with(path: &str, config: PadConfig) -> Result<Self, HwError> {
        let mut pad = Self::new(SerialTransport::open(path)?, config)?;
        pad.wait_ready(BOOT_TIMEOUT)?;
        Ok(pad)
    }
}

impl<T: Transport> Pad<T> {
    /// A driver over `transport`.
    ///
    /// # Errors
    /// [`HwError::Config`] for invalid settings.
    pub fn new(transport: T, config: PadConfig) -> Result<Self, HwError> {
        config.validate()?;
        Ok(Self {
            transport,
            config,
            decoder: Decoder::new(),
            seq: 0,
            link_down: false,
            stats: LinkStats::default(),
        })
    }

    /// PING: the pad's protocol and firmware versions.
    ///
    /// # Errors
    /// [`HwError::Timeout`], [`HwError::Disconnected`] or [`HwError::Corrupted`] when no
    /// attempt got through; [`HwError::ProtocolVersion`] for a pad speaking another
    /// protocol.
    pub fn ping(&mut self) -> Result<PongInfo, HwError> {
        match self.request(Request::Ping)? {
            Reply::Pong { protocol, firmware } if protocol == PROTOCOL_VERSION => {
                Ok(PongInfo { protocol, firmware })
            }
            Reply::Pong { protocol, .. } => Err(HwError::ProtocolVersion {
                expected: PROTOCOL_VERSION,
                got: protocol,
            }),
            other => Err(unexpected(&other)),
        }
    }

    /// Pings until the pad answers or `within` has passed on the link's clock (a pad that
    /// is still booting stays silent or answers garbage).
    ///
    /// # Errors
    /// The last [`ping`](Self::ping) error once `within` has passed; a protocol version
    /// mismatch or a link failure at once.
    pub fn wait_ready(&mut self, within: Duration) -> Result<PongInfo, HwError> {
        let deadline = self.transport.now() + within;
        loop {
            match self.ping() {
                Err(HwError::Timeout { .. } | HwError::Corrupted { .. })
                    if self.transport.now() < deadline => {}
                other => return other,
            }
        }
    }

    /// SET_TILT: pitch α and roll β in radians, clamped to ±60° and quantised to 0.5°
    /// before sending; returns the target the pad acknowledged.
    ///
    /// # Errors
    /// [`HwError::NonFinite`] for NaN or ±∞ (nothing is sent); the link errors of
    /// [`ping`](Self::ping); [`HwError::Nack`] if the pad rejects the command;
    /// [`HwError::AckOutOfRange`] if its ACK reports an angle beyond ±60°.
    pub fn set_tilt(&mut self, pitch_rad: f64, roll_rad: f64) -> Result<AppliedTilt, HwError> {
        let pitch_cdeg = command_cdeg(pitch_rad, "pitch")?;
        let roll_cdeg = command_cdeg(roll_rad, "roll")?;
        self.ack(Request::SetTilt {
            pitch_cdeg,
            roll_cdeg,
        })
    }

    /// NEUTRAL: go level (at the rate limit).
    ///
    /// # Errors
    /// As [`set_tilt`](Self::set_tilt).
    pub fn neutral(&mut self) -> Result<AppliedTilt, HwError> {
        self.ack(Request::Neutral)
    }

    /// The link counters.
    #[must_use]
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// The settings.
    #[must_use]
    pub fn config(&self) -> &PadConfig {
        &self.config
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    fn ack(&mut self, request: Request) -> Result<AppliedTilt, HwError> {
        match self.request(request)? {
            Reply::Ack {
                pitch_cdeg,
                roll_cdeg,
                ..
            } => {
                for (axis, cdeg) in [("pitch", pitch_cdeg), ("roll", roll_cdeg)] {
                    if !(-LIMIT_CDEG..=LIMIT_CDEG).contains(&cdeg) {
                        return Err(HwError::AckOutOfRange { axis, cdeg });
                    }
                }
                Ok(AppliedTilt {
                    pitch_cdeg,
                    roll_cdeg,
                })
            }
            other => Err(unexpected(&other)),
        }
    }

    /// One request with retries: returns an ACK for SET_TILT/NEUTRAL, a PONG for PING.
    fn request(&mut self, request: Request) -> Result<Reply, HwError> {
        self.stats.requests += 1;
        let attempts = self.config.retries.saturating_add(1);
        let mut last = LastFailure::Timeout;
        for _ in 0..attempts {
            if self.link_down {
                self.transport.pause(self.config.reconnect_backoff);
                match self.transport.reconnect() {
                    Ok(()) => {
                        self.link_down = false;
                        self.decoder.reset();
                        self.stats.reconnects += 1;
                    }
                    Err(e) => {
                        last = LastFailure::Link(e);
                        continue;
                    }
                }
            }
            self.seq = self.seq.wrapping_add(1);
            self.stats.attempts += 1;
            match self.attempt(request, self.seq) {
                Ok(Some(reply)) => return Ok(reply),
                Ok(None) => {
                    self.stats.timeouts += 1;
                    last = LastFailure::Timeout;
                }
                Err(AttemptError::Nack(code)) if code.is_transmission_error() => {
                    self.stats.nacks_retried += 1;
                    last = LastFailure::Nack(code);
                }
                Err(AttemptError::Nack(code)) => return Err(HwError::Nack { code }),
                Err(AttemptError::Link(e)) => {
                    self.link_down = true;
                    last = LastFailure::Link(e);
                }
            }
        }
        Err(match last {
            LastFailure::Timeout => HwError::Timeout {
                attempts,
                timeout: self.config.timeout,
            },
            LastFailure::Link(source) => HwError::Disconnected { attempts, source },
            LastFailure::Nack(code) => HwError::Corrupted { attempts, code },
        })
    }

    /// Writes one frame and waits for the reply carrying `seq`; `Ok(None)` on timeout.
    fn attempt(&mut self, request: Request, seq: u8) -> Result<Option<Reply>, AttemptError> {
        let frame = request.to_frame(seq).encode();
        self.transport
            .write_all(frame.as_slice())
            .map_err(AttemptError::Link)?;
        let deadline = self.transport.now() + self.config.timeout;
        let mut buf = [0u8; 64];
        loop {
            let remaining = deadline.saturating_duration_since(self.transport.now());
            if remaining.is_zero() {
                return Ok(None);
            }
            let n = self
                .transport
                .read(&mut buf, remaining)
                .map_err(AttemptError::Link)?;
            if n == 0 {
                return Ok(None);
            }
            let mut found = None;
            let stats = &mut self.stats;
            self.decoder.feed(&buf[..n], &mut |event| {
                if found.is_some() {
                    return;
                }
                match event {
                    DecodeEvent::Frame(f) => match Reply::from_frame(&f) {
                        Ok(reply) if f.seq() == seq && answers(request, &reply, seq) => {
                            found = Some(reply);
                        }
                        _ => stats.stale_replies += 1,
                    },
                    DecodeEvent::BadCrc { .. } | DecodeEvent::BadLength { .. } => {
                        stats.damaged_frames += 1;
                    }
                }
            });
            match found {
                Some(Reply::Nack { code, .. }) => return Err(AttemptError::Nack(code)),
                Some(reply) => {
                    // Whatever followed the reply in this read is stale by definition.
                    self.decoder.reset();
                    return Ok(Some(reply));
                }
                None => {}
            }
        }
    }
}

/// Whether `reply` (whose header carries `seq`) answers `request`.
fn answers(request: Request, reply: &Reply, seq: u8) -> bool {
    match (request, reply) {
        (_, Reply::Nack { acked_seq, .. }) => *acked_seq == seq,
        (Request::Ping, Reply::Pong { .. }) => true,
        (Request::SetTilt { .. } | Request::Neutral, Reply::Ack { acked_seq, .. }) => {
            *acked_seq == seq
        }
        _ => false,
    }
}

/// A reply of the wrong kind (cannot happen: [`answers`] filters by request type).
#[cold]
fn unexpected(reply: &Reply) -> HwError {
    HwError::Protocol(ProtocolError::UnexpectedType {
        kind: reply.to_frame(0).kind(),
    })
}

enum AttemptError {
    Nack(NackCode),
    Link(std::io::Error),
}

enum LastFailure {
    Timeout,
    Nack(NackCode),
    Link(std::io::Error),
}
