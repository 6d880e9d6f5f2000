//! The platform's MPC step (MODEL.md §5) on instance files captured from trials
//! (`benches/peer/instances`): one real-time iteration and one converged solve from the
//! agent's warm start at the default N = 20 and at N = 50 (the instance's horizon and
//! initial guess extended by repeating the last stage), for the oracle map and the GP
//! map with its variance term; and the GP map cost inside the platform's OCP
//! (`λ_w Σ_j μ + λ_v Σ_j σ²` over N_w = 10 phases with gradient and Hessian in q).

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use dmpc::config::SolveMode;
use dmpc::instance::{BuiltOcp, InstanceSolver, OcpInstance};

fn instance(name: &str) -> OcpInstance {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("peer/instances")
        .join(name);
    OcpInstance::load(path).unwrap()
}

/// The same instance with horizon `n`, its initial guess cut or extended by repeating the
/// last state and input.
fn with_horizon(mut inst: OcpInstance, n: usize) -> OcpInstance {
    inst.horizon = n;
    if let Some(g) = &mut inst.initial_guess {
        let (x, u) = (
            g.states.last().unwrap().clone(),
            g.inputs.last().unwrap().clone(),
        );
        g.states.resize(n + 1, x);
        g.inputs.resize(n, u);
    }
    inst
}

fn bench(c: &mut Criterion) {
    let cases = [
        ("oracle", "platform-proposed-s0-t01.51.json"),
        ("gp_mean_var", "platform-gp-mean-var-s0-t01.01.json"),
    ];
    for (label, file) in cases {
        for n in [20, 50] {
            let inst = with_horizon(instance(file), n);
            let mut s =
                InstanceSolver::new(&inst, InstanceSolver::default_settings(&inst)).unwrap();
            let sol = s.solve(SolveMode::Converged).unwrap();
            println!(
                "platform {label} N={n}: converged in {} SQP / {} IPM iterations ({:?})",
                sol.iterations, sol.qp_iterations, sol.status
            );
            let mut group = c.benchmark_group(format!("platform_{label}_N{n}"));
            group.bench_function("rti_step", |b| {
                b.iter(|| s.solve(SolveMode::Rti).unwrap().qp_iterations)
            });
            group.bench_function("converged_solve", |b| {
                b.iter(|| {
                    let sol = s.solve(SolveMode::Converged).unwrap();
                    assert!(sol.status.is_converged());
                })
            });
            group.finish();
        }
    }

    // The GP map cost at the goal, as the OCP evaluates it once per linearisation.
    let inst = instance("platform-gp-mean-var-s0-t01.01.json");
    let BuiltOcp::Platform { ocp, .. } = inst.build().unwrap() else {
        unreachable!()
    };
    let q = inst.initial_guess.as_ref().unwrap().goal.clone();
    let q = [q[0], q[1]];
    let map = ocp.map.clone().unwrap();
    let mut group = c.benchmark_group("platform_gp_map");
    group.bench_function("mean_one_phase", |b| b.iter(|| map.eval(q, 0.3)));
    group.bench_function("variance_one_phase", |b| b.iter(|| map.variance(q, 0.3)));
    group.bench_function("map_cost_mean_and_variance_10_phases", |b| {
        b.iter(|| ocp.map_cost(q))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
