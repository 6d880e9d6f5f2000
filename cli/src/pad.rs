//! `dmpc-cli pad`: talk to the tilting pad (SPEC 11) over its serial port, or to the
//! in-process emulator behind a pseudo-terminal (`--emulator`), which exercises the same
//! driver, serial transport and protocol.
//!
//! * `ping`: protocol and firmware versions, round-trip time.
//! * `set --pitch-deg P --roll-deg R`: one SET_TILT (the driver clamps to ±60° and rounds
//!   to 0.5°; a value beyond ±60° is warned about on stderr with the value sent instead;
//!   the pad reports what it applied, and an ACK beyond ±60° is an error).
//! * `neutral`: go level.
//! * `wave`: plays the SPEC 5 wave `θ(q, t) = A (qx + b) sin(π (T0 + t + qx))` (degrees,
//!   [`WaveModel`]) as the pad's pitch at a fixed platform position, at `--rate-hz`, then
//!   levels the pad.
//!
//! `set` and `wave` level the pad on SIGINT, SIGTERM or SIGHUP (NEUTRAL, waiting for its
//! ACK within the request timeout and retries) before they exit non-zero; only if the
//! program is killed outright does the pad's watchdog level it, 500 ms after the last
//! command.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, ensure};
use clap::{Args, Subcommand, ValueEnum};
use dmpc::tilt::WaveModel;
use hw::emulator::PtyEmulator;
use hw::pad_model::LIMIT_CDEG;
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

impl PadCommand {
    /// Whether the command moves the pad (and so must level it when interrupted).
    fn moves_pad(&self) -> bool {
        matches!(self, Self::Set { .. } | Self::Wave { .. })
    }
}

fn validate(command: &PadCommand) -> Result<()> {
    if let PadCommand::Set {
        pitch_deg,
        roll_deg,
    } = *command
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
    } = *command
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
    Ok(())
}

/// Runs `dmpc-cli pad ...`. The commands that move the pad (`set`, `wave`) install the
/// SIGINT/SIGTERM handler ([`crate::signal`]) before connecting: on a signal they send
/// NEUTRAL, wait for its ACK and then fail with "interrupted".
///
/// # Errors
/// Bad arguments, no pad on the port, a request that failed after its retries, an ACK
/// beyond the pad's range, or an interruption (after levelling).
pub fn run(args: &PadArgs) -> Result<()> {
    validate(&args.command)?;
    let interrupt = if args.command.moves_pad() {
        crate::signal::interrupt_flag()
    } else {
        Arc::new(AtomicBool::new(false))
    };
    let mut s = connect(args)?;
    ensure!(
        !crate::signal::raised(&interrupt),
        "interrupted by a signal while connecting; nothing was sent"
    );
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
        } => set(&mut s, pitch_deg, roll_deg, &interrupt)?,
        PadCommand::Neutral => {
            s.pad.neutral()?;
            println!("levelling");
        }
        PadCommand::Wave {
            sea,
            qx,
            duration,
            rate_hz,
        } => wave(&mut s, sea, qx, duration, rate_hz, &interrupt)?,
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

/// Warns on stderr when `value_deg` lies beyond the pad's ±60° range, naming the value the
/// driver will send instead (its clamp: [`hw::pad_model::command_cdeg`]).
fn warn_if_clamped(flag: &str, value_deg: f64) {
    let limit_deg = f64::from(LIMIT_CDEG) / 100.0;
    if value_deg.abs() > limit_deg {
        eprintln!(
            "warning: {flag} {value_deg}° is beyond the pad's ±{limit_deg}° range: clamped to {}°",
            limit_deg.copysign(value_deg)
        );
    }
}

/// NEUTRAL after an interruption, then the error that ends the command.
fn level_after_signal(s: &mut Session, what: &str) -> anyhow::Error {
    match s.pad.neutral() {
        Ok(_) => {
            println!("interrupted: levelling");
            anyhow::anyhow!("interrupted by a signal during {what}; the pad acknowledged NEUTRAL")
        }
        Err(e) => anyhow::anyhow!(
            "interrupted by a signal during {what}, and NEUTRAL failed ({e}); the pad's 500 ms watchdog levels it"
        ),
    }
}

fn set(s: &mut Session, pitch_deg: f64, roll_deg: f64, interrupt: &AtomicBool) -> Result<()> {
    warn_if_clamped("--pitch-deg", pitch_deg);
    warn_if_clamped("--roll-deg", roll_deg);
    let a = s
        .pad
        .set_tilt(pitch_deg.to_radians(), roll_deg.to_radians())?;
    if crate::signal::raised(interrupt) {
        return Err(level_after_signal(s, "pad set"));
    }
    println!(
        "applied pitch {:.2}°, roll {:.2}° (the pad holds it for 500 ms, then levels)",
        f64::from(a.pitch_cdeg) / 100.0,
        f64::from(a.roll_cdeg) / 100.0
    );
    Ok(())
}

/// Sleeps until `until`, in slices of at most 10 ms; returns early (false) on a signal.
fn sleep_until(until: Instant, interrupt: &AtomicBool) -> bool {
    loop {
        if crate::signal::raised(interrupt) {
            return false;
        }
        let Some(left) = until.checked_duration_since(Instant::now()) else {
            return true;
        };
        std::thread::sleep(left.min(Duration::from_millis(10)));
    }
}

fn wave(
    s: &mut Session,
    sea: Sea,
    qx: f64,
    duration: f64,
    rate_hz: f64,
    interrupt: &AtomicBool,
) -> Result<()> {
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
        let a = match s.pad.set_tilt(theta_deg.to_radians(), 0.0) {
            Ok(a) => a,
            // Best effort: a pad that still answers is levelled before the error is told.
            Err(e) => {
                let _ = s.pad.neutral();
                return Err(e).context("pad wave");
            }
        };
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
        if !sleep_until(start + period.mul_f64(sent as f64), interrupt) {
            return Err(level_after_signal(s, "pad wave"));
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
