//! The solver on MODEL.md §2.1 multirotor OCP with a 3-variable goal (MODEL.md §5, N = 20 and
//! N = 50): one KKT factorisation, one QP, one real-time iteration and one converged solve,
//! warm-started along a closed-loop approach; interior-point iterations per QP are printed.

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use dmpc::mpc::multirotor::NZ;
use solver::{AutoDiff, LinearSolver, Settings, Solver};

use dmpc_benches::qp::{PARAM, START};

fn solver(horizon: usize) -> Solver<AutoDiff<MultirotorOcp, NZ>> {
    solver_with(horizon, LinearSolver::Stagewise)
}

fn solver_with(horizon: usize, linear_solver: LinearSolver) -> Solver<AutoDiff<MultirotorOcp, NZ>> {
    let ocp = MultirotorOcp {
        horizon,
        ..MultirotorOcp::default()
    };
    let bounds = ocp.bounds();
    let settings = Settings {
        linear_solver,
        ..Settings::default()
    };
    Solver::new(AutoDiff::new(ocp).unwrap(), &bounds, settings).unwrap()
}

/// States along a closed-loop approach (RTI at 50 Hz, plant at 1 ms): the inputs of the
/// benchmarked calls.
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

fn bench(c: &mut Criterion) {
    for horizon in [20, 50] {
        let states = approach(horizon, 100);
        let mut group = c.benchmark_group(format!("multirotor_N{horizon}"));

        // A QP at the first approach state, from the cold start (the hardest QP of a run).
        let mut s = solver(horizon);
        assert!(s.prepare_qp(&states[0], &PARAM).unwrap());
        let info = s.solve_prepared_qp();
        let (n_kkt, nnz) = s.kkt_size();
        println!(
            "multirotor N={horizon}: KKT {n_kkt} x {n_kkt}, {nnz} stored entries, {} inequalities; cold QP: {} IPM iterations ({:?})",
            s.n_inequalities(),
            info.iterations,
            info.status
        );
        group.bench_function("kkt_factorisation", |b| {
            b.iter(|| s.factorize_kkt().unwrap())
        });
        group.bench_function("qp_cold", |b| b.iter(|| s.solve_prepared_qp()));
        group.bench_function("linearisation", |b| {
            b.iter(|| s.prepare_qp(&states[0], &PARAM).unwrap())
        });
        // The banded LDLᵀ and faer's supernodal sparse LDLᵀ behind the same interface.
        let mut bd = solver_with(horizon, LinearSolver::Banded);
        assert!(bd.prepare_qp(&states[0], &PARAM).unwrap());
        bd.solve_prepared_qp();
        group.bench_function("kkt_factorisation_banded", |b| {
            b.iter(|| bd.factorize_kkt().unwrap())
        });
        group.bench_function("qp_cold_banded", |b| b.iter(|| bd.solve_prepared_qp()));
        let mut f = solver_with(horizon, LinearSolver::FaerSupernodal);
        assert!(f.prepare_qp(&states[0], &PARAM).unwrap());
        f.solve_prepared_qp();
        group.bench_function("kkt_factorisation_faer", |b| {
            b.iter(|| f.factorize_kkt().unwrap())
        });
        group.bench_function("qp_cold_faer", |b| b.iter(|| f.solve_prepared_qp()));

        // RTI along the approach, warm-started by shifting.
        let mut s = solver(horizon);
        s.solve(&states[0], &PARAM).unwrap();
        let mut i = 0;
        let mut qp_iters = Vec::new();
        group.bench_function("rti_step", |b| {
            b.iter(|| {
                let sol = s.solve_rti(&states[i % states.len()], &PARAM).unwrap();
                qp_iters.push(sol.qp_iterations);
                i += 1;
            })
        });
        qp_iters.sort_unstable();
        println!(
            "multirotor N={horizon}: RTI IPM iterations per QP: median {}, max {}",
            qp_iters[qp_iters.len() / 2],
            qp_iters[qp_iters.len() - 1]
        );

        // Converged solves along the approach, warm-started by shifting.
        let mut s = solver(horizon);
        s.solve(&states[0], &PARAM).unwrap();
        let mut i = 0;
        let mut sqp_iters = Vec::new();
        group.bench_function("converged_solve_warm", |b| {
            b.iter(|| {
                let sol = s.solve(&states[i % states.len()], &PARAM).unwrap();
                assert!(sol.status.is_converged());
                sqp_iters.push((sol.iterations, sol.qp_iterations));
                i += 1;
            })
        });
        sqp_iters.sort_unstable();
        let med = sqp_iters[sqp_iters.len() / 2];
        println!(
            "multirotor N={horizon}: warm converged solve: median {} SQP / {} IPM iterations",
            med.0, med.1
        );

        // Converged solve from the cold start.
        let mut s = solver(horizon);
        group.bench_function("converged_solve_cold", |b| {
            b.iter(|| {
                s.reset();
                assert!(s.solve(&states[0], &PARAM).unwrap().status.is_converged());
            })
        });
        let sol = {
            s.reset();
            s.solve(&states[0], &PARAM).unwrap()
        };
        println!(
            "multirotor N={horizon}: cold converged solve: {} SQP / {} IPM iterations, KKT residual {:.1e}",
            sol.iterations, sol.qp_iterations, sol.kkt_residual
        );
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
