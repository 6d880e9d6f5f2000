//! `dmpc-cli pad` as its own process against the pad emulator behind a pseudo-terminal:
//! SIGINT or SIGTERM mid-wave levels the pad (the last frame it received is NEUTRAL, well
//! before the firmware's 500 ms watchdog would), and `set` beyond ±60° says what it sent.
#![allow(clippy::unwrap_used)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hw::emulator::PtyEmulator;
use hw::protocol::Request;

fn link_path(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("dmpc-cli-pad-{name}-{}", std::process::id()))
}

/// The emulator's last accepted request and its target, centidegrees.
fn last_applied(emu: &PtyEmulator) -> Option<(Duration, Request, [i16; 2])> {
    emu.with_emulator(|e| e.applied().last().map(|a| (a.at, a.request, a.target_cdeg)))
}

fn wave_then_signal(signal: &str) {
    let emu = PtyEmulator::spawn(link_path(signal)).unwrap();
    let port = emu.path().display().to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(["pad", "--port", &port, "wave", "--duration", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Mid-wave, the pad tilted by at least 5° (harsh wave at qx = 0: 28° amplitude).
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let sets = emu.with_emulator(|e| e.applied().len());
        if let Some((_, Request::SetTilt { .. }, target)) = last_applied(&emu)
            && sets > 30
            && target[0].abs() >= 500
        {
            break;
        }
        assert!(Instant::now() < deadline, "the wave never started");
        assert!(child.try_wait().unwrap().is_none(), "dmpc-cli exited early");
        std::thread::sleep(Duration::from_millis(5));
    }
    let (signalled_at, _, tilted) = last_applied(&emu).unwrap();
    let ok = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("dmpc-cli did not exit within 5 s of SIG{signal}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let (at, request, target) = last_applied(&emu).unwrap();
    assert_eq!(
        request,
        Request::Neutral,
        "SIG{signal}: the last frame was not NEUTRAL (tilted {tilted:?} cdeg)"
    );
    assert_eq!(target, [0, 0]);
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "an interrupted wave must fail: {status}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    // NEUTRAL came from the program, not from the watchdog (500 ms after the last SET).
    let after = at.saturating_sub(signalled_at);
    assert!(
        after < Duration::from_millis(300),
        "NEUTRAL {after:?} after the last SET seen before the signal"
    );
    // The pad reaches level at 135°/s: at most 28° → ≤ 0.21 s (11 frames).
    std::thread::sleep(Duration::from_millis(400));
    let position = emu.with_emulator(|e| e.model().position_cdeg());
    assert_eq!(
        position,
        [0, 0],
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
    let (_, _, target) = last_applied(&emu).unwrap();
    assert_eq!(target, [6000, -300]);
}
