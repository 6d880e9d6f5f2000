use dmpc_tests::{CartPole, UnicycleParking};
use solver::{AutoDiff, HessianMode, IterationStats, Settings, Solver};

fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let mut obs = |s: &IterationStats| {
        println!(
            "it {:3} obj {:.6e} kkt {:.2e} stat {:.2e} prim {:.2e} comp {:.2e} qp_it {:2} mu {:.1e} step {:.2e} |d| {:.2e} nu {:.1e} shift {:.1e} dyn {}",
            s.iteration,
            s.objective,
            s.kkt_residual,
            s.stationarity,
            s.primal_residual,
            s.complementarity,
            s.qp_iterations,
            s.qp_mu,
            s.step,
            s.step_norm,
            s.merit_penalty,
            s.inertia_shift,
            s.dynamic_reg_count
        )
    };
    if which == "mr" {
        let ocp = dmpc::mpc::MultirotorOcp::default();
        let ls = if std::env::var("FAER").is_ok() {
            solver::LinearSolver::FaerSupernodal
        } else {
            solver::LinearSolver::Banded
        };
        let mut s = Solver::new(
            AutoDiff::<_, 14>::new(ocp.clone()).unwrap(),
            &ocp.bounds(),
            Settings {
                linear_solver: ls,
                ..Settings::default()
            },
        )
        .unwrap();
        let sol = s
            .solve_observed(
                &[0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0],
                &[0.4, -0.3, 1.18],
                &mut obs,
            )
            .unwrap();
        println!("{:?} {} {:?}", sol.status, sol.kkt_residual, sol.p);
    } else if which == "plat" || which == "plate" {
        let ocp = dmpc::mpc::PlatformOcp::default();
        let h = if which == "plate" {
            HessianMode::Exact
        } else {
            HessianMode::GaussNewton
        };
        let mut s = Solver::new(
            AutoDiff::<_, 7>::new(ocp.clone()).unwrap(),
            &ocp.bounds(),
            Settings::default().with_hessian(h),
        )
        .unwrap();
        let sol = s
            .solve_observed(&[1.0, 1.0, 0.0], &[0.0, 0.0], &mut obs)
            .unwrap();
        println!("{:?} {} {:?}", sol.status, sol.kkt_residual, sol.p);
    } else if which == "cart" {
        let ocp = CartPole::default();
        let settings = Settings::default()
            .with_hessian(HessianMode::Exact)
            .with_max_iter(300);
        let mut s = Solver::new(
            AutoDiff::<_, 5>::new(ocp.clone()).unwrap(),
            &ocp.bounds(),
            settings,
        )
        .unwrap();
        let sol = s.solve_observed(&[0.0; 4], &[], &mut obs).unwrap();
        println!("{:?} {}", sol.status, sol.kkt_residual);
    } else {
        let ocp = UnicycleParking::default();
        let mut s = Solver::new(
            AutoDiff::<_, 5>::new(ocp.clone()).unwrap(),
            &ocp.bounds(),
            Settings::default()
                .with_max_iter(40)
                .with_hessian(HessianMode::Exact),
        )
        .unwrap();
        let sol = s.solve_observed(&[1.0, 0.6, 0.0], &[], &mut obs).unwrap();
        println!("{:?} {}", sol.status, sol.kkt_residual);
    }
}
