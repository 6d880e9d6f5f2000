//! `dmpc-cli run`: one simulated landing trial from a TOML configuration plus flags.

use anyhow::Result;
use dmpc::run_trial;
use dmpc::sim::{NoObserver, Traced, TrialObserver};

pub use crate::trial_args::{
    ModeArg, RunArgs, TrialArgs, WaveArg, apply_args, config_of, map_of, rows, table,
};

/// Runs `run`.
///
/// # Errors
/// A bad configuration, a missing feature, or a trial that could not start.
pub fn run(args: &RunArgs) -> Result<()> {
    if args.hw {
        return run_hw(args);
    }
    if args.distributed && !args.print_config {
        return crate::distributed::run_distributed(
            args.config.as_deref(),
            &args.trial,
            crate::distributed::TimingArgs {
                real_time: args.real_time,
                speed: args.speed,
            },
            &args.attach,
            args.json,
        );
    }
    anyhow::ensure!(
        !args.real_time,
        "--real-time needs --hw or --distributed (an in-process trial runs as fast as it goes)"
    );
    let config = config_of(args.config.as_deref(), &args.trial)?;
    if args.print_config {
        print!("{}", config.to_toml()?);
        return Ok(());
    }
    if let Some(path) = &args.deck_csv {
        anyhow::ensure!(
            config.sea.is_some(),
            "--deck-csv {}: the configuration has no [sea] table (no deck to record)",
            path.display()
        );
    }
    check_outputs(args, &config)?;
    let map = map_of(&config)?;
    let wants_recording = args.rrd.is_some() || args.spawn || args.connect.is_some();
    let mut recorder = if wants_recording {
        let scene = crate::record::Scene::of(&config);
        Some(crate::record::open(
            &scene,
            args.rrd.as_deref(),
            args.spawn,
            args.connect.as_deref(),
        )?)
    } else {
        None
    };
    let mut none = NoObserver;
    let observer: &mut dyn TrialObserver = match recorder.as_mut() {
        Some(r) => r.as_observer(),
        None => &mut none,
    };
    // The samples are kept only for --deck-csv.
    let (result, samples) = if args.deck_csv.is_some() {
        let mut traced = Traced::new(observer);
        let r = run_trial(&config, &map, &mut traced)?;
        (r, traced.trace.samples)
    } else {
        (run_trial(&config, &map, observer)?, Vec::new())
    };
    if let Some(r) = recorder.as_mut() {
        r.finish(&result)?;
    }
    if let Some(path) = &args.deck_csv {
        write_deck_csv(&config, &samples, path)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", table(&result));
    }
    // A failed landing is a result, not an error: the exit status stays 0.
    Ok(())
}

/// Refuses an output file (`--deck-csv`, `--rrd`) that is one of the trial's inputs (the
/// configuration, its `[sea]` record, its GP model): writing it would destroy the input.
///
/// # Errors
/// The flag and the input it names.
fn check_outputs(args: &RunArgs, config: &dmpc::TrialConfig) -> Result<()> {
    let mut inputs: Vec<(&str, &std::path::Path)> = Vec::new();
    if let Some(p) = &args.config {
        inputs.push(("the configuration", p));
    }
    if let Some(p) = config.sea.as_ref().and_then(|s| s.record.as_deref()) {
        inputs.push(("its sea.record", p));
    }
    if let Some(p) = &config.gp.model {
        inputs.push(("its GP model (gp.model)", p));
    }
    let outputs = [
        ("--deck-csv", args.deck_csv.as_deref()),
        ("--rrd", args.rrd.as_deref()),
    ];
    for (flag, out) in outputs {
        let Some(out) = out else { continue };
        for (what, input) in &inputs {
            anyhow::ensure!(
                !same_file(out, input),
                "{flag} {}: is {what} ({}); writing it would overwrite the trial's own input: give another file",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Whether two paths name one existing file (through links, `.` and `..`).
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Runs `run --hw`: in this process, or with `--distributed` as the hardware world node
/// and two agent processes.
///
/// # Errors
/// A bad configuration, a failed pre-flight check, a missing device or feature.
fn run_hw(args: &RunArgs) -> Result<()> {
    let Some(config) = crate::hwrun::cli_config(args)? else {
        return Ok(());
    };
    if args.distributed {
        return crate::distributed::run_hw_distributed(&config, args);
    }
    crate::hwrun::run_local(&config, args).map(drop)
}

/// `run --deck-csv FILE`: the deck motion the trial met ([`dmpc::sim::deck_record_of_trial`]).
fn write_deck_csv(
    config: &dmpc::TrialConfig,
    samples: &[dmpc::sim::Sample],
    path: &std::path::Path,
) -> Result<()> {
    use anyhow::Context;
    let record = dmpc::sim::deck_record_of_trial(config, samples)
        .with_context(|| format!("--deck-csv {}", path.display()))?
        .with_context(|| format!("--deck-csv {}: not at sea", path.display()))?;
    std::fs::write(path, record.to_csv())
        .with_context(|| format!("--deck-csv {}: writing it", path.display()))?;
    let h = config.sea.as_ref().map_or(0.0, |s| s.history_secs);
    let [_, end] = record.span_secs();
    eprintln!(
        "deck motion written to {} ({} rows; the trial starts {h} s into it: pad wave --record {} --from {h}; to replay it in simulation, [sea] record with record_start_secs = {h}, [wave] random_phase = false and time_limit_secs at most {:.3})",
        path.display(),
        record.len(),
        path.display(),
        end - h
    );
    Ok(())
}
