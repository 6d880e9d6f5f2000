//! # dmpc-hw
//!
//! Drivers for the real testbed (SPEC sections 1 and 11): the tilting pad's serial protocol
//! (host ↔ Arduino Uno, CRC-16/CCITT-FALSE framed), its firmware, the Crazyflie 2.1 link,
//! motion-capture pose input and the ground robot's velocity commands.
//!
//! This crate is filled by the hardware issue; it depends on `dmpc` for types only and
//! never on the solver. Until then it exposes the protocol constants every driver shares.

#![warn(missing_docs)]

/// Serial baud rate of the tilting pad (8N1).
pub const PAD_BAUD: u32 = 115_200;

/// Frame preamble of the tilting-pad protocol.
pub const PAD_PREAMBLE: [u8; 2] = [0xAA, 0x55];

#[cfg(test)]
mod tests {
    #[test]
    fn protocol_constants_match_the_spec() {
        assert_eq!(super::PAD_BAUD, 115_200);
        assert_eq!(super::PAD_PREAMBLE, [0xAA, 0x55]);
    }
}
