//! A pad emulator that behaves like the firmware: the same decoder
//! ([`Decoder`]), the same answers (NACK codes, seq echo), the same motion
//! ([`ServoPad`]: clamp, 0.5° grid, 135°/s, 500 ms watchdog), on a clock it is told about.
//!
//! * [`PadEmulator`]: the pure state machine; bytes in, reply bytes out, time advanced
//!   explicitly. With [`Faults`] it drops or damages replies and adds stale ones.
//! * [`EmulatedTransport`]: a [`Transport`] straight into a `PadEmulator` on a simulated
//!   clock (a read that times out advances the clock by its timeout), for deterministic
//!   driver tests; it can be unplugged.
//! * [`PtyEmulator`]: the emulator on a thread behind a pseudo-terminal, reachable
//!   through a symlink path like a real serial device; unplugging removes the device and
//!   replugging makes a new one behind the same path. Its clock is the real time since
//!   spawning ([`EmulatorClock::RealTime`]), or one that only moves when told to
//!   ([`EmulatorClock::Manual`], through an [`EmulatorHandle`]), so a simulated world can
//!   run the pad's servo frames and watchdog in lockstep with its own time, faster than
//!   real time, while the bytes still go through a real serial port.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

use crate::error::HwError;
use crate::pad_model::ServoPad;
use crate::protocol::{DecodeEvent, Decoder, NackCode, PROTOCOL_VERSION, Reply, Request};
use crate::transport::Transport;

/// Firmware version the emulator reports (that of `hw/firmware`, 1.0).
pub const EMULATOR_FIRMWARE_VERSION: u16 = 0x0100;

/// Misbehaviour to inject, each counted down as it is used.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Faults {
    /// Replies not sent (the request is still processed).
    pub drop_replies: u32,
    /// Replies sent with one bit flipped (the host sees a bad CRC).
    pub corrupt_replies: u32,
    /// Replies preceded by a well-formed ACK with the previous seq (a stale reply).
    pub stale_replies: u32,
    /// Garbage bytes sent before every reply.
    pub garbage: Vec<u8>,
}

/// A request the emulator accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Applied {
    /// Emulator time when it arrived.
    pub at: Duration,
    /// Its seq.
    pub seq: u8,
    /// The request.
    pub request: Request,
    /// The target `[pitch, roll]` after it, centidegrees.
    pub target_cdeg: [i16; 2],
}

/// The firmware, emulated.
#[derive(Debug, Clone, Default)]
pub struct PadEmulator {
    model: ServoPad,
    decoder: Decoder,
    clock: Duration,
    applied: Vec<Applied>,
    /// Faults to inject in the replies.
    pub faults: Faults,
}

impl PadEmulator {
    /// A level pad at time zero.
    ///
    /// ```
    /// use dmpc_hw::emulator::PadEmulator;
    /// use dmpc_hw::protocol::Request;
    /// let mut pad = PadEmulator::new();
    /// let reply = pad.receive(Request::SetTilt { pitch_cdeg: 1000, roll_cdeg: 0 }
    ///     .to_frame(1).encode().as_slice());
    /// assert_eq!(reply.len(), 12); // an ACK
    /// pad.advance(std::time::Duration::from_millis(40));
    /// assert_eq!(pad.model().position_cdeg(), [540, 0]);
    /// ```
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Processes received bytes at the current time; returns the reply bytes.
    pub fn receive(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut events = Vec::new();
        self.decoder.feed(bytes, &mut |e| events.push(e));
        let mut out = Vec::new();
        for event in events {
            let (seq, reply) = self.answer(event);
            self.send(seq, reply, &mut out);
        }
        out
    }

    fn answer(&mut self, event: DecodeEvent) -> (u8, Reply) {
        let nack = |acked_seq, code| Reply::Nack { acked_seq, code };
        let frame = match event {
            DecodeEvent::BadCrc { seq } => return (seq, nack(seq, NackCode::BadCrc)),
            DecodeEvent::BadLength { seq, .. } => return (seq, nack(seq, NackCode::BadLength)),
            DecodeEvent::Frame(f) => f,
        };
        let seq = frame.seq();
        let request = match Request::from_frame(&frame) {
            Ok(r) => r,
            Err(code) => return (seq, nack(seq, code)),
        };
        let target = match request {
            Request::Ping => {
                let pong = Reply::Pong {
                    protocol: PROTOCOL_VERSION,
                    firmware: EMULATOR_FIRMWARE_VERSION,
                };
                return (seq, pong);
            }
            Request::SetTilt {
                pitch_cdeg,
                roll_cdeg,
            } => self.model.command_cdeg(pitch_cdeg, roll_cdeg),
            Request::Neutral => self.model.neutral(),
        };
        self.applied.push(Applied {
            at: self.clock,
            seq,
            request,
            target_cdeg: target,
        });
        let ack = Reply::Ack {
            acked_seq: seq,
            pitch_cdeg: target[0],
            roll_cdeg: target[1],
        };
        (seq, ack)
    }

    fn send(&mut self, seq: u8, reply: Reply, out: &mut Vec<u8>) {
        let f = &mut self.faults;
        out.extend_from_slice(&f.garbage);
        if f.stale_replies > 0 {
            f.stale_replies -= 1;
            let stale = Reply::Ack {
                acked_seq: seq.wrapping_sub(1),
                pitch_cdeg: 1234,
                roll_cdeg: -1234,
            };
            out.extend_from_slice(stale.to_frame(seq.wrapping_sub(1)).encode().as_slice());
        }
        if f.drop_replies > 0 {
            f.drop_replies -= 1;
            return;
        }
        let frame = reply.to_frame(seq).encode();
        let start = out.len();
        out.extend_from_slice(frame.as_slice());
        if f.corrupt_replies > 0 {
            f.corrupt_replies -= 1;
            out[start + 5] ^= 0x10; // first payload byte (or the CRC of an empty one)
        }
    }

    /// Advances the clock by `dt`, running the servo frames that fall due.
    pub fn advance(&mut self, dt: Duration) {
        self.clock += dt;
        self.model.advance(dt);
    }

    /// Advances the clock to `t` (no-op if `t` is in the past).
    pub fn advance_to(&mut self, t: Duration) {
        if let Some(dt) = t.checked_sub(self.clock) {
            self.advance(dt);
        }
    }

    /// The emulator's clock.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.clock
    }

    /// The pad's motion state.
    #[must_use]
    pub fn model(&self) -> &ServoPad {
        &self.model
    }

    /// Every accepted SET_TILT and NEUTRAL, in order.
    #[must_use]
    pub fn applied(&self) -> &[Applied] {
        &self.applied
    }

    /// Forgets a partial frame (a new connection).
    pub fn reset_link(&mut self) {
        self.decoder.reset();
    }
}

/// A [`Transport`] into a [`PadEmulator`] on a simulated clock: replies are available at
/// once, a read that finds nothing advances the emulator by its whole timeout, and the
/// driver's clock ([`Transport::now`]) is the emulator's.
#[derive(Debug)]
pub struct EmulatedTransport {
    epoch: Instant,
    /// The emulated pad.
    pub emulator: PadEmulator,
    inbox: VecDeque<u8>,
    unplugged: bool,
    /// Reconnection attempts that will still fail after [`plug`](Self::plug).
    pub failing_reconnects: u32,
    /// Bytes the host wrote, in order (every frame that left the host).
    pub written: Vec<u8>,
}

impl Default for EmulatedTransport {
    fn default() -> Self {
        Self {
            epoch: Instant::now(),
            emulator: PadEmulator::new(),
            inbox: VecDeque::new(),
            unplugged: false,
            failing_reconnects: 0,
            written: Vec::new(),
        }
    }
}

impl EmulatedTransport {
    /// A transport to a fresh emulator.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Pulls the cable: reads and writes fail, reconnection fails.
    pub fn unplug(&mut self) {
        self.unplugged = true;
        self.inbox.clear();
    }

    /// Puts the cable back (reconnection succeeds after `failing_reconnects` more tries).
    pub fn plug(&mut self) {
        self.unplugged = false;
    }

    fn gone() -> io::Error {
        io::Error::new(io::ErrorKind::BrokenPipe, "emulated pad unplugged")
    }
}

impl Transport for EmulatedTransport {
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if self.unplugged {
            return Err(Self::gone());
        }
        self.written.extend_from_slice(bytes);
        let reply = self.emulator.receive(bytes);
        self.inbox.extend(reply);
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.unplugged {
            return Err(Self::gone());
        }
        if self.inbox.is_empty() {
            self.emulator.advance(timeout);
            return Ok(0);
        }
        let n = buf.len().min(self.inbox.len());
        for (slot, byte) in buf.iter_mut().zip(self.inbox.drain(..n)) {
            *slot = byte;
        }
        Ok(n)
    }

    fn reconnect(&mut self) -> io::Result<()> {
        if self.unplugged {
            return Err(io::Error::new(io::ErrorKind::NotFound, "no such device"));
        }
        if self.failing_reconnects > 0 {
            self.failing_reconnects -= 1;
            return Err(io::Error::new(
                io::ErrorKind::NotFound,
                "device not back yet",
            ));
        }
        self.inbox.clear();
        self.emulator.reset_link();
        Ok(())
    }

    fn pause(&mut self, duration: Duration) {
        self.emulator.advance(duration);
    }

    fn now(&self) -> Instant {
        self.epoch + self.emulator.now()
    }
}

/// Which clock a [`PtyEmulator`] runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EmulatorClock {
    /// The real time since spawning.
    #[default]
    RealTime,
    /// Time moves only by [`PadEmulator::advance`]/[`PadEmulator::advance_to`] through
    /// [`PtyEmulator::with_emulator`] or an [`EmulatorHandle`].
    Manual,
}

/// A shared handle to the emulator behind a [`PtyEmulator`] (cloneable; the device lives
/// as long as the [`PtyEmulator`]).
#[derive(Debug, Clone)]
pub struct EmulatorHandle {
    shared: Arc<Mutex<PtyShared>>,
}

impl EmulatorHandle {
    /// Runs `f` on the emulator.
    pub fn with_emulator<R>(&self, f: impl FnOnce(&mut PadEmulator) -> R) -> R {
        f(&mut lock(&self.shared).emulator)
    }
}

#[derive(Debug)]
struct PtyShared {
    emulator: PadEmulator,
    clock: EmulatorClock,
    want_plugged: bool,
    plugged: bool,
    stop: bool,
    error: Option<String>,
}

/// The emulator behind a pseudo-terminal on its own thread, on the real clock.
///
/// The device appears at a symlink path (`link`) pointing at the pty's slave, so a
/// driver opens it by path like `/dev/serial/by-id/...`. The thread keeps the slave open
/// itself, so the host may close and reopen the port freely.
#[derive(Debug)]
pub struct PtyEmulator {
    link: PathBuf,
    shared: Arc<Mutex<PtyShared>>,
    thread: Option<JoinHandle<()>>,
}

fn lock(shared: &Mutex<PtyShared>) -> MutexGuard<'_, PtyShared> {
    shared.lock().unwrap_or_else(PoisonError::into_inner)
}

impl PtyEmulator {
    /// Starts an emulator reachable at `link` (a path that must not be in use; an old
    /// symlink there is replaced).
    ///
    /// # Errors
    /// [`HwError::Io`] if the pty or the symlink cannot be made.
    pub fn spawn(link: impl Into<PathBuf>) -> Result<Self, HwError> {
        Self::spawn_with_clock(link, EmulatorClock::RealTime)
    }

    /// [`spawn`](Self::spawn) on the given clock.
    ///
    /// # Errors
    /// As [`spawn`](Self::spawn).
    pub fn spawn_with_clock(
        link: impl Into<PathBuf>,
        clock: EmulatorClock,
    ) -> Result<Self, HwError> {
        let link = link.into();
        let shared = Arc::new(Mutex::new(PtyShared {
            emulator: PadEmulator::new(),
            clock,
            want_plugged: true,
            plugged: false,
            stop: false,
            error: None,
        }));
        let thread = {
            let shared = Arc::clone(&shared);
            let link = link.clone();
            std::thread::Builder::new()
                .name("pad-emulator".into())
                .spawn(move || serve(&shared, &link))?
        };
        let emulator = Self {
            link,
            shared,
            thread: Some(thread),
        };
        emulator.wait_plugged(true)?;
        Ok(emulator)
    }

    /// The device path.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.link
    }

    /// Runs `f` on the emulator (its clock is the real time since spawning, or the
    /// manual one).
    pub fn with_emulator<R>(&self, f: impl FnOnce(&mut PadEmulator) -> R) -> R {
        f(&mut lock(&self.shared).emulator)
    }

    /// A shared handle to the emulator.
    #[must_use]
    pub fn handle(&self) -> EmulatorHandle {
        EmulatorHandle {
            shared: Arc::clone(&self.shared),
        }
    }

    /// Removes the device: the pty closes (an open port sees a hangup) and the path
    /// disappears.
    ///
    /// # Errors
    /// [`HwError::Io`] if the thread does not confirm within a second.
    pub fn unplug(&self) -> Result<(), HwError> {
        lock(&self.shared).want_plugged = false;
        self.wait_plugged(false)
    }

    /// Brings the device back: a new pty behind the same path.
    ///
    /// # Errors
    /// [`HwError::Io`] if the pty cannot be made.
    pub fn plug(&self) -> Result<(), HwError> {
        lock(&self.shared).want_plugged = true;
        self.wait_plugged(true)
    }

    fn wait_plugged(&self, state: bool) -> Result<(), HwError> {
        let deadline = Instant::now() + Duration::from_secs(1);
        loop {
            {
                let s = lock(&self.shared);
                if let Some(e) = &s.error {
                    return Err(HwError::Io(io::Error::other(e.clone())));
                }
                if s.plugged == state {
                    return Ok(());
                }
            }
            if Instant::now() > deadline {
                return Err(HwError::Io(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "emulator thread did not answer",
                )));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl Drop for PtyEmulator {
    fn drop(&mut self) {
        lock(&self.shared).stop = true;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Opens a pty pair and points `link` at its slave.
fn make_device(link: &Path) -> io::Result<(TTYPort, TTYPort)> {
    let (mut master, slave) = TTYPort::pair().map_err(io::Error::from)?;
    master
        .set_timeout(Duration::from_millis(1))
        .map_err(io::Error::from)?;
    let name = slave
        .name()
        .ok_or_else(|| io::Error::other("pty slave has no name"))?;
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(name, link)?;
    Ok((master, slave))
}

fn serve(shared: &Mutex<PtyShared>, link: &Path) {
    let start = Instant::now();
    let mut device: Option<(TTYPort, TTYPort)> = None;
    let mut buf = [0u8; 256];
    loop {
        {
            let mut s = lock(shared);
            if s.stop {
                break;
            }
            if s.want_plugged != s.plugged {
                if s.want_plugged {
                    match make_device(link) {
                        Ok(d) => device = Some(d),
                        Err(e) => {
                            s.error = Some(format!("cannot create the emulated pad: {e}"));
                            break;
                        }
                    }
                    s.emulator.reset_link();
                } else {
                    device = None;
                    let _ = std::fs::remove_file(link);
                }
                s.plugged = s.want_plugged;
            }
        }
        let Some((master, _slave)) = device.as_mut() else {
            std::thread::sleep(Duration::from_millis(1));
            continue;
        };
        let n = match master.read(&mut buf) {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::TimedOut => 0,
            Err(_) => {
                std::thread::sleep(Duration::from_millis(1));
                0
            }
        };
        let reply = {
            let mut s = lock(shared);
            if s.clock == EmulatorClock::RealTime {
                s.emulator.advance_to(start.elapsed());
            }
            s.emulator.receive(&buf[..n])
        };
        if !reply.is_empty() {
            let _ = master.write_all(&reply);
        }
    }
    drop(device);
    let _ = std::fs::remove_file(link);
}
