//! The tilting pad's serial protocol (MODEL.md §11): frames, messages and a streaming decoder.
//!
//! Every frame, both directions, at 115200 baud 8N1:
//!
//! ```text
//! 0xAA 0x55 | type u8 | seq u8 | len u8 | payload (len bytes) | crc16 (2 bytes, LE)
//! ```
//!
//! `crc16` is [CRC-16/CCITT-FALSE](crate::crc) over `type, seq, len, payload`. Integers
//! are little endian, angles are centidegrees (`i16`). A reply carries the seq of the
//! request it answers in its header; ACK and NACK repeat it as their first payload byte.
//!
//! | type | name | direction | payload |
//! | --- | --- | --- | --- |
//! | 0x01 | SET_TILT | host → pad | pitch i16, roll i16 |
//! | 0x02 | PING | host → pad | — |
//! | 0x03 | NEUTRAL | host → pad | — (go level) |
//! | 0x81 | ACK | pad → host | acked seq u8, applied pitch i16, applied roll i16 |
//! | 0x82 | NACK | pad → host | acked seq u8, error u8 |
//! | 0x83 | PONG | pad → host | protocol version u8, firmware version u16 |
//!
//! The same rules are implemented in C in `hw/firmware/protocol.c`.

use std::fmt;

use crate::crc::crc16_ccitt_false;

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
    /// The payload exceeds [`MAX_PAYLOAD`].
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

/// The two bytes every frame starts with.
pub const PREAMBLE: [u8; 2] = [0xAA, 0x55];
/// Protocol version reported in PONG.
pub const PROTOCOL_VERSION: u8 = 1;
/// Largest payload either side sends; a header announcing more is a bad length.
pub const MAX_PAYLOAD: usize = 8;
/// Largest frame: preamble, type, seq, len, payload, CRC.
pub const MAX_FRAME: usize = 7 + MAX_PAYLOAD;
/// The angle value that stands for "not a number" (what a host would send for NaN): the
/// pad answers NACK 4 (out of range). Every other `i16` is clamped to ±60°.
pub const ANGLE_INVALID: i16 = i16::MIN;

/// Message type bytes.
pub mod msg {
    /// Host → pad: command a tilt.
    pub const SET_TILT: u8 = 0x01;
    /// Host → pad: liveness and version query.
    pub const PING: u8 = 0x02;
    /// Host → pad: go level.
    pub const NEUTRAL: u8 = 0x03;
    /// Pad → host: command accepted, with the applied angles.
    pub const ACK: u8 = 0x81;
    /// Pad → host: request rejected, with an error code.
    pub const NACK: u8 = 0x82;
    /// Pad → host: answer to PING.
    pub const PONG: u8 = 0x83;
}

/// Why the pad rejected a request (the NACK error byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NackCode {
    /// 1: the CRC did not match (the frame was not applied).
    BadCrc,
    /// 2: `len` does not fit the type, or exceeds [`MAX_PAYLOAD`].
    BadLength,
    /// 3: the type byte is not a request the pad knows.
    UnknownType,
    /// 4: an angle is the [`ANGLE_INVALID`] sentinel.
    OutOfRange,
    /// Any other error byte (a newer firmware).
    Other(u8),
}

impl NackCode {
    /// The error byte on the wire.
    #[must_use]
    pub fn code(self) -> u8 {
        match self {
            Self::BadCrc => 1,
            Self::BadLength => 2,
            Self::UnknownType => 3,
            Self::OutOfRange => 4,
            Self::Other(c) => c,
        }
    }

    /// The code for an error byte.
    #[must_use]
    pub fn from_code(code: u8) -> Self {
        match code {
            1 => Self::BadCrc,
            2 => Self::BadLength,
            3 => Self::UnknownType,
            4 => Self::OutOfRange,
            c => Self::Other(c),
        }
    }

    /// Whether the error says the bytes were damaged on the way (worth a retry), as
    /// opposed to a request the pad will reject again.
    #[must_use]
    pub fn is_transmission_error(self) -> bool {
        matches!(self, Self::BadCrc | Self::BadLength)
    }
}

impl fmt::Display for NackCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadCrc => write!(f, "bad CRC (1)"),
            Self::BadLength => write!(f, "bad length (2)"),
            Self::UnknownType => write!(f, "unknown type (3)"),
            Self::OutOfRange => write!(f, "out of range (4)"),
            Self::Other(c) => write!(f, "error {c}"),
        }
    }
}

/// One frame: type, seq and payload (at most [`MAX_PAYLOAD`] bytes), held inline.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    kind: u8,
    seq: u8,
    len: u8,
    payload: [u8; MAX_PAYLOAD],
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Frame {{ type: {:#04x}, seq: {}, payload: {:02x?} }}",
            self.kind,
            self.seq,
            self.payload()
        )
    }
}

impl Frame {
    /// A frame with the given type, seq and payload.
    ///
    /// # Errors
    /// [`ProtocolError::PayloadTooLong`] if `payload` exceeds [`MAX_PAYLOAD`] bytes.
    ///
    /// ```
    /// use dmpc_hw::protocol::{Frame, msg};
    /// let frame = Frame::new(msg::PING, 7, &[]).unwrap();
    /// assert_eq!(frame.encode().as_slice(), &[0xAA, 0x55, 0x02, 0x07, 0x00, 0x6B, 0x3B]);
    /// ```
    pub fn new(kind: u8, seq: u8, payload: &[u8]) -> Result<Self, ProtocolError> {
        if payload.len() > MAX_PAYLOAD {
            return Err(ProtocolError::PayloadTooLong { len: payload.len() });
        }
        let mut buf = [0u8; MAX_PAYLOAD];
        buf[..payload.len()].copy_from_slice(payload);
        Ok(Self {
            kind,
            seq,
            len: payload.len() as u8,
            payload: buf,
        })
    }

    /// The type byte.
    #[must_use]
    pub fn kind(&self) -> u8 {
        self.kind
    }

    /// The sequence number.
    #[must_use]
    pub fn seq(&self) -> u8 {
        self.seq
    }

    /// The payload.
    #[must_use]
    pub fn payload(&self) -> &[u8] {
        &self.payload[..usize::from(self.len)]
    }

    /// The bytes on the wire, preamble to CRC.
    #[must_use]
    pub fn encode(&self) -> EncodedFrame {
        let mut bytes = [0u8; MAX_FRAME];
        let n = usize::from(self.len);
        bytes[..2].copy_from_slice(&PREAMBLE);
        bytes[2] = self.kind;
        bytes[3] = self.seq;
        bytes[4] = self.len;
        bytes[5..5 + n].copy_from_slice(self.payload());
        let crc = crc16_ccitt_false(&bytes[2..5 + n]);
        bytes[5 + n..7 + n].copy_from_slice(&crc.to_le_bytes());
        EncodedFrame { bytes, len: 7 + n }
    }

    /// Parses exactly one whole frame.
    ///
    /// # Errors
    /// A wrong preamble, a length that does not match `bytes`, or a CRC mismatch
    /// ([`ProtocolError::Checksum`] with both values).
    pub fn decode(bytes: &[u8]) -> Result<Self, ProtocolError> {
        if bytes.len() < 7 {
            return Err(ProtocolError::Truncated { len: bytes.len() });
        }
        if bytes[..2] != PREAMBLE {
            return Err(ProtocolError::Preamble);
        }
        let n = usize::from(bytes[4]);
        if n > MAX_PAYLOAD {
            return Err(ProtocolError::PayloadTooLong { len: n });
        }
        if bytes.len() != 7 + n {
            return Err(ProtocolError::Truncated { len: bytes.len() });
        }
        let expected = crc16_ccitt_false(&bytes[2..5 + n]);
        let got = u16::from_le_bytes([bytes[5 + n], bytes[6 + n]]);
        if expected != got {
            return Err(ProtocolError::Checksum { expected, got });
        }
        Self::new(bytes[2], bytes[3], &bytes[5..5 + n])
    }
}

/// An encoded frame (at most [`MAX_FRAME`] bytes, no allocation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncodedFrame {
    bytes: [u8; MAX_FRAME],
    len: usize,
}

impl EncodedFrame {
    /// The bytes.
    #[must_use]
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// A request, host → pad.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// SET_TILT, angles in centidegrees.
    SetTilt {
        /// Pitch α (about y), centidegrees.
        pitch_cdeg: i16,
        /// Roll β (about x), centidegrees.
        roll_cdeg: i16,
    },
    /// PING.
    Ping,
    /// NEUTRAL.
    Neutral,
}

impl Request {
    /// The frame carrying this request.
    #[must_use]
    pub fn to_frame(&self, seq: u8) -> Frame {
        let (kind, payload, n) = match *self {
            Self::SetTilt {
                pitch_cdeg,
                roll_cdeg,
            } => {
                let mut p = [0u8; MAX_PAYLOAD];
                p[..2].copy_from_slice(&pitch_cdeg.to_le_bytes());
                p[2..4].copy_from_slice(&roll_cdeg.to_le_bytes());
                (msg::SET_TILT, p, 4)
            }
            Self::Ping => (msg::PING, [0; MAX_PAYLOAD], 0),
            Self::Neutral => (msg::NEUTRAL, [0; MAX_PAYLOAD], 0),
        };
        Frame {
            kind,
            seq,
            len: n,
            payload,
        }
    }

    /// The pad's reading of a frame with a good CRC: the request, or the NACK it earns
    /// (unknown type, a length that does not fit the type, the [`ANGLE_INVALID`] sentinel).
    ///
    /// # Errors
    /// The NACK code to answer with.
    pub fn from_frame(frame: &Frame) -> Result<Self, NackCode> {
        let p = frame.payload();
        match frame.kind {
            msg::SET_TILT => {
                let [p0, p1, r0, r1] = p else {
                    return Err(NackCode::BadLength);
                };
                let pitch_cdeg = i16::from_le_bytes([*p0, *p1]);
                let roll_cdeg = i16::from_le_bytes([*r0, *r1]);
                if pitch_cdeg == ANGLE_INVALID || roll_cdeg == ANGLE_INVALID {
                    return Err(NackCode::OutOfRange);
                }
                Ok(Self::SetTilt {
                    pitch_cdeg,
                    roll_cdeg,
                })
            }
            msg::PING | msg::NEUTRAL if !p.is_empty() => Err(NackCode::BadLength),
            msg::PING => Ok(Self::Ping),
            msg::NEUTRAL => Ok(Self::Neutral),
            _ => Err(NackCode::UnknownType),
        }
    }
}

/// A reply, pad → host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reply {
    /// ACK of a SET_TILT or NEUTRAL, with the target the pad is now moving to.
    Ack {
        /// Seq of the acknowledged request.
        acked_seq: u8,
        /// Applied pitch, centidegrees.
        pitch_cdeg: i16,
        /// Applied roll, centidegrees.
        roll_cdeg: i16,
    },
    /// NACK.
    Nack {
        /// Seq of the rejected request (as the pad read it).
        acked_seq: u8,
        /// Why.
        code: NackCode,
    },
    /// PONG.
    Pong {
        /// Protocol version.
        protocol: u8,
        /// Firmware version (major in the high byte).
        firmware: u16,
    },
}

impl Reply {
    /// The frame carrying this reply, with the request's `seq` in its header.
    #[must_use]
    pub fn to_frame(&self, seq: u8) -> Frame {
        let mut p = [0u8; MAX_PAYLOAD];
        let (kind, n) = match *self {
            Self::Ack {
                acked_seq,
                pitch_cdeg,
                roll_cdeg,
            } => {
                p[0] = acked_seq;
                p[1..3].copy_from_slice(&pitch_cdeg.to_le_bytes());
                p[3..5].copy_from_slice(&roll_cdeg.to_le_bytes());
                (msg::ACK, 5)
            }
            Self::Nack { acked_seq, code } => {
                p[0] = acked_seq;
                p[1] = code.code();
                (msg::NACK, 2)
            }
            Self::Pong { protocol, firmware } => {
                p[0] = protocol;
                p[1..3].copy_from_slice(&firmware.to_le_bytes());
                (msg::PONG, 3)
            }
        };
        Frame {
            kind,
            seq,
            len: n,
            payload: p,
        }
    }

    /// The host's reading of a frame with a good CRC.
    ///
    /// # Errors
    /// [`ProtocolError::UnexpectedType`] for a type that is not a reply,
    /// [`ProtocolError::PayloadLength`] for a payload that does not fit its type.
    pub fn from_frame(frame: &Frame) -> Result<Self, ProtocolError> {
        let p = frame.payload();
        let wrong = |expected| ProtocolError::PayloadLength {
            kind: frame.kind,
            expected,
            got: p.len(),
        };
        match frame.kind {
            msg::ACK => match *p {
                [acked_seq, p0, p1, r0, r1] => Ok(Self::Ack {
                    acked_seq,
                    pitch_cdeg: i16::from_le_bytes([p0, p1]),
                    roll_cdeg: i16::from_le_bytes([r0, r1]),
                }),
                _ => Err(wrong(5)),
            },
            msg::NACK => match *p {
                [acked_seq, code] => Ok(Self::Nack {
                    acked_seq,
                    code: NackCode::from_code(code),
                }),
                _ => Err(wrong(2)),
            },
            msg::PONG => match *p {
                [protocol, f0, f1] => Ok(Self::Pong {
                    protocol,
                    firmware: u16::from_le_bytes([f0, f1]),
                }),
                _ => Err(wrong(3)),
            },
            kind => Err(ProtocolError::UnexpectedType { kind }),
        }
    }
}

/// What the streaming decoder found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeEvent {
    /// A whole frame with a good CRC.
    Frame(Frame),
    /// A whole frame whose CRC does not match; `seq` is as received (maybe damaged too).
    BadCrc {
        /// The seq byte of the damaged frame.
        seq: u8,
    },
    /// A header whose `len` exceeds [`MAX_PAYLOAD`].
    BadLength {
        /// The seq byte of the header.
        seq: u8,
        /// The announced length.
        len: u8,
    },
}

/// Streaming frame decoder, byte by byte, with bounded memory (one frame).
///
/// It hunts for the preamble, reads the header, and once `7 + len` bytes are in checks
/// the CRC. After any failure it drops only the first byte and rescans what it holds, so
/// a real frame that begins inside garbage or inside a damaged frame is still found as
/// soon as its last byte arrives (or, if a false header still holds it, once that
/// header's announced length has passed). This is the firmware's decoder, byte for byte.
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    n: usize,
}

impl Decoder {
    /// An empty decoder.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets any partial frame.
    pub fn reset(&mut self) {
        self.n = 0;
    }

    /// Bytes held that may still start a frame.
    #[must_use]
    pub fn pending(&self) -> usize {
        self.n
    }

    /// Feeds one byte; `sink` is called for every event it completes (usually none or
    /// one, but a rescan after a failure can complete more).
    pub fn push(&mut self, byte: u8, sink: &mut impl FnMut(DecodeEvent)) {
        // The buffer never holds a whole frame between calls, so there is room.
        self.buf[self.n] = byte;
        self.n += 1;
        loop {
            if self.n == 0 {
                return;
            }
            if self.buf[0] != PREAMBLE[0] {
                self.drop_front(1);
                continue;
            }
            if self.n < 2 {
                return;
            }
            if self.buf[1] != PREAMBLE[1] {
                self.drop_front(1);
                continue;
            }
            if self.n < 5 {
                return;
            }
            let len = self.buf[4];
            if usize::from(len) > MAX_PAYLOAD {
                sink(DecodeEvent::BadLength {
                    seq: self.buf[3],
                    len,
                });
                self.drop_front(1);
                continue;
            }
            let total = 7 + usize::from(len);
            if self.n < total {
                return;
            }
            match Frame::decode(&self.buf[..total]) {
                Ok(frame) => {
                    sink(DecodeEvent::Frame(frame));
                    self.drop_front(total);
                }
                Err(_) => {
                    sink(DecodeEvent::BadCrc { seq: self.buf[3] });
                    self.drop_front(1);
                }
            }
        }
    }

    /// Feeds a slice of bytes.
    pub fn feed(&mut self, bytes: &[u8], sink: &mut impl FnMut(DecodeEvent)) {
        for &b in bytes {
            self.push(b, sink);
        }
    }

    fn drop_front(&mut self, count: usize) {
        self.buf.copy_within(count..self.n, 0);
        self.n -= count;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events(bytes: &[u8]) -> Vec<DecodeEvent> {
        let mut out = Vec::new();
        Decoder::new().feed(bytes, &mut |e| out.push(e));
        out
    }

    #[test]
    fn set_tilt_bytes_are_as_specified() {
        let f = Request::SetTilt {
            pitch_cdeg: 4000,
            roll_cdeg: -6000,
        }
        .to_frame(8);
        let bytes = f.encode();
        // Checked against the firmware's reply in the simavr run: a0 0f = 4000, 90 e8 = -6000.
        assert_eq!(
            &bytes.as_slice()[..9],
            &[0xAA, 0x55, 0x01, 0x08, 0x04, 0xA0, 0x0F, 0x90, 0xE8]
        );
        let crc = crc16_ccitt_false(&bytes.as_slice()[2..9]);
        assert_eq!(&bytes.as_slice()[9..], &crc.to_le_bytes());
        assert_eq!(Frame::decode(bytes.as_slice()), Ok(f));
        assert_eq!(
            Request::from_frame(&f),
            Ok(Request::SetTilt {
                pitch_cdeg: 4000,
                roll_cdeg: -6000
            })
        );
    }

    #[test]
    fn firmware_pong_and_ack_decode() {
        // Bytes captured from the firmware running in simavr (PING seq 7, SET_TILT seq 8
        // with pitch 40.12 deg, roll -90 deg).
        let captured = [
            0xaa, 0x55, 0x83, 0x07, 0x03, 0x01, 0x00, 0x01, 0xc9, 0xcf, 0xaa, 0x55, 0x81, 0x08,
            0x05, 0x08, 0xa0, 0x0f, 0x90, 0xe8, 0x67, 0xfb,
        ];
        let ev = events(&captured);
        assert_eq!(ev.len(), 2);
        let DecodeEvent::Frame(pong) = ev[0] else {
            panic!("{ev:?}")
        };
        assert_eq!(pong.seq(), 7);
        assert_eq!(
            Reply::from_frame(&pong),
            Ok(Reply::Pong {
                protocol: 1,
                firmware: 0x0100
            })
        );
        let DecodeEvent::Frame(ack) = ev[1] else {
            panic!("{ev:?}")
        };
        assert_eq!(
            Reply::from_frame(&ack),
            Ok(Reply::Ack {
                acked_seq: 8,
                pitch_cdeg: 4000,
                roll_cdeg: -6000
            })
        );
    }

    #[test]
    fn requests_and_replies_round_trip() {
        let requests = [
            Request::SetTilt {
                pitch_cdeg: -1234,
                roll_cdeg: 50,
            },
            Request::Ping,
            Request::Neutral,
        ];
        for (i, r) in requests.iter().enumerate() {
            let f = r.to_frame(i as u8);
            assert_eq!(Frame::decode(f.encode().as_slice()), Ok(f));
            assert_eq!(Request::from_frame(&f), Ok(*r));
        }
        let replies = [
            Reply::Ack {
                acked_seq: 3,
                pitch_cdeg: -6000,
                roll_cdeg: 6000,
            },
            Reply::Nack {
                acked_seq: 4,
                code: NackCode::OutOfRange,
            },
            Reply::Pong {
                protocol: 1,
                firmware: 0x0102,
            },
        ];
        for r in replies {
            let f = r.to_frame(9);
            assert_eq!(
                Reply::from_frame(&Frame::decode(f.encode().as_slice()).unwrap()),
                Ok(r)
            );
        }
    }

    #[test]
    fn pad_side_validation() {
        let f = Frame::new(msg::SET_TILT, 1, &[0, 0, 0]).unwrap();
        assert_eq!(Request::from_frame(&f), Err(NackCode::BadLength));
        let f = Frame::new(msg::PING, 1, &[0]).unwrap();
        assert_eq!(Request::from_frame(&f), Err(NackCode::BadLength));
        let f = Frame::new(0x55, 1, &[]).unwrap();
        assert_eq!(Request::from_frame(&f), Err(NackCode::UnknownType));
        let f = Frame::new(msg::ACK, 1, &[1, 0, 0, 0, 0]).unwrap();
        assert_eq!(Request::from_frame(&f), Err(NackCode::UnknownType));
        let f = Request::SetTilt {
            pitch_cdeg: 0,
            roll_cdeg: ANGLE_INVALID,
        }
        .to_frame(2);
        assert_eq!(Request::from_frame(&f), Err(NackCode::OutOfRange));
        // Anything else is a number the pad clamps, not an error.
        let f = Request::SetTilt {
            pitch_cdeg: i16::MAX,
            roll_cdeg: i16::MIN + 1,
        }
        .to_frame(2);
        assert!(Request::from_frame(&f).is_ok());
    }

    #[test]
    fn decode_errors_are_typed() {
        let good = Request::Ping.to_frame(3).encode();
        let mut bad = good.as_slice().to_vec();
        bad[5] ^= 0x01;
        let expected = crc16_ccitt_false(&bad[2..5]);
        assert_eq!(
            Frame::decode(&bad),
            Err(ProtocolError::Checksum {
                expected,
                got: u16::from_le_bytes([bad[5], bad[6]])
            })
        );
        assert_eq!(
            Frame::decode(&bad[..6]),
            Err(ProtocolError::Truncated { len: 6 })
        );
        assert!(matches!(
            Frame::new(1, 1, &[0; 9]),
            Err(ProtocolError::PayloadTooLong { len: 9 })
        ));
        let f = Frame::new(msg::ACK, 1, &[1, 2]).unwrap();
        assert!(matches!(
            Reply::from_frame(&f),
            Err(ProtocolError::PayloadLength {
                kind: 0x81,
                expected: 5,
                got: 2
            })
        ));
    }

    #[test]
    fn decoder_resynchronises_after_garbage_and_damage() {
        let a = Request::Ping.to_frame(1).encode();
        let b = Request::SetTilt {
            pitch_cdeg: 100,
            roll_cdeg: 200,
        }
        .to_frame(2)
        .encode();
        let mut stream = vec![0x00, 0xAA, 0xAA, 0x55, 0x01]; // garbage, with a false start
        // A SET_TILT header cut short: its announced payload swallows the next frame's
        // first bytes; the rescan still finds frame `a`.
        stream.extend_from_slice(&b.as_slice()[..6]);
        stream.extend_from_slice(a.as_slice());
        stream.extend_from_slice(&[0xAA, 0x55, 0x01, 0x09, 0xFF]); // bad length
        stream.extend_from_slice(b.as_slice());
        stream.extend_from_slice(&[0u8; MAX_FRAME]); // flush any false header
        let frames: Vec<u8> = events(&stream)
            .into_iter()
            .filter_map(|e| match e {
                DecodeEvent::Frame(f) => Some(f.seq()),
                _ => None,
            })
            .collect();
        assert_eq!(frames, vec![1, 2]);
        let ev = events(&stream);
        assert!(ev.contains(&DecodeEvent::BadLength {
            seq: 0x09,
            len: 0xFF
        }));
        assert!(ev.iter().any(|e| matches!(e, DecodeEvent::BadCrc { .. })));
    }
}
