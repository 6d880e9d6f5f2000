//! The cost of one interior-point iteration on the multirotor QP compared with HPIPM
//! (`benches/hpipm.md`): the QP of the RTI step after 25 closed-loop steps of the approach
//! (`dmpc_benches::qp`), N = 20 and N = 50, solved from the cold start (no multipliers) at
//! the default QP tolerance (1e-10) and at 1e-6; one KKT factorisation; and, for the
//! warm-started QPs, RTI steps along the approach with the linearisation alone.
//! Iteration counts are printed; per-iteration cost = median / iterations.

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use dmpc_benches::qp::{
    APPROACH_STEPS, PARAM, approach_states, multirotor_solver, prepare_approach_qp,
};
use solver::Settings;

fn bench(c: &mut Criterion) {
    for horizon in [20, 50] {
        let mut group = c.benchmark_group(format!("qp_iter_N{horizon}"));
        let mut s = multirotor_solver(horizon);
        let x0 = prepare_approach_qp(&mut s, APPROACH_STEPS);
        let info = s.solve_prepared_qp();
        println!(
            "qp_iter N={horizon}: {} inequality rows; cold QP (tol 1e-10): {} IPM iterations ({:?})",
            s.n_inequalities(),
            info.iterations,
            info.status
        );
        group.bench_function("qp_cold", |b| b.iter(|| s.solve_prepared_qp()));
        group.bench_function("kkt_factorisation", |b| {
            b.iter(|| s.factorize_kkt().unwrap())
        });
        let loose = Settings {
            qp_tol: 1e-6,
            ..*s.settings()
        };
        s.set_settings(loose).unwrap();
        let info = s.solve_prepared_qp();
        println!(
            "qp_iter N={horizon}: cold QP (tol 1e-6): {} IPM iterations ({:?})",
            info.iterations, info.status
        );
        group.bench_function("qp_cold_tol1e-6", |b| b.iter(|| s.solve_prepared_qp()));

        // Warm-started QPs: RTI steps along the approach (QP tolerance 1e-5, multipliers
        // shifted from the previous step), and the linearisation at the QP's point alone.
        let states = approach_states(horizon, 100);
        let mut r = multirotor_solver(horizon);
        r.solve(&states[0], &PARAM).unwrap();
        let mut i = 0;
        let mut qp_iters = Vec::new();
        group.bench_function("rti_step", |b| {
            b.iter(|| {
                let sol = r.solve_rti(&states[i % states.len()], &PARAM).unwrap();
                qp_iters.push(sol.qp_iterations);
                i += 1;
            })
        });
        qp_iters.sort_unstable();
        // (Empty when a filter skipped the benchmark.)
        if !qp_iters.is_empty() {
            println!(
                "qp_iter N={horizon}: RTI IPM iterations per QP: median {}, mean {:.2}, max {}",
                qp_iters[qp_iters.len() / 2],
                qp_iters.iter().sum::<usize>() as f64 / qp_iters.len() as f64,
                qp_iters[qp_iters.len() - 1]
            );
        }
        group.bench_function("linearisation", |b| {
            b.iter(|| s.prepare_qp(&x0, &PARAM).unwrap())
        });
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
