use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use solver::{AutoDiff, Settings, Solver};
const PARAM: [f64; 3] = [0.4, -0.3, 1.18];
fn main() {
    let ocp = MultirotorOcp::default();
    let b = ocp.bounds();
    let mut rti = Solver::new(
        AutoDiff::<_, 14>::new(ocp.clone()).unwrap(),
        &b,
        Settings::default(),
    )
    .unwrap();
    let mut conv = Solver::new(
        AutoDiff::<_, 14>::new(ocp.clone()).unwrap(),
        &b,
        Settings::default(),
    )
    .unwrap();
    let plant = Multirotor::default();
    let mut x = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    for i in 0..100 {
        let verbose = std::env::var("V")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            == Some(i);
        let mut obs = |s: &solver::IterationStats| {
            if verbose {
                println!(
                    "  it {} kkt {:.2e} stat {:.2e} prim {:.2e} comp {:.2e} qp {} step {:.2e} |d| {:.2e}",
                    s.iteration,
                    s.kkt_residual,
                    s.stationarity,
                    s.primal_residual,
                    s.complementarity,
                    s.qp_iterations,
                    s.step,
                    s.step_norm
                )
            }
        };
        let sol = conv.solve_observed(&x, &PARAM, &mut obs).unwrap();
        println!(
            "{i} {:?} it {} qp {} kkt {:.1e} t {:?}",
            sol.status, sol.iterations, sol.qp_iterations, sol.kkt_residual, sol.solve_time
        );
        let u = rti.solve_rti(&x, &PARAM).unwrap().input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
}
