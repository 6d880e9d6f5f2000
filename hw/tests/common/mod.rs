//! Helpers shared by the integration tests.
#![allow(clippy::unwrap_used, dead_code)]

use std::time::{Duration, Instant};

use dmpc_hw::protocol::{DecodeEvent, Decoder, Reply};
use dmpc_hw::{SerialTransport, Transport};

/// Reads from `port` until a whole reply frame arrives (at most 2 s); returns its header
/// seq and the reply.
pub fn read_reply(port: &mut SerialTransport) -> (u8, Reply) {
    let mut decoder = Decoder::new();
    let mut buf = [0u8; 64];
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        let n = port.read(&mut buf, Duration::from_millis(20)).unwrap();
        let mut found = None;
        decoder.feed(&buf[..n], &mut |e| {
            if let DecodeEvent::Frame(f) = e {
                found = found.or(Some((f.seq(), Reply::from_frame(&f).unwrap())));
            }
        });
        if let Some(r) = found {
            return r;
        }
    }
    panic!("no reply within 2 s");
}
