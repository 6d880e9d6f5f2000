//! Linear-quadratic OCPs against independent references: the discrete Riccati recursion
//! (unconstrained) and Clarabel (box constraints, global variable coupled to every stage).

#![allow(clippy::unwrap_used)]

mod common;

use common::{Lq, clarabel_reference, clarabel_reference_with_status, max_abs_diff, riccati};
use dmpc_solver::{AutoDiff, Bounds, Settings, Solver, Status};
use proptest::prelude::*;
use proptest::test_runner::{FailurePersistence, FileFailurePersistence};
use test_support::XorShift64;

fn solve_lq<const NZ: usize>(
    lq: &Lq,
    bounds: &Bounds,
    x0: &[f64],
) -> (dmpc_solver::Solution, usize) {
    let ad = AutoDiff::<_, NZ>::new(lq.clone()).unwrap();
    // Degenerate active sets limit an interior point's primal accuracy to about √μ, so the
    // comparisons at 1e-7 solve the QPs tightly.
    let settings = Settings {
        qp_tol: 1e-13,
        ..Settings::default()
    };
    let mut solver = Solver::new(ad, bounds, settings).unwrap();
    let sol = solver.solve(x0, &[]).unwrap().clone();
    let m = solver.n_inequalities();
    (sol, m)
}

#[test]
fn unconstrained_lq_equals_riccati() {
    let mut rng = XorShift64(7);
    let lq = Lq::random(&mut rng, 20, 4, 2, 0);
    let x0 = [1.0, -0.5, 0.3, 2.0];
    let bounds = Bounds::unbounded(&lq_dims(&lq));
    let (sol, _) = solve_lq::<6>(&lq, &bounds, &x0);
    let (xs, us) = riccati(&lq, &x0);
    assert_eq!(sol.status, Status::Converged);
    // A QP: one SQP iteration solves it.
    assert_eq!(sol.iterations, 1);
    assert!(
        max_abs_diff(&sol.x, &xs) < 1e-9,
        "x error {}",
        max_abs_diff(&sol.x, &xs)
    );
    assert!(
        max_abs_diff(&sol.u, &us) < 1e-9,
        "u error {}",
        max_abs_diff(&sol.u, &us)
    );
}

fn lq_dims(lq: &Lq) -> dmpc_solver::OcpDims {
    use dmpc_solver::OcpModel;
    lq.dims()
}

/// Box bounds tight enough that several are active at the optimum.
fn tight_bounds(lq: &Lq, u_max: f64, x_max: f64, p_max: f64) -> Bounds {
    let d = lq_dims(lq);
    let mut b = Bounds::unbounded(&d)
        .with_input_bounds(&vec![-u_max; lq.nu], &vec![u_max; lq.nu])
        .with_state_bounds(&vec![-x_max; lq.nx], &vec![x_max; lq.nx]);
    if lq.np > 0 {
        b = b.with_global_bounds(&vec![-p_max; lq.np], &vec![p_max; lq.np]);
    }
    b
}

#[test]
fn box_constrained_lq_matches_clarabel() {
    let mut rng = XorShift64(11);
    let lq = Lq::random(&mut rng, 15, 4, 2, 0);
    let x0 = [1.5, -1.0, 0.8, 1.2];
    let bounds = tight_bounds(&lq, 0.4, 1.6, 0.0);
    let (sol, m) = solve_lq::<6>(&lq, &bounds, &x0);
    let (xs, us, _) = clarabel_reference(&lq, &bounds, &x0);
    assert_eq!(sol.status, Status::Converged);
    let active = us.iter().filter(|u| (u.abs() - 0.4).abs() < 1e-6).count();
    assert!(
        active >= 3,
        "only {active} active input bounds; the test needs active bounds"
    );
    assert!(m > 0);
    assert!(
        max_abs_diff(&sol.x, &xs) < 1e-7,
        "x error {}",
        max_abs_diff(&sol.x, &xs)
    );
    assert!(
        max_abs_diff(&sol.u, &us) < 1e-7,
        "u error {}",
        max_abs_diff(&sol.u, &us)
    );
}

#[test]
fn global_variable_coupled_to_every_stage_matches_clarabel() {
    let mut rng = XorShift64(23);
    let mut lq = Lq::random(&mut rng, 20, 3, 2, 2);
    lq.xr = vec![0.2, -0.1, 0.0];
    lq.ur = vec![0.05, 0.0];
    let x0 = [1.0, 0.5, -0.7];
    let bounds = tight_bounds(&lq, 0.5, 5.0, 0.3);
    let (sol, _) = solve_lq::<7>(&lq, &bounds, &x0);
    let (xs, us, ps) = clarabel_reference(&lq, &bounds, &x0);
    assert_eq!(sol.status, Status::Converged);
    assert!(
        ps.iter().any(|p| (p.abs() - 0.3).abs() < 1e-6),
        "p bound should be active: {ps:?}"
    );
    assert!(
        max_abs_diff(&sol.p, &ps) < 1e-7,
        "p error {}",
        max_abs_diff(&sol.p, &ps)
    );
    assert!(
        max_abs_diff(&sol.x, &xs) < 1e-7,
        "x error {}",
        max_abs_diff(&sol.x, &xs)
    );
    assert!(
        max_abs_diff(&sol.u, &us) < 1e-7,
        "u error {}",
        max_abs_diff(&sol.u, &us)
    );
}

/// The cases proptest stored when a property failed: `lq.proptest-regressions` beside this
/// file (`WithSource`: the source's path with that extension), replayed before the new
/// cases of every run.
fn regressions() -> FileFailurePersistence {
    FileFailurePersistence::WithSource("proptest-regressions")
}

/// The stored cases are found and read: as many seeds as the file has `cc` lines.
#[test]
fn stored_regressions_are_loaded() {
    let stored = include_str!("lq.proptest-regressions")
        .lines()
        .filter(|l| l.starts_with("cc "))
        .count();
    assert!(stored >= 4, "{stored}");
    assert_eq!(
        regressions().load_persisted_failures2(Some(file!())).len(),
        stored
    );
}

// A fixed seed keeps the suite reproducible. Two kinds of instance these properties meet
// are settled: state bounds the inputs cannot respect (both solvers must report them
// infeasible), and degenerate active sets where Clarabel's primal solution is only about
// 1e-7 accurate (the comparison's tolerance) while our KKT residual is near 1e-12.
proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: Some(Box::new(regressions())),
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261214),
        ..ProptestConfig::default()
    })]

    /// Random unconstrained LQ problems equal their Riccati solution.
    #[test]
    fn random_unconstrained_lq_equals_riccati(seed in 1u64..u64::MAX, n in 1usize..30) {
        let mut rng = XorShift64(seed);
        let lq = Lq::random(&mut rng, n, 3, 2, 0);
        let x0 = rng.vec(3, -2.0, 2.0);
        let (sol, _) = solve_lq::<5>(&lq, &Bounds::unbounded(&lq_dims(&lq)), &x0);
        let (xs, us) = riccati(&lq, &x0);
        prop_assert_eq!(sol.status, Status::Converged);
        let scale = 1.0 + xs.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        prop_assert!(max_abs_diff(&sol.x, &xs) < 1e-9 * scale);
        prop_assert!(max_abs_diff(&sol.u, &us) < 1e-9 * scale);
    }

    /// Random box-constrained LQ problems with a global variable equal Clarabel's solution.
    #[test]
    fn random_constrained_lq_matches_clarabel(seed in 1u64..u64::MAX, n in 2usize..16, u_max in 0.2f64..2.0) {
        let mut rng = XorShift64(seed);
        let lq = Lq::random(&mut rng, n, 3, 2, 1);
        let x0 = rng.vec(3, -1.5, 1.5);
        let bounds = tight_bounds(&lq, u_max, 3.0, 0.5);
        let (sol, _) = solve_lq::<6>(&lq, &bounds, &x0);
        let (xs, us, ps, feasible) = clarabel_reference_with_status(&lq, &bounds, &x0);
        if !feasible {
            // State bounds the inputs cannot respect: both solvers must say so.
            prop_assert_eq!(sol.status, Status::Infeasible);
            return Ok(());
        }
        prop_assert_eq!(sol.status, Status::Converged);
        prop_assert!(max_abs_diff(&sol.x, &xs) < 1e-7, "x {}", max_abs_diff(&sol.x, &xs));
        prop_assert!(max_abs_diff(&sol.u, &us) < 1e-7, "u {}", max_abs_diff(&sol.u, &us));
        prop_assert!(max_abs_diff(&sol.p, &ps) < 1e-7, "p {}", max_abs_diff(&sol.p, &ps));
    }
}

/// The KKT backends are interchangeable: each reaches the same solution.
#[test]
fn kkt_backends_agree() {
    use dmpc_solver::LinearSolver;
    let mut rng = XorShift64(31);
    let lq = Lq::random(&mut rng, 12, 3, 2, 2);
    let x0 = [0.8, -0.4, 0.2];
    let bounds = tight_bounds(&lq, 0.3, 4.0, 0.2);
    let mut solutions = Vec::new();
    for ls in [
        LinearSolver::Stagewise,
        LinearSolver::Banded,
        LinearSolver::FaerSupernodal,
        LinearSolver::FaerSimplicial,
    ] {
        let ad = AutoDiff::<_, 7>::new(lq.clone()).unwrap();
        let settings = Settings {
            linear_solver: ls,
            qp_tol: 1e-13,
            ..Settings::default()
        };
        let mut solver = Solver::new(ad, &bounds, settings).unwrap();
        let sol = solver.solve(&x0, &[]).unwrap().clone();
        assert_eq!(sol.status, Status::Converged, "{ls:?}");
        solutions.push(sol);
    }
    for s in &solutions[1..] {
        assert!(max_abs_diff(&s.x, &solutions[0].x) < 1e-9);
        assert!(max_abs_diff(&s.u, &solutions[0].u) < 1e-9);
        assert!(max_abs_diff(&s.p, &solutions[0].p) < 1e-9);
    }
}

/// What a QP solve reports: the residuals of the point it stopped at, which the relative
/// tolerance bounds (a tight one gives residuals orders of magnitude below a loose one's).
#[test]
fn a_qp_solve_reports_the_residuals_it_stopped_at() {
    use dmpc_solver::ipm::QpStatus;
    let mut rng = XorShift64(11);
    let lq = Lq::random(&mut rng, 8, 3, 2, 1);
    let bounds = tight_bounds(&lq, 0.3, 4.0, 0.2);
    let stats_at = |qp_tol: f64| {
        let ad = AutoDiff::<_, 6>::new(lq.clone()).unwrap();
        let settings = Settings {
            qp_tol,
            ..Settings::default()
        };
        let mut solver = Solver::new(ad, &bounds, settings).unwrap();
        assert!(solver.prepare_qp(&[0.5, -0.3, 0.2], &[]).unwrap());
        solver.solve_prepared_qp()
    };
    let (tight, loose) = (stats_at(1e-12), stats_at(1e-3));
    for s in [&tight, &loose] {
        assert_eq!(s.status, QpStatus::Solved, "{s:?}");
        assert!(s.iterations > 0 && s.mu > 0.0, "{s:?}");
    }
    assert!(
        tight.dual_residual > 0.0 && tight.dual_residual <= 1e-10,
        "{tight:?}"
    );
    assert!(
        tight.primal_residual <= 1e-10 && tight.mu <= 1e-12,
        "{tight:?}"
    );
    assert!(tight.iterations > loose.iterations, "{tight:?} {loose:?}");
    assert!(
        loose.dual_residual.max(loose.primal_residual)
            > 1e3 * tight.dual_residual.max(tight.primal_residual),
        "{tight:?} {loose:?}"
    );
}
