//! Every kind of bad input gets its typed error naming the stage and the variable; a model
//! that produces NaN and an infeasible problem end in a status, never a panic.

#![allow(clippy::unwrap_used)]

mod common;

use common::Lq;
use dmpc_solver::{
    AutoDiff, Bounds, OcpDims, OcpModel, ProblemError, Scalar, Settings, SettingsError, SolveError,
    Solver, Status, VarKind,
};
use test_support::XorShift64;

fn lq() -> Lq {
    Lq::random(&mut XorShift64(3), 5, 2, 1, 1)
}

fn bounds(lq: &Lq) -> Bounds {
    Bounds::unbounded(&lq.dims())
        .with_state_bounds(&[-1.0, -1.0], &[1.0, 1.0])
        .with_input_bounds(&[-0.5], &[0.5])
        .with_global_bounds(&[-2.0], &[2.0])
}

fn solver() -> Solver<AutoDiff<Lq, 4>> {
    let lq = lq();
    let b = bounds(&lq);
    Solver::new(AutoDiff::new(lq).unwrap(), &b, Settings::default()).unwrap()
}

fn problem_error(e: SolveError) -> ProblemError {
    match e {
        SolveError::Problem(p) => p,
        other => panic!("expected a problem error, got {other:?}"),
    }
}

#[test]
fn non_finite_initial_state_names_the_component() {
    let e = problem_error(solver().solve(&[0.1, f64::NAN], &[]).unwrap_err());
    assert!(
        matches!(
            e,
            ProblemError::NonFinite {
                kind: VarKind::State,
                stage: 0,
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("state x 1 at stage 0"), "{e}");
}

#[test]
fn non_finite_parameter_is_rejected() {
    #[derive(Clone)]
    struct WithParam(Lq);
    impl OcpModel for WithParam {
        fn dims(&self) -> OcpDims {
            OcpDims {
                n_param: 2,
                ..self.0.dims()
            }
        }
        fn dynamics<T: Scalar>(
            &self,
            k: usize,
            x: &[T],
            u: &[T],
            p: &[T],
            th: &[f64],
            xn: &mut [T],
        ) {
            self.0.dynamics(k, x, u, p, th, xn);
        }
    }
    let m = WithParam(lq());
    let b = bounds(&m.0);
    let mut s = Solver::new(AutoDiff::<_, 4>::new(m).unwrap(), &b, Settings::default()).unwrap();
    let e = problem_error(s.solve(&[0.0, 0.0], &[1.0, f64::INFINITY]).unwrap_err());
    assert!(
        matches!(
            e,
            ProblemError::NonFinite {
                kind: VarKind::Param,
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
    let e = problem_error(s.solve(&[0.0, 0.0], &[1.0]).unwrap_err());
    assert_eq!(
        e,
        ProblemError::Dimension {
            what: "parameters",
            expected: 2,
            got: 1
        }
    );
}

#[test]
fn lower_bound_above_upper_bound_names_stage_and_variable() {
    let lq = lq();
    let mut b = bounds(&lq);
    b.u_lb[3][0] = 0.7;
    let e = problem_error(
        Solver::new(
            AutoDiff::<_, 4>::new(lq.clone()).unwrap(),
            &b,
            Settings::default(),
        )
        .unwrap_err(),
    );
    assert_eq!(
        e,
        ProblemError::InconsistentBounds {
            kind: VarKind::Input,
            stage: 3,
            index: 0,
            lower: 0.7,
            upper: 0.5
        }
    );
    let mut b = bounds(&lq);
    b.x_ub[2][1] = f64::NAN;
    let e = problem_error(
        Solver::new(AutoDiff::<_, 4>::new(lq).unwrap(), &b, Settings::default()).unwrap_err(),
    );
    assert!(
        matches!(
            e,
            ProblemError::InconsistentBounds {
                kind: VarKind::State,
                stage: 2,
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn wrong_dimensions_are_named() {
    let mut s = solver();
    let e = problem_error(s.solve(&[0.0, 0.0, 0.0], &[]).unwrap_err());
    assert_eq!(
        e,
        ProblemError::Dimension {
            what: "initial state x0",
            expected: 2,
            got: 3
        }
    );
    let e = problem_error(
        s.set_initial_guess(&[0.0; 12], &[0.0; 4], &[0.0])
            .unwrap_err(),
    );
    assert_eq!(
        e,
        ProblemError::Dimension {
            what: "initial guess u",
            expected: 5,
            got: 4
        }
    );
    let lq = lq();
    let mut b = bounds(&lq);
    b.p_lb.push(0.0);
    let e = problem_error(
        Solver::new(AutoDiff::<_, 4>::new(lq).unwrap(), &b, Settings::default()).unwrap_err(),
    );
    assert_eq!(
        e,
        ProblemError::Dimension {
            what: "p_lb",
            expected: 1,
            got: 2
        }
    );
}

#[test]
fn initial_state_outside_its_bounds() {
    let e = problem_error(solver().solve(&[0.2, 1.5], &[]).unwrap_err());
    assert_eq!(
        e,
        ProblemError::InitialStateOutOfBounds {
            index: 1,
            value: 1.5,
            lower: -1.0,
            upper: 1.0
        }
    );
}

#[test]
fn autodiff_width_must_match_the_model() {
    let e = AutoDiff::<_, 5>::new(lq()).unwrap_err();
    assert_eq!(e, ProblemError::AdWidth { nz: 5, expected: 4 });
}

#[test]
fn empty_horizon_is_rejected() {
    let mut lq = lq();
    lq.n = 0;
    let b = Bounds::unbounded(&lq.dims());
    let e = problem_error(
        Solver::new(AutoDiff::<_, 4>::new(lq).unwrap(), &b, Settings::default()).unwrap_err(),
    );
    assert_eq!(e, ProblemError::EmptyHorizon);
}

#[test]
fn settings_out_of_range_name_the_field() {
    let lq = lq();
    let b = bounds(&lq);
    let bad = Settings {
        backtrack: 1.5,
        ..Settings::default()
    };
    let e = Solver::new(AutoDiff::<_, 4>::new(lq).unwrap(), &b, bad).unwrap_err();
    assert!(
        matches!(
            e,
            SolveError::Settings(SettingsError::OutOfRange {
                name: "backtrack",
                ..
            })
        ),
        "{e:?}"
    );
    let mut s = solver();
    let e = s
        .set_settings(Settings {
            linear_solver: dmpc_solver::LinearSolver::FaerSupernodal,
            ..Settings::default()
        })
        .unwrap_err();
    assert_eq!(
        e,
        SolveError::Settings(SettingsError::Immutable("linear_solver"))
    );
}

#[test]
fn bound_finiteness_cannot_change_after_set_up() {
    let mut s = solver();
    let lq = lq();
    let mut b = bounds(&lq);
    b.x_ub[4][0] = f64::INFINITY;
    let e = problem_error(s.set_bounds(&b).unwrap_err());
    assert_eq!(
        e,
        ProblemError::BoundPatternChanged {
            kind: VarKind::State,
            stage: 4,
            index: 0
        }
    );
    // Changing values is fine (a trust region on the goal).
    s.set_global_bounds(&[-0.1], &[0.1]).unwrap();
    let sol = s.solve(&[0.5, -0.5], &[]).unwrap();
    assert!(sol.p[0].abs() <= 0.1 + 1e-9);
}

/// A model whose dynamics blow up: the solve ends in a status, with the last iterate.
#[derive(Clone)]
struct Blowup;
impl OcpModel for Blowup {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: 3,
            nx: 1,
            nu: 1,
            nr: 1,
            ..Default::default()
        }
    }
    fn dynamics<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _th: &[f64],
        xn: &mut [T],
    ) {
        xn[0] = x[0] + u[0].ln();
    }
    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        _u: &[T],
        _p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        r[0] = x[0] - 3.0;
    }
}

#[test]
fn non_finite_model_values_end_in_numerical_failure() {
    let b = Bounds::unbounded(&Blowup.dims());
    let mut s = Solver::new(
        AutoDiff::<_, 2>::new(Blowup).unwrap(),
        &b,
        Settings::default(),
    )
    .unwrap();
    // The cold start has u = 0, where ln u = −∞.
    let sol = s.solve(&[0.0], &[]).unwrap();
    assert_eq!(sol.status, Status::NumericalFailure);
    assert_eq!(sol.x.len(), 4);
    // The point was never evaluated: no residual to report, and never a false 0.
    assert!(sol.kkt_residual.is_nan(), "{}", sol.kkt_residual);
    assert!(sol.stationarity.is_nan() && sol.primal_residual.is_nan());
}

#[test]
fn infeasible_problem_reports_infeasible() {
    // |u| ≤ 0.5 cannot bring x from 0 to x_N ≥ 0.9 within 1 s: x_N ≤ 0.5 · 1.0 = 0.5.
    let lq = Lq {
        a: vec![1.0],
        b: vec![0.1],
        ..Lq::random(&mut XorShift64(5), 10, 1, 1, 0)
    };
    let mut b = Bounds::unbounded(&lq.dims()).with_input_bounds(&[-0.5], &[0.5]);
    b.x_lb[10][0] = 0.9;
    let mut s = Solver::new(AutoDiff::<_, 2>::new(lq).unwrap(), &b, Settings::default()).unwrap();
    let sol = s.solve(&[0.0], &[]).unwrap();
    assert_eq!(sol.status, Status::Infeasible);
}
