//! Writes one multirotor QP (`benches/src/qp.rs`) for the HPIPM comparison of
//! `benches/hpipm.md`, with our solver's solution of it, and times our cold QP solve.
//!
//! ```text
//! cargo run --release -p dmpc-benches --example dump_qp -- N FILE      # dump + check + timing
//! cargo run --release -p dmpc-benches --example dump_qp -- N - --ir K  # K cold QP solves only (callgrind)
//! cargo run --release -p dmpc-benches --example dump_qp -- N - --rti K # the approach, then K more RTI steps (callgrind: warm QPs)
//! QP_TOL=1e-6 cargo run …                                                # another QP tolerance
//! ```

#![allow(clippy::unwrap_used)]

use dmpc_benches::qp::{
    APPROACH_STEPS, PARAM, RawQp, START, multirotor_ocp, multirotor_solver, prepare_approach_qp,
    replay_solve,
};
use solver::Settings;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let horizon: usize = args.get(1).map_or(20, |a| a.parse().unwrap());
    let path = args
        .get(2)
        .cloned()
        .unwrap_or_else(|| format!("qp_N{horizon}.txt"));
    if args.get(3).map(String::as_str) == Some("--rti") {
        rti_steps(horizon, args[4].parse().unwrap());
        return;
    }
    let mut s = multirotor_solver(horizon);
    let x0 = prepare_approach_qp(&mut s, APPROACH_STEPS);
    // QP_TOL: the cold QP's relative tolerance (default `Settings::qp_tol`, 1e-10).
    if let Ok(tol) = std::env::var("QP_TOL") {
        let settings = Settings {
            qp_tol: tol.parse().unwrap(),
            ..*s.settings()
        };
        s.set_settings(settings).unwrap();
    }
    if args.get(3).map(String::as_str) == Some("--ir") {
        // Instruction counts: run once with K = 1 and once with K = 11; the difference / 10
        // is one cold QP solve.
        let reps: usize = args[4].parse().unwrap();
        let mut iters = 0;
        for _ in 0..reps {
            iters = std::hint::black_box(s.solve_prepared_qp()).iterations;
        }
        println!("{reps} cold QP solves, {iters} IPM iterations each");
        return;
    }
    let qp = RawQp::from_solver(&mut s, &multirotor_ocp(horizon).bounds());
    let info = s.solve_prepared_qp();
    println!(
        "N = {horizon}: x0 = {x0:?}\n  {} inequality rows (solver: {}), cold QP: {} IPM iterations ({:?}), mu {:.1e}",
        qp.n_rows(),
        s.n_inequalities(),
        info.iterations,
        info.status,
        info.mu
    );
    // Our solution of the QP (the replayed LQ OCP, one SQP iteration).
    let (d, obj, it) = replay_solve(&qp, s.settings().qp_tol);
    let uoff = (horizon + 1) * qp.nx;
    println!(
        "  replay: {it} IPM iterations, objective {obj:.15e} (recomputed {:.15e}), u_0 = {:?}, p = {:?}",
        qp.objective(&d),
        &d[uoff..uoff + qp.nu],
        &d[d.len() - qp.np..]
    );
    let mut text = qp.to_text();
    text.push_str(&format!("ours_d 0 {}", d.len()));
    for v in &d {
        text.push_str(&format!(" {v:e}"));
    }
    text.push('\n');
    if path != "-" {
        std::fs::write(&path, text).unwrap();
        println!("  wrote {path}");
    }
    // A quick timing loop (the criterion bench `qp_iter` is the reference).
    let mut times = Vec::new();
    for _ in 0..2000 {
        let t = Instant::now();
        std::hint::black_box(s.solve_prepared_qp());
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    let med = times[times.len() / 2];
    println!(
        "  cold QP: median {med:.1} µs over {} solves, {:.2} µs per IPM iteration",
        times.len(),
        med / info.iterations as f64
    );
}

/// The approach's [`APPROACH_STEPS`] RTI steps, then `k` more (their QPs warm-started);
/// prints the interior-point iterations of the `k` extra steps. Callgrind's inclusive count
/// of `Ipm::solve` for `k` and for 0 gives the instructions of those warm QPs.
fn rti_steps(horizon: usize, k: usize) {
    let plant = dmpc::models::Multirotor::default();
    let mut s = multirotor_solver(horizon);
    let mut x = START;
    s.solve(&x, &PARAM).unwrap();
    let mut iters = 0;
    for i in 0..APPROACH_STEPS + k {
        let sol = s.solve_rti(&x, &PARAM).unwrap();
        if i >= APPROACH_STEPS {
            iters += sol.qp_iterations;
        }
        let u = sol.input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    println!("{k} extra RTI steps: {iters} IPM iterations");
}
