//! Nonlinear OCPs: cold-start convergence to a KKT residual of 1e-8, and closed-loop
//! tracking in real-time-iteration mode.

#![allow(clippy::unwrap_used)]

use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use dmpc::mpc::multirotor::NZ as MR_NZ;
use dmpc_tests::{CART_POLE_UP, CartPole, UnicycleParking};
use solver::{AutoDiff, HessianMode, OcpModel, Settings, Solver, Status};

fn converge<M: OcpModel, const NZ: usize>(
    model: M,
    bounds: &solver::Bounds,
    settings: Settings,
    x0: &[f64],
    param: &[f64],
) -> solver::Solution {
    let mut solver = Solver::new(AutoDiff::<_, NZ>::new(model).unwrap(), bounds, settings).unwrap();
    solver.solve(x0, param).unwrap().clone()
}

#[test]
fn unicycle_parking_converges_from_cold_start() {
    let ocp = UnicycleParking::default();
    let bounds = ocp.bounds();
    // A large-residual problem with strongly curved dynamics: Gauss-Newton converges only
    // linearly here, the exact Hessian quadratically.
    {
        let hessian = HessianMode::Exact;
        let sol = converge::<_, 5>(
            ocp.clone(),
            &bounds,
            Settings::default().with_hessian(hessian),
            &[1.0, 0.6, 0.0],
            &[],
        );
        assert_eq!(sol.status, Status::Converged, "{hessian:?}: {sol:?}");
        assert!(sol.kkt_residual <= 1e-8);
        let xn = sol.state(ocp.horizon);
        assert!(
            xn.iter().all(|v| v.abs() < 0.05),
            "{hessian:?}: final pose {xn:?}"
        );
    }
}

#[test]
fn cart_pole_swings_up_from_cold_start() {
    let ocp = CartPole::default();
    let bounds = ocp.bounds();
    let settings = Settings::default()
        .with_hessian(HessianMode::Exact)
        .with_max_iter(300);
    let sol = converge::<_, 5>(ocp.clone(), &bounds, settings, &[0.0; 4], &[]);
    assert_eq!(sol.status, Status::Converged, "{sol:?}");
    assert!(sol.kkt_residual <= 1e-8);
    let xn = sol.state(ocp.horizon);
    assert!(
        (xn[1] - CART_POLE_UP[1]).abs() < 0.05,
        "pole not up: {xn:?}"
    );
    // The force limit is active somewhere during the swing.
    assert!(
        sol.u.iter().any(|u| (u.abs() - ocp.max_force).abs() < 1e-6),
        "{:?}",
        sol.u
    );
}

fn multirotor_start() -> [f64; 8] {
    [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0]
}

#[test]
fn multirotor_flies_to_a_goal_that_is_a_decision_variable() {
    let ocp = MultirotorOcp::default();
    let bounds = ocp.bounds();
    // The platform's goal and the coupling altitude z_d + h_d + 0.02.
    let param = [0.4, -0.3, 1.18, 0.0, 1.0];
    for hessian in [HessianMode::GaussNewton, HessianMode::Exact] {
        let sol = converge::<_, MR_NZ>(
            ocp.clone(),
            &bounds,
            Settings::default().with_hessian(hessian),
            &multirotor_start(),
            &param,
        );
        assert_eq!(sol.status, Status::Converged, "{hessian:?}: {sol:?}");
        assert!(sol.kkt_residual <= 1e-8);
        // The goal sits between the vehicle and the platform's goal, nearer the latter
        // (W_m = 1e4 against the tracking weights), and the trajectory heads for it.
        assert!(
            sol.p[0] > 0.25 && sol.p[0] < 0.4 && sol.p[1] < -0.2 && sol.p[1] > -0.3,
            "goal {:?}",
            sol.p
        );
        let xn = sol.state(ocp.horizon);
        assert!(
            xn[0] > 0.05 && xn[1] < -0.03,
            "trajectory does not head for the goal: {xn:?}"
        );
    }
}

/// Closed loop: the plant is the same model integrated at 1 ms with the input held.
fn closed_loop_multirotor(steps: usize) -> ([f64; 8], Vec<f64>) {
    let ocp = MultirotorOcp::default();
    let plant = Multirotor::default();
    let bounds = ocp.bounds();
    let param = [0.4, -0.3, 1.18, 0.0, 1.0];
    let mut solver = Solver::new(
        AutoDiff::<_, MR_NZ>::new(ocp.clone()).unwrap(),
        &bounds,
        Settings::default(),
    )
    .unwrap();
    let mut x = multirotor_start();
    let mut goal = Vec::new();
    for _ in 0..steps {
        let sol = solver.solve_rti(&x, &param).unwrap();
        let u = sol.input(0).to_vec();
        goal = sol.p.clone();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    (x, goal)
}

#[test]
fn multirotor_rti_tracks_in_closed_loop() {
    let (x, goal) = closed_loop_multirotor(200); // 4 s at 50 Hz
    let reference = converge::<_, MR_NZ>(
        MultirotorOcp::default(),
        &MultirotorOcp::default().bounds(),
        Settings::default(),
        &x,
        &[0.4, -0.3, 1.18, 0.0, 1.0],
    );
    for i in 0..3 {
        assert!(
            (x[i] - goal[i]).abs() < 0.01,
            "position {x:?} vs goal {goal:?}"
        );
        assert!(
            (goal[i] - reference.p[i]).abs() < 1e-3,
            "RTI goal {goal:?} vs converged {:?}",
            reference.p
        );
    }
    assert!(
        x[3..6].iter().all(|v| v.abs() < 0.02),
        "still moving: {x:?}"
    );
}

#[test]
fn unicycle_rti_tracks_in_closed_loop() {
    let ocp = UnicycleParking {
        target: [0.5, -0.5, 0.0],
        ..UnicycleParking::default()
    };
    let bounds = ocp.bounds();
    let mut solver = Solver::new(
        AutoDiff::<_, 5>::new(ocp.clone()).unwrap(),
        &bounds,
        Settings::default(),
    )
    .unwrap();
    let mut x = [-0.5, 0.5, 0.0];
    // Converge once (as an MPC would before starting), then RTI at 10 Hz for 8 s.
    solver.solve(&x, &[]).unwrap();
    for _ in 0..80 {
        let u = solver.solve_rti(&x, &[]).unwrap().input(0).to_vec();
        for _ in 0..100 {
            let mut xn = [0.0; 3];
            ocp.model.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    assert!(
        (x[0] - 0.5).abs() < 0.03 && (x[1] + 0.5).abs() < 0.03,
        "{x:?}"
    );
}

#[test]
fn cart_pole_rti_stabilises_upright_in_closed_loop() {
    let ocp = CartPole {
        horizon: 30,
        ..CartPole::default()
    };
    let bounds = ocp.bounds();
    let settings = Settings::default().with_hessian(HessianMode::GaussNewton);
    let mut solver = Solver::new(
        AutoDiff::<_, 5>::new(ocp.clone()).unwrap(),
        &bounds,
        settings,
    )
    .unwrap();
    // Start near upright with a push; RTI must catch the pole.
    let mut x = [0.0, std::f64::consts::PI - 0.3, 0.0, 0.5];
    solver.solve(&x, &[]).unwrap();
    for _ in 0..100 {
        let u = solver.solve_rti(&x, &[]).unwrap().input(0).to_vec();
        for _ in 0..50 {
            let mut xn = [0.0; 4];
            solver::discretize::rk4_step(&x, 1e-3, |x, xd| ocp.xdot(x, &u, xd), &mut xn);
            x = xn;
        }
    }
    assert!(
        (x[1] - std::f64::consts::PI).abs() < 0.02 && x[0].abs() < 0.05,
        "{x:?}"
    );
}
