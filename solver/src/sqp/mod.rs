//! Sequential quadratic programming with an ℓ1-merit line search, in two modes:
//! [`Solver::solve`] iterates to a KKT residual below `tol`; [`Solver::solve_rti`]
//! performs one real-time iteration (linearise, one QP, full step). Both warm-start from
//! the (shifted) previous solution; nothing is allocated after [`Solver::new`].

use std::time::Instant;

use crate::error::{ProblemError, SolveError, VarKind};
use crate::functions::{HessianRequest, OcpFunctions, Stage, StageEval};
use crate::ipm::{
    Inequalities, Ipm, QpData, QpStats, QpStatus, QpWarmStart, Tolerances, norm_inf,
    norm_inf_masked,
};
use crate::kkt::{
    BandedLdlt, FaerLdlt, KktBackend, KktFactor, KktLayout, KktPattern, StagewiseLdlt,
};
use crate::observer::{IterationStats, NoObserver, Observer};
use crate::problem::{Bounds, OcpDims, check_finite, check_len};
use crate::settings::{HessianMode, LinearSolver, Settings, WarmStart};
use crate::solution::Solution;
use crate::status::Status;

/// The QP view of the solver's fields (disjoint borrows, so the interior point and the
/// factorisation can be borrowed mutably beside it).
macro_rules! qp_data {
    ($s:ident, $deadline:expr, $abs_tol:expr, $tol:expr) => {
        QpData {
            layout: &$s.layout,
            pattern: &$s.pattern,
            evals: &$s.evals,
            ineq: &$s.ineq,
            gradient_defects: &$s.r0,
            ineq_rhs: &$s.b,
            deadline: $deadline,
            abs_tol: $abs_tol,
            rel_tol: $tol,
            warm: None,
            interior_start: !$s.primal_is_flat(),
        }
    };
}

/// The multiple-shooting SQP solver; owns its workspace and warm start.
#[derive(Debug)]
pub struct Solver<F> {
    funcs: F,
    settings: Settings,
    /// The Hessian of the current iteration: the settings' mode, or for
    /// [`HessianMode::Hybrid`] Gauss-Newton until it converges slowly, then exact.
    hessian_now: HessianMode,
    dims: OcpDims,
    layout: KktLayout,
    pattern: KktPattern,
    factor: KktBackend,
    ipm: Ipm,
    ineq: Inequalities,
    /// Flat bounds on `w = (x_0..x_N, u_0..u_{N-1}, p)`.
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// Iterate `w`, its trial point and the QP step mapped to `w`.
    w: Vec<f64>,
    w_trial: Vec<f64>,
    dw: Vec<f64>,
    /// Dynamics multipliers λ_1..λ_N and inequality multipliers.
    lam: Vec<f64>,
    z: Vec<f64>,
    /// For each inequality row, the row one stage later that [`Self::shift`] copies from.
    z_shift: Vec<usize>,
    z_tmp: Vec<f64>,
    evals: Vec<StageEval>,
    trial: Vec<StageEval>,
    zbuf: Vec<f64>,
    r0: Vec<f64>,
    b: Vec<f64>,
    grad_l: Vec<f64>,
    /// Dynamics multipliers in KKT order (scratch of the residuals).
    lam_kkt: Vec<f64>,
    merit_penalty: f64,
    initialized: bool,
    /// The multipliers come from a QP (a warm start for the next one).
    have_multipliers: bool,
    solution: Solution,
}

/// The NLP's KKT residuals at one point.
#[derive(Debug, Clone, Copy, Default)]
struct Residuals {
    /// Divisor of the stationarity in the scaled residual.
    stationarity_scale: f64,
    stationarity: f64,
    primal: f64,
    complementarity: f64,
    scaled: f64,
}

impl Residuals {
    /// The residuals of a point whose functions could not be evaluated: NaN, so a failed
    /// solve never reports a residual of 0.
    fn not_evaluated() -> Self {
        Self {
            stationarity_scale: f64::NAN,
            stationarity: f64::NAN,
            primal: f64::NAN,
            complementarity: f64::NAN,
            scaled: f64::NAN,
        }
    }
}

impl<F: OcpFunctions> Solver<F> {
    /// Validates settings and bounds, lays out the KKT system and performs its symbolic
    /// analysis.
    ///
    /// # Errors
    /// [`SolveError::Settings`], [`SolveError::Problem`] for inconsistent data, or
    /// [`SolveError::Symbolic`].
    pub fn new(funcs: F, bounds: &Bounds, settings: Settings) -> Result<Self, SolveError> {
        settings.validate()?;
        let dims = funcs.dims();
        if dims.horizon == 0 {
            return Err(ProblemError::EmptyHorizon.into());
        }
        bounds.validate(&dims)?;
        let n_stages = dims.horizon;
        let layout = KktLayout::new(dims);
        let mut evals: Vec<StageEval> = (0..n_stages)
            .map(|k| StageEval::for_stage(&dims, Stage::Path(k)))
            .collect();
        evals.push(StageEval::for_stage(&dims, Stage::Terminal));
        evals.push(StageEval::for_stage(&dims, Stage::Global));
        let trial = evals.clone();
        let hc: Vec<Vec<f64>> = evals.iter().map(|e| e.hess.clone()).collect();
        let diag = vec![0.0; layout.n];
        let pattern = KktPattern::new(&layout, &hc, &evals, &diag);
        let factor = match settings.linear_solver {
            LinearSolver::Stagewise => KktBackend::Stagewise(
                StagewiseLdlt::new(
                    dims,
                    &pattern,
                    &layout.signs,
                    settings.dynamic_reg_delta,
                    settings.dynamic_reg_eps,
                )
                .map_err(|e| SolveError::Symbolic(e.to_string()))?,
            ),
            LinearSolver::Banded => KktBackend::Banded(BandedLdlt::new(
                &pattern,
                &layout.signs,
                dims.np,
                settings.dynamic_reg_delta,
                settings.dynamic_reg_eps,
            )),
            LinearSolver::FaerSupernodal | LinearSolver::FaerSimplicial => KktBackend::Faer(
                FaerLdlt::new(
                    &pattern,
                    &layout.signs,
                    settings.linear_solver == LinearSolver::FaerSupernodal,
                    settings.dynamic_reg_delta,
                    settings.dynamic_reg_eps,
                )
                .map_err(|e| SolveError::Symbolic(e.to_string()))?,
            ),
        };
        // One numeric factorisation of a benign matrix (±I on the pattern) at set-up: faer's
        // dense kernels allocate a thread-local packing buffer on first use, which must
        // not happen inside the first solve.
        let mut factor = factor;
        {
            let unit: Vec<f64> = layout.signs.iter().map(|&s| f64::from(s)).collect();
            let mut values = vec![0.0; pattern.nnz()];
            pattern.fill(&layout, &hc, &evals, &unit, &mut values);
            let _ = factor.factor(&values, true);
            let mut rhs = unit;
            factor.solve(&mut rhs);
        }

        let nw = (n_stages + 1) * dims.nx + n_stages * dims.nu + dims.np;
        let (lb, ub) = flatten_bounds(bounds, &dims);
        let ineq = build_inequalities(&layout, &lb, &ub);
        let z_shift = shift_map(&ineq, &dims);
        let m = ineq.len();
        let ipm = Ipm::new(&layout, &pattern, m);
        let solution = Solution {
            x: vec![0.0; (n_stages + 1) * dims.nx],
            u: vec![0.0; n_stages * dims.nu],
            p: vec![0.0; dims.np],
            lambda: vec![0.0; n_stages * dims.nx],
            nx: dims.nx,
            nu: dims.nu,
            ..Default::default()
        };
        Ok(Self {
            funcs,
            hessian_now: start_hessian(settings.hessian),
            settings,
            dims,
            layout: layout.clone(),
            pattern,
            factor,
            ipm,
            ineq,
            lb,
            ub,
            w: vec![0.0; nw],
            w_trial: vec![0.0; nw],
            dw: vec![0.0; nw],
            lam: vec![0.0; n_stages * dims.nx],
            z: vec![0.0; m],
            z_shift,
            z_tmp: vec![0.0; m],
            evals,
            trial,
            zbuf: vec![0.0; dims.nz()],
            r0: vec![0.0; layout.n],
            b: vec![0.0; m],
            grad_l: vec![0.0; layout.n],
            lam_kkt: vec![0.0; layout.n],
            merit_penalty: 1.0,
            initialized: false,
            have_multipliers: false,
            solution,
        })
    }

    /// Problem sizes.
    pub fn dims(&self) -> OcpDims {
        self.dims
    }

    /// The settings in force.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The stage functions.
    pub fn functions(&self) -> &F {
        &self.funcs
    }

    /// The stage functions (e.g. to change a model weight between calls).
    pub fn functions_mut(&mut self) -> &mut F {
        &mut self.funcs
    }

    /// Number of inequality rows of the QP subproblems.
    pub fn n_inequalities(&self) -> usize {
        self.ineq.len()
    }

    /// Dimension of the KKT matrix, and its stored (lower-triangle) entries.
    pub fn kkt_size(&self) -> (usize, usize) {
        (self.layout.n, self.pattern.nnz())
    }

    /// The last solution.
    pub fn solution(&self) -> &Solution {
        &self.solution
    }

    /// Replaces settings that do not change the problem structure.
    ///
    /// # Errors
    /// [`crate::SettingsError::Immutable`] if `linear_solver` changes, or a range error.
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), SolveError> {
        settings.validate()?;
        if settings.linear_solver != self.settings.linear_solver {
            return Err(crate::SettingsError::Immutable("linear_solver").into());
        }
        #[allow(clippy::float_cmp)] // any change at all is refused
        let reg_changed = settings.dynamic_reg_delta != self.settings.dynamic_reg_delta
            || settings.dynamic_reg_eps != self.settings.dynamic_reg_eps;
        if reg_changed {
            return Err(
                crate::SettingsError::Immutable("dynamic_reg_delta/dynamic_reg_eps").into(),
            );
        }
        self.settings = settings;
        Ok(())
    }

    /// Replaces the bound values; which entries are finite must stay as at set-up.
    ///
    /// # Errors
    /// [`ProblemError::InconsistentBounds`], [`ProblemError::Dimension`] or
    /// [`ProblemError::BoundPatternChanged`].
    pub fn set_bounds(&mut self, bounds: &Bounds) -> Result<(), SolveError> {
        bounds.validate(&self.dims)?;
        let (lb, ub) = flatten_bounds(bounds, &self.dims);
        for i in 0..lb.len() {
            if lb[i].is_finite() != self.lb[i].is_finite()
                || ub[i].is_finite() != self.ub[i].is_finite()
            {
                let (kind, stage, index) = self.describe_flat(i);
                return Err(ProblemError::BoundPatternChanged { kind, stage, index }.into());
            }
        }
        self.lb = lb;
        self.ub = ub;
        Ok(())
    }

    /// Sets the bounds of the global variables only (e.g. a trust region on the goal).
    ///
    /// # Errors
    /// As [`Self::set_bounds`].
    pub fn set_global_bounds(&mut self, p_lb: &[f64], p_ub: &[f64]) -> Result<(), SolveError> {
        let np = self.dims.np;
        check_len("p_lb", np, p_lb.len())?;
        check_len("p_ub", np, p_ub.len())?;
        let off = self.w.len() - np;
        for i in 0..np {
            let (l, u) = (p_lb[i], p_ub[i]);
            if !crate::problem::bounds_consistent(l, u) {
                return Err(ProblemError::InconsistentBounds {
                    kind: VarKind::Global,
                    stage: 0,
                    index: i,
                    lower: l,
                    upper: u,
                }
                .into());
            }
            if l.is_finite() != self.lb[off + i].is_finite()
                || u.is_finite() != self.ub[off + i].is_finite()
            {
                return Err(ProblemError::BoundPatternChanged {
                    kind: VarKind::Global,
                    stage: 0,
                    index: i,
                }
                .into());
            }
        }
        self.lb[off..].copy_from_slice(p_lb);
        self.ub[off..].copy_from_slice(p_ub);
        Ok(())
    }

    /// Sets the initial guess of the next call (states `(N+1)·nx`, inputs `N·nu`, `p`).
    ///
    /// # Errors
    /// [`ProblemError::Dimension`] or [`ProblemError::NonFinite`].
    pub fn set_initial_guess(&mut self, x: &[f64], u: &[f64], p: &[f64]) -> Result<(), SolveError> {
        let d = self.dims;
        let n = d.horizon;
        check_len("initial guess x", (n + 1) * d.nx, x.len())?;
        check_len("initial guess u", n * d.nu, u.len())?;
        check_len("initial guess p", d.np, p.len())?;
        for k in 0..=n {
            check_finite(
                "initial guess",
                VarKind::State,
                k,
                &x[k * d.nx..(k + 1) * d.nx],
            )?;
        }
        for k in 0..n {
            check_finite(
                "initial guess",
                VarKind::Input,
                k,
                &u[k * d.nu..(k + 1) * d.nu],
            )?;
        }
        check_finite("initial guess", VarKind::Global, 0, p)?;
        let (xs, rest) = self.w.split_at_mut((n + 1) * d.nx);
        let (us, ps) = rest.split_at_mut(n * d.nu);
        xs.copy_from_slice(x);
        us.copy_from_slice(u);
        ps.copy_from_slice(p);
        self.lam.fill(0.0);
        self.z.fill(0.0);
        self.have_multipliers = false;
        self.initialized = true;
        Ok(())
    }

    /// Forgets the warm start: the next call starts cold.
    pub fn reset(&mut self) {
        self.initialized = false;
    }

    /// Shifts the iterate by one stage: `x_k ← x_{k+1}`, `u_k ← u_{k+1}`, the last stage
    /// repeated, and the multipliers likewise.
    pub fn shift(&mut self) {
        let d = self.dims;
        let n = d.horizon;
        let (xs, rest) = self.w.split_at_mut((n + 1) * d.nx);
        let us = &mut rest[..n * d.nu];
        xs.copy_within(d.nx.., 0);
        us.copy_within(d.nu.., 0);
        if n >= 2 {
            let len = us.len();
            us.copy_within(len - 2 * d.nu..len - d.nu, len - d.nu);
        }
        // x_N ← f_{N-1}(x_{N-1}, u_{N-1}) would be better; repeating x_{N-1} keeps it cheap.
        let len = xs.len();
        xs.copy_within(len - 2 * d.nx..len - d.nx, len - d.nx);
        self.lam.copy_within(d.nx.., 0);
        // Inequality multipliers (they warm-start the next QP): each row takes the value
        // of its row one stage later (same variable and side), the last stage repeated.
        self.z_tmp.copy_from_slice(&self.z);
        for (z, &src) in self.z.iter_mut().zip(&self.z_shift) {
            *z = self.z_tmp[src];
        }
    }

    /// Solves to convergence from the warm start.
    ///
    /// # Errors
    /// Input errors only; failing to converge is a [`Status`] in the solution.
    pub fn solve(&mut self, x0: &[f64], param: &[f64]) -> Result<&Solution, SolveError> {
        self.run(x0, param, false, &mut NoObserver)
    }

    /// [`Self::solve`] reporting each iteration to `observer`.
    ///
    /// # Errors
    /// As [`Self::solve`].
    pub fn solve_observed(
        &mut self,
        x0: &[f64],
        param: &[f64],
        observer: &mut impl Observer,
    ) -> Result<&Solution, SolveError> {
        self.run(x0, param, false, observer)
    }

    /// One real-time iteration: linearise at the warm start, solve one QP, take the full
    /// step. The reported residuals are those of the linearisation point.
    ///
    /// # Errors
    /// As [`Self::solve`].
    pub fn solve_rti(&mut self, x0: &[f64], param: &[f64]) -> Result<&Solution, SolveError> {
        self.run(x0, param, true, &mut NoObserver)
    }

    /// [`Self::solve_rti`] reporting to `observer`.
    ///
    /// # Errors
    /// As [`Self::solve`].
    pub fn solve_rti_observed(
        &mut self,
        x0: &[f64],
        param: &[f64],
        observer: &mut impl Observer,
    ) -> Result<&Solution, SolveError> {
        self.run(x0, param, true, observer)
    }

    /// Profiling hook: fixes `x0`, linearises at the current iterate and forms the QP,
    /// without solving it.
    ///
    /// Returns `false` if a model evaluation failed.
    ///
    /// # Errors
    /// As [`Self::solve`].
    pub fn prepare_qp(&mut self, x0: &[f64], param: &[f64]) -> Result<bool, SolveError> {
        self.check_inputs(x0, param)?;
        if !self.initialized {
            self.cold_start(x0);
            self.initialized = true;
        }
        let nx = self.dims.nx;
        self.w[..nx].copy_from_slice(x0);
        Ok(self.linearize(param).is_ok())
    }

    /// Profiling hook: solves the QP formed by [`Self::prepare_qp`] (no step is taken).
    pub fn solve_prepared_qp(&mut self) -> QpStats {
        let qp = qp_data!(self, None, Tolerances::NONE, self.settings.qp_tol);
        let check_inertia =
            self.hessian_now == HessianMode::Exact || self.settings.gauss_newton_inertia_check;
        self.ipm
            .solve(&qp, &mut self.factor, &self.settings, check_inertia)
    }

    /// Profiling hook: assembles and factorises one KKT matrix of the prepared QP with the
    /// interior-point scaling of the last QP solve.
    ///
    /// # Errors
    /// The backend's factorisation error.
    pub fn factorize_kkt(&mut self) -> Result<crate::kkt::FactorInfo, crate::kkt::FactorError> {
        let qp = qp_data!(self, None, Tolerances::NONE, self.settings.qp_tol);
        self.ipm.refactor(&qp, &mut self.factor, &self.settings)
    }

    fn check_inputs(&self, x0: &[f64], param: &[f64]) -> Result<(), SolveError> {
        let d = self.dims;
        check_len("initial state x0", d.nx, x0.len())?;
        check_len("parameters", d.n_param, param.len())?;
        check_finite("initial state", VarKind::State, 0, x0)?;
        check_finite("parameters", VarKind::Param, 0, param)?;
        for i in 0..d.nx {
            if x0[i] < self.lb[i] || x0[i] > self.ub[i] {
                return Err(ProblemError::InitialStateOutOfBounds {
                    index: i,
                    value: x0[i],
                    lower: self.lb[i],
                    upper: self.ub[i],
                }
                .into());
            }
        }
        Ok(())
    }

    fn run(
        &mut self,
        x0: &[f64],
        param: &[f64],
        rti: bool,
        observer: &mut impl Observer,
    ) -> Result<&Solution, SolveError> {
        let start = Instant::now();
        self.check_inputs(x0, param)?;
        let deadline = self.settings.max_time.map(|t| start + t);
        let d = self.dims;
        if !self.initialized {
            self.cold_start(x0);
        } else if self.settings.warm_start == WarmStart::Shift {
            self.shift();
        }
        self.w[..d.nx].copy_from_slice(x0);
        for i in d.nx..self.w.len() {
            self.w[i] = self.w[i].clamp(self.lb[i], self.ub[i]);
        }
        self.initialized = true;

        let max_iter = if rti { 1 } else { self.settings.max_iter };
        self.hessian_now = start_hessian(self.settings.hessian);
        let mut prev_scaled = f64::INFINITY;
        let mut status = Status::MaxIterations;
        let mut iterations = 0;
        let mut qp_iterations = 0;
        let mut res = Residuals::default();
        let mut objective = 0.0;
        for iter in 0..=max_iter {
            let t_iter = Instant::now();
            if let Some(dl) = deadline
                && Instant::now() >= dl
            {
                status = Status::MaxTime;
                break;
            }
            let t_eval = Instant::now();
            if let Err(_e) = self.linearize(param) {
                // The returned point could not be evaluated: its residuals are unknown.
                res = Residuals::not_evaluated();
                status = Status::NumericalFailure;
                break;
            }
            objective = self.evals.iter().map(|e| e.cost).sum();
            res = self.residuals();
            if res.scaled <= self.settings.tol {
                status = Status::Converged;
                break;
            }
            // Hybrid: the last step contracted too little for Gauss-Newton to be worth its
            // lower cost; the same point again with the exact Hessian from here on.
            if self.settings.hessian == HessianMode::Hybrid
                && self.hessian_now == HessianMode::GaussNewton
                && !rti
                && res.scaled > self.settings.hybrid_contraction * prev_scaled
            {
                self.hessian_now = HessianMode::Exact;
                if let Err(_e) = self.linearize(param) {
                    res = Residuals::not_evaluated();
                    status = Status::NumericalFailure;
                    break;
                }
            }
            prev_scaled = res.scaled;
            let time_eval = t_eval.elapsed();
            if iter == max_iter && !rti {
                break;
            }
            if rti && iter == 1 {
                break;
            }
            // QP subproblem.
            let (abs_tol, qp_tol) = self.qp_tolerances(rti, &res);
            let mut qp = qp_data!(self, deadline, abs_tol, qp_tol);
            if self.settings.qp_warm_start && self.have_multipliers {
                qp.warm = Some(QpWarmStart {
                    y: &self.lam_kkt,
                    z: &self.z,
                });
            }
            let check_inertia =
                self.hessian_now == HessianMode::Exact || self.settings.gauss_newton_inertia_check;
            let info: QpStats =
                self.ipm
                    .solve(&qp, &mut self.factor, &self.settings, check_inertia);
            qp_iterations += info.iterations;
            iterations += 1;
            match info.status {
                QpStatus::Solved | QpStatus::MaxIterations => {}
                QpStatus::MaxTime => {
                    status = Status::MaxTime;
                    break;
                }
                QpStatus::Infeasible => {
                    status = Status::Infeasible;
                    break;
                }
                QpStatus::NumericalFailure => {
                    status = Status::NumericalFailure;
                    break;
                }
            }
            self.map_step();
            let step = if rti {
                Some(1.0)
            } else {
                self.line_search(param)
            };
            let Some(alpha) = step else {
                status = Status::NumericalFailure;
                break;
            };
            self.take_step(alpha);
            observer.observe(&IterationStats {
                iteration: iter,
                objective,
                kkt_residual: res.scaled,
                stationarity: res.stationarity,
                primal_residual: res.primal,
                complementarity: res.complementarity,
                qp_iterations: info.iterations,
                qp_mu: info.mu,
                step: alpha,
                step_norm: norm_inf(&self.dw),
                merit_penalty: self.merit_penalty,
                inertia_shift: info.inertia_shift,
                dynamic_reg_count: info.dynamic_reg_count,
                time_eval,
                time_factor: info.time_factor,
                time_solve: info.time_solve,
                time_total: t_iter.elapsed(),
            });
            if rti {
                break;
            }
        }
        self.write_solution(status, objective, res, iterations, qp_iterations, start);
        Ok(&self.solution)
    }

    /// The QP's absolute caps and relative tolerance: a real-time iteration's QP has the
    /// relative tolerance only; a converged solve's QP is at least as accurate as the NLP
    /// tolerance `ε` needs (`0.1 ε` on each residual, the dual one scaled like the NLP's
    /// stationarity).
    fn qp_tolerances(&self, rti: bool, res: &Residuals) -> (Tolerances, f64) {
        if rti {
            (Tolerances::NONE, self.settings.rti_qp_tol)
        } else {
            (
                Tolerances {
                    dual: 0.1 * self.settings.tol * res.stationarity_scale,
                    primal: 0.1 * self.settings.tol,
                    complementarity: 0.1 * self.settings.tol,
                },
                self.settings.qp_tol,
            )
        }
    }

    /// `true` when every state of the iterate equals `x_0` (the cold start, or a guess that
    /// carries no trajectory): its first QP then starts at the least-squares point.
    fn primal_is_flat(&self) -> bool {
        let nx = self.dims.nx;
        let x0 = &self.w[..nx];
        (1..=self.dims.horizon).all(|k| &self.w[k * nx..(k + 1) * nx] == x0)
    }

    fn cold_start(&mut self, x0: &[f64]) {
        let d = self.dims;
        for k in 0..=d.horizon {
            self.w[k * d.nx..(k + 1) * d.nx].copy_from_slice(x0);
        }
        let off = (d.horizon + 1) * d.nx;
        for i in off..self.w.len() {
            self.w[i] = 0.0;
        }
        self.lam.fill(0.0);
        self.z.fill(0.0);
        self.have_multipliers = false;
        self.merit_penalty = 1.0;
    }

    /// Gathers `z = (x_k, u_k, p)` of `stage` from `w` into `zbuf`.
    fn gather(dims: &OcpDims, w: &[f64], stage: Stage, zbuf: &mut [f64]) {
        let (nx, nu, np) = (dims.nx, dims.nu, dims.np);
        let n = dims.horizon;
        let xoff = 0;
        let uoff = (n + 1) * nx;
        let poff = uoff + n * nu;
        zbuf.fill(0.0);
        match stage {
            Stage::Path(k) => {
                zbuf[..nx].copy_from_slice(&w[xoff + k * nx..xoff + (k + 1) * nx]);
                zbuf[nx..nx + nu].copy_from_slice(&w[uoff + k * nu..uoff + (k + 1) * nu]);
            }
            Stage::Terminal => zbuf[..nx].copy_from_slice(&w[xoff + n * nx..xoff + (n + 1) * nx]),
            Stage::Global => {}
        }
        zbuf[nx + nu..].copy_from_slice(&w[poff..poff + np]);
    }

    fn stage_of(&self, s: usize) -> Stage {
        let n = self.dims.horizon;
        if s < n {
            Stage::Path(s)
        } else if s == n {
            Stage::Terminal
        } else {
            Stage::Global
        }
    }

    /// Evaluates every stage with derivatives at `w`, then the QP vectors `r0 = [q; c]`
    /// and `b`.
    fn linearize(&mut self, param: &[f64]) -> Result<(), crate::EvalError> {
        let d = self.dims;
        let (nx, n) = (d.nx, d.horizon);
        let nb = self.ineq.n_box();
        for s in 0..n + 2 {
            let stage = self.stage_of(s);
            Self::gather(&d, &self.w, stage, &mut self.zbuf);
            let lambda: &[f64] = if s < n {
                &self.lam[s * nx..(s + 1) * nx]
            } else {
                &[]
            };
            let g0 = nb + self.ineq.gen_start[s];
            let g1 = nb + self.ineq.gen_start[s + 1];
            let req = HessianRequest {
                mode: self.hessian_now,
                lambda,
                nu: &self.z[g0..g1],
            };
            self.funcs
                .derivatives(stage, &self.zbuf, param, req, &mut self.evals[s])?;
        }
        // r0: gradient on primal positions, defects c_k = f_k − x_{k+1} on duals.
        self.r0.fill(0.0);
        for (s, zmap) in self.layout.zmaps.iter().enumerate() {
            for &(a, pa) in zmap {
                self.r0[pa] += self.evals[s].grad[a];
            }
        }
        for k in 0..n {
            let row0 = self.layout.pos_lam[k + 1];
            for j in 0..nx {
                self.r0[row0 + j] = self.evals[k].f[j] - self.w[(k + 1) * nx + j];
            }
        }
        for i in 0..nb {
            let flat = self.ineq.box_flat[i];
            let bound = if self.ineq.box_sign[i] > 0.0 {
                self.ub[flat]
            } else {
                self.lb[flat]
            };
            self.b[i] = self.ineq.box_sign[i] * (bound - self.w[flat]);
        }
        for row in 0..self.ineq.gen_stage.len() {
            let (s, j) = (self.ineq.gen_stage[row], self.ineq.gen_row[row]);
            self.b[nb + row] = -self.evals[s].g[j];
        }
        Ok(())
    }

    /// KKT residuals of the NLP at the linearisation point with the current multipliers.
    fn residuals(&mut self) -> Residuals {
        let layout = &self.layout;
        let nx = self.dims.nx;
        // ∇L = q + Eᵀλ + Cᵀz on the primal positions, with λ laid out in KKT order so
        // that the QP's own products apply.
        self.lam_kkt.fill(0.0);
        for k in 0..self.dims.horizon {
            let pos = layout.pos_lam[k + 1];
            self.lam_kkt[pos..pos + nx].copy_from_slice(&self.lam[k * nx..(k + 1) * nx]);
        }
        for i in 0..layout.n {
            self.grad_l[i] = if layout.signs[i] > 0 { self.r0[i] } else { 0.0 };
        }
        let qp = qp_data!(self, None, Tolerances::NONE, self.settings.qp_tol);
        crate::ipm::mul_et(&qp, &self.lam_kkt, &mut self.grad_l);
        crate::ipm::mul_ct(&qp, &self.z, &mut self.grad_l);
        let stationarity = norm_inf_masked(&self.grad_l, &layout.signs, 1);
        let defects = norm_inf_masked(&self.r0, &layout.signs, -1);
        let violation = self.b.iter().fold(0.0_f64, |m, &b| m.max(-b));
        let primal = defects.max(violation);
        let complementarity = self
            .b
            .iter()
            .zip(&self.z)
            .fold(0.0_f64, |m, (b, z)| m.max((b * z).abs()));
        // Scale stationarity by the multipliers' size, as IPOPT does (s_max = 100).
        let n_mult = (self.lam.len() + self.z.len()).max(1) as f64;
        let mult_mean =
            (self.lam.iter().map(|v| v.abs()).sum::<f64>() + self.z.iter().sum::<f64>()) / n_mult;
        let s_d = (mult_mean / 100.0).max(1.0);
        Residuals {
            stationarity_scale: s_d,
            stationarity,
            primal,
            complementarity,
            scaled: (stationarity / s_d).max(primal).max(complementarity),
        }
    }

    /// Maps the QP step `d` (KKT order) to `dw` (flat order; `dx_0 = 0`).
    fn map_step(&mut self) {
        let d = self.dims;
        let (nx, nu, n) = (d.nx, d.nu, d.horizon);
        let v = &self.ipm.v;
        self.dw[..nx].fill(0.0);
        for k in 1..=n {
            let pos = self.layout.pos_x[k];
            self.dw[k * nx..(k + 1) * nx].copy_from_slice(&v[pos..pos + nx]);
        }
        let uoff = (n + 1) * nx;
        for k in 0..n {
            let pos = self.layout.pos_u[k];
            self.dw[uoff + k * nu..uoff + (k + 1) * nu].copy_from_slice(&v[pos..pos + nu]);
        }
        let poff = uoff + n * nu;
        let pos = self.layout.pos_p;
        self.dw[poff..poff + d.np].copy_from_slice(&v[pos..pos + d.np]);
    }

    /// Objective `J` and ℓ1 infeasibility `θ = ‖c‖₁ + ‖max(g, 0)‖₁` at `w_trial`
    /// (values only); the merit is `φ = J + ν θ`.
    fn merit_at_trial(&mut self, param: &[f64]) -> Option<(f64, f64)> {
        let d = self.dims;
        let n = d.horizon;
        let mut cost = 0.0;
        let mut infeas = 0.0;
        for s in 0..n + 2 {
            let stage = self.stage_of(s);
            Self::gather(&d, &self.w_trial, stage, &mut self.zbuf);
            self.funcs
                .values(stage, &self.zbuf, param, &mut self.trial[s])
                .ok()?;
            cost += self.trial[s].cost;
            infeas += self.trial[s].g.iter().map(|g| g.max(0.0)).sum::<f64>();
            if s < n {
                for j in 0..d.nx {
                    infeas += (self.trial[s].f[j] - self.w_trial[(s + 1) * d.nx + j]).abs();
                }
            }
        }
        Some((cost, infeas))
    }

    /// Backtracking Armijo line search on the ℓ1 merit. `None` if no step is acceptable.
    fn line_search(&mut self, param: &[f64]) -> Option<f64> {
        let layout = &self.layout;
        let nb = self.ineq.n_box();
        // Penalty larger than the QP multipliers of the constraints in the merit.
        let y_max = norm_inf_masked(&self.ipm.v, &layout.signs, -1);
        let z_max = norm_inf(&self.ipm.z[nb..]);
        // Powell's update: ν_k = max(1.1 |μ|, (ν_{k−1} + 1.1 |μ|) / 2) follows the
        // multipliers down as well as up, which keeps the merit from overweighting the
        // second-order defects of a full step near the solution (the Maratos effect).
        let needed = 1.1 * y_max.max(z_max) + 1e-8;
        self.merit_penalty = needed.max(0.5 * (self.merit_penalty + needed));
        let cost: f64 = self.evals.iter().map(|e| e.cost).sum();
        let defects: f64 = (0..layout.n)
            .filter(|&i| layout.signs[i] < 0)
            .map(|i| self.r0[i].abs())
            .sum();
        let g_viol: f64 = self.b[nb..].iter().map(|b| (-b).max(0.0)).sum();
        let infeas = defects + g_viol;
        let phi0 = cost + self.merit_penalty * infeas;
        let mut q_dot_d = 0.0;
        for i in 0..layout.n {
            if layout.signs[i] > 0 {
                q_dot_d += self.r0[i] * self.ipm.v[i];
            }
        }
        let dphi = q_dot_d - self.merit_penalty * infeas;
        let step_small = norm_inf(&self.dw) <= 1e-12 * (1.0 + norm_inf(&self.w));
        let mut alpha = 1.0;
        loop {
            for i in 0..self.w.len() {
                self.w_trial[i] = (self.w[i] + alpha * self.dw[i]).clamp(self.lb[i], self.ub[i]);
            }
            if let Some((cost_t, infeas_t)) = self.merit_at_trial(param) {
                let phi = cost_t + self.merit_penalty * infeas_t;
                let slack = 10.0 * f64::EPSILON * phi0.abs().max(1.0);
                let armijo = phi <= phi0 + self.settings.armijo * alpha * dphi.min(0.0) + slack;
                // Near a feasible solution the merit's penalty term only sees the step's
                // second-order defects (Maratos): accept a step that keeps the
                // infeasibility below the tolerance and decreases the objective.
                let feasible_descent = infeas_t <= infeas.max(self.settings.tol)
                    && cost_t <= cost + self.settings.armijo * alpha * q_dot_d.min(0.0) + slack;
                if armijo || feasible_descent || step_small {
                    return Some(alpha);
                }
            }
            alpha *= self.settings.backtrack;
            if alpha < self.settings.min_step {
                return None;
            }
        }
    }

    fn take_step(&mut self, alpha: f64) {
        for i in 0..self.w.len() {
            self.w[i] = (self.w[i] + alpha * self.dw[i]).clamp(self.lb[i], self.ub[i]);
        }
        let (nx, n) = (self.dims.nx, self.dims.horizon);
        for k in 0..n {
            let pos = self.layout.pos_lam[k + 1];
            for j in 0..nx {
                let l = &mut self.lam[k * nx + j];
                *l += alpha * (self.ipm.v[pos + j] - *l);
            }
        }
        for (zi, &zq) in self.z.iter_mut().zip(&self.ipm.z) {
            *zi += alpha * (zq - *zi);
        }
        self.have_multipliers = true;
    }

    fn write_solution(
        &mut self,
        status: Status,
        objective: f64,
        res: Residuals,
        iterations: usize,
        qp_iterations: usize,
        start: Instant,
    ) {
        let d = self.dims;
        let (nxs, nus) = ((d.horizon + 1) * d.nx, d.horizon * d.nu);
        let sol = &mut self.solution;
        sol.status = status;
        sol.x.copy_from_slice(&self.w[..nxs]);
        sol.u.copy_from_slice(&self.w[nxs..nxs + nus]);
        sol.p.copy_from_slice(&self.w[nxs + nus..]);
        sol.lambda.copy_from_slice(&self.lam);
        sol.objective = objective;
        sol.kkt_residual = res.scaled;
        sol.stationarity = res.stationarity;
        sol.primal_residual = res.primal;
        sol.complementarity = res.complementarity;
        sol.iterations = iterations;
        sol.qp_iterations = qp_iterations;
        sol.solve_time = start.elapsed();
    }

    fn describe_flat(&self, i: usize) -> (VarKind, usize, usize) {
        let d = self.dims;
        let nxs = (d.horizon + 1) * d.nx;
        let nus = d.horizon * d.nu;
        if i < nxs {
            (VarKind::State, i / d.nx.max(1), i % d.nx.max(1))
        } else if i < nxs + nus {
            (
                VarKind::Input,
                (i - nxs) / d.nu.max(1),
                (i - nxs) % d.nu.max(1),
            )
        } else {
            (VarKind::Global, 0, i - nxs - nus)
        }
    }
}

fn flatten_bounds(bounds: &Bounds, dims: &OcpDims) -> (Vec<f64>, Vec<f64>) {
    let mut lb = Vec::new();
    let mut ub = Vec::new();
    for k in 0..=dims.horizon {
        lb.extend_from_slice(&bounds.x_lb[k]);
        ub.extend_from_slice(&bounds.x_ub[k]);
    }
    for k in 0..dims.horizon {
        lb.extend_from_slice(&bounds.u_lb[k]);
        ub.extend_from_slice(&bounds.u_ub[k]);
    }
    lb.extend_from_slice(&bounds.p_lb);
    ub.extend_from_slice(&bounds.p_ub);
    (lb, ub)
}

/// For each inequality row, the row one stage later: box rows of `x_k` (`u_k`) map to the
/// row of `x_{k+1}` (`u_{k+1}`) with the same side, path rows of stage `k` to the same row
/// of stage `k + 1`; rows without such a partner (the last stage, `p`, a bound that is
/// infinite one stage later) map to themselves.
fn shift_map(ineq: &Inequalities, dims: &OcpDims) -> Vec<usize> {
    let (nx, nu, n) = (dims.nx, dims.nu, dims.horizon);
    let uoff = (n + 1) * nx;
    let poff = uoff + n * nu;
    let nb = ineq.n_box();
    let mut row_of = std::collections::HashMap::new();
    for i in 0..nb {
        row_of.insert((ineq.box_flat[i], ineq.box_sign[i] > 0.0), i);
    }
    let mut map: Vec<usize> = (0..ineq.len()).collect();
    for i in 0..nb {
        let flat = ineq.box_flat[i];
        let next = if flat < n * nx {
            Some(flat + nx)
        } else if flat >= uoff && flat + nu < poff {
            Some(flat + nu)
        } else {
            None
        };
        if let Some(&j) = next.and_then(|f| row_of.get(&(f, ineq.box_sign[i] > 0.0))) {
            map[i] = j;
        }
    }
    for (row, (&st, &j)) in ineq.gen_stage.iter().zip(&ineq.gen_row).enumerate() {
        if st + 1 < n {
            map[nb + row] = nb + ineq.gen_start[st + 1] + j;
        }
    }
    map
}

/// Box rows for every finite bound (stage-major, lower before upper), then the general
/// rows of every stage.
fn build_inequalities(layout: &KktLayout, lb: &[f64], ub: &[f64]) -> Inequalities {
    let d = layout.dims;
    let (nx, nu, n) = (d.nx, d.nu, d.horizon);
    let mut ineq = Inequalities::default();
    let mut add = |flat: usize, pos: usize| {
        if lb[flat].is_finite() {
            ineq.box_pos.push(pos);
            ineq.box_sign.push(-1.0);
            ineq.box_flat.push(flat);
        }
        if ub[flat].is_finite() {
            ineq.box_pos.push(pos);
            ineq.box_sign.push(1.0);
            ineq.box_flat.push(flat);
        }
    };
    let uoff = (n + 1) * nx;
    for k in 0..n {
        if k > 0 {
            for i in 0..nx {
                add(k * nx + i, layout.pos_x[k] + i);
            }
        }
        for i in 0..nu {
            add(uoff + k * nu + i, layout.pos_u[k] + i);
        }
    }
    for i in 0..nx {
        add(n * nx + i, layout.pos_x[n] + i);
    }
    let poff = uoff + n * nu;
    for i in 0..d.np {
        add(poff + i, layout.pos_p + i);
    }
    let mut start = 0;
    for s in 0..n + 2 {
        ineq.gen_start.push(start);
        let ng = if s < n {
            d.ng
        } else if s == n {
            d.ng_terminal
        } else {
            0
        };
        for j in 0..ng {
            ineq.gen_stage.push(s);
            ineq.gen_row.push(j);
        }
        start += ng;
    }
    ineq.gen_start.push(start);
    ineq
}

/// The Hessian a solve starts with: Gauss-Newton for [`HessianMode::Hybrid`].
fn start_hessian(mode: HessianMode) -> HessianMode {
    match mode {
        HessianMode::Hybrid => HessianMode::GaussNewton,
        m => m,
    }
}
