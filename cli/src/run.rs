//! `dmpc-cli run`: one simulated landing trial from a TOML configuration plus flags.

use anyhow::Result;
use dmpc::run_trial;
use dmpc::sim::{NoObserver, TrialObserver};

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
    let map = map_of(&config)?;
    let wants_recording = args.rrd.is_some() || args.spawn || args.connect.is_some();
    let result = if wants_recording {
        let scene = crate::record::Scene::of(&config);
        let mut recorder = crate::record::open(
            &scene,
            args.rrd.as_deref(),
            args.spawn,
            args.connect.as_deref(),
        )?;
        let r = run_trial(&config, &map, recorder.as_observer())?;
        recorder.finish(&r)?;
        r
    } else {
        run_trial(&config, &map, &mut NoObserver as &mut dyn TrialObserver)?
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", table(&result));
    }
    // A failed landing is a result, not an error: the exit status stays 0.
    Ok(())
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
    crate::hwrun::run_local(&config, args)
}
