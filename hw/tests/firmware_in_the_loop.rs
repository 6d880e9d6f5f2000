//! Firmware in the loop: the real pad firmware (`hw/firmware`, built with avr-gcc) runs in
//! simavr through the `padsim` harness, paced to real time, its UART bridged to a
//! pseudo-terminal that the host driver opens like the Uno's USB port. The harness
//! reports every servo pulse it sees on the four pins, with the simulated cycle it rose
//! at, so the tests check the servo outputs themselves: centres, mirrored signs, the
//! 135°/s rate limit, the watchdog's timing, and that damaged frames move nothing.
//!
//! Runs with `--features firmware-tests`; needs gcc-avr, avr-libc and libsimavr-dev
//! (`scripts/setup.sh` installs them).
#![cfg(feature = "firmware-tests")]
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use common::read_reply;

use dmpc_hw::protocol::{Frame, NackCode, Reply, Request};
use dmpc_hw::{Pad, PadConfig, SerialTransport, Transport};

/// 16 MHz.
const CYCLES_PER_US: u64 = 16;
/// 20 ms servo frame.
const FRAME_CYCLES: u64 = 320_000;

struct Build {
    elf: PathBuf,
    padsim: PathBuf,
    calibration: HashMap<String, i64>,
}

/// Builds the firmware and the harness once per test run.
fn build() -> &'static Build {
    static BUILD: OnceLock<Build> = OnceLock::new();
    BUILD.get_or_init(|| {
        let firmware = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("firmware");
        let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("pad-firmware");
        let status = Command::new("make")
            .arg("-s")
            .arg("-C")
            .arg(&firmware)
            .arg(format!("BUILD={}", out.display()))
            .arg("sim")
            .status()
            .expect("running make (is it installed?)");
        assert!(
            status.success(),
            "building the firmware and its simavr harness failed: the firmware-in-the-loop \
             tests need gcc-avr, avr-libc and libsimavr-dev (run scripts/setup.sh)"
        );
        let header = std::fs::read_to_string(firmware.join("calibration.h")).unwrap();
        let calibration = header
            .lines()
            .filter_map(|l| {
                let mut it = l.split_whitespace();
                (it.next()? == "#define").then_some(())?;
                let name = it.next()?.to_owned();
                let value = it
                    .next()?
                    .trim_matches(|c| c == '(' || c == ')')
                    .parse()
                    .ok()?;
                Some((name, value))
            })
            .collect();
        Build {
            elf: out.join("pad.elf"),
            padsim: out.join("padsim"),
            calibration,
        }
    })
}

fn cal(name: &str) -> i64 {
    *build()
        .calibration
        .get(name)
        .unwrap_or_else(|| panic!("{name} in calibration.h"))
}

#[derive(Debug, Clone, Copy)]
struct Pulse {
    channel: usize,
    rise: u64,
    width: u64,
}

impl Pulse {
    fn width_us(&self) -> f64 {
        self.width as f64 / CYCLES_PER_US as f64
    }
}

#[derive(Default)]
struct Log {
    pulses: Vec<Pulse>,
    /// (cycle, bytes) of every hand-over of host bytes to the UART.
    rx: Vec<(u64, usize)>,
}

/// The firmware running in simavr.
struct Sim {
    child: Child,
    pty: String,
    log: Arc<Mutex<Log>>,
}

impl Sim {
    fn start() -> Self {
        let b = build();
        let mut child = Command::new(&b.padsim)
            .arg(&b.elf)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let pty = loop {
            let line = lines
                .next()
                .expect("padsim ended before reporting its pty")
                .unwrap();
            if let Some(p) = line.strip_prefix("@@pty ") {
                break p.to_owned();
            }
        };
        let log = Arc::new(Mutex::new(Log::default()));
        let sink = Arc::clone(&log);
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                let f: Vec<&str> = line.split_whitespace().collect();
                let num = |i: usize| f[i].parse::<u64>().unwrap();
                match f.first() {
                    Some(&"@@pulse") => sink.lock().unwrap().pulses.push(Pulse {
                        channel: num(1) as usize,
                        rise: num(2),
                        width: num(3),
                    }),
                    Some(&"@@rx") => sink.lock().unwrap().rx.push((num(1), num(2) as usize)),
                    _ => {}
                }
            }
        });
        Self { child, pty, log }
    }

    fn pad(&self) -> Pad<SerialTransport> {
        let config = PadConfig {
            timeout: Duration::from_millis(300),
            ..PadConfig::default()
        };
        Pad::new(SerialTransport::open(&self.pty).unwrap(), config).unwrap()
    }

    fn port(&self) -> SerialTransport {
        SerialTransport::open(&self.pty).unwrap()
    }

    /// Pulses of `channel` that rose at or after `from` (cycles).
    fn pulses(&self, channel: usize, from: u64) -> Vec<Pulse> {
        let log = self.log.lock().unwrap();
        log.pulses
            .iter()
            .filter(|p| p.channel == channel && p.rise >= from)
            .copied()
            .collect()
    }

    fn last_rise(&self) -> u64 {
        self.log.lock().unwrap().pulses.last().map_or(0, |p| p.rise)
    }

    /// Waits (real time) until the simulation has produced `frames` more frames.
    fn wait_frames(&self, frames: u64) {
        self.wait_until(self.last_rise() + frames * FRAME_CYCLES);
    }

    /// Waits (real time) until a pulse has risen at or after simulated cycle `target`.
    fn wait_until(&self, target: u64) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.last_rise() < target {
            assert!(Instant::now() < deadline, "simulation stalled");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The simulated cycle at which the UART was handed the `byte`-th host byte (counting
    /// from 1 since the simulation started), waiting (real time) until the harness has
    /// reported it. The harness prints `@@rx` before the firmware can answer, but the
    /// thread that parses its output may run after the host has read the reply, so the
    /// log is only complete once it is waited for.
    fn rx_cycle_of_byte(&self, byte: usize) -> u64 {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let mut total = 0;
            for &(cycle, n) in &self.log.lock().unwrap().rx {
                total += n;
                if total >= byte {
                    return cycle;
                }
            }
            assert!(
                Instant::now() < deadline,
                "byte {byte} never reached the UART"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Simulated cycles at which the firmware received the end of the first and of the
    /// last of `frames` equal host frames of `len` bytes, the only host traffic so far.
    /// Every one is a valid SET_TILT that resets the watchdog, so the last one (a retry's,
    /// if the driver retried) is the command the watchdog counts from.
    fn command_frames(&self, frames: u64, len: usize) -> (u64, u64) {
        let frames = usize::try_from(frames).unwrap();
        (
            self.rx_cycle_of_byte(len),
            self.rx_cycle_of_byte(frames * len),
        )
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn centre_us(channel: usize) -> f64 {
    let name = ["PITCH_A", "ROLL_A", "PITCH_B", "ROLL_B"][channel];
    cal(&format!("CAL_{name}_CENTRE_US")) as f64
}

fn sign(channel: usize) -> f64 {
    let name = ["PITCH_A", "ROLL_A", "PITCH_B", "ROLL_B"][channel];
    cal(&format!("CAL_{name}_SIGN")) as f64
}

/// Expected pulse width of `channel` with its axis at `cdeg`.
fn expected_us(channel: usize, cdeg: i16) -> f64 {
    let gain_us_per_deg = cal("CAL_GAIN_TENTH_US_PER_DEG") as f64 / 10.0;
    centre_us(channel) + sign(channel) * gain_us_per_deg * f64::from(cdeg) / 100.0
}

#[test]
fn ping_set_tilt_and_neutral_through_the_firmware() {
    let sim = Sim::start();
    let mut pad = sim.pad();
    let pong = pad.ping().unwrap();
    assert_eq!((pong.protocol, pong.firmware), (1, 0x0100));
    let a = pad
        .set_tilt(12.3f64.to_radians(), (-70f64).to_radians())
        .unwrap();
    assert_eq!((a.pitch_cdeg, a.roll_cdeg), (1250, -6000));
    let n = pad.neutral().unwrap();
    assert_eq!((n.pitch_cdeg, n.roll_cdeg), (0, 0));
    assert_eq!(pad.stats().attempts, 3, "no retries on a clean link");
}

#[test]
fn out_of_range_is_clamped_and_malformed_frames_are_nacked() {
    let sim = Sim::start();
    let mut port = sim.port();
    let set = |p, r, seq| {
        Request::SetTilt {
            pitch_cdeg: p,
            roll_cdeg: r,
        }
        .to_frame(seq)
        .encode()
        .as_slice()
        .to_vec()
    };
    port.write_all(&set(9000, -32767, 10)).unwrap();
    assert_eq!(
        read_reply(&mut port),
        (
            10,
            Reply::Ack {
                acked_seq: 10,
                pitch_cdeg: 6000,
                roll_cdeg: -6000
            }
        )
    );
    let mut bad_crc = set(100, 100, 11);
    bad_crc[6] ^= 0x04;
    let cases = [
        (set(i16::MIN, 0, 12), 12, NackCode::OutOfRange),
        (bad_crc, 11, NackCode::BadCrc),
        (
            Frame::new(0x44, 13, &[])
                .unwrap()
                .encode()
                .as_slice()
                .to_vec(),
            13,
            NackCode::UnknownType,
        ),
        (
            Frame::new(0x02, 14, &[0])
                .unwrap()
                .encode()
                .as_slice()
                .to_vec(),
            14,
            NackCode::BadLength,
        ),
        (vec![0xAA, 0x55, 0x01, 15, 0xF0], 15, NackCode::BadLength),
    ];
    for (bytes, seq, code) in cases {
        port.write_all(&bytes).unwrap();
        assert_eq!(
            read_reply(&mut port),
            (
                seq,
                Reply::Nack {
                    acked_seq: seq,
                    code
                }
            )
        );
    }
    // Garbage, then a good frame: the decoder resynchronises.
    let mut bytes = vec![0x13, 0xAA, 0x00, 0xAA, 0xAA];
    bytes.extend(set(-1234, 2, 16));
    port.write_all(&bytes).unwrap();
    assert_eq!(
        read_reply(&mut port),
        (
            16,
            Reply::Ack {
                acked_seq: 16,
                pitch_cdeg: -1250,
                roll_cdeg: 0
            }
        )
    );
}

/// Length in bytes of a SET_TILT frame on the wire.
fn set_tilt_len() -> usize {
    Request::SetTilt {
        pitch_cdeg: 0,
        roll_cdeg: 0,
    }
    .to_frame(0)
    .encode()
    .as_slice()
    .len()
}

/// Checks pitch A's ramp to 40°, its hold and the watchdog's levelling after a
/// SET_TILT(40°, −20°) whose first frame reached the UART at cycle `first_at` and whose
/// last (the one the watchdog counts from; a retry's if the driver retried) at
/// `command_at`, with `before` a cycle before either. Returns the cycle of the first
/// levelling pitch B pulse.
///
/// The ramp starts with the first frame; a retry arriving `s` frame starts later resets
/// the watchdog `s` frames later, so the hold lasts frames 15..25 + s after the first
/// step, and the first levelling pitch B pulse rises, 10 ms into its frame, between 500
/// and 520 ms of simulated time after `command_at` (the frame boundary quantises it).
fn check_tilt_and_watchdog(sim: &Sim, before: u64, first_at: u64, command_at: u64) -> u64 {
    // Pitch A (hardware PWM): one pulse per 20 ms frame.
    let pitch_a = sim.pulses(0, before);
    for w in pitch_a.windows(2) {
        assert_eq!(w[1].rise - w[0].rise, FRAME_CYCLES, "50 Hz frames");
    }
    let widths: Vec<f64> = pitch_a.iter().map(Pulse::width_us).collect();
    let k0 = widths
        .iter()
        .position(|w| (w - centre_us(0)).abs() > 1.0)
        .expect("pitch A never moved");
    let frame_after = |at: u64| pitch_a.iter().position(|p| p.rise > at).unwrap();
    let shift = frame_after(command_at) - frame_after(first_at);
    // 40° at 2.7° per frame: 14 steps of 27 µs and one of 13 µs, then a hold.
    for k in 0..15 {
        let cdeg = (270 * (k as i16 + 1)).min(4000);
        assert!(
            (widths[k0 + k] - expected_us(0, cdeg)).abs() <= 0.5,
            "frame {k}: {} µs, expected {} µs",
            widths[k0 + k],
            expected_us(0, cdeg)
        );
    }
    let max_step = widths
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    let gain = cal("CAL_GAIN_TENTH_US_PER_DEG") as f64 / 10.0;
    let rate_deg_s = max_step / gain / 0.020;
    eprintln!("fastest slew seen on pitch A: {rate_deg_s:.2} °/s");
    assert!(
        (rate_deg_s - 135.0).abs() < 1.0,
        "fastest slew {rate_deg_s} °/s"
    );
    // Held from frame 15 after the first step until the watchdog levels it.
    for k in 14..25 + shift {
        assert!(
            (widths[k0 + k] - expected_us(0, 4000)).abs() <= 0.5,
            "hold at {k} (command frame {shift} frames after the first)"
        );
    }
    assert!(
        (widths[k0 + 25 + shift] - expected_us(0, 3730)).abs() <= 0.5,
        "levelling starts at frame {} (command frame {shift} frames after the first)",
        26 + shift
    );
    assert!(
        (widths.last().unwrap() - centre_us(0)).abs() <= 0.5,
        "level again"
    );

    // The other servos in the middle of the hold: the mirrored B servo, the roll pair.
    let mid_hold = pitch_a[k0 + 20].rise;
    let at = |ch| *sim.pulses(ch, mid_hold).first().unwrap();
    for (ch, cdeg) in [(1, -2000), (2, 4000), (3, -2000)] {
        let p = at(ch);
        assert!(
            (p.width_us() - expected_us(ch, cdeg)).abs() <= 0.5,
            "channel {ch}: {p:?}"
        );
    }

    // Watchdog timing from the command's arrival, in simulated cycles: the B pulses rise
    // 10 ms into the frame whose start applied the level target.
    let pitch_b = sim.pulses(2, command_at);
    let first_down = pitch_b
        .windows(2)
        .find(|w| w[1].width_us() > w[0].width_us() + 1.0)
        .map(|w| w[1])
        .expect("pitch B never levelled");
    let level_ms = (first_down.rise - FRAME_CYCLES / 2 - command_at) as f64 / 16_000.0;
    eprintln!("watchdog levelling began {level_ms:.2} ms after the command reached the UART");
    assert!(
        (499.0..=522.0).contains(&level_ms),
        "levelling began {level_ms} ms after the command"
    );
    first_down.rise
}

#[test]
fn servo_pulses_show_centres_rate_limit_and_watchdog() {
    let sim = Sim::start();
    let mut pad = sim.pad();
    sim.wait_frames(3);
    for ch in 0..4 {
        let p = *sim.pulses(ch, 0).last().unwrap();
        assert!(
            (p.width_us() - centre_us(ch)).abs() <= 0.5,
            "channel {ch} at level: {p:?}"
        );
    }
    let before = sim.last_rise();
    pad.set_tilt(40f64.to_radians(), (-20f64).to_radians())
        .unwrap();
    // The driver may have retried (a slowed simulation answers after its timeout): the
    // frames it wrote are the only host traffic, each acted on by the firmware.
    let (first_at, command_at) = sim.command_frames(pad.stats().attempts, set_tilt_len());
    sim.wait_until(command_at + 45 * FRAME_CYCLES);
    check_tilt_and_watchdog(&sim, before, first_at, command_at);
}

/// The simulated port with the firmware's first reply swallowed: the first read after
/// the first write consumes that reply, waits until the simulation has run `frames`
/// frames past the first frame's arrival (simulated cycles) and reports nothing, so the
/// driver's first attempt times out whatever the machine's load and its retry reaches
/// the firmware at least `frames` frames after the first frame.
struct DropFirstReply<'a> {
    port: SerialTransport,
    sim: &'a Sim,
    frames: u64,
    writes: u32,
    dropped: bool,
}

impl Transport for DropFirstReply<'_> {
    fn write_all(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.writes += 1;
        self.port.write_all(bytes)
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        if self.writes == 1 && !self.dropped {
            self.dropped = true;
            let _ = read_reply(&mut self.port);
            let first_at = self.sim.rx_cycle_of_byte(set_tilt_len());
            self.sim.wait_until(first_at + self.frames * FRAME_CYCLES);
            return Ok(0);
        }
        self.port.read(buf, timeout)
    }

    fn reconnect(&mut self) -> std::io::Result<()> {
        self.port.reconnect()
    }
}

#[test]
fn watchdog_counts_from_the_retry_the_firmware_acted_on() {
    let sim = Sim::start();
    let port = DropFirstReply {
        port: sim.port(),
        sim: &sim,
        frames: 4,
        writes: 0,
        dropped: false,
    };
    let config = PadConfig {
        timeout: Duration::from_millis(300),
        ..PadConfig::default()
    };
    let mut pad = Pad::new(port, config).unwrap();
    sim.wait_frames(3);
    let before = sim.last_rise();
    pad.set_tilt(40f64.to_radians(), (-20f64).to_radians())
        .unwrap();
    assert_eq!((pad.stats().attempts, pad.stats().timeouts), (2, 1));
    let (first_at, command_at) = sim.command_frames(2, set_tilt_len());
    assert!(
        command_at - first_at >= 4 * FRAME_CYCLES,
        "the retry reached the UART {} cycles after the first frame",
        command_at - first_at
    );
    sim.wait_until(command_at + 45 * FRAME_CYCLES);
    let first_down = check_tilt_and_watchdog(&sim, before, first_at, command_at);
    // Measured from the first frame instead, the retry's delay would be counted too.
    let from_first_ms = (first_down - FRAME_CYCLES / 2 - first_at) as f64 / 16_000.0;
    assert!(
        from_first_ms >= 499.0 + 80.0,
        "levelling {from_first_ms} ms after the first frame"
    );
}

#[test]
fn damaged_frames_never_move_the_servos() {
    let sim = Sim::start();
    let mut port = sim.port();
    sim.wait_frames(2);
    let start = sim.last_rise();
    let good = Request::SetTilt {
        pitch_cdeg: 3000,
        roll_cdeg: 3000,
    }
    .to_frame(7)
    .encode();
    let mut nacks = 0;
    for bit in (16..good.as_slice().len() * 8).step_by(7) {
        let mut bad = good.as_slice().to_vec();
        bad[bit / 8] ^= 1 << (bit % 8);
        port.write_all(&bad).unwrap();
        if let (_, Reply::Nack { code, .. }) = read_reply(&mut port) {
            assert!(
                matches!(
                    code,
                    NackCode::BadCrc | NackCode::BadLength | NackCode::UnknownType
                ),
                "{code}"
            );
            nacks += 1;
        }
    }
    assert!(nacks >= 10, "{nacks} NACKs");
    sim.wait_frames(3);
    for ch in 0..4 {
        for p in sim.pulses(ch, start) {
            assert!(
                (p.width_us() - centre_us(ch)).abs() <= 0.5,
                "channel {ch} moved: {p:?}"
            );
        }
    }
    port.write_all(good.as_slice()).unwrap();
    assert!(matches!(
        read_reply(&mut port).1,
        Reply::Ack {
            pitch_cdeg: 3000,
            ..
        }
    ));
    sim.wait_frames(3);
    let last = *sim.pulses(0, 0).last().unwrap();
    assert!(
        last.width_us() > centre_us(0) + 20.0,
        "the good frame moves it: {last:?}"
    );
}
