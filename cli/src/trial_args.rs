//! The flags of a trial and what they make: the arguments of `run` ([`RunArgs`], its
//! trial flags [`TrialArgs`]), the configuration ([`config_of`]) and map ([`map_of`]) of a
//! trial, and its result as rows and a table ([`rows`], [`table`]); shared by `run`, the
//! distributed nodes, the hardware run and the recording.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::ValueEnum;
use dmpc::config::SolveMode;
use dmpc::sim::SolveTimeSummary;
use dmpc::tilt::WaveModel;
use dmpc::{MapChoice, Strategy, TrialConfig, TrialResult};

/// Wave presets (MODEL.md §3).
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum WaveArg {
    /// A = 2.3 (Experiment 1).
    Calm,
    /// A = 8 (Experiments 2 and 3).
    Harsh,
}

/// Solve mode on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ModeArg {
    /// One SQP iteration per period.
    Rti,
    /// SQP to convergence.
    Converged,
}

/// The flags that set up a trial on top of its configuration file (`run`, `export-ocp`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct TrialArgs {
    /// Strategy: cooperative, uav-tilt, usv-tilt, proposed, gp-mean, gp-mean-var.
    #[arg(long)]
    pub strategy: Option<Strategy>,
    /// Wave preset.
    #[arg(long, value_enum)]
    pub wave: Option<WaveArg>,
    /// Platform start x y, m.
    #[arg(long, num_args = 2, value_names = ["X", "Y"], allow_negative_numbers = true)]
    pub platform_start: Option<Vec<f64>>,
    /// Seed of the trial.
    #[arg(long)]
    pub seed: Option<u64>,
    /// GP model file (JSON) for the GP strategies, or `online` to learn the map online
    /// starting from the built-in Experiment 3 data set.
    #[arg(long)]
    pub gp: Option<String>,
    /// Both agents' solve mode.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// The realism model's preset: `ideal` (MODEL.md §8's simulator) or `testbed` (servo lag
    /// and backlash, motion-capture latency and lost frames, radio latency, actuator lag,
    /// thrust error, gusts, ground effect, contact with the moving deck). Replaces the
    /// configuration's `[realism]` table.
    #[arg(long, value_name = "PRESET")]
    pub realism: Option<dmpc::realism::Preset>,
    /// Effects of the realism model to switch off (comma-separated table names:
    /// actuator_lag, thrust_error, command_latency, gust, ground_effect, mocap, servo,
    /// contact).
    #[arg(long, value_name = "EFFECT", value_delimiter = ',')]
    pub realism_off: Vec<dmpc::realism::Effect>,
}

/// Arguments of `run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// TOML configuration (every key optional; the defaults of MODEL.md when absent).
    pub config: Option<PathBuf>,
    /// The trial's flags.
    #[command(flatten)]
    pub trial: TrialArgs,
    /// Print the full configuration (TOML) and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Save a rerun recording to this file (needs the `rerun` feature).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Spawn a rerun viewer and stream to it (needs the `rerun` feature).
    #[arg(long)]
    pub spawn: bool,
    /// Stream to a rerun viewer at this address (needs the `rerun` feature).
    #[arg(long)]
    pub connect: Option<String>,
    /// At sea: write the deck motion the trial's vessel met to this CSV
    /// (`time_s,roll_deg,pitch_deg,heave_m`: the `sea.history_secs` before the trial, then
    /// the trial at 50 Hz), to play on the pad with `pad wave --record FILE --from H` or
    /// to replay in simulation as `[sea] record`.
    #[arg(long, value_name = "FILE.csv", conflicts_with_all = ["hw", "distributed"])]
    pub deck_csv: Option<PathBuf>,
    /// Run the trial on the hardware of the configuration's `[hw]` table (pre-flight
    /// checks, geofence, watchdogs, abort path on any fault or Ctrl-C).
    #[arg(long)]
    pub hw: bool,
    /// With `--hw`: spawn the pad emulator behind a pseudo-terminal instead of opening
    /// `hw.pad_port` (a dry run without the pad).
    #[arg(long, requires = "hw")]
    pub emulate_pad: bool,
    /// With `--hw` and simulated vehicles: pace the simulation to the wall clock (to watch
    /// it, or try Ctrl-C) instead of running it as fast as it goes. With `--distributed`:
    /// the world follows the wall clock and the agents their own (default: lockstep).
    #[arg(long)]
    pub real_time: bool,
    /// Run the world and the two agents as three processes talking over zenoh on
    /// loopback (`dmpc-cli world` and `dmpc-cli agent`; needs the `zenoh` feature). With
    /// `--hw`: the hardware world node (`world --hw`) and the two agents.
    #[arg(long, conflicts_with_all = ["rrd", "spawn", "connect"])]
    pub distributed: bool,
    /// With `--distributed` in lockstep: at most this many simulated seconds per wall
    /// second (0: as fast as the agents go).
    #[arg(long, default_value_t = 0.0, requires = "distributed")]
    pub speed: f64,
    /// With `--distributed`: also connect all three nodes to this zenoh endpoint (a
    /// monitor, a bridge, a test's injector), e.g. `tcp/127.0.0.1:7450` (repeatable).
    #[arg(long, value_name = "ENDPOINT", requires = "distributed")]
    pub attach: Vec<String>,
}

/// The configuration of a trial: the file (or the defaults), then the flags.
///
/// # Errors
/// An unreadable or invalid file, or a flag that makes the configuration invalid.
pub fn config_of(file: Option<&Path>, args: &TrialArgs) -> Result<TrialConfig> {
    let mut config = match file {
        Some(path) => {
            let text = crate::files::read_text(path, crate::files::CONFIG_BYTES, "configuration")?;
            // A hardware configuration's `[hw]` table is checked and then ignored here.
            crate::hwrun::config::split_toml(&text)
                .with_context(|| format!("in {}", path.display()))?
                .0
        }
        None => TrialConfig::default(),
    };
    apply_args(&mut config, args)?;
    config.validate()?;
    Ok(config)
}

/// Applies the trial's flags to a configuration (not validated), refusing a flag that the
/// trial would ignore, by name: `--gp` with a strategy that uses no GP map (the trial
/// would run on the oracle while the command line says GP), `--realism-off` on the ideal
/// simulator (every effect is off already: the trial would be MODEL.md §8's while the command
/// line names a testbed's effect). `--realism-off` naming an effect that a custom
/// `[realism]` does not switch on is redundant, and only warned about.
///
/// # Errors
/// The flag, its value and why the trial would ignore it.
pub fn apply_args(config: &mut TrialConfig, args: &TrialArgs) -> Result<()> {
    if let Some(s) = args.strategy {
        config.strategy = s;
    }
    if let Some(w) = args.wave {
        config.wave.model = match w {
            WaveArg::Calm => WaveModel::calm(),
            WaveArg::Harsh => WaveModel::harsh(),
        };
    }
    if let Some(p) = &args.platform_start {
        config.platform.start[0] = p[0];
        config.platform.start[1] = p[1];
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(m) = args.mode {
        let mode = match m {
            ModeArg::Rti => SolveMode::Rti,
            ModeArg::Converged => SolveMode::Converged,
        };
        config.multirotor.mpc.mode = mode;
        config.platform.mpc.mode = mode;
    }
    if let Some(preset) = args.realism {
        config.realism = preset.config();
    }
    switch_off(config, &args.realism_off)?;
    match args.gp.as_deref() {
        Some(gp) if !config.strategy.uses_gp() => anyhow::bail!(
            "--gp {gp}: strategy {} uses no GP map (only gp-mean and gp-mean-var do), so the trial would ignore it: give --strategy gp-mean or gp-mean-var, or leave --gp out",
            config.strategy
        ),
        Some("online") => config.gp.online = true,
        Some(path) => config.gp.model = Some(PathBuf::from(path)),
        None => {}
    }
    Ok(())
}

/// `--realism-off`: refused on the ideal simulator, warned about for an effect that is
/// not on.
fn switch_off(config: &mut TrialConfig, off: &[dmpc::realism::Effect]) -> Result<()> {
    if off.is_empty() {
        return Ok(());
    }
    if config.realism.is_ideal() {
        let names: Vec<&str> = off.iter().map(|e| e.table()).collect();
        anyhow::bail!(
            "--realism-off {}: the trial runs the ideal simulator (MODEL.md §8's: no [realism] table, or --realism ideal), where every effect is off already: give --realism testbed to switch effects off the testbed, or leave --realism-off out",
            names.join(",")
        );
    }
    for &effect in off {
        if !config.realism.has(effect) {
            eprintln!(
                "warning: --realism-off {}: the realism model ({}) does not switch it on; nothing to switch off",
                effect.table(),
                config.realism.label()
            );
        }
        config.realism.switch_off(effect);
    }
    Ok(())
}

/// The map a trial of `config` uses: the oracle, or the GP of the model file, or the GP
/// trained on the built-in Experiment 3 data set.
///
/// # Errors
/// An unreadable or invalid model file, or a failed fit.
pub fn map_of(config: &TrialConfig) -> Result<MapChoice> {
    if !config.strategy.uses_gp() {
        return Ok(MapChoice::Oracle);
    }
    if let Some(path) = &config.gp.model {
        let gp = gp::GaussianProcess::load_json(path)
            .with_context(|| format!("loading the GP model {}", path.display()))?;
        return Ok(MapChoice::Gp(Box::new(gp)));
    }
    let plan = dmpc::learn::SamplingPlan {
        seed: config.gp.train_seed,
        ..dmpc::learn::SamplingPlan::default()
    };
    let data = dmpc::learn::sample_wave(&config.wave.model, &plan)?;
    let fit = dmpc::learn::fit_tilt_gp(data, 2.0, 4, config.gp.train_seed, &mut |_| {})?;
    Ok(MapChoice::Gp(Box::new(fit.gp)))
}

/// The result as a two-column table.
#[must_use]
pub fn table(r: &TrialResult) -> String {
    two_columns(&rows(r))
}

/// `(name, value)` rows as a two-column table, the names padded to the longest.
#[must_use]
pub fn two_columns(rows: &[(String, String)]) -> String {
    let w = rows
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0);
    rows.iter()
        .map(|(k, v)| format!("{k:<w$}  {v}\n"))
        .collect()
}

/// The rows `"<agent> solves"` of the multirotor's and the platform's solve statistics:
/// count, median, p95 and largest time, QP iterations per solve when `qp_iterations`,
/// and failures.
#[must_use]
pub fn solve_rows(
    multirotor: &SolveTimeSummary,
    platform: &SolveTimeSummary,
    qp_iterations: bool,
) -> Vec<(String, String)> {
    [("multirotor", multirotor), ("platform", platform)]
        .into_iter()
        .map(|(name, s)| {
            let qp = if qp_iterations {
                format!("; {:.1} QP it/solve", s.mean_qp_iterations)
            } else {
                String::new()
            };
            (
                format!("{name} solves"),
                format!(
                    "{} (median {:.0} µs, p95 {:.0} µs, max {:.0} µs{qp}; {} failed)",
                    s.count, s.median_us, s.p95_us, s.max_us, s.failures
                ),
            )
        })
        .collect()
}

/// The result as `(name, value)` rows, formatted for people (the table and the recording's
/// result document).
#[must_use]
pub fn rows(r: &TrialResult) -> Vec<(String, String)> {
    let mut rows: Vec<(String, String)> = vec![
        ("strategy".into(), r.strategy.clone()),
        ("seed".into(), r.seed.to_string()),
        (
            "outcome".into(),
            format!("{:?} ({})", r.outcome, r.reason()),
        ),
        (
            "touchdown tilt".into(),
            format!("{:.2}°", r.touchdown_tilt_deg),
        ),
        (
            "touchdown time".into(),
            format!("{:.3} s", r.touchdown_time_secs),
        ),
        (
            "touchdown point (world)".into(),
            format!(
                "({:.3}, {:.3}, {:.3}) m",
                r.touchdown_world_m[0], r.touchdown_world_m[1], r.touchdown_world_m[2]
            ),
        ),
        (
            "touchdown point (pad)".into(),
            format!(
                "({:.3}, {:.3}) m",
                r.touchdown_pad_m[0], r.touchdown_pad_m[1]
            ),
        ),
        (
            "touchdown speed rel. pad".into(),
            format!("{:.3} m/s", r.touchdown_speed_m_s),
        ),
        (
            "landing allowed at".into(),
            format!("{:.3} s", r.landing_allowed_secs),
        ),
        ("descents aborted".into(), r.aborts.to_string()),
        (
            "periods on a stale goal".into(),
            r.stale_goal_periods.to_string(),
        ),
        (
            "platform linear KE (mean)".into(),
            format!("{:.4} J", r.mean_linear_energy_j),
        ),
        (
            "pad rotational KE (mean)".into(),
            format!("{:.5} J", r.mean_rotational_energy_j),
        ),
        (
            "platform distance".into(),
            format!("{:.3} m", r.platform_distance_m),
        ),
        (
            "(λ_w, λ_v)".into(),
            format!(
                "({:.4e}, {:.4e})",
                r.platform_lambdas[0], r.platform_lambdas[1]
            ),
        ),
        (
            "λ_h (heading, at sea)".into(),
            format!("{:.4e}", r.platform_lambda_h),
        ),
        (
            "wave clock offset".into(),
            format!("{:.3} s", r.wave_offset_secs),
        ),
    ];
    rows.extend(solve_rows(&r.multirotor_solves, &r.platform_solves, true));
    for (name, c) in [
        ("messages to platform", &r.messages_to_platform),
        ("messages to multirotor", &r.messages_to_multirotor),
    ] {
        rows.push((
            name.into(),
            format!("{} sent, {} dropped", c.sent, c.dropped),
        ));
    }
    rows.push(("messages rejected".into(), r.messages_rejected.to_string()));
    rows
}
