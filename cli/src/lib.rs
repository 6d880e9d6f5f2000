//! # dmpc-cli
//!
//! The command line of dmpc. Subcommands:
//!
//! * `run`: one simulated landing trial (MODEL.md §8) from a TOML configuration and flags;
//! * `train-gp`: make or read tilt samples, fit the GP tilt map, save its model file;
//! * `experiment`: the paper's Experiments 1-3 (MODEL.md §9) and the `comms` and `waves` sweeps, parallel and resumable;
//! * `pad`: the tilting pad over its serial port or its emulator ([`pad`]);
//! * `demo`: the multirotor's MPC alone in closed loop toward a fixed platform goal;
//! * `export-ocp`, `solve`, `peer`: OCP instance files (MODEL.md §10), solved alone or beside
//!   IPOPT's results ([`instance`]);
//! * `world`, `agent multirotor|platform`: the simulated world and each agent as its own
//!   process over zenoh; `run --distributed` starts all three ([`distributed`]).

#![warn(missing_docs)]

use std::time::Duration;

use anyhow::{Context, Result, ensure};
use clap::{Parser, Subcommand, ValueEnum};
use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use dmpc::mpc::multirotor::NZ;
use solver::{AutoDiff, HessianMode, Settings, Solver};

pub mod claims;
pub mod distributed;
pub mod experiment;
mod figure;
pub mod files;
pub mod hwrun;
pub mod instance;
pub mod message;
pub mod pad;
pub mod record;
pub mod report;
pub mod run;
pub mod sea_report;
pub mod signal;
pub mod summary;
pub mod train;
pub mod trial_args;

/// Command-line arguments.
#[derive(Debug, Parser)]
#[command(
    name = "dmpc-cli",
    version,
    about = "Learning-based distributed MPC for landing on a tilting platform"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one simulated landing trial.
    Run(run::RunArgs),
    /// Fit the GP tilt map to samples and save its model file.
    TrainGp(train::TrainArgs),
    /// Run the paper's experiments (MODEL.md §9), or the comms and waves sweeps, in parallel, resumably.
    Experiment(experiment::ExperimentArgs),
    /// Fly the multirotor's MPC in closed loop toward a goal coupled to a platform goal.
    Demo(DemoArgs),
    /// Talk to the tilting pad (ping, set, neutral, wave) or its emulator.
    Pad(pad::PadArgs),
    /// Write an agent's OCP at moments of a simulated trial as instance files (MODEL.md §10).
    ExportOcp(instance::ExportArgs),
    /// Solve an OCP instance file and print the objective, solution, KKT residuals, time.
    Solve(instance::SolveArgs),
    /// Solve a directory of instances (converged and RTI) beside IPOPT's results.
    Peer(instance::PeerArgs),
    /// Run the simulated world as its own process (poses, pad, clock over zenoh).
    World(distributed::WorldArgs),
    /// Run one agent (multirotor or platform) as its own process over zenoh.
    Agent(distributed::AgentArgs),
}

/// Hessian choice on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum HessianArg {
    /// Gauss-Newton for the least-squares terms.
    GaussNewton,
    /// Exact Hessian of the Lagrangian.
    Exact,
    /// Gauss-Newton until it converges slowly, then exact (converged solves).
    Hybrid,
}

impl From<HessianArg> for HessianMode {
    fn from(h: HessianArg) -> Self {
        match h {
            HessianArg::GaussNewton => HessianMode::GaussNewton,
            HessianArg::Exact => HessianMode::Exact,
            HessianArg::Hybrid => HessianMode::Hybrid,
        }
    }
}

/// Arguments of `demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Platform goal x, m.
    #[arg(long, default_value_t = 0.5)]
    pub goal_x: f64,
    /// Platform goal y, m.
    #[arg(long, default_value_t = -0.4)]
    pub goal_y: f64,
    /// Coupling altitude z_c, m (deck height + holding height + 0.02 during approach).
    #[arg(long, default_value_t = 1.18)]
    pub z_c: f64,
    /// MPC horizon N_m.
    #[arg(long, default_value_t = 20)]
    pub horizon: usize,
    /// Simulated time, s.
    #[arg(long, default_value_t = 4.0)]
    pub duration: f64,
    /// Hessian of the SQP.
    #[arg(long, value_enum, default_value_t = HessianArg::GaussNewton)]
    pub hessian: HessianArg,
}

/// Runs a parsed command line.
///
/// # Errors
/// Invalid arguments or a solver set-up error.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => run::run(&args),
        Command::TrainGp(args) => train::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Demo(args) => demo(&args).map(drop),
        Command::Pad(args) => pad::run(&args),
        Command::ExportOcp(args) => instance::export(&args),
        Command::Solve(args) => instance::solve(&args),
        Command::Peer(args) => instance::peer(&args),
        Command::World(args) => distributed::world(&args),
        Command::Agent(args) => distributed::agent(&args),
    }
}

/// Checks the demo's flags with `run`'s validation of the same numbers: `--horizon` as
/// `multirotor.mpc.horizon`, `--duration` as `time_limit_secs`, and the goal
/// (`--goal-x`, `--goal-y`, `--z-c`) as a multirotor position (`multirotor.start_m`:
/// inside the arena, above the deck, within the altitude range). Errors name the flag.
///
/// # Errors
/// The first flag outside its range, with `run`'s reason.
pub fn check_demo_args(args: &DemoArgs) -> Result<()> {
    let mut config = dmpc::TrialConfig {
        time_limit_secs: args.duration,
        ..dmpc::TrialConfig::default()
    };
    config.multirotor.mpc.horizon = args.horizon;
    config.multirotor.start_m = [args.goal_x, args.goal_y, args.z_c];
    // The demo flies no platform: its MPC's start offset is not the demo's to check.
    config.platform.mpc.start_offset_secs = 0.0;
    config.multirotor.mpc.start_offset_secs = 0.0;
    match config.validate() {
        Ok(()) => Ok(()),
        Err(dmpc::config::ConfigError::Invalid { field, reason }) => {
            let flag = match field.as_str() {
                "time_limit_secs" => "--duration",
                "multirotor.mpc.horizon" => "--horizon",
                "multirotor.start_m[0]" => "--goal-x",
                "multirotor.start_m[1]" => "--goal-y",
                "multirotor.start_m[2]" => "--z-c",
                "multirotor.start_m" => "the goal (--goal-x, --goal-y, --z-c)",
                _ => anyhow::bail!("demo: `{field}`: {reason}"),
            };
            anyhow::bail!("{flag}: {reason} (checked as `run` checks {field})")
        }
        Err(e) => Err(e.into()),
    }
}

/// Whether a demo of `steps` steps, `failed` of which the MPC failed (numerical failure
/// or infeasible), ending at state `x`, flew: at most half the steps failed and the state
/// is finite.
///
/// # Errors
/// Naming the count of failed steps and the final position (or that it is not finite).
fn demo_outcome(failed: usize, steps: usize, x: &[f64]) -> Result<()> {
    let finite = x.iter().all(|v| v.is_finite());
    ensure!(
        finite && 2 * failed <= steps,
        "the MPC failed (numerical failure or infeasible) in {failed} of {steps} steps{}; the demo did not fly to its goal",
        if finite {
            format!(", final position {:.3?} m", &x[..3.min(x.len())])
        } else {
            ", and the state is no longer finite".to_owned()
        }
    );
    Ok(())
}

/// Where a demo ended: the multirotor's state and the MPC's last artificial goal `g^m`.
#[derive(Debug)]
#[cfg_attr(not(test), allow(dead_code, reason = "the tests read the flight"))]
struct DemoFlight {
    /// Final state `x = [p, v, φ, θ]`.
    x: [f64; 8],
    /// The last solution's goal `g^m`, m.
    goal: Vec<f64>,
}

fn demo(args: &DemoArgs) -> Result<DemoFlight> {
    check_demo_args(args)?;
    let ocp = MultirotorOcp {
        horizon: args.horizon,
        ..MultirotorOcp::default()
    };
    let dt_secs = ocp.dt_secs;
    let bounds = ocp.bounds();
    let hessian = HessianMode::from(args.hessian);
    let mut solver = Solver::new(
        AutoDiff::<_, NZ>::new(ocp)?,
        &bounds,
        Settings::default().with_hessian(hessian),
    )
    .context("setting up the multirotor MPC")?;
    let plant = Multirotor::default();
    let param = [args.goal_x, args.goal_y, args.z_c, 0.0, 1.0];
    let mut x = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    let steps = (args.duration / dt_secs).round() as usize;
    let sim_steps = (dt_secs / 1e-3).round() as usize;
    let mut times = Vec::with_capacity(steps);
    let mut qp_iterations = Vec::with_capacity(steps);
    let mut failed = 0usize;
    println!(
        "  t [s]    px [m]    py [m]    pz [m]   goal x    goal y    goal z   solve [µs]  status"
    );
    for step in 0..steps {
        let sol = solver.solve_rti(&x, &param).context("RTI step")?;
        times.push(sol.solve_time);
        qp_iterations.push(sol.qp_iterations);
        if matches!(
            sol.status,
            solver::Status::NumericalFailure | solver::Status::Infeasible
        ) {
            failed += 1;
        }
        let u = sol.input(0).to_vec();
        if step % (steps / 10).max(1) == 0 {
            println!(
                "{:6.2} {:9.3} {:9.3} {:9.3} {:9.3} {:9.3} {:9.3} {:11.0}  {:?}",
                step as f64 * dt_secs,
                x[0],
                x[1],
                x[2],
                sol.p[0],
                sol.p[1],
                sol.p[2],
                sol.solve_time.as_secs_f64() * 1e6,
                sol.status
            );
        }
        for _ in 0..sim_steps {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    demo_outcome(failed, steps, &x)?;
    times.sort_unstable();
    qp_iterations.sort_unstable();
    let median_qp_iterations = qp_iterations
        .get(qp_iterations.len() / 2)
        .copied()
        .unwrap_or(0);
    let median = times
        .get(times.len() / 2)
        .copied()
        .unwrap_or(Duration::ZERO);
    let goal = solver.solution().p.clone();
    let err =
        ((x[0] - goal[0]).powi(2) + (x[1] - goal[1]).powi(2) + (x[2] - goal[2]).powi(2)).sqrt();
    println!(
        "final position {:.3?}, artificial goal {:.3?}, distance {:.4} m; RTI solve time median {:.0} µs over {} steps ({failed} failed), {} interior-point iterations (median)",
        &x[..3],
        goal,
        err,
        median.as_secs_f64() * 1e6,
        times.len(),
        median_qp_iterations
    );
    Ok(DemoFlight { x, goal })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The demo's goal cost has its minimum, 0, at rest at `x = [g^m, 0]` with
    /// `g^m = [g^s, z_c]` (no tilt term: `c_tilt = 0`), so the closed loop must end there:
    /// from `(0, 0, 1.3)` m, 0.651 m away from `(0.5, −0.4, 1.18)` m, within 2 mm after 2 s
    /// (100 steps of 20 ms), the artificial goal too.
    #[test]
    fn demo_reaches_the_goal_and_bad_arguments_are_errors() {
        let cli = Cli::parse_from(["dmpc-cli", "demo", "--duration", "2"]);
        let Command::Demo(args) = cli.command else {
            unreachable!()
        };
        let flight = demo(&args).unwrap();
        let target = [args.goal_x, args.goal_y, args.z_c];
        let dist = |p: &[f64]| {
            p.iter()
                .zip(target)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!((dist(&[0.0, 0.0, 1.3]) - 0.6515).abs() < 1e-4);
        assert!(dist(&flight.x[..3]) < 2e-3, "{flight:?}");
        assert!(dist(&flight.goal) < 2e-3, "{flight:?}");
        let speed = flight.x[3..6].iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(speed < 1e-2, "{flight:?}");
        let cli = Cli::parse_from(["dmpc-cli", "demo", "--horizon", "0"]);
        let e = run(cli).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--horizon: must be in 2..=500, got 0 (checked as `run` checks multirotor.mpc.horizon)"
        );
    }

    fn demo_error(args: &[&str]) -> String {
        let cli = Cli::parse_from(["dmpc-cli", "demo"].into_iter().chain(args.iter().copied()));
        match run(cli) {
            Ok(()) => panic!("demo {args:?} was accepted"),
            // As the binary prints it.
            Err(e) => message::shorten(&format!("{e:#}")),
        }
    }

    #[test]
    fn demo_refuses_what_run_refuses_before_allocating_anything() {
        assert_eq!(
            demo_error(&["--duration", "1e300"]),
            "--duration: more than 1e8 simulator steps (checked as `run` checks time_limit_secs)"
        );
        assert_eq!(
            demo_error(&["--duration", "1e7"]),
            "--duration: more than 1e8 simulator steps (checked as `run` checks time_limit_secs)"
        );
        assert_eq!(
            demo_error(&["--duration", "4000"]),
            "--duration: must be in (0, 3600] s (a plausible range for this testbed), got 4000 (checked as `run` checks time_limit_secs)"
        );
        assert_eq!(
            demo_error(&["--horizon", "1000000"]),
            "--horizon: must be in 2..=500, got 1000000 (checked as `run` checks multirotor.mpc.horizon)"
        );
        assert!(
            demo_error(&["--goal-x", "1e300"])
                .starts_with("the goal (--goal-x, --goal-y, --z-c): outside the arena ±"),
            "{}",
            demo_error(&["--goal-x", "1e300"])
        );
        assert_eq!(
            demo_error(&["--z-c=-1e300"]),
            "the goal (--goal-x, --goal-y, --z-c): the multirotor must start above the deck (checked as `run` checks multirotor.start_m)"
        );
    }

    #[test]
    fn a_demo_whose_mpc_fails_in_most_steps_is_an_error_naming_the_count() {
        demo_outcome(100, 200, &[0.5, -0.4, 1.2]).unwrap();
        assert_eq!(
            demo_outcome(101, 200, &[0.5, -0.4, 1.2])
                .unwrap_err()
                .to_string(),
            "the MPC failed (numerical failure or infeasible) in 101 of 200 steps, final position [0.500, -0.400, 1.200] m; the demo did not fly to its goal"
        );
        assert_eq!(
            demo_outcome(0, 200, &[0.5, f64::NAN, 1.2])
                .unwrap_err()
                .to_string(),
            "the MPC failed (numerical failure or infeasible) in 0 of 200 steps, and the state is no longer finite; the demo did not fly to its goal"
        );
    }
}
