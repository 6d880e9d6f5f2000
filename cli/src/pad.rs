//! `dmpc-cli pad`: talk to the tilting pad (MODEL.md §11) over its serial port, or to the
//! in-process emulator behind a pseudo-terminal (`--emulator`), which exercises the same
//! driver, serial transport and protocol.
//!
//! * `ping`: protocol and firmware versions, round-trip time.
//! * `set --pitch-deg P --roll-deg R`: one SET_TILT (the driver clamps to ±60° and rounds
//!   to 0.5°; a value beyond ±60° is warned about on stderr with the value sent instead;
//!   the pad reports what it applied, and an ACK beyond ±60° is an error).
//! * `neutral`: go level.
//! * `wave`: plays MODEL.md §3 wave `θ(q, t) = A (qx + b) sin(π (T0 + t + qx))` (degrees,
//!   [`WaveModel`]; `--amplitude calm|harsh`, `--qx`) as the pad's pitch at a fixed
//!   platform position, at `--rate-hz`, then levels the pad.
//! * `wave --sea CONFIG.toml [--seed N]`: plays a deck's motion at sea instead:
//!   the `[sea]` table of a trial configuration (a JONSWAP sea on a vessel, realised from
//!   `--seed`, by default the one a simulated `run` of the configuration meets, from
//!   the trial's start, with [`Deck::build`]; or its `record`), at the vessel at rest at
//!   the configuration's `platform.start` (x, y, heading ψ), as the pad's pitch α and roll
//!   β (MODEL.md §2.3's `[α, β]`, [`DeckMotion::attitude`]). `wave --record DECK.csv` plays a
//!   recorded deck motion (CSV `time_s,roll_deg,pitch_deg,heave_m`,
//!   [`dmpc::sea::DeckRecord`]) from its first row, or `--from SECS` after it (before its
//!   end). Both conflict with the prescribed
//!   wave's `--amplitude` and `--qx`. The pad is first slewed (at 135°/s) to the sea's
//!   attitude at t = 0; then the commands follow the sea within the pad's limits: clamped
//!   to ±60° and slewed at most at 135°/s (the firmware's ramp; the driver rounds them to
//!   0.5°); if the sea asks for more, that is said once on stderr. Heave cannot be played (the pad has no
//!   vertical axis): its span is told at the start, and the summary gives the heave's
//!   range and the largest angle and rate errors between the sea and the pad. A relative
//!   `record` path in the configuration is read from the working directory, as
//!   `dmpc-cli run` reads it.
//!
//! `set` and `wave` level the pad on SIGINT, SIGTERM or SIGHUP (NEUTRAL, waiting for its
//! ACK within the request timeout and retries) before they exit non-zero; only if the
//! program is killed outright does the pad's watchdog level it, 500 ms after the last
//! command.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, ensure};
use clap::{Args, Subcommand, ValueEnum};
use dmpc::sea::{Deck, DeckMotion, SeaConfig, VesselPose};
use dmpc::tilt::WaveModel;
use hw::emulator::PtyEmulator;
use hw::pad_model::{FRAME_PERIOD, LIMIT_CDEG, STEP_CDEG};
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
    /// Play MODEL.md §3 wave as the pad's pitch (or, with `--sea`/`--record`, a deck's
    /// pitch and roll at sea), then go level.
    Wave {
        /// Amplitude A of the prescribed wave: calm (A = 2.3, Experiment 1) or harsh
        /// (A = 8, Experiments 2 and 3).
        #[arg(long, value_enum, default_value_t = Sea::Harsh)]
        amplitude: Sea,
        /// Platform position qx at which the prescribed wave is sampled, m.
        #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
        qx: f64,
        /// Duration, s.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Command rate, Hz (the servos refresh at 50 Hz).
        #[arg(long, default_value_t = 50.0)]
        rate_hz: f64,
        /// Play the deck motion of this trial configuration's `[sea]` table (a sea state
        /// on a vessel, or its `record`), the vessel at rest at `platform.start`.
        #[arg(long, value_name = "CONFIG.toml", conflicts_with_all = ["amplitude", "qx", "record"])]
        sea: Option<PathBuf>,
        /// Play this recorded deck motion (CSV `time_s,roll_deg,pitch_deg,heave_m`) from
        /// its first row (or from `--from`).
        #[arg(long, value_name = "DECK.csv", conflicts_with_all = ["amplitude", "qx"])]
        record: Option<PathBuf>,
        /// Start the record this far after its first row, s (before its end).
        #[arg(
            long,
            value_name = "SECS",
            requires = "record",
            allow_hyphen_values = true
        )]
        from: Option<f64>,
        /// Seed of the sea's realisation (`--sea` with a sea state) [default: the one a
        /// simulated `run` of the configuration meets, from its `seed`, from the trial's
        /// start].
        #[arg(long, requires = "sea", conflicts_with = "record")]
        seed: Option<u64>,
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
            // One link per emulator, so that emulators in one process (tests) never share it.
            static EMULATORS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
            let n = EMULATORS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let link = std::env::temp_dir().join(format!(
                "dmpc-pad-emulator-{}{}",
                std::process::id(),
                if n == 0 {
                    String::new()
                } else {
                    format!("-{n}")
                }
            ));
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
    if let PadCommand::Wave {
        sea: Some(_),
        record: Some(_),
        ..
    } = command
    {
        anyhow::bail!("give either --sea or --record, not both");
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
    execute(args).map(|_| ())
}

/// What a command did, for the tests: the samples of a sea replay and, on the emulator,
/// the pad's target at the end.
#[derive(Debug, Default)]
#[cfg_attr(not(test), allow(dead_code, reason = "the tests read the outcome"))]
struct Outcome {
    /// The sea replay's samples (`wave --sea`/`--record`).
    sea: Option<SeaSummary>,
    /// The emulator's target after the command, centidegrees `[α, β]`.
    emulator_target_cdeg: Option<[i16; 2]>,
    /// Every SET_TILT and NEUTRAL the emulator accepted, in order (empty without one).
    emulator_applied: Vec<hw::emulator::Applied>,
}

fn execute(args: &PadArgs) -> Result<Outcome> {
    validate(&args.command)?;
    // The deck is read before any pad is touched, so a bad file fails without one.
    let replay = match &args.command {
        PadCommand::Wave {
            sea,
            record,
            seed,
            from,
            ..
        } => load_replay(sea.as_deref(), record.as_deref(), *seed, *from)?,
        _ => None,
    };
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
    let mut outcome = Outcome::default();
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
            amplitude,
            qx,
            duration,
            rate_hz,
            ..
        } => match &replay {
            Some(r) => {
                outcome.sea = Some(sea_wave(&mut s, r, duration, rate_hz, &interrupt)?);
            }
            None => wave(&mut s, amplitude, qx, duration, rate_hz, &interrupt)?,
        },
    }
    if let Some(e) = &s.emulator {
        let (target, applied) =
            e.with_emulator(|e| (e.model().target_cdeg(), e.applied().to_vec()));
        outcome.emulator_target_cdeg = Some(target);
        outcome.emulator_applied = applied;
    }
    let st = s.pad.stats();
    if st.attempts > st.requests {
        println!(
            "link: {} requests, {} attempts, {} timeouts, {} damaged frames, {} reconnects",
            st.requests, st.attempts, st.timeouts, st.damaged_frames, st.reconnects
        );
    }
    Ok(outcome)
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
    amplitude: Sea,
    qx: f64,
    duration: f64,
    rate_hz: f64,
    interrupt: &AtomicBool,
) -> Result<()> {
    let model = match amplitude {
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

/// A deck to play on the pad (`wave --sea`/`--record`): its motion source, the vessel's
/// pose, and what to call it.
struct Replay {
    deck: Deck,
    pose: VesselPose,
    /// The deck's clock at the replay's start, s (the trial's wave-clock offset).
    t0_secs: f64,
    what: String,
}

/// Reads the deck of `--sea CONFIG` (its `[sea]` table, realised from `seed`) or of
/// `--record CSV` from `from` seconds into it; `None` for the prescribed wave. Errors name
/// the flag and the file.
fn load_replay(
    sea: Option<&Path>,
    record: Option<&Path>,
    seed: Option<u64>,
    from: Option<f64>,
) -> Result<Option<Replay>> {
    if let Some(path) = sea {
        let name = path.display();
        let text = crate::files::read_text(path, crate::files::CONFIG_BYTES, "configuration")
            .context("--sea")?;
        // A hardware configuration's `[hw]` table is checked and then ignored here.
        let (config, _) = crate::hwrun::config::split_toml(&text)
            .with_context(|| format!("--sea {name}: not a trial configuration"))?;
        let Some(sea_config) = config.sea.as_ref() else {
            anyhow::bail!(
                "--sea {name}: the configuration has no [sea] table (a sea state or a record to play)"
            );
        };
        // By default the sea a simulated `run` of this configuration meets, from its start.
        let trial_seeds = dmpc::sim::TrialSeeds::of(&config);
        let (seed, t0_secs) = match seed {
            Some(s) => (s, 0.0),
            None => (trial_seeds.sea, trial_seeds.wave_offset_secs),
        };
        let deck = Deck::build(sea_config, seed)
            .with_context(|| format!("--sea {name}: building its deck"))?;
        let [x, y, psi] = config.platform.start;
        let pose = VesselPose::at_rest(config.platform.start);
        let what = match &sea_config.record {
            Some(r) => format!("the deck record {} of {name}", r.display()),
            None => format!(
                "the [sea] of {name} (H_s {} m, T_p {} s, seed {seed}) on the vessel at rest at x {x} m, y {y} m, heading {:.1}°",
                sea_config.state.significant_height_m,
                sea_config.state.peak_period_secs,
                psi.to_degrees()
            ),
        };
        return Ok(Some(Replay {
            deck,
            pose,
            t0_secs,
            what,
        }));
    }
    if let Some(path) = record {
        let from_secs = from.unwrap_or(0.0);
        ensure!(
            from_secs.is_finite() && from_secs >= 0.0,
            "--from {from_secs}: must be a time ≥ 0 s into the record"
        );
        let config = SeaConfig {
            record: Some(path.to_path_buf()),
            record_start_secs: from_secs,
            ..SeaConfig::default()
        };
        let deck = Deck::build(&config, 0)
            .with_context(|| format!("--record {} --from {from_secs}", path.display()))?;
        if let Deck::Record { record, .. } = &deck {
            let [t0, t1] = record.span_secs();
            ensure!(
                from_secs < t1 - t0,
                "--from {from_secs}: at or after the end of the record {} ({:.3} s long)",
                path.display(),
                t1 - t0
            );
        }
        let what = if from_secs > 0.0 {
            format!("the deck record {} from {from_secs} s", path.display())
        } else {
            format!("the deck record {}", path.display())
        };
        return Ok(Some(Replay {
            deck,
            pose: VesselPose::default(),
            t0_secs: 0.0,
            what,
        }));
    }
    Ok(None)
}

/// The pad's slew limit, °/s (135°/s: the firmware's 2.7° per 20 ms frame).
fn rate_limit_deg_s() -> f64 {
    f64::from(STEP_CDEG) / 100.0 / FRAME_PERIOD.as_secs_f64()
}

/// One SET_TILT of a sea replay, degrees `[α pitch, β roll]`.
#[derive(Debug, Clone, Copy)]
#[cfg_attr(not(test), allow(dead_code, reason = "the tests read the samples"))]
struct SeaSample {
    /// Time since the replay's start, s.
    t: f64,
    /// The sea's attitude.
    asked_deg: [f64; 2],
    /// The sea's attitude rates, °/s.
    asked_rate_deg_s: [f64; 2],
    /// The command sent (within ±60° and 135°/s of the previous one), before the driver's
    /// rounding to 0.5°.
    command_deg: [f64; 2],
    /// Whether the limits moved the command away from the sea, per axis.
    limited: [bool; 2],
    /// What the pad acknowledged.
    applied_deg: [f64; 2],
    /// The heave the pad cannot play, m.
    heave_m: f64,
}

/// A sea replay's samples and errors.
#[derive(Debug, Default)]
#[cfg_attr(not(test), allow(dead_code, reason = "the tests read the samples"))]
struct SeaSummary {
    samples: Vec<SeaSample>,
    /// Lowest and highest heave played over, m.
    heave_range_m: [f64; 2],
    /// Largest `|asked − applied|` per axis, °.
    angle_error_deg: [f64; 2],
    /// Largest `|asked rate − applied rate|` per axis, °/s.
    rate_error_deg_s: [f64; 2],
}

fn attitude_deg(m: &DeckMotion) -> [f64; 2] {
    m.attitude().map(f64::to_degrees)
}

fn rates_deg_s(m: &DeckMotion) -> [f64; 2] {
    [m.pitch_rate_rad_s, m.roll_rate_rad_s].map(f64::to_degrees)
}

/// The most samples the look-ahead over the replay takes (heave span, limits).
const PRESCAN_SAMPLES: f64 = 100_000.0;

/// What the sea asks for over `[0, duration]`: largest |angle| (°), largest |rate| (°/s),
/// heave range (m), sampled at the command rate (at most [`PRESCAN_SAMPLES`] samples).
fn prescan(r: &Replay, duration: f64, rate_hz: f64) -> (f64, f64, [f64; 2]) {
    let n = (duration * rate_hz).ceil().clamp(1.0, PRESCAN_SAMPLES) as usize;
    let (mut angle, mut rate, mut heave) = (0.0f64, 0.0f64, [f64::INFINITY, f64::NEG_INFINITY]);
    for i in 0..=n {
        let m = r
            .deck
            .motion(&r.pose, r.t0_secs + duration * i as f64 / n as f64);
        angle = attitude_deg(&m).iter().fold(angle, |a, v| a.max(v.abs()));
        rate = rates_deg_s(&m).iter().fold(rate, |a, v| a.max(v.abs()));
        heave = [heave[0].min(m.heave_m), heave[1].max(m.heave_m)];
    }
    (angle, rate, heave)
}

/// Warns once (each) that the sea asks for more than the pad's ±60° or 135°/s.
#[derive(Debug, Default)]
struct LimitWarnings {
    angle: bool,
    rate: bool,
}

impl LimitWarnings {
    fn check(&mut self, angle_deg: f64, rate_deg_s: f64, at: &str) {
        let limit_deg = f64::from(LIMIT_CDEG) / 100.0;
        let limit_rate = rate_limit_deg_s();
        if !self.angle && angle_deg > limit_deg {
            self.angle = true;
            eprintln!(
                "warning: the sea asks for {angle_deg:.1}° {at}, beyond the pad's ±{limit_deg}° range: commands are clamped to ±{limit_deg}°"
            );
        }
        if !self.rate && rate_deg_s > limit_rate {
            self.rate = true;
            eprintln!(
                "warning: the sea asks for {rate_deg_s:.0}°/s {at}, beyond the pad's {limit_rate}°/s: commands slew at {limit_rate}°/s"
            );
        }
    }
}

/// Plays a deck's pitch and roll on the pad at `rate_hz` for `duration`, then levels it.
/// Each command is the sea's attitude clamped to ±60° and moved at most 135°/s × the time
/// since the previous one; the driver rounds it to 0.5°.
fn sea_wave(
    s: &mut Session,
    r: &Replay,
    duration: f64,
    rate_hz: f64,
    interrupt: &AtomicBool,
) -> Result<SeaSummary> {
    let limit_deg = f64::from(LIMIT_CDEG) / 100.0;
    let limit_rate = rate_limit_deg_s();
    let mut warnings = announce(r, duration, rate_hz);
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    // The pad starts level (a pad without commands levels within 520 ms); it is first
    // slewed to the sea's attitude at t = 0, so the replay starts on the sea.
    let first =
        attitude_deg(&r.deck.motion(&r.pose, r.t0_secs)).map(|a| a.clamp(-limit_deg, limit_deg));
    let largest = first[0].abs().max(first[1].abs());
    if largest >= 0.25 {
        println!(
            "going to the sea's attitude at t = 0 first: pitch {:.2}°, roll {:.2}°",
            first[0], first[1]
        );
        // A straight ramp of n commands, each at most 135°/s × the period from the last.
        let n = (largest / (limit_rate / rate_hz)).ceil().max(1.0) as u32;
        let lead_in = Instant::now();
        for k in 1..=n {
            let w = f64::from(k) / f64::from(n);
            if let Err(e) = s
                .pad
                .set_tilt((w * first[0]).to_radians(), (w * first[1]).to_radians())
            {
                let _ = s.pad.neutral();
                return Err(e).context("pad wave: going to the sea's first attitude");
            }
            // After the last, one servo frame to finish the slew; then the replay.
            let pause = if k == n { FRAME_PERIOD } else { Duration::ZERO };
            if !sleep_until(lead_in + period * k + pause, interrupt) {
                return Err(level_after_signal(s, "pad wave"));
            }
        }
    }
    // Within 0.25° of level if there was no lead-in: the same 0.5° step on the pad.
    let mut command = first;
    println!(
        "  t [s]   asked α [°]  β [°]   applied α [°]  β [°]{}",
        if s.emulator.is_some() {
            "   pad at α [°]  β [°]"
        } else {
            ""
        }
    );
    let start = Instant::now();
    let mut summary = SeaSummary {
        heave_range_m: [f64::INFINITY, f64::NEG_INFINITY],
        ..SeaSummary::default()
    };
    let mut t_prev = 0.0f64;
    let mut next_print = 0.0;
    loop {
        let t = start.elapsed().as_secs_f64();
        if t > duration {
            break;
        }
        let m = r.deck.motion(&r.pose, r.t0_secs + t);
        let asked = attitude_deg(&m);
        let asked_rate = rates_deg_s(&m);
        warnings.check(
            asked[0].abs().max(asked[1].abs()),
            asked_rate[0].abs().max(asked_rate[1].abs()),
            &format!("at t = {t:.2} s"),
        );
        let dt = t - t_prev;
        let step = limit_rate * dt;
        let mut limited = [false; 2];
        let mut applied_rate = asked_rate;
        for i in 0..2 {
            let target = asked[i].clamp(-limit_deg, limit_deg);
            let next = (command[i] + (target - command[i]).clamp(-step, step))
                .clamp(-limit_deg, limit_deg);
            limited[i] = (next - asked[i]).abs() > 1e-9;
            if limited[i] {
                // Where the limits bite the pad moves as the commands do.
                applied_rate[i] = if dt > 0.0 {
                    (next - command[i]) / dt
                } else {
                    0.0
                };
            }
            command[i] = next;
        }
        t_prev = t;
        let a = match s
            .pad
            .set_tilt(command[0].to_radians(), command[1].to_radians())
        {
            Ok(a) => a,
            // Best effort: a pad that still answers is levelled before the error is told.
            Err(e) => {
                let _ = s.pad.neutral();
                return Err(e).context("pad wave");
            }
        };
        let applied = [
            f64::from(a.pitch_cdeg) / 100.0,
            f64::from(a.roll_cdeg) / 100.0,
        ];
        for i in 0..2 {
            summary.angle_error_deg[i] =
                summary.angle_error_deg[i].max((asked[i] - applied[i]).abs());
            summary.rate_error_deg_s[i] =
                summary.rate_error_deg_s[i].max((asked_rate[i] - applied_rate[i]).abs());
        }
        summary.heave_range_m = [
            summary.heave_range_m[0].min(m.heave_m),
            summary.heave_range_m[1].max(m.heave_m),
        ];
        summary.samples.push(SeaSample {
            t,
            asked_deg: asked,
            asked_rate_deg_s: asked_rate,
            command_deg: command,
            limited,
            applied_deg: applied,
            heave_m: m.heave_m,
        });
        if t >= next_print {
            next_print += 0.25;
            print_row(s, t, asked, applied);
        }
        let sent = summary.samples.len();
        if !sleep_until(start + period.mul_f64(sent as f64), interrupt) {
            return Err(level_after_signal(s, "pad wave"));
        }
    }
    s.pad.neutral()?;
    print_summary(&summary, start.elapsed().as_secs_f64(), limit_deg);
    Ok(summary)
}

/// What the replay will play, said before it starts: its source, a record's end, the
/// heave it cannot play and the limits it will hit (the warnings, once each).
fn announce(r: &Replay, duration: f64, rate_hz: f64) -> LimitWarnings {
    println!("playing {} for {duration} s at {rate_hz} Hz", r.what);
    if let Deck::Record { record, start_secs } = &r.deck {
        let end = record.span_secs()[1] - start_secs;
        if end < duration {
            println!("the record ends {end:.2} s into the replay; the pad then holds its last row");
        }
    }
    let (angle, rate, heave) = prescan(r, duration, rate_hz);
    println!(
        "heave is not played: the pad has no vertical axis; the deck's heave here spans ±{:.3} m ({:.3} to {:.3} m)",
        0.5 * (heave[1] - heave[0]),
        heave[0],
        heave[1]
    );
    let mut warnings = LimitWarnings::default();
    warnings.check(angle, rate, "in this replay");
    warnings
}

/// One row of the sea's table: time, asked and applied pitch and roll (deg), and where the
/// emulated pad is, if it is emulated.
fn print_row(s: &Session, t: f64, asked: [f64; 2], applied: [f64; 2]) {
    let at = s
        .emulator
        .as_ref()
        .map(|e| {
            let p = e.with_emulator(|e| e.model().position_cdeg());
            format!(
                "{:14.2} {:6.2}",
                f64::from(p[0]) / 100.0,
                f64::from(p[1]) / 100.0
            )
        })
        .unwrap_or_default();
    println!(
        "{t:7.2} {:13.2} {:6.2} {:15.2} {:6.2}{at}",
        asked[0], asked[1], applied[0], applied[1]
    );
}

/// The sea's summary: commands and rate, the heave not played, the largest errors.
fn print_summary(summary: &SeaSummary, elapsed: f64, limit_deg: f64) {
    let limit_rate = rate_limit_deg_s();
    let sent = summary.samples.len();
    let [h0, h1] = summary.heave_range_m;
    println!(
        "{sent} commands in {elapsed:.2} s ({:.1} Hz); levelling",
        sent as f64 / elapsed
    );
    if sent > 0 {
        println!("heave not played: {h0:.3} to {h1:.3} m");
    }
    let [ea, eb] = summary.angle_error_deg;
    let [ra, rb] = summary.rate_error_deg_s;
    println!(
        "largest error asked − applied: pitch {ea:.2}°, roll {eb:.2}° (limits ±{limit_deg}°, {limit_rate}°/s, 0.5° rounding); rate: pitch {ra:.1}°/s, roll {rb:.1}°/s"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn args(command: PadCommand) -> PadArgs {
        PadArgs {
            port: None,
            emulator: true,
            timeout_ms: 200,
            retries: 3,
            command,
        }
    }

    use hw::protocol::Request;

    /// What the emulator accepted: each request with the target after it, cdeg.
    fn accepted(o: &Outcome) -> Vec<(Request, [i16; 2])> {
        o.emulator_applied
            .iter()
            .map(|a| (a.request, a.target_cdeg))
            .collect()
    }

    /// A prescribed wave of `duration` s at 50 Hz: its SET_TILT pitches, in order, after
    /// checking that each is roll 0 and applied unchanged (its target is the request), that
    /// there are 1 to `⌊50 duration⌋ + 1` of them, and that NEUTRAL (target level) is last.
    fn wave_pitches_cdeg(amplitude: Sea, qx: f64, duration: f64) -> Vec<i16> {
        let o = execute(&args(PadCommand::Wave {
            amplitude,
            qx,
            duration,
            rate_hz: 50.0,
            sea: None,
            record: None,
            seed: None,
            from: None,
        }))
        .unwrap();
        let accepted = accepted(&o);
        let (last, sets) = accepted.split_last().unwrap();
        assert_eq!(*last, (Request::Neutral, [0, 0]), "{accepted:?}");
        let most = (50.0 * duration).floor() as usize + 1;
        assert!(
            (1..=most).contains(&sets.len()),
            "{} SET_TILTs, at most {most}",
            sets.len()
        );
        sets.iter()
            .map(|&(request, target)| match request {
                Request::SetTilt {
                    pitch_cdeg,
                    roll_cdeg: 0,
                } if target == [pitch_cdeg, 0] => pitch_cdeg,
                _ => panic!("not a pitch applied unchanged: {request:?} → {target:?}"),
            })
            .collect()
    }

    /// MODEL.md §3's wave `θ = A (qx + b) sin(π (T0 + t + qx))`, degrees, with `b = 3.5` m,
    /// `T0 = 5` s, written out here as the reference.
    fn theta_deg(a: f64, qx: f64, t: f64) -> f64 {
        a * (qx + 3.5) * (std::f64::consts::PI * (5.0 + t + qx)).sin()
    }

    /// Every subcommand against the emulator, checked by what the emulator accepted: `ping`
    /// moves nothing; `set 75° −3.3°` arrives as the driver's clamp to 60° and the nearest
    /// 0.5° step, −3.5°; `neutral` levels; a wave's pitches follow `θ` on the 0.5° grid,
    /// clamped to ±60°.
    #[test]
    fn every_subcommand_runs_against_the_emulator() {
        let o = execute(&args(PadCommand::Ping { count: 2 })).unwrap();
        assert_eq!(accepted(&o), []);
        assert_eq!(o.emulator_target_cdeg, Some([0, 0]));

        let o = execute(&args(PadCommand::Set {
            pitch_deg: 75.0,
            roll_deg: -3.3,
        }))
        .unwrap();
        let sent = Request::SetTilt {
            pitch_cdeg: 6000,
            roll_cdeg: -350,
        };
        assert_eq!(accepted(&o), [(sent, [6000, -350])]);

        let o = execute(&args(PadCommand::Neutral)).unwrap();
        assert_eq!(accepted(&o), [(Request::Neutral, [0, 0])]);
        assert_eq!(o.emulator_target_cdeg, Some([0, 0]));

        // Calm (A = 2.3) at qx = 0.4 over 0.2 s: θ = 8.97° sin(π (5.4 + t)) runs from
        // −8.53° down to −8.97° at t = 0.1 s and back, so the pad gets −8.5° or −9°,
        // first falling, then rising.
        let pitches = wave_pitches_cdeg(Sea::Calm, 0.4, 0.2);
        let grid: Vec<i16> = (0..=200)
            .map(|i| (theta_deg(2.3, 0.4, f64::from(i) * 1e-3) * 2.0).round() as i16 * 50)
            .collect();
        assert_eq!(
            (grid.iter().min(), grid.iter().max()),
            (Some(&-900), Some(&-850))
        );
        assert!(pitches.iter().all(|p| grid.contains(p)), "{pitches:?}");
        let lowest = pitches.iter().position(|&p| p == -900).unwrap_or(0);
        assert!(
            pitches[..=lowest].windows(2).all(|w| w[1] <= w[0])
                && pitches[lowest..].windows(2).all(|w| w[1] >= w[0]),
            "{pitches:?}"
        );

        // Harsh (A = 8) at qx = 4.5: θ = −64° cos(π t) is beyond −60° until
        // t = arccos(60/64)/π = 0.113 s, then rises to −51.78° at 0.2 s: the pad gets −60°
        // first (the clamp), then a rising pitch, never below −60°, never above −52° (the
        // grid's nearest to −51.78°).
        let pitches = wave_pitches_cdeg(Sea::Harsh, 4.5, 0.2);
        assert!((theta_deg(8.0, 4.5, 0.0) + 64.0).abs() < 1e-9);
        assert_eq!(pitches[0], -6000, "{pitches:?}");
        assert!(
            pitches
                .iter()
                .all(|p| (-6000..=-5200).contains(p) && p % 50 == 0),
            "{pitches:?}"
        );
        assert!(pitches.windows(2).all(|w| w[1] >= w[0]), "{pitches:?}");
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
            amplitude: Sea::Harsh,
            qx: 0.0,
            duration: -1.0,
            rate_hz: 50.0,
            sea: None,
            record: None,
            seed: None,
            from: None,
        }))
        .unwrap_err();
        assert!(e.to_string().contains("--duration"), "{e}");
        let mut a = args(PadCommand::Ping { count: 1 });
        a.port = Some("/nonexistent/tty".into());
        a.emulator = false;
        let e = run(&a).unwrap_err();
        assert!(format!("{e:#}").contains("/nonexistent/tty"), "{e:#}");
    }

    fn wave_args(sea: Option<PathBuf>, record: Option<PathBuf>, duration: f64) -> PadArgs {
        args(PadCommand::Wave {
            amplitude: Sea::Harsh,
            qx: 0.0,
            duration,
            rate_hz: 50.0,
            sea,
            record,
            seed: None,
            from: None,
        })
    }

    /// A fresh directory for one test's files.
    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("dmpc-pad-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Every command within the pad's range, on the 0.5° grid within 0.25° of the limited
    /// command; where the limits did not bite, the pad follows the sea within the quantum.
    fn check_limits(summary: &SeaSummary) {
        for s in &summary.samples {
            for i in 0..2 {
                assert!(s.applied_deg[i].abs() <= 60.0, "{s:?}");
                assert!(
                    (s.applied_deg[i] - s.command_deg[i]).abs() <= 0.25 + 1e-6,
                    "{s:?}"
                );
                if !s.limited[i] {
                    assert!((s.applied_deg[i] - s.asked_deg[i]).abs() <= 0.5, "{s:?}");
                }
            }
        }
        for w in summary.samples.windows(2) {
            let dt = w[1].t - w[0].t;
            for i in 0..2 {
                let slew = (w[1].command_deg[i] - w[0].command_deg[i]).abs();
                assert!(slew <= 135.0 * dt + 1e-9, "{w:?}");
            }
        }
    }

    #[test]
    fn a_sea_config_moves_the_pad_and_ends_level() {
        let dir = temp_dir("sea");
        let config = dir.join("sea.toml");
        std::fs::write(
            &config,
            "[platform]\nstart = [0.0, 0.0, 0.0]\n[sea.state]\nsignificant_height_m = 0.2\n",
        )
        .unwrap();
        let out = execute(&wave_args(Some(config), None, 1.0)).unwrap();
        let sea = out.sea.unwrap();
        assert!(sea.samples.len() >= 20, "{}", sea.samples.len());
        check_limits(&sea);
        let moved = sea
            .samples
            .iter()
            .map(|s| s.applied_deg[0].abs().max(s.applied_deg[1].abs()))
            .fold(0.0, f64::max);
        assert!(moved >= 0.5, "the pad did not move: {moved}°");
        let [h0, h1] = sea.heave_range_m;
        assert!(h0 < h1 && h1 - h0 < 1.0, "{h0} {h1}");
        assert_eq!(out.emulator_target_cdeg, Some([0, 0]), "not levelled");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_record_is_replayed_within_the_quantum() {
        let dir = temp_dir("record");
        let csv = dir.join("deck.csv");
        // 15°/s of pitch and −10°/s of roll, back, a hold, then a jump to 70° (beyond the
        // pad's range, at 380°/s: beyond its rate).
        std::fs::write(
            &csv,
            "time_s,roll_deg,pitch_deg,heave_m\n0.0,0,0,0\n0.4,-4,6,0.1\n0.8,4,-6,-0.1\n1.0,4,-6,0\n1.2,4,70,0\n",
        )
        .unwrap();
        let out = execute(&wave_args(None, Some(csv), 1.8)).unwrap();
        let sea = out.sea.unwrap();
        check_limits(&sea);
        for s in sea.samples.iter().filter(|s| s.t < 0.4) {
            assert!((s.asked_deg[0] - 15.0 * s.t).abs() < 1e-9, "{s:?}");
            assert!((s.asked_deg[1] + 10.0 * s.t).abs() < 1e-9, "{s:?}");
            assert!((s.asked_rate_deg_s[0] - 15.0).abs() < 1e-9, "{s:?}");
        }
        for s in sea.samples.iter().filter(|s| s.t < 1.0) {
            assert_eq!(s.limited, [false, false], "{s:?}");
            for i in 0..2 {
                assert!(
                    (s.applied_deg[i] - s.asked_deg[i]).abs() <= 0.25 + 1e-6,
                    "{s:?}"
                );
            }
        }
        // The jump: slewed at 135°/s, clamped to 60° (66° from −6° take 0.49 s).
        assert!(sea.samples.iter().any(|s| s.t > 1.05 && s.limited[0]));
        let last = sea.samples.last().unwrap();
        assert!(
            last.t > 1.6 && (last.applied_deg[0] - 60.0).abs() < 1e-9,
            "{last:?}"
        );
        // The largest pitch error: at the jump's end, asked 70°, the pad some 40° behind.
        let e = sea.angle_error_deg[0];
        assert!(e > 30.0 && e <= 76.0, "{:?}", sea.angle_error_deg);
        assert!(
            sea.angle_error_deg[1] <= 0.25 + 1e-6,
            "{:?}",
            sea.angle_error_deg
        );
        assert!(
            sea.rate_error_deg_s[0] > 200.0,
            "{:?}",
            sea.rate_error_deg_s
        );
        let [h0, h1] = sea.heave_range_m;
        assert!(
            (-0.1..-0.07).contains(&h0) && h1 <= 0.1 && h1 > 0.07,
            "{h0} {h1}"
        );
        assert!(sea.samples.iter().all(|s| s.heave_m.abs() <= 0.1));
        assert_eq!(out.emulator_target_cdeg, Some([0, 0]), "not levelled");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_record_starts_where_from_says_and_not_past_its_end() {
        let dir = temp_dir("record-from");
        let csv = dir.join("deck.csv");
        std::fs::write(
            &csv,
            "time_s,roll_deg,pitch_deg,heave_m\n10.0,0,0,0\n10.4,-4,6,0.1\n10.8,4,-6,-0.1\n11.0,4,-6,0\n",
        )
        .unwrap();
        let mut a = wave_args(None, Some(csv.clone()), 0.3);
        let PadCommand::Wave { from, .. } = &mut a.command else {
            unreachable!()
        };
        *from = Some(0.4);
        let sea = execute(&a).unwrap().sea.unwrap();
        check_limits(&sea);
        // 0.4 s after the first row: pitch 6° → −6° and roll −4° → 4° over 0.4 s.
        for s in &sea.samples {
            assert!((s.asked_deg[0] - (6.0 - 30.0 * s.t)).abs() < 1e-9, "{s:?}");
            assert!((s.asked_deg[1] - (-4.0 + 20.0 * s.t)).abs() < 1e-9, "{s:?}");
        }
        let err = |from_secs: f64| {
            let mut a = wave_args(None, Some(csv.clone()), 0.3);
            let PadCommand::Wave { from, .. } = &mut a.command else {
                unreachable!()
            };
            *from = Some(from_secs);
            format!("{:#}", execute(&a).unwrap_err())
        };
        let e = err(1.0);
        assert!(e.contains("--from 1") && e.contains("1.000 s long"), "{e}");
        let e = err(-0.5);
        assert!(e.contains("--from -0.5"), "{e}");
        let e = err(f64::NAN);
        assert!(e.contains("--from NaN"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn bad_sea_inputs_name_the_cause() {
        let dir = temp_dir("bad");
        let err = |a: PadArgs| format!("{:#}", execute(&a).unwrap_err());
        let missing = dir.join("missing.toml");
        let e = err(wave_args(Some(missing.clone()), None, 0.1));
        assert!(e.contains("--sea") && e.contains("missing.toml"), "{e}");
        let e = err(wave_args(None, Some(dir.join("missing.csv")), 0.1));
        assert!(e.contains("--record") && e.contains("missing.csv"), "{e}");
        let no_sea = dir.join("no-sea.toml");
        std::fs::write(&no_sea, "seed = 3\n").unwrap();
        let e = err(wave_args(Some(no_sea), None, 0.1));
        assert!(e.contains("--sea") && e.contains("no [sea]"), "{e}");
        let typo = dir.join("typo.toml");
        std::fs::write(&typo, "[sea.state]\nsignificant_hieght_m = 0.2\n").unwrap();
        let e = err(wave_args(Some(typo), None, 0.1));
        assert!(
            e.contains("--sea") && e.contains("significant_hieght_m"),
            "{e}"
        );
        let gone = dir.join("gone-record.toml");
        std::fs::write(&gone, "[sea]\nrecord = \"/nonexistent/deck.csv\"\n").unwrap();
        let e = err(wave_args(Some(gone), None, 0.1));
        assert!(
            e.contains("--sea") && e.contains("/nonexistent/deck.csv"),
            "{e}"
        );
        let bad_csv = dir.join("bad.csv");
        std::fs::write(
            &bad_csv,
            "time_s,roll_deg,pitch_deg,heave_m\n0,0,0,0\n1,x,0,0\n",
        )
        .unwrap();
        let e = err(wave_args(None, Some(bad_csv), 0.1));
        assert!(e.contains("--record") && e.contains("line 3"), "{e}");
        let e = err(wave_args(
            Some(missing.clone()),
            Some(dir.join("d.csv")),
            0.1,
        ));
        assert!(e.contains("--sea") && e.contains("--record"), "{e}");
        // On the command line, clap refuses the mixtures, naming both flags.
        let parse = |extra: &[&str]| {
            let mut argv = vec!["dmpc-cli", "pad", "--emulator", "wave"];
            argv.extend_from_slice(extra);
            crate::Cli::try_parse_from(argv).map(|_| ())
        };
        for (extra, flags) in [
            (
                &["--sea", "s.toml", "--amplitude", "calm"][..],
                ["--sea", "--amplitude"],
            ),
            (&["--sea", "s.toml", "--qx", "0.3"][..], ["--sea", "--qx"]),
            (
                &["--record", "d.csv", "--qx", "0.3"][..],
                ["--record", "--qx"],
            ),
            (
                &["--sea", "s.toml", "--record", "d.csv"][..],
                ["--sea", "--record"],
            ),
            (
                &["--record", "d.csv", "--seed", "2"][..],
                ["--seed", "--record"],
            ),
            (&["--seed", "2"][..], ["--seed", "--sea"]),
        ] {
            let e = parse(extra)
                .map_err(|e| e.to_string())
                .expect_err(&format!("{extra:?}"));
            assert!(flags.iter().all(|f| e.contains(f)), "{extra:?}: {e}");
        }
        parse(&["--sea", "s.toml", "--seed", "2", "--duration", "3"]).unwrap();
        parse(&["--record", "d.csv", "--rate-hz", "20"]).unwrap();
        parse(&["--amplitude", "calm", "--qx", "0.4"]).unwrap();
        let _ = std::fs::remove_dir_all(dir);
    }
}
