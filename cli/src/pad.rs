//! `dmpc-cli pad`: talk to the tilting pad (SPEC 11) over its serial port, or to the
//! in-process emulator behind a pseudo-terminal (`--emulator`), which exercises the same
//! driver, serial transport and protocol.
//!
//! * `ping`: protocol and firmware versions, round-trip time.
//! * `set --pitch-deg P --roll-deg R`: one SET_TILT (the driver clamps to ±60° and rounds
//!   to 0.5°; the pad reports what it applied).
//! * `neutral`: go level.
//! * `wave`: plays the SPEC 5 wave `θ(q, t) = A (qx + b) sin(π (T0 + t + qx))` (degrees,
//!   [`WaveModel`]) as the pad's pitch at a fixed platform position, at `--rate-hz`, then
//!   levels the pad. If the program dies mid-wave, the pad's watchdog levels it 500 ms
//!   after the last command.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, ensure};
use clap::{Args, Subcommand, ValueEnum};
use dmpc::tilt::WaveModel;
use hw::emulator::PtyEmulator;
use hw::{BOOT_TIMEOUT, Pad, PadConfig, SerialTransport};

/// Arguments of `pad`.
#[derive(Debug, Args)]
pub struct PadArgs {
    /// Serial port of the pad (for example /dev/ttyACM0 or /dev/serial/by-id/...).
    #[arg(long, global = true)]
    pub port: Option<String>,
    /// Use the in-process pad emulator behind a pseudo-terminal instead of a real pad.
    #[arg(long, global = true)]
    pub emulator: bool,
    /// Per-request timeout, ms.
    #[arg(long, global = true, default_value_t = 100)]
    pub timeout_ms: u64,
    /// Retries after a request's first attempt.
    #[arg(long, global = true, default_value_t = 3)]
    pub retries: u32,
    /// What to send.
    #[command(subcommand)]
    pub command: PadCommand,
}

/// Sea state of the prescribed wave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Sea {
    /// A = 2.3 (Experiment 1).
    Calm,
    /// A = 8 (Experiments 2 and 3).
    Harsh,
}

/// `pad` subcommands.
#[derive(Debug, Subcommand)]
pub enum PadCommand {
    /// PING: print the protocol and firmware versions and the round-trip time.
    Ping {
        /// Number of pings.
        #[arg(long, default_value_t = 1)]
        count: u32,
    },
    /// SET_TILT: command pitch and roll, degrees.
    Set {
        /// Pitch α (about y), degrees.
        #[arg(long, allow_hyphen_values = true)]
        pitch_deg: f64,
        /// Roll β (about x), degrees.
        #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
        roll_deg: f64,
    },
    /// NEUTRAL: go level.
    Neutral,
    /// Play the SPEC 5 wave as the pad's pitch, then go level.
    Wave {
        /// Sea state (amplitude A).
        #[arg(long, value_enum, default_value_t = Sea::Harsh)]
        sea: Sea,
        /// Platform position qx at which the wave is sampled, m.
        #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
        qx: f64,
        /// Duration, s.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Command rate, Hz (the servos refresh at 50 Hz).
        #[arg(long, default_value_t = 50.0)]
        rate_hz: f64,
    },
}

/// A pad over a serial port, with the emulator that serves it when `--emulator` is on.
struct Session {
    pad: Pad<SerialTransport>,
    emulator: Option<PtyEmulator>,
}

fn connect(args: &PadArgs) -> Result<Session> {
    ensure!(args.timeout_ms > 0, "--timeout-ms must be positive");
    let config = PadConfig {
        timeout: Duration::from_millis(args.timeout_ms),
        retries: args.retries,
        ..PadConfig::default()
    };
    let (path, emulator) = match (&args.port, args.emulator) {
        (Some(_), true) => anyhow::bail!("give either --port or --emulator, not both"),
        (None, false) => anyhow::bail!("no pad: give --port PATH (or --emulator for a dry run)"),
        (Some(p), false) => (p.clone(), None),
        (None, true) => {
            let link =
                std::env::temp_dir().join(format!("dmpc-pad-emulator-{}", std::process::id()));
            let emu = PtyEmulator::spawn(&link).context("starting the pad emulator")?;
            println!("emulated pad at {}", link.display());
            (link.display().to_string(), Some(emu))
        }
    };
    let pad = Pad::open_with(&path, config)
        .with_context(|| format!("no pad answering on {path} within {BOOT_TIMEOUT:?}"))?;
    Ok(Session { pad, emulator })
}

/// Runs `dmpc-cli pad ...`.
///
/// # Errors
/// Bad arguments, no pad on the port, or a request that failed after its retries.
pub fn run(args: &PadArgs) -> Result<()> {
    if let PadCommand::Set {
        pitch_deg,
        roll_deg,
    } = args.command
    {
        ensure!(
            pitch_deg.is_finite() && roll_deg.is_finite(),
            "--pitch-deg and --roll-deg must be finite numbers"
        );
    }
    if let PadCommand::Wave {
        duration,
        rate_hz,
        qx,
        ..
    } = args.command
    {
        ensure!(
            duration.is_finite() && duration > 0.0,
            "--duration must be positive"
        );
        ensure!(
            rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 500.0,
            "--rate-hz must be in (0, 500]"
        );
        ensure!(qx.is_finite(), "--qx must be a finite number");
    }
    let mut s = connect(args)?;
    match args.command {
        PadCommand::Ping { count } => {
            for _ in 0..count.max(1) {
                let t0 = Instant::now();
                let pong = s.pad.ping()?;
                println!(
                    "PONG: protocol {}, firmware {}.{}, round trip {:.2} ms",
                    pong.protocol,
                    pong.firmware >> 8,
                    pong.firmware & 0xFF,
                    t0.elapsed().as_secs_f64() * 1e3
                );
            }
        }
        PadCommand::Set {
            pitch_deg,
            roll_deg,
        } => {
            let a = s
                .pad
                .set_tilt(pitch_deg.to_radians(), roll_deg.to_radians())?;
            println!(
                "applied pitch {:.2}°, roll {:.2}° (the pad holds it for 500 ms, then levels)",
                f64::from(a.pitch_cdeg) / 100.0,
                f64::from(a.roll_cdeg) / 100.0
            );
        }
        PadCommand::Neutral => {
            s.pad.neutral()?;
            println!("levelling");
        }
        PadCommand::Wave {
            sea,
            qx,
            duration,
            rate_hz,
        } => wave(&mut s, sea, qx, duration, rate_hz)?,
    }
    let st = s.pad.stats();
    if st.attempts > st.requests {
        println!(
            "link: {} requests, {} attempts, {} timeouts, {} damaged frames, {} reconnects",
            st.requests, st.attempts, st.timeouts, st.damaged_frames, st.reconnects
        );
    }
    Ok(())
}

fn wave(s: &mut Session, sea: Sea, qx: f64, duration: f64, rate_hz: f64) -> Result<()> {
    let model = match sea {
        Sea::Calm => WaveModel::calm(),
        Sea::Harsh => WaveModel::harsh(),
    };
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    let (mut sent, mut worst_quantisation_deg) = (0u64, 0.0f64);
    println!(
        "  t [s]   wave θ [°]   applied [°]{}",
        if s.emulator.is_some() {
            "   pad at [°]"
        } else {
            ""
        }
    );
    let mut next_print = 0.0;
    loop {
        let t = start.elapsed().as_secs_f64();
        if t > duration {
            break;
        }
        let theta_deg = model.pitch_deg(qx, t);
        let a = s.pad.set_tilt(theta_deg.to_radians(), 0.0)?;
        sent += 1;
        let applied_deg = f64::from(a.pitch_cdeg) / 100.0;
        if theta_deg.abs() <= 60.0 {
            worst_quantisation_deg = worst_quantisation_deg.max((applied_deg - theta_deg).abs());
        }
        if t >= next_print {
            next_print += 0.25;
            let at = s
                .emulator
                .as_ref()
                .map(|e| {
                    format!(
                        "{:13.2}",
                        f64::from(e.with_emulator(|e| e.model().position_cdeg()[0])) / 100.0
                    )
                })
                .unwrap_or_default();
            println!("{t:7.2} {theta_deg:12.2} {applied_deg:13.2}{at}");
        }
        let next = start + period.mul_f64((sent) as f64);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    s.pad.neutral()?;
    println!(
        "{sent} commands in {:.2} s ({:.1} Hz), worst quantisation {worst_quantisation_deg:.3}°; levelling",
        start.elapsed().as_secs_f64(),
        sent as f64 / start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(command: PadCommand) -> PadArgs {
        PadArgs {
            port: None,
            emulator: true,
            timeout_ms: 200,
            retries: 3,
            command,
        }
    }

    #[test]
    fn every_subcommand_runs_against_the_emulator() {
        run(&args(PadCommand::Ping { count: 2 })).unwrap();
        run(&args(PadCommand::Set {
            pitch_deg: 75.0,
            roll_deg: -3.3,
        }))
        .unwrap();
        run(&args(PadCommand::Neutral)).unwrap();
        run(&args(PadCommand::Wave {
            sea: Sea::Calm,
            qx: 0.4,
            duration: 0.2,
            rate_hz: 50.0,
        }))
        .unwrap();
    }

    #[test]
    fn bad_arguments_are_errors() {
        let mut a = args(PadCommand::Neutral);
        a.emulator = false;
        let e = run(&a).unwrap_err();
        assert!(e.to_string().contains("--port"), "{e}");
        let e = run(&args(PadCommand::Set {
            pitch_deg: f64::NAN,
            roll_deg: 0.0,
        }))
        .unwrap_err();
        assert!(e.to_string().contains("finite"), "{e}");
        let e = run(&args(PadCommand::Wave {
            sea: Sea::Harsh,
            qx: 0.0,
            duration: -1.0,
            rate_hz: 50.0,
        }))
        .unwrap_err();
        assert!(e.to_string().contains("--duration"), "{e}");
        let mut a = args(PadCommand::Ping { count: 1 });
        a.port = Some("/nonexistent/tty".into());
        a.emulator = false;
        let e = run(&a).unwrap_err();
        assert!(format!("{e:#}").contains("/nonexistent/tty"), "{e:#}");
    }
}
