use dmpc::mpc::MultirotorOcp;
use solver::{AutoDiff, Settings, Solver};
use std::time::Instant;

fn main() {
    let ocp = MultirotorOcp::default();
    let bounds = ocp.bounds();
    let mut s = Solver::new(
        AutoDiff::<_, 14>::new(ocp).unwrap(),
        &bounds,
        Settings {
            linear_solver: if std::env::var("FAER").is_ok() {
                solver::LinearSolver::FaerSupernodal
            } else {
                solver::LinearSolver::Banded
            },
            ..Settings::default()
        },
    )
    .unwrap();
    let x0 = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
    let p = [0.4, -0.3, 1.18];
    s.prepare_qp(&x0, &p).unwrap();
    let t = Instant::now();
    for _ in 0..200 {
        s.prepare_qp(&x0, &p).unwrap();
    }
    println!("linearize {:?}", t.elapsed() / 200);
    let mut tf = std::time::Duration::ZERO;
    let mut ts = tf;
    let mut it = 0;
    let t = Instant::now();
    for _ in 0..200 {
        let i = s.solve_prepared_qp();
        tf += i.time_factor;
        ts += i.time_solve;
        it += i.iterations;
    }
    println!(
        "qp {:?} factor {:?} solve {:?} iters {}",
        t.elapsed() / 200,
        tf / 200,
        ts / 200,
        it / 5
    );
    let t = Instant::now();
    for _ in 0..200 {
        s.factorize_kkt().unwrap();
    }
    println!("factor {:?}", t.elapsed() / 200);
    let layout = solver::kkt::KktLayout::new(solver::OcpModel::dims(&MultirotorOcp::default()));
    let evals: Vec<_> = (0..22)
        .map(|s| {
            solver::StageEval::for_stage(
                &layout.dims,
                if s < 20 {
                    solver::Stage::Path(s)
                } else if s == 20 {
                    solver::Stage::Terminal
                } else {
                    solver::Stage::Global
                },
            )
        })
        .collect();
    let hc: Vec<Vec<f64>> = evals.iter().map(|e| e.hess.clone()).collect();
    let pat = solver::kkt::KktPattern::new(&layout, &hc, &evals, &vec![0.0; layout.n]);
    let b = solver::kkt::BandedLdlt::new(&pat, &layout.signs, 3, 1e-7, 1e-13);
    println!("n {} bandwidth {}", layout.n, b.bandwidth());
}
#[allow(dead_code)]
fn bw() {}
