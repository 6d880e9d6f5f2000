//! `dmpc-cli pad` as its own process against the pad emulator behind a pseudo-terminal:
//! SIGINT or SIGTERM mid-wave levels the pad (the last frame it received is NEUTRAL, sent
//! by the program: the emulator's clock is manual and never reaches the firmware's 500 ms
//! watchdog), and `set` beyond ±60° says what it sent.
#![allow(clippy::unwrap_used)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hw::emulator::{EmulatorClock, PtyEmulator};
use hw::protocol::Request;

fn link_path(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("dmpc-cli-pad-{name}-{}", std::process::id()))
}

/// The emulator's last accepted request and its target, centidegrees.
fn last_applied(emu: &PtyEmulator) -> Option<(Request, [i16; 2])> {
    emu.with_emulator(|e| e.applied().last().map(|a| (a.request, a.target_cdeg)))
}

/// One servo frame (50 Hz) and its largest move, 135°/s · 20 ms = 2.7° (MODEL.md §2.3).
const FRAME: Duration = Duration::from_millis(20);
const STEP_CDEG: i16 = 270;

/// Polls `done` every 5 ms until it holds; panics with `what` after a generous `secs` of
/// wall time (a deadline against a hang, not a timing requirement).
fn wait_for(secs: u64, what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    while !done() {
        assert!(Instant::now() < deadline, "{what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn wave_then_signal(signal: &str) {
    // The emulator's clock moves only when the test says: the servo model and the 500 ms
    // watchdog advance in whole frames here, whatever the load on the machine.
    let emu = PtyEmulator::spawn_with_clock(link_path(signal), EmulatorClock::Manual).unwrap();
    let port = emu.path().display().to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(["pad", "--port", &port, "wave", "--duration", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Mid-wave: more than 30 SET_TILTs, the last one at least 5° (harsh wave at qx = 0:
    // θ = −28° sin(π t)).
    wait_for(60, "the wave never started", || {
        assert!(child.try_wait().unwrap().is_none(), "dmpc-cli exited early");
        let sets = emu.with_emulator(|e| e.applied().len());
        matches!(last_applied(&emu), Some((Request::SetTilt { .. }, target))
            if sets > 30 && target[0].abs() >= 500)
    });
    // 19 frames (380 ms < the watchdog's 500 ms): the pad reaches the last target (≤ 28°,
    // at most 11 frames) and holds it while the program goes on sending.
    let tilted = emu.with_emulator(|e| {
        e.advance(FRAME * 19);
        e.model().position_cdeg()
    });
    assert!(tilted[0].abs() >= 500 && tilted[1] == 0, "{tilted:?}");
    let sets_before = emu.with_emulator(|e| e.applied().len());
    let ok = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let mut status = None;
    wait_for(
        60,
        &format!("dmpc-cli did not exit after SIG{signal}"),
        || {
            status = child.try_wait().unwrap();
            status.is_some()
        },
    );
    let status = status.unwrap();
    let applied = emu.with_emulator(|e| e.applied().to_vec());
    let (last, before) = applied.split_last().unwrap();
    assert_eq!(
        last.request,
        Request::Neutral,
        "SIG{signal}: the last frame was not NEUTRAL (pad at {tilted:?} cdeg)"
    );
    assert_eq!(last.target_cdeg, [0, 0]);
    // In order: SET_TILTs until the signal, perhaps a few more in flight, then one NEUTRAL.
    assert!(
        before.len() >= sets_before,
        "{} < {sets_before}",
        before.len()
    );
    assert!(
        before
            .iter()
            .all(|a| matches!(a.request, Request::SetTilt { .. })),
        "{before:?}"
    );
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "an interrupted wave must fail: {status}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    // The pad levels from where it stood, 2.7° a frame: |pitch| falls by 270 cdeg each
    // frame and reaches 0 in exactly ⌈|pitch| / 270⌉ frames.
    let frames = usize::from(tilted[0].unsigned_abs().div_ceil(STEP_CDEG.unsigned_abs()));
    let path: Vec<[i16; 2]> = (0..frames)
        .map(|_| {
            emu.with_emulator(|e| {
                e.advance(FRAME);
                e.model().position_cdeg()
            })
        })
        .collect();
    let mut expected = tilted;
    for (k, p) in path.iter().enumerate() {
        let left = (expected[0].abs() - STEP_CDEG).max(0);
        expected[0] = left * expected[0].signum();
        assert_eq!(
            *p, expected,
            "frame {k} of levelling from {tilted:?}: {path:?}"
        );
    }
    assert_eq!(
        path.last(),
        Some(&[0, 0]),
        "the pad is still tilted after SIG{signal}"
    );
}

#[test]
fn sigint_mid_wave_levels_the_pad_before_exiting() {
    wave_then_signal("INT");
}

#[test]
fn sigterm_mid_wave_levels_the_pad_before_exiting() {
    wave_then_signal("TERM");
}

#[test]
fn set_beyond_60_degrees_warns_with_the_requested_and_applied_value() {
    let emu = PtyEmulator::spawn(link_path("set")).unwrap();
    let port = emu.path().display().to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(["pad", "--port", &port, "set", "--pitch-deg", "75"])
        .args(["--roll-deg", "-3"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("--pitch-deg 75°") && stderr.contains("clamped to 60°"),
        "{stderr}"
    );
    assert!(!stderr.contains("--roll-deg"), "{stderr}");
    assert!(
        stdout.contains("applied pitch 60.00°, roll -3.00°"),
        "{stdout}"
    );
    let (request, target) = last_applied(&emu).unwrap();
    assert_eq!(
        request,
        Request::SetTilt {
            pitch_cdeg: 6000,
            roll_cdeg: -300
        }
    );
    assert_eq!(target, [6000, -300]);
}
