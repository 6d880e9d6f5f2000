//! # dmpc-hw
//!
//! Drivers for the real testbed (MODEL.md §2.3 and §11).
//!
//! The tilting pad is a 2-DOF platform (pitch α about y, roll β about x) driven by an
//! Arduino Uno; the host talks to it over USB serial at 115200 baud 8N1 in CRC-16/
//! CCITT-FALSE framed messages ([`protocol`]). The pad clamps every command to ±60°,
//! rounds it to 0.5°, moves at most 135°/s and levels itself 500 ms after the last valid
//! command ([`pad_model`], which is `dmpc::models::servo_pad`: the one model of the pad's
//! frames, shared by the firmware in `hw/firmware/`, the [`emulator`] and the simulator). The host driver [`Pad`] clamps and quantises too, so no command outside
//! the pad's limits ever leaves the host, and it times out, retries, matches sequence
//! numbers and reconnects.
//!
//! The multirotor's link ([`crazyflie`]: attitude and thrust setpoints, thrust mapping,
//! arming, emergency stop), the pose input ([`pose`]: UDP motion capture, log replay) and
//! the ground robot ([`ground`]: clamped `(v, ω)` with a watchdog) are traits with mocks;
//! the real Crazyflie radio link is behind the `crazyflie` feature.
//!
//! This crate depends on `dmpc` for types only and never on the solver. The hardware
//! trial loop that ties these drivers to the agents (`dmpc-cli run --hw`: pre-flight
//! checks, geofence, watchdogs, abort path, simulated vehicles behind these traits for
//! dry runs) runs the solver, so it lives in the cli crate (`dmpc_cli::hwrun`).

#![warn(missing_docs)]

pub mod crazyflie;
pub mod crc;
pub mod emulator;
pub mod error;
pub mod ground;
pub mod pad;
/// The pad's servo-frame model, centidegrees (`dmpc::models::servo_pad`, re-exported
/// under the name the protocol and firmware documentation use).
pub use dmpc::models::servo_pad as pad_model;
pub mod pose;
pub mod protocol;
pub mod transport;

pub use error::{HwError, ProtocolError};
pub use pad::{AppliedTilt, BOOT_TIMEOUT, LinkStats, Pad, PadConfig, PongInfo};
pub use transport::{SerialTransport, Transport};

/// Serial baud rate of the tilting pad (8N1).
pub const PAD_BAUD: u32 = 115_200;

/// Frame preamble of the tilting-pad protocol.
pub const PAD_PREAMBLE: [u8; 2] = protocol::PREAMBLE;

#[cfg(test)]
mod tests {
    #[test]
    fn protocol_constants_match_the_spec() {
        assert_eq!(super::PAD_BAUD, 115_200);
        assert_eq!(super::PAD_PREAMBLE, [0xAA, 0x55]);
    }
}
