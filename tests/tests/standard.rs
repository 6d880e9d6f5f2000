//! Standard problems (instance format version 2): the committed hanging-chain and
//! pendulum instances solve to IPOPT's objective (`benches/peer/ipopt-results-standard.json`,
//! CasADi + IPOPT on a model written again from the format's documentation), the chain's
//! reference written by the Python generator is a rest state of our model, and bad files
//! get errors naming the field.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use dmpc::config::SolveMode;
use dmpc::instance::{AnyInstance, AnySolver, StandardInstance, StandardProblem};
use solver::Status;
use solver::standard::HangingChain;

fn peer_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../benches/peer")
}

fn standard_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(peer_dir().join("standard"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
}

fn chain_file(masses: usize, horizon: usize) -> String {
    std::fs::read_to_string(
        peer_dir()
            .join("standard")
            .join(format!("chain-m{masses}-n{horizon}.json")),
    )
    .unwrap()
}

#[test]
fn committed_standard_instances_converge_to_ipopts_objective() {
    let text = std::fs::read_to_string(peer_dir().join("ipopt-results-standard.json")).unwrap();
    let ipopt: serde_json::Value = serde_json::from_str(&text).unwrap();
    let files = standard_files();
    let (mut chains, mut pendulums) = (0, 0);
    let mut worst: f64 = 0.0;
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let inst = AnyInstance::load(f).unwrap();
        let AnyInstance::Standard(s) = &inst else {
            panic!("{name} is not a standard problem");
        };
        match s.problem {
            StandardProblem::HangingChain(_) => chains += 1,
            StandardProblem::PendulumOnCart(_) => pendulums += 1,
        }
        let reference = &ipopt["instances"][&name];
        assert_eq!(reference["success"].as_bool(), Some(true), "{name}");
        assert_eq!(
            reference["n_variables"].as_u64(),
            Some(inst.n_variables() as u64),
            "{name}"
        );
        let mut solver = AnySolver::new(&inst, AnySolver::default_settings(&inst)).unwrap();
        let sol = solver.solve(SolveMode::Converged).unwrap().clone();
        assert_eq!(sol.status, Status::Converged, "{name}");
        let j = solver.objective_at(&sol.x, &sol.u, &sol.p);
        let j_ipopt = reference["objective"].as_f64().unwrap();
        let rel = (j - j_ipopt).abs() / j_ipopt.abs();
        assert!(rel < 1e-6, "{name}: J = {j} against IPOPT's {j_ipopt}");
        worst = worst.max(rel);
        // The RTI step is one SQP iteration from the same cold start.
        let rti = solver.solve(SolveMode::Rti).unwrap();
        assert_eq!(rti.iterations, 1, "{name}");
    }
    assert_eq!((chains, pendulums), (8, 4), "{files:?}");
    eprintln!("worst relative objective difference from IPOPT: {worst:.1e}");
}

/// The generator found the chain's rest state with its own (numpy) model; in ours, at that
/// state with the end held still, every velocity and acceleration is zero.
#[test]
fn the_chains_reference_is_a_rest_state_of_our_model() {
    let inst = StandardInstance::from_json(&chain_file(4, 20)).unwrap();
    let StandardProblem::HangingChain(c) = &inst.problem else {
        panic!("not a chain");
    };
    let model = HangingChain::<21> {
        horizon: inst.horizon,
        dt_secs: inst.dt_secs,
        rk4_steps: inst.rk4_steps,
        mass_kg: c.mass_kg,
        spring_constant: c.spring_constant,
        rest_length_m: c.rest_length_m,
        gravity: c.gravity,
        wall_y_m: c.wall_y_m,
        max_input: c.max_input,
        x_ref: c.x_ref.clone().try_into().unwrap(),
        q: c.q.clone().try_into().unwrap(),
        r: c.r.clone().try_into().unwrap(),
    };
    let mut xd = [1.0; 21];
    model.xdot(&model.x_ref, &[0.0; 3], &mut xd);
    let worst = xd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-9, "{xd:?}");
    // and the end is held where acados's example holds it: (6 L M, 0, 0).
    assert!((c.x_ref[9] - 6.0 * c.rest_length_m * 4.0).abs() < 1e-12);
}

/// A change to a good file.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

fn error_of(v: &serde_json::Value) -> String {
    AnyInstance::from_json(&v.to_string())
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_standard_files_get_errors_naming_the_field() {
    let good: serde_json::Value = serde_json::from_str(&chain_file(3, 20)).unwrap();
    assert!(AnyInstance::from_json(&good.to_string()).is_ok());
    let cases: Vec<(Edit, &[&str])> = vec![
        (Box::new(|v| v["version"] = 1.into()), &["`version`", "2"]),
        (
            Box::new(|v| v["problem"]["masses"] = 7.into()),
            &["problem.masses", "3..=6"],
        ),
        (
            Box::new(|v| v["problem"]["masses"] = 4.into()),
            &["problem.x_ref", "21"],
        ),
        (
            Box::new(|v| v["problem"]["q"][2] = (-1.0).into()),
            &["problem.q[2]"],
        ),
        (
            Box::new(|v| v["problem"]["r"] = serde_json::json!([0.01])),
            &["problem.r"],
        ),
        (
            Box::new(|v| v["problem"]["mass_kg"] = 0.0.into()),
            &["problem.mass_kg"],
        ),
        (
            Box::new(|v| v["problem"]["type"] = "double-pendulum".into()),
            &["problem", "double-pendulum"],
        ),
        (
            Box::new(|v| v["problem"]["x_ref"][0] = serde_json::Value::Null),
            &["problem"],
        ),
        (Box::new(|v| v["rk4_steps"] = 0.into()), &["rk4_steps"]),
        (Box::new(|v| v["rk4_steps"] = 1000.into()), &["rk4_steps"]),
        (Box::new(|v| v["horizon"] = 100_000.into()), &["horizon"]),
        (Box::new(|v| v["dt_secs"] = (-0.2).into()), &["dt_secs"]),
        (
            Box::new(|v| v["x0"] = serde_json::json!([0.0, 1.0])),
            &["x0", "15"],
        ),
        (Box::new(|v| v["agent"] = "multirotor".into()), &["agent"]),
        (
            Box::new(|v| v["initial_guess"] = serde_json::json!({"states": [[0.0]], "inputs": []})),
            &["initial_guess.states", "21"],
        ),
    ];
    for (edit, needles) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let e = error_of(&v);
        for n in needles {
            assert!(e.contains(n), "{e:?} should name {n:?}");
        }
    }
    // x0 behind the wall: refused when the solver is built, naming the entry.
    let mut v = good;
    v["x0"][4] = (-0.2).into();
    let inst = AnyInstance::from_json(&v.to_string()).unwrap();
    let e = AnySolver::new(&inst, AnySolver::default_settings(&inst))
        .unwrap_err()
        .to_string();
    assert!(e.contains("x0[4]") && e.contains("wall"), "{e}");
}
