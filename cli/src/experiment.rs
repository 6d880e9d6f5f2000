//! `dmpc-cli experiment exp1|exp2|exp3|all|comms|waves --out DIR`: the paper's
//! experiments (MODEL.md §9) and our sweeps beyond them, in parallel, resumable, with a
//! progress bar; per trial a JSON record, per experiment a CSV of every trial and a
//! summary (JSON and a Markdown table); REPORT.md covers every experiment found in DIR.

mod store;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use dmpc::experiment::{
    CSV_HEADER, Experiment, RecordError, TrialKey, TrialRecord, csv_row, trial_keys_under,
};
use dmpc::realism::{Effect, Preset, RealismConfig};
use dmpc::sim::NoObserver;
use dmpc::{MapChoice, TrialConfig, run_trial};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

pub use crate::summary::{cells_that_ran, of_preset, stem, summary_table};

/// Arguments of `experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// `exp1`, `exp2`, `exp3`, `all` (the paper's three), or a sweep beyond the paper:
    /// `comms` (goal-message drops 0-50 %, latency 0-1 s, outages 0.5-3 s; cooperative vs
    /// proposed) or
    /// `waves` (wave amplitude A from 0 to 12 °/m; the four strategies of Exp 2) or
    /// `sea` (the deck of a small vessel in a JONSWAP sea of H_s = 0.1-0.3 m; cooperative,
    /// proposed on the deck oracle, the paper's periodic GP, the deck-motion predictor).
    pub which: String,
    /// Output directory (finished trials found there are not rerun).
    #[arg(long)]
    pub out: PathBuf,
    /// Trials per strategy, start (and sweep condition). Default: 20 for the paper's
    /// experiments (the paper ran 5; 20 narrows a pooled success rate's 95 % interval to
    /// about ±9 points and still runs `all` under both presets in about 40 s on two
    /// cores), 5 for the sweeps (each of their conditions pools six starts).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Use only the first N platform starts of the experiment (a quicker look).
    #[arg(long)]
    pub starts: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Base configuration (TOML); the experiment sets strategy, wave, start and seed.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Rerun here even if DIR holds the results of another configuration or program
    /// version (those records are then not counted, and overwritten as trials rerun).
    #[arg(long)]
    pub force_rerun: bool,
    /// Which simulator: `ideal` (MODEL.md §8's), `testbed` (the realism model: servo lag and
    /// backlash, motion-capture latency and lost frames, radio latency, actuator lag,
    /// thrust error, gusts, ground effect, contact with the moving deck) or `both`, which
    /// REPORT.md sets side by side with the paper. The testbed runs the configuration's
    /// `[realism]` tables if it has any, else the testbed preset.
    #[arg(long, value_enum, default_value_t = RealismArg::Both)]
    pub realism: RealismArg,
    /// Effects of the testbed's realism model to switch off (comma-separated table names:
    /// actuator_lag, thrust_error, command_latency, gust, ground_effect, mocap, servo,
    /// contact), to see what each one does.
    #[arg(long, value_name = "EFFECT", value_delimiter = ',')]
    pub realism_off: Vec<Effect>,
}

/// `--realism` of `experiment`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RealismArg {
    /// MODEL.md §8's simulator.
    Ideal,
    /// The realism model.
    Testbed,
    /// Both, paired trial by trial (the same seeds).
    Both,
}

impl RealismArg {
    /// The presets it runs.
    #[must_use]
    pub fn presets(self) -> Vec<Preset> {
        match self {
            RealismArg::Ideal => vec![Preset::Ideal],
            RealismArg::Testbed => vec![Preset::Testbed],
            RealismArg::Both => Preset::ALL.to_vec(),
        }
    }
}

/// The base configuration's `[realism]` for the testbed column: the file's tables, or
/// the testbed preset if it has none, less the effects switched off.
fn testbed_realism(base: &mut TrialConfig, off: &[Effect]) -> Result<()> {
    if base.realism.is_ideal() {
        base.realism = RealismConfig::testbed();
    }
    for &e in off {
        base.realism.switch_off(e);
    }
    if base.realism.is_ideal() {
        bail!("--realism-off switches every effect off: that is `--realism ideal`");
    }
    Ok(())
}

/// Refuses a base configuration whose `[sea]` would make a sweep's conditions say what
/// its trials did not meet: every experiment but `sea` plays the prescribed wave it names
/// (a `[sea]` deck would replace it in every condition), and `sea` realises a sea of each
/// significant height (a `sea.record` would replay the same recorded deck in all three).
fn check_base(exps: &[Experiment], base: &TrialConfig, file: Option<&Path>) -> Result<()> {
    let Some(sea) = &base.sea else {
        return Ok(());
    };
    let file = file.map_or_else(String::new, |p| format!(" {}", p.display()));
    for &e in exps {
        if e != Experiment::Sea {
            bail!(
                "experiment {}: the configuration{file} has a [sea] table, which would replace the experiment's wave ({}) with the deck at sea in every trial: remove [sea], or run `experiment sea`",
                e.name(),
                wave_label(e)
            );
        }
        if let Some(record) = &sea.record {
            bail!(
                "experiment sea: the configuration{file} sets sea.record = {}, which would replay that one recorded deck under every significant height H_s the experiment names: remove sea.record, or replay the record with `run`",
                record.display()
            );
        }
    }
    Ok(())
}

/// What an experiment's trials play: the calm or harsh wave, or for a wave sweep its
/// amplitudes.
fn wave_label(e: Experiment) -> String {
    let amplitudes: Vec<String> = e
        .conditions()
        .iter()
        .filter(|c| matches!(c, dmpc::experiment::Condition::WaveAmplitudeDeg(_)))
        .map(|c| c.label())
        .collect();
    if amplitudes.is_empty() {
        format!("A = {} °/m", e.wave().amplitude_deg)
    } else {
        amplitudes.join(", ")
    }
}

/// `--starts N` keeps the first N starts of each experiment: refused when no experiment has
/// that many (it would select nothing more than all of them), and said when some have fewer.
fn check_starts(exps: &[Experiment], starts: Option<usize>) -> Result<()> {
    let Some(n) = starts else {
        return Ok(());
    };
    if n == 0 {
        bail!("--starts must be at least 1");
    }
    let counts: Vec<String> = exps
        .iter()
        .map(|e| format!("{} has {}", e.name(), e.starts().len()))
        .collect();
    let most = exps.iter().map(|e| e.starts().len()).max().unwrap_or(0);
    if n > most {
        bail!(
            "--starts {n}: more platform starts than the experiment has ({}); give at most {most}, or leave --starts out for all of them",
            counts.join(", ")
        );
    }
    for e in exps.iter().filter(|e| e.starts().len() < n) {
        eprintln!(
            "warning: --starts {n}: {} has only {} platform starts; it runs all of them",
            e.name(),
            e.starts().len()
        );
    }
    Ok(())
}

/// `--realism-off` switches effects off the testbed column: refused when no testbed runs
/// (`--realism ideal`), said when an effect named is not on in the testbed's tables.
fn check_realism_off(args: &ExperimentArgs, base: &TrialConfig) -> Result<()> {
    if args.realism_off.is_empty() {
        return Ok(());
    }
    let names: Vec<&str> = args.realism_off.iter().map(|e| e.table()).collect();
    if args.realism == RealismArg::Ideal {
        bail!(
            "--realism-off {}: switches effects off the testbed, but --realism ideal runs MODEL.md §8's simulator alone (every effect already off): give --realism testbed or both, or leave --realism-off out",
            names.join(",")
        );
    }
    let testbed = if base.realism.is_ideal() {
        RealismConfig::testbed()
    } else {
        base.realism.clone()
    };
    for &e in &args.realism_off {
        if !testbed.has(e) {
            eprintln!(
                "warning: --realism-off {}: the configuration's [realism] tables do not switch it on; nothing to switch off",
                e.table()
            );
        }
    }
    Ok(())
}

fn experiments(which: &str) -> Result<Vec<Experiment>> {
    if which == "all" {
        return Ok(Experiment::ALL.to_vec());
    }
    which
        .parse::<Experiment>()
        .map(|e| vec![e])
        .map_err(|e| anyhow::anyhow!("{e} (or `all`)"))
}

/// Prints why records were not counted: the first few, then how many more.
fn warn_refused(refused: &mut Vec<RecordError>) {
    const SHOWN: usize = 5;
    for e in refused.iter().take(SHOWN) {
        eprintln!("warning: {e}; not counted (its trial reruns if this run has it)");
    }
    if refused.len() > SHOWN {
        eprintln!(
            "warning: {} more records not counted for the same reasons",
            refused.len() - SHOWN
        );
    }
    refused.clear();
}

/// The counted records of the experiments in DIR other than `exps` (this run reads its
/// own by key; a file belongs to an experiment by its name).
fn earlier_records(store: &store::Store, exps: &[Experiment]) -> Vec<TrialRecord> {
    let ours = |stem: &str| {
        exps.iter()
            .any(|e| stem.starts_with(&format!("{}-", e.name())))
    };
    let mut refused = Vec::new();
    let earlier = store
        .load_all(|stem| !ours(stem), &mut refused)
        .into_iter()
        .filter(|r| !exps.contains(&r.key.experiment))
        .collect();
    warn_refused(&mut refused);
    earlier
}

/// Trials per strategy and start of the paper's experiments unless `--trials` says
/// otherwise (docs/DECISIONS.md, "Experiments under both presets; intervals").
pub const DEFAULT_TRIALS: usize = 20;
/// Trials per strategy, start and condition of a sweep unless `--trials` says otherwise.
pub const DEFAULT_SWEEP_TRIALS: usize = 5;
/// Trials per strategy, start and sea state of `experiment sea` (four strategies, three
/// seas, three starts: 108 trials per preset, under a minute on two cores).
pub const DEFAULT_SEA_TRIALS: usize = 3;

/// The trials per cell of experiment `e` under `--trials`.
fn trials_of(args: &ExperimentArgs, e: Experiment) -> usize {
    args.trials.unwrap_or(if e == Experiment::Sea {
        DEFAULT_SEA_TRIALS
    } else if e.is_sweep() {
        DEFAULT_SWEEP_TRIALS
    } else {
        DEFAULT_TRIALS
    })
}

/// Most trials per strategy, start and condition (`--trials`): 10 000 trials of one cell
/// alone take hours, and every trial key is allocated up front.
pub const MAX_TRIALS: usize = 10_000;
/// Most worker threads (`--jobs`): trials are CPU-bound, so threads beyond the cores only
/// add contention and memory.
pub const MAX_JOBS: usize = 256;

/// Bounds `--trials` and `--jobs` before anything is allocated or started.
fn check_counts(args: &ExperimentArgs) -> Result<()> {
    if let Some(trials) = args.trials
        && !(1..=MAX_TRIALS).contains(&trials)
    {
        bail!(
            "--trials {}: must be in 1..={MAX_TRIALS} (trials per strategy, start and condition)",
            trials
        );
    }
    if let Some(jobs) = args.jobs
        && !(1..=MAX_JOBS).contains(&jobs)
    {
        let cores = std::thread::available_parallelism().map_or(1, usize::from);
        bail!(
            "--jobs {jobs}: must be in 1..={MAX_JOBS} worker threads (this machine has {cores} cores; leave it out to use them all)"
        );
    }
    Ok(())
}

/// Runs `experiment`.
///
/// # Errors
/// A bad argument or configuration, an unwritable directory, or a trial that could not
/// start (a failed landing is a result, not an error).
pub fn run(args: &ExperimentArgs) -> Result<()> {
    let exps = experiments(&args.which)?;
    check_counts(args)?;
    let mut base = match &args.config {
        Some(p) => TrialConfig::from_toml(&crate::files::read_text(
            p,
            crate::files::CONFIG_BYTES,
            "configuration",
        )?)
        .with_context(|| format!("in {}", p.display()))?,
        None => TrialConfig::default(),
    };
    check_base(&exps, &base, args.config.as_deref())?;
    check_starts(&exps, args.starts)?;
    check_realism_off(args, &base)?;
    testbed_realism(&mut base, &args.realism_off)?;
    let presets = args.realism.presets();
    let store = store::Store::open(&args.out, &base, args.force_rerun)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("starting the worker threads")?;

    // The report covers every experiment with records in DIR, not only this run's.
    let earlier = earlier_records(&store, &exps);
    let mut refused = Vec::new();
    // The GP of Experiment 3: trained once on the harsh wave's Exp-3 data set.
    let gp_map = if exps.contains(&Experiment::Exp3)
        || earlier.iter().any(|r| r.key.experiment == Experiment::Exp3)
    {
        let mut c = base.clone();
        c.wave.model = Experiment::Exp3.wave();
        c.strategy = dmpc::Strategy::GpMean;
        Some(crate::trial_args::map_of(&c)?)
    } else {
        None
    };

    let keys: Vec<TrialKey> = exps
        .iter()
        .flat_map(|&e| {
            presets
                .iter()
                .flat_map(move |&p| trial_keys_under(e, trials_of(args, e), p))
        })
        .filter(|k| args.starts.is_none_or(|n| k.start < n))
        .collect();
    let todo: Vec<TrialKey> = keys
        .iter()
        .copied()
        .filter(|k| store.load(k, &mut refused).is_none())
        .collect();
    warn_refused(&mut refused);
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(todo.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} trials, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let skipped = keys.len() - todo.len();
    if skipped > 0 {
        bar.println(format!(
            "{skipped} finished trials found in {}, not rerun",
            args.out.display()
        ));
    }
    let started = Instant::now();
    let errors = Mutex::new(Vec::<String>::new());
    pool.install(|| {
        todo.par_iter().for_each(|key| {
            let config = key.config(&base);
            let map = if key.strategy.uses_gp() {
                gp_map.clone().unwrap_or(MapChoice::Oracle)
            } else {
                MapChoice::Oracle
            };
            let outcome = run_trial(&config, &map, &mut NoObserver)
                .map_err(anyhow::Error::from)
                .and_then(|result| store.save(*key, result));
            if let Err(e) = outcome
                && let Ok(mut errs) = errors.lock()
            {
                errs.push(format!("{}: {e:#}", key.id()));
            }
            bar.inc(1);
        });
    });
    bar.finish_and_clear();
    let errors = errors.into_inner().unwrap_or_default();
    if !errors.is_empty() {
        bail!(
            "{} trials failed to run:\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    let wall = started.elapsed().as_secs_f64();

    let mut records: Vec<TrialRecord> = keys
        .iter()
        .filter_map(|k| store.load(k, &mut refused))
        .collect();
    warn_refused(&mut refused);
    for &e in &exps {
        write_experiment(&args.out, e, &records)?;
    }
    records.extend(earlier);
    let present: Vec<Experiment> = Experiment::ALL
        .into_iter()
        .chain(Experiment::SWEEPS)
        .filter(|e| records.iter().any(|r| r.key.experiment == *e))
        .collect();
    crate::report::write_report(
        &args.out,
        &present,
        &records,
        &base,
        gp_map.as_ref(),
        wall,
        pool.current_num_threads(),
    )?;
    println!(
        "{} trials run in {wall:.1} s ({} already done); results in {}",
        todo.len(),
        skipped,
        args.out.display()
    );
    Ok(())
}

fn write_experiment(out: &Path, e: Experiment, records: &[TrialRecord]) -> Result<()> {
    let mine: Vec<&TrialRecord> = records.iter().filter(|r| r.key.experiment == e).collect();
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    for r in &mine {
        csv.push_str(&csv_row(r));
        csv.push('\n');
    }
    std::fs::write(out.join(format!("{}-trials.csv", e.name())), csv)?;
    for preset in Preset::ALL {
        let records = of_preset(records, preset);
        let cells = cells_that_ran(e, &records);
        if cells.is_empty() {
            continue;
        }
        let name = stem(e, preset);
        std::fs::write(
            out.join(format!("{name}-summary.json")),
            serde_json::to_string_pretty(&cells)?,
        )?;
        let table = summary_table(e, &cells);
        std::fs::write(out.join(format!("{name}-summary.md")), &table)?;
        println!("{} simulator:\n\n{table}", preset.name());
    }
    Ok(())
}
