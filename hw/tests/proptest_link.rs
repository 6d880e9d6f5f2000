//! Property tests: whatever the byte stream, the pad applies exactly the commands that
//! reached it intact, and the host never sends a command outside the pad's limits.
#![allow(clippy::unwrap_used)]

use dmpc_hw::emulator::{EmulatedTransport, PadEmulator};
use dmpc_hw::pad_model::{LIMIT_CDEG, QUANTUM_CDEG, quantise_cdeg};
use dmpc_hw::protocol::{DecodeEvent, Decoder, MAX_FRAME, Request};
use dmpc_hw::{HwError, Pad, PadConfig};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

/// What happens to one frame on the wire.
#[derive(Debug, Clone)]
enum Damage {
    None,
    /// Up to three flipped bits anywhere in the frame: CRC-16 detects all of them.
    Bits(Vec<usize>),
    /// A burst of up to 16 bits: CRC-16 detects all of them.
    Burst {
        start: usize,
        pattern: u16,
    },
    /// The frame's tail is lost (the next bytes take its place).
    Truncate(usize),
    /// Random bytes before the frame.
    GarbageBefore(Vec<u8>),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        3 => Just(Damage::None),
        2 => prop::collection::vec(0usize..88, 1..=3).prop_map(Damage::Bits),
        1 => (0usize..88, 1u16..).prop_map(|(start, pattern)| Damage::Burst { start, pattern }),
        1 => (1usize..11).prop_map(Damage::Truncate),
        2 => prop::collection::vec(any::<u8>(), 1..24).prop_map(Damage::GarbageBefore),
    ]
}

fn flip(bytes: &mut [u8], bit: usize) {
    let bit = bit % (bytes.len() * 8);
    bytes[bit / 8] ^= 1 << (bit % 8);
}

/// Applies `damage` to a frame; returns whether the frame still arrives intact.
fn transmit(frame: &[u8], damage: &Damage, wire: &mut Vec<u8>) -> bool {
    let mut bytes = frame.to_vec();
    let intact = match damage {
        Damage::None => true,
        Damage::Bits(bits) => {
            let mut unique = bits.clone();
            unique.sort_unstable();
            unique.dedup();
            for &b in &unique {
                flip(&mut bytes, b);
            }
            false
        }
        Damage::Burst { start, pattern } => {
            // The 16-bit pattern (first and last bit set somewhere inside) at `start`.
            let start = start % (bytes.len() * 8 - 16);
            for i in 0..16 {
                if pattern >> i & 1 == 1 {
                    flip(&mut bytes, start + i);
                }
            }
            false
        }
        Damage::Truncate(keep) => {
            bytes.truncate(*keep);
            false
        }
        Damage::GarbageBefore(g) => {
            wire.extend_from_slice(g);
            true
        }
    };
    wire.extend_from_slice(&bytes);
    intact
}

fn seeded(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(6),
        failure_persistence: None,
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(seeded(512))]

    /// No damaged command is ever applied, every intact one is (the decoder
    /// resynchronises), in order, clamped and quantised, however the bytes are chunked.
    #[test]
    fn only_intact_commands_are_applied(
        commands in prop::collection::vec((any::<i16>(), any::<i16>(), damage()), 1..24),
        chunk in 1usize..20,
    ) {
        let mut wire = Vec::new();
        let mut expected = Vec::new();
        for (seq, (pitch, roll, dmg)) in commands.iter().enumerate() {
            // i16::MIN is the NaN sentinel (NACK 4); keep the data numeric.
            let (pitch, roll) = ((*pitch).max(-32767), (*roll).max(-32767));
            let seq = seq as u8;
            let frame = Request::SetTilt { pitch_cdeg: pitch, roll_cdeg: roll }.to_frame(seq).encode();
            if transmit(frame.as_slice(), dmg, &mut wire) {
                expected.push((seq, [quantise_cdeg(pitch), quantise_cdeg(roll)]));
            }
        }
        // Trailing silence-like bytes let a false header holding the last frame fail.
        wire.extend_from_slice(&[0u8; MAX_FRAME]);
        let mut pad = PadEmulator::new();
        for piece in wire.chunks(chunk) {
            pad.receive(piece);
        }
        let applied: Vec<(u8, [i16; 2])> = pad.applied().iter().map(|a| (a.seq, a.target_cdeg)).collect();
        prop_assert_eq!(applied, expected);
    }

    /// Random bytes never panic the decoder, and nothing it reports as a frame has a bad
    /// CRC (each one re-encodes to the bytes that carried it).
    #[test]
    fn random_bytes_never_yield_a_bad_frame(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut n_frames = 0;
        let mut decoder = Decoder::new();
        let mut ok = true;
        for (i, &b) in bytes.iter().enumerate() {
            decoder.push(b, &mut |e| {
                if let DecodeEvent::Frame(f) = e {
                    n_frames += 1;
                    let enc = f.encode();
                    let len = enc.as_slice().len();
                    ok &= i + 1 >= len && bytes[i + 1 - len..=i] == *enc.as_slice();
                }
            });
            prop_assert!(decoder.pending() < MAX_FRAME);
        }
        prop_assert!(ok);
        let mut pad = PadEmulator::new();
        pad.receive(&bytes);
        prop_assert!(pad.applied().len() <= n_frames);
    }

    /// Whatever the f64 input, what leaves the host is within ±60° on the 0.5° grid, and
    /// non-finite input sends nothing.
    #[test]
    fn the_host_never_sends_an_out_of_range_command(
        pitch in prop_oneof![any::<f64>(), -2.0f64..2.0, Just(f64::NAN), Just(f64::INFINITY)],
        roll in prop_oneof![any::<f64>(), -2.0f64..2.0, Just(f64::NEG_INFINITY)],
    ) {
        let mut pad = Pad::new(EmulatedTransport::new(), PadConfig::default()).unwrap();
        let result = pad.set_tilt(pitch, roll);
        let written = std::mem::take(&mut pad.transport_mut().written);
        if !(pitch.is_finite() && roll.is_finite()) {
            let non_finite = matches!(result, Err(HwError::NonFinite { .. }));
            prop_assert!(non_finite);
            prop_assert!(written.is_empty());
            return Ok(());
        }
        let applied = result.unwrap();
        let mut frames = Vec::new();
        Decoder::new().feed(&written, &mut |e| frames.push(e));
        prop_assert_eq!(frames.len(), 1);
        let DecodeEvent::Frame(f) = frames[0] else { panic!("{:?}", frames[0]) };
        let Ok(Request::SetTilt { pitch_cdeg, roll_cdeg }) = Request::from_frame(&f) else { panic!("{f:?}") };
        for (c, x) in [(pitch_cdeg, pitch), (roll_cdeg, roll)] {
            prop_assert!(c.abs() <= LIMIT_CDEG && c % QUANTUM_CDEG == 0);
            let clamped = x.to_degrees().clamp(-60.0, 60.0) * 100.0;
            prop_assert!((f64::from(c) - clamped).abs() <= 25.0 + 1e-9, "{c} from {x}");
        }
        prop_assert_eq!((applied.pitch_cdeg, applied.roll_cdeg), (pitch_cdeg, roll_cdeg));
    }
}
