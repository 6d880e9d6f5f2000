//! Instruction counts of the solver benchmarks' calls, for callgrind: the same inputs as
//! `benches/benches/solver.rs` (states along a closed-loop approach), each measured call
//! inside one `#[inline(never)]` function that callgrind can toggle on:
//!
//! ```text
//! cargo build --release -p dmpc-tests --example solver_ir
//! valgrind --tool=callgrind --toggle-collect='solver_ir::measured' \
//!     target/release/examples/solver_ir rti 20
//! ```
//!
//! Modes: `rti` (100 RTI steps), `warm` (100 converged warm solves), `cold` (5 cold solves),
//! `qp` (20 cold QPs), `lin` (100 linearisations), `trial` (one default harsh-wave trial
//! with the proposed strategy and the oracle map, as `benches/benches/trial.rs` runs it;
//! the horizon argument is ignored). Divide the collected `Ir` by the count.
//! `ROUNDS=k` repeats the calls k times and prints the median wall time per call (a quick
//! A/B of two builds; criterion remains the measurement of record).

#![allow(clippy::unwrap_used)]

use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use dmpc::mpc::multirotor::NZ;
use solver::{AutoDiff, Settings, Solver};

const PARAM: [f64; 5] = [0.4, -0.3, 1.18, 0.0, 1.0];
const START: [f64; 8] = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];

type S = Solver<AutoDiff<MultirotorOcp, NZ>>;

fn solver(horizon: usize) -> S {
    let ocp = MultirotorOcp {
        horizon,
        ..MultirotorOcp::default()
    };
    let bounds = ocp.bounds();
    // QPW=0 switches the QP warm start off (to compare).
    let settings = Settings {
        qp_warm_start: std::env::var("QPW").map_or(true, |v| v != "0"),
        // RTI_QP_TOL=1e-8 … compares QP tolerances of the real-time iteration.
        rti_qp_tol: std::env::var("RTI_QP_TOL")
            .ok()
            .and_then(|t| t.parse().ok())
            .unwrap_or(Settings::default().rti_qp_tol),
        ..Settings::default()
    };
    Solver::new(AutoDiff::new(ocp).unwrap(), &bounds, settings).unwrap()
}

fn approach(horizon: usize, steps: usize) -> Vec<[f64; 8]> {
    let mut s = solver(horizon);
    let plant = Multirotor::default();
    let mut x = START;
    let mut states = Vec::new();
    for _ in 0..steps {
        states.push(x);
        let u = s.solve_rti(&x, &PARAM).unwrap().input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    states
}

/// The measured call: callgrind collects only inside this function.
#[inline(never)]
fn measured(s: &mut S, mode: &str, x: &[f64; 8]) -> (usize, usize) {
    match mode {
        "rti" => {
            let sol = s.solve_rti(x, &PARAM).unwrap();
            (sol.iterations, sol.qp_iterations)
        }
        "warm" => {
            let sol = s.solve(x, &PARAM).unwrap();
            assert!(sol.status.is_converged());
            (sol.iterations, sol.qp_iterations)
        }
        "cold" => {
            s.reset();
            let sol = s.solve(x, &PARAM).unwrap();
            assert!(sol.status.is_converged());
            (sol.iterations, sol.qp_iterations)
        }
        "qp" => (1, s.solve_prepared_qp().iterations),
        "lin" => {
            assert!(s.prepare_qp(x, &PARAM).unwrap());
            (0, 0)
        }
        _ => panic!("unknown mode {mode}"),
    }
}

/// The measured whole trial (callgrind collects only inside this function).
#[inline(never)]
fn measured_trial(config: &dmpc::TrialConfig) -> dmpc::TrialResult {
    dmpc::run_trial(config, &dmpc::MapChoice::Oracle, &mut dmpc::sim::NoObserver).unwrap()
}

fn trial() {
    let config = dmpc::TrialConfig {
        strategy: dmpc::Strategy::Proposed,
        ..dmpc::TrialConfig::default()
    };
    let r = measured_trial(&config);
    println!(
        "trial: {:?} after {:.2} s simulated, touchdown tilt {:.3} deg; multirotor {} solves, {:.2} IPM iterations per solve; platform {} solves, {:.2}",
        r.outcome,
        r.sim_duration_secs,
        r.touchdown_tilt_deg,
        r.multirotor_solves.count,
        r.multirotor_solves.mean_qp_iterations,
        r.platform_solves.count,
        r.platform_solves.mean_qp_iterations
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "rti".into());
    if mode == "trial" {
        return trial();
    }
    let horizon: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(20);
    let states = approach(horizon, 100);
    let mut s = solver(horizon);
    let count = match mode.as_str() {
        "cold" => 5,
        "qp" => 20,
        _ => 100,
    };
    match mode.as_str() {
        "rti" | "warm" => {
            s.solve(&states[0], &PARAM).unwrap();
        }
        "qp" | "lin" => {
            assert!(s.prepare_qp(&states[0], &PARAM).unwrap());
        }
        _ => {}
    }
    let rounds: usize = std::env::var("ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(1);
    let (mut sqp, mut ipm) = (0, 0);
    let mut times = Vec::with_capacity(rounds * count);
    for _ in 0..rounds {
        for i in 0..count {
            let x = if mode == "cold" || mode == "qp" {
                &states[0]
            } else {
                &states[i % states.len()]
            };
            let t = std::time::Instant::now();
            let (a, b) = measured(&mut s, &mode, x);
            times.push(t.elapsed().as_secs_f64());
            sqp += a;
            ipm += b;
        }
    }
    let count = rounds * count;
    times.sort_by(f64::total_cmp);
    if rounds > 1 {
        println!("median {:.1} µs per call", 1e6 * times[times.len() / 2]);
    }
    println!(
        "{mode} N={horizon}: {count} calls, {:.2} SQP and {:.2} IPM iterations per call",
        sqp as f64 / count as f64,
        ipm as f64 / count as f64
    );
}
