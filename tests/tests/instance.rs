//! OCP instance files (MODEL.md §10): the committed peer instances solve to IPOPT's objective,
//! an instance captured from a trial is the OCP the agent solved (export → file → rebuild
//! → the same solution), and bad files get errors naming the field.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use dmpc::agent::CommandSource;
use dmpc::channel::AgentKind;
use dmpc::config::SolveMode;
use dmpc::instance::{InstanceSolver, MapSpec, OcpInstance};
use dmpc::sim::TrialObserver;
use dmpc::{MapChoice, Strategy, TrialConfig, run_trial};
use solver::Status;

fn peer_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../benches/peer")
}

fn instance_files() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(peer_dir().join("instances"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    files
}

#[test]
fn committed_instances_converge_to_ipopts_objective() {
    let text = std::fs::read_to_string(peer_dir().join("ipopt-results.json")).unwrap();
    let ipopt: serde_json::Value = serde_json::from_str(&text).unwrap();
    let files = instance_files();
    let (mut n_mr, mut n_pf) = (0, 0);
    let (mut descent, mut approach, mut gp, mut oracle) = (0, 0, 0, 0);
    let mut worst: f64 = 0.0;
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let inst = OcpInstance::load(f).unwrap();
        match inst.agent {
            AgentKind::Multirotor => n_mr += 1,
            AgentKind::Platform => n_pf += 1,
        }
        match inst.source.as_ref().and_then(|s| s.phase.as_deref()) {
            Some("descent") => descent += 1,
            _ => approach += 1,
        }
        match &inst.map {
            Some(MapSpec::Gp { .. }) => gp += 1,
            Some(MapSpec::Oracle { .. }) => oracle += 1,
            None => {}
        }
        let reference = &ipopt["instances"][&name];
        assert_eq!(
            reference["success"].as_bool(),
            Some(true),
            "{name}: IPOPT did not solve it"
        );
        assert_eq!(
            reference["n_variables"].as_u64(),
            Some(inst.n_variables() as u64),
            "{name}: variable count"
        );
        let j_ipopt = reference["objective"].as_f64().unwrap();
        let mut s = InstanceSolver::new(&inst, InstanceSolver::default_settings(&inst)).unwrap();
        let sol = s.solve(SolveMode::Converged).unwrap().clone();
        assert_eq!(sol.status, Status::Converged, "{name}: {:?}", sol.status);
        assert!(sol.kkt_residual <= 1e-8, "{name}: KKT {}", sol.kkt_residual);
        let j = s.objective_at(&sol.x, &sol.u, &sol.p);
        // The solver's own objective is the OCP's at its solution.
        assert!(
            (j - sol.objective).abs() <= 1e-12 * j.abs().max(1.0),
            "{name}"
        );
        let rel = (j - j_ipopt).abs() / j_ipopt.abs().max(1e-12);
        worst = worst.max(rel);
        assert!(
            rel <= 1e-6,
            "{name}: ours {j:.12e}, IPOPT {j_ipopt:.12e} (relative {rel:.2e})"
        );
        // The same goal too.
        let g_ipopt: Vec<f64> = reference["goal"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (a, b) in sol.p.iter().zip(&g_ipopt) {
            assert!(
                (a - b).abs() < 1e-4,
                "{name}: goal {:?} vs {g_ipopt:?}",
                sol.p
            );
        }
    }
    assert!(
        n_mr >= 10 && n_pf >= 10,
        "{n_mr} multirotor, {n_pf} platform"
    );
    assert!(
        descent >= 4 && approach >= 4,
        "{descent} descent, {approach} approach"
    );
    assert!(gp >= 4 && oracle >= 4, "{gp} GP, {oracle} oracle");
    eprintln!("worst relative objective difference {worst:.2e}");
}

/// Captures one solve per agent at a given time, and the trial's own prediction of it.
#[derive(Default)]
struct Capture {
    at: f64,
    instances: Vec<OcpInstance>,
    asked: [bool; 2],
    multirotor_plan: Option<Vec<[f64; 3]>>,
    platform_plan: Option<Vec<[f64; 2]>>,
    pending: [bool; 2],
}

impl TrialObserver for Capture {
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        let i = usize::from(agent == AgentKind::Platform);
        if !self.asked[i] && t_secs >= self.at {
            self.asked[i] = true;
            self.pending[i] = true;
            return true;
        }
        false
    }
    fn instance(&mut self, instance: OcpInstance) {
        self.instances.push(instance);
    }
    fn multirotor_solve(&mut self, _t: f64, p: &[[f64; 3]], _us: f64, src: CommandSource) {
        if std::mem::take(&mut self.pending[0]) {
            assert_eq!(src, CommandSource::Solver);
            self.multirotor_plan = Some(p.to_vec());
        }
    }
    fn platform_solve(&mut self, _t: f64, p: &[[f64; 2]], _us: f64, src: CommandSource) {
        if std::mem::take(&mut self.pending[1]) {
            assert_eq!(src, CommandSource::Solver);
            self.platform_plan = Some(p.to_vec());
        }
    }
}

fn captured(mode: SolveMode, at: f64) -> Capture {
    let mut config = TrialConfig {
        strategy: Strategy::Proposed,
        time_limit_secs: at + 0.3,
        ..TrialConfig::default()
    };
    config.multirotor.mpc.mode = mode;
    config.platform.mpc.mode = mode;
    config.multirotor.mpc.tol = 1e-8;
    config.platform.mpc.tol = 1e-8;
    let mut cap = Capture {
        at,
        ..Capture::default()
    };
    run_trial(&config, &MapChoice::Oracle, &mut cap).unwrap();
    assert_eq!(cap.instances.len(), 2);
    cap
}

fn round_trip(inst: &OcpInstance) -> OcpInstance {
    let text = inst.to_json().unwrap();
    let back = OcpInstance::from_json(&text).unwrap();
    assert_eq!(&back, inst, "JSON round trip");
    back
}

#[test]
fn an_exported_rti_step_is_the_step_the_multirotor_took() {
    // Gauss-Newton: the QP does not depend on the multipliers, so the instance's RTI step
    // from its primal initial guess is the agent's step in the trial, up to the QP's
    // accuracy: the two interior points start from different multipliers (the file holds
    // none, the agent warm-starts from its own) and stop at the relative tolerance
    // `rti_qp_tol` = 1e-5, which leaves differences of order 1e-5 m (a wrong model or
    // guess shows as millimetres or more).
    let cap = captured(SolveMode::Rti, 1.0);
    let inst = cap
        .instances
        .iter()
        .find(|i| i.agent == AgentKind::Multirotor)
        .unwrap();
    assert!(
        inst.t0_secs >= 1.0 && inst.t0_secs < 1.03,
        "{}",
        inst.t0_secs
    );
    let inst = round_trip(inst);
    let mut s = InstanceSolver::new(&inst, InstanceSolver::default_settings(&inst)).unwrap();
    let sol = s.solve(SolveMode::Rti).unwrap();
    let plan = cap.multirotor_plan.unwrap();
    assert_eq!(plan.len(), inst.horizon + 1);
    let mut err: f64 = 0.0;
    for (k, p) in plan.iter().enumerate() {
        for i in 0..3 {
            err = err.max((sol.state(k)[i] - p[i]).abs());
        }
    }
    assert!(
        err < 1e-4,
        "RTI step differs from the trial's by {err:.2e} m"
    );
}

#[test]
fn an_exported_converged_solve_is_the_solve_of_the_trial() {
    let cap = captured(SolveMode::Converged, 0.8);
    for inst in &cap.instances {
        let inst = round_trip(inst);
        let mut s = InstanceSolver::new(&inst, InstanceSolver::default_settings(&inst)).unwrap();
        let sol = s.solve(SolveMode::Converged).unwrap().clone();
        assert_eq!(sol.status, Status::Converged);
        let err = match inst.agent {
            AgentKind::Multirotor => {
                let plan = cap.multirotor_plan.clone().unwrap();
                plan.iter()
                    .enumerate()
                    .flat_map(|(k, p)| (0..3).map(move |i| (k, i, p[i])))
                    .map(|(k, i, v)| (sol.state(k)[i] - v).abs())
                    .fold(0.0, f64::max)
            }
            AgentKind::Platform => {
                let plan = cap.platform_plan.clone().unwrap();
                plan.iter()
                    .enumerate()
                    .flat_map(|(k, p)| (0..2).map(move |i| (k, i, p[i])))
                    .map(|(k, i, v)| (sol.state(k)[i] - v).abs())
                    .fold(0.0, f64::max)
            }
        };
        assert!(
            err < 1e-5,
            "{:?}: {err:.2e} m from the trial's solve",
            inst.agent
        );
        // Rebuilding twice gives bit-identical solutions.
        let mut s2 = InstanceSolver::new(&inst, InstanceSolver::default_settings(&inst)).unwrap();
        let sol2 = s2.solve(SolveMode::Converged).unwrap();
        assert_eq!(sol2.x, sol.x);
        assert_eq!(sol2.p, sol.p);
    }
}

fn a_good_file() -> String {
    let cap = captured(SolveMode::Rti, 0.2);
    cap.instances
        .iter()
        .find(|i| i.agent == AgentKind::Multirotor)
        .unwrap()
        .to_json()
        .unwrap()
}

fn error_of(v: &serde_json::Value) -> String {
    OcpInstance::from_json(&v.to_string())
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_instance_files_get_errors_naming_the_field() {
    let good: serde_json::Value = serde_json::from_str(&a_good_file()).unwrap();
    assert!(OcpInstance::from_json(&good.to_string()).is_ok());

    // Version 2 added the standard problems and changed nothing for agent files.
    let mut v = good.clone();
    v["version"] = 2.into();
    assert!(OcpInstance::from_json(&v.to_string()).is_ok());
    for version in [0, 3] {
        v["version"] = version.into();
        let e = error_of(&v);
        assert!(e.contains("`version`") && e.contains("unsupported"), "{e}");
    }

    let mut v = good.clone();
    v["format"] = "something-else".into();
    assert!(error_of(&v).contains("`format`"));

    let mut v = good.clone();
    v["multirotor"]["weights"]
        .as_object_mut()
        .unwrap()
        .remove("r");
    let e = error_of(&v);
    assert!(
        e.contains("multirotor.weights") && e.contains("missing field `r`"),
        "{e}"
    );

    let mut v = good.clone();
    v.as_object_mut().unwrap().remove("x0");
    assert!(error_of(&v).contains("`x0`"));

    // NaN has no JSON spelling: serde_json writes it as null, which is refused by path.
    let mut v = good.clone();
    v["multirotor"]["weights"]["q"][3] = serde_json::Value::Null;
    let e = error_of(&v);
    assert!(e.contains("multirotor.weights.q[3]"), "{e}");
    let text = good
        .to_string()
        .replacen("\"t0_secs\":", "\"t0_secs\": NaN, \"x\":", 1);
    assert!(OcpInstance::from_json(&text).is_err());

    let mut v = good.clone();
    v["multirotor"]["goal_lb"][1] = 2.0.into();
    v["multirotor"]["goal_ub"][1] = 1.0.into();
    let e = error_of(&v);
    assert!(
        e.contains("multirotor.goal_lb[1]") && e.contains("above upper bound"),
        "{e}"
    );

    let mut v = good.clone();
    v["multirotor"]["model"]["thrust_range"] = serde_json::json!([17.0, 2.0]);
    assert!(error_of(&v).contains("multirotor.model.thrust_range"));

    let mut v = good.clone();
    v["initial_guess"]["states"][4] = serde_json::json!([0.0, 1.0]);
    let e = error_of(&v);
    assert!(e.contains("initial_guess.states[4]"), "{e}");

    let mut v = good.clone();
    v["multirotor"]["weights"]["q"][0] = (-1.0).into();
    assert!(error_of(&v).contains("multirotor.weights.q[0]"));

    let mut v = good.clone();
    v["agent"] = "platform".into();
    assert!(error_of(&v).contains("`platform`"));

    let mut v = good.clone();
    v["surprise"] = 1.into();
    assert!(error_of(&v).contains("surprise"));

    // Outside the state box the model implies (|θ| ≤ 0.5 rad): refused when building.
    let mut v = good.clone();
    v["x0"][7] = 0.7.into();
    let inst = OcpInstance::from_json(&v.to_string()).unwrap();
    let e = inst.build().unwrap_err().to_string();
    assert!(e.contains("x0[7]") && e.contains("outside"), "{e}");

    let mut v = good;
    v["dt_secs"] = 0.0.into();
    assert!(error_of(&v).contains("`dt_secs`"));
}

#[test]
fn instance_files_take_the_configurations_limits() {
    // An instance file and a configuration are read with the same limits on their counts
    // (`dmpc::config::check_count`): the same values are refused with the same reason.
    let cap = captured(SolveMode::Rti, 0.2);
    let platform = cap
        .instances
        .iter()
        .find(|i| i.agent == AgentKind::Platform)
        .unwrap()
        .to_json()
        .unwrap();
    let good: serde_json::Value = serde_json::from_str(&platform).unwrap();
    let config_error = |toml: &str| TrialConfig::from_toml(toml).unwrap_err().to_string();
    for n_w in [0u64, 1001, 100_000_000] {
        let mut v = good.clone();
        v["platform"]["n_w"] = n_w.into();
        let e = error_of(&v);
        let reason = format!("must be in 1..=1000, got {n_w}");
        assert!(e.contains("platform.n_w") && e.contains(&reason), "{e}");
        let c = config_error(&format!("[platform]\nn_w = {n_w}\n"));
        assert!(c.contains("platform.n_w") && c.contains(&reason), "{c}");
    }
    for n_w in [1u64, 1000] {
        let mut v = good.clone();
        v["platform"]["n_w"] = n_w.into();
        assert!(
            OcpInstance::from_json(&v.to_string()).is_ok(),
            "n_w = {n_w}"
        );
    }
    // The horizon: 2..=500 in both.
    for horizon in [1u64, 501] {
        let mut v = good.clone();
        v["horizon"] = horizon.into();
        let e = error_of(&v);
        let reason = format!("must be in 2..=500, got {horizon}");
        assert!(e.contains("`horizon`") && e.contains(&reason), "{e}");
        let c = config_error(&format!("[platform.mpc]\nhorizon = {horizon}\n"));
        assert!(
            c.contains("platform.mpc.horizon") && c.contains(&reason),
            "{c}"
        );
    }
}

/// The hybrid Hessian (Gauss-Newton until it contracts by less than 0.25 a step,
/// then exact) reaches the same optimum as Gauss-Newton on the approach, where Gauss-Newton
/// converges slowly, in far fewer SQP iterations; on a descent instance, where
/// Gauss-Newton is quick, it stays Gauss-Newton and takes the same iterations.
#[test]
fn the_hybrid_hessian_cuts_the_slow_gauss_newton_solves() {
    use solver::HessianMode;
    let solve = |file: &str, hessian: HessianMode| {
        let inst = OcpInstance::load(peer_dir().join("instances").join(file)).unwrap();
        let settings = solver::Settings {
            hessian,
            ..InstanceSolver::default_settings(&inst)
        };
        let mut s = InstanceSolver::new(&inst, settings).unwrap();
        let sol = s.solve(SolveMode::Converged).unwrap().clone();
        assert_eq!(sol.status, Status::Converged, "{file} {hessian:?}");
        (s.objective_at(&sol.x, &sol.u, &sol.p), sol.iterations)
    };
    let approach = "multirotor-proposed-s0-t00.50.json";
    let (j_gn, it_gn) = solve(approach, HessianMode::GaussNewton);
    let (j_hy, it_hy) = solve(approach, HessianMode::Hybrid);
    let (j_ex, it_ex) = solve(approach, HessianMode::Exact);
    assert!(it_gn >= 10, "Gauss-Newton took {it_gn}");
    assert!(
        it_hy <= it_gn / 2 && it_hy > it_ex,
        "{it_gn} {it_hy} {it_ex}"
    );
    for j in [j_hy, j_ex] {
        assert!((j - j_gn).abs() <= 1e-9 * j_gn.abs(), "{j} {j_gn}");
    }
    let descent = "multirotor-proposed-s0-t03.20.json";
    let (j_gn, it_gn) = solve(descent, HessianMode::GaussNewton);
    let (j_hy, it_hy) = solve(descent, HessianMode::Hybrid);
    assert_eq!(it_hy, it_gn);
    assert!((j_hy - j_gn).abs() <= 1e-12 * j_gn.abs());
}
