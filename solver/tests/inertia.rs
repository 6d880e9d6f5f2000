//! Gauss-Newton with a general cost term whose exact Hessian is indefinite: only with
//! `Settings::gauss_newton_inertia_check` is the QP step a descent step.

#![allow(clippy::unwrap_used)]

use dmpc_solver::{AutoDiff, Bounds, HessianMode, OcpDims, OcpModel, Scalar, Settings, Solver};

/// `x⁺ = x + u`, `Σ_k w (x_k − p)² + u_k²`, and the double well `l(p) = −a p² + p⁴` in
/// the goal `p`: at `p = 0` its curvature `−2a` outweighs the residuals' `2 N w`.
#[derive(Debug, Clone)]
struct Well {
    a: f64,
}

const N: usize = 4;
const W: f64 = 0.1;

impl OcpModel for Well {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: N,
            nx: 1,
            nu: 1,
            np: 1,
            nr: 2,
            nr_terminal: 1,
            nr_global: 0,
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
        xn[0] = x[0] + u[0];
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        r[0] = (x[0] - p[0]) * (2.0 * W).sqrt();
        r[1] = u[0] * 2f64.sqrt();
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _th: &[f64], r: &mut [T]) {
        r[0] = (x[0] - p[0]) * (2.0 * W).sqrt();
    }

    fn global_cost<T: Scalar>(&self, p: &[T], _th: &[f64]) -> T {
        let q = p[0] * p[0];
        q * q - q * self.a
    }
}

fn solver(check: bool) -> Solver<AutoDiff<Well, 3>> {
    let m = Well { a: 2.0 };
    let b = Bounds::unbounded(&m.dims()).with_global_bounds(&[-3.0], &[3.0]);
    let s = Settings {
        hessian: HessianMode::GaussNewton,
        gauss_newton_inertia_check: check,
        max_iter: 200,
        ..Settings::default()
    };
    Solver::new(AutoDiff::new(m).unwrap(), &b, s).unwrap()
}

#[test]
fn the_inertia_check_makes_gauss_newton_descend_on_an_indefinite_cost() {
    // From x0 = 0.05 the cold start (p = 0) sits near the well's maximum. Minimising
    // over x and u for a fixed p leaves `l(p) + c(p)` with c ≥ 0 quadratic, whose minima
    // are near p = ±√(a/2) = ±1, not at p = 0.
    let x0 = [0.05];
    let mut checked = solver(true);
    let sol = checked.solve(&x0, &[]).unwrap().clone();
    assert!(sol.status.is_converged(), "{:?}", sol.status);
    let p = sol.p[0];
    assert!(p.abs() > 0.8 && p.abs() < 1.05, "p = {p}");
    // Stationarity in p: l'(p) + Σ_k 2W (p − x_k) = 0 (k = 0..N: every stage tracks p).
    let sum: f64 = (0..=N).map(|k| 2.0 * W * (p - sol.state(k)[0])).sum();
    let dl = 4.0 * p.powi(3) - 2.0 * 2.0 * p;
    assert!((dl + sum).abs() < 1e-6, "{}", dl + sum);
    // A minimum: the objective's curvature in p with x, u at their best for each p is
    // l''(p) + 2W N_eff > 0; l''(p) = 12p² − 2a alone is positive there.
    assert!(12.0 * p * p - 4.0 > 0.0);

    // Without the check the factorisation forces the pivots' signs at p ≈ 0 and the first
    // step does not go downhill toward a well.
    let mut unchecked = solver(false);
    let first = unchecked.solve_rti(&x0, &[]).unwrap().clone();
    let mut checked = solver(true);
    let first_checked = checked.solve_rti(&x0, &[]).unwrap().clone();
    let l = |p: f64| p.powi(4) - 2.0 * p * p;
    assert!(
        l(first_checked.p[0]) < l(0.0),
        "checked step: p = {}",
        first_checked.p[0]
    );
    // Unchecked, it climbs the well's wall to the bound (measured: p = 3, l = 63).
    assert!(
        l(first.p[0]) > l(0.0) + 1.0,
        "unchecked step: p = {}",
        first.p[0]
    );
}
