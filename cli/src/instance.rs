//! `dmpc-cli export-ocp`, `solve` and `peer`: OCP instance files (MODEL.md §10) written from a
//! moment of a simulated trial, solved with our solver, and compared with IPOPT's results.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use clap::ValueEnum;
use dmpc::channel::AgentKind;
use dmpc::config::SolveMode;
use dmpc::instance::{AnyInstance, AnySolver, OcpInstance};
use dmpc::run_trial;
use dmpc::sim::TrialObserver;
use dmpc::stats::median;
use serde::{Deserialize, Serialize};

use crate::trial_args::{ModeArg, TrialArgs, config_of, map_of};

/// Agent on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AgentArg {
    /// The multirotor's OCP.
    Multirotor,
    /// The platform's OCP.
    Platform,
}

impl From<AgentArg> for AgentKind {
    fn from(a: AgentArg) -> Self {
        match a {
            AgentArg::Multirotor => AgentKind::Multirotor,
            AgentArg::Platform => AgentKind::Platform,
        }
    }
}

/// Arguments of `export-ocp`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// TOML configuration of the trial (as `run`; the defaults of MODEL.md when absent).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Which agent's OCP.
    #[arg(long, value_enum, default_value_t = AgentArg::Multirotor)]
    pub agent: AgentArg,
    /// Trial time(s) of the solve to capture, s: the first solve of the agent at or after
    /// each (repeatable). Without `--at` and `--every`, the first solve (t = 0).
    #[arg(long, allow_hyphen_values = true)]
    pub at: Vec<f64>,
    /// Capture a solve every this many seconds (from `--from` to `--until`).
    #[arg(long)]
    pub every: Option<f64>,
    /// Start of `--every`, s (default 0).
    #[arg(long, allow_hyphen_values = true)]
    pub from: Option<f64>,
    /// End of `--every`, s (default: the trial's time limit; at most that).
    #[arg(long, allow_hyphen_values = true)]
    pub until: Option<f64>,
    /// The trial's flags (as `run`).
    #[command(flatten)]
    pub trial: TrialArgs,
    /// Output file (one instance) or directory (several, or an existing directory; names
    /// `<prefix><agent>-<strategy>-s<seed>-t<time>.json`).
    #[arg(short = 'o', long)]
    pub out: PathBuf,
    /// File-name prefix in directory mode.
    #[arg(long, default_value = "")]
    pub prefix: String,
}

/// Captures the requested solves of one agent: for each requested time, the first solve
/// at or after it.
#[derive(Debug)]
struct Capture {
    agent: AgentKind,
    times: Vec<f64>,
    next: usize,
    got: Vec<OcpInstance>,
}

impl TrialObserver for Capture {
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        if agent != self.agent || self.next >= self.times.len() {
            return false;
        }
        if t_secs + 1e-9 >= self.times[self.next] {
            // Several requested times before this solve collapse into it.
            while self.next < self.times.len() && t_secs + 1e-9 >= self.times[self.next] {
                self.next += 1;
            }
            return true;
        }
        false
    }

    fn instance(&mut self, instance: OcpInstance) {
        self.got.push(instance);
    }
}

/// Most instances one `export-ocp` captures (files it writes).
pub const MAX_EXPORT_INSTANCES: usize = 10_000;

/// The requested capture times, sorted, checked before anything runs or is allocated:
/// every time finite, in `[0, time_limit_secs]` (no solve happens after the trial's time
/// limit), a non-empty `--every` window, at most [`MAX_EXPORT_INSTANCES`] in all.
///
/// # Errors
/// The first bad flag, named with its value.
pub fn capture_times(args: &ExportArgs, time_limit_secs: f64) -> Result<Vec<f64>> {
    let flags = args.at.iter().map(|&t| ("--at", t));
    let window = [("--from", args.from), ("--until", args.until)];
    for (flag, t) in flags.chain(window.into_iter().filter_map(|(f, t)| Some((f, t?)))) {
        ensure!(
            t.is_finite() && t >= 0.0,
            "{flag} {t}: must be a time ≥ 0 s"
        );
        ensure!(
            t <= time_limit_secs,
            "{flag} {t}: after the trial's time limit of {time_limit_secs} s (time_limit_secs): no solve is captured there"
        );
    }
    let mut times: Vec<f64> = args.at.clone();
    let Some(every) = args.every else {
        ensure!(
            args.from.is_none() && args.until.is_none(),
            "--from and --until bound the window of --every; give --every too (or --at)"
        );
        if times.is_empty() {
            times.push(0.0);
        }
        ensure!(
            times.len() <= MAX_EXPORT_INSTANCES,
            "{} --at times: at most {MAX_EXPORT_INSTANCES}",
            times.len()
        );
        times.sort_by(f64::total_cmp);
        return Ok(times);
    };
    ensure!(
        every.is_finite() && every > 0.0,
        "--every {every}: must be a positive number of seconds"
    );
    let (from, until) = (
        args.from.unwrap_or(0.0),
        args.until.unwrap_or(time_limit_secs),
    );
    ensure!(
        from <= until,
        "--from {from} --until {until}: the window is empty (from after until)"
    );
    // Times from + k·every ≤ until (+1e-9 for the rounding of the sum).
    let count = ((until - from + 1e-9) / every).floor() + 1.0;
    let total = count + times.len() as f64;
    ensure!(
        total <= MAX_EXPORT_INSTANCES as f64,
        "--every {every} from {from} s to {until} s: {count:.0} instances, at most {MAX_EXPORT_INSTANCES} (take a longer --every or a shorter window)"
    );
    times.extend((0..count as usize).map(|k| from + k as f64 * every));
    times.sort_by(f64::total_cmp);
    Ok(times)
}

/// What a trial's capture got: its instances, and how the trial ended.
#[derive(Debug)]
pub struct Captured {
    /// The instances, in time order.
    pub instances: Vec<OcpInstance>,
    /// The requested times, sorted ([`capture_times`]).
    pub requested: Vec<f64>,
    /// How many of `requested` had a solve at or after them (the rest came after the
    /// agent's last solve: the trial had ended).
    pub served: usize,
    /// The trial's simulated duration, s.
    pub duration_secs: f64,
    /// How it ended (`landed`, `timed-out`, ...).
    pub outcome: String,
}

/// Runs the trial of `args` and returns the captured instances.
///
/// # Errors
/// A bad configuration or arguments.
pub fn capture(args: &ExportArgs) -> Result<Captured> {
    let config = config_of(args.config.as_deref(), &args.trial)?;
    let times = capture_times(args, config.time_limit_secs)?;
    ensure!(
        AgentKind::from(args.agent) != AgentKind::Platform
            || config.platform.carrier == dmpc::config::CarrierKind::Unicycle,
        "platform.carrier = \"usv\": the instance format (MODEL.md §10) has no vessel; \
         export the multirotor's OCP, or the platform's on the unicycle"
    );
    let map = map_of(&config)?;
    let mut cap = Capture {
        agent: args.agent.into(),
        times,
        next: 0,
        got: Vec::new(),
    };
    let result = run_trial(&config, &map, &mut cap)?;
    Ok(Captured {
        instances: cap.got,
        requested: cap.times,
        served: cap.next,
        duration_secs: result.sim_duration_secs,
        outcome: result.reason(),
    })
}

/// Refuses a capture that misses an `--at` time (the trial ended before a solve at or
/// after it: nothing is written), and says how many `--every` times after the trial's end
/// have no solve, and how many requested times shared a solve.
///
/// # Errors
/// The first `--at` time without a solve, with the trial's end.
fn check_served(args: &ExportArgs, c: &Captured) -> Result<()> {
    let missed = &c.requested[c.served..];
    let ended = format!(
        "the trial ended at {:.3} s ({})",
        c.duration_secs, c.outcome
    );
    // The missed times are the sorted tail: an `--at` time is missed when it is in it.
    let is_missed = |t: f64| missed.first().is_some_and(|&m| t >= m);
    let mut missed_at: Vec<f64> = args.at.iter().copied().filter(|&t| is_missed(t)).collect();
    missed_at.sort_by(f64::total_cmp);
    if let Some(&t) = missed_at.first() {
        let others = missed_at.len() - 1;
        let more = if others > 0 {
            format!(" (and {others} later --at times)")
        } else {
            String::new()
        };
        bail!(
            "--at {t}{more}: {ended}, before a solve of the {} at or after it; nothing written: give times before the end",
            agent_name(args.agent.into())
        );
    }
    if let (Some(&first), Some(&last)) = (missed.first(), missed.last()) {
        eprintln!(
            "warning: --every: {ended}; the {} requested times from {first} s to {last} s have no solve, and no file",
            missed.len()
        );
    }
    let served = c.served;
    if c.instances.len() < served {
        eprintln!(
            "note: {served} requested times fell on {} solves (a time between two solves takes the next one)",
            c.instances.len()
        );
    }
    Ok(())
}

fn agent_name(agent: AgentKind) -> &'static str {
    match agent {
        AgentKind::Multirotor => "multirotor",
        AgentKind::Platform => "platform",
    }
}

/// The file names of `instances` in directory mode,
/// `<prefix><agent>-<strategy>-s<seed>-t<time>.json`, the time with the fewest decimals
/// (two at least) that keeps every name distinct: two solves 2 ms apart would share a
/// name at 0.01 s, and the second file would overwrite the first.
///
/// # Errors
/// Two solves whose times agree to a nanosecond (never in one trial).
pub fn file_names(prefix: &str, instances: &[OcpInstance]) -> Result<Vec<String>> {
    for decimals in 2..=9 {
        let names: Vec<String> = instances
            .iter()
            .map(|inst| {
                let src = inst.source.clone().unwrap_or_default();
                format!(
                    "{prefix}{}-{}-s{}-t{:0width$.decimals$}.json",
                    agent_name(inst.agent),
                    src.strategy.as_deref().unwrap_or("trial"),
                    src.seed.unwrap_or(0),
                    inst.t0_secs,
                    width = decimals + 3
                )
            })
            .collect();
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        if sorted.len() == names.len() {
            return Ok(names);
        }
    }
    bail!("two captured solves at the same time to 1 ns: their files would share a name")
}

/// Runs `export-ocp`.
///
/// # Errors
/// A bad configuration, no solve at a requested `--at` time, or an unwritable output.
pub fn export(args: &ExportArgs) -> Result<()> {
    let captured = capture(args)?;
    let single = args.at.len() <= 1 && args.every.is_none() && !args.out.is_dir();
    check_served(args, &captured)?;
    let got = &captured.instances;
    if got.is_empty() {
        bail!(
            "the trial ended at {:.3} s ({}) before a solve at the requested time(s)",
            captured.duration_secs,
            captured.outcome
        );
    }
    if single {
        write(&got[0], &args.out)?;
        println!("{}", args.out.display());
        return Ok(());
    }
    let names = file_names(&args.prefix, got)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    for (inst, name) in got.iter().zip(names) {
        let path = args.out.join(name);
        write(inst, &path)?;
        println!("{}", path.display());
    }
    Ok(())
}

fn write(inst: &OcpInstance, path: &Path) -> Result<()> {
    let mut text = inst.to_json()?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Arguments of `solve`.
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Instance file (JSON, MODEL.md §10): an agent's OCP or a standard problem (version 2).
    pub file: PathBuf,
    /// Converged SQP (KKT residual ≤ `--tol`) or one real-time iteration.
    #[arg(long, value_enum, default_value_t = ModeArg::Converged)]
    pub mode: ModeArg,
    /// Hessian (default: the instance's `solver.hessian`, else Gauss-Newton for the
    /// multirotor and the standard problems, exact for the platform).
    #[arg(long, value_enum)]
    pub hessian: Option<crate::HessianArg>,
    /// KKT tolerance of the converged solve.
    #[arg(long, default_value_t = 1e-8)]
    pub tol: f64,
    /// Solve this many times from the same initial guess and report the median wall time.
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Print everything as JSON (with the full primal solution).
    #[arg(long)]
    pub json: bool,
}

/// What `solve` reports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolveReport {
    /// The file.
    pub file: String,
    /// The problem: `multirotor`, `platform`, `hanging chain M = 4`, `pendulum on a cart`.
    pub problem: String,
    /// Horizon N.
    pub horizon: usize,
    /// `rti` or `converged`.
    pub mode: String,
    /// Decision variables `(N+1) nx + N nu + np`.
    pub n_variables: usize,
    /// Solver status.
    pub status: String,
    /// Objective at the returned point.
    pub objective: f64,
    /// Objective at the initial guess.
    pub objective_initial: f64,
    /// Scaled KKT residual (of the last linearisation point).
    pub kkt_residual: f64,
    /// Stationarity.
    pub stationarity: f64,
    /// Primal infeasibility.
    pub primal_residual: f64,
    /// Complementarity.
    pub complementarity: f64,
    /// SQP iterations.
    pub iterations: usize,
    /// Interior-point iterations, summed.
    pub qp_iterations: usize,
    /// Median wall time over the repeats, s.
    pub time_median_secs: f64,
    /// Every repeat's wall time, s.
    pub times_secs: Vec<f64>,
    /// The goal.
    pub goal: Vec<f64>,
    /// States `x_0..x_N`.
    pub states: Vec<Vec<f64>>,
    /// Inputs `u_0..u_{N−1}`.
    pub inputs: Vec<Vec<f64>>,
}

/// The most solves `solve --repeat` times.
pub const MAX_REPEATS: usize = 100_000;

/// Solves `inst` `repeat` times from its initial guess.
///
/// # Errors
/// An invalid instance or a solver input error.
pub fn solve_instance(
    inst: &AnyInstance,
    mode: SolveMode,
    hessian: Option<crate::HessianArg>,
    tol: f64,
    repeat: usize,
) -> Result<SolveReport> {
    ensure!(tol > 0.0 && tol.is_finite(), "--tol must be positive");
    ensure!(
        (1..=MAX_REPEATS).contains(&repeat),
        "--repeat {repeat}: must be in 1..={MAX_REPEATS} (the median of that many solves is \
         already steady; a longer timing is the criterion benchmarks' job)"
    );
    let mut settings = AnySolver::default_settings(inst);
    settings.tol = tol;
    if let Some(h) = hessian {
        settings.hessian = h.into();
    }
    let mut s = AnySolver::new(inst, settings)?;
    let mut times = Vec::new();
    for _ in 0..repeat {
        let sol = s.solve(mode)?;
        times.push(sol.solve_time.as_secs_f64());
    }
    let sol = s.solve(mode)?.clone();
    let objective = s.objective_at(&sol.x, &sol.u, &sol.p);
    let objective_initial = inst
        .flat_guess()
        .map_or(f64::NAN, |(x, u, p)| s.objective_at(&x, &u, &p));
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    let (nx, nu, _) = inst.sizes();
    Ok(SolveReport {
        file: String::new(),
        problem: inst.name(),
        horizon: inst.horizon(),
        mode: match mode {
            SolveMode::Rti => "rti".into(),
            SolveMode::Converged => "converged".into(),
        },
        n_variables: inst.n_variables(),
        status: format!("{:?}", sol.status),
        objective,
        objective_initial,
        kkt_residual: sol.kkt_residual,
        stationarity: sol.stationarity,
        primal_residual: sol.primal_residual,
        complementarity: sol.complementarity,
        iterations: sol.iterations,
        qp_iterations: sol.qp_iterations,
        time_median_secs: dmpc::stats::quantile(&sorted, 0.5),
        times_secs: times,
        goal: sol.p.clone(),
        states: sol.x.chunks_exact(nx).map(<[f64]>::to_vec).collect(),
        inputs: sol.u.chunks_exact(nu).map(<[f64]>::to_vec).collect(),
    })
}

fn mode_of(m: ModeArg) -> SolveMode {
    match m {
        ModeArg::Rti => SolveMode::Rti,
        ModeArg::Converged => SolveMode::Converged,
    }
}

/// Runs `solve`.
///
/// # Errors
/// An unreadable or invalid instance.
pub fn solve(args: &SolveArgs) -> Result<()> {
    let inst = AnyInstance::load(&args.file)?;
    let mut r = solve_instance(
        &inst,
        mode_of(args.mode),
        args.hessian,
        args.tol,
        args.repeat,
    )?;
    r.file = args.file.display().to_string();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print_report(&r);
    }
    check_status(&r, mode_of(args.mode))
}

/// A solve that did not end as its mode should is an error (after the report): converged
/// mode needs `Converged`; a real-time iteration may also stop at its iteration limit.
fn check_status(r: &SolveReport, mode: SolveMode) -> Result<()> {
    let ok = r.status == "Converged" || (mode == SolveMode::Rti && r.status == "MaxIterations");
    ensure!(
        ok,
        "the {} solve of {} ended in {} (KKT residual {:.3e}{})",
        r.mode,
        r.file,
        r.status,
        r.kkt_residual,
        if r.kkt_residual.is_nan() {
            ": the returned point could not be evaluated"
        } else {
            ""
        }
    );
    Ok(())
}

fn print_report(r: &SolveReport) {
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let n = r.horizon;
    println!("instance           {}", r.file);
    println!(
        "problem            {}, N = {n}, {} variables",
        r.problem, r.n_variables
    );
    println!("mode               {}", r.mode);
    println!("status             {}", r.status);
    println!("objective          {:.12e}", r.objective);
    println!("objective (guess)  {:.12e}", r.objective_initial);
    println!(
        "KKT residual       {:.3e} (stationarity {:.3e}, primal {:.3e}, complementarity {:.3e})",
        r.kkt_residual, r.stationarity, r.primal_residual, r.complementarity
    );
    println!(
        "iterations         {} SQP, {} interior-point",
        r.iterations, r.qp_iterations
    );
    println!(
        "wall time          {:.1} µs (median of {})",
        r.time_median_secs * 1e6,
        r.times_secs.len()
    );
    if !r.goal.is_empty() {
        println!("goal               [{}]", fmt(&r.goal));
    }
    println!("u_0                [{}]", fmt(&r.inputs[0]));
    println!("x_1                [{}]", fmt(&r.states[1]));
    println!("x_N                [{}]", fmt(&r.states[n]));
}

/// Arguments of `peer`.
#[derive(Debug, clap::Args)]
pub struct PeerArgs {
    /// Directories (or single files) of instance files, agents' and standard problems'.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// IPOPT's results (written by `benches/peer/ipopt_peer.py`; repeatable, merged by
    /// file name).
    #[arg(long)]
    pub ipopt: Vec<PathBuf>,
    /// Solves per instance and mode (the median is reported).
    #[arg(long, default_value_t = 20)]
    pub repeat: usize,
    /// Write our results as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Hessian of our SQP (default: the problem's, as `solve`).
    #[arg(long, value_enum)]
    pub hessian: Option<crate::HessianArg>,
}

/// One instance's IPOPT result, as the peer script writes it.
#[derive(Debug, Clone, Deserialize)]
pub struct IpoptResult {
    /// Objective at IPOPT's solution.
    pub objective: f64,
    /// IPOPT's iterations.
    pub iterations: usize,
    /// Median wall time of IPOPT's solve, s.
    pub time_median_secs: f64,
    /// IPOPT's return status.
    pub status: String,
    /// Variables of IPOPT's NLP.
    pub n_variables: usize,
}

/// The instance files of `dir` (or `dir` itself if it is a file), sorted by name.
///
/// # Errors
/// An unreadable directory.
pub fn instance_files(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    Ok(files)
}

/// Reads and merges IPOPT's result files (keyed by instance file name).
fn read_ipopt(paths: &[PathBuf]) -> Result<std::collections::BTreeMap<String, IpoptResult>> {
    let mut all = std::collections::BTreeMap::new();
    for p in paths {
        let text =
            crate::files::read_text(p, crate::files::IPOPT_RESULTS_BYTES, "IPOPT results file")?;
        let v: serde_json::Value = serde_json::from_str(&text)?;
        let one: std::collections::BTreeMap<String, IpoptResult> =
            serde_json::from_value(v["instances"].clone())
                .with_context(|| format!("{}: `instances`", p.display()))?;
        all.extend(one);
    }
    Ok(all)
}

/// One instance side by side: IPOPT's median time, our converged and RTI medians, the
/// relative objective difference.
#[derive(Debug, Clone, Copy)]
struct Row {
    ipopt_secs: f64,
    converged_secs: f64,
    rti_secs: f64,
    dj_rel: f64,
}

/// Prints the per-problem summary: per `(problem, N)` the medians, the median and worst
/// (smallest) per-instance ratios, and the largest objective difference.
fn print_summary(groups: &std::collections::BTreeMap<(String, usize), Vec<Row>>) {
    println!(
        "\n| problem | N | instances | IPOPT median | ours converged median | ratio median (worst) | RTI median | RTI ratio median (worst) | max ΔJ rel |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut all: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for ((problem, n), rows) in groups {
        let pick = |f: fn(&Row) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
        let conv_ratio = pick(|r| r.ipopt_secs / r.converged_secs);
        let rti_ratio = pick(|r| r.ipopt_secs / r.rti_secs);
        all[0].extend(&conv_ratio);
        all[1].extend(&rti_ratio);
        let worst = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let (cw, rw) = (worst(&conv_ratio), worst(&rti_ratio));
        println!(
            "| {problem} | {n} | {} | {:.3} ms | {:.3} ms | {:.2}× ({cw:.2}×) | {:.0} µs | {:.1}× ({rw:.1}×) | {:.1e} |",
            rows.len(),
            median(pick(|r| r.ipopt_secs)) * 1e3,
            median(pick(|r| r.converged_secs)) * 1e3,
            median(conv_ratio),
            median(pick(|r| r.rti_secs)) * 1e6,
            median(rti_ratio),
            pick(|r| r.dj_rel).into_iter().fold(0.0, f64::max),
        );
    }
    for (label, r) in ["converged", "RTI"].iter().zip(all) {
        if !r.is_empty() {
            println!(
                "\nmedian ratio IPOPT / ours ({label}): {:.2}× over {} instances",
                median(r.iter().copied()),
                r.len()
            );
        }
    }
}

/// Runs `peer`: our converged and RTI solves of every instance beside IPOPT's.
///
/// # Errors
/// An unreadable directory, instance or IPOPT file.
pub fn peer(args: &PeerArgs) -> Result<()> {
    let ipopt = read_ipopt(&args.ipopt)?;
    let mut files = Vec::new();
    for d in &args.dirs {
        files.extend(instance_files(d)?);
    }
    ensure!(!files.is_empty(), "no *.json instances in {:?}", args.dirs);
    println!(
        "| instance | vars | IPOPT it | IPOPT median | ours it (SQP/IPM) | ours converged median | ratio | RTI median | ratio RTI | ΔJ rel |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut all = Vec::new();
    let mut groups: std::collections::BTreeMap<(String, usize), Vec<Row>> = Default::default();
    for f in &files {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let inst = AnyInstance::load(f).with_context(|| format!("loading {}", f.display()))?;
        let conv = solve_instance(&inst, SolveMode::Converged, args.hessian, 1e-8, args.repeat)?;
        let rti = solve_instance(&inst, SolveMode::Rti, args.hessian, 1e-8, args.repeat)?;
        let ms = |s: f64| format!("{:.3} ms", s * 1e3);
        let (ip_it, ip_t, ratio, ratio_rti, dj) = match ipopt.get(&name) {
            Some(r) => {
                let d = (conv.objective - r.objective).abs() / r.objective.abs().max(1e-12);
                groups
                    .entry((inst.name(), inst.horizon()))
                    .or_default()
                    .push(Row {
                        ipopt_secs: r.time_median_secs,
                        converged_secs: conv.time_median_secs,
                        rti_secs: rti.time_median_secs,
                        dj_rel: d,
                    });
                (
                    r.iterations.to_string(),
                    ms(r.time_median_secs),
                    format!("{:.2}×", r.time_median_secs / conv.time_median_secs),
                    format!("{:.1}×", r.time_median_secs / rti.time_median_secs),
                    format!("{d:.1e}"),
                )
            }
            None => ("—".into(), "—".into(), "—".into(), "—".into(), "—".into()),
        };
        println!(
            "| {} | {} | {} | {} | {}/{} | {} | {} | {:.0} µs | {} | {} |",
            name.trim_end_matches(".json"),
            inst.n_variables(),
            ip_it,
            ip_t,
            conv.iterations,
            conv.qp_iterations,
            ms(conv.time_median_secs),
            ratio,
            rti.time_median_secs * 1e6,
            ratio_rti,
            dj
        );
        all.push(serde_json::json!({
            "instance": name,
            "problem": inst.name(),
            "horizon": inst.horizon(),
            "converged": {"objective": conv.objective, "status": conv.status,
                "iterations": conv.iterations, "qp_iterations": conv.qp_iterations,
                "time_median_secs": conv.time_median_secs, "kkt_residual": conv.kkt_residual},
            "rti": {"objective": rti.objective, "qp_iterations": rti.qp_iterations,
                "time_median_secs": rti.time_median_secs},
        }));
    }
    if !groups.is_empty() {
        print_summary(&groups);
    }
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&all)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
