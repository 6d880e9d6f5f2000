//! Derivatives of every model against central finite differences, through the one checker
//! in `solver::fd`; and the checker itself catches a wrong hand-written derivative.

#![allow(clippy::unwrap_used)]

use dmpc::mpc::{MultirotorOcp, PlatformOcp};
use dmpc_tests::{CartPole, UnicycleParking};
use solver::fd::check_stage;
use solver::functions::{HessianRequest, StageEval};
use solver::standard::{HangingChain, PendulumOnCart};
use solver::{AutoDiff, EvalError, OcpDims, OcpFunctions, OcpModel, Stage};
use test_support::Lcg64;

fn check_all<F: OcpFunctions>(mut funcs: F, name: &str, param: &[f64], z_range: f64) {
    let dims = funcs.dims();
    let mut rng = Lcg64(99);
    for stage in [
        Stage::Path(0),
        Stage::Path(dims.horizon / 2),
        Stage::Terminal,
        Stage::Global,
    ] {
        for _ in 0..3 {
            let z = rng.vec(dims.nz(), -z_range, z_range);
            let lambda = rng.vec(dims.nx, -5.0, 5.0);
            let ng = match stage {
                Stage::Path(_) => dims.ng,
                Stage::Terminal => dims.ng_terminal,
                Stage::Global => 0,
            };
            let nu = rng.vec(ng, 0.0, 3.0);
            let report = check_stage(&mut funcs, stage, &z, param, &lambda, &nu).unwrap();
            let mut e = StageEval::for_stage(&dims, stage);
            let req = HessianRequest {
                mode: solver::HessianMode::Exact,
                lambda: &lambda,
                nu: &nu,
            };
            funcs.derivatives(stage, &z, param, req, &mut e).unwrap();
            let scale = 1.0
                + e.hess
                    .iter()
                    .chain(&e.jac_f)
                    .chain(&e.grad)
                    .fold(0.0_f64, |m, v| m.max(v.abs()));
            assert!(
                report.max() <= 1e-6 * scale,
                "{name} {stage:?}: {report:?} (scale {scale})"
            );
        }
    }
}

#[test]
fn multirotor_ocp_derivatives_match_finite_differences() {
    let ocp = MultirotorOcp::default();
    check_all(
        AutoDiff::<_, { dmpc::mpc::multirotor::NZ }>::new(ocp).unwrap(),
        "multirotor",
        &[0.4, -0.3, 1.18, 0.0, 1.0],
        0.5,
    );
}

#[test]
fn multirotor_tilt_term_derivatives_match_finite_differences() {
    // c_tilt = 3 on h(g_z − z_d): z_d = −0.8 keeps e on the upper branch, z_d = 0.7 on
    // the lower one (the checker must not straddle the switch at e = 0.16).
    for deck in [-0.8, 0.7] {
        check_all(
            AutoDiff::<_, { dmpc::mpc::multirotor::NZ }>::new(MultirotorOcp::default()).unwrap(),
            "multirotor with tilt",
            &[0.4, -0.3, 1.18, 3.0, deck],
            0.5,
        );
    }
}

#[test]
fn platform_map_term_derivatives_match_finite_differences() {
    use std::rc::Rc;
    let ocp = PlatformOcp {
        map: Some(Rc::new(dmpc::tilt::WaveModel::harsh())),
        lambda_w: 5.1e3,
        ..PlatformOcp::default()
    };
    check_all(
        AutoDiff::<_, { dmpc::mpc::platform::NZ }>::new(ocp).unwrap(),
        "platform with the harsh map",
        &[0.2, 0.1],
        1.5,
    );
}

#[test]
fn platform_ocp_derivatives_match_finite_differences() {
    let ocp = PlatformOcp::default();
    check_all(
        AutoDiff::<_, { dmpc::mpc::platform::NZ }>::new(ocp).unwrap(),
        "platform",
        &[0.2, 0.1],
        1.5,
    );
}

#[test]
fn cart_pole_derivatives_match_finite_differences() {
    check_all(
        AutoDiff::<_, 5>::new(CartPole::default()).unwrap(),
        "cart-pole",
        &[],
        3.0,
    );
}

/// The standard problems of `solver::standard`: a chain of four masses (27 states, two RK4
/// steps per interval) and the pendulum on a cart.
#[test]
fn standard_problem_derivatives_match_finite_differences() {
    let mut q = [1.0; 21];
    q[9..12].fill(4.0);
    let chain = HangingChain::<21> {
        horizon: 6,
        dt_secs: 0.2,
        rk4_steps: 2,
        mass_kg: 0.033,
        spring_constant: 1.0,
        rest_length_m: 0.033,
        gravity: 9.81,
        wall_y_m: -0.05,
        max_input: 1.0,
        x_ref: [0.1; 21],
        q,
        r: [0.01; 3],
    };
    check_all(AutoDiff::<_, 24>::new(chain).unwrap(), "chain", &[], 1.0);
    let pendulum = PendulumOnCart {
        horizon: 6,
        dt_secs: 0.05,
        rk4_steps: 1,
        cart_mass_kg: 1.0,
        pole_mass_kg: 0.1,
        length_m: 0.8,
        gravity: 9.81,
        max_force_n: 80.0,
        x_ref: [0.0; 4],
        q: [1e3, 1e3, 1e-2, 1e-2],
        r: [1e-2],
    };
    check_all(
        AutoDiff::<_, 5>::new(pendulum).unwrap(),
        "pendulum",
        &[],
        3.0,
    );
}

#[test]
fn unicycle_parking_derivatives_match_finite_differences() {
    check_all(
        AutoDiff::<_, 5>::new(UnicycleParking::default()).unwrap(),
        "parking",
        &[],
        2.0,
    );
}

/// Hand-written derivatives of `x⁺ = x + h u cos x`, cost `½(x² + u²)`, behind the same
/// trait as [`AutoDiff`]; `wrong` flips a sign in the Hessian.
struct HandWritten {
    wrong: bool,
}

const H: f64 = 0.1;

impl OcpFunctions for HandWritten {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: 4,
            nx: 1,
            nu: 1,
            ..Default::default()
        }
    }
    fn values(
        &mut self,
        stage: Stage,
        z: &[f64],
        _p: &[f64],
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        let (x, u) = (z[0], z[1]);
        out.cost = 0.0;
        if let Stage::Path(_) = stage {
            out.f[0] = x + H * u * x.cos();
            out.cost = 0.5 * (x * x + u * u);
        }
        Ok(())
    }
    fn derivatives(
        &mut self,
        stage: Stage,
        z: &[f64],
        p: &[f64],
        req: HessianRequest<'_>,
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        self.values(stage, z, p, out)?;
        out.grad.fill(0.0);
        out.hess.fill(0.0);
        if let Stage::Path(_) = stage {
            let (x, u) = (z[0], z[1]);
            out.jac_f[0] = 1.0 - H * u * x.sin();
            out.jac_f[1] = H * x.cos();
            out.grad[0] = x;
            out.grad[1] = u;
            let l = req.lambda[0];
            let sign = if self.wrong { -1.0 } else { 1.0 };
            out.hess[0] = 1.0 - l * H * u * x.cos();
            out.hess[1] = sign * -l * H * x.sin();
            out.hess[2] = sign * -l * H * x.sin();
            out.hess[3] = 1.0;
        }
        Ok(())
    }
}

#[test]
fn hand_written_derivatives_are_checked_and_a_wrong_one_is_caught() {
    let z = [0.7, -1.3];
    let good = check_stage(
        &mut HandWritten { wrong: false },
        Stage::Path(0),
        &z,
        &[],
        &[2.0],
        &[],
    )
    .unwrap();
    assert!(good.max() < 1e-8, "{good:?}");
    let bad = check_stage(
        &mut HandWritten { wrong: true },
        Stage::Path(0),
        &z,
        &[],
        &[2.0],
        &[],
    )
    .unwrap();
    assert!(
        bad.hess > 0.1,
        "the checker missed a wrong Hessian: {bad:?}"
    );
    let _ = <CartPole as OcpModel>::dims;
}
