//! Where the time of a real-time iteration goes: the multirotor MPC (MODEL.md §5) in closed
//! loop for 100 steps, with the per-phase times of the observer averaged
//! (`cargo run --release -p dmpc-tests --example rti_profile -- 20`).

#![allow(clippy::unwrap_used)]

use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use solver::{AutoDiff, IterationStats, Settings, Solver};
const PARAM: [f64; 5] = [0.4, -0.3, 1.18, 0.0, 1.0];
fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(20);
    let ocp = MultirotorOcp {
        horizon: n,
        ..MultirotorOcp::default()
    };
    let b = ocp.bounds();
    let mut rti = Solver::new(
        AutoDiff::<_, 14>::new(ocp.clone()).unwrap(),
        &b,
        Settings::default(),
    )
    .unwrap();
    let plant = Multirotor::default();
    let mut x = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut tot = [0.0f64; 5];
    let steps = 100;
    for _ in 0..steps {
        let mut st = IterationStats::default();
        let mut obs = |s: &IterationStats| st = *s;
        let sol = rti.solve_rti_observed(&x, &PARAM, &mut obs).unwrap();
        tot[0] += sol.solve_time.as_secs_f64();
        tot[1] += st.time_eval.as_secs_f64();
        tot[2] += st.time_factor.as_secs_f64();
        tot[3] += st.time_solve.as_secs_f64();
        tot[4] += st.qp_iterations as f64;
        let u = sol.input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    let s = steps as f64;
    println!(
        "N={n}: total {:.0} µs eval {:.0} factor {:.0} solve {:.0} ipm iters {:.1}",
        tot[0] / s * 1e6,
        tot[1] / s * 1e6,
        tot[2] / s * 1e6,
        tot[3] / s * 1e6,
        tot[4] / s
    );
}
