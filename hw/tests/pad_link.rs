//! The host driver against the emulator: in memory on a simulated clock (deterministic
//! timeouts, retries, faults, watchdog, unplugging) and through a pseudo-terminal with
//! the real serial-port transport (every message type, disconnect and reconnect).
#![allow(clippy::unwrap_used)]

mod common;

use std::io;
use std::path::PathBuf;
use std::time::Duration;

use common::read_reply;

use dmpc_hw::emulator::{EmulatedTransport, PadEmulator, PtyEmulator};
use dmpc_hw::protocol::{DecodeEvent, Decoder, Frame, NackCode, Reply, Request, msg};
use dmpc_hw::{HwError, Pad, PadConfig, SerialTransport, Transport};

fn pad() -> Pad<EmulatedTransport> {
    Pad::new(EmulatedTransport::new(), PadConfig::default()).unwrap()
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Every frame the host wrote, decoded.
fn sent_frames(written: &[u8]) -> Vec<Frame> {
    let mut frames = Vec::new();
    Decoder::new().feed(written, &mut |e| match e {
        DecodeEvent::Frame(f) => frames.push(f),
        other => panic!("the host wrote a damaged frame: {other:?}"),
    });
    frames
}

#[test]
fn ping_set_tilt_neutral_in_memory() {
    let mut pad = pad();
    let pong = pad.ping().unwrap();
    assert_eq!((pong.protocol, pong.firmware), (1, 0x0100));
    let a = pad.set_tilt(deg(12.3), deg(-70.0)).unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (1250, -6000));
    assert!((a.pitch_rad() - deg(12.5)).abs() < 1e-12);
    assert!((a.roll_rad() + deg(60.0)).abs() < 1e-12);
    let n = pad.neutral().unwrap();
    assert_eq!((n.pitch_cdeg, n.roll_cdeg), (0, 0));
    let stats = *pad.stats();
    assert_eq!((stats.requests, stats.attempts, stats.timeouts), (3, 3, 0));
    let emu = &pad.transport_mut().emulator;
    assert_eq!(emu.applied().len(), 2);
    assert_eq!(emu.applied()[0].target_cdeg, [1250, -6000]);
    assert_eq!(emu.applied()[1].request, Request::Neutral);
}

/// A device on the pad's port that ACKs every request with the given angles (a foreign or
/// faulty firmware; the real one never reports beyond ±60°).
struct LyingPad {
    ack_cdeg: [i16; 2],
    inbox: Vec<u8>,
}

impl Transport for LyingPad {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        for f in sent_frames(bytes) {
            let reply = Reply::Ack {
                acked_seq: f.seq(),
                pitch_cdeg: self.ack_cdeg[0],
                roll_cdeg: self.ack_cdeg[1],
            };
            self.inbox
                .extend_from_slice(reply.to_frame(f.seq()).encode().as_slice());
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], _timeout: Duration) -> io::Result<usize> {
        let n = buf.len().min(self.inbox.len());
        buf[..n].copy_from_slice(&self.inbox[..n]);
        self.inbox.drain(..n);
        Ok(n)
    }

    fn reconnect(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn an_ack_beyond_60_degrees_is_a_typed_error_naming_the_value() {
    for (ack, axis, cdeg) in [
        ([7500, 0], "pitch", 7500),
        ([0, -6050], "roll", -6050),
        ([i16::MIN, 0], "pitch", i16::MIN),
    ] {
        let lying = LyingPad {
            ack_cdeg: ack,
            inbox: Vec::new(),
        };
        let mut pad = Pad::new(lying, PadConfig::default()).unwrap();
        for result in [pad.set_tilt(deg(10.0), 0.0), pad.neutral()] {
            let e = result.unwrap_err();
            assert!(
                matches!(e, HwError::AckOutOfRange { axis: a, cdeg: c } if a == axis && c == cdeg),
                "ACK {ack:?}: {e:?}"
            );
            let text = e.to_string();
            assert!(
                text.contains(&format!("{}°", f64::from(cdeg) / 100.0)),
                "{text}"
            );
        }
    }
    // The edge of the range is a valid report.
    let lying = LyingPad {
        ack_cdeg: [6000, -6000],
        inbox: Vec::new(),
    };
    let mut pad = Pad::new(lying, PadConfig::default()).unwrap();
    let a = pad.set_tilt(deg(70.0), deg(-70.0)).unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (6000, -6000));
}

#[test]
fn wait_ready_pings_through_a_booting_pad() {
    let mut pad = pad();
    // A pad that is still booting: silent for the first 5 requests.
    pad.transport_mut().emulator.faults.drop_replies = 5;
    let pong = pad.wait_ready(Duration::from_secs(2)).unwrap();
    assert_eq!(pong.protocol, 1);
    assert_eq!(pad.stats().timeouts, 5);
    // One that never answers: a timeout once the boot time has passed.
    let mut pad = self::pad();
    pad.transport_mut().emulator.faults.drop_replies = u32::MAX;
    assert!(matches!(
        pad.wait_ready(Duration::from_secs(1)),
        Err(HwError::Timeout { .. })
    ));
    assert!(pad.transport_mut().emulator.now() >= Duration::from_secs(1));
}

#[test]
fn nan_and_infinity_are_typed_errors_and_send_nothing() {
    let mut pad = pad();
    for (p, r) in [
        (f64::NAN, 0.0),
        (0.0, f64::NAN),
        (f64::INFINITY, 0.0),
        (0.0, f64::NEG_INFINITY),
    ] {
        let err = pad.set_tilt(p, r).unwrap_err();
        assert!(matches!(err, HwError::NonFinite { .. }), "{err}");
    }
    let err = pad.set_tilt(0.0, f64::NAN).unwrap_err();
    assert!(err.to_string().contains("roll"), "{err}");
    assert!(pad.transport_mut().written.is_empty());
}

#[test]
fn lost_replies_are_retried_with_fresh_sequence_numbers() {
    let mut pad = pad();
    pad.transport_mut().emulator.faults.drop_replies = 2;
    let a = pad.set_tilt(deg(10.0), 0.0).unwrap();
    assert_eq!(a.pitch_cdeg, 1000);
    let s = *pad.stats();
    assert_eq!((s.attempts, s.timeouts), (3, 2));
    // Each attempt waited its full timeout on the simulated clock.
    let emu = &pad.transport_mut().emulator;
    assert_eq!(emu.now(), Duration::from_millis(200));
    let seqs: Vec<u8> = emu.applied().iter().map(|a| a.seq).collect();
    assert_eq!(seqs, vec![1, 2, 3]);
}

#[test]
fn a_silent_pad_times_out_after_all_attempts() {
    let mut pad = Pad::new(
        EmulatedTransport::new(),
        PadConfig {
            timeout: Duration::from_millis(30),
            retries: 2,
            ..PadConfig::default()
        },
    )
    .unwrap();
    pad.transport_mut().emulator.faults.drop_replies = u32::MAX;
    let err = pad.ping().unwrap_err();
    assert!(
        matches!(err, HwError::Timeout { attempts: 3, timeout } if timeout == Duration::from_millis(30)),
        "{err}"
    );
    assert_eq!(
        pad.transport_mut().emulator.now(),
        Duration::from_millis(90)
    );
    assert!(
        Pad::new(
            EmulatedTransport::new(),
            PadConfig {
                timeout: Duration::ZERO,
                ..PadConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn damaged_and_stale_replies_and_garbage_are_skipped() {
    let mut pad = pad();
    pad.transport_mut().emulator.faults.corrupt_replies = 1;
    assert_eq!(pad.set_tilt(deg(5.0), deg(5.0)).unwrap().pitch_cdeg, 500);
    assert_eq!(pad.stats().timeouts, 1);
    assert!(pad.stats().damaged_frames >= 1);

    let mut pad = self::pad();
    pad.transport_mut().emulator.faults.stale_replies = 1;
    // The stale ACK (seq 0, 12.34°) comes first and must not be taken for the answer.
    let a = pad.set_tilt(deg(-20.0), 0.0).unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (-2000, 0));
    assert_eq!(pad.stats().stale_replies, 1);
    assert_eq!(pad.stats().attempts, 1);

    let mut pad = self::pad();
    // Garbage with a false preamble and a header announcing a long payload before
    // every reply.
    pad.transport_mut().emulator.faults.garbage = vec![0x00, 0xAA, 0x55, 0x81, 0x07, 0x05, 0x13];
    for k in 0..5 {
        let a = pad.set_tilt(deg(f64::from(k)), 0.0).unwrap();
        assert_eq!(a.pitch_cdeg, k * 100);
    }
    assert_eq!(pad.stats().attempts, 5);
}

/// Damages the first `remaining` frames the host writes.
struct Damaging<T> {
    inner: T,
    remaining: u32,
    bit: usize,
}

impl<T: Transport> Transport for Damaging<T> {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if self.remaining == 0 {
            return self.inner.write_all(bytes);
        }
        self.remaining -= 1;
        let mut bad = bytes.to_vec();
        let bit = self.bit % (bad.len() * 8);
        bad[bit / 8] ^= 1 << (bit % 8);
        self.inner.write_all(&bad)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.inner.read(buf, timeout)
    }
    fn reconnect(&mut self) -> io::Result<()> {
        self.inner.reconnect()
    }
    fn pause(&mut self, d: Duration) {
        self.inner.pause(d);
    }
    fn now(&self) -> std::time::Instant {
        self.inner.now()
    }
}

#[test]
fn a_request_damaged_on_the_way_is_nacked_and_retried() {
    // Bit 57 is in the pitch's low byte: the pad sees a bad CRC and answers NACK 1.
    let mut pad = Pad::new(
        Damaging {
            inner: EmulatedTransport::new(),
            remaining: 1,
            bit: 57,
        },
        PadConfig::default(),
    )
    .unwrap();
    let a = pad.set_tilt(deg(33.0), deg(-1.0)).unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (3300, -100));
    let s = *pad.stats();
    assert_eq!((s.attempts, s.nacks_retried, s.timeouts), (2, 1, 0));
    let emu = &pad.transport_mut().inner.emulator;
    assert_eq!(emu.applied().len(), 1, "the damaged frame was not applied");
    assert_eq!(emu.applied()[0].target_cdeg, [3300, -100]);

    // Damaged every time: a typed error naming the pad's complaint.
    let mut pad = Pad::new(
        Damaging {
            inner: EmulatedTransport::new(),
            remaining: u32::MAX,
            bit: 60,
        },
        PadConfig::default(),
    )
    .unwrap();
    let err = pad.ping().unwrap_err();
    assert!(
        matches!(err, HwError::Timeout { .. } | HwError::Corrupted { .. }),
        "{err}"
    );
    assert!(pad.transport_mut().inner.emulator.applied().is_empty());
}

#[test]
fn watchdog_levels_the_pad_500_ms_after_the_last_command() {
    let mut pad = pad();
    pad.set_tilt(deg(30.0), deg(-10.0)).unwrap();
    let emu = &mut pad.transport_mut().emulator;
    // 30° at 2.7° per 20 ms frame: 12 frames (240 ms).
    emu.advance(Duration::from_millis(240));
    assert_eq!(emu.model().position_cdeg(), [3000, -1000]);
    emu.advance(Duration::from_millis(260)); // 500 ms after the command
    assert_eq!(emu.model().position_cdeg(), [3000, -1000]);
    emu.advance(Duration::from_millis(20)); // frame 26: levelling starts
    assert_eq!(emu.model().position_cdeg(), [2730, -730]);
    emu.advance(Duration::from_millis(400));
    assert_eq!(emu.model().position_cdeg(), [0, 0]);

    // Commands every 100 ms hold the pad where it is.
    for _ in 0..20 {
        pad.set_tilt(deg(15.0), 0.0).unwrap();
        pad.transport_mut()
            .emulator
            .advance(Duration::from_millis(100));
    }
    assert_eq!(
        pad.transport_mut().emulator.model().position_cdeg(),
        [1500, 0]
    );
}

#[test]
fn an_unplugged_pad_is_a_typed_error_and_the_link_comes_back() {
    let mut pad = pad();
    pad.ping().unwrap();
    pad.transport_mut().unplug();
    let err = pad.set_tilt(deg(10.0), 0.0).unwrap_err();
    assert!(
        matches!(err, HwError::Disconnected { attempts: 4, .. }),
        "{err}"
    );
    assert_eq!(pad.stats().reconnects, 0);
    // Back, but the first reconnection attempt still fails (USB re-enumeration).
    pad.transport_mut().plug();
    pad.transport_mut().failing_reconnects = 1;
    let a = pad.set_tilt(deg(10.0), 0.0).unwrap();
    assert_eq!(a.pitch_cdeg, 1000);
    assert_eq!(pad.stats().reconnects, 1);
}

fn link_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dmpc-hw-{}-{name}", std::process::id()))
}

fn fast_config() -> PadConfig {
    PadConfig {
        timeout: Duration::from_millis(200),
        retries: 3,
        reconnect_backoff: Duration::from_millis(20),
    }
}

#[test]
fn every_message_type_through_a_pty() {
    let emu = PtyEmulator::spawn(link_path("messages")).unwrap();
    let path = emu.path().to_str().unwrap().to_owned();
    let mut pad = Pad::new(SerialTransport::open(&path).unwrap(), fast_config()).unwrap();
    let pong = pad.ping().unwrap();
    assert_eq!((pong.protocol, pong.firmware), (1, 0x0100));
    let a = pad.set_tilt(deg(-45.26), deg(90.0)).unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (-4550, 6000));
    assert_eq!(
        emu.with_emulator(|e| e.model().target_cdeg()),
        [-4550, 6000]
    );
    let n = pad.neutral().unwrap();
    assert_eq!((n.pitch_cdeg, n.roll_cdeg), (0, 0));
    drop(pad);

    // Raw frames the driver never sends: each earns its NACK and changes nothing.
    let mut port = SerialTransport::open(&path).unwrap();
    let applied_before = emu.with_emulator(|e| e.applied().len());
    let set = Request::SetTilt {
        pitch_cdeg: 1000,
        roll_cdeg: 0,
    }
    .to_frame(40)
    .encode();
    let mut bad_crc = set.as_slice().to_vec();
    bad_crc[9] ^= 0xFF;
    let cases: Vec<(Vec<u8>, u8, NackCode)> = vec![
        (bad_crc, 40, NackCode::BadCrc),
        (
            Frame::new(msg::SET_TILT, 41, &[1, 2, 3])
                .unwrap()
                .encode()
                .as_slice()
                .to_vec(),
            41,
            NackCode::BadLength,
        ),
        (
            Frame::new(0x07, 42, &[])
                .unwrap()
                .encode()
                .as_slice()
                .to_vec(),
            42,
            NackCode::UnknownType,
        ),
        (
            Request::SetTilt {
                pitch_cdeg: i16::MIN,
                roll_cdeg: 0,
            }
            .to_frame(43)
            .encode()
            .as_slice()
            .to_vec(),
            43,
            NackCode::OutOfRange,
        ),
        (vec![0xAA, 0x55, 0x01, 44, 200], 44, NackCode::BadLength),
    ];
    for (bytes, seq, code) in cases {
        port.write_all(&bytes).unwrap();
        let reply = read_reply(&mut port);
        assert_eq!(reply.0, seq);
        assert_eq!(
            reply.1,
            Reply::Nack {
                acked_seq: seq,
                code
            }
        );
    }
    assert_eq!(emu.with_emulator(|e| e.applied().len()), applied_before);
    // An out-of-range value that is a number is clamped and ACKed with what was applied.
    port.write_all(
        Request::SetTilt {
            pitch_cdeg: 9000,
            roll_cdeg: -32767,
        }
        .to_frame(45)
        .encode()
        .as_slice(),
    )
    .unwrap();
    assert_eq!(
        read_reply(&mut port),
        (
            45,
            Reply::Ack {
                acked_seq: 45,
                pitch_cdeg: 6000,
                roll_cdeg: -6000
            }
        )
    );
}

#[test]
fn reconnects_after_the_pty_disappears() {
    let emu = PtyEmulator::spawn(link_path("replug")).unwrap();
    let path = emu.path().to_str().unwrap().to_owned();
    let mut pad = Pad::new(SerialTransport::open(&path).unwrap(), fast_config()).unwrap();
    pad.set_tilt(deg(20.0), 0.0).unwrap();
    emu.unplug().unwrap();
    assert!(!emu.path().exists());
    let err = pad.ping().unwrap_err();
    assert!(matches!(err, HwError::Disconnected { .. }), "{err}");
    emu.plug().unwrap();
    let pong = pad.ping().unwrap();
    assert_eq!(pong.protocol, 1);
    assert_eq!(pad.stats().reconnects, 1);
    let a = pad.set_tilt(deg(-20.0), 0.0).unwrap();
    assert_eq!(a.pitch_cdeg, -2000);
    // The emulator kept its state across the replug (the Uno would have reset; the
    // emulator models the pad, not the USB bridge).
    assert_eq!(emu.with_emulator(|e| e.applied().len()), 2);
}

#[test]
fn the_pty_emulator_runs_on_the_real_clock() {
    let emu = PtyEmulator::spawn(link_path("clock")).unwrap();
    let mut pad = Pad::new(
        SerialTransport::open(emu.path().to_str().unwrap()).unwrap(),
        fast_config(),
    )
    .unwrap();
    pad.set_tilt(deg(54.0), 0.0).unwrap(); // 20 frames
    std::thread::sleep(Duration::from_millis(150));
    pad.ping().unwrap(); // lets the emulator thread catch up with the clock
    let p = emu.with_emulator(|e| e.model().position_cdeg()[0]);
    assert!(
        (1890..=5400).contains(&p),
        "{p}: 7 or more frames of 270 after 150 ms"
    );
    std::thread::sleep(Duration::from_millis(1000));
    pad.ping().unwrap();
    // The watchdog has levelled it (500-520 ms after the command, then 20 frames).
    assert_eq!(emu.with_emulator(|e| e.model().position_cdeg()), [0, 0]);
}

#[test]
fn emulator_state_is_independent_of_how_bytes_are_chunked() {
    let stream: Vec<u8> = (0..30u8)
        .flat_map(|k| {
            Request::SetTilt {
                pitch_cdeg: i16::from(k) * 123 - 1800,
                roll_cdeg: 77 * i16::from(k),
            }
            .to_frame(k)
            .encode()
            .as_slice()
            .to_vec()
        })
        .collect();
    let mut whole = PadEmulator::new();
    let out_whole = whole.receive(&stream);
    let mut bytewise = PadEmulator::new();
    let out_bytewise: Vec<u8> = stream
        .iter()
        .flat_map(|b| bytewise.receive(&[*b]))
        .collect();
    assert_eq!(out_whole, out_bytewise);
    assert_eq!(whole.applied(), bytewise.applied());
    assert_eq!(whole.applied().len(), 30);
    assert_eq!(sent_frames(&out_whole).len(), 30);
}

#[test]
fn a_manual_clock_moves_only_when_told() {
    use dmpc_hw::emulator::EmulatorClock;
    let emu = PtyEmulator::spawn_with_clock(link_path("manual"), EmulatorClock::Manual).unwrap();
    let handle = emu.handle();
    let path = emu.path().to_str().unwrap().to_owned();
    let mut pad = Pad::new(SerialTransport::open(&path).unwrap(), fast_config()).unwrap();
    pad.set_tilt(deg(10.0), 0.0).unwrap();
    std::thread::sleep(Duration::from_millis(100)); // real time passes; the pad's does not
    assert_eq!(handle.with_emulator(|e| e.model().position_cdeg()), [0, 0]);
    assert_eq!(handle.with_emulator(|e| e.now()), Duration::ZERO);
    // 40 ms: two servo frames of 2.7°.
    handle.with_emulator(|e| e.advance_to(Duration::from_millis(40)));
    assert_eq!(emu.with_emulator(|e| e.model().position_cdeg()), [540, 0]);
    // The watchdog runs on that clock too: levelled 0.5 s after the command.
    handle.with_emulator(|e| e.advance_to(Duration::from_millis(1000)));
    assert_eq!(emu.with_emulator(|e| e.model().target_cdeg()), [0, 0]);
}
