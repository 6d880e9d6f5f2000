//! One QP of MODEL.md §2.1 multirotor OCP (MODEL.md §5: nx = 8, nu = 3, a 3-variable goal `p`)
//! at a point along a closed-loop approach, captured from the solver's own linearisation
//! ([`Recorder`]), written as text for an external QP solver ([`RawQp::write`]) and
//! replayed as an LQ OCP ([`QpReplay`]) to read our solver's QP solution.
//!
//! The QP is in the step `d = w − w̄` of the SQP (`w̄` the linearisation point, `d_x0 = 0`):
//!
//! ```text
//! min Σ_s ½ d_sᵀ H_s d_s + g_sᵀ d_s
//! s.t. d_x(k+1) = J_k d_k + c_k,   lb − w̄ ≤ d ≤ ub − w̄   (box rows where finite)
//! ```
//!
//! with `d_s = (d_xk, d_uk, d_p)` the stage's variables (terminal: no `u`; global: `p` only).

use dmpc::models::Multirotor;
use dmpc::mpc::MultirotorOcp;
use dmpc::mpc::multirotor::NZ;
use solver::{
    AutoDiff, Bounds, EvalError, HessianRequest, OcpDims, OcpFunctions, Settings, Solver, Stage,
    StageEval,
};
use std::fmt::Write as _;

/// The multirotor's parameters in `benches/benches/solver.rs`.
pub const PARAM: [f64; 5] = [0.4, -0.3, 1.18, 0.0, 1.0];
/// The approach's first state.
pub const START: [f64; 8] = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
/// Real-time iterations (50 Hz, plant at 1 ms) of the approach before the QP is taken.
pub const APPROACH_STEPS: usize = 25;

/// Forwards to `inner` and keeps the point and evaluation of every stage's last
/// `derivatives` call (allocates on the first call of each stage only).
#[derive(Debug)]
pub struct Recorder<F> {
    /// The functions.
    pub inner: F,
    /// Per stage (`N` path stages, terminal, global): `(z, evaluation)`.
    pub last: Vec<Option<(Vec<f64>, StageEval)>>,
}

impl<F: OcpFunctions> Recorder<F> {
    /// Wraps `inner`.
    pub fn new(inner: F) -> Self {
        let n = inner.dims().horizon;
        Self {
            inner,
            last: vec![None; n + 2],
        }
    }
}

impl<F: OcpFunctions> OcpFunctions for Recorder<F> {
    fn dims(&self) -> OcpDims {
        self.inner.dims()
    }

    fn values(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        self.inner.values(stage, z, param, out)
    }

    fn derivatives(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        hessian: HessianRequest<'_>,
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        self.inner.derivatives(stage, z, param, hessian, out)?;
        let s = stage.index(self.inner.dims().horizon);
        match &mut self.last[s] {
            Some((zz, e)) => {
                zz.copy_from_slice(z);
                e.clone_from(out);
            }
            slot @ None => *slot = Some((z.to_vec(), out.clone())),
        }
        Ok(())
    }
}

/// The multirotor solver of `benches/benches/solver.rs` (default settings: Gauss-Newton,
/// stage-structured LDLᵀ), its functions recorded.
pub type MultirotorSolver = Solver<Recorder<AutoDiff<MultirotorOcp, NZ>>>;

/// The multirotor OCP with horizon `horizon`.
#[must_use]
pub fn multirotor_ocp(horizon: usize) -> MultirotorOcp {
    MultirotorOcp {
        horizon,
        ..MultirotorOcp::default()
    }
}

/// A solver of [`multirotor_ocp`] with default settings.
#[must_use]
pub fn multirotor_solver(horizon: usize) -> MultirotorSolver {
    let ocp = multirotor_ocp(horizon);
    let bounds = ocp.bounds();
    let funcs = Recorder::new(AutoDiff::new(ocp).expect("model"));
    Solver::new(funcs, &bounds, Settings::default()).expect("solver")
}

/// A converged solve at [`START`], then `steps` real-time iterations along the closed-loop
/// approach; finally the iterate is shifted as the next RTI step would and the QP of the
/// next state is prepared (`Solver::prepare_qp`). Returns that state `x0`.
///
/// # Panics
/// If the solver rejects its input or a model evaluation fails.
pub fn prepare_approach_qp(s: &mut MultirotorSolver, steps: usize) -> [f64; 8] {
    let plant = Multirotor::default();
    let mut x = START;
    s.solve(&x, &PARAM).expect("solve");
    for _ in 0..steps {
        let u = s.solve_rti(&x, &PARAM).expect("rti").input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    s.shift();
    assert!(
        s.prepare_qp(&x, &PARAM).expect("prepare"),
        "model evaluation failed"
    );
    x
}

/// The data of one QP in the step `d` (module documentation).
#[derive(Debug, Clone)]
pub struct RawQp {
    /// Horizon `N`.
    pub horizon: usize,
    /// State width.
    pub nx: usize,
    /// Input width.
    pub nu: usize,
    /// Global width.
    pub np: usize,
    /// Linearisation point `w̄ = (x_0..x_N, u_0..u_{N-1}, p)`.
    pub w: Vec<f64>,
    /// Per path stage: `J_k = ∂f_k/∂(x, u, p)`, `nx × nz` row-major.
    pub jac: Vec<Vec<f64>>,
    /// Per path stage: the defect `c_k = f_k(z̄_k) − x̄_{k+1}`.
    pub defect: Vec<Vec<f64>>,
    /// Per stage (`N` path, terminal, global): the Hessian `nz × nz` row-major, symmetrised
    /// from its upper triangle (as the interior point reads it).
    pub hess: Vec<Vec<f64>>,
    /// Per stage: the cost gradient.
    pub grad: Vec<Vec<f64>>,
    /// Bounds on `d`, flat like `w` (`±∞` where unbounded; `x_0`'s entries are not rows).
    pub lb: Vec<f64>,
    /// Upper bounds on `d`.
    pub ub: Vec<f64>,
}

impl RawQp {
    /// The QP prepared in `s` (by [`prepare_approach_qp`] or `Solver::prepare_qp`), read
    /// from the recorded linearisation, with the bounds `bounds` the solver was built with.
    ///
    /// # Panics
    /// If a stage was not linearised.
    #[must_use]
    pub fn from_solver(s: &mut MultirotorSolver, bounds: &Bounds) -> Self {
        let d = s.dims();
        let (n, nx, nu, np) = (d.horizon, d.nx, d.nu, d.np);
        let nz = d.nz();
        let rec = &s.functions_mut().last;
        let get = |k: usize| rec[k].as_ref().expect("stage linearised");
        let uoff = (n + 1) * nx;
        let poff = uoff + n * nu;
        let mut w = vec![0.0; poff + np];
        for k in 0..n {
            let (z, _) = get(k);
            w[k * nx..(k + 1) * nx].copy_from_slice(&z[..nx]);
            w[uoff + k * nu..uoff + (k + 1) * nu].copy_from_slice(&z[nx..nx + nu]);
            w[poff..].copy_from_slice(&z[nx + nu..]);
        }
        w[n * nx..(n + 1) * nx].copy_from_slice(&get(n).0[..nx]);
        let jac = (0..n).map(|k| get(k).1.jac_f.clone()).collect();
        let defect = (0..n)
            .map(|k| {
                let f = &get(k).1.f;
                (0..nx).map(|j| f[j] - w[(k + 1) * nx + j]).collect()
            })
            .collect();
        let hess = (0..n + 2)
            .map(|s| {
                let h = &get(s).1.hess;
                let mut out = vec![0.0; nz * nz];
                for a in 0..nz {
                    for b in 0..nz {
                        out[a * nz + b] = h[a.min(b) * nz + a.max(b)];
                    }
                }
                out
            })
            .collect();
        let grad = (0..n + 2).map(|s| get(s).1.grad.clone()).collect();
        let mut lb = vec![0.0; w.len()];
        let mut ub = vec![0.0; w.len()];
        for k in 0..=n {
            for i in 0..nx {
                lb[k * nx + i] = bounds.x_lb[k][i] - w[k * nx + i];
                ub[k * nx + i] = bounds.x_ub[k][i] - w[k * nx + i];
            }
        }
        for k in 0..n {
            for i in 0..nu {
                let f = uoff + k * nu + i;
                lb[f] = bounds.u_lb[k][i] - w[f];
                ub[f] = bounds.u_ub[k][i] - w[f];
            }
        }
        for i in 0..np {
            lb[poff + i] = bounds.p_lb[i] - w[poff + i];
            ub[poff + i] = bounds.p_ub[i] - w[poff + i];
        }
        Self {
            horizon: n,
            nx,
            nu,
            np,
            w,
            jac,
            defect,
            hess,
            grad,
            lb,
            ub,
        }
    }

    /// Stage width `nx + nu + np`.
    #[must_use]
    pub fn nz(&self) -> usize {
        self.nx + self.nu + self.np
    }

    /// Number of inequality rows (one per finite bound, `x_0` excluded).
    #[must_use]
    pub fn n_rows(&self) -> usize {
        let rows = |v: &[f64]| v.iter().filter(|b| b.is_finite()).count();
        rows(&self.lb[self.nx..]) + rows(&self.ub[self.nx..])
    }

    /// The stage vector `d_s` of stage `s` (`N` path stages, terminal, global) from a flat step.
    #[must_use]
    pub fn stage_vector(&self, s: usize, d: &[f64]) -> Vec<f64> {
        let (n, nx, nu) = (self.horizon, self.nx, self.nu);
        let uoff = (n + 1) * nx;
        let poff = uoff + n * nu;
        let mut z = vec![0.0; self.nz()];
        if s <= n {
            z[..nx].copy_from_slice(&d[s * nx..(s + 1) * nx]);
        }
        if s < n {
            z[nx..nx + nu].copy_from_slice(&d[uoff + s * nu..uoff + (s + 1) * nu]);
        }
        z[nx + nu..].copy_from_slice(&d[poff..]);
        z
    }

    /// The QP objective `Σ_s ½ d_sᵀH_s d_s + g_sᵀd_s` of a flat step `d`.
    #[must_use]
    pub fn objective(&self, d: &[f64]) -> f64 {
        (0..self.horizon + 2)
            .map(|s| quad(&self.hess[s], &self.grad[s], &self.stage_vector(s, d)))
            .sum()
    }

    /// The text file read by the HPIPM driver: one record a line, `name index count
    /// values…` (row-major matrices; `inf`/`-inf` for missing bounds).
    #[must_use]
    pub fn to_text(&self) -> String {
        let mut t = String::new();
        let line = |t: &mut String, name: &str, idx: usize, v: &[f64]| {
            let _ = write!(t, "{name} {idx} {}", v.len());
            for x in v {
                let _ = write!(t, " {x:e}");
            }
            t.push('\n');
        };
        let _ = writeln!(
            t,
            "# dmpc multirotor QP in the SQP step d (benches/src/qp.rs); stages 0..N-1 path, N terminal, N+1 global; z = (x, u, p)"
        );
        let _ = writeln!(
            t,
            "dims {} {} {} {} {}",
            self.horizon,
            self.nx,
            self.nu,
            self.np,
            self.nz()
        );
        line(&mut t, "w", 0, &self.w);
        for k in 0..self.horizon {
            line(&mut t, "jac", k, &self.jac[k]);
            line(&mut t, "defect", k, &self.defect[k]);
        }
        for s in 0..self.horizon + 2 {
            line(&mut t, "hess", s, &self.hess[s]);
            line(&mut t, "grad", s, &self.grad[s]);
        }
        line(&mut t, "lb", 0, &self.lb);
        line(&mut t, "ub", 0, &self.ub);
        t
    }
}

fn quad(h: &[f64], g: &[f64], z: &[f64]) -> f64 {
    let nz = z.len();
    let mut v = 0.0;
    for a in 0..nz {
        let mut hz = 0.0;
        for b in 0..nz {
            hz += h[a * nz + b] * z[b];
        }
        v += z[a] * (0.5 * hz + g[a]);
    }
    v
}

/// The QP as an LQ OCP in `d`: linear dynamics `J_k z + c_k`, cost `½zᵀHz + gᵀz`, the
/// bounds on `d`. One SQP iteration from `d = 0` solves it.
#[derive(Debug, Clone)]
pub struct QpReplay(pub RawQp);

impl QpReplay {
    /// Bounds of the replayed OCP (the QP's bounds on `d`).
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let q = &self.0;
        let (n, nx, nu) = (q.horizon, q.nx, q.nu);
        let uoff = (n + 1) * nx;
        let poff = uoff + n * nu;
        Bounds {
            x_lb: (0..=n)
                .map(|k| q.lb[k * nx..(k + 1) * nx].to_vec())
                .collect(),
            x_ub: (0..=n)
                .map(|k| q.ub[k * nx..(k + 1) * nx].to_vec())
                .collect(),
            u_lb: (0..n)
                .map(|k| q.lb[uoff + k * nu..uoff + (k + 1) * nu].to_vec())
                .collect(),
            u_ub: (0..n)
                .map(|k| q.ub[uoff + k * nu..uoff + (k + 1) * nu].to_vec())
                .collect(),
            p_lb: q.lb[poff..].to_vec(),
            p_ub: q.ub[poff..].to_vec(),
        }
    }
}

impl OcpFunctions for QpReplay {
    fn dims(&self) -> OcpDims {
        let q = &self.0;
        OcpDims {
            horizon: q.horizon,
            nx: q.nx,
            nu: q.nu,
            np: q.np,
            ..OcpDims::default()
        }
    }

    fn values(
        &mut self,
        stage: Stage,
        z: &[f64],
        _param: &[f64],
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        let q = &self.0;
        let s = stage.index(q.horizon);
        let nz = q.nz();
        out.cost = quad(&q.hess[s], &q.grad[s], z);
        if s < q.horizon {
            for j in 0..q.nx {
                out.f[j] =
                    q.defect[s][j] + (0..nz).map(|b| q.jac[s][j * nz + b] * z[b]).sum::<f64>();
            }
        }
        Ok(())
    }

    fn derivatives(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        _hessian: HessianRequest<'_>,
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        self.values(stage, z, param, out)?;
        let q = &self.0;
        let s = stage.index(q.horizon);
        let nz = q.nz();
        if s < q.horizon {
            out.jac_f.copy_from_slice(&q.jac[s]);
        }
        out.hess.copy_from_slice(&q.hess[s]);
        for a in 0..nz {
            out.grad[a] = q.grad[s][a] + (0..nz).map(|b| q.hess[s][a * nz + b] * z[b]).sum::<f64>();
        }
        Ok(())
    }
}

/// Our solver's solution of `qp`: one SQP iteration of [`QpReplay`] from `d = 0` with the
/// QP tolerance `qp_tol`. Returns the flat step `d = (x, u, p)`, the QP objective and the
/// interior-point iterations.
///
/// # Panics
/// If the solve fails or does not converge.
#[must_use]
pub fn replay_solve(qp: &RawQp, qp_tol: f64) -> (Vec<f64>, f64, usize) {
    let replay = QpReplay(qp.clone());
    let bounds = replay.bounds();
    let settings = Settings {
        qp_tol,
        ..Settings::default()
    };
    let mut s = Solver::new(replay, &bounds, settings).expect("replay solver");
    let (n, nx, nu, np) = (qp.horizon, qp.nx, qp.nu, qp.np);
    s.set_initial_guess(&vec![0.0; (n + 1) * nx], &vec![0.0; n * nu], &vec![0.0; np])
        .expect("guess");
    let sol = s.solve(&vec![0.0; nx], &[]).expect("replay solve");
    assert!(sol.status.is_converged(), "replay: {:?}", sol.status);
    let mut d = sol.x.clone();
    d.extend_from_slice(&sol.u);
    d.extend_from_slice(&sol.p);
    (d, sol.objective, sol.qp_iterations)
}

/// The states of [`prepare_approach_qp`]'s closed loop (a converged solve at [`START`],
/// then RTI at 50 Hz with the plant at 1 ms): `steps` states from [`START`].
///
/// # Panics
/// If the solver rejects its input.
#[must_use]
pub fn approach_states(horizon: usize, steps: usize) -> Vec<[f64; 8]> {
    let mut s = multirotor_solver(horizon);
    let plant = Multirotor::default();
    let mut x = START;
    s.solve(&x, &PARAM).expect("solve");
    let mut states = Vec::with_capacity(steps);
    for _ in 0..steps {
        states.push(x);
        let u = s.solve_rti(&x, &PARAM).expect("rti").input(0).to_vec();
        for _ in 0..20 {
            let mut xn = [0.0; 8];
            plant.step(&x, &u, 1e-3, &mut xn);
            x = xn;
        }
    }
    states
}
